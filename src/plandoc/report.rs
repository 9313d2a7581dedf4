//! The plan as people read it on a terminal: the k-best tables (the paper's Tables 2-4),
//! smoothed lengths and corners (Table 5), the rendezvous (Table 6) and the missions.

use crate::mission::build::UavMission;
use crate::plan::flyable::transitions::TransitionKind;
use crate::plan::rendezvous::RendezvousPlan;
use crate::plan::{FlyablePlan, WaypointPlan};
use crate::scenario::{RendezvousMode, Scenario};
use std::fmt::Write as _;

/// Per UAV: items, polyline length, commanded speed and planned arrival; then the plan's one
/// common arrival with its lower bound (`lower_bound_s`, from the rendezvous).
pub fn mission_report(scenario: &Scenario, missions: &[UavMission], lower_bound_s: Option<f64>) -> String {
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
    if let Some(m) = missions.first() {
        let _ = match lower_bound_s.filter(|lb| *lb > 0.0) {
            Some(lb) => writeln!(
                out,
                "common arrival after start: {:.3} s (lower bound {lb:.3} s: every UAV's shortest flyable path at its maximum airspeed; ratio {:.4})",
                m.arrival_time_s,
                m.arrival_time_s / lb
            ),
            None => writeln!(out, "common arrival after start: {:.3} s", m.arrival_time_s),
        };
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
        "UAV", "path", "speed m/s", "initial (m)", "final (m)", "error (m)", "error %", "path (s)"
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
    let _ = writeln!(
        out,
        "path length over airspeed: {:.3} s (equal_length {eq}, common_time {ct}); the missions' flight model sets the arrival",
        rv.arrival_time_s
    );
    if let Some(r) = &rv.raised {
        let _ = writeln!(out, "reference raised from {:.3} s to {:.3} s: {}", r.from_time_s, r.to_time_s, r.reason);
    }
    let _ = writeln!(out, "smoothing and rendezvous: {:.2} ms", plan.rendezvous_ms);
    let _ = scenario;
    out
}
