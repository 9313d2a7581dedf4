//! `POST /v1/plans`, `GET /v1/plans` (paged), `GET` (with its ETag) and `DELETE
//! /v1/plans/{id}`, `GET /v1/plans/{id}/export`: what `rendezvous plan` and `rendezvous
//! export` do, through the same functions.

use super::{ApiError, ApiResult, AppState, ErrorBody, deleted, limit, mission_body, page, parse_id};
use crate::flight::live::{course_deg, fix_of, live_scenario, track_point};
use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::plandoc::doc::PlanDoc;
use crate::plandoc::export::{Format, render, select};
use crate::scenario::Scenario;
use crate::service::events::ServiceEvent;
use crate::store::{NewPlan, PlanSummary};
use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::time::Instant;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create, list)).routes(routes!(one, delete)).routes(routes!(export))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct CreateQuery {
    /// Plan from the UAVs' live positions and courses instead of the file's.
    #[param(default = false)]
    live: Option<bool>,
    /// Candidate paths per UAV (overrides the file's `k`, as `--k`).
    #[param(minimum = 1, maximum = 100)]
    k: Option<usize>,
}

/// A plan with its plan JSON.
#[derive(Debug, Serialize, ToSchema)]
pub struct PlanRecord {
    pub id: i64,
    /// `planned`.
    pub status: String,
    pub mission: String,
    /// `file`, `live` or `flight`.
    pub source: String,
    pub flight_id: Option<i64>,
    pub created_unix_s: f64,
    /// The plan JSON exactly as `rendezvous plan --json` writes it.
    #[schema(value_type = Object)]
    pub plan: Value,
}

/// Where each UAV of `scenario` is now, from its telemetry; every UAV must be heard with a
/// 3D fix.
fn live_now(svc: &AppState, scenario: &Scenario) -> ApiResult<Scenario> {
    let o = scenario.origin;
    let enu = EnuFrame::new(Geodetic::new(o.lat, o.lon, o.alt_m));
    let mut starts = Vec::new();
    let mut missing = Vec::new();
    for u in &scenario.uavs {
        let state = svc.gcs.vehicle_now(u.sysid).map(|h| h.state().borrow().clone());
        match state.as_ref().and_then(|s| s.valid_position().map(|p| (fix_of(p), *p))) {
            // Advanced to now along its horizontal velocity at its height (wall clock: the
            // plan is for this moment).
            Some((fix, p)) => {
                let tp = track_point(&enu, &fix, 0.0);
                let at = tp.p + Vec3::new(tp.v.x, tp.v.y, 0.0) * p.received.elapsed().as_secs_f64();
                starts.push(Some((at, course_deg(tp.v, fix.heading_deg))));
            }
            None if state.is_some() => missing.push(format!("{} (sysid {}): no GPS 3D fix yet", u.id, u.sysid)),
            None => missing.push(format!("{} (sysid {}): not heard on any link", u.id, u.sysid)),
        }
    }
    if !missing.is_empty() {
        return Err(ApiError::Unprocessable(format!(
            "cannot plan from live telemetry: {}; wait for them or plan without ?live=true (the file's positions)",
            missing.join(", ")
        )));
    }
    live_scenario(scenario, &starts).map_err(|e| ApiError::Unprocessable(format!("live plan: {e}")))
}

/// Plan a mission file (TOML body), as `rendezvous plan` does; store it.
#[utoipa::path(
    post, path = "/plans", tag = "plans", operation_id = "create_plan",
    params(CreateQuery),
    request_body(content = String, content_type = "application/toml", description = "A mission file"),
    security(("bearer" = [])),
    responses(
        (status = 201, description = "Planned", body = PlanRecord),
        (status = 400, description = "The mission file does not validate: every problem with line, column, field", body = ErrorBody),
        (status = 401, body = ErrorBody),
        (status = 413, body = ErrorBody),
        (status = 415, body = ErrorBody),
        (status = 422, description = "No plan (no path, or live telemetry missing)", body = ErrorBody)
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
    let live = q.live.unwrap_or(false);
    let scenario = if live { live_now(&svc, &scenario)? } else { scenario };
    let planned = tokio::task::spawn_blocking(move || {
        let t0 = Instant::now();
        crate::plandoc::plan_scenario(&scenario, k).map(|p| (p.doc, t0.elapsed()))
    })
    .await
    .map_err(|e| ApiError::Internal(format!("planning task: {e}")))?;
    let (doc, took) = planned?;
    svc.metrics.planned(took);
    // Through the text, so that the answer is exactly the file `plan --json` writes (f32
    // fields printed as f32, not widened to f64).
    let plan_json = serde_json::to_string(&doc).map_err(|e| ApiError::Internal(format!("plan JSON: {e}")))?;
    let plan: Value = serde_json::from_str(&plan_json).map_err(|e| ApiError::Internal(format!("plan JSON: {e}")))?;
    let source = if live { "live" } else { "file" };
    let stored = svc.store.insert_plan(&NewPlan {
        mission: &doc.mission,
        source,
        flight_id: None,
        arrival_time_s: doc.arrival_time_s,
        uavs: doc.uavs.iter().map(|u| u.id.clone()).collect(),
        plan_json: &plan_json,
        mission_toml: &text,
    })?;
    tracing::info!("plan {}: {} ({source}) in {:.1} ms", stored.id, doc.mission, took.as_secs_f64() * 1e3);
    svc.events.send(ServiceEvent::Plan {
        id: stored.id,
        mission: doc.mission.clone(),
        source: source.into(),
        flight_id: None,
    });
    let location = format!("/v1/plans/{}", stored.id);
    let record = record(stored, plan);
    let mut resp = (StatusCode::CREATED, Json(record)).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}

fn record(s: PlanSummary, plan: Value) -> PlanRecord {
    PlanRecord {
        id: s.id,
        status: s.status,
        mission: s.mission,
        source: s.source,
        flight_id: s.flight_id,
        created_unix_s: s.created_unix_s,
        plan,
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// At most this many, newest first (a larger number is taken as 1000).
    #[param(default = 50, minimum = 1)]
    limit: Option<usize>,
    /// Only plans with an id below this one: the next page after the one whose last plan
    /// it is (the `Link: rel="next"` header of a full page says it).
    before: Option<i64>,
}

/// Stored plans, newest first (without their plan JSON).
#[utoipa::path(
    get, path = "/plans", tag = "plans", operation_id = "list_plans",
    params(ListQuery),
    responses(
        (status = 200, body = [PlanSummary], headers(("Link" = String, description = "rel=\"next\": the next page, when this one is full"))),
        (status = 400, body = ErrorBody)
    )
)]
async fn list(State(svc): State<AppState>, query: Result<Query<ListQuery>, QueryRejection>) -> ApiResult<Response> {
    let Query(q) = query?;
    let n = limit(q.limit)?;
    let plans = svc.store.plans_before(n, q.before)?;
    let last = plans.last().map(|p| p.id);
    Ok(page(plans, n, last, "/v1/plans", ""))
}

/// Delete a plan (a flight's plan goes with its flight: `DELETE /v1/flights/{id}`).
#[utoipa::path(
    delete, path = "/plans/{id}", tag = "plans", operation_id = "delete_plan",
    params(("id" = i64, Path, description = "Plan id")),
    security(("bearer" = [])),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, body = ErrorBody),
        (status = 404, body = ErrorBody),
        (status = 409, description = "The plan is a flight's", body = ErrorBody)
    )
)]
async fn delete(State(svc): State<AppState>, Path(id): Path<String>) -> ApiResult<StatusCode> {
    let id = parse_id("plan", &id)?;
    deleted("plan", id, svc.store.delete_plan(id)?)
}

fn load(svc: &AppState, raw: &str) -> ApiResult<(PlanSummary, String)> {
    let id = parse_id("plan", raw)?;
    let p = svc.store.plan(id)?.ok_or_else(|| ApiError::NotFound(format!("no plan {id}: see /v1/plans")))?;
    Ok((p.summary, p.plan_json))
}

/// One plan with its plan JSON.
#[utoipa::path(
    get, path = "/plans/{id}", tag = "plans", operation_id = "get_plan",
    params(
        ("id" = i64, Path, description = "Plan id"),
        ("If-None-Match" = Option<String>, Header, description = "An ETag this plan was served with: 304 if it still is")
    ),
    responses(
        (status = 200, body = PlanRecord, headers(("ETag" = String, description = "The plan's version (a stored plan never changes)"))),
        (status = 304, description = "Not modified"),
        (status = 404, body = ErrorBody)
    )
)]
async fn one(State(svc): State<AppState>, Path(id): Path<String>, headers: HeaderMap) -> ApiResult<Response> {
    let (summary, json) = load(&svc, &id)?;
    // A stored plan never changes and ids are never reused: its id is its version.
    let etag = format!("\"plan-{}\"", summary.id);
    let tag = HeaderValue::from_str(&etag).map_err(|e| ApiError::Internal(e.to_string()))?;
    let matches = headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(|t| t.trim().trim_start_matches("W/"))
        .any(|t| t == "*" || t == etag);
    if matches {
        return Ok((StatusCode::NOT_MODIFIED, [(header::ETAG, tag)]).into_response());
    }
    let plan: Value = serde_json::from_str(&json).map_err(|e| ApiError::Internal(format!("stored plan: {e}")))?;
    Ok(([(header::ETAG, tag)], Json(record(summary, plan))).into_response())
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ExportQuery {
    /// `qgc` (QGroundControl .plan), `wpl` (QGC WPL 110), `geojson` or `svg`.
    #[param(pattern = "^(qgc|wpl|geojson|svg)$", example = "qgc")]
    format: String,
    /// The vehicle (its id in the plan); `qgc` and `wpl` hold one, and need it when the
    /// plan has several.
    vehicle: Option<String>,
}

fn format_of(s: &str) -> ApiResult<(Format, &'static str, &'static str)> {
    Ok(match s {
        "qgc" => (Format::Qgc, "application/json", "plan"),
        "wpl" => (Format::Wpl, "text/plain; charset=utf-8", "waypoints"),
        "geojson" => (Format::Geojson, "application/geo+json", "geojson"),
        "svg" => (Format::Svg, "image/svg+xml", "svg"),
        other => {
            return Err(ApiError::BadRequest(format!("format `{other}`: must be one of qgc, wpl, geojson, svg")));
        }
    })
}

/// The plan as a file other tools open: the same files as `rendezvous export`.
#[utoipa::path(
    get, path = "/plans/{id}/export", tag = "plans", operation_id = "export_plan",
    params(("id" = i64, Path, description = "Plan id"), ExportQuery),
    responses(
        (status = 200, description = "The file (application/json for qgc, text/plain for wpl, application/geo+json, image/svg+xml)", body = String),
        (status = 400, body = ErrorBody),
        (status = 404, body = ErrorBody)
    )
)]
async fn export(
    State(svc): State<AppState>,
    Path(id): Path<String>,
    query: Result<Query<ExportQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = query?;
    let (summary, json) = load(&svc, &id)?;
    let (format, content_type, ext) = format_of(&q.format)?;
    let doc: PlanDoc = serde_json::from_str(&json).map_err(|e| ApiError::Internal(format!("stored plan: {e}")))?;
    let uavs = select(&doc, q.vehicle.as_deref()).map_err(|e| ApiError::NotFound(e.to_string()))?;
    if uavs.is_empty() {
        return Err(ApiError::Unprocessable(format!("plan {} has no vehicles", summary.id)));
    }
    if format.single_vehicle() && uavs.len() > 1 {
        let ids: Vec<&str> = uavs.iter().map(|u| u.id.as_str()).collect();
        return Err(ApiError::BadRequest(format!(
            "format {} holds one vehicle's mission: add &vehicle=ID (one of {})",
            q.format,
            ids.join(", ")
        )));
    }
    let text = render(&doc, format, &uavs).map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let name = match (&q.vehicle, format.single_vehicle()) {
        (Some(v), _) => format!("{}.{v}.{ext}", doc.mission),
        (None, true) => format!("{}.{}.{ext}", doc.mission, uavs[0].id),
        (None, false) => format!("{}.{ext}", doc.mission),
    };
    let disposition = format!("inline; filename=\"{}\"", name.replace(['"', '\\', '\r', '\n'], "_"));
    let mut resp = ([(header::CONTENT_TYPE, content_type)], text).into_response();
    if let Ok(v) = HeaderValue::from_str(&disposition) {
        resp.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(resp)
}
