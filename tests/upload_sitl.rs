//! Upload and verify against the pymavlink ArduPlane stubs in `sitl/` (launched here, when
//! `sitl/.venv` and `sitl/stub.py` exist) or against any external vehicle / SITL named by
//! `RENDEZVOUS_SITL_LINK` (then `RENDEZVOUS_SITL_SYSIDS`, default `1`). Each skips otherwise, saying
//! so on the terminal; the stubs' one fails instead under `CI=true` (the bootstrap makes them).
//! `RENDEZVOUS_SITL_DIR` points at another `sitl/` directory.
//!
//! ```sh
//! RENDEZVOUS_SITL_LINK=udpin:127.0.0.1:14550 RENDEZVOUS_SITL_SYSIDS=1,2,3 \
//!     cargo test --release --test upload_sitl -- --nocapture
//! ```

mod common;

use rendezvous::ids::SystemId;
use rendezvous::link::{Gcs, GcsIdentity, LinkOptions, LinkUrl};
use rendezvous::mission::MissionItem;
use std::path::Path;
use std::time::Duration;

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| {
            MissionItem::nav_waypoint(
                i as u16,
                6,
                -353_632_620 + i as i32 * 1000,
                1_491_652_370 + i as i32 * 1000,
                100.0,
            )
        })
        .collect()
}

async fn upload_to(gcs: &Gcs, sysids: &[u8], n: usize) {
    let jobs = sysids.iter().map(|s| (SystemId(*s), items(n))).collect();
    for (sys, r) in gcs.upload_all(jobs, Duration::from_secs(30)).await {
        let rep = r.unwrap_or_else(|e| panic!("system {sys}: {e}"));
        eprintln!("system {sys}: {} items, {} retries, {:.2} s", rep.items, rep.retries(), rep.elapsed.as_secs_f64());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_and_verify_against_an_external_vehicle() {
    let Ok(link) = std::env::var("RENDEZVOUS_SITL_LINK") else {
        common::skip(
            "upload_and_verify_against_an_external_vehicle (tests/upload_sitl.rs)",
            "RENDEZVOUS_SITL_LINK is not set (e.g. udpin:127.0.0.1:14550 for a vehicle or SITL sending there)",
            false,
        );
        return;
    };
    let sysids: Vec<u8> = std::env::var("RENDEZVOUS_SITL_SYSIDS")
        .unwrap_or_else(|_| "1".into())
        .split(',')
        .map(|s| s.trim().parse().expect("RENDEZVOUS_SITL_SYSIDS: comma-separated system ids"))
        .collect();
    let mut gcs = Gcs::new(GcsIdentity::default());
    gcs.open(link.parse::<LinkUrl>().unwrap(), LinkOptions::default());
    upload_to(&gcs, &sysids, 20).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_and_verify_against_lossy_pymavlink_stubs_with_deferred_acks() {
    // `RENDEZVOUS_SITL_DIR` overrides where the stubs live (default: this repository's sitl/).
    let dir = std::env::var_os("RENDEZVOUS_SITL_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("sitl"));
    let python = dir.join(".venv/bin/python");
    let stub = dir.join("stub.py");
    if !python.exists() || !stub.exists() {
        common::skip(
            "upload_and_verify_against_lossy_pymavlink_stubs_with_deferred_acks (tests/upload_sitl.rs)",
            &format!("{} or {} is missing (deploy/bootstrap.sh makes them)", python.display(), stub.display()),
            true,
        );
        return;
    }
    let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let port = sock.local_addr().unwrap().port();
    let mut gcs = Gcs::new(GcsIdentity::default());
    gcs.open_udp_socket(sock, LinkOptions::default()).unwrap();
    let mut children = Vec::new();
    for sys in [1u8, 2] {
        let child = tokio::process::Command::new(&python)
            .arg(&stub)
            .args(["--sysid", &sys.to_string(), "--gcs", &format!("udp:127.0.0.1:{port}")])
            .args(["--drop", "0.1", "--seed", &sys.to_string(), "--ack-delay-ms", "600", "--quiet"])
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .stdout(std::process::Stdio::null())
            .kill_on_drop(true)
            .spawn()
            .expect("start sitl/stub.py");
        children.push(child);
    }
    upload_to(&gcs, &[1, 2], 100).await;
}
