//! `[http]`'s connection limits and deadlines: how many connections the service holds and
//! how long a client may take, so that idle, silent or half-sent connections cannot use up
//! the file descriptors (the unit's `LimitNOFILE=4096`) or hold a shutdown. The server
//! (`crate::server`) applies them; this file holds their defaults and checks.

use crate::scenario::{KeyPath, Seg};
use std::time::Duration;

/// Defaults (documented in deploy/config.toml and docs/http-api.md). 1024 connections stay
/// well under the unit's `LimitNOFILE=4096` beside the store, the links and the runtime.
pub const DEFAULT_MAX_CONNECTIONS: usize = 1024;
pub const DEFAULT_HEADER_READ_TIMEOUT_S: f64 = 10.0;
pub const DEFAULT_BODY_READ_TIMEOUT_S: f64 = 30.0;
pub const DEFAULT_IDLE_TIMEOUT_S: f64 = 60.0;
pub const DEFAULT_SHUTDOWN_GRACE_S: f64 = 5.0;
/// Largest accepted `max_connections`; beyond it is a typo.
pub const MAX_MAX_CONNECTIONS: i64 = 1_000_000;
/// Longest accepted timeout or grace, seconds (a day).
pub const MAX_SECONDS: f64 = 86_400.0;

/// The limits in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HttpLimits {
    /// Connections held at once; at the cap the longest-idle one (no request in progress:
    /// silent, kept alive, or with a half-sent head) is closed for a new one, and with none
    /// idle the new one gets 503.
    pub max_connections: usize,
    /// A new connection's first request head must be complete this long after it was
    /// accepted; a later request's head, this long after its first byte.
    pub header_read_timeout: Duration,
    /// A request body must be complete this long after its head.
    pub body_read_timeout: Duration,
    /// A kept-alive connection with no byte of a next request is closed after this.
    pub idle_timeout: Duration,
    /// On shutdown, idle connections close at once; those still open (a request in
    /// progress, half-sent) this long after are closed.
    pub shutdown_grace: Duration,
}

impl Default for HttpLimits {
    fn default() -> Self {
        HttpLimits {
            max_connections: DEFAULT_MAX_CONNECTIONS,
            header_read_timeout: Duration::from_secs_f64(DEFAULT_HEADER_READ_TIMEOUT_S),
            body_read_timeout: Duration::from_secs_f64(DEFAULT_BODY_READ_TIMEOUT_S),
            idle_timeout: Duration::from_secs_f64(DEFAULT_IDLE_TIMEOUT_S),
            shutdown_grace: Duration::from_secs_f64(DEFAULT_SHUTDOWN_GRACE_S),
        }
    }
}

/// The keys as the file gives them (each optional).
#[derive(Debug, Default, Clone, Copy)]
pub struct RawHttpLimits {
    pub max_connections: Option<i64>,
    pub header_read_timeout_s: Option<f64>,
    pub body_read_timeout_s: Option<f64>,
    pub idle_timeout_s: Option<f64>,
    pub shutdown_grace_s: Option<f64>,
}

impl HttpLimits {
    /// The limits of `raw`, defaults for what it leaves out; each bad value is a problem
    /// at its key (`http.KEY`).
    pub fn check(raw: RawHttpLimits, problems: &mut Vec<(KeyPath, String)>) -> HttpLimits {
        let d = HttpLimits::default();
        let key = |k: &'static str| -> KeyPath { vec![Seg::Key("http"), Seg::Key(k)] };
        let max_connections = match raw.max_connections {
            None => d.max_connections,
            Some(n) if (1..=MAX_MAX_CONNECTIONS).contains(&n) => n as usize,
            Some(n) => {
                problems.push((key("max_connections"), format!("must be within 1..={MAX_MAX_CONNECTIONS}, got {n}")));
                d.max_connections
            }
        };
        let mut secs = |k: &'static str, v: Option<f64>, default: Duration| match v {
            None => default,
            Some(x) if x.is_finite() && x > 0.0 && x <= MAX_SECONDS => Duration::from_secs_f64(x),
            Some(x) => {
                problems
                    .push((key(k), format!("must be a number of seconds above 0 and at most {MAX_SECONDS}, got {x}")));
                default
            }
        };
        HttpLimits {
            max_connections,
            header_read_timeout: secs("header_read_timeout_s", raw.header_read_timeout_s, d.header_read_timeout),
            body_read_timeout: secs("body_read_timeout_s", raw.body_read_timeout_s, d.body_read_timeout),
            idle_timeout: secs("idle_timeout_s", raw.idle_timeout_s, d.idle_timeout),
            shutdown_grace: secs("shutdown_grace_s", raw.shutdown_grace_s, d.shutdown_grace),
        }
    }
}

/// A request body that was not complete within `[http] body_read_timeout_s` (the server's
/// body wrapper yields it; the API answers 408).
#[derive(Debug, Clone, Copy, thiserror::Error)]
#[error("the request body was not complete within {:.1} s (http.body_read_timeout_s)", .0.as_secs_f64())]
pub struct BodyTimeout(pub Duration);
