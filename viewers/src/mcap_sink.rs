//! `run.mcap` as an [`EventSink`]: the lossless channels (`events::mcap_log`: each robot's events
//! and sweeps) and, beside them, Foxglove's channels for people: each robot's pose
//! (`foxglove.PoseInFrame`) and frame (`/tf`, `foxglove.FrameTransform`), the events as a text
//! log (`/log`, `foxglove.Log`), each sweep's points (`foxglove.PointCloud`), the map's occupied
//! cells at every digest (`foxglove.VoxelGrid`, static green, periodic red) and the
//! reachability map and the Planner's gain field at every tour (`foxglove.Grid`). Everything is stamped with simulated time.
//!
//! A long run's log stays small enough to keep ([`CLOUD_DAYS`]): every sweep is logged (a replay
//! needs them all), but its point cloud, a picture for people that a replay can redraw from the
//! sweep, is logged for every sweep of the first week only, then for each robot's first sweep of
//! each day.

use crate::foxglove as fg;
use events::mcap_log::McapLog;
use events::sink::{Emitted, EventSink, SinkError};
use events::{Event, SimTime, SweepData};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Turns a logged sweep into the points to draw (metres, frame `map`).
pub type SweepPoints = Box<dyn FnMut(&SweepData) -> Vec<[f32; 3]> + Send>;

#[derive(Clone, Copy, Debug)]
struct Pose {
    heading: f64,
    target: [f64; 2],
}

/// The days from a run's start whose every sweep gets its point cloud; after them, each robot's
/// first sweep of each day does.
pub const CLOUD_DAYS: i64 = 7;

pub struct McapSink<W: Write + Seek> {
    pub log: McapLog<W>,
    /// The dock: x, y (metres), yaw (degrees).
    dock: [f64; 3],
    points: Option<SweepPoints>,
    /// Per robot, the day of its last point cloud.
    cloud_day: BTreeMap<String, i64>,
    poses: BTreeMap<String, Pose>,
    schemas: [String; 6],
}

fn err(e: impl std::fmt::Display) -> SinkError {
    SinkError(e.to_string())
}

impl<W: Write + Seek> McapSink<W> {
    /// Writes to `log`; robots start at `dock`; `points` draws each sweep (none: no clouds).
    pub fn new(log: McapLog<W>, dock: [f64; 3], points: Option<SweepPoints>) -> Self {
        McapSink {
            log,
            dock,
            points,
            cloud_day: BTreeMap::new(),
            poses: BTreeMap::new(),
            schemas: [
                fg::pose_in_frame_schema(),
                fg::frame_transform_schema(),
                fg::log_schema(),
                fg::voxel_grid_schema(),
                fg::grid_schema(),
                fg::point_cloud_schema(),
            ],
        }
    }

    fn pose(&mut self, robot: &str, t: SimTime, x: f64, y: f64, yaw: f64) -> Result<(), SinkError> {
        let msg = fg::pose_in_frame(t.ms(), x, y, yaw);
        self.log
            .write_json(&format!("/{robot}/robot"), "foxglove.PoseInFrame", &self.schemas[0], t, &msg)
            .map_err(err)?;
        let msg = fg::frame_transform(t.ms(), "map", &format!("{robot}/base_link"), x, y, yaw);
        self.log.write_json("/tf", "foxglove.FrameTransform", &self.schemas[1], t, &msg).map_err(err)
    }

    fn event(&mut self, robot: &str, e: &Event) -> Result<(), SinkError> {
        let t = e.time();
        let dock = self.dock;
        let mut p = *self
            .poses
            .entry(robot.to_string())
            .or_insert(Pose { heading: dock[2].to_radians(), target: [dock[0], dock[1]] });
        match e {
            Event::NavigationStarted { from, to, .. } => {
                p.heading = (to[1] - from[1]).atan2(to[0] - from[0]);
                p.target = *to;
                self.pose(robot, t, from[0], from[1], p.heading)?;
            }
            Event::NavigationEnded { success: true, .. } => self.pose(robot, t, p.target[0], p.target[1], p.heading)?,
            Event::Docked { .. } => {
                p = Pose { heading: dock[2].to_radians(), target: [dock[0], dock[1]] };
                self.pose(robot, t, dock[0], dock[1], p.heading)?;
            }
            _ => {}
        }
        self.poses.insert(robot.to_string(), p);
        let warning = matches!(
            e,
            Event::GoalBlocked { .. } | Event::GoalsDropped { .. } | Event::NavigationEnded { success: false, .. }
        );
        let text = serde_json::to_string(e).map_err(err)?;
        let msg = fg::log(t.ms(), robot, &text, warning);
        self.log.write_json("/log", "foxglove.Log", &self.schemas[2], t, &msg).map_err(err)
    }

    /// A point cloud on `/robot/cloud` (for sources whose sweeps are not the twin's own).
    pub fn point_cloud(&mut self, robot: &str, t: SimTime, points: &[[f32; 3]]) -> Result<(), SinkError> {
        let msg = fg::point_cloud(t.ms(), points);
        self.log.write_json(&format!("/{robot}/cloud"), "foxglove.PointCloud", &self.schemas[5], t, &msg).map_err(err)
    }

    /// Ends the file (its summary and index).
    pub fn finish(self) -> Result<(), SinkError> {
        self.log.finish().map_err(err)
    }
}

impl<W: Write + Seek> EventSink for McapSink<W> {
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        match &item {
            Emitted::Event(e) => self.event(robot, e)?,
            Emitted::Sweep { at, data } => {
                let day = at.day();
                let first_today = self.cloud_day.get(robot) != Some(&day);
                if let (Some(points), true) = (&mut self.points, day < CLOUD_DAYS || first_today) {
                    let p = points(data);
                    self.cloud_day.insert(robot.to_string(), day);
                    self.point_cloud(robot, *at, &p)?;
                }
            }
            Emitted::MapCells { time, size, cells } => {
                // Foxglove's native 3D grid (a third of the bytes of the same cells as cubes).
                let msg = fg::voxel_grid(time.ms(), cells, *size);
                self.log
                    .write_json(&format!("/{robot}/map"), "foxglove.VoxelGrid", &self.schemas[3], *time, &msg)
                    .map_err(err)?;
            }
            Emitted::Grid { time, layer, origin, resolution, cols, values } => {
                let msg = fg::grid(time.ms(), *origin, *resolution, *cols as usize, layer, values);
                self.log
                    .write_json(&format!("/{robot}/{layer}"), "foxglove.Grid", &self.schemas[4], *time, &msg)
                    .map_err(err)?;
            }
            // For Rerun; Foxglove has the map at every digest.
            Emitted::Predicted { .. } => {}
        }
        // The lossless channels (events and sweeps).
        self.log.emit(robot, item)
    }
}
