//! `rendezvous plan MISSION.toml [--k N] [--json OUT.json]`.

use crate::cli::InputError;
use crate::geometry::frames::Geodetic;
use crate::mission::build::{MissionInput, UavMission, build_missions};
use crate::plan::flyable::smooth::SmoothedPath;
use crate::plan::flyable::transitions::TransitionKind;
use crate::plan::rendezvous::RendezvousPlan;
use crate::plan::{FlyablePlan, WaypointPlan, flyable_plan};
use crate::planfile::{BumpDoc, CandidateDoc, PlanDoc, SCHEMA_VERSION, TransitionDoc, UavPlan};
use crate::scenario::{MAX_K, RendezvousMode, Scenario};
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
    /// Write a picture of the plan (SVG) here.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.mission)?;
    let k = resolve_k(args.k, &scenario)?;
    let plan = flyable_plan(&scenario, k)?;
    print!("{}", report(&scenario, &plan.waypoints));
    print!("{}", rendezvous_report(&scenario, &plan));
    let (doc, missions) = plan_with_missions(&scenario, &plan)?;
    print!("{}", mission_report(&scenario, &missions));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&doc)? + "\n";
        write_file(path, &text)?;
        println!("plan written to {}", path.display());
    }
    if let Some(path) = &args.svg {
        let uavs: Vec<&UavPlan> = doc.uavs.iter().collect();
        write_file(path, &crate::mission::export::svg::render(&doc, &uavs))?;
        println!("picture written to {}", path.display());
    }
    Ok(())
}

/// The JSON plan of `scenario` with every UAV's mission, as `plan --json` writes it (the
/// daemon's `POST /v1/plans` serves the same).
pub fn plan_with_missions(
    scenario: &Scenario,
    plan: &FlyablePlan,
) -> Result<(PlanDoc, Vec<UavMission>), crate::mission::build::MissionError> {
    let missions = build_missions(scenario, &mission_inputs(scenario, plan, &[]))?;
    let mut doc = plan_doc(scenario, plan);
    attach_missions(&mut doc, &missions);
    Ok((doc, missions))
}

/// `--k` if given (checked), else the mission file's `k`.
pub fn resolve_k(k: Option<usize>, scenario: &Scenario) -> Result<usize, InputError> {
    match k {
        Some(k) if k == 0 || k > MAX_K => Err(InputError(format!("--k must be within 1..={MAX_K}, got {k}"))),
        Some(k) => Ok(k),
        None => Ok(scenario.k),
    }
}

/// Write `text` to `path`, creating its directory.
pub fn write_file(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// What the mission builder needs of each UAV's final path; `homes` gives a live home
/// (HOME_POSITION) per UAV id where one is known.
pub fn mission_inputs<'a>(
    scenario: &'a Scenario,
    plan: &'a FlyablePlan,
    homes: &[(String, Geodetic)],
) -> Vec<MissionInput<'a>> {
    scenario
        .uavs
        .iter()
        .zip(&plan.rendezvous.uavs)
        .map(|(u, r)| MissionInput {
            id: &u.id,
            path: crate::geometry::Path::new(r.final_path.segments.clone()),
            airspeed_mps: r.airspeed_mps,
            min_airspeed_mps: u.aircraft.min_airspeed_mps,
            max_load_factor: u.aircraft.max_load_factor,
            acceptance_radius_m: u.aircraft.acceptance_radius_m,
            home: homes.iter().find(|(id, _)| *id == u.id).map(|(_, h)| *h),
            start_waypoint: false,
            aircraft: u.aircraft,
        })
        .collect()
}

/// Put the missions into the JSON plan.
pub fn attach_missions(doc: &mut PlanDoc, missions: &[UavMission]) {
    for (u, m) in doc.uavs.iter_mut().zip(missions) {
        u.mission_items = m.items.clone();
        u.mission_airspeed_mps = Some(m.airspeed_mps);
        u.mission_length_m = Some(m.polyline_length_m);
    }
    doc.mission_arrival_time_s = missions.first().map(|m| m.arrival_time_s);
}

/// Per UAV: items, polyline length, commanded speed and planned arrival.
pub fn mission_report(scenario: &Scenario, missions: &[UavMission]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "\nmissions (waypoint polylines as the autopilots fly them)");
    let _ =
        writeln!(out, "  {:<10} {:>6} {:>13} {:>10} {:>11}", "UAV", "items", "polyline (m)", "speed m/s", "arrive (s)");
    for (u, m) in scenario.uavs.iter().zip(missions) {
        let _ = writeln!(
            out,
            "  {:<10} {:>6} {:>13.2} {:>10.4} {:>11.3}",
            u.id,
            m.items.len(),
            m.polyline_length_m,
            m.airspeed_mps,
            m.arrival_time_s
        );
    }
    out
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
        "mission {}: {} UAVs, {} obstacles; {} Voronoi sites ({} on obstacle surfaces); waypoint graph {} nodes, {} edges ({} Voronoi edges blocked by obstacles)",
        scenario.name,
        scenario.uavs.len(),
        scenario.obstacles.len(),
        g.stats.sites,
        g.stats.surface_sites,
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
        "\ntimings: graph {:.2} ms (Delaunay {:.2} ms, of which Qhull {:.2} ms), k-best {:.2} ms, shortcut {:.2} ms",
        t.graph_ms, t.delaunay_ms, t.qhull_ms, t.kbest_ms, t.shortcut_ms
    );
    out
}

/// The envelope UAV `id` was planned in (the planning scenario's, with its true airspeed).
fn envelope_doc(planning: &Scenario, id: &str, airspeed_mps: f64) -> crate::planfile::EnvelopeDoc {
    use crate::plan::flyable::envelope::{SlopeLimits, flat_turn_radius, is_flat};
    let a = planning.uav(id).map(|u| u.aircraft).unwrap_or_default();
    let flat = is_flat(&a);
    let slopes = SlopeLimits::at_airspeed(&a, airspeed_mps);
    crate::planfile::EnvelopeDoc {
        guidance: a.guidance,
        turn_radius_m: if flat { flat_turn_radius(&a, airspeed_mps).ok() } else { None },
        climb_gradient: flat.then_some(slopes.climb),
        sink_gradient: flat.then_some(slopes.sink),
        tas_factor: a.tas_factor,
    }
}

pub fn plan_doc(scenario: &Scenario, full: &FlyablePlan) -> PlanDoc {
    let derated = &full.planned;
    let plan = &full.waypoints;
    let rv = &full.rendezvous;
    let uavs = scenario
        .uavs
        .iter()
        .zip(&plan.uavs)
        .zip(&rv.uavs)
        .map(|((u, paths), r)| UavPlan {
            id: u.id.clone(),
            sysid: u.sysid.0,
            candidates: paths
                .candidates
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let smoothed = r.smoothed.get(i);
                    let ok = smoothed.and_then(|s| s.as_ref().ok());
                    let short = paths.shortcuts.get(i).unwrap_or(p);
                    CandidateDoc {
                        rank: i + 1,
                        waypoints: plan.waypoints(short),
                        nodes: p.nodes.iter().map(|&n| n as usize).collect(),
                        polyline_length_m: p.length,
                        shortcut_waypoints: plan.waypoints(short),
                        shortcut_length_m: Some(short.length),
                        overlap: paths.overlaps.get(i).copied(),
                        smoothed_length_m: ok.map(|s| s.length),
                        rejected: smoothed.and_then(|s| s.as_ref().err()).map(|e| e.to_string()),
                        transitions: ok.map(transition_docs).unwrap_or_default(),
                        segments: ok.map(|s| s.segments.clone()).unwrap_or_default(),
                    }
                })
                .collect(),
            chosen_rank: Some(r.chosen_rank),
            initial_length_m: Some(r.initial_length_m),
            final_length_m: Some(r.final_length_m()),
            airspeed_mps: Some(r.airspeed_mps),
            segments: r.final_path.segments.clone(),
            transitions: transition_docs(&r.final_path),
            bumps: r
                .final_path
                .bumps
                .iter()
                .map(|b| BumpDoc {
                    segment: b.segment,
                    alpha_rad: b.alpha,
                    extra_loops: b.extra_loops,
                    radius_m: b.radius,
                })
                .collect(),
            mission_items: Vec::new(),
            mission_airspeed_mps: None,
            mission_length_m: None,
            limits: crate::flight::limits::from_file(&u.aircraft),
            envelope: Some(envelope_doc(derated, &u.id, r.airspeed_mps)),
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
        reference_length_m: Some(rv.reference_length_m),
        arrival_time_s: Some(rv.arrival_time_s),
        rendezvous_mode: Some(rv.mode),
        other_mode_arrival_time_s: rv.other_mode_arrival_time_s,
        mission_arrival_time_s: None,
        reference_raised: rv
            .raised
            .as_ref()
            .map(|r| format!("raised from {:.3} s to {:.3} s: {}", r.from_time_s, r.to_time_s, r.reason)),
        timings_ms: [
            ("graph".to_string(), t.graph_ms),
            ("delaunay".to_string(), t.delaunay_ms),
            ("qhull".to_string(), t.qhull_ms),
            ("kbest".to_string(), t.kbest_ms),
            ("shortcut".to_string(), t.shortcut_ms),
            ("smooth_rendezvous".to_string(), full.rendezvous_ms),
        ]
        .into_iter()
        .collect(),
        graph: Some(plan.graph.stats.clone()),
    }
}

/// The JSON record of every turn of `path` (collinear corners, which fly straight on,
/// are left out).
pub fn transition_docs(path: &SmoothedPath) -> Vec<TransitionDoc> {
    path.turns
        .iter()
        .filter(|t| t.kind() != TransitionKind::Straight)
        .map(|t| TransitionDoc {
            kind: t.kind(),
            waypoint: t.waypoint,
            gamma: t.gamma(),
            extra_loops: t.transition.extra_loops,
            radius_m: t.transition.radius,
            plane_inclination_deg: t.inclination.to_degrees(),
        })
        .collect()
}

fn mode_name(m: RendezvousMode) -> &'static str {
    match m {
        RendezvousMode::EqualLength => "equal_length",
        RendezvousMode::CommonTime => "common_time",
    }
}

/// Smoothed lengths (the paper's Table 5), the corners of each chosen path, and the
/// rendezvous (Table 6) with the arrival time.
pub fn rendezvous_report(scenario: &Scenario, plan: &FlyablePlan) -> String {
    let rv: &RendezvousPlan = &plan.rendezvous;
    let mut out = String::new();
    let k = rv.uavs.iter().map(|u| u.smoothed.len()).max().unwrap_or(0);
    let _ = writeln!(out, "\nsmoothed path lengths (m)");
    let mut head = format!("  {:<10}", "UAV");
    for i in 1..=k {
        let _ = write!(head, " {:>10}", ordinal(i));
    }
    let _ = writeln!(out, "{head}");
    for u in &rv.uavs {
        let mut line = format!("  {:<10}", u.id);
        for s in &u.smoothed {
            match s {
                Ok(p) => {
                    let _ = write!(line, " {:>10.2}", p.length);
                }
                Err(_) => {
                    let _ = write!(line, " {:>10}", "rejected");
                }
            }
        }
        let _ = writeln!(out, "{line}");
        for (i, s) in u.smoothed.iter().enumerate() {
            if let Err(e) = s {
                let _ = writeln!(out, "    {} rejected: {e}", ordinal(i + 1));
            }
        }
    }
    for u in &rv.uavs {
        let _ = writeln!(
            out,
            "\n{}: {} path at {:.2} m/s, corners of the final path",
            u.id,
            ordinal(u.chosen_rank),
            u.airspeed_mps
        );
        for t in u.final_path.turns.iter().filter(|t| t.kind() != TransitionKind::Straight) {
            let _ = writeln!(
                out,
                "  waypoint {:>2}: {:<7} gamma {:.3}  extra loops {}  radius {:>8.2} m  plane {:>5.1} deg  ({})",
                t.waypoint,
                t.kind().name(),
                t.gamma(),
                t.transition.extra_loops,
                t.transition.radius,
                t.inclination.to_degrees(),
                t.case
            );
        }
        for b in &u.final_path.bumps {
            let _ = writeln!(
                out,
                "  segment  {:>2}: bump    alpha {:.4} rad  extra loops {}  radius {:>8.2} m",
                b.segment, b.alpha, b.extra_loops, b.radius
            );
        }
    }
    let _ = writeln!(out, "\nrendezvous ({}): reference length {:.2} m", mode_name(rv.mode), rv.reference_length_m);
    let _ = writeln!(
        out,
        "  {:<10} {:>6} {:>10} {:>12} {:>12} {:>11} {:>9} {:>10}",
        "UAV", "path", "speed m/s", "initial (m)", "final (m)", "error (m)", "error %", "arrive (s)"
    );
    let reference = rv.reference_length_m;
    for u in &rv.uavs {
        // Length error against this UAV's target length (the reference at equal speeds).
        let err = u.final_length_m() - rv.arrival_time_s * u.airspeed_mps;
        let _ = writeln!(
            out,
            "  {:<10} {:>6} {:>10.2} {:>12.2} {:>12.3} {:>11.2e} {:>9.5} {:>10.3}",
            u.id,
            ordinal(u.chosen_rank),
            u.airspeed_mps,
            u.initial_length_m,
            u.final_length_m(),
            err,
            100.0 * err / reference,
            u.arrival_time_s()
        );
    }
    let other = match rv.other_mode_arrival_time_s {
        Some(t) => format!("{t:.3} s"),
        None => "infeasible".to_string(),
    };
    let (eq, ct) = match rv.mode {
        RendezvousMode::EqualLength => (format!("{:.3} s", rv.arrival_time_s), other),
        RendezvousMode::CommonTime => (other, format!("{:.3} s", rv.arrival_time_s)),
    };
    let _ =
        writeln!(out, "common arrival after start: {:.3} s (equal_length {eq}, common_time {ct})", rv.arrival_time_s);
    if let Some(r) = &rv.raised {
        let _ = writeln!(out, "reference raised from {:.3} s to {:.3} s: {}", r.from_time_s, r.to_time_s, r.reason);
    }
    let _ = writeln!(out, "smoothing and rendezvous: {:.2} ms", plan.rendezvous_ms);
    let _ = scenario;
    out
}
