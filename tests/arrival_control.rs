//! Closed-loop arrival-time control (issue 11), end to end: `rendezvous fly` flies the paper
//! mission with the pymavlink SITL stubs (their default ArduPlane guidance), each case with
//! and without control (`--no-control`), same stub seeds:
//!
//! * (a) 6 m/s steady wind from the north, from the east and from the south-west;
//! * (b) uav1 started 4 s late (`--start-delay uav1=4`);
//! * (c) wind from the north and uav1 4 s late, with 20% packet loss on every stub;
//! * (d) uav1 started 65 s late (loitering meanwhile), so that it cannot make the common
//!   time at its maximum airspeed: with the default `on_infeasible = "move_time"` it is reported (by name and by how
//!   much) within the first quarter of the flight, the common time moves later, and all
//!   still arrive together.
//!
//! With control every spread is under 1 s; without control `fly` still exits 0 (every
//! aircraft arrives) and the spread is larger than the controlled one of the same case (control
//! made the difference); both are printed, with the speed commands sent, in a final table. Flights of different
//! cases run concurrently (each `fly` binds its own port, the stubs use ephemeral ports).
//!
//! Needs the stubs' virtual environment (`sitl/.venv`, made by `deploy/bootstrap.sh`).

mod common;
use common::{FlyRun, Guard, python, root};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// As `tests/e2e_sitl.rs`: simulated seconds per wall second.
const SPEEDUP: &str = "10";
const FLIGHT_TIMEOUT: Duration = Duration::from_secs(240);
/// After `fly` gave up on a late aircraft, wall time to wait for the stubs to report it at
/// the target (simulated: times the speed-up).
const STUB_GRACE: Duration = Duration::from_secs(30);
/// Flights at once (three stubs each); `ARRIVAL_CONCURRENCY` overrides.
const CONCURRENCY: usize = 3;
const MAX_SPREAD_S: f64 = 1.0;
/// 6 m/s, the direction it blows to (east, north): the stubs' `--wind-east/--wind-north`.
const FROM_NORTH: (f64, f64) = (0.0, -6.0);
const FROM_EAST: (f64, f64) = (-6.0, 0.0);
const FROM_SOUTH_WEST: (f64, f64) = (4.242_640_687, 4.242_640_687);
/// Open loop in 6 m/s of wind an aircraft arrives up to a minute or more after the common
/// time (49 s of spread with the wind from the east): `fly` waits this long for it (vehicle
/// seconds past the common time; its default is 60).
const OPEN_LOOP_LATE_AFTER_S: &str = "300";
/// Stub fault seed (stub i gets SEED + i), the same with and without control.
const SEED: &str = "11";
/// Case (d): uav1's start command this late (vehicle seconds).
/// Held in LOITER meanwhile (`fly` holds every aircraft while it plans), it leaves its circle
/// from another point of it and reaches its start point over 65 s late: more than its
/// maximum airspeed makes up on this mission (55 s late was 3.5 s beyond it), so the common
/// time moves by some 15 s, far less than the others can wait at their minimum (about 70 s).
/// (Before the hold it flew on, away from its start point: 20 s of delay made it some 70 s
/// late.)
const INFEASIBLE_DELAY_S: f64 = 65.0;

/// One flight to make.
#[derive(Debug, Clone)]
struct Spec {
    case: &'static str,
    control: bool,
    wind: Option<(f64, f64)>,
    late: Option<f64>,
    drop: bool,
}

struct Flight {
    spec: Spec,
    ok: bool,
    output: String,
    /// Without a report when `fly` failed.
    report: Option<serde_json::Value>,
    /// Spread of the stubs' MISSION_ITEM_REACHED for the target item (shared simulated clock).
    stub_spread_s: Option<f64>,
    /// The stubs fell behind their simulated clock (CPU starved): the shared clock is off.
    lagged: bool,
    wall: Duration,
}

impl Flight {
    /// Spread of the arrivals `fly` measured (closest approach, on each vehicle's clock).
    fn spread(&self) -> Option<f64> {
        self.report.as_ref().and_then(|r| r["spread_s"].as_f64())
    }

    /// The spread of the table: the stubs' MISSION_ITEM_REACHED for the target on their
    /// shared simulated clock (as `tests/e2e_sitl.rs` checks it; it also exists when `fly`
    /// gave up on a late aircraft), `fly`'s own where a stub's clock fell behind.
    fn shown_spread(&self) -> Option<f64> {
        if self.lagged { self.spread().or(self.stub_spread_s) } else { self.stub_spread_s.or(self.spread()) }
    }

    fn commands(&self) -> (usize, u64) {
        let Some(r) = &self.report else { return (0, 0) };
        r["uavs"].as_array().unwrap().iter().fold((0, 0), |(a, f), u| {
            (
                a + u["commanded_airspeeds"].as_array().map_or(0, Vec::len),
                f + u["refused_commands"].as_u64().unwrap_or(0),
            )
        })
    }
}

fn fly(spec: Spec) -> Flight {
    let started = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (plan_path, report_path, log) =
        (dir.path().join("plan.json"), dir.path().join("report.json"), dir.path().join("sitl.jsonl"));
    let mut mission = root().join("missions/paper-3uav.toml");
    if spec.case.starts_with("d:") {
        // Case d needs a critical aircraft with speed in hand: the default time-optimal plan
        // flies the critical UAV at its maximum airspeed, so when it starts late only the
        // others can wait for it, down to their minimum airspeed, which cannot absorb its
        // delay. The paper's equal lengths (every UAV at cruise) keep the headroom this case
        // is about (moving the common time).
        let text = std::fs::read_to_string(&mission).unwrap();
        let variant = dir.path().join("paper-3uav-equal-length.toml");
        std::fs::write(&variant, format!("rendezvous = \"equal_length\"\n{text}")).unwrap();
        mission = variant;
    }
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("fly")
        .arg(&mission)
        .args(["--link", "udpin:127.0.0.1:0", "--wait", "60"])
        .arg("--json")
        .arg(&plan_path)
        .arg("--report")
        .arg(&report_path);
    if !spec.control {
        cmd.args(["--no-control", "--late-after", OPEN_LOOP_LATE_AFTER_S]);
    }
    if let Some(d) = spec.late {
        cmd.arg("--start-delay").arg(format!("uav1={d}"));
    }
    let mut gcs = FlyRun::start(cmd, Duration::from_secs(30));
    let port = gcs.port.clone();
    let mut stubs = Command::new(python());
    stubs
        .arg(root().join("sitl/launch.py"))
        .arg(&mission)
        .args(["--gcs", &format!("udp:127.0.0.1:{port}"), "--speedup", SPEEDUP, "--log"])
        .arg(&log)
        .args(["--seed", SEED]);
    if spec.drop {
        stubs.args(["--drop", "0.2"]);
    }
    // Aircraft already flying (armed, in the air), as `fly` requires, with their default
    // guidance: ArduPlane's (L1, TECS, EAS2TAS).
    stubs.args(["--", "--armed"]);
    if let Some((e, n)) = spec.wind {
        stubs.arg("--wind-east").arg(e.to_string()).arg("--wind-north").arg(n.to_string());
    }
    let stubs = Guard(stubs.stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap());
    let status = gcs.wait(FLIGHT_TIMEOUT);
    let mut output = std::mem::take(&mut gcs.output);
    if status.is_none() {
        output.push_str(&format!("fly did not finish in {FLIGHT_TIMEOUT:?}\n"));
    }
    drop(gcs);
    let read_json =
        |p: &Path| -> Option<serde_json::Value> { serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok() };
    // Where `fly` gave up on an aircraft (it failed) the stubs fly their missions on, and
    // report the target when they get there.
    let arrivals = || -> (Vec<serde_json::Value>, Option<Vec<f64>>) {
        let events: Vec<serde_json::Value> = std::fs::read_to_string(&log)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        // Each stub's mission as last uploaded (`fly` writes no plan when it fails before
        // flying): the target is the item before the last.
        let ids: Vec<&str> = events.iter().filter(|e| e["event"] == "boot").filter_map(|e| e["uav"].as_str()).collect();
        let times = (!ids.is_empty())
            .then(|| {
                ids.iter()
                    .map(|id| {
                        let count = events
                            .iter()
                            .filter(|e| e["event"] == "mission_changed" && e["uav"] == *id)
                            .filter_map(|e| e["count"].as_u64())
                            .next_back()
                            .filter(|c| *c >= 3)?;
                        events.iter().find(|e| {
                            e["event"] == "item_reached" && e["uav"] == *id && e["seq"].as_u64() == Some(count - 2)
                        })?["sim_time_s"]
                            .as_f64()
                    })
                    .collect::<Option<Vec<f64>>>()
            })
            .flatten();
        (events, times)
    };
    let stub_deadline = Instant::now() + STUB_GRACE;
    let (events, times) = loop {
        let (events, times) = arrivals();
        if times.is_some() || !output.contains("all UAVs started") || Instant::now() >= stub_deadline {
            break (events, times);
        }
        std::thread::sleep(Duration::from_millis(250));
    };
    drop(stubs);
    let lagged = events.iter().any(|e| e["event"] == "lag");
    let stub_spread_s =
        times.map(|t| t.iter().cloned().fold(f64::MIN, f64::max) - t.iter().cloned().fold(f64::MAX, f64::min));
    Flight {
        ok: status.is_some_and(|s| s.success()),
        report: read_json(&report_path),
        spec,
        output,
        stub_spread_s,
        lagged,
        wall: started.elapsed(),
    }
}

/// Every spec, `workers` flights at a time, in the order given.
fn fly_all(specs: Vec<Spec>, workers: usize) -> Vec<Flight> {
    let n = specs.len();
    let queue = Mutex::new(specs.into_iter().enumerate().collect::<Vec<_>>());
    let done = Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| {
                loop {
                    let next = {
                        let mut q = queue.lock().unwrap();
                        if q.is_empty() { None } else { Some(q.remove(0)) }
                    };
                    let Some((i, spec)) = next else { break };
                    // `fly` itself plans again when nothing is flyable from where an
                    // aircraft happens to be (beside an obstacle): no retry here.
                    let f = fly(spec.clone());
                    eprintln!(
                        "flown: {} control {}: {} in {:.0} s wall, spread {}",
                        f.spec.case,
                        if f.spec.control { "on" } else { "off" },
                        if f.ok { "ok" } else { "FAILED" },
                        f.wall.as_secs_f64(),
                        fmt(f.shown_spread())
                    );
                    if !f.ok {
                        let tail: Vec<&str> = f.output.lines().filter(|l| !l.starts_with("uav")).collect();
                        eprintln!(
                            "  fly output (last lines):\n    {}",
                            tail[tail.len().saturating_sub(6)..].join("\n    ")
                        );
                    }
                    done.lock().unwrap().push((i, f));
                }
            });
        }
    });
    let mut v = done.into_inner().unwrap();
    v.sort_by_key(|x| x.0);
    v.into_iter().map(|x| x.1).collect()
}

fn fmt(x: Option<f64>) -> String {
    x.map_or("-".to_string(), |s| format!("{s:.3} s"))
}

#[test]
fn arrival_control_brings_every_case_under_a_second() {
    let t0 = Instant::now();
    let spec = |case, control, wind, late, drop| Spec { case, control, wind, late, drop };
    let mut specs = Vec::new();
    // The longest flight first, so the others fill in beside it.
    specs.push(spec("d: uav1 65 s late (move_time)", true, None, Some(INFEASIBLE_DELAY_S), false));
    for (case, wind, late, drop) in [
        ("a: wind 6 m/s from N", Some(FROM_NORTH), None, false),
        ("a: wind 6 m/s from E", Some(FROM_EAST), None, false),
        ("a: wind 6 m/s from SW", Some(FROM_SOUTH_WEST), None, false),
        ("b: uav1 4 s late", None, Some(4.0), false),
        ("c: N wind + late + 20% loss", Some(FROM_NORTH), Some(4.0), true),
    ] {
        for control in [true, false] {
            specs.push(spec(case, control, wind, late, drop));
        }
    }
    let workers = std::env::var("ARRIVAL_CONCURRENCY").ok().and_then(|s| s.parse().ok()).unwrap_or(CONCURRENCY);
    let flights = fly_all(specs, workers);
    let wall = t0.elapsed();

    // The table first, so that it is there whatever fails below.
    println!(
        "\narrival control, paper-3uav, SITL stubs at {SPEEDUP}x ({} flights in {:.0} s wall)",
        flights.len(),
        wall.as_secs_f64()
    );
    println!("  {:<30} {:>16} {:>16} {:>14}", "case", "spread, no ctl", "spread, ctl", "commands sent");
    let mut cases: Vec<&str> = flights.iter().map(|f| f.spec.case).collect();
    cases.dedup();
    for case in &cases {
        let with = flights.iter().find(|f| f.spec.case == *case && f.spec.control);
        let without = flights.iter().find(|f| f.spec.case == *case && !f.spec.control);
        let (accepted, refused) = with.map_or((0, 0), Flight::commands);
        println!(
            "  {:<30} {:>16} {:>16} {:>14}",
            case,
            without.map_or("(not flown)".to_string(), |f| fmt(f.shown_spread())),
            with.map_or("-".to_string(), |f| fmt(f.shown_spread())),
            if refused > 0 { format!("{accepted} (+{refused} lost)") } else { accepted.to_string() }
        );
    }
    for f in &flights {
        if f.lagged {
            println!(
                "  note: {} (control {}): a stub fell behind its clock (CPU starved)",
                f.spec.case, f.spec.control
            );
        }
    }

    for f in flights.iter().filter(|f| f.spec.control) {
        let what = format!("{} with control", f.spec.case);
        assert!(f.ok, "{what}: fly failed:\n{}", f.output);
        let r = f.report.as_ref().unwrap_or_else(|| panic!("{what}: no report\n{}", f.output));
        let spread = f.spread().unwrap_or_else(|| panic!("{what}: no spread in the report\n{}", f.output));
        assert!(spread < MAX_SPREAD_S, "{what}: spread {spread:.3} s\n{}", f.output);
        // The stubs' own MISSION_ITEM_REACHED agree, where their shared clock held.
        if !f.lagged {
            let s =
                f.stub_spread_s.unwrap_or_else(|| panic!("{what}: no MISSION_ITEM_REACHED for a target\n{}", f.output));
            assert!(s < MAX_SPREAD_S, "{what}: the stubs' MISSION_ITEM_REACHED spread {s:.3} s\n{}", f.output);
        }
        assert!(r["control"].as_bool() == Some(true), "{what}: control was off");
        let (accepted, _) = f.commands();
        assert!(accepted > 0, "{what}: no speed command accepted\n{}", f.output);
        let events = r["control_events"].as_array().unwrap();
        let target = r["target_arrival_s"].as_f64().unwrap();
        if f.spec.late == Some(INFEASIBLE_DELAY_S) {
            let planned = r["planned_arrival_s"].as_f64().unwrap();
            // (d): named, by how much, early, and the common time moved later.
            let first = events.first().unwrap_or_else(|| panic!("{what}: no control event\n{}", f.output));
            let msg = first["message"].as_str().unwrap();
            assert!(msg.contains("uav1") && msg.contains(" s late"), "{what}: {msg}");
            let at = first["at_s"].as_f64().unwrap();
            assert!(
                at < 0.25 * target,
                "{what}: reported at t+{at:.1} s, after a quarter of the flight ({target:.1} s)"
            );
            assert!(f.output.contains(msg), "{what}: fly did not print {msg:?}\n{}", f.output);
            assert!(target > planned + 1.0, "{what}: the common time did not move ({planned:.1} -> {target:.1} s)");
            println!(
                "  {what}: \"{msg}\" at t+{at:.1} s (quarter of the flight: {:.1} s); common time {planned:.1} -> {target:.1} s",
                0.25 * target
            );
        } else {
            // In 6 m/s of wind the plan's still-air time may be out of reach at the maximum
            // airspeed (a headwind) or the minimum (a tailwind): then it moves (the default
            // move_time), and each move names the aircraft that made it.
            for e in events {
                let msg = e["message"].as_str().unwrap();
                assert!(msg.contains("uav") && msg.contains("common time moved"), "{what}: {msg}");
                println!("  {what}: t+{:.1} s: {msg}", e["at_s"].as_f64().unwrap());
            }
        }
    }
    // Open loop: every aircraft still arrives, and control is what brought the spread down.
    for f in flights.iter().filter(|f| !f.spec.control) {
        let what = format!("{} without control", f.spec.case);
        assert!(f.ok, "{what}: fly failed:\n{}", f.output);
        let r = f.report.as_ref().unwrap_or_else(|| panic!("{what}: no report\n{}", f.output));
        assert!(r["control"].as_bool() == Some(false), "{what}: control was on");
        assert_eq!(f.commands().0, 0, "{what}: airspeed commands sent\n{}", f.output);
        let open = f.shown_spread().unwrap_or_else(|| panic!("{what}: no spread\n{}", f.output));
        let with = flights.iter().find(|c| c.spec.case == f.spec.case && c.spec.control).unwrap();
        let closed = with.shown_spread().unwrap();
        assert!(
            open > closed,
            "{what}: spread {open:.3} s, not larger than with control ({closed:.3} s): control made no difference"
        );
    }
    println!("  test wall time {:.0} s", t0.elapsed().as_secs_f64());
}
