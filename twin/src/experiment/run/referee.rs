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
use crate::world::{Scene, World};
use events::Event;
use std::sync::{mpsc, Arc};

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
    pub(super) states: Arc<Vec<CellState>>,
    pub(super) states_made: Option<(u64, u64)>,
    /// The noise-free direction grid of the census (pan, tilt steps).
    census_dirs: Arc<(Vec<[f64; 3]>, usize, usize)>,
    /// The census of each plan, made beside the robot's run.
    census: CensusRunner,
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

/// What the census of one plan is made of, owned ([`metrics::census`] is a pure function of
/// it: made on the census's thread, it has the same bits as made in place).
struct CensusJob {
    tree: Arc<crate::map::RayTree>,
    /// The plan's information map and the map's states (shared with the robot and the referee
    /// while the census is made, let go of once it is).
    info: Option<Arc<crate::map::InfoMap>>,
    geom: GridGeometry,
    states: Option<Arc<Vec<CellState>>>,
    truth: Vec<bool>,
    visible: Vec<u8>,
    scene: Option<Scene>,
    fov: FieldOfView,
    dirs: Arc<(Vec<[f64; 3]>, usize, usize)>,
    goals: Vec<[f64; 2]>,
    /// The census's directions of each cell from the goals planned lately (a memo: it changes
    /// no census).
    aims: metrics::Aims,
}

impl CensusJob {
    /// A job with nothing to read yet (its buffers empty, its memo new), for the robot's `tree`.
    fn empty(
        tree: Arc<crate::map::RayTree>,
        geom: GridGeometry,
        fov: FieldOfView,
        dirs: Arc<(Vec<[f64; 3]>, usize, usize)>,
    ) -> Box<Self> {
        Box::new(CensusJob {
            tree,
            info: None,
            geom,
            states: None,
            truth: Vec::new(),
            visible: Vec::new(),
            scene: None,
            fov,
            dirs,
            goals: Vec::new(),
            aims: metrics::Aims::default(),
        })
    }

    /// Done: the maps shared with the robot and the referee let go of.
    fn let_go(mut self: Box<Self>) -> Box<Self> {
        (self.info, self.states, self.scene) = (None, None, None);
        self
    }

    fn run(&mut self) -> metrics::Census {
        let (dirs, pan, tilt) = &*self.dirs;
        let (Some(scene), Some(info), Some(states)) = (&self.scene, &self.info, &self.states) else {
            return metrics::Census::default();
        };
        metrics::census(
            &self.tree,
            info,
            &self.geom,
            states,
            (&self.truth, &self.visible),
            scene,
            &self.fov,
            (dirs, *pan, *tilt),
            &self.goals,
            &mut self.aims,
        )
    }
}

/// The referee's census of each plan, made on a thread of its own while the robot goes on with
/// its tour (the robot's thread is what a run waits on), and taken back before the tour's
/// record is read or saved ([`Referee::settle_census`]). Made in place if no thread could be
/// started.
#[derive(Default)]
struct CensusRunner {
    /// What the next census is made of (its buffers kept from the last), when none is being made.
    spare: Option<Box<CensusJob>>,
    /// A census being made on the thread.
    running: bool,
    /// A census made in place, not taken yet.
    made: Option<metrics::Census>,
    thread: Option<CensusThread>,
}

/// The census's thread: jobs in, censuses (and the jobs, for their buffers) back.
struct CensusThread {
    jobs: Option<mpsc::Sender<Box<CensusJob>>>,
    done: mpsc::Receiver<(metrics::Census, Box<CensusJob>)>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Drop for CensusThread {
    /// The thread ends once the job in its hands, if any, is done.
    fn drop(&mut self) {
        self.jobs.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl CensusRunner {
    /// The census of `job` begun (the last one taken: [`CensusRunner::finish`]).
    fn start(&mut self, mut job: Box<CensusJob>) {
        debug_assert!(!self.running && self.made.is_none(), "a census not taken");
        if self.thread.is_none() {
            let (jobs, inbox) = mpsc::channel::<Box<CensusJob>>();
            let (outbox, done) = mpsc::channel();
            let spawned = std::thread::Builder::new().name("census".into()).spawn(move || {
                for mut job in inbox {
                    let census = job.run();
                    if outbox.send((census, job)).is_err() {
                        break;
                    }
                }
            });
            if let Ok(handle) = spawned {
                self.thread = Some(CensusThread { jobs: Some(jobs), done, handle: Some(handle) });
            }
        }
        if let Some(jobs) = self.thread.as_ref().and_then(|t| t.jobs.as_ref()) {
            match jobs.send(job) {
                Ok(()) => {
                    self.running = true;
                    return;
                }
                Err(mpsc::SendError(back)) => job = back,
            }
        }
        self.made = Some(job.run());
        self.spare = Some(job.let_go());
    }

    /// The census begun last, once made (`None` if it was taken already, or none was begun).
    fn finish(&mut self) -> Option<metrics::Census> {
        if !self.running {
            return self.made.take();
        }
        self.running = false;
        let thread = self.thread.as_ref().expect("a census running has its thread");
        let (census, job) = thread.done.recv().expect("the census thread panicked");
        self.spare = Some(job.let_go());
        Some(census)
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
        let census_dirs = Arc::new((fov.directions(cp, ct), cp, ct));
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
            states: Arc::new(vec![CellState::Unknown; n]),
            states_made: None,
            census_dirs,
            census: CensusRunner::default(),
            scorer: None,
        })
    }

    /// The census of the tour in progress, once made, in the tour's record (before the record
    /// is read or saved).
    pub(super) fn settle_census(&mut self) {
        let Some(census) = self.census.finish() else { return };
        if let Some(tour) = &mut self.tour {
            let never = census.never_observed();
            tour.unknown_share = if census.total() > 0.0 { never / census.total() } else { f64::NAN };
            tour.census = census;
        }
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
        let bits = metrics::SlotBits::with_observed(pred, self.book.observed_before(slot));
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
    /// and a noise-free cast of the true scene) begun beside the run, and the tour's record
    /// begun (its census filled in when made, before the record is read or saved).
    fn tour_planned(&mut self, t: SimTime, e_g: f64, goals: &[[f64; 2]], robot: &Robot) -> Result<(), MapError> {
        self.settle_census();
        robot.map().states_again(Arc::<Vec<CellState>>::make_mut(&mut self.states), &mut self.states_made)?;
        self.truth.at(self.world, self.activity, &self.geom, t);
        let mut job =
            self.census.spare.take().unwrap_or_else(|| {
                CensusJob::empty(robot.shared_tree(), self.geom, self.fov, self.census_dirs.clone())
            });
        job.info = Some(robot.shared_info());
        job.states = Some(self.states.clone());
        job.truth.clone_from(&self.truth.truth);
        job.visible.clone_from(&self.truth.visible);
        job.scene = Some(self.world.scene_at(self.activity, t));
        job.goals.clear();
        job.goals.extend_from_slice(goals);
        self.census.start(job);
        self.tour = Some(TourRecord {
            start: t,
            e_g,
            sweeps: 0,
            changes: Default::default(),
            info_bits: 0.0,
            unknown_share: f64::NAN,
            census: metrics::Census::default(),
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
        self.settle_census();
        if let Some(mut tour) = self.tour.take() {
            if let Some(snap) = self.snapshot.take() {
                robot.map().states_again(Arc::<Vec<CellState>>::make_mut(&mut self.states), &mut self.states_made)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_census_made_on_its_thread_is_the_one_made_in_place() {
        // The real week's office at three hours, each with a map of random beliefs and states
        // and its goals (a goal again, so that the memo answers): the runner's census of each,
        // made on its thread with the buffers and the memo of the job before, is, bit for bit,
        // `metrics::census` made in place with a memo of its own.
        let world = World::builtin();
        let cfg = crate::experiment::Config::default();
        let activity = cfg.activity(&world).unwrap();
        let geom = cfg.map.geometry().unwrap();
        let fov = FieldOfView::default();
        let tree = Arc::new(crate::map::RayTree::new(&geom, &fov).unwrap());
        let dirs = Arc::new((fov.directions(300, 60), 300, 60));
        let mut x = 7u64;
        let mut next = move || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            x >> 33
        };
        let (mut runner, mut aims, mut truth) =
            (CensusRunner::default(), metrics::Aims::default(), TruthCache::default());
        for (hour, goals) in
            [(10, vec![[4.5, 6.5], [1.0, 2.0]]), (11, vec![[4.5, 6.5], [8.0, 9.0]]), (15, vec![[2.0, 5.0]])]
        {
            let t = SimTime(hour * HOUR_MS);
            truth.at(&world, &activity, &geom, t);
            let scene = world.scene_at(&activity, t);
            let prob: Vec<f32> = (0..geom.len())
                .map(|_| if next() % 400 == 0 { 0.8 } else { [0.5, 0.3, 0.05][(next() % 3) as usize] })
                .collect();
            let states: Vec<CellState> = (0..geom.len())
                .map(|_| [CellState::Unknown, CellState::Free, CellState::Occupied][(next() % 3) as usize])
                .collect();
            let mut info = crate::map::InfoMap::default();
            tree.info_map(&prob, fov.occupied_threshold, &mut info);
            let want = metrics::census(
                &tree,
                &info,
                &geom,
                &states,
                (&truth.truth, &truth.visible),
                &scene,
                &fov,
                (&dirs.0, dirs.1, dirs.2),
                &goals,
                &mut aims,
            );
            let mut job =
                runner.spare.take().unwrap_or_else(|| CensusJob::empty(tree.clone(), geom, fov, dirs.clone()));
            job.info = Some(Arc::new(info.clone()));
            job.states = Some(Arc::new(states.clone()));
            job.truth.clone_from(&truth.truth);
            job.visible.clone_from(&truth.visible);
            job.scene = Some(scene);
            job.goals.clone_from(&goals);
            runner.start(job);
            assert!(runner.running, "made on its thread");
            let got = runner.finish().expect("the census begun");
            assert!(want.total() > 0.0 && want.never_observed() > 0.0);
            assert_eq!(format!("{got:?}"), format!("{want:?}"), "at {hour}:00");
            assert!(runner.finish().is_none(), "taken once");
        }
    }
}
