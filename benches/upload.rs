//! Upload + read-back + verify over UDP loopback against the in-process simulated
//! ArduPilot-like vehicle (re-requests after 1 s), at 0 %, 10 % and 20 % datagram loss in
//! each direction. Prints wall time against items x round trip.
//!
//! `cargo bench --bench upload` (or `cargo run --release --bench upload`).

use rendezvous::ids::SystemId;
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions};
use rendezvous::mission::MissionItem;
use rendezvous::testkit::{LinkKnobs, SimConfig, TestPeer};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| MissionItem {
            param4: f32::NAN,
            ..MissionItem::nav_waypoint(i as u16, 6, -353_600_000 + i as i32 * 50, 1_491_600_000 + i as i32 * 30, 100.0)
        })
        .collect()
}

async fn scenario(vehicles: u8, n: usize, loss: f64, seed: u64) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = sock.local_addr().unwrap();
    let mut gcs = Gcs::new(GcsIdentity::default());
    gcs.open_udp_socket(sock, LinkOptions::default()).unwrap();
    let mut peers = Vec::new();
    for s in 1..=vehicles {
        let knobs = LinkKnobs::lossy(loss, seed * 100 + s as u64);
        peers.push(TestPeer::spawn(SimConfig::ardupilot(s), knobs, addr).await.unwrap());
    }
    for s in 1..=vehicles {
        gcs.vehicle(SystemId(s), Duration::from_secs(10)).await.unwrap();
    }
    let jobs: Vec<_> = (1..=vehicles).map(|s| (SystemId(s), items(n))).collect();
    let t0 = Instant::now();
    let results = gcs.upload_all(jobs, Duration::from_secs(10)).await;
    let wall = t0.elapsed();
    let mut retries = 0;
    let mut srtt = Duration::ZERO;
    let mut ok = 0;
    for (sys, r) in &results {
        match r {
            Ok(rep) => {
                ok += 1;
                retries += rep.retries();
                srtt = srtt.max(rep.upload.srtt.unwrap_or_default());
            }
            Err(e) => println!("    system {sys}: FAILED: {e}"),
        }
    }
    let rerequests: u32 = peers.iter().map(|p| p.stats().rerequests).sum();
    let nacks: u32 = peers.iter().map(|p| p.stats().out_of_sequence).sum();
    // Upload + download: 2 round trips per item per vehicle, sequential per vehicle.
    let ideal = srtt * (2 * n as u32 + 3);
    // A plain uploader loses the vehicle's 1 s per lost upload exchange (item or request),
    // about n * (1 - (1 - loss)^2) of them, and a QGC-like download 250 ms per loss.
    let lost = n as f64 * (1.0 - (1.0 - loss).powi(2));
    let plain = Duration::from_secs_f64(lost * 1.0 + lost * 0.25);
    println!(
        "{vehicles:>2} x {n:>4} items, loss {:>3.0}%: {:>7.3} s  ({ok}/{vehicles} verified; srtt {:>6.0} us, \
         2n x srtt = {:>6.3} s; our retries {retries}, vehicle re-requests {rerequests}, NACKed copies {nacks}; \
         plain uploader ~{:.0} s)",
        loss * 100.0,
        wall.as_secs_f64(),
        srtt.as_secs_f64() * 1e6,
        ideal.as_secs_f64(),
        plain.as_secs_f64(),
    );
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        println!("upload + read-back + verify over UDP loopback, ArduPilot-like peer (1 s re-request)");
        for loss in [0.0, 0.1, 0.2] {
            scenario(1, 1000, loss, 1).await;
            scenario(10, 100, loss, 2).await;
        }
    });
}
