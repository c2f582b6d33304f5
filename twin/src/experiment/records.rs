//! What a run measures: every slot's error, every tour, the Table I samples, the maps for
//! scoring, and the end-of-run counts.

use super::metrics;
use crate::kernel::SimTime;
use serde::{Deserialize, Serialize};

/// The model error at one slot: observed cells whose state, predicted (ST) or last observed
/// (SO), differs from the ground truth, over the cells observed so far.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlotError {
    pub time: SimTime,
    pub wrong: u64,
    pub observed: u64,
}

impl SlotError {
    pub fn error(&self) -> f64 {
        self.wrong as f64 / self.observed.max(1) as f64
    }
}

/// One tour: when, what was expected (E_G) and what it brought.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TourRecord {
    pub start: SimTime,
    pub e_g: f64,
    pub sweeps: u32,
    /// The changes observed (the paper's count and its parts; see [`metrics::ChangeCount`]).
    pub changes: metrics::ChangeCount,
    /// Σ −log₂ p(observed state) under the map's prediction just before each sweep (bits).
    pub info_bits: f64,
    /// Of the information the plan expects at its goals, the share from cells never observed.
    pub unknown_share: f64,
    /// Where that information comes from (bits; the referee's census, see [`metrics::census`]).
    pub census: metrics::Census,
}

/// One hour of a Table I location: the predicted presence read the authors' way (their box) and
/// the person's way (its surface cells; see [`metrics::Table1Kind`]), and whether the person was
/// there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table1Sample {
    pub time: SimTime,
    pub predicted: f64,
    pub person: f64,
    pub present: bool,
}

impl Table1Sample {
    /// |the authors' reading − presence|.
    pub fn deviation(&self) -> f64 {
        (self.predicted - f64::from(u8::from(self.present))).abs()
    }

    /// |the person reading − presence|.
    pub fn deviation_person(&self) -> f64 {
        (self.person - f64::from(u8::from(self.present))).abs()
    }
}

/// What a run measures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Every slot: the robot's own map against the visible truth, on the cells it has observed.
    pub errors: Vec<SlotError>,
    pub tours: Vec<TourRecord>,
    /// Per Table I location (in [`Record::table1_columns`]' order), every hour.
    pub table1: Vec<Vec<Table1Sample>>,
    /// The object columns of the Table I locations.
    pub table1_columns: Vec<usize>,
    /// Per Table I location, per day: the sweeps that resolved a cell of its region.
    pub table1_observations: Vec<Vec<u32>>,
    /// Per hour of the run, the office's changes: objects (and the door) changing state (the
    /// referee's, from the activity).
    pub office_changes: Vec<u32>,
    /// Every day's schedule: the allotted slots and their E_G (from the robot's `ScheduleMade`).
    pub schedules: Vec<ScheduleRecord>,
    /// Every plan's goals (from the robot's `PlanMade`).
    pub plans: Vec<PlanRecord>,
}

/// The parts of a [`Record`] that grow with the run (every slot, tour, hour, schedule and plan),
/// as split off at a midnight for the run's records file (`checkpoint::RecordsFile`): a
/// checkpoint keeps the robot's state, not its records.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DayRecords {
    pub errors: Vec<SlotError>,
    pub tours: Vec<TourRecord>,
    pub table1: Vec<Vec<Table1Sample>>,
    pub schedules: Vec<ScheduleRecord>,
    pub plans: Vec<PlanRecord>,
}

impl DayRecords {
    /// `later` after these.
    pub fn extend(&mut self, later: DayRecords) {
        self.errors.extend(later.errors);
        self.tours.extend(later.tours);
        if self.table1.len() < later.table1.len() {
            self.table1.resize(later.table1.len(), Vec::new());
        }
        for (a, b) in self.table1.iter_mut().zip(later.table1) {
            a.extend(b);
        }
        self.schedules.extend(later.schedules);
        self.plans.extend(later.plans);
    }
}

impl Record {
    /// Takes out what grew since the last split (the record keeps its fixed parts: the Table I
    /// columns, the per-day and per-hour counts sized for the whole run).
    pub fn split_off(&mut self) -> DayRecords {
        DayRecords {
            errors: std::mem::take(&mut self.errors),
            tours: std::mem::take(&mut self.tours),
            table1: self.table1.iter_mut().map(std::mem::take).collect(),
            schedules: std::mem::take(&mut self.schedules),
            plans: std::mem::take(&mut self.plans),
        }
    }

    /// Puts `earlier` (split off before) back in front of what the record holds.
    pub fn prepend(&mut self, mut earlier: DayRecords) {
        earlier.extend(self.split_off());
        let DayRecords { errors, tours, table1, schedules, plans } = earlier;
        (self.errors, self.tours, self.table1, self.schedules, self.plans) = (errors, tours, table1, schedules, plans);
    }
}

/// A day's schedule: the slots allotted to the robot and the E_G it expected of each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduleRecord {
    pub time: SimTime,
    pub slots: Vec<u32>,
    pub e_g: Vec<f64>,
}

/// A plan's goals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    pub time: SimTime,
    pub goals: Vec<[f64; 2]>,
}

/// Counts for the summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub tours: u32,
    pub sweeps: u32,
    pub blocked: u32,
    pub failed_goals: u32,
    pub dropped_goals: u32,
    pub driven_m: f64,
    pub cells_observed: usize,
    /// Share of observed cells of the visible truth whose predicted state (p > 0.5) differs from
    /// it at the end.
    pub st_error: f64,
    /// The same for the last observed state.
    pub so_error: f64,
    /// The map's memory at the end (bytes), its cells seen in both states, and the histories
    /// its uniform cells share.
    pub map_bytes: usize,
    pub mixed_cells: usize,
    /// Observed cells whose model has a periodic component at the end.
    pub periodic_cells: usize,
    pub histories: usize,
    /// Distinct scenes the robot voxelized for its ground truth.
    pub scenes_voxelized: u64,
}

/// The record and summary of one strategy's run.
#[derive(Clone, Debug, Serialize)]
pub struct StrategyResult {
    pub strategy: super::Strategy,
    pub record: Record,
    pub summary: Summary,
    /// Every slot's model error on the cells all strategies' maps observed (see
    /// [`super::scorer::Scorer`]).
    pub scores: Vec<metrics::SlotScore>,
    #[serde(skip)]
    pub events: Vec<super::Event>,
    #[serde(skip)]
    pub map: Option<crate::map::Map4D>,
}
