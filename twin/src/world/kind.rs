//! The kinds of dynamic objects and the shapes of their states, in the object's own frame (x
//! forward along its yaw, y to its left, z up from its pose), posed at the state's pose plus the
//! state's pose noise.
//!
//! | kind | state 0 | state 1 | state 2 | state 3 |
//! |---|---|---|---|---|
//! | `workplace` | an empty chair (seat 0.5 × 0.5 × 0.45 m, backrest to 0.95 m) | the chair and a seated person (0.4 × 0.44 m, from 0.45 to 1.3 m) | as 1, and a person standing 0.65 m to the left (0.3 × 0.4 × 1.75 m) | as 2, and another standing 0.65 m to the right |
//! | `sofa_seat` | nobody | a seated person (0.4 × 0.44 m, from 0.42 to 1.2 m) | | |
//! | `cupboard_door` | closed: a panel 0.02 × 0.9 m, from 5 cm above the floor to as high above the pose | open (out of the way) | | |
//!
//! State 3 of a workplace is not in the database's description, but its file has it twice (two
//! half-hours of workplaces 3 and 11): a gathering at a desk.

use super::{ObjectSpec, Placed};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Workplace,
    SofaSeat,
    CupboardDoor,
}

impl Kind {
    /// Number of states.
    pub fn states(self) -> u8 {
        match self {
            Kind::Workplace => 4,
            Kind::SofaSeat | Kind::CupboardDoor => 2,
        }
    }

    /// Number of poses a world file gives (states 2 and 3 of a workplace use the pose of state 1).
    pub fn posed_states(self) -> usize {
        2
    }

    /// Whether state `s` is "in use": somebody there, or a door open.
    pub fn in_use(self, s: u8) -> bool {
        s >= 1
    }
}

/// A box in the object's frame: min and max corners.
type LocalBox = ([f64; 3], [f64; 3]);

const CHAIR: [LocalBox; 2] = [([-0.25, -0.25, 0.0], [0.25, 0.25, 0.45]), ([-0.27, -0.22, 0.45], [-0.22, 0.22, 0.95])];
const SEATED: LocalBox = ([-0.2, -0.22, 0.45], [0.2, 0.22, 1.3]);
const STANDING: LocalBox = ([-0.15, 0.45, 0.0], [0.15, 0.85, 1.75]);
const STANDING_RIGHT: LocalBox = ([-0.15, -0.85, 0.0], [0.15, -0.45, 1.75]);
const ON_SOFA: LocalBox = ([-0.2, -0.22, 0.42], [0.2, 0.22, 1.2]);

/// Appends the shapes of object `ob` in `state` (with pose noise `jitter`: x, y, z, yaw°) to `out`.
pub fn shapes(ob: &ObjectSpec, state: u8, jitter: [f64; 4], out: &mut Vec<Placed>) {
    let pose_of = |s: usize| {
        let p = ob.poses[s.min(ob.poses.len() - 1)];
        [p[0] + jitter[0], p[1] + jitter[1], p[2] + jitter[2], (p[3] + jitter[3]).to_radians()]
    };
    let mut put = |pose: [f64; 4], b: &LocalBox| {
        let c = [f64::midpoint(b.0[0], b.1[0]), f64::midpoint(b.0[1], b.1[1]), f64::midpoint(b.0[2], b.1[2])];
        let (s, co) = libm::sincos(pose[3]);
        out.push(Placed {
            center: [pose[0] + co * c[0] - s * c[1], pose[1] + s * c[0] + co * c[1], pose[2] + c[2]],
            half: [0, 1, 2].map(|i| (b.1[i] - b.0[i]) / 2.0),
            yaw: pose[3],
        });
    };
    match (ob.kind, state) {
        (Kind::Workplace, 0) => CHAIR.iter().for_each(|b| put(pose_of(0), b)),
        (Kind::Workplace, s) => {
            let p = pose_of(1);
            CHAIR.iter().for_each(|b| put(p, b));
            put(p, &SEATED);
            if s >= 2 {
                put(p, &STANDING);
            }
            if s >= 3 {
                put(p, &STANDING_RIGHT);
            }
        }
        (Kind::SofaSeat, 0) => {}
        (Kind::SofaSeat, _) => put(pose_of(1), &ON_SOFA),
        (Kind::CupboardDoor, 0) => {
            let p = pose_of(0);
            let h = (p[2] - 0.05).max(0.05);
            put(p, &([-0.01, -0.45, -h], [0.01, 0.45, h]));
        }
        (Kind::CupboardDoor, _) => {}
    }
}
