//! The async layer on a paused tokio clock: long protocol timeouts and staleness run in
//! virtual time, so the tests are fast and deterministic about durations.

use rendezvous::ids::SystemId;
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions};
use rendezvous::mission::MissionItem;
use rendezvous::testkit::{LinkKnobs, SimConfig, TestPeer};
use rendezvous::upload::{MissionError, Stage};
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::Instant;

fn items(n: usize) -> Vec<MissionItem> {
    (0..n).map(|i| MissionItem::nav_waypoint(i as u16, 6, 10 * i as i32, 20 * i as i32, 50.0)).collect()
}

async fn setup(cfg: SimConfig) -> (Gcs, TestPeer) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = sock.local_addr().unwrap();
    let mut gcs = Gcs::new(GcsIdentity::default());
    gcs.open_udp_socket(sock, LinkOptions::default()).unwrap();
    let peer = TestPeer::spawn(cfg, LinkKnobs::default(), addr).await.unwrap();
    (gcs, peer)
}

#[tokio::test(start_paused = true)]
async fn a_vehicle_silent_after_its_heartbeat_fails_the_upload_after_qgc_like_retries() {
    let (gcs, peer) = setup(SimConfig::ardupilot(1)).await;
    let v = gcs.vehicle(SystemId(1), Duration::from_secs(5)).await.unwrap();
    peer.with(|s| s.set_silent(true));
    let t0 = Instant::now();
    let e = v.upload(&items(10)).await.unwrap_err();
    let took = t0.elapsed();
    match &e {
        MissionError::Timeout { stage: Stage::Upload, retries, .. } => assert!(*retries >= 5, "{e}"),
        _ => panic!("{e}"),
    }
    // 250 ms .. 1.5 s backoff, then 5 misses at the 1.5 s ack timeout.
    assert!(took >= Duration::from_secs(8) && took <= Duration::from_secs(12), "{took:?}");
}

#[tokio::test(start_paused = true)]
async fn a_vehicle_is_stale_after_five_missed_heartbeats_and_fresh_again_after_one() {
    let (gcs, peer) = setup(SimConfig::ardupilot(2)).await;
    let v = gcs.vehicle(SystemId(2), Duration::from_secs(5)).await.unwrap();
    let mut st = v.state();
    st.wait_for(|s| s.heartbeats >= 2).await.unwrap();
    assert!(!st.borrow().stale);
    peer.with(|s| s.set_silent(true));
    let t0 = Instant::now();
    st.wait_for(|s| s.stale).await.unwrap();
    let took = t0.elapsed();
    assert!(took >= Duration::from_secs(4) && took <= Duration::from_secs(7), "{took:?}");
    peer.with(|s| s.set_silent(false));
    st.wait_for(|s| !s.stale).await.unwrap();
}

#[tokio::test(start_paused = true)]
async fn a_vehicle_that_cancels_on_its_own_timeout_is_reported() {
    // The vehicle stops hearing us mid-upload (we keep hearing it), re-requests every 1 s
    // and cancels after 8 s like ArduPilot: the error names OPERATION_CANCELLED, unless
    // our own retries gave up first.
    let mut cfg = SimConfig::ardupilot(3);
    cfg.reject_item = Some((4, mavlink::dialects::common::MavMissionResult::MAV_MISSION_OPERATION_CANCELLED));
    let (gcs, _peer) = setup(cfg).await;
    let v = gcs.vehicle(SystemId(3), Duration::from_secs(5)).await.unwrap();
    let e = v.upload(&items(10)).await.unwrap_err();
    assert!(e.to_string().contains("MAV_MISSION_OPERATION_CANCELLED"), "{e}");
    assert!(e.to_string().contains("cancelled the transfer"), "{e}");
}
