//! Where the twin's events go: the [`EventSink`] trait, what flows through it ([`Emitted`]), the
//! sink that takes nothing ([`NullSink`]), a fan-out to several sinks ([`Fanout`]), and the
//! deterministic merge of robots running on their own threads ([`Merge`]).
//!
//! The twin emits every event, sweep, map picture and reachability map of a robot, in the
//! robot's time order, to its sink; the MCAP log and the Rerun recording are two sinks (in
//! `viewers`). A sink that is not [`EventSink::enabled`] is never given anything, and the twin
//! does not build what it would have been given (no sweep copies, no map pictures): running with
//! no sink costs nothing.

use crate::{Event, SimTime, SweepData};
use std::sync::mpsc::{Receiver, SyncSender};

/// One item of a robot's stream.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Emitted {
    /// An event of the robot's day.
    Event(Event),
    /// A sweep (taken at `data.time`) as folded into the map at `at`, compact (it rebuilds the
    /// rays bit for bit).
    Sweep { at: SimTime, data: SweepData },
    /// The map's cells predicted occupied at `time` (centre, metres; periodic or static), each a
    /// cube of edge `size` metres.
    MapCells { time: SimTime, size: f64, cells: Vec<([f64; 3], bool)> },
    /// The periodic cells (seen in both states) predicted occupied at `time` on the map the
    /// robot plans on (at every slot; the static ones are in `MapCells`).
    Predicted { time: SimTime, size: f64, cells: Vec<[f64; 3]> },
    /// A 2D field over the floor at `time`: `layer` "reachability" (p per cell, at every plan) or
    /// "gain" (the Planner's E = p_reach · I in bits, at every plan), row-major from `origin` (x, y
    /// of the first cell's corner), `cols` cells a row, each `resolution` metres.
    Grid { time: SimTime, layer: String, origin: [f64; 2], resolution: f64, cols: u32, values: Vec<f32> },
}

impl Emitted {
    pub fn time(&self) -> SimTime {
        match self {
            Emitted::Event(e) => e.time(),
            Emitted::Sweep { at, .. } => *at,
            Emitted::MapCells { time, .. } | Emitted::Predicted { time, .. } | Emitted::Grid { time, .. } => *time,
        }
    }
}

/// What a sink says when it cannot take an item (a write failed): the robot stops.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SinkError(pub String);

/// Takes the items of robots' streams, each robot's in its time order.
pub trait EventSink {
    /// Whether the sink takes anything; if not, emitters may skip building items.
    fn enabled(&self) -> bool {
        true
    }
    /// One item of robot `robot` (a short lower-case name: "st", "so", "ros2").
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError>;
}

/// Takes nothing, and says so.
#[derive(Clone, Copy, Debug, Default)]
pub struct NullSink;

impl EventSink for NullSink {
    fn enabled(&self) -> bool {
        false
    }
    fn emit(&mut self, _: &str, _: Emitted) -> Result<(), SinkError> {
        Ok(())
    }
}

/// Keeps every item (for tests and small tools).
#[derive(Clone, Debug, Default)]
pub struct VecSink(pub Vec<(String, Emitted)>);

impl EventSink for VecSink {
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        self.0.push((robot.to_string(), item));
        Ok(())
    }
}

/// Gives every item to each of its sinks, in order (only to those enabled).
pub struct Fanout<'a>(pub Vec<&'a mut dyn EventSink>);

impl EventSink for Fanout<'_> {
    fn enabled(&self) -> bool {
        self.0.iter().any(EventSink::enabled)
    }
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        let n = self.0.iter().filter(|s| s.enabled()).count();
        let mut given = 0;
        for s in self.0.iter_mut().filter(EventSink::enabled) {
            given += 1;
            if given == n {
                return s.emit(robot, item);
            }
            s.emit(robot, item.clone())?;
        }
        Ok(())
    }
}

impl<T: EventSink + ?Sized> EventSink for &mut T {
    fn enabled(&self) -> bool {
        (**self).enabled()
    }
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        (**self).emit(robot, item)
    }
}

impl<T: EventSink + ?Sized> EventSink for Box<T> {
    fn enabled(&self) -> bool {
        (**self).enabled()
    }
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        (**self).emit(robot, item)
    }
}

/// The sending end of one robot's stream, for a robot on its own thread; see [`Merge`].
pub struct ChannelSink {
    tx: SyncSender<Emitted>,
}

impl EventSink for ChannelSink {
    fn emit(&mut self, _: &str, item: Emitted) -> Result<(), SinkError> {
        self.tx.send(item).map_err(|_| SinkError("the log writer stopped".into()))
    }
}

/// Merges the streams of robots on their own threads into one sink, deterministically: the next
/// item is always the earliest head of all streams (the first robot's at a tie), taken only once
/// every stream has a head or has ended, so the merged order never depends on the threads'
/// timing. Each channel holds at most `capacity` items, so a robot that runs ahead waits.
pub struct Merge {
    robots: Vec<(String, Receiver<Emitted>)>,
}

impl Merge {
    /// One stream per robot name; returns the merge and each robot's sending end.
    pub fn new(robots: &[&str], capacity: usize) -> (Merge, Vec<ChannelSink>) {
        let mut rx = Vec::new();
        let mut tx = Vec::new();
        for r in robots {
            let (t, r_) = std::sync::mpsc::sync_channel(capacity);
            rx.push((r.to_string(), r_));
            tx.push(ChannelSink { tx: t });
        }
        (Merge { robots: rx }, tx)
    }

    /// Forwards every item to `out` until all streams end (all senders dropped). On an error of
    /// `out`, stops reading: the robots' next sends fail and they stop.
    pub fn run(self, out: &mut dyn EventSink) -> Result<(), SinkError> {
        let n = self.robots.len();
        let mut heads: Vec<Option<Emitted>> = vec![None; n];
        let mut open = vec![true; n];
        loop {
            for k in 0..n {
                if heads[k].is_none() && open[k] {
                    match self.robots[k].1.recv() {
                        Ok(item) => heads[k] = Some(item),
                        Err(_) => open[k] = false,
                    }
                }
            }
            let next = (0..n).filter(|&k| heads[k].is_some()).min_by_key(|&k| heads[k].as_ref().map(Emitted::time));
            let Some(k) = next else { return Ok(()) };
            let item = heads[k].take().expect("a head");
            out.emit(&self.robots[k].0, item)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(ms: i64) -> Emitted {
        Emitted::Event(Event::Docked { time: SimTime(ms), battery: 1.0 })
    }

    #[test]
    fn the_merge_is_in_time_order_first_robot_first_whatever_the_threads_do() {
        for delay in [0u64, 1, 3] {
            let (merge, senders) = Merge::new(&["a", "b"], 2);
            let mut out = VecSink::default();
            std::thread::scope(|s| {
                for (k, mut tx) in senders.into_iter().enumerate() {
                    s.spawn(move || {
                        for t in [0, 5, 5, 10, 20] {
                            if k == 1 {
                                std::thread::sleep(std::time::Duration::from_millis(delay));
                            }
                            tx.emit("", ev(t + k as i64 * 5)).unwrap();
                        }
                    });
                }
                merge.run(&mut out).unwrap();
            });
            let got: Vec<(String, i64)> = out.0.iter().map(|(r, e)| (r.clone(), e.time().ms())).collect();
            let want: Vec<(String, i64)> = [
                ("a", 0),
                ("a", 5),
                ("a", 5),
                ("b", 5),
                ("a", 10),
                ("b", 10),
                ("b", 10),
                ("b", 15),
                ("a", 20),
                ("b", 25),
            ]
            .iter()
            .map(|(r, t)| (r.to_string(), *t))
            .collect();
            assert_eq!(got, want, "delay {delay}");
        }
    }

    #[test]
    fn a_fanout_gives_every_item_to_each_enabled_sink() {
        let (mut a, mut b, mut null) = (VecSink::default(), VecSink::default(), NullSink);
        let mut f = Fanout(vec![&mut a, &mut null, &mut b]);
        assert!(f.enabled());
        f.emit("st", ev(1)).unwrap();
        f.emit("so", ev(2)).unwrap();
        assert_eq!(a.0, b.0);
        assert_eq!(a.0.len(), 2);
        assert!(!Fanout(vec![&mut null]).enabled());
    }
}
