//! Bird's-eye-view encoding: the map cut into local maps, each turned into a
//! pseudo-image for the tree detector (3D-ODN's first two steps).
//!
//! # Parameters
//! [`BevParams`]: local-map size and stride (the paper's 10 m and 8 m), grid
//! cells per side (128) and the fewest points a pillar needs.
//!
//! # Returns
//! [`encode_map`] gives every [`Tile`] with its [`BevGrid`]: three channels
//! of `cells x cells` values, row by row (`row * cells + col`, row 0 at the
//! tile's smallest y):
//! 0. point density, `ln(1 + n) / ln(1 + DENSITY_SATURATION)` clipped to 1, so
//!    maps whose densities differ 30-fold stay in one range;
//! 1. mean height above the terrain model, divided by [`HEIGHT_SCALE_M`];
//! 2. the angle between the pillar's principal direction (the eigenvector of
//!    the largest eigenvalue of its points' 3 x 3 covariance) and the z axis,
//!    divided by 90 degrees (0: vertical, like a trunk; 1: horizontal, like
//!    ground or a crown's top).
//!
//! Pillars with fewer than [`BevParams::min_points`] points are empty (all
//! channels 0).
//!
//! # Algorithm
//! 1. Tiles: `S x S` squares from the map's smallest x and y, every `stride`
//!    metres, until the map's extent is covered (the last tile may reach past it).
//! 2. Points are binned once into stride-sized cells (a counting sort of
//!    indices), so a tile reads only the points of the few cells it overlaps.
//! 3. Per tile, one pass over its points accumulates count, sums and sums of
//!    products per pillar; then each pillar's mean height and covariance give
//!    the channels. Tiles run in parallel (rayon, feature `parallel`).
//!
//! # Notes
//! Height above ground comes from the ground stage's [`TerrainModel`]; where
//! it has no value (outside its grid) or none is given, the tile's lowest
//! point stands in for the ground. O(points) per map.

use crate::cloud::PointCloud;
use crate::ground::TerrainModel;

/// Default local-map side, metres (the paper's).
pub const DEFAULT_TILE_SIZE_M: f32 = 10.0;
/// Default stride between local maps, metres: the side minus a canopy diameter.
pub const DEFAULT_TILE_STRIDE_M: f32 = 8.0;
/// Default grid cells per side (the paper's 128).
pub const DEFAULT_GRID_CELLS: usize = 128;
/// Default fewest points for a non-empty pillar: 1, every pillar with a
/// point (its angle channel is then that of a degenerate covariance).
/// Measured against 3 and 8 (README, perception section): on a short
/// training budget 8 loses sparse maps and 1 holds them better than 3; in
/// the shipped recipe 1 took mIoU / F1 below 300 points/m² from 0.864 /
/// 0.903 (with 3) to 0.903 / 0.991, no family losing more than 0.003. The
/// shipped weights are trained with 1.
pub const DEFAULT_MIN_POINTS: u32 = 1;
/// Point count at which the density channel reaches 1.
pub const DENSITY_SATURATION: f32 = 256.0;
/// Height above ground that maps to 1 in the height channel, metres.
pub const HEIGHT_SCALE_M: f32 = 8.0;

/// Parameters of the encoding.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BevParams {
    /// Local-map side, metres. Default: [`DEFAULT_TILE_SIZE_M`].
    pub tile_size_m: f32,
    /// Distance between local maps, metres. Default: [`DEFAULT_TILE_STRIDE_M`].
    pub stride_m: f32,
    /// Grid cells per side. Default: [`DEFAULT_GRID_CELLS`].
    pub cells: usize,
    /// Fewest points for a non-empty pillar. Default: [`DEFAULT_MIN_POINTS`].
    pub min_points: u32,
}

impl Default for BevParams {
    fn default() -> Self {
        Self {
            tile_size_m: DEFAULT_TILE_SIZE_M,
            stride_m: DEFAULT_TILE_STRIDE_M,
            cells: DEFAULT_GRID_CELLS,
            min_points: DEFAULT_MIN_POINTS,
        }
    }
}

/// Why an encoding could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BevError {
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
    /// The map would need more tiles than [`MAX_TILES`].
    #[error("the map needs {tiles} local maps of {size} m every {stride} m, more than the limit of {limit}")]
    TooManyTiles {
        /// Tiles it would need.
        tiles: u64,
        /// Tile side, metres.
        size: f32,
        /// Stride, metres.
        stride: f32,
        /// The limit.
        limit: u64,
    },
}

/// Most tiles one map may need: a 16 km square at the default stride.
pub const MAX_TILES: u64 = 4_000_000;

/// One local map: a square of the map.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tile {
    /// Column and row of the tile among all tiles.
    pub index: [usize; 2],
    /// Smallest x and y it covers, in the cloud's local frame.
    pub origin: [f32; 2],
    /// Side, metres.
    pub size_m: f32,
}

impl Tile {
    /// Whether `(x, y)` lies in the tile (half-open: `[origin, origin + size)`).
    #[must_use]
    pub fn contains(&self, x: f32, y: f32) -> bool {
        x >= self.origin[0] && y >= self.origin[1] && x < self.origin[0] + self.size_m && y < self.origin[1] + self.size_m
    }
}

/// A tile's pseudo-image: three channels of `cells x cells` values.
#[derive(Debug, Clone, PartialEq)]
pub struct BevGrid {
    cells: usize,
    /// Channel-major: `channel * cells * cells + row * cells + col`.
    data: Vec<f32>,
    /// Points per pillar, row by row.
    counts: Vec<u32>,
}

impl BevGrid {
    /// Cells per side.
    #[must_use]
    pub fn cells(&self) -> usize {
        self.cells
    }

    /// All three channels, channel-major (the layout a network takes as `3 x R x R`).
    #[must_use]
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// One channel (0 density, 1 height, 2 angle), row by row.
    ///
    /// # Panics
    /// If `c > 2`.
    #[must_use]
    pub fn channel(&self, c: usize) -> &[f32] {
        let n = self.cells * self.cells;
        &self.data[c * n..(c + 1) * n]
    }

    /// Points in each pillar, row by row.
    #[must_use]
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }
}

fn validate(p: &BevParams) -> Result<(), BevError> {
    let bad = |name, value: f64, expected| Err(BevError::InvalidParameter { name, value, expected });
    if !(p.tile_size_m.is_finite() && p.tile_size_m > 0.0) {
        return bad("tile_size_m", f64::from(p.tile_size_m), "a positive number of metres");
    }
    if !(p.stride_m.is_finite() && p.stride_m > 0.0 && p.stride_m <= p.tile_size_m) {
        return bad("stride_m", f64::from(p.stride_m), "positive and at most the tile size");
    }
    if !(1..=4096).contains(&p.cells) {
        return bad("cells", p.cells as f64, "1 to 4096");
    }
    Ok(())
}

/// The tiles covering `cloud`, in row-major order (y, then x).
///
/// # Errors
/// [`BevError::InvalidParameter`], [`BevError::TooManyTiles`].
pub fn tiles(cloud: &PointCloud, params: &BevParams) -> Result<Vec<Tile>, BevError> {
    validate(params)?;
    let Some(b) = cloud.bounds() else { return Ok(Vec::new()) };
    // Tiles are half-open, so the last one must reach strictly past the extent.
    let count = |extent: f32| -> u64 {
        if extent < params.tile_size_m {
            1
        } else {
            #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "bounded by the check below")]
            let n = ((extent - params.tile_size_m) / params.stride_m).floor() as u64;
            n + 2
        }
    };
    let size = b.size();
    let (nx, ny) = (count(size[0]), count(size[1]));
    if nx.saturating_mul(ny) > MAX_TILES {
        return Err(BevError::TooManyTiles { tiles: nx.saturating_mul(ny), size: params.tile_size_m, stride: params.stride_m, limit: MAX_TILES });
    }
    let (nx, ny) = (nx as usize, ny as usize);
    let mut out = Vec::with_capacity(nx * ny);
    for r in 0..ny {
        for c in 0..nx {
            out.push(Tile {
                index: [c, r],
                origin: [b.min[0] + c as f32 * params.stride_m, b.min[1] + r as f32 * params.stride_m],
                size_m: params.tile_size_m,
            });
        }
    }
    Ok(out)
}

/// Point indices binned into stride-sized cells (counting sort).
struct Bins {
    origin: [f32; 2],
    cell: f32,
    nx: usize,
    ny: usize,
    start: Vec<u32>,
    points: Vec<u32>,
}

impl Bins {
    fn new(cloud: &PointCloud, origin: [f32; 2], cell: f32, nx: usize, ny: usize) -> Self {
        let key = |x: f32, y: f32| {
            #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "clamped to the grid")]
            let (i, j) = ((((x - origin[0]) / cell).max(0.0) as usize).min(nx - 1), (((y - origin[1]) / cell).max(0.0) as usize).min(ny - 1));
            j * nx + i
        };
        let (xs, ys) = (cloud.x(), cloud.y());
        let mut start = vec![0u32; nx * ny + 1];
        for k in 0..cloud.len() {
            start[key(xs[k], ys[k]) + 1] += 1;
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut fill = start.clone();
        let mut points = vec![0u32; cloud.len()];
        for k in 0..cloud.len() {
            let b = key(xs[k], ys[k]);
            points[fill[b] as usize] = u32::try_from(k).unwrap_or(u32::MAX);
            fill[b] += 1;
        }
        Self { origin, cell, nx, ny, start, points }
    }

    /// Indices of the points in the cells overlapping `tile`.
    fn around(&self, tile: &Tile) -> impl Iterator<Item = usize> + '_ {
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "clamped to the grid")]
        let span = |lo: f32, o: f32, n: usize| {
            let a = (((lo - o) / self.cell).max(0.0) as usize).min(n - 1);
            let b = (((lo + tile.size_m - o) / self.cell).max(0.0) as usize).min(n - 1);
            a..=b
        };
        let (xs, ys) = (span(tile.origin[0], self.origin[0], self.nx), span(tile.origin[1], self.origin[1], self.ny));
        ys.flat_map(move |j| {
            let xs = xs.clone();
            xs.flat_map(move |i| {
                let b = j * self.nx + i;
                self.points[self.start[b] as usize..self.start[b + 1] as usize].iter().map(|&k| k as usize)
            })
        })
    }
}

/// Encodes every tile of `cloud`.
///
/// # Errors
/// [`BevError::InvalidParameter`], [`BevError::TooManyTiles`].
pub fn encode_map(cloud: &PointCloud, terrain: Option<&TerrainModel>, params: &BevParams) -> Result<Vec<(Tile, BevGrid)>, BevError> {
    let tiles = tiles(cloud, params)?;
    let Some(b) = cloud.bounds() else { return Ok(Vec::new()) };
    let cell = params.stride_m;
    #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "as many cells as tiles, already bounded")]
    let (nx, ny) = (((b.size()[0] / cell) as usize + 1), ((b.size()[1] / cell) as usize + 1));
    let bins = Bins::new(cloud, [b.min[0], b.min[1]], cell, nx, ny);
    let encode = |t: &Tile| (*t, encode_points(cloud, bins.around(t), terrain, t, params));
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        Ok(tiles.par_iter().map(encode).collect())
    }
    #[cfg(not(feature = "parallel"))]
    Ok(tiles.iter().map(encode).collect())
}

/// Encodes one tile from every point of `cloud` (no binning): for a single
/// local map, or to check [`encode_map`].
///
/// # Errors
/// [`BevError::InvalidParameter`].
pub fn encode_tile(cloud: &PointCloud, terrain: Option<&TerrainModel>, tile: &Tile, params: &BevParams) -> Result<BevGrid, BevError> {
    validate(params)?;
    Ok(encode_points(cloud, 0..cloud.len(), terrain, tile, params))
}

/// Per-pillar sums, relative to the tile's origin.
#[derive(Clone, Copy, Default)]
struct Sums {
    n: u32,
    h: f64,
    s: [f64; 3],
    /// xx, xy, xz, yy, yz, zz.
    ss: [f64; 6],
}

fn encode_points(
    cloud: &PointCloud,
    candidates: impl Iterator<Item = usize>,
    terrain: Option<&TerrainModel>,
    tile: &Tile,
    params: &BevParams,
) -> BevGrid {
    let r = params.cells;
    let pillar = tile.size_m / r as f32;
    let (xs, ys, zs) = (cloud.x(), cloud.y(), cloud.z());
    let inside: Vec<usize> = candidates.filter(|&k| tile.contains(xs[k], ys[k])).collect();
    let floor = inside.iter().map(|&k| zs[k]).fold(f32::INFINITY, f32::min);
    let mut sums = vec![Sums::default(); r * r];
    for &k in &inside {
        let (x, y, z) = (xs[k], ys[k], zs[k]);
        #[expect(clippy::cast_possible_truncation, clippy::cast_sign_loss, reason = "inside the tile, clamped")]
        let (c, row) = ((((x - tile.origin[0]) / pillar) as usize).min(r - 1), (((y - tile.origin[1]) / pillar) as usize).min(r - 1));
        let ground = terrain.and_then(|t| t.height_at(x, y)).unwrap_or(floor);
        let p = [f64::from(x - tile.origin[0]), f64::from(y - tile.origin[1]), f64::from(z - floor)];
        let s = &mut sums[row * r + c];
        s.n += 1;
        s.h += f64::from(z - ground);
        for (sum, v) in s.s.iter_mut().zip(p) {
            *sum += v;
        }
        s.ss[0] += p[0] * p[0];
        s.ss[1] += p[0] * p[1];
        s.ss[2] += p[0] * p[2];
        s.ss[3] += p[1] * p[1];
        s.ss[4] += p[1] * p[2];
        s.ss[5] += p[2] * p[2];
    }
    let n = r * r;
    let mut data = vec![0.0f32; 3 * n];
    let mut counts = vec![0u32; n];
    let density_norm = (1.0 + DENSITY_SATURATION).ln();
    for (i, s) in sums.iter().enumerate() {
        counts[i] = s.n;
        if s.n < params.min_points.max(1) {
            continue;
        }
        let m = f64::from(s.n);
        let mean = s.s.map(|v| v / m);
        let cov = [
            s.ss[0] / m - mean[0] * mean[0],
            s.ss[1] / m - mean[0] * mean[1],
            s.ss[2] / m - mean[0] * mean[2],
            s.ss[3] / m - mean[1] * mean[1],
            s.ss[4] / m - mean[1] * mean[2],
            s.ss[5] / m - mean[2] * mean[2],
        ];
        #[expect(clippy::cast_possible_truncation, clippy::cast_precision_loss, reason = "channels are f32")]
        {
            data[i] = ((1.0 + s.n as f32).ln() / density_norm).min(1.0);
            data[n + i] = (s.h / m) as f32 / HEIGHT_SCALE_M;
            data[2 * n + i] = (principal_angle(cov) / std::f64::consts::FRAC_PI_2) as f32;
        }
    }
    BevGrid { cells: r, data, counts }
}

/// Angle in radians (0 to pi/2) between the eigenvector of the largest
/// eigenvalue of the symmetric 3 x 3 matrix `c` (xx, xy, xz, yy, yz, zz) and
/// the z axis.
///
/// Closed form (trigonometric eigenvalues, eigenvector from cross products of
/// the rows of `c - l I`) rather than a general eigen-solver: this runs once
/// per pillar, 16,384 times per local map, and only one vector is needed.
fn principal_angle(c: [f64; 6]) -> f64 {
    let [a, b, d, e, f, g] = c; // [[a b d] [b e f] [d f g]]
    let p1 = b * b + d * d + f * f;
    let q = (a + e + g) / 3.0;
    let p2 = (a - q).powi(2) + (e - q).powi(2) + (g - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p < 1e-12 {
        // Isotropic (or a single point): no principal direction.
        return 0.0;
    }
    let bm = [[(a - q) / p, b / p, d / p], [b / p, (e - q) / p, f / p], [d / p, f / p, (g - q) / p]];
    let det = bm[0][0] * (bm[1][1] * bm[2][2] - bm[1][2] * bm[2][1]) - bm[0][1] * (bm[1][0] * bm[2][2] - bm[1][2] * bm[2][0])
        + bm[0][2] * (bm[1][0] * bm[2][1] - bm[1][1] * bm[2][0]);
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let rows = [[a - largest, b, d], [b, e - largest, f], [d, f, g - largest]];
    let cross = |u: [f64; 3], v: [f64; 3]| [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    let norm2 = |v: [f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let v = [cross(rows[0], rows[1]), cross(rows[0], rows[2]), cross(rows[1], rows[2])]
        .into_iter()
        .max_by(|x, y| norm2(*x).total_cmp(&norm2(*y)))
        .unwrap_or([0.0, 0.0, 1.0]);
    let len = norm2(v).sqrt();
    if len < 1e-300 {
        return 0.0;
    }
    (v[2].abs() / len).clamp(0.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(points: &[[f32; 3]]) -> PointCloud {
        PointCloud::from_columns(
            points.iter().map(|p| p[0]).collect(),
            points.iter().map(|p| p[1]).collect(),
            points.iter().map(|p| p[2]).collect(),
            None,
        )
        .expect("columns match")
    }

    #[test]
    fn principal_angle_of_known_shapes() {
        // A vertical line: variance only in z.
        assert!(principal_angle([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]) < 1e-9);
        // A line along x: horizontal.
        assert!((principal_angle([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // A line at 30 degrees from z in the xz plane: direction (sin 30, 0, cos 30).
        let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
        let cov = [s * s, 0.0, s * c, 0.0, 0.0, c * c];
        assert!((principal_angle(cov) - 30f64.to_radians()).abs() < 1e-6, "{}", principal_angle(cov).to_degrees());
        // Isotropic: no direction, 0 by convention.
        assert_eq!(principal_angle([1.0, 0.0, 0.0, 1.0, 0.0, 1.0]), 0.0);
    }

    #[test]
    fn tiles_cover_the_map_with_the_stride() {
        let c = cloud(&[[0.0, 0.0, 0.0], [25.0, 9.0, 1.0], [3.0, 10.0, 0.0]]);
        let t = tiles(&c, &BevParams::default()).expect("valid");
        // x: 25 m needs tiles at 0, 8, 16 (16 + 10 > 25); y: exactly 10 m
        // needs 0 and 8, since tiles are half-open.
        assert_eq!(t.len(), 3 * 2);
        assert_eq!(t[5].origin, [16.0, 8.0]);
        for p in c.points() {
            assert!(t.iter().any(|t| t.contains(p[0], p[1])), "{p:?} is in no tile");
        }
    }

    #[test]
    fn a_map_smaller_than_one_tile_gives_one_tile() {
        let c = cloud(&[[1.0, 1.0, 0.0], [2.0, 3.0, 0.5]]);
        assert_eq!(tiles(&c, &BevParams::default()).expect("valid").len(), 1);
        assert!(tiles(&PointCloud::default(), &BevParams::default()).expect("valid").is_empty());
    }

    #[test]
    fn trunk_pillar_is_vertical_and_ground_pillar_flat() {
        let mut pts = Vec::new();
        // Flat ground around (2, 2), a 0.05 m grid.
        for i in 0..20 {
            for j in 0..20 {
                pts.push([1.5 + i as f32 * 0.005, 1.5 + j as f32 * 0.005, 0.0]);
            }
        }
        // A trunk: a vertical line of points at (5, 5), heights 0.2 to 1.2 m.
        for k in 0..50 {
            pts.push([5.0 + (k % 3) as f32 * 0.001, 5.0 + (k % 2) as f32 * 0.001, 0.2 + k as f32 * 0.02]);
        }
        let c = cloud(&pts);
        let p = BevParams::default();
        let tile = Tile { index: [0, 0], origin: [0.0, 0.0], size_m: 10.0 };
        let g = encode_tile(&c, None, &tile, &p).expect("valid");
        let pillar = |x: f32, y: f32| ((y / (10.0 / 128.0)) as usize) * 128 + (x / (10.0 / 128.0)) as usize;
        let trunk = pillar(5.0, 5.0);
        assert_eq!(g.counts()[trunk], 50);
        assert!(g.channel(2)[trunk] < 0.05, "trunk angle {}", g.channel(2)[trunk]);
        assert!((g.channel(1)[trunk] * HEIGHT_SCALE_M - 0.7).abs() < 0.01, "trunk height {}", g.channel(1)[trunk]);
        let ground = pillar(1.52, 1.52);
        assert!(g.counts()[ground] >= 3);
        assert!(g.channel(2)[ground] > 0.95, "ground angle {}", g.channel(2)[ground]);
        assert_eq!(g.channel(1)[ground], 0.0);
        assert!(g.channel(0)[trunk] > g.channel(0)[ground] || g.counts()[ground] >= 50);
        // An empty pillar is all zeros.
        let empty = pillar(8.0, 8.0);
        assert_eq!((g.counts()[empty], g.channel(0)[empty], g.channel(2)[empty]), (0, 0.0, 0.0));
    }

    #[test]
    fn binned_map_encoding_equals_direct_encoding() {
        let mut pts = Vec::new();
        let mut s = 7u64;
        for _ in 0..20_000 {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let x = (s >> 40) as f32 / (1u64 << 24) as f32 * 30.0;
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let y = (s >> 40) as f32 / (1u64 << 24) as f32 * 22.0;
            pts.push([x, y, (x * 0.3).sin() + y * 0.05]);
        }
        let c = cloud(&pts);
        let p = BevParams { cells: 32, ..BevParams::default() };
        let map = encode_map(&c, None, &p).expect("valid");
        assert_eq!(map.len(), 4 * 3);
        for (tile, grid) in &map {
            let direct = encode_tile(&c, None, tile, &p).expect("valid");
            assert_eq!(grid, &direct, "tile {:?}", tile.index);
        }
        let total: u32 = map.iter().map(|(_, g)| g.counts().iter().sum::<u32>()).sum();
        assert!(total as usize >= c.len(), "every point lands in at least one tile");
    }

    #[test]
    fn invalid_parameters_are_named() {
        let c = cloud(&[[0.0, 0.0, 0.0]]);
        for (p, name) in [
            (BevParams { tile_size_m: 0.0, ..BevParams::default() }, "tile_size_m"),
            (BevParams { stride_m: 11.0, ..BevParams::default() }, "stride_m"),
            (BevParams { cells: 0, ..BevParams::default() }, "cells"),
        ] {
            let err = tiles(&c, &p).unwrap_err();
            assert!(matches!(err, BevError::InvalidParameter { name: n, .. } if n == name), "{err}");
        }
    }
}
