//! Links as deployed (issue 19): `rendezvous fly` flies the paper mission with the three
//! SITL stubs over TCP (one `tcpin` link per aircraft, as a companion computer's TCP ports
//! are), over serial links (a pty pair per aircraft made by socat, as a telemetry radio's
//! port is) and through a MAVProxy router, not only straight over UDP (`tests/e2e_sitl.rs`).
//!
//! Needs the stubs' virtual environment (`sitl/.venv`, with MAVProxy in it) and socat
//! (`deploy/bootstrap.sh` installs them); without one the flight that needs it is skipped
//! with a message on the terminal (a failure under `CI=true`, where bootstrap installs it).

mod common;
use common::flight::{Flight, check};
use common::{FlyRun, Guard, Stubs, python, root};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SPEEDUP: &str = "10";
const FLIGHT_TIMEOUT: Duration = Duration::from_secs(150);
const UAVS: [&str; 3] = ["uav1", "uav2", "uav3"];

/// One flight: `fly` with `links`, then what stands between (`middle`, given `fly`'s
/// printed ports: a router), then the stubs each on their own GCS address (`gcs_for`);
/// checked as `e2e_sitl` checks a UDP flight (`common::flight::check`).
fn fly_and_check(
    links: &[String],
    listening: Option<&str>,
    middle: impl FnOnce(&[String]) -> Option<Guard>,
    gcs_for: impl Fn(usize, &[String]) -> String,
) {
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
    let router = middle(&ports);
    let mut flags: Vec<String> = Vec::new();
    for (i, id) in UAVS.iter().enumerate() {
        flags.extend(["--gcs-for".to_string(), format!("{id}={}", gcs_for(i, &ports))]);
    }
    flags.extend(["--speedup", SPEEDUP, "--log"].map(String::from));
    flags.push(log.display().to_string());
    let stubs = Stubs::spawn(&mission, flags);
    let status = gcs.wait(FLIGHT_TIMEOUT);
    let output = std::mem::take(&mut gcs.output);
    let status = status.unwrap_or_else(|| panic!("fly did not finish in {FLIGHT_TIMEOUT:?}:\n{output}"));
    drop(stubs);
    drop(router);
    let spread = check(&Flight::read(status, output, &plan_path, &report_path, &log), 1.0);
    println!("over {links:?}: arrival spread {spread:.3} s (sim)");
}

#[test]
fn paper_mission_flies_over_tcp_links() {
    let links = vec!["tcpin:127.0.0.1:0".to_string(); UAVS.len()];
    let tcp = |i: usize, ports: &[String]| format!("tcp:127.0.0.1:{}", ports[i]);
    fly_and_check(&links, Some("listening on tcpin:127.0.0.1:"), |_| None, tcp);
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
    fly_and_check(&links, None, |_| None, |i, _| format!("serial:{}:57600", ends[i].1.display()));
}

/// Through a MAVLink router that other ground programs share, as in the field: MAVProxy
/// (from PyPI, in the stubs' virtual environment) with one `udpin` master per aircraft and
/// `fly`'s `udpin` port as its output. MAVProxy is itself a GCS on the same link (system
/// 254 here): it sends its own heartbeats and asks the aircraft for their missions and
/// parameters, which `fly` must not take for its own.
///
/// Flown alone (`deploy/test.sh` runs it with `--ignored` after the others): MAVProxy, a
/// Python GCS relaying every frame, once delayed the items past the stub's upload timeout
/// (8 s of its clock, 0.8 s of wall time at 10x) beside two other flights on 2 cores.
#[test]
#[ignore = "flown alone: deploy/test.sh runs it with --ignored after the other tests"]
fn paper_mission_flies_through_a_mavproxy_router() {
    let mavproxy = root().join("sitl/.venv/bin/mavproxy.py");
    if !mavproxy.exists() {
        common::skip(
            "paper_mission_flies_through_a_mavproxy_router",
            &format!("{} is missing (deploy/bootstrap.sh installs MAVProxy from PyPI)", mavproxy.display()),
            true,
        );
        return;
    }
    let state = tempfile::tempdir().unwrap();
    // MAVProxy binds its masters itself: ports the OS just gave out, released for it (the
    // only ports of the suite not held from bind to use).
    let free: Vec<u16> = (0..UAVS.len())
        .map(|_| std::net::UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect::<Vec<_>>()
        .iter()
        .map(|s| s.local_addr().unwrap().port())
        .collect();
    let router = |ports: &[String]| {
        let mut cmd = Command::new(python());
        cmd.arg(&mavproxy);
        for p in &free {
            cmd.arg(format!("--master=udpin:127.0.0.1:{p}"));
        }
        cmd.arg(format!("--out=udpout:127.0.0.1:{}", ports[0]))
            .args(["--source-system=254", "--daemon", "--non-interactive"])
            .arg(format!("--state-basedir={}", state.path().display()))
            .current_dir(state.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        Some(Guard(cmd.spawn().expect("mavproxy.py runs")))
    };
    let links = vec!["udpin:127.0.0.1:0".to_string()];
    fly_and_check(&links, Some("listening on udpin:127.0.0.1:"), router, |i, _| format!("udp:127.0.0.1:{}", free[i]));
}
