//! The paper's Executioner: it orders a tour's goals with 2-opt and, at each step of the tour,
//! decides what the robot does next: drive to the next goal if the drive there, the sweep, the
//! drive home and docking fit before the slot ends; wait at a goal no path reaches and try once
//! more; or, with every goal done or no longer fitting, go home. The runner (`experiment`) carries
//! the decisions out: the events, the battery, the clock.

use crate::kernel::{SimTime, SECOND_MS};
use crate::robot::nav::{NavMap, Path};
use crate::robot::RobotConfig;

/// What the robot does next.
#[derive(Clone, Debug, PartialEq)]
pub enum Next {
    /// Drive to goal `goal` along `path`.
    Drive { goal: usize, path: Path },
    /// No path reaches goal `goal` now: wait, then try once more.
    Blocked { goal: usize },
    /// Home, `length` metres, after dropping the goals `dropped` (those that no longer fit).
    Home { dropped: Vec<usize>, length: f64 },
}

/// The Executioner of one tour: its goals in the order driven, the next one, and when the slot
/// ends.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Executioner {
    goals: Vec<[f64; 2]>,
    next: usize,
    slot_end: SimTime,
}

/// Whole milliseconds of `s` seconds.
pub fn ms(s: f64) -> i64 {
    (s * SECOND_MS as f64).round() as i64
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    libm::hypot(a[0] - b[0], a[1] - b[1])
}

impl Executioner {
    /// A tour from `home` to `goals` (ordered here by 2-opt), to end by `slot_end`.
    pub fn begin(&mut self, home: [f64; 2], goals: &[[f64; 2]], slot_end: SimTime) {
        self.goals = two_opt(home, goals);
        self.next = 0;
        self.slot_end = slot_end;
    }

    /// No tour: nothing to do this slot.
    pub fn idle(&mut self, slot_end: SimTime) {
        self.goals.clear();
        self.next = 0;
        self.slot_end = slot_end;
    }

    /// The goals in the order driven.
    pub fn goals(&self) -> &[[f64; 2]] {
        &self.goals
    }

    /// Goal `g` is done (swept, or given up): the next one follows.
    pub fn done(&mut self, g: usize) {
        self.next = g + 1;
    }

    /// What to do at `t`, standing at `pos`, on the obstacles `nav` (straight lines are the
    /// lower bounds of drives with no path; the path there is known).
    pub fn next(&mut self, t: SimTime, pos: [f64; 2], home: [f64; 2], nav: &NavMap, robot: &RobotConfig) -> Next {
        let mut dropped = Vec::new();
        if self.next < self.goals.len() {
            let g = self.next;
            match nav.path(pos, self.goals[g]) {
                Some(path) => {
                    let back = nav.path(self.goals[g], home).map_or_else(|| dist(self.goals[g], home), |b| b.length);
                    let need = (path.length + back) / robot.speed + robot.sweep_s + robot.dock_s;
                    if t + ms(need) <= self.slot_end {
                        return Next::Drive { goal: g, path };
                    }
                    dropped = (g..self.goals.len()).collect();
                    self.next = self.goals.len();
                }
                None => return Next::Blocked { goal: g },
            }
        }
        let length = nav.path(pos, home).map_or_else(|| dist(pos, home), |p| p.length);
        Next::Home { dropped, length }
    }
}

/// Length of the closed tour `start → goals in order → start`.
pub fn tour_length(start: [f64; 2], goals: &[[f64; 2]]) -> f64 {
    let d = |a: [f64; 2], b: [f64; 2]| libm::hypot(a[0] - b[0], a[1] - b[1]);
    let mut len = 0.0;
    let mut at = start;
    for &g in goals {
        len += d(at, g);
        at = g;
    }
    len + d(at, start)
}

/// 2-opt: reverses segments of the tour from and back to `start` while that shortens it.
pub fn two_opt(start: [f64; 2], goals: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut t = goals.to_vec();
    let n = t.len();
    if n < 3 {
        return t;
    }
    let d = |a: [f64; 2], b: [f64; 2]| libm::hypot(a[0] - b[0], a[1] - b[1]);
    let at = |t: &[[f64; 2]], i: isize| if i < 0 || i as usize >= t.len() { start } else { t[i as usize] };
    loop {
        let mut improved = false;
        for i in 0..n {
            for j in i + 1..n {
                // Reverse t[i..=j]: edges (i-1, i) and (j, j+1) become (i-1, j) and (i, j+1).
                let (a, b, c, e) = (at(&t, i as isize - 1), t[i], t[j], at(&t, j as isize + 1));
                if d(a, c) + d(b, e) < d(a, b) + d(c, e) - 1e-9 {
                    t[i..=j].reverse();
                    improved = true;
                }
            }
        }
        if !improved {
            return t;
        }
    }
}
