//! `GET /`: the status page, one HTML file with its script and style inside (no external
//! assets), live from `/v1/events`.

use super::AppState;
use axum::response::Html;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

const PAGE: &str = include_str!("page.html");

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(page))
}

/// The status page: vehicles, flights, the plan's picture.
#[utoipa::path(get, path = "/", tag = "service", operation_id = "status_page", responses((status = 200, description = "HTML", body = String, content_type = "text/html")))]
async fn page() -> Html<&'static str> {
    Html(PAGE)
}
