//! The service under load: `rendezvous serve` with 10 SITL stub aircraft connected
//! (missions/large-10uav.toml, real time), first idle, then with one flight running.
//!
//! Prints the service's RSS and CPU share of one core while idle with the 10 aircraft, and
//! the p50/p99/max latency of `GET /v1/flights/{id}` at 200 requests/s on one keep-alive
//! connection while the flight runs (goals: p99 under 5 ms, RSS under 30 MB, CPU under 2%).
//!
//! `cargo bench --bench service` (needs sitl/.venv: `bash deploy/bootstrap.sh`).

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use std::time::{Duration, Instant};

const IDLE_WINDOW: Duration = Duration::from_secs(20);
const RATE_HZ: u32 = 200;
const LOAD_WINDOW: Duration = Duration::from_secs(10);

fn clock_ticks() -> f64 {
    let out = std::process::Command::new("getconf").arg("CLK_TCK").output().unwrap();
    String::from_utf8_lossy(&out.stdout).trim().parse().unwrap_or(100.0)
}

/// utime + stime of `pid`, in clock ticks.
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name (which may contain spaces) start after ") ".
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()
}

fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// CPU share of one core and the largest RSS over `window`.
fn usage(pid: u32, window: Duration) -> (f64, u64) {
    let hz = clock_ticks();
    let (t0, c0) = (Instant::now(), cpu_ticks(pid));
    let mut rss = rss_kib(pid);
    while t0.elapsed() < window {
        std::thread::sleep(Duration::from_millis(500));
        rss = rss.max(rss_kib(pid));
    }
    let cpu = (cpu_ticks(pid) - c0) as f64 / hz / t0.elapsed().as_secs_f64();
    (100.0 * cpu, rss)
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` runs this once with no figures
    // wanted: skip there.
    if !std::env::args().any(|a| a == "--bench") {
        println!("service bench: run with `cargo bench --bench service`");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let large = mission("large-10uav.toml");
    let s = start(ServerOpts::new(dir.path()));
    let pid = s.child.id();
    let _stubs = Stubs::launch(&large, s.udp_port.unwrap(), "1");
    poll(&s, "/v1/vehicles", Duration::from_secs(60), |v| {
        v.as_array().is_some_and(|a| a.len() == 10 && a.iter().all(|x| x["gps_fix_type"].as_u64() >= Some(3)))
    });
    // Let start-up allocations and the first telemetry bursts settle.
    std::thread::sleep(Duration::from_secs(3));
    let (idle_cpu, idle_rss) = usage(pid, IDLE_WINDOW);
    println!(
        "idle, 10 aircraft connected: CPU {idle_cpu:.2}% of a core, RSS {:.1} MB (over {IDLE_WINDOW:?}; goals < 2%, < 30 MB)",
        idle_rss as f64 / 1024.0
    );

    let r = s.post_mission("/v1/flights?wait=60", &large);
    assert_eq!(r.status, 202, "{}", r.text());
    let id = r.json()["id"].as_i64().unwrap();
    let t = Instant::now();
    let f = poll(&s, &format!("/v1/flights/{id}"), Duration::from_secs(180), |v| {
        ["flying", "arrived", "failed"].contains(&v["status"].as_str().unwrap_or(""))
    });
    assert_eq!(f["status"], "flying", "{f}");
    println!("flight {id} of 10 UAVs flying {:.1} s after the request", t.elapsed().as_secs_f64());

    let path = format!("/v1/flights/{id}");
    let mut client = KeepAlive::connect(s.addr);
    let period = Duration::from_secs(1) / RATE_HZ;
    let n = (LOAD_WINDOW.as_secs_f64() * RATE_HZ as f64) as u32;
    let mut lat = Vec::with_capacity(n as usize);
    let (c0, t0) = (cpu_ticks(pid), Instant::now());
    for i in 0..n {
        // An open-loop schedule: request i at t0 + i * period, however long earlier ones took.
        let due = t0 + period * i;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let sent = Instant::now();
        let (status, body) = client.get(&path);
        lat.push(sent.elapsed());
        assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
    }
    let wall = t0.elapsed();
    let load_cpu = 100.0 * (cpu_ticks(pid) - c0) as f64 / clock_ticks() / wall.as_secs_f64();
    let still = s.get_json(&path)["status"].clone();
    lat.sort();
    println!(
        "GET /v1/flights/{{id}} at {RATE_HZ}/s for {:.1} s ({n} requests, flight {still}): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms (goal p99 < 5 ms); service CPU {load_cpu:.1}% of a core, RSS {:.1} MB",
        wall.as_secs_f64(),
        percentile(&lat, 0.5).as_secs_f64() * 1e3,
        percentile(&lat, 0.99).as_secs_f64() * 1e3,
        lat.last().unwrap().as_secs_f64() * 1e3,
        rss_kib(pid) as f64 / 1024.0
    );
    let a = s.post(&format!("/v1/flights/{id}/abort"), "application/json", b"");
    println!("flight {id} aborted: {}", a.json()["status"]);
}
