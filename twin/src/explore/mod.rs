//! The exploration system of the paper: where and when to look.
//!
//! - [`ReachabilityMap`]: per 0.5 m cell, the success rate over its last five attempts.
//! - [`Planner`]: E = p_reach · I for every candidate location, greedy choice of k goals with
//!   suppression of the neighbours of each one chosen; E_G, the sum of the chosen E.
//! - [`Scheduler`] (`scheduler`): at midnight, the day's exploration slots drawn with
//!   probability proportional to their E_G ([`schedule`]).
//! - [`Visibility`] (`visibility`): per cell, the robot's sweeps that had it in view and those
//!   that resolved it: the chance that a sweep resolves it, for the `observable` gain
//!   ([`GainKind`]).
//! - [`Executioner`] (`executioner`): a tour's goals ordered by 2-opt ([`two_opt`]), and at each
//!   step what the robot does next: drive to a goal that fits the slot, wait at a blocked one, or
//!   go home.

mod executioner;
mod scheduler;
mod visibility;

pub use executioner::{ms, tour_length, two_opt, Executioner, Next};
pub use scheduler::{schedule, schedule_authors, DaySchedule, ScheduleKind, Scheduler};
pub use visibility::{GainKind, Visibility};

use crate::map::baseline::gain_naive;
use crate::map::gain::Changes;
use crate::map::gain::{KeptWalk, Slots};
use crate::map::{InfoMap, RayTree};
use crate::robot::nav::{Grid2, NavMap};
use serde::{Deserialize, Serialize};

/// Attempts remembered per cell.
const MEMORY: u8 = 5;

/// The reachability map: a 2D grid of 0.5 m cells over the office.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReachabilityMap {
    pub grid: Grid2,
    /// Per cell: the last attempts as bits (1 = success, newest lowest), and how many there are.
    history: Vec<(u8, u8)>,
    /// Per cell: reachable on the static navigation map (the prior of a cell never tried).
    prior: Vec<bool>,
}

impl ReachabilityMap {
    /// A map over `min`..`max` whose untried cells take their reachability from `nav` (the
    /// static navigation map: a cell is reachable if its centre is free).
    pub fn new(min: [f64; 2], max: [f64; 2], resolution: f64, nav: &NavMap) -> Self {
        let grid = Grid2::new(min, max, resolution);
        let prior = (0..grid.len()).map(|i| nav.is_free(grid.center(i))).collect();
        ReachabilityMap { grid, history: vec![(0, 0); grid.len()], prior }
    }

    pub fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        self.grid.cell_of(p)
    }

    /// The centre of cell `i`.
    pub fn center(&self, i: usize) -> [f64; 2] {
        self.grid.center(i)
    }

    pub fn len(&self) -> usize {
        self.history.len()
    }

    pub fn is_empty(&self) -> bool {
        self.history.is_empty()
    }

    /// Records an attempt to reach `p`.
    pub fn record(&mut self, p: [f64; 2], success: bool) {
        if let Some(i) = self.cell_of(p) {
            let (bits, n) = self.history[i];
            self.history[i] = (((bits << 1) | success as u8) & ((1 << MEMORY) - 1), (n + 1).min(MEMORY));
        }
    }

    /// p_reach of cell `i`: the success rate of its last attempts, or its prior if never tried.
    pub fn p(&self, i: usize) -> f64 {
        let (bits, n) = self.history[i];
        if n == 0 {
            return if self.prior[i] { 1.0 } else { 0.0 };
        }
        (bits & ((1u16 << n) - 1) as u8).count_ones() as f64 / n as f64
    }
}

/// The planner's parameters (`[planner]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Goals per plan.
    pub goals: usize,
    /// Radius within which a chosen goal lowers its neighbours' E, metres.
    pub suppression_radius: f64,
    /// The information estimate: `paper` (the faithful headline: every cell a sweep would see)
    /// or `observable` (each cell's information weighted by the chance, learned from the robot's
    /// own sweeps, that a sweep resolves it: [`Visibility`]).
    pub gain: GainKind,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig { goals: 6, suppression_radius: 4.0, gain: GainKind::Paper }
    }
}

/// A plan: the goals in the order chosen, their E when chosen, and E_G.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub goals: Vec<[f64; 2]>,
    pub e: Vec<f64>,
    pub e_g: f64,
}

/// The greedy choice on an E field: take the maximum (ties: the lower index), add it, set it to
/// 0, multiply the E of every candidate within `radius` by its distance / `radius`, repeat.
pub fn choose(points: &[[f64; 2]], mut e: Vec<f64>, k: usize, radius: f64) -> Plan {
    let mut plan = Plan { goals: Vec::new(), e: Vec::new(), e_g: 0.0 };
    for _ in 0..k {
        let mut best = None;
        for (i, &v) in e.iter().enumerate() {
            if v > 0.0 && best.is_none_or(|b: usize| v > e[b]) {
                best = Some(i);
            }
        }
        let Some(b) = best else { break };
        plan.goals.push(points[b]);
        plan.e.push(e[b]);
        plan.e_g += e[b];
        e[b] = 0.0;
        for (j, p) in points.iter().enumerate() {
            let d = libm::hypot(p[0] - points[b][0], p[1] - points[b][1]);
            if d < radius {
                e[j] *= d / radius;
            }
        }
    }
    plan
}

/// The gain field: each candidate's reachability cell, its centre, and its E.
pub type FieldCells = (Vec<usize>, Vec<[f64; 2]>, Vec<f64>);

/// The walks of the last plan (which making of the information map they were kept on, each
/// candidate's kept walk), for [`Planner::plan_on_reusing`]; and how many gains were asked for
/// and walked again.
#[derive(Clone, Debug, Default)]
pub struct LastGains {
    /// The information map's making the walks were kept on (0: none).
    made: u64,
    /// The candidates' reachability cells, and their walks.
    cells: Vec<usize>,
    walks: Vec<KeptWalk>,
    /// The slots of the cells that changed in recent plans (the walks' bits of them).
    slots: Slots,
    pub asked: u64,
    pub walked: u64,
}

/// Runs `work` on each item, one thread per item (the calling thread for a single one), and
/// sums what they return.
fn in_parallel<T: Send>(items: Vec<T>, work: impl Fn(T) -> u64 + Sync) -> u64 {
    if items.len() <= 1 {
        return items.into_iter().map(&work).sum();
    }
    std::thread::scope(|s| {
        let work = &work;
        let handles: Vec<_> = items.into_iter().map(|item| s.spawn(move || work(item))).collect();
        handles.into_iter().map(|h| h.join().expect("a planner thread panicked")).sum()
    })
}

/// The planner: the candidates (reachability cells' centres) and the gain of a sweep from each.
pub struct Planner<'a> {
    pub tree: &'a RayTree,
    pub height: f64,
    pub config: PlannerConfig,
    /// Per cell, the weight of its information (the observable gain's chance of resolving it;
    /// `None`: the paper's gain, every weight 1).
    pub weights: Option<&'a [f32]>,
}

impl Planner<'_> {
    /// E = p_reach · I for every candidate with p_reach > 0, on `map` (ST: predicted for the
    /// slot; SO: the last observations), computed on `threads` threads (the result does not
    /// depend on it).
    pub fn field(
        &self,
        map: &InfoMap,
        reach: &ReachabilityMap,
        threads: usize,
    ) -> Result<(Vec<[f64; 2]>, Vec<f64>), crate::map::MapError> {
        let (_, points, e) = self.field_cells(map, reach, threads)?;
        Ok((points, e))
    }

    /// `field`, with each candidate's cell index in the reachability map.
    pub fn field_cells(
        &self,
        map: &InfoMap,
        reach: &ReachabilityMap,
        threads: usize,
    ) -> Result<FieldCells, crate::map::MapError> {
        self.field_cells_reusing(map, reach, threads, None)
    }

    /// `field_cells`, bringing up to date from `last` (the walks of an earlier plan, and the
    /// cells that changed since, from the map they were kept on to `map`) the gain of every
    /// candidate it holds: the same bits as walking it again ([`RayTree::update_walk`]); with no
    /// changes, every candidate is walked again. `last` is then this plan's.
    fn field_cells_reusing(
        &self,
        map: &InfoMap,
        reach: &ReachabilityMap,
        threads: usize,
        last: Option<(&mut LastGains, Option<Changes>)>,
    ) -> Result<FieldCells, crate::map::MapError> {
        self.tree.check(map)?;
        let cands: Vec<(usize, f64)> = (0..reach.len()).map(|i| (i, reach.p(i))).filter(|c| c.1 > 0.0).collect();
        let points: Vec<[f64; 2]> = cands.iter().map(|c| reach.center(c.0)).collect();
        let sensors: Vec<[f64; 3]> = points.iter().map(|p| [p[0], p[1], self.height]).collect();
        let threads = threads.clamp(1, 8).min(points.len().max(1));
        let per = points.len().div_ceil(threads).max(1);
        let mut gains = vec![0.0; points.len()];
        match last {
            None => {
                let chunks = gains.chunks_mut(per).enumerate().collect();
                in_parallel(chunks, |(w, out): (usize, &mut [f64])| {
                    for (j, v) in out.iter_mut().enumerate() {
                        *v = self.tree.gain_unchecked(map, sensors[w * per + j]);
                    }
                    0
                });
            }
            Some((l, changes)) => {
                // The kept walks of the candidates still there (both lists ascend).
                let mut old = std::mem::take(&mut l.walks).into_iter().zip(std::mem::take(&mut l.cells)).peekable();
                let mut walks: Vec<KeptWalk> = Vec::with_capacity(cands.len());
                for c in &cands {
                    while old.next_if(|o| o.1 < c.0).is_some() {}
                    walks.push(old.next_if(|o| o.1 == c.0).map(|o| o.0).unwrap_or_default());
                }
                if let Some(ch) = &changes {
                    l.slots.assign(map, ch);
                }
                let slots = &l.slots;
                let chunks = gains.chunks_mut(per).enumerate().zip(walks.chunks_mut(per)).collect();
                let walked = in_parallel(chunks, |((w, out), kept): ((usize, &mut [f64]), &mut [KeptWalk])| {
                    let mut walked = 0;
                    for (j, (v, k)) in out.iter_mut().zip(kept).enumerate() {
                        let s = sensors[w * per + j];
                        *v = if let Some(g) =
                            changes.as_ref().and_then(|ch| self.tree.update_walk_slotted(map, ch, slots, s, k))
                        {
                            g
                        } else {
                            walked += 1;
                            self.tree.walk_kept(map, s, k)
                        };
                    }
                    walked
                });
                l.made = map.made();
                l.cells = cands.iter().map(|c| c.0).collect();
                l.walks = walks;
                l.walked += walked;
                l.asked += points.len() as u64;
            }
        }
        let e: Vec<f64> = cands.iter().zip(&gains).map(|(c, g)| c.1 * g).collect();
        Ok((cands.iter().map(|c| c.0).collect(), points, e))
    }

    /// What a robot does to plan on the cell probabilities `pred` (ST: predicted for the slot;
    /// SO: the last observations): the information map of `pred` (into `info`, cells of
    /// p > `occupied_threshold` stopping rays), E of every candidate, and the greedy choice. Also
    /// the gain field it chose from: each candidate's reachability cell and its E.
    pub fn plan_on(
        &self,
        pred: &[f32],
        occupied_threshold: f64,
        info: &mut InfoMap,
        reach: &ReachabilityMap,
        threads: usize,
    ) -> Result<(Plan, Vec<usize>, Vec<f64>), crate::map::MapError> {
        self.plan_on_reusing(pred, occupied_threshold, info, reach, threads, None)
    }

    /// [`Planner::plan_on`], with each candidate's walk kept in `last` from plan to plan and
    /// brought up to date (the same plan, bit for bit: [`RayTree::update_walk`], from the map's changes
    /// of [`RayTree::info_map_update`]).
    pub fn plan_on_reusing(
        &self,
        pred: &[f32],
        occupied_threshold: f64,
        info: &mut InfoMap,
        reach: &ReachabilityMap,
        threads: usize,
        last: Option<&mut LastGains>,
    ) -> Result<(Plan, Vec<usize>, Vec<f64>), crate::map::MapError> {
        // The walks kept on this very map: it is brought up to date in place, with its changes.
        let changes = match &last {
            Some(l) if l.made != 0 && l.made == info.made() => {
                self.tree.info_map_update(pred, occupied_threshold, self.weights, info)
            }
            _ => {
                self.tree.info_map_weighted(pred, occupied_threshold, self.weights, info);
                None
            }
        };
        let (cells, points, e) = self.field_cells_reusing(info, reach, threads, last.map(|l| (l, changes)))?;
        let plan = choose(&points, e.clone(), self.config.goals, self.config.suppression_radius);
        Ok((plan, cells, e))
    }

    /// The baseline the bench times [`Planner::plan_on`] against: the same plan with every
    /// candidate's gain cast ray by ray along `dirs` ([`gain_naive`]).
    pub fn plan_naive(
        &self,
        geom: &crate::map::GridGeometry,
        pred: &[f32],
        fov: &crate::map::FieldOfView,
        dirs: &[[f64; 3]],
        reach: &ReachabilityMap,
    ) -> Plan {
        let mut stamp = Vec::new();
        let cands: Vec<(usize, f64)> = (0..reach.len()).map(|i| (i, reach.p(i))).filter(|c| c.1 > 0.0).collect();
        let points: Vec<[f64; 2]> = cands.iter().map(|c| reach.center(c.0)).collect();
        let e: Vec<f64> = cands
            .iter()
            .zip(&points)
            .enumerate()
            .map(|(k, (c, p))| {
                c.1 * gain_naive(geom, pred, fov, dirs, [p[0], p[1], self.height], &mut stamp, k as u32 + 1)
            })
            .collect();
        choose(&points, e, self.config.goals, self.config.suppression_radius)
    }

    /// A plan of `config.goals` goals on `map`.
    pub fn plan(&self, map: &InfoMap, reach: &ReachabilityMap, threads: usize) -> Result<Plan, crate::map::MapError> {
        let (points, e) = self.field(map, reach, threads)?;
        Ok(choose(&points, e, self.config.goals, self.config.suppression_radius))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::Seeds;

    #[test]
    fn the_planner_takes_maxima_and_suppresses_neighbours() {
        // Five candidates on a line, 1 m apart; E peaks at 2, and the one at 3 is nearly as high.
        let points: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 0.0]).collect();
        let e = vec![1.0, 2.0, 10.0, 9.0, 5.0];
        let plan = choose(&points, e, 2, 4.0);
        // 10 first; then 9·(1/4) = 2.25, 5·(2/4) = 2.5, 2·(1/4) = 0.5, 1·(2/4) = 0.5: the one at 4.
        assert_eq!(plan.goals, vec![[2.0, 0.0], [4.0, 0.0]]);
        assert_eq!(plan.e, vec![10.0, 2.5]);
        assert_eq!(plan.e_g, 12.5);
        // Beyond the radius nothing is lowered.
        let plan = choose(&points, vec![1.0, 2.0, 10.0, 9.0, 5.0], 2, 0.5);
        assert_eq!(plan.goals, vec![[2.0, 0.0], [3.0, 0.0]]);
        // No more goals than positive candidates.
        assert_eq!(choose(&points, vec![0.0, 0.0, 1.0, 0.0, 0.0], 4, 1.0).goals.len(), 1);
    }

    #[test]
    fn two_opt_never_lengthens_a_tour() {
        let mut rng = Seeds::new(5).stream("t");
        for _ in 0..200 {
            let n = rng.below(0, 9) as usize;
            let goals: Vec<[f64; 2]> = (0..n).map(|_| [rng.uniform(0.0, 16.0), rng.uniform(0.0, 12.0)]).collect();
            let start = [rng.uniform(0.0, 16.0), rng.uniform(0.0, 12.0)];
            let t = two_opt(start, &goals);
            assert!(tour_length(start, &t) <= tour_length(start, &goals) + 1e-9);
            let mut a = t.clone();
            let mut b = goals.clone();
            a.sort_by(|x, y| x.partial_cmp(y).unwrap());
            b.sort_by(|x, y| x.partial_cmp(y).unwrap());
            assert_eq!(a, b, "a permutation of the goals");
        }
        // A crossed square is uncrossed.
        let t = two_opt([0.0, 0.0], &[[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]);
        assert!((tour_length([0.0, 0.0], &t) - 4.0).abs() < 1e-9, "{t:?}");
    }

    #[test]
    fn the_schedule_follows_e_g() {
        // Four slots with E_G 1:2:3:4, one chosen per draw, 20,000 draws from a fixed seed.
        let e_g = [1.0, 2.0, 3.0, 4.0];
        let mut rng = Seeds::new(7).stream("explore.schedule");
        let mut counts = [0usize; 4];
        let draws = 20_000;
        for _ in 0..draws {
            counts[schedule(&e_g, 1, &mut rng)[0]] += 1;
        }
        // Chi-square against 0.1, 0.2, 0.3, 0.4 (3 degrees of freedom; 16.27 is p = 0.001).
        let chi2: f64 = counts
            .iter()
            .zip(e_g)
            .map(|(&c, w)| {
                let expected = draws as f64 * w / 10.0;
                (c as f64 - expected) * (c as f64 - expected) / expected
            })
            .sum();
        assert!(chi2 < 16.27, "chi2 {chi2}, counts {counts:?}");
        // Without replacement: all slots, each once.
        assert_eq!(schedule(&e_g, 4, &mut rng), vec![0, 1, 2, 3]);
        assert_eq!(schedule(&[0.0, 0.0, 5.0], 1, &mut rng), vec![2]);
        assert_eq!(schedule(&[0.0, 0.0], 1, &mut rng).len(), 1);
    }

    #[test]
    fn the_authors_schedule_keeps_the_largest_bets() {
        // Two slots of E_G 1 and 2, one to choose: the bets rand · E_G take the second with
        // probability 3/4 (in proportion to E_G it would be 2/3).
        let mut rng = Seeds::new(9).stream("explore.schedule");
        let draws = 20_000;
        let second = (0..draws).filter(|_| schedule_authors(&[1.0, 2.0], 1, &mut rng) == vec![1]).count();
        let share = second as f64 / draws as f64;
        // 3/4 ± 4.5 standard errors (sd of the share: 0.0031).
        assert!((share - 0.75).abs() < 0.014, "{share}");
        // The n largest, in increasing order; zero E_G bets zero and comes last.
        assert_eq!(schedule_authors(&[0.0, 5.0, 0.0, 7.0], 2, &mut rng), vec![1, 3]);
        assert_eq!(schedule_authors(&[1.0, 1.0, 1.0], 3, &mut rng), vec![0, 1, 2]);
        // A Scheduler of that kind draws that way, from the same stream.
        let mut a = Scheduler::new(2, 0, 1, 15, Seeds::new(4).stream("s")).with_kind(ScheduleKind::Authors);
        let mut b = Seeds::new(4).stream("s");
        let day = a.draw(vec![0, 2, 4], vec![1.0, 3.0, 2.0]);
        assert_eq!(
            day.chosen,
            schedule_authors(&[1.0, 3.0, 2.0], 1, &mut b).iter().map(|&i| [0, 2, 4][i]).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_field_brought_up_to_date_is_the_field_walked_again() {
        use crate::map::{FieldOfView, GridGeometry};
        let g = GridGeometry::new([0.0; 3], 0.1, [60, 40, 20]).unwrap();
        let fov = FieldOfView { range: 1.5, height: 1.0, ..FieldOfView::band_90() };
        let tree = RayTree::new(&g, &fov).unwrap();
        let nav = NavMap::new(&[], [0.0, 0.0], [6.0, 4.0], 0.1, 0.35);
        let mut reach = ReachabilityMap::new([0.0, 0.0], [6.0, 4.0], 0.5, &nav);
        let planner = Planner { tree: &tree, height: fov.height, config: PlannerConfig::default(), weights: None };
        let mut rng = Seeds::new(3).stream("t");
        let levels = [0.05f32, 0.3, 0.5, 0.6, 0.75, 0.95];
        let mut prob: Vec<f32> = (0..g.len()).map(|_| levels[rng.below(0, 6) as usize]).collect();
        let (mut last, mut info) = (LastGains::default(), InfoMap::default());
        for round in 0..8 {
            // Some cells change (a few start or stop blocking), and a candidate or two becomes
            // unreachable or reachable again.
            for _ in 0..200 {
                let i = rng.below(0, g.len() as i64) as usize;
                prob[i] = levels[rng.below(0, 6) as usize];
            }
            for _ in 0..2 {
                let p = [rng.uniform(0.0, 6.0), rng.uniform(0.0, 4.0)];
                reach.record(p, round % 3 != 0);
            }
            let threads = 1 + round % 3;
            let (plan, cells, e) =
                planner.plan_on_reusing(&prob, 0.7, &mut info, &reach, threads, Some(&mut last)).unwrap();
            let (plan0, cells0, e0) = planner.plan_on(&prob, 0.7, &mut InfoMap::default(), &reach, 1).unwrap();
            assert_eq!(cells, cells0);
            assert_eq!(
                e.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                e0.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(plan, plan0);
        }
        assert!(last.walked < last.asked / 2, "{} of {} walked again", last.walked, last.asked);
    }

    #[test]
    fn reachability_is_the_rate_of_the_last_five_attempts() {
        let nav = NavMap::new(&[], [0.0, 0.0], [4.0, 4.0], 0.1, 0.35);
        let mut r = ReachabilityMap::new([0.0, 0.0], [4.0, 4.0], 0.5, &nav);
        let c = r.cell_of([1.2, 1.2]).unwrap();
        assert_eq!(r.p(c), 1.0);
        for s in [false, false, true, true, true, true, true] {
            r.record([1.2, 1.2], s);
        }
        assert_eq!(r.p(c), 1.0, "only the last five count");
        r.record([1.2, 1.2], false);
        r.record([1.2, 1.2], false);
        assert!((r.p(c) - 0.6).abs() < 1e-12);
    }
}
