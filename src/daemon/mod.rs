//! The service (`rendezvous serve`): the links and vehicles of one [`Gcs`], the store, the
//! flights it runs and the HTTP API over them.
//!
//! Shaped like mini-redis's server: [`run`] takes a bound configuration and a shutdown
//! future; everything it starts hangs off one [`Service`] handle (no global state) and
//! one cancellation token, so shutting down is: stop accepting, let requests finish, end
//! event streams, mark running flights interrupted, close the links.
//!
//! ```text
//! links --> Gcs (vehicle table, VehicleHandles) --> fly() per flight --> Tracker
//!                                                                          |  view (watch)
//!   HTTP api  <---- Service { store, flights, events (broadcast), metrics } <-+  store rows
//! ```

pub mod config;
pub mod events;
pub mod flights;
pub mod metrics;
pub mod notify;

pub use config::{Config, ConfigError, OnAbort, Overrides};
use events::{EVENT_BUFFER, ServiceEvent};
use flights::Flights;
use metrics::{LinkSample, Metrics};
use notify::Notifier;

use crate::link::{Gcs, GcsIdentity, LinkUrl};
use crate::store::{Store, StoreError};
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::broadcast;
use tokio_util::sync::CancellationToken;

/// How long shutdown waits for flight tasks to record themselves interrupted.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(10);

/// Everything the API and the flight tasks share.
pub struct Service {
    pub config: Config,
    token: String,
    pub gcs: Arc<Gcs>,
    link_count: usize,
    pub store: Store,
    pub events: broadcast::Sender<ServiceEvent>,
    pub metrics: Metrics,
    pub flights: Flights,
    /// Cancelled when the service stops: flights, event streams and watchers end.
    pub shutdown: CancellationToken,
}

impl Service {
    /// Compare a presented bearer token with ours in constant time (for equal lengths).
    pub fn token_matches(&self, presented: &str) -> bool {
        let (a, b) = (self.token.as_bytes(), presented.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }

    /// Each link's status, with how many vehicles (and stale ones) it has.
    pub fn link_samples(&self) -> Vec<LinkSample> {
        let table = self.gcs.vehicles().borrow().clone();
        (0..self.link_count)
            .filter_map(|id| {
                let status = self.gcs.link_status(id)?.borrow().clone();
                let on_link: Vec<_> = table.iter().filter(|((_, l), _)| *l == id).map(|(_, v)| v).collect();
                let stale = on_link.iter().filter(|v| v.state().borrow().stale).count();
                Some(LinkSample { status, vehicles: on_link.len(), stale })
            })
            .collect()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("cannot listen on http://{addr}: {source}")]
    Bind { addr: SocketAddr, source: std::io::Error },
    #[error("link {url}: {source}")]
    Link { url: String, source: std::io::Error },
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

/// Run the service until `shutdown` resolves. `on_ready` is called once the store is open,
/// the links and HTTP are up (before readiness is reported to systemd).
pub async fn run(
    config: Config,
    notifier: Notifier,
    watchdog: Option<Duration>,
    shutdown: impl Future<Output = ()> + Send + 'static,
    on_ready: impl FnOnce(&Started),
) -> Result<(), DaemonError> {
    let token = config.read_token()?;
    let (store, interrupted) = Store::open(&config.store_path)?;
    for id in &interrupted {
        tracing::warn!("flight {id} was running when the service stopped: marked interrupted");
    }
    let listener = tokio::net::TcpListener::bind(config.bind)
        .await
        .map_err(|source| DaemonError::Bind { addr: config.bind, source })?;
    let http = listener.local_addr().map_err(|source| DaemonError::Bind { addr: config.bind, source })?;

    let mut identity = GcsIdentity {
        system: crate::ids::SystemId(config.gcs_sysid),
        component: crate::ids::ComponentId(config.gcs_compid),
        ..GcsIdentity::default()
    };
    identity.timing.command_min_timeout = crate::cli::fly::COMMAND_MIN_TIMEOUT;
    let mut gcs = Gcs::new(identity);
    let mut names = Vec::new();
    for l in &config.links {
        // udpin sockets are bound here, so that a port taken is a startup error and
        // port 0 names the port it got.
        let id = if let LinkUrl::UdpIn { addr } = &l.url {
            let link_err = |source| DaemonError::Link { url: l.url.to_string(), source };
            let sock = tokio::net::UdpSocket::bind(addr.as_str()).await.map_err(link_err)?;
            gcs.open_udp_socket(sock, l.options.clone()).map_err(link_err)?
        } else {
            gcs.open(l.url.clone(), l.options.clone())
        };
        names.push(gcs.link_status(id).map(|s| s.borrow().url.clone()).unwrap_or_default());
    }
    if names.is_empty() {
        tracing::warn!("no [[link]] configured: no vehicle will be heard");
    }
    let gcs = Arc::new(gcs);
    let svc = Arc::new(Service {
        link_count: names.len(),
        config,
        token,
        gcs: gcs.clone(),
        store,
        events: broadcast::channel(EVENT_BUFFER).0,
        metrics: Metrics::default(),
        flights: Flights::default(),
        shutdown: CancellationToken::new(),
    });
    let watcher = tokio::spawn(events::watch_vehicles(gcs.clone(), svc.events.clone(), svc.shutdown.clone()));
    let app = crate::api::app(svc.clone());

    let started = Started { http, links: names, interrupted };
    on_ready(&started);
    tracing::info!("listening on http://{http}; links: {}", started.links.join(", "));
    notifier.notify_or_log(&format!("READY=1\nSTATUS=listening on http://{http}"));
    let notifier = Arc::new(notifier);
    if let Some(every) = watchdog {
        let (svc, notifier) = (svc.clone(), notifier.clone());
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(every);
            loop {
                tokio::select! {
                    _ = tick.tick() => {}
                    _ = svc.shutdown.cancelled() => return,
                }
                // Only a service whose runtime turns and whose store answers is alive.
                match svc.store.ping() {
                    Ok(()) => notifier.notify_or_log("WATCHDOG=1"),
                    Err(e) => tracing::error!("watchdog: store does not answer ({e}); not notifying"),
                }
            }
        });
    }

    let stop = svc.shutdown.clone();
    let notify_stop = notifier.clone();
    let served = axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            tokio::select! {
                _ = shutdown => {}
                _ = stop.cancelled() => {}
            }
            tracing::info!("shutting down: no new requests; flights still running are marked interrupted");
            notify_stop.notify_or_log("STOPPING=1");
            stop.cancel();
        })
        .await;
    svc.shutdown.cancel();
    if tokio::time::timeout(SHUTDOWN_GRACE, svc.flights.wait()).await.is_err() {
        tracing::warn!("flight tasks did not finish within {SHUTDOWN_GRACE:?}");
    }
    let _ = watcher.await;
    gcs.set_state(mavlink::dialects::common::MavState::MAV_STATE_POWEROFF);
    gcs.shutdown();
    tracing::info!("stopped");
    served.map_err(DaemonError::Serve)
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
