//! `GET /metrics`: Prometheus text.

use super::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(metrics))
}

/// Vehicles, messages in/out and bad frames per link, uploads and their retries, plan and
/// upload durations, flights by status.
#[utoipa::path(
    get, path = "/metrics", tag = "service",
    responses((status = 200, description = "Prometheus text exposition 0.0.4", body = String, content_type = "text/plain"))
)]
async fn metrics(State(svc): State<AppState>) -> impl IntoResponse {
    let flights = svc.store.flight_counts().unwrap_or_else(|e| {
        tracing::error!("metrics: {e}");
        Vec::new()
    });
    let text = svc.metrics.render(&svc.link_samples(), &flights);
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text)
}
