//! The `upload` and `vehicles` subcommands against the in-process simulated vehicle.

use rendezvous::testkit::{LinkKnobs, SimConfig, TestPeer};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rendezvous"))
}

fn plan_json(sysids: &[u8], items: usize) -> String {
    let uavs: Vec<_> = sysids
        .iter()
        .map(|s| {
            let its: Vec<_> = (0..items)
                .map(|i| {
                    serde_json::json!({"seq": i, "frame": 6, "command": 16, "current": 0, "autocontinue": 1,
                        "param1": 0.0, "param2": 0.0, "param3": 0.0, "param4": null,
                        "x": 223_000_000 + i as i32 * 10, "y": 873_000_000, "z": 120.0})
                })
                .collect();
            serde_json::json!({"id": format!("uav{s}"), "sysid": s, "candidates": [], "mission_items": its})
        })
        .collect();
    serde_json::json!({"schema": 1, "mission": "cli-test", "origin": {"lat": 22.3, "lon": 87.3, "alt_m": 0.0},
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}, "target": [0.0, 0.0, 0.0], "uavs": uavs})
    .to_string()
}

async fn run(cmd: &mut Command) -> std::process::Output {
    let mut cmd = tokio::process::Command::from(std::mem::replace(cmd, bin()));
    cmd.output().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_verifies_every_vehicle_and_vehicles_lists_them() {
    let peer = TestPeer::spawn_server(SimConfig::ardupilot(7), LinkKnobs::default()).await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.json");
    std::fs::write(&plan, plan_json(&[7], 25)).unwrap();
    let link = format!("udpout:{}", peer.local_addr);
    let out = run(bin().args(["upload", plan.to_str().unwrap(), "--link", &link, "--wait", "5"])).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("uav7 (system 7): 25 items") && stdout.contains("verified"), "{stdout}");
    assert_eq!(peer.with(|s| s.mission().len()), 25);

    let out = run(bin().args(["vehicles", "--link", &link, "--wait", "1.5"])).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.lines().any(|l| l.trim_start().starts_with("7 ")), "{stdout}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_exits_1_when_a_vehicle_fails_and_2_on_bad_input() {
    let mut cfg = SimConfig::ardupilot(8);
    cfg.corrupt_readback = Some(2);
    let peer = TestPeer::spawn_server(cfg, LinkKnobs::default()).await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.json");
    std::fs::write(&plan, plan_json(&[8], 5)).unwrap();
    let link = format!("udpout:{}", peer.local_addr);
    let out = run(bin().args(["upload", plan.to_str().unwrap(), "--link", &link, "--wait", "5"])).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("FAILED") && stdout.contains("item 2 differs"), "{stdout}");

    let bad_link = run(bin().args(["upload", plan.to_str().unwrap(), "--link", "udp-nonsense"])).await;
    assert_eq!(bad_link.status.code(), Some(2));
    let unknown = run(bin().args(["upload", plan.to_str().unwrap(), "--link", &link, "--vehicle", "uav99"])).await;
    assert_eq!(unknown.status.code(), Some(2), "{}", String::from_utf8_lossy(&unknown.stderr));
    let missing = run(bin().args(["upload", "/nonexistent.json", "--link", &link])).await;
    assert_eq!(missing.status.code(), Some(2));
}
