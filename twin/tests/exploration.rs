//! Hand-built worlds with a perfect sensor, to check where the exploration goes, when, and why:
//!
//! - a closed room (a floor, four walls, a ceiling: every ray returns) whose door to a closet
//!   opens at 10:00 every day for an hour: both gains draw ST's tours to the door by day 3, more
//!   often than the share of candidate places near it (chance);
//! - the same room with a window in the far wall onto a void (a ray through it returns nothing,
//!   so the cells beyond stay unknown for ever): the paper's gain is drawn to the window day after
//!   day, and the observable gain, which learns from its own sweeps that they resolve nothing
//!   there, still finds the door;
//! - the schedule follows the office: with the door opening at 15:00 instead of 10:00, ST's
//!   schedule (the slots drawn at midnight from E_G) changes.

use twin::experiment::{Config, Run};
use twin::explore::GainKind;
use twin::kernel::{SimTime, DAY_MS, HOUR_MS};
use twin::world::activity::Activity;
use twin::world::{World, WorldFile};

const DOOR: [f64; 2] = [6.0, 2.0];
const WINDOW: [f64; 2] = [0.0, 2.0];
/// "Near": within this distance of the door or the window (metres).
const NEAR: f64 = 1.5;

/// The room: 6 × 4 m, 2.5 m high (with the sensor's 8 m range every ray inside it returns), its
/// door (y 1.5-2.5 in the east wall) onto a closet; with `window`, a window (y 1-3, z 0.8-2.2) in
/// the west wall onto nothing (no floor, no wall: a ray through it returns nothing).
fn world(window: bool) -> World {
    let west = if window {
        r#"
            [[solid]]
            name = "west wall, south"
            min = [-0.1, -0.1, 0.0]
            max = [0.0, 1.0, 2.5]
            [[solid]]
            name = "west wall, north"
            min = [-0.1, 3.0, 0.0]
            max = [0.0, 4.1, 2.5]
            [[solid]]
            name = "west wall, sill"
            min = [-0.1, 1.0, 0.0]
            max = [0.0, 3.0, 0.8]
            [[solid]]
            name = "west wall, lintel"
            min = [-0.1, 1.0, 2.2]
            max = [0.0, 3.0, 2.5]
        "#
    } else {
        r#"
            [[solid]]
            name = "west wall"
            min = [-0.1, -0.1, 0.0]
            max = [0.0, 4.1, 2.5]
        "#
    };
    let text = format!(
        r#"
            object = []
            [office]
            name = "room"
            min = [0.0, 0.0]
            max = [6.0, 4.0]
            height = 2.5
            dock = [3.0, 0.5, 0.0]
            door = {{ min = [6.0, 1.5, 0.0], max = [6.1, 2.5, 2.1] }}
            [[solid]]
            name = "floor"
            min = [-0.1, -0.1, -0.1]
            max = [7.1, 4.1, 0.0]
            [[solid]]
            name = "ceiling"
            min = [-0.1, -0.1, 2.5]
            max = [7.1, 4.1, 2.6]
            [[solid]]
            name = "south wall"
            min = [-0.1, -0.1, 0.0]
            max = [6.1, 0.0, 2.5]
            [[solid]]
            name = "north wall"
            min = [-0.1, 4.0, 0.0]
            max = [6.1, 4.1, 2.5]
            [[solid]]
            name = "east wall, south"
            min = [6.0, 0.0, 0.0]
            max = [6.1, 1.5, 2.5]
            [[solid]]
            name = "east wall, north"
            min = [6.0, 2.5, 0.0]
            max = [6.1, 4.0, 2.5]
            [[solid]]
            name = "east wall, over the door"
            min = [6.0, 1.5, 2.1]
            max = [6.1, 2.5, 2.5]
            [[solid]]
            name = "closet, south"
            min = [6.1, 1.3, 0.0]
            max = [7.0, 1.4, 2.5]
            [[solid]]
            name = "closet, north"
            min = [6.1, 2.6, 0.0]
            max = [7.0, 2.7, 2.5]
            [[solid]]
            name = "closet, back"
            min = [7.0, 1.3, 0.0]
            max = [7.1, 2.7, 2.5]
            {west}
        "#
    );
    World::new(WorldFile::parse(&text, "room").unwrap())
}

/// The door opens at 10:00 and closes at 11:00 every day.
fn activity(days: i64) -> Activity {
    activity_at(days, 10)
}

/// The door opens at `hour` and closes an hour later every day.
fn activity_at(days: i64, hour: i64) -> Activity {
    let mut door = Vec::new();
    for d in 0..days {
        door.push((SimTime(d * DAY_MS + hour * HOUR_MS), true));
        door.push((SimTime(d * DAY_MS + (hour + 1) * HOUR_MS), false));
    }
    Activity { timelines: Vec::new(), door, end: SimTime(days * DAY_MS), moves: Vec::new() }
}

fn config(gain: GainKind, days: i64) -> Config {
    let mut c = Config::default();
    c.experiment.days = days;
    c.planner.goals = 3;
    c.planner.gain = gain;
    c.robot.sensor.rays = 8000;
    c.robot.sensor.fov.range = 8.0;
    c.map.resolution = 0.2;
    // From the void beyond the window (x down to -8.1, the sensor's range) to the closet's back
    // wall, floor to above the ceiling.
    c.map.origin = [-8.1, -0.5, -0.1];
    c.map.size = [78, 25, 15];
    c
}

/// ST's tour goals on days 3 on (from its plans), and the shares of them near the door and near
/// the window.
struct Goals {
    late: Vec<[f64; 2]>,
}

impl Goals {
    fn share_near(&self, p: [f64; 2]) -> f64 {
        let near = self.late.iter().filter(|g| libm::hypot(g[0] - p[0], g[1] - p[1]) < NEAR).count();
        near as f64 / self.late.len().max(1) as f64
    }
}

fn st_goals(window: bool, gain: GainKind, days: i64) -> Goals {
    let w = world(window);
    let a = activity(days);
    let c = config(gain, days);
    let mut r = Run::new(&c, &w, &a).unwrap();
    r.keep_events(true);
    r.run().unwrap();
    let late = r
        .events()
        .iter()
        .filter_map(|e| match e {
            events::Event::PlanMade { time, goals, .. } if time.day() >= 2 => Some(goals.clone()),
            _ => None,
        })
        .flatten()
        .collect();
    if std::env::var("EXPLORATION_DEBUG").is_ok() {
        for e in r.events() {
            if let events::Event::PlanMade { time, goals, e, .. } = e {
                eprintln!("{gain:?} window {window} {} {:?} {:?}", time.ms() / 60_000, goals, e);
            }
        }
    }
    Goals { late }
}

/// Chance: the share of the candidate places (the reachability map's 0.5 m cells of the room)
/// near `p`.
fn chance(p: [f64; 2]) -> f64 {
    let (mut near, mut all) = (0, 0);
    for i in 0..12 {
        for j in 0..8 {
            let c = [0.25 + 0.5 * i as f64, 0.25 + 0.5 * j as f64];
            all += 1;
            near += usize::from(libm::hypot(c[0] - p[0], c[1] - p[1]) < NEAR);
        }
    }
    near as f64 / all as f64
}

#[test]
fn in_a_closed_room_both_gains_draw_st_to_the_door_that_opens_at_ten() {
    for gain in [GainKind::Paper, GainKind::Observable] {
        let g = st_goals(false, gain, 4);
        assert!(g.late.len() > 30, "{gain:?}: {} goals", g.late.len());
        let (door, base) = (g.share_near(DOOR), chance(DOOR));
        eprintln!("closed room, {gain:?}: {door:.2} of {} goals near the door, chance {base:.2}", g.late.len());
        assert!(door > 1.5 * base, "{gain:?}: {:.2} of the goals near the door, chance {base:.2}", door);
    }
}

#[test]
fn beside_a_window_that_never_returns_the_paper_gain_stays_there_and_observable_finds_the_door() {
    let paper = st_goals(true, GainKind::Paper, 4);
    let (window, base) = (paper.share_near(WINDOW), chance(WINDOW));
    assert!(
        window > 1.5 * base && window > paper.share_near(DOOR),
        "paper: {window:.2} of the goals near the window (chance {base:.2}), {:.2} near the door",
        paper.share_near(DOOR)
    );
    let observable = st_goals(true, GainKind::Observable, 4);
    let (door, base) = (observable.share_near(DOOR), chance(DOOR));
    eprintln!(
        "with the window: paper {window:.2} near the window, {:.2} near the door; observable {door:.2} near the door, {:.2} near the window; chance {base:.2} and {:.2}",
        paper.share_near(DOOR),
        observable.share_near(WINDOW),
        chance(WINDOW)
    );
    assert!(
        door > 1.5 * base && observable.share_near(WINDOW) < window,
        "observable: {door:.2} near the door (chance {base:.2}), {:.2} near the window (paper {window:.2})",
        observable.share_near(WINDOW)
    );
}

#[test]
fn st_schedule_changes_when_the_activity_does() {
    let schedule = |hour: i64, gain: GainKind| {
        let (w, a, c) = (world(false), activity_at(4, hour), config(gain, 4));
        let mut r = Run::new(&c, &w, &a).unwrap();
        r.keep_events(true);
        r.run().unwrap();
        let (mut chosen, mut e_g) = (Vec::new(), Vec::new());
        for e in r.events() {
            if let events::Event::ScheduleMade { time, chosen: ch, e_g: v, .. } = e {
                if time.day() >= 2 {
                    chosen.extend(ch.iter().copied());
                    e_g.extend(v.iter().copied());
                }
            }
        }
        (chosen, e_g)
    };
    for gain in [GainKind::Paper, GainKind::Observable] {
        let (ten, three) = (schedule(10, gain), schedule(15, gain));
        assert_ne!(ten.1, three.1, "{gain:?}: E_G per slot");
        assert_ne!(ten.0, three.0, "{gain:?}: the slots drawn");
    }
}
