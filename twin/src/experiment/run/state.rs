//! A robot's whole state at a moment, for a run's checkpoint: everything `Run` carries from one
//! step to the next (its map with its layout, its reachability map, its random streams, its
//! event queue, its records so far, the cache of the truth), as compact exact bytes (postcard:
//! floats as their bits). What a run can rebuild from its config (the ray tree, the sensor's
//! directions, the Table I locations) is rebuilt, not kept.

use super::{Run, Step};
use crate::experiment::metrics::{Bookkeeping, SlotMaps, TourSnapshot, TruthCache};
use crate::experiment::records::{Record, Summary, TourRecord};
use crate::explore::{Executioner, ReachabilityMap, Scheduler, Visibility};
use crate::kernel::{EventQueue, Stream};
use crate::map::{CellState, InfoMap, Map4D, Sweep};
use crate::robot::Battery;
use serde::{Deserialize, Serialize};

/// The fields in the order both structs below give them (postcard is positional).
#[derive(Serialize)]
struct Out<'a> {
    scheduler: &'a Scheduler,
    exec: &'a Executioner,
    record: &'a Record,
    slots: &'a SlotMaps,
    tour: &'a Option<TourRecord>,
    snapshot: &'a Option<TourSnapshot>,
    truth: &'a TruthCache,
    book: &'a Bookkeeping,
    slot: u32,
    states: &'a [CellState],
    map: &'a Map4D,
    /// As JSON: the event vocabulary is internally tagged, which postcard does not read.
    events: String,
    queue: &'a EventQueue<Step>,
    battery: &'a Battery,
    pos: [f64; 2],
    reach: &'a ReachabilityMap,
    pred: &'a [f32],
    info: &'a InfoMap,
    sensor_rng: &'a Stream,
    pending_sweep: &'a Option<(Sweep, Vec<u16>)>,
    world_states: &'a [u8],
    door_open: Option<bool>,
    summary: &'a Summary,
    emitted: u64,
    next_midnight: i64,
    vis: &'a Visibility,
}

#[derive(Deserialize)]
struct In {
    scheduler: Scheduler,
    exec: Executioner,
    record: Record,
    slots: SlotMaps,
    tour: Option<TourRecord>,
    snapshot: Option<TourSnapshot>,
    truth: TruthCache,
    book: Bookkeeping,
    slot: u32,
    states: Vec<CellState>,
    map: Map4D,
    events: String,
    queue: EventQueue<Step>,
    battery: Battery,
    pos: [f64; 2],
    reach: ReachabilityMap,
    pred: Vec<f32>,
    info: InfoMap,
    sensor_rng: Stream,
    pending_sweep: Option<(Sweep, Vec<u16>)>,
    world_states: Vec<u8>,
    door_open: Option<bool>,
    summary: Summary,
    emitted: u64,
    next_midnight: i64,
    vis: Visibility,
}

impl Run<'_> {
    /// The robot's state now, as bytes.
    pub fn save_state(&self) -> Vec<u8> {
        let out = Out {
            scheduler: &self.scheduler,
            exec: &self.exec,
            record: &self.record,
            slots: &self.record.slots,
            tour: &self.tour,
            snapshot: &self.snapshot,
            truth: &self.truth,
            book: &self.book,
            slot: self.slot,
            states: &self.states,
            map: &self.map,
            events: serde_json::to_string(&self.events).expect("events serialize"),
            queue: &self.queue,
            battery: &self.battery,
            pos: self.pos,
            reach: &self.reach,
            pred: &self.pred,
            info: &self.info,
            sensor_rng: &self.sensor_rng,
            pending_sweep: &self.pending_sweep,
            world_states: &self.world_states,
            door_open: self.door_open,
            summary: &self.summary,
            emitted: self.emitted,
            next_midnight: self.next_midnight,
            vis: &self.vis,
        };
        postcard::to_stdvec(&out).expect("a run's state serializes")
    }

    /// Puts back the state `bytes` (from [`Run::save_state`] of a robot of the same config and
    /// strategy); the run then goes on from there with [`Run::resume_with`].
    pub fn restore_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let s: In = postcard::from_bytes(bytes).map_err(StateError::Read)?;
        if s.map.geometry() != self.map.geometry() {
            return Err(StateError::OtherMap);
        }
        let threads = self.cfg.robot.threads();
        self.scheduler = s.scheduler;
        self.exec = s.exec;
        self.record = s.record;
        self.record.slots = s.slots;
        self.tour = s.tour;
        self.snapshot = s.snapshot;
        self.truth = s.truth;
        self.book = s.book;
        self.slot = s.slot;
        self.states = s.states;
        self.map = s.map;
        self.map.set_threads(threads);
        self.events = serde_json::from_str(&s.events).map_err(StateError::Events)?;
        self.queue = s.queue;
        self.battery = s.battery;
        self.pos = s.pos;
        self.reach = s.reach;
        self.pred = s.pred;
        self.info = s.info;
        self.sensor_rng = s.sensor_rng;
        self.pending_sweep = s.pending_sweep;
        self.world_states = s.world_states;
        self.door_open = s.door_open;
        self.summary = s.summary;
        self.emitted = s.emitted;
        self.next_midnight = s.next_midnight;
        self.vis = s.vis;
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
