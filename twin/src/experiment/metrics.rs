//! The paper's metrics, defined as the paper defines them (`../shared/notes/paper-metrics.md`):
//!
//! - the **visible ground truth** of a slot ([`visible_truth`]): what noise-free sweeps from
//!   everywhere in the office would see, i.e. every free cell and every occupied cell with a free
//!   face neighbour (a surface); the inside of an object is no part of it;
//! - the **model error** at a slot ([`score_slot`]): cells of the visible truth observed by every
//!   map compared, whose state (predicted for the slot, or last observed) differs from it, over
//!   those cells; split into *dynamic* cells (their true state changes during the run) and static
//!   ones;
//! - the **changes observed in a tour** ([`ChangeCount`]): the net change of the last-observed map
//!   over the tour, thresholded at 0.5 with a never-seen cell at 0.5 (so counted occupied: a first
//!   observation of free space is a change), split into first observations, flips the ground truth
//!   confirms (the cell's true state differs between its last two observations) and the others
//!   (noise);
//! - **Table I** ([`table1_locations`]): six workplaces with a regular occupant, each by the
//!   authors' region (a 1 m × 1 m box, 0.1-1.6 m high) or by the cells of its seated person that
//!   a sensor can see ([`Table1Kind`]);
//! - the **census** of a plan ([`census`]): where the information it expects comes from (cells
//!   observed; never observed along directions that return nothing, occluded, resolvable, inside
//!   objects, unseen surfaces): the referee's, with the truth.
//!
//! (Over 600 lines: each metric's definition is tested here on hand-built worlds whose answers
//! are known, about 230 lines of tests beside some 570 of metrics. The `Referee` calls them;
//! they stay together because the tests share the hand-built worlds.)

use crate::kernel::SimTime;
use crate::map::{CellState, GridGeometry};
use crate::world::activity::Activity;
use crate::world::kind::Kind;
use crate::world::{Scene, World};
use serde::{Deserialize, Serialize};

/// A cell of the visible truth: not part of it (the inside of an object).
pub const HIDDEN: u8 = 0;
/// A cell of the visible truth: free.
pub const FREE: u8 = 1;
/// A cell of the visible truth: occupied, at a surface.
pub const SURFACE: u8 = 2;

/// The visible truth of a voxelized scene (`truth`, linear order of `geom`): [`FREE`] for a free
/// cell, [`SURFACE`] for an occupied cell with a free face neighbour inside the grid, [`HIDDEN`]
/// for the others (the inside of objects, and occupied cells walled in at the grid's edge).
pub fn visible_truth(truth: &[bool], geom: &GridGeometry, out: &mut Vec<u8>) {
    let [nx, ny, _] = geom.dims.map(|d| d as usize);
    let n = truth.len();
    let sz = nx * ny;
    // Per cell 1 when free, then per cell 1 when a face neighbour inside the grid is free: each
    // of the six neighbours as one pass over whole slices (rows for x, planes' rows for y, the
    // grid for z), which the compiler does many cells at a time.
    let free: Vec<u8> = truth.iter().map(|&t| u8::from(!t)).collect();
    let mut near = vec![0u8; n];
    let or_from = |near: &mut [u8], from: &[u8]| near.iter_mut().zip(from).for_each(|(a, &f)| *a |= f);
    if nx > 1 {
        for (a, f) in near.chunks_exact_mut(nx).zip(free.chunks_exact(nx)) {
            or_from(&mut a[1..], &f[..nx - 1]);
            or_from(&mut a[..nx - 1], &f[1..]);
        }
    }
    if ny > 1 {
        for (a, f) in near.chunks_exact_mut(sz).zip(free.chunks_exact(sz)) {
            or_from(&mut a[nx..], &f[..sz - nx]);
            or_from(&mut a[..sz - nx], &f[nx..]);
        }
    }
    if n > sz {
        or_from(&mut near[sz..], &free[..n - sz]);
        or_from(&mut near[..n - sz], &free[sz..]);
    }
    // FREE (1) for a free cell, SURFACE (2) for an occupied one beside a free one, else HIDDEN (0).
    out.clear();
    out.extend(free.iter().zip(&near).map(|(&f, &a)| f | ((a & (f ^ 1)) << 1)));
}

/// The voxelized truth and visible truth of the office at a time, made again only when the scene
/// changed (an object's state, its pose noise or the door): the real week changes at most every
/// half-hour.
#[derive(Default, Serialize, Deserialize)]
pub struct TruthCache {
    key: Option<Vec<u64>>,
    /// Occupied per cell (the whole volume of every box).
    #[serde(with = "crate::plain")]
    pub truth: Vec<bool>,
    /// [`visible_truth`] of `truth`.
    #[serde(with = "crate::plain")]
    pub visible: Vec<u8>,
    /// How many times the scene was voxelized.
    pub made: u64,
    /// [`Shown`] of `visible`, and the `made` it was made at (remade when needed).
    #[serde(skip)]
    shown: Option<(u64, Shown)>,
}

impl TruthCache {
    /// Brings the cache to time `t`; true when it was remade.
    pub fn at(&mut self, world: &World, activity: &Activity, geom: &GridGeometry, t: SimTime) -> bool {
        let key = scene_key(world, activity, t);
        if self.key.as_ref() == Some(&key) {
            return false;
        }
        world.voxelize_at(activity, t, geom, &mut self.truth);
        visible_truth(&self.truth, geom, &mut self.visible);
        self.key = Some(key);
        self.made += 1;
        true
    }

    /// The visible truth as bits ([`Shown`]), made once a scene.
    pub fn shown(&mut self) -> &Shown {
        let made = self.made;
        if self.shown.as_ref().is_none_or(|(m, _)| *m != made) {
            self.shown = Some((made, Shown::of(&self.visible)));
        }
        &self.shown.as_ref().expect("made above").1
    }
}

/// The visible truth ([`visible_truth`]) as bits, 64 cells a word: the cells it shows (not
/// [`HIDDEN`]) and those that are [`SURFACE`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Shown {
    pub shown: CellBits,
    pub surface: CellBits,
}

impl Shown {
    pub fn of(visible: &[u8]) -> Self {
        Shown { shown: bits_of(visible, |v| v != HIDDEN), surface: bits_of(visible, |v| v == SURFACE) }
    }
}

/// What makes the office's scene at `t`: the door, and each object's state and pose noise (two
/// times of one key have the same scene).
fn scene_key(world: &World, activity: &Activity, t: SimTime) -> Vec<u64> {
    let mut key = Vec::with_capacity(world.file.objects.len() * 5 + 1);
    key.push(u64::from(activity.door_open(t)));
    for ob in &world.file.objects {
        let (s, j) = activity.state(ob.column, t);
        key.push(s as u64);
        key.extend(j.iter().map(|v| v.to_bits()));
    }
    key
}

/// The cells whose true state changes during `slots` (times): the dynamic cells, as a bit per
/// cell; and how many distinct scenes it took (one more at each slot whose scene is not the
/// slot before's). The two halves of the slots on two threads: a cell is dynamic when it
/// differs from its half's first scene somewhere in a half, or between the halves' first scenes.
pub fn dynamic_cells(world: &World, activity: &Activity, geom: &GridGeometry, slots: &[SimTime]) -> (Vec<bool>, u64) {
    let (a, b) = slots.split_at(slots.len() / 2);
    let (a, b) = std::thread::scope(|s| {
        let first = s.spawn(|| Scenes::over(world, activity, geom, a));
        let second = Scenes::over(world, activity, geom, b);
        (first.join().expect("the first half's scenes"), second)
    });
    match (a.first, b.first) {
        (Some((_, fa)), Some((kb, fb))) => {
            let mut dynamic = a.dynamic;
            for ((d, &y), (&u, &v)) in dynamic.iter_mut().zip(&b.dynamic).zip(fa.iter().zip(&fb)) {
                *d |= y | (u != v);
            }
            // The second half's first scene is no new one when it is the first half's last.
            let same = a.last.as_ref() == Some(&kb);
            (dynamic, a.made + b.made - u64::from(same))
        }
        (Some(_), None) => (a.dynamic, a.made),
        (None, _) => (b.dynamic, b.made),
    }
}

/// The scenes of some slots in order, voxelized once each (the truth only).
struct Scenes {
    /// The first scene's key and truth.
    first: Option<(Vec<u64>, Vec<bool>)>,
    /// The last scene's key.
    last: Option<Vec<u64>>,
    /// The cells that differ from the first scene in some scene.
    dynamic: Vec<bool>,
    made: u64,
}

impl Scenes {
    fn over(world: &World, activity: &Activity, geom: &GridGeometry, slots: &[SimTime]) -> Self {
        let mut sc = Scenes { first: None, last: None, dynamic: vec![false; geom.len()], made: 0 };
        let mut truth = Vec::new();
        for &t in slots {
            let key = scene_key(world, activity, t);
            if sc.last.as_ref() == Some(&key) {
                continue;
            }
            world.voxelize_at(activity, t, geom, &mut truth);
            sc.made += 1;
            match &sc.first {
                None => sc.first = Some((key.clone(), truth.clone())),
                Some((_, f)) => {
                    for ((d, &a), &b) in sc.dynamic.iter_mut().zip(f).zip(&truth) {
                        *d |= a != b;
                    }
                }
            }
            sc.last = Some(key);
        }
        sc
    }
}

/// A set of cells, a bit each (`u64` words, cell i at bit i % 64 of word i / 64).
pub type CellBits = Vec<u64>;

/// What a strategy's map says at one slot, for scoring: the cells it predicts occupied
/// (p > 0.5) and the cells it had observed before the slot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SlotBits {
    pub occupied: CellBits,
    pub observed: CellBits,
}

/// The bits of `f` over `v`, 64 values a word: each whole chunk's 64 answers as bytes (0 or 1),
/// then each 8 bytes gathered into one byte of the word by a multiplication (byte j's bit to
/// bit 56 + j), so that the compiler compares many values at once.
fn bits_of<T: Copy>(v: &[T], f: impl Fn(T) -> bool) -> CellBits {
    let one = |c: &[T]| c.iter().enumerate().fold(0u64, |w, (b, &x)| w | (u64::from(f(x)) << b));
    let mut out = Vec::with_capacity(v.len().div_ceil(64));
    let mut chunks = v.chunks_exact(64);
    for c in &mut chunks {
        let mut bytes = [0u8; 64];
        for (b, &x) in bytes.iter_mut().zip(c) {
            *b = u8::from(f(x));
        }
        let mut w = 0u64;
        for (k, g) in bytes.chunks_exact(8).enumerate() {
            let g = u64::from_le_bytes(g.try_into().expect("8 bytes"));
            w |= (g.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * k);
        }
        out.push(w);
    }
    if !chunks.remainder().is_empty() {
        out.push(one(chunks.remainder()));
    }
    out
}

impl SlotBits {
    /// `p` the probabilities the strategy plans on; a cell counts as observed at slot `slot`'s
    /// measurement when it was first observed in an earlier slot (`first_seen`).
    pub fn of(p: &[f32], first_seen: &[u32], slot: u32) -> Self {
        SlotBits { occupied: bits_of(p, |x| x > 0.5), observed: bits_of(&first_seen[..p.len()], |x| x < slot) }
    }

    /// `p` the probabilities the strategy plans on, `observed` the cells counted as observed
    /// ([`Bookkeeping::observed_before`]: the bits of [`SlotBits::of`]).
    pub fn with_observed(p: &[f32], observed: &CellBits) -> Self {
        SlotBits { occupied: bits_of(p, |x| x > 0.5), observed: observed.clone() }
    }

    /// The cells of the visible truth `shown` observed, and how many of them the map has wrong
    /// (p > 0.5 against a surface): the referee's model error at the slot.
    pub fn error(&self, shown: &Shown) -> (u64, u64) {
        let (mut observed, mut wrong) = (0u64, 0u64);
        for (((&s, &f), &o), &o_true) in shown.shown.iter().zip(&self.observed).zip(&self.occupied).zip(&shown.surface)
        {
            let scored = s & f;
            observed += u64::from(scored.count_ones());
            wrong += u64::from(((o ^ o_true) & scored).count_ones());
        }
        (observed, wrong)
    }
}

/// The dynamic cells of [`dynamic_cells`] as bits.
pub fn as_bits(cells: &[bool]) -> CellBits {
    bits_of(cells, |x| x)
}

/// Scores every map of `maps` at the slot of `time` against the visible truth `shown` (as bits),
/// on the same cells: those of the visible truth that every map had observed; `dynamic` the
/// dynamic cells (bits).
pub fn score_slot(time: SimTime, shown: &Shown, dynamic: &[u64], maps: &[&SlotBits]) -> Vec<SlotScore> {
    let mut scores = vec![SlotScore { time, ..Default::default() }; maps.len()];
    for (w, (&shown, &surface)) in shown.shown.iter().zip(&shown.surface).enumerate() {
        let scored = maps.iter().fold(shown, |m, x| m & x.observed[w]);
        if scored == 0 {
            continue;
        }
        let d = dynamic[w] & scored;
        for (m, sc) in maps.iter().zip(&mut scores) {
            let wrong = (m.occupied[w] ^ surface) & scored;
            sc.cells += u64::from(scored.count_ones());
            sc.wrong += u64::from(wrong.count_ones());
            sc.dynamic_cells += u64::from(d.count_ones());
            sc.dynamic_wrong += u64::from((wrong & d).count_ones());
        }
    }
    scores
}

/// What a strategy's map said at every slot, for scoring after a run ([`score_slots`]; a run
/// scores as it goes, with `experiment::scorer::Scorer`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SlotMaps {
    /// The slot times, in order.
    pub times: Vec<SimTime>,
    /// Per slot, the predicted-occupied bits.
    pub occupied: Vec<CellBits>,
    /// Per cell, the index of the slot during which it was first observed (`u32::MAX`: never);
    /// a cell counts as observed at slot s's measurement when this is below s.
    pub first_seen: Vec<u32>,
}

impl SlotMaps {
    pub fn new(cells: usize) -> Self {
        SlotMaps { times: Vec::new(), occupied: Vec::new(), first_seen: vec![u32::MAX; cells] }
    }

    /// Records the map at a slot: `p` the probabilities the strategy plans on.
    pub fn push(&mut self, t: SimTime, p: &[f32]) {
        self.times.push(t);
        self.occupied.push(bits_of(p, |x| x > 0.5));
    }
}

/// Errors of one slot, on the cells every scored map had observed: wrong cells and cells scored,
/// all and dynamic (the static ones are the difference).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SlotScore {
    pub time: SimTime,
    pub cells: u64,
    pub wrong: u64,
    pub dynamic_cells: u64,
    pub dynamic_wrong: u64,
}

impl SlotScore {
    pub fn error(&self) -> f64 {
        ratio(self.wrong, self.cells)
    }

    pub fn dynamic_error(&self) -> f64 {
        ratio(self.dynamic_wrong, self.dynamic_cells)
    }

    pub fn static_error(&self) -> f64 {
        ratio(self.wrong - self.dynamic_wrong, self.cells - self.dynamic_cells)
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

/// Scores every map of `maps` (all recorded at the same slots) at every slot against the visible
/// truth, on the same cells: those of the visible truth that every map had observed. Returns one
/// score per map and slot, and how many distinct scenes were voxelized.
pub fn score_slots(
    world: &World,
    activity: &Activity,
    geom: &GridGeometry,
    dynamic: &[bool],
    maps: &[&SlotMaps],
) -> (Vec<Vec<SlotScore>>, u64) {
    let Some(first) = maps.first() else { return (Vec::new(), 0) };
    let dynamic = as_bits(dynamic);
    let mut out = vec![Vec::with_capacity(first.times.len()); maps.len()];
    let mut cache = TruthCache::default();
    for (k, &t) in first.times.iter().enumerate() {
        cache.at(world, activity, geom, t);
        let s = k as u32;
        let bits: Vec<SlotBits> = maps
            .iter()
            .map(|m| SlotBits { occupied: m.occupied[k].clone(), observed: bits_of(&m.first_seen, |x| x < s) })
            .collect();
        let scores = score_slot(t, cache.shown(), &dynamic, &bits.iter().collect::<Vec<_>>());
        for (o, sc) in out.iter_mut().zip(scores) {
            o.push(sc);
        }
    }
    (out, cache.made)
}

/// The changes observed in one tour (the paper's Fig. 3), and their parts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChangeCount {
    /// The paper's count: cells whose thresholded last-observed state (never seen: 0.5, counted
    /// occupied) differs after the tour from before it.
    pub changes: u64,
    /// Of these, cells never seen before the tour (first seen free).
    pub first: u64,
    /// Cells seen before whose true state at their last observation before the tour differs from
    /// that at their last observation in it: a change of the office.
    pub confirmed: u64,
    /// The other flips: the office did not change there (depth noise, a grazing ray).
    pub noise: u64,
}

/// The last-observed map before a tour, to count its changes at the end.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TourSnapshot {
    states: Vec<CellState>,
    truth_at_obs: Vec<u8>,
}

impl TourSnapshot {
    /// Takes the map's states and the truth at each cell's last observation (0 never seen, 1
    /// free, 2 occupied).
    pub fn take(states: &[CellState], truth_at_obs: &[u8]) -> Self {
        TourSnapshot { states: states.to_vec(), truth_at_obs: truth_at_obs.to_vec() }
    }

    /// The tour's changes, given the states and truths after it.
    pub fn changes(&self, states: &[CellState], truth_at_obs: &[u8]) -> ChangeCount {
        let mut c = ChangeCount::default();
        let occ = |s: CellState| s != CellState::Free;
        for i in 0..states.len() {
            let (a, b) = (self.states[i], states[i]);
            if occ(a) == occ(b) {
                continue;
            }
            c.changes += 1;
            if a == CellState::Unknown {
                c.first += 1;
            } else if self.truth_at_obs[i] != truth_at_obs[i] {
                c.confirmed += 1;
            } else {
                c.noise += 1;
            }
        }
        c
    }
}

/// What is known of a map's observations, for the metrics: per cell the true state at its last
/// observation, and the slot it was first observed in.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Bookkeeping {
    /// Per cell: 0 never seen, 1 free, 2 occupied (in truth, when last observed).
    #[serde(with = "crate::plain")]
    pub truth_at_obs: Vec<u8>,
    /// Per cell, the slot it was first observed in (`u32::MAX`: never).
    #[serde(with = "crate::plain")]
    first_seen: Vec<u32>,
    /// The cells first observed before a slot as bits, kept up to date as cells are first
    /// observed (made again from `first_seen` when missing, as after a restore).
    #[serde(skip)]
    before: Option<SeenBefore>,
}

/// The bits of the cells first observed before `slot`, and the cells first observed since they
/// were made that are not among them yet.
#[derive(Clone, Debug)]
struct SeenBefore {
    slot: u32,
    bits: CellBits,
    pending: Vec<u32>,
}

impl Bookkeeping {
    pub fn new(cells: usize) -> Self {
        Bookkeeping { truth_at_obs: vec![0; cells], first_seen: vec![u32::MAX; cells], before: None }
    }

    /// Per cell, the slot it was first observed in (`u32::MAX`: never).
    pub fn first_seen(&self) -> &[u32] {
        &self.first_seen
    }

    /// Cell `i` observed during slot `slot`, truly occupied or not then.
    pub fn observed(&mut self, i: usize, occupied: bool, slot: u32) {
        self.truth_at_obs[i] = 1 + u8::from(occupied);
        let f = &mut self.first_seen[i];
        if *f == u32::MAX {
            *f = slot;
            if let Some(b) = &mut self.before {
                b.pending.push(i as u32);
            }
        }
    }

    /// The cells first observed in a slot before `slot`, as bits (those of
    /// `first_seen() < slot`): only the cells first observed since the last call are looked at
    /// when `slot` is no earlier than its.
    pub fn observed_before(&mut self, slot: u32) -> &CellBits {
        let first = &self.first_seen;
        match &mut self.before {
            Some(b) if b.slot <= slot => {
                b.pending.retain(|&c| {
                    let before = first[c as usize] < slot;
                    if before {
                        b.bits[c as usize / 64] |= 1 << (c % 64);
                    }
                    !before
                });
                b.slot = slot;
            }
            _ => {
                let pending = (0..first.len() as u32).filter(|&c| (slot..u32::MAX).contains(&first[c as usize]));
                let pending = pending.collect();
                self.before = Some(SeenBefore { slot, bits: bits_of(first, |x| x < slot), pending });
            }
        }
        &self.before.as_ref().expect("made above").bits
    }

    /// The last-observed map (its `states`) at the start of a tour.
    pub fn snapshot(&self, states: &[CellState]) -> TourSnapshot {
        TourSnapshot::take(states, &self.truth_at_obs)
    }
}

/// Which cells a Table I location is read from (`[experiment] table1`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Table1Kind {
    /// The authors' regions: a box of 1 m × 1 m around the seated person, 0.1 m to 1.6 m high
    /// (`fremenGrid.cpp`, `roi_*`), its mean predicted occupancy placed on the scale between the
    /// box as a perfect map sees it with nobody seated (0) and with the person seated (1).
    #[default]
    Authors,
    /// The cells of the seated person's surface a sensor can see: their mean predicted occupancy.
    Person,
}

/// A Table I location: the workplaces (object columns) whose person sits there, and the cells
/// each reading of it takes.
#[derive(Clone, Debug, PartialEq)]
pub struct Table1Location {
    /// The first of the workplaces seated there (the report's name for the location).
    pub column: usize,
    /// Every workplace whose seated pose is this one: the person is present when any of them is
    /// in use.
    pub columns: Vec<usize>,
    pub name: String,
    /// The share of the run's hours somebody is seated there.
    pub presence: f64,
    /// The authors' box: its cells, and its mean as a perfect map sees it empty and seated.
    pub cells: Vec<usize>,
    pub empty: f64,
    pub seated: f64,
    /// The seated person's surface cells a sensor sees.
    pub person_cells: Vec<usize>,
}

impl Table1Location {
    /// Whether somebody is seated there at `t`.
    pub fn present(&self, activity: &Activity, t: SimTime) -> bool {
        self.columns.iter().any(|&c| Kind::Workplace.in_use(activity.state(c, t).0))
    }

    /// The authors' reading of the map `p`: the box's mean on the scale empty (0) to seated (1),
    /// clamped to [0, 1].
    pub fn authors_reading(&self, p: &[f32]) -> f64 {
        let n = self.cells.len().max(1) as f64;
        let m = self.cells.iter().map(|&i| p[i] as f64).sum::<f64>() / n;
        let span = self.seated - self.empty;
        if span.abs() < 1e-12 {
            return f64::NAN;
        }
        ((m - self.empty) / span).clamp(0.0, 1.0)
    }

    /// The person reading of `p`: the mean predicted occupancy of the person's surface cells.
    pub fn person_reading(&self, p: &[f32]) -> f64 {
        let n = self.person_cells.len().max(1) as f64;
        self.person_cells.iter().map(|&i| p[i] as f64).sum::<f64>() / n
    }
}

/// What a perfect map says of a cell of the visible truth: free 0.05, surface 0.95, and never
/// observed (the inside of an object) 0.5.
fn perfect(v: u8) -> f64 {
    match v {
        FREE => 0.05,
        SURFACE => 0.95,
        _ => 0.5,
    }
}

/// The six workplaces with a regular occupant: the six seated places with the largest share of
/// the run's `hours` with somebody seated (ties to the lower column). Workplaces whose seated
/// pose is the same place (the real database gives workplaces 3 and 4 of `ww_objects.txt` the
/// same seated pose, 8.2, 2.7) are one location, present when either is in use: two locations
/// of the same cells would count one person twice, and the next busiest place is taken instead.
/// Each is read two ways ([`Table1Kind`]): the authors' box and the person's surface.
pub fn table1_locations(
    world: &World,
    activity: &Activity,
    geom: &GridGeometry,
    hours: &[SimTime],
) -> Vec<Table1Location> {
    let mut places: Vec<(Vec<&crate::world::ObjectSpec>, [f64; 2])> = Vec::new();
    for o in world.file.objects_by_column().into_iter().filter(|o| o.kind == Kind::Workplace) {
        let seat = o.poses.get(1).or(o.poses.first()).map_or([0.0; 2], |p| [p[0], p[1]]);
        match places.iter_mut().find(|(_, at)| (at[0] - seat[0]).abs() < 0.01 && (at[1] - seat[1]).abs() < 0.01) {
            Some((objs, _)) => objs.push(o),
            None => places.push((vec![o], seat)),
        }
    }
    let mut ranked: Vec<(f64, Vec<&crate::world::ObjectSpec>, [f64; 2])> = places
        .into_iter()
        .map(|(objs, seat)| {
            let used = hours
                .iter()
                .filter(|&&t| objs.iter().any(|o| Kind::Workplace.in_use(activity.state(o.column, t).0)))
                .count();
            (used as f64 / hours.len().max(1) as f64, objs, seat)
        })
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1[0].column.cmp(&b.1[0].column)));
    ranked
        .into_iter()
        .take(6)
        .map(|(presence, objs, seat)| {
            let o = objs[0];
            let (mut empty_boxes, mut seated_boxes) = (Vec::new(), Vec::new());
            crate::world::kind::shapes(o, 0, [0.0; 4], &mut empty_boxes);
            crate::world::kind::shapes(o, 1, [0.0; 4], &mut seated_boxes);
            let person = seated_boxes[seated_boxes.len() - 1];
            let voxel = |extra: &[crate::world::Placed]| {
                let mut scene = world.statics().to_vec();
                scene.extend_from_slice(extra);
                let (mut all, mut vis) = (Vec::new(), Vec::new());
                Scene::new(scene).voxelize(geom, &mut all);
                visible_truth(&all, geom, &mut vis);
                vis
            };
            let (vis_empty, vis_seated) = (voxel(&empty_boxes), voxel(&seated_boxes));
            let mut inside = Vec::new();
            Scene::new(vec![person]).voxelize(geom, &mut inside);
            let person_cells = (0..inside.len()).filter(|&i| inside[i] && vis_seated[i] == SURFACE).collect();
            let cells: Vec<usize> = (0..geom.len())
                .filter(|&i| {
                    // Half-open, [min, max): exactly 1 m × 1 m × 1.5 m of cells.
                    let c = geom.center(geom.coords(i));
                    let within = |v: f64, lo: f64, hi: f64| v >= lo - 1e-6 && v < hi - 1e-6;
                    within(c[0], seat[0] - 0.5, seat[0] + 0.5)
                        && within(c[1], seat[1] - 0.5, seat[1] + 0.5)
                        && within(c[2], 0.1, 1.6)
                })
                .collect();
            let mean = |vis: &[u8]| cells.iter().map(|&i| perfect(vis[i])).sum::<f64>() / cells.len().max(1) as f64;
            Table1Location {
                column: o.column,
                columns: objs.iter().map(|o| o.column).collect(),
                name: o.name.clone(),
                presence,
                empty: mean(&vis_empty),
                seated: mean(&vis_seated),
                cells,
                person_cells,
            }
        })
        .collect()
}

/// Where a plan's expected information comes from (bits), split by what the referee knows of
/// each cell the plan's sweeps would see: observed before, or never observed and then free along
/// a direction with no surface within range (a ray there returns nothing and resolves nothing),
/// free but behind a surface from there (occluded), free with a surface behind it within range
/// (resolvable: a ray should carve it), the inside of an object, or an object's surface never
/// seen. Only the referee computes it: the robot never sees the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Census {
    pub observed: f64,
    pub no_return: f64,
    pub inside_objects: f64,
    pub occluded: f64,
    pub unseen_surfaces: f64,
    pub resolvable: f64,
}

impl Census {
    pub fn total(&self) -> f64 {
        self.observed + self.never_observed()
    }

    pub fn never_observed(&self) -> f64 {
        self.no_return + self.inside_objects + self.occluded + self.unseen_surfaces + self.resolvable
    }

    /// Each part as a share of the whole (NaN when there is nothing).
    pub fn shares(&self) -> Census {
        let t = self.total();
        let s = |v: f64| if t > 0.0 { v / t } else { f64::NAN };
        Census {
            observed: s(self.observed),
            no_return: s(self.no_return),
            inside_objects: s(self.inside_objects),
            occluded: s(self.occluded),
            unseen_surfaces: s(self.unseen_surfaces),
            resolvable: s(self.resolvable),
        }
    }

    pub fn add(&mut self, o: &Census) {
        self.observed += o.observed;
        self.no_return += o.no_return;
        self.inside_objects += o.inside_objects;
        self.occluded += o.occluded;
        self.unseen_surfaces += o.unseen_surfaces;
        self.resolvable += o.resolvable;
    }
}

/// The referee's census of a plan ([`Census`]): the sweeps of `goals` walked on the plan's
/// information map `info`, each never-observed cell classified by the truth (`truth`, occupied
/// per cell, and its `visible` truth, as in [`TruthCache`]) and by a noise-free sweep of the true `scene` from the goal (on `dirs`, a `pan` × `tilt` grid of the
/// field of view `fov`: a cell takes the nearest direction's range).
#[allow(clippy::too_many_arguments)]
pub fn census(
    tree: &crate::map::RayTree,
    info: &crate::map::InfoMap,
    geom: &GridGeometry,
    states: &[CellState],
    (truth, visible): (&[bool], &[u8]),
    scene: &Scene,
    fov: &crate::map::FieldOfView,
    (dirs, pan, tilt): (&[[f64; 3]], usize, usize),
    goals: &[[f64; 2]],
    aims: &mut Aims,
) -> Census {
    let mut c = Census::default();
    let band = (fov.tilt_min_deg.to_radians(), fov.tilt_max_deg.to_radians());
    let diag = 0.87 * geom.resolution;
    aims.look_along(dirs);
    let boxes = crate::world::recast::sorted(&scene.boxes);
    for g in goals {
        let o = [g[0], g[1], fov.height];
        let aim = aims.of(geom, o, fov.range, &boxes);
        // Each direction cast once, when a cell first needs it (`aim.range`: infinite where no
        // surface lies within range), through the boxes within range of the goal, binned by
        // direction, as a sweep casts; or kept from the last look from this goal, where no box
        // of its direction's bin came or went since.
        let mut culled = None;
        tree.visit_values_at(info, o, false, |i, cell, bits| {
            if states[i] != CellState::Unknown {
                c.observed += bits;
                return;
            }
            if truth[i] {
                if visible[i] == SURFACE {
                    c.unseen_surfaces += bits;
                } else {
                    c.inside_objects += bits;
                }
                return;
            }
            let (k, dist) = aim.get(cell, || direction_of(geom, o, cell, (pan, tilt), band));
            let range = aim.range(k, || {
                let culled = culled.get_or_insert_with(|| crate::world::cull::Culled::new(scene, o, fov.range));
                culled.cast(dirs[k]).unwrap_or(f64::INFINITY)
            });
            match range {
                r if r.is_infinite() => c.no_return += bits,
                r if r < dist - diag => c.occluded += bits,
                _ => c.resolvable += bits,
            }
        });
    }
    c
}

/// The direction of a `pan` × `tilt` grid over the tilt band `(t0, t1)` nearest to the centre
/// of `cell` seen from `o`, and the centre's distance.
fn direction_of(
    geom: &GridGeometry,
    o: [f64; 3],
    cell: [u32; 3],
    (pan, tilt): (usize, usize),
    (t0, t1): (f64, f64),
) -> (usize, f64) {
    let p = geom.center(cell);
    let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
    let flat = libm::hypot(d[0], d[1]);
    let dist = libm::hypot(flat, d[2]);
    let az = libm::atan2(d[1], d[0]).rem_euclid(std::f64::consts::TAU);
    let a = ((az / std::f64::consts::TAU * pan as f64).round() as usize) % pan.max(1);
    let e = libm::atan2(d[2], flat);
    let j = if tilt <= 1 {
        0
    } else {
        (((e - t0) / (t1 - t0)) * (tilt - 1) as f64).round().clamp(0.0, (tilt - 1) as f64) as usize
    };
    (a * tilt + j, dist)
}

/// Goals the census looked from lately (at most this many remembered).
const AIMS: usize = 12;

/// For the goals the census looked from lately, each cell's nearest direction and distance
/// (`direction_of`, computed once per goal and cell): a robot plans the same goals again and
/// again, and these do not change; and the ranges cast from the goal, by direction, with the
/// office's boxes they were cast among (a range depends only on the boxes of its direction's
/// bin, `world::recast`). Nothing here changes a census.
#[derive(Debug, Default)]
pub struct Aims {
    list: Vec<Aim>,
    tick: u64,
    /// The directions the ranges are kept for, and their bins.
    dirs: crate::world::recast::DirectionBins,
}

/// One goal's directions over a box of cells around it (`u32::MAX`: not computed yet), and its
/// ranges by direction (NaN: not cast since the boxes of its bin last changed).
#[derive(Debug)]
pub struct Aim {
    key: [u64; 3],
    lo: [u32; 3],
    w: [usize; 3],
    k: Vec<u32>,
    dist: Vec<f64>,
    used: u64,
    /// The sensor's range the ranges were cast to (its bits), and the office's boxes then
    /// (`recast::sorted`).
    reach: u64,
    boxes: Vec<crate::world::Placed>,
    range: Vec<f64>,
}

impl Aims {
    /// The looks that follow cast along `dirs`: ranges kept along other directions forgotten.
    fn look_along(&mut self, dirs: &[[f64; 3]]) {
        if self.dirs.keep(dirs) {
            self.list.iter_mut().for_each(|a| a.range.clear());
        }
    }

    /// The memo of goal `o`'s directions, over the cells within `range` of it (and a margin),
    /// and its ranges along the directions of [`Aims::look_along`] made good for a look among
    /// `boxes` (`recast::sorted`): those of the directions whose bins' boxes changed since its
    /// last look forgotten.
    fn of(&mut self, geom: &GridGeometry, o: [f64; 3], range: f64, boxes: &[crate::world::Placed]) -> &mut Aim {
        let key = o.map(f64::to_bits);
        self.tick += 1;
        let i = if let Some(i) = self.list.iter().position(|a| a.key == key) {
            i
        } else {
            let reach = (range / geom.resolution).ceil() + 2.0;
            let cell = |a: usize, off: f64| -> u32 {
                let v = ((o[a] - geom.origin[a]) / geom.resolution).floor() + off;
                v.clamp(0.0, geom.dims[a] as f64 - 1.0) as u32
            };
            let lo = [cell(0, -reach), cell(1, -reach), cell(2, -reach)];
            let hi = [cell(0, reach), cell(1, reach), cell(2, reach)];
            let w = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
            let n = w[0] * w[1] * w[2];
            let aim = Aim {
                key,
                lo,
                w,
                k: vec![u32::MAX; n],
                dist: vec![0.0; n],
                used: 0,
                reach: 0,
                boxes: Vec::new(),
                range: Vec::new(),
            };
            crate::lru::put(&mut self.list, AIMS, aim, |a| a.used)
        };
        let aim = &mut self.list[i];
        aim.used = self.tick;
        let bins = self.dirs.bins();
        if aim.range.len() != bins.len() || aim.reach != range.to_bits() {
            aim.range.clear();
            aim.range.resize(bins.len(), f64::NAN);
            aim.reach = range.to_bits();
        } else if let Some(dirty) = crate::world::recast::changed_bins(&aim.boxes, boxes, o, range) {
            for (r, &bin) in aim.range.iter_mut().zip(bins) {
                if dirty[bin as usize] {
                    *r = f64::NAN;
                }
            }
        }
        boxes.clone_into(&mut aim.boxes);
        aim
    }
}

impl Aim {
    /// `cell`'s direction and distance: remembered, or `compute`d (and remembered if the cell
    /// lies in the box).
    #[inline]
    fn get(&mut self, c: [u32; 3], compute: impl FnOnce() -> (usize, f64)) -> (usize, f64) {
        let d = [0, 1, 2].map(|a| c[a].wrapping_sub(self.lo[a]) as usize);
        if !(d[0] < self.w[0] && d[1] < self.w[1] && d[2] < self.w[2]) {
            return compute();
        }
        let j = d[0] + self.w[0] * (d[1] + self.w[1] * d[2]);
        if self.k[j] == u32::MAX {
            let (k, dist) = compute();
            self.k[j] = k as u32;
            self.dist[j] = dist;
        }
        (self.k[j] as usize, self.dist[j])
    }

    /// Direction `k`'s range: kept, or `cast` now.
    #[inline]
    fn range(&mut self, k: usize, cast: impl FnOnce() -> f64) -> f64 {
        let r = &mut self.range[k];
        if r.is_nan() {
            *r = cast();
        }
        *r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_bits_are_the_cells_in_order() {
        // A partial last word, values on both sides of the threshold, NaN among them.
        let p: Vec<f32> =
            (0..1000u32).map(|i| if i % 89 == 0 { f32::NAN } else { (i * 37 % 101) as f32 / 100.0 }).collect();
        let bits = SlotBits::of(&p, &(0..1000).collect::<Vec<u32>>(), 500).occupied;
        assert_eq!(bits.len(), 16);
        for (i, &x) in p.iter().enumerate() {
            assert_eq!(bits[i / 64] >> (i % 64) & 1 == 1, x > 0.5, "cell {i}");
        }
        let seen = SlotBits::of(&p, &(0..1000).collect::<Vec<u32>>(), 500).observed;
        assert!((0..1000).all(|i| (seen[i / 64] >> (i % 64) & 1 == 1) == (i < 500)));
    }

    #[test]
    fn the_slot_error_in_bits_is_the_cells_counted_one_by_one() {
        let n = 64 * 40 + 13;
        let mut x = 12345u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            x >> 33
        };
        let p: Vec<f32> = (0..n).map(|_| (next() % 1000) as f32 / 999.0).collect();
        let first: Vec<u32> = (0..n).map(|_| (next() % 20) as u32).collect();
        let visible: Vec<u8> = (0..n).map(|_| [HIDDEN, SURFACE, FREE][(next() % 3) as usize]).collect();
        let (mut observed, mut wrong) = (0u64, 0u64);
        for i in 0..n {
            if visible[i] != HIDDEN && first[i] < 10 {
                observed += 1;
                wrong += u64::from((p[i] > 0.5) != (visible[i] == SURFACE));
            }
        }
        assert!(observed > 500 && wrong > 100);
        assert_eq!(SlotBits::of(&p, &first, 10).error(&Shown::of(&visible)), (observed, wrong));
    }

    #[test]
    fn the_census_remembers_each_goals_directions_exactly() {
        // More goals than are remembered, in turns, and cells near and beyond the range.
        let geom = GridGeometry::new([-5.55, 0.95, -0.05], 0.1, [161, 121, 30]).unwrap();
        let band = (-0.9, 0.6);
        let mut aims = Aims::default();
        aims.look_along(&crate::map::FieldOfView::default().directions(5, 2));
        let goals: Vec<[f64; 3]> =
            (0..AIMS + 5).map(|g| [0.75 + 0.5 * g as f64, 5.25 + 0.25 * (g % 3) as f64, 1.69]).collect();
        for round in 0..3 {
            for o in &goals {
                for i in (round * 7..geom.len()).step_by(977) {
                    let c = geom.coords(i);
                    let want = direction_of(&geom, *o, c, (500, 200), band);
                    let got = aims.of(&geom, *o, 4.0, &[]).get(c, || direction_of(&geom, *o, c, (500, 200), band));
                    assert_eq!((got.0, got.1.to_bits()), (want.0, want.1.to_bits()), "goal {o:?}, cell {i}");
                }
            }
        }
        assert_eq!(aims.list.len(), AIMS);
    }

    #[test]
    fn the_census_is_each_cell_classified_afresh() {
        // The real week's office at 10:00 on day 1, then again (every range kept), at 10:30
        // and 15:00 (people moved: some ranges kept, the others cast again) and at 10:00 again;
        // a map of random beliefs and states, goals over the office (two alike, so the second
        // looks again from a remembered goal): the census is, bit for bit, each cell seen
        // classified with its direction computed anew and its range cast against every box.
        let world = World::builtin();
        let cfg = crate::experiment::Config::default();
        let activity = cfg.activity(&world).unwrap();
        let geom = cfg.map.geometry().unwrap();
        let fov = crate::map::FieldOfView::default();
        let tree = crate::map::RayTree::new(&geom, &fov).unwrap();
        let hour = crate::kernel::HOUR_MS;
        let times = [10 * hour, 10 * hour, 10 * hour + hour / 2, 15 * hour, 10 * hour].map(SimTime);
        let scene_at = |t: SimTime| crate::world::recast::sorted(&world.scene_at(&activity, t).boxes);
        assert!(scene_at(times[2]) != scene_at(times[0]) && scene_at(times[3]) != scene_at(times[2]));
        let mut x = 99u64;
        let mut next = move || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            x >> 33
        };
        // Few cells that stop rays (walks go far), and each of the other kinds.
        let prob: Vec<f32> = (0..geom.len())
            .map(|_| if next() % 400 == 0 { 0.8 } else { [0.5, 0.3, 0.05][(next() % 3) as usize] })
            .collect();
        let states: Vec<CellState> = (0..geom.len())
            .map(|_| {
                [CellState::Unknown, CellState::Unknown, CellState::Free, CellState::Occupied][(next() % 4) as usize]
            })
            .collect();
        let mut info = crate::map::InfoMap::default();
        tree.info_map(&prob, fov.occupied_threshold, &mut info);
        let (pan, tilt) = (300, 60);
        let dirs = fov.directions(pan, tilt);
        let goals = [[4.5, 6.5], [1.0, 2.0], [8.0, 9.0], [4.5, 6.5]];
        let mut aims = Aims::default();
        let band = (fov.tilt_min_deg.to_radians(), fov.tilt_max_deg.to_radians());
        let diag = 0.87 * geom.resolution;
        for (round, &t) in times.iter().enumerate() {
            let mut truth = TruthCache::default();
            truth.at(&world, &activity, &geom, t);
            let scene = world.scene_at(&activity, t);
            let got = census(
                &tree,
                &info,
                &geom,
                &states,
                (&truth.truth, &truth.visible),
                &scene,
                &fov,
                (&dirs, pan, tilt),
                &goals,
                &mut aims,
            );
            let mut want = Census::default();
            for g in &goals {
                let o = [g[0], g[1], fov.height];
                tree.visit_values(&info, o, false, |i, bits| {
                    let part = if states[i] != CellState::Unknown {
                        &mut want.observed
                    } else if truth.truth[i] {
                        if truth.visible[i] == SURFACE {
                            &mut want.unseen_surfaces
                        } else {
                            &mut want.inside_objects
                        }
                    } else {
                        let (k, dist) = direction_of(&geom, o, geom.coords(i), (pan, tilt), band);
                        match scene.cast_every_box(o, dirs[k], fov.range) {
                            None => &mut want.no_return,
                            Some(r) if r < dist - diag => &mut want.occluded,
                            Some(_) => &mut want.resolvable,
                        }
                    };
                    *part += bits;
                });
            }
            let bits = |c: &Census| {
                [c.observed, c.no_return, c.inside_objects, c.occluded, c.unseen_surfaces, c.resolvable]
                    .map(f64::to_bits)
            };
            assert_eq!(bits(&got), bits(&want), "round {round}");
            assert!(
                want.no_return > 0.0 && want.occluded > 0.0 && want.resolvable > 0.0 && want.unseen_surfaces > 0.0,
                "{want:?}"
            );
        }
    }

    /// The visible truth cell by cell, as first written: the reference of the slice-wise one.
    fn visible_truth_by_cell(truth: &[bool], geom: &GridGeometry) -> Vec<u8> {
        let [nx, ny, nz] = geom.dims.map(|d| d as usize);
        let mut out = vec![HIDDEN; truth.len()];
        let (sy, sz) = (nx, nx * ny);
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let i = sz * z + sy * y + x;
                    if !truth[i] {
                        out[i] = FREE;
                        continue;
                    }
                    let free = (x > 0 && !truth[i - 1])
                        || (x + 1 < nx && !truth[i + 1])
                        || (y > 0 && !truth[i - sy])
                        || (y + 1 < ny && !truth[i + sy])
                        || (z > 0 && !truth[i - sz])
                        || (z + 1 < nz && !truth[i + sz]);
                    if free {
                        out[i] = SURFACE;
                    }
                }
            }
        }
        out
    }

    #[test]
    fn the_visible_truth_slice_by_slice_is_the_one_cell_by_cell() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for dims in
            [[1, 1, 1], [1, 1, 7], [7, 1, 1], [1, 6, 1], [2, 3, 4], [5, 5, 5], [64, 3, 2], [65, 9, 11], [160, 12, 3]]
        {
            let geom = GridGeometry::new([0.0; 3], 0.1, dims).unwrap();
            for density in [0.0, 0.2, 0.5, 0.8, 1.0] {
                let truth: Vec<bool> = (0..geom.len()).map(|_| rng.random_bool(density)).collect();
                let mut v = vec![9; 3];
                visible_truth(&truth, &geom, &mut v);
                assert_eq!(v, visible_truth_by_cell(&truth, &geom), "{dims:?} at {density}");
            }
        }
    }

    #[test]
    fn the_bits_of_cells_observed_before_a_slot_are_kept_as_cells_are_first_observed() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let cells = 1000;
        let mut book = Bookkeeping::new(cells);
        let want = |book: &Bookkeeping, slot| bits_of(book.first_seen(), |x| x < slot);
        let mut slot = 0u32;
        for step in 0..400 {
            // Sweeps of the slot in progress; now and then the slot measured, sometimes twice or
            // an earlier one (made again), and the bookkeeping restored from its bytes.
            for _ in 0..rng.random_range(0..40) {
                book.observed(rng.random_range(0..cells), rng.random_bool(0.5), slot);
            }
            match rng.random_range(0..10) {
                0 => slot = slot.saturating_sub(rng.random_range(0..3)),
                1 => book = postcard::from_bytes(&postcard::to_allocvec(&book).unwrap()).unwrap(),
                2 => {}
                _ => slot += 1,
            }
            for s in [slot, slot + 1] {
                let w = want(&book, s);
                assert_eq!(book.observed_before(s), &w, "step {step}, slot {s} (in {slot})");
            }
        }
        assert!(book.first_seen().iter().filter(|&&f| f != u32::MAX).count() > 500);
    }

    #[test]
    fn the_visible_truth_is_free_space_and_surfaces() {
        // A 5 × 5 × 5 grid with a 3 × 3 × 3 block in its middle: 26 surface cells, 1 hidden.
        let geom = GridGeometry::new([0.0; 3], 1.0, [5, 5, 5]).unwrap();
        let mut truth = vec![false; 125];
        for z in 1..4 {
            for y in 1..4 {
                for x in 1..4 {
                    truth[geom.index(x, y, z)] = true;
                }
            }
        }
        let mut v = Vec::new();
        visible_truth(&truth, &geom, &mut v);
        let count = |k: u8| v.iter().filter(|&&c| c == k).count();
        assert_eq!((count(FREE), count(SURFACE), count(HIDDEN)), (98, 26, 1));
        assert_eq!(v[geom.index(2, 2, 2)], HIDDEN);
    }

    /// A hand-built world: a row of 1 m cells, x from 0 to 5 and two layers (z 0-1, 1-2), a
    /// wall in cell x = 4, and a workplace in cell x = 3 whose occupant sits there from 10:00 to
    /// 11:00 every day (the chair fills the lower cell always, the person the upper one too).
    /// A perfect sensor at x = 0.5 looks along +x at z = 0.5 (onto the chair's backrest at
    /// x = 3.23) and at z = 1.2 (onto the seated person at x = 3.3, or the wall at x = 4).
    fn hand_world() -> (World, Activity, GridGeometry) {
        let text = r#"
            [office]
            name = "row"
            min = [0.0, 0.0]
            max = [5.0, 1.0]
            height = 2.0
            dock = [0.5, 0.5, 0.0]
            door = { min = [0.0, -3.0, 0.0], max = [1.0, -2.9, 2.0] }
            [[solid]]
            name = "wall"
            min = [4.0, 0.0, 0.0]
            max = [5.0, 1.0, 2.0]
            [[object]]
            name = "seat"
            kind = "workplace"
            column = 0
            poses = [[3.5, 0.5, 0.0, 0.0], [3.5, 0.5, 0.0, 0.0]]
            errors = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
        "#;
        let world = World::new(crate::world::WorldFile::parse(text, "row").unwrap());
        let mut activity = Activity {
            timelines: vec![Vec::new()],
            door: Vec::new(),
            end: SimTime(2 * crate::kernel::DAY_MS),
            ..Default::default()
        };
        let mut rng = crate::kernel::Seeds::new(1).stream("t");
        for d in 0..2 {
            let at = |h: i64| SimTime(d * crate::kernel::DAY_MS + h * crate::kernel::HOUR_MS);
            activity.push(&world.file, 0, at(10), 1, &mut rng);
            activity.push(&world.file, 0, at(11), 0, &mut rng);
        }
        let geom = GridGeometry::new([0.0; 3], 1.0, [5, 1, 2]).unwrap();
        (world, activity, geom)
    }

    /// The perfect sensor's sweep at `t` (or, with `noise`, the lower ray ending 1 mm past x = 2.5:
    /// a false hit in a free cell).
    fn sweep(world: &World, activity: &Activity, t: SimTime, noise: bool) -> crate::map::Sweep {
        let scene = world.scene_at(activity, t);
        let rays = [0.5f64, 1.2]
            .iter()
            .map(|&z| {
                let o = [0.5, 0.5, z];
                let d = if noise && z < 1.0 { 2.0 } else { scene.cast(o, [1.0, 0.0, 0.0], 4.5).unwrap() };
                crate::map::Ray { end: [(o[0] + d + 0.001) as f32, 0.5, z as f32], hit: true }
            })
            .collect();
        crate::map::Sweep { time: t, origin: [0.5, 0.5, 1.0], rays }
    }

    #[test]
    fn a_hand_built_world_is_counted_as_by_hand() {
        let (world, activity, geom) = hand_world();
        let h = |d: i64, hh: i64, m: i64| SimTime(d * crate::kernel::DAY_MS + hh * crate::kernel::HOUR_MS + m * 60_000);
        let cell = |x: u32, z: u32| geom.index(x, 0, z);
        // The truth: the chair fills cell (3, 0) always, the person (3, 1) from 10:00 to 11:00;
        // the wall (4, ·). Visible: (4, 1) is hidden behind the person while seated.
        let mut cache = TruthCache::default();
        cache.at(&world, &activity, &geom, h(0, 10, 15));
        assert_eq!(
            (cache.visible[cell(3, 1)], cache.visible[cell(4, 1)], cache.visible[cell(3, 0)]),
            (SURFACE, HIDDEN, SURFACE)
        );
        cache.at(&world, &activity, &geom, h(0, 9, 0));
        assert_eq!(
            (cache.visible[cell(3, 1)], cache.visible[cell(4, 1)], cache.visible[cell(4, 0)]),
            (FREE, SURFACE, HIDDEN)
        );
        let times: Vec<SimTime> = (0..2 * 96).map(|s| SimTime(s * 15 * 60_000)).collect();
        let (dynamic, scenes) = dynamic_cells(&world, &activity, &geom, &times);
        assert_eq!(scenes, 5, "empty, seated, empty, seated, empty");
        assert_eq!((0..geom.len()).filter(|&i| dynamic[i]).collect::<Vec<_>>(), vec![cell(3, 1)]);
        // The halves on two threads give what one pass over the slots gives, wherever they split.
        for n in [0, 1, 2, 41, 42, 97, 150, 192] {
            let (mut cache, mut first, mut serial) = (TruthCache::default(), None, vec![false; geom.len()]);
            for &t in &times[..n] {
                if cache.at(&world, &activity, &geom, t) {
                    let f = first.get_or_insert_with(|| cache.truth.clone());
                    serial.iter_mut().zip(f.iter().zip(&cache.truth)).for_each(|(d, (a, b))| *d |= a != b);
                }
            }
            assert_eq!(dynamic_cells(&world, &activity, &geom, &times[..n]), (serial, cache.made), "{n} slots");
        }

        // Tours: 09:00 (empty), 10:30 (seated), 12:00 (empty), 13:00 (a false hit in (2, 0)).
        let mut map =
            crate::map::MapConfig { origin: [0.0; 3], size: [5, 1, 2], resolution: 1.0, ..Default::default() }
                .build()
                .unwrap();
        let mut book = Bookkeeping::new(geom.len());
        let mut states = vec![CellState::Unknown; geom.len()];
        let mut tour = |map: &mut crate::map::Map4D, book: &mut Bookkeeping, t: SimTime, noise: bool| {
            map.states(&mut states).unwrap();
            let snap = book.snapshot(&states);
            let mut cache = TruthCache::default();
            cache.at(&world, &activity, &geom, t);
            let slot = (t.ms() / (15 * 60_000)) as u32;
            map.integrate_with(&sweep(&world, &activity, t, noise), |i, _| book.observed(i, cache.truth[i], slot))
                .unwrap();
            map.states(&mut states).unwrap();
            snap.changes(&states, &book.truth_at_obs)
        };
        // 09:00: (0..2, 0) free and the backrest's (3, 0) occupied; (0..3, 1) free and the wall's
        // (4, 1) occupied: 7 first observations of free space (unknown counts as occupied).
        assert_eq!(
            tour(&mut map, &mut book, h(0, 9, 0), false),
            ChangeCount { changes: 7, first: 7, confirmed: 0, noise: 0 }
        );
        // 10:30: (3, 1) free → occupied, and the office changed there.
        assert_eq!(
            tour(&mut map, &mut book, h(0, 10, 30), false),
            ChangeCount { changes: 1, first: 0, confirmed: 1, noise: 0 }
        );
        // 12:00: the person gone: (3, 1) occupied → free, confirmed.
        assert_eq!(
            tour(&mut map, &mut book, h(0, 12, 0), false),
            ChangeCount { changes: 1, first: 0, confirmed: 1, noise: 0 }
        );
        // 13:00: as at 12:00, nothing changes; 13:30: the false hit, (2, 0) free → occupied while
        // it is free in truth at both observations: noise.
        assert_eq!(tour(&mut map, &mut book, h(0, 13, 0), false).changes, 0, "the same as 12:00");
        assert_eq!(
            tour(&mut map, &mut book, h(0, 13, 30), true),
            ChangeCount { changes: 1, first: 0, confirmed: 0, noise: 1 }
        );

        // Scoring two maps at a slot of day 2 at 10:15 (the person seated): map A says (3, 1)
        // occupied, map B says free; both right elsewhere. Cells scored: those of the visible
        // truth both observed: (0..3, 0), (0..3, 1) = 8 ((4, 1) hidden, (4, 0) hidden).
        let at = h(1, 10, 15);
        let k = (at.ms() / (15 * 60_000)) as usize;
        let mut truth_p = vec![0.05f32; geom.len()];
        for c in [cell(3, 0), cell(3, 1), cell(4, 0), cell(4, 1)] {
            truth_p[c] = 0.95;
        }
        let mut b_p = truth_p.clone();
        b_p[cell(3, 1)] = 0.05;
        let (mut a, mut b) = (SlotMaps::new(geom.len()), SlotMaps::new(geom.len()));
        for (m, p) in [(&mut a, &truth_p), (&mut b, &b_p)] {
            m.first_seen = book.first_seen().to_vec();
            for &t in &times[..=k] {
                m.push(t, p);
            }
        }
        let (scores, _) = score_slots(&world, &activity, &geom, &dynamic, &[&a, &b]);
        let (sa, sb) = (scores[0][k], scores[1][k]);
        assert_eq!((sa.cells, sa.wrong, sa.dynamic_cells, sa.dynamic_wrong), (8, 0, 1, 0));
        assert_eq!((sb.cells, sb.wrong, sb.dynamic_cells, sb.dynamic_wrong), (8, 1, 1, 1));
        assert_eq!((sb.error(), sb.dynamic_error(), sb.static_error()), (1.0 / 8.0, 1.0, 0.0));

        // Table I: the one workplace, by the cells of its person a sensor sees: (3, 0) and (3, 1)
        // (the person's box reaches into both layers; both have a free neighbour at x = 2).
        let hours: Vec<SimTime> = (0..48).map(|hh| SimTime(hh * crate::kernel::HOUR_MS)).collect();
        let locs = table1_locations(&world, &activity, &geom, &hours);
        assert_eq!(locs.len(), 1);
        assert_eq!(locs[0].person_cells, vec![cell(3, 0), cell(3, 1)]);
        assert_eq!(locs[0].cells, vec![cell(3, 0), cell(3, 1)], "the 1 m box, 0.1-1.6 m: both layers' centres");
        assert!((locs[0].presence - 2.0 / 48.0).abs() < 1e-12, "seated at 10:00 on both days");
        // Map B at 10:00 (present): mean p = (0.95 + 0.05) / 2 = 0.5, deviation 0.5.
        let predicted = locs[0].cells.iter().map(|&i| b_p[i] as f64).sum::<f64>() / 2.0;
        let s = crate::experiment::Table1Sample { time: h(1, 10, 0), predicted, person: predicted, present: true };
        assert!((s.deviation() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn workplaces_seated_at_one_place_are_one_table1_location() {
        let c = crate::experiment::Config::default();
        let world = World::new(c.world_file().unwrap());
        let activity = c.activity(&world).unwrap();
        let geom = c.map.geometry().unwrap();
        let hours: Vec<SimTime> = (0..120).map(|h| SimTime(h * crate::kernel::HOUR_MS)).collect();
        let locs = table1_locations(&world, &activity, &geom, &hours);
        assert_eq!(locs.len(), 6);
        // The real database seats workplaces 3 and 4 (columns) at 8.2, 2.7: one location.
        let shared: Vec<&Table1Location> =
            locs.iter().filter(|l| l.columns.contains(&3) || l.columns.contains(&4)).collect();
        assert_eq!(shared.len(), 1, "{:?}", locs.iter().map(|l| &l.columns).collect::<Vec<_>>());
        assert_eq!(shared[0].columns, vec![3, 4]);
        for l in &locs {
            // The authors' box: 1 m × 1 m of 0.1 m cells, 0.1-1.6 m high.
            assert_eq!(l.cells.len(), 10 * 10 * 15, "{}", l.name);
            assert!(l.seated > l.empty && !l.person_cells.is_empty(), "{}: {} {}", l.name, l.empty, l.seated);
            // A perfect map reads 0 empty and 1 seated.
            let mut truth = Vec::new();
            let mut vis = Vec::new();
            for (state, want) in [(0u8, 0.0), (1, 1.0)] {
                let mut boxes = world.statics().to_vec();
                let o = world.file.objects.iter().find(|o| o.column == l.column).unwrap();
                crate::world::kind::shapes(o, state, [0.0; 4], &mut boxes);
                Scene::new(boxes).voxelize(&geom, &mut truth);
                visible_truth(&truth, &geom, &mut vis);
                let p: Vec<f32> = vis.iter().map(|&v| perfect(v) as f32).collect();
                assert!((l.authors_reading(&p) - want).abs() < 1e-3, "{}: state {state}", l.name);
            }
        }
    }

    #[test]
    fn tour_changes_are_split_by_hand() {
        use CellState::*;
        // Cells: never seen → free (first), free → occupied with the truth changed (confirmed),
        // occupied → free with the truth the same (noise), unknown → occupied (no change: both
        // count as occupied), free → free (none).
        let before = [Unknown, Free, Occupied, Unknown, Free];
        let truth_before = [0, 1, 2, 0, 1];
        let after = [Free, Occupied, Free, Occupied, Free];
        let truth_after = [1, 2, 2, 2, 1];
        let snap = TourSnapshot::take(&before, &truth_before);
        let c = snap.changes(&after, &truth_after);
        assert_eq!(c, ChangeCount { changes: 3, first: 1, confirmed: 1, noise: 1 });
    }
}
