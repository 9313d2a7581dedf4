//! Input files are read only from regular files (or standard input, `-`) and at most
//! 64 MiB: `/dev/zero`, `/dev/urandom`, a FIFO without a writer, a directory and an
//! oversized file all give exit 2 and a clear message at once, through the binary.

use std::process::Stdio;
use std::time::Duration;
use tokio::io::AsyncWriteExt;

/// Run the binary; it must finish within 20 s (it used to grow without limit).
async fn run(args: &[&str]) -> (Option<i32>, String) {
    let mut cmd = tokio::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.args(args).stdin(Stdio::null()).kill_on_drop(true);
    let out = tokio::time::timeout(Duration::from_secs(20), cmd.output()).await.expect("did not finish").unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

const LINK: [&str; 2] = ["--link", "udpout:127.0.0.1:9"];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dev_zero_and_dev_urandom_are_refused_for_plan_and_upload() {
    for dev in ["/dev/zero", "/dev/urandom"] {
        let (code, err) = run(&["plan", dev]).await;
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(&format!("{dev}: is not a regular file")), "{err}");
        let (code, err) = run(&["upload", dev, LINK[0], LINK[1]]).await;
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(&format!("{dev}: is not a regular file")), "{err}");
        let (code, err) = run(&["export", dev, "--format", "wpl", "--out", "/tmp/never-written.txt"]).await;
        assert_eq!(code, Some(2), "{err}");
    }
}

#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fifo_without_writer_and_a_directory_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("mission.toml");
    let status = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(status.success());
    let (code, err) = run(&["plan", fifo.to_str().unwrap()]).await;
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is not a regular file"), "{err}");
    let (code, err) = run(&["upload", fifo.to_str().unwrap(), LINK[0], LINK[1]]).await;
    assert_eq!(code, Some(2), "{err}");
    let (code, err) = run(&["plan", dir.path().to_str().unwrap()]).await;
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is a directory"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_file_over_64_mib_is_refused_naming_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("plan.json");
    // Sparse: no disk used, and never read.
    std::fs::File::create(&big).unwrap().set_len(64 * 1024 * 1024 + 1).unwrap();
    for args in [vec!["plan", big.to_str().unwrap()], vec!["upload", big.to_str().unwrap(), LINK[0], LINK[1]]] {
        let (code, err) = run(&args).await;
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains("is larger than the input limit of 64 MiB (67108864 bytes)"), "{err}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn standard_input_is_read_with_dash_and_bounded_too() {
    let mission = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/missions/paper-3uav.toml")).unwrap();
    let mut cmd = tokio::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.args(["plan", "-"]).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).kill_on_drop(true);
    let mut child = cmd.spawn().unwrap();
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(&mission).await.unwrap();
    drop(stdin);
    let out = tokio::time::timeout(Duration::from_secs(60), child.wait_with_output()).await.unwrap().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Standard input fed from /dev/zero stops at the limit.
    let zero = std::fs::File::open("/dev/zero").unwrap();
    let mut cmd = tokio::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.args(["plan", "-"]).stdin(Stdio::from(zero)).kill_on_drop(true);
    let out = tokio::time::timeout(Duration::from_secs(20), cmd.output()).await.unwrap().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("standard input: is larger than the input limit of 64 MiB"), "{err}");
}
