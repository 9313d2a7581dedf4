//! The vehicle task and its handle.

use super::state::{VehicleEvent, VehicleState};
use crate::ids::{ComponentId, SystemId};
use crate::mission::MissionItem;
use crate::upload::{
    Clearer, Command, CommandReport, CommandSender, DownloadReport, Downloader, Item0, Machine, MissionError,
    MissionTiming, ParamReader, ParamReport, Peer, Progress, RttEstimator, Stage, Storage, UploadStats, Uploader,
    verify_stored,
};
use crate::wire::{Identity, UnknownEnum};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio_util::sync::CancellationToken;

/// A frame from the vehicle's system, handed over by the link task.
#[derive(Debug)]
pub(crate) struct Inbound {
    pub header: MavHeader,
    pub version: MavlinkVersion,
    pub msg: MavMessage,
    /// Enum values the dialect does not know, as sent.
    pub unknown: Vec<UnknownEnum>,
}

/// A message for the link task to send to `target`.
#[derive(Debug)]
pub(crate) struct Outbound {
    pub target: Option<SystemId>,
    pub msg: MavMessage,
}

type Reply<T> = oneshot::Sender<Result<T, MissionError>>;

enum Request {
    Upload(Vec<MissionItem>, Option<MissionTiming>, Reply<UploadStats>),
    Download(Reply<DownloadReport>),
    Clear(Reply<()>),
    Command(Command, Reply<CommandReport>),
    SetCurrent(u16, u16, Reply<CommandReport>),
    Params(Vec<String>, Reply<ParamReport>),
}

impl Request {
    /// Answer without running it.
    fn refuse(self, e: MissionError) {
        // The caller may have gone; fine.
        let _ = match self {
            Request::Upload(_, _, r) => r.send(Err(e)).is_ok(),
            Request::Download(r) => r.send(Err(e)).is_ok(),
            Request::Clear(r) => r.send(Err(e)).is_ok(),
            Request::Command(_, r) | Request::SetCurrent(_, _, r) => r.send(Err(e)).is_ok(),
            Request::Params(_, r) => r.send(Err(e)).is_ok(),
        };
    }
}

/// An upload that was read back and verified.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct UploadReport {
    pub system: SystemId,
    pub items: usize,
    pub upload: UploadStats,
    /// Retransmissions during the (last) read-back.
    pub readback_retries: u32,
    /// The first read-back differed and the upload was repeated without re-sends.
    pub conservative_retry: bool,
    /// Upload + read-back + check.
    #[serde(serialize_with = "ser_secs")]
    pub elapsed: Duration,
}

impl UploadReport {
    /// All our retransmissions (upload and read-back).
    pub fn retries(&self) -> u32 {
        self.upload.retries + self.readback_retries
    }
}

fn ser_secs<S: serde::Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64())
}

/// A cheap, cloneable handle to one vehicle's task. All methods are cancel-safe: dropping
/// the future abandons the exchange (the task goes on with the next one).
#[derive(Debug, Clone)]
pub struct VehicleHandle {
    pub system: SystemId,
    /// The autopilot component (target of mission messages and commands).
    pub component: ComponentId,
    requests: mpsc::Sender<Request>,
    state: watch::Receiver<VehicleState>,
    progress: watch::Receiver<Progress>,
    events: broadcast::Sender<VehicleEvent>,
}

impl VehicleHandle {
    /// Events from now on (items reached, current item, mode, STATUSTEXT, staleness).
    /// A slow subscriber gets `RecvError::Lagged` rather than blocking the vehicle.
    pub fn events(&self) -> broadcast::Receiver<VehicleEvent> {
        self.events.subscribe()
    }

    /// Telemetry and status; `borrow()` for a snapshot, `changed()` to follow it.
    pub fn state(&self) -> watch::Receiver<VehicleState> {
        self.state.clone()
    }

    /// Progress of the current (or last) mission transfer.
    pub fn progress(&self) -> watch::Receiver<Progress> {
        self.progress.clone()
    }

    /// Every exchange (upload, download, clear, command, parameters) is refused while the vehicle's
    /// system id is in conflict ([`MissionError::IdentityConflict`]); one running when a
    /// conflict starts is abandoned with that error.
    async fn call<T>(&self, make: impl FnOnce(Reply<T>) -> Request) -> Result<T, MissionError> {
        if let Some(e) = self.state.borrow().conflict_error() {
            return Err(e);
        }
        let (tx, rx) = oneshot::channel();
        self.requests.send(make(tx)).await.map_err(|_| MissionError::Closed)?;
        rx.await.map_err(|_| MissionError::Closed)?
    }

    /// Upload `items` (as seq 0..n), read them back and compare item by item with
    /// [`MissionItem::same_on_vehicle`]: item 0 loosely on ArduPilot (it stores home
    /// there) and, on ArduPlane, after its known storage rules
    /// ([`crate::upload::ardupilot_plane_stored`]: waypoint param1/param4 dropped, radii in
    /// whole metres, DO_* items in frame 0, altitude to the centimetre). A mismatch is an
    /// error.
    ///
    /// If the read-back differs after an upload in which we re-sent items on our own,
    /// the upload is repeated once without doing so ([`MissionTiming::conservative`]):
    /// some vehicles (MAVSDK's MissionRawServer) store duplicated items.
    pub async fn upload(&self, items: &[MissionItem]) -> Result<UploadReport, MissionError> {
        let t0 = tokio::time::Instant::now();
        let (item0, storage) = {
            let s = self.state.borrow();
            let plane = s.is_ardupilot() && s.mav_type == mavlink::dialects::common::MavType::MAV_TYPE_FIXED_WING as u8;
            match (s.is_ardupilot(), plane) {
                (true, true) => (Item0::Loose, Storage::ArduPlane),
                (true, false) => (Item0::Loose, Storage::Exact),
                _ => (Item0::Strict, Storage::Exact),
            }
        };
        let mut upload = self.upload_with(items, None).await?;
        let mut back = self.download().await?;
        let mut conservative_retry = false;
        if let Err(e) = verify_stored(items, &back.items, item0, storage) {
            let duplicates_possible = upload.retries > 0 || back.retries > 0;
            if !duplicates_possible || !matches!(e, MissionError::Mismatch { .. } | MissionError::CountMismatch { .. })
            {
                return Err(e);
            }
            tracing::warn!("system {}: read-back differs ({e}); uploading again without re-sends", self.system);
            conservative_retry = true;
            upload = self.upload_with(items, Some(MissionTiming::default().conservative())).await?;
            back = self.download().await?;
            verify_stored(items, &back.items, item0, storage)?;
        }
        Ok(UploadReport {
            system: self.system,
            items: items.len(),
            upload,
            readback_retries: back.retries,
            conservative_retry,
            elapsed: t0.elapsed(),
        })
    }

    /// Upload without reading back.
    pub async fn upload_unverified(&self, items: &[MissionItem]) -> Result<UploadStats, MissionError> {
        self.upload_with(items, None).await
    }

    /// Upload with other timing than the vehicle's default, without reading back. Every
    /// upload is checked first ([`crate::mission::check::check_items`]): a mission with a
    /// NaN altitude, a latitude out of range, ... is refused before anything is sent.
    pub async fn upload_with(
        &self,
        items: &[MissionItem],
        timing: Option<MissionTiming>,
    ) -> Result<UploadStats, MissionError> {
        let problems = crate::mission::check::check_items(items);
        if !problems.is_empty() {
            return Err(MissionError::Invalid(crate::mission::check::CheckError { problems }));
        }
        let items = items.to_vec();
        self.call(|r| Request::Upload(items, timing, r)).await
    }

    /// Read the mission from the vehicle.
    pub async fn download(&self) -> Result<DownloadReport, MissionError> {
        self.call(Request::Download).await
    }

    /// MISSION_CLEAR_ALL, then read back: the vehicle must report an empty mission.
    pub async fn clear(&self) -> Result<(), MissionError> {
        self.call(Request::Clear).await?;
        let back = self.download().await?;
        if !back.items.is_empty() {
            return Err(MissionError::CountMismatch { stage: Stage::Clear, sent: 0, got: back.items.len() });
        }
        Ok(())
    }

    /// COMMAND_LONG with COMMAND_ACK and retries (see [`Command`] for the usual ones).
    pub async fn command(&self, command: Command) -> Result<CommandReport, MissionError> {
        self.call(|r| Request::Command(command, r)).await
    }

    /// MAV_CMD_DO_SET_MISSION_CURRENT to item `seq`, done once it is ACCEPTED and
    /// MISSION_CURRENT reports `expect` (see [`CommandSender::set_current`]: ArduPlane only
    /// ever reports NAV items, so a set-current to a DO item is confirmed by the NAV item
    /// after it).
    pub async fn set_current(&self, seq: u16, expect: u16) -> Result<CommandReport, MissionError> {
        self.call(|r| Request::SetCurrent(seq, expect, r)).await
    }

    /// Read parameters by name (PARAM_REQUEST_READ); names the vehicle never answers for
    /// are listed in [`ParamReport::missing`].
    pub async fn read_params(&self, names: &[&str]) -> Result<ParamReport, MissionError> {
        let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
        self.call(|r| Request::Params(names, r)).await
    }

    /// Arm (or disarm).
    pub async fn arm(&self, arm: bool) -> Result<CommandReport, MissionError> {
        self.command(Command::arm(arm, false)).await
    }

    /// ArduPlane AUTO.
    pub async fn set_mode_auto(&self) -> Result<CommandReport, MissionError> {
        self.command(Command::set_mode_auto()).await
    }

    /// Stream message `id` every `interval` (MAV_CMD_SET_MESSAGE_INTERVAL).
    pub async fn set_message_interval(&self, id: u32, interval: Duration) -> Result<CommandReport, MissionError> {
        self.command(Command::set_message_interval(id, Some(interval))).await
    }
}

/// A running exchange with its reply channel, type-erased for the task.
trait Active: Send {
    fn start(&mut self, now: Instant);
    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage);
    fn handle_timeout(&mut self, now: Instant);
    fn poll_transmit(&mut self) -> Option<MavMessage>;
    fn poll_timeout(&self) -> Option<Instant>;
    fn progress(&self) -> Option<Progress>;
    fn rtt(&self) -> RttEstimator;
    /// Send the result if there is one; true when finished.
    fn try_finish(&mut self) -> bool;
    fn abandoned(&self) -> bool;
    /// Finish with an error instead of the machine's result.
    fn fail(&mut self, e: MissionError);
}

struct Running<M: Machine, T, F: Fn(M::Output) -> T + Send> {
    m: M,
    reply: Option<Reply<T>>,
    map: F,
}

impl<M: Machine, T: Send, F: Fn(M::Output) -> T + Send> Active for Running<M, T, F> {
    fn start(&mut self, now: Instant) {
        self.m.start(now)
    }
    fn handle_message(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        self.m.handle_message(now, header, msg)
    }
    fn handle_timeout(&mut self, now: Instant) {
        self.m.handle_timeout(now)
    }
    fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.m.poll_transmit()
    }
    fn poll_timeout(&self) -> Option<Instant> {
        self.m.poll_timeout()
    }
    fn progress(&self) -> Option<Progress> {
        self.m.progress()
    }
    fn rtt(&self) -> RttEstimator {
        self.m.rtt()
    }
    fn try_finish(&mut self) -> bool {
        match self.m.take_result() {
            Some(r) => {
                if let Some(tx) = self.reply.take() {
                    let _ = tx.send(r.map(&self.map)); // the caller may have gone; fine
                }
                true
            }
            None => false,
        }
    }
    fn abandoned(&self) -> bool {
        self.reply.as_ref().is_none_or(|r| r.is_closed())
    }
    fn fail(&mut self, e: MissionError) {
        if let Some(tx) = self.reply.take() {
            let _ = tx.send(Err(e));
        }
    }
}

fn running<M: Machine + 'static, T: Send + 'static>(
    m: M,
    reply: Reply<T>,
    map: impl Fn(M::Output) -> T + Send + 'static,
) -> Box<dyn Active> {
    Box::new(Running { m, reply: Some(reply), map })
}

pub(crate) struct VehicleTask {
    pub peer: Peer,
    pub timing: MissionTiming,
    pub stale_after: Duration,
    pub inbound: mpsc::Receiver<Inbound>,
    /// Where the link hears the vehicle, and whether its id is in conflict.
    pub identity: watch::Receiver<Identity>,
    pub outbound: mpsc::Sender<Outbound>,
    pub cancel: CancellationToken,
}

/// Start a vehicle task; returns its handle and the task future (to be spawned by the link).
pub(crate) fn spawn_vehicle(
    task: VehicleTask,
    initial: VehicleState,
) -> (VehicleHandle, impl std::future::Future<Output = ()> + Send + 'static) {
    let (req_tx, req_rx) = mpsc::channel(64);
    let (state_tx, state_rx) = watch::channel(initial);
    let (prog_tx, prog_rx) = watch::channel(Progress::default());
    let (ev_tx, _) = broadcast::channel(256);
    let handle = VehicleHandle {
        system: task.peer.system,
        component: task.peer.component,
        requests: req_tx,
        state: state_rx,
        progress: prog_rx,
        events: ev_tx.clone(),
    };
    (handle, run(task, req_rx, state_tx, prog_tx, ev_tx))
}

fn now() -> Instant {
    tokio::time::Instant::now().into_std()
}

async fn run(
    mut t: VehicleTask,
    mut requests: mpsc::Receiver<Request>,
    state: watch::Sender<VehicleState>,
    progress: watch::Sender<Progress>,
    events: broadcast::Sender<VehicleEvent>,
) {
    let mut evs = Vec::new();
    let mut queue: VecDeque<Request> = VecDeque::new();
    let mut active: Option<Box<dyn Active>> = None;
    let mut rtt = RttEstimator::default();
    let mut stale_check = tokio::time::interval(Duration::from_millis(500));
    stale_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let target = Some(t.peer.system);
    let mut requests_open = true;
    loop {
        // Start the next exchange when idle.
        while active.is_none() {
            let Some(req) = queue.pop_front() else { break };
            if let Some(e) = state.borrow().conflict_error() {
                req.refuse(e);
                continue;
            }
            let (peer, timing) = (t.peer, t.timing);
            let mut a = match req {
                Request::Upload(items, t, r) => {
                    running(Uploader::new(peer, &items, t.unwrap_or(timing), rtt), r, |s| s)
                }
                Request::Download(r) => running(Downloader::new(peer, timing, rtt), r, |d| d),
                Request::Clear(r) => running(Clearer::new(peer, timing, rtt), r, |()| ()),
                Request::Command(c, r) => running(CommandSender::new(peer, c, timing, rtt), r, |x| x),
                Request::SetCurrent(seq, expect, r) => {
                    running(CommandSender::set_current(peer, seq, expect, timing, rtt), r, |x| x)
                }
                Request::Params(names, r) => {
                    let names: Vec<&str> = names.iter().map(String::as_str).collect();
                    match ParamReader::new(peer, &names, timing, rtt) {
                        Ok(m) => running(m, r, |x| x),
                        Err(e) => {
                            let _ = r.send(Err(e)); // the caller may have gone; fine
                            continue;
                        }
                    }
                }
            };
            if a.abandoned() {
                continue;
            }
            a.start(now());
            active = Some(a);
            if !step(&mut active, &t.outbound, target, &progress, &mut rtt).await {
                return;
            }
        }
        let deadline = active.as_ref().and_then(|a| a.poll_timeout()).map(tokio::time::Instant::from_std);
        let timer = async {
            match deadline {
                Some(d) => tokio::time::sleep_until(d).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = t.cancel.cancelled() => return,
            inb = t.inbound.recv() => {
                let Some(inb) = inb else { return };
                let n = now();
                state.send_if_modified(|s| {
                    s.update_with_events(n, &inb.header, inb.version, &inb.msg, &inb.unknown, &mut evs)
                });
                for e in evs.drain(..) {
                    let _ = events.send(e); // no subscriber is fine
                }
                if let Some(a) = active.as_mut() {
                    a.handle_message(n, &inb.header, &inb.msg);
                }
            }
            Ok(()) = t.identity.changed() => {
                let id = t.identity.borrow_and_update().clone();
                state.send_modify(|s| s.set_identity(&id));
                if let Some(e) = state.borrow().conflict_error()
                    && let Some(mut a) = active.take()
                {
                    tracing::warn!("system {}: exchange abandoned: {e}", t.peer.system);
                    a.fail(e);
                }
            }
            req = requests.recv(), if requests_open => {
                // With no handle left (None) the task keeps tracking telemetry.
                match req {
                    Some(r) => queue.push_back(r),
                    None => requests_open = false,
                }
            }
            _ = timer => {
                if let Some(a) = active.as_mut() {
                    a.handle_timeout(now());
                }
            }
            _ = stale_check.tick() => {
                let n = now();
                let stale_after = t.stale_after;
                let changed = state.send_if_modified(|s| {
                    let stale = s.heartbeat_age(n) > stale_after;
                    let changed = stale != s.stale;
                    s.stale = stale;
                    changed
                });
                if changed {
                    let _ = events.send(VehicleEvent::Stale { stale: state.borrow().stale, at: n });
                }
                if active.as_ref().is_some_and(|a| a.abandoned()) {
                    active = None;
                }
            }
        }
        if !step(&mut active, &t.outbound, target, &progress, &mut rtt).await {
            return;
        }
    }
}

/// Send what the active exchange wants sent, publish progress, finish it if done.
/// Returns false when the link is gone.
async fn step(
    active: &mut Option<Box<dyn Active>>,
    out: &mpsc::Sender<Outbound>,
    target: Option<SystemId>,
    progress: &watch::Sender<Progress>,
    rtt: &mut RttEstimator,
) -> bool {
    let Some(a) = active.as_mut() else { return true };
    while let Some(msg) = a.poll_transmit() {
        if out.send(Outbound { target, msg }).await.is_err() {
            return false;
        }
    }
    if let Some(p) = a.progress() {
        progress.send_if_modified(|old| {
            let changed = *old != p;
            *old = p;
            changed
        });
    }
    if a.try_finish() {
        *rtt = a.rtt();
        *active = None;
    }
    true
}
