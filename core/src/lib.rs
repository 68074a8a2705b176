//! # orchard-core
//!
//! Pure algorithms and domain types for turning a LiDAR map of an orchard into
//! a map robots can work with. Nothing here knows about HTTP, SQL, async
//! runtimes or job ids: functions take point clouds and parameters and return
//! domain values or typed errors.
//!
//! # Layout
//!
//! - [`cloud`]: the [`PointCloud`] type (structure of arrays) and its bounds.
//! - [`io`]: readers for PCD, LAS/LAZ and PLY chosen by content, and writers
//!   for PCD and LAS/LAZ, with errors that name the file and the place.
//! - [`bev`]: local maps and their bird's-eye pseudo-images for the tree detector.
//! - [`detect`]: tree boxes, detection scores (mIoU, AP, F1) and the
//!   canopy-height-model baseline.
//! - [`ground`]: the Cloth Simulation Filter: ground points and a terrain model.
//! - [`synth`]: a LiDAR orchard simulator that scans randomised orchard
//!   scenes and writes ground truth beside the map.
//!
//! - [`rows`], [`semantic`], [`graph`], [`route`]: tree rows, the semantic
//!   map, the heading-aware navigation graph and route queries;
//!   [`pipeline`] runs every stage on one map.
//! - [`fleet`]: conflict-free timed plans for several robots at once.

pub mod bev;
pub mod cloud;
pub mod detect;
pub mod ground;
pub mod io;
pub mod synth;
// Issue 5: semantics, rows, the navigation graph, routes and the whole pipeline.
pub mod graph;
pub mod pipeline;
pub mod route;
pub mod rows;
pub mod semantic;
pub mod fleet;

pub use cloud::{Aabb, PointCloud};
