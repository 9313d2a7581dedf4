//! A `rendezvous fly` run against the SITL stubs as the flight tests read it back, and the
//! checks every such flight must pass (`tests/e2e_sitl.rs`, `tests/e2e_links.rs`).

use std::path::Path;

/// One `fly` run: its exit and output, the stubs' JSON-line events, its plan and report.
pub struct Flight {
    pub fly_status: std::process::ExitStatus,
    pub fly_output: String,
    pub events: Vec<serde_json::Value>,
    pub plan: serde_json::Value,
    pub report: serde_json::Value,
}

impl Flight {
    /// The flight `fly` ended with `status` and printed `output`: its plan and report (a
    /// panic with the output where one is missing) and the stubs' log.
    pub fn read(status: std::process::ExitStatus, output: String, plan: &Path, report: &Path, log: &Path) -> Flight {
        let read_json = |p: &Path| -> serde_json::Value {
            let text =
                std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e} (fly {status})\n{output}", p.display()));
            serde_json::from_str(&text).unwrap()
        };
        let events =
            std::fs::read_to_string(log).unwrap().lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
        Flight { fly_status: status, plan: read_json(plan), report: read_json(report), fly_output: output, events }
    }
}

/// The checks of the issue: every UAV arrives, the stubs' MISSION_ITEM_REACHED for the
/// target item spread under 1 s of simulated time, and what was uploaded read back equal
/// (fly verifies every upload by reading it back; here the stubs' own count agrees).
pub fn check(f: &Flight, max_spread_s: f64) -> f64 {
    assert!(f.fly_status.success(), "fly failed:\n{}", f.fly_output);
    let mut arrivals = Vec::new();
    for u in f.plan["uavs"].as_array().unwrap() {
        let id = u["id"].as_str().unwrap();
        let items = u["mission_items"].as_array().unwrap();
        let target_seq = items.len() as u64 - 2;
        let reached = f
            .events
            .iter()
            .find(|e| e["event"] == "item_reached" && e["uav"] == id && e["seq"].as_u64() == Some(target_seq))
            .unwrap_or_else(|| {
                panic!("{id}: no MISSION_ITEM_REACHED for the target item {target_seq}\n{}", f.fly_output)
            });
        arrivals.push((id.to_string(), reached["sim_time_s"].as_f64().unwrap()));
        let count = f
            .events
            .iter()
            .filter(|e| e["event"] == "mission_changed" && e["uav"] == id)
            .filter_map(|e| e["count"].as_u64())
            .next_back();
        assert_eq!(count, Some(items.len() as u64), "{id}: the stub holds a different mission");
        let r = f.report["uavs"].as_array().unwrap().iter().find(|r| r["id"] == id).unwrap();
        assert_eq!(r["upload"]["items"].as_u64(), Some(items.len() as u64), "{id}: upload report");
        assert!(r["arrival_s"].is_number(), "{id}: fly saw no arrival");
        // Every aircraft reaches its own arrival point (issue 20: within 30 m).
        let closest = r["closest_m"].as_f64().unwrap_or(f64::INFINITY);
        assert!(closest <= 30.0, "{id}: closest approach to its arrival point {closest:.1} m\n{}", f.fly_output);
    }
    let times: Vec<f64> = arrivals.iter().map(|a| a.1).collect();
    let spread = times.iter().cloned().fold(f64::MIN, f64::max) - times.iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        spread < max_spread_s,
        "arrival spread {spread:.3} s (sim) over {max_spread_s}: {arrivals:?}\n{}",
        f.fly_output
    );
    spread
}
