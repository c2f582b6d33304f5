//! The grid's geometry (placement, size, cell addressing, blocks of 8×8×8), and what a sweep is:
//! rays from one origin at one time.

use super::MapError;
use crate::kernel::SimTime;
use serde::{Deserialize, Serialize};

/// Cells per block edge, and per block.
pub const BLOCK: usize = 8;
pub const BLOCK_CELLS: usize = BLOCK * BLOCK * BLOCK;

/// The placement and size of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// World coordinates of the grid's minimum corner, metres.
    pub origin: [f64; 3],
    /// Edge of a cell, metres.
    pub resolution: f64,
    /// Cells along x, y, z.
    pub dims: [u32; 3],
}

impl GridGeometry {
    pub fn new(origin: [f64; 3], resolution: f64, dims: [u32; 3]) -> Result<Self, MapError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::Config {
                key: "map.resolution".into(),
                reason: "must be a positive number of metres".into(),
            });
        }
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(MapError::Config { key: "map.origin".into(), reason: "must be finite".into() });
        }
        if dims.iter().any(|&d| d == 0 || d > 1 << 16) {
            return Err(MapError::Config {
                key: "map.size".into(),
                reason: "each dimension must be 1..=65536 cells".into(),
            });
        }
        if dims.iter().map(|&d| d as u64).product::<u64>() > (1u64 << 32) - 1 {
            return Err(MapError::Config { key: "map.size".into(), reason: "more than 2³² − 1 cells".into() });
        }
        Ok(GridGeometry { origin, resolution, dims })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Linear index `x + nx·(y + ny·z)`.
    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        x as usize + self.dims[0] as usize * (y as usize + self.dims[1] as usize * z as usize)
    }

    /// Cell coordinates of a linear index.
    pub fn coords(&self, i: usize) -> [u32; 3] {
        let nx = self.dims[0] as usize;
        let ny = self.dims[1] as usize;
        [(i % nx) as u32, ((i / nx) % ny) as u32, (i / (nx * ny)) as u32]
    }

    /// The cell containing a world point, if it is in the grid.
    pub fn cell_of(&self, p: [f64; 3]) -> Option<[u32; 3]> {
        let mut c = [0u32; 3];
        for i in 0..3 {
            let v = ((p[i] - self.origin[i]) / self.resolution).floor();
            if !(v >= 0.0 && v < self.dims[i] as f64) {
                return None;
            }
            c[i] = v as u32;
        }
        Some(c)
    }

    /// World coordinates of a cell's centre.
    pub fn center(&self, c: [u32; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| self.origin[i] + (c[i] as f64 + 0.5) * self.resolution)
    }

    /// The world box the grid covers: (min, max).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        (self.origin, [0, 1, 2].map(|i| self.origin[i] + self.dims[i] as f64 * self.resolution))
    }

    /// Whether a point in grid units (cells) lies inside.
    #[inline]
    pub(crate) fn contains_grid(&self, g: [f64; 3]) -> bool {
        (0..3).all(|i| g[i] >= 0.0 && g[i] < self.dims[i] as f64)
    }

    /// Blocks along each axis.
    pub fn blocks(&self) -> [usize; 3] {
        self.dims.map(|d| (d as usize).div_ceil(BLOCK))
    }
}

/// One ray of a sweep: where it ended, and whether it ended on a surface (`hit`) or at the
/// sensor's maximum range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ray {
    pub end: [f32; 3],
    pub hit: bool,
}

/// A depth sweep: all rays share the sensor origin and the time of observation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    pub time: SimTime,
    pub origin: [f64; 3],
    pub rays: Vec<Ray>,
}

/// A sensor's fixed grid of directions, a sweep along which is one code per direction (a range,
/// say): `Map4D::integrate_coded` remembers a sweep's codes and, from an origin swept from
/// before, makes the rays of the directions whose code changed only.
pub trait DirectionGrid {
    /// A name for the grid, its directions and how codes become rays: two grids with one name
    /// give the same ray (the same bits) for the same origin, direction and code.
    fn name(&self) -> u64;
    /// Whether `code` gives a ray at all (a dropped return gives none).
    fn kept(&self, code: u16) -> bool;
    /// The ray along direction `k` from `origin` with `code` (kept).
    fn ray(&self, origin: [f64; 3], k: usize, code: u16) -> Ray;
}

pub use events::IntegrateStats;
