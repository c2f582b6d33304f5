//! `Scorer`: the model error of every strategy's map at every slot, on the cells all of them had
//! observed ([`metrics::score_slot`]), scored as the robots go rather than after the run, so that
//! no map of a past slot is kept: each robot's referee deposits its robot's belief at each slot
//! start, and the slot is scored once every robot has deposited it. A robot that runs more than
//! a window of slots ahead of the slowest waits for it (memory stays that window's maps), and one
//! that stops (its run over, or failed) is waited for no more. A robot found half a window ahead
//! of the slowest lowers its thread's priority ([`crate::host::yield_priority`]), and takes it
//! back once it is the slowest itself, where the system lets it: the slowest robot is the run's
//! critical path, and the cores are shared (scheduling only: no result depends on it).
//!
//! The dynamic cells (those whose true state changes at some slot of the run) are the referee's,
//! computed from the truth before the run ([`metrics::dynamic_cells`]).

use super::metrics::{self, CellBits, Shown, SlotBits, SlotScore};
use crate::kernel::SimTime;
use std::collections::BTreeMap;
use std::sync::{Condvar, Mutex};

/// The scores of the robots of a run, slot by slot.
pub struct Scorer {
    dynamic: CellBits,
    robots: usize,
    /// How many slots a robot may run ahead of the slowest before it waits (none: it never
    /// waits, for robots stepped on one thread).
    window: Option<u32>,
    state: Mutex<State>,
    moved: Condvar,
}

#[derive(Default)]
struct State {
    /// Per robot, the next slot it will deposit; whether it stopped.
    next: Vec<u32>,
    stopped: Vec<bool>,
    /// Per robot, whether its thread yields its priority (found ahead): the niceness it had.
    yielded: Vec<Option<i32>>,
    /// Slots some robot deposited and not every robot yet: per robot its belief.
    pending: BTreeMap<u32, Vec<Option<SlotBits>>>,
    /// Per robot, the score of every slot scored so far from slot `base`, in slot order (those
    /// before `base` were handed to the records: [`Scorer::forget_before`]).
    scores: Vec<Vec<SlotScore>>,
    base: u32,
}

impl Scorer {
    /// For `robots` robots whose runs start at slot `from` with `scores` (a checkpoint's: the
    /// slots just before `from`, every one of them or those since a midnight; empty from the
    /// start), `dynamic` the run's dynamic cells.
    pub fn new(robots: usize, dynamic: &[bool], window: Option<u32>, from: u32, scores: Vec<Vec<SlotScore>>) -> Self {
        let scores = if scores.is_empty() { vec![Vec::new(); robots] } else { scores };
        let base = from.saturating_sub(scores.first().map_or(0, Vec::len) as u32);
        Scorer {
            dynamic: metrics::as_bits(dynamic),
            robots,
            window,
            state: Mutex::new(State {
                next: vec![from; robots],
                stopped: vec![false; robots],
                yielded: vec![None; robots],
                pending: BTreeMap::new(),
                scores,
                base,
            }),
            moved: Condvar::new(),
        }
    }

    /// Robot `k`'s belief at the start of slot `slot` (time `t`): `bits` what its map says
    /// ([`SlotBits::of`]), `shown` the visible truth at `t`. Waits while `k` is a window ahead
    /// of a robot still running; half a window ahead, lowers its thread's priority, and the
    /// slowest, raises it back.
    pub fn deposit(&self, k: usize, slot: u32, t: SimTime, bits: SlotBits, shown: &Shown) {
        let mut st = self.state.lock().expect("the scorer");
        // Half a window ahead of the slowest: this robot's thread yields priority to it; the
        // slowest again, takes it back (where the system lets a thread do so).
        // (Some(None): yield; Some(Some(nice)): take back niceness `nice`.)
        let mut yields = None;
        if let Some(w) = self.window {
            loop {
                let slowest = (0..self.robots).filter(|&j| j != k && !st.stopped[j]).map(|j| st.next[j]).min();
                match slowest {
                    Some(s) if slot >= s.saturating_add(w) => st = self.moved.wait(st).expect("the scorer"),
                    Some(s) => {
                        if st.yielded[k].is_none() && slot >= s.saturating_add((w / 2).max(1)) {
                            yields = Some(None);
                        } else if st.yielded[k].is_some() && slot < s {
                            yields = Some(st.yielded[k]);
                        }
                        break;
                    }
                    None => break,
                }
            }
        }
        let robots = self.robots;
        st.next[k] = slot + 1;
        let entry = st.pending.entry(slot).or_insert_with(|| vec![None; robots]);
        entry[k] = Some(bits);
        if entry.iter().all(Option::is_some) {
            let maps = st.pending.remove(&slot).expect("the slot").into_iter().flatten().collect::<Vec<_>>();
            let scores = metrics::score_slot(t, shown, &self.dynamic, &maps.iter().collect::<Vec<_>>());
            for (o, s) in st.scores.iter_mut().zip(scores) {
                o.push(s);
            }
        }
        drop(st);
        self.moved.notify_all();
        match yields {
            Some(None) => {
                if let Some(nice) = crate::host::yield_priority() {
                    self.state.lock().expect("the scorer").yielded[k] = Some(nice);
                }
            }
            Some(Some(nice)) if crate::host::restore_priority(nice) => {
                self.state.lock().expect("the scorer").yielded[k] = None;
            }
            _ => {}
        }
    }

    /// The robots whose threads yield their priority (found half a window ahead of the slowest,
    /// and not the slowest since).
    pub fn yielded(&self) -> Vec<bool> {
        self.state.lock().expect("the scorer").yielded.iter().map(Option::is_some).collect()
    }

    /// Robot `k` deposits no more: nobody waits for it.
    pub fn stop(&self, k: usize) {
        self.state.lock().expect("the scorer").stopped[k] = true;
        self.moved.notify_all();
    }

    /// Every robot's scores of the slots `from..to`, when every robot has deposited them and
    /// none was forgotten.
    pub fn scores_between(&self, from: u32, to: u32) -> Option<Vec<Vec<SlotScore>>> {
        let st = self.state.lock().expect("the scorer");
        if from < st.base || st.next.iter().any(|&n| n < to) {
            return None;
        }
        // Every slot has a score, from `base`: slot s's is at s − base.
        let at = |slot: u32, s: &Vec<SlotScore>| ((slot - st.base) as usize).min(s.len());
        Some(st.scores.iter().map(|s| s[at(from, s)..at(to, s)].to_vec()).collect())
    }

    /// Forgets the scores before `slot` (handed to the records by [`Scorer::scores_between`]):
    /// what the scorer holds does not grow with the run.
    pub fn forget_before(&self, slot: u32) {
        let mut st = self.state.lock().expect("the scorer");
        if slot > st.base {
            let n = (slot - st.base) as usize;
            for s in &mut st.scores {
                s.drain(..n.min(s.len()));
            }
            st.base = slot;
        }
    }

    /// Every robot's scores not forgotten (all of them when nothing was: [`Scorer::forget_before`]).
    pub fn into_scores(self) -> Vec<Vec<SlotScore>> {
        self.state.into_inner().expect("the scorer").scores
    }
}

/// Marks a robot stopped when dropped (its thread ends, however it ends).
pub struct Stops<'s>(pub &'s Scorer, pub usize);

impl Drop for Stops<'_> {
    fn drop(&mut self) {
        self.0.stop(self.1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deposit of probabilities `pred`, first-seen slots `seen` and the visible truth `visible`.
    fn deposit_raw(scorer: &Scorer, k: usize, slot: u32, t: SimTime, pred: &[f32], seen: &[u32], visible: &[u8]) {
        scorer.deposit(k, slot, t, SlotBits::of(pred, seen, slot), &Shown::of(visible));
    }

    #[test]
    fn slots_are_scored_when_every_robot_is_in_and_a_robot_ahead_waits() {
        // Four cells: 0 free, 1 surface, 2 hidden, 3 free (dynamic).
        let visible = [metrics::FREE, metrics::SURFACE, metrics::HIDDEN, metrics::FREE];
        let dynamic = [false, false, false, true];
        let scorer = Scorer::new(2, &dynamic, Some(2), 0, Vec::new());
        let seen = [0u32, 0, 0, 0];
        std::thread::scope(|s| {
            s.spawn(|| {
                let _stops = Stops(&scorer, 0);
                for slot in 1..6 {
                    deposit_raw(&scorer, 0, slot - 1, SimTime(i64::from(slot)), &[0.1, 0.9, 0.9, 0.9], &seen, &visible);
                }
            });
            s.spawn(|| {
                let _stops = Stops(&scorer, 1);
                for slot in 1..6 {
                    std::thread::sleep(std::time::Duration::from_millis(3));
                    deposit_raw(&scorer, 1, slot - 1, SimTime(i64::from(slot)), &[0.1, 0.9, 0.9, 0.1], &seen, &visible);
                }
            });
        });
        let between = scorer.scores_between(1, 3).unwrap();
        let scores = scorer.into_scores();
        assert_eq!(between, vec![scores[0][1..3].to_vec(), scores[1][1..3].to_vec()]);
        // Slot 0: nothing observed before it; then cells 0, 1, 3 scored, A wrong on 3.
        assert_eq!((scores[0][0].cells, scores[1][0].cells), (0, 0));
        let (a, b) = (scores[0][1], scores[1][1]);
        assert_eq!((a.cells, a.wrong, a.dynamic_cells, a.dynamic_wrong), (3, 1, 1, 1));
        assert_eq!((b.cells, b.wrong, b.dynamic_cells, b.dynamic_wrong), (3, 0, 1, 0));
        assert_eq!(scores[0].len(), 5);
    }

    #[test]
    fn a_robot_half_a_window_ahead_yields_its_priority_and_the_slowest_never() {
        let visible = [metrics::FREE];
        let scorer = Scorer::new(2, &[false], Some(4), 0, Vec::new());
        let deposit = |k: usize, slots: std::ops::Range<u32>| {
            for slot in slots {
                deposit_raw(&scorer, k, slot, SimTime(i64::from(slot)), &[0.5], &[0], &visible);
            }
        };
        let linux = cfg!(target_os = "linux");
        std::thread::scope(|s| {
            s.spawn(|| {
                let before = crate::host::niceness();
                // Robot 1 alone: slots 0 and 1 are less than half a window (2) ahead of robot 0.
                deposit(1, 0..2);
                assert_eq!((scorer.yielded(), crate::host::niceness()), (vec![false, false], before));
                deposit(1, 2..4);
                if linux && before < 19 {
                    assert_eq!(scorer.yielded(), [false, true]);
                    assert_eq!(crate::host::niceness(), (before + crate::host::YIELD_NICENESS).min(19));
                }
                // Robot 0, behind, deposits: it never yields.
                deposit(0, 0..6);
                assert!(!scorer.yielded()[0]);
                // Robot 1 now the slowest: it takes its priority back where it may.
                deposit(1, 4..5);
                let back = scorer.yielded() == [false, false];
                assert_eq!(crate::host::niceness() == before, back || !linux || before == 19);
            })
            .join()
            .unwrap();
        });
    }

    #[test]
    fn a_stopped_robot_is_waited_for_no_more() {
        let scorer = Scorer::new(2, &[false], Some(1), 0, Vec::new());
        scorer.stop(1);
        for slot in 0..5 {
            deposit_raw(&scorer, 0, slot, SimTime(i64::from(slot)), &[0.9], &[0], &[metrics::SURFACE]);
        }
        assert!(scorer.scores_between(0, 3).is_none(), "robot 1 never gave slots 0-2");
        assert!(scorer.into_scores()[0].is_empty(), "no slot has both robots");
    }

    #[test]
    fn scores_handed_to_the_records_are_forgotten_and_a_resumed_scorer_goes_on_from_them() {
        let deposit = |scorer: &Scorer, slots: std::ops::Range<u32>| {
            for slot in slots {
                for k in 0..2 {
                    let p = if slot % 2 == 0 { 0.9 } else { 0.1 };
                    deposit_raw(scorer, k, slot, SimTime(i64::from(slot)), &[p], &[0], &[metrics::SURFACE]);
                }
            }
        };
        let whole = Scorer::new(2, &[false], None, 0, Vec::new());
        deposit(&whole, 0..8);
        let whole = whole.into_scores();
        // Days of 3 slots: each midnight's day handed out, then forgotten.
        let scorer = Scorer::new(2, &[false], None, 0, Vec::new());
        deposit(&scorer, 0..4);
        let day1 = scorer.scores_between(0, 3).unwrap();
        scorer.forget_before(3);
        assert!(scorer.scores_between(0, 3).is_none(), "forgotten: the records have it");
        assert_eq!(day1, vec![whole[0][0..3].to_vec(), whole[1][0..3].to_vec()]);
        // A checkpoint at slot 5 holds the slots since midnight; the scorer resumed from it.
        deposit(&scorer, 4..5);
        let since = scorer.scores_between(3, 5).unwrap();
        let resumed = Scorer::new(2, &[false], None, 5, since);
        deposit(&resumed, 5..8);
        assert_eq!(resumed.scores_between(3, 6).unwrap()[1], whole[1][3..6].to_vec());
        let tail = resumed.into_scores();
        assert_eq!(tail, vec![whole[0][3..8].to_vec(), whole[1][3..8].to_vec()]);
    }
}
