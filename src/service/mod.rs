//! The service behind `rendezvous serve`, without its HTTP: the links and vehicles of one
//! [`Gcs`], the store, the flights it runs ([`flights`]: each one is `fly`), the events it
//! streams ([`events`]) and its counters ([`metrics`]). The HTTP API ([`crate::api`]) and
//! the process around it ([`crate::server`]: listener, signals, systemd) sit above it, so
//! this room can be driven and tested without HTTP.
//!
//! Everything hangs off one [`Service`] handle (no global state) and one cancellation
//! token; [`Service::close`] ends it: event streams and flights stop (running flights are
//! marked interrupted), background tasks end, the links close.
//!
//! ```text
//! links --> Gcs (vehicle table, VehicleHandles) --> fly() per flight --> Tracker
//!                                                                          |  view (watch)
//!   HTTP api  <---- Service { store, flights, events (broadcast), metrics } <-+  store rows
//! ```
//!
//! May import: `flight`, `link`, `vehicle`, `upload`, `store`, `plandoc`, `scenario`,
//! `wire`, `ids` and what they use. Never `api`, `server` or `cli`.

pub mod config;
pub mod events;
pub mod flights;
pub mod http_limits;
pub mod metrics;

pub use config::{Config, ConfigError, OnAbort, Overrides};
use events::EventBus;
use flights::Flights;
pub use http_limits::HttpLimits;
use metrics::{LinkSample, Metrics};

use crate::link::{Gcs, GcsIdentity, LinkUrl};
use crate::store::{Store, StoreError};
use std::sync::Arc;
use std::time::Duration;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// How long closing waits for flight tasks to record themselves interrupted.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(10);

/// Everything the API and the flight tasks share.
pub struct Service {
    pub config: Config,
    token: String,
    pub gcs: Arc<Gcs>,
    link_count: usize,
    pub store: Arc<Store>,
    pub events: Arc<EventBus>,
    pub metrics: Metrics,
    pub flights: Flights,
    /// Cancelled when the service stops: flights, event streams and watchers end.
    pub shutdown: CancellationToken,
    /// The vehicle watcher and the other background tasks, awaited on close.
    background: TaskTracker,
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

    /// Open the store and every link of `config` and start watching the vehicles. `udpin`
    /// sockets are bound here, so that a port taken is a startup error and port 0 names
    /// the port it got.
    pub async fn open(config: Config) -> Result<(Arc<Service>, Opened), ServiceError> {
        let token = config.read_token()?;
        let (store, interrupted) = Store::open(&config.store_path)?;
        let store = Arc::new(store);
        for id in &interrupted {
            tracing::warn!("flight {id} was running when the service stopped: marked interrupted");
        }
        let mut identity = GcsIdentity {
            system: crate::ids::SystemId(config.gcs_sysid),
            component: crate::ids::ComponentId(config.gcs_compid),
            ..GcsIdentity::default()
        };
        identity.timing.command_min_timeout = crate::flight::COMMAND_MIN_TIMEOUT;
        let mut gcs = Gcs::new(identity);
        let mut names = Vec::new();
        for l in &config.links {
            let id = if let LinkUrl::UdpIn { addr } = &l.url {
                let link_err = |source| ServiceError::Link { url: l.url.to_string(), source };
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
            events: Arc::new(EventBus::new(Arc::clone(&store))),
            store,
            metrics: Metrics::default(),
            flights: Flights::default(),
            shutdown: CancellationToken::new(),
            background: TaskTracker::new(),
        });
        svc.background.spawn(events::watch_vehicles(gcs, svc.events.clone(), svc.shutdown.clone()));
        Ok((svc, Opened { links: names, interrupted }))
    }

    /// Delete finished flights and plans created more than `keep` ago ([`Store::prune`]),
    /// and log what went.
    pub fn prune(&self, keep: Duration) {
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let before = now.saturating_sub(keep).as_secs_f64();
        match self.store.prune(before) {
            Ok((0, 0)) => {}
            Ok((plans, flights)) => {
                tracing::info!("store: {flights} finished flights and {plans} plans older than {keep:?} deleted")
            }
            Err(e) => tracing::error!("store: pruning what is older than {keep:?}: {e}"),
        }
    }

    /// Call `tick` every `every` until the service stops, while the store answers (a
    /// watchdog: only a service whose runtime turns and whose store answers is alive).
    pub fn every(self: &Arc<Self>, every: Duration, tick: impl Fn() + Send + 'static) {
        let svc = self.clone();
        self.background.spawn(async move {
            let mut timer = tokio::time::interval(every);
            loop {
                tokio::select! {
                    _ = timer.tick() => {}
                    _ = svc.shutdown.cancelled() => return,
                }
                match svc.store.ping() {
                    Ok(()) => tick(),
                    Err(e) => tracing::error!("watchdog: store does not answer ({e}); not notifying"),
                }
            }
        });
    }

    /// Stop: event streams and flights end (running flights are marked interrupted, waiting
    /// at most `SHUTDOWN_GRACE` for them), background tasks end, the links close.
    pub async fn close(&self) {
        self.shutdown.cancel();
        if tokio::time::timeout(SHUTDOWN_GRACE, self.flights.wait()).await.is_err() {
            tracing::warn!("flight tasks did not finish within {SHUTDOWN_GRACE:?}");
        }
        self.background.close();
        self.background.wait().await;
        self.gcs.set_state(mavlink::dialects::common::MavState::MAV_STATE_POWEROFF);
        self.gcs.shutdown();
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("link {url}: {source}")]
    Link { url: String, source: std::io::Error },
}

/// What [`Service::open`] opened.
#[derive(Debug, Clone)]
pub struct Opened {
    /// Each link's name (a `udpin` link with its bound port).
    pub links: Vec<String>,
    /// Flights the store marked interrupted on open.
    pub interrupted: Vec<i64>,
}
