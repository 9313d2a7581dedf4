//! `GET /v1/health`.

use super::AppState;
use axum::Json;
use axum::extract::State;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok` while the service runs.
    pub status: &'static str,
    pub version: &'static str,
    pub links: Vec<LinkHealth>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct LinkHealth {
    pub url: String,
    /// The transport is open (for UDP: the socket is bound).
    pub open: bool,
    /// Vehicles heard on it.
    pub vehicles: usize,
}

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(health)).routes(routes!(openapi))
}

/// This document: every route and schema, generated from the code.
#[utoipa::path(get, path = "/openapi.json", tag = "service", operation_id = "openapi_document", responses((status = 200, description = "OpenAPI 3 document", body = Object)))]
async fn openapi(
    axum::Extension(doc): axum::Extension<std::sync::Arc<utoipa::openapi::OpenApi>>,
) -> Json<serde_json::Value> {
    Json(serde_json::to_value(&*doc).unwrap_or_default())
}

/// Service health, version and links.
#[utoipa::path(get, path = "/health", tag = "service", operation_id = "get_health", responses((status = 200, body = Health)))]
async fn health(State(svc): State<AppState>) -> Json<Health> {
    let links = svc
        .link_samples()
        .into_iter()
        .map(|l| LinkHealth { url: l.status.url, open: l.status.open, vehicles: l.vehicles })
        .collect();
    Json(Health { status: "ok", version: env!("CARGO_PKG_VERSION"), links })
}
