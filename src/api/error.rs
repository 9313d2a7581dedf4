//! Every API error: one type, one status code per kind, always a JSON body
//! `{"error": "what is wrong and what to do"}` (a bad mission file adds `problems`).

use crate::scenario::ScenarioError;
use crate::service::http_limits::BodyTimeout;
use crate::store::StoreError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// The body of every error response.
#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    /// What is wrong and what to do.
    pub error: String,
    /// A mission file's problems, each with its line, column and field.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub problems: Option<Vec<ProblemBody>>,
}

/// One problem of a mission file.
#[derive(Debug, Serialize, ToSchema)]
pub struct ProblemBody {
    pub line: usize,
    pub column: usize,
    pub field: String,
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("{0}")]
    BadRequest(String),
    #[error(transparent)]
    BadMission(#[from] ScenarioError),
    #[error(
        "missing or wrong bearer token: send `Authorization: Bearer TOKEN` with the token of the service's http.token_file"
    )]
    Unauthorized,
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    MethodNotAllowed(String),
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    RequestTimeout(String),
    #[error("{0}")]
    PayloadTooLarge(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    #[error("{0}")]
    Unprocessable(String),
    #[error("{0}")]
    Internal(String),
    #[error("{0}")]
    Unavailable(String),
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) | ApiError::BadMission(_) => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::RequestTimeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
        }
    }
}

impl From<crate::plandoc::KError> for ApiError {
    fn from(e: crate::plandoc::KError) -> Self {
        ApiError::BadRequest(e.to_string())
    }
}

/// A mission file with no plan: the field's fault (422, with the planner's reason), or
/// the planner's own (500).
impl From<crate::plandoc::PlanDocError> for ApiError {
    fn from(e: crate::plandoc::PlanDocError) -> Self {
        if e.is_internal() {
            tracing::error!("planner: {e}");
            ApiError::Internal(format!("the planner failed: {e}; see the service's log"))
        } else {
            ApiError::Unprocessable(format!("no plan: {e}"))
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        tracing::error!("{e}");
        ApiError::Internal(format!("{e}; see the service's log"))
    }
}

/// A body extractor's rejection (too large, unreadable) as our error.
impl From<axum::extract::rejection::BytesRejection> for ApiError {
    fn from(r: axum::extract::rejection::BytesRejection) -> Self {
        if let Some(t) = body_timeout(&r) {
            ApiError::RequestTimeout(format!("{t}: send the body at once, or raise it"))
        } else if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge(format!(
                "request body over {} bytes (1 MiB): send a smaller mission file",
                super::MAX_BODY_BYTES
            ))
        } else {
            ApiError::BadRequest(format!("cannot read the request body: {}", r.body_text()))
        }
    }
}

/// The server's [`BodyTimeout`] under a body rejection (its source chain).
fn body_timeout(r: &axum::extract::rejection::BytesRejection) -> Option<BodyTimeout> {
    let mut e: Option<&(dyn std::error::Error + 'static)> = Some(r);
    while let Some(x) = e {
        if let Some(t) = x.downcast_ref::<BodyTimeout>() {
            return Some(*t);
        }
        e = x.source();
    }
    None
}

impl From<axum::extract::rejection::QueryRejection> for ApiError {
    fn from(r: axum::extract::rejection::QueryRejection) -> Self {
        ApiError::BadRequest(format!("bad query string: {}", r.body_text()))
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let problems = match &self {
            ApiError::BadMission(e) => Some(
                e.problems
                    .iter()
                    .map(|p| ProblemBody {
                        line: p.line,
                        column: p.column,
                        field: p.field.clone(),
                        message: p.message.clone(),
                    })
                    .collect(),
            ),
            _ => None,
        };
        let body = ErrorBody { error: self.to_string(), problems };
        let mut resp = (status, axum::Json(body)).into_response();
        if status == StatusCode::UNAUTHORIZED {
            resp.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        if status == StatusCode::REQUEST_TIMEOUT {
            // The rest of the body may still come: the connection cannot carry another request.
            resp.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        resp
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
