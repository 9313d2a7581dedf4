//! Helpers for the service tests: the real `rendezvous serve` on ephemeral ports, a tiny
//! HTTP/1.1 client over `std::net::TcpStream` (no client crate needed), the SITL stubs.
#![allow(dead_code)]

pub mod flight;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub const TOKEN: &str = "test-token-0123456789";

pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Says that a part of a test did not run, and why, where a passing run shows it: straight to
/// the process's stderr (libtest captures only `print!`/`eprint!`, not `std::io::stderr()`).
/// In CI (`CI=true`, as `deploy/test.sh` is run there) a part whose tool CI has (`required`:
/// the bootstrap installs it) fails instead of skipping.
pub fn skip(what: &str, why: &str, required: bool) {
    if required && std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
        panic!("{what}: {why}; CI=true and CI has it (deploy/bootstrap.sh), so this is a failure, not a skip");
    }
    let _ = writeln!(std::io::stderr().lock(), "SKIPPED {what}: {why}");
}

pub fn mission(name: &str) -> PathBuf {
    root().join("missions").join(name)
}

/// A running `rendezvous serve`; killed (SIGKILL) on drop if still running.
pub struct Server {
    pub child: Child,
    pub addr: SocketAddr,
    /// The udpin link's port (if a link was given).
    pub udp_port: Option<u16>,
    pub stderr: mpsc::Receiver<String>,
}

pub struct ServerOpts<'a> {
    pub dir: &'a Path,
    /// Extra configuration file lines (after the [http] table's bind and token_file).
    pub config: &'a str,
    pub link: bool,
    pub env: Vec<(&'a str, String)>,
    /// The server's file descriptor limit (`RLIMIT_NOFILE`, soft and hard), as a unit's
    /// `LimitNOFILE` sets it; inherited from the test without.
    pub nofile: Option<u64>,
}

impl<'a> ServerOpts<'a> {
    pub fn new(dir: &'a Path) -> Self {
        ServerOpts { dir, config: "", link: true, env: Vec::new(), nofile: None }
    }
}

/// Write the token and a config file in `dir`, start the server, wait for its first line.
pub fn start(o: ServerOpts<'_>) -> Server {
    std::fs::write(o.dir.join("token"), format!("{TOKEN}\n")).unwrap();
    let cfg = o.dir.join("config.toml");
    let link = if o.link { "[[link]]\nurl = \"udpin:127.0.0.1:0\"\n" } else { "" };
    std::fs::write(
        &cfg,
        format!(
            "[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\n{}\n{link}[store]\npath = \"store/rendezvous.db\"\n",
            o.config
        ),
    )
    .unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("serve").arg("--config").arg(&cfg).stdout(Stdio::piped()).stderr(Stdio::piped());
    for (k, v) in &o.env {
        cmd.env(k, v);
    }
    if let Some(n) = o.nofile {
        limit_nofile(&mut cmd, n);
    }
    let mut child = cmd.spawn().unwrap();
    let stdout = child.stdout.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let (etx, erx) = mpsc::channel();
    std::thread::spawn(move || BufReader::new(stderr).lines().map_while(Result::ok).for_each(|l| drop(etx.send(l))));
    let (otx, orx) = mpsc::channel();
    std::thread::spawn(move || BufReader::new(stdout).lines().map_while(Result::ok).for_each(|l| drop(otx.send(l))));
    let first = orx.recv_timeout(Duration::from_secs(30)).unwrap_or_else(|_| {
        let err: Vec<String> = erx.try_iter().collect();
        panic!("the server printed no first line:\n{}", err.join("\n"))
    });
    let addr =
        first.strip_prefix("listening on http://").unwrap_or_else(|| panic!("first line: {first}")).parse().unwrap();
    let mut udp_port = None;
    if o.link {
        let l = orx.recv_timeout(Duration::from_secs(5)).expect("the link line");
        udp_port = l.rsplit(':').next().and_then(|p| p.parse().ok());
    }
    Server { child, addr, udp_port, stderr: erx }
}

/// Run `cmd` with `RLIMIT_NOFILE` at `n` (soft and hard).
pub fn limit_nofile(cmd: &mut Command, n: u64) {
    use std::os::unix::process::CommandExt;
    // SAFETY: between fork and exec only setrlimit runs (async-signal-safe), on a local struct.
    unsafe {
        cmd.pre_exec(move || {
            let lim = libc::rlimit { rlim_cur: n as libc::rlim_t, rlim_max: n as libc::rlim_t };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Raise this process's soft `RLIMIT_NOFILE` to at least `n` (within the hard limit); the
/// soft limit now.
pub fn raise_nofile(n: u64) -> u64 {
    let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit/setrlimit on a local struct.
    unsafe {
        assert_eq!(libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim), 0);
        if lim.rlim_cur < n {
            lim.rlim_cur = (n as libc::rlim_t).min(lim.rlim_max);
            assert_eq!(libc::setrlimit(libc::RLIMIT_NOFILE, &lim), 0);
        }
    }
    lim.rlim_cur
}

impl Server {
    pub fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([sig, &self.child.id().to_string()]).status().unwrap().success();
        assert!(ok, "kill {sig}");
    }

    /// Wait for the process to exit; its exit status.
    pub fn wait_exit(&mut self, within: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + within;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(Instant::now() < deadline, "the server did not exit within {within:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn log(&self) -> String {
        self.stderr.try_iter().collect::<Vec<_>>().join("\n")
    }

    /// Wait (at most `within`) for a log line containing `text`; the lines read meanwhile.
    pub fn wait_log(&self, text: &str, within: Duration) -> Result<String, String> {
        let deadline = Instant::now() + within;
        let mut seen = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.stderr.recv_timeout(left) {
                Ok(line) => {
                    let hit = line.contains(text);
                    seen.push(line);
                    if hit {
                        return Ok(seen.join("\n"));
                    }
                }
                Err(_) => return Err(seen.join("\n")),
            }
        }
    }

    pub fn get(&self, path: &str) -> Response {
        request(self.addr, "GET", path, &[], b"")
    }

    pub fn get_json(&self, path: &str) -> serde_json::Value {
        let r = self.get(path);
        assert_eq!(r.status, 200, "GET {path}: {}", r.text());
        r.json()
    }

    /// POST with the token.
    pub fn post(&self, path: &str, content_type: &str, body: &[u8]) -> Response {
        let auth = format!("Bearer {TOKEN}");
        request(self.addr, "POST", path, &[("Authorization", &auth), ("Content-Type", content_type)], body)
    }

    pub fn post_mission(&self, path: &str, file: &Path) -> Response {
        self.post(path, "application/toml", &std::fs::read(file).unwrap())
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[derive(Debug)]
pub struct Response {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Response {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }
    /// The `error` of an error body (which must be JSON with one).
    pub fn error(&self) -> String {
        self.json()["error"].as_str().unwrap_or_else(|| panic!("no error field: {}", self.text())).to_string()
    }
}

fn head_request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
    close: bool,
) -> Vec<u8> {
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: {}\r\n", body.len());
    if close {
        req.push_str("Connection: close\r\n");
    }
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    let mut bytes = req.into_bytes();
    bytes.extend_from_slice(body);
    bytes
}

/// One request on a new connection (`Connection: close`), the whole response.
pub fn request(addr: SocketAddr, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Response {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    // The server may answer (413, 401) before reading a large body and close: a failed
    // write is fine, the answer is what counts.
    let _ = s.write_all(&head_request(addr, method, path, headers, body, true));
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    parse_response(&raw)
        .unwrap_or_else(|| panic!("{method} {path}: no HTTP response: {:?}", String::from_utf8_lossy(&raw)))
}

fn parse_response(raw: &[u8]) -> Option<Response> {
    let end = raw.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = std::str::from_utf8(&raw[..end]).ok()?;
    let mut lines = head.split("\r\n");
    let status: u16 = lines.next()?.split(' ').nth(1)?.parse().ok()?;
    let headers: Vec<(String, String)> =
        lines.filter_map(|l| l.split_once(':').map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))).collect();
    let mut body = raw[end + 4..].to_vec();
    let chunked = headers.iter().any(|(k, v)| k.eq_ignore_ascii_case("transfer-encoding") && v.contains("chunked"));
    if chunked {
        body = dechunk(&body);
    }
    Some(Response { status, headers, body })
}

fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let Some(nl) = b.windows(2).position(|w| w == b"\r\n") else { return out };
        let size = usize::from_str_radix(std::str::from_utf8(&b[..nl]).unwrap_or("0").trim(), 16).unwrap_or(0);
        if size == 0 {
            return out;
        }
        let start = nl + 2;
        out.extend_from_slice(&b[start..(start + size).min(b.len())]);
        b = &b[(start + size + 2).min(b.len())..];
    }
}

/// A keep-alive connection for many requests (the benchmark's and latency's client).
pub struct KeepAlive {
    addr: SocketAddr,
    reader: BufReader<TcpStream>,
}

impl KeepAlive {
    pub fn connect(addr: SocketAddr) -> KeepAlive {
        let s = TcpStream::connect(addr).unwrap();
        s.set_nodelay(true).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        KeepAlive { addr, reader: BufReader::new(s) }
    }

    /// GET with a Content-Length response (what the JSON routes send).
    pub fn get(&mut self, path: &str) -> (u16, Vec<u8>) {
        let req = head_request(self.addr, "GET", path, &[], b"", false);
        self.reader.get_mut().write_all(&req).unwrap();
        let mut line = String::new();
        self.reader.read_line(&mut line).unwrap();
        let status: u16 = line.split(' ').nth(1).and_then(|s| s.parse().ok()).expect("status line");
        let mut len = 0usize;
        loop {
            line.clear();
            self.reader.read_line(&mut line).unwrap();
            let l = line.trim_end();
            if l.is_empty() {
                break;
            }
            if let Some((k, v)) = l.split_once(':')
                && k.eq_ignore_ascii_case("content-length")
            {
                len = v.trim().parse().unwrap();
            }
        }
        let mut body = vec![0; len];
        self.reader.read_exact(&mut body).unwrap();
        (status, body)
    }
}

/// Server-sent events from `/v1/events`, read by a thread: (event name, data).
pub fn subscribe(addr: SocketAddr) -> mpsc::Receiver<(String, String)> {
    let events = subscribe_with(addr, "/v1/events", &[]);
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        while let Ok((_, name, data)) = events.recv() {
            if tx.send((name, data)).is_err() {
                return;
            }
        }
    });
    rx
}

/// Server-sent events of `path` (with `headers`) as (id, name, data); the id is empty for an
/// event without one. The connection closes once the receiver is dropped (at the next event).
pub fn subscribe_with(
    addr: SocketAddr,
    path: &str,
    headers: &[(&str, &str)],
) -> mpsc::Receiver<(String, String, String)> {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(&head_request(addr, "GET", path, headers, b"", false)).unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut r = BufReader::new(s);
        let (mut id, mut name, mut data, mut line) = (String::new(), String::new(), None::<String>, String::new());
        // An event's fields come in any order and end at a blank line; chunked framing
        // adds hex size lines and blank lines without data, which dispatch nothing.
        loop {
            line.clear();
            match r.read_line(&mut line) {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
            let l = line.trim_end();
            if l.is_empty() {
                if let Some(d) = data.take()
                    && tx.send((std::mem::take(&mut id), std::mem::take(&mut name), d)).is_err()
                {
                    return;
                }
            } else if let Some(n) = l.strip_prefix("event:") {
                name = n.trim().to_string();
            } else if let Some(i) = l.strip_prefix("id:") {
                id = i.trim().to_string();
            } else if let Some(d) = l.strip_prefix("data:") {
                data = Some(d.trim().to_string());
            }
        }
    });
    rx
}

/// Wait for an event named `name` whose data satisfies `ok`; the events seen before it.
pub fn wait_event(
    rx: &mpsc::Receiver<(String, String)>,
    name: &str,
    within: Duration,
    ok: impl Fn(&serde_json::Value) -> bool,
) -> Vec<(String, String)> {
    let deadline = Instant::now() + within;
    let mut seen = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let (n, d) =
            rx.recv_timeout(left).unwrap_or_else(|_| panic!("no `{name}` event within {within:?}; saw {seen:?}"));
        let v: serde_json::Value = serde_json::from_str(&d).unwrap_or(serde_json::Value::Null);
        let hit = n == name && ok(&v);
        seen.push((n, d));
        if hit {
            return seen;
        }
    }
}

/// The pymavlink SITL stubs of a mission, talking to `port`; stopped on drop.
pub struct Stubs(Child);

pub fn python() -> PathBuf {
    let p = root().join("sitl/.venv/bin/python");
    assert!(p.exists(), "{} is missing: run `bash deploy/bootstrap.sh` (the README's test command does)", p.display());
    p
}

impl Stubs {
    pub fn launch(mission: &Path, port: u16, speedup: &str) -> Stubs {
        Stubs::launch_with(mission, port, speedup, &[])
    }

    /// [`Stubs::launch`] with more `launch.py` flags (`--args-for uav2=...`).
    pub fn launch_with(mission: &Path, port: u16, speedup: &str, extra: &[&str]) -> Stubs {
        let gcs = format!("udp:127.0.0.1:{port}");
        Stubs::spawn(mission, ["--gcs", &gcs, "--speedup", speedup].iter().chain(extra))
    }

    /// `sitl/launch.py MISSION FLAGS...` for aircraft already flying (armed, in the air), as
    /// `fly` requires, with their default guidance: ArduPlane's (L1, TECS, EAS2TAS).
    pub fn spawn<S: AsRef<std::ffi::OsStr>>(mission: &Path, flags: impl IntoIterator<Item = S>) -> Stubs {
        let child = Command::new(python())
            .arg(root().join("sitl/launch.py"))
            .arg(mission)
            .args(flags)
            .args(["--", "--armed"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        Stubs(child)
    }

    pub fn pid(&self) -> u32 {
        self.0.id()
    }
}

impl Drop for Stubs {
    fn drop(&mut self) {
        stop_child(&mut self.0, Duration::from_secs(5));
    }
}

/// SIGTERM (a launcher or harness forwards it to its aircraft and cleans up), then SIGKILL
/// after `grace`; nothing if the child has exited already.
pub fn stop_child(child: &mut Child, grace: Duration) {
    if let Ok(Some(_)) = child.try_wait() {
        return;
    }
    let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// A child process stopped by [`stop_child`] on drop, so a failing test leaves none behind.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        stop_child(&mut self.0, Duration::from_secs(5));
    }
}

/// Poll `GET path` until `done` holds for its JSON; the last value.
pub fn poll(
    server: &Server,
    path: &str,
    within: Duration,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + within;
    loop {
        let v = server.get_json(path);
        if done(&v) {
            return v;
        }
        assert!(Instant::now() < deadline, "GET {path} did not get there within {within:?}: {v}\n{}", server.log());
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// `rendezvous fly` running with its standard output and error collected, and the port of
/// its `udpin:127.0.0.1:0` link (the first thing it prints); stopped on drop.
pub struct FlyRun {
    pub child: Guard,
    rx: mpsc::Receiver<String>,
    pub output: String,
    pub port: String,
}

impl FlyRun {
    /// Spawn `cmd` (a `fly` with one `udpin:127.0.0.1:0` link) and wait up to `within` for
    /// it to name its port.
    pub fn start(cmd: Command, within: Duration) -> FlyRun {
        let (mut run, ports) = FlyRun::start_listening(cmd, within, "listening on udpin:127.0.0.1:", 1);
        run.port = ports.into_iter().next().expect("one port");
        run
    }

    /// Spawn `cmd` (a `fly`) and wait up to `within` for `n` lines starting with `prefix`
    /// (each naming a port after it; `n = 0`: none awaited). `port` stays empty.
    pub fn start_listening(mut cmd: Command, within: Duration, prefix: &str, n: usize) -> (FlyRun, Vec<String>) {
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let (stdout, stderr) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
        let (tx, rx) = mpsc::channel::<String>();
        let tx2 = tx.clone();
        std::thread::spawn(move || BufReader::new(stdout).lines().map_while(Result::ok).for_each(|l| drop(tx.send(l))));
        std::thread::spawn(move || {
            BufReader::new(stderr).lines().map_while(Result::ok).for_each(|l| drop(tx2.send(l)))
        });
        let mut run = FlyRun { child: Guard(child), rx, output: String::new(), port: String::new() };
        let mut ports = Vec::new();
        while ports.len() < n {
            let line =
                run.rx.recv_timeout(within).unwrap_or_else(|_| panic!("the GCS names its port:\n{}", run.output));
            run.output.push_str(&line);
            run.output.push('\n');
            if let Some(p) = line.strip_prefix(prefix) {
                ports.push(p.trim().to_string());
            }
        }
        (run, ports)
    }

    fn take_output(&mut self) {
        while let Ok(l) = self.rx.try_recv() {
            self.output.push_str(&l);
            self.output.push('\n');
        }
    }

    /// Collect the output until `n` lines of it hold `needle` (true), `fly` exits or
    /// `within` has passed (false).
    pub fn wait_for_lines(&mut self, needle: &str, n: usize, within: Duration) -> bool {
        let deadline = Instant::now() + within;
        let mut seen = self.output.lines().filter(|l| l.contains(needle)).count();
        while seen < n {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left.min(Duration::from_millis(100))) {
                Ok(line) => {
                    seen += usize::from(line.contains(needle));
                    self.output.push_str(&line);
                    self.output.push('\n');
                }
                Err(_) if Instant::now() >= deadline => return false,
                Err(_) => {
                    if let Ok(Some(_)) = self.child.0.try_wait() {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Collect the output until `fly` exits (its status) or `within` has passed (`None`).
    pub fn wait(&mut self, within: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + within;
        let status = loop {
            self.take_output();
            if let Some(s) = self.child.0.try_wait().unwrap() {
                break Some(s);
            }
            if Instant::now() >= deadline {
                break None;
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        // The readers still hold what it printed last.
        std::thread::sleep(Duration::from_millis(200));
        self.take_output();
        status
    }
}
