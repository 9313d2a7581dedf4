//! `GET /v1/events`: server-sent events. Each is named by its `type` (`vehicle_seen`,
//! `vehicle_lost`, `flight`, `progress`, `info`, `plan`) with the event as JSON data; the
//! first is `hello`, so a client knows the stream is live. A client too slow for the
//! stream gets a `lagged` event with how many it missed (then re-reads the resources).
//! Streams end when the service stops.

use super::AppState;
use crate::service::events::ServiceEvent;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::Stream;
use std::convert::Infallible;
use tokio::sync::broadcast::error::RecvError;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(events))
}

fn sse_event(e: &ServiceEvent) -> Event {
    Event::default().event(e.name()).data(serde_json::to_string(e).unwrap_or_default())
}

/// Vehicles seen and lost, flight status changes, per-UAV progress, plans made.
#[utoipa::path(
    get, path = "/events", tag = "service", operation_id = "service_events",
    responses((status = 200, description = "text/event-stream of ServiceEvent (SSE event name = its `type`)", body = ServiceEvent, content_type = "text/event-stream"))
)]
async fn events(State(svc): State<AppState>) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let rx = svc.events.subscribe();
    let stop = svc.shutdown.clone();
    let hello = Event::default().event("hello").data(format!("{{\"version\":\"{}\"}}", env!("CARGO_PKG_VERSION")));
    let stream = futures::stream::unfold((rx, stop, Some(hello)), |(mut rx, stop, hello)| async move {
        if let Some(h) = hello {
            return Some((Ok(h), (rx, stop, None)));
        }
        tokio::select! {
            _ = stop.cancelled() => None,
            r = rx.recv() => match r {
                Ok(e) => Some((Ok(sse_event(&e)), (rx, stop, None))),
                Err(RecvError::Lagged(n)) => {
                    let ev = Event::default().event("lagged").data(format!("{{\"missed\":{n}}}"));
                    Some((Ok(ev), (rx, stop, None)))
                }
                Err(RecvError::Closed) => None,
            },
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}
