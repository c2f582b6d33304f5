//! The 4D map: a 3D occupancy grid whose cells each carry a FreMEn model, so the map predicts
//! occupancy at any time.
//!
//! - [`fremen`]: the per-state spectral model (incremental, exact mean removal).
//! - [`grid`]: the spatio-temporal grid [`Map4D`]: lazy blocks, `integrate`, `predict`, the SO map.
//! - [`geometry`]: the grid's placement and cell addressing, rays and sweeps.
//! - [`raycast`]: the exact 3D DDA that walks a ray through the grid.
//! - [`gain`]: the information a sweep from a position would bring ([`RayTree`]).
//! - [`store`]: saving and loading a whole map.
//! - [`baseline`]: the straightforward implementations the bench and tests measure the map against.

pub mod baseline;
pub mod export;
pub mod fremen;
pub mod gain;
pub mod geometry;
pub mod grid;
pub mod raycast;
pub(crate) mod records;
pub mod store;

pub use gain::{FieldOfView, InfoMap, RayTree};
pub use geometry::{DirectionGrid, GridGeometry, IntegrateStats, Ray, Sweep};
pub use grid::{CellAt, CellReport, CellState, Components, Map4D};

use crate::kernel::SimTime;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Errors of the map, each naming what it is about.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("config key `{key}`: {reason}")]
    Config { key: String, reason: String },
    #[error("sweep at {time}: {reason}")]
    BadSweep { time: SimTime, reason: String },
    #[error("buffer of {got} cells for a grid of {expected}")]
    BufferSize { expected: usize, got: usize },
    #[error("{}: {reason}", path.display())]
    File { path: PathBuf, reason: String },
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
}

/// How a cell's components are chosen (`[map] components`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ComponentChoice {
    /// Only components whose power passes the significance test (the default).
    #[default]
    Significant,
    /// The paper's: the `order` strongest, no test.
    Plain,
}

impl ComponentChoice {
    pub fn name(self) -> &'static str {
        match self {
            ComponentChoice::Significant => "significant",
            ComponentChoice::Plain => "plain",
        }
    }
}

impl std::fmt::Display for ComponentChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The map's configuration (`[map]` in a config file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapConfig {
    /// World coordinates of the grid's minimum corner, metres.
    pub origin: [f64; 3],
    /// Grid size in cells along x, y, z.
    pub size: [u32; 3],
    /// Cell edge, metres.
    pub resolution: f64,
    /// Candidate periods: `day`, `week`, `day+week`, or a list such as `"1d, 1d/2, 8h"`.
    pub periods: fremen::Periods,
    /// FreMEn order n (0 = static model).
    pub order: usize,
    /// How a cell's components are chosen: `significant` (the default: only components whose
    /// amplitude exceeds what the cell's observations give by chance, Schuster's periodogram test
    /// with a Bonferroni correction over the candidates, at level `significance`) or `plain` (the
    /// paper's: the `order` strongest, however weak).
    pub components: ComponentChoice,
    /// The level of the significance test (`components = "significant"`).
    pub significance: f64,
}

impl Default for MapConfig {
    /// The real deployment's size: 16 × 12 × 3 m at 0.1 m.
    fn default() -> Self {
        MapConfig {
            origin: [0.0; 3],
            size: [160, 120, 30],
            resolution: 0.1,
            periods: fremen::Periods::day(),
            order: 2,
            components: ComponentChoice::Significant,
            significance: 0.05,
        }
    }
}

impl MapConfig {
    pub fn geometry(&self) -> Result<GridGeometry, MapError> {
        GridGeometry::new(self.origin, self.resolution, self.size)
    }

    pub fn candidate_periods(&self) -> Vec<fremen::Period> {
        self.periods.periods().to_vec()
    }

    /// The component selection the keys name.
    pub fn selection(&self) -> Result<Components, MapError> {
        match self.components {
            ComponentChoice::Plain => Ok(Components::Plain),
            ComponentChoice::Significant => {
                if !(self.significance > 0.0 && self.significance < 1.0) {
                    return Err(MapError::Config {
                        key: "map.significance".into(),
                        reason: "must be in (0, 1)".into(),
                    });
                }
                Ok(Components::Significant { alpha: self.significance })
            }
        }
    }

    /// An empty map of this configuration (validating every key).
    pub fn build(&self) -> Result<Map4D, MapError> {
        let mut m = Map4D::new(self.geometry()?, self.candidate_periods(), self.order)?;
        m.set_components(self.selection()?)?;
        Ok(m)
    }
}
