//! The web console for farm managers: plain HTML, CSS and ES modules from
//! `server/static/`, compiled into the binary and served at `/` and
//! `/console/*`. Every file carries a strong `ETag` (a hash of its bytes) and
//! `Cache-Control: no-cache`, so browsers revalidate with a cheap 304 and
//! never run a stale script after an upgrade.
//!
//! These routes are registered beside the API, not through [`super::Api`]:
//! they are not part of `api_spec/openapi.yaml`.

use std::sync::LazyLock;

use axum::http::HeaderMap;
use axum::response::Response;
use axum::routing::get;
use axum::Router;
use sha2::{Digest as _, Sha256};

use super::conditional::respond;
use super::AppState;

/// One embedded file: where it is served, its content type and its bytes.
struct Asset {
    path: &'static str,
    content_type: &'static str,
    bytes: &'static [u8],
}

/// Every file of the console. `index.html` is also served at `/`.
static ASSETS: [Asset; 7] = [
    Asset { path: "/console/index.html", content_type: "text/html; charset=utf-8", bytes: include_bytes!("../../../static/index.html") },
    Asset { path: "/console/style.css", content_type: "text/css; charset=utf-8", bytes: include_bytes!("../../../static/style.css") },
    Asset { path: "/console/app.js", content_type: "text/javascript; charset=utf-8", bytes: include_bytes!("../../../static/app.js") },
    Asset { path: "/console/api.js", content_type: "text/javascript; charset=utf-8", bytes: include_bytes!("../../../static/api.js") },
    Asset { path: "/console/view.js", content_type: "text/javascript; charset=utf-8", bytes: include_bytes!("../../../static/view.js") },
    Asset { path: "/console/format.js", content_type: "text/javascript; charset=utf-8", bytes: include_bytes!("../../../static/format.js") },
    Asset { path: "/console/favicon.svg", content_type: "image/svg+xml", bytes: include_bytes!("../../../static/favicon.svg") },
];

/// The quoted entity tag of each asset, in [`ASSETS`] order.
static ETAGS: LazyLock<Vec<String>> =
    LazyLock::new(|| ASSETS.iter().map(|a| format!("\"{}\"", &hex::encode(Sha256::digest(a.bytes))[..32])).collect());

/// The console's routes: `/` and one per file.
pub(super) fn router() -> Router<AppState> {
    let index = |headers: HeaderMap| async move { serve(0, &headers) };
    ASSETS
        .iter()
        .enumerate()
        .fold(Router::new().route("/", get(index)), |router, (i, asset)| {
            router.route(asset.path, get(move |headers: HeaderMap| async move { serve(i, &headers) }))
        })
}

/// Asset `i`, or 304 when the client's copy is current.
fn serve(i: usize, headers: &HeaderMap) -> Response {
    let asset = &ASSETS[i];
    respond(headers, &ETAGS[i], asset.content_type, asset.bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_is_loaded_by_another() {
        let text = |a: &Asset| std::str::from_utf8(a.bytes).unwrap_or_default();
        for asset in &ASSETS[1..] {
            let name = asset.path.trim_start_matches("/console/");
            let loaded = ASSETS.iter().filter(|a| a.path != asset.path).any(|a| text(a).contains(name));
            assert!(loaded, "{} is served but nothing loads it", asset.path);
        }
    }

    #[test]
    fn etags_differ_between_assets() {
        let mut tags = ETAGS.clone();
        tags.sort();
        tags.dedup();
        assert_eq!(tags.len(), ASSETS.len());
    }
}
