//! `GET /v1/events`: server-sent events. Each is named by its `type` (`vehicle_seen`,
//! `vehicle_lost`, `flight`, `progress`, `info`, `plan`) with the event as JSON data and an
//! `id:` (growing by one per event, across restarts); the first is `hello` (no id), so a
//! client knows the stream is live. A client that sends `Last-Event-ID` (a browser's
//! `EventSource` does when it reconnects) gets first every kept event after that id
//! ([`crate::store::SERVICE_EVENT_WINDOW`] are kept; where some it missed are no longer
//! kept, a `reset` event says from which id on it has them), then the live ones, none twice.
//! `?flight=ID`, `?vehicle=SYSID` and `?kind=a,b` keep only those events. A client too slow
//! for the stream gets a `lagged` event with how many it missed (then re-reads the
//! resources). Streams end when the service stops.

use super::{ApiError, ApiResult, AppState};
use crate::service::events::{EventFilter, ServiceEvent, Stamped};
use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::HeaderMap;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::Stream;
use serde::Deserialize;
use std::collections::VecDeque;
use std::convert::Infallible;
use tokio::sync::broadcast::error::RecvError;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(events))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct EventsQuery {
    /// Only the events of this flight (its status, progress, messages and plan).
    flight: Option<i64>,
    /// Only the events of this vehicle (seen, lost, and the progress of flights it is in).
    #[param(minimum = 1, maximum = 255)]
    vehicle: Option<u8>,
    /// Only these kinds, comma-separated (`vehicle_seen`, `vehicle_lost`, `flight`,
    /// `progress`, `info`, `plan`).
    kind: Option<String>,
}

fn sse_event(id: Option<i64>, e: &ServiceEvent, json: &str) -> Event {
    let ev = Event::default().event(e.name()).data(json);
    match id {
        Some(id) => ev.id(id.to_string()),
        None => ev,
    }
}

/// Vehicles seen and lost, flight status changes, per-UAV progress, plans made.
#[utoipa::path(
    get, path = "/events", tag = "service", operation_id = "service_events",
    params(
        EventsQuery,
        ("Last-Event-ID" = Option<i64>, Header, description = "Resume after this event: the kept events after it come first")
    ),
    responses(
        (status = 200, description = "text/event-stream of ServiceEvent (SSE event name = its `type`, `id:` its id)", body = ServiceEvent, content_type = "text/event-stream"),
        (status = 400, body = super::ErrorBody)
    )
)]
async fn events(
    State(svc): State<AppState>,
    headers: HeaderMap,
    query: Result<Query<EventsQuery>, QueryRejection>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let Query(q) = query?;
    let kinds = match &q.kind {
        None => None,
        Some(k) => {
            let kinds: Vec<String> = k.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
            if let Some(bad) = kinds.iter().find(|k| !ServiceEvent::NAMES.contains(&k.as_str())) {
                return Err(ApiError::BadRequest(format!(
                    "kind `{bad}` is none of {}",
                    ServiceEvent::NAMES.join(", ")
                )));
            }
            Some(kinds)
        }
    };
    let filter = EventFilter { flight: q.flight, vehicle: q.vehicle, kinds };
    let last =
        match headers.get("last-event-id").map(|v| v.to_str().map(str::trim)) {
            None => None,
            Some(Ok("")) => None,
            Some(Ok(s)) => Some(s.parse::<i64>().map_err(|_| {
                ApiError::BadRequest(format!("Last-Event-ID `{s}` is not an event id (a whole number)"))
            })?),
            Some(Err(_)) => return Err(ApiError::BadRequest("Last-Event-ID is not visible ASCII".into())),
        };
    // Subscribe first, then read what was kept: an event published in between is in both,
    // and the live part skips every id already sent.
    let rx = svc.events.subscribe();
    let mut queue = VecDeque::new();
    queue.push_back(Event::default().event("hello").data(format!("{{\"version\":\"{}\"}}", env!("CARGO_PKG_VERSION"))));
    let mut sent = last.unwrap_or(i64::MAX);
    if let Some(after) = last {
        let kept = svc.events.after(after, crate::store::SERVICE_EVENT_WINDOW as usize)?;
        if let Some((first, _, _)) = kept.first()
            && *first > after + 1
        {
            queue.push_back(Event::default().event("reset").data(format!("{{\"missed_before\":{first}}}")));
        }
        for (id, _, json) in kept {
            sent = sent.max(id);
            match serde_json::from_str::<ServiceEvent>(&json) {
                Ok(e) if filter.passes(&e) => queue.push_back(sse_event(Some(id), &e, &json)),
                Ok(_) => {}
                Err(e) => tracing::warn!("kept event {id} not read back: {e}"),
            }
        }
    }
    let stop = svc.shutdown.clone();
    let stream = futures::stream::unfold((rx, stop, queue), move |(mut rx, stop, mut queue)| {
        let filter = filter.clone();
        async move {
            if let Some(e) = queue.pop_front() {
                return Some((Ok(e), (rx, stop, queue)));
            }
            loop {
                tokio::select! {
                    _ = stop.cancelled() => return None,
                    r = rx.recv() => match r {
                        Ok(Stamped { id, event, json }) => {
                            if id.is_some_and(|id| last.is_some() && id <= sent) || !filter.passes(&event) {
                                continue;
                            }
                            return Some((Ok(sse_event(id, &event, &json)), (rx, stop, queue)));
                        }
                        Err(RecvError::Lagged(n)) => {
                            let ev = Event::default().event("lagged").data(format!("{{\"missed\":{n}}}"));
                            return Some((Ok(ev), (rx, stop, queue)));
                        }
                        Err(RecvError::Closed) => return None,
                    },
                }
            }
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}
