//! The task that owns one link: it opens (and after a failure re-opens, with backoff) the
//! transport, feeds what it receives to the link's [`Ingress`] (framing, the UDP peer
//! table and its identity rules), starts a vehicle task for every autopilot heard, sends
//! the GCS heartbeat and everything the vehicles send.

use super::codec;
use super::ingress::{DEFAULT_CONFLICT_SILENCE, Ingress, IngressConfig, IngressEvent};
use super::signing::Signing;
use super::status::LinkStatus;
use super::udp;
use super::url::LinkUrl;
use crate::ids::{ComponentId, SystemId};
use crate::upload::{MissionTiming, Peer};
use crate::vehicle::{Inbound, Outbound, VehicleHandle, VehicleState, VehicleTask, spawn_vehicle};
use crate::wire::Identity;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::UdpSocket;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, warn};

/// Index of a link in its [`super::Gcs`].
pub type LinkId = usize;

/// Our identity and behaviour on every link.
#[derive(Debug, Clone)]
pub struct GcsIdentity {
    pub system: SystemId,
    pub component: ComponentId,
    pub heartbeat_period: Duration,
    pub timing: MissionTiming,
    /// A vehicle is stale after this long without a heartbeat (5 missed at 1 Hz).
    pub stale_after: Duration,
    /// An identity conflict (one system id from two addresses) lasts until one of the
    /// addresses has been silent this long; a vehicle silent this long is followed to a
    /// new address.
    pub conflict_silence: Duration,
}

impl Default for GcsIdentity {
    fn default() -> Self {
        GcsIdentity {
            system: SystemId::DEFAULT_GCS,
            component: ComponentId::MISSION_PLANNER,
            heartbeat_period: Duration::from_secs(1),
            timing: MissionTiming::default(),
            stale_after: Duration::from_secs(5),
            conflict_silence: DEFAULT_CONFLICT_SILENCE,
        }
    }
}

/// Vehicles heard on all links of a GCS, keyed by system id then link.
pub type VehicleTable = BTreeMap<(SystemId, LinkId), VehicleHandle>;

/// How a link gets its transport.
pub(crate) enum Source {
    Url(LinkUrl),
    /// An already bound UDP socket: connected (`peer`) = udpout-like, else udpin-like.
    Udp {
        sock: Option<UdpSocket>,
        local: SocketAddr,
        peer: Option<SocketAddr>,
    },
    /// An already bound TCP listener (`tcpin`-like).
    TcpListener(Option<tokio::net::TcpListener>, SocketAddr),
}

pub(crate) struct LinkTask {
    pub id: LinkId,
    pub name: String,
    pub source: Source,
    pub signing: Option<Arc<Signing>>,
    /// UDP receive buffer to ask for (0: the OS default).
    pub recv_buffer: usize,
    pub max_datagram: usize,
    pub gcs: GcsIdentity,
    pub status: watch::Sender<LinkStatus>,
    pub vehicles: Arc<watch::Sender<VehicleTable>>,
    /// What our heartbeat says about us (MAV_STATE), set through the `Gcs`.
    pub gcs_state: watch::Receiver<MavState>,
    pub cancel: CancellationToken,
}

enum Rx {
    Udp(Arc<UdpSocket>),
    Stream(Box<dyn AsyncRead + Unpin + Send>),
}

enum Tx {
    /// udpin: answer every vehicle at its own address.
    UdpServer(Arc<UdpSocket>),
    /// udpout: a connected socket.
    UdpClient(Arc<UdpSocket>),
    Stream(Box<dyn AsyncWrite + Unpin + Send>),
}

struct VehicleEntry {
    inbound: mpsc::Sender<Inbound>,
    identity: watch::Sender<Identity>,
}

struct State {
    ingress: Ingress,
    vehicles: HashMap<SystemId, VehicleEntry>,
    tasks: JoinSet<()>,
    out_tx: mpsc::Sender<Outbound>,
    stats: LinkStatus,
    seq: u8,
}

const VEHICLE_QUEUE: usize = 1024;

async fn open(source: &mut Source, listener: &mut Option<tokio::net::TcpListener>) -> std::io::Result<(Rx, Tx)> {
    match source {
        Source::Udp { sock, local, peer } => {
            // The injected socket is used once; a re-open binds the same address again.
            let s = match sock.take() {
                Some(s) => s,
                None => {
                    let s = UdpSocket::bind(*local).await?;
                    if let Some(p) = peer {
                        s.connect(*p).await?;
                    }
                    s
                }
            };
            let s = Arc::new(s);
            Ok(if peer.is_some() {
                (Rx::Udp(s.clone()), Tx::UdpClient(s))
            } else {
                (Rx::Udp(s.clone()), Tx::UdpServer(s))
            })
        }
        Source::TcpListener(l, addr) => {
            let l = l.take().expect("listener handed over once");
            let url = LinkUrl::TcpIn { addr: addr.to_string() };
            *listener = Some(l);
            *source = Source::Url(url);
            Box::pin(open(source, listener)).await
        }
        Source::Url(LinkUrl::UdpIn { addr }) => {
            let s = Arc::new(UdpSocket::bind(addr.as_str()).await?);
            Ok((Rx::Udp(s.clone()), Tx::UdpServer(s)))
        }
        Source::Url(LinkUrl::UdpOut { addr }) => {
            let remote = tokio::net::lookup_host(addr.as_str())
                .await?
                .next()
                .ok_or_else(|| std::io::Error::other(format!("{addr}: no address")))?;
            let local: SocketAddr =
                if remote.is_ipv4() { "0.0.0.0:0".parse() } else { "[::]:0".parse() }.map_err(std::io::Error::other)?;
            let s = UdpSocket::bind(local).await?;
            s.connect(remote).await?;
            let s = Arc::new(s);
            Ok((Rx::Udp(s.clone()), Tx::UdpClient(s)))
        }
        Source::Url(LinkUrl::TcpOut { addr }) => {
            let s = tokio::net::TcpStream::connect(addr.as_str()).await?;
            s.set_nodelay(true)?;
            let (r, w) = s.into_split();
            Ok((Rx::Stream(Box::new(r)), Tx::Stream(Box::new(w))))
        }
        Source::Url(LinkUrl::TcpIn { addr }) => {
            if listener.is_none() {
                *listener = Some(tokio::net::TcpListener::bind(addr.as_str()).await?);
            }
            let l = listener.as_ref().expect("listener");
            let (s, from) = l.accept().await?;
            info!("tcpin:{addr}: client {from} connected");
            s.set_nodelay(true)?;
            let (r, w) = s.into_split();
            Ok((Rx::Stream(Box::new(r)), Tx::Stream(Box::new(w))))
        }
        Source::Url(LinkUrl::Serial { path, baud }) => {
            use tokio_serial::SerialPortBuilderExt;
            let port = tokio_serial::new(path.as_str(), *baud).open_native_async().map_err(std::io::Error::other)?;
            let (r, w) = tokio::io::split(port);
            Ok((Rx::Stream(Box::new(r)), Tx::Stream(Box::new(w))))
        }
    }
}

/// Run a link until cancelled. Never returns an error: failures are logged, counted and
/// followed by a re-open with exponential backoff (100 ms .. 5 s).
pub(crate) async fn run_link(mut t: LinkTask) {
    let (out_tx, mut out_rx) = mpsc::channel::<Outbound>(1024);
    let mut st = State {
        ingress: Ingress::new(IngressConfig {
            name: t.name.clone(),
            gcs_system: t.gcs.system,
            gcs_component: t.gcs.component,
            conflict_silence: t.gcs.conflict_silence,
            max_datagram: t.max_datagram,
        }),
        vehicles: HashMap::new(),
        tasks: JoinSet::new(),
        out_tx,
        stats: LinkStatus { url: t.name.clone(), ..LinkStatus::default() },
        seq: 0,
    };
    let mut listener = None;
    let mut backoff = Duration::from_millis(100);
    loop {
        let opened = tokio::select! {
            _ = t.cancel.cancelled() => return,
            r = open(&mut t.source, &mut listener) => r,
        };
        let (mut rx, mut tx) = match opened {
            Ok(io) => io,
            Err(e) => {
                warn!("link {}: cannot open: {e}; retrying in {backoff:?}", t.name);
                st.stats.last_error = Some(e.to_string());
                st.stats.open = false;
                t.status.send_replace(st.stats.clone());
                tokio::select! {
                    _ = t.cancel.cancelled() => return,
                    _ = tokio::time::sleep(backoff) => {}
                }
                backoff = (backoff * 2).min(Duration::from_secs(5));
                continue;
            }
        };
        info!("link {}: open", t.name);
        backoff = Duration::from_millis(100);
        st.stats.open = true;
        t.status.send_replace(st.stats.clone());
        match serve(&t, &mut st, &mut rx, &mut tx, &mut out_rx).await {
            Ok(()) => return,
            Err(e) => {
                warn!("link {}: failed: {e}; re-opening", t.name);
                st.stats.open = false;
                st.stats.reopens += 1;
                st.stats.last_error = Some(e.to_string());
                t.status.send_replace(st.stats.clone());
                tokio::select! {
                    _ = t.cancel.cancelled() => return,
                    _ = tokio::time::sleep(backoff) => {}
                }
            }
        }
    }
}

async fn recv(rx: &mut Rx, buf: &mut [u8]) -> std::io::Result<(usize, Option<SocketAddr>)> {
    match rx {
        Rx::Udp(s) => match s.recv_from(buf).await {
            Ok((n, from)) => Ok((n, Some(from))),
            // ICMP port unreachable from a previous send: not a link failure.
            Err(e)
                if matches!(e.kind(), std::io::ErrorKind::ConnectionRefused | std::io::ErrorKind::ConnectionReset) =>
            {
                Ok((0, None))
            }
            Err(e) => Err(e),
        },
        Rx::Stream(r) => {
            let n = r.read(buf).await?;
            if n == 0 {
                return Err(std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "connection closed"));
            }
            Ok((n, None))
        }
    }
}

/// Serve an open transport; `Ok` on cancellation, `Err` when it fails.
async fn serve(
    t: &LinkTask,
    st: &mut State,
    rx: &mut Rx,
    tx: &mut Tx,
    out_rx: &mut mpsc::Receiver<Outbound>,
) -> std::io::Result<()> {
    let mut buf = vec![0u8; 65536];
    let mut enc = Vec::with_capacity(300);
    let mut events = Vec::new();
    let mut heartbeat = tokio::time::interval(t.gcs.heartbeat_period);
    heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Conflicts end a little after their silence period, whatever the heartbeat period.
    let sweep_period = (t.gcs.conflict_silence / 4).clamp(Duration::from_millis(10), Duration::from_millis(500));
    let mut sweep = tokio::time::interval(sweep_period);
    sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    st.ingress.reset_stream();
    let drops_before = st.stats.kernel_drops.unwrap_or(0);
    if let Rx::Udp(s) = rx {
        match udp::set_recv_buffer(&**s, t.recv_buffer) {
            Ok(got) => {
                st.stats.recv_buffer_bytes = Some(got as u64);
                if !udp::recv_buffer_granted(t.recv_buffer, got) {
                    warn!(
                        "link {}: UDP receive buffer is {got} bytes, asked for {} (raise net.core.rmem_max, or run \
                         with CAP_NET_ADMIN): a burst may be dropped by the kernel",
                        t.name, t.recv_buffer
                    );
                }
            }
            Err(e) => warn!("link {}: cannot set the UDP receive buffer: {e}", t.name),
        }
        st.stats.kernel_drops = udp::kernel_drops(&**s).map(|d| drops_before + d);
        t.status.send_replace(st.stats.clone());
    }
    loop {
        tokio::select! {
            _ = t.cancel.cancelled() => return Ok(()),
            r = recv(rx, &mut buf) => {
                let (n, from) = r?;
                let sig = t.signing.as_deref();
                let now = tokio::time::Instant::now().into_std();
                let before = urgent(&st.stats);
                match from {
                    Some(from) => st.ingress.datagram(now, from, &buf[..n], sig, &mut st.stats, &mut events),
                    None if n > 0 => st.ingress.stream(now, &buf[..n], sig, &mut st.stats, &mut events),
                    None => {}
                }
                for ev in events.drain(..) {
                    apply(t, st, ev);
                }
                if urgent(&st.stats) != before {
                    t.status.send_replace(st.stats.clone());
                }
            }
            Some(out) = out_rx.recv() => {
                send(t, st, tx, out.target, &out.msg, &mut enc).await?;
                // Drain what else is queued without going back through select.
                while let Ok(out) = out_rx.try_recv() {
                    send(t, st, tx, out.target, &out.msg, &mut enc).await?;
                }
            }
            _ = sweep.tick() => {
                st.ingress.tick(tokio::time::Instant::now().into_std(), &mut events);
                for ev in events.drain(..) {
                    apply(t, st, ev);
                }
            }
            _ = heartbeat.tick() => {
                let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    custom_mode: 0,
                    mavtype: MavType::MAV_TYPE_GCS,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                    base_mode: MavModeFlag::empty(),
                    system_status: *t.gcs_state.borrow(),
                    mavlink_version: 3,
                });
                send(t, st, tx, None, &hb, &mut enc).await?;
                if let Rx::Udp(s) = rx {
                    st.stats.kernel_drops = udp::kernel_drops(&**s).map(|d| drops_before + d);
                }
                t.status.send_replace(st.stats.clone());
            }
        }
    }
}

/// Counters whose change is published at once (the others at the next heartbeat tick):
/// what a test or an operator waits for.
fn urgent(s: &LinkStatus) -> (u64, u64, u64, u64) {
    (s.rejected_unsigned, s.rejected_bad_signature, s.identity_conflicts, s.oversize_datagrams)
}

fn apply(t: &LinkTask, st: &mut State, ev: IngressEvent) {
    match ev {
        IngressEvent::NewVehicle { system, component, mav_type, autopilot } => {
            if !st.vehicles.contains_key(&system) {
                start_vehicle(t, st, system, component, mav_type, autopilot);
            }
        }
        IngressEvent::Identity { system, identity } => {
            if let Some(v) = st.vehicles.get(&system) {
                v.identity.send_replace(identity);
            }
        }
        IngressEvent::Frame(f) => {
            let Ok(sys) = u8::try_from(f.header.system_id) else { return };
            if let Some(v) = st.vehicles.get(&SystemId(sys)) {
                let inb = Inbound { header: f.header, version: f.version, msg: f.msg, unknown: f.unknown };
                if v.inbound.try_send(inb).is_err() {
                    st.stats.dropped_overflow += 1;
                }
            }
        }
    }
}

fn start_vehicle(t: &LinkTask, st: &mut State, sys: SystemId, comp: ComponentId, mav_type: u8, autopilot: u8) {
    info!("link {}: vehicle {sys} (component {comp}) heard", t.name);
    let (in_tx, in_rx) = mpsc::channel(VEHICLE_QUEUE);
    let identity = st.ingress.identity(sys).unwrap_or_default();
    let (id_tx, id_rx) = watch::channel(identity.clone());
    let peer = Peer { gcs_system: t.gcs.system, gcs_component: t.gcs.component, system: sys, component: comp };
    let now = tokio::time::Instant::now().into_std();
    let mut initial = VehicleState::new(sys, comp, t.name.clone(), now);
    // Known before the task sees the heartbeat, so the first upload's read-back check
    // already knows whether item 0 is ArduPilot's home.
    initial.mav_type = mav_type;
    initial.autopilot = autopilot;
    initial.set_identity(&identity);
    let (handle, fut) = spawn_vehicle(
        VehicleTask {
            peer,
            timing: t.gcs.timing,
            stale_after: t.gcs.stale_after,
            inbound: in_rx,
            identity: id_rx,
            outbound: st.out_tx.clone(),
            cancel: t.cancel.child_token(),
        },
        initial,
    );
    st.tasks.spawn(fut);
    st.vehicles.insert(sys, VehicleEntry { inbound: in_tx, identity: id_tx });
    t.vehicles.send_modify(|v| {
        v.insert((sys, t.id), handle);
    });
}

async fn send(
    t: &LinkTask,
    st: &mut State,
    tx: &mut Tx,
    target: Option<SystemId>,
    msg: &MavMessage,
    enc: &mut Vec<u8>,
) -> std::io::Result<()> {
    let header = MavHeader { system_id: t.gcs.system.0 as u32, component_id: t.gcs.component.0, sequence: st.seq };
    st.seq = st.seq.wrapping_add(1);
    codec::encode_v2(header, msg, t.signing.as_deref(), enc);
    match tx {
        Tx::UdpServer(s) => match target {
            Some(sys) => match st.ingress.route(sys) {
                Some(addr) => {
                    udp_send_to(s, enc, addr, &t.name).await;
                    st.stats.frames_out += 1;
                }
                None => st.stats.unroutable += 1,
            },
            None => {
                for addr in st.ingress.addresses() {
                    udp_send_to(s, enc, addr, &t.name).await;
                    st.stats.frames_out += 1;
                }
            }
        },
        Tx::UdpClient(s) => {
            // Errors here are ICMP echoes (nobody listening yet): not a link failure.
            if let Err(e) = s.send(enc).await {
                debug!("link {}: send: {e}", t.name);
            }
            st.stats.frames_out += 1;
        }
        Tx::Stream(w) => {
            w.write_all(enc).await?;
            st.stats.frames_out += 1;
        }
    }
    Ok(())
}

async fn udp_send_to(s: &UdpSocket, bytes: &[u8], addr: SocketAddr, name: &str) {
    if let Err(e) = s.send_to(bytes, addr).await {
        debug!("link {name}: send to {addr}: {e}");
    }
}
