//! The heading-aware navigation graph (the paper's visibility graph).
//!
//! # Parameters
//! [`GraphParams`]: the [`VehicleProfile`] (differential drive or Ackermann,
//! width, clearance, turning radius, speeds) and how far Ackermann
//! headland turns may reach across corridors.
//!
//! # Returns
//! A [`NavGraph`]: pose nodes (`x`, `y`, `heading`, REP 103) and directed
//! edges with length, geometry ([`Piece`]s: straight segments, arcs,
//! pivots), speed limit, cost (seconds) and [`EdgeClass`]; plus the row
//! footprints and corridor lanes a route query needs to join and to explain
//! refusals. [`NavGraph::to_geojson`] writes the Nav2 Route Server format.
//!
//! # Algorithm
//! 1. Lanes: corridor `k` runs forward (along the block direction) when `k`
//!    is even and backward when odd, so the two corridors beside every row
//!    run opposite ways and each row has a loop; corridors at least
//!    [`VehicleProfile::two_way_width_m`] wide get both lanes.
//! 2. Access points: every tree gets one node in each corridor beside its
//!    row, at the foot of the perpendicular from the tree to the corridor's
//!    centre line, one per lane, heading along the lane. With the corridor's
//!    two end nodes they are chained in lane order by aisle edges.
//! 3. Headlands, differential drive: a turn-around point beyond each
//!    corridor end, pushed out until the vehicle's pivot circle clears the
//!    row ends and lies on free cells; where that straight line out is
//!    blocked or too short, the nearest such point within 6 m and 90 degrees
//!    either side that a clear segment reaches. Arrival and departure nodes there
//!    (from and to the corridor, and to the neighbouring turn-around points)
//!    are joined by pivot edges: the only place the vehicle turns on the spot.
//!    Headland segments join each turn-around point to the next one along
//!    the headland that a clear segment reaches (skipping corridor ends
//!    without one or a blocked stretch). With `headland_lanes` 2, a
//!    stretch between two turn-around points that lie straight out of
//!    their corridors, where a second point fits beyond each (twice the
//!    pivot radius plus [`HEADLAND_LANE_GAP_M`] across the headland) and
//!    the stretch between those is clear, gets two one-way lanes, the outer
//!    one for the direction that has the outside on its right; the two
//!    points of a corridor end are joined where the outer lane leaves or
//!    arrives, so a robot turns into either lane and back. Other stretches
//!    keep one lane both ways. Robots travelling opposite
//!    ways along a headland then pass each other instead of one waiting
//!    until the other has cleared the whole stretch (what a fleet plan on
//!    a one-lane headland must do).
//! 4. Headlands, Ackermann: a Dubins path of the minimum turning radius from
//!    each corridor's exit to the entries of corridors up to
//!    `ackermann_reach` away at the same end, kept only where it clears the
//!    row ends and stays on free cells (it fits the free headland width).
//!    Along each headland, lanes: a point per corridor on its line out, as
//!    far out as the vehicle stays on free cells (at most 8 m past the run
//!    out of the corridor), and with `headland_lanes` 2 a second point a
//!    lane gap nearer the rows where it fits, the way with the outside on
//!    its right keeping to the outer (right-hand traffic); elsewhere both
//!    ways share the outer point. Consecutive points of a way are joined
//!    by Dubins paths, each exit turns onto each way and each entry is
//!    reached from it within `ackermann_reach` corridors, and every path
//!    runs 0.5 m straight at a lane point. A vehicle then crosses the block
//!    along the headland instead of looping through one aisle after
//!    another (a route from the first row to the last drives at most three
//!    aisles: its own, one to change ends of the block, and the goal's).
//!    A lane end left without a turn (rows ending far apart put the corridor
//!    end close to the block's edge) leaves or joins its lane at an earlier
//!    node, up to 25 m in. If the access points are still not all mutually
//!    reachable (a corner, an obstacle in the headland), turns reaching one
//!    corridor further at a time are added, up to `max(2 * reach, 8)`.
//!    Lane stretches still cut off (a lane running into the block's edge
//!    past its last turn, where the headland is too shallow for the minimum
//!    radius) are bridged: a turn after a longer straight run, to or from
//!    the nearest connected lane node within 30 m, typically round the end
//!    of the row beside into the next corridor.
//!
//! # Notes
//! Nodes and edges have ids unique across both (edges are numbered after
//! the nodes), as the Nav2 Route Server expects. All positions are in the
//! cloud's local frame; [`NavGraph::origin`] maps them to the map frame.

pub mod dubins;
mod build;
mod geojson;

use thiserror::Error;

pub use build::build;
pub(crate) use build::{project as build_project, tangent as build_tangent};

/// Default vehicle width, metres.
pub const DEFAULT_VEHICLE_WIDTH_M: f32 = 1.0;
/// Default vehicle length, metres.
pub const DEFAULT_VEHICLE_LENGTH_M: f32 = 1.2;
/// Default clearance kept to trees and obstacles, metres.
pub const DEFAULT_CLEARANCE_M: f32 = 0.2;
/// Default minimum turning radius of an Ackermann vehicle, metres.
pub const DEFAULT_ACKERMANN_RADIUS_M: f32 = 2.0;
/// Default speed limit in aisles, m/s.
pub const DEFAULT_AISLE_SPEED_MPS: f32 = 1.0;
/// Default speed limit in headlands, m/s.
pub const DEFAULT_HEADLAND_SPEED_MPS: f32 = 1.5;
/// Default speed limit on turns, m/s.
pub const DEFAULT_TURN_SPEED_MPS: f32 = 0.6;
/// Default pivot rate of a differential-drive vehicle, rad/s.
pub const DEFAULT_PIVOT_RATE_RAD_S: f32 = 0.8;
/// Default reach of Ackermann headland turns, corridors.
pub const DEFAULT_ACKERMANN_REACH: u32 = 3;

/// A pose in the local frame: metres, heading in radians CCW from +x (REP 103).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// x, metres.
    pub x: f32,
    /// y, metres.
    pub y: f32,
    /// Heading, radians counter-clockwise from +x.
    pub heading: f32,
}

impl Pose {
    /// A pose.
    #[must_use]
    pub fn new(x: f32, y: f32, heading: f32) -> Self {
        Self { x, y, heading }
    }

    /// Whether every field is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.heading.is_finite()
    }
}

/// How the vehicle steers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleKind {
    /// Turns on the spot, but only at turn-around points in open headland.
    DifferentialDrive,
    /// Car-like: a minimum turning radius, no turning on the spot.
    Ackermann,
}

/// A vehicle profile.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct VehicleProfile {
    /// How it steers. Default: differential drive.
    pub kind: VehicleKind,
    /// Width, metres. Default: [`DEFAULT_VEHICLE_WIDTH_M`].
    pub width_m: f32,
    /// Length, metres. Default: [`DEFAULT_VEHICLE_LENGTH_M`].
    pub length_m: f32,
    /// Clearance kept on each side, metres. Default: [`DEFAULT_CLEARANCE_M`].
    pub clearance_m: f32,
    /// Minimum turning radius (Ackermann), metres. Default: [`DEFAULT_ACKERMANN_RADIUS_M`].
    pub min_turning_radius_m: f32,
    /// Speed limit in aisles, m/s. Default: [`DEFAULT_AISLE_SPEED_MPS`].
    pub aisle_speed_mps: f32,
    /// Speed limit in headlands, m/s. Default: [`DEFAULT_HEADLAND_SPEED_MPS`].
    pub headland_speed_mps: f32,
    /// Speed limit on turns, m/s. Default: [`DEFAULT_TURN_SPEED_MPS`].
    pub turn_speed_mps: f32,
    /// Pivot rate (differential drive), rad/s. Default: [`DEFAULT_PIVOT_RATE_RAD_S`].
    pub pivot_rate_rad_s: f32,
}

impl Default for VehicleProfile {
    fn default() -> Self {
        Self::differential_drive()
    }
}

impl VehicleProfile {
    /// The default differential-drive robot.
    #[must_use]
    pub fn differential_drive() -> Self {
        Self {
            kind: VehicleKind::DifferentialDrive,
            width_m: DEFAULT_VEHICLE_WIDTH_M,
            length_m: DEFAULT_VEHICLE_LENGTH_M,
            clearance_m: DEFAULT_CLEARANCE_M,
            min_turning_radius_m: DEFAULT_ACKERMANN_RADIUS_M,
            aisle_speed_mps: DEFAULT_AISLE_SPEED_MPS,
            headland_speed_mps: DEFAULT_HEADLAND_SPEED_MPS,
            turn_speed_mps: DEFAULT_TURN_SPEED_MPS,
            pivot_rate_rad_s: DEFAULT_PIVOT_RATE_RAD_S,
        }
    }

    /// The default Ackermann vehicle.
    #[must_use]
    pub fn ackermann() -> Self {
        Self { kind: VehicleKind::Ackermann, ..Self::differential_drive() }
    }

    /// Half the width plus the clearance: how far the vehicle's centre line
    /// stays from anything, metres.
    #[must_use]
    pub fn half_width_m(&self) -> f32 {
        0.5 * self.width_m + self.clearance_m
    }

    /// Radius swept when pivoting, plus the clearance, metres.
    #[must_use]
    pub fn pivot_radius_m(&self) -> f32 {
        0.5 * self.width_m.hypot(self.length_m) + self.clearance_m
    }

    /// Free corridor width that allows two lanes (two vehicles pass), metres.
    #[must_use]
    pub fn two_way_width_m(&self) -> f32 {
        2.0 * (self.width_m + 2.0 * self.clearance_m)
    }

    /// Radius used for joins and turns: the Ackermann minimum, or a small
    /// radius for differential drive (which may follow any smooth curve).
    #[must_use]
    pub fn join_radius_m(&self) -> f32 {
        match self.kind {
            VehicleKind::Ackermann => self.min_turning_radius_m,
            VehicleKind::DifferentialDrive => 0.5,
        }
    }

    fn validate(&self) -> Result<(), GraphError> {
        let checks = [
            ("width_m", self.width_m, 0.05),
            ("length_m", self.length_m, 0.05),
            ("min_turning_radius_m", self.min_turning_radius_m, 0.05),
            ("aisle_speed_mps", self.aisle_speed_mps, 0.01),
            ("headland_speed_mps", self.headland_speed_mps, 0.01),
            ("turn_speed_mps", self.turn_speed_mps, 0.01),
            ("pivot_rate_rad_s", self.pivot_rate_rad_s, 0.01),
        ];
        for (name, value, min) in checks {
            if !(value.is_finite() && value >= min) {
                return Err(GraphError::InvalidParameter { name, value: f64::from(value), expected: "a finite positive number" });
            }
        }
        if !(self.clearance_m.is_finite() && self.clearance_m >= 0.0) {
            return Err(GraphError::InvalidParameter { name: "clearance_m", value: f64::from(self.clearance_m), expected: "0 or more metres" });
        }
        Ok(())
    }
}

/// Default lanes along a differential-drive headland, where it has room.
pub const DEFAULT_HEADLAND_LANES: u8 = 2;
/// Gap between the pivot circles of two robots in neighbouring headland
/// lanes, metres: the lanes lie twice the pivot radius plus this apart.
pub const HEADLAND_LANE_GAP_M: f32 = 1.0;

/// Parameters of graph building.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct GraphParams {
    /// The vehicle. Default: [`VehicleProfile::differential_drive`].
    pub vehicle: VehicleProfile,
    /// Ackermann headland turns join corridors up to this many apart (further,
    /// up to `max(2 * reach, 8)`, only where needed to keep every access point
    /// reachable). Default: [`DEFAULT_ACKERMANN_REACH`].
    pub ackermann_reach: u32,
    /// Lanes along each headland, 1 or 2. With 2, a headland deep enough
    /// for a second lane one vehicle pass (twice the pivot radius plus
    /// [`HEADLAND_LANE_GAP_M`]) nearer the rows gets one lane per direction
    /// (right-hand traffic), so robots meet there without one backing off;
    /// where there is no room one lane serves both ways. For differential
    /// drive the lanes join turn-around points; for Ackermann, lane points
    /// that Dubins turns join to every corridor end. Default: [`DEFAULT_HEADLAND_LANES`].
    pub headland_lanes: u8,
}

impl Default for GraphParams {
    fn default() -> Self {
        Self { vehicle: VehicleProfile::default(), ackermann_reach: DEFAULT_ACKERMANN_REACH, headland_lanes: DEFAULT_HEADLAND_LANES }
    }
}

/// Why a graph could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GraphError {
    /// There are no rows to build on.
    #[error("no rows: the graph is built on tree rows")]
    NoRows,
    /// A row names a tree that is not in the tree list.
    #[error("row {row} names tree {tree}, which is not in the tree list")]
    UnknownTree {
        /// Row id.
        row: u32,
        /// Tree id.
        tree: u32,
    },
    /// A parameter is out of range.
    #[error("parameter `{name}` is {value}, expected {expected}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// A tree's access point in a corridor.
    Access,
    /// Where a corridor lane meets the headland.
    CorridorEnd,
    /// A point in open headland: a turn-around point (differential drive
    /// pivots here) or a point of an Ackermann headland lane.
    TurnAround,
}

impl NodeKind {
    /// The name used in exports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Access => "access",
            Self::CorridorEnd => "corridor_end",
            Self::TurnAround => "turn_around",
        }
    }
}

/// Which side of its row a tree's access point lies on, looking along the
/// block's row direction ([`crate::rows::RowMap::direction`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The corridor to the left (corridor `row + 1`).
    Left,
    /// The corridor to the right (corridor `row`).
    Right,
}

/// A pose node.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Node {
    /// Id (unique across nodes and edges).
    pub id: u32,
    /// The pose.
    pub pose: Pose,
    /// What it is.
    pub kind: NodeKind,
    /// The tree it gives access to (access points).
    pub tree_id: Option<u32>,
    /// The tree's row (access points).
    pub row_id: Option<u32>,
    /// The tree's side of its row (access points).
    pub side: Option<Side>,
    /// The corridor it lies in or at the end of.
    pub corridor_id: Option<u32>,
}

/// What an edge is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeClass {
    /// Along a corridor.
    Aisle,
    /// Across a headland, straight.
    Headland,
    /// A turn: a Dubins headland turn, or a pivot.
    Turn,
}

impl EdgeClass {
    /// The name used in exports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Aisle => "aisle",
            Self::Headland => "headland",
            Self::Turn => "turn",
        }
    }
}

/// One piece of an edge's geometry.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Piece {
    /// A straight segment.
    Line {
        /// Start.
        from: [f32; 2],
        /// End.
        to: [f32; 2],
    },
    /// A circular arc: from `start_angle` (radians, the angle of the start
    /// point seen from the centre) through `sweep` (positive CCW, a left turn).
    Arc {
        /// Centre.
        centre: [f32; 2],
        /// Radius, metres.
        radius: f32,
        /// Angle of the start point from the centre.
        start_angle: f32,
        /// Signed swept angle.
        sweep: f32,
    },
    /// Turning on the spot (differential drive, turn-around points only).
    Pivot {
        /// Where.
        at: [f32; 2],
        /// Heading before.
        from_heading: f32,
        /// Heading after.
        to_heading: f32,
    },
}

impl Piece {
    /// Length driven, metres (0 for a pivot).
    #[must_use]
    pub fn length(&self) -> f32 {
        match self {
            Self::Line { from, to } => (to[0] - from[0]).hypot(to[1] - from[1]),
            Self::Arc { radius, sweep, .. } => radius * sweep.abs(),
            Self::Pivot { .. } => 0.0,
        }
    }

    /// The point at distance `s` along the piece (clamped).
    #[must_use]
    pub fn point_at(&self, s: f32) -> [f32; 2] {
        match *self {
            Self::Line { from, to } => {
                let l = self.length();
                let t = if l > 0.0 { (s / l).clamp(0.0, 1.0) } else { 0.0 };
                [from[0] + t * (to[0] - from[0]), from[1] + t * (to[1] - from[1])]
            }
            Self::Arc { centre, radius, start_angle, sweep } => {
                let a = start_angle + sweep.signum() * (s / radius).clamp(0.0, sweep.abs());
                [centre[0] + radius * a.cos(), centre[1] + radius * a.sin()]
            }
            Self::Pivot { at, .. } => at,
        }
    }

    /// The pose at the end, given the heading at the start (needed for
    /// zero-length lines).
    #[must_use]
    pub fn end_pose(&self, heading: f32) -> Pose {
        match *self {
            Self::Line { from, to } => {
                let h = if self.length() > 1e-6 { (to[1] - from[1]).atan2(to[0] - from[0]) } else { heading };
                Pose::new(to[0], to[1], h)
            }
            Self::Arc { sweep, .. } => {
                let p = self.point_at(self.length());
                Pose::new(p[0], p[1], dubins::wrap(heading + sweep))
            }
            Self::Pivot { at, to_heading, .. } => Pose::new(at[0], at[1], to_heading),
        }
    }

    /// Points every `step` metres along the piece, both ends included.
    pub fn sample(&self, step: f32, out: &mut Vec<[f32; 2]>) {
        let l = self.length();
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "short pieces")]
        let n = ((l / step.max(1e-3)).ceil() as usize).max(1);
        #[expect(clippy::cast_precision_loss, reason = "small counts")]
        out.extend((0..=n).map(|k| self.point_at(l * k as f32 / n as f32)));
    }
}

/// A directed edge.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Edge {
    /// Id (unique across nodes and edges: numbered after the nodes).
    pub id: u32,
    /// Index of the start node in [`NavGraph::nodes`].
    pub from: u32,
    /// Index of the end node.
    pub to: u32,
    /// Length driven, metres.
    pub length_m: f32,
    /// Geometry from the start pose to the end pose.
    pub geometry: Vec<Piece>,
    /// Speed limit, m/s.
    pub speed_mps: f32,
    /// Traversal cost, seconds.
    pub cost_s: f32,
    /// Class.
    pub class: EdgeClass,
    /// The row it runs beside or turns around, if any.
    pub row_id: Option<u32>,
    /// The corridor it runs in, if any.
    pub corridor_id: Option<u32>,
}

/// A row's footprint, which routes must never cross.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RowFootprint {
    /// Row id.
    pub id: u32,
    /// Centre line.
    pub polyline: Vec<[f32; 2]>,
    /// Half the crown width: the footprint is the polyline grown by this.
    pub half_width_m: f32,
}

/// A corridor as a route query sees it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Lane {
    /// Corridor id.
    pub corridor_id: u32,
    /// Centre line along the block direction.
    pub centreline: Vec<[f32; 2]>,
    /// Half the free width.
    pub half_width_m: f32,
    /// Whether it may be driven along the block direction.
    pub forward: bool,
    /// Whether it may be driven against it.
    pub backward: bool,
}

/// The navigation graph of one map for one vehicle profile.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NavGraph {
    /// Map-frame position of the local origin (the cloud's origin).
    pub origin: [f64; 3],
    /// The vehicle the graph was built for.
    pub vehicle: VehicleProfile,
    /// Unit vector along the rows.
    pub direction: [f32; 2],
    /// Nodes; a node's index is its id.
    pub nodes: Vec<Node>,
    /// Edges; edge `i` has id `nodes.len() + i`.
    pub edges: Vec<Edge>,
    /// Row footprints.
    pub rows: Vec<RowFootprint>,
    /// Corridor lanes.
    pub lanes: Vec<Lane>,
    /// Local-frame rectangle `[x0, y0, x1, y1]` the graph is valid in.
    pub bounds: [f32; 4],
}

impl NavGraph {
    /// The access node(s) of `tree_id` on `side` (one per lane direction).
    pub fn access_nodes(&self, tree_id: u32, side: Side) -> impl Iterator<Item = &Node> + '_ {
        self.nodes.iter().filter(move |n| n.kind == NodeKind::Access && n.tree_id == Some(tree_id) && n.side == Some(side))
    }

    /// A map-frame pose in this graph's local frame.
    #[must_use]
    #[expect(clippy::cast_possible_truncation, reason = "local coordinates are f32 by design")]
    pub fn to_local(&self, x: f64, y: f64, heading: f64) -> Pose {
        Pose::new((x - self.origin[0]) as f32, (y - self.origin[1]) as f32, heading as f32)
    }

    /// A local pose in the map frame, `[x, y, heading]`.
    #[must_use]
    pub fn to_map(&self, p: Pose) -> [f64; 3] {
        [f64::from(p.x) + self.origin[0], f64::from(p.y) + self.origin[1], f64::from(p.heading)]
    }

    /// The Nav2 Route Server GeoJSON of the graph, in the map frame.
    #[must_use]
    pub fn to_geojson(&self) -> serde_json::Value {
        geojson::to_geojson(self)
    }
}
