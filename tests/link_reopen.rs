//! Links that fail are re-opened with backoff, never taking the GCS down; the GCS
//! heartbeat goes out on every (re)opened link.

use rendezvous::link::codec::{Decoded, Framer};
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions, LinkUrl};
use tokio::io::AsyncReadExt;
use tokio::net::TcpListener;

/// Read from `s` until a GCS heartbeat (MAV_TYPE_GCS, system 255, component 190) arrives.
async fn expect_gcs_heartbeat(s: &mut tokio::net::TcpStream) -> mavlink::dialects::common::MavState {
    use mavlink::dialects::common::{MavAutopilot, MavMessage, MavType};
    let mut f = Framer::new();
    let mut buf = [0u8; 512];
    loop {
        let n = s.read(&mut buf).await.unwrap();
        assert!(n > 0, "closed before a heartbeat");
        f.push(&buf[..n]);
        while let Some(d) = f.next(None) {
            if let Decoded::Frame(fr) = d
                && let MavMessage::HEARTBEAT(hb) = fr.msg
            {
                assert_eq!((fr.header.system_id, fr.header.component_id), (255, 190));
                assert_eq!(hb.mavtype, MavType::MAV_TYPE_GCS);
                assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
                return hb.system_status;
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcpout_link_reconnects_after_the_server_drops_it() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let mut gcs = Gcs::new(GcsIdentity::default());
    let id = gcs.open(LinkUrl::TcpOut { addr: addr.to_string() }, LinkOptions::default());
    let (mut first, _) = listener.accept().await.unwrap();
    expect_gcs_heartbeat(&mut first).await;
    drop(first);
    let (mut second, _) = listener.accept().await.unwrap();
    expect_gcs_heartbeat(&mut second).await;
    // The heartbeat says what the GCS says about itself.
    use mavlink::dialects::common::MavState;
    gcs.set_state(MavState::MAV_STATE_CRITICAL);
    while expect_gcs_heartbeat(&mut second).await != MavState::MAV_STATE_CRITICAL {}
    let mut status = gcs.link_status(id).unwrap();
    let s = status.wait_for(|s| s.reopens >= 1 && s.open).await.unwrap().clone();
    assert!(s.last_error.is_some(), "{s:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_link_that_cannot_open_is_retried_and_reported() {
    let mut gcs = Gcs::new(GcsIdentity::default());
    let id = gcs.open(LinkUrl::Serial { path: "/dev/does-not-exist".into(), baud: 57600 }, LinkOptions::default());
    let mut status = gcs.link_status(id).unwrap();
    let s = status.wait_for(|s| s.last_error.is_some()).await.unwrap().clone();
    assert!(!s.open, "{s:?}");
    // The GCS itself keeps working: another link opens fine.
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    gcs.open(LinkUrl::TcpOut { addr: listener.local_addr().unwrap().to_string() }, LinkOptions::default());
    let (mut s, _) = listener.accept().await.unwrap();
    expect_gcs_heartbeat(&mut s).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcpin_link_frames_a_byte_stream_and_follows_a_reconnecting_client() {
    use mavlink::MavHeader;
    use mavlink::dialects::common::*;
    use rendezvous::ids::SystemId;
    use rendezvous::link::codec::encode_v2;
    use tokio::io::AsyncWriteExt;
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let mut gcs = Gcs::new(GcsIdentity::default());
    gcs.open_tcp_listener(listener, LinkOptions::default()).unwrap();
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 10,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    let mut frame = Vec::new();
    encode_v2(MavHeader { system_id: 9, component_id: 1, sequence: 0 }, &hb, None, &mut frame);
    for _ in 0..2 {
        let mut c = tokio::net::TcpStream::connect(addr).await.unwrap();
        // One byte at a time: the stream parser must reassemble the frame.
        for b in &frame {
            c.write_all(&[*b]).await.unwrap();
        }
        expect_gcs_heartbeat(&mut c).await;
    }
    let v = gcs.vehicle(SystemId(9), std::time::Duration::from_secs(5)).await.unwrap();
    let mut st = v.state();
    st.wait_for(|s| s.custom_mode == 10 && s.is_ardupilot()).await.unwrap();
}
