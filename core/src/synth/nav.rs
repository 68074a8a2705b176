//! The navigation map a scene's ground truth gives: its true trees and free
//! space through the same row finder and graph builder the pipeline uses.
//! Tests and benchmarks of rows, routes and fleets start from it, so their
//! graphs do not depend on the detector.

use thiserror::Error;

use super::scene::Scene;
use super::truth::TraversableGrid;
use crate::fleet::{FleetRequest, RobotSpec};
use crate::graph::{self, GraphError, GraphParams, NavGraph, NodeKind, Pose};
use crate::route::{Goal, Router};
use crate::rows::{find_rows, RowError, RowMap, RowParams, RowTree};
use crate::semantic::{CellState, Occupancy, SemanticError};

/// A scene's true navigation map.
#[derive(Debug, Clone)]
pub struct TruthNav {
    /// The traversable grid as an occupancy map (free or occupied, no unknown).
    pub grid: Occupancy,
    /// The true trees as the row finder takes them.
    pub trees: Vec<RowTree>,
    /// Rows found on the true trees.
    pub rows: RowMap,
    /// The graph built on them.
    pub graph: NavGraph,
}

/// Why a scene's navigation map could not be built.
#[derive(Debug, Error)]
pub enum TruthNavError {
    /// The traversable grid is not a valid occupancy map.
    #[error("the scene's traversable grid: {0}")]
    Grid(#[from] SemanticError),
    /// No rows in the true trees.
    #[error("rows of the scene's true trees: {0}")]
    Rows(#[from] RowError),
    /// The graph builder refused.
    #[error("graph of the scene: {0}")]
    Graph(#[from] GraphError),
}

impl TraversableGrid {
    /// As an occupancy map: traversable cells free, the rest occupied.
    ///
    /// # Errors
    /// [`SemanticError`] if the grid's placement is not valid.
    pub fn occupancy(&self) -> Result<Occupancy, SemanticError> {
        let g = &self.grid;
        let cells = self.cells.iter().flat_map(|r| r.bytes().map(|b| if b == b'1' { CellState::Free } else { CellState::Occupied })).collect();
        Occupancy::from_cells(g.origin, g.cell_m, g.cols, g.rows, cells, Vec::new())
    }
}

impl Scene {
    /// The true trees, as the row finder takes them.
    #[must_use]
    pub fn row_trees(&self) -> Vec<RowTree> {
        self.trees.iter().map(|t| RowTree { id: t.id, xy: t.trunk, crown_diameter_m: t.crown_diameter_m }).collect()
    }

    /// Rows and graph of the true trees on the traversable grid at `cell_m`.
    ///
    /// # Errors
    /// [`TruthNavError`] when the rows or the graph cannot be built (a scene
    /// without rows, invalid vehicle parameters).
    pub fn truth_nav(&self, cell_m: f32, rows: &RowParams, params: &GraphParams) -> Result<TruthNav, TruthNavError> {
        let grid = self.traversable(cell_m).occupancy()?;
        let trees = self.row_trees();
        let rows = find_rows(&trees, Some(&grid), rows)?;
        let graph = graph::build(&rows, &trees, Some(&grid), [0.0; 3], params)?;
        Ok(TruthNav { grid, trees, rows, graph })
    }
}

/// `n` robots for a fleet plan on `router`'s graph: each starts 0.3 m
/// behind a random access point, facing its aisle's way, and is sent to a
/// random tree; starts are more than `spacing_m` apart, and so are goals.
/// The instance of the fleet benchmark and tests. On a graph too small for
/// `n` it returns fewer robots, giving up after `1000 n` draws.
#[must_use]
pub fn random_fleet(router: &Router, spacing_m: f32, n: usize, seed: u64) -> FleetRequest {
    use rand::{RngExt as _, SeedableRng as _};
    let access: Vec<_> = router.graph().nodes.iter().filter(|nd| nd.kind == NodeKind::Access).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut starts, mut goals): (Vec<Pose>, Vec<Pose>) = (Vec::new(), Vec::new());
    let mut robots = Vec::new();
    if access.is_empty() {
        return FleetRequest { robots, moving: Vec::new() };
    }
    for _ in 0..n.saturating_mul(1000) {
        if robots.len() == n {
            break;
        }
        let a = access[rng.random_range(0..access.len())];
        let b = access[rng.random_range(0..access.len())];
        let s = Pose::new(a.pose.x - 0.3 * a.pose.heading.cos(), a.pose.y - 0.3 * a.pose.heading.sin(), a.pose.heading);
        let far = |v: &[Pose], p: Pose| v.iter().all(|q| (q.x - p.x).hypot(q.y - p.y) > spacing_m);
        let (Some(tree_id), Some(side)) = (b.tree_id, b.side) else { continue };
        if !far(&starts, s) || !far(&goals, b.pose) {
            continue;
        }
        starts.push(s);
        goals.push(b.pose);
        robots.push(RobotSpec { id: format!("robot-{}", robots.len()), start: s, goals: vec![Goal::Tree { tree_id, side }], speed_mps: None, earliest_start_s: 0.0, dwell_s: 0.0 });
    }
    FleetRequest { robots, moving: Vec::new() }
}
