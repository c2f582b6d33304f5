//! A robot's whole state at a moment, for a run's checkpoint: everything `Run` (its robot, its
//! referee, its kernel) carries from one step to the next (its map with its layout, its
//! reachability map, its random streams, its event queue, its records so far, the cache of the
//! truth), as compact exact bytes (postcard: floats as their bits; the arrays over the grid as
//! their little-endian bytes, `crate::plain`). What a run can rebuild from its config (the ray
//! tree, the sensor's directions, the Table I locations) is rebuilt, not kept.

use super::{Run, Sensed, Step};
use crate::experiment::metrics::{Bookkeeping, TourSnapshot, TruthCache};
use crate::experiment::records::{Record, Summary, TourRecord};
use crate::explore::{Executioner, ReachabilityMap, Scheduler, Visibility};
use crate::kernel::{EventQueue, SimTime, Stream};
use crate::map::grid::Forecast;
use crate::map::{CellState, InfoMap, Map4D};
use crate::robot::Battery;
use serde::{Deserialize, Serialize};

/// The fields in the order both structs below give them (postcard is positional).
#[derive(Serialize)]
struct Out<'a> {
    scheduler: &'a Scheduler,
    exec: &'a Executioner,
    record: &'a Record,
    tour: &'a Option<TourRecord>,
    snapshot: &'a Option<TourSnapshot>,
    truth: &'a TruthCache,
    book: &'a Bookkeeping,
    slot: u32,
    #[serde(with = "crate::plain")]
    states: &'a [CellState],
    map: &'a Map4D,
    /// As JSON: the event vocabulary is internally tagged, which postcard does not read.
    events: String,
    queue: &'a EventQueue<Step>,
    battery: &'a Battery,
    pos: [f64; 2],
    reach: &'a ReachabilityMap,
    #[serde(with = "crate::plain")]
    pred: &'a [f32],
    info: &'a InfoMap,
    sensor_rng: &'a Stream,
    pending_sweep: &'a Option<Sensed>,
    #[serde(with = "crate::plain")]
    world_states: &'a [u8],
    door_open: Option<bool>,
    summary: &'a Summary,
    emitted: u64,
    next_slot: u32,
    vis: &'a Visibility,
    last_time: SimTime,
    last_docked: Option<SimTime>,
}

#[derive(Deserialize)]
struct In {
    scheduler: Scheduler,
    exec: Executioner,
    record: Record,
    tour: Option<TourRecord>,
    snapshot: Option<TourSnapshot>,
    truth: TruthCache,
    book: Bookkeeping,
    slot: u32,
    #[serde(with = "crate::plain")]
    states: Vec<CellState>,
    map: Map4D,
    events: String,
    queue: EventQueue<Step>,
    battery: Battery,
    pos: [f64; 2],
    reach: ReachabilityMap,
    #[serde(with = "crate::plain")]
    pred: Vec<f32>,
    info: InfoMap,
    sensor_rng: Stream,
    pending_sweep: Option<Sensed>,
    #[serde(with = "crate::plain")]
    world_states: Vec<u8>,
    door_open: Option<bool>,
    summary: Summary,
    emitted: u64,
    next_slot: u32,
    vis: Visibility,
    last_time: SimTime,
    last_docked: Option<SimTime>,
}

impl Run<'_> {
    /// The robot's state now (its own, the referee's, the kernel's), as bytes.
    ///
    /// Written into `out` (cleared first): a vector with room for it is never copied as it grows
    /// (a year's state is some 40 MB).
    pub fn save_state_into(&mut self, mut out: Vec<u8>) -> Vec<u8> {
        out.clear();
        self.with_state(|state| postcard::to_extend(state, out)).expect("a run's state serializes")
    }

    /// [`Run::save_state_into`]'s bytes written to `w` as they are made.
    pub fn save_state_to(&mut self, w: &mut crate::experiment::spill::SpillWriter) -> postcard::Result<()> {
        self.with_state(|state| postcard::serialize_with_flavor(state, crate::experiment::spill::SpillFlavor(w)))
    }

    /// `f` of the state now.
    fn with_state<R>(&mut self, f: impl FnOnce(&Out<'_>) -> R) -> R {
        // The census of the tour in progress is part of its record.
        self.referee.settle_census();
        let (robot, referee, tel) = (&self.robot, &self.referee, &self.tel);
        let state = Out {
            scheduler: &robot.scheduler,
            exec: &robot.exec,
            record: &referee.record,
            tour: &referee.tour,
            snapshot: &referee.snapshot,
            truth: &referee.truth,
            book: &referee.book,
            slot: self.slot,
            states: &referee.states,
            map: &robot.map,
            events: serde_json::to_string(&tel.events).expect("events serialize"),
            queue: &self.queue,
            battery: &robot.battery,
            pos: robot.pos,
            reach: &robot.reach,
            pred: robot.pred.values(),
            info: &robot.info,
            sensor_rng: &robot.eye.noise,
            pending_sweep: &self.pending_sweep,
            world_states: &tel.world_states,
            door_open: tel.door_open,
            summary: &referee.summary,
            emitted: tel.emitted,
            next_slot: self.next_slot,
            vis: &robot.vis,
            last_time: tel.last_time,
            last_docked: tel.last_docked,
        };
        f(&state)
    }

    /// Puts back the state `bytes` (from [`Run::save_state_into`] of a robot of the same config and
    /// strategy); the run then goes on from there with [`Run::resume_with`].
    pub fn restore_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let s: In = postcard::from_bytes(bytes).map_err(StateError::Read)?;
        if s.map.geometry() != self.robot.map.geometry() {
            return Err(StateError::OtherMap);
        }
        let threads = self.cfg.robot.threads();
        let (robot, referee, tel) = (&mut self.robot, &mut self.referee, &mut self.tel);
        robot.scheduler = s.scheduler;
        robot.exec = s.exec;
        referee.record = s.record;
        referee.tour = s.tour;
        referee.snapshot = s.snapshot;
        referee.truth = s.truth;
        referee.book = s.book;
        self.slot = s.slot;
        referee.states = std::sync::Arc::new(s.states);
        referee.states_made = None;
        robot.map = s.map;
        robot.map.set_threads(threads);
        tel.events = serde_json::from_str(&s.events).map_err(StateError::Events)?;
        self.queue = s.queue;
        robot.battery = s.battery;
        robot.pos = s.pos;
        robot.reach = s.reach;
        robot.pred = Forecast::from_values(s.pred);
        robot.info = std::sync::Arc::new(s.info);
        robot.eye.noise = s.sensor_rng;
        self.pending_sweep = s.pending_sweep;
        tel.world_states = s.world_states;
        tel.door_open = s.door_open;
        referee.summary = s.summary;
        tel.emitted = s.emitted;
        self.next_slot = s.next_slot;
        robot.vis = s.vis;
        tel.last_time = s.last_time;
        tel.last_docked = s.last_docked;
        Ok(())
    }
}

/// Why a robot's state cannot be put back ([`Run::restore_state`]).
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("a robot's state does not read: {0}")]
    Read(postcard::Error),
    #[error("a robot's state of another map")]
    OtherMap,
    #[error("a robot's events do not read: {0}")]
    Events(serde_json::Error),
}
