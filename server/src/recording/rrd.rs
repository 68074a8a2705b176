//! The Rerun writer (the `rerun` feature): [`encode`] logs every layer as
//! static data into an in-memory recording and returns its `.rrd` bytes.

use std::collections::BTreeMap;

use orchard_core::graph::{EdgeClass, NavGraph, NodeKind, Piece};
use rerun::datatypes::Rgba32;
use rerun::{Arrows3D, Boxes3D, Color, LineStrips3D, Points3D, Radius, RecordingStream, TextDocument, ViewCoordinates};

use super::{Layers, Options, Recording, RecordingError};

/// Colours of the layers.
const GROUND: Color = Color(Rgba32::from_rgb(150, 115, 75));
const TREE: Color = Color(Rgba32::from_rgb(60, 170, 60));
const OTHER: Color = Color(Rgba32::from_rgb(170, 170, 170));
const TREE_BOX: Color = Color(Rgba32::from_rgb(40, 220, 90));
const ROW: Color = Color(Rgba32::from_rgb(235, 200, 40));
const CORRIDOR: Color = Color(Rgba32::from_rgb(80, 160, 235));
const HEADLAND: Color = Color(Rgba32::from_rgb(235, 130, 40));
const HEADING: Color = Color(Rgba32::from_rgb(255, 225, 0));
const ROUTE: Color = Color(Rgba32::from_rgb(255, 40, 40));

/// Height of flat layers above the ground, metres.
const LIFT_M: f32 = 0.15;
/// Sampling step of edge and route geometry, metres.
const STEP_M: f32 = 0.5;
/// Length of a node's heading arrow, metres.
const ARROW_M: f32 = 0.8;

fn sdk(e: impl std::fmt::Display) -> RecordingError {
    RecordingError::Rerun(e.to_string())
}

/// Encodes `layers` as `.rrd` bytes.
pub(super) fn encode(layers: &Layers<'_>, options: &Options) -> Result<Recording, RecordingError> {
    let (rec, storage) = rerun::RecordingStreamBuilder::new("orchard-map").enabled(true).memory().map_err(sdk)?;
    rec.log_static("/", &ViewCoordinates::RIGHT_HAND_Z_UP()).map_err(sdk)?;
    let (points, stride, ground) = log_cloud(&rec, layers, options)?;
    log_trees(&rec, layers)?;
    log_map(&rec, layers.graph, &ground)?;
    log_graph(&rec, layers.graph, &ground)?;
    for (k, route) in layers.routes.iter().enumerate() {
        let mut line = Vec::new();
        for piece in &route.geometry {
            sample(piece, &mut line);
        }
        let strip: Vec<[f32; 3]> = line.iter().map(|&[x, y]| [x, y, ground.at(x, y) + 2.0 * LIFT_M]).collect();
        let label = format!("route {k}: {:.1} m, {:.0} s", route.length_m, route.time_s);
        rec.log_static(format!("routes/{k}"), &LineStrips3D::new([strip]).with_colors([ROUTE]).with_radii([Radius::new_ui_points(3.0)]).with_labels([label]))
            .map_err(sdk)?;
    }
    let g = layers.graph;
    let info = format!(
        "# orchard-map\n\nLocal frame: map frame minus the origin `[{:.3}, {:.3}, {:.3}]` (metres, z up).\n\n\
         - cloud: {} of {} points (one in {stride})\n- trees: {}\n- rows: {}\n- corridors: {}\n- graph: {} nodes, {} edges ({:?})\n- routes: {}\n",
        g.origin[0], g.origin[1], g.origin[2], points, layers.cloud.len(), layers.trees.len(), g.rows.len(), g.lanes.len(), g.nodes.len(), g.edges.len(), g.vehicle.kind, layers.routes.len(),
    );
    rec.log_static("map/info", &TextDocument::from_markdown(info)).map_err(sdk)?;
    rec.flush_blocking().map_err(sdk)?;
    let bytes = storage.drain_as_bytes().map_err(sdk)?;
    Ok(Recording { bytes, points, stride })
}

/// What a recording holds: for each entity path (without the leading `/`),
/// the number of instances of its main component (points, boxes, strips,
/// arrows, documents), read back with the SDK's `.rrd` decoder.
///
/// # Errors
/// [`RecordingError::Rerun`] when the bytes are not a readable recording.
pub fn contents(bytes: &[u8]) -> Result<BTreeMap<String, usize>, RecordingError> {
    const MAIN: [&str; 5] = [":positions", ":half_sizes", ":strips", ":vectors", ":text"];
    let mut out = BTreeMap::new();
    for msg in re_log_encoding::rrd::DecoderApp::decode_lazy(std::io::Cursor::new(bytes)) {
        let rerun::log::LogMsg::ArrowMsg(_, arrow) = msg.map_err(sdk)? else { continue };
        let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).map_err(sdk)?;
        let path = chunk.entity_path().to_string().trim_start_matches('/').to_owned();
        let count = chunk
            .components()
            .0
            .values()
            .filter(|c| MAIN.iter().any(|m| c.descriptor.component.to_string().ends_with(m)))
            .map(|c| {
                let offsets = c.list_array.value_offsets();
                offsets.last().zip(offsets.first()).map_or(0, |(&b, &a)| usize::try_from(b - a).unwrap_or(0))
            })
            .max();
        if let Some(count) = count {
            *out.entry(path).or_insert(0) += count;
        }
    }
    Ok(out)
}

/// The cloud by class, every `stride`-th point; returns the points logged,
/// the stride and the ground heights of the logged ground points.
fn log_cloud(rec: &RecordingStream, layers: &Layers<'_>, options: &Options) -> Result<(usize, usize, GroundHeights), RecordingError> {
    let cloud = layers.cloud;
    let n = cloud.len();
    let stride = n.div_ceil(options.max_points.max(1)).max(1);
    #[expect(clippy::cast_possible_truncation, reason = "local coordinates are f32 by design")]
    let shift: [f32; 3] = std::array::from_fn(|k| (cloud.origin()[k] - layers.graph.origin[k]) as f32);
    let (x, y, z) = (cloud.x(), cloud.y(), cloud.z());
    let mut by_class: [Vec<[f32; 3]>; 3] = Default::default();
    for i in (0..n).step_by(stride) {
        let class = match layers.classes.get(i) {
            Some(2) => 0,
            Some(5) => 1,
            _ => 2,
        };
        by_class[class].push([x[i] + shift[0], y[i] + shift[1], z[i] + shift[2]]);
    }
    let mut all_z: Vec<f32> = by_class[0].iter().map(|p| p[2]).collect();
    if all_z.is_empty() {
        all_z = by_class.iter().flatten().map(|p| p[2]).collect();
    }
    all_z.sort_by(f32::total_cmp);
    let fallback = all_z.get(all_z.len() / 10).copied().unwrap_or(0.0);
    let ground = GroundHeights::new(&by_class[0], fallback);
    let mut logged = 0;
    for ((name, colour), pts) in [("ground", GROUND), ("tree", TREE), ("other", OTHER)].into_iter().zip(&by_class) {
        logged += pts.len();
        let radius = Radius::new_ui_points(1.5);
        rec.log_static(format!("map/cloud/{name}"), &Points3D::new(pts.iter().copied()).with_colors([colour]).with_radii([radius])).map_err(sdk)?;
    }
    Ok((logged, stride, ground))
}

fn log_trees(rec: &RecordingStream, layers: &Layers<'_>) -> Result<(), RecordingError> {
    let t = layers.trees;
    let boxes = Boxes3D::from_mins_and_sizes(t.iter().map(|b| b.min), t.iter().map(|b| [b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]]))
        .with_labels(t.iter().map(|b| b.id.to_string()))
        .with_colors([TREE_BOX]);
    rec.log_static("map/trees", &boxes).map_err(sdk)
}

/// Rows, corridors and headlands.
fn log_map(rec: &RecordingStream, g: &NavGraph, ground: &GroundHeights) -> Result<(), RecordingError> {
    let lift = |line: &[[f32; 2]]| -> Vec<[f32; 3]> { line.iter().map(|&[x, y]| [x, y, ground.at(x, y) + LIFT_M]).collect() };
    let rows = LineStrips3D::new(g.rows.iter().map(|r| lift(&r.polyline)))
        .with_labels(g.rows.iter().map(|r| format!("row {}", r.id)))
        .with_colors([ROW])
        .with_radii([Radius::new_ui_points(2.0)]);
    rec.log_static("map/rows", &rows).map_err(sdk)?;
    let corridors = LineStrips3D::new(g.lanes.iter().map(|l| lift(&outline(&l.centreline, l.half_width_m))))
        .with_labels(g.lanes.iter().map(|l| format!("corridor {}", l.corridor_id)))
        .with_colors([CORRIDOR]);
    rec.log_static("map/corridors", &corridors).map_err(sdk)?;
    let headlands = headland_polygons(g);
    let headland_strips = LineStrips3D::new(headlands.iter().map(|p| lift(p))).with_colors([HEADLAND]);
    rec.log_static("map/headlands", &headland_strips).map_err(sdk)
}

/// Nodes, heading arrows and edges by class.
fn log_graph(rec: &RecordingStream, g: &NavGraph, ground: &GroundHeights) -> Result<(), RecordingError> {
    let at = |x: f32, y: f32| [x, y, ground.at(x, y) + LIFT_M];
    let colour = |k: NodeKind| match k {
        NodeKind::Access => Color::from_rgb(255, 255, 255),
        NodeKind::CorridorEnd => Color::from_rgb(90, 200, 255),
        NodeKind::TurnAround => Color::from_rgb(255, 90, 90),
    };
    let nodes = Points3D::new(g.nodes.iter().map(|n| at(n.pose.x, n.pose.y)))
        .with_colors(g.nodes.iter().map(|n| colour(n.kind)))
        .with_labels(g.nodes.iter().map(|n| match n.tree_id {
            Some(t) => format!("{} {} (tree {t})", n.kind.name(), n.id),
            None => format!("{} {}", n.kind.name(), n.id),
        }))
        .with_show_labels(false)
        .with_radii([Radius::new_ui_points(4.0)]);
    rec.log_static("graph/nodes", &nodes).map_err(sdk)?;
    let headings = Arrows3D::from_vectors(g.nodes.iter().map(|n| [ARROW_M * n.pose.heading.cos(), ARROW_M * n.pose.heading.sin(), 0.0]))
        .with_origins(g.nodes.iter().map(|n| at(n.pose.x, n.pose.y)))
        .with_colors([HEADING]);
    rec.log_static("graph/headings", &headings).map_err(sdk)?;
    for (class, colour) in [
        (EdgeClass::Aisle, Color::from_rgb(70, 140, 255)),
        (EdgeClass::Headland, Color::from_rgb(255, 160, 40)),
        (EdgeClass::Turn, Color::from_rgb(220, 60, 220)),
    ] {
        let edges: Vec<_> = g.edges.iter().filter(|e| e.class == class).collect();
        let strips = edges.iter().map(|e| {
            let mut line = Vec::new();
            for piece in &e.geometry {
                sample(piece, &mut line);
            }
            line.iter().map(|&[x, y]| at(x, y)).collect::<Vec<_>>()
        });
        let strips = LineStrips3D::new(strips).with_labels(edges.iter().map(|e| format!("edge {} ({} → {})", e.id, e.from, e.to))).with_colors([colour]);
        rec.log_static(format!("graph/edges/{}", class.name()), &strips.with_show_labels(false)).map_err(sdk)?;
    }
    Ok(())
}

/// A piece's points; a pivot (no length) as a short stroke along its final
/// heading, so turn-around points show where the vehicle turns.
fn sample(piece: &Piece, out: &mut Vec<[f32; 2]>) {
    match *piece {
        Piece::Pivot { at, to_heading, .. } => {
            out.push(at);
            out.push([at[0] + 0.3 * to_heading.cos(), at[1] + 0.3 * to_heading.sin()]);
        }
        _ => piece.sample(STEP_M, out),
    }
}

/// Heights of the ground: the mean height of ground points in square cells,
/// empty cells filled from their neighbours, for laying flat layers on it.
struct GroundHeights {
    x0: f32,
    y0: f32,
    cell: f32,
    width: usize,
    height: usize,
    z: Vec<f32>,
    fallback: f32,
}

impl GroundHeights {
    /// Passes of neighbour filling for cells without ground points.
    const FILL_PASSES: usize = 12;

    /// From ground points `(x, y, z)`; `fallback` where none is near.
    fn new(points: &[[f32; 3]], fallback: f32) -> Self {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() {
            return Self { x0: 0.0, y0: 0.0, cell: 1.0, width: 0, height: 0, z: Vec::new(), fallback };
        }
        // 2 m cells, coarser for huge maps (at most ~1 M cells).
        let cell = 2.0_f32.max((hi[0] - lo[0]).max(hi[1] - lo[1]) / 1000.0);
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "at most ~1000 cells a side")]
        let (width, height) = (((hi[0] - lo[0]) / cell) as usize + 1, ((hi[1] - lo[1]) / cell) as usize + 1);
        let (mut sum, mut count) = (vec![0.0_f64; width * height], vec![0_u32; width * height]);
        let mut grid = Self { x0: lo[0], y0: lo[1], cell, width, height, z: Vec::new(), fallback };
        for p in points {
            if let Some(i) = grid.index(p[0], p[1]) {
                sum[i] += f64::from(p[2]);
                count[i] += 1;
            }
        }
        #[expect(clippy::cast_possible_truncation, reason = "heights are f32")]
        let mut z: Vec<f32> = sum.iter().zip(&count).map(|(&s, &c)| if c > 0 { (s / f64::from(c)) as f32 } else { f32::NAN }).collect();
        for _ in 0..Self::FILL_PASSES {
            let before = z.clone();
            let mut changed = false;
            for y in 0..height {
                for x in 0..width {
                    if !before[y * width + x].is_nan() {
                        continue;
                    }
                    let near: Vec<f32> = [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)]
                        .into_iter()
                        .filter(|&(nx, ny)| nx < width && ny < height)
                        .map(|(nx, ny)| before[ny * width + nx])
                        .filter(|v| !v.is_nan())
                        .collect();
                    if !near.is_empty() {
                        #[expect(clippy::cast_precision_loss, reason = "at most four")]
                        let mean = near.iter().sum::<f32>() / near.len() as f32;
                        z[y * width + x] = mean;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        grid.z = z;
        grid
    }

    fn index(&self, x: f32, y: f32) -> Option<usize> {
        let (fx, fy) = ((x - self.x0) / self.cell, (y - self.y0) / self.cell);
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked non-negative")]
        let (ix, iy) = (fx as usize, fy as usize);
        (ix < self.width && iy < self.height).then_some(iy * self.width + ix)
    }

    /// The ground height at `(x, y)`: its cell's, or the nearest edge cell's
    /// off the grid, or the fallback.
    fn at(&self, x: f32, y: f32) -> f32 {
        if self.width == 0 {
            return self.fallback;
        }
        #[expect(clippy::cast_precision_loss, reason = "small grids")]
        let (cx, cy) = (
            x.clamp(self.x0, self.x0 + (self.width as f32 - 0.5) * self.cell),
            y.clamp(self.y0, self.y0 + (self.height as f32 - 0.5) * self.cell),
        );
        self.index(cx, cy).map(|i| self.z[i]).filter(|z| !z.is_nan()).unwrap_or(self.fallback)
    }
}

/// The headland strips beyond both ends of the block: from the corridors'
/// end points out to the furthest point the graph's headland and turn edges
/// (and turn-around nodes) reach. Closed polygons, local frame.
fn headland_polygons(g: &NavGraph) -> Vec<Vec<[f32; 2]>> {
    use orchard_core::graph::{EdgeClass, NodeKind};
    let dot = |p: [f32; 2], o: [f32; 2]| p[0] * o[0] + p[1] * o[1];
    let mut lanes: Vec<_> = g.lanes.iter().filter(|l| l.centreline.len() >= 2).collect();
    lanes.sort_by_key(|l| l.corridor_id);
    let mut reach: Vec<[f32; 2]> = Vec::new();
    for e in g.edges.iter().filter(|e| matches!(e.class, EdgeClass::Headland | EdgeClass::Turn)) {
        for piece in &e.geometry {
            piece.sample(0.5, &mut reach);
        }
    }
    reach.extend(g.nodes.iter().filter(|n| n.kind == NodeKind::TurnAround).map(|n| [n.pose.x, n.pose.y]));
    let mut out = Vec::new();
    for end in 0..2 {
        let d = g.direction;
        let o = if end == 0 { [-d[0], -d[1]] } else { d };
        let ends: Vec<[f32; 2]> =
            lanes.iter().filter_map(|l| if end == 0 { l.centreline.first() } else { l.centreline.last() }).copied().collect();
        let Some(inner) = ends.iter().map(|&p| dot(p, o)).reduce(f32::min) else { continue };
        let far = reach.iter().map(|&p| dot(p, o)).filter(|&s| s > inner).reduce(f32::max);
        let Some(far) = far else { continue };
        let mut poly = ends.clone();
        poly.extend(ends.iter().rev().map(|&p| {
            let push = far - dot(p, o);
            [p[0] + push * o[0], p[1] + push * o[1]]
        }));
        poly.push(ends[0]);
        out.push(poly);
    }
    out
}

/// A corridor's outline: its centre line offset by `half` on both sides, closed.
fn outline(centre: &[[f32; 2]], half: f32) -> Vec<[f32; 2]> {
    let n = centre.len();
    if n < 2 {
        return Vec::new();
    }
    let normal = |i: usize| {
        let (a, b) = (centre[i.saturating_sub(1)], centre[(i + 1).min(n - 1)]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy).max(1e-6);
        [-dy / l, dx / l]
    };
    let side = |i: usize, s: f32| {
        let m = normal(i);
        [centre[i][0] + s * half * m[0], centre[i][1] + s * half * m[1]]
    };
    let mut poly: Vec<[f32; 2]> = (0..n).map(|i| side(i, 1.0)).collect();
    poly.extend((0..n).rev().map(|i| side(i, -1.0)));
    poly.push(poly[0]);
    poly
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_heights_fill_empty_cells_from_neighbours() {
        let pts = [[0.0, 0.0, 1.0], [10.0, 0.0, 3.0]];
        let g = GroundHeights::new(&pts, -5.0);
        assert!((g.at(0.0, 0.0) - 1.0).abs() < 1e-6);
        assert!((g.at(10.0, 0.0) - 3.0).abs() < 1e-6);
        let mid = g.at(5.0, 0.0);
        assert!((1.0..=3.0).contains(&mid), "{mid}");
        assert!((g.at(-100.0, 0.0) - 1.0).abs() < 1e-6, "off the grid takes the edge cell");
        assert!((GroundHeights::new(&[], -5.0).at(1.0, 1.0) + 5.0).abs() < 1e-6);
    }

    #[test]
    fn an_outline_is_closed_and_as_wide_as_asked() {
        let poly = outline(&[[0.0, 0.0], [10.0, 0.0]], 1.5);
        assert_eq!(poly.len(), 5);
        assert_eq!(poly.first(), poly.last());
        assert!((poly[0][1] - 1.5).abs() < 1e-6 && (poly[2][1] + 1.5).abs() < 1e-6, "{poly:?}");
        assert!(outline(&[[0.0, 0.0]], 1.0).is_empty());
    }
}
