//! `Run`: the discrete-event kernel of one robot in one office over the configured days. It holds
//! the [`Robot`] (what the robot knows and does), the [`Referee`] (the truth and the records,
//! watching the robot through [`Watch`]), the office the robot senses through [`Senses`], the
//! event queue and the robot's stream (`telemetry`). Each slot the referee measures the robot's
//! belief; at midnight the robot's Scheduler draws the day's tours; a tour is a plan, the
//! Executioner's order of the goals, undocking, drives, blocked goals, sweeps folded into the
//! robot's 4D map, and docking. A test of blocked goals is here.

mod referee;
mod robot;
mod state;
mod telemetry;

pub use referee::{Observer, Referee, Tally, Watch};
pub use robot::{Robot, Sensed, Senses};
pub use state::StateError;

use super::records::{Record, StrategyResult, Summary};
use super::RunError;
use super::{Config, Strategy};
use crate::explore::Next;
use crate::kernel::{streams, EventQueue, Seeds, SimTime, Stream};
use crate::robot::nav::{NavMap, Path};
use crate::robot::RobotConfig;
use crate::world::activity::Activity;
use crate::world::World;
use events::sink::{Emitted, EventSink};
use events::Event;
use telemetry::{turning_points, Telemetry};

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

/// What a run calls at the slot starts inside it where something is kept: (slot, at a
/// checkpoint the state and the items emitted, at a midnight the records split off since the
/// last and the heap bytes of the robot's map).
pub type SlotHook<'a> = Box<
    dyn FnMut(u32, Option<(super::SavedState, u64)>, Option<super::records::DayRecords>, Option<usize>) + Send + 'a,
>;

/// An obstacle map, with the boxes and the bits of the robot's grid step and radius it was made for.
type KeptNav = (Vec<crate::world::Placed>, [u64; 2], NavMap);

/// The office as the robot's senses meet it: the world at the time asked.
struct Office<'a> {
    world: &'a World,
    activity: &'a Activity,
    /// The sweeps taken from each origin lately: only the rays the office's changes can reach
    /// are cast again (the same ranges).
    sensed: std::cell::RefCell<crate::world::recast::SensorMemo>,
    /// The last obstacle map made, with the boxes and the robot's grid and radius it was made
    /// for: most tours set off in a scene met before (the same map).
    nav: std::cell::RefCell<Option<KeptNav>>,
}

impl Senses for Office<'_> {
    fn depth(
        &self,
        t: SimTime,
        robot: &RobotConfig,
        position: [f64; 2],
        dirs: &std::sync::Arc<[[f64; 3]]>,
        noise: &mut Stream,
    ) -> Vec<u16> {
        let scene = self.world.scene_at(self.activity, t);
        self.sensed.borrow_mut().ranges(&robot.sensor, &scene, position, dirs, noise, robot.threads())
    }

    fn obstacles(&self, t: SimTime, robot: &RobotConfig) -> NavMap {
        let o = &self.world.file.office;
        let scene = self.world.scene_at(self.activity, t);
        let key = [robot.nav_resolution.to_bits(), robot.radius.to_bits()];
        let mut nav = self.nav.borrow_mut();
        match &*nav {
            Some((boxes, k, map)) if *boxes == scene.boxes && *k == key => map.clone(),
            _ => {
                let map = NavMap::new(&scene.boxes, o.min, o.max, robot.nav_resolution, robot.radius);
                *nav = Some((scene.boxes.clone(), key, map.clone()));
                map
            }
        }
    }
}

/// The least room a state is serialized into (33 MiB): a buffer this large is, for glibc's
/// malloc, above the largest threshold it serves from a thread's arena (32 MiB on 64-bit), so it
/// comes from pages of its own that go back to the system when the buffer is freed (after the
/// checkpoint is written). A smaller one, taken from and given back to the robot's arena, stayed
/// resident there: 40 days of generated life read 499.1 MB at day 30 with states in rooms of
/// their own size, 424.9 MB with this room, 404.7 MB with no checkpoints (the same results).
/// Pages never written are never resident.
const STATE_ROOM: usize = 33 << 20;

/// One robot in one office, for a run: the kernel between the robot, the office and the referee.
pub struct Run<'a> {
    cfg: &'a Config,
    office: Office<'a>,
    queue: EventQueue<Step>,
    /// What the robot knows and does.
    pub(super) robot: Robot,
    /// The truth and the records, watching the robot.
    pub(super) referee: Referee<'a>,
    tel: Telemetry<'a>,
    /// The slot in progress.
    slot: u32,
    /// The sweep taken, until it is folded in.
    pending_sweep: Option<Sensed>,
    /// The next slot start (inside the run) not yet passed, where `on_slot` and `stop` look.
    next_slot: u32,
    /// The size of the last state saved: the room the next one is serialized into.
    state_len: usize,
    /// Called before the first step of a slot inside the run: at every midnight with the records
    /// split off the referee's since the last (a run with a hook keeps only the current day's
    /// records), at every checkpoint (each `every` slots, and where a stop is agreed) with the
    /// robot's state then ([`Run::save_state_into`]) and the items it had given its sink.
    on_slot: Option<(u32, SlotHook<'a>)>,
    /// Asked at every slot start: the run checkpoints and stops where it says (this robot's
    /// index in it).
    stop: Option<(&'a crate::experiment::checkpoint::Stop, usize)>,
    /// The folder its states are spilled to at checkpoints (none: held in memory).
    spill: Option<std::path::PathBuf>,
}

impl<'a> Run<'a> {
    pub fn new(cfg: &'a Config, world: &'a World, activity: &'a Activity) -> Result<Self, RunError> {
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
    ) -> Result<Self, RunError> {
        let seeds = Seeds::new(cfg.experiment.seed);
        let name = strategy.name().to_lowercase();
        let r = &cfg.robot;
        let o = &world.file.office;
        let dock = [o.dock[0], o.dock[1]];
        // Candidate locations: the 0.5 m cells of the reachability map, whose prior is the static map.
        let building = NavMap::new(world.statics(), o.min, o.max, r.nav_resolution, r.radius);
        let streams = (seeds.robot_stream(streams::SCHEDULE, &name), seeds.robot_stream(streams::SENSOR, &name));
        let robot = Robot::new(cfg, strategy, offset, dock, (&building, o.min, o.max), streams)?;
        Ok(Run {
            cfg,
            office: Office { world, activity, sensed: Default::default(), nav: Default::default() },
            queue: EventQueue::new(SimTime::EPOCH),
            robot,
            referee: Referee::new(cfg, world, activity)?,
            tel: Telemetry::new(name),
            slot: 0,
            pending_sweep: None,
            next_slot: 1,
            state_len: 0,
            on_slot: None,
            stop: None,
            spill: None,
        })
    }

    /// Its stream goes to `sink`.
    pub fn set_sink(&mut self, sink: Box<dyn EventSink + Send + 'a>) {
        self.tel.sink = sink;
    }

    /// Its belief at every slot goes to `scorer`, as robot `k` of the run.
    pub fn set_scorer(&mut self, scorer: &'a super::scorer::Scorer, k: usize) {
        self.referee.scorer = Some((scorer, k));
    }

    /// The run, robot `k` of `stop`, checkpoints and stops at the slot start `stop` agrees on
    /// ([`RunError::Stopped`]).
    pub fn stop_when(&mut self, stop: &'a crate::experiment::checkpoint::Stop, k: usize) {
        self.stop = Some((stop, k));
    }

    /// `hook` is called at every midnight inside the run and at a checkpoint every `every` slots
    /// (0: none but a stop's; see [`SlotHook`]).
    pub fn on_slot(&mut self, every: u32, hook: SlotHook<'a>) {
        self.on_slot = Some((every, hook));
    }

    /// Its states at checkpoints are spilled to files of `dir` as they are serialized
    /// ([`super::spill`]), not held in memory until their checkpoint is written.
    pub fn spill_states_to(&mut self, dir: &std::path::Path) {
        self.spill = Some(dir.to_path_buf());
    }

    pub fn strategy(&self) -> Strategy {
        self.robot.strategy
    }

    /// The run keeps its events in memory (for [`Run::events`] and its result) when `keep`.
    pub fn keep_events(&mut self, keep: bool) {
        self.tel.keep = keep;
    }

    /// The events so far, when kept ([`Run::keep_events`]).
    pub fn events(&self) -> &[Event] {
        &self.tel.events
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The referee's record so far.
    pub fn record(&self) -> &Record {
        self.referee.record()
    }

    /// The referee's summary so far.
    pub fn summary(&self) -> &Summary {
        self.referee.summary()
    }

    /// The run's result (its scores are the scorer's), with the robot's map when `with_map`.
    pub fn into_result(self, with_map: bool) -> StrategyResult {
        let strategy = self.robot.strategy;
        let map = with_map.then_some(self.robot.map);
        let (record, summary) = self.referee.into_parts();
        StrategyResult { strategy, record, summary, scores: Vec::new(), events: self.tel.events, map }
    }

    /// Swaps the robots' maps and the referees' bookkeeping of them (one map fed by two robots).
    pub(super) fn swap_maps(a: &mut Run<'_>, b: &mut Run<'_>) {
        std::mem::swap(&mut a.robot.map, &mut b.robot.map);
        std::mem::swap(&mut a.referee.book, &mut b.referee.book);
    }

    /// The end of two robots fed one map ([`super::run_shared`]), `st_holds` it or not: the map
    /// and its bookkeeping back with ST, both finished on it.
    pub(super) fn finish_shared(st: &mut Run<'_>, so: &mut Run<'_>, st_holds: bool) {
        if !st_holds {
            Run::swap_maps(st, so);
        }
        st.finish();
        // SO's map is the same one: its summary and pictures from it.
        std::mem::swap(&mut st.robot.map, &mut so.robot.map);
        so.finish();
        std::mem::swap(&mut st.robot.map, &mut so.robot.map);
    }

    fn secs(s: f64) -> i64 {
        crate::explore::ms(s)
    }

    /// When the next step is due (none: the run is over).
    pub(super) fn next_time(&mut self) -> Option<SimTime> {
        self.queue.peek_time()
    }

    /// Runs every slot of the configured days.
    pub fn run(&mut self) -> Result<(), RunError> {
        self.run_with(|_| {})
    }

    /// Runs every slot, calling `slot_done(slot)` as each slot starts.
    pub fn run_with(&mut self, slot_done: impl FnMut(u32)) -> Result<(), RunError> {
        self.start();
        self.resume_with(slot_done)
    }

    /// Goes on from the state the run is in (after [`Run::restore_state`]: from its checkpoint)
    /// to the end, calling `slot_done(slot)` as each slot starts.
    pub fn resume_with(&mut self, mut slot_done: impl FnMut(u32)) -> Result<(), RunError> {
        let r = self.go_on_to_end(&mut slot_done);
        if let Some((stop, k)) = self.stop {
            stop.finished(k);
        }
        r
    }

    fn go_on_to_end(&mut self, slot_done: &mut impl FnMut(u32)) -> Result<(), RunError> {
        // The map's digest kept only when its events are heard (a restored map's as it was saved).
        self.robot.map.keep_digest(self.tel.heard());
        let slots = self.cfg.experiment.slots() as u32;
        let slot_ms = self.cfg.experiment.slot_ms();
        let looks = self.on_slot.is_some() || self.stop.is_some();
        while let Some(t) = self.queue.peek_time() {
            while looks && self.next_slot < slots && t.ms() >= i64::from(self.next_slot) * slot_ms {
                let slot = self.next_slot;
                self.next_slot += 1;
                self.at_slot_start(slot)?;
            }
            self.step(slot_done)?;
        }
        self.finish();
        match self.tel.sink_error.take() {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    /// Before the first step of `slot` (inside the run): the midnight's records, the
    /// checkpoint's state, to the hook; a stop agreed here ends the run.
    fn at_slot_start(&mut self, slot: u32) -> Result<(), RunError> {
        let per_day = self.cfg.experiment.slots_per_day();
        let stop_here = self.stop.is_some_and(|(stop, k)| stop.at_slot(k, slot));
        if let Some(every) = self.on_slot.as_ref().map(|(every, _)| *every) {
            let midnight = slot.is_multiple_of(per_day);
            let checkpoint = stop_here || (every > 0 && slot.is_multiple_of(every));
            if midnight || checkpoint {
                // The records go to the hook (the run's records file), not into the state.
                let records = midnight.then(|| self.referee.record.split_off());
                let state = checkpoint.then(|| {
                    // Spilled to its file; a state that cannot be (a full disk) is held, and
                    // its checkpoint's writer says what went wrong.
                    let state = self.spilled_state(slot).unwrap_or_else(|| {
                        // Room for the state to have grown by an eighth since the last, and
                        // never less than `STATE_ROOM`.
                        let room = (self.state_len + self.state_len / 8).max(STATE_ROOM);
                        super::SavedState::Held(self.save_state_into(Vec::with_capacity(room)))
                    });
                    self.state_len = state.len() as usize;
                    (state, self.tel.emitted)
                });
                let map_bytes = midnight.then(|| self.robot.map.memory_bytes());
                if let Some((_, hook)) = self.on_slot.as_mut() {
                    hook(slot, state, records, map_bytes);
                }
            }
        }
        if stop_here {
            let at = SimTime(i64::from(slot) * self.cfg.experiment.slot_ms());
            return Err(RunError::Stopped { slot, at });
        }
        Ok(())
    }

    /// Its state at `slot`, spilled to its file (when it spills and can).
    fn spilled_state(&mut self, slot: u32) -> Option<super::SavedState> {
        let path = super::spill::spill_path(self.spill.as_deref()?, &self.tel.name, slot);
        let spilled = super::spill::spill(path, |w| self.save_state_to(w).map_err(|e| e.to_string()));
        spilled.ok().map(super::SavedState::Spilled)
    }

    /// Schedules every slot of the configured days.
    pub(super) fn start(&mut self) {
        self.robot.map.keep_digest(self.tel.heard());
        let e = &self.cfg.experiment;
        for s in 0..e.slots() as u32 {
            self.queue.schedule(SimTime(i64::from(s) * e.slot_ms()), Step::Slot(s));
        }
    }

    /// Handles the next step; false when there is none.
    pub(super) fn step(&mut self, slot_done: &mut impl FnMut(u32)) -> Result<bool, RunError> {
        let Some((t, step)) = self.queue.pop() else { return Ok(false) };
        if let Step::Slot(s) = step {
            slot_done(s);
        }
        self.handle(t, step)?;
        if let Some(e) = self.tel.sink_error.take() {
            return Err(e.into());
        }
        Ok(true)
    }

    fn handle(&mut self, t: SimTime, step: Step) -> Result<(), RunError> {
        match step {
            Step::Slot(s) => self.slot_starts(t, s)?,
            Step::Undocked => {
                let undock = self.robot.config.undock_s;
                self.robot.work(undock);
                self.emit(Event::Undocked { time: t, battery: self.robot.battery.fraction() });
                self.go_on(t);
            }
            Step::Retry(g) => {
                if let Some(p) = self.robot.path_to(g, t, &self.office) {
                    self.drive(t, g, &p);
                } else {
                    self.robot.give_up(g);
                    self.emit(Event::GoalBlocked { time: t, goal: g, retry: false });
                    self.emit(Event::NavigationEnded { time: t, goal: g, success: false });
                    self.go_on(t);
                }
            }
            Step::Arrived(g) => {
                self.robot.arrive(g);
                self.emit(Event::NavigationEnded { time: t, goal: g, success: true });
                let sweep = self.robot.sweep(t, &self.office);
                let (rays, hits) =
                    crate::world::ray_counts(&sweep.ranges, self.robot.config.sensor.fov.carve_no_return);
                let position = self.robot.pos;
                self.emit(Event::SweepTaken { time: t, goal: g, position, rays, hits });
                self.pending_sweep = Some(sweep);
                let s = self.robot.config.sweep_s;
                self.queue.schedule(t + Self::secs(s), Step::SweepDone(g));
            }
            Step::SweepDone(g) => {
                let s = self.robot.config.sweep_s;
                self.robot.work(s);
                if let Some(sweep) = self.pending_sweep.take() {
                    self.fold(t, sweep)?;
                }
                self.robot.done(g);
                self.go_on(t);
            }
            Step::AtDock => {
                self.referee.docked(&self.robot)?;
                self.robot.dock();
                let battery = self.robot.battery.fraction();
                self.emit(Event::Docked { time: t, battery });
                let power_w = self.robot.config.charge_w;
                self.emit(Event::Charging { time: t, battery, power_w });
            }
        }
        Ok(())
    }

    /// A slot starts: the referee measures the robot's belief; at midnight the Scheduler draws
    /// the day's tours; in a tour's slot, the plan (the referee's census of it) and the
    /// Executioner's tour; charging since the last tour; undocking.
    fn slot_starts(&mut self, t: SimTime, s: u32) -> Result<(), RunError> {
        self.slot = s;
        let per_day = self.cfg.experiment.slots_per_day();
        if let Some(e) = self.tel.world_changes(self.office.world, self.office.activity, t) {
            self.emit(e);
        }
        self.measure(t)?;
        if s.is_multiple_of(per_day) && s > 0 {
            self.log_digest(t);
        }
        if s.is_multiple_of(per_day) {
            let day = self.robot.schedule_day(s, per_day)?;
            self.emit(Event::ScheduleMade { time: t, slots: day.slots, e_g: day.e_g, chosen: day.chosen });
        }
        let tour = self.robot.wants_tour(s);
        let slot_end = t + self.cfg.experiment.slot_ms();
        self.robot.idle(slot_end);
        if tour {
            let (plan, gain) = self.robot.plan(t, self.tel.enabled())?;
            self.emit(Event::PlanMade { time: t, goals: plan.goals.clone(), e: plan.e.clone(), e_g: plan.e_g });
            self.referee.tour_planned(t, plan.e_g, &plan.goals, &self.robot)?;
            if let Some(gain) = gain {
                let r = self.robot.reachability();
                let g = &r.grid;
                let (origin, resolution, cols) = (g.origin, g.resolution, g.dims[0] as u32);
                let reach = (0..r.len()).map(|i| r.p(i) as f32).collect();
                for (layer, values) in [("reachability", reach), ("gain", gain)] {
                    let layer = layer.to_string();
                    self.tel.send(Emitted::Grid { time: t, layer, origin, resolution, cols, values });
                }
            }
            self.robot.begin_tour(&plan.goals, slot_end);
        }
        let goals = self.robot.goals().to_vec();
        let going = tour && !goals.is_empty();
        self.emit(Event::SlotStarted { time: t, slot: s, tour, goals });
        // Charging since the last tour.
        if let Some(time) = self.tel.last_docked {
            let since = (t.ms() - time.ms()).max(0) as f64 / 1000.0;
            self.robot.charge(since);
        }
        if going {
            let u = self.robot.config.undock_s;
            self.queue.schedule(t + Self::secs(u), Step::Undocked);
        }
        Ok(())
    }

    /// The robot's belief for `t` measured by the referee (the model error against the visible
    /// truth on the cells observed, every hour Table I), and shown to the viewers.
    fn measure(&mut self, t: SimTime) -> Result<(), RunError> {
        self.robot.believe(t)?;
        let Some(error) = self.referee.slot(t, self.slot, &self.robot) else { return Ok(()) };
        if self.tel.enabled() {
            let map = self.robot.map();
            let geom = *map.geometry();
            let cells = map.periodic_occupied(self.robot.belief()).into_iter().map(|c| geom.center(c)).collect();
            self.tel.send(Emitted::Predicted { time: t, size: geom.resolution, cells });
        }
        let (wrong, observed) = (error.wrong, error.observed);
        self.emit(Event::MetricsEvaluated { time: t, wrong, observed, error: error.error() });
        Ok(())
    }

    /// A sweep folded into the robot's map (the information it brings counted against the
    /// robot's belief for the sweep's time, the map it plans on, cell by cell as the sweep
    /// observes them), watched by the referee; then logged, and what it did to the map (a replay
    /// checks the digest there).
    fn fold(&mut self, t: SimTime, sweep: Sensed) -> Result<(), RunError> {
        let mut observer = self.referee.sweep_begins(sweep.time, self.slot);
        let stats = self.robot.integrate(&sweep, |i, occupied, belief| observer.observed(i, occupied, belief))?;
        let tally = observer.tally();
        self.referee.sweep_ends(sweep.time, tally);
        if self.tel.enabled() {
            let fov = &self.robot.config.sensor.fov;
            let (pan, tilt) = self.robot.eye.steps;
            let data = events::SweepData {
                time: sweep.time,
                origin: sweep.origin,
                pan: pan as u32,
                tilt: tilt as u32,
                tilt_min_deg: fov.tilt_min_deg,
                tilt_max_deg: fov.tilt_max_deg,
                range: fov.range,
                ranges: sweep.ranges,
            };
            self.tel.send(Emitted::Sweep { at: t, data });
        }
        if self.tel.heard() {
            let digest = self.robot.map().digest();
            self.emit(Event::MapUpdated { time: t, stats, digest });
        } else {
            // Only the stream hears it (the referee does nothing with it).
            self.tel.unheard(t);
        }
        Ok(())
    }

    /// Drives to goal `g` along `p`.
    fn drive(&mut self, t: SimTime, g: usize, p: &Path) {
        let secs = p.length / self.robot.config.speed;
        self.robot.work(secs);
        let (from, to) = (self.robot.pos, self.robot.goals()[g]);
        let (path, length) = (turning_points(&p.points), p.length);
        self.emit(Event::NavigationStarted { time: t, goal: g, from, to, path, length, duration_s: secs });
        self.queue.schedule(t + Self::secs(secs), Step::Arrived(g));
    }

    /// What the Executioner says to do next, carried out: drive to the next goal that still
    /// fits before the slot ends, wait at a blocked one, or go home.
    fn go_on(&mut self, t: SimTime) {
        match self.robot.next(t, &self.office) {
            Next::Drive { goal, path } => self.drive(t, goal, &path),
            Next::Blocked { goal } => {
                self.emit(Event::GoalBlocked { time: t, goal, retry: true });
                let wait = self.robot.config.blocked_wait_s;
                self.queue.schedule(t + Self::secs(wait), Step::Retry(goal));
            }
            Next::Home { dropped, length } => {
                if !dropped.is_empty() {
                    self.emit(Event::GoalsDropped { time: t, goals: dropped });
                }
                let (speed, dock) = (self.robot.config.speed, self.robot.config.dock_s);
                let secs = length / speed;
                self.robot.work(secs + dock);
                self.referee.drove(length);
                self.queue.schedule(t + Self::secs(secs + dock), Step::AtDock);
            }
        }
    }

    /// An event: watched by the referee, kept, and given to the sink.
    fn emit(&mut self, e: Event) {
        self.referee.event(&e);
        self.tel.emit(e);
    }

    /// A `MapDigest` event: the robot's map's digest now, for replays to check against, and its
    /// occupied cells.
    fn log_digest(&mut self, t: SimTime) {
        if !self.tel.heard() {
            // Only the stream hears it (the referee does nothing with it; no sink, no cells).
            self.tel.unheard(t);
            return;
        }
        let map = self.robot.map();
        let (digest, cells_observed) = (map.digest(), map.observed_cells() as u64);
        self.emit(Event::MapDigest { time: t, digest, cells_observed });
        self.tel.map_cells(t, self.robot.map());
    }

    /// The end of the run: the map's last digest, and the referee's summary at the last event's
    /// time.
    pub(super) fn finish(&mut self) {
        let t = self.tel.last_time;
        self.log_digest(t);
        self.referee.finish(t, &self.robot);
        // The map given back keeps its digest again.
        self.robot.map.keep_digest(true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::MINUTE_MS;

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
        let mut activity = Activity {
            timelines: vec![Vec::new()],
            door: Vec::new(),
            end: SimTime(crate::kernel::DAY_MS),
            ..Default::default()
        };
        let mut rng = Seeds::new(1).stream("t");
        activity.push(&world.file, 0, SimTime(crate::kernel::HOUR_MS), 1, &mut rng);
        let mut c = crate::experiment::tests::small();
        c.map.origin = [0.0, 0.0, -0.2];
        c.map.size = [50, 30, 15];
        let goal_run = |t: SimTime| {
            let mut r = Run::new(&c, &world, &activity).unwrap();
            r.keep_events(true);
            r.robot.begin_tour(&[[5.0, 3.0]], t + 15 * MINUTE_MS);
            r.go_on(t);
            while let Some((t, s)) = r.queue.pop() {
                r.handle(t, s).unwrap();
            }
            let r = r.into_result(false);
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
