//! One error type for every handler, sent as RFC 9457 `application/problem+json`.
//!
//! Each variant documents its status; [`AppError::status`] maps them in one
//! place. Internal errors (database, disk) become 500s whose detail is logged
//! by [`log_internal_errors`] but never sent. Extractor rejections are turned
//! into this format by the `App*` extractors, so bad input never meets axum's
//! plain-text errors.

use std::sync::Arc;

use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::extract::{FromRequest, FromRequestParts};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// The content type of error bodies.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Why a request failed.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// 400: the request is malformed (syntax, parameters).
    #[error("{0}")]
    BadRequest(String),
    /// 401: no API key, or one the server does not know.
    #[error("{0}")]
    Unauthorized(String),
    /// 403: the caller may not do this.
    #[error("{0}")]
    Forbidden(String),
    /// 404: no such resource.
    #[error("{0}")]
    NotFound(String),
    /// 404: no such route.
    #[error("no route {0}: see api_spec/openapi.yaml for the API")]
    NoRoute(String),
    /// 405: the route exists but not with this method.
    #[error("method {0} is not allowed here")]
    MethodNotAllowed(String),
    /// 409: the resource's state forbids it now.
    #[error("{0}")]
    Conflict(String),
    /// 413: the upload is larger than the configured limit.
    #[error("the upload is larger than the limit of {limit} bytes")]
    PayloadTooLarge {
        /// The limit, bytes.
        limit: u64,
    },
    /// 415: content type or file format not supported.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// 422: well-formed but invalid content (a corrupt cloud, bad parameters).
    #[error("{0}")]
    Unprocessable(String),
    /// 429: this client sends too many requests.
    #[error("too many requests: at most {limit} a second; retry after {retry_after} s")]
    TooManyRequests {
        /// Requests per second allowed.
        limit: u32,
        /// Seconds to wait.
        retry_after: u64,
    },
    /// 501: this build lacks the feature the request needs (Rerun recordings
    /// without the `rerun` cargo feature).
    #[error("{0}")]
    NotImplemented(String),
    /// 503: the service cannot take this now (queue full, shutting down).
    #[error("{detail}")]
    Unavailable {
        /// What is unavailable.
        detail: String,
        /// Seconds to wait.
        retry_after: u64,
    },
    /// 500: a failure on our side; details are logged, not sent.
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

impl AppError {
    /// The HTTP status of each variant.
    #[must_use]
    pub fn status(&self) -> StatusCode {
        match self {
            Self::BadRequest(_) => StatusCode::BAD_REQUEST,
            Self::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            Self::Forbidden(_) => StatusCode::FORBIDDEN,
            Self::NotFound(_) | Self::NoRoute(_) => StatusCode::NOT_FOUND,
            Self::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            Self::Conflict(_) => StatusCode::CONFLICT,
            Self::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Self::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::TooManyRequests { .. } => StatusCode::TOO_MANY_REQUESTS,
            Self::NotImplemented(_) => StatusCode::NOT_IMPLEMENTED,
            Self::Unavailable { .. } => StatusCode::SERVICE_UNAVAILABLE,
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The problem type, a short slug under `/problems/`.
    #[must_use]
    pub fn slug(&self) -> &'static str {
        match self {
            Self::BadRequest(_) => "bad-request",
            Self::Unauthorized(_) => "unauthorized",
            Self::Forbidden(_) => "forbidden",
            Self::NotFound(_) => "not-found",
            Self::NoRoute(_) => "no-such-route",
            Self::MethodNotAllowed(_) => "method-not-allowed",
            Self::Conflict(_) => "conflict",
            Self::PayloadTooLarge { .. } => "payload-too-large",
            Self::UnsupportedMediaType(_) => "unsupported-media-type",
            Self::Unprocessable(_) => "unprocessable-content",
            Self::TooManyRequests { .. } => "too-many-requests",
            Self::NotImplemented(_) => "not-implemented",
            Self::Unavailable { .. } => "unavailable",
            Self::Internal(_) => "internal",
        }
    }

    /// Shorthand for a 404 naming what was missing.
    pub fn not_found(what: &str, id: &str) -> Self {
        Self::NotFound(format!("no {what} with id {id}"))
    }
}

/// An internal error kept in the response's extensions for the logging middleware.
#[derive(Debug, Clone)]
pub struct InternalError(pub Arc<anyhow::Error>);

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        let detail = match &self {
            Self::Internal(_) => "an internal error occurred; it has been logged".to_owned(),
            other => other.to_string(),
        };
        let body = serde_json::json!({
            "type": format!("/problems/{}", self.slug()),
            "title": status.canonical_reason().unwrap_or("Error"),
            "status": status.as_u16(),
            "detail": detail,
        });
        let mut response = (status, [(header::CONTENT_TYPE, PROBLEM_JSON)], body.to_string()).into_response();
        match self {
            Self::TooManyRequests { retry_after, .. } | Self::Unavailable { retry_after, .. } => {
                response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(retry_after));
            }
            Self::Internal(err) => {
                response.extensions_mut().insert(InternalError(Arc::new(err)));
            }
            _ => {}
        }
        response
    }
}

/// Middleware: logs the details of internal errors, which are not sent.
pub async fn log_internal_errors(request: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let path = request.uri().path().to_owned();
    let response = next.run(request).await;
    if let Some(InternalError(err)) = response.extensions().get::<InternalError>() {
        tracing::error!(cause = ?err, %path, "internal error");
    }
    response
}

impl From<sqlx::Error> for AppError {
    fn from(err: sqlx::Error) -> Self {
        Self::Internal(anyhow::Error::new(err).context("database"))
    }
}

impl From<std::io::Error> for AppError {
    fn from(err: std::io::Error) -> Self {
        Self::Internal(anyhow::Error::new(err).context("data folder"))
    }
}

impl From<JsonRejection> for AppError {
    fn from(rejection: JsonRejection) -> Self {
        match rejection {
            JsonRejection::MissingJsonContentType(_) => {
                Self::UnsupportedMediaType("send the body as JSON with `Content-Type: application/json`".to_owned())
            }
            JsonRejection::JsonDataError(e) => Self::Unprocessable(format!("the JSON body does not fit: {}", e.body_text())),
            JsonRejection::JsonSyntaxError(e) => Self::BadRequest(format!("the body is not valid JSON: {}", e.body_text())),
            other => Self::BadRequest(other.body_text()),
        }
    }
}

impl From<QueryRejection> for AppError {
    fn from(rejection: QueryRejection) -> Self {
        Self::BadRequest(format!("query parameters: {}", rejection.body_text()))
    }
}

impl From<PathRejection> for AppError {
    fn from(rejection: PathRejection) -> Self {
        Self::BadRequest(format!("path: {}", rejection.body_text()))
    }
}

/// `Json` whose rejections are problem documents.
#[derive(Debug, FromRequest)]
#[from_request(via(axum::Json), rejection(AppError))]
pub struct AppJson<T>(pub T);

/// `Query` whose rejections are problem documents.
#[derive(Debug, FromRequestParts)]
#[from_request(via(axum::extract::Query), rejection(AppError))]
pub struct AppQuery<T>(pub T);

/// `Path` whose rejections are problem documents.
#[derive(Debug, FromRequestParts)]
#[from_request(via(axum::extract::Path), rejection(AppError))]
pub struct AppPath<T>(pub T);

impl<T: serde::Serialize> IntoResponse for AppJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

/// Result of a handler.
pub type AppResult<T> = Result<T, AppError>;
