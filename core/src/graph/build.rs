//! Building the graph from rows, corridors and the traversability grid.

use std::collections::{HashMap, HashSet};

use super::{dubins, Edge, EdgeClass, GraphError, GraphParams, HEADLAND_LANE_GAP_M, Lane, NavGraph, Node, NodeKind, Piece, Pose, RowFootprint, Side, VehicleKind, VehicleProfile};
use crate::rows::{polyline_dist, Corridor, RowMap, RowTree};
use crate::semantic::{CellState, Occupancy};

/// Sampling step when checking that geometry clears rows and obstacles, metres.
const CHECK_STEP_M: f32 = 0.2;
/// Step by which turn-around points are pushed outward, metres.
const TP_STEP_M: f32 = 0.25;
/// How far inside a corridor an Ackermann turn may leave or join its lane
/// when none fits at the corridor's end, metres.
const FALLBACK_REACH_M: f32 = 25.0;
/// How many corridors a headland segment between turn-around points may
/// pass, where the corridor ends between have none or the way is blocked.
const TP_SKIP: usize = 4;
/// How far from a corridor end a turn-around point off its straight line
/// out may lie, metres.
const SIDE_SEARCH_M: f32 = 6.0;
/// Ackermann bridges out of cut-off lane stretches: how far the lane node
/// joined may lie, metres; how many of the nearest are tried; the straight
/// runs tried before and after the turn, metres; rounds of repair.
const BRIDGE_RADIUS_M: f32 = 30.0;
const BRIDGE_CANDIDATES: usize = 16;
const BRIDGE_RUNS_M: [f32; 5] = [0.0, 2.0, 4.0, 6.0, 8.0];
const BRIDGE_ROUNDS: usize = 4;
/// Ackermann headland lanes: how far beyond the run out of a corridor its
/// outer lane point may lie at most, where the headland reaches further,
/// metres.
const LANE_DEPTH_CAP_M: f32 = 8.0;
/// Ackermann headland lanes: every path to or from a lane point runs this
/// far straight at the point, so a vehicle passes each point straight
/// (turning before or after it, never through it), metres.
const LANE_RUN_M: f32 = 0.5;

/// Builds the navigation graph (see the module docs).
///
/// # Parameters
/// - `rows`: rows, corridors and headland depths.
/// - `trees`: the trees the rows name (ids and positions, local frame).
/// - `grid`: the traversability grid, or `None` to check geometry only
///   against the rows.
/// - `origin`: the cloud's origin, stored for map-frame exports.
///
/// # Errors
/// [`GraphError::NoRows`], [`GraphError::UnknownTree`], [`GraphError::InvalidParameter`].
pub fn build(rows: &RowMap, trees: &[RowTree], grid: Option<&Occupancy>, origin: [f64; 3], params: &GraphParams) -> Result<NavGraph, GraphError> {
    params.vehicle.validate()?;
    if !(1..=2).contains(&params.headland_lanes) {
        return Err(GraphError::InvalidParameter { name: "headland_lanes", value: f64::from(params.headland_lanes), expected: "1 or 2" });
    }
    if rows.rows.is_empty() {
        return Err(GraphError::NoRows);
    }
    let pos: HashMap<u32, [f32; 2]> = trees.iter().map(|t| (t.id, t.xy)).collect();
    for r in &rows.rows {
        if let Some(&t) = r.tree_ids.iter().find(|t| !pos.contains_key(t)) {
            return Err(GraphError::UnknownTree { row: r.id, tree: t });
        }
    }
    let mut b = Builder::new(rows, grid, origin, params);
    for c in &rows.corridors {
        b.corridor(c, &pos);
    }
    match params.vehicle.kind {
        VehicleKind::DifferentialDrive => b.pivot_headlands(),
        VehicleKind::Ackermann => b.dubins_headlands(),
    }
    Ok(b.finish())
}

/// A headland stretch between the turn-around points of corridors `k` and
/// `j`, and its outer lane's two ends where it has a lane each way.
type Stretch = (usize, usize, Option<([f32; 2], [f32; 2])>);

/// Where a lane meets the headland: its end node and the end's pose outward.
#[derive(Debug, Clone)]
struct LaneEnd {
    node: u32,
    corridor: usize,
    /// 0 at the corridor start, 1 at its end.
    end: usize,
    /// True when the lane leaves the corridor here.
    exit: bool,
    /// The lane's nodes from this end inward.
    inward: Vec<u32>,
}

struct Builder<'a> {
    rows: &'a RowMap,
    grid: Option<&'a Occupancy>,
    vehicle: VehicleProfile,
    reach: u32,
    headland_lanes: u8,
    g: NavGraph,
    lane_ends: Vec<LaneEnd>,
}

impl<'a> Builder<'a> {
    fn new(rows: &'a RowMap, grid: Option<&'a Occupancy>, origin: [f64; 3], params: &GraphParams) -> Self {
        let footprints = rows.rows.iter().map(|r| RowFootprint { id: r.id, polyline: r.polyline.clone(), half_width_m: 0.5 * r.mean_crown_m }).collect();
        let bounds = grid.map_or_else(|| bounds_of(rows), Occupancy::bounds);
        let g = NavGraph { origin, vehicle: params.vehicle, direction: rows.direction, nodes: Vec::new(), edges: Vec::new(), rows: footprints, lanes: Vec::new(), bounds };
        Self { rows, grid, vehicle: params.vehicle, reach: params.ackermann_reach, headland_lanes: params.headland_lanes, g, lane_ends: Vec::new() }
    }

    fn node(&mut self, pose: Pose, kind: NodeKind, corridor: Option<u32>) -> u32 {
        #[expect(clippy::cast_possible_truncation, reason = "graphs are far below 4 billion nodes")]
        let id = self.g.nodes.len() as u32;
        self.g.nodes.push(Node { id, pose, kind, tree_id: None, row_id: None, side: None, corridor_id: corridor });
        id
    }

    fn edge(&mut self, from: u32, to: u32, geometry: Vec<Piece>, class: EdgeClass, row_id: Option<u32>, corridor_id: Option<u32>) {
        let v = &self.vehicle;
        let length_m: f32 = geometry.iter().map(Piece::length).sum();
        let speed_mps = match class {
            EdgeClass::Aisle => v.aisle_speed_mps,
            EdgeClass::Headland => v.headland_speed_mps,
            EdgeClass::Turn => v.turn_speed_mps,
        };
        let pivot: f32 = geometry.iter().filter(|p| matches!(p, Piece::Pivot { .. })).map(|p| dubins::total_turn(std::slice::from_ref(p))).sum();
        // A pivot costs its rotation plus one second to stop and start.
        let cost_s = length_m / speed_mps + if pivot > 0.0 { pivot / v.pivot_rate_rad_s + 1.0 } else { 0.0 };
        self.g.edges.push(Edge { id: 0, from, to, length_m, geometry, speed_mps, cost_s, class, row_id, corridor_id });
    }

    /// Lanes, access points and aisle edges of one corridor.
    fn corridor(&mut self, c: &Corridor, pos: &HashMap<u32, [f32; 2]>) {
        let two_way = c.width_m >= self.vehicle.two_way_width_m() || c.left_row.is_none() || c.right_row.is_none();
        let forward = c.id.is_multiple_of(2) || two_way;
        let backward = !c.id.is_multiple_of(2) || two_way;
        let line = &c.centreline;
        // Access points: (arc position, point, tree, row, side).
        let mut access: Vec<(f32, [f32; 2], u32, u32, Side)> = Vec::new();
        for (row, side) in [(c.right_row, Side::Left), (c.left_row, Side::Right)] {
            let Some(row) = row.and_then(|r| self.rows.rows.get(r as usize)) else { continue };
            for &t in &row.tree_ids {
                let Some(&xy) = pos.get(&t) else { continue };
                let (s, p) = project(line, xy);
                access.push((s, p, t, row.id, side));
            }
        }
        access.sort_by(|a, b| a.0.total_cmp(&b.0));
        let cid = Some(c.id);
        for (dir_forward, enabled) in [(true, forward), (false, backward)] {
            if !enabled {
                continue;
            }
            let mut chain: Vec<u32> = Vec::with_capacity(access.len() + 2);
            let heading_at = |s: f32| {
                let h = tangent(line, s);
                if dir_forward { h } else { dubins::wrap(h + std::f32::consts::PI) }
            };
            let start = line[0];
            let end = line[line.len() - 1];
            let n0 = self.node(Pose::new(start[0], start[1], heading_at(0.0)), NodeKind::CorridorEnd, cid);
            chain.push(n0);
            for &(s, p, t, row, side) in &access {
                let n = self.node(Pose::new(p[0], p[1], heading_at(s)), NodeKind::Access, cid);
                let node = &mut self.g.nodes[n as usize];
                node.tree_id = Some(t);
                node.row_id = Some(row);
                node.side = Some(side);
                chain.push(n);
            }
            let n1 = self.node(Pose::new(end[0], end[1], heading_at(f32::INFINITY)), NodeKind::CorridorEnd, cid);
            chain.push(n1);
            let from_start = chain.clone();
            let from_end: Vec<u32> = chain.iter().rev().copied().collect();
            if !dir_forward {
                chain.reverse();
            }
            for w in chain.windows(2) {
                let (a, b) = (self.g.nodes[w[0] as usize].pose, self.g.nodes[w[1] as usize].pose);
                self.edge(w[0], w[1], vec![Piece::Line { from: [a.x, a.y], to: [b.x, b.y] }], EdgeClass::Aisle, None, cid);
            }
            let corridor = c.id as usize;
            // Forward lanes enter at the start (end 0) and exit at the end (end 1).
            self.lane_ends.push(LaneEnd { node: n0, corridor, end: 0, exit: !dir_forward, inward: from_start });
            self.lane_ends.push(LaneEnd { node: n1, corridor, end: 1, exit: dir_forward, inward: from_end });
        }
        self.g.lanes.push(Lane { corridor_id: c.id, centreline: line.clone(), half_width_m: 0.5 * c.width_m.max(self.vehicle.width_m), forward, backward });
    }

    /// Whether the vehicle's centre may be at `p`: clear of every row
    /// footprint by `margin` and, with a grid, on a free cell.
    ///
    /// Beside a row (its foot of the perpendicular inside the row) the
    /// margin is not asked for: lateral room there is the aisle's, which the
    /// lanes keep to; beyond a row's end it grows with the distance past
    /// the end up to the full margin.
    fn clear(&self, p: [f32; 2], margin: f32) -> bool {
        let rows_clear = self.g.rows.iter().all(|r| {
            let (d, beyond) = row_clearance(p, &r.polyline);
            d >= r.half_width_m + margin.min(beyond)
        });
        rows_clear && self.grid.is_none_or(|g| g.state_at(p[0], p[1]) == CellState::Free)
    }

    fn pieces_clear(&self, pieces: &[Piece], margin: f32) -> bool {
        let mut pts = Vec::new();
        for p in pieces {
            p.sample(CHECK_STEP_M, &mut pts);
        }
        pts.iter().all(|&p| self.clear(p, margin))
    }

    /// Differential drive: turn-around points with pivot edges.
    fn pivot_headlands(&mut self) {
        let n_corr = self.rows.corridors.len();
        let r = self.vehicle.pivot_radius_m();
        let hw = self.vehicle.half_width_m();
        let tp_ok = |c: &Corridor, p: [f32; 2]| {
            let disc_ok = self.grid.is_none_or(|g| g.disc_is_free(p[0], p[1], r));
            // Past both bounding rows' ends by the crown and the pivot circle, so the
            // headland segments between neighbouring turn-around points clear them too.
            let past_ends = [c.right_row, c.left_row].into_iter().flatten().all(|id| {
                let row = &self.g.rows[id as usize];
                row_clearance(p, &row.polyline).1 >= row.half_width_m + r
            });
            disc_ok && past_ends && self.g.rows.iter().all(|row| polyline_dist(p, &row.polyline) >= row.half_width_m + r)
        };
        // Turn-around point per (corridor, end), and its depth where it lies
        // straight out of the corridor end.
        let mut tps: Vec<[Option<[f32; 2]>; 2]> = vec![[None, None]; n_corr];
        let mut depth: Vec<[Option<f32>; 2]> = vec![[None, None]; n_corr];
        for (k, c) in self.rows.corridors.iter().enumerate() {
            for (e, end) in c.ends.iter().enumerate() {
                let (s, co) = end.outward.sin_cos();
                let mut d = 0.0;
                while d + r <= end.headland_depth_m.max(0.0) + 1e-3 {
                    let p = [end.point[0] + co * d, end.point[1] + s * d];
                    if tp_ok(c, p) {
                        tps[k][e] = Some(p);
                        depth[k][e] = Some(d);
                        break;
                    }
                    d += TP_STEP_M;
                }
                if tps[k][e].is_none() {
                    tps[k][e] = self.side_turn_around(end.point, end.outward, &|p| tp_ok(c, p));
                }
            }
        }
        // Headland segments: each turn-around point to the next one along the
        // headland that a clear segment reaches, past a corridor end without
        // one (or a blocked stretch).
        let mut links: [Vec<(usize, usize)>; 2] = [Vec::new(), Vec::new()];
        for (e, links) in links.iter_mut().enumerate() {
            for k in 0..n_corr.saturating_sub(1) {
                let Some(a) = tps[k][e] else { continue };
                let next = (k + 1..n_corr.min(k + 1 + TP_SKIP)).find(|&j| tps[j][e].is_some_and(|b| self.pieces_clear(&[Piece::Line { from: a, to: b }], hw)));
                links.extend(next.map(|j| (k, j)));
            }
        }
        // A second, outer lane along each stretch of headland between two
        // turn-around points that lie straight out of their corridors, where
        // one more point fits a lane further out beyond each and the stretch
        // between those is clear too. Elsewhere one lane serves both ways.
        // The outer point lies along the corridor's outward line, far enough
        // that the lanes are a gap apart across the headland: further where
        // rows meet the headland at a slant, none below 30 degrees.
        let lane_gap = 2.0 * r + HEADLAND_LANE_GAP_M;
        let mut outer: Vec<[Option<[f32; 2]>; 2]> = vec![[None, None]; n_corr];
        if self.headland_lanes >= 2 {
            for (e, links) in links.iter().enumerate() {
                for (k, c) in self.rows.corridors.iter().enumerate() {
                    let (Some(tp), Some(d)) = (tps[k][e], depth[k][e]) else { continue };
                    // The headland's direction here: between the neighbouring points it links to.
                    let prev = links.iter().find(|l| l.1 == k).and_then(|l| tps[l.0][e]).unwrap_or(tp);
                    let next = links.iter().find(|l| l.0 == k).and_then(|l| tps[l.1][e]).unwrap_or(tp);
                    let along = [next[0] - prev[0], next[1] - prev[1]];
                    let len = along[0].hypot(along[1]);
                    let end = &c.ends[e];
                    let (s, co) = end.outward.sin_cos();
                    let sin = if len > 1e-3 { (along[0] * s - along[1] * co).abs() / len } else { 0.0 };
                    if sin < 0.5 {
                        continue;
                    }
                    let dist = lane_gap / sin;
                    let p = [tp[0] + co * dist, tp[1] + s * dist];
                    if d + dist + r <= end.headland_depth_m + 1e-3 && tp_ok(c, p) && self.pieces_clear(&[Piece::Line { from: tp, to: p }], hw) {
                        outer[k][e] = Some(p);
                    }
                }
            }
        }
        let two_lane = |k: usize, j: usize, e: usize| match (outer[k][e], outer[j][e]) {
            (Some(a), Some(b)) => self.pieces_clear(&[Piece::Line { from: a, to: b }], hw).then_some((a, b)),
            _ => None,
        };
        // Per headland end, the stretches between neighbouring turn-around
        // points, each with its outer lane's ends where it has two lanes.
        let stretches: [Vec<Stretch>; 2] = [0, 1].map(|e| links[e].iter().map(|&(k, j)| (k, j, two_lane(k, j, e))).collect());
        // Nodes at each turn-around point, arrivals and departures by heading,
        // keyed by (corridor, end, lane: 0 the inner point, 1 the outer).
        let mut arrivals: HashMap<(usize, usize, usize), Vec<u32>> = HashMap::new();
        let mut departures: HashMap<(usize, usize, usize), Vec<u32>> = HashMap::new();
        let ends = self.lane_ends.clone();
        for le in &ends {
            let Some(tp) = tps[le.corridor][le.end] else { continue };
            let cp = self.g.nodes[le.node as usize].pose;
            let cid = Some(self.rows.corridors[le.corridor].id);
            let line = vec![Piece::Line { from: [cp.x, cp.y], to: tp }];
            if !self.pieces_clear(&line, hw) {
                continue;
            }
            if le.exit {
                let h = heading_of([cp.x, cp.y], tp, cp.heading);
                let n = self.node(Pose::new(tp[0], tp[1], h), NodeKind::TurnAround, cid);
                self.edge(le.node, n, line, EdgeClass::Headland, None, cid);
                arrivals.entry((le.corridor, le.end, 0)).or_default().push(n);
            } else {
                let h = heading_of(tp, [cp.x, cp.y], cp.heading);
                let n = self.node(Pose::new(tp[0], tp[1], h), NodeKind::TurnAround, cid);
                self.edge(n, le.node, vec![Piece::Line { from: tp, to: [cp.x, cp.y] }], EdgeClass::Headland, None, cid);
                departures.entry((le.corridor, le.end, 0)).or_default().push(n);
            }
        }
        // Which way a stretch's outer lane runs: the way that has the outside
        // on its right (right-hand traffic).
        let k_to_j_outer = |k: usize, j: usize, e: usize| {
            let (a, b) = (tps[k][e].expect("linked"), tps[j][e].expect("linked"));
            let h = heading_of(a, b, 0.0);
            let out = self.rows.corridors[k].ends[e].outward;
            h.sin() * out.cos() - h.cos() * out.sin() > 0.0
        };
        // Whether the outer lane leaves from, and arrives at, each outer point
        // (an outer point no two-lane stretch uses gets no nodes).
        let mut lane_leaves = vec![[false; 2]; n_corr];
        let mut lane_arrives = vec![[false; 2]; n_corr];
        for (e, st) in stretches.iter().enumerate() {
            for &(k, j, two) in st {
                if two.is_some() {
                    let (from, to) = if k_to_j_outer(k, j, e) { (k, j) } else { (j, k) };
                    lane_leaves[from][e] = true;
                    lane_arrives[to][e] = true;
                }
            }
        }
        // A turn-around point and the outer one beyond it: out to where the
        // outer lane leaves, in from where it arrives. Driving out and
        // straight back is no turn, so no pivot joins the two ways.
        let mut no_pivot: HashSet<(u32, u32)> = HashSet::new();
        for (k, o) in outer.iter().enumerate() {
            for e in 0..2 {
                let (Some(tp), Some(op)) = (tps[k][e], o[e]) else { continue };
                let cid = Some(self.rows.corridors[k].id);
                let mut pair = [None; 4];
                for (i, (from, to, fl, tl, wanted)) in [(tp, op, 0, 1, lane_leaves[k][e]), (op, tp, 1, 0, lane_arrives[k][e])].into_iter().enumerate() {
                    if !wanted {
                        continue;
                    }
                    let h = heading_of(from, to, 0.0);
                    let dep = self.node(Pose::new(from[0], from[1], h), NodeKind::TurnAround, cid);
                    let arr = self.node(Pose::new(to[0], to[1], h), NodeKind::TurnAround, cid);
                    self.edge(dep, arr, vec![Piece::Line { from, to }], EdgeClass::Headland, None, cid);
                    departures.entry((k, e, fl)).or_default().push(dep);
                    arrivals.entry((k, e, tl)).or_default().push(arr);
                    pair[2 * i] = Some(dep);
                    pair[2 * i + 1] = Some(arr);
                }
                if let [Some(out_dep), Some(out_arr), Some(in_dep), Some(in_arr)] = pair {
                    no_pivot.insert((in_arr, out_dep));
                    no_pivot.insert((out_arr, in_dep));
                }
            }
        }
        // Along the headland: one lane both ways, or on a two-lane stretch
        // the outer lane for the direction that has the outside on its right.
        for (e, st) in stretches.iter().enumerate() {
            for &(k, j, two) in st {
                let (a, b) = (tps[k][e].expect("linked"), tps[j][e].expect("linked"));
                let outer_way = k_to_j_outer(k, j, e);
                for (fk, tk, ab) in [(k, j, true), (j, k, false)] {
                    // Two lanes: this way on the outer lane or on the inner, never both.
                    let use_outer = two.is_some() && ab == outer_way;
                    let (from, to) = match two {
                        Some((oa, ob)) if use_outer => if ab { (oa, ob) } else { (ob, oa) },
                        _ => if ab { (a, b) } else { (b, a) },
                    };
                    let lane = usize::from(use_outer);
                    let seg = vec![Piece::Line { from, to }];
                    if !self.pieces_clear(&seg, hw) {
                        continue;
                    }
                    let h = heading_of(from, to, 0.0);
                    let dep = self.node(Pose::new(from[0], from[1], h), NodeKind::TurnAround, Some(self.rows.corridors[fk].id));
                    let arr = self.node(Pose::new(to[0], to[1], h), NodeKind::TurnAround, Some(self.rows.corridors[tk].id));
                    let row = self.rows.corridors[k].left_row;
                    self.edge(dep, arr, seg, EdgeClass::Headland, row, None);
                    departures.entry((fk, e, lane)).or_default().push(dep);
                    arrivals.entry((tk, e, lane)).or_default().push(arr);
                }
            }
        }
        // Pivots: every arrival to every departure at the same point.
        let mut keys: Vec<_> = arrivals.keys().copied().collect();
        keys.sort_unstable();
        for key in keys {
            let Some(dep) = departures.get(&key) else { continue };
            for &a in &arrivals[&key] {
                for &d in dep {
                    if no_pivot.contains(&(a, d)) {
                        continue;
                    }
                    let (pa, pd) = (self.g.nodes[a as usize].pose, self.g.nodes[d as usize].pose);
                    let piece = Piece::Pivot { at: [pa.x, pa.y], from_heading: pa.heading, to_heading: pd.heading };
                    self.edge(a, d, vec![piece], EdgeClass::Turn, None, self.g.nodes[a as usize].corridor_id);
                }
            }
        }
    }

    /// Differential drive: a turn-around point off the straight line out of
    /// a corridor end, where that line is blocked or too short (an obstacle
    /// at the end, a headland cut diagonally by the block's edge). The
    /// nearest point within [`SIDE_SEARCH_M`] and 90 degrees either side of
    /// outward that passes `ok` and that a straight, clear segment reaches.
    fn side_turn_around(&self, from: [f32; 2], outward: f32, ok: &impl Fn([f32; 2]) -> bool) -> Option<[f32; 2]> {
        let hw = self.vehicle.half_width_m();
        let mut rho = TP_STEP_M;
        while rho <= SIDE_SEARCH_M {
            // Angles nearest outward first, about one step apart along the arc.
            let da = TP_STEP_M / rho;
            #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "a few dozen steps")]
            let n = (std::f32::consts::FRAC_PI_2 / da).floor() as u32;
            for i in 0..=n {
                #[expect(clippy::cast_precision_loss, reason = "a few dozen steps")]
                let a = i as f32 * da;
                for h in [outward + a, outward - a] {
                    let p = [from[0] + rho * h.cos(), from[1] + rho * h.sin()];
                    if ok(p) && self.pieces_clear(&[Piece::Line { from, to: p }], hw) {
                        return Some(p);
                    }
                }
            }
            rho += TP_STEP_M;
        }
        None
    }

    /// How far past a corridor end the vehicle must drive straight before
    /// turning, so its sides clear both bounding rows' ends.
    fn run_out(&self, c: &Corridor, e: usize) -> f32 {
        let end = &c.ends[e];
        let (s, co) = end.outward.sin_cos();
        let margin = self.vehicle.half_width_m();
        let mut d = 0.0;
        while d < end.headland_depth_m {
            let p = [end.point[0] + co * d, end.point[1] + s * d];
            let past = [c.right_row, c.left_row].into_iter().flatten().all(|id| {
                let row = &self.g.rows[id as usize];
                row_clearance(p, &row.polyline).1 >= row.half_width_m + margin
            });
            if past {
                return d;
            }
            d += TP_STEP_M;
        }
        d
    }

    /// Ackermann: Dubins headland turns where they fit, after a straight
    /// run out of the corridor and before a straight run into the next.
    ///
    /// A lane end left without a turn (typically where the rows beside a
    /// corridor end at different places, so the corridor end lies close to
    /// the block's edge) gets turns that leave or join the lane earlier, at
    /// one of its nodes past the shorter row's end, where the open side
    /// leaves room.
    fn dubins_headlands(&mut self) {
        let ends = self.lane_ends.clone();
        let outs: Vec<[f32; 2]> = self.rows.corridors.iter().map(|c| [self.run_out(c, 0), self.run_out(c, 1)]).collect();
        let mut has_out = vec![false; ends.len()];
        let mut has_in = vec![false; ends.len()];
        for e in 0..2 {
            self.ackermann_lanes(&ends, &outs, e, &mut has_out, &mut has_in);
        }
        for (i, x) in ends.iter().enumerate().filter(|(_, l)| l.exit) {
            for (j, y) in ends.iter().enumerate().filter(|(_, l)| !l.exit && l.end == x.end) {
                if x.corridor.abs_diff(y.corridor) > self.reach as usize {
                    continue;
                }
                let (da, db) = (outs[x.corridor][x.end], outs[y.corridor][y.end]);
                if self.dubins_turn(x, x.node, da, y, y.node, db) {
                    has_out[i] = true;
                    has_in[j] = true;
                }
            }
        }
        // Fallback: lane ends without a turn leave or join the lane earlier.
        for (i, x) in ends.iter().enumerate().filter(|(_, l)| l.exit) {
            if has_out[i] {
                continue;
            }
            let near: Vec<u32> = x.inward.iter().skip(1).copied().take_while(|&n| self.dist(n, x.node) <= FALLBACK_REACH_M).collect();
            for src in near {
                let mut found = false;
                for y in ends.iter().filter(|l| !l.exit && l.end == x.end && l.corridor != x.corridor) {
                    if x.corridor.abs_diff(y.corridor) <= self.reach as usize {
                        found |= self.dubins_turn(x, src, 0.0, y, y.node, outs[y.corridor][y.end]);
                    }
                }
                if found {
                    break;
                }
            }
        }
        for (j, y) in ends.iter().enumerate().filter(|(_, l)| !l.exit) {
            if has_in[j] {
                continue;
            }
            let near: Vec<u32> = y.inward.iter().skip(1).copied().take_while(|&n| self.dist(n, y.node) <= FALLBACK_REACH_M).collect();
            for dst in near {
                let mut found = false;
                for x in ends.iter().filter(|l| l.exit && l.end == y.end && l.corridor != y.corridor) {
                    if x.corridor.abs_diff(y.corridor) <= self.reach as usize {
                        found |= self.dubins_turn(x, x.node, outs[x.corridor][x.end], y, dst, 0.0);
                    }
                }
                if found {
                    break;
                }
            }
        }
        // Where the turns within reach leave the block cut in two (an
        // obstacle in the headland, a corner of a rotated block), turns
        // reaching further, one corridor more at a time, until it is whole.
        let max_reach = (2 * self.reach as usize).max(8).min(self.rows.corridors.len());
        for extra in self.reach as usize + 1..=max_reach {
            if self.access_connected() {
                break;
            }
            for x in ends.iter().filter(|l| l.exit) {
                for y in ends.iter().filter(|l| !l.exit && l.end == x.end && l.corridor.abs_diff(x.corridor) == extra) {
                    self.dubins_turn(x, x.node, outs[x.corridor][x.end], y, y.node, outs[y.corridor][y.end]);
                }
            }
        }
        if !self.access_connected() {
            self.bridge_dead_ends(&ends);
        }
    }

    /// Ackermann: lanes along headland end `e` (0 at the corridors' starts),
    /// with turns from every corridor exit onto them and from them into
    /// every corridor entry there, so a vehicle crosses the block along the
    /// headland instead of weaving through aisles.
    ///
    /// A lane has a point per corridor on the corridor's line out: the
    /// outer point as far out as the vehicle's disc stays on free cells
    /// (the headland's far edge, at most [`LANE_DEPTH_CAP_M`] beyond the
    /// run out of the corridor), and with `headland_lanes` 2 an inner one a
    /// lane gap nearer the rows, measured across the headland, where the
    /// vehicle's disc there clears the rows' ends and stays on free cells.
    /// Where a point has both, the way along the headland that has the
    /// outside on its right keeps to the outer lane (right-hand traffic)
    /// and the other to the inner; elsewhere both ways share the outer
    /// point. Consecutive points of a
    /// way are joined by Dubins paths of the minimum radius (skipping up to
    /// [`TP_SKIP`] corridors where one does not clear); each corridor exit
    /// turns onto each way at the nearest of the next `reach` points that a
    /// clear turn reaches, and each entry is reached likewise from the
    /// points before it.
    fn ackermann_lanes(&mut self, ends: &[LaneEnd], outs: &[[f32; 2]], e: usize, has_out: &mut [bool], has_in: &mut [bool]) {
        let n_corr = self.rows.corridors.len();
        let hw = self.vehicle.half_width_m();
        let gap = 2.0 * self.vehicle.pivot_radius_m() + HEADLAND_LANE_GAP_M;
        let free = |b: &Self, p: [f32; 2]| b.clear(p, hw) && b.grid.is_none_or(|g| g.disc_is_free(p[0], p[1], hw));
        // Outer point per corridor, and how far out along its line it lies.
        let mut outer: Vec<Option<([f32; 2], f32)>> = vec![None; n_corr];
        for (k, c) in self.rows.corridors.iter().enumerate() {
            let end = &c.ends[e];
            let (s, co) = end.outward.sin_cos();
            let lo = outs[k][e];
            let mut d = end.headland_depth_m.min(lo + LANE_DEPTH_CAP_M);
            while d >= lo {
                let p = [end.point[0] + co * d, end.point[1] + s * d];
                if free(self, p) {
                    outer[k] = Some((p, d));
                    break;
                }
                d -= TP_STEP_M;
            }
        }
        // The headland's direction at each point (towards higher corridors),
        // from its neighbours' outer points.
        let neighbour = |k: usize, up: bool| beyond(k, up, n_corr, TP_SKIP).into_iter().find(|&j| outer[j].is_some());
        let mut along: Vec<Option<f32>> = vec![None; n_corr];
        for k in 0..n_corr {
            let Some((p, _)) = outer[k] else { continue };
            let a = neighbour(k, false).and_then(|j| outer[j]).map_or(p, |o| o.0);
            let b = neighbour(k, true).and_then(|j| outer[j]).map_or(p, |o| o.0);
            if (b[0] - a[0]).hypot(b[1] - a[1]) > 1e-3 {
                along[k] = Some((b[1] - a[1]).atan2(b[0] - a[0]));
            }
        }
        // Per corridor and way (0 up, 1 down): the lane node there.
        let mut lane: Vec<[Option<u32>; 2]> = vec![[None, None]; n_corr];
        for k in 0..n_corr {
            let (Some((op, d)), Some(h_up)) = (outer[k], along[k]) else { continue };
            let c = &self.rows.corridors[k];
            let out = c.ends[e].outward;
            let (s, co) = out.sin_cos();
            let sin = (h_up - out).sin();
            let inner = (self.headland_lanes >= 2 && sin.abs() >= 0.5)
                .then(|| {
                    let back = gap / sin.abs();
                    let ip = [op[0] - co * back, op[1] - s * back];
                    (d - back >= 0.0 && free(self, ip) && self.pieces_clear(&[Piece::Line { from: ip, to: op }], hw)).then_some(ip)
                })
                .flatten();
            // The way up has the outside on its right when outward lies clockwise of it.
            let up_outer = sin > 0.0;
            let cid = Some(c.id);
            for (w, h, is_outer) in [(0, h_up, up_outer), (1, dubins::wrap(h_up + std::f32::consts::PI), !up_outer)] {
                let p = match inner {
                    Some(ip) if !is_outer => ip,
                    _ => op,
                };
                lane[k][w] = Some(self.node(Pose::new(p[0], p[1], h), NodeKind::TurnAround, cid));
            }
        }
        // Along each way: to the next point of that way a clear path reaches.
        for k in 0..n_corr {
            for (w, up) in [(0, true), (1, false)] {
                let Some(from) = lane[k][w] else { continue };
                for j in beyond(k, up, n_corr, TP_SKIP) {
                    let Some(to) = lane[j][w] else { continue };
                    if let Some(pieces) = self.clear_turn(from, LANE_RUN_M, to, LANE_RUN_M) {
                        let row = self.rows.corridors[k.min(j)].left_row;
                        self.edge(from, to, pieces, EdgeClass::Headland, row, None);
                        break;
                    }
                }
            }
        }
        // Turns from each exit onto each way, and from each way into each entry.
        let reach = self.reach.max(1) as usize;
        for (i, le) in ends.iter().enumerate().filter(|(_, l)| l.end == e) {
            let k = le.corridor;
            let run = outs[k][e];
            for up in [true, false] {
                let w = usize::from(!up);
                // An exit turns onto a way at the points that way runs on to;
                // an entry is reached from the points the way comes from.
                for j in beyond(k, le.exit == up, n_corr, reach) {
                    let Some(node) = lane[j][w] else { continue };
                    let turn = if le.exit { self.clear_turn(le.node, run, node, LANE_RUN_M) } else { self.clear_turn(node, LANE_RUN_M, le.node, run) };
                    if let Some(pieces) = turn {
                        let (from, to) = if le.exit { (le.node, node) } else { (node, le.node) };
                        let row = self.rows.corridors[k.min(j)].left_row;
                        self.edge(from, to, pieces, EdgeClass::Turn, row, None);
                        if le.exit { has_out[i] = true } else { has_in[i] = true }
                        break;
                    }
                }
            }
        }
    }

    /// Whether every access point reaches, and is reached from, the first one.
    fn access_connected(&self) -> bool {
        self.reach_first_access().is_none_or(|(reached, reaching)| {
            self.g.nodes.iter().all(|nd| nd.kind != NodeKind::Access || (reached[nd.id as usize] && reaching[nd.id as usize]))
        })
    }

    /// Per node: whether the first access point reaches it, and whether it
    /// reaches the first access point (`None` without access points).
    fn reach_first_access(&self) -> Option<(Vec<bool>, Vec<bool>)> {
        let n = self.g.nodes.len();
        let first = self.g.nodes.iter().position(|nd| nd.kind == NodeKind::Access)?;
        let mut fwd: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut bwd: Vec<Vec<u32>> = vec![Vec::new(); n];
        for e in &self.g.edges {
            fwd[e.from as usize].push(e.to);
            bwd[e.to as usize].push(e.from);
        }
        let seen = |adj: &[Vec<u32>]| {
            let mut seen = vec![false; n];
            seen[first] = true;
            #[expect(clippy::cast_possible_truncation, reason = "graphs are far below 4 billion nodes")]
            let mut stack = vec![first as u32];
            while let Some(u) = stack.pop() {
                for &v in &adj[u as usize] {
                    if !seen[v as usize] {
                        seen[v as usize] = true;
                        stack.push(v);
                    }
                }
            }
            seen
        };
        Some((seen(&fwd), seen(&bwd)))
    }

    /// Ackermann: lane stretches still cut off after the headland turns.
    ///
    /// Typically a lane running into the block's edge past its last turn,
    /// where the headland there is too shallow for a turn of the minimum
    /// radius. Its outermost nodes get a turn, after a longer straight run
    /// out (or in), to or from the nearest lane node that is connected
    /// (often the next corridor's lane, round the end of the row between).
    fn bridge_dead_ends(&mut self, ends: &[LaneEnd]) {
        for _ in 0..BRIDGE_ROUNDS {
            let Some((reached, reaching)) = self.reach_first_access() else { return };
            let mut added = false;
            for le in ends {
                let good = if le.exit { &reaching } else { &reached };
                let cut: Vec<u32> = le.inward.iter().copied().take_while(|&n| !good[n as usize]).collect();
                added |= cut.iter().any(|&n| self.bridge(n, le.exit, good));
            }
            if !added {
                return;
            }
        }
    }

    /// Adds one turn from lane node `node` (when `exit`; else to it) to (from)
    /// the nearest connected lane node it clears, trying straight runs of
    /// several lengths before and after the Dubins path.
    fn bridge(&mut self, node: u32, exit: bool, good: &[bool]) -> bool {
        let here = self.g.nodes[node as usize].pose;
        let mut others: Vec<(f32, u32)> = self
            .g
            .nodes
            .iter()
            .filter(|nd| matches!(nd.kind, NodeKind::Access | NodeKind::CorridorEnd) && good[nd.id as usize])
            .map(|nd| ((nd.pose.x - here.x).hypot(nd.pose.y - here.y), nd.id))
            .filter(|&(d, _)| d <= BRIDGE_RADIUS_M)
            .collect();
        others.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, other) in others.iter().take(BRIDGE_CANDIDATES) {
            let (from, to) = if exit { (node, other) } else { (other, node) };
            for da in BRIDGE_RUNS_M {
                for db in BRIDGE_RUNS_M {
                    if let Some(pieces) = self.clear_turn(from, da, to, db) {
                        let row = self.g.nodes[node as usize].row_id;
                        self.edge(from, to, pieces, EdgeClass::Turn, row, None);
                        return true;
                    }
                }
            }
        }
        false
    }

    fn dist(&self, a: u32, b: u32) -> f32 {
        let (a, b) = (self.g.nodes[a as usize].pose, self.g.nodes[b as usize].pose);
        (a.x - b.x).hypot(a.y - b.y)
    }

    /// The pieces of a turn from node `from` (driving `da` straight first)
    /// to node `to` (after `db` straight): a Dubins path of the minimum
    /// turning radius between the two runs, if it clears the rows and stays
    /// on free cells.
    fn clear_turn(&self, from: u32, da: f32, to: u32, db: f32) -> Option<Vec<Piece>> {
        let r = self.vehicle.min_turning_radius_m;
        let (a, b) = (self.g.nodes[from as usize].pose, self.g.nodes[to as usize].pose);
        let a2 = Pose::new(a.x + da * a.heading.cos(), a.y + da * a.heading.sin(), a.heading);
        let b2 = Pose::new(b.x - db * b.heading.cos(), b.y - db * b.heading.sin(), b.heading);
        let (turn, _) = dubins::shortest(a2, b2, r)?;
        let mut pieces = Vec::with_capacity(turn.len() + 2);
        if da > 0.0 {
            pieces.push(Piece::Line { from: [a.x, a.y], to: [a2.x, a2.y] });
        }
        pieces.extend(turn);
        if db > 0.0 {
            pieces.push(Piece::Line { from: [b2.x, b2.y], to: [b.x, b.y] });
        }
        self.pieces_clear(&pieces, self.vehicle.half_width_m()).then_some(pieces)
    }

    /// Adds the Dubins turn from node `from` (on `x`'s lane, driving `da`
    /// straight first) to node `to` (on `y`'s lane, after `db` straight) if
    /// it clears the rows and stays on free cells.
    fn dubins_turn(&mut self, x: &LaneEnd, from: u32, da: f32, y: &LaneEnd, to: u32, db: f32) -> bool {
        let Some(pieces) = self.clear_turn(from, da, to, db) else { return false };
        let (lo, hi) = (x.corridor.min(y.corridor), x.corridor.max(y.corridor));
        let row = (lo < hi).then(|| self.rows.corridors[lo].left_row).flatten();
        self.edge(from, to, pieces, EdgeClass::Turn, row, None);
        true
    }

    fn finish(mut self) -> NavGraph {
        #[expect(clippy::cast_possible_truncation, reason = "graphs are far below 4 billion elements")]
        let base = self.g.nodes.len() as u32;
        for (i, e) in self.g.edges.iter_mut().enumerate() {
            #[expect(clippy::cast_possible_truncation, reason = "graphs are far below 4 billion elements")]
            let id = base + i as u32;
            e.id = id;
        }
        self.g
    }
}

/// Up to `span` corridor indices past `k` (below `n`), nearest first:
/// higher ones when `up`, else lower ones.
fn beyond(k: usize, up: bool, n: usize, span: usize) -> Vec<usize> {
    if up { (k + 1..n.min(k + 1 + span)).collect() } else { (k.saturating_sub(span)..k).rev().collect() }
}

/// Distance from `p` to `line`, and how far `p` lies beyond the nearer end
/// along the line's end direction (0 beside the line).
pub(crate) fn row_clearance(p: [f32; 2], line: &[[f32; 2]]) -> (f32, f32) {
    let (s, foot) = project(line, p);
    let d = (p[0] - foot[0]).hypot(p[1] - foot[1]);
    let n = line.len();
    if n < 2 {
        return (d, d);
    }
    let total: f32 = line.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let overshoot = |end: [f32; 2], inner: [f32; 2]| {
        let (dx, dy) = (end[0] - inner[0], end[1] - inner[1]);
        let l = dx.hypot(dy).max(1e-6);
        (((p[0] - end[0]) * dx + (p[1] - end[1]) * dy) / l).max(0.0)
    };
    let beyond = if s <= 1e-3 { overshoot(line[0], line[1]) } else if s >= total - 1e-3 { overshoot(line[n - 1], line[n - 2]) } else { 0.0 };
    (d, beyond)
}

fn heading_of(from: [f32; 2], to: [f32; 2], fallback: f32) -> f32 {
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    if dx.hypot(dy) < 1e-4 { fallback } else { dy.atan2(dx) }
}

/// Arc position of the foot of the perpendicular from `p` on `line`, and the foot.
pub(crate) fn project(line: &[[f32; 2]], p: [f32; 2]) -> (f32, [f32; 2]) {
    let mut best = (f32::INFINITY, 0.0, line[0]);
    let mut s0 = 0.0;
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let ab = [b[0] - a[0], b[1] - a[1]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1];
        let t = if l2 > 0.0 { (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
        let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        let l = l2.sqrt();
        if d < best.0 {
            best = (d, s0 + t * l, q);
        }
        s0 += l;
    }
    (best.1, best.2)
}

/// Heading of `line`'s tangent at arc position `s` (clamped to the line).
pub(crate) fn tangent(line: &[[f32; 2]], s: f32) -> f32 {
    let mut s0 = 0.0;
    let mut last = 0.0;
    for w in line.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let l = dx.hypot(dy);
        if l > 1e-6 {
            last = dy.atan2(dx);
            if s <= s0 + l {
                return last;
            }
        }
        s0 += l;
    }
    last
}

fn bounds_of(rows: &RowMap) -> [f32; 4] {
    let mut b = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
    for c in &rows.corridors {
        for p in c.centreline.iter().chain(c.ends.iter().map(|e| &e.point)) {
            b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
        }
    }
    let m = crate::rows::HEADLAND_PROBE_M.min(10.0);
    [b[0] - m, b[1] - m, b[2] + m, b[3] + m]
}
