//! Upload and verify against an external vehicle or SITL (the pymavlink stub in `sitl/` or
//! a real ArduPlane SITL). Skipped unless `RENDEZVOUS_SITL_LINK` is set, e.g.
//!
//! ```sh
//! RENDEZVOUS_SITL_LINK=udpin:127.0.0.1:14550 RENDEZVOUS_SITL_SYSIDS=1,2,3 \
//!     cargo test --release --test upload_sitl -- --nocapture
//! ```

use rendezvous::ids::SystemId;
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions, LinkUrl};
use rendezvous::mission::MissionItem;
use std::time::Duration;

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| MissionItem {
            seq: i as u16,
            frame: 6,
            command: 16,
            current: 0,
            autocontinue: 1,
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x: -353_632_620 + i as i32 * 1000,
            y: 1_491_652_370 + i as i32 * 1000,
            z: 100.0,
            planned_time_s: None,
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_and_verify_against_sitl() {
    let Ok(link) = std::env::var("RENDEZVOUS_SITL_LINK") else {
        eprintln!("RENDEZVOUS_SITL_LINK not set: skipped");
        return;
    };
    let sysids: Vec<u8> = std::env::var("RENDEZVOUS_SITL_SYSIDS")
        .unwrap_or_else(|_| "1".into())
        .split(',')
        .map(|s| s.trim().parse().expect("RENDEZVOUS_SITL_SYSIDS: comma-separated system ids"))
        .collect();
    let mut gcs = Gcs::new(GcsIdentity::default());
    gcs.open(link.parse::<LinkUrl>().unwrap(), LinkOptions::default());
    let jobs = sysids.iter().map(|s| (SystemId(*s), items(20))).collect();
    for (sys, r) in gcs.upload_all(jobs, Duration::from_secs(60)).await {
        let rep = r.unwrap_or_else(|e| panic!("system {sys}: {e}"));
        eprintln!("system {sys}: {} items, {} retries, {:.2} s", rep.items, rep.retries(), rep.elapsed.as_secs_f64());
    }
}
