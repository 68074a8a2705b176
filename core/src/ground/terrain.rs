//! The terrain height model: the settled cloth as a grid.

/// Terrain heights on a regular grid, in the cloud's local frame.
///
/// Node `(i, j)` lies at `(origin_x + i * resolution, origin_y + j * resolution)`;
/// heights are stored row by row (`j * width + i`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TerrainModel {
    origin: [f64; 2],
    resolution: f64,
    width: usize,
    height: usize,
    z: Vec<f32>,
}

impl TerrainModel {
    /// A model from its grid. `z.len()` must be `width * height`.
    pub(crate) fn new(origin: [f64; 2], resolution: f64, width: usize, height: usize, z: Vec<f32>) -> Self {
        debug_assert_eq!(z.len(), width * height);
        Self { origin, resolution, width, height, z }
    }

    /// A model from a grid made elsewhere (a survey's DTM, a flat test
    /// ground): `None` unless `z.len() == width * height`, both are at least
    /// 1 and the resolution is positive and finite.
    #[must_use]
    pub fn from_grid(origin: [f64; 2], resolution: f64, width: usize, height: usize, z: Vec<f32>) -> Option<Self> {
        (width >= 1 && height >= 1 && z.len() == width.checked_mul(height)? && resolution.is_finite() && resolution > 0.0)
            .then(|| Self::new(origin, resolution, width, height, z))
    }

    /// Position of node (0, 0).
    #[must_use]
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Grid spacing, metres.
    #[must_use]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Nodes along x.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Nodes along y.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Heights, row by row.
    #[must_use]
    pub fn heights(&self) -> &[f32] {
        &self.z
    }

    /// Height at node `(i, j)`, if it exists.
    #[must_use]
    pub fn node(&self, i: usize, j: usize) -> Option<f32> {
        (i < self.width && j < self.height).then(|| self.z[j * self.width + i])
    }

    /// Fractional grid coordinates of `(x, y)`, if inside the grid.
    fn cell(&self, x: f32, y: f32) -> Option<(usize, usize, f64, f64)> {
        let gx = (f64::from(x) - self.origin[0]) / self.resolution;
        let gy = (f64::from(y) - self.origin[1]) / self.resolution;
        let max_x = (self.width - 1) as f64;
        let max_y = (self.height - 1) as f64;
        if !(gx >= 0.0 && gy >= 0.0 && gx <= max_x && gy <= max_y) {
            return None;
        }
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "checked to lie on the grid")]
        let (i, j) = ((gx.floor() as usize).min(self.width.saturating_sub(2)), (gy.floor() as usize).min(self.height.saturating_sub(2)));
        Some((i, j, gx - i as f64, gy - j as f64))
    }

    /// Terrain height at `(x, y)`, interpolated bilinearly, or `None` outside the grid.
    #[must_use]
    #[expect(clippy::cast_possible_truncation, reason = "heights are f32")]
    pub fn height_at(&self, x: f32, y: f32) -> Option<f32> {
        let (i, j, fx, fy) = self.cell(x, y)?;
        let at = |di: usize, dj: usize| f64::from(self.node((i + di).min(self.width - 1), (j + dj).min(self.height - 1)).unwrap_or(0.0));
        let v = at(0, 0) * (1.0 - fx) * (1.0 - fy) + at(1, 0) * fx * (1.0 - fy) + at(0, 1) * (1.0 - fx) * fy + at(1, 1) * fx * fy;
        Some(v as f32)
    }

    /// Terrain slope at `(x, y)` in degrees (from the cell's central
    /// differences), or `None` outside the grid.
    #[must_use]
    #[expect(clippy::cast_possible_truncation, reason = "slopes are f32")]
    pub fn slope_deg_at(&self, x: f32, y: f32) -> Option<f32> {
        let (i, j, _, _) = self.cell(x, y)?;
        let at = |i: usize, j: usize| f64::from(self.z[j.min(self.height - 1) * self.width + i.min(self.width - 1)]);
        let (i0, i1) = (i.saturating_sub(1), (i + 1).min(self.width - 1));
        let (j0, j1) = (j.saturating_sub(1), (j + 1).min(self.height - 1));
        let dx = if i1 > i0 { (at(i1, j) - at(i0, j)) / ((i1 - i0) as f64 * self.resolution) } else { 0.0 };
        let dy = if j1 > j0 { (at(i, j1) - at(i, j0)) / ((j1 - j0) as f64 * self.resolution) } else { 0.0 };
        Some(dx.hypot(dy).atan().to_degrees() as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane() -> TerrainModel {
        // z = 0.5 x on a 5 x 4 grid at 1 m from (10, 20).
        let z = (0..4).flat_map(|_| (0..5).map(|i| 0.5 * i as f32)).collect();
        TerrainModel::new([10.0, 20.0], 1.0, 5, 4, z)
    }

    #[test]
    fn interpolates_between_nodes() {
        let t = plane();
        assert_eq!(t.height_at(10.0, 20.0), Some(0.0));
        assert_eq!(t.height_at(11.5, 21.25), Some(0.75));
        assert_eq!(t.height_at(14.0, 23.0), Some(2.0));
    }

    #[test]
    fn outside_the_grid_is_none() {
        let t = plane();
        assert_eq!(t.height_at(9.9, 20.0), None);
        assert_eq!(t.height_at(12.0, 23.1), None);
        assert_eq!(t.height_at(f32::NAN, 21.0), None);
    }

    #[test]
    fn slope_of_a_plane() {
        let s = plane().slope_deg_at(12.0, 21.0).expect("inside");
        assert!((s - 0.5f32.atan().to_degrees()).abs() < 1e-4, "{s}");
    }
}
