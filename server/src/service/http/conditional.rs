//! Strong `ETag`s per map version and `If-None-Match` → 304, for robots that
//! re-fetch graphs over unreliable Wi-Fi.

use axum::body::Body;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse as _, Response};

/// The quoted entity tag of one document of one version.
#[must_use]
pub(super) fn etag(version_etag: &str, document: &str) -> String {
    format!("\"{version_etag}-{document}\"")
}

/// Whether `If-None-Match` already names `tag` (or `*`).
fn matches(headers: &HeaderMap, tag: &str) -> bool {
    headers.get_all(header::IF_NONE_MATCH).iter().filter_map(|v| v.to_str().ok()).any(|v| {
        v.split(',').map(str::trim).any(|t| t == "*" || t == tag || t.strip_prefix("W/") == Some(tag))
    })
}

/// 304 when the client has `tag`, else 200 with `body`; both carry the tag.
pub(super) fn respond(headers: &HeaderMap, tag: &str, content_type: &'static str, body: impl Into<Body>) -> Response {
    let mut response = if matches(headers, tag) {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        ([(header::CONTENT_TYPE, content_type)], body.into()).into_response()
    };
    if let Ok(value) = HeaderValue::from_str(tag) {
        response.headers_mut().insert(header::ETAG, value);
    }
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn if_none_match_with_the_tag_answers_304_and_others_200() {
        let tag = etag("abc", "graph");
        let mut headers = HeaderMap::new();
        assert_eq!(respond(&headers, &tag, "application/json", "{}").status(), StatusCode::OK);
        headers.insert(header::IF_NONE_MATCH, HeaderValue::from_static("\"other\", \"abc-graph\""));
        assert_eq!(respond(&headers, &tag, "application/json", "{}").status(), StatusCode::NOT_MODIFIED);
        headers.insert(header::IF_NONE_MATCH, HeaderValue::from_static("\"abc-trees\""));
        assert_eq!(respond(&headers, &tag, "application/json", "{}").status(), StatusCode::OK);
    }
}
