//! A spoofed system id must not capture a vehicle (issue 14): a second sender using a live
//! vehicle's system id from another port is an identity conflict (first address kept,
//! uploads and commands refused, its frames never reach the vehicle's state, the mission
//! never goes to it), with and without MAVLink 2 signing. Also: vehicles whose HEARTBEAT
//! holds enum values the dialect does not know are still listed, out-of-range telemetry
//! is never a valid position, and system ids 0 and 255 are not vehicles.
//!
//! The vehicles are the in-process simulated ArduPilot (`testkit`); the spoofer is the
//! same simulator with the real vehicle's system id (so it answers the mission protocol,
//! as the did), at 10,10 and 9999 m, sending 50 times a second.

use mavlink::MavHeader;
use mavlink::dialects::common::*;
use rendezvous::ids::SystemId;
use rendezvous::link::codec::encode_v2;
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions, LinkStatus, Signing, SigningKey, SigningOptions};
use rendezvous::mission::MissionItem;
use rendezvous::testkit::{LinkKnobs, SimConfig, TestPeer};
use rendezvous::upload::MissionError;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::net::UdpSocket;

const WAIT: Duration = Duration::from_secs(10);
const SPOOF_HOME: (i32, i32, f32) = (100_000_000, 100_000_000, 9999.0);

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| MissionItem {
            param4: f32::NAN,
            ..MissionItem::nav_waypoint(i as u16, 6, -353_600_000 + i as i32 * 50, 1_491_600_000, 100.0)
        })
        .collect()
}

fn real(sys: u8) -> SimConfig {
    let mut c = SimConfig::ardupilot(sys);
    c.heartbeat = Some(Duration::from_millis(100));
    c
}

fn spoofer(sys: u8) -> SimConfig {
    let mut c = SimConfig::ardupilot(sys);
    c.heartbeat = Some(Duration::from_millis(20));
    c.home = SPOOF_HOME;
    c
}

fn identity(silence_ms: u64) -> GcsIdentity {
    GcsIdentity {
        conflict_silence: Duration::from_millis(silence_ms),
        stale_after: Duration::from_secs(1),
        ..GcsIdentity::default()
    }
}

async fn gcs_udpin(identity: GcsIdentity, opts: LinkOptions) -> (Gcs, SocketAddr) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = sock.local_addr().unwrap();
    let mut gcs = Gcs::new(identity);
    gcs.open_udp_socket(sock, opts).unwrap();
    (gcs, addr)
}

fn signed(key: &SigningKey) -> LinkOptions {
    LinkOptions {
        signing: Some(SigningOptions { key: key.clone(), require: true, link_id: 1 }),
        ..LinkOptions::default()
    }
}

fn status(gcs: &Gcs) -> LinkStatus {
    gcs.link_status(0).unwrap().borrow().clone()
}

/// Follow the vehicle's state for `beats` more heartbeats of the real vehicle, checking
/// every published change: position and home stay the real vehicle's (south of the
/// equator; the spoofer is at 10 N).
async fn state_stays_real(v: &rendezvous::vehicle::VehicleHandle, beats: u64) {
    let mut st = v.state();
    let h0 = st.borrow().heartbeats;
    loop {
        {
            let s = st.borrow_and_update();
            assert!(s.position.is_none_or(|p| p.lat_deg < 0.0), "spoofed position reached the state: {s:?}");
            assert!(s.home.is_none_or(|h| h.lat_deg < 0.0), "spoofed home reached the state: {s:?}");
            if s.heartbeats >= h0 + beats {
                return;
            }
        }
        st.changed().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_spoofer_from_another_port_cannot_capture_a_live_vehicle() {
    let (gcs, addr) = gcs_udpin(identity(1000), LinkOptions::default()).await;
    let vehicle = TestPeer::spawn(real(7), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    let mut st = v.state();
    st.wait_for(|s| s.valid_position().is_some() && s.home.is_some()).await.unwrap();
    let fake = TestPeer::spawn(spoofer(7), LinkKnobs::default(), addr).await.unwrap();
    let s = st.wait_for(|s| s.identity_conflict.is_some()).await.unwrap().clone();
    let c = s.identity_conflict.clone().unwrap();
    assert_eq!((c.kept, c.rival), (vehicle.local_addr, fake.local_addr));
    assert_eq!(s.address, Some(vehicle.local_addr));
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["identity_conflict"]["rival"], fake.local_addr.to_string(), "published as `vehicles --json` does");

    // Uploads and commands are refused with a typed error naming both addresses.
    let e = v.upload(&items(5)).await.unwrap_err();
    assert!(
        matches!(e, MissionError::IdentityConflict { kept, rival, .. } if kept == vehicle.local_addr && rival == fake.local_addr),
        "{e}"
    );
    assert!(matches!(v.arm(true).await, Err(MissionError::IdentityConflict { .. })));
    let all = gcs.upload_all(vec![(SystemId(7), items(5))], WAIT).await;
    let e = all[0].1.as_ref().unwrap_err().to_string();
    assert!(e.contains("system 7: identity conflict"), "{e}");

    // While both send, the state follows the real vehicle only.
    state_stays_real(&v, 5).await;
    let mut link = gcs.link_status(0).unwrap();
    let st_link = link.wait_for(|s| s.foreign_frames > 20).await.unwrap().clone();
    assert_eq!(st_link.identity_conflicts, 1, "{st_link:?}");
    // Nothing was ever sent to the spoofer; nothing reached the real vehicle either.
    assert_eq!((fake.stats().items_accepted, fake.stats().commands), (0, 0));
    assert!(fake.with(|s| s.mission().is_empty()));
    assert_eq!((vehicle.stats().items_accepted, vehicle.stats().commands), (0, 0));

    // The spoofer stops: one second later the conflict is over and the mission goes to
    // the real vehicle.
    fake.shutdown().await;
    st.wait_for(|s| s.identity_conflict.is_none()).await.unwrap();
    v.upload(&items(5)).await.unwrap();
    assert_eq!(vehicle.with(|s| s.mission().len()), 5);
    assert_eq!(v.state().borrow().address_changes, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_spoofer_that_appears_during_an_upload_never_gets_an_item() {
    let (gcs, addr) = gcs_udpin(identity(1000), LinkOptions::default()).await;
    // A slow vehicle: 2 ms each way, so 400 items take long enough.
    let knobs = LinkKnobs { delay: Duration::from_millis(2), ..LinkKnobs::default() };
    let vehicle = TestPeer::spawn(real(7), knobs, addr).await.unwrap();
    let v = gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    let mut progress = v.progress();
    let up = {
        let v = v.clone();
        tokio::spawn(async move { v.upload(&items(400)).await })
    };
    progress.wait_for(|p| p.done >= 20).await.unwrap();
    let fake = TestPeer::spawn(spoofer(7), LinkKnobs::default(), addr).await.unwrap();
    let e = up.await.unwrap().unwrap_err();
    assert!(matches!(e, MissionError::IdentityConflict { .. }), "{e}");
    assert_eq!(fake.stats().items_accepted, 0);
    assert!(fake.with(|s| s.mission().is_empty()));
    assert!(vehicle.stats().items_accepted >= 20);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_signing_a_sender_that_outlasts_the_silence_is_followed_and_it_shows() {
    // What signing is for: after the real vehicle has been silent for the conflict period,
    // an unsigned sender with its id is indistinguishable from the vehicle coming back
    // from a new port, and is followed; the state says so (address, address_changes).
    let (gcs, addr) = gcs_udpin(identity(500), LinkOptions::default()).await;
    let vehicle = TestPeer::spawn(real(7), LinkKnobs::default(), addr).await.unwrap();
    let v = gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    let mut st = v.state();
    st.wait_for(|s| s.valid_position().is_some()).await.unwrap();
    vehicle.with(|s| s.set_silent(true));
    let fake = TestPeer::spawn(spoofer(7), LinkKnobs::default(), addr).await.unwrap();
    let s = st.wait_for(|s| s.address == Some(fake.local_addr)).await.unwrap().clone();
    assert_eq!(s.address_changes, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_require_signing_spoofers_never_count_for_identity_or_state() {
    let key = SigningKey::from_bytes([42; 32]);
    // A frame signed with the real key before the vehicle started: a replay later.
    let mut replay = Vec::new();
    let replay_signer = Signing::new(key.clone(), 0, false);
    let spoofed_position = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        lat: SPOOF_HOME.0,
        lon: SPOOF_HOME.1,
        alt: 9_999_000,
        ..GLOBAL_POSITION_INT_DATA::DEFAULT
    });
    encode_v2(
        MavHeader { system_id: 7, component_id: 1, sequence: 0 },
        &spoofed_position,
        Some(&replay_signer),
        &mut replay,
    );

    let (gcs, addr) = gcs_udpin(identity(500), signed(&key)).await;
    let signed_knobs = LinkKnobs { sign_with: Some(key.clone()), ..LinkKnobs::default() };
    let vehicle = TestPeer::spawn(real(7), signed_knobs, addr).await.unwrap();
    let v = gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    let mut st = v.state();
    st.wait_for(|s| s.valid_position().is_some() && s.home.is_some()).await.unwrap();

    // Unsigned, and signed with another key, from other ports; and the replay.
    let unsigned = TestPeer::spawn(spoofer(7), LinkKnobs::default(), addr).await.unwrap();
    let wrong = LinkKnobs { sign_with: Some(SigningKey::from_bytes([1; 32])), ..LinkKnobs::default() };
    let wrong_key = TestPeer::spawn(spoofer(7), wrong, addr).await.unwrap();
    let replayer = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    for _ in 0..5 {
        replayer.send_to(&replay, addr).await.unwrap();
    }
    let mut link = gcs.link_status(0).unwrap();
    link.wait_for(|s| s.rejected_unsigned > 20 && s.rejected_bad_signature > 25).await.unwrap();
    state_stays_real(&v, 5).await;
    assert!(v.state().borrow().identity_conflict.is_none(), "unsigned frames do not even make a conflict");

    // The real vehicle falls silent: the spoofers still are nobody.
    vehicle.with(|s| s.set_silent(true));
    let s = st.wait_for(|s| s.stale).await.unwrap().clone();
    assert_eq!((s.address, s.address_changes), (Some(vehicle.local_addr), 0));
    assert!(s.position.unwrap().lat_deg < 0.0 && s.identity_conflict.is_none());
    assert_eq!(status(&gcs).identity_conflicts, 0);

    // It comes back; the mission goes to it and to nobody else.
    vehicle.with(|s| s.set_silent(false));
    st.wait_for(|s| !s.stale).await.unwrap();
    v.upload(&items(6)).await.unwrap();
    assert_eq!(vehicle.with(|s| s.mission().len()), 6);
    for p in [&unsigned, &wrong_key] {
        assert_eq!(p.stats().items_accepted, 0);
    }
}

async fn send(sock: &UdpSocket, to: SocketAddr, sys: u8, msg: &MavMessage) {
    let mut b = Vec::new();
    encode_v2(MavHeader { system_id: sys as u32, component_id: 1, sequence: 0 }, msg, None, &mut b);
    sock.send_to(&b, to).await.unwrap();
}

/// HEARTBEAT of system 7 with `type` 99 and `system_status` 255 (custom_mode 10,
/// autopilot 3, base_mode 0x81), exactly as pymavlink 2.4 packs it.
const HEARTBEAT_TYPE_99: [u8; 21] = [
    0xFD, 0x09, 0x00, 0x00, 0x00, 0x07, 0x01, 0x00, 0x00, 0x00, 0x0A, 0x00, 0x00, 0x00, 0x63, 0x03, 0x81, 0xFF, 0x03,
    0x1D, 0x49,
];

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        ..HEARTBEAT_DATA::DEFAULT
    })
}

/// The garbage telemetry of the issue: lat 214.75, heading 492, groundspeed 1e38.
fn garbage_telemetry() -> Vec<MavMessage> {
    vec![
        MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            ..GPS_RAW_INT_DATA::DEFAULT
        }),
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat: 2_147_483_647,
            lon: 100_000_000,
            hdg: 49_200,
            ..GLOBAL_POSITION_INT_DATA::DEFAULT
        }),
        MavMessage::VFR_HUD(VFR_HUD_DATA { groundspeed: 1e38, airspeed: 20.0, ..VFR_HUD_DATA::DEFAULT }),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_enum_values_out_of_range_telemetry_and_reserved_sysids() {
    let (gcs, addr) = gcs_udpin(GcsIdentity::default(), LinkOptions::default()).await;
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    sock.send_to(&HEARTBEAT_TYPE_99, addr).await.unwrap();
    let v = gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    for m in garbage_telemetry() {
        send(&sock, addr, 7, &m).await;
    }
    // Vehicles claiming the broadcast id and the ground-station id.
    let other = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    send(&other, addr, 0, &heartbeat()).await;
    send(&other, addr, 255, &heartbeat()).await;
    sock.send_to(&HEARTBEAT_TYPE_99, addr).await.unwrap();
    let mut st = v.state();
    let s = st.wait_for(|s| s.heartbeats >= 2 && s.groundspeed_m_s.is_none() && s.position.is_some()).await.unwrap();
    assert_eq!((s.mav_type, s.autopilot, s.system_status, s.custom_mode), (99, 3, 255, 10));
    assert!(s.has_3d_fix() && s.valid_position().is_none(), "{s:?}");
    assert_eq!(s.airspeed_m_s, Some(20.0));
    assert!(s.invalid_samples >= 2);
    drop(s);
    let table: Vec<u8> = gcs.vehicles().borrow().keys().map(|(s, _)| s.0).collect();
    assert_eq!(table, vec![7]);
    let mut link = gcs.link_status(0).unwrap();
    link.wait_for(|s| s.rejected_sysid >= 1 && s.lenient_decodes >= 2).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn floods_are_counted_and_the_receive_buffer_is_raised() {
    let (gcs, addr) = gcs_udpin(GcsIdentity::default(), LinkOptions::default()).await;
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    sock.send_to(&vec![0xFD; 65_000], addr).await.unwrap();
    sock.send_to(&HEARTBEAT_TYPE_99, addr).await.unwrap();
    gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    let mut link = gcs.link_status(0).unwrap();
    let s = link.wait_for(|s| s.oversize_datagrams == 1).await.unwrap().clone();
    assert_eq!(s.garbage_bytes, 0, "dropped unparsed: {s:?}");
    if cfg!(target_os = "linux") {
        let got = s.recv_buffer_bytes.unwrap() as usize;
        assert!(
            rendezvous::link::udp::recv_buffer_granted(rendezvous::link::udp::DEFAULT_RECV_BUFFER, got)
                || got > 200_000,
            "{s:?}"
        );
        // Where the kernel lists its UDP sockets (not in gVisor sandboxes), drops are read.
        let listed = std::fs::read_to_string("/proc/net/udp").map(|t| t.lines().count() > 1).unwrap_or(false);
        if listed {
            assert!(s.kernel_drops.is_some(), "{s:?}");
        }
    }
    // With the size guard off, the same datagram is parsed as garbage, in linear time.
    let opts = LinkOptions { max_datagram: 65_536, ..LinkOptions::default() };
    let (gcs, addr) = gcs_udpin(GcsIdentity::default(), opts).await;
    sock.send_to(&vec![0xFD; 65_000], addr).await.unwrap();
    sock.send_to(&HEARTBEAT_TYPE_99, addr).await.unwrap();
    gcs.vehicle(SystemId(7), WAIT).await.unwrap();
    let mut link = gcs.link_status(0).unwrap();
    link.wait_for(|s| s.garbage_bytes == 65_000).await.unwrap();
}

/// A UDP port that is free now (for the binary, which binds it itself).
fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_upload_command_exits_1_on_an_identity_conflict() {
    let port = free_port();
    let gcs: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    // Two vehicles with id 7, both sending before the GCS listens, slow enough that the
    // conflict is seen long before the upload could finish.
    let knobs = LinkKnobs { delay: Duration::from_millis(2), ..LinkKnobs::default() };
    let mut cfg = real(7);
    cfg.heartbeat = Some(Duration::from_millis(10));
    let a = TestPeer::spawn(cfg.clone(), knobs.clone(), gcs).await.unwrap();
    let b = TestPeer::spawn(cfg, knobs, gcs).await.unwrap();
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.json");
    let its: Vec<_> = items(300).iter().map(|i| serde_json::to_value(i).unwrap()).collect();
    let doc = serde_json::json!({"schema": 1, "mission": "c", "origin": {"lat": 0.0, "lon": 0.0, "alt_m": 0.0},
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}, "target": [0.0, 0.0, 0.0],
        "uavs": [{"id": "uav7", "sysid": 7, "candidates": [], "mission_items": its}]});
    std::fs::write(&plan, doc.to_string()).unwrap();
    let mut cmd = tokio::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    let link = format!("udpin:{gcs}");
    cmd.args(["upload", plan.to_str().unwrap(), "--link", &link, "--wait", "10", "--conflict-silence", "30"])
        .kill_on_drop(true);
    let out = tokio::time::timeout(Duration::from_secs(60), cmd.output()).await.unwrap().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stdout.contains("uav7 (system 7): FAILED: system 7: identity conflict"), "{stdout}");
    assert!(stderr.contains("identity conflict: heard from"), "the WARN names both addresses: {stderr}");
    assert!(a.stats().uploads_completed + b.stats().uploads_completed == 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vehicles_lists_unknown_types_as_numbers_and_not_sysids_0_or_255() {
    let server = std::sync::Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let at = server.local_addr().unwrap();
    let mut cmd = tokio::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    let link = format!("udpout:{at}");
    cmd.args(["vehicles", "--link", &link, "--wait", "1.5", "--json"]).kill_on_drop(true);
    let child = tokio::spawn(async move { cmd.output().await.unwrap() });
    // Answer the GCS (its heartbeat tells us where it is) like a router with three systems.
    let mut buf = [0u8; 512];
    let (_, gcs) = server.recv_from(&mut buf).await.unwrap();
    let feeder = {
        let server = server.clone();
        tokio::spawn(async move {
            loop {
                server.send_to(&HEARTBEAT_TYPE_99, gcs).await.unwrap();
                for m in garbage_telemetry() {
                    send(&server, gcs, 7, &m).await;
                }
                send(&server, gcs, 0, &heartbeat()).await;
                send(&server, gcs, 255, &heartbeat()).await;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
    };
    let out = tokio::time::timeout(Duration::from_secs(30), child).await.unwrap().unwrap();
    feeder.abort();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let listed: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(listed.len(), 1, "{stdout}");
    let v = &listed[0];
    assert_eq!(
        (v["system"].as_u64(), v["mav_type"].as_u64(), v["system_status"].as_u64()),
        (Some(7), Some(99), Some(255))
    );
    assert_eq!(v["position"]["valid"], false, "{v}");
    assert_eq!(v["groundspeed_m_s"], serde_json::Value::Null, "{v}");
    assert!(v["invalid_samples"].as_u64().unwrap() >= 2, "{v}");
    assert_eq!(v["identity_conflict"], serde_json::Value::Null);
}
