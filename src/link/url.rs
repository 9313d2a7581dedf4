//! Link addresses as MAVLink users write them (MAVProxy / mavlink-router / rust-mavlink):
//! `udpin:0.0.0.0:14550`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`, `tcpin:ADDR:PORT`,
//! `serial:/dev/ttyUSB0:57600`.

use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkUrl {
    /// Listen on a UDP port; many vehicles may send to it, each answered at its own address.
    UdpIn { addr: String },
    /// Send to a UDP address (and receive the answers).
    UdpOut { addr: String },
    /// Connect to a TCP server (e.g. SITL's `tcp:5760`).
    TcpOut { addr: String },
    /// Accept TCP connections (one client at a time; a new one replaces the old).
    TcpIn { addr: String },
    /// A serial port at a baud rate.
    Serial { path: String, baud: u32 },
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "bad link `{url}`: {reason} (expected udpin:ADDR:PORT, udpout:HOST:PORT, tcpout:HOST:PORT, tcpin:ADDR:PORT or serial:PATH:BAUD)"
)]
pub struct LinkUrlError {
    pub url: String,
    pub reason: &'static str,
}

fn host_port(url: &str, rest: &str) -> Result<String, LinkUrlError> {
    let (host, port) = rest.rsplit_once(':').ok_or(LinkUrlError { url: url.into(), reason: "missing :PORT" })?;
    if host.is_empty() {
        return Err(LinkUrlError { url: url.into(), reason: "missing host" });
    }
    port.parse::<u16>().map_err(|_| LinkUrlError { url: url.into(), reason: "port is not a number 0-65535" })?;
    Ok(rest.to_string())
}

impl FromStr for LinkUrl {
    type Err = LinkUrlError;

    fn from_str(url: &str) -> Result<Self, Self::Err> {
        let (scheme, rest) = url.split_once(':').ok_or(LinkUrlError { url: url.into(), reason: "missing scheme" })?;
        match scheme {
            "udpin" | "udp" => Ok(LinkUrl::UdpIn { addr: host_port(url, rest)? }),
            "udpout" => Ok(LinkUrl::UdpOut { addr: host_port(url, rest)? }),
            "tcpout" | "tcp" => Ok(LinkUrl::TcpOut { addr: host_port(url, rest)? }),
            "tcpin" => Ok(LinkUrl::TcpIn { addr: host_port(url, rest)? }),
            "serial" => {
                let (path, baud) =
                    rest.rsplit_once(':').ok_or(LinkUrlError { url: url.into(), reason: "missing :BAUD" })?;
                let baud =
                    baud.parse().map_err(|_| LinkUrlError { url: url.into(), reason: "baud is not a number" })?;
                if path.is_empty() {
                    return Err(LinkUrlError { url: url.into(), reason: "missing device path" });
                }
                Ok(LinkUrl::Serial { path: path.into(), baud })
            }
            _ => Err(LinkUrlError { url: url.into(), reason: "unknown scheme" }),
        }
    }
}

impl fmt::Display for LinkUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkUrl::UdpIn { addr } => write!(f, "udpin:{addr}"),
            LinkUrl::UdpOut { addr } => write!(f, "udpout:{addr}"),
            LinkUrl::TcpOut { addr } => write!(f, "tcpout:{addr}"),
            LinkUrl::TcpIn { addr } => write!(f, "tcpin:{addr}"),
            LinkUrl::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_usual_forms_and_round_trips() {
        for (s, want) in [
            ("udpin:0.0.0.0:14550", LinkUrl::UdpIn { addr: "0.0.0.0:14550".into() }),
            ("udpout:127.0.0.1:14555", LinkUrl::UdpOut { addr: "127.0.0.1:14555".into() }),
            ("tcpout:localhost:5760", LinkUrl::TcpOut { addr: "localhost:5760".into() }),
            ("tcpin:0.0.0.0:5760", LinkUrl::TcpIn { addr: "0.0.0.0:5760".into() }),
            ("serial:/dev/ttyUSB0:57600", LinkUrl::Serial { path: "/dev/ttyUSB0".into(), baud: 57600 }),
            ("udpin:[::1]:14550", LinkUrl::UdpIn { addr: "[::1]:14550".into() }),
        ] {
            let got: LinkUrl = s.parse().unwrap();
            assert_eq!(got, want);
            assert_eq!(got.to_string(), s);
        }
    }

    #[test]
    fn rejects_bad_forms_with_a_reason() {
        for s in ["", "udpin", "udpin:0.0.0.0", "udpin:0.0.0.0:99999", "ftp:x:1", "serial:/dev/x:fast", "tcpout::5"] {
            let e = s.parse::<LinkUrl>().unwrap_err();
            assert!(e.to_string().contains("bad link"), "{e}");
        }
    }
}
