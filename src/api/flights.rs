//! `POST /v1/flights` (what `rendezvous fly` runs), `GET /v1/flights` (paged, by status),
//! `GET` and `DELETE /v1/flights/{id}`, `GET /v1/flights/{id}/events`,
//! `POST /v1/flights/{id}/abort`.

use super::{ApiError, ApiResult, AppState, ErrorBody, deleted, limit, mission_body, page, parse_id};
use crate::flight::run::FlyOptions;
use crate::service::flights::{AbortError, StartError};
use crate::store::{FlightEvent, FlightStatus, FlightView};
use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::time::Duration;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create, list))
        .routes(routes!(one, delete))
        .routes(routes!(events))
        .routes(routes!(abort))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct CreateQuery {
    /// Candidate paths per UAV (overrides the file's `k`).
    #[param(minimum = 1, maximum = 100)]
    k: Option<usize>,
    /// Seconds to wait for every UAV's heartbeat and GPS fix (default: `[flight] wait_s`).
    #[param(minimum = 0)]
    wait: Option<f64>,
    /// Wall seconds from planning to the common start (default: `[flight] lead_s`).
    #[param(minimum = 0)]
    lead: Option<f64>,
    /// `false`: fly open loop, without in-flight airspeed commands towards the common
    /// time (as `fly --no-control`; the mission's `[control] enabled` also applies).
    #[param(default = true)]
    control: Option<bool>,
}

/// The answer to a flight request.
#[derive(Debug, Serialize, ToSchema)]
pub struct FlightCreated {
    pub id: i64,
    /// `waiting`.
    pub status: FlightStatus,
}

fn secs(name: &str, v: Option<f64>, default: Duration) -> ApiResult<Duration> {
    match v {
        None => Ok(default),
        Some(x) if x.is_finite() && x >= 0.0 => Ok(Duration::from_secs_f64(x)),
        Some(x) => Err(ApiError::BadRequest(format!("{name} must be a non-negative number of seconds, got {x}"))),
    }
}

/// Fly a mission file (TOML body): wait for its UAVs, plan from their live states, upload
/// and verify, start them together, follow them, report arrivals. Poll the flight.
#[utoipa::path(
    post, path = "/flights", tag = "flights", operation_id = "create_flight",
    params(CreateQuery),
    request_body(content = String, content_type = "application/toml", description = "A mission file"),
    security(("bearer" = [])),
    responses(
        (status = 202, description = "Started; follow GET /v1/flights/{id}", body = FlightCreated),
        (status = 400, description = "The mission file does not validate", body = ErrorBody),
        (status = 401, body = ErrorBody),
        (status = 409, description = "One of its aircraft is in a running flight", body = ErrorBody),
        (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody),
        (status = 503, description = "The service is stopping", body = ErrorBody)
    )
)]
async fn create(
    State(svc): State<AppState>,
    query: Result<Query<CreateQuery>, QueryRejection>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let Query(q) = query?;
    let (scenario, text) = mission_body(&headers, body)?;
    let k = crate::plandoc::resolve_k(q.k, &scenario)?;
    let opts = FlyOptions {
        wait: secs("wait", q.wait, svc.config.wait)?,
        lead: secs("lead", q.lead, svc.config.lead)?,
        k,
        control: q.control.unwrap_or(true),
        on_abort: svc.config.on_abort,
        ..FlyOptions::default()
    };
    if svc.shutdown.is_cancelled() {
        return Err(ApiError::Unavailable("the service is stopping; try again after it restarts".into()));
    }
    let view = svc.start_flight(scenario, &text, opts).map_err(|e| match e {
        StartError::Busy(m) => ApiError::Conflict(m),
        StartError::Store(e) => e.into(),
    })?;
    let mut resp = (StatusCode::ACCEPTED, Json(FlightCreated { id: view.id, status: view.status })).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/flights/{}", view.id)) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// At most this many, newest first (a larger number is taken as 1000).
    #[param(default = 50, minimum = 1)]
    limit: Option<usize>,
    /// Only flights with an id below this one: the next page after the one whose last
    /// flight it is (the `Link: rel="next"` header of a full page says it).
    before: Option<i64>,
    /// Only flights in this status (`waiting`, `planning`, `uploading`, `starting`,
    /// `flying`, `arrived`, `failed`, `aborted`, `interrupted`).
    #[param(pattern = "^(waiting|planning|uploading|starting|flying|arrived|failed|aborted|interrupted)$")]
    status: Option<String>,
}

/// Flights, newest first (running ones live).
#[utoipa::path(
    get, path = "/flights", tag = "flights", operation_id = "list_flights",
    params(ListQuery),
    responses(
        (status = 200, body = [FlightView], headers(("Link" = String, description = "rel=\"next\": the next page, when this one is full"))),
        (status = 400, body = ErrorBody)
    )
)]
async fn list(State(svc): State<AppState>, query: Result<Query<ListQuery>, QueryRejection>) -> ApiResult<Response> {
    let Query(q) = query?;
    let status = match q.status.as_deref() {
        None => None,
        Some(s) => Some(FlightStatus::parse(s).ok_or_else(|| {
            let all: Vec<&str> = FlightStatus::ALL.iter().map(|s| s.as_str()).collect();
            ApiError::BadRequest(format!("status `{s}` is none of {}", all.join(", ")))
        })?),
    };
    let n = limit(q.limit)?;
    let live = svc.flights.views();
    let mut flights = svc.store.flights_before(n, q.before, status)?;
    for f in &mut flights {
        if let Some(l) = live.iter().find(|l| l.id == f.id) {
            *f = l.clone();
        }
    }
    let last = flights.last().map(|f| f.id);
    let query = status.map_or(String::new(), |s| format!("&status={}", s.as_str()));
    Ok(page(flights, n, last, "/v1/flights", &query))
}

/// Delete a finished flight with its events, arrival reports and plans (a running one is
/// refused: abort it first).
#[utoipa::path(
    delete, path = "/flights/{id}", tag = "flights", operation_id = "delete_flight",
    params(("id" = i64, Path, description = "Flight id")),
    security(("bearer" = [])),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 409, description = "The flight is running", body = ErrorBody)
    )
)]
async fn delete(State(svc): State<AppState>, Path(id): Path<String>) -> ApiResult<StatusCode> {
    let id = parse_id("flight", &id)?;
    if let Some(v) = svc.flights.view(id)
        && !v.status.is_final()
    {
        return Err(ApiError::Conflict(format!(
            "flight {id} is {}: abort it (POST /v1/flights/{id}/abort) before deleting it",
            v.status.as_str()
        )));
    }
    deleted("flight", id, svc.store.delete_flight(id)?)
}

fn flight(svc: &AppState, raw: &str) -> ApiResult<FlightView> {
    let id = parse_id("flight", raw)?;
    if let Some(v) = svc.flights.view(id) {
        return Ok(v);
    }
    svc.store.flight(id)?.ok_or_else(|| ApiError::NotFound(format!("no flight {id}: see /v1/flights")))
}

/// One flight: status, plan, each UAV's progress, upload and arrival.
#[utoipa::path(
    get, path = "/flights/{id}", tag = "flights", operation_id = "get_flight",
    params(("id" = i64, Path, description = "Flight id")),
    responses((status = 200, body = FlightView), (status = 404, body = ErrorBody))
)]
async fn one(State(svc): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<FlightView>> {
    Ok(Json(flight(&svc, &id)?))
}

/// A flight's stored events: stage changes, plans, uploads, messages, the end.
#[utoipa::path(
    get, path = "/flights/{id}/events", tag = "flights", operation_id = "flight_events",
    params(("id" = i64, Path, description = "Flight id")),
    responses((status = 200, body = [FlightEvent]), (status = 404, body = ErrorBody))
)]
async fn events(State(svc): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<Vec<FlightEvent>>> {
    let f = flight(&svc, &id)?;
    Ok(Json(svc.store.flight_events(f.id)?))
}

/// Abort a running flight: every UAV is commanded to RTL or loiter (`[flight] on_abort`)
/// and its acknowledgement awaited; `error` names any that did not acknowledge.
#[utoipa::path(
    post, path = "/flights/{id}/abort", tag = "flights", operation_id = "abort_flight",
    params(("id" = i64, Path, description = "Flight id")),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Aborted", body = FlightView),
        (status = 401, body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 409, description = "The flight already finished", body = ErrorBody)
    )
)]
async fn abort(State(svc): State<AppState>, Path(id): Path<String>) -> ApiResult<Json<FlightView>> {
    let id = parse_id("flight", &id)?;
    svc.abort_flight(id).await.map(Json).map_err(|e| match e {
        AbortError::NotFound(_) => ApiError::NotFound(format!("{e}: see /v1/flights")),
        AbortError::Finished(..) => ApiError::Conflict(e.to_string()),
        AbortError::Store(e) => e.into(),
    })
}
