//! The experiment: the configuration of a whole run, and the discrete-event runner that moves the
//! robot through the office slot by slot.
//!
//! At midnight the Scheduler asks the Planner for E_G at the start of every slot allotted to the
//! robot (on the map predicted for that time) and draws the day's tours in proportion to E_G. At
//! the start of a tour the Planner makes a fresh plan on the map predicted for now; the
//! Executioner orders the goals with 2-opt, undocks, navigates on the map of the obstacles at
//! its departure, waits at a blocked goal and tries once more, sweeps, folds each sweep into the
//! 4D map, reports every success or failure to the reachability map, and docks before the slot
//! ends. Every step is an [`Event`], and a run is a pure function of (config, seed).
//!
//! (A long file: the run loop, the tour state machine and the shared-map runner work on `Run`'s
//! private state, and a third of it is tests; splitting it is open.)

pub mod aggregate;
pub mod config;
pub mod metrics;
pub mod report;

pub use config::Config;

/// Runs each of `strategies` in the same office timeline (each robot in its own copy of the world,
/// with its own map), ST on the even allotted slots and SO on the odd ones, each on its own thread
/// (the results do not depend on it); `progress(done, total)` is called as slots start. Every
/// robot's stream goes to `sink`, merged in time order (ST first at a tie) on the calling thread;
/// with a sink that is not enabled nothing is built for it.
pub fn run_experiment(
    cfg: &Config,
    world: &World,
    activity: &Activity,
    strategies: &[Strategy],
    progress: impl Fn(u64, u64) + Sync,
    sink: &mut dyn EventSink,
) -> Result<Vec<report::StrategyResult>, crate::map::MapError> {
    let per_run = (cfg.experiment.days * 24 * 60 / cfg.experiment.slot_minutes as i64) as u64;
    let total = per_run * strategies.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let one = |s: Strategy, sink: Box<dyn EventSink + Send>| -> Result<report::StrategyResult, crate::map::MapError> {
        let offset = match s {
            Strategy::St => 0,
            Strategy::So => 1,
        };
        let mut run = Run::with_strategy(cfg, world, activity, s, offset)?;
        run.sink = sink;
        run.run_with(|_| progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total))?;
        Ok(report::StrategyResult {
            strategy: s,
            record: run.record,
            summary: run.summary,
            scores: Vec::new(),
            events: run.events,
            map: Some(run.map),
        })
    };
    let names: Vec<String> = strategies.iter().map(|s| s.name().to_lowercase()).collect();
    let names: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let (merge, senders) = events::sink::Merge::new(&names, 64);
    let enabled = sink.enabled();
    let (results, merged) = std::thread::scope(|scope| {
        let handles: Vec<_> = strategies
            .iter()
            .zip(senders)
            .map(|(&s, tx)| {
                let sink: Box<dyn EventSink + Send> = if enabled { Box::new(tx) } else { Box::new(NullSink) };
                scope.spawn(move || one(s, sink))
            })
            .collect();
        // The senders not given to a robot are dropped with the disabled robots' sinks.
        let merged = if enabled { merge.run(sink) } else { Ok(()) };
        let results: Vec<Result<report::StrategyResult, crate::map::MapError>> =
            handles.into_iter().map(|h| h.join().expect("a strategy's thread panicked")).collect();
        (results, merged)
    });
    // A robot's own error first, then the sink's (after which the robots stop with "the log
    // writer stopped").
    let mut results = results;
    let own = |r: &Result<report::StrategyResult, crate::map::MapError>| matches!(r, Err(e) if !matches!(e, crate::map::MapError::Sink(_)));
    if let Some(i) = results.iter().position(own) {
        results.swap_remove(i)?;
    }
    merged?;
    let mut results: Vec<report::StrategyResult> = results.into_iter().collect::<Result<_, _>>()?;
    score(cfg, world, activity, &mut results)?;
    Ok(results)
}

/// The other reading of the paper: one map fed by both strategies' tours. ST and SO still plan
/// on their own readings of it (predicted for the slot, last observed) and tour in their own
/// slots; both run on this thread, step by step in time order (ST first at a tie), the map and
/// what is known of its observations moving to the robot that acts. Without logs.
pub fn run_shared(
    cfg: &Config,
    world: &World,
    activity: &Activity,
    progress: impl Fn(u64, u64),
) -> Result<Vec<report::StrategyResult>, crate::map::MapError> {
    let mut st = Run::with_strategy(cfg, world, activity, Strategy::St, 0)?;
    let mut so = Run::with_strategy(cfg, world, activity, Strategy::So, 1)?;
    let per_run = (cfg.experiment.days * 24 * 60 / cfg.experiment.slot_minutes as i64) as u64;
    let mut done = 0u64;
    let mut tick = |_| {
        done += 1;
        progress(done, 2 * per_run);
    };
    st.start();
    so.start();
    // Which robot holds the shared map and bookkeeping (the other holds empty ones).
    let mut st_holds = true;
    loop {
        let (a, b) = (st.queue.peek_time(), so.queue.peek_time());
        let st_next = match (a, b) {
            (None, None) => break,
            (Some(x), Some(y)) => x <= y,
            (x, _) => x.is_some(),
        };
        if st_next != st_holds {
            std::mem::swap(&mut st.map, &mut so.map);
            std::mem::swap(&mut st.book, &mut so.book);
            st_holds = st_next;
        }
        let r = if st_next { &mut st } else { &mut so };
        r.step(&mut tick)?;
    }
    if !st_holds {
        std::mem::swap(&mut st.map, &mut so.map);
        std::mem::swap(&mut st.book, &mut so.book);
    }
    let first_seen = st.book.first_seen.clone();
    st.finish();
    // SO's map is the same one: its summary and pictures from it.
    std::mem::swap(&mut st.map, &mut so.map);
    so.book.first_seen = first_seen.clone();
    so.finish();
    std::mem::swap(&mut st.map, &mut so.map);
    let mut results: Vec<report::StrategyResult> = [st, so]
        .into_iter()
        .map(|mut r| {
            r.record.slots.first_seen = first_seen.clone();
            report::StrategyResult {
                strategy: r.strategy,
                record: r.record,
                summary: r.summary,
                scores: Vec::new(),
                events: r.events,
                map: None,
            }
        })
        .collect();
    score(cfg, world, activity, &mut results)?;
    Ok(results)
}

/// Scores every strategy's map at every slot against the visible truth, on the cells all of them
/// had observed (see [`metrics::score_slots`]), the dynamic cells those whose true state changes
/// at some slot of the run.
pub fn score(
    cfg: &Config,
    world: &World,
    activity: &Activity,
    results: &mut [report::StrategyResult],
) -> Result<(), crate::map::MapError> {
    let geom = cfg.map.geometry()?;
    let Some(first) = results.first() else { return Ok(()) };
    let times = first.record.slots.times.clone();
    let (dynamic, _) = metrics::dynamic_cells(world, activity, &geom, &times);
    let maps: Vec<&metrics::SlotMaps> = results.iter().map(|r| &r.record.slots).collect();
    let (scores, _) = metrics::score_slots(world, activity, &geom, &dynamic, &maps);
    for (r, s) in results.iter_mut().zip(scores) {
        r.scores = s;
    }
    Ok(())
}

use crate::explore::{schedule, two_opt, Plan, Planner, ReachabilityMap};
use crate::kernel::{EventQueue, Seeds, SimTime, Stream, MINUTE_MS, SECOND_MS};
use crate::map::{InfoMap, Map4D, RayTree};
use crate::robot::nav::NavMap;
use crate::robot::{Battery, RobotConfig};
use crate::world::activity::Activity;
use crate::world::{Scene, World};
use serde::{Deserialize, Serialize};

use events::sink::{Emitted, EventSink, NullSink};
pub use events::Event;

/// The two strategies compared, differing only in the map the Planner is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// Plans on the 4D map predicted for the slot's time.
    St,
    /// Plans on the last observed map (the static state of the art).
    So,
}

impl Strategy {
    pub fn name(self) -> &'static str {
        match self {
            Strategy::St => "ST",
            Strategy::So => "SO",
        }
    }
}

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
    /// Of the information the plan expects at its goals, the share from cells never observed
    /// (a constant of the time planned for: only observed cells' predictions change with it).
    pub unknown_share: f64,
}

/// One hour of a Table I location: the mean predicted occupancy of the seated person's visible
/// cells, and whether the person was there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table1Sample {
    pub time: SimTime,
    pub predicted: f64,
    pub present: bool,
}

impl Table1Sample {
    pub fn deviation(&self) -> f64 {
        (self.predicted - f64::from(u8::from(self.present))).abs()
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
    /// What the map said at every slot, for scoring on the cells both maps observed.
    #[serde(skip)]
    pub slots: metrics::SlotMaps,
}

/// The kernel's internal events.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Step {
    Slot(u32),
    Undocked,
    Arrived(usize),
    Retry(usize),
    SweepDone(usize),
    AtDock,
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

/// One robot in one office, for a run.
pub struct Run<'a> {
    pub strategy: Strategy,
    /// The robot is allotted the slots s with s % allotted_every_slots == offset.
    offset: u32,
    pub record: Record,
    tour: Option<TourRecord>,
    /// The last-observed map at the start of the tour in progress.
    snapshot: Option<metrics::TourSnapshot>,
    /// The Table I locations.
    locations: Vec<metrics::Table1Location>,
    /// The office's truth and visible truth, remade when the scene changes.
    truth: metrics::TruthCache,
    /// Per cell, its true state at its last observation, and the slot it was first seen in.
    book: metrics::Bookkeeping,
    /// The slot in progress.
    slot: u32,
    states: Vec<crate::map::CellState>,
    cfg: &'a Config,
    world: &'a World,
    activity: &'a Activity,
    pub map: Map4D,
    pub events: Vec<Event>,
    queue: EventQueue<Step>,
    battery: Battery,
    pos: [f64; 2],
    goals: Vec<[f64; 2]>,
    next_goal: usize,
    slot_end: SimTime,
    reach: ReachabilityMap,
    tree: RayTree,
    tours: Vec<u32>,
    schedule_rng: Stream,
    pred: Vec<f32>,
    info: InfoMap,
    sensor_rng: Stream,
    dirs: Vec<[f64; 3]>,
    pending_sweep: Option<(crate::map::Sweep, Vec<u16>)>,
    /// The sensor's direction grid (pan, tilt steps).
    steps: (usize, usize),
    /// Where the robot's stream goes (nothing by default).
    pub sink: Box<dyn EventSink + Send + 'a>,
    /// The first error of the sink (the run stops at the next step).
    sink_error: Option<events::sink::SinkError>,
    /// The object states last told (by `WorldChanged`).
    world_states: Vec<u8>,
    door_open: Option<bool>,
    /// The name of the robot's stream.
    name: String,
    pub summary: Summary,
}

impl<'a> Run<'a> {
    pub fn new(cfg: &'a Config, world: &'a World, activity: &'a Activity) -> Result<Self, crate::map::MapError> {
        Self::with_strategy(cfg, world, activity, Strategy::St, 0)
    }

    /// A robot of `strategy`, allotted the slots `offset` modulo `allotted_every_slots`. Its
    /// random streams are its own (named after the strategy), so two robots never share draws.
    pub fn with_strategy(
        cfg: &'a Config,
        world: &'a World,
        activity: &'a Activity,
        strategy: Strategy,
        offset: u32,
    ) -> Result<Self, crate::map::MapError> {
        let seeds = Seeds::new(cfg.experiment.seed);
        let name = strategy.name().to_lowercase();
        let map = cfg.map.build()?;
        let r = &cfg.robot;
        let (p, t) = r.sensor.fov.steps_for(r.sensor.rays);
        let dock = world.file.office.dock;
        // Candidate locations: the 0.5 m cells of the reachability map, whose prior is the static map.
        let o = &world.file.office;
        let stat = NavMap::new(world.statics(), o.min, o.max, r.nav_resolution, r.radius);
        let reach = ReachabilityMap::new(o.min, o.max, 0.5, &stat);
        let tree = RayTree::new(map.geometry(), &r.sensor.fov)?;
        let n = map.geometry().len();
        let e = &cfg.experiment;
        let hours: Vec<SimTime> = (0..e.days * 24).map(|h| SimTime(h * crate::kernel::HOUR_MS)).collect();
        let locations = metrics::table1_locations(world, activity, map.geometry(), &hours);
        let mut map = map;
        map.set_threads(cfg.robot.threads());
        Ok(Run {
            strategy,
            offset,
            record: Record {
                table1: vec![Vec::new(); locations.len()],
                table1_columns: locations.iter().map(|l| l.column).collect(),
                ..Default::default()
            },
            tour: None,
            snapshot: None,
            locations,
            truth: metrics::TruthCache::default(),
            book: metrics::Bookkeeping::new(n),
            slot: 0,
            states: vec![crate::map::CellState::Unknown; n],
            cfg,
            world,
            activity,
            map,
            events: Vec::new(),
            queue: EventQueue::new(SimTime::EPOCH),
            battery: Battery::full(r.battery_wh),
            pos: [dock[0], dock[1]],
            goals: Vec::new(),
            next_goal: 0,
            slot_end: SimTime::EPOCH,
            reach,
            tree,
            tours: Vec::new(),
            schedule_rng: seeds.stream(&format!("explore.schedule.{name}")),
            pred: vec![0.0; n],
            info: InfoMap::default(),
            sensor_rng: seeds.stream(&format!("robot.sensor.{name}")),
            dirs: r.sensor.fov.directions(p, t),
            pending_sweep: None,
            steps: (p, t),
            sink: Box::new(NullSink),
            sink_error: None,
            world_states: Vec::new(),
            door_open: None,
            name,
            summary: Summary::default(),
        })
    }

    fn robot(&self) -> &RobotConfig {
        &self.cfg.robot
    }

    fn scene(&self, t: SimTime) -> Scene {
        self.world.scene_at(self.activity, t)
    }

    fn nav(&self, t: SimTime) -> NavMap {
        let o = &self.world.file.office;
        NavMap::new(&self.scene(t).boxes, o.min, o.max, self.robot().nav_resolution, self.robot().radius)
    }

    fn secs(s: f64) -> i64 {
        (s * SECOND_MS as f64).round() as i64
    }

    /// Runs every slot of the configured days.
    pub fn run(&mut self) -> Result<(), crate::map::MapError> {
        self.run_with(|_| {})
    }

    /// Runs every slot, calling `slot_done(slot)` as each slot starts.
    pub fn run_with(&mut self, mut slot_done: impl FnMut(u32)) -> Result<(), crate::map::MapError> {
        self.start();
        while self.step(&mut slot_done)? {}
        self.finish();
        match self.sink_error.take() {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    /// Schedules every slot of the configured days.
    fn start(&mut self) {
        let e = &self.cfg.experiment;
        let slots = (e.days * 24 * 60 / e.slot_minutes as i64) as u32;
        for s in 0..slots {
            self.queue.schedule(SimTime(s as i64 * e.slot_minutes as i64 * MINUTE_MS), Step::Slot(s));
        }
    }

    /// Handles the next step; false when there is none.
    fn step(&mut self, slot_done: &mut impl FnMut(u32)) -> Result<bool, crate::map::MapError> {
        let Some((t, step)) = self.queue.pop() else { return Ok(false) };
        if let Step::Slot(s) = step {
            slot_done(s);
        }
        self.handle(t, step)?;
        if let Some(e) = self.sink_error.take() {
            return Err(e.into());
        }
        Ok(true)
    }

    fn handle(&mut self, t: SimTime, step: Step) -> Result<(), crate::map::MapError> {
        match step {
            Step::Slot(s) => {
                self.slot = s;
                let e = &self.cfg.experiment;
                let per_day = 24 * 60 / e.slot_minutes;
                self.tell_world(t);
                self.measure(t)?;
                if s % per_day == 0 && s > 0 {
                    self.log_digest(t);
                }
                if s % per_day == 0 {
                    self.make_schedule(t, s, per_day)?;
                }
                let tour = self.tours.binary_search(&s).is_ok() && self.battery.fraction() > 0.2;
                self.goals.clear();
                if tour {
                    let (plan, gain) = self.plan_field(t, self.sink.enabled())?;
                    self.emit(Event::PlanMade { time: t, goals: plan.goals.clone(), e: plan.e.clone(), e_g: plan.e_g });
                    self.map.states(&mut self.states)?;
                    let unknown_share = self.unknown_share(&plan.goals)?;
                    self.tour = Some(TourRecord {
                        start: t,
                        e_g: plan.e_g,
                        sweeps: 0,
                        changes: Default::default(),
                        info_bits: 0.0,
                        unknown_share,
                    });
                    self.snapshot = Some(self.book.snapshot(&self.states));
                    if let Some(gain) = gain {
                        let g = &self.reach.grid;
                        let (origin, resolution, cols) = (g.origin, g.resolution, g.dims[0] as u32);
                        let reach = (0..self.reach.len()).map(|i| self.reach.p(i) as f32).collect();
                        for (layer, values) in [("reachability", reach), ("gain", gain)] {
                            let layer = layer.to_string();
                            self.send(Emitted::Grid { time: t, layer, origin, resolution, cols, values });
                        }
                    }
                    let d = self.world.file.office.dock;
                    self.goals = two_opt([d[0], d[1]], &plan.goals);
                }
                self.next_goal = 0;
                let e = &self.cfg.experiment;
                self.slot_end = t + e.slot_minutes as i64 * MINUTE_MS;
                self.emit(Event::SlotStarted { time: t, slot: s, tour, goals: self.goals.clone() });
                // Charging since the last tour.
                if let Some(Event::Docked { time, .. }) =
                    self.events.iter().rev().find(|e| matches!(e, Event::Docked { .. }))
                {
                    let since = (t.ms() - time.ms()).max(0) as f64 / 1000.0;
                    let w = self.robot().charge_w;
                    self.battery.charge(w, since);
                }
                if tour && !self.goals.is_empty() {
                    self.summary.tours += 1;
                    let u = self.robot().undock_s;
                    self.queue.schedule(t + Self::secs(u), Step::Undocked);
                }
            }
            Step::Undocked => {
                let r = self.robot().clone();
                self.battery.drain(r.draw_w, r.undock_s);
                self.emit(Event::Undocked { time: t, battery: self.battery.fraction() });
                self.go_on(t);
            }
            Step::Retry(g) => {
                let nav = self.nav(t);
                match nav.path(self.pos, self.goals[g]) {
                    Some(p) => self.drive(t, g, p),
                    None => {
                        self.reach.record(self.goals[g], false);
                        self.emit(Event::GoalBlocked { time: t, goal: g, retry: false });
                        self.emit(Event::NavigationEnded { time: t, goal: g, success: false });
                        self.summary.failed_goals += 1;
                        self.next_goal = g + 1;
                        self.go_on(t);
                    }
                }
            }
            Step::Arrived(g) => {
                self.pos = self.goals[g];
                self.reach.record(self.pos, true);
                self.emit(Event::NavigationEnded { time: t, goal: g, success: true });
                let scene = self.scene(t);
                let sensor = &self.cfg.robot.sensor;
                let ranges =
                    sensor.ranges(&scene, self.pos, &self.dirs, &mut self.sensor_rng, self.cfg.robot.threads());
                let origin = sensor.origin(self.pos);
                let rays = crate::world::rays_from_ranges(
                    origin,
                    &self.dirs,
                    &ranges,
                    sensor.fov.range,
                    sensor.fov.carve_no_return,
                );
                let sweep = crate::map::Sweep { time: t, origin, rays };
                let hits = sweep.rays.iter().filter(|r| r.hit).count();
                self.emit(Event::SweepTaken { time: t, goal: g, position: self.pos, rays: sweep.rays.len(), hits });
                self.pending_sweep = Some((sweep, ranges));
                let s = self.robot().sweep_s;
                self.queue.schedule(t + Self::secs(s), Step::SweepDone(g));
            }
            Step::SweepDone(g) => {
                let r = self.robot().clone();
                self.battery.drain(r.draw_w, r.sweep_s);
                if let Some((sweep, ranges)) = self.pending_sweep.take() {
                    // The information the sweep brings, against the map this strategy plans on;
                    // and, for the metrics, when each cell was first seen and its true state
                    // when last seen.
                    self.strategy_map(sweep.time)?;
                    self.truth.at(self.world, self.activity, self.map.geometry(), sweep.time);
                    let (pred, truth, book, slot) = (&self.pred, &self.truth.truth, &mut self.book, self.slot);
                    let mut bits = 0.0f64;
                    let stats = self.map.integrate_with(&sweep, |i, occupied| {
                        let p = pred[i] as f64;
                        bits -= if occupied { p } else { 1.0 - p }.log2();
                        book.observed(i, truth[i], slot);
                    })?;
                    self.summary.sweeps += 1;
                    if let Some(tour) = &mut self.tour {
                        tour.sweeps += 1;
                        tour.info_bits += bits;
                    }
                    // The sweep, then what it did to the map (a replay checks the digest there).
                    if self.sink.enabled() {
                        let fov = &self.cfg.robot.sensor.fov;
                        let data = events::SweepData {
                            time: sweep.time,
                            origin: sweep.origin,
                            pan: self.steps.0 as u32,
                            tilt: self.steps.1 as u32,
                            tilt_min_deg: fov.tilt_min_deg,
                            tilt_max_deg: fov.tilt_max_deg,
                            range: fov.range,
                            ranges,
                        };
                        self.send(Emitted::Sweep { at: t, data });
                    }
                    self.emit(Event::MapUpdated { time: t, stats, digest: self.map.digest() });
                }
                self.next_goal = g + 1;
                self.go_on(t);
            }
            Step::AtDock => {
                if let Some(mut tour) = self.tour.take() {
                    if let Some(snap) = self.snapshot.take() {
                        self.map.states(&mut self.states)?;
                        tour.changes = snap.changes(&self.states, &self.book.truth_at_obs);
                    }
                    self.record.tours.push(tour);
                }
                let d = self.world.file.office.dock;
                self.pos = [d[0], d[1]];
                self.emit(Event::Docked { time: t, battery: self.battery.fraction() });
                let power_w = self.robot().charge_w;
                self.emit(Event::Charging { time: t, battery: self.battery.fraction(), power_w });
            }
        }
        Ok(())
    }

    /// Fills `pred` with the map this strategy plans on at `t`: predicted (ST) or last observed (SO).
    fn strategy_map(&mut self, t: SimTime) -> Result<(), crate::map::MapError> {
        match self.strategy {
            Strategy::St => self.map.predict(t, &mut self.pred),
            Strategy::So => self.map.observed(&mut self.pred),
        }
    }

    /// The model error at `t` (the robot's own map against the visible truth, on the cells it
    /// has observed), the map recorded for scoring after the run, and every hour Table I.
    fn measure(&mut self, t: SimTime) -> Result<(), crate::map::MapError> {
        self.strategy_map(t)?;
        self.record.slots.push(t, &self.pred);
        if self.map.observed_cells() == 0 {
            return Ok(());
        }
        self.truth.at(self.world, self.activity, self.map.geometry(), t);
        let (mut wrong, mut observed) = (0u64, 0u64);
        let first = &self.book.first_seen;
        for (i, &v) in self.truth.visible.iter().enumerate() {
            if v != metrics::HIDDEN && first[i] < self.slot {
                observed += 1;
                wrong += u64::from((self.pred[i] > 0.5) != (v == metrics::SURFACE));
            }
        }
        self.record.errors.push(SlotError { time: t, wrong, observed });
        if self.sink.enabled() {
            let geom = *self.map.geometry();
            let cells = self.map.periodic_occupied(&self.pred).into_iter().map(|c| geom.center(c)).collect();
            self.send(Emitted::Predicted { time: t, size: geom.resolution, cells });
        }
        let error = SlotError { time: t, wrong, observed }.error();
        self.emit(Event::MetricsEvaluated { time: t, wrong, observed, error });
        if t.time_of_day_ms() % crate::kernel::HOUR_MS == 0 {
            for (k, loc) in self.locations.iter().enumerate() {
                let n = loc.cells.len().max(1) as f64;
                let predicted = loc.cells.iter().map(|&i| self.pred[i] as f64).sum::<f64>() / n;
                let present = crate::world::kind::Kind::Workplace.in_use(self.activity.state(loc.column, t).0);
                self.record.table1[k].push(Table1Sample { time: t, predicted, present });
            }
        }
        Ok(())
    }

    /// The plan for time `t`, on this strategy's map.
    fn plan(&mut self, t: SimTime) -> Result<Plan, crate::map::MapError> {
        Ok(self.plan_field(t, false)?.0)
    }

    /// The plan for time `t`, and with `field` the E of every reachability cell (0 where
    /// p_reach = 0): the gain field.
    fn plan_field(&mut self, t: SimTime, field: bool) -> Result<(Plan, Option<Vec<f32>>), crate::map::MapError> {
        self.strategy_map(t)?;
        self.tree.info_map(&self.pred, self.cfg.robot.sensor.fov.occupied_threshold, &mut self.info);
        let p = self.cfg.planner.clone();
        let planner = Planner { tree: &self.tree, height: self.cfg.robot.sensor.fov.height, config: p.clone() };
        let (cells, points, e) = planner.field_cells(&self.info, &self.reach, self.cfg.robot.threads())?;
        let grid = field.then(|| {
            let mut g = vec![0.0f32; self.reach.len()];
            for (&c, &v) in cells.iter().zip(&e) {
                g[c] = v as f32;
            }
            g
        });
        Ok((crate::explore::choose(&points, e, p.goals, p.suppression_radius), grid))
    }

    /// The share of the information expected at `goals` (on the plan's information map, with
    /// `states` the map's states) that comes from cells never observed.
    fn unknown_share(&self, goals: &[[f64; 2]]) -> Result<f64, crate::map::MapError> {
        let mut masked = self.info.clone();
        masked.keep_only(self.map.geometry(), |i| self.states[i] == crate::map::CellState::Unknown);
        let h = self.cfg.robot.sensor.fov.height;
        let (mut all, mut unknown) = (0.0, 0.0);
        for g in goals {
            all += self.tree.gain(&self.info, [g[0], g[1], h])?;
            unknown += self.tree.gain(&masked, [g[0], g[1], h])?;
        }
        Ok(if all > 0.0 { unknown / all } else { f64::NAN })
    }

    /// At midnight: E_G at the start of each slot allotted today, and the day's tours drawn in
    /// proportion to it.
    fn make_schedule(&mut self, t: SimTime, first: u32, per_day: u32) -> Result<(), crate::map::MapError> {
        let e = self.cfg.experiment.clone();
        let slots: Vec<u32> = (first..first + per_day)
            .filter(|s| s % e.allotted_every_slots == self.offset % e.allotted_every_slots)
            .collect();
        let mut e_g = Vec::with_capacity(slots.len());
        for &s in &slots {
            let at = SimTime(s as i64 * e.slot_minutes as i64 * MINUTE_MS);
            // SO plans on the last observed map, which does not depend on the time planned for:
            // at midnight every slot's plan is the same, so it is made once.
            let same = self.strategy == Strategy::So && !e_g.is_empty();
            let v = if same { e_g[0] } else { self.plan(at)?.e_g };
            e_g.push(v);
        }
        let chosen: Vec<u32> =
            schedule(&e_g, e.tours_per_day, &mut self.schedule_rng).into_iter().map(|i| slots[i]).collect();
        self.emit(Event::ScheduleMade { time: t, slots, e_g, chosen: chosen.clone() });
        self.tours = chosen;
        Ok(())
    }

    /// Drives to goal `g` along `p`.
    fn drive(&mut self, t: SimTime, g: usize, p: crate::robot::nav::Path) {
        let r = self.robot().clone();
        let secs = p.length / r.speed;
        self.battery.drain(r.draw_w, secs);
        self.summary.driven_m += p.length;
        self.emit(Event::NavigationStarted {
            time: t,
            goal: g,
            from: self.pos,
            to: self.goals[g],
            path: turning_points(&p.points),
            length: p.length,
            duration_s: secs,
        });
        self.queue.schedule(t + Self::secs(secs), Step::Arrived(g));
    }

    /// The next goal that still fits before the slot ends, or home.
    fn go_on(&mut self, t: SimTime) {
        let r = self.robot().clone();
        let dock = self.world.file.office.dock;
        let home = [dock[0], dock[1]];
        let nav = self.nav(t);
        if self.next_goal < self.goals.len() {
            let g = self.next_goal;
            // Will it fit: drive there, sweep, drive home, dock (straight lines are lower bounds;
            // the path there is known).
            match nav.path(self.pos, self.goals[g]) {
                Some(p) => {
                    let back = nav.path(self.goals[g], home).map_or_else(|| dist(self.goals[g], home), |b| b.length);
                    let need = (p.length + back) / r.speed + r.sweep_s + r.dock_s;
                    if t + Self::secs(need) <= self.slot_end {
                        self.drive(t, g, p);
                        return;
                    }
                    let dropped: Vec<usize> = (g..self.goals.len()).collect();
                    self.summary.dropped_goals += dropped.len() as u32;
                    self.emit(Event::GoalsDropped { time: t, goals: dropped });
                    self.next_goal = self.goals.len();
                }
                None => {
                    self.summary.blocked += 1;
                    self.emit(Event::GoalBlocked { time: t, goal: g, retry: true });
                    self.queue.schedule(t + Self::secs(r.blocked_wait_s), Step::Retry(g));
                    return;
                }
            }
        }
        // Home.
        let len = nav.path(self.pos, home).map_or_else(|| dist(self.pos, home), |p| p.length);
        let secs = len / r.speed;
        self.battery.drain(r.draw_w, secs + r.dock_s);
        self.summary.driven_m += len;
        self.queue.schedule(t + Self::secs(secs + r.dock_s), Step::AtDock);
    }

    /// A `MapDigest` event: the map's digest now, for replays to check against.
    fn log_digest(&mut self, t: SimTime) {
        let (digest, cells_observed) = (self.map.digest(), self.map.observed_cells() as u64);
        self.emit(Event::MapDigest { time: t, digest, cells_observed });
        if self.sink.enabled() {
            let geom = *self.map.geometry();
            let cells = self.map.occupied_cells(t).into_iter().map(|(c, p)| (geom.center(c), p)).collect();
            self.send(Emitted::MapCells { time: t, size: geom.resolution, cells });
        }
    }

    /// An event: kept, and given to the sink.
    fn emit(&mut self, e: Event) {
        if self.sink.enabled() {
            self.send(Emitted::Event(e.clone()));
        }
        self.events.push(e);
    }

    /// Gives the sink an item (after an error of the sink, nothing more).
    fn send(&mut self, item: Emitted) {
        if self.sink_error.is_none() {
            if let Err(e) = self.sink.emit(&self.name, item) {
                self.sink_error = Some(e);
            }
        }
    }

    /// A `WorldChanged` event when an object's state or the door changed since the last.
    fn tell_world(&mut self, t: SimTime) {
        let objects = self.world.file.objects_by_column();
        let mut changed = Vec::new();
        let first = self.world_states.is_empty();
        if first {
            self.world_states = vec![u8::MAX; objects.len()];
        }
        for (c, o) in objects.iter().enumerate() {
            let (state, _) = self.activity.state(c, t);
            if self.world_states[c] != state {
                self.world_states[c] = state;
                changed.push(events::ObjectState { column: c as u32, name: o.name.clone(), state });
            }
        }
        let door_open = self.activity.door_open(t);
        if !changed.is_empty() || self.door_open != Some(door_open) {
            self.door_open = Some(door_open);
            self.emit(Event::WorldChanged { time: t, changed, door_open });
        }
    }

    /// The end-of-run summary: the map against the visible truth at the last event's time.
    fn finish(&mut self) {
        let t = self.events.last().map_or(SimTime::EPOCH, |e| e.time());
        self.log_digest(t);
        let geom = *self.map.geometry();
        self.truth.at(self.world, self.activity, &geom, t);
        let mut pred = vec![0.0f32; geom.len()];
        let mut states = vec![crate::map::CellState::Unknown; geom.len()];
        if self.map.predict(t, &mut pred).is_ok() && self.map.states(&mut states).is_ok() {
            let (mut n, mut st, mut so) = (0usize, 0usize, 0usize);
            for (i, &v) in self.truth.visible.iter().enumerate() {
                if states[i] == crate::map::CellState::Unknown || v == metrics::HIDDEN {
                    continue;
                }
                let occ = v == metrics::SURFACE;
                n += 1;
                st += usize::from((pred[i] > 0.5) != occ);
                so += usize::from((states[i] == crate::map::CellState::Occupied) != occ);
            }
            self.summary.cells_observed = self.map.observed_cells();
            self.summary.map_bytes = self.map.memory_bytes();
            self.summary.mixed_cells = self.map.mixed_cells();
            self.summary.periodic_cells = self.map.periodic_cells();
            self.summary.histories = self.map.histories();
            self.summary.st_error = st as f64 / n.max(1) as f64;
            self.summary.so_error = so as f64 / n.max(1) as f64;
        }
        self.summary.scenes_voxelized = self.truth.made;
        self.record.slots.first_seen = self.book.first_seen.clone();
    }
}

/// The points of a path where it turns (and its two ends).
fn turning_points(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        if i > 0 && i + 1 < points.len() {
            let (a, b) = (points[i - 1], points[i + 1]);
            let cross = (p[0] - a[0]) * (b[1] - p[1]) - (p[1] - a[1]) * (b[0] - p[0]);
            let scale = (p[0] - a[0]).hypot(p[1] - a[1]) * (b[0] - p[0]).hypot(b[1] - p[1]);
            if cross.abs() <= 1e-9 * scale {
                continue;
            }
        }
        out.push(p);
    }
    out
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Config {
        let mut c = Config::default();
        c.experiment.days = 1;
        c.experiment.allotted_every_slots = 8;
        c.experiment.tours_per_day = 6;
        c.planner.goals = 3;
        c.robot.sensor.rays = 4000;
        c.map.resolution = 0.2;
        c.map.size = [80, 60, 15];
        c.map.origin = [-5.5, 1.0, -0.2];
        c
    }

    fn run(c: &Config) -> (Vec<Event>, Summary) {
        let world = World::new(c.world_file().unwrap());
        let activity = c.activity(&world).unwrap();
        let mut r = Run::new(c, &world, &activity).unwrap();
        r.run().unwrap();
        (r.events, r.summary)
    }

    #[test]
    fn the_same_seed_gives_the_same_day_and_another_seed_another() {
        let c = small();
        let (a, sa) = run(&c);
        let (b, _) = run(&c);
        assert_eq!(a, b);
        assert!(sa.tours == 6 && sa.sweeps > 10, "{sa:?}");
        let mut c2 = small();
        c2.experiment.seed = 2;
        let (d, _) = run(&c2);
        assert_ne!(a, d);
        // Events come in time order.
        assert!(a.windows(2).all(|w| w[0].time() <= w[1].time()));
    }

    #[test]
    fn a_two_day_experiment_is_deterministic_and_measures_day_two() {
        let mut c = small();
        c.experiment.days = 2;
        let world = World::new(c.world_file().unwrap());
        let activity = c.activity(&world).unwrap();
        let go =
            || run_experiment(&c, &world, &activity, &[Strategy::St, Strategy::So], |_, _| {}, &mut NullSink).unwrap();
        let (a, b) = (go(), go());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.record, y.record);
            assert_eq!(x.events, y.events);
        }
        let analysis = report::Analysis::new(&a, &c, "test");
        let day2 = &analysis.day_rows()[1];
        let (st, so) = (day2.st.unwrap().error, day2.so.unwrap().error);
        assert!(st.is_finite() && so.is_finite() && st > 0.0 && so > 0.0, "{day2:?}");
        // Both scored on the same cells.
        for (x, y) in a[0].scores.iter().zip(&a[1].scores) {
            assert_eq!((x.time, x.cells, x.dynamic_cells), (y.time, y.cells, y.dynamic_cells));
        }
        // One seed: no claim on a difference is judged.
        let claims = analysis.claims();
        assert!(
            claims.iter().filter(|c| c.id.starts_with("error")).all(|c| c.verdict == aggregate::Verdict::NotComparable),
            "{claims:?}"
        );
        // The two robots share the office's timeline but not their random draws.
        assert_ne!(a[0].events, a[1].events);
    }

    #[test]
    fn the_sink_gets_every_robot_stream_in_time_order_and_changes_nothing() {
        let c = small();
        let world = World::new(c.world_file().unwrap());
        let activity = c.activity(&world).unwrap();
        let both = [Strategy::St, Strategy::So];
        let quiet = run_experiment(&c, &world, &activity, &both, |_, _| {}, &mut NullSink).unwrap();
        let mut sink = events::sink::VecSink::default();
        let told = run_experiment(&c, &world, &activity, &both, |_, _| {}, &mut sink).unwrap();
        let items = sink.0;
        assert!(items.windows(2).all(|w| w[0].1.time() <= w[1].1.time()), "merged in time order");
        for (q, r) in quiet.iter().zip(&told) {
            assert_eq!(q.record, r.record);
            assert_eq!(q.events, r.events);
            let name = r.strategy.name().to_lowercase();
            let mine: Vec<&Emitted> = items.iter().filter(|(n, _)| *n == name).map(|(_, i)| i).collect();
            let evs: Vec<Event> =
                mine.iter().filter_map(|i| if let Emitted::Event(e) = i { Some(e.clone()) } else { None }).collect();
            assert_eq!(evs, r.events);
            let count = |f: fn(&Emitted) -> bool| mine.iter().filter(|i| f(i)).count();
            assert_eq!(count(|i| matches!(i, Emitted::Sweep { .. })), r.summary.sweeps as usize);
            let digests = r.events.iter().filter(|e| matches!(e, Event::MapDigest { .. })).count();
            assert_eq!(count(|i| matches!(i, Emitted::MapCells { .. })), digests);
            let plans = r.events.iter().filter(|e| matches!(e, Event::PlanMade { .. })).count();
            assert_eq!(count(|i| matches!(i, Emitted::Grid { .. })), 2 * plans, "reachability and gain");
            assert_eq!(count(|i| matches!(i, Emitted::Predicted { .. })), r.record.errors.len());
            for e in &r.events {
                if let Event::NavigationStarted { from, to, path, .. } = e {
                    assert!(path.len() >= 2 && path[0] == *from && path[path.len() - 1] == *to, "{e:?}");
                }
            }
            assert!(r.events.iter().any(|e| matches!(e, Event::WorldChanged { .. })));
            let metrics = r.events.iter().filter(|e| matches!(e, Event::MetricsEvaluated { .. })).count();
            assert_eq!(metrics, r.record.errors.len());
        }
    }

    /// A sink that fails stops the run with its error.
    #[test]
    fn a_failing_sink_stops_the_run() {
        struct Broken(usize);
        impl EventSink for Broken {
            fn emit(&mut self, _: &str, _: Emitted) -> Result<(), events::sink::SinkError> {
                self.0 += 1;
                if self.0 > 10 {
                    return Err(events::sink::SinkError("disk full".into()));
                }
                Ok(())
            }
        }
        let c = small();
        let world = World::new(c.world_file().unwrap());
        let activity = c.activity(&world).unwrap();
        let e = run_experiment(&c, &world, &activity, &[Strategy::St], |_, _| {}, &mut Broken(0)).unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
    }

    #[test]
    fn a_goal_under_a_person_is_blocked_then_reported_failed() {
        // A bare 10 × 6 m room with one sofa seat in its middle, taken from 01:00.
        let text = r#"
            [office]
            name = "test room"
            min = [0.0, 0.0]
            max = [10.0, 6.0]
            height = 3.0
            dock = [1.0, 1.0, 0.0]
            door = { min = [9.0, -0.1, 0.0], max = [9.9, 0.0, 2.0] }
            [[solid]]
            name = "floor"
            min = [0.0, 0.0, -0.1]
            max = [10.0, 6.0, 0.0]
            [[object]]
            name = "seat"
            kind = "sofa_seat"
            column = 0
            poses = [[50.0, 50.0, 0.0, 0.0], [5.0, 3.0, 0.0, 0.0]]
            errors = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
        "#;
        let world = World::new(crate::world::WorldFile::parse(text, "test").unwrap());
        let mut activity =
            Activity { timelines: vec![Vec::new()], door: Vec::new(), end: SimTime(crate::kernel::DAY_MS) };
        let mut rng = Seeds::new(1).stream("t");
        activity.push(&world.file, 0, SimTime(crate::kernel::HOUR_MS), 1, &mut rng);
        let mut c = small();
        c.map.origin = [0.0, 0.0, -0.2];
        c.map.size = [50, 30, 15];
        let goal_run = |t: SimTime| {
            let mut r = Run::new(&c, &world, &activity).unwrap();
            r.goals = vec![[5.0, 3.0]];
            r.slot_end = t + 15 * MINUTE_MS;
            r.go_on(t);
            while let Some((t, s)) = r.queue.pop() {
                r.handle(t, s).unwrap();
            }
            (r.events, r.summary)
        };
        // Before anyone sits there, the goal is reached and swept.
        let (events, summary) = goal_run(SimTime(10 * MINUTE_MS));
        assert_eq!((summary.blocked, summary.failed_goals, summary.sweeps), (0, 0, 1), "{events:?}");
        // With a person on the seat: blocked, a wait, blocked again, reported failed, home.
        let (events, summary) = goal_run(SimTime(2 * crate::kernel::HOUR_MS));
        let blocked: Vec<&Event> = events.iter().filter(|e| matches!(e, Event::GoalBlocked { .. })).collect();
        assert_eq!(blocked.len(), 2, "{events:?}");
        assert_eq!(blocked[1].time().ms() - blocked[0].time().ms(), 30_000);
        assert!(events.iter().any(|e| matches!(e, Event::NavigationEnded { success: false, .. })));
        assert_eq!((summary.failed_goals, summary.sweeps), (1, 0));
        assert!(matches!(events.last(), Some(Event::Charging { .. })));
        assert!(matches!(events.iter().rev().nth(1), Some(Event::Docked { .. })));
    }
}
