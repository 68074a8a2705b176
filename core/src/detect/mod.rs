//! Tree detection: boxes in the bird's-eye view, how they are scored against
//! ground truth, the classical baseline the learned 3D-ODN detector must
//! beat, and the lift of bird's-eye boxes to 3D trees.
//!
//! Every detector implements [`TreeDetector`]; the pipeline takes any of them
//! and lifts what it finds with [`lift_to_3d`].

pub mod baseline;
pub mod head;
pub mod metrics;
pub mod net;
pub mod odn;
pub mod train;

pub use baseline::{detect_chm_maxima, ChmParams};
pub use metrics::{evaluate, DetectionScores};
pub use net::OdnConfig;
pub use odn::OdnDetector;

use crate::cloud::PointCloud;
use crate::ground::TerrainModel;

/// An axis-aligned box in the bird's-eye view, metres, in the cloud's local frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BevBox {
    /// Smallest x and y.
    pub min: [f32; 2],
    /// Largest x and y.
    pub max: [f32; 2],
}

impl BevBox {
    /// A box of side `diameter` centred on `(x, y)`.
    #[must_use]
    pub fn around(x: f32, y: f32, diameter: f32) -> Self {
        let r = diameter / 2.0;
        Self { min: [x - r, y - r], max: [x + r, y + r] }
    }

    /// Area, square metres (0 for an empty or inverted box).
    #[must_use]
    pub fn area(&self) -> f32 {
        (self.max[0] - self.min[0]).max(0.0) * (self.max[1] - self.min[1]).max(0.0)
    }

    /// Intersection over union with `other`, 0 to 1.
    #[must_use]
    pub fn iou(&self, other: &Self) -> f32 {
        let w = (self.max[0].min(other.max[0]) - self.min[0].max(other.min[0])).max(0.0);
        let h = (self.max[1].min(other.max[1]) - self.min[1].max(other.min[1])).max(0.0);
        let inter = w * h;
        let union = self.area() + other.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }
}

/// A detected tree in the bird's-eye view.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// The crown's box.
    pub bev: BevBox,
    /// Confidence, 0 to 1 (higher first when ranking).
    pub score: f32,
}

/// Why detection failed.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// The local-map encoding refused the map or its parameters.
    #[error(transparent)]
    Bev(#[from] crate::bev::BevError),
    /// The detector's weights could not be used.
    #[error("detector weights: {0}")]
    Weights(String),
    /// The progress callback of [`TreeDetector::detect_with_progress`] asked to stop.
    #[error("stopped on request")]
    Cancelled,
}

/// Anything that finds tree crowns in a map whose ground is known.
pub trait TreeDetector: Sync {
    /// A short name for reports (`"3d-odn"`, `"chm-maxima"`).
    fn name(&self) -> &'static str;
    /// Bird's-eye crown boxes in `cloud`'s local frame, one per tree.
    /// `terrain` is the ground stage's model, for height above ground.
    ///
    /// # Errors
    /// When the map cannot be encoded or the model cannot run.
    fn detect(&self, cloud: &PointCloud, terrain: &TerrainModel) -> Result<Vec<Detection>, DetectError>;
    /// [`TreeDetector::detect`] that says how far it is: `progress(fraction)`,
    /// 0 to 1, never decreasing, as often as the detector can; returning
    /// false stops it with [`DetectError::Cancelled`]. The default reports
    /// nothing until `detect` has finished.
    ///
    /// # Errors
    /// As [`TreeDetector::detect`], and [`DetectError::Cancelled`].
    fn detect_with_progress(
        &self,
        cloud: &PointCloud,
        terrain: &TerrainModel,
        progress: &dyn Fn(f32) -> bool,
    ) -> Result<Vec<Detection>, DetectError> {
        let _ = progress;
        self.detect(cloud, terrain)
    }
}

impl TreeDetector for ChmParams {
    fn name(&self) -> &'static str {
        "chm-maxima"
    }
    fn detect(&self, cloud: &PointCloud, terrain: &TerrainModel) -> Result<Vec<Detection>, DetectError> {
        Ok(detect_chm_maxima(cloud, terrain, self))
    }
}

/// The detector the product ships: 3D-ODN with the weights built into the
/// binary (`core/weights/odn.bin`), what `orchard process` and the service
/// use unless told otherwise. Should those weights fail to load (a build
/// made without them), the canopy-height-model baseline stands in; its
/// [`TreeDetector::name`] says so in every report.
#[must_use]
pub fn default_detector() -> Box<dyn TreeDetector> {
    match OdnDetector::shipped() {
        Ok(d) => Box::new(d),
        Err(_) => Box::new(ChmParams::default()),
    }
}

/// A detected tree in 3D: the product's per-tree record.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tree {
    /// Id, unique within one map version, numbered from 1 in descending score.
    pub id: u32,
    /// Centre of the crown box in x and y; z is the ground under it (the trunk's foot).
    pub centre: [f32; 3],
    /// Smallest corner of the 3D box.
    pub min: [f32; 3],
    /// Largest corner of the 3D box.
    pub max: [f32; 3],
    /// Detector confidence, 0 to 1.
    pub score: f32,
    /// Highest point above the ground under the centre, metres.
    pub height: f32,
    /// Crown diameter: the mean of the box's x and y sides, metres.
    pub crown_diameter: f32,
}

impl Tree {
    /// The bird's-eye footprint.
    #[must_use]
    pub fn bev(&self) -> BevBox {
        BevBox { min: [self.min[0], self.min[1]], max: [self.max[0], self.max[1]] }
    }
}

/// Lifts bird's-eye detections to 3D (3D-ODN's last step): each box's z range
/// runs from the lowest to the highest point inside its footprint. Boxes with
/// no point inside are dropped. Ids follow descending score from 1.
///
/// One pass over the points through a uniform grid of box indices, so the
/// cost is O(points + boxes) for crown-sized boxes.
#[must_use]
pub fn lift_to_3d(cloud: &PointCloud, terrain: &TerrainModel, detections: &[Detection]) -> Vec<Tree> {
    if detections.is_empty() || cloud.is_empty() {
        return Vec::new();
    }
    let mut order: Vec<usize> = (0..detections.len()).collect();
    order.sort_by(|&a, &b| detections[b].score.total_cmp(&detections[a].score));
    // Bucket boxes by a 2 m grid over the union of their extents.
    const CELL: f32 = 2.0;
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for d in detections {
        for k in 0..2 {
            lo[k] = lo[k].min(d.bev.min[k]);
            hi[k] = hi[k].max(d.bev.max[k]);
        }
    }
    if !(lo[0].is_finite() && lo[1].is_finite() && hi[0].is_finite() && hi[1].is_finite()) {
        return Vec::new();
    }
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "finite, clamped grid sizes")]
    let dims = [((hi[0] - lo[0]) / CELL) as usize + 1, ((hi[1] - lo[1]) / CELL) as usize + 1];
    if dims[0].saturating_mul(dims[1]) > 50_000_000 {
        return Vec::new();
    }
    let cell_of = |x: f32, y: f32| -> Option<usize> {
        let (cx, cy) = ((x - lo[0]) / CELL, (y - lo[1]) / CELL);
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked non-negative and in range")]
        (cx >= 0.0 && cy >= 0.0 && (cx as usize) < dims[0] && (cy as usize) < dims[1]).then(|| cy as usize * dims[0] + cx as usize)
    };
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1]];
    for (i, d) in detections.iter().enumerate() {
        let (Some(a), Some(b)) = (cell_of(d.bev.min[0], d.bev.min[1]), cell_of(d.bev.max[0], d.bev.max[1])) else { continue };
        let (ax, ay, bx, by) = (a % dims[0], a / dims[0], b % dims[0], b / dims[0]);
        for cy in ay..=by {
            for cx in ax..=bx {
                #[expect(clippy::cast_possible_truncation, reason = "detections fit u32")]
                buckets[cy * dims[0] + cx].push(i as u32);
            }
        }
    }
    let mut zr = vec![[f32::INFINITY, f32::NEG_INFINITY]; detections.len()];
    let (xs, ys, zs) = (cloud.x(), cloud.y(), cloud.z());
    for p in 0..xs.len() {
        let Some(c) = cell_of(xs[p], ys[p]) else { continue };
        for &i in &buckets[c] {
            let b = &detections[i as usize].bev;
            if xs[p] >= b.min[0] && xs[p] <= b.max[0] && ys[p] >= b.min[1] && ys[p] <= b.max[1] {
                let r = &mut zr[i as usize];
                r[0] = r[0].min(zs[p]);
                r[1] = r[1].max(zs[p]);
            }
        }
    }
    let mut trees = Vec::with_capacity(detections.len());
    for &i in &order {
        let [z0, z1] = zr[i];
        if z0 > z1 {
            continue;
        }
        let b = detections[i].bev;
        let (cx, cy) = ((b.min[0] + b.max[0]) / 2.0, (b.min[1] + b.max[1]) / 2.0);
        let ground = terrain.height_at(cx, cy).unwrap_or(z0);
        #[expect(clippy::cast_possible_truncation, reason = "detections fit u32")]
        let id = trees.len() as u32 + 1;
        trees.push(Tree {
            id,
            centre: [cx, cy, ground],
            min: [b.min[0], b.min[1], z0],
            max: [b.max[0], b.max[1], z1],
            score: detections[i].score,
            height: (z1 - ground).max(0.0),
            crown_diameter: ((b.max[0] - b.min[0]) + (b.max[1] - b.min[1])) / 2.0,
        });
    }
    trees
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_identical_disjoint_and_half_overlapping_boxes() {
        let a = BevBox { min: [0.0, 0.0], max: [2.0, 2.0] };
        assert_eq!(a.iou(&a), 1.0);
        assert_eq!(a.iou(&BevBox { min: [3.0, 3.0], max: [4.0, 4.0] }), 0.0);
        // Shifted by half its width: intersection 2, union 6.
        let b = BevBox { min: [1.0, 0.0], max: [3.0, 2.0] };
        assert!((a.iou(&b) - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(BevBox::around(1.0, 1.0, 2.0), a);
    }

    #[test]
    fn lift_takes_the_z_range_of_points_inside_each_footprint() {
        let cloud = PointCloud::from_columns(
            vec![0.5, 0.6, 0.7, 5.0, 5.1, 9.0],
            vec![0.5, 0.6, 0.7, 5.0, 5.1, 9.0],
            vec![0.1, 2.0, 3.5, 0.3, 1.2, 7.0],
            None,
        )
        .expect("cloud");
        let terrain = TerrainModel::from_grid([0.0, 0.0], 1.0, 11, 11, vec![0.1; 121]).expect("grid");
        let dets = [
            Detection { bev: BevBox { min: [0.0, 0.0], max: [1.0, 1.0] }, score: 0.4 },
            Detection { bev: BevBox { min: [4.5, 4.5], max: [5.5, 5.5] }, score: 0.9 },
            Detection { bev: BevBox { min: [20.0, 20.0], max: [21.0, 21.0] }, score: 0.99 },
        ];
        let trees = lift_to_3d(&cloud, &terrain, &dets);
        assert_eq!(trees.len(), 2, "the empty box is dropped");
        assert_eq!((trees[0].id, trees[0].score), (1, 0.9), "ids follow the score");
        assert_eq!((trees[0].min[2], trees[0].max[2]), (0.3, 1.2));
        assert_eq!((trees[1].min[2], trees[1].max[2]), (0.1, 3.5));
        assert!((trees[1].height - 3.4).abs() < 1e-5 && (trees[1].crown_diameter - 1.0).abs() < 1e-6);
    }
}
