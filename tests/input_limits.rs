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

/// Run `rendezvous serve` with `config` (the text of its file, in `dir`); exit code, stderr,
/// wall time and the child's peak RSS in KiB.
#[cfg(unix)]
fn serve_with(dir: &std::path::Path, config: &str, config_arg: Option<&str>) -> (Option<i32>, String, Duration, i64) {
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, config).unwrap();
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("serve")
        .arg("--config")
        .arg(config_arg.map_or(cfg.clone(), std::path::PathBuf::from))
        .env("RENDEZVOUS_STORE", dir.join("store.db"));
    measured(cmd, dir)
}

/// Run `cmd` to its end; exit code, stderr, wall time and its peak RSS in KiB (from
/// `wait4`): an upper bound, since a child spawned with `vfork` counts the test process's
/// own peak too (`maxrss` is the larger of the two).
#[cfg(unix)]
fn measured(mut cmd: std::process::Command, dir: &std::path::Path) -> (Option<i32>, String, Duration, i64) {
    use std::os::unix::process::ExitStatusExt;
    let err_path = dir.join("stderr");
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(std::fs::File::create(&err_path).unwrap());
    let t0 = std::time::Instant::now();
    let child = cmd.spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for this child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // Polled, so that a hang is a failure, never a stuck test: until reaped the pid is our
    // child's, so the kill below cannot hit another process.
    loop {
        // SAFETY: waiting for our own child, with valid pointers.
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        assert!(r == 0 || r == pid, "wait4: {}", std::io::Error::last_os_error());
        if r == pid {
            break;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            // SAFETY: signalling our unreaped child.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(child);
    let took = t0.elapsed();
    let code = std::process::ExitStatus::from_raw(status).code();
    (code, std::fs::read_to_string(&err_path).unwrap(), took, usage.ru_maxrss)
}

#[cfg(unix)]
#[test]
fn serve_refuses_dev_zero_and_fifo_config_and_token_files_within_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("token.fifo");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let cfg = |token: &str| format!("[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"{token}\"\n");
    let cases: [(&str, String, Option<&str>, &str); 4] = [
        ("--config /dev/zero", cfg("/dev/zero"), Some("/dev/zero"), "/dev/zero: is not a regular file"),
        (
            "token_file = /dev/zero",
            cfg("/dev/zero"),
            None,
            "http.token_file /dev/zero: cannot read the bearer token: the file is not a regular file",
        ),
        ("a FIFO as token_file", cfg(fifo.to_str().unwrap()), None, "is not a regular file"),
        ("--config FIFO", cfg("x"), Some(fifo.to_str().unwrap()), "token.fifo: is not a regular file"),
    ];
    for (what, config, arg, want) in cases {
        let (code, err, took, rss_kib) = serve_with(dir.path(), &config, arg);
        println!("{what}: exit {code:?} in {took:.2?}, peak RSS at most {} MiB", rss_kib / 1024);
        assert_eq!(code, Some(2), "{what}: {err}");
        assert!(err.contains(want), "{what}: {err}");
        // The contract: exit 2 within 1 s.
        assert!(took < Duration::from_secs(1), "{what}: took {took:?}");
    }
}

#[cfg(unix)]
#[test]
fn an_oversized_token_file_and_a_bom_are_handled() {
    let dir = tempfile::tempdir().unwrap();
    let token = dir.path().join("token");
    std::fs::write(&token, vec![b'a'; 100 * 1024 * 1024]).unwrap();
    let cfg = format!("[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"{}\"\n", token.display());
    let (code, err, took, _) = serve_with(dir.path(), &cfg, None);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is larger than the input limit of 4 KiB (4096 bytes)"), "{err}");
    assert!(took < Duration::from_secs(1), "took {took:?}");
    // A configuration file with a byte order mark (as Windows editors write it) is read.
    let cfg = dir.path().join("bom.toml");
    std::fs::write(&cfg, b"\xEF\xBB\xBF[http]\nbind = \"127.0.0.1:0\"\nmax_connections = 0\n").unwrap();
    let (code, err, _, _) = serve_with(dir.path(), "", Some(cfg.to_str().unwrap()));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("bom.toml:3:1: `http.max_connections`"), "the BOM is not a TOML error: {err}");
}

/// A mission file with `n` obstacles (the paper mission's first, repeated) and `name`.
fn mission_with(n: usize, name: &str) -> String {
    let paper = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/missions/paper-3uav.toml")).unwrap();
    let first = paper.find("[[obstacle]]").unwrap();
    let end = paper[first + 1..].find("[[").map_or(paper.len(), |e| first + 1 + e);
    let obstacle = &paper[first..end];
    let mut text: String = paper.lines().filter(|l| !l.starts_with("name")).map(|l| format!("{l}\n")).collect();
    text = format!("name = \"{name}\"\n{text}");
    for _ in 0..n {
        text.push_str(obstacle);
        text.push('\n');
    }
    text
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mission_files_over_the_obstacle_and_string_caps_exit_2_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let many = dir.path().join("many.toml");
    std::fs::write(&many, mission_with(rendezvous::scenario::MAX_OBSTACLES + 1, "many")).unwrap();
    let (code, err) = run(&["plan", many.to_str().unwrap()]).await;
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains(&format!("at most {} obstacles", rendezvous::scenario::MAX_OBSTACLES)), "{err}");
    let long = dir.path().join("long.toml");
    let name = "n".repeat(rendezvous::scenario::MAX_NAME_CHARS + 1);
    std::fs::write(&long, mission_with(0, &name)).unwrap();
    let (code, err) = run(&["plan", long.to_str().unwrap()]).await;
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains(&format!("`name`: at most {} characters", rendezvous::scenario::MAX_NAME_CHARS)), "{err}");
    assert!(err.len() < 2000, "the long name is not echoed: {} bytes of stderr", err.len());
}

/// The fault probe's file: 60 MB, a million obstacles (it took 3.5 GB and 20 s before).
#[cfg(unix)]
#[test]
fn a_60_mb_mission_of_a_million_obstacles_exits_2_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.toml");
    let text = mission_with(1_000_000, "big");
    std::fs::write(&big, &text).unwrap();
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("plan").arg(&big);
    let (code, err, took, rss_kib) = measured(cmd, dir.path());
    println!(
        "{} MB mission, 1e6 obstacles: exit {code:?} in {took:.2?}, peak RSS at most {} MiB",
        text.len() >> 20,
        rss_kib >> 10
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("at most 10000 obstacles"), "{err}");
    assert!(rss_kib < 1024 * 1024, "peak RSS {rss_kib} KiB");
}
