//! What `/v1/events` streams: vehicles seen and lost, flight status changes, per-UAV
//! progress, plans made. One broadcast channel; a slow subscriber loses old events (and is
//! told so) rather than slowing the service.

use crate::link::Gcs;
use crate::store::{FlightStatus, UavView};
use crate::vehicle::VehicleEvent;
use serde::Serialize;
use std::collections::HashSet;
use tokio::sync::broadcast;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
use utoipa::ToSchema;

/// Events kept for slow subscribers before they lag.
pub const EVENT_BUFFER: usize = 1024;

/// One server-sent event; `type` is also the SSE event name.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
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

impl ServiceEvent {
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
pub async fn watch_vehicles(gcs: std::sync::Arc<Gcs>, tx: broadcast::Sender<ServiceEvent>, cancel: CancellationToken) {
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
            let _ = tx.send(ServiceEvent::VehicleSeen { sysid: key.0.0, link: link.clone() });
            let tx = tx.clone();
            let mut events = handle.events();
            watchers.spawn(async move {
                loop {
                    match events.recv().await {
                        Ok(VehicleEvent::Stale { stale, .. }) => {
                            let (sysid, link) = (key.0.0, link.clone());
                            let _ = tx.send(if stale {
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
