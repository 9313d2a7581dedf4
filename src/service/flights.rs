//! Flights run by the service: each one is [`crate::flight::run::fly`] (what `rendezvous
//! fly` runs) in its own task, its events turned into the flight's status, stored and
//! streamed. One flight per aircraft at a time.
//!
//! A flight task owns its view (a `watch`, read by the API) and is the only writer of its
//! row in the store. An abort or a shutdown drops the `fly` future, which abandons its
//! exchanges (every vehicle call is cancel-safe); an abort then commands every UAV to RTL
//! or loiter and waits for the acknowledgements.

use super::Service;
use super::events::ServiceEvent;
use crate::flight::abort::{AbortFailure, OnAbort, abort_one};
use crate::flight::run::{FlyError, FlyEvent, FlyOptions, FlyReport, FlyStage, UavProgress, fly};
use crate::link::Gcs;
use crate::link::GcsError;
use crate::plandoc::doc::PlanDoc;
use crate::scenario::Scenario;
use crate::store::{FlightStatus, FlightView, NewEvent, NewPlan, StoreError, UavStatus, UavView, UploadView, unix_now};
use crate::vehicle::UploadReport;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Progress is written to the store at most this often (status changes always are), so a
/// restarted service shows recent progress without a write per telemetry tick.
const PROGRESS_PERSIST_EVERY: Duration = Duration::from_secs(2);
struct Running {
    view: watch::Receiver<FlightView>,
    abort: CancellationToken,
}

/// The flights the service is running.
#[derive(Default)]
pub struct Flights {
    running: Mutex<HashMap<i64, Running>>,
    tasks: TaskTracker,
}

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("{0}")]
    Busy(String),
    #[error(transparent)]
    Store(#[from] StoreError),
}

#[derive(Debug, thiserror::Error)]
pub enum AbortError {
    #[error("no flight {0}")]
    NotFound(i64),
    #[error("flight {0} is already {1}: nothing to abort")]
    Finished(i64, &'static str),
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl Flights {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<i64, Running>> {
        self.running.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The live view of a running flight.
    pub fn view(&self, id: i64) -> Option<FlightView> {
        self.lock().get(&id).map(|r| r.view.borrow().clone())
    }

    /// Live views of every running flight.
    pub fn views(&self) -> Vec<FlightView> {
        self.lock().values().map(|r| r.view.borrow().clone()).collect()
    }

    /// Wait until every flight task has finished (after the shutdown token was cancelled).
    pub async fn wait(&self) {
        self.tasks.close();
        self.tasks.wait().await;
    }
}

impl Service {
    /// Start a flight of `scenario` (its mission file text in `toml`): 409-style
    /// [`StartError::Busy`] if one of its aircraft is in a running flight.
    pub fn start_flight(
        self: &Arc<Self>,
        scenario: Scenario,
        toml: &str,
        opts: FlyOptions,
    ) -> Result<FlightView, StartError> {
        let mut running = self.flights.lock();
        let mut busy = Vec::new();
        for (id, r) in running.iter() {
            let v = r.view.borrow();
            for u in &scenario.uavs {
                if !v.status.is_final() && v.sysids().contains(&u.sysid.0) {
                    busy.push(format!("{} (sysid {}) is in flight {id}", u.id, u.sysid));
                }
            }
        }
        if !busy.is_empty() {
            return Err(StartError::Busy(format!(
                "{}; one flight per aircraft at a time: wait for it to finish or abort it",
                busy.join(", ")
            )));
        }
        let now = unix_now();
        let mut view = FlightView {
            id: 0,
            status: FlightStatus::Waiting,
            mission: scenario.name.clone(),
            plan_id: None,
            planned_arrival_s: None,
            spread_s: None,
            error: None,
            created_unix_s: now,
            updated_unix_s: now,
            uavs: scenario
                .uavs
                .iter()
                .map(|u| UavView {
                    id: u.id.clone(),
                    sysid: u.sysid.0,
                    status: UavStatus::Waiting,
                    item: 0,
                    items: 0,
                    distance_to_target_m: None,
                    predicted_arrival_s: None,
                    arrival_s: None,
                    upload: None,
                    nearest_m: None,
                })
                .collect(),
        };
        self.store.insert_flight(&mut view, toml)?;
        let (tx, rx) = watch::channel(view.clone());
        let abort = CancellationToken::new();
        running.insert(view.id, Running { view: rx, abort: abort.clone() });
        drop(running);
        tracing::info!("flight {}: {} for {} UAVs", view.id, scenario.name, scenario.uavs.len());
        self.events.send(flight_event(&view));
        let svc = self.clone();
        self.flights.tasks.spawn(run_flight(svc, scenario, opts, tx, abort));
        Ok(view)
    }

    /// Abort a running flight and wait until every UAV was commanded (or the commands
    /// failed); returns the final view.
    pub async fn abort_flight(&self, id: i64) -> Result<FlightView, AbortError> {
        let found = self.flights.lock().get(&id).map(|r| (r.view.clone(), r.abort.clone()));
        let Some((mut view, abort)) = found else {
            return match self.store.flight(id)? {
                Some(v) => Err(AbortError::Finished(id, v.status.as_str())),
                None => Err(AbortError::NotFound(id)),
            };
        };
        if let Some(done) = Some(view.borrow().clone()).filter(|v| v.status.is_final()) {
            return Err(AbortError::Finished(id, done.status.as_str()));
        }
        abort.cancel();
        match view.wait_for(|v| v.status.is_final()).await {
            Ok(v) => Ok(v.clone()),
            // The task finished and dropped its view: the store has the final state.
            Err(_) => self.store.flight(id)?.ok_or(AbortError::NotFound(id)),
        }
    }
}

fn flight_event(v: &FlightView) -> ServiceEvent {
    ServiceEvent::Flight { id: v.id, status: v.status, plan_id: v.plan_id, error: v.error.clone() }
}

enum Outcome {
    Done(Box<Result<FlyReport, FlyError>>),
    Abort,
    Shutdown,
}

async fn run_flight(
    svc: Arc<Service>,
    scenario: Scenario,
    opts: FlyOptions,
    view: watch::Sender<FlightView>,
    abort: CancellationToken,
) {
    let id = view.borrow().id;
    let gcs = svc.gcs.clone();
    let mut t = Tracker { svc: svc.clone(), view, last_persist: Instant::now(), planning_since: None };
    let (ev_tx, mut ev_rx) = mpsc::unbounded_channel();
    let outcome = {
        let flight = fly(&gcs, &scenario, &opts, move |e| {
            let _ = ev_tx.send(e);
        });
        tokio::pin!(flight);
        loop {
            tokio::select! {
                biased;
                Some(e) = ev_rx.recv() => t.apply(e),
                r = &mut flight => break Outcome::Done(Box::new(r)),
                _ = abort.cancelled() => break Outcome::Abort,
                _ = svc.shutdown.cancelled() => break Outcome::Shutdown,
            }
        }
        // The `fly` future is dropped here: its exchanges are abandoned.
    };
    while let Ok(e) = ev_rx.try_recv() {
        t.apply(e);
    }
    match outcome {
        Outcome::Done(r) => match *r {
            Ok(report) => t.arrived(&report),
            Err(e) => t.failed(&e),
        },
        Outcome::Abort => {
            let results = command_all(&gcs, &scenario, svc.config.on_abort).await;
            t.aborted(svc.config.on_abort, results);
        }
        Outcome::Shutdown => t.interrupted(),
    }
    svc.flights.lock().remove(&id);
}

/// Command every UAV of the flight to `on_abort`'s mode, concurrently, each confirmed by
/// its ACK and its mode ([`crate::flight::abort`]); per UAV the result.
async fn command_all(gcs: &Gcs, scenario: &Scenario, on_abort: OnAbort) -> Vec<Result<(), AbortFailure>> {
    futures::future::join_all(scenario.uavs.iter().map(|u| async move {
        let Some(h) = gcs.vehicle_now(u.sysid) else {
            return Err(AbortFailure::NotHeard { uav: u.id.clone() });
        };
        abort_one(&u.id, &h, on_abort).await
    }))
    .await
}

/// Turns the flow's events into the flight's view, the store and the event stream.
struct Tracker {
    svc: Arc<Service>,
    view: watch::Sender<FlightView>,
    last_persist: Instant,
    planning_since: Option<Instant>,
}

impl Tracker {
    fn id(&self) -> i64 {
        self.view.borrow().id
    }

    /// Apply a change, publish it, and store it with `events` (always when there are
    /// events, else at most every [`PROGRESS_PERSIST_EVERY`]).
    fn change(&mut self, events: Vec<NewEvent>, f: impl FnOnce(&mut FlightView)) {
        self.view.send_modify(|v| {
            f(v);
            v.updated_unix_s = unix_now();
        });
        if !events.is_empty() || self.last_persist.elapsed() >= PROGRESS_PERSIST_EVERY {
            self.last_persist = Instant::now();
            let v = self.view.borrow().clone();
            if let Err(e) = self.svc.store.update_flight(&v, &events) {
                tracing::error!("flight {}: {e}", v.id);
            }
        }
    }

    fn apply(&mut self, e: FlyEvent) {
        match e {
            FlyEvent::Stage(stage) => self.stage(stage),
            FlyEvent::Planned(doc) => self.planned(&doc),
            FlyEvent::Uploaded(uav, result) => self.uploaded(&uav, &result),
            FlyEvent::Info(message) => self.info(message),
            FlyEvent::Progress(rows) => self.progress(&rows),
        }
    }

    fn stage(&mut self, stage: FlyStage) {
        let id = self.id();
        let (status, uav) = match stage {
            FlyStage::Waiting => (FlightStatus::Waiting, UavStatus::Waiting),
            FlyStage::Planning => (FlightStatus::Planning, UavStatus::Planning),
            FlyStage::Uploading => (FlightStatus::Uploading, UavStatus::Uploading),
            FlyStage::Starting => (FlightStatus::Starting, UavStatus::Starting),
            FlyStage::Flying => (FlightStatus::Flying, UavStatus::Flying),
        };
        if stage == FlyStage::Planning {
            self.planning_since = Some(Instant::now());
        }
        tracing::info!("flight {id}: {}", status.as_str());
        // The flight was stored as waiting when it was requested.
        let same = self.view.borrow().status == status;
        let events = if same { Vec::new() } else { vec![NewEvent::new("status", status.as_str())] };
        self.change(events, |v| {
            v.status = status;
            for u in &mut v.uavs {
                if u.status != UavStatus::Arrived {
                    u.status = uav;
                }
            }
        });
        self.svc.events.send(flight_event(&self.view.borrow()));
    }

    fn planned(&mut self, doc: &PlanDoc) {
        let id = self.id();
        if let Some(t) = self.planning_since.take() {
            self.svc.metrics.planned(t.elapsed());
        }
        let json = match serde_json::to_string(doc) {
            Ok(j) => j,
            Err(e) => {
                tracing::error!("flight {id}: plan JSON: {e}");
                return;
            }
        };
        let stored = self.svc.store.insert_plan(&NewPlan {
            mission: &doc.mission,
            source: "flight",
            flight_id: Some(id),
            arrival_time_s: doc.arrival_time_s,
            uavs: doc.uavs.iter().map(|u| u.id.clone()).collect(),
            plan_json: &json,
            mission_toml: "",
        });
        let plan_id = match stored {
            Ok(p) => p.id,
            Err(e) => {
                tracing::error!("flight {id}: storing its plan: {e}");
                return;
            }
        };
        let msg = format!("plan {plan_id}: arrival {:.1} s after the start", doc.arrival_time_s.unwrap_or(f64::NAN));
        self.change(vec![NewEvent::new("plan", msg)], |v| {
            v.plan_id = Some(plan_id);
            v.planned_arrival_s = doc.arrival_time_s;
            for u in &mut v.uavs {
                if let Some(p) = doc.uav(&u.id) {
                    u.items = p.mission_items.len() as u16;
                }
            }
        });
        self.svc.events.send(ServiceEvent::Plan {
            id: plan_id,
            mission: doc.mission.clone(),
            source: "flight".into(),
            flight_id: Some(id),
        });
        self.svc.events.send(flight_event(&self.view.borrow()));
    }

    fn uploaded(&mut self, uav: &str, result: &Result<UploadReport, Arc<GcsError>>) {
        let m = &self.svc.metrics;
        let (upload, status, msg) = match result {
            Ok(r) => {
                m.upload_verified(r.retries() as u64, r.elapsed);
                let up = UploadView {
                    items: r.items,
                    retries: r.retries(),
                    verified: true,
                    elapsed_s: r.elapsed.as_secs_f64(),
                };
                let msg = format!("{uav}: {} items verified, {} retries", r.items, r.retries());
                (Some(up), UavStatus::Uploaded, msg)
            }
            Err(e) => {
                m.upload_failed();
                (None, UavStatus::UploadFailed, format!("{uav}: upload failed: {e}"))
            }
        };
        self.change(vec![NewEvent::new("upload", msg)], |v| {
            if let Some(u) = v.uavs.iter_mut().find(|u| u.id == uav) {
                u.status = status;
                u.upload = upload.or(Some(UploadView {
                    items: u.items as usize,
                    retries: 0,
                    verified: false,
                    elapsed_s: 0.0,
                }));
            }
        });
    }

    fn info(&mut self, message: String) {
        let id = self.id();
        tracing::info!("flight {id}: {message}");
        self.change(vec![NewEvent::new("info", message.clone())], |_| {});
        self.svc.events.send(ServiceEvent::Info { flight_id: id, message });
    }

    fn progress(&mut self, rows: &[UavProgress]) {
        let id = self.id();
        self.change(Vec::new(), |v| {
            for r in rows {
                if let Some(u) = v.uavs.iter_mut().find(|u| u.id == r.id) {
                    u.item = r.current;
                    u.items = r.total;
                    u.distance_to_target_m = r.distance_to_target_m.is_finite().then_some(r.distance_to_target_m);
                    u.predicted_arrival_s = r.predicted_arrival_s;
                    u.arrival_s = r.arrived_s;
                    u.nearest_m = r.nearest_m;
                    if r.arrived_s.is_some() {
                        u.status = UavStatus::Arrived;
                    }
                }
            }
        });
        let uavs = self.view.borrow().uavs.clone();
        self.svc.events.send(ServiceEvent::Progress { flight_id: id, uavs });
    }

    fn finish(&mut self, events: Vec<NewEvent>, report: Option<String>, f: impl FnOnce(&mut FlightView)) {
        self.view.send_modify(|v| {
            f(v);
            v.updated_unix_s = unix_now();
        });
        let v = self.view.borrow().clone();
        tracing::info!(
            "flight {}: {}{}",
            v.id,
            v.status.as_str(),
            v.error.as_ref().map_or(String::new(), |e| format!(": {e}"))
        );
        if let Err(e) = self.svc.store.finish_flight(&v, report.as_deref(), &events) {
            tracing::error!("flight {}: {e}", v.id);
        }
        self.svc.events.send(flight_event(&v));
    }

    fn arrived(&mut self, r: &FlyReport) {
        let msg = match r.spread_s {
            Some(s) => format!("arrived: spread {s:.3} s, planned arrival {:.3} s", r.planned_arrival_s),
            None => "arrived".to_string(),
        };
        self.finish(vec![NewEvent::new("status", msg)], Some(stored_report(r)), |v| {
            v.status = FlightStatus::Arrived;
            v.spread_s = r.spread_s;
            v.planned_arrival_s = Some(r.planned_arrival_s);
            for u in &mut v.uavs {
                if let Some(o) = r.uavs.iter().find(|o| o.id == u.id) {
                    u.arrival_s = o.arrival_s;
                    u.status = if o.arrival_s.is_some() { UavStatus::Arrived } else { UavStatus::Failed };
                }
            }
        });
    }

    fn failed(&mut self, e: &FlyError) {
        let msg = e.to_string();
        // A start that failed for one aircraft aborts the flight for all ([`crate::flight::abort`]).
        let (status, word) = match e {
            FlyError::StartAborted { .. } => (FlightStatus::Aborted, "aborted"),
            _ => (FlightStatus::Failed, "failed"),
        };
        // Some aircraft did not arrive: the others' arrivals and the flown plan still count.
        self.finish(vec![NewEvent::new("status", format!("{word}: {msg}"))], e.report().map(stored_report), |v| {
            v.status = status;
            v.error = Some(msg.clone());
            if let Some(r) = e.report() {
                v.planned_arrival_s = Some(r.planned_arrival_s);
            }
            for u in &mut v.uavs {
                let arrival = e.report().and_then(|r| r.uavs.iter().find(|o| o.id == u.id)).and_then(|o| o.arrival_s);
                if arrival.is_some() {
                    u.arrival_s = arrival;
                    u.status = UavStatus::Arrived;
                } else if !matches!(u.status, UavStatus::Arrived | UavStatus::UploadFailed) {
                    u.status = UavStatus::Failed;
                }
            }
        });
    }

    fn aborted(&mut self, on_abort: OnAbort, results: Vec<Result<(), AbortFailure>>) {
        let failures: Vec<String> = results.iter().filter_map(|r| r.as_ref().err().map(|e| e.to_string())).collect();
        let msg = if failures.is_empty() {
            format!("aborted: every UAV commanded to {} (acknowledged)", on_abort.name())
        } else {
            format!("aborted: {}", failures.join("; "))
        };
        self.finish(vec![NewEvent::new("abort", msg)], None, |v| {
            v.status = FlightStatus::Aborted;
            v.error = (!failures.is_empty()).then(|| failures.join("; "));
            for (u, r) in v.uavs.iter_mut().zip(&results) {
                u.status = if r.is_ok() { UavStatus::Aborted } else { UavStatus::AbortFailed };
            }
        });
    }

    fn interrupted(&mut self) {
        let mut done = self.view.borrow().clone();
        done.interrupt(unix_now());
        let msg = done.error.clone().unwrap_or_default();
        self.finish(vec![NewEvent::new("status", msg)], None, |v| *v = done);
    }
}

/// A flight's report as the store keeps it: without the plan, which is stored on its own.
fn stored_report(r: &FlyReport) -> String {
    let mut report = serde_json::to_value(r).unwrap_or_default();
    if let Some(o) = report.as_object_mut() {
        o.remove("plan");
    }
    report.to_string()
}
