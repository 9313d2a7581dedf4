//! The process of `rendezvous serve`: the [`Service`] with its HTTP API on one listener,
//! until a shutdown future resolves (SIGINT/SIGTERM for the command, anything for a test),
//! and systemd's readiness and watchdog protocol ([`notify`]).
//!
//! Shaped like mini-redis's `server::run(listener, shutdown)`: [`run`] takes a listener
//! that is already bound and a shutdown future, so a test binds port 0 and drives it
//! in-process; [`serve`] is what the command runs (bind from the configuration, open the
//! service, tell systemd, run).
//!
//! May import: `api`, `service` and what they use. Nothing imports it but the CLI.

pub mod notify;

use crate::service::{Config, Opened, Service, ServiceError};
use notify::Notifier;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Service(#[from] ServiceError),
    #[error("cannot listen on http://{addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("HTTP server: {0}")]
    Serve(std::io::Error),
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
/// stopped from inside), then close the service: no new requests, event streams end,
/// running flights are marked interrupted, the links close.
pub async fn run(
    listener: TcpListener,
    svc: Arc<Service>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let app = crate::api::app(svc.clone());
    let stop = svc.shutdown.clone();
    let served = axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            tokio::select! {
                _ = shutdown => {}
                _ = stop.cancelled() => {}
            }
            tracing::info!("shutting down: no new requests; flights still running are marked interrupted");
            stop.cancel();
        })
        .await;
    svc.close().await;
    tracing::info!("stopped");
    served.map_err(ServerError::Serve)
}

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
    let shutdown = async move {
        shutdown.await;
        notifier.notify_or_log("STOPPING=1");
    };
    run(listener, svc, shutdown).await
}

/// SIGINT or SIGTERM, whichever comes first; the name of the signal.
pub async fn shutdown_signal() -> &'static str {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match (signal(SignalKind::interrupt()), signal(SignalKind::terminate())) {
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
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "Ctrl-C"
    }
}
