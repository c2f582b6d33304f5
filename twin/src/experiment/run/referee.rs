//! `Referee`: the truth and the bookkeeping of one robot's run. It knows the office (its scene at
//! any time, its visible truth, the Table I locations) and watches the robot through [`Watch`]:
//! told of every event, slot, plan, observed cell, sweep and docking, it reads the robot (never
//! the other way) and keeps the records the metrics are computed from: the model error per slot,
//! each tour's census and changes, Table I, the summary.

use super::robot::Robot;
use crate::experiment::metrics::{self, Bookkeeping, Table1Location, TourSnapshot, TruthCache};
use crate::experiment::records::{PlanRecord, Record, ScheduleRecord, SlotError, Summary, Table1Sample, TourRecord};
use crate::experiment::scorer::Scorer;
use crate::kernel::{SimTime, HOUR_MS};
use crate::map::{CellState, FieldOfView, GridGeometry, MapError};
use crate::world::activity::Activity;
use crate::world::World;
use events::Event;

/// How the kernel tells the referee what the robot does. Each call is given the robot to read;
/// nothing the referee does is ever given to the robot.
pub trait Watch {
    /// An event of the robot's stream.
    fn event(&mut self, e: &Event);
    /// A slot starts at `t`: the robot's belief is for `t`. Returns the model error measured
    /// (none before the robot has observed anything).
    fn slot(&mut self, t: SimTime, slot: u32, robot: &Robot) -> Option<SlotError>;
    /// The plan of a tour was just made at `t` (on the robot's information map).
    fn tour_planned(&mut self, t: SimTime, e_g: f64, goals: &[[f64; 2]], robot: &Robot) -> Result<(), MapError>;
    /// A sweep of `t` in slot `slot` is about to be folded into the robot's map: what is told
    /// of each cell it observes.
    fn sweep_begins(&mut self, t: SimTime, slot: u32) -> Observer<'_>;
    /// The sweep of `t` is folded in: what its observer tallied.
    fn sweep_ends(&mut self, t: SimTime, tally: Tally);
    /// The robot drove `metres` with no event of its own (home).
    fn drove(&mut self, metres: f64);
    /// The robot is back at its dock: the tour in progress, if any, is over.
    fn docked(&mut self, robot: &Robot) -> Result<(), MapError>;
    /// The run is over at `t`.
    fn finish(&mut self, t: SimTime, robot: &Robot);
}

/// The referee of one robot.
pub struct Referee<'a> {
    world: &'a World,
    activity: &'a Activity,
    /// The map's grid, and the sensor's field of view (for the census).
    geom: GridGeometry,
    fov: FieldOfView,
    pub(super) record: Record,
    pub(super) summary: Summary,
    pub(super) tour: Option<TourRecord>,
    /// The last-observed map at the start of the tour in progress.
    pub(super) snapshot: Option<TourSnapshot>,
    /// The Table I locations, and per cell the one whose region holds it (+1; 0: none).
    locations: Vec<Table1Location>,
    table1_of: Vec<u8>,
    /// The office's truth and visible truth, remade when the scene changes.
    pub(super) truth: TruthCache,
    /// Per cell, its true state at its last observation, and the slot it was first seen in.
    pub(super) book: Bookkeeping,
    /// The robot's map's states, read at plans and dockings, and the map and stamp they were
    /// read at (`Map4D::states_again`: only the blocks changed since read again).
    pub(super) states: Vec<CellState>,
    pub(super) states_made: Option<(u64, u64)>,
    /// The noise-free direction grid of the census (pan, tilt steps).
    census_dirs: (Vec<[f64; 3]>, usize, usize),
    /// The census's directions of each cell from the goals planned lately.
    aims: metrics::Aims,
    /// Where the robot's belief at each slot goes to be scored beside the other robots', and the
    /// robot's index there.
    pub(super) scorer: Option<(&'a Scorer, usize)>,
}

/// What the referee keeps of each cell a sweep observes.
pub struct Observer<'r> {
    book: &'r mut Bookkeeping,
    truth: &'r [bool],
    table1_of: &'r [u8],
    slot: u32,
    tally: Tally,
    /// The last belief seen with each state (its bits) and its surprisal: most cells a sweep
    /// observes share a belief (free at 0.05, occupied at 0.95, never observed at 0.5).
    last: [(u32, f64); 2],
}

/// A sweep's tally: the information it brought (bits, against the belief it was planned on),
/// and the Table I locations it saw (+1).
#[derive(Clone, Copy)]
pub struct Tally {
    bits: f64,
    seen: [bool; 256],
}

impl Observer<'_> {
    /// A cell the sweep observed, `occupied` or not, with the robot's belief of it before.
    #[inline]
    pub fn observed(&mut self, cell: usize, occupied: bool, belief: f32) {
        let last = &mut self.last[usize::from(occupied)];
        if last.0 != belief.to_bits() {
            *last = (belief.to_bits(), crate::map::fremen::surprisal(belief as f64, occupied));
        }
        self.tally.bits += last.1;
        self.book.observed(cell, self.truth[cell], self.slot);
        self.tally.seen[self.table1_of[cell] as usize] = true;
    }

    /// The sweep's tally.
    pub fn tally(&self) -> Tally {
        self.tally
    }
}

impl<'a> Referee<'a> {
    /// The referee of a robot of `cfg` in `world` over `activity`.
    pub(crate) fn new(
        cfg: &crate::experiment::Config,
        world: &'a World,
        activity: &'a Activity,
    ) -> Result<Self, MapError> {
        let geom = cfg.map.geometry()?;
        let n = geom.len();
        let e = &cfg.experiment;
        let hours: Vec<SimTime> = (0..e.days * 24).map(|h| SimTime(h * HOUR_MS)).collect();
        let locations = metrics::table1_locations(world, activity, &geom, &hours);
        let mut table1_of = vec![0u8; n];
        for (k, loc) in locations.iter().enumerate() {
            for &i in &loc.cells {
                table1_of[i] = k as u8 + 1;
            }
        }
        let days = e.days.max(0) as usize;
        let mut office_changes = vec![0u32; days * 24];
        let hour_of = |t: SimTime| (t.ms().max(0) / HOUR_MS) as usize;
        for c in activity.timelines.iter().flatten().map(|c| c.time).chain(activity.door.iter().map(|d| d.0)) {
            if let Some(h) = office_changes.get_mut(hour_of(c)) {
                *h += 1;
            }
        }
        let fov = cfg.robot.sensor.fov;
        let (cp, ct) = fov.steps_for(20_000);
        let census_dirs = (fov.directions(cp, ct), cp, ct);
        Ok(Referee {
            world,
            activity,
            geom,
            fov,
            record: Record {
                table1: vec![Vec::new(); locations.len()],
                table1_columns: locations.iter().map(|l| l.column).collect(),
                table1_observations: vec![vec![0; days]; locations.len()],
                office_changes,
                ..Default::default()
            },
            summary: Summary::default(),
            tour: None,
            snapshot: None,
            locations,
            table1_of,
            truth: TruthCache::default(),
            book: Bookkeeping::new(n),
            states: vec![CellState::Unknown; n],
            states_made: None,
            census_dirs,
            aims: metrics::Aims::default(),
            scorer: None,
        })
    }

    /// The record so far.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// The summary so far.
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// Its record and summary.
    pub fn into_parts(self) -> (Record, Summary) {
        (self.record, self.summary)
    }
}

impl Watch for Referee<'_> {
    fn event(&mut self, e: &Event) {
        let s = &mut self.summary;
        match e {
            Event::SlotStarted { tour: true, goals, .. } if !goals.is_empty() => s.tours += 1,
            Event::GoalBlocked { retry: true, .. } => s.blocked += 1,
            Event::GoalBlocked { retry: false, .. } => s.failed_goals += 1,
            Event::GoalsDropped { goals, .. } => s.dropped_goals += goals.len() as u32,
            Event::NavigationStarted { length, .. } => s.driven_m += length,
            Event::ScheduleMade { time, slots, e_g, .. } => {
                self.record.schedules.push(ScheduleRecord { time: *time, slots: slots.clone(), e_g: e_g.clone() });
            }
            Event::PlanMade { time, goals, .. } => {
                self.record.plans.push(PlanRecord { time: *time, goals: goals.clone() });
            }
            _ => {}
        }
    }

    /// The model error at `t` (the robot's belief against the visible truth, on the cells it
    /// has observed), its belief given to the scorer, and every hour Table I.
    fn slot(&mut self, t: SimTime, slot: u32, robot: &Robot) -> Option<SlotError> {
        let pred = robot.belief();
        let none_observed = robot.map().observed_cells() == 0;
        if none_observed && self.scorer.is_none() {
            return None;
        }
        self.truth.at(self.world, self.activity, &self.geom, t);
        let bits = metrics::SlotBits::of(pred, &self.book.first_seen, slot);
        let shown = self.truth.shown();
        let (observed, wrong) = bits.error(shown);
        if let Some((scorer, k)) = self.scorer {
            scorer.deposit(k, slot, t, bits, shown);
        }
        if none_observed {
            return None;
        }
        let error = SlotError { time: t, wrong, observed };
        self.record.errors.push(error);
        if t.time_of_day_ms() % HOUR_MS == 0 {
            for (k, loc) in self.locations.iter().enumerate() {
                let predicted = loc.authors_reading(pred);
                let person = loc.person_reading(pred);
                let present = loc.present(self.activity, t);
                self.record.table1[k].push(Table1Sample { time: t, predicted, person, present });
            }
        }
        Some(error)
    }

    /// The census of the plan (where the information it expects comes from, with the truth
    /// and a noise-free cast of the true scene), and the tour's record begun.
    fn tour_planned(&mut self, t: SimTime, e_g: f64, goals: &[[f64; 2]], robot: &Robot) -> Result<(), MapError> {
        robot.map().states_again(&mut self.states, &mut self.states_made)?;
        self.truth.at(self.world, self.activity, &self.geom, t);
        let scene = self.world.scene_at(self.activity, t);
        let (dirs, pan, tilt) = &self.census_dirs;
        let census = metrics::census(
            robot.tree(),
            robot.info(),
            &self.geom,
            &self.states,
            &self.truth,
            &scene,
            &self.fov,
            (dirs, *pan, *tilt),
            goals,
            &mut self.aims,
        );
        let never = census.never_observed();
        self.tour = Some(TourRecord {
            start: t,
            e_g,
            sweeps: 0,
            changes: Default::default(),
            info_bits: 0.0,
            unknown_share: if census.total() > 0.0 { never / census.total() } else { f64::NAN },
            census,
        });
        self.snapshot = Some(self.book.snapshot(&self.states));
        Ok(())
    }

    fn sweep_begins(&mut self, t: SimTime, slot: u32) -> Observer<'_> {
        self.truth.at(self.world, self.activity, &self.geom, t);
        Observer {
            book: &mut self.book,
            truth: &self.truth.truth,
            table1_of: &self.table1_of,
            slot,
            tally: Tally { bits: 0.0, seen: [false; 256] },
            last: [false, true].map(|o| (0.5f32.to_bits(), crate::map::fremen::surprisal(0.5, o))),
        }
    }

    fn sweep_ends(&mut self, t: SimTime, tally: Tally) {
        let day = t.day().max(0) as usize;
        for (k, obs) in self.record.table1_observations.iter_mut().enumerate() {
            if tally.seen[k + 1] {
                if let Some(d) = obs.get_mut(day) {
                    *d += 1;
                }
            }
        }
        self.summary.sweeps += 1;
        if let Some(tour) = &mut self.tour {
            tour.sweeps += 1;
            tour.info_bits += tally.bits;
        }
    }

    fn drove(&mut self, metres: f64) {
        self.summary.driven_m += metres;
    }

    fn docked(&mut self, robot: &Robot) -> Result<(), MapError> {
        if let Some(mut tour) = self.tour.take() {
            if let Some(snap) = self.snapshot.take() {
                robot.map().states_again(&mut self.states, &mut self.states_made)?;
                tour.changes = snap.changes(&self.states, &self.book.truth_at_obs);
            }
            self.record.tours.push(tour);
        }
        Ok(())
    }

    /// The end-of-run summary: the map against the visible truth at `t`.
    fn finish(&mut self, t: SimTime, robot: &Robot) {
        let (map, geom) = (robot.map(), self.geom);
        self.truth.at(self.world, self.activity, &geom, t);
        let mut pred = vec![0.0f32; geom.len()];
        let mut states = vec![CellState::Unknown; geom.len()];
        if map.predict(t, &mut pred).is_ok() && map.states(&mut states).is_ok() {
            let (mut n, mut st, mut so) = (0usize, 0usize, 0usize);
            for (i, &v) in self.truth.visible.iter().enumerate() {
                if states[i] == CellState::Unknown || v == metrics::HIDDEN {
                    continue;
                }
                let occ = v == metrics::SURFACE;
                n += 1;
                st += usize::from((pred[i] > 0.5) != occ);
                so += usize::from((states[i] == CellState::Occupied) != occ);
            }
            let s = &mut self.summary;
            s.cells_observed = map.observed_cells();
            s.map_bytes = map.memory_bytes();
            s.mixed_cells = map.mixed_cells();
            s.periodic_cells = map.periodic_cells();
            s.histories = map.histories();
            s.st_error = st as f64 / n.max(1) as f64;
            s.so_error = so as f64 / n.max(1) as f64;
        }
        self.summary.scenes_voxelized = self.truth.made;
    }
}
