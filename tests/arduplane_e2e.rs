//! End to end against real ArduPlane 4.5.6 SITL: `rendezvous fly` for the paper mission
//! against three ArduPlane instances (`sitl/arduplane.py`, the harness that gets them
//! airborne and loitering through their mission positions), as `deploy/demo.sh --arduplane`
//! flies it, at 10x real time:
//!
//! 1. still air, arrival control on: `fly` exits 0, every aircraft passes within 30 m of the
//!    target, arrival spread (vehicle clock, the report's) under 2 s;
//! 2. 5 m/s wind from 270 degrees, control on: spread under 1 s;
//! 3. the same wind, `--no-control`: every aircraft arrives; its spread is printed.
//!
//! Case 1 is also flown with the pymavlink stubs (`sitl/launch.py`, their default ArduPlane
//! guidance) and both spreads are printed side by side.
//!
//! Then three generated fields ([`GENERATED`], issue 23's families: a city, a 200 m climb
//! with helices, a paper-like 3/26 field with a range of starting altitudes), each flown by
//! three ArduPlanes and by the stubs, still air, control on: `fly` exits 0, every spread
//! under 1 s, every aircraft within 30 m of the target, the stubs' spread within 0.5 s of
//! ArduPlane's. After every flight no process it started is left and the harness's temporary
//! directories are gone.
//!
//! The binary: `ARDUPLANE_BIN` (`plane.parm` next to it, or `ARDUPLANE_DEFAULTS`), else the
//! per-user `~/.local/share/rendezvous/arduplane/arduplane` (as
//! `sitl/rendezvous_sitl/harness.py` finds it). Without it the test says how to get one and
//! passes. Instances: `ARDUPLANE_INSTANCE_BASE` if set, else a block chosen from this
//! process's id, each flight on its own instances, so that concurrent runs do not collide.

use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const MISSION: &str = "missions/paper-3uav.toml";
const SPEEDUP: &str = "10";
/// Wall time from starting `fly` to its exit (bring-up, plan, upload, ~350 s simulated flight).
const FLIGHT_TIMEOUT: Duration = Duration::from_secs(240);
/// Wall time for the harness or the launcher to stop its children and exit after SIGTERM.
const STOP_TIMEOUT: Duration = Duration::from_secs(20);
/// Instances per flight (`-I`): at least the mission's UAV count.
const INSTANCES_PER_FLIGHT: u32 = 4;
const MAX_CLOSEST_M: f64 = 30.0;
/// Least share of the mission's `separation_m` (the default 60 m: every mission here
/// arrives on a ring) the smallest separation measured over a flight may be (issue 20).
const MIN_SEPARATION_SHARE: f64 = 0.6;
const SEPARATION_M: f64 = rendezvous::scenario::DEFAULT_SEPARATION_M;
const WIND: (f64, f64) = (5.0, 270.0);

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// To the terminal even while the test harness captures output (the skip message and the
/// summary are meant to be seen).
fn say(text: &str) {
    let mut e = std::io::stderr().lock();
    let _ = writeln!(e, "{text}");
}

const HOW_TO_ENABLE: &str = "set ARDUPLANE_BIN=/path/to/arduplane (plane.parm next to it, or ARDUPLANE_DEFAULTS), \
or put both in ~/.local/share/rendezvous/arduplane/; ArduPlane 4.5.6 SITL (ArduPilot tag Plane-4.5.6) is built as \
ArduPilot's documentation says (https://ardupilot.org/dev/docs/sitl-simulator-software-in-the-loop.html); see \
docs/testing.md";

/// The per-user place of the binary, as the harness has it: `$XDG_DATA_HOME` (else
/// `~/.local/share`) `/rendezvous/arduplane/arduplane`.
fn user_binary() -> Option<PathBuf> {
    let data = std::env::var_os("XDG_DATA_HOME")
        .filter(|s| !s.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(data.join("rendezvous/arduplane/arduplane"))
}

fn executable(p: &Path) -> bool {
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The ArduPlane binary, `Err(why)` when there is none (skip). A binary named by
/// `ARDUPLANE_BIN` that is not there is a mistake, not a skip.
fn find_arduplane() -> Result<PathBuf, String> {
    let explicit = std::env::var_os("ARDUPLANE_BIN").filter(|s| !s.is_empty());
    let bin = match &explicit {
        Some(p) => {
            let p = PathBuf::from(p);
            assert!(executable(&p), "ARDUPLANE_BIN={} is not an executable file; {HOW_TO_ENABLE}", p.display());
            p
        }
        None => user_binary().filter(|p| executable(p)).ok_or_else(|| {
            format!(
                "ARDUPLANE_BIN is not set and there is no {}",
                user_binary().map_or("per-user binary (no HOME)".into(), |p| p.display().to_string())
            )
        })?,
    };
    let defaults = std::env::var_os("ARDUPLANE_DEFAULTS")
        .filter(|s| !s.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| bin.with_file_name("plane.parm"));
    if !defaults.is_file() {
        let why = format!("no ArduPlane defaults file {}", defaults.display());
        assert!(explicit.is_none(), "{why}; {HOW_TO_ENABLE}");
        return Err(why);
    }
    Ok(bin)
}

fn python() -> PathBuf {
    let p = root().join("sitl/.venv/bin/python");
    assert!(p.exists(), "{} is missing: run `bash deploy/bootstrap.sh` (the README's test command does)", p.display());
    p
}

fn instance_base() -> u32 {
    match std::env::var("ARDUPLANE_INSTANCE_BASE") {
        Ok(s) if !s.trim().is_empty() => {
            let n: u32 = s.trim().parse().expect("ARDUPLANE_INSTANCE_BASE must be a number");
            assert!(n + 3 * INSTANCES_PER_FLIGHT <= 256, "ARDUPLANE_INSTANCE_BASE={n}: ArduPlane's -I is 0..=255");
            n
        }
        // ArduPlane keeps the instance in 8 bits (-I 256 opens the ports of -I 0), so a
        // block of 12 in 20..=235, clear of the ones the demo (0..) and the Python tests
        // (0.., 10..) use.
        _ => 20 + (std::process::id() % 18) * 12,
    }
}

/// A child stopped on drop (SIGTERM, which the launcher and the harness forward to theirs,
/// then SIGKILL), so a failing test leaves nothing behind.
struct Guard(Option<Child>);

impl Guard {
    fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }

    fn try_wait(&mut self) -> Option<ExitStatus> {
        self.0.as_mut().and_then(|c| c.try_wait().ok().flatten())
    }

    /// SIGTERM, then its exit within `timeout` (`None`: it had to be killed).
    fn stop(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let mut child = self.0.take()?;
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        // SAFETY: kill(2) on our own child's pid, which is not reaped yet.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = child.kill();
        let _ = child.wait();
        None
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(8));
    }
}

/// Whether `pid` is a live (not zombie) process whose command line contains `needle` (so
/// a recycled pid is not taken for ours).
fn alive(pid: u32, needle: &str) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
    let state = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().next());
    if state == Some("Z") || state == Some("X") {
        return false;
    }
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .is_ok_and(|c| String::from_utf8_lossy(&c).to_lowercase().contains(&needle.to_lowercase()))
}

#[derive(Clone, Copy, PartialEq)]
enum Aircraft {
    ArduPlane { instance_base: u32, wind: Option<(f64, f64)> },
    Stubs,
}

struct Flight {
    case: String,
    status: ExitStatus,
    output: String,
    sitl_output: String,
    report: Value,
    wall: Duration,
}

impl Flight {
    fn spread(&self) -> Option<f64> {
        self.report["spread_s"].as_f64()
    }

    /// The smallest separation measured from telemetry over the flight, metres.
    fn separation(&self) -> Option<f64> {
        self.report["separation"]["min_m"].as_f64()
    }

    fn uavs(&self) -> &[Value] {
        self.report["uavs"].as_array().map_or(&[], Vec::as_slice)
    }

    /// Speed commands sent in flight: accepted + refused or unanswered.
    fn commands(&self) -> (usize, u64) {
        self.uavs().iter().fold((0, 0), |(a, r), u| {
            (
                a + u["commanded_airspeeds"].as_array().map_or(0, Vec::len),
                r + u["refused_commands"].as_u64().unwrap_or(0),
            )
        })
    }

    fn closest_max(&self) -> Option<f64> {
        self.uavs().iter().map(|u| u["closest_m"].as_f64()).try_fold(0.0f64, |m, c| c.map(|c| m.max(c)))
    }

    fn dump(&self) -> String {
        format!("--- fly:\n{}\n--- aircraft:\n{}", self.output, self.sitl_output)
    }

    fn summary(&self) -> String {
        let (acc, refused) = self.commands();
        format!(
            "  {:<36} spread {:>7} s  commands {:>3} (refused {})  closest max {:>6} m  separation {:>6} m  wall {:>5.1} s",
            self.case,
            self.spread().map_or("-".into(), |s| format!("{s:.3}")),
            acc + refused as usize,
            refused,
            self.closest_max().map_or("-".into(), |c| format!("{c:.1}")),
            self.separation().map_or("-".into(), |c| format!("{c:.1}")),
            self.wall.as_secs_f64()
        )
    }
}

enum Line {
    Fly(String),
    Sitl(String),
}

fn take(l: Line, output: &mut String, sitl_output: &mut String) {
    let (out, l) = match l {
        Line::Fly(l) => (output, l),
        Line::Sitl(l) => (sitl_output, l),
    };
    out.push_str(&l);
    out.push('\n');
}

fn read_lines(r: impl std::io::Read + Send + 'static, tx: mpsc::Sender<Line>, wrap: fn(String) -> Line) {
    std::thread::spawn(move || BufReader::new(r).lines().map_while(Result::ok).for_each(|l| drop(tx.send(wrap(l)))));
}

fn fly(case: &str, bin: &Path, aircraft: Aircraft, control: bool) -> Flight {
    fly_mission(case, &root().join(MISSION), bin, aircraft, control)
}

/// One flight of the mission file `mission`.
fn fly_mission(case: &str, mission: &Path, bin: &Path, aircraft: Aircraft, control: bool) -> Flight {
    let started = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let dir_path = dir.path().to_path_buf();
    let (plan_path, report_path, log) =
        (dir.path().join("plan.json"), dir.path().join("report.json"), dir.path().join("aircraft.jsonl"));
    let mission = mission.to_path_buf();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("fly")
        .arg(&mission)
        .args(["--link", "udpin:127.0.0.1:0", "--wait", "120"])
        .arg("--json")
        .arg(&plan_path)
        .arg("--report")
        .arg(&report_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if !control {
        cmd.arg("--no-control");
    }
    let mut child = cmd.spawn().unwrap();
    let (tx, rx) = mpsc::channel::<Line>();
    read_lines(child.stdout.take().unwrap(), tx.clone(), Line::Fly);
    read_lines(child.stderr.take().unwrap(), tx.clone(), Line::Fly);
    let mut gcs = Guard(Some(child));
    let (mut output, mut sitl_output) = (String::new(), String::new());
    // The GCS binds port 0 and names the port it got on its first line.
    let port = loop {
        let Ok(line) = rx.recv_timeout(Duration::from_secs(20)) else {
            panic!("{case}: the GCS did not name its port:\n{output}")
        };
        if let Line::Fly(l) = &line
            && let Some(p) = l.strip_prefix("listening on udpin:127.0.0.1:")
        {
            let p = p.trim().to_string();
            take(line, &mut output, &mut sitl_output);
            break p;
        }
        take(line, &mut output, &mut sitl_output);
    };
    let gcs_url = format!("udp:127.0.0.1:{port}");
    let mut sitl = Command::new(python());
    match aircraft {
        Aircraft::ArduPlane { instance_base, wind } => {
            sitl.arg(root().join("sitl/arduplane.py"))
                .arg(&mission)
                .args(["--gcs", &gcs_url, "--speedup", SPEEDUP, "--instance-base", &instance_base.to_string()])
                .arg("--bin")
                .arg(bin)
                .arg("--log")
                .arg(&log);
            if let Some((speed, from)) = wind {
                sitl.args(["--wind-speed", &speed.to_string(), "--wind-dir", &from.to_string()]);
            }
        }
        // Aircraft already flying (armed, in the air), with their default guidance: ArduPlane's.
        Aircraft::Stubs => {
            sitl.arg(root().join("sitl/launch.py"))
                .arg(&mission)
                .args(["--gcs", &gcs_url, "--speedup", SPEEDUP, "--log"])
                .arg(&log)
                .args(["--", "--armed"]);
        }
    }
    let mut child = sitl.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    read_lines(child.stdout.take().unwrap(), tx.clone(), Line::Sitl);
    read_lines(child.stderr.take().unwrap(), tx, Line::Sitl);
    let mut sitl = Guard(Some(child));
    let sitl_pid = sitl.pid();

    let deadline = Instant::now() + FLIGHT_TIMEOUT;
    let status = loop {
        while let Ok(l) = rx.try_recv() {
            take(l, &mut output, &mut sitl_output);
        }
        if let Some(s) = gcs.try_wait() {
            break s;
        }
        if let Some(s) = sitl.try_wait() {
            std::thread::sleep(Duration::from_millis(300));
            while let Ok(l) = rx.try_recv() {
                take(l, &mut output, &mut sitl_output);
            }
            panic!(
                "{case}: the aircraft exited ({s}) before fly did\n--- fly:\n{output}\n--- aircraft:\n{sitl_output}"
            );
        }
        assert!(
            Instant::now() < deadline,
            "{case}: fly did not finish in {FLIGHT_TIMEOUT:?}\n--- fly:\n{output}\n--- aircraft:\n{sitl_output}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let wall = started.elapsed();

    // Stop the aircraft as the demo does (SIGTERM: they stop and clean up after their children).
    let sitl_status = sitl.stop(STOP_TIMEOUT);
    // The readers end when the pipes close (every writer gone).
    while let Ok(l) = rx.recv_timeout(Duration::from_secs(2)) {
        take(l, &mut output, &mut sitl_output);
    }
    assert!(
        sitl_status.is_some_and(|s| s.success()),
        "{case}: the aircraft did not stop cleanly on SIGTERM within {STOP_TIMEOUT:?} ({sitl_status:?})\n{sitl_output}"
    );
    let events: Vec<Value> = std::fs::read_to_string(&log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    // Every process the flight started, and the harness's temporary directories.
    let (children, needle, dirs): (Vec<u32>, &str, Vec<PathBuf>) = match aircraft {
        Aircraft::ArduPlane { .. } => {
            let spawns: Vec<&Value> = events.iter().filter(|e| e["event"] == "spawn").collect();
            let dirs = spawns
                .iter()
                .filter_map(|e| e["dir"].as_str())
                .flat_map(|d| [PathBuf::from(d), Path::new(d).parent().unwrap().to_path_buf()])
                .collect();
            (spawns.iter().filter_map(|e| e["pid"].as_u64()).map(|p| p as u32).collect(), "arduplane", dirs)
        }
        // "launch: 3 stubs -> udp:...: uav1 (pid 123), ..."
        Aircraft::Stubs => {
            let line = sitl_output.lines().find(|l| l.starts_with("launch: ")).unwrap_or("");
            let pids = line.split("(pid ").skip(1).filter_map(|s| s.split(')').next()?.trim().parse().ok()).collect();
            (pids, "stub.py", Vec::new())
        }
    };
    assert!(children.len() >= 3, "{case}: found {} aircraft pids in the logs\n{sitl_output}", children.len());
    let gone_by = Instant::now() + Duration::from_secs(5);
    let left = loop {
        let left: Vec<u32> = children.iter().copied().filter(|&p| alive(p, needle)).collect();
        if left.is_empty() || Instant::now() > gone_by {
            break left;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(left.is_empty(), "{case}: aircraft processes left running: {left:?}\n{sitl_output}");
    assert!(!alive(sitl_pid, "python"), "{case}: the aircraft launcher (pid {sitl_pid}) is still running");
    let fly_pid = gcs.pid();
    drop(gcs);
    assert!(!alive(fly_pid, "rendezvous"), "{case}: fly (pid {fly_pid}) is still running");
    let kept: Vec<&PathBuf> = dirs.iter().filter(|d| d.exists()).collect();
    assert!(kept.is_empty(), "{case}: temporary directories left: {kept:?}");

    let report =
        std::fs::read_to_string(&report_path).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or(Value::Null);
    dir.close().unwrap();
    assert!(!dir_path.exists(), "{case}: {} left", dir_path.display());
    let f = Flight { case: case.to_string(), status, output, sitl_output, report, wall };
    say(&f.summary());
    f
}

/// `fly` exited 0 and every UAV arrived (the report has its closest approach and time).
fn check_arrived(f: &Flight) -> Result<(), String> {
    if !f.status.success() {
        return Err(format!("{}: fly failed ({})", f.case, f.status));
    }
    if f.uavs().len() != 3 {
        return Err(format!("{}: {} UAVs in the report", f.case, f.uavs().len()));
    }
    if let Some(u) = f.uavs().iter().find(|u| !u["arrival_s"].is_number()) {
        return Err(format!("{}: {} did not arrive", f.case, u["id"]));
    }
    f.spread().map(drop).ok_or_else(|| format!("{}: no spread in the report", f.case))
}

/// The smallest separation measured over the flight is at least [`MIN_SEPARATION_SHARE`]
/// of `separation_m`.
fn check_separation(f: &Flight) -> Result<(), String> {
    let least = MIN_SEPARATION_SHARE * SEPARATION_M;
    match f.separation() {
        Some(m) if m >= least => Ok(()),
        Some(m) => Err(format!("{}: two aircraft came {m:.1} m apart (< {least:.0} m)", f.case)),
        None => Err(format!("{}: no separation in the report", f.case)),
    }
}

fn check_closest(f: &Flight) -> Result<(), String> {
    for u in f.uavs() {
        let c = u["closest_m"].as_f64().unwrap_or(f64::INFINITY);
        if c > MAX_CLOSEST_M {
            return Err(format!("{}: {} passed {c:.1} m from its arrival point (> {MAX_CLOSEST_M})", f.case, u["id"]));
        }
    }
    Ok(())
}

fn check_spread(f: &Flight, max_s: f64) -> Result<(), String> {
    let s = f.spread().unwrap_or(f64::INFINITY);
    if s < max_s {
        Ok(())
    } else {
        Err(format!("{}: arrival spread {s:.3} s (vehicle clock) not under {max_s} s", f.case))
    }
}

/// The generated fields flown (family, seed): three UAVs each. On the city field the
/// aircraft take off straight into their loiters: `fly` waits until they circle level (a
/// start predicted while they still climbed put them tens of metres beside it, seconds late).
const GENERATED: [(rendezvous::testkit::Family, u64); 3] = [
    (rendezvous::testkit::Family::City, 0),
    (rendezvous::testkit::Family::Climb, 11),
    (rendezvous::testkit::Family::Paper, 0),
];

#[test]
fn paper_mission_against_arduplane_sitl() {
    let bin = match find_arduplane() {
        Ok(b) => b,
        Err(why) => {
            say(&format!(
                "SKIPPED tests/arduplane_e2e.rs (real ArduPlane 4.5.6 SITL): {why}; to run it, {HOW_TO_ENABLE}"
            ));
            return;
        }
    };
    let t0 = Instant::now();
    let base = instance_base();
    say(&format!("arduplane_e2e: {} ({MISSION}, speedup {SPEEDUP}, instances from {base})", bin.display()));
    let ap = |i: u32, wind| Aircraft::ArduPlane { instance_base: base + i * INSTANCES_PER_FLIGHT, wind };

    // Every case is flown and summarised before any failure is raised (the figures of a
    // failing run are the point of reading it).
    let mut failed: Vec<(String, &Flight)> = Vec::new();
    let mut expect = |r: Result<(), String>, f| {
        if let Err(e) = r {
            failed.push((e, f));
        }
    };
    let still = fly("1 still air, control (ArduPlane)", &bin, ap(0, None), true);
    let wind_label = format!("{} m/s from {}", WIND.0, WIND.1);
    let windy = fly(&format!("2 wind {wind_label}, control"), &bin, ap(1, Some(WIND)), true);
    let open = fly(&format!("3 wind {wind_label}, --no-control"), &bin, ap(2, Some(WIND)), false);
    let stubs = fly("1 still air, control (stubs)", &bin, Aircraft::Stubs, true);
    expect(check_arrived(&still), &still);
    expect(check_closest(&still), &still);
    expect(check_spread(&still, 2.0), &still);
    expect(check_arrived(&windy), &windy);
    expect(check_spread(&windy, 1.0), &windy);
    expect(check_arrived(&open), &open);
    expect(check_arrived(&stubs), &stubs);
    for f in [&still, &windy, &open, &stubs] {
        expect(check_separation(f), f);
    }

    let fields = tempfile::tempdir().unwrap();
    let mut generated: Vec<(Flight, Flight)> = Vec::new();
    for (i, (family, seed)) in GENERATED.into_iter().enumerate() {
        let text = rendezvous::testkit::mission_toml(&rendezvous::testkit::family_field(family, seed)).unwrap();
        let path = fields.path().join(format!("{family}-{seed}.toml"));
        std::fs::write(&path, text).unwrap();
        let name = format!("{family}-{seed}");
        let real = fly_mission(&format!("{name}, control (ArduPlane)"), &path, &bin, ap(3 + i as u32, None), true);
        let stub = fly_mission(&format!("{name}, control (stubs)"), &path, &bin, Aircraft::Stubs, true);
        generated.push((real, stub));
    }
    for (real, stub) in &generated {
        let d = (real.spread().unwrap_or(f64::NAN) - stub.spread().unwrap_or(f64::NAN)).abs();
        let near = if d < 0.5 {
            Ok(())
        } else {
            Err(format!("{}: stubs' spread {d:.3} s from ArduPlane's (0.5 s allowed)", stub.case))
        };
        let checks = [real, stub]
            .into_iter()
            .flat_map(|f| {
                [(check_arrived(f), f), (check_closest(f), f), (check_spread(f, 1.0), f), (check_separation(f), f)]
            })
            .chain([(near, stub)]);
        for (r, f) in checks {
            expect(r, f);
        }
    }

    let (s_ap, s_stub) = (still.spread().unwrap_or(f64::NAN), stubs.spread().unwrap_or(f64::NAN));
    let diff = (s_stub - s_ap).abs();
    say("arduplane_e2e summary:");
    for f in [&still, &windy, &open, &stubs] {
        say(&f.summary());
    }
    for (real, stub) in &generated {
        say(&real.summary());
        say(&stub.summary());
    }
    say(&format!(
        "  case 1 spread: stubs {s_stub:.3} s, ArduPlane {s_ap:.3} s, |difference| {diff:.3} s ({} 0.5 s)",
        if diff < 0.5 { "within" } else { "NOT within" }
    ));
    say(&format!("arduplane_e2e: {:.1} s wall", t0.elapsed().as_secs_f64()));
    if !failed.is_empty() {
        let details: Vec<String> = failed.iter().map(|(e, f)| format!("{e}\n{}", f.dump())).collect();
        let short: Vec<&str> = failed.iter().map(|(e, _)| e.as_str()).collect();
        panic!("{}\n\n{}\n\nfailed: {}", details.join("\n\n"), "=".repeat(60), short.join("; "));
    }
}
