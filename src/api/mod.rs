//! The HTTP API (axum): one router per resource, nested under `/v1`, each handler
//! documented with `#[utoipa::path]` so that the OpenAPI document (`/v1/openapi.json`) is
//! generated from the routes actually served.
//!
//! Every error is an [`ApiError`] with its status code and a `{"error": ...}` body; so
//! are unknown routes (404), wrong methods (405), oversized bodies (413) and missing
//! tokens (401, checked before any handler runs, so a refused request changes nothing).
//!
//! May import: `service`, `plandoc`, `flight` (its options), `store`, `scenario`, `geometry`,
//! `vehicle`, `link`, `ids`. Never `server` or `cli`.

pub mod error;
mod events;
mod flights;
mod health;
mod metrics;
mod page;
mod plans;
mod vehicles;

pub use error::{ApiError, ApiResult, ErrorBody};

use crate::service::Service;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use utoipa::OpenApi;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa_axum::router::OpenApiRouter;

/// Largest request body accepted (a mission file); larger is 413.
pub const MAX_BODY_BYTES: usize = 1 << 20;

pub type AppState = Arc<Service>;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "rendezvous",
        description = "Simultaneous rendezvous of fixed-wing UAVs over MAVLink: vehicles, plans, flights. \
                       Every POST needs `Authorization: Bearer TOKEN`; GETs too when the service is \
                       configured with `read_requires_token` (health and the status page excepted)."
    ),
    modifiers(&BearerAuth),
    tags(
        (name = "service", description = "Health, metrics, events, this document, the status page"),
        (name = "vehicles", description = "Live vehicle states"),
        (name = "plans", description = "Plans of mission files, and their exports"),
        (name = "flights", description = "Flights: wait, plan from live states, upload, start, follow")
    )
)]
struct ApiDoc;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The router and the OpenAPI document of every route in it.
pub fn routes() -> (axum::Router<AppState>, utoipa::openapi::OpenApi) {
    let v1 = OpenApiRouter::new()
        .merge(health::router())
        .merge(vehicles::router())
        .merge(plans::router())
        .merge(flights::router())
        .merge(events::router());
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .nest("/v1", v1)
        .merge(metrics::router())
        .merge(page::router())
        .split_for_parts()
}

/// The whole application for `svc`: routes, the OpenAPI document, auth, limits.
pub fn app(svc: AppState) -> axum::Router {
    let (router, doc) = routes();
    let templates: Arc<Vec<String>> = Arc::new(doc.paths.paths.keys().cloned().collect());
    let doc = Arc::new(doc);
    router
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(axum::Extension(doc))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn_with_state(svc.clone(), auth))
        .layer(axum::middleware::from_fn_with_state((svc.clone(), templates), record))
        .with_state(svc)
}

/// Counts every request in `/metrics` by method, route template and status, with its time
/// to the response's headers (outside the auth, so 401s count too).
async fn record(State((svc, templates)): State<(AppState, Arc<Vec<String>>)>, req: Request, next: Next) -> Response {
    let started = std::time::Instant::now();
    let method = match *req.method() {
        Method::GET | Method::HEAD | Method::POST | Method::PUT | Method::DELETE | Method::OPTIONS | Method::PATCH => {
            req.method().to_string()
        }
        _ => "OTHER".to_string(),
    };
    let route = route_of(&templates, req.uri().path()).unwrap_or("unmatched").to_string();
    let resp = next.run(req).await;
    svc.metrics.http_request(&method, &route, resp.status().as_u16(), started.elapsed());
    resp
}

/// The route template of `templates` (`/v1/flights/{id}`) that `path` matches, segment by
/// segment (`{...}` matches any one segment).
fn route_of<'t>(templates: &'t [String], path: &str) -> Option<&'t str> {
    let segs: Vec<&str> = path.split('/').collect();
    templates
        .iter()
        .find(|t| {
            let ts: Vec<&str> = t.split('/').collect();
            ts.len() == segs.len()
                && ts
                    .iter()
                    .zip(&segs)
                    .all(|(t, s)| (t.starts_with('{') && t.ends_with('}') && !s.is_empty()) || t == s)
        })
        .map(String::as_str)
}

async fn not_found(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("no route {method} {}: see /v1/openapi.json", uri.path()))
}

async fn method_not_allowed(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::MethodNotAllowed(format!("{method} is not allowed on {}: see /v1/openapi.json", uri.path()))
}

/// Routes anyone may read even with `read_requires_token` (a load balancer's health
/// check, the page itself; the page then asks for the token).
fn open_read(path: &str) -> bool {
    path == "/" || path == "/v1/health"
}

fn bearer(headers: &HeaderMap) -> Option<&str> {
    let v = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = v.split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

async fn auth(State(svc): State<AppState>, req: Request, next: Next) -> Result<Response, ApiError> {
    let read = matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS);
    let needs = !read || (svc.config.read_requires_token && !open_read(req.uri().path()));
    if needs && !bearer(req.headers()).is_some_and(|t| svc.token_matches(t)) {
        tracing::info!("401 {} {}", req.method(), req.uri().path());
        return Err(ApiError::Unauthorized);
    }
    Ok(next.run(req).await)
}

/// A numeric id from a path segment; anything else names no resource (404).
fn parse_id(what: &str, raw: &str) -> ApiResult<i64> {
    raw.parse::<i64>().map_err(|_| ApiError::NotFound(format!("no {what} `{raw}` (ids are numbers)")))
}

/// A mission file from a request body: TOML text, checked like `rendezvous plan` checks a
/// file (every problem with line, column and field; the file is named `body`).
fn mission_body(
    headers: &HeaderMap,
    body: Result<axum::body::Bytes, axum::extract::rejection::BytesRejection>,
) -> ApiResult<(crate::scenario::Scenario, String)> {
    let body = body?;
    if let Some(ct) = headers.get(header::CONTENT_TYPE) {
        let ct = ct.to_str().unwrap_or("").split(';').next().unwrap_or("").trim().to_ascii_lowercase();
        if !matches!(ct.as_str(), "application/toml" | "text/toml" | "text/plain" | "application/octet-stream" | "") {
            return Err(ApiError::UnsupportedMediaType(format!(
                "Content-Type {ct}: send the mission file as application/toml"
            )));
        }
    }
    let text = String::from_utf8(body.to_vec())
        .map_err(|e| ApiError::BadRequest(format!("the mission file is not UTF-8 text: {e}")))?;
    let scenario = crate::scenario::Scenario::parse(&text, "body")?;
    Ok((scenario, text))
}

/// Items a list route returns when `limit` is not given (the OpenAPI document says so too).
pub const DEFAULT_LIMIT: usize = 50;
/// Most items a list route returns (a larger `limit` is taken as this).
pub const MAX_LIMIT: usize = 1000;

/// A list page's response: the items, with a `Link: <...>; rel="next"` header to the next
/// page (`before` its last id) when the page is full.
fn page<T: serde::Serialize>(items: Vec<T>, limit: usize, last_id: Option<i64>, path: &str, query: &str) -> Response {
    let full = items.len() >= limit;
    let mut resp = axum::Json(items).into_response();
    if let (true, Some(last)) = (full, last_id) {
        let link = format!("<{path}?limit={limit}&before={last}{query}>; rel=\"next\"");
        if let Ok(v) = axum::http::HeaderValue::from_str(&link) {
            resp.headers_mut().insert(header::LINK, v);
        }
    }
    resp
}

/// The answer to a DELETE: 204, 404 naming what is missing, or 409 with why not.
fn deleted(what: &str, id: i64, d: crate::store::Deleted) -> ApiResult<StatusCode> {
    match d {
        crate::store::Deleted::Done => Ok(StatusCode::NO_CONTENT),
        crate::store::Deleted::NotFound => Err(ApiError::NotFound(format!("no {what} {id}: see /v1/{what}s"))),
        crate::store::Deleted::Refused(why) => Err(ApiError::Conflict(why)),
    }
}

fn limit(l: Option<usize>) -> ApiResult<usize> {
    match l {
        None => Ok(DEFAULT_LIMIT),
        Some(0) => Err(ApiError::BadRequest("limit must be at least 1".into())),
        Some(n) => Ok(n.min(MAX_LIMIT)),
    }
}
