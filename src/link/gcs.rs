//! [`Gcs`]: the handle the CLI, the daemon and `fly` use. It opens links, finds vehicles
//! by system id and hands out [`VehicleHandle`]s for upload, download, commands and
//! telemetry. Dropping it stops every task it started.
//!
//! ```no_run
//! use rendezvous::ids::SystemId;
//! use rendezvous::link::{Gcs, GcsIdentity, LinkOptions};
//! use rendezvous::upload::Command;
//! use std::time::Duration;
//!
//! # async fn fly(items: Vec<rendezvous::mission::MissionItem>) -> anyhow::Result<()> {
//! let mut gcs = Gcs::new(GcsIdentity::default()); // sysid 255, compid 190, 1 Hz heartbeat
//! gcs.open("udpin:0.0.0.0:14550".parse()?, LinkOptions::default());
//! let v = gcs.vehicle(SystemId(1), Duration::from_secs(30)).await?; // first heartbeat
//!
//! let mut progress = v.progress(); // watch: items sent of total
//! let report = v.upload(&items).await?; // upload + read-back + item-by-item check
//! println!("{} items, {} retries in {:?}", report.items, report.retries(), report.elapsed);
//!
//! v.command(Command::set_message_interval(33, Some(Duration::from_millis(200)))).await?;
//! v.set_mode_auto().await?;
//! v.arm(true).await?;
//! v.set_current(1, 1).await?; // accepted, and confirmed from MISSION_CURRENT
//!
//! let mut state = v.state(); // watch: position, speeds, battery, mission, fix, home, ...
//! let s = state.wait_for(|s| s.valid_position().is_some()).await?;
//! let mut events = v.events(); // broadcast: reached, current changed, STATUSTEXT, ...
//! # let _ = (s, progress.changed(), events.recv()); Ok(()) }
//! ```

use super::codec::MAX_FRAME_LEN;
use super::ingress::DEFAULT_MAX_DATAGRAM;
use super::signing::{Signing, SigningKey};
use super::status::LinkStatus;
use super::task::{GcsIdentity, LinkId, LinkTask, Source, VehicleTable, run_link};
use super::udp;
use super::url::LinkUrl;
use crate::ids::SystemId;
use crate::mission::MissionItem;
use crate::upload::MissionError;
use crate::vehicle::{UploadReport, VehicleHandle, VehicleState};
use mavlink::dialects::common::MavState;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;

/// MAVLink 2 signing of one link.
#[derive(Debug, Clone)]
pub struct SigningOptions {
    pub key: SigningKey,
    /// Reject unsigned frames (and MAVLink 1). Badly signed frames are always rejected.
    pub require: bool,
    /// Link id written into our signatures.
    pub link_id: u8,
}

#[derive(Debug, Clone)]
pub struct LinkOptions {
    pub signing: Option<SigningOptions>,
    /// UDP receive buffer to ask the OS for, bytes ([`udp::DEFAULT_RECV_BUFFER`], 4 MiB;
    /// 0 keeps the OS default). What was granted is in [`LinkStatus::recv_buffer_bytes`].
    pub udp_recv_buffer: usize,
    /// Longer datagrams are dropped unparsed ([`DEFAULT_MAX_DATAGRAM`]; see
    /// [`super::ingress`] for the rule). At least [`MAX_FRAME_LEN`].
    pub max_datagram: usize,
}

impl Default for LinkOptions {
    fn default() -> Self {
        LinkOptions { signing: None, udp_recv_buffer: udp::DEFAULT_RECV_BUFFER, max_datagram: DEFAULT_MAX_DATAGRAM }
    }
}

/// One link as written in a configuration file (e.g. the daemon's TOML):
/// `{ url = "udpin:0.0.0.0:14550", signing_key = "key.bin", require_signing = true }`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    pub url: String,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex digits).
    #[serde(default)]
    pub signing_key: Option<std::path::PathBuf>,
    /// Reject unsigned frames (needs `signing_key`).
    #[serde(default)]
    pub require_signing: bool,
    /// UDP receive buffer, bytes (default 4 MiB; 0 = the OS default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub udp_recv_buffer: Option<usize>,
    /// Largest datagram accepted, bytes (default 4480, at least 280).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_datagram: Option<usize>,
}

/// A [`LinkConfig`] that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LinkConfigError {
    #[error(transparent)]
    Url(#[from] super::url::LinkUrlError),
    #[error(transparent)]
    Key(#[from] super::signing::KeyError),
    #[error("link {0}: require_signing needs a signing_key")]
    RequireWithoutKey(String),
    #[error("link {url}: max_datagram {got} is below the largest MAVLink frame ({MAX_FRAME_LEN} bytes)")]
    MaxDatagram { url: String, got: usize },
}

impl LinkConfig {
    /// Parse the URL and load the key.
    pub fn resolve(&self) -> Result<(LinkUrl, LinkOptions), LinkConfigError> {
        let url: LinkUrl = self.url.parse()?;
        let defaults = LinkOptions::default();
        let max_datagram = self.max_datagram.unwrap_or(defaults.max_datagram);
        if max_datagram < MAX_FRAME_LEN {
            return Err(LinkConfigError::MaxDatagram { url: self.url.clone(), got: max_datagram });
        }
        let signing = match &self.signing_key {
            Some(p) => Some(SigningOptions { key: SigningKey::load(p)?, require: self.require_signing, link_id: 0 }),
            None if self.require_signing => return Err(LinkConfigError::RequireWithoutKey(self.url.clone())),
            None => None,
        };
        Ok((
            url,
            LinkOptions {
                signing,
                udp_recv_buffer: self.udp_recv_buffer.unwrap_or(defaults.udp_recv_buffer),
                max_datagram,
            },
        ))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GcsError {
    #[error("no heartbeat from system {system} within {waited:?} on {links}")]
    NoVehicle { system: SystemId, waited: Duration, links: String },
    #[error("system {system}: {source}")]
    Mission { system: SystemId, source: MissionError },
}

/// A ground station: our identity, the links, the vehicles heard on them.
pub struct Gcs {
    identity: GcsIdentity,
    links: Vec<(String, watch::Receiver<LinkStatus>)>,
    table_tx: Arc<watch::Sender<VehicleTable>>,
    table: watch::Receiver<VehicleTable>,
    state: watch::Sender<MavState>,
    cancel: CancellationToken,
    tasks: JoinSet<()>,
}

impl Gcs {
    /// A GCS with no links yet (call inside a tokio runtime).
    pub fn new(identity: GcsIdentity) -> Gcs {
        let (tx, rx) = watch::channel(VehicleTable::new());
        Gcs {
            identity,
            links: Vec::new(),
            table_tx: Arc::new(tx),
            table: rx,
            state: watch::channel(MavState::MAV_STATE_ACTIVE).0,
            cancel: CancellationToken::new(),
            tasks: JoinSet::new(),
        }
    }

    pub fn identity(&self) -> &GcsIdentity {
        &self.identity
    }

    fn start(&mut self, name: String, source: Source, opts: LinkOptions) -> LinkId {
        let id = self.links.len();
        let (status_tx, status_rx) = watch::channel(LinkStatus { url: name.clone(), ..LinkStatus::default() });
        let signing = opts.signing.map(|s| Arc::new(Signing::new(s.key, s.link_id, s.require)));
        let task = LinkTask {
            id,
            name: name.clone(),
            source,
            signing,
            recv_buffer: opts.udp_recv_buffer,
            max_datagram: opts.max_datagram.max(MAX_FRAME_LEN),
            gcs: self.identity.clone(),
            status: status_tx,
            vehicles: self.table_tx.clone(),
            gcs_state: self.state.subscribe(),
            cancel: self.cancel.child_token(),
        };
        self.tasks.spawn(run_link(task));
        self.links.push((name, status_rx));
        id
    }

    /// Open a link. Never fails: a link that cannot be opened (or fails later) is retried
    /// with backoff in its task; watch [`Gcs::link_status`].
    pub fn open(&mut self, url: LinkUrl, opts: LinkOptions) -> LinkId {
        self.start(url.to_string(), Source::Url(url), opts)
    }

    /// Open a link from its configuration (bad URL or key file: error, nothing opened).
    pub fn open_config(&mut self, cfg: &LinkConfig) -> Result<LinkId, LinkConfigError> {
        let (url, opts) = cfg.resolve()?;
        Ok(self.open(url, opts))
    }

    /// Use an already bound UDP socket: connected = `udpout`-like, else `udpin`-like
    /// (tests bind port 0 and pass the socket in).
    pub fn open_udp_socket(&mut self, sock: UdpSocket, opts: LinkOptions) -> std::io::Result<LinkId> {
        let local = sock.local_addr()?;
        let peer = sock.peer_addr().ok();
        let name = match peer {
            Some(p) => format!("udpout:{p}"),
            None => format!("udpin:{local}"),
        };
        Ok(self.start(name, Source::Udp { sock: Some(sock), local, peer }, opts))
    }

    /// Use an already bound TCP listener (`tcpin`-like; one client at a time).
    pub fn open_tcp_listener(
        &mut self,
        listener: tokio::net::TcpListener,
        opts: LinkOptions,
    ) -> std::io::Result<LinkId> {
        let local = listener.local_addr()?;
        Ok(self.start(format!("tcpin:{local}"), Source::TcpListener(Some(listener), local), opts))
    }

    /// Counters and health of a link.
    pub fn link_status(&self, id: LinkId) -> Option<watch::Receiver<LinkStatus>> {
        self.links.get(id).map(|l| l.1.clone())
    }

    /// Every vehicle heard, keyed by (system, link). Follow with `changed()`.
    pub fn vehicles(&self) -> watch::Receiver<VehicleTable> {
        self.table.clone()
    }

    /// The state of every vehicle heard (one entry per vehicle and link), in system id
    /// order: what `rendezvous vehicles --json` prints and `/v1/vehicles` serves.
    pub fn vehicle_states(&self) -> Vec<VehicleState> {
        self.table.borrow().values().map(|v| v.state().borrow().clone()).collect()
    }

    /// The vehicle with this system id, if heard (on the first link that heard it).
    pub fn vehicle_now(&self, system: SystemId) -> Option<VehicleHandle> {
        first(&self.table.borrow(), system)
    }

    /// Wait up to `timeout` for the first heartbeat of `system`.
    pub async fn vehicle(&self, system: SystemId, timeout: Duration) -> Result<VehicleHandle, GcsError> {
        match wait_vehicle(self.table.clone(), system, timeout).await {
            Some(v) => Ok(v),
            None => Err(GcsError::NoVehicle {
                system,
                waited: timeout,
                links: self.links.iter().map(|l| l.0.as_str()).collect::<Vec<_>>().join(", "),
            }),
        }
    }

    /// Upload and verify several missions concurrently, each to the vehicle with that
    /// system id (waited for up to `wait`). One vehicle failing does not affect the others;
    /// results come back in the order of `jobs`.
    pub async fn upload_all(
        &self,
        jobs: Vec<(SystemId, Vec<MissionItem>)>,
        wait: Duration,
    ) -> Vec<(SystemId, Result<UploadReport, GcsError>)> {
        let mut set = JoinSet::new();
        for (i, (system, items)) in jobs.into_iter().enumerate() {
            let table = self.table.clone();
            let links = self.links.iter().map(|l| l.0.clone()).collect::<Vec<_>>().join(", ");
            set.spawn(async move {
                let Some(v) = wait_vehicle(table, system, wait).await else {
                    return (i, system, Err(GcsError::NoVehicle { system, waited: wait, links }));
                };
                let r = v.upload(&items).await.map_err(|source| GcsError::Mission { system, source });
                (i, system, r)
            });
        }
        let mut out: Vec<_> = set.join_all().await;
        out.sort_by_key(|r| r.0);
        out.into_iter().map(|(_, s, r)| (s, r)).collect()
    }

    /// What our heartbeat reports as our MAV_STATE from the next beat on (default ACTIVE;
    /// e.g. CRITICAL when the daemon has lost a vehicle, POWEROFF before shutting down).
    pub fn set_state(&self, state: MavState) {
        self.state.send_replace(state);
    }

    /// Stop every link and vehicle task (also done on drop).
    pub fn shutdown(&self) {
        self.cancel.cancel();
    }
}

impl Drop for Gcs {
    fn drop(&mut self) {
        self.cancel.cancel();
        // `tasks` aborts whatever is still running when it drops.
    }
}

async fn wait_vehicle(
    mut rx: watch::Receiver<VehicleTable>,
    system: SystemId,
    timeout: Duration,
) -> Option<VehicleHandle> {
    let found = tokio::time::timeout(timeout, rx.wait_for(|t| first(t, system).is_some())).await;
    match found {
        Ok(Ok(t)) => first(&t, system),
        _ => None,
    }
}

fn first(t: &VehicleTable, system: SystemId) -> Option<VehicleHandle> {
    t.range((system, 0)..=(system, usize::MAX)).next().map(|(_, v)| v.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_config_from_toml() {
        let dir = tempfile::tempdir().unwrap();
        let key = dir.path().join("key.hex");
        std::fs::write(&key, "ab".repeat(32)).unwrap();
        let text = format!("url = \"udpin:0.0.0.0:14550\"\nsigning_key = {:?}\nrequire_signing = true\n", key);
        let cfg: LinkConfig = toml::from_str(&text).unwrap();
        let (url, opts) = cfg.resolve().unwrap();
        assert_eq!(url.to_string(), "udpin:0.0.0.0:14550");
        assert!(opts.signing.unwrap().require);
        let plain = |url: &str| LinkConfig {
            url: url.into(),
            signing_key: None,
            require_signing: false,
            udp_recv_buffer: None,
            max_datagram: None,
        };
        assert!(matches!(plain("udpin:x").resolve(), Err(LinkConfigError::Url(_))));
        let nokey = LinkConfig { require_signing: true, ..plain("udpout:h:1") };
        assert!(matches!(nokey.resolve(), Err(LinkConfigError::RequireWithoutKey(_))));
        let small = LinkConfig { max_datagram: Some(100), ..plain("udpin:0.0.0.0:1") };
        assert!(matches!(small.resolve(), Err(LinkConfigError::MaxDatagram { got: 100, .. })));
        let (_, opts) = plain("udpin:0.0.0.0:1").resolve().unwrap();
        assert_eq!((opts.udp_recv_buffer, opts.max_datagram), (udp::DEFAULT_RECV_BUFFER, 4480));
        let cfg: LinkConfig =
            toml::from_str("url = \"udpin:0.0.0.0:1\"\nudp_recv_buffer = 0\nmax_datagram = 280\n").unwrap();
        let (_, opts) = cfg.resolve().unwrap();
        assert_eq!((opts.udp_recv_buffer, opts.max_datagram), (0, 280));
    }
}
