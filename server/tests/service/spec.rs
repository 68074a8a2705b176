//! `api_spec/openapi.yaml` and the served routes must agree: every served
//! (path, method) is in the spec and every one in the spec is served.

use std::collections::BTreeSet;

use crate::helpers::spawn_app;

const METHODS: [&str; 5] = ["get", "post", "put", "delete", "patch"];

/// `(path, method)` pairs under `paths:` in the spec (paths at two spaces of
/// indentation, operations at four).
fn spec_operations() -> BTreeSet<(String, String)> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../api_spec/openapi.yaml")).expect("spec");
    let mut ops = BTreeSet::new();
    let (mut in_paths, mut path) = (false, None::<String>);
    for line in text.lines() {
        if !line.starts_with(' ') && !line.is_empty() {
            in_paths = line.trim_end() == "paths:";
            continue;
        }
        if !in_paths {
            continue;
        }
        if let Some(p) = line.strip_prefix("  /") {
            path = Some(format!("/{}", p.trim_end().trim_end_matches(':')));
        } else if let (Some(p), Some(m)) = (&path, line.strip_prefix("    ")) {
            let m = m.trim_end().trim_end_matches(':');
            if METHODS.contains(&m) {
                ops.insert((p.clone(), m.to_owned()));
            }
        }
    }
    ops
}

#[tokio::test]
async fn every_served_route_is_in_the_spec_and_every_spec_route_is_served() {
    let spec = spec_operations();
    assert!(spec.len() > 15, "spec parse found only {spec:?}");
    let app = spawn_app(|_| {}).await;
    let mut served = BTreeSet::new();
    for path in orchard_server::service::http::served_paths() {
        let concrete = path.replace("{id}", "00000000-0000-0000-0000-000000000000");
        for method in METHODS {
            let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).expect("method");
            let r = app.client.request(m, app.url(&concrete)).send().await.expect("probe");
            let body: serde_json::Value = r.json().await.unwrap_or_default();
            let unserved = ["/problems/method-not-allowed", "/problems/no-such-route"];
            if !unserved.contains(&body["type"].as_str().unwrap_or("")) {
                served.insert((path.to_owned(), method.to_owned()));
            }
        }
    }
    let missing_in_spec: Vec<_> = served.difference(&spec).collect();
    let not_served: Vec<_> = spec.difference(&served).collect();
    assert!(missing_in_spec.is_empty(), "served but not in api_spec/openapi.yaml: {missing_in_spec:?}");
    assert!(not_served.is_empty(), "in api_spec/openapi.yaml but not served: {not_served:?}");
    app.stop().await;
}
