//! The process of `rendezvous serve`: the [`Service`] with its HTTP API on one listener,
//! until a shutdown future resolves (SIGINT/SIGTERM for the command, anything for a test),
//! and systemd's readiness and watchdog protocol ([`notify`]). Connections are served by
//! [`conn`]: HTTP/1.1 with header, body and idle deadlines and a connection cap
//! (`[http]` in the configuration), and a shutdown that ends within `shutdown_grace_s`.
//!
//! Shaped like mini-redis's `server::run(listener, shutdown)`: [`run`] takes a listener
//! that is already bound and a shutdown future, so a test binds port 0 and drives it
//! in-process; [`serve`] is what the command runs (bind from the configuration, open the
//! service, tell systemd, run).
//!
//! May import: `api`, `service` and what they use. Nothing imports it but the CLI.

pub mod conn;
pub mod notify;

use crate::service::{Config, ConfigError, HttpLimits, Opened, Service, ServiceError};
use notify::Notifier;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// File descriptors kept beside `[http] max_connections`: the listener, the store, the
/// links, the runtime, standard streams, the journal and the refusals at the cap
/// ([`conn::REFUSING`]).
pub const FD_RESERVE: u64 = 128;
/// After an `accept` error (out of descriptors: EMFILE), wait this long before the next.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Service(#[from] ServiceError),
    #[error("cannot listen on http://{addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
}

/// Where the service listens, once it is up.
#[derive(Debug, Clone)]
pub struct Started {
    pub http: SocketAddr,
    /// Each link's name (a `udpin` link with its bound port).
    pub links: Vec<String>,
    /// Flights the store marked interrupted on open.
    pub interrupted: Vec<i64>,
}

/// Serve `svc`'s HTTP API on `listener` until `shutdown` resolves (or the service is
/// stopped from inside), then close the service: no new connections, event streams end,
/// idle connections close at once and the rest within `[http] shutdown_grace_s`, running
/// flights are marked interrupted, the links close.
pub async fn run(
    listener: TcpListener,
    svc: Arc<Service>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let app = crate::api::app(svc.clone());
    let limits = svc.config.http;
    let stop = svc.shutdown.clone();
    let kill = CancellationToken::new();
    let registry = conn::Registry::new(limits.max_connections);
    let tasks = TaskTracker::new();
    let refusing = conn::refusals();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = stop.cancelled() => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, _peer)) => match registry.admit() {
                    Some(slot) => {
                        tasks.spawn(conn::serve(stream, slot, app.clone(), limits, stop.clone(), kill.clone()));
                    }
                    None => conn::refuse(stream, &refusing),
                },
                Err(e) => accept_failed(e).await,
            },
        }
    }
    drop(listener);
    tracing::info!(
        "shutting down: no new requests; {} connections close within {:.1} s; flights still running are marked interrupted",
        registry.len(),
        limits.shutdown_grace.as_secs_f64()
    );
    stop.cancel();
    tasks.close();
    if tokio::time::timeout(limits.shutdown_grace, tasks.wait()).await.is_err() {
        tracing::warn!(
            "{} connections still open after the shutdown grace ({:.1} s): closed",
            registry.len(),
            limits.shutdown_grace.as_secs_f64()
        );
        kill.cancel();
        tasks.wait().await;
    }
    svc.close().await;
    tracing::info!("stopped");
    Ok(())
}

/// An `accept` that failed: a connection reset before it was taken is nothing; anything
/// else (out of file descriptors) is logged and waited out, never the end of the server.
async fn accept_failed(e: std::io::Error) {
    use std::io::ErrorKind::*;
    if matches!(e.kind(), ConnectionAborted | ConnectionReset | Interrupted) {
        return;
    }
    tracing::warn!("http: accept failed: {e}; retrying in {ACCEPT_BACKOFF:?}");
    tokio::time::sleep(ACCEPT_BACKOFF).await;
}

/// Make room for `limits.max_connections` under the process's file descriptor limit
/// (`RLIMIT_NOFILE`, systemd's `LimitNOFILE`): the soft limit is raised towards the hard
/// one where it is too low; a cap that does not fit even then is bad input.
pub fn fit_fd_limit(limits: &HttpLimits) -> Result<u64, ConfigError> {
    let need = limits.max_connections as u64 + FD_RESERVE;
    let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct it is given.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        return Ok(need);
    }
    let (soft, hard): (u64, u64) = (lim.rlim_cur, lim.rlim_max);
    if soft >= need {
        return Ok(soft);
    }
    if hard < need {
        return Err(ConfigError::Value(format!(
            "http.max_connections = {} needs {need} file descriptors (with {FD_RESERVE} kept for the store, links and runtime), over this process's limit of {hard} (RLIMIT_NOFILE, systemd's LimitNOFILE): lower http.max_connections or raise the limit",
            limits.max_connections
        )));
    }
    let raised = libc::rlimit { rlim_cur: need as libc::rlim_t, rlim_max: lim.rlim_max };
    // SAFETY: setrlimit reads the struct it is given; the soft limit stays under the hard one.
    if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } != 0 {
        return Err(ConfigError::Value(format!(
            "http.max_connections = {} needs {need} file descriptors; the limit is {soft} and could not be raised: {}",
            limits.max_connections,
            std::io::Error::last_os_error()
        )));
    }
    tracing::info!("file descriptor limit raised from {soft} to {need} for http.max_connections");
    Ok(need)
}

/// How often finished flights and plans older than `[store] keep_days` are deleted.
pub const PRUNE_EVERY: std::time::Duration = std::time::Duration::from_secs(3600);

/// What `rendezvous serve` runs: bind `config.bind`, open the service, call `on_ready`
/// (before readiness is reported to systemd), keep systemd's watchdog fed, serve until
/// `shutdown`.
pub async fn serve(
    config: Config,
    notifier: Notifier,
    watchdog: Option<Duration>,
    shutdown: impl Future<Output = ()> + Send + 'static,
    on_ready: impl FnOnce(&Started),
) -> Result<(), ServerError> {
    let bind = config.bind;
    fit_fd_limit(&config.http).map_err(|e| ServerError::Service(ServiceError::Config(e)))?;
    let listener = TcpListener::bind(bind).await.map_err(|source| ServerError::Bind { addr: bind, source })?;
    let http = listener.local_addr().map_err(|source| ServerError::Bind { addr: bind, source })?;
    let (svc, Opened { links, interrupted }) = Service::open(config).await?;
    let started = Started { http, links, interrupted };
    on_ready(&started);
    tracing::info!("listening on http://{http}; links: {}", started.links.join(", "));
    notifier.notify_or_log(&format!("READY=1\nSTATUS=listening on http://{http}"));
    let notifier = Arc::new(notifier);
    if let Some(every) = watchdog {
        let n = notifier.clone();
        svc.every(every, move || n.notify_or_log("WATCHDOG=1"));
    }
    if let Some(keep) = svc.config.keep {
        // Retention: at the start, then every PRUNE_EVERY.
        let s = svc.clone();
        svc.every(PRUNE_EVERY, move || s.prune(keep));
    }
    let shutdown = async move {
        shutdown.await;
        notifier.notify_or_log("STOPPING=1");
    };
    run(listener, svc, shutdown).await
}

/// SIGINT or SIGTERM, whichever comes first; the name of the signal.
///
/// The handlers are installed when this is called (inside the runtime), not when the future
/// is first polled: a signal that comes after the call, even before the service's first
/// turn (right after it said READY), stops it cleanly instead of killing it.
pub fn shutdown_signal() -> impl Future<Output = &'static str> + Send + 'static {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let streams = (signal(SignalKind::interrupt()), signal(SignalKind::terminate()));
        async move {
            match streams {
                (Ok(mut int), Ok(mut term)) => tokio::select! {
                    _ = int.recv() => "SIGINT",
                    _ = term.recv() => "SIGTERM",
                },
                _ => {
                    let _ = tokio::signal::ctrl_c().await;
                    "SIGINT"
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        async move {
            let _ = tokio::signal::ctrl_c().await;
            "Ctrl-C"
        }
    }
}
