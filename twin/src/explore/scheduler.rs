//! The paper's Scheduler: at midnight it asks the Planner for E_G, the gain a tour would bring,
//! at the start of every slot allotted to the robot that day, and draws the day's tours among
//! them: with probability proportional to E_G, without replacement (the paper's text, and our
//! headline: [`ScheduleKind::Proportional`]), or as the authors' schedule creator does it, the
//! slots with the largest bets rand · E_G ([`ScheduleKind::Authors`]).
//!
//! The two differ: the authors' top half of rand · E_G favours high E_G far more than in
//! proportion (two slots of E_G 1 and 2 with one to choose: 2/3 for the second in proportion, 3/4
//! with the bets). The headline follows the paper's text, which states the method; the authors'
//! draw is an ablation.

use crate::kernel::{SimTime, Stream, MINUTE_MS};

/// How the day's tours are drawn among the allotted slots (`[experiment] scheduler`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScheduleKind {
    /// With probability proportional to E_G, without replacement (the paper's text).
    #[default]
    Proportional,
    /// The slots with the largest bets rand · E_G (the authors' `exploration_schedule_creator`).
    Authors,
}

impl ScheduleKind {
    pub fn name(self) -> &'static str {
        match self {
            ScheduleKind::Proportional => "proportional",
            ScheduleKind::Authors => "authors",
        }
    }
}

/// One day's schedule: the allotted slots, their E_G, and the slots drawn for tours.
#[derive(Clone, Debug, PartialEq)]
pub struct DaySchedule {
    pub slots: Vec<u32>,
    pub e_g: Vec<f64>,
    pub chosen: Vec<u32>,
}

/// The Scheduler of one robot: which slots are its own, how many tours a day, its random stream,
/// and the tours of the day in progress.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Scheduler {
    /// The robot is allotted the slots s with s % every == offset % every.
    every: u32,
    offset: u32,
    tours_per_day: usize,
    slot_minutes: u32,
    rng: Stream,
    tours: Vec<u32>,
    #[serde(default)]
    kind: ScheduleKind,
}

impl Scheduler {
    /// A Scheduler allotted the slots `offset` modulo `every` (slots of `slot_minutes`), drawing
    /// `tours_per_day` tours a day from `rng`.
    pub fn new(every: u32, offset: u32, tours_per_day: usize, slot_minutes: u32, rng: Stream) -> Self {
        Scheduler {
            every: every.max(1),
            offset,
            tours_per_day,
            slot_minutes,
            rng,
            tours: Vec::new(),
            kind: ScheduleKind::Proportional,
        }
    }

    /// The same Scheduler drawing its tours the `kind` way.
    pub fn with_kind(mut self, kind: ScheduleKind) -> Self {
        self.kind = kind;
        self
    }

    /// The slots of the day that starts at slot `first` (`per_day` slots) allotted to the robot.
    pub fn allotted(&self, first: u32, per_day: u32) -> Vec<u32> {
        (first..first + per_day).filter(|s| s % self.every == self.offset % self.every).collect()
    }

    /// When slot `s` starts.
    pub fn start_of(&self, s: u32) -> SimTime {
        SimTime(s as i64 * self.slot_minutes as i64 * MINUTE_MS)
    }

    /// Draws the day's tours among `slots` (allotted, see [`Scheduler::allotted`]) whose E_G are
    /// `e_g`.
    pub fn draw(&mut self, slots: Vec<u32>, e_g: Vec<f64>) -> DaySchedule {
        let picked = match self.kind {
            ScheduleKind::Proportional => schedule(&e_g, self.tours_per_day, &mut self.rng),
            ScheduleKind::Authors => schedule_authors(&e_g, self.tours_per_day, &mut self.rng),
        };
        let chosen: Vec<u32> = picked.into_iter().map(|i| slots[i]).collect();
        self.tours.clone_from(&chosen);
        DaySchedule { slots, e_g, chosen }
    }

    /// Whether slot `s` was drawn for a tour today.
    pub fn is_tour(&self, s: u32) -> bool {
        self.tours.binary_search(&s).is_ok()
    }
}

/// Chooses `n` of the slots whose E_G are `e_g`, at random with probability proportional to E_G,
/// without replacement (slots of zero E_G only once the others are taken, uniformly). Returns the
/// chosen indices in increasing order.
pub fn schedule(e_g: &[f64], n: usize, rng: &mut Stream) -> Vec<usize> {
    let mut left: Vec<usize> = (0..e_g.len()).collect();
    let mut chosen = Vec::new();
    while chosen.len() < n && !left.is_empty() {
        let total: f64 = left.iter().map(|&i| e_g[i].max(0.0)).sum();
        let k = if total > 0.0 {
            let mut r = rng.unit() * total;
            let mut k = left.len() - 1;
            for (j, &i) in left.iter().enumerate() {
                let w = e_g[i].max(0.0);
                if r < w {
                    k = j;
                    break;
                }
                r -= w;
            }
            // Rounding can leave r past the last weight: take the last slot of positive weight.
            if e_g[left[k]] <= 0.0 {
                k = left.iter().rposition(|&i| e_g[i] > 0.0).unwrap_or(k);
            }
            k
        } else {
            rng.below(0, left.len() as i64) as usize
        };
        chosen.push(left.remove(k));
    }
    chosen.sort_unstable();
    chosen
}

/// The authors' draw: each slot bets rand · E_G (rand uniform in [0, 1), one draw per slot in
/// order), and the `n` largest bets are explored (ties: the lower index). Returns the chosen
/// indices in increasing order.
pub fn schedule_authors(e_g: &[f64], n: usize, rng: &mut Stream) -> Vec<usize> {
    let bets: Vec<f64> = e_g.iter().map(|&e| rng.unit() * e.max(0.0)).collect();
    let mut order: Vec<usize> = (0..e_g.len()).collect();
    order.sort_by(|&a, &b| bets[b].total_cmp(&bets[a]).then(a.cmp(&b)));
    let mut chosen: Vec<usize> = order.into_iter().take(n).collect();
    chosen.sort_unstable();
    chosen
}
