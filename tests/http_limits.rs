//! `rendezvous serve`'s connections under load and at shutdown (issue 19): the connection cap
//! and the header, body and idle deadlines of `[http]`, and a SIGTERM that ends within
//! `shutdown_grace_s` whatever the clients do. The server runs with the unit's
//! `LimitNOFILE=4096`; this test raises its own soft limit for the client sockets.
//!
//! Timing: the deadlines are the contract here, so these tests assert them, with room
//! (seconds) for a loaded machine.

mod common;

use common::*;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// The unit's `LimitNOFILE`.
const UNIT_NOFILE: u64 = 4096;
/// Idle connections opened at once: more than the unit's file descriptor limit (the issue's
/// 4,100).
const IDLE_CONNECTIONS: usize = 4100;

/// One request head without its end, and a request with its body cut short.
const HALF_HEAD: &[u8] = b"GET /v1/health HTTP/1.1\r\nHost: x\r\nX-Slow: ";

fn half_body(addr: SocketAddr) -> TcpStream {
    let mut s = TcpStream::connect(addr).unwrap();
    let head = format!(
        "POST /v1/plans HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {TOKEN}\r\nContent-Type: application/toml\r\nContent-Length: 1000\r\n\r\nname = \"half"
    );
    s.write_all(head.as_bytes()).unwrap();
    s
}

/// A connection that had one request answered and stays open (keep-alive).
fn kept_alive(addr: SocketAddr) -> TcpStream {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(b"GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut buf = [0u8; 4096];
    let n = s.read(&mut buf).unwrap();
    assert!(buf[..n].starts_with(b"HTTP/1.1 200"), "{:?}", String::from_utf8_lossy(&buf[..n]));
    s
}

/// Read until the server closes `s` (or `within` passes); the bytes read and when it closed.
fn until_closed(s: &mut TcpStream, within: Duration) -> (Vec<u8>, Option<Instant>) {
    let deadline = Instant::now() + within;
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return (got, None);
        }
        s.set_read_timeout(Some(left)).unwrap();
        match s.read(&mut buf) {
            Ok(0) => return (got, Some(Instant::now())),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return (got, Some(Instant::now())),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => panic!("read: {e}"),
        }
    }
}

/// The file descriptors a process holds.
fn fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// `/v1/health` on a new connection: its status and how long the answer took.
fn health(addr: SocketAddr) -> (u16, Duration) {
    let t = Instant::now();
    let r = request(addr, "GET", "/v1/health", &[], b"");
    (r.status, t.elapsed())
}

#[test]
fn idle_and_half_sent_connections_beyond_the_fd_limit_leave_health_answering() {
    let soft = raise_nofile(IDLE_CONNECTIONS as u64 + 512);
    assert!(
        soft > IDLE_CONNECTIONS as u64 + 100,
        "this test needs {IDLE_CONNECTIONS} sockets; RLIMIT_NOFILE is {soft}"
    );
    let dir = tempfile::tempdir().unwrap();
    // Deadlines far beyond the test: only the cap keeps the server answering.
    let config = "header_read_timeout_s = 600\nidle_timeout_s = 600\nbody_read_timeout_s = 600";
    let s = start(ServerOpts { config, nofile: Some(UNIT_NOFILE), ..ServerOpts::new(dir.path()) });
    let pid = s.child.id();
    let t0 = Instant::now();
    let mut held = Vec::with_capacity(IDLE_CONNECTIONS);
    for i in 0..IDLE_CONNECTIONS {
        let c = match i % 4 {
            // Silent, a half-sent head, kept alive after a request, a half-sent body.
            0 => TcpStream::connect(s.addr).unwrap(),
            1 => {
                let mut c = TcpStream::connect(s.addr).unwrap();
                c.write_all(HALF_HEAD).unwrap();
                c
            }
            2 => kept_alive(s.addr),
            _ => half_body(s.addr),
        };
        held.push(c);
    }
    let opened = t0.elapsed();
    let mut times = Vec::new();
    for _ in 0..5 {
        let (status, took) = health(s.addr);
        assert_eq!(status, 200, "{}", s.log());
        times.push(took);
    }
    let server_fds = fds(pid);
    times.sort();
    println!(
        "{IDLE_CONNECTIONS} connections held (silent, half-sent head, kept alive, half-sent body) in {:.1} s; server: {server_fds} fds (limit {UNIT_NOFILE}); /v1/health: {:?} (sorted)",
        opened.as_secs_f64(),
        times
    );
    // The contract: /v1/health answers within 100 ms (the median of five, so that one
    // scheduling hiccup of a loaded machine does not decide it; every one within 1 s).
    assert!(times[2] < Duration::from_millis(100), "health took {times:?}");
    assert!(times[4] < Duration::from_secs(1), "health took {times:?}");
    assert!(server_fds < 1024 + 200, "the server holds {server_fds} file descriptors");
    let log = s.log();
    assert!(log.contains("max_connections") && log.contains("longest-idle"), "the cap is logged:\n{log}");
    drop(held);
}

#[test]
fn silent_half_sent_and_idle_connections_are_closed_at_their_deadlines() {
    let dir = tempfile::tempdir().unwrap();
    let config = "header_read_timeout_s = 1\nidle_timeout_s = 2\nbody_read_timeout_s = 1";
    let s = start(ServerOpts { config, link: false, ..ServerOpts::new(dir.path()) });
    let t0 = Instant::now();
    let silent = TcpStream::connect(s.addr).unwrap();
    let mut head = TcpStream::connect(s.addr).unwrap();
    head.write_all(HALF_HEAD).unwrap();
    let idle = kept_alive(s.addr);
    let idle_from = Instant::now();
    let body = half_body(s.addr);
    let body_from = Instant::now();
    // Each watched on its own thread, so that each close is timed when it happens.
    // Generous: a deadline of 1-2 s, closed within 6 s of it.
    let watch = |mut c: TcpStream| std::thread::spawn(move || until_closed(&mut c, Duration::from_secs(8)));
    let [silent, head, idle, body] = [silent, head, idle, body].map(watch);
    let closed = |h: std::thread::JoinHandle<(Vec<u8>, Option<Instant>)>, what: &str| {
        let (got, at) = h.join().unwrap();
        (got, at.unwrap_or_else(|| panic!("{what} stays open")))
    };
    let silent_s = closed(silent, "a silent connection").1.duration_since(t0);
    let head_s = closed(head, "a half-sent head").1.duration_since(t0);
    let idle_s = closed(idle, "a kept-alive connection").1.duration_since(idle_from);
    let (got, at) = closed(body, "a half-sent body");
    let body_s = at.duration_since(body_from);
    let answer = String::from_utf8_lossy(&got);
    println!(
        "closed after: silent {silent_s:.2?}, half-sent head {head_s:.2?} (header_read_timeout_s = 1), kept alive {idle_s:.2?} (idle_timeout_s = 2), half-sent body {body_s:.2?} with a 408 (body_read_timeout_s = 1)"
    );
    assert!(silent_s >= Duration::from_millis(900) && head_s >= Duration::from_millis(900), "closed before 1 s");
    assert!(idle_s >= Duration::from_millis(1900), "idle closed before 2 s: {idle_s:?}");
    assert!(body_s >= Duration::from_millis(900), "half-sent body answered before 1 s: {body_s:?}");
    assert!(answer.starts_with("HTTP/1.1 408"), "half-sent body: {answer}");
    assert!(answer.contains("body_read_timeout_s") && answer.contains("connection: close"), "{answer}");
    // The server itself is unharmed.
    assert_eq!(health(s.addr).0, 200);
}

#[test]
fn sigterm_with_half_sent_requests_exits_within_the_grace() {
    let dir = tempfile::tempdir().unwrap();
    let config = "header_read_timeout_s = 600\nidle_timeout_s = 600\nbody_read_timeout_s = 600\nshutdown_grace_s = 2";
    let mut s = start(ServerOpts { config, link: false, ..ServerOpts::new(dir.path()) });
    let mut head = TcpStream::connect(s.addr).unwrap();
    head.write_all(HALF_HEAD).unwrap();
    let mut body = half_body(s.addr);
    let mut idle = kept_alive(s.addr);
    let mut silent = TcpStream::connect(s.addr).unwrap();
    let events = subscribe(s.addr);
    // The stream is open once its first event (the snapshot) came.
    events.recv_timeout(Duration::from_secs(10)).expect("an event");
    // The server has taken every connection (a health check after them is answered).
    assert_eq!(health(s.addr).0, 200);
    let t0 = Instant::now();
    s.signal("-TERM");
    let status = s.wait_exit(Duration::from_secs(15));
    let took = t0.elapsed();
    let log = s.log();
    println!("SIGTERM with a half-sent head and body, an idle, a silent and an event stream: exited in {took:.2?}");
    assert_eq!(status.code(), Some(0), "{log}");
    // The grace (2 s) and the service's own close (no flights: quick), with room.
    assert!(took < Duration::from_secs(2 + 3), "exited {took:?} after SIGTERM\n{log}");
    for c in [&mut head, &mut body, &mut idle, &mut silent] {
        let (_, at) = until_closed(c, Duration::from_secs(1));
        assert!(at.is_some(), "a connection still open after the exit");
    }
    assert!(log.contains("shutting down") && log.contains("stopped"), "{log}");
}

#[test]
fn a_connection_cap_over_the_fd_limit_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("token"), format!("{TOKEN}\n")).unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\nmax_connections = 8000\n").unwrap();
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("serve").arg("--config").arg(&cfg).env("RENDEZVOUS_STORE", dir.path().join("s.db"));
    limit_nofile(&mut cmd, UNIT_NOFILE);
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("http.max_connections = 8000 needs 8128 file descriptors") && err.contains("4096"), "{err}");
}

#[test]
fn at_the_cap_with_every_connection_at_work_a_new_one_gets_503() {
    let dir = tempfile::tempdir().unwrap();
    let config = "max_connections = 2";
    let s = start(ServerOpts { config, link: false, ..ServerOpts::new(dir.path()) });
    // Two event streams: requests at work, never closed for another connection.
    let a = subscribe(s.addr);
    let b = subscribe(s.addr);
    for e in [&a, &b] {
        e.recv_timeout(Duration::from_secs(10)).expect("the hello event");
    }
    let r = request(s.addr, "GET", "/v1/health", &[], b"");
    assert_eq!(r.status, 503, "{}", r.text());
    assert!(r.error().contains("http.max_connections"), "{}", r.text());
    assert_eq!(r.header("retry-after"), Some("1"));
    let log = s.wait_log("new ones get 503", Duration::from_secs(5)).unwrap_or_else(|l| panic!("not logged:\n{l}"));
    assert!(log.contains("2 connections (http.max_connections)"), "{log}");
}
