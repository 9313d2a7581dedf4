//! systemd's readiness and watchdog protocol (`sd_notify`), which is one datagram per
//! message to the UNIX socket named by `NOTIFY_SOCKET` (a path, or `@name` for the
//! abstract namespace). Without the variable every call does nothing, so the daemon runs
//! the same outside systemd.

use std::io;
use std::os::unix::net::UnixDatagram;
use std::time::Duration;

#[derive(Debug)]
pub struct Notifier {
    target: Option<(UnixDatagram, String)>,
}

impl Notifier {
    /// From `NOTIFY_SOCKET` (read once at startup).
    pub fn from_env() -> Notifier {
        Notifier::new(std::env::var("NOTIFY_SOCKET").ok().filter(|s| !s.is_empty()))
    }

    /// Notify `socket` (a path or `@abstract`), or nobody.
    pub fn new(socket: Option<String>) -> Notifier {
        let target = socket.and_then(|s| match UnixDatagram::unbound() {
            Ok(sock) => Some((sock, s)),
            Err(e) => {
                tracing::warn!("sd_notify: cannot create a datagram socket: {e}");
                None
            }
        });
        Notifier { target }
    }

    pub fn enabled(&self) -> bool {
        self.target.is_some()
    }

    /// Send `state` (e.g. `READY=1`, `WATCHDOG=1`, `STOPPING=1`, `STATUS=...`; several
    /// separated by newlines).
    pub fn notify(&self, state: &str) -> io::Result<()> {
        let Some((sock, addr)) = &self.target else { return Ok(()) };
        if let Some(name) = addr.strip_prefix('@') {
            #[cfg(target_os = "linux")]
            {
                use std::os::linux::net::SocketAddrExt;
                let a = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())?;
                sock.send_to_addr(state.as_bytes(), &a)?;
                return Ok(());
            }
            #[cfg(not(target_os = "linux"))]
            {
                let _ = name;
                return Err(io::Error::new(io::ErrorKind::Unsupported, "abstract sockets are Linux only"));
            }
        }
        sock.send_to(state.as_bytes(), addr)?;
        Ok(())
    }

    /// Log instead of failing: a lost notification must not stop the service (systemd
    /// notices a missing READY or WATCHDOG by itself).
    pub fn notify_or_log(&self, state: &str) {
        if let Err(e) = self.notify(state) {
            tracing::warn!("sd_notify {}: {e}", state.lines().next().unwrap_or(""));
        }
    }
}

/// How often to send `WATCHDOG=1`: half of `WATCHDOG_USEC`, as systemd recommends, and only
/// if `WATCHDOG_PID` (when set) is this process.
pub fn watchdog_interval(usec: Option<&str>, pid: Option<&str>) -> Option<Duration> {
    let usec: u64 = usec?.trim().parse().ok().filter(|&u| u > 0)?;
    if let Some(p) = pid
        && p.trim().parse::<u32>().ok() != Some(std::process::id())
    {
        return None;
    }
    Some(Duration::from_micros(usec / 2))
}

/// [`watchdog_interval`] from the environment.
pub fn watchdog_from_env() -> Option<Duration> {
    watchdog_interval(std::env::var("WATCHDOG_USEC").ok().as_deref(), std::env::var("WATCHDOG_PID").ok().as_deref())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datagrams_reach_a_path_socket_and_an_abstract_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let rx = UnixDatagram::bind(&path).unwrap();
        let n = Notifier::new(Some(path.display().to_string()));
        assert!(n.enabled());
        n.notify("READY=1\nSTATUS=up").unwrap();
        let mut buf = [0u8; 64];
        let len = rx.recv(&mut buf).unwrap();
        assert_eq!(&buf[..len], b"READY=1\nSTATUS=up");

        #[cfg(target_os = "linux")]
        {
            use std::os::linux::net::SocketAddrExt;
            let name = format!("rendezvous-test-{}", std::process::id());
            let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
            let rx = UnixDatagram::bind_addr(&addr).unwrap();
            Notifier::new(Some(format!("@{name}"))).notify("WATCHDOG=1").unwrap();
            let len = rx.recv(&mut buf).unwrap();
            assert_eq!(&buf[..len], b"WATCHDOG=1");
        }
        Notifier::new(None).notify("READY=1").unwrap();
        assert!(Notifier::new(Some(dir.path().join("absent").display().to_string())).notify("READY=1").is_err());
    }

    #[test]
    fn watchdog_interval_is_half_the_timeout_and_only_for_this_process() {
        let me = std::process::id().to_string();
        assert_eq!(watchdog_interval(Some("2000000"), None), Some(Duration::from_secs(1)));
        assert_eq!(watchdog_interval(Some("2000000"), Some(&me)), Some(Duration::from_secs(1)));
        assert_eq!(watchdog_interval(Some("2000000"), Some("1")), None);
        assert_eq!(watchdog_interval(Some("0"), None), None);
        assert_eq!(watchdog_interval(Some("x"), None), None);
        assert_eq!(watchdog_interval(None, None), None);
    }
}
