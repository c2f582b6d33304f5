//! `events`: the twin's event vocabulary and its logs. Depends on nothing of the twin's.
//!
//! - [`time`]: [`SimTime`], the twin's clock.
//! - [`Event`]: every state change of a robot's day, serde-serializable, versioned by [`VERSION`].
//! - [`mcap_log`]: the lossless MCAP log of events (JSON with a JSON Schema in the file) and its
//!   reader.

pub mod mcap_log;
pub mod time;

pub use time::SimTime;

use serde::{Deserialize, Serialize};

/// The version of the event vocabulary, written into every log.
pub const VERSION: u32 = 1;

/// What one `integrate` did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntegrateStats {
    pub rays: u64,
    /// Rays dropped because their end point was NaN or infinite.
    pub dropped_nonfinite: u64,
    /// Rays whose end point lay outside the grid: the cells they cross inside are still
    /// observed free, the end point is dropped.
    pub end_outside: u64,
    /// Rays that never cross the grid.
    pub missed: u64,
    pub cells_free: u64,
    pub cells_occupied: u64,
    /// Cells observed for the first time.
    pub cells_new: u64,
    /// Cells whose observed state differs from their previous observation.
    pub cells_changed: u64,
}

/// What happened, when.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    ScheduleMade { time: SimTime, slots: Vec<u32>, e_g: Vec<f64>, chosen: Vec<u32> },
    PlanMade { time: SimTime, goals: Vec<[f64; 2]>, e: Vec<f64>, e_g: f64 },
    SlotStarted { time: SimTime, slot: u32, tour: bool, goals: Vec<[f64; 2]> },
    Undocked { time: SimTime, battery: f64 },
    NavigationStarted { time: SimTime, goal: usize, from: [f64; 2], to: [f64; 2], length: f64, duration_s: f64 },
    NavigationEnded { time: SimTime, goal: usize, success: bool },
    GoalBlocked { time: SimTime, goal: usize, retry: bool },
    SweepTaken { time: SimTime, goal: usize, position: [f64; 2], rays: usize, hits: usize },
    MapUpdated { time: SimTime, stats: IntegrateStats },
    GoalsDropped { time: SimTime, goals: Vec<usize> },
    Docked { time: SimTime, battery: f64 },
}

impl Event {
    pub fn time(&self) -> SimTime {
        match self {
            Event::ScheduleMade { time, .. }
            | Event::PlanMade { time, .. }
            | Event::SlotStarted { time, .. }
            | Event::Undocked { time, .. }
            | Event::NavigationStarted { time, .. }
            | Event::NavigationEnded { time, .. }
            | Event::GoalBlocked { time, .. }
            | Event::SweepTaken { time, .. }
            | Event::MapUpdated { time, .. }
            | Event::GoalsDropped { time, .. }
            | Event::Docked { time, .. } => *time,
        }
    }
}
