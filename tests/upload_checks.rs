//! `rendezvous upload` checks the plan before anything is sent: NaN altitudes (`"z":
//! null`), latitudes out of range, `current` on every item, two UAVs with one system id
//! are exit 2, name the UAV, item and field, and the vehicle receives nothing.

use rendezvous::testkit::{LinkKnobs, SimConfig, TestPeer};
use serde_json::{Value, json};
use std::time::Duration;

fn plan(uavs: &[(&str, u8)], items: usize) -> Value {
    let uavs: Vec<_> = uavs
        .iter()
        .map(|(id, s)| {
            let its: Vec<_> = (0..items)
                .map(|i| {
                    json!({"seq": i, "frame": 6, "command": 16, "current": 0, "autocontinue": 1,
                        "param1": 0.0, "param2": 2.0, "param3": 0.0, "param4": null,
                        "x": 223_000_000 + i as i32 * 10, "y": 873_000_000, "z": 120.0})
                })
                .collect();
            json!({"id": id, "sysid": s, "candidates": [], "mission_items": its})
        })
        .collect();
    json!({"schema": 1, "mission": "checks", "origin": {"lat": 22.3, "lon": 87.3, "alt_m": 0.0},
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}, "target": [0.0, 0.0, 0.0], "uavs": uavs})
}

/// Run `upload` on `doc` against a simulated vehicle 7; the vehicle's accepted items after.
async fn upload(doc: &Value) -> (Option<i32>, String, u32, usize) {
    let peer = TestPeer::spawn_server(SimConfig::ardupilot(7), LinkKnobs::default()).await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plan.json");
    std::fs::write(&path, doc.to_string()).unwrap();
    let link = format!("udpout:{}", peer.local_addr);
    let mut cmd = tokio::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.args(["upload", path.to_str().unwrap(), "--link", &link, "--wait", "5"]).kill_on_drop(true);
    let out = tokio::time::timeout(Duration::from_secs(30), cmd.output()).await.expect("upload hangs").unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code(), text, peer.stats().items_accepted, peer.with(|s| s.mission().len()))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_good_plan_goes_up() {
    let (code, text, accepted, stored) = upload(&plan(&[("uav7", 7)], 4)).await;
    assert_eq!(code, Some(0), "{text}");
    assert_eq!((accepted, stored), (4, 4));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_null_altitude_is_refused_and_nothing_is_sent() {
    let mut doc = plan(&[("uav7", 7)], 4);
    doc["uavs"][0]["mission_items"][2]["z"] = Value::Null;
    let (code, text, accepted, stored) = upload(&doc).await;
    assert_eq!(code, Some(2), "{text}");
    assert!(
        text.contains("UAV uav7: item 2: `z`: is NaN (null in the plan): NAV_WAYPOINT needs an altitude"),
        "{text}"
    );
    assert!(text.contains("nothing sent"), "{text}");
    assert_eq!((accepted, stored), (0, 0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn latitude_200_is_refused() {
    let mut doc = plan(&[("uav7", 7)], 4);
    doc["uavs"][0]["mission_items"][1]["x"] = json!(2_000_000_000);
    let (code, text, accepted, _) = upload(&doc).await;
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("UAV uav7: item 1: `x`: latitude 200.0000000 degrees is outside -90..90"), "{text}");
    assert_eq!(accepted, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn current_on_every_item_is_refused() {
    let mut doc = plan(&[("uav7", 7)], 4);
    for it in doc["uavs"][0]["mission_items"].as_array_mut().unwrap() {
        it["current"] = json!(1);
    }
    let (code, text, accepted, _) = upload(&doc).await;
    assert_eq!(code, Some(2), "{text}");
    for i in 1..4 {
        assert!(text.contains(&format!("UAV uav7: item {i}: `current`: is 1: only item 0")), "{text}");
    }
    assert!(!text.contains("item 0: `current`"), "{text}");
    assert_eq!(accepted, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_uavs_with_one_sysid_are_refused() {
    let (code, text, accepted, _) = upload(&plan(&[("uav7", 7), ("other", 7)], 3)).await;
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("UAV other: `sysid`: 7 is also UAV uav7's"), "{text}");
    assert_eq!(accepted, 0);
    // Also when only one of them is selected: the plan itself is wrong.
    let (code, text, _, _) = upload(&plan(&[("uav7", 7), ("other", 7), ("gcs", 255)], 3)).await;
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("UAV gcs: `sysid`: 255 is not a vehicle system id"), "{text}");
}

#[test]
fn the_library_refuses_the_same_items_before_sending() {
    use rendezvous::mission::MissionItem;
    use rendezvous::upload::MissionError;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = sock.local_addr().unwrap();
        let mut gcs = rendezvous::link::Gcs::new(rendezvous::link::GcsIdentity::default());
        gcs.open_udp_socket(sock, rendezvous::link::LinkOptions::default()).unwrap();
        let peer = TestPeer::spawn(SimConfig::ardupilot(3), LinkKnobs::default(), addr).await.unwrap();
        let v = gcs.vehicle(rendezvous::ids::SystemId(3), Duration::from_secs(10)).await.unwrap();
        let mut items: Vec<_> = (0..3).map(|i| MissionItem::nav_waypoint(i, 6, 0, 0, 100.0)).collect();
        items[1].z = f32::NAN;
        let e = v.upload(&items).await.unwrap_err();
        assert!(matches!(e, MissionError::Invalid(_)), "{e}");
        assert!(e.to_string().contains("item 1: `z`"), "{e}");
        assert_eq!(peer.stats().items_accepted, 0);
    });
}

#[test]
fn planned_missions_pass_the_checks() {
    use rendezvous::mission::build::build_missions;
    use rendezvous::mission::check::{MissionToCheck, check_missions};
    use rendezvous::plan::flyable_plan;
    use rendezvous::scenario::{AfterArrival, AltitudeFrame, Scenario};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("missions");
    for (name, after, alt) in [
        ("paper-3uav.toml", AfterArrival::Loiter, AltitudeFrame::Relative),
        ("buildings-3uav.toml", AfterArrival::Rtl, AltitudeFrame::Amsl),
    ] {
        let mut s = Scenario::load(&root.join(name)).unwrap();
        s.after_arrival = after;
        s.altitude_frame = alt;
        let plan = flyable_plan(&s, s.k).unwrap();
        let missions = build_missions(&s, &rendezvous::plandoc::mission_inputs(&s, &plan, &[])).unwrap();
        let mut doc = rendezvous::plandoc::plan_doc(&s, &plan);
        rendezvous::plandoc::attach_missions(&mut doc, &missions);
        let ms: Vec<_> =
            doc.uavs.iter().map(|u| MissionToCheck { id: &u.id, sysid: u.sysid, items: &u.mission_items }).collect();
        if let Err(e) = check_missions(&ms) {
            panic!("{name}: {e}");
        }
    }
}
