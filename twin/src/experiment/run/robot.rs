//! `Robot`: what the robot knows and does. Its 4D map and the belief it plans on, its
//! reachability map, the paper's Scheduler and Executioner, its battery, its pose, its depth
//! sensor's direction grid and noise. It learns of the office only through [`Senses`] (its depth
//! sweeps and its navigation's view of the obstacles when it sets off); it holds no reference to
//! anything (it is `'static`), and no type of the world's truth or of the referee appears here
//! (`tests::the_robot_names_no_truth` reads this file to keep it so).

use crate::experiment::Strategy;
use crate::explore::{
    DaySchedule, Executioner, GainKind, LastGains, Next, Plan, Planner, PlannerConfig, ReachabilityMap, Scheduler,
    Visibility,
};
use crate::kernel::{SimTime, Stream};
use crate::map::grid::{Belief, Forecast};
use crate::map::{InfoMap, IntegrateStats, Map4D, MapError, RayTree};
use crate::robot::nav::{NavMap, Path};
use crate::robot::{Battery, RobotConfig};
use crate::world::RangeGrid;

/// All the robot learns of the office: what its depth sensor measures and what its navigation
/// sees of the obstacles when it sets off. The kernel's office implements it; the robot is given
/// it for the moment of a sweep or a departure, and keeps nothing of it but what it measured.
pub trait Senses {
    /// The ranges the robot's depth sensor (`robot.sensor`, with its noise drawn from `noise`)
    /// measures at `position` at `t`, one per direction of `dirs` (shared: the same grid is
    /// known again without reading it).
    fn depth(
        &self,
        t: SimTime,
        robot: &RobotConfig,
        position: [f64; 2],
        dirs: &std::sync::Arc<[[f64; 3]]>,
        noise: &mut Stream,
    ) -> Vec<u16>;
    /// The obstacles its navigation sees at `t`, inflated by its radius.
    fn obstacles(&self, t: SimTime, robot: &RobotConfig) -> NavMap;
}

/// The robot's depth sensor as it sweeps: its direction grid and its noise stream.
pub(super) struct Eye {
    pub(super) noise: Stream,
    pub(super) dirs: std::sync::Arc<[[f64; 3]]>,
    /// The name of the grid of `dirs` (`world::RangeGrid::name_of`), made once.
    grid: u64,
    /// The direction grid (pan, tilt steps).
    pub(super) steps: (usize, usize),
}

/// A depth sweep as the sensor gave it: its time, its origin, and one range per direction of
/// the robot's grid (`world::DepthSensor::ranges`; the rays `world::rays_from_ranges` makes).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sensed {
    pub time: SimTime,
    pub origin: [f64; 3],
    #[serde(with = "crate::plain")]
    pub ranges: Vec<u16>,
}

/// One robot: its knowledge (map, belief, reachability, per-cell visibility) and its means
/// (Scheduler, Executioner, battery, sensor).
pub struct Robot {
    pub strategy: Strategy,
    pub(super) config: RobotConfig,
    planner: PlannerConfig,
    /// The paper's Scheduler: the robot's slots, and the day's tours drawn among them.
    pub(super) scheduler: Scheduler,
    /// The paper's Executioner: the tour's goals in order, and what to do next.
    pub(super) exec: Executioner,
    pub(super) map: Map4D,
    pub(super) reach: ReachabilityMap,
    pub(super) battery: Battery,
    pub(super) pos: [f64; 2],
    /// Its dock.
    home: [f64; 2],
    tree: std::sync::Arc<RayTree>,
    /// The belief it plans on, for the time last asked (ST: predicted; SO: last observed), kept
    /// so that a new one remakes only the blocks that can differ.
    pub(super) pred: Forecast,
    /// The last plan's information map.
    pub(super) info: std::sync::Arc<InfoMap>,
    /// The last plan's gains: a cache (the gains of candidates with no change within the
    /// sensor's reach are the same bits), not part of the state.
    last_gains: LastGains,
    /// Per cell, its sweeps that had it in view and those that resolved it (the observable
    /// gain's chance that a sweep resolves it).
    pub(super) vis: Visibility,
    pub(super) eye: Eye,
}

const _: () = {
    // The robot borrows nothing: no path to the world but what `Senses` hands it.
    const fn owned<T: 'static + Send>() {}
    owned::<Robot>();
};

impl Robot {
    /// A robot of `strategy` with the map of `map`, allotted the slots `offset` modulo the
    /// config's `allotted_every_slots`, docked at `home`, whose candidate locations are the
    /// 0.5 m cells of `building` (the static plan of the office, its prior, and the plan's
    /// corners), with its random streams (the Scheduler's, the sensor's noise).
    pub(crate) fn new(
        cfg: &crate::experiment::Config,
        strategy: Strategy,
        offset: u32,
        home: [f64; 2],
        building: (&NavMap, [f64; 2], [f64; 2]),
        streams: (Stream, Stream),
    ) -> Result<Self, MapError> {
        let mut map = cfg.map.build()?;
        map.set_threads(cfg.robot.threads());
        let r = &cfg.robot;
        let (pan, tilt) = r.sensor.fov.steps_for(r.sensor.rays);
        let (fov, dirs): (_, std::sync::Arc<[[f64; 3]]>) = (&r.sensor.fov, r.sensor.fov.directions(pan, tilt).into());
        let (plan, min, max) = building;
        let reach = ReachabilityMap::new(min, max, 0.5, plan);
        let tree = RayTree::new(map.geometry(), &r.sensor.fov)?;
        let n = map.geometry().len();
        let e = &cfg.experiment;
        let (schedule, noise) = streams;
        let scheduler = Scheduler::new(e.allotted_every_slots, offset, e.tours_per_day, e.slot_minutes, schedule)
            .with_kind(e.scheduler);
        Ok(Robot {
            strategy,
            config: r.clone(),
            planner: cfg.planner.clone(),
            scheduler,
            exec: Executioner::default(),
            map,
            reach,
            battery: Battery::full(r.battery_wh),
            pos: home,
            home,
            tree: std::sync::Arc::new(tree),
            pred: Forecast::from_values(vec![0.0; n]),
            info: std::sync::Arc::default(),
            last_gains: LastGains::default(),
            vis: Visibility::new(n),
            eye: Eye {
                noise,
                grid: RangeGrid::name_of(&dirs, fov.range, fov.carve_no_return),
                dirs,
                steps: (pan, tilt),
            },
        })
    }

    pub fn map(&self) -> &Map4D {
        &self.map
    }

    /// The belief last made (for the time last asked).
    pub fn belief(&self) -> &[f32] {
        self.pred.values()
    }

    pub fn tree(&self) -> &RayTree {
        &self.tree
    }

    /// The ray tree, shared (the referee's census walks it on a thread of its own).
    pub fn shared_tree(&self) -> std::sync::Arc<RayTree> {
        self.tree.clone()
    }

    /// The last plan's information map.
    pub fn info(&self) -> &InfoMap {
        &self.info
    }

    /// The last plan's information map, shared (the referee's census reads it on its thread;
    /// the next plan brings the robot's up to date in place once nothing else holds it, or a
    /// copy of it).
    pub fn shared_info(&self) -> std::sync::Arc<InfoMap> {
        self.info.clone()
    }

    pub fn reachability(&self) -> &ReachabilityMap {
        &self.reach
    }

    pub fn config(&self) -> &RobotConfig {
        &self.config
    }

    pub fn home(&self) -> [f64; 2] {
        self.home
    }

    /// Its belief for `t`: the map predicted for `t` (ST) or last observed (SO).
    pub(crate) fn believe(&mut self, t: SimTime) -> Result<(), MapError> {
        match self.strategy {
            Strategy::St => self.map.predict_again(t, &mut self.pred),
            Strategy::So => self.map.observed_again(&mut self.pred),
        }
    }

    /// The plan for time `t` on its belief, and with `field` the E of every reachability cell
    /// (0 where p_reach = 0): the gain field.
    pub(crate) fn plan(&mut self, t: SimTime, field: bool) -> Result<(Plan, Option<Vec<f32>>), MapError> {
        self.believe(t)?;
        let fov = &self.config.sensor.fov;
        let weights = match self.planner.gain {
            GainKind::Paper => None,
            GainKind::Observable => Some(self.vis.weights()),
        };
        let planner = Planner { tree: &self.tree, height: fov.height, config: self.planner.clone(), weights };
        let (plan, cells, e) = planner.plan_on_reusing(
            self.pred.values(),
            fov.occupied_threshold,
            std::sync::Arc::make_mut(&mut self.info),
            &self.reach,
            self.config.threads(),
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

    /// At midnight, the Scheduler: E_G at the start of each slot allotted today (of `per_day`
    /// from `first`), and the day's tours drawn. SO plans on the last observed map, which does
    /// not depend on the time planned for: every slot's plan is the same, so it is made once.
    pub(crate) fn schedule_day(&mut self, first: u32, per_day: u32) -> Result<DaySchedule, MapError> {
        let slots = self.scheduler.allotted(first, per_day);
        let mut e_g: Vec<f64> = Vec::with_capacity(slots.len());
        for &s in &slots {
            let v = match e_g.first() {
                Some(&v) if self.strategy == Strategy::So => v,
                _ => self.plan(self.scheduler.start_of(s), false)?.0.e_g,
            };
            e_g.push(v);
        }
        Ok(self.scheduler.draw(slots, e_g))
    }

    /// Whether slot `s` is one of today's tours and the battery allows it.
    pub(crate) fn wants_tour(&self, s: u32) -> bool {
        self.scheduler.is_tour(s) && self.battery.fraction() > 0.2
    }

    /// The Executioner's tour: `goals` to visit before `slot_end`.
    pub(crate) fn begin_tour(&mut self, goals: &[[f64; 2]], slot_end: SimTime) {
        self.exec.begin(self.home, goals, slot_end);
    }

    /// The tour's goals, in the order driven.
    pub fn goals(&self) -> &[[f64; 2]] {
        self.exec.goals()
    }

    /// Charged at the dock for `secs` seconds.
    pub(crate) fn charge(&mut self, secs: f64) {
        self.battery.charge(self.config.charge_w, secs);
    }

    /// Battery drawn for `secs` seconds of work.
    pub(crate) fn work(&mut self, secs: f64) {
        self.battery.drain(self.config.draw_w, secs);
    }

    /// The path to goal `g` its navigation finds now (none: blocked).
    pub(crate) fn path_to(&self, g: usize, t: SimTime, senses: &impl Senses) -> Option<Path> {
        senses.obstacles(t, &self.config).path(self.pos, self.exec.goals()[g])
    }

    /// Goal `g` given up: a failed attempt in the reachability map.
    pub(crate) fn give_up(&mut self, g: usize) {
        self.reach.record(self.exec.goals()[g], false);
        self.exec.done(g);
    }

    /// At goal `g`: a successful attempt in the reachability map.
    pub(crate) fn arrive(&mut self, g: usize) {
        self.pos = self.exec.goals()[g];
        self.reach.record(self.pos, true);
    }

    /// A sweep at its position at `t`: the rays it folds in, and the ranges measured.
    pub(crate) fn sweep(&mut self, t: SimTime, senses: &impl Senses) -> Sensed {
        let ranges = senses.depth(t, &self.config, self.pos, &self.eye.dirs, &mut self.eye.noise);
        Sensed { time: t, origin: self.config.sensor.origin(self.pos), ranges }
    }

    /// The sweep folded into its map; `watch(cell, occupied, belief)` is told of every cell it
    /// observed, with the belief it held of it (made for the sweep's time before). With the
    /// observable gain, the cells the last plan expected the sweep to see (in view on the plan's
    /// information map, resolved or not) and those it resolved are counted; with the paper's,
    /// nothing reads them, and they are not kept.
    pub(crate) fn integrate(
        &mut self,
        sweep: &Sensed,
        mut watch: impl FnMut(usize, bool, f32),
    ) -> Result<IntegrateStats, MapError> {
        let counting = self.planner.gain == GainKind::Observable;
        if counting {
            self.vis.begin_sweep();
        }
        let vis = &mut self.vis;
        let belief = match self.strategy {
            Strategy::St => Belief::Predicted,
            Strategy::So => Belief::Observed,
        };
        let fov = &self.config.sensor.fov;
        let grid = RangeGrid::new(&self.eye.dirs, fov.range, fov.carve_no_return, self.eye.grid);
        let stats =
            self.map.integrate_coded((sweep.time, sweep.origin), &sweep.ranges, &grid, belief, |i, occupied, p| {
                watch(i, occupied, p);
                if counting {
                    vis.resolved(i);
                }
            })?;
        if counting && !self.info.is_empty() && self.tree.check(&self.info).is_ok() {
            let vis = &mut self.vis;
            self.tree.visit(&self.info, sweep.origin, |i| vis.in_view(i));
        }
        Ok(stats)
    }

    /// Goal `g` done.
    pub(crate) fn done(&mut self, g: usize) {
        self.exec.done(g);
    }

    /// What the Executioner says to do next at `t`.
    pub(crate) fn next(&mut self, t: SimTime, senses: &impl Senses) -> Next {
        let nav = senses.obstacles(t, &self.config);
        self.exec.next(t, self.pos, self.home, &nav, &self.config)
    }

    /// Slot idle until `slot_end`.
    pub(crate) fn idle(&mut self, slot_end: SimTime) {
        self.exec.idle(slot_end);
    }

    /// Back at its dock.
    pub(crate) fn dock(&mut self) {
        self.pos = self.home;
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_robot_names_no_truth() {
        // Outside comments, this file names none of the world's truth, the referee or metrics.
        let src = include_str!("robot.rs");
        let code: String = src
            .lines()
            .take_while(|l| !l.starts_with("#[cfg(test)]"))
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        for name in ["Scene", "Activity", "World", "Truth", "truth", "metrics", "Referee", "Bookkeeping", "scene_at"] {
            assert!(!code.contains(name), "robot.rs names `{name}`");
        }
    }
}
