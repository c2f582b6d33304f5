//! Seeded random streams: one master seed, and for every component its own ChaCha stream named
//! after it, so that a new draw in one component never shifts another's.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha12Rng;

/// The names of a run's random streams, each written once: a component draws only from its own.
pub mod streams {
    /// The activity read from a database (the poses' jitter within their errors).
    pub const ACTIVITY: &str = "world.activity";
    /// The generated office life: habits, days, meetings, the lounge, the cupboards, poses.
    pub const LIFE_HABITS: &str = "world.life.habits";
    pub const LIFE_DAYS: &str = "world.life.days";
    pub const LIFE_MEETINGS: &str = "world.life.meetings";
    pub const LIFE_LOUNGE: &str = "world.life.lounge";
    pub const LIFE_CUPBOARDS: &str = "world.life.cupboards";
    pub const LIFE_POSES: &str = "world.life.poses";
    pub const LIFE_STAFF: &str = "world.life.staff";
    pub const LIFE_MOVES: &str = "world.life.moves";
    /// A robot's Scheduler and its sensor's noise: `<name>.<robot>` ([`super::Seeds::robot_stream`]).
    pub const SCHEDULE: &str = "explore.schedule";
    pub const SENSOR: &str = "robot.sensor";
}

/// The master seed of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Seeds {
    pub master: u64,
}

/// FNV-1a of a stream's name: the stream number (stable across versions and platforms).
fn stream_id(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

impl Seeds {
    pub fn new(master: u64) -> Self {
        Seeds { master }
    }

    /// The stream of component `name` (e.g. `"world.activity"`, `"robot.sensor"`).
    pub fn stream(&self, name: &str) -> Stream {
        let mut rng = ChaCha12Rng::seed_from_u64(self.master);
        rng.set_stream(stream_id(name));
        Stream(rng)
    }

    /// The stream `name` of robot `robot` (`st`, `so`): `<name>.<robot>`.
    pub fn robot_stream(&self, name: &str, robot: &str) -> Stream {
        self.stream(&format!("{name}.{robot}"))
    }
}

/// One component's random stream.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Stream(ChaCha12Rng);

impl Stream {
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0.random::<f64>()
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// An integer in lo..hi (hi exclusive; lo if the range is empty).
    pub fn below(&mut self, lo: i64, hi: i64) -> i64 {
        if hi <= lo {
            lo
        } else {
            self.0.random_range(lo..hi)
        }
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// A normal deviate (Box-Muller on two uniform draws, written out so that it is the same
    /// everywhere).
    pub fn normal(&mut self, mean: f64, sd: f64) -> f64 {
        let u1 = 1.0 - self.unit();
        let u2 = self.unit();
        mean + sd * (-2.0 * libm::log(u1)).sqrt() * libm::cos(std::f64::consts::TAU * u2)
    }

    /// A fresh seed drawn from this stream, for a batch of work split into sub-streams.
    pub fn seed(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Sub-stream `index` of a batch seeded by `seed` (see `seed`): the same whatever the order
    /// or the thread the batch's parts run on.
    pub fn sub(seed: u64, index: u64) -> Stream {
        let mut rng = ChaCha12Rng::seed_from_u64(seed);
        rng.set_stream(index);
        Stream(rng)
    }

    /// The raw stream, for crates that take an `Rng`.
    pub fn rng(&mut self) -> &mut impl Rng {
        &mut self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_independent_and_reproducible() {
        let s = Seeds::new(1);
        let a1: Vec<f64> = (0..5)
            .map({
                let mut r = s.stream("a");
                move |_| r.unit()
            })
            .collect();
        // Drawing from another stream in between changes nothing in "a".
        let mut b = s.stream("b");
        let _ = b.unit();
        let mut a = s.stream("a");
        let a2: Vec<f64> = (0..5).map(|_| a.unit()).collect();
        assert_eq!(a1, a2);
        let mut b2 = s.stream("b");
        assert_ne!(a1[0], b2.unit());
        assert_ne!(a1[0], Seeds::new(2).stream("a").unit());
        let mut n = s.stream("n");
        let xs: Vec<f64> = (0..4000).map(|_| n.normal(1.0, 2.0)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 1.0).abs() < 0.15, "{mean}");
        let mut r = s.stream("r");
        assert!((0..100).all(|_| (3..7).contains(&r.below(3, 7))));
    }
}
