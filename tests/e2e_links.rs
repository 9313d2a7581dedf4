//! Links as deployed (issue 19): `rendezvous fly` flies the paper mission with the three
//! SITL stubs over TCP (one `tcpin` link per aircraft, as MAVProxy's or a companion
//! computer's TCP ports are) and over serial links (a pty pair per aircraft made by socat,
//! as a telemetry radio's port is), not only over UDP (`tests/e2e_sitl.rs`).
//!
//! Needs the stubs' virtual environment (`sitl/.venv`) and, for the serial flight, socat
//! (`deploy/bootstrap.sh` installs both); without socat the serial flight is skipped with a
//! message on the terminal.

mod common;
use common::{FlyRun, Guard, python, root};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SPEEDUP: &str = "10";
const FLIGHT_TIMEOUT: Duration = Duration::from_secs(150);
const UAVS: [&str; 3] = ["uav1", "uav2", "uav3"];

/// One flight: `fly` with `links`, the stubs each on their own GCS address (`gcs_for`,
/// given `fly`'s printed ports); checked as `e2e_sitl` checks a UDP flight.
fn fly_and_check(links: &[String], listening: Option<&str>, gcs_for: impl Fn(usize, &[String]) -> String) {
    let dir = tempfile::tempdir().unwrap();
    let (plan_path, report_path, log) =
        (dir.path().join("plan.json"), dir.path().join("report.json"), dir.path().join("sitl.jsonl"));
    let mission = root().join("missions/paper-3uav.toml");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("fly").arg(&mission);
    for l in links {
        cmd.args(["--link", l]);
    }
    cmd.args(["--wait", "30"]).arg("--json").arg(&plan_path).arg("--report").arg(&report_path);
    let (mut gcs, ports) = match listening {
        Some(prefix) => FlyRun::start_listening(cmd, Duration::from_secs(20), prefix, links.len()),
        None => FlyRun::start_listening(cmd, Duration::from_secs(20), "", 0),
    };
    let mut stubs = Command::new(python());
    stubs.arg(root().join("sitl/launch.py")).arg(&mission);
    for (i, id) in UAVS.iter().enumerate() {
        stubs.args(["--gcs-for", &format!("{id}={}", gcs_for(i, &ports))]);
    }
    let stubs = stubs
        .args(["--speedup", SPEEDUP, "--log"])
        .arg(&log)
        .args(["--", "--armed"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stubs = Guard(stubs);
    let status = gcs.wait(FLIGHT_TIMEOUT);
    let output = std::mem::take(&mut gcs.output);
    let status = status.unwrap_or_else(|| panic!("fly did not finish in {FLIGHT_TIMEOUT:?}:\n{output}"));
    drop(stubs);
    assert!(status.success(), "fly failed over {links:?}:\n{output}");
    let read_json = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}\n{output}", p.display())))
            .unwrap()
    };
    let (plan, report) = (read_json(&plan_path), read_json(&report_path));
    let events: Vec<serde_json::Value> =
        std::fs::read_to_string(&log).unwrap().lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let mut arrivals = Vec::new();
    for u in plan["uavs"].as_array().unwrap() {
        let id = u["id"].as_str().unwrap();
        let items = u["mission_items"].as_array().unwrap();
        let target_seq = items.len() as u64 - 2;
        let reached = events
            .iter()
            .find(|e| e["event"] == "item_reached" && e["uav"] == id && e["seq"].as_u64() == Some(target_seq))
            .unwrap_or_else(|| panic!("{id}: no MISSION_ITEM_REACHED for the target item {target_seq}\n{output}"));
        arrivals.push(reached["sim_time_s"].as_f64().unwrap());
        let r = report["uavs"].as_array().unwrap().iter().find(|r| r["id"] == id).unwrap();
        assert_eq!(r["upload"]["items"].as_u64(), Some(items.len() as u64), "{id}: upload report");
        assert!(r["arrival_s"].is_number(), "{id}: fly saw no arrival\n{output}");
    }
    let spread = arrivals.iter().cloned().fold(f64::MIN, f64::max) - arrivals.iter().cloned().fold(f64::MAX, f64::min);
    println!("over {links:?}: arrival spread {spread:.3} s (sim)");
    assert!(spread < 1.0, "arrival spread {spread:.3} s over {links:?}: {arrivals:?}\n{output}");
}

#[test]
fn paper_mission_flies_over_tcp_links() {
    let links = vec!["tcpin:127.0.0.1:0".to_string(); UAVS.len()];
    fly_and_check(&links, Some("listening on tcpin:127.0.0.1:"), |i, ports| format!("tcp:127.0.0.1:{}", ports[i]));
}

/// A socat pty pair (`gcs`, `aircraft` symlinks); socat is stopped on drop.
struct PtyPair {
    _socat: Guard,
}

impl PtyPair {
    fn make(gcs: &Path, aircraft: &Path) -> PtyPair {
        let child = Command::new("socat")
            .arg(format!("pty,raw,echo=0,link={}", gcs.display()))
            .arg(format!("pty,raw,echo=0,link={}", aircraft.display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("socat runs");
        let pair = PtyPair { _socat: Guard(child) };
        // socat makes the links once both ptys are open: wait for them (no timing race:
        // polled until they exist).
        let deadline = Instant::now() + Duration::from_secs(10);
        while !(gcs.exists() && aircraft.exists()) {
            assert!(Instant::now() < deadline, "socat made no pty pair at {}", gcs.display());
            std::thread::sleep(Duration::from_millis(20));
        }
        pair
    }
}

#[test]
fn paper_mission_flies_over_serial_links() {
    if Command::new("socat").arg("-V").stdout(Stdio::null()).stderr(Stdio::null()).status().is_err() {
        common::skip(
            "paper_mission_flies_over_serial_links",
            "socat is not installed (deploy/bootstrap.sh installs it; sudo apt-get install -y socat)",
            true,
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ends: Vec<_> = UAVS
        .iter()
        .map(|id| (dir.path().join(format!("{id}.gcs")), dir.path().join(format!("{id}.aircraft"))))
        .collect();
    let _pairs: Vec<PtyPair> = ends.iter().map(|(g, a)| PtyPair::make(g, a)).collect();
    let links: Vec<String> = ends.iter().map(|(g, _)| format!("serial:{}:57600", g.display())).collect();
    fly_and_check(&links, None, |i, _| format!("serial:{}:57600", ends[i].1.display()));
}
