//! What `/v1/events` streams: vehicles seen and lost, flight status changes, per-UAV
//! progress, plans made. Every event gets an id (it grows by one per event, across
//! restarts) and is kept in the store for the last [`SERVICE_EVENT_WINDOW`] events, so a
//! client that dropped resumes where it was (`Last-Event-ID`); live, one broadcast
//! channel, where a slow subscriber loses old events (and is told so) rather than slowing
//! the service.
//!
//! [`SERVICE_EVENT_WINDOW`]: crate::store::SERVICE_EVENT_WINDOW

use crate::link::Gcs;
use crate::store::{FlightStatus, Store, UavView};
use crate::vehicle::VehicleEvent;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::sync::Arc;
use tokio::sync::broadcast;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
use utoipa::ToSchema;

/// Events kept for slow subscribers before they lag.
pub const EVENT_BUFFER: usize = 1024;

/// One server-sent event; `type` is also the SSE event name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServiceEvent {
    /// A vehicle's first heartbeat on a link, or heartbeats again after it was lost.
    VehicleSeen { sysid: u8, link: String },
    /// No heartbeat for the stale period.
    VehicleLost { sysid: u8, link: String },
    /// A flight changed status (or plan).
    Flight { id: i64, status: FlightStatus, plan_id: Option<i64>, error: Option<String> },
    /// Per-UAV progress of a flight.
    Progress { flight_id: i64, uavs: Vec<UavView> },
    /// A message of a flight's flow.
    Info { flight_id: i64, message: String },
    /// A plan was made and stored.
    Plan { id: i64, mission: String, source: String, flight_id: Option<i64> },
}

/// An event as it was published: its id (`None` when the store could not keep it), the
/// event, and its JSON (made once, for the store and every stream).
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped {
    pub id: Option<i64>,
    pub event: ServiceEvent,
    pub json: String,
}

/// Publishes the service's events: kept in the store, then broadcast live.
pub struct EventBus {
    tx: broadcast::Sender<Stamped>,
    store: Arc<Store>,
}

impl EventBus {
    pub fn new(store: Arc<Store>) -> EventBus {
        EventBus { tx: broadcast::channel(EVENT_BUFFER).0, store }
    }

    /// Keep `e` and send it to every live stream.
    pub fn send(&self, e: ServiceEvent) {
        let json = serde_json::to_string(&e).unwrap_or_default();
        let id = match self.store.append_service_event(e.name(), &json) {
            Ok(id) => Some(id),
            Err(why) => {
                tracing::error!("event {} not kept for resuming streams: {why}", e.name());
                None
            }
        };
        let _ = self.tx.send(Stamped { id, event: e, json });
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Stamped> {
        self.tx.subscribe()
    }

    /// The kept events after `after` (oldest first, at most `limit`), as published.
    pub fn after(&self, after: i64, limit: usize) -> Result<Vec<(i64, String, String)>, crate::store::StoreError> {
        self.store.service_events_after(after, limit)
    }
}

/// Which events a stream wants: of one flight, of one vehicle, of some kinds (each `None`:
/// any).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EventFilter {
    pub flight: Option<i64>,
    pub vehicle: Option<u8>,
    pub kinds: Option<Vec<String>>,
}

impl EventFilter {
    /// Whether `e` passes. An event of no flight (a vehicle seen, a plan made outside a
    /// flight) does not pass a flight filter; one of no vehicle does not pass a vehicle
    /// filter, except a flight's progress, which passes where one of its UAVs is that
    /// vehicle.
    pub fn passes(&self, e: &ServiceEvent) -> bool {
        if let Some(kinds) = &self.kinds
            && !kinds.iter().any(|k| k == e.name())
        {
            return false;
        }
        if let Some(f) = self.flight {
            let of = match e {
                ServiceEvent::Flight { id, .. } => Some(*id),
                ServiceEvent::Progress { flight_id, .. } | ServiceEvent::Info { flight_id, .. } => Some(*flight_id),
                ServiceEvent::Plan { flight_id, .. } => *flight_id,
                ServiceEvent::VehicleSeen { .. } | ServiceEvent::VehicleLost { .. } => None,
            };
            if of != Some(f) {
                return false;
            }
        }
        if let Some(v) = self.vehicle {
            let has = match e {
                ServiceEvent::VehicleSeen { sysid, .. } | ServiceEvent::VehicleLost { sysid, .. } => *sysid == v,
                ServiceEvent::Progress { uavs, .. } => uavs.iter().any(|u| u.sysid == v),
                _ => false,
            };
            if !has {
                return false;
            }
        }
        true
    }
}

impl ServiceEvent {
    /// Every event's name (its `type`), as `?kind=` takes them.
    pub const NAMES: [&'static str; 6] = ["vehicle_seen", "vehicle_lost", "flight", "progress", "info", "plan"];

    pub fn name(&self) -> &'static str {
        match self {
            ServiceEvent::VehicleSeen { .. } => "vehicle_seen",
            ServiceEvent::VehicleLost { .. } => "vehicle_lost",
            ServiceEvent::Flight { .. } => "flight",
            ServiceEvent::Progress { .. } => "progress",
            ServiceEvent::Info { .. } => "info",
            ServiceEvent::Plan { .. } => "plan",
        }
    }
}

/// Follow the GCS's vehicle table and every vehicle's staleness until `cancel`.
pub async fn watch_vehicles(gcs: std::sync::Arc<Gcs>, tx: Arc<EventBus>, cancel: CancellationToken) {
    let mut table = gcs.vehicles();
    let mut known = HashSet::new();
    let mut watchers = JoinSet::new();
    loop {
        let new: Vec<_> = table
            .borrow_and_update()
            .iter()
            .filter(|(k, _)| !known.contains(*k))
            .map(|(k, v)| (*k, v.clone()))
            .collect();
        for (key, handle) in new {
            known.insert(key);
            let link = handle.state().borrow().link.clone();
            tx.send(ServiceEvent::VehicleSeen { sysid: key.0.0, link: link.clone() });
            let tx = tx.clone();
            let mut events = handle.events();
            watchers.spawn(async move {
                loop {
                    match events.recv().await {
                        Ok(VehicleEvent::Stale { stale, .. }) => {
                            let (sysid, link) = (key.0.0, link.clone());
                            tx.send(if stale {
                                ServiceEvent::VehicleLost { sysid, link }
                            } else {
                                ServiceEvent::VehicleSeen { sysid, link }
                            });
                        }
                        Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => {}
                        Err(broadcast::error::RecvError::Closed) => return,
                    }
                }
            });
        }
        tokio::select! {
            r = table.changed() => if r.is_err() { return },
            _ = cancel.cancelled() => return,
        }
    }
}
