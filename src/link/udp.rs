//! UDP socket settings a GCS needs under load: a large receive buffer (a burst of
//! telemetry or a flood must not push the vehicles' heartbeats out of a 208 KB default
//! buffer) and the kernel's count of datagrams it dropped because the buffer was full.

use std::io;

/// Default receive buffer asked for on UDP links: 4 MiB.
pub const DEFAULT_RECV_BUFFER: usize = 4 * 1024 * 1024;

/// Ask for a receive buffer of `bytes` and return what the OS granted, as it reports it
/// (Linux reports twice the size asked for: it counts its bookkeeping too). Linux caps the
/// request at `net.core.rmem_max` unless the process may override it (CAP_NET_ADMIN);
/// that override is tried when the plain request falls short. `bytes == 0` leaves the
/// OS default.
pub fn set_recv_buffer<S: std::os::fd::AsFd>(sock: &S, bytes: usize) -> io::Result<usize> {
    let s = socket2::SockRef::from(sock);
    if bytes > 0 {
        s.set_recv_buffer_size(bytes)?;
        #[cfg(target_os = "linux")]
        if s.recv_buffer_size()? < 2 * bytes {
            force_recv_buffer(sock, bytes);
        }
    }
    s.recv_buffer_size()
}

/// Whether what [`set_recv_buffer`] returned is what was asked for.
pub fn recv_buffer_granted(asked: usize, got: usize) -> bool {
    let reported = if cfg!(target_os = "linux") { 2 * asked } else { asked };
    asked == 0 || got >= reported
}

#[cfg(target_os = "linux")]
fn force_recv_buffer<S: std::os::fd::AsFd>(sock: &S, bytes: usize) {
    use std::os::fd::AsRawFd;
    let v: libc::c_int = bytes.min(libc::c_int::MAX as usize) as libc::c_int;
    // SAFETY: a valid socket descriptor borrowed for the call, a c_int option value and
    // its exact size; the kernel only reads it. Failure (no CAP_NET_ADMIN) is fine.
    unsafe {
        libc::setsockopt(
            sock.as_fd().as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUFFORCE,
            (&v as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

/// Datagrams the kernel dropped on this socket because its receive buffer was full, since
/// the socket was created: the socket's own count (`SO_MEMINFO`, which a service whose
/// `/proc` shows only its processes, systemd's `ProcSubset=pid`, still reads), else the
/// `drops` column of `/proc/net/udp` (or `udp6`) for the socket's inode. `None` where the
/// OS does not report it.
pub fn kernel_drops<S: std::os::fd::AsFd>(sock: &S) -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let mut info = [0u32; libc::SK_MEMINFO_DROPS as usize + 1];
        let mut len = std::mem::size_of_val(&info) as libc::socklen_t;
        // SAFETY: `info` is writable for `len` bytes, and the kernel writes at most `len`.
        let r = unsafe {
            libc::getsockopt(
                sock.as_fd().as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_MEMINFO,
                info.as_mut_ptr().cast(),
                &mut len,
            )
        };
        let drops = libc::SK_MEMINFO_DROPS as usize;
        if r == 0 && len as usize >= (drops + 1) * std::mem::size_of::<u32>() {
            return Some(u64::from(info[drops]));
        }
        let link = std::fs::read_link(format!("/proc/self/fd/{}", sock.as_fd().as_raw_fd())).ok()?;
        let inode = link.to_str()?.strip_prefix("socket:[")?.strip_suffix(']')?.to_string();
        ["/proc/net/udp", "/proc/net/udp6"].iter().find_map(|p| drops_in(&std::fs::read_to_string(p).ok()?, &inode))
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = sock;
        None
    }
}

/// The drops of the socket with `inode` in the text of `/proc/net/udp`: columns `sl
/// local_address rem_address st tx_queue:rx_queue tr:tm->when retrnsmt uid timeout inode
/// ref pointer drops`.
fn drops_in(table: &str, inode: &str) -> Option<u64> {
    table.lines().skip(1).find_map(|line| {
        let cols: Vec<&str> = line.split_whitespace().collect();
        (cols.len() >= 13 && cols[9] == inode).then(|| cols[12].parse().ok()).flatten()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_drops_column() {
        let t = "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops\n\
                 1234: 0100007F:3A98 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 98765 2 0000000000000000 17\n";
        assert_eq!(drops_in(t, "98765"), Some(17));
        assert_eq!(drops_in(t, "1"), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_receive_buffer_shows_kernel_drops() {
        let rx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let got = set_recv_buffer(&rx, 4096).unwrap();
        assert!(got >= 4096, "{got}");
        // Some kernels (gVisor sandboxes) report no drops at all: nothing to see.
        let Some(before) = kernel_drops(&rx) else {
            eprintln!("skipped: this kernel reports no per-socket drops (SO_MEMINFO, /proc/net/udp)");
            return;
        };
        assert_eq!(before, 0);
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let payload = [0u8; 1000];
        // Nobody reads: a few fit in 8 KB, the rest are dropped by the kernel.
        for _ in 0..200 {
            tx.send_to(&payload, rx.local_addr().unwrap()).unwrap();
        }
        let drops = kernel_drops(&rx).unwrap();
        assert!(drops > 100, "{drops}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_large_buffer_is_granted_or_reported_short() {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let got = set_recv_buffer(&s, DEFAULT_RECV_BUFFER).unwrap();
        let max: usize = std::fs::read_to_string("/proc/sys/net/core/rmem_max").unwrap().trim().parse().unwrap();
        // Either granted (rmem_max allows it, or we may override it), or short and said so.
        if max >= DEFAULT_RECV_BUFFER {
            assert!(recv_buffer_granted(DEFAULT_RECV_BUFFER, got), "{got}");
        } else {
            assert_eq!(recv_buffer_granted(DEFAULT_RECV_BUFFER, got), got >= 2 * DEFAULT_RECV_BUFFER);
        }
    }
}
