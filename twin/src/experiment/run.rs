//! `Run`: one robot in one office, a discrete-event loop over the configured days. Each slot it
//! measures its map; at midnight its Scheduler draws the day's tours; a tour is a plan, the
//! Executioner's order of the goals, undocking, drives, blocked goals, sweeps folded into the 4D
//! map, and docking. Its stream of events and items for viewers is in its `telemetry` module.
//!
//! (Over 600 lines: the step handler is one state machine over `Run`'s private state, the robot's
//! and the referee's together; issue 18's Robot / Referee split divides it. A test of blocked
//! goals is here.)

mod state;
mod telemetry;

use super::metrics;
use super::records::{Record, SlotError, Summary, Table1Sample, TourRecord};
use super::{Config, Strategy};
use crate::explore::{Executioner, GainKind, Next, Plan, Planner, ReachabilityMap, Scheduler, Visibility};
use crate::kernel::{EventQueue, Seeds, SimTime, Stream, DAY_MS, MINUTE_MS};
use crate::map::{InfoMap, Map4D, RayTree};
use crate::robot::nav::NavMap;
use crate::robot::{Battery, RobotConfig};
use crate::world::activity::Activity;
use crate::world::{Scene, World};
use events::sink::{Emitted, EventSink, NullSink};
use events::Event;
use telemetry::turning_points;

/// The kernel's internal events.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
enum Step {
    Slot(u32),
    Undocked,
    Arrived(usize),
    Retry(usize),
    SweepDone(usize),
    AtDock,
}

/// What a run calls at every midnight inside it: (day, state, items emitted).
pub type MidnightHook<'a> = Box<dyn FnMut(u32, Vec<u8>, u64) + Send + 'a>;

/// One robot in one office, for a run.
pub struct Run<'a> {
    pub strategy: Strategy,
    /// The paper's Scheduler: the robot's slots, and the day's tours drawn among them.
    scheduler: Scheduler,
    /// The paper's Executioner: the tour's goals in order, and what to do next.
    exec: Executioner,
    pub record: Record,
    tour: Option<TourRecord>,
    /// The last-observed map at the start of the tour in progress.
    snapshot: Option<metrics::TourSnapshot>,
    /// The Table I locations.
    locations: Vec<metrics::Table1Location>,
    /// The office's truth and visible truth, remade when the scene changes.
    truth: metrics::TruthCache,
    /// Per cell, its true state at its last observation, and the slot it was first seen in.
    pub(super) book: metrics::Bookkeeping,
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
    reach: ReachabilityMap,
    tree: RayTree,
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
    /// Items given to the sink so far.
    emitted: u64,
    /// The next midnight (a day number) at which `on_midnight` is called.
    next_midnight: i64,
    /// Called at every midnight inside the run (day d >= 1), before the first step of day d,
    /// with d, the robot's state then ([`Run::save_state`]) and the items it had given its sink:
    /// what a checkpoint keeps.
    pub on_midnight: Option<MidnightHook<'a>>,
    /// The last plan's information map and gains: a cache (the gains of candidates with no
    /// change within the sensor's reach are the same bits), not part of the state.
    last_gains: crate::explore::LastGains,
    /// Per cell, the robot's sweeps that had it in view and those that resolved it (the
    /// observable gain's chance that a sweep resolves it).
    vis: Visibility,
    /// Per cell, the Table I location whose region holds it (+1; 0: none).
    table1_of: Vec<u8>,
    /// The referee's noise-free direction grid for the census (pan, tilt steps).
    census_dirs: (Vec<[f64; 3]>, usize, usize),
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
        let scheduler = Scheduler::new(
            e.allotted_every_slots,
            offset,
            e.tours_per_day,
            e.slot_minutes,
            seeds.stream(&format!("explore.schedule.{name}")),
        )
        .with_kind(e.scheduler);
        let mut table1_of = vec![0u8; n];
        for (k, loc) in locations.iter().enumerate() {
            for &i in &loc.cells {
                table1_of[i] = k as u8 + 1;
            }
        }
        let days = e.days.max(0) as usize;
        let mut office_changes = vec![0u32; days * 24];
        let hour_of = |t: SimTime| (t.ms().max(0) / crate::kernel::HOUR_MS) as usize;
        for c in activity.timelines.iter().flatten().map(|c| c.time).chain(activity.door.iter().map(|d| d.0)) {
            if let Some(h) = office_changes.get_mut(hour_of(c)) {
                *h += 1;
            }
        }
        let (cp, ct) = r.sensor.fov.steps_for(20_000);
        let census_dirs = (r.sensor.fov.directions(cp, ct), cp, ct);
        Ok(Run {
            strategy,
            scheduler,
            exec: Executioner::default(),
            record: Record {
                table1: vec![Vec::new(); locations.len()],
                table1_columns: locations.iter().map(|l| l.column).collect(),
                table1_observations: vec![vec![0; days]; locations.len()],
                office_changes,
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
            reach,
            tree,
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
            emitted: 0,
            next_midnight: 1,
            on_midnight: None,
            last_gains: Default::default(),
            vis: Visibility::new(n),
            table1_of,
            census_dirs,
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
        crate::explore::ms(s)
    }

    fn home(&self) -> [f64; 2] {
        let d = self.world.file.office.dock;
        [d[0], d[1]]
    }

    /// When the next step is due (none: the run is over).
    pub(super) fn next_time(&mut self) -> Option<SimTime> {
        self.queue.peek_time()
    }

    /// Runs every slot of the configured days.
    pub fn run(&mut self) -> Result<(), crate::map::MapError> {
        self.run_with(|_| {})
    }

    /// Runs every slot, calling `slot_done(slot)` as each slot starts.
    pub fn run_with(&mut self, slot_done: impl FnMut(u32)) -> Result<(), crate::map::MapError> {
        self.start();
        self.resume_with(slot_done)
    }

    /// Goes on from the state the run is in (after [`Run::restore_state`]: from its checkpoint)
    /// to the end, calling `slot_done(slot)` as each slot starts.
    pub fn resume_with(&mut self, mut slot_done: impl FnMut(u32)) -> Result<(), crate::map::MapError> {
        let days = self.cfg.experiment.days;
        while let Some(t) = self.queue.peek_time() {
            while self.on_midnight.is_some() && self.next_midnight < days && t.ms() >= self.next_midnight * DAY_MS {
                let day = self.next_midnight as u32;
                self.next_midnight += 1;
                let state = self.save_state();
                let emitted = self.emitted;
                if let Some(hook) = self.on_midnight.as_mut() {
                    hook(day, state, emitted);
                }
            }
            self.step(&mut slot_done)?;
        }
        self.finish();
        match self.sink_error.take() {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    /// Schedules every slot of the configured days.
    pub(super) fn start(&mut self) {
        let e = &self.cfg.experiment;
        let slots = e.slots() as u32;
        for s in 0..slots {
            self.queue.schedule(SimTime(s as i64 * e.slot_minutes as i64 * MINUTE_MS), Step::Slot(s));
        }
    }

    /// Handles the next step; false when there is none.
    pub(super) fn step(&mut self, slot_done: &mut impl FnMut(u32)) -> Result<bool, crate::map::MapError> {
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

    #[expect(
        clippy::too_many_lines,
        reason = "one arm per step of the discrete-event kernel; the Robot / Referee split (issue 18) divides it"
    )]
    fn handle(&mut self, t: SimTime, step: Step) -> Result<(), crate::map::MapError> {
        match step {
            Step::Slot(s) => {
                self.slot = s;
                let e = &self.cfg.experiment;
                let per_day = e.slots_per_day();
                self.tell_world(t);
                self.measure(t)?;
                if s % per_day == 0 && s > 0 {
                    self.log_digest(t);
                }
                if s % per_day == 0 {
                    self.make_schedule(t, s, per_day)?;
                }
                let tour = self.scheduler.is_tour(s) && self.battery.fraction() > 0.2;
                let e = &self.cfg.experiment;
                let slot_end = t + e.slot_minutes as i64 * MINUTE_MS;
                self.exec.idle(slot_end);
                if tour {
                    let (plan, gain) = self.plan_field(t, self.sink.enabled())?;
                    self.emit(Event::PlanMade { time: t, goals: plan.goals.clone(), e: plan.e.clone(), e_g: plan.e_g });
                    self.map.states(&mut self.states)?;
                    let census = self.census(t, &plan.goals);
                    let never = census.never_observed();
                    self.tour = Some(TourRecord {
                        start: t,
                        e_g: plan.e_g,
                        sweeps: 0,
                        changes: Default::default(),
                        info_bits: 0.0,
                        unknown_share: if census.total() > 0.0 { never / census.total() } else { f64::NAN },
                        census,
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
                    self.exec.begin(self.home(), &plan.goals, slot_end);
                }
                self.emit(Event::SlotStarted { time: t, slot: s, tour, goals: self.exec.goals().to_vec() });
                // Charging since the last tour.
                if let Some(Event::Docked { time, .. }) =
                    self.events.iter().rev().find(|e| matches!(e, Event::Docked { .. }))
                {
                    let since = (t.ms() - time.ms()).max(0) as f64 / 1000.0;
                    let w = self.robot().charge_w;
                    self.battery.charge(w, since);
                }
                if tour && !self.exec.goals().is_empty() {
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
                let goal = self.exec.goals()[g];
                if let Some(p) = nav.path(self.pos, goal) {
                    self.drive(t, g, &p);
                } else {
                    self.reach.record(goal, false);
                    self.emit(Event::GoalBlocked { time: t, goal: g, retry: false });
                    self.emit(Event::NavigationEnded { time: t, goal: g, success: false });
                    self.summary.failed_goals += 1;
                    self.exec.done(g);
                    self.go_on(t);
                }
            }
            Step::Arrived(g) => {
                self.pos = self.exec.goals()[g];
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
                    let (vis, table1_of) = (&mut self.vis, &self.table1_of);
                    // The sweeps' counts per cell feed the observable gain only: with the paper's,
                    // nothing reads them, and they are not kept.
                    let counting = self.cfg.planner.gain == GainKind::Observable;
                    let mut seen_locations = [false; 256];
                    if counting {
                        vis.begin_sweep();
                    }
                    let mut bits = 0.0f64;
                    let stats = self.map.integrate_with(&sweep, |i, occupied| {
                        let p = pred[i] as f64;
                        bits += crate::map::fremen::surprisal(p, occupied);
                        book.observed(i, truth[i], slot);
                        if counting {
                            vis.resolved(i);
                        }
                        seen_locations[table1_of[i] as usize] = true;
                    })?;
                    // The cells the tour's plan expected this sweep to see: in view, resolved or
                    // not (on the plan's information map: which cells stop rays).
                    if counting && !self.info.is_empty() && self.tree.check(&self.info).is_ok() {
                        let vis = &mut self.vis;
                        self.tree.visit(&self.info, sweep.origin, |i| vis.in_view(i));
                    }
                    let day = sweep.time.day().max(0) as usize;
                    for (k, obs) in self.record.table1_observations.iter_mut().enumerate() {
                        if seen_locations[k + 1] {
                            if let Some(d) = obs.get_mut(day) {
                                *d += 1;
                            }
                        }
                    }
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
                self.exec.done(g);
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
                let predicted = loc.authors_reading(&self.pred);
                let person = loc.person_reading(&self.pred);
                let present = loc.present(self.activity, t);
                self.record.table1[k].push(Table1Sample { time: t, predicted, person, present });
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
        let fov = &self.cfg.robot.sensor.fov;
        let weights = match self.cfg.planner.gain {
            GainKind::Paper => None,
            GainKind::Observable => Some(self.vis.weights()),
        };
        let planner = Planner { tree: &self.tree, height: fov.height, config: self.cfg.planner.clone(), weights };
        let threads = self.cfg.robot.threads();
        let (plan, cells, e) = planner.plan_on_reusing(
            &self.pred,
            fov.occupied_threshold,
            &mut self.info,
            &self.reach,
            threads,
            Some(&mut self.last_gains),
        )?;
        let grid = field.then(|| {
            let mut g = vec![0.0f32; self.reach.len()];
            for (&c, &v) in cells.iter().zip(&e) {
                g[c] = v as f32;
            }
            g
        });
        Ok((plan, grid))
    }

    /// The referee's census of the plan just made for `t` at `goals` (on the plan's information
    /// map, with `states` the map's states): where the information it expects comes from.
    fn census(&mut self, t: SimTime, goals: &[[f64; 2]]) -> metrics::Census {
        let geom = *self.map.geometry();
        self.truth.at(self.world, self.activity, &geom, t);
        let scene = self.scene(t);
        let (dirs, pan, tilt) = &self.census_dirs;
        metrics::census(
            &self.tree,
            &self.info,
            &geom,
            &self.states,
            &self.truth,
            &scene,
            &self.cfg.robot.sensor.fov,
            (dirs, *pan, *tilt),
            goals,
        )
    }

    /// At midnight, the Scheduler: E_G at the start of each slot allotted today, and the day's
    /// tours drawn in proportion to it. SO plans on the last observed map, which does not depend
    /// on the time planned for: every slot's plan is the same, so it is made once.
    fn make_schedule(&mut self, t: SimTime, first: u32, per_day: u32) -> Result<(), crate::map::MapError> {
        let slots = self.scheduler.allotted(first, per_day);
        let mut e_g: Vec<f64> = Vec::with_capacity(slots.len());
        for &s in &slots {
            let v = match e_g.first() {
                Some(&v) if self.strategy == Strategy::So => v,
                _ => self.plan(self.scheduler.start_of(s))?.e_g,
            };
            e_g.push(v);
        }
        let day = self.scheduler.draw(slots, e_g);
        self.emit(Event::ScheduleMade { time: t, slots: day.slots, e_g: day.e_g, chosen: day.chosen });
        Ok(())
    }

    /// Drives to goal `g` along `p`.
    fn drive(&mut self, t: SimTime, g: usize, p: &crate::robot::nav::Path) {
        let r = self.robot().clone();
        let secs = p.length / r.speed;
        self.battery.drain(r.draw_w, secs);
        self.summary.driven_m += p.length;
        self.emit(Event::NavigationStarted {
            time: t,
            goal: g,
            from: self.pos,
            to: self.exec.goals()[g],
            path: turning_points(&p.points),
            length: p.length,
            duration_s: secs,
        });
        self.queue.schedule(t + Self::secs(secs), Step::Arrived(g));
    }

    /// What the Executioner says to do next, carried out: drive to the next goal that still
    /// fits before the slot ends, wait at a blocked one, or go home.
    fn go_on(&mut self, t: SimTime) {
        let r = self.robot().clone();
        let nav = self.nav(t);
        match self.exec.next(t, self.pos, self.home(), &nav, &r) {
            Next::Drive { goal, path } => self.drive(t, goal, &path),
            Next::Blocked { goal } => {
                self.summary.blocked += 1;
                self.emit(Event::GoalBlocked { time: t, goal, retry: true });
                self.queue.schedule(t + Self::secs(r.blocked_wait_s), Step::Retry(goal));
            }
            Next::Home { dropped, length } => {
                if !dropped.is_empty() {
                    self.summary.dropped_goals += dropped.len() as u32;
                    self.emit(Event::GoalsDropped { time: t, goals: dropped });
                }
                let secs = length / r.speed;
                self.battery.drain(r.draw_w, secs + r.dock_s);
                self.summary.driven_m += length;
                self.queue.schedule(t + Self::secs(secs + r.dock_s), Step::AtDock);
            }
        }
    }

    /// The end-of-run summary: the map against the visible truth at the last event's time.
    pub(super) fn finish(&mut self) {
        let t = self.events.last().map_or(SimTime::EPOCH, events::Event::time);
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

#[cfg(test)]
mod tests {
    use super::*;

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
        let mut c = crate::experiment::tests::small();
        c.map.origin = [0.0, 0.0, -0.2];
        c.map.size = [50, 30, 15];
        let goal_run = |t: SimTime| {
            let mut r = Run::new(&c, &world, &activity).unwrap();
            r.exec.begin(r.home(), &[[5.0, 3.0]], t + 15 * MINUTE_MS);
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
