//! A ROS 2 bag's depth frames or point clouds (read by `events::ros2`) folded into a 4D map:
//! the grid that holds what the bag saw, and each frame as a sweep whose rays end at its points.

use super::ReplayError;
use crate::kernel::SimTime;
use crate::map::{IntegrateStats, Map4D, MapConfig, Ray, Sweep};
use events::ros2::{Bag, Frame};
use std::collections::BTreeMap;

/// The cell size of the grid made around a bag (m).
pub const RESOLUTION: f64 = 0.05;

/// A grid of [`RESOLUTION`] around every point and sensor origin of the bag (at most 4,096
/// cells a side), the other settings the defaults.
pub fn grid_around(bag: &Bag) -> MapConfig {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for f in &bag.frames {
        for p in f.points.iter().chain(std::iter::once(&f.origin)) {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
    }
    let res = RESOLUTION;
    let origin = lo.map(|v| (v / res).floor() * res - res);
    let size = [0, 1, 2].map(|i| (((hi[i] - origin[i]) / res).ceil() as u32 + 2).min(4096));
    MapConfig { origin, size, resolution: res, ..MapConfig::default() }
}

/// One frame, folded in.
pub struct Folded<'a> {
    /// Its place in the bag's frames.
    pub index: usize,
    /// Since the first frame.
    pub time: SimTime,
    pub frame: &'a Frame,
    pub stats: IntegrateStats,
    /// The map's digest after it.
    pub digest: u64,
}

/// What a ROS 2 replay read and built (`replay.json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Ros2Report {
    pub file: String,
    pub target_frame: String,
    pub messages_per_topic: BTreeMap<String, u64>,
    pub sweeps_integrated: usize,
    pub points_used: u64,
    pub points_dropped: u64,
    pub rays_outside_grid: u64,
    pub cells_observed: usize,
    pub cells_occupied: usize,
    pub map: MapConfig,
}

/// Folds every frame of `bag` (read from `file`) into `map` (of the settings `cfg`), in order,
/// each a sweep at its stamp's time since the first frame; `each` is told of every frame folded
/// (for the logs). The last frame's time is returned with the report.
pub fn fold_bag(
    bag: &Bag,
    file: &str,
    cfg: &MapConfig,
    map: &mut Map4D,
    mut each: impl FnMut(Folded<'_>, &Map4D) -> Result<(), ReplayError>,
) -> Result<(Ros2Report, SimTime), ReplayError> {
    let Some(first) = bag.frames.first() else {
        return Err(ReplayError::File { file: file.into(), reason: "no depth frame or point cloud to replay".into() });
    };
    let t0 = first.stamp_ns;
    let (mut used, mut dropped, mut outside) = (0u64, 0u64, 0u64);
    let mut last = SimTime(0);
    for (index, f) in bag.frames.iter().enumerate() {
        let time = SimTime(f.stamp_ns.saturating_sub(t0).max(0) / 1_000_000);
        last = time;
        let rays: Vec<Ray> = f.points.iter().map(|p| Ray { end: p.map(|v| v as f32), hit: true }).collect();
        let stats = map.integrate(&Sweep { time, origin: f.origin, rays }).map_err(|source| ReplayError::Map {
            file: file.into(),
            index,
            topic: f.topic.clone(),
            source,
        })?;
        used += f.points.len() as u64 - stats.dropped_nonfinite - stats.end_outside - stats.missed;
        dropped += f.dropped + stats.dropped_nonfinite;
        outside += stats.end_outside + stats.missed;
        let digest = map.digest();
        each(Folded { index, time, frame: f, stats, digest }, map)?;
    }
    let report = Ros2Report {
        file: file.into(),
        target_frame: bag.target_frame.clone(),
        messages_per_topic: bag.messages_per_topic.clone(),
        sweeps_integrated: bag.frames.len(),
        points_used: used,
        points_dropped: dropped,
        rays_outside_grid: outside,
        cells_observed: map.observed_cells(),
        cells_occupied: map.occupied_cells(last).len(),
        map: cfg.clone(),
    };
    Ok((report, last))
}
