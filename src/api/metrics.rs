//! `GET /metrics`: OpenMetrics text, which Prometheus scrapes.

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
    get, path = "/metrics", tag = "service", operation_id = "get_metrics",
    responses((status = 200, description = "OpenMetrics text exposition 1.0.0 (Prometheus scrapes it)", body = String, content_type = "application/openmetrics-text"))
)]
async fn metrics(State(svc): State<AppState>) -> impl IntoResponse {
    let flights = svc.store.flight_counts().unwrap_or_else(|e| {
        tracing::error!("metrics: {e}");
        Vec::new()
    });
    let store_bytes = crate::store::Store::size_on_disk(&svc.config.store_path);
    let text = svc.metrics.render(&svc.link_samples(), &flights, store_bytes);
    ([(header::CONTENT_TYPE, crate::service::metrics::CONTENT_TYPE)], text)
}
