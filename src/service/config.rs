//! The daemon's configuration file (TOML), with flag and `RENDEZVOUS_*` overrides.
//!
//! Read like a mission file: serde reads the shape (unknown keys rejected), then every
//! value is checked and *every* problem reported at once as `FILE:LINE:COL: `field`:
//! message`, through the mission file's error machinery ([`crate::scenario::parse_toml`],
//! [`crate::scenario::located_error`]).
//!
//! ```toml
//! [http]
//! bind = "127.0.0.1:8080"              # "127.0.0.1:0" picks a port
//! token_file = "/etc/rendezvous/token" # bearer token for every POST/PUT/DELETE
//! read_requires_token = false          # true: GETs need it too (health and the page excepted)
//! max_connections = 1024               # connections held at once (under the fd limit)
//! header_read_timeout_s = 10.0         # a request head must arrive within this
//! body_read_timeout_s = 30.0           # a request body within this after its head (else 408)
//! idle_timeout_s = 60.0                # a kept-alive connection without a request is closed
//! shutdown_grace_s = 5.0               # on SIGTERM, connections still open after this are closed
//! [[link]]
//! url = "udpin:0.0.0.0:14550"
//! signing_key_file = ""                # optional
//! require_signing = false
//! [gcs]
//! sysid = 255
//! compid = 190
//! [store]
//! path = "/var/lib/rendezvous/rendezvous.db"
//! keep_days = 90                       # optional: finished flights and plans older go
//! [flight]
//! on_abort = "rtl"                     # or "loiter"
//! wait_s = 60.0                        # as `fly --wait`
//! lead_s = 4.0                         # as `fly --lead`
//! ```

use super::http_limits::{HttpLimits, RawHttpLimits};
use crate::link::{LinkConfig, LinkOptions, LinkUrl};
use crate::scenario::{KeyPath, ScenarioError, Seg, located_error, parse_toml};
use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const DEFAULT_BIND: &str = "127.0.0.1:8080";
pub const DEFAULT_TOKEN_FILE: &str = "/etc/rendezvous/token";
pub const DEFAULT_STORE: &str = "/var/lib/rendezvous/rendezvous.db";
/// The bearer token: at least this many characters (`install.sh` writes 64)...
pub const MIN_TOKEN_CHARS: usize = 16;
/// ...in a file of at most this many bytes.
pub const MAX_TOKEN_FILE_BYTES: u64 = crate::input::MAX_SECRET_BYTES;

pub use crate::flight::OnAbort;

/// One link, resolved (URL parsed, key loaded).
#[derive(Debug, Clone)]
pub struct ResolvedLink {
    pub url: LinkUrl,
    pub options: LinkOptions,
}

/// Largest `[store] keep_days` (a century).
pub const MAX_KEEP_DAYS: f64 = 36_500.0;

/// The configuration in force.
#[derive(Debug, Clone)]
pub struct Config {
    pub bind: SocketAddr,
    pub token_file: PathBuf,
    pub read_requires_token: bool,
    /// Connection cap and deadlines (`[http] max_connections`, `*_timeout_s`, `shutdown_grace_s`).
    pub http: HttpLimits,
    pub links: Vec<ResolvedLink>,
    pub gcs_sysid: u8,
    pub gcs_compid: u8,
    pub store_path: PathBuf,
    /// How long finished flights and plans are kept (`[store] keep_days`); `None`: for ever.
    pub keep: Option<Duration>,
    pub on_abort: OnAbort,
    pub wait: Duration,
    pub lead: Duration,
}

/// Values given as flags or environment variables; each replaces the file's.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub bind: Option<SocketAddr>,
    pub token_file: Option<PathBuf>,
    pub read_requires_token: Option<bool>,
    /// Replace the file's links (URLs as the CLI's `--link`).
    pub links: Vec<String>,
    pub signing_key: Option<PathBuf>,
    pub gcs_sysid: Option<u8>,
    pub gcs_compid: Option<u8>,
    pub store_path: Option<PathBuf>,
    pub on_abort: Option<OnAbort>,
}

/// A configuration that cannot be used (bad input: exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] ScenarioError),
    #[error("{0}")]
    Value(String),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    #[serde(default)]
    http: RawHttp,
    #[serde(default, rename = "link")]
    links: Vec<RawLink>,
    #[serde(default)]
    gcs: RawGcs,
    #[serde(default)]
    store: RawStore,
    #[serde(default)]
    flight: RawFlight,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHttp {
    bind: Option<String>,
    token_file: Option<PathBuf>,
    read_requires_token: Option<bool>,
    // Connection cap and deadlines: `HttpLimits`.
    max_connections: Option<i64>,
    header_read_timeout_s: Option<f64>,
    body_read_timeout_s: Option<f64>,
    idle_timeout_s: Option<f64>,
    shutdown_grace_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    url: String,
    #[serde(default)]
    signing_key_file: Option<PathBuf>,
    #[serde(default)]
    require_signing: bool,
    /// As the CLI's --udp-recv-buffer.
    #[serde(default)]
    udp_recv_buffer: Option<usize>,
    /// As the CLI's --max-datagram.
    #[serde(default)]
    max_datagram: Option<usize>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGcs {
    sysid: Option<i64>,
    compid: Option<i64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStore {
    path: Option<PathBuf>,
    keep_days: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFlight {
    on_abort: Option<String>,
    wait_s: Option<f64>,
    lead_s: Option<f64>,
}

fn key(parts: &[&'static str]) -> KeyPath {
    parts.iter().map(|p| Seg::Key(p)).collect()
}

fn link_key(i: usize, field: &'static str) -> KeyPath {
    vec![Seg::Key("link"), Seg::Index(i), Seg::Key(field)]
}

/// A relative path in the file is relative to the file's directory.
fn relative_to(dir: &Path, p: PathBuf) -> PathBuf {
    if p.is_relative() { dir.join(p) } else { p }
}

impl Config {
    /// Read `file` (or the defaults without one) and apply `over`. The file is read as
    /// every input is ([`crate::input`]): a regular file of at most
    /// [`crate::input::MAX_CONFIG_BYTES`], a leading byte order mark dropped.
    pub fn load(file: Option<&Path>, over: &Overrides) -> Result<Config, ConfigError> {
        match file {
            Some(path) => {
                let name = crate::input::display_name(path);
                let text = crate::input::read_text_within(path, crate::input::MAX_CONFIG_BYTES).map_err(|e| {
                    ConfigError::File(ScenarioError {
                        file: name.clone(),
                        problems: vec![crate::scenario::Problem {
                            line: 0,
                            column: 0,
                            field: String::new(),
                            message: e.to_string(),
                        }],
                    })
                })?;
                let dir = path.parent().unwrap_or(Path::new("."));
                Config::parse(&text, &name, dir, over)
            }
            None => Config::parse("", "(defaults)", Path::new("."), over),
        }
    }

    /// Parse and check `text` (named `file` in messages), then apply `over`.
    pub fn parse(text: &str, file: &str, dir: &Path, over: &Overrides) -> Result<Config, ConfigError> {
        let raw: RawConfig = parse_toml(text, file)?;
        let mut problems: Vec<(KeyPath, String)> = Vec::new();

        let bind = match &raw.http.bind {
            Some(b) => b.parse::<SocketAddr>().unwrap_or_else(|e| {
                problems.push((key(&["http", "bind"]), format!("`{b}` is not ADDRESS:PORT ({e})")));
                DEFAULT_BIND.parse().expect("default bind address")
            }),
            None => DEFAULT_BIND.parse().expect("default bind address"),
        };

        let h = &raw.http;
        let http = HttpLimits::check(
            RawHttpLimits {
                max_connections: h.max_connections,
                header_read_timeout_s: h.header_read_timeout_s,
                body_read_timeout_s: h.body_read_timeout_s,
                idle_timeout_s: h.idle_timeout_s,
                shutdown_grace_s: h.shutdown_grace_s,
            },
            &mut problems,
        );

        let mut links = Vec::new();
        for (i, l) in raw.links.iter().enumerate() {
            let key_file =
                l.signing_key_file.clone().filter(|p| !p.as_os_str().is_empty()).map(|p| relative_to(dir, p));
            let cfg = LinkConfig {
                url: l.url.clone(),
                signing_key: key_file,
                require_signing: l.require_signing,
                udp_recv_buffer: l.udp_recv_buffer,
                max_datagram: l.max_datagram,
            };
            match cfg.resolve() {
                Ok((url, options)) => links.push(ResolvedLink { url, options }),
                Err(crate::link::LinkConfigError::Url(e)) => problems.push((link_key(i, "url"), e.to_string())),
                Err(crate::link::LinkConfigError::Key(e)) => {
                    problems.push((link_key(i, "signing_key_file"), e.to_string()))
                }
                Err(e @ crate::link::LinkConfigError::RequireWithoutKey(_)) => {
                    problems.push((link_key(i, "require_signing"), e.to_string()))
                }
                Err(e @ crate::link::LinkConfigError::MaxDatagram { .. }) => {
                    problems.push((link_key(i, "max_datagram"), e.to_string()))
                }
            }
        }

        let mut id = |k: &'static str, v: Option<i64>, default: u8, range: std::ops::RangeInclusive<i64>| match v {
            None => default,
            Some(x) if range.contains(&x) => x as u8,
            Some(x) => {
                problems
                    .push((key(&["gcs", k]), format!("must be within {}..={}, got {x}", range.start(), range.end())));
                default
            }
        };
        let gcs_sysid = id("sysid", raw.gcs.sysid, 255, 1..=255);
        let gcs_compid = id("compid", raw.gcs.compid, crate::ids::ComponentId::MISSION_PLANNER.0, 0..=255);

        let on_abort = match raw.flight.on_abort.as_deref() {
            None | Some("rtl") => OnAbort::Rtl,
            Some("loiter") => OnAbort::Loiter,
            Some(other) => {
                problems
                    .push((key(&["flight", "on_abort"]), format!("must be \"rtl\" or \"loiter\", got \"{other}\"")));
                OnAbort::Rtl
            }
        };
        let defaults = crate::flight::run::FlyOptions::default();
        let mut secs = |k: &'static str, v: Option<f64>, default: Duration| match v {
            None => default,
            Some(x) if x.is_finite() && x >= 0.0 => Duration::from_secs_f64(x),
            Some(x) => {
                problems.push((key(&["flight", k]), format!("must be a non-negative number of seconds, got {x}")));
                default
            }
        };
        let wait = secs("wait_s", raw.flight.wait_s, defaults.wait);
        let lead = secs("lead_s", raw.flight.lead_s, defaults.lead);
        let keep = match raw.store.keep_days {
            None => None,
            Some(d) if d.is_finite() && d > 0.0 && d <= MAX_KEEP_DAYS => Some(Duration::from_secs_f64(d * 86_400.0)),
            Some(d) => {
                problems.push((
                    key(&["store", "keep_days"]),
                    format!("must be a number of days above 0 and at most {MAX_KEEP_DAYS}, got {d}"),
                ));
                None
            }
        };

        if !problems.is_empty() {
            return Err(located_error(text, file, problems).into());
        }

        let token_file = raw.http.token_file.map(|p| relative_to(dir, p)).unwrap_or_else(|| DEFAULT_TOKEN_FILE.into());
        let store_path = raw.store.path.map(|p| relative_to(dir, p)).unwrap_or_else(|| DEFAULT_STORE.into());
        let mut cfg = Config {
            bind,
            token_file,
            read_requires_token: raw.http.read_requires_token.unwrap_or(false),
            http,
            links,
            gcs_sysid,
            gcs_compid,
            store_path,
            keep,
            on_abort,
            wait,
            lead,
        };
        cfg.apply(over)?;
        Ok(cfg)
    }

    fn apply(&mut self, o: &Overrides) -> Result<(), ConfigError> {
        if let Some(b) = o.bind {
            self.bind = b;
        }
        if let Some(t) = &o.token_file {
            self.token_file = t.clone();
        }
        if let Some(r) = o.read_requires_token {
            self.read_requires_token = r;
        }
        if !o.links.is_empty() {
            self.links = o
                .links
                .iter()
                .map(|url| {
                    let cfg = LinkConfig {
                        url: url.clone(),
                        signing_key: o.signing_key.clone(),
                        require_signing: false,
                        udp_recv_buffer: None,
                        max_datagram: None,
                    };
                    cfg.resolve()
                        .map(|(url, options)| ResolvedLink { url, options })
                        .map_err(|e| ConfigError::Value(format!("--link {url}: {e}")))
                })
                .collect::<Result<_, _>>()?;
        }
        if let Some(s) = o.gcs_sysid {
            if s == 0 {
                return Err(ConfigError::Value("--gcs-sysid must be within 1..=255, got 0".into()));
            }
            self.gcs_sysid = s;
        }
        if let Some(c) = o.gcs_compid {
            self.gcs_compid = c;
        }
        if let Some(p) = &o.store_path {
            self.store_path = p.clone();
        }
        if let Some(a) = o.on_abort {
            self.on_abort = a;
        }
        Ok(())
    }

    /// The bearer token: the token file's only line, without a byte order mark and the
    /// whitespace around it; at least [`MIN_TOKEN_CHARS`] visible ASCII characters (what an
    /// `Authorization` header can carry), in a regular file of at most
    /// [`MAX_TOKEN_FILE_BYTES`]. Anything else is bad input naming the file, since every
    /// mutating route needs the token.
    pub fn read_token(&self) -> Result<String, ConfigError> {
        let file = self.token_file.display();
        let bad = |what: String| {
            ConfigError::Value(format!(
                "http.token_file {file}: {what} (write one, e.g. `head -c 32 /dev/urandom | od -An -tx1 | tr -d ' \\n' > {file}`)"
            ))
        };
        let text = crate::input::read_text_within(&self.token_file, MAX_TOKEN_FILE_BYTES)
            .map_err(|e| bad(format!("cannot read the bearer token: the file {e}")))?;
        let token = text.trim();
        if token.is_empty() {
            return Err(bad("the file is empty".into()));
        }
        if token.contains(char::is_whitespace) {
            return Err(bad("the file holds more than one word or line; the token is its only line".into()));
        }
        if let Some((i, c)) = token.chars().enumerate().find(|(_, c)| !c.is_ascii_graphic()) {
            return Err(bad(format!(
                "character {} of the token ({c:?}) is not visible ASCII, which an Authorization header cannot carry",
                i + 1
            )));
        }
        if token.len() < MIN_TOKEN_CHARS {
            return Err(bad(format!("the token is {} characters; at least {MIN_TOKEN_CHARS} are needed", token.len())));
        }
        Ok(token.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[http]
bind = "127.0.0.1:0"
token_file = "token"
read_requires_token = true
[[link]]
url = "udpin:0.0.0.0:14550"
signing_key_file = ""
[[link]]
url = "tcpout:127.0.0.1:5760"
[gcs]
sysid = 250
compid = 191
[store]
path = "/tmp/x.db"
[flight]
on_abort = "loiter"
wait_s = 10
"#;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, "c.toml", Path::new("/etc/r"), &Overrides::default())
    }

    #[test]
    fn the_documented_file_parses_and_relative_paths_follow_the_file() {
        let c = parse(GOOD).unwrap();
        assert_eq!(c.bind.port(), 0);
        assert_eq!(c.token_file, PathBuf::from("/etc/r/token"));
        assert!(c.read_requires_token);
        assert_eq!(c.links.len(), 2);
        assert!(c.links[0].options.signing.is_none());
        assert_eq!((c.gcs_sysid, c.gcs_compid), (250, 191));
        assert_eq!(c.on_abort, OnAbort::Loiter);
        assert_eq!(c.wait, Duration::from_secs(10));
        let d = parse("").unwrap();
        assert_eq!(d.bind.to_string(), DEFAULT_BIND);
        assert_eq!(d.on_abort, OnAbort::Rtl);
        assert!(d.links.is_empty());
        assert_eq!(d.keep, None, "kept for ever unless the file says");
        let k = parse("[store]\nkeep_days = 30\n").unwrap();
        assert_eq!(k.keep, Some(Duration::from_secs(30 * 86_400)));
        for bad in ["0", "-1", "nan", "40000"] {
            let s = parse(&format!("[store]\nkeep_days = {bad}\n")).unwrap_err().to_string();
            assert!(s.starts_with("c.toml:2:1: `store.keep_days`: must be a number of days above 0"), "{bad}: {s}");
        }
    }

    #[test]
    fn unknown_keys_and_bad_values_are_reported_with_file_line_column_and_field() {
        let e = parse("[http]\nbind = \"127.0.0.1:0\"\nport = 3\n").unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("c.toml:3:1: ") && s.contains("port"), "{s}");
        let bad = GOOD
            .replace("sysid = 250", "sysid = 0")
            .replace("\"loiter\"", "\"land\"")
            .replace("tcpout:127.0.0.1:5760", "pigeon:coop");
        let s = parse(&bad).unwrap_err().to_string();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 3, "{s}");
        assert!(lines[0].starts_with("c.toml:10:1: `link[1].url`: bad link `pigeon:coop`"), "{s}");
        assert!(lines[1].starts_with("c.toml:12:1: `gcs.sysid`: must be within 1..=255"), "{s}");
        assert!(lines[2].starts_with("c.toml:17:1: `flight.on_abort`: must be \"rtl\" or \"loiter\""), "{s}");
    }

    #[test]
    fn overrides_replace_the_file() {
        let over = Overrides {
            bind: Some("127.0.0.1:9".parse().unwrap()),
            links: vec!["udpout:127.0.0.1:1".into()],
            on_abort: Some(OnAbort::Rtl),
            store_path: Some("/x.db".into()),
            ..Overrides::default()
        };
        let c = Config::parse(GOOD, "c.toml", Path::new("/"), &over).unwrap();
        assert_eq!(c.bind.port(), 9);
        assert_eq!(c.links.len(), 1);
        assert_eq!(c.links[0].url.to_string(), "udpout:127.0.0.1:1");
        assert_eq!(c.on_abort, OnAbort::Rtl);
        assert_eq!(c.store_path, PathBuf::from("/x.db"));
        let bad = Overrides { links: vec!["nope".into()], ..Overrides::default() };
        let e = Config::parse("", "c.toml", Path::new("/"), &bad).unwrap_err();
        assert!(e.to_string().starts_with("--link nope: "), "{e}");
    }

    #[test]
    fn the_token_is_required_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = parse("").unwrap();
        c.token_file = dir.path().join("missing");
        assert!(c.read_token().unwrap_err().to_string().contains("cannot read"));
        c.token_file = dir.path().join("t");
        let token = |text: &[u8]| {
            std::fs::write(dir.path().join("t"), text).unwrap();
            c.read_token().map_err(|e| e.to_string())
        };
        let err = token(b"  \n").unwrap_err();
        assert!(err.starts_with(&format!("http.token_file {}: the file is empty", c.token_file.display())), "{err}");
        assert_eq!(token(b"s3cret-s3cret-s3cret\n").unwrap(), "s3cret-s3cret-s3cret");
        // A byte order mark, CRLF and trailing blank lines are not part of it.
        assert_eq!(token(b"\xEF\xBB\xBFs3cret-s3cret-s3cret\r\n\r\n").unwrap(), "s3cret-s3cret-s3cret");
        assert!(token(b"s3cret\n").unwrap_err().contains("the token is 6 characters; at least 16 are needed"));
        assert!(token(b"s3cret-s3cret-s3cret\nsecond\n").unwrap_err().contains("more than one word or line"));
        assert!(token("s3cret-s3cret-s3cr\u{e9}t".as_bytes()).unwrap_err().contains("character 19 of the token"));
        let big = token(&[b'a'; 4097]).unwrap_err();
        assert!(big.contains("the file is larger than the input limit of 4 KiB (4096 bytes)"), "{big}");
        c.token_file = "/dev/zero".into();
        let dev = c.read_token().unwrap_err().to_string();
        assert!(
            dev.starts_with("http.token_file /dev/zero: cannot read the bearer token: the file is not a regular file"),
            "{dev}"
        );
    }

    #[test]
    fn http_limits_have_defaults_and_are_checked() {
        let d = parse("").unwrap().http;
        assert_eq!(d, HttpLimits::default());
        assert_eq!(d.max_connections, 1024);
        // The documented file gives the defaults.
        let doc = include_str!("../../deploy/config.toml");
        assert_eq!(parse(doc).unwrap().http, d, "deploy/config.toml's [http] limits are the defaults");
        let c = parse("[http]\nmax_connections = 64\nheader_read_timeout_s = 2.5\nshutdown_grace_s = 1\n").unwrap();
        assert_eq!(c.http.max_connections, 64);
        assert_eq!(c.http.header_read_timeout, Duration::from_millis(2500));
        assert_eq!(c.http.shutdown_grace, Duration::from_secs(1));
        assert_eq!(c.http.idle_timeout, d.idle_timeout);
        let e = parse("[http]\nmax_connections = 0\nidle_timeout_s = -1\nbody_read_timeout_s = nan\n").unwrap_err();
        let lines: Vec<String> = e.to_string().lines().map(String::from).collect();
        assert_eq!(lines.len(), 3, "{e}");
        assert!(lines[0].starts_with("c.toml:2:1: `http.max_connections`: must be within 1..=1000000, got 0"), "{e}");
        assert!(lines[1].starts_with("c.toml:4:1: `http.body_read_timeout_s`: must be a number of seconds"), "{e}");
        assert!(lines[2].starts_with("c.toml:3:1: `http.idle_timeout_s`"), "{e}");
    }
}
