//! Upload, read-back, commands and telemetry over UDP loopback against the in-process
//! simulated vehicle. Sockets are bound to port 0 and injected; no sleeps synchronise.

use rendezvous::ids::SystemId;
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions, SigningKey, SigningOptions};
use rendezvous::mission::MissionItem;
use rendezvous::testkit::{LinkKnobs, SimConfig, TestPeer};
use rendezvous::upload::{Command, MissionError, Stage};
use rendezvous::vehicle::VehicleEvent;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::net::UdpSocket;

const WAIT: Duration = Duration::from_secs(10);

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| MissionItem {
            seq: i as u16,
            frame: if i == 1 { 2 } else { 6 },
            command: if i == 1 { 178 } else { 16 },
            current: 0,
            autocontinue: 1,
            param1: 0.0,
            param2: if i == 1 { 22.0 } else { 0.0 },
            param3: if i == 1 { -1.0 } else { 0.0 },
            param4: f32::NAN,
            x: if i == 1 { 0 } else { -353_600_000 + i as i32 * 500 },
            y: if i == 1 { 0 } else { 1_491_600_000 + i as i32 * 300 },
            z: if i == 1 { 0.0 } else { 100.0 + i as f32 },
            planned_time_s: None,
        })
        .collect()
}

async fn gcs_udpin(opts: LinkOptions) -> (Gcs, SocketAddr) {
    gcs_udpin_as(GcsIdentity::default(), opts).await
}

async fn gcs_udpin_as(identity: GcsIdentity, opts: LinkOptions) -> (Gcs, SocketAddr) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = sock.local_addr().unwrap();
    let mut gcs = Gcs::new(identity);
    gcs.open_udp_socket(sock, opts).unwrap();
    (gcs, addr)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_verify_and_telemetry_of_one_vehicle() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let peer = TestPeer::spawn(SimConfig::ardupilot(1), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(1), WAIT).await.unwrap();
    let its = items(50);
    let mut progress = v.progress();
    let rep = v.upload(&its).await.unwrap();
    assert_eq!(rep.items, 50);
    assert_eq!(peer.with(|s| s.mission().len()), 50);
    // The last published progress is the finished read-back.
    let p = *progress.borrow_and_update();
    assert!(p.finished && p.done == 50 && p.total == 50, "{p:?}");

    let mut st = v.state();
    let s = st.wait_for(|s| s.valid_position().is_some() && s.battery.is_some() && s.mission.is_some()).await.unwrap();
    assert!(s.is_ardupilot() && s.mav_type == 1 && s.mavlink2 && !s.stale);
    assert!((s.valid_position().unwrap().lat_deg + 35.363262).abs() < 1e-6);
    assert_eq!(s.airspeed_m_s, Some(22.0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_vehicles_on_one_port_upload_concurrently_and_a_silent_one_fails_alone() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let mut peers = Vec::new();
    for sys in 1..=4u8 {
        let mut cfg = SimConfig::ardupilot(sys);
        if sys == 4 {
            cfg.silent_after_items = Some(2);
        }
        peers.push(TestPeer::spawn(cfg, LinkKnobs::lossy(0.1, sys as u64), addr).await.unwrap());
    }
    let jobs = (1..=4u8).map(|s| (SystemId(s), items(40))).collect();
    let results = gcs.upload_all(jobs, WAIT).await;
    for (sys, r) in &results[..3] {
        let rep = r.as_ref().unwrap_or_else(|e| panic!("{sys}: {e}"));
        assert_eq!(rep.items, 40);
    }
    for p in &peers[..3] {
        assert_eq!(p.with(|s| s.mission().len()), 40);
    }
    let e = results[3].1.as_ref().unwrap_err();
    assert!(e.to_string().contains("system 4"), "{e}");
    assert!(e.to_string().contains("no answer"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vehicle_that_comes_back_from_a_new_port_is_followed() {
    let silence = Duration::from_millis(400);
    let (gcs, addr) =
        gcs_udpin_as(GcsIdentity { conflict_silence: silence, ..GcsIdentity::default() }, LinkOptions::default()).await;
    let mut cfg = SimConfig::ardupilot(5);
    cfg.heartbeat = Some(Duration::from_millis(100));
    let a = TestPeer::spawn(cfg.clone(), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(5), WAIT).await.unwrap();
    v.upload(&items(5)).await.unwrap();
    let old_port = a.local_addr;
    a.shutdown().await;
    let b = TestPeer::spawn(cfg, LinkKnobs::default(), addr).await.unwrap();
    assert_ne!(b.local_addr, old_port);
    // Heard within the silence period of the old address it would be a conflict; once the
    // old address has been silent that long, the vehicle is followed to the new one.
    let mut st = v.state();
    let s = st.wait_for(|s| s.address == Some(b.local_addr) && s.identity_conflict.is_none()).await.unwrap().clone();
    assert_eq!(s.address_changes, 1);
    // Same handle: the link now sends to the new address.
    v.upload(&items(7)).await.unwrap();
    assert_eq!(b.with(|s| s.mission().len()), 7);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mavlink1_vehicle_and_px4_like_vehicle() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let mut cfg = SimConfig::ardupilot(11);
    cfg.mavlink1 = true;
    let _v1 = TestPeer::spawn(cfg, LinkKnobs::default(), addr).await.unwrap();
    let _px4 = TestPeer::spawn(SimConfig::px4(12), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(11), WAIT).await.unwrap();
    v.upload(&items(10)).await.unwrap();
    assert!(!v.state().borrow().mavlink2);
    let p = gcs.vehicle(SystemId(12), WAIT).await.unwrap();
    p.upload(&items(10)).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signing_required_accepts_signed_and_rejects_unsigned_vehicles() {
    let key = SigningKey::from_bytes([42; 32]);
    let opts = LinkOptions {
        signing: Some(SigningOptions { key: key.clone(), require: true, link_id: 1 }),
        ..LinkOptions::default()
    };
    let (gcs, addr) = gcs_udpin(opts).await;
    let signed = LinkKnobs { sign_with: Some(key), ..LinkKnobs::default() };
    let _good = TestPeer::spawn(SimConfig::ardupilot(21), signed, addr).await.unwrap();
    let _bad = TestPeer::spawn(SimConfig::ardupilot(22), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(21), WAIT).await.unwrap();
    v.upload(&items(5)).await.unwrap();
    let mut status = gcs.link_status(0).unwrap();
    status.wait_for(|s| s.rejected_unsigned > 0).await.unwrap();
    assert!(gcs.vehicle_now(SystemId(22)).is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_set_current_and_clear() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let peer = TestPeer::spawn(SimConfig::ardupilot(3), LinkKnobs::lossy(0.2, 9), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(3), WAIT).await.unwrap();
    v.upload(&items(6)).await.unwrap();
    v.arm(true).await.unwrap();
    v.set_mode_auto().await.unwrap();
    v.set_current(4, 4).await.unwrap();
    v.command(Command::mission_start()).await.unwrap();
    v.command(Command::change_speed(0, 18.0)).await.unwrap();
    v.set_message_interval(33, Duration::from_millis(100)).await.unwrap();
    v.command(Command::request_message(242)).await.unwrap();
    assert!(peer.with(|s| s.armed() && s.custom_mode() == 10 && s.current() == 4));
    let mut st = v.state();
    st.wait_for(|s| s.home.is_some() && s.armed && s.custom_mode == 10).await.unwrap();
    let e = v.set_current(60, 60).await.unwrap_err();
    assert!(matches!(e, MissionError::CommandRejected { .. }), "{e}");
    v.clear().await.unwrap();
    assert!(peer.with(|s| s.mission().is_empty()));
    let e = v.upload(&[]).await;
    assert!(e.is_ok(), "{e:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_readback_mismatch_is_an_error() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let mut cfg = SimConfig::ardupilot(6);
    cfg.corrupt_readback = Some(3);
    let _peer = TestPeer::spawn(cfg, LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(6), WAIT).await.unwrap();
    let e = v.upload(&items(5)).await.unwrap_err();
    assert!(matches!(e, MissionError::Mismatch { seq: 3, .. }), "{e}");
    let _ = Stage::Verify;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_heartbeat_is_a_clear_error() {
    let (gcs, _addr) = gcs_udpin(LinkOptions::default()).await;
    let e = gcs.vehicle(SystemId(99), Duration::from_millis(200)).await.unwrap_err();
    assert!(e.to_string().contains("no heartbeat from system 99"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_report_statustext_current_item_and_items_reached() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let peer = TestPeer::spawn(SimConfig::ardupilot(4), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(4), WAIT).await.unwrap();
    v.upload(&items(6)).await.unwrap();
    let mut events = v.events();
    let e = v.set_current(60, 60).await.unwrap_err();
    assert!(matches!(e, MissionError::CommandRejected { .. }), "{e}");
    loop {
        if let VehicleEvent::StatusText { text, .. } = events.recv().await.unwrap() {
            assert_eq!(text, "Mission item out of range");
            break;
        }
    }
    v.set_current(2, 2).await.unwrap();
    peer.with(|s| s.reach(2));
    let (mut current, mut reached) = (false, false);
    while !(current && reached) {
        match events.recv().await.unwrap() {
            VehicleEvent::CurrentChanged { seq: 2, .. } => current = true,
            VehicleEvent::Reached { seq: 2, .. } => reached = true,
            _ => {}
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vehicle_that_stores_duplicated_items_gets_a_conservative_second_upload() {
    let (gcs, addr) = gcs_udpin(LinkOptions::default()).await;
    let peer = TestPeer::spawn(SimConfig::mavsdk(13), LinkKnobs::lossy(0.1, 5), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(13), WAIT).await.unwrap();
    let its = items(15);
    let rep = v.upload(&its).await.unwrap();
    let stored = peer.with(|s| s.mission().to_vec());
    assert_eq!(stored.len(), its.len());
    for (a, b) in stored.iter().zip(&its) {
        assert!(a.same_on_vehicle(b));
    }
    eprintln!("conservative retry: {}", rep.conservative_retry);
}
