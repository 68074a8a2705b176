//! The Nav2 Route Server GeoJSON export.
//!
//! A `FeatureCollection` of `Point` features (nodes: `id`, `frame`,
//! `metadata` with `heading`, `tree_id`, `row_id`, `kind`, `corridor_id`)
//! and `MultiLineString` features (directed edges: `id`, `startid`,
//! `endid`, `cost`, `metadata` with `heading`, `row`, `class`, `speed`,
//! `length`, and `geometry`, the edge's shape as a flat `[x0, y0, x1, ...]`
//! list sampled every 0.25 m). Coordinates are map-frame metres (the
//! cloud's origin added); absent ids are written as -1, since Nav2's
//! metadata holds numbers, not nulls.

use serde_json::{json, Value};

use super::NavGraph;

fn id_or_neg(v: Option<u32>) -> i64 {
    v.map_or(-1, i64::from)
}

pub(super) fn to_geojson(g: &NavGraph) -> Value {
    let [ox, oy, _] = g.origin;
    let map = |p: [f32; 2]| [f64::from(p[0]) + ox, f64::from(p[1]) + oy];
    let mut features = Vec::with_capacity(g.nodes.len() + g.edges.len());
    for n in &g.nodes {
        features.push(json!({
            "type": "Feature",
            "properties": {
                "id": n.id,
                "frame": "map",
                "metadata": {
                    "heading": n.pose.heading,
                    "tree_id": id_or_neg(n.tree_id),
                    "row_id": id_or_neg(n.row_id),
                    "corridor_id": id_or_neg(n.corridor_id),
                    "side": n.side.map_or("none", |s| match s { super::Side::Left => "left", super::Side::Right => "right" }),
                    "kind": n.kind.name(),
                }
            },
            "geometry": { "type": "Point", "coordinates": map([n.pose.x, n.pose.y]) }
        }));
    }
    let mut pts = Vec::new();
    for e in &g.edges {
        let (a, b) = (&g.nodes[e.from as usize], &g.nodes[e.to as usize]);
        pts.clear();
        for p in &e.geometry {
            p.sample(0.25, &mut pts);
        }
        let shape: Vec<f64> = pts.iter().flat_map(|&p| map(p)).collect();
        features.push(json!({
            "type": "Feature",
            "properties": {
                "id": e.id,
                "startid": a.id,
                "endid": b.id,
                "cost": e.cost_s,
                "overridable": false,
                "metadata": {
                    "heading": a.pose.heading,
                    "row": id_or_neg(e.row_id),
                    "corridor": id_or_neg(e.corridor_id),
                    "class": e.class.name(),
                    "speed": e.speed_mps,
                    "length": e.length_m,
                    "geometry": shape,
                }
            },
            "geometry": { "type": "MultiLineString", "coordinates": [[map([a.pose.x, a.pose.y]), map([b.pose.x, b.pose.y])]] }
        }));
    }
    json!({
        "type": "FeatureCollection",
        "name": "orchard_graph",
        "crs": { "type": "name", "properties": { "name": "urn:ogc:def:crs:EPSG::3857" } },
        "date_generated": "",
        "features": features,
    })
}
