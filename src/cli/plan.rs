//! `rendezvous plan MISSION.toml [--k N] [--json OUT.json]`.

use crate::cli::InputError;
use crate::plan::{WaypointPlan, waypoint_plan};
use crate::planfile::{CandidateDoc, PlanDoc, SCHEMA_VERSION, UavPlan};
use crate::scenario::{MAX_K, Scenario};
use anyhow::Context;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Candidate paths per UAV (overrides the file's `k`).
    #[arg(long)]
    pub k: Option<usize>,
    /// Write the JSON plan here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.mission)?;
    let k = match args.k {
        Some(k) if k == 0 || k > MAX_K => {
            return Err(InputError(format!("--k must be within 1..={MAX_K}, got {k}")).into());
        }
        Some(k) => k,
        None => scenario.k,
    };
    let plan = waypoint_plan(&scenario, k)?;
    print!("{}", report(&scenario, &plan));
    let doc = plan_doc(&scenario, &plan);
    if let Some(path) = &args.json {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let text = serde_json::to_string_pretty(&doc)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        println!("plan written to {}", path.display());
    }
    Ok(())
}

fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (1, r) if r != 11 => "st",
        (2, r) if r != 12 => "nd",
        (3, r) if r != 13 => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

/// The human report: per UAV, the k-best table (the paper's Tables 2-4).
pub fn report(scenario: &Scenario, plan: &WaypointPlan) -> String {
    let g = &plan.graph;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "mission {}: {} UAVs, {} obstacles; waypoint graph {} nodes, {} edges ({} Voronoi edges blocked by obstacles)",
        scenario.name,
        scenario.uavs.len(),
        scenario.obstacles.len(),
        g.len(),
        g.edge_count(),
        g.stats.edges_blocked
    );
    let _ = writeln!(out, "target node {}", g.target_node);
    for (u, paths) in scenario.uavs.iter().zip(&plan.uavs) {
        let _ = writeln!(out, "\n{} (sysid {}): k-best waypoint paths", u.id, u.sysid);
        let _ = writeln!(out, "  {:<5} {:>12}  nodes", "rank", "length (m)");
        for (i, p) in paths.candidates.iter().enumerate() {
            let nodes: Vec<String> = p.nodes.iter().map(|n| n.to_string()).collect();
            let _ = writeln!(out, "  {:<5} {:>12.2}  {}", ordinal(i + 1), p.length, nodes.join(" "));
        }
    }
    let t = plan.times;
    let _ = writeln!(
        out,
        "\ntimings: graph {:.2} ms (Qhull {:.2} ms), k-best {:.2} ms",
        t.graph_ms, t.qhull_ms, t.kbest_ms
    );
    out
}

pub fn plan_doc(scenario: &Scenario, plan: &WaypointPlan) -> PlanDoc {
    let uavs = scenario
        .uavs
        .iter()
        .zip(&plan.uavs)
        .map(|(u, paths)| UavPlan {
            id: u.id.clone(),
            sysid: u.sysid.0,
            candidates: paths
                .candidates
                .iter()
                .enumerate()
                .map(|(i, p)| CandidateDoc {
                    rank: i + 1,
                    waypoints: plan.waypoints(p),
                    nodes: p.nodes.iter().map(|&n| n as usize).collect(),
                    polyline_length_m: p.length,
                })
                .collect(),
            mission_items: Vec::new(),
        })
        .collect();
    let t = plan.times;
    PlanDoc {
        schema: SCHEMA_VERSION,
        mission: scenario.name.clone(),
        origin: scenario.origin,
        bounds: scenario.bounds,
        target: scenario.target,
        obstacles: scenario.obstacles.clone(),
        uavs,
        timings_ms: [
            ("graph".to_string(), t.graph_ms),
            ("qhull".to_string(), t.qhull_ms),
            ("kbest".to_string(), t.kbest_ms),
        ]
        .into_iter()
        .collect(),
    }
}
