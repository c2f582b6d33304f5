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
//! - this module: the drivers (both strategies on their threads, the shared-map reading) and
//!   their tests; [`scorer`]: the scoring of both maps at every slot, as the robots go;
//! - [`run`]: `Run`, one robot's discrete-event loop and its tour state machine (its telemetry,
//!   what it tells its sink, in `run::telemetry`);
//! - [`records`]: what a run measures;
//! - [`metrics`], [`aggregate`], [`report`]: the paper's metrics, their aggregation over seeds,
//!   the reports; [`config`]: the run's file.

pub mod aggregate;
pub mod checkpoint;
pub mod config;
pub mod metrics;
pub mod records;
pub mod report;
pub mod run;
pub mod scorer;
pub mod spill;

pub use config::Config;
pub use records::{DayRecords, Record, SlotError, StrategyResult, Summary, Table1Sample, TourRecord};
pub use run::Run;
pub use spill::SavedState;

/// Why a run stops: its map's error, its log's, or a checkpoint it cannot go on from.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Map(#[from] crate::map::MapError),
    /// The run's event sink (its log, its journal, the checkpoint written with it) failed: the
    /// sink's message names the file (not a `source`: it would be printed twice).
    #[error("{0}")]
    Sink(events::sink::SinkError),
    #[error("a checkpoint of {checkpoint} robots for a run of {run}")]
    Robots { checkpoint: usize, run: usize },
    #[error(transparent)]
    State(#[from] run::StateError),
    /// Stopped on request at the start of slot `slot` (see [`checkpoint::Stop`]): `--resume`
    /// goes on from its checkpoint, if it could be written.
    #[error("stopped on request at the start of slot {slot} ({at})", at = .at.clock())]
    Stopped { slot: u32, at: crate::kernel::SimTime },
}

impl From<events::sink::SinkError> for RunError {
    fn from(e: events::sink::SinkError) -> Self {
        RunError::Sink(e)
    }
}

use crate::world::activity::Activity;
use crate::world::World;
use events::sink::{EventSink, NullSink};
pub use events::Event;
use serde::{Deserialize, Serialize};

/// Runs each of `strategies` in the same office timeline (keeping their events) (each robot in its own copy of the world,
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
) -> Result<Vec<StrategyResult>, RunError> {
    let control = RunControl { keep_events: true, ..RunControl::default() };
    run_experiment_with(cfg, world, activity, strategies, progress, sink, &control)
}

/// What a robot gives at a slot start inside the run where something is kept: a midnight (its
/// records of the day that ends) or a checkpoint (its state). See [`RunControl::checkpoint`].
pub struct Moment {
    /// The slot that starts, the midnights before it, and the robot (its index in the
    /// strategies).
    pub slot: u32,
    pub day: u32,
    pub robot: usize,
    /// At a checkpoint: its state ([`Run::save_state_into`]'s bytes, held or spilled) and the
    /// items it had given the sink.
    pub state: Option<(SavedState, u64)>,
    /// At a midnight: its records since the last midnight (or the run's start).
    pub records: Option<DayRecords>,
    /// At a midnight: every robot's scores of the day that ends, once every robot has reached
    /// its end (at least the last robot to reach the midnight has them).
    pub day_scores: Option<Vec<Vec<metrics::SlotScore>>>,
    /// At a checkpoint: every robot's scores of the slots since the last midnight, once every
    /// robot has reached the slot (the last robot to reach it has them).
    pub since_midnight: Option<Vec<Vec<metrics::SlotScore>>>,
    /// At a midnight: the heap bytes of the robot's map ([`crate::map::Map4D::memory_bytes`]),
    /// for the run's timings (what of the resident memory is the map; no result reads it).
    pub map_bytes: Option<usize>,
}

/// What is called at those slot starts (`checkpoint::Collector::offer`).
pub type CheckpointHook<'h> = dyn Fn(Moment) + Sync + 'h;

/// Where a run goes on from (a checkpoint's).
pub struct Resume {
    /// The slot that starts at the checkpoint.
    pub slot: u32,
    /// Each robot's state, in the strategies' order.
    pub states: Vec<Vec<u8>>,
    /// Every robot's scores of the slots before the checkpoint.
    pub scores: Vec<Vec<metrics::SlotScore>>,
}

/// Checkpoints and resumption of [`run_experiment_with`].
#[derive(Default)]
pub struct RunControl<'c> {
    /// Called at every midnight inside the run and at every checkpoint with each robot's
    /// [`Moment`]. The records of each day go to it, and only to it: the results hold the
    /// records from the last midnight on, for the hook's keeper to prepend those before it
    /// (`checkpoint::Collector::frames`), so that a run's memory does not grow with its records.
    pub checkpoint: Option<&'c CheckpointHook<'c>>,
    /// A checkpoint every this many slots from the run's start (0: only when stopped).
    pub every_slots: u32,
    /// Where to go on from.
    pub resume: Option<Resume>,
    /// Each result keeps its robot's events ([`StrategyResult::events`]); otherwise they only go
    /// to the sink, and a run's memory does not grow with its length.
    pub keep_events: bool,
    /// A stop requested: the robots agree on a slot start, checkpoint there and stop.
    pub stop: Option<&'c checkpoint::Stop>,
    /// The folder the robots spill their states to at checkpoints ([`spill`]); none: the
    /// states are held in memory until their checkpoint is written.
    pub spill: Option<&'c std::path::Path>,
}

/// [`run_experiment`], with checkpoints at every midnight, or going on from one.
pub fn run_experiment_with(
    cfg: &Config,
    world: &World,
    activity: &Activity,
    strategies: &[Strategy],
    progress: impl Fn(u64, u64) + Sync,
    sink: &mut dyn EventSink,
    control: &RunControl,
) -> Result<Vec<StrategyResult>, RunError> {
    let per_run = cfg.experiment.slots();
    let per_day = cfg.experiment.slots_per_day();
    let total = per_run * strategies.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    if let Some(r) = &control.resume {
        if r.states.len() != strategies.len() {
            return Err(RunError::Robots { checkpoint: r.states.len(), run: strategies.len() });
        }
    }
    let (from, scores) = control.resume.as_ref().map_or((0, Vec::new()), |r| (r.slot, r.scores.clone()));
    // A robot runs at most a day ahead of the other (what the scorer keeps of their maps), and
    // at most a checkpoint interval: the states a robot ahead gives wait in the collector for
    // the other's, one or two of them, not a day's.
    let window = if control.every_slots > 0 { control.every_slots.min(per_day) } else { per_day };
    let scorer =
        scorer::Scorer::new(strategies.len(), &dynamic_cells(cfg, world, activity)?, Some(window), from, scores);
    let one = |k: usize, s: Strategy, sink: Box<dyn EventSink + Send>| -> Result<StrategyResult, RunError> {
        let _stops = scorer::Stops(&scorer, k);
        let offset = match s {
            Strategy::St => 0,
            Strategy::So => 1,
        };
        // The robots run side by side, each on a thread: with `threads = 0` (the machine's
        // cores), a robot's kernels share the cores with the others' (never a result).
        let mut own = cfg.clone();
        own.robot.threads = cfg.robot.threads_beside(strategies.len());
        let mut run = Run::with_strategy(&own, world, activity, s, offset)?;
        run.keep_events(control.keep_events);
        run.set_sink(sink);
        run.set_scorer(&scorer, k);
        if let Some(hook) = control.checkpoint {
            let scorer = &scorer;
            run.on_slot(
                control.every_slots,
                Box::new(move |slot, state, records: Option<DayRecords>, map_bytes| {
                    let day = slot / per_day;
                    let midnight = day * per_day;
                    let day_scores = records.as_ref().and_then(|_| scorer.scores_between(midnight - per_day, midnight));
                    let since_midnight = state.as_ref().and_then(|_| scorer.scores_between(midnight, slot));
                    let handed = day_scores.is_some();
                    hook(Moment { slot, day, robot: k, state, records, day_scores, since_midnight, map_bytes });
                    // The day's scores are the records' now (the collector's frame of the day):
                    // the scorer keeps the slots since midnight only.
                    if handed {
                        scorer.forget_before(midnight);
                    }
                }),
            );
        }
        if let Some(stop) = control.stop {
            run.stop_when(stop, k);
        }
        if let Some(dir) = control.spill {
            run.spill_states_to(dir);
        }
        let tick = |_| progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total);
        match &control.resume {
            Some(r) => {
                run.restore_state(&r.states[k])?;
                run.resume_with(tick)?;
            }
            None => run.run_with(tick)?,
        }
        Ok(run.into_result(true))
    };
    let names: Vec<String> = strategies.iter().map(|s| s.name().to_lowercase()).collect();
    let names: Vec<&str> = names.iter().map(std::string::String::as_str).collect();
    let (merge, senders) = events::sink::Merge::new(&names, 64);
    let enabled = sink.enabled();
    let (results, merged) = std::thread::scope(|scope| {
        let handles: Vec<_> = strategies
            .iter()
            .zip(senders)
            .enumerate()
            .map(|(k, (&s, tx))| {
                let sink: Box<dyn EventSink + Send> = if enabled { Box::new(tx) } else { Box::new(NullSink) };
                let one = &one;
                scope.spawn(move || one(k, s, sink))
            })
            .collect();
        // The senders not given to a robot are dropped with the disabled robots' sinks.
        let merged = if enabled { merge.run(sink) } else { Ok(()) };
        let results: Vec<Result<StrategyResult, RunError>> =
            handles.into_iter().map(|h| h.join().expect("a strategy's thread panicked")).collect();
        (results, merged)
    });
    // A robot's own error first, then the sink's (after which the robots stop with "the log
    // writer stopped").
    let mut results = results;
    let own = |r: &Result<StrategyResult, RunError>| matches!(r, Err(e) if !matches!(e, RunError::Sink(_)));
    if let Some(i) = results.iter().position(own) {
        results.swap_remove(i)?;
    }
    merged?;
    let mut results: Vec<StrategyResult> = results.into_iter().collect::<Result<_, _>>()?;
    for (r, s) in results.iter_mut().zip(scorer.into_scores()) {
        r.scores = s;
    }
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
) -> Result<Vec<StrategyResult>, RunError> {
    let scorer = scorer::Scorer::new(2, &dynamic_cells(cfg, world, activity)?, None, 0, Vec::new());
    let mut st = Run::with_strategy(cfg, world, activity, Strategy::St, 0)?;
    let mut so = Run::with_strategy(cfg, world, activity, Strategy::So, 1)?;
    st.set_scorer(&scorer, 0);
    so.set_scorer(&scorer, 1);
    let per_run = cfg.experiment.slots();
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
        let (a, b) = (st.next_time(), so.next_time());
        let st_next = match (a, b) {
            (None, None) => break,
            (Some(x), Some(y)) => x <= y,
            (x, _) => x.is_some(),
        };
        if st_next != st_holds {
            Run::swap_maps(&mut st, &mut so);
            st_holds = st_next;
        }
        let r = if st_next { &mut st } else { &mut so };
        r.step(&mut tick)?;
    }
    Run::finish_shared(&mut st, &mut so, st_holds);
    let mut results: Vec<StrategyResult> = [st, so].into_iter().map(|r| r.into_result(false)).collect();
    for (r, s) in results.iter_mut().zip(scorer.into_scores()) {
        r.scores = s;
    }
    Ok(results)
}

/// The cells whose true state changes at some slot of the run (the referee's, from the truth).
fn dynamic_cells(cfg: &Config, world: &World, activity: &Activity) -> Result<Vec<bool>, RunError> {
    let geom = cfg.map.geometry()?;
    let e = &cfg.experiment;
    let times: Vec<crate::kernel::SimTime> =
        (0..e.slots() as i64).map(|s| crate::kernel::SimTime(s * e.slot_ms())).collect();
    Ok(metrics::dynamic_cells(world, activity, &geom, &times).0)
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use events::sink::Emitted;

    pub(super) fn small() -> Config {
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
        r.keep_events(true);
        r.run().unwrap();
        let r = r.into_result(false);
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
        // `tours.csv`: one header name per column, a row per tour.
        let csv = analysis.tours_csv();
        let mut lines = csv.lines();
        let names = lines.next().unwrap().split(',').count();
        assert_eq!(names, report::TOURS_CSV_HEADER.split(',').count());
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), a.iter().map(|r| r.record.tours.len()).sum::<usize>());
        assert!(rows.iter().all(|r| r.split(',').count() == names), "{csv}");
        // The exploration's figures, per day: every tour's census adds up, goals counted.
        let ex = &analysis.figures.st.as_ref().unwrap().exploration;
        assert_eq!((ex.never_observed_share.len(), ex.distinct_goals.len()), (2, 2));
        assert!(ex.distinct_goals.iter().all(|&n| n >= 3), "{ex:?}");
        for t in &a[0].record.tours {
            let sh = t.census.shares();
            let sum = sh.observed + sh.no_return + sh.occluded + sh.resolvable + sh.inside_objects + sh.unseen_surfaces;
            assert!((sum - 1.0).abs() < 1e-9 && (t.unknown_share - (1.0 - sh.observed)).abs() < 1e-9, "{t:?}");
        }
        let json = serde_json::to_value(analysis.summary_json()).unwrap();
        assert!(json["exploration"]["st"]["never_observed_share"].is_array());
        assert!(json["exploration"]["so"]["distinct_goals"].is_array());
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

    #[test]
    fn a_run_whose_events_nobody_hears_spares_the_digest_and_changes_nothing() {
        let c = small();
        let world = World::new(c.world_file().unwrap());
        let activity = c.activity(&world).unwrap();
        let both = [Strategy::St, Strategy::So];
        let heard = run_experiment(&c, &world, &activity, &both, |_, _| {}, &mut NullSink).unwrap();
        let control = RunControl::default();
        assert!(!control.keep_events);
        let unheard = run_experiment_with(&c, &world, &activity, &both, |_, _| {}, &mut NullSink, &control).unwrap();
        for (h, u) in heard.iter().zip(&unheard) {
            assert!(u.events.is_empty() && !h.events.is_empty());
            assert_eq!((&h.record, &h.summary, &h.scores), (&u.record, &u.summary, &u.scores));
            let (hm, um) = (h.map.as_ref().unwrap(), u.map.as_ref().unwrap());
            // The map given back keeps its digest again: the last one the heard run told.
            assert!(um.keeps_digest());
            let told = h.events.iter().rev().find_map(|e| match e {
                Event::MapDigest { digest, .. } => Some(*digest),
                _ => None,
            });
            assert_eq!((um.digest(), Some(um.digest())), (hm.digest(), told));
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
}
