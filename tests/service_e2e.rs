//! End to end through the API only: `rendezvous serve` and the pymavlink SITL stubs of the
//! paper mission. A flight requested with `POST /v1/flights` and polled until `arrived`
//! (spread under 1 s), its plan exported as a QGroundControl plan, the status page in
//! headless Chromium; then, with the same store, a service killed (`kill -9`) while a
//! flight is in the air, restarted: that flight is `interrupted`, everything else served; and a
//! flight whose start one aircraft refuses: `aborted`, every aircraft in RTL.
//!
//! Needs the stubs' virtual environment (`deploy/bootstrap.sh`, which the README's test
//! command runs first). The page check needs Debian's `chromium` (bootstrap installs it as
//! root); without it that part is skipped with a message on the terminal, and fails under `CI=true`.

mod common;

use common::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const SPEEDUP: &str = "10";
const FLIGHT_TIMEOUT: Duration = Duration::from_secs(150);
const CHROMIUM: &str = "/usr/bin/chromium";

/// The fields QGroundControl's plan loader requires (PlanMasterController, MissionController
/// version 2, SimpleItem), checked on a `.plan` file.
fn check_qgc_plan(plan: &serde_json::Value, items_in_plan: usize) {
    assert_eq!(plan["fileType"], "Plan");
    assert_eq!(plan["version"], 1);
    assert!(plan["groundStation"].is_string());
    for section in ["geoFence", "rallyPoints"] {
        assert_eq!(plan[section]["version"], 2, "{section}");
    }
    assert!(plan["geoFence"]["circles"].is_array() && plan["geoFence"]["polygons"].is_array());
    assert!(plan["rallyPoints"]["points"].is_array());
    let m = &plan["mission"];
    assert_eq!(m["version"], 2);
    for key in ["firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed"] {
        assert!(m[key].is_number(), "mission.{key}: {m}");
    }
    let home = m["plannedHomePosition"].as_array().expect("plannedHomePosition");
    assert_eq!(home.len(), 3);
    assert!(home.iter().all(|x| x.is_number()));
    let items = m["items"].as_array().unwrap();
    // Home is plannedHomePosition, not an item.
    assert_eq!(items.len(), items_in_plan - 1);
    for (i, it) in items.iter().enumerate() {
        assert_eq!(it["type"], "SimpleItem");
        assert_eq!(it["doJumpId"].as_u64(), Some(i as u64 + 1));
        assert!(it["autoContinue"].is_boolean() && it["command"].is_u64() && it["frame"].is_u64(), "{it}");
        let p = it["params"].as_array().unwrap();
        assert_eq!(p.len(), 7);
        if it["command"] == 16 {
            let (lat, lon) = (p[4].as_f64().unwrap(), p[5].as_f64().unwrap());
            assert!((22.0..23.0).contains(&lat) && (87.0..88.0).contains(&lon), "{it}");
        }
    }
}

/// Chromium's flags for a headless look at a page (no network beyond the page, no profile).
fn chromium(dir: &Path, args: &[&str]) -> std::process::Output {
    let profile = tempfile::tempdir_in(dir).unwrap();
    Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            // Long enough for the page's fetches and its first events.
            "--virtual-time-budget=8000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(args)
        .output()
        .unwrap()
}

/// The page's visible text from Chromium's DOM after its scripts ran.
fn page_text(dir: &Path, url: &str) -> String {
    let out = chromium(dir, &["--dump-dom", url]);
    assert!(out.status.success(), "chromium --dump-dom: {}", String::from_utf8_lossy(&out.stderr));
    let mut dom = String::from_utf8_lossy(&out.stdout).into_owned();
    // Drop <style> and <script> with their content, then every tag.
    for tag in ["style", "script"] {
        while let Some(a) = dom.find(&format!("<{tag}")) {
            let b = dom[a..].find(&format!("</{tag}>")).map_or(dom.len(), |e| a + e + tag.len() + 3);
            dom.replace_range(a..b, " ");
        }
    }
    let mut plain = String::new();
    let mut in_tag = false;
    for c in dom.chars() {
        match c {
            '<' => in_tag = true,
            '>' => {
                in_tag = false;
                plain.push(' ');
            }
            c if !in_tag => plain.push(c),
            _ => {}
        }
    }
    plain.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn check_page(dir: &Path, server: &Server, flight: i64) {
    if !Path::new(CHROMIUM).exists() {
        skip(
            "the status page check (tests/service_e2e.rs)",
            &format!("{CHROMIUM} is missing (deploy/bootstrap.sh installs Debian's chromium when run as root)"),
            true,
        );
        return;
    }
    let url = format!("http://{}/", server.addr);
    let text = page_text(dir, &url);
    for want in [
        "events: live".to_string(),
        format!("udpin:127.0.0.1:{}", server.udp_port.unwrap()),
        format!("UAVs of flight {flight} (arrived)"),
        "paper-3uav arrived".to_string(),
        "Plan ".to_string(),
    ] {
        assert!(text.contains(&want), "the page shows `{want}`:\n{text}");
    }
    for uav in ["uav1", "uav2", "uav3"] {
        assert!(text.contains(&format!("{uav} {} arrived", &uav[3..])), "{uav} arrived on the page:\n{text}");
    }
    // Every vehicle row: sysid then the link.
    for sysid in 1..=3 {
        assert!(text.contains(&format!("{sysid} udpin:127.0.0.1:")), "vehicle {sysid} on the page:\n{text}");
    }
    let shot = dir.join("page.png");
    let out = chromium(dir, &["--window-size=1280,1400", &format!("--screenshot={}", shot.display()), &url]);
    assert!(out.status.success(), "chromium --screenshot: {}", String::from_utf8_lossy(&out.stderr));
    let png = std::fs::read(&shot).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 20_000, "a real screenshot ({} bytes)", png.len());
    if let Ok(keep) = std::env::var("RENDEZVOUS_KEEP_SCREENSHOT") {
        let _ = std::fs::copy(&shot, keep);
    }
}

#[test]
fn a_flight_through_the_api_then_a_kill_during_the_next() {
    let dir = tempfile::tempdir().unwrap();
    let paper = mission("paper-3uav.toml");

    // 1. A whole flight through the API.
    let mut s = start(ServerOpts::new(dir.path()));
    let events = subscribe(s.addr);
    let stubs = Stubs::launch(&paper, s.udp_port.unwrap(), SPEEDUP);
    let r = s.post_mission("/v1/flights?wait=30", &paper);
    assert_eq!(r.status, 202, "{}", r.text());
    let id = r.json()["id"].as_i64().unwrap();
    let seen = wait_event(&events, "flight", FLIGHT_TIMEOUT, |v| {
        v["id"].as_i64() == Some(id) && v["status"].as_str().is_some_and(|s| ["arrived", "failed"].contains(&s))
    });
    let f = poll(&s, &format!("/v1/flights/{id}"), Duration::from_secs(5), |v| v["status"] != "flying");
    assert_eq!(f["status"], "arrived", "{f}\n{}", s.log());
    let spread = f["spread_s"].as_f64().unwrap();
    assert!(spread < 1.0, "arrival spread {spread:.3} s: {f}");
    let planned = f["planned_arrival_s"].as_f64().unwrap();
    for u in f["uavs"].as_array().unwrap() {
        assert_eq!(u["status"], "arrived", "{u}");
        assert!((u["arrival_s"].as_f64().unwrap() - planned).abs() < 5.0, "{u} against planned {planned}");
        assert_eq!(u["upload"]["verified"], true);
        assert_eq!(u["upload"]["items"].as_u64(), u["items"].as_u64());
    }
    // The stream told the story in order.
    let statuses: Vec<String> = seen
        .iter()
        .filter(|(n, _)| n == "flight")
        .filter_map(|(_, d)| serde_json::from_str::<serde_json::Value>(d).ok())
        .filter(|v| v["id"].as_i64() == Some(id))
        .map(|v| v["status"].as_str().unwrap().to_string())
        .collect();
    let mut order = statuses.clone();
    order.dedup();
    assert_eq!(order, ["waiting", "planning", "uploading", "starting", "flying", "arrived"], "{statuses:?}");
    let seen_vehicles = seen.iter().filter(|(n, _)| n == "vehicle_seen").count();
    assert!(seen_vehicles >= 3, "vehicle_seen for each stub: {seen_vehicles}");
    assert!(seen.iter().any(|(n, d)| n == "progress" && d.contains("\"arrival_s\":")), "progress events");

    // The plan flown, exported for QGroundControl.
    let plan_id = f["plan_id"].as_i64().unwrap();
    let plan = s.get_json(&format!("/v1/plans/{plan_id}"));
    assert_eq!(plan["source"], "flight");
    assert_eq!(plan["flight_id"].as_i64(), Some(id));
    for u in plan["plan"]["uavs"].as_array().unwrap() {
        let uid = u["id"].as_str().unwrap();
        let r = s.get(&format!("/v1/plans/{plan_id}/export?format=qgc&vehicle={uid}"));
        assert_eq!(r.status, 200, "{}", r.text());
        assert!(r.header("content-type").unwrap().starts_with("application/json"));
        check_qgc_plan(&r.json(), u["mission_items"].as_array().unwrap().len());
    }
    let m = s.get("/metrics").text();
    for line in [
        "rendezvous_uploads_total{result=\"verified\"} 3",
        "rendezvous_flights{status=\"arrived\"} 1",
        &format!("rendezvous_vehicles{{link=\"udpin:127.0.0.1:{}\"}} 3", s.udp_port.unwrap()),
    ] {
        assert!(m.lines().any(|l| l == line), "metrics have {line}:\n{m}");
    }
    assert!(m.contains("rendezvous_plan_duration_seconds_count 1"), "{m}");
    let vehicles = s.get_json("/v1/vehicles");
    assert_eq!(vehicles.as_array().unwrap().len(), 3);
    assert!(vehicles[0]["last_seen_s"].as_f64().unwrap() < 2.0);
    assert_eq!(s.get_json("/v1/vehicles/2")["system"], 2);

    check_page(dir.path(), &s, id);

    s.signal("-TERM");
    assert_eq!(s.wait_exit(Duration::from_secs(15)).code(), Some(0), "{}", s.log());
    drop(stubs);

    // 2. Same store: a flight killed in the air.
    let mut s = start(ServerOpts::new(dir.path()));
    assert_eq!(s.get_json(&format!("/v1/flights/{id}"))["status"], "arrived", "the finished flight survived");
    let stubs = Stubs::launch(&paper, s.udp_port.unwrap(), SPEEDUP);
    let second = s.post_mission("/v1/flights?wait=30", &paper).json()["id"].as_i64().unwrap();
    let flying = poll(&s, &format!("/v1/flights/{second}"), Duration::from_secs(60), |v| {
        v["status"] == "flying" || v["status"] == "failed"
    });
    assert_eq!(flying["status"], "flying", "{flying}");
    s.signal("-KILL");
    s.wait_exit(Duration::from_secs(5));
    drop(stubs);

    let s = start(ServerOpts::new(dir.path()));
    let f2 = s.get_json(&format!("/v1/flights/{second}"));
    assert_eq!(f2["status"], "interrupted", "{f2}");
    assert!(f2["error"].as_str().unwrap().contains("flying"), "{f2}");
    assert!(f2["uavs"].as_array().unwrap().iter().all(|u| u["status"] == "interrupted"), "{f2}");
    // Everything else is served as before.
    let first = s.get_json(&format!("/v1/flights/{id}"));
    assert_eq!(first, f, "the first flight, unchanged");
    assert_eq!(s.get_json(&format!("/v1/plans/{plan_id}"))["plan"], plan["plan"]);
    let second_plan = f2["plan_id"].as_i64().unwrap();
    assert_eq!(s.get(&format!("/v1/plans/{second_plan}/export?format=svg")).status, 200);
    let list = s.get_json("/v1/flights");
    assert_eq!(list.as_array().unwrap().len(), 2);
    assert!(s.get("/metrics").text().contains("rendezvous_flights{status=\"interrupted\"} 1"));

    // 3. An abort in the air: every UAV acknowledges RTL (the default `on_abort`).
    let _stubs = Stubs::launch(&paper, s.udp_port.unwrap(), SPEEDUP);
    let third = s.post_mission("/v1/flights?wait=30", &paper).json()["id"].as_i64().unwrap();
    let flying = poll(&s, &format!("/v1/flights/{third}"), Duration::from_secs(60), |v| {
        v["status"] == "flying" || v["status"] == "failed"
    });
    assert_eq!(flying["status"], "flying", "{flying}");
    let r = s.post(&format!("/v1/flights/{third}/abort"), "application/json", b"");
    assert_eq!(r.status, 200, "{}", r.text());
    let a = r.json();
    assert_eq!(a["status"], "aborted", "{a}");
    assert!(a["error"].is_null(), "every UAV acknowledged: {a}");
    assert!(a["uavs"].as_array().unwrap().iter().all(|u| u["status"] == "aborted"), "{a}");
    const ARDUPLANE_RTL: u64 = 11;
    poll(&s, "/v1/vehicles", Duration::from_secs(10), |v| {
        v.as_array().unwrap().iter().all(|x| x["custom_mode"].as_u64() == Some(ARDUPLANE_RTL))
    });
    let kinds = s.get_json(&format!("/v1/flights/{third}/events"));
    assert!(kinds.as_array().unwrap().iter().any(|e| e["kind"] == "abort"), "{kinds}");
}

/// A start refused by one aircraft, through the API (issue 19): the flight ends `aborted`
/// with the reason (which aircraft refused, and that every UAV was commanded RTL,
/// acknowledged and shown), and every vehicle is in RTL.
#[test]
fn a_start_refused_by_one_aircraft_aborts_the_flight_for_all() {
    let dir = tempfile::tempdir().unwrap();
    let paper = mission("paper-3uav.toml");
    let s = start(ServerOpts::new(dir.path()));
    let _stubs = Stubs::launch_with(&paper, s.udp_port.unwrap(), SPEEDUP, &["--args-for", "uav2=--refuse-mode AUTO"]);
    let r = s.post_mission("/v1/flights?wait=30", &paper);
    assert_eq!(r.status, 202, "{}", r.text());
    let id = r.json()["id"].as_i64().unwrap();
    let f = poll(&s, &format!("/v1/flights/{id}"), FLIGHT_TIMEOUT, |v| {
        v["status"].as_str().is_some_and(|s| ["arrived", "failed", "aborted"].contains(&s))
    });
    assert_eq!(f["status"], "aborted", "{f}\n{}", s.log());
    let err = f["error"].as_str().unwrap();
    assert!(err.contains("start failed") && err.contains("uav2 (sysid 2)"), "{err}");
    assert!(err.contains("every UAV commanded RTL: uav1, uav2, uav3 in RTL (acknowledged and shown)"), "{err}");
    println!("flight {id} aborted: {err}");
    assert!(f["uavs"].as_array().unwrap().iter().all(|u| u["arrival_s"].is_null()), "{f}");
    const ARDUPLANE_RTL: u64 = 11;
    poll(&s, "/v1/vehicles", Duration::from_secs(10), |v| {
        v.as_array().unwrap().iter().all(|x| x["custom_mode"].as_u64() == Some(ARDUPLANE_RTL))
    });
    let m = s.get("/metrics").text();
    assert!(m.lines().any(|l| l == "rendezvous_flights{status=\"aborted\"} 1"), "{m}");
}
