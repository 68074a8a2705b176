//! The web console: `/` and every file it loads are served from the binary
//! with their content types and cache headers.

use crate::helpers::{assert_problem, spawn_app};

/// `/console/…` paths named by `src="…"`, `href="…"` or `from './….js'` in `text`.
fn referenced(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    for (marker, prefix) in [("src=\"/console/", "/console/"), ("href=\"/console/", "/console/"), ("from './", "/console/")] {
        for part in text.split(marker).skip(1) {
            let name: String = part.chars().take_while(|c| !matches!(c, '"' | '\'' | '?')).collect();
            found.push(format!("{prefix}{name}"));
        }
    }
    found
}

fn expected_type(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("js") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("svg") => "image/svg+xml",
        Some("html") => "text/html; charset=utf-8",
        _ => "unexpected",
    }
}

#[tokio::test]
async fn the_console_and_every_asset_it_loads_are_served_with_types_and_cache_headers() {
    // Arrange
    let app = spawn_app(|_| {}).await;

    // Act
    let index = app.client.get(app.url("/")).send().await.expect("GET /");

    // Assert
    assert_eq!(index.status(), 200);
    assert_eq!(index.headers()["content-type"], "text/html; charset=utf-8");
    assert_eq!(index.headers()["cache-control"], "no-cache");
    assert!(index.headers().contains_key("etag"));
    let html = index.text().await.expect("body");
    let mut pending = referenced(&html);
    for asset in ["/console/style.css", "/console/app.js", "/console/favicon.svg"] {
        assert!(pending.iter().any(|p| p == asset), "index.html does not load {asset}: {pending:?}");
    }
    let mut seen = Vec::new();
    while let Some(path) = pending.pop() {
        if seen.contains(&path) {
            continue;
        }
        let r = app.client.get(app.url(&path)).send().await.expect("GET asset");
        assert_eq!(r.status(), 200, "{path}");
        assert_eq!(r.headers()["content-type"], expected_type(&path), "{path}");
        assert_eq!(r.headers()["cache-control"], "no-cache", "{path}");
        let body = r.text().await.expect("asset body");
        assert!(!body.is_empty(), "{path} is empty");
        if path.ends_with(".js") {
            pending.extend(referenced(&body));
        }
        seen.push(path);
    }
    for module in ["/console/api.js", "/console/view.js", "/console/format.js"] {
        assert!(seen.iter().any(|p| p == module), "no module imports {module}: {seen:?}");
    }
    app.stop().await;
}

#[tokio::test]
async fn an_unchanged_asset_is_answered_304_and_an_unknown_one_404() {
    // Arrange
    let app = spawn_app(|_| {}).await;
    let first = app.client.get(app.url("/console/app.js")).send().await.expect("GET");
    let tag = first.headers()["etag"].clone();

    // Act
    let again = app.client.get(app.url("/console/app.js")).header("if-none-match", tag.clone()).send().await.expect("GET");
    let missing = app.client.get(app.url("/console/nope.js")).send().await.expect("GET");

    // Assert
    assert_eq!(again.status(), 304);
    assert_eq!(again.headers()["etag"], tag);
    assert_problem(missing, 404).await;
    app.stop().await;
}
