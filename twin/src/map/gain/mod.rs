//! Information gain of a sweep: how much a 360° depth sweep from a given position would tell about
//! a map (the ST map predicted for a time, or the SO map of last observations).
//!
//! The sum of I(p) = H(p) − H(0.95) over every cell the sweep would see once, a ray stopping at
//! the first cell predicted occupied (p ≥ a threshold, 0.7 by default).
//!
//! The ray set is precomputed once per grid as a *ray tree*: every cell of the sensor's field of
//! view (the 4 m ball cut to the tilt band) is a node, and its parent is the cell before it on the
//! exact 3D DDA ray from the sensor cell's centre to its centre. Rays sharing their first cells
//! share nodes, every cell appears once (no "seen" bookkeeping), and an occupied cell prunes the
//! whole subtree it hides: the tree is stored in depth-first order with, per node, the index just
//! past its subtree. The sensor position is taken at the centre of the cell that contains it.
//!
//! Each cell's information is held in fixed point (I · 2^31, rounded), so a gain is an exact
//! integer sum: it does not depend on the order of its terms, which lets a kept walk ([`KeptWalk`]) be
//! brought up to date from the cells that changed since (the same bits as a new walk).
//!
//! - [`FieldOfView`] (`fov`): the sensor's field of view, its ray directions.
//! - [`InfoMap`] (`info`): a map's information per cell in fixed point, with the stop bit.
//! - [`RayTree`] (`tree`): the ray tree, its level tree, and the walks that sum a gain.
//! - [`KeptWalk`] and [`Changes`] (`kept`): a walk kept and brought up to date from the cells
//!   that changed since.
//!
//! The straightforward gain the tree is measured against is [`crate::map::baseline::gain_naive`].

mod fov;
mod info;
mod kept;
mod tree;

pub use fov::FieldOfView;
pub use info::InfoMap;
pub use kept::{Changes, KeptWalk, Slots};
pub use tree::RayTree;

#[cfg(test)]
mod tests;
