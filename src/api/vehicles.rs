//! `GET /v1/vehicles`, `GET /v1/vehicles/{sysid}`: live states, as `rendezvous vehicles
//! --json` prints them, plus `last_seen_s`.

use super::{ApiError, ApiResult, AppState, ErrorBody};
use crate::vehicle::VehicleState;
use axum::Json;
use axum::extract::{Path, State};
use serde_json::Value;
use std::time::Instant;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(list)).routes(routes!(one))
}

/// The CLI's JSON of a vehicle with `last_seen_s`: seconds since its last frame.
pub fn vehicle_json(s: &VehicleState, now: Instant) -> Value {
    let mut v = serde_json::to_value(s).unwrap_or(Value::Null);
    if let Some(o) = v.as_object_mut() {
        o.insert("last_seen_s".into(), serde_json::json!(now.saturating_duration_since(s.last_seen).as_secs_f64()));
    }
    v
}

/// Every vehicle heard (one entry per vehicle and link), by system id.
#[utoipa::path(
    get, path = "/vehicles", tag = "vehicles", operation_id = "list_vehicles",
    responses((status = 200, description = "Vehicle states as `rendezvous vehicles --json` prints them, plus `last_seen_s`", body = [Object]))
)]
async fn list(State(svc): State<AppState>) -> Json<Vec<Value>> {
    let now = Instant::now();
    Json(svc.gcs.vehicle_states().iter().map(|s| vehicle_json(s, now)).collect())
}

/// One vehicle by MAVLink system id (the first link that heard it).
#[utoipa::path(
    get, path = "/vehicles/{sysid}", tag = "vehicles", operation_id = "get_vehicle",
    params(("sysid" = u8, Path, description = "MAVLink system id")),
    responses(
        (status = 200, description = "The vehicle's state, plus `last_seen_s`", body = Object),
        (status = 404, body = ErrorBody)
    )
)]
async fn one(State(svc): State<AppState>, Path(sysid): Path<String>) -> ApiResult<Json<Value>> {
    let unknown = || ApiError::NotFound(format!("no vehicle with system id {sysid} heard: see /v1/vehicles"));
    let id: u8 = sysid.parse().map_err(|_| unknown())?;
    let h = svc.gcs.vehicle_now(crate::ids::SystemId(id)).ok_or_else(unknown)?;
    let s = h.state().borrow().clone();
    Ok(Json(vehicle_json(&s, Instant::now())))
}
