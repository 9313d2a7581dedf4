//! End to end: `rendezvous fly` against the three pymavlink SITL stubs of the paper
//! mission, in simulated time, without and with 20% packet loss on every stub, with a
//! first plan that fails, made again with the aircraft held in LOITER, and with a pair
//! closer than the separation floor (one of them then held in LOITER).
//!
//! Needs the stubs' virtual environment (`sitl/.venv`, made by `deploy/bootstrap.sh`, which
//! the README's test command runs first).

mod common;
use common::flight::{Flight, check};
use common::{FlyRun, Guard, Stubs, python, root};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const SPEEDUP: &str = "10";
const FLIGHT_TIMEOUT: Duration = Duration::from_secs(150);

fn fly(stub_args: &[&str], fly_args: &[&str]) -> Flight {
    fly_mission(&root().join("missions/paper-3uav.toml"), stub_args, fly_args)
}

fn fly_mission(mission: &Path, stub_args: &[&str], fly_args: &[&str]) -> Flight {
    let dir = tempfile::tempdir().unwrap();
    let (plan_path, report_path, log) =
        (dir.path().join("plan.json"), dir.path().join("report.json"), dir.path().join("sitl.jsonl"));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("fly")
        .arg(mission)
        .args(["--link", "udpin:127.0.0.1:0", "--wait", "30"])
        .arg("--json")
        .arg(&plan_path)
        .arg("--report")
        .arg(&report_path)
        .args(fly_args);
    let mut gcs = FlyRun::start(cmd, Duration::from_secs(20));
    let port = gcs.port.clone();
    let (gcs_url, log_arg) = (format!("udp:127.0.0.1:{port}"), log.display().to_string());
    let flags = ["--gcs", &gcs_url, "--speedup", SPEEDUP, "--log", &log_arg];
    let stubs = Stubs::spawn(mission, flags.iter().chain(stub_args));
    let status = gcs.wait(FLIGHT_TIMEOUT);
    let output = std::mem::take(&mut gcs.output);
    let status = status.unwrap_or_else(|| panic!("fly did not finish in {FLIGHT_TIMEOUT:?}:\n{output}"));
    drop(stubs);
    Flight::read(status, output, &plan_path, &report_path, &log)
}

#[test]
fn paper_mission_flies_to_a_common_arrival_with_and_without_loss() {
    let clean = fly(&[], &[]);
    check(&clean, 1.0);
    // The measured separation (issue 20): each UAV arrives at its own point of the ring, so
    // the plan keeps them 60 m apart, and the flight at least 60% of that (the issue's
    // contract for a flight), every one within 30 m of its own point.
    let sep = &clean.report["separation"];
    let min = sep["min_m"].as_f64().unwrap();
    assert!(min >= 0.6 * 60.0, "{sep}\n{}", clean.fly_output);
    let planned = clean.plan["separation"]["min_m"].as_f64().unwrap();
    assert!(planned >= 60.0 && clean.plan["separation"]["separated"] == true, "{}", clean.plan["separation"]);
    assert!(clean.fly_output.contains("smallest separation measured:"), "{}", clean.fly_output);
    // On the ring's shared orbit after the arrival every aircraft flies one airspeed.
    let orbit: Vec<&str> =
        clean.fly_output.lines().filter(|l| l.contains(": on the ring's orbit at ") && !l.contains(" INFO ")).collect();
    assert_eq!(orbit.len(), 3, "{}", clean.fly_output);
    let speed = |l: &str| l.split(" at ").nth(1).and_then(|r| r.split(' ').next()).map(str::to_string);
    assert!(orbit.iter().all(|l| speed(l) == speed(orbit[0])), "{orbit:?}");
    println!("smallest separation: planned {planned:.1} m, measured {min:.1} m ({sep})");
    let lossy = fly(&["--drop", "0.2", "--seed", "7"], &[]);
    check(&lossy, 1.0);
    let retries: u64 = lossy.report["uavs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| {
            u["upload"]["upload"]["retries"].as_u64().unwrap_or(0)
                + u["upload"]["readback_retries"].as_u64().unwrap_or(0)
        })
        .sum();
    assert!(retries > 0, "20% loss should have cost some retransmissions:\n{}", lossy.fly_output);
}

/// The in-flight hard floor (issue 20): the paper mission planned to one `point` (every
/// aircraft at the target at the one time) with `on_conflict = "loiter"`. As two of them
/// close below `min_separation_m` (20 m) near the target, `fly` says so and commands the
/// one with more of its path to go to LOITER where it is; the stubs show it in LOITER, it
/// does not arrive and is named with the other aircraft and the distance, `fly` exits 1,
/// and at least one aircraft still arrives.
#[test]
fn a_pair_below_the_separation_floor_puts_the_later_one_in_loiter() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("missions/paper-3uav.toml")).unwrap();
    assert!(text.contains("\n[target]\n"), "the paper mission has a [target] table");
    let variant = dir.path().join("paper-3uav-point-loiter.toml");
    let keys = "[target]\narrival = \"point\"\non_conflict = \"loiter\"\nmin_separation_m = 20\n";
    std::fs::write(&variant, text.replacen("\n[target]\n", &format!("\n{keys}"), 1)).unwrap();
    let f = fly_mission(&variant, &[], &[]);
    let out = &f.fly_output;
    assert_eq!(f.fly_status.code(), Some(1), "{out}");
    let told: Vec<&str> = out.lines().filter(|l| l.contains("below min_separation_m 20 m")).collect();
    assert!(!told.is_empty(), "the floor is told:\n{out}");
    let held: Vec<String> = f.report["uavs"]
        .as_array()
        .expect("the report is written")
        .iter()
        .filter(|u| u["arrival_s"].is_null())
        .map(|u| u["id"].as_str().unwrap().to_string())
        .collect();
    assert!(!held.is_empty() && held.len() < 3, "some held, some arrived: {held:?}\n{out}");
    let err = out.lines().find(|l| l.starts_with("error:")).unwrap_or_else(|| panic!("{out}"));
    println!("{}\n{err}", told.join("\n"));
    for id in &held {
        assert!(
            told.iter().any(|l| l.contains(&format!("{id} commanded to LOITER (on_conflict = \"loiter\")"))),
            "{id} commanded:\n{out}"
        );
        assert!(err.contains(&format!("{id} (sysid")) && err.contains("held in LOITER after coming"), "{err}");
        let modes: Vec<&str> = f
            .events
            .iter()
            .filter(|e| e["event"] == "mode" && e["uav"] == id.as_str())
            .filter_map(|e| e["mode"].as_str())
            .collect();
        assert_eq!(modes.last(), Some(&"LOITER"), "{id} ends in LOITER: {modes:?}\n{out}");
        assert!(out.contains(&format!("{id}: in LOITER (acknowledged and shown)")), "{out}");
    }
}

/// An aircraft more than `late_after` (60 s) behind the common time is given up on when its
/// own clock says so; `fly` exits 1 naming it, and the plan and the others' arrivals are
/// still written.
#[test]
fn an_aircraft_far_too_late_is_named_and_the_report_kept() {
    let f = fly(&[], &["--no-control", "--start-delay", "uav1=75"]);
    assert_eq!(f.fly_status.code(), Some(1), "{}", f.fly_output);
    let err = f.fly_output.lines().find(|l| l.starts_with("error:")).unwrap_or_else(|| panic!("{}", f.fly_output));
    assert!(err.contains("uav1 (sysid 1): not past the target 60 s (vehicle time) after the common time"), "{err}");
    assert!(!err.contains("uav2") && !err.contains("uav3"), "{err}");
    let uavs = f.report["uavs"].as_array().expect("the report is written");
    let get = |id: &str| uavs.iter().find(|u| u["id"] == id).unwrap();
    assert!(get("uav1")["arrival_s"].is_null());
    for id in ["uav2", "uav3"] {
        assert!(get(id)["arrival_s"].is_number(), "{id} arrived: {}", f.fly_output);
    }
    // Started 75 s late (loitering meanwhile), it was still far out when given up.
    let closest = get("uav1")["closest_m"].as_f64().unwrap();
    assert!(closest > 150.0, "uav1 given up {closest:.0} m from the target\n{}", f.fly_output);
    assert!(f.plan["uavs"].as_array().is_some_and(|u| u.len() == 3), "the plan is written");
}

/// The numbers in `[x, y, z]` after `prefix` in `line`.
fn point_after(line: &str, prefix: &str) -> Option<[f64; 3]> {
    let rest = &line[line.find(prefix)? + prefix.len()..];
    let inner = rest.strip_prefix('[')?.split(']').next()?;
    let v: Vec<f64> = inner.split(',').map(|x| x.trim().parse().ok()).collect::<Option<_>>()?;
    v.try_into().ok()
}

/// `fly` holds every aircraft in LOITER before it plans. The first plan fails (the test aid
/// counts it as failed); the second, a third of a loiter turn later, is made from where the
/// aircraft really are on their circles, and they fly it to a common arrival. The stubs'
/// own log shows them in LOITER from before the first plan until the start, entered well
/// inside the mission bounds (with room for the circle), and each reaching its start
/// waypoint where the second try predicted it.
#[test]
fn a_failed_first_plan_is_made_again_with_the_aircraft_loitering_inside_the_bounds() {
    let f = fly(&[], &["--fail-first-plans", "1"]);
    check(&f, 1.0);
    let out = &f.fly_output;
    let line =
        |prefix: &str| out.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("no {prefix:?}:\n{out}"));
    assert!(line("try 1 of 3 failed: test aid --fail-first-plans").contains("the aircraft keep loitering; try 2 in"));
    let try2 = line("try 2 of 3: planning from ");
    assert!(!out.contains("try 3 of 3"), "{out}");
    let bounds = rendezvous::scenario::Scenario::load(&root().join("missions/paper-3uav.toml")).unwrap().bounds;
    for u in f.plan["uavs"].as_array().unwrap() {
        let id = u["id"].as_str().unwrap();
        let modes: Vec<(&str, f64, [f64; 3])> = f
            .events
            .iter()
            .filter(|e| e["event"] == "mode" && e["uav"] == id)
            .map(|e| {
                let p: Vec<f64> = e["enu"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                (e["mode"].as_str().unwrap(), e["sim_time_s"].as_f64().unwrap(), [p[0], p[1], p[2]])
            })
            .collect();
        let names: Vec<&str> = modes.iter().map(|m| m.0).collect();
        assert_eq!(names, ["LOITER", "AUTO"], "{id}: held in LOITER until the start\n{out}");
        // Entered with room for its circle (WP_LOITER_RAD 80 m flown at about 104 m, and the
        // overshoot of the entry: 140 m) inside the box.
        let entry = modes[0].2;
        for (i, k) in [(0, 'x'), (1, 'y')] {
            assert!(
                entry[i] - 140.0 >= bounds.min[i] && entry[i] + 140.0 <= bounds.max[i],
                "{id}: LOITER entered at {k} = {:.0}, too close to the box\n{out}",
                entry[i]
            );
        }
        // Where the second try said it would start: its first NAV item, the start waypoint.
        let predicted = point_after(try2, &format!("{id} at ")).unwrap_or_else(|| panic!("{id} in {try2:?}"));
        let first_nav = u["mission_items"].as_array().unwrap().iter().skip(1).find(|it| it["command"] == 16).unwrap();
        let seq = first_nav["seq"].as_u64().unwrap();
        let reached = f
            .events
            .iter()
            .find(|e| e["event"] == "item_reached" && e["uav"] == id && e["seq"].as_u64() == Some(seq))
            .unwrap_or_else(|| panic!("{id}: start waypoint {seq} not reached\n{out}"));
        let at: Vec<f64> = reached["enu"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let off = (at[0] - predicted[0]).hypot(at[1] - predicted[1]);
        assert!(off < 40.0, "{id}: reached its start waypoint {off:.0} m from where try 2 predicted it\n{out}");
    }
}

/// All or nothing (issue 19): uav2 refuses AUTO at the start while uav1 and uav3 switch to
/// it and fly off on the new mission. `fly` then commands every aircraft `--on-abort`
/// (RTL by default), each confirmed by its ACK and its mode; exits 1 naming who failed
/// and who is in which mode; the plan and the report are written. The stubs' own log shows
/// every aircraft in RTL at the end, the two that had started after their AUTO, and
/// uav2 never in AUTO.
#[test]
fn a_start_that_fails_for_one_aircraft_puts_every_aircraft_in_rtl() {
    let f = fly(&["--args-for", "uav2=--refuse-mode AUTO"], &[]);
    assert_eq!(f.fly_status.code(), Some(1), "{}", f.fly_output);
    let err = f.fly_output.lines().find(|l| l.starts_with("error:")).unwrap_or_else(|| panic!("{}", f.fly_output));
    assert!(err.contains("start failed") && err.contains("uav2 (sysid 2)"), "{err}");
    assert!(err.contains("every UAV commanded RTL: uav1, uav2, uav3 in RTL (acknowledged and shown)"), "{err}");
    for id in ["uav1", "uav2", "uav3"] {
        let modes: Vec<&str> = f
            .events
            .iter()
            .filter(|e| e["event"] == "mode" && e["uav"] == id)
            .map(|e| e["mode"].as_str().unwrap())
            .collect();
        assert_eq!(modes.last(), Some(&"RTL"), "{id} ends in RTL: {modes:?}\n{}", f.fly_output);
        let started = modes.contains(&"AUTO");
        assert_eq!(started, id != "uav2", "{id}: AUTO {started} in {modes:?}\n{}", f.fly_output);
    }
    assert!(f.events.iter().any(|e| e["event"] == "mode_refused" && e["uav"] == "uav2"), "uav2 refused AUTO");
    let uavs = f.report["uavs"].as_array().expect("the report is written");
    assert!(uavs.iter().all(|u| u["arrival_s"].is_null() && u["upload"]["items"].is_number()), "{uavs:?}");
    assert!(f.plan["uavs"].as_array().is_some_and(|u| u.len() == 3), "the plan is written");
}

/// When the spoofer of [`fly_with_spoofer`] appears.
#[derive(Clone, Copy, PartialEq)]
enum When {
    /// Before the aircraft: it is heard first for uav2's system id.
    BeforeTheWait,
    /// Once `fly` has heard the three aircraft: while it waits for them to be ready, reads
    /// their limits, holds them or plans (whichever it is at then).
    DuringTheWait,
    /// Once `fly` has printed that it is uploading: uav2's link is slowed (150 ms each way,
    /// the stub's `--delay`) so that its upload is under way for seconds.
    DuringTheUpload,
    /// Once `fly` has printed the three verified uploads, before the start.
    AtTheStart,
    /// Once `fly` has printed that every aircraft started.
    InFlight,
}

struct Spoofed {
    status: std::process::ExitStatus,
    out: String,
    events: Vec<serde_json::Value>,
    /// The types of the messages the spoofer was sent.
    sent: Vec<String>,
    plan: Option<serde_json::Value>,
    report: Option<serde_json::Value>,
}

impl Spoofed {
    /// `fly`'s error line, asserting it exited 1.
    fn error(&self) -> &str {
        let out = &self.out;
        assert_eq!(self.status.code(), Some(1), "{out}");
        out.lines().find(|l| l.starts_with("error:")).unwrap_or_else(|| panic!("{out}"))
    }

    fn modes(&self, id: &str) -> Vec<&str> {
        self.events
            .iter()
            .filter(|e| e["event"] == "mode" && e["uav"] == id)
            .map(|e| e["mode"].as_str().unwrap())
            .collect()
    }
}

/// The paper mission flown with a second sender claiming uav2's system id
/// (`sitl/tools/spoofer.py`: HEARTBEATs from its own port, logging what it is sent),
/// appearing `when`.
fn fly_with_spoofer(when: When, wait_s: &str) -> Spoofed {
    let dir = tempfile::tempdir().unwrap();
    let (plan_path, report_path, log, spoof_log) = (
        dir.path().join("plan.json"),
        dir.path().join("report.json"),
        dir.path().join("sitl.jsonl"),
        dir.path().join("spoofer.jsonl"),
    );
    let mission = root().join("missions/paper-3uav.toml");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("fly")
        .arg(&mission)
        .args(["--link", "udpin:127.0.0.1:0", "--wait", wait_s, "--lead", "8"])
        .arg("--json")
        .arg(&plan_path)
        .arg("--report")
        .arg(&report_path);
    let mut gcs = FlyRun::start(cmd, Duration::from_secs(20));
    let port = gcs.port.clone();
    let spoof = || {
        let child = Command::new(python())
            .arg(root().join("sitl/tools/spoofer.py"))
            .args(["--gcs", &format!("127.0.0.1:{port}"), "--sysid", "2", "--log"])
            .arg(&spoof_log)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let spoofer = Guard(child);
        // Heard first: wait until its log exists (it opens it before its first heartbeat).
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        while !spoof_log.exists() {
            assert!(std::time::Instant::now() < deadline, "the spoofer did not start");
            std::thread::sleep(Duration::from_millis(20));
        }
        spoofer
    };
    let mut spoofer = (when == When::BeforeTheWait).then(spoof);
    std::thread::sleep(Duration::from_millis(if spoofer.is_some() { 300 } else { 0 }));
    let (gcs_url, log_arg) = (format!("udp:127.0.0.1:{port}"), log.display().to_string());
    let slow: &[&str] = if when == When::DuringTheUpload { &["--args-for", "uav2=--delay 150"] } else { &[] };
    let flags = ["--gcs", &gcs_url, "--speedup", SPEEDUP, "--log", &log_arg];
    let stubs = Stubs::spawn(&mission, flags.iter().chain(slow));
    let trigger = match when {
        When::BeforeTheWait => None,
        When::DuringTheWait => Some(("3 UAVs heard", 1)),
        When::DuringTheUpload => Some(("; uploading", 1)),
        When::AtTheStart => Some(("items uploaded and verified", 3)),
        When::InFlight => Some(("all UAVs started", 1)),
    };
    if let Some((needle, n)) = trigger {
        assert!(gcs.wait_for_lines(needle, n, FLIGHT_TIMEOUT), "no {needle:?}:\n{}", gcs.output);
        spoofer = Some(spoof());
    }
    let status = gcs.wait(FLIGHT_TIMEOUT).unwrap_or_else(|| panic!("fly did not finish:\n{}", gcs.output));
    drop(spoofer);
    drop(stubs);
    let events = std::fs::read_to_string(&log).unwrap().lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let sent = std::fs::read_to_string(&spoof_log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["type"].as_str().map(str::to_string))
        .collect();
    let read = |p: &Path| std::fs::read_to_string(p).ok().and_then(|t| serde_json::from_str(&t).ok());
    Spoofed {
        status,
        out: std::mem::take(&mut gcs.output),
        events,
        sent,
        plan: read(&plan_path),
        report: read(&report_path),
    }
}

/// Every message the spoofer was sent is from the GCS's own traffic (its heartbeat and
/// requests to the system id), none of the mission protocol.
fn sent_no_mission(f: &Spoofed) {
    assert!(!f.sent.iter().any(|t| t.starts_with("MISSION_")), "the spoofer was sent {:?}\n{}", f.sent, f.out);
}

/// All or nothing with a spoofer (issue 19), at the start: it appears after the uploads.
/// uav2's start is refused (an identity conflict: nothing is sent to a contested id), so
/// every aircraft is commanded RTL: uav1 and uav3, which had started, end in RTL,
/// confirmed; uav2 never leaves its loiter (its RTL is refused too, named in the error).
#[test]
fn a_spoofer_at_the_start_leaves_no_aircraft_flying_the_mission_unattended() {
    let f = fly_with_spoofer(When::AtTheStart, "30");
    let (out, err) = (&f.out, f.error());
    assert!(err.contains("start failed") && err.contains("uav2 (sysid 2)"), "{err}");
    assert!(err.contains("every UAV commanded RTL: uav1, uav3 in RTL (acknowledged and shown); not: uav2"), "{err}");
    println!("{err}");
    for id in ["uav1", "uav3"] {
        let modes = f.modes(id);
        assert_eq!(modes.last(), Some(&"RTL"), "{id} ends in RTL: {modes:?}\n{out}");
        assert!(modes.contains(&"AUTO"), "{id} had started: {modes:?}\n{out}");
    }
    let modes = f.modes("uav2");
    assert_eq!(modes.last(), Some(&"LOITER"), "uav2 stays in its loiter: {modes:?}\n{out}");
    assert!(!modes.contains(&"AUTO"), "uav2 never started: {modes:?}\n{out}");
    sent_no_mission(&f);
    assert!(f.report.as_ref().is_some_and(|r| r["uavs"].as_array().is_some_and(|u| u.len() == 3)), "report");
    assert!(f.plan.as_ref().is_some_and(|p| p["uavs"].as_array().is_some_and(|u| u.len() == 3)), "plan");
}

/// Heard first for uav2's id, the spoofer holds it: the real uav2 is the rival, the id is
/// in conflict the whole wait, and `fly` gives up before it sends any aircraft anything
/// (no mode change, no upload), naming the conflict.
#[test]
fn a_spoofer_before_the_wait_gets_nothing_and_no_aircraft_is_commanded() {
    let f = fly_with_spoofer(When::BeforeTheWait, "10");
    let (out, err) = (&f.out, f.error());
    assert!(err.contains("not ready to plan") && err.contains("uav2 (sysid 2): identity conflict"), "{err}");
    println!("{err}");
    for id in ["uav1", "uav2", "uav3"] {
        assert!(f.modes(id).is_empty(), "{id} was commanded: {:?}\n{out}", f.modes(id));
        let uploads = f.events.iter().filter(|e| e["event"] == "mission_changed" && e["uav"] == id).count();
        assert!(uploads <= 1, "{id}: a mission was uploaded (only its boot mission expected)\n{out}");
    }
    sent_no_mission(&f);
}

/// No aircraft of `f` was ever put in AUTO (none started a mission).
fn none_started(f: &Spoofed) {
    for id in ["uav1", "uav2", "uav3"] {
        assert!(!f.modes(id).contains(&"AUTO"), "{id} was started: {:?}\n{}", f.modes(id), f.out);
    }
}

/// Appearing once the aircraft are heard, the spoofer makes uav2's id contested for the
/// rest of the flight: whichever stage `fly` is at then (the wait, the limits, the hold,
/// the planning), it gives up naming the conflict, with no aircraft started and nothing of
/// the mission protocol sent to the spoofer.
#[test]
fn a_spoofer_during_the_wait_stops_fly_before_any_start() {
    let f = fly_with_spoofer(When::DuringTheWait, "10");
    let err = f.error();
    assert!(err.contains("uav2") && err.contains("identity conflict"), "{err}\n{}", f.out);
    println!("{err}");
    none_started(&f);
    sent_no_mission(&f);
}

/// Appearing while uav2's upload is under way, the spoofer makes `fly` abandon that upload
/// (an exchange with a contested id stops at once): `fly` gives up naming uav2 and the
/// conflict, no aircraft is started (uav1 and uav3, whose uploads went through, stay in
/// their loiters), and no item went to the spoofer.
#[test]
fn a_spoofer_during_the_upload_stops_it_and_no_aircraft_is_started() {
    let f = fly_with_spoofer(When::DuringTheUpload, "30");
    let (out, err) = (&f.out, f.error());
    assert!(err.contains("uav2") && err.contains("identity conflict"), "{err}\n{out}");
    println!("{err}");
    // The upload was under way (an exchange running when the conflict began, not one refused
    // before it started).
    assert!(out.contains("system 2: exchange abandoned: identity conflict"), "{out}");
    none_started(&f);
    for id in ["uav1", "uav3"] {
        assert_eq!(f.modes(id).last(), Some(&"LOITER"), "{id} is held: {:?}\n{out}", f.modes(id));
    }
    sent_no_mission(&f);
}

/// In flight the spoofer changes nothing: the id is in conflict (commands to uav2 would be
/// refused) but its own frames never reach the flight; every aircraft arrives together.
#[test]
fn a_spoofer_in_flight_does_not_stop_the_rendezvous() {
    let f = fly_with_spoofer(When::InFlight, "30");
    let out = &f.out;
    assert!(f.status.success(), "{out}");
    assert!(out.contains("identity conflict"), "the conflict is seen and logged:\n{out}");
    let spread = f.report.as_ref().and_then(|r| r["spread_s"].as_f64()).unwrap_or_else(|| panic!("{out}"));
    println!("a spoofer in flight: spread {spread:.3} s");
    assert!(spread < 1.0, "spread {spread:.3} s\n{out}");
    sent_no_mission(&f);
}
