//! The office world: its static geometry, its dynamic objects and their states over time, and
//! what is true at any time (the shapes present, the occupancy of every grid cell, what a depth
//! ray hits).
//!
//! - [`WorldFile`]: the documented world file (TOML); the built-in office is embedded.
//! - [`kind`]: the shapes of each kind of dynamic object in each of its states.
//! - [`activity`]: the objects' state timelines (the real database's reader).
//! - [`World::scene_at`]: the boxes present at a time, in a parry3d BVH, for ray casting and
//!   ground truth.
//! - [`cull`]: a sweep's casts against the boxes within range, binned by direction.
//!
//! (Over 600 lines: the world file's schema and its validation, the scene and the truth share the
//! placed objects' types; 150 lines are tests of the file's errors and of the truth.)

pub mod activity;
pub mod calendar;
pub mod cull;
pub mod kind;
pub mod life;
pub mod recast;

use crate::kernel::{SimTime, Stream};
use crate::map::{GridGeometry, Ray, Sweep};
use activity::Activity;
use kind::Kind;
use parry3d::bounding_volume::Aabb;
use parry3d::math::{Isometry, Point, Translation, Vector};
use parry3d::na::{Quaternion, UnitQuaternion};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::{Ray as PRay, RayCast};
use parry3d::shape::Cuboid;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The built-in office's world file.
pub const BUILTIN_OFFICE: &str = include_str!("office.toml");

/// Errors of the world, each naming the file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("{file}: {reason}")]
    Invalid { file: String, reason: String },
    #[error("{file}:{line}: {reason}")]
    Line { file: String, line: usize, reason: String },
    #[error("{file}: {source}")]
    Io { file: String, source: std::io::Error },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OfficeSpec {
    pub name: String,
    pub min: [f64; 2],
    pub max: [f64; 2],
    pub height: f64,
    /// The robot's pose at the charging station: x, y, yaw (degrees).
    pub dock: [f64; 3],
    pub door: BoxSpec,
}

/// An axis-aligned box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    #[serde(default)]
    pub name: String,
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    pub name: String,
    pub kind: Kind,
    /// The object's column in an activity file.
    pub column: usize,
    /// (x, y, z, yaw°) per state.
    pub poses: Vec<[f64; 4]>,
    /// Pose noise (x, y, z, yaw°) per state.
    pub errors: Vec<[f64; 4]>,
}

/// The world file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    pub office: OfficeSpec,
    #[serde(rename = "solid")]
    pub solids: Vec<BoxSpec>,
    #[serde(rename = "object")]
    pub objects: Vec<ObjectSpec>,
}

impl WorldFile {
    /// Parses and checks a world file's text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, WorldError> {
        let w: WorldFile =
            toml::from_str(text).map_err(|e| WorldError::Invalid { file: file.into(), reason: e.to_string() })?;
        w.validate(file)?;
        Ok(w)
    }

    pub fn load(path: &Path) -> Result<Self, WorldError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| WorldError::Io { file: file.clone(), source })?;
        Self::parse(&text, &file)
    }

    pub fn builtin() -> Self {
        Self::parse(BUILTIN_OFFICE, "built-in office").expect("the built-in office is valid")
    }

    fn validate(&self, file: &str) -> Result<(), WorldError> {
        let bad = |reason: String| Err(WorldError::Invalid { file: file.into(), reason });
        let o = &self.office;
        if !(o.min[0] < o.max[0] && o.min[1] < o.max[1] && o.height > 0.0) {
            return bad("office: min must be below max and height positive".into());
        }
        let boxes = self.solids.iter().chain(std::iter::once(&o.door));
        for b in boxes {
            if (0..3).any(|i| !(b.min[i].is_finite() && b.max[i].is_finite() && b.min[i] < b.max[i])) {
                return bad(format!("solid `{}`: min must be below max on every axis", b.name));
            }
        }
        let mut columns = std::collections::BTreeSet::new();
        for ob in &self.objects {
            let n = ob.kind.states();
            if ob.poses.len() < ob.kind.posed_states() || ob.errors.len() != ob.poses.len() {
                return bad(format!(
                    "object `{}`: a {:?} needs {} poses and as many errors",
                    ob.name,
                    ob.kind,
                    ob.kind.posed_states()
                ));
            }
            if ob.poses.iter().chain(&ob.errors).flatten().any(|v| !v.is_finite()) {
                return bad(format!("object `{}`: a pose or error is not finite", ob.name));
            }
            if !columns.insert(ob.column) {
                return bad(format!("object `{}`: column {} used twice", ob.name, ob.column));
            }
            let _ = n;
        }
        // Columns 0, 1, ... n − 1, each object one: an activity file's columns and the events'
        // object numbers are the same thing.
        if let Some(gap) = (0..self.objects.len()).find(|c| !columns.contains(c)) {
            return bad(format!(
                "object columns must be 0 to {} without a gap: column {gap} has no object",
                self.objects.len() - 1
            ));
        }
        Ok(())
    }

    /// The objects in column order.
    pub fn objects_by_column(&self) -> Vec<&ObjectSpec> {
        let mut v: Vec<&ObjectSpec> = self.objects.iter().collect();
        v.sort_by_key(|o| o.column);
        v
    }
}

/// A box placed in the world: centre, half extents, yaw (radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placed {
    pub center: [f64; 3],
    pub half: [f64; 3],
    pub yaw: f64,
}

impl Placed {
    pub fn from_box(b: &BoxSpec) -> Self {
        Placed {
            center: [0, 1, 2].map(|i| f64::midpoint(b.min[i], b.max[i])),
            half: [0, 1, 2].map(|i| (b.max[i] - b.min[i]) / 2.0),
            yaw: 0.0,
        }
    }

    /// Its pose for parry: nalgebra's `Isometry::new` of the yaw, with the half angle's sine and
    /// cosine from libm (nalgebra's come from the platform's C library).
    fn iso(&self) -> Isometry<f32> {
        let t = Translation::new(self.center[0] as f32, self.center[1] as f32, self.center[2] as f32);
        let yaw = self.yaw as f32;
        let r = if yaw == 0.0 {
            UnitQuaternion::identity()
        } else {
            let half = yaw.abs() / 2.0;
            UnitQuaternion::new_unchecked(Quaternion::new(libm::cosf(half), 0.0, 0.0, yaw.signum() * libm::sinf(half)))
        };
        Isometry::from_parts(t, r)
    }

    /// The axis-aligned box around it: (min, max).
    pub fn aabb(&self) -> ([f64; 3], [f64; 3]) {
        let (c, s) = (libm::cos(self.yaw).abs(), libm::sin(self.yaw).abs());
        let hx = self.half[0] * c + self.half[1] * s;
        let hy = self.half[0] * s + self.half[1] * c;
        let h = [hx, hy, self.half[2]];
        ([0, 1, 2].map(|i| self.center[i] - h[i]), [0, 1, 2].map(|i| self.center[i] + h[i]))
    }

    /// Whether point `p` lies within the box grown by `margin` along each of its own axes.
    pub fn contains(&self, p: [f64; 3], margin: [f64; 3]) -> bool {
        self.contains_turned(p, margin, libm::sincos(self.yaw))
    }

    /// `contains` with its yaw's sine and cosine given (`libm::sincos(self.yaw)`): the same
    /// bits, the pair computed once for many points.
    pub fn contains_turned(&self, p: [f64; 3], margin: [f64; 3], (s, c): (f64, f64)) -> bool {
        let d = [p[0] - self.center[0], p[1] - self.center[1], p[2] - self.center[2]];
        let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
        (0..3).all(|i| local[i].abs() <= self.half[i] + margin[i])
    }
}

/// The static part of the world and its objects.
#[derive(Clone, Debug)]
pub struct World {
    pub file: WorldFile,
    statics: Vec<Placed>,
    /// The static boxes voxelized (`voxelize_at`), for the first geometry asked.
    statics_voxels: std::sync::OnceLock<(GridGeometry, Vec<bool>)>,
}

impl World {
    pub fn new(file: WorldFile) -> Self {
        let statics = file.solids.iter().map(Placed::from_box).collect();
        World { file, statics, statics_voxels: std::sync::OnceLock::new() }
    }

    pub fn builtin() -> Self {
        World::new(WorldFile::builtin())
    }

    /// The static boxes.
    pub fn statics(&self) -> &[Placed] {
        &self.statics
    }

    /// Every box present at `t`, given the objects' states and their pose noise (`jitter[i]`
    /// for object column `i`, as drawn by the activity).
    pub fn boxes_at(&self, activity: &Activity, t: SimTime) -> Vec<Placed> {
        let mut v = self.statics.clone();
        self.moving_boxes_at(activity, t, &mut v);
        v
    }

    /// The boxes present at `t` that are not static (the door, if shut, and the objects'),
    /// appended to `v`.
    fn moving_boxes_at(&self, activity: &Activity, t: SimTime, v: &mut Vec<Placed>) {
        if !activity.door_open(t) {
            v.push(Placed::from_box(&self.file.office.door));
        }
        for ob in &self.file.objects {
            let (state, jitter) = activity.state(ob.column, t);
            kind::shapes(ob, state, jitter, v);
        }
    }

    /// The scene at `t`, ready for ray casting and ground truth.
    pub fn scene_at(&self, activity: &Activity, t: SimTime) -> Scene {
        Scene::new(self.boxes_at(activity, t))
    }

    /// The ground truth at `t` (what `scene_at(activity, t).voxelize(geom, out)` gives, the same
    /// bits): the static boxes' cells voxelized once (for the first geometry asked), then the
    /// door's and the objects' added.
    pub fn voxelize_at(&self, activity: &Activity, t: SimTime, geom: &GridGeometry, out: &mut Vec<bool>) {
        let mut moving = Vec::new();
        self.moving_boxes_at(activity, t, &mut moving);
        let statics = self.statics_voxels.get_or_init(|| {
            let mut v = vec![false; geom.len()];
            voxelize_onto(&self.statics, geom, &mut v);
            (*geom, v)
        });
        out.clear();
        if statics.0 == *geom {
            out.extend_from_slice(&statics.1);
        } else {
            out.resize(geom.len(), false);
            voxelize_onto(&self.statics, geom, out);
        }
        voxelize_onto(&moving, geom, out);
    }
}

/// The ray from `o` along `d` in parry's `f32`.
fn f32_ray(o: [f64; 3], d: [f64; 3]) -> PRay {
    PRay::new(Point::new(o[0] as f32, o[1] as f32, o[2] as f32), Vector::new(d[0] as f32, d[1] as f32, d[2] as f32))
}

/// Boxes in a BVH.
pub struct Scene {
    pub boxes: Vec<Placed>,
    shapes: Vec<(Cuboid, Isometry<f32>)>,
    bvh: Bvh,
}

impl Scene {
    pub fn new(boxes: Vec<Placed>) -> Self {
        let shapes: Vec<(Cuboid, Isometry<f32>)> = boxes
            .iter()
            .map(|b| (Cuboid::new(Vector::new(b.half[0] as f32, b.half[1] as f32, b.half[2] as f32)), b.iso()))
            .collect();
        let leaves: Vec<Aabb> = boxes
            .iter()
            .map(|b| {
                let (lo, hi) = b.aabb();
                Aabb::new(
                    Point::new(lo[0] as f32, lo[1] as f32, lo[2] as f32),
                    Point::new(hi[0] as f32, hi[1] as f32, hi[2] as f32),
                )
            })
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        Scene { boxes, shapes, bvh }
    }

    /// Distance from `o` along unit `d` to the first surface, if within `range`, through the
    /// BVH (a sweep's rays go through [`cull::Culled`] instead: the same bits, faster).
    pub fn cast(&self, o: [f64; 3], d: [f64; 3], range: f64) -> Option<f64> {
        let ray = f32_ray(o, d);
        // parry's SIMD BVH (`simd-stable`): its node test is glam's exactly rounded sub, mul, min
        // and max (SSE2, AVX or NEON alike: no reciprocal estimate, no fused multiply-add), so
        // the same on every machine; and it only chooses which boxes the scalar ray-cuboid test
        // sees: `the_bvh_and_the_culled_casts_give_the_bits_of_every_box_tested` checks the
        // nearest hit is the bits of every box tested there. It can miss a ray lying exactly in
        // a box's face (a direction component of 0 from a point on the face's plane: the small
        // run's robot met one), which is why a sweep casts through `cull::Culled` instead.
        self.bvh
            .cast_ray(&ray, range as f32, |i, best| {
                let (shape, iso) = &self.shapes[i as usize];
                shape.cast_ray(iso, &ray, best, true)
            })
            .map(|(_, toi)| toi as f64)
    }

    /// [`Scene::cast`] without the BVH: every box tested with parry's scalar ray-cuboid code, the
    /// nearest kept. The baseline that shows the BVH's SIMD node tests (built with
    /// `simd-stable`: glam's exactly rounded sub, mul, min and max, no reciprocal estimate, no
    /// fused multiply-add) only choose which boxes to test, never change a result.
    pub fn cast_every_box(&self, o: [f64; 3], d: [f64; 3], range: f64) -> Option<f64> {
        let ray = f32_ray(o, d);
        // A hit counts below the range, not at it (as in the BVH's search for the best).
        let mut best: Option<f32> = None;
        for (shape, iso) in &self.shapes {
            let max = best.unwrap_or(range as f32);
            if let Some(toi) = shape.cast_ray(iso, &ray, max, true) {
                if toi < max {
                    best = Some(toi);
                }
            }
        }
        best.map(|t| t as f64)
    }

    /// Whether any box overlaps the cell of `geom` at `c` (a cell holding part of a surface is
    /// occupied): the ground truth of one cell.
    pub fn cell_occupied(&self, geom: &GridGeometry, c: [u32; 3]) -> bool {
        let p = geom.center(c);
        let h = geom.resolution / 2.0;
        self.boxes.iter().any(|b| b.contains(p, [h * std::f64::consts::SQRT_2, h * std::f64::consts::SQRT_2, h]))
    }

    /// The ground truth of every cell of `geom` (linear order), by voxelizing each box: the cells
    /// whose centre lies within the box grown by half a cell (exact for boxes aligned with the
    /// grid, a cell's worth of margin for turned ones).
    pub fn voxelize(&self, geom: &GridGeometry, out: &mut Vec<bool>) {
        out.clear();
        out.resize(geom.len(), false);
        voxelize_onto(&self.boxes, geom, out);
    }
}

/// Marks in `out` (a cell of `geom` each, linear order) the cells of `boxes` as
/// [`Scene::voxelize`] does, keeping those already marked: the cells of a union of boxes are the
/// same whatever the boxes' order or grouping.
fn voxelize_onto(boxes: &[Placed], geom: &GridGeometry, out: &mut [bool]) {
    let r = geom.resolution;
    for b in boxes {
        let (lo, hi) = b.aabb();
        let cell = |v: f64, i: usize| ((v - geom.origin[i]) / r).floor();
        let range = |i: usize| -> Option<(u32, u32)> {
            let a = cell(lo[i] - r / 2.0, i).max(0.0);
            let z = cell(hi[i] + r / 2.0, i).min(geom.dims[i] as f64 - 1.0);
            (a <= z).then_some((a as u32, z as u32))
        };
        let (Some(rx), Some(ry), Some(rz)) = (range(0), range(1), range(2)) else { continue };
        let axis_aligned = (b.yaw / std::f64::consts::FRAC_PI_2).fract().abs() < 1e-9;
        let margin = [r / 2.0; 3];
        let turn = libm::sincos(b.yaw);
        for z in rz.0..=rz.1 {
            for y in ry.0..=ry.1 {
                let row = geom.index(0, y, z);
                for x in rx.0..=rx.1 {
                    let i = row + x as usize;
                    if out[i] {
                        continue;
                    }
                    let p = geom.center([x, y, z]);
                    // Strictly inside the grown box: a cell that only touches a face is free.
                    let inside = if axis_aligned {
                        b.contains_turned(p, [margin[0] - 1e-9, margin[1] - 1e-9, margin[2] - 1e-9], turn)
                    } else {
                        b.contains_turned(p, margin, turn)
                    };
                    out[i] = inside;
                }
            }
        }
    }
}

/// The depth sensor. Its noise and dropout are its only description of itself: a preset
/// (`[robot.sensor] preset` in a config) only gives the values a config does not set, and
/// [`DepthSensor::preset`] names the preset the values are, if any.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "SensorKeys")]
pub struct DepthSensor {
    pub fov: crate::map::FieldOfView,
    /// Rays per sweep (spread evenly over 360° of pan and the tilt band).
    pub rays: usize,
    /// Nearest range, metres.
    pub range_min: f64,
    /// Depth noise standard deviation at 1 m, metres; it grows with the square of the range (a
    /// structured-light sensor such as the Xtion: 1.5 mm at 1 m, 2.4 cm at 4 m).
    pub noise_at_1m: f64,
    /// Share of rays that return nothing.
    pub dropout: f64,
}

/// The keys of `[robot.sensor]`: a sensor's, and the preset that gives the noise and dropout
/// they do not set (`ideal` by default).
#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SensorKeys {
    fov: crate::map::FieldOfView,
    rays: usize,
    range_min: f64,
    preset: SensorPreset,
    noise_at_1m: Option<f64>,
    dropout: Option<f64>,
}

impl Default for SensorKeys {
    fn default() -> Self {
        let d = DepthSensor::default();
        SensorKeys {
            fov: d.fov,
            rays: d.rays,
            range_min: d.range_min,
            preset: SensorPreset::Ideal,
            noise_at_1m: None,
            dropout: None,
        }
    }
}

impl From<SensorKeys> for DepthSensor {
    fn from(k: SensorKeys) -> Self {
        let (noise, dropout) = k.preset.values();
        DepthSensor {
            fov: k.fov,
            rays: k.rays,
            range_min: k.range_min,
            noise_at_1m: k.noise_at_1m.unwrap_or(noise),
            dropout: k.dropout.unwrap_or(dropout),
        }
    }
}

/// The sensor presets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorPreset {
    /// The paper's simulation (MORSE): exact depth, every ray returns.
    #[default]
    Ideal,
    /// A structured-light camera like the paper's real robot's Asus Xtion: depth noise growing
    /// with the square of the range (1.5 mm at 1 m) and 1 % of rays with no return.
    Xtion,
}

impl SensorPreset {
    /// (noise_at_1m, dropout) of the preset.
    pub fn values(self) -> (f64, f64) {
        match self {
            SensorPreset::Ideal => (0.0, 0.0),
            SensorPreset::Xtion => (0.0015, 0.01),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            SensorPreset::Ideal => "ideal",
            SensorPreset::Xtion => "xtion",
        }
    }
}

impl Default for DepthSensor {
    fn default() -> Self {
        let (noise_at_1m, dropout) = SensorPreset::Ideal.values();
        DepthSensor { fov: Default::default(), rays: 100_000, range_min: 0.05, noise_at_1m, dropout }
    }
}

impl DepthSensor {
    /// Takes the preset's noise and dropout.
    pub fn apply_preset(&mut self, p: SensorPreset) {
        (self.noise_at_1m, self.dropout) = p.values();
    }

    /// The preset whose noise and dropout these are (none: values of its own).
    pub fn preset(&self) -> Option<SensorPreset> {
        [SensorPreset::Ideal, SensorPreset::Xtion].into_iter().find(|p| p.values() == (self.noise_at_1m, self.dropout))
    }

    /// The preset's name, or `custom`.
    pub fn preset_name(&self) -> &'static str {
        self.preset().map_or("custom", SensorPreset::name)
    }

    /// A sweep from `position` (x, y on the floor) at time `t` of `scene`: rays ending at the first
    /// surface (with noise, a hit) or at the maximum range; dropped rays are left out. The ranges
    /// are whole millimetres, as a depth camera gives them ([`Self::ranges`]), so a sweep is
    /// rebuilt exactly from its logged ranges ([`rays_from_ranges`]).
    pub fn sweep(&self, scene: &Scene, position: [f64; 2], t: SimTime, dirs: &[[f64; 3]], rng: &mut Stream) -> Sweep {
        let o = self.origin(position);
        let threads = crate::host::worker_threads();
        let ranges = self.ranges(scene, position, dirs, rng, threads);
        Sweep { time: t, origin: o, rays: rays_from_ranges(o, dirs, &ranges, self.fov.range, self.fov.carve_no_return) }
    }

    /// The sensor's position for a robot at `position`.
    pub fn origin(&self, position: [f64; 2]) -> [f64; 3] {
        [position[0], position[1], self.fov.height]
    }

    /// The range of every direction in millimetres: [`RANGE_DROPPED`] for a ray that returned
    /// nothing, [`RANGE_MAX`] for one that reached the maximum range. The rays are cast on several
    /// threads, in fixed chunks with their own noise streams, so the result is the same whatever
    /// the number of threads.
    pub fn ranges(
        &self,
        scene: &Scene,
        position: [f64; 2],
        dirs: &[[f64; 3]],
        rng: &mut Stream,
        threads: usize,
    ) -> Vec<u16> {
        const CHUNK: usize = 4096;
        let o = self.origin(position);
        let seed = rng.seed();
        let chunks: Vec<&[[f64; 3]]> = dirs.chunks(CHUNK).collect();
        let threads = threads.max(1).min(chunks.len().max(1));
        // Only the boxes within range, binned by direction (the same bits as every box tested).
        let culled = cull::Culled::new(scene, o, self.fov.range);
        let cast_chunk = |k: usize| -> Vec<u16> {
            let mut r = Stream::sub(seed, k as u64);
            chunks[k].iter().map(|d| self.range(&culled, *d, &mut r)).collect()
        };
        let parts: Vec<Vec<u16>> = if threads <= 1 {
            (0..chunks.len()).map(cast_chunk).collect()
        } else {
            let mut parts: Vec<Vec<u16>> = vec![Vec::new(); chunks.len()];
            std::thread::scope(|s| {
                let per = chunks.len().div_ceil(threads);
                for (w, out) in parts.chunks_mut(per).enumerate() {
                    let cast_chunk = &cast_chunk;
                    s.spawn(move || {
                        for (j, slot) in out.iter_mut().enumerate() {
                            *slot = cast_chunk(w * per + j);
                        }
                    });
                }
            });
            parts
        };
        parts.concat()
    }

    /// The range of one ray along unit `d` from the origin of `culled`, in millimetres.
    fn range(&self, culled: &cull::Culled<'_>, d: [f64; 3], rng: &mut Stream) -> u16 {
        // A sensor with neither noise nor dropout draws nothing: what it would draw changes
        // nothing (a chance of 0, a deviate times 0), and each chunk's stream is its own.
        let random = self.dropout > 0.0 || self.noise_at_1m > 0.0;
        if random && rng.chance(self.dropout) {
            return RANGE_DROPPED;
        }
        match culled.cast(d) {
            Some(r) if r >= self.range_min => {
                let noisy = if random { r + rng.normal(0.0, self.noise_at_1m * r * r) } else { r };
                // The point lies just inside the surface, in the cell that holds it.
                let mm = ((noisy.max(self.range_min) + 1e-3) * 1000.0).round();
                mm.clamp(1.0, (RANGE_MAX - 1) as f64) as u16
            }
            Some(_) => RANGE_DROPPED,
            None => RANGE_MAX,
        }
    }
}

/// A logged range: the ray returned nothing.
pub const RANGE_DROPPED: u16 = 0;
/// A logged range: the ray reached the maximum range without a hit.
pub const RANGE_MAX: u16 = u16::MAX;

/// The rays of a sweep from `origin` along `dirs` with `ranges` (millimetres, see
/// [`DepthSensor::ranges`]), `range` the maximum range in metres.
pub fn rays_from_ranges(origin: [f64; 3], dirs: &[[f64; 3]], ranges: &[u16], range: f64, carve: bool) -> Vec<Ray> {
    // Room for every ray at once (a filtered iterator would grow the vector step by step).
    let mut rays = Vec::with_capacity(ranges.len().min(dirs.len()));
    rays.extend(dirs.iter().zip(ranges).filter(|(_, &r)| kept(r, carve)).map(|(d, &r)| ray_of(origin, d, r, range)));
    rays
}

/// The ray along `d` from `origin` with range `r` (kept), `range` the maximum range.
#[inline(always)]
fn ray_of(origin: [f64; 3], d: &[f64; 3], r: u16, range: f64) -> Ray {
    let (dist, hit) = if r == RANGE_MAX { (range, false) } else { (r as f64 / 1000.0, true) };
    Ray { end: [0, 1, 2].map(|i| (origin[i] + d[i] * dist) as f32), hit }
}

/// A sensor's directions as a [`DirectionGrid`](crate::map::DirectionGrid) whose codes are its
/// ranges: the rays [`rays_from_ranges`] gives, one direction at a time
/// (`Map4D::integrate_coded`).
#[derive(Clone, Copy, Debug)]
pub struct RangeGrid<'a> {
    dirs: &'a [[f64; 3]],
    range: f64,
    carve: bool,
    name: u64,
}

impl<'a> RangeGrid<'a> {
    /// The grid of `dirs` with maximum range `range`, no-returns carved if `carve`, and its
    /// `name` ([`RangeGrid::name_of`] of the same, made once: it reads every direction).
    pub fn new(dirs: &'a [[f64; 3]], range: f64, carve: bool, name: u64) -> Self {
        RangeGrid { dirs, range, carve, name }
    }

    /// A name for the grid: a hash of every direction's bits, the range's and the carving.
    pub fn name_of(dirs: &[[f64; 3]], range: f64, carve: bool) -> u64 {
        use crate::map::records::mix64;
        let mut h = mix64(range.to_bits() ^ u64::from(carve) ^ (dirs.len() as u64) << 1);
        for d in dirs {
            for v in d {
                h = mix64(h ^ v.to_bits());
            }
        }
        h
    }
}

impl crate::map::DirectionGrid for RangeGrid<'_> {
    fn name(&self) -> u64 {
        self.name
    }

    fn kept(&self, code: u16) -> bool {
        kept(code, self.carve)
    }

    fn ray(&self, origin: [f64; 3], k: usize, code: u16) -> Ray {
        ray_of(origin, &self.dirs[k], code, self.range)
    }
}

/// Of a sweep's `ranges`: the rays they give (`rays_from_ranges`), and of those the ones that
/// hit a surface.
pub fn ray_counts(ranges: &[u16], carve: bool) -> (usize, usize) {
    let rays = ranges.iter().filter(|&&r| kept(r, carve)).count();
    let hits = ranges.iter().filter(|&&r| r != RANGE_DROPPED && r != RANGE_MAX).count();
    (rays, hits)
}

/// Whether a range gives a ray (`rays_from_ranges`): not dropped, and not a no-return unless
/// no-returns are carved.
fn kept(r: u16, carve: bool) -> bool {
    r != RANGE_DROPPED && (carve || r != RANGE_MAX)
}

/// The index of the direction of each ray `rays_from_ranges` gives, in order: which rays of two
/// sweeps from one origin are the same direction's (`Map4D::integrate_keyed`).
pub fn ray_keys(ranges: &[u16], carve: bool) -> Vec<u32> {
    let mut keys = Vec::with_capacity(ranges.len());
    keys.extend((0u32..).zip(ranges).filter(|(_, &r)| kept(r, carve)).map(|(k, _)| k));
    keys
}

/// Rebuilds the rays of logged sweeps (`events::SweepData`), bit for bit those the map took in,
/// computing each direction grid (pan, tilt steps and tilt band) once.
#[derive(Clone, Debug)]
pub struct SweepDecoder {
    fov: crate::map::FieldOfView,
    dirs: std::collections::BTreeMap<(u32, u32, u64, u64), Vec<[f64; 3]>>,
}

impl SweepDecoder {
    /// For sweeps of a sensor with this field of view (the sweep itself says its grid and band).
    pub fn new(fov: crate::map::FieldOfView) -> Self {
        SweepDecoder { fov, dirs: Default::default() }
    }

    pub fn rays(&mut self, sweep: &events::SweepData) -> Vec<Ray> {
        let key = (sweep.pan, sweep.tilt, sweep.tilt_min_deg.to_bits(), sweep.tilt_max_deg.to_bits());
        let fov = self.fov;
        let dirs = self.dirs.entry(key).or_insert_with(|| {
            crate::map::FieldOfView { tilt_min_deg: sweep.tilt_min_deg, tilt_max_deg: sweep.tilt_max_deg, ..fov }
                .directions(sweep.pan as usize, sweep.tilt as usize)
        });
        rays_from_ranges(sweep.origin, dirs, &sweep.ranges, sweep.range, self.fov.carve_no_return)
    }

    /// The rays of `sweep` ([`Self::rays`]) and the direction of each ([`ray_keys`]).
    pub fn rays_keyed(&mut self, sweep: &events::SweepData) -> (Vec<Ray>, Vec<u32>) {
        let rays = self.rays(sweep);
        let key = (sweep.pan, sweep.tilt, sweep.tilt_min_deg.to_bits(), sweep.tilt_max_deg.to_bits());
        let n = self.dirs.get(&key).map_or(0, Vec::len).min(sweep.ranges.len());
        (rays, ray_keys(&sweep.ranges[..n], self.fov.carve_no_return))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_office_loads_and_holds_its_40_objects() {
        let w = WorldFile::builtin();
        assert_eq!(w.objects.len(), 40);
        let count = |k: Kind| w.objects.iter().filter(|o| o.kind == k).count();
        assert_eq!((count(Kind::Workplace), count(Kind::SofaSeat), count(Kind::CupboardDoor)), (20, 6, 14));
        // Every object's occupied pose lies in the office.
        for o in &w.objects {
            let p = o.poses[if o.kind == Kind::CupboardDoor { 0 } else { 1 }];
            assert!(
                p[0] > w.office.min[0] && p[0] < w.office.max[0] && p[1] > w.office.min[1] && p[1] < w.office.max[1],
                "{}",
                o.name
            );
        }
    }

    #[test]
    fn bad_world_files_name_the_problem() {
        let e = WorldFile::parse("[office]\nname = 1\n", "w.toml").unwrap_err().to_string();
        assert!(e.starts_with("w.toml: "), "{e}");
        let text = BUILTIN_OFFICE.replacen("min = [-5.6, 0.9, 0.0]", "min = [-5.6, 0.9, 9.0]", 1);
        let e = WorldFile::parse(&text, "w.toml").unwrap_err().to_string();
        assert!(e.contains("solid `wall south (west part)`"), "{e}");
        // Object columns with a gap (the last object moved from column 39 to 40).
        let text = BUILTIN_OFFICE.replacen("column = 39", "column = 40", 1);
        let e = WorldFile::parse(&text, "w.toml").unwrap_err().to_string();
        assert!(e.starts_with("w.toml: ") && e.contains("column 39 has no object"), "{e}");
    }

    #[test]
    fn a_pose_is_nalgebras_from_libm() {
        for yaw in [0.0, 0.3, -1.2, 2.5, std::f64::consts::FRAC_PI_2, -3.0] {
            let p = Placed { center: [1.0, 2.0, 0.5], half: [0.5, 0.25, 0.5], yaw };
            let ours = p.iso();
            let na = Isometry::new(Vector::new(1.0, 2.0, 0.5), Vector::new(0.0, 0.0, yaw as f32));
            assert_eq!(ours.translation, na.translation);
            let d = ours.rotation.quaternion().coords - na.rotation.quaternion().coords;
            assert!(d.amax() <= 2.0 * f32::EPSILON, "yaw {yaw}: {:?} against {:?}", ours.rotation, na.rotation);
        }
    }

    #[test]
    fn the_bvh_and_the_culled_casts_give_the_bits_of_every_box_tested() {
        // The real week's office at four moments, a robot's whole sweep (the default sensor's
        // 360 × 91 directions, its ±0 components included) from five places: the BVH's nearest
        // hit has the bits of the nearest of every box tested with scalar code.
        let w = World::builtin();
        let activity = crate::experiment::Config::default().activity(&w).unwrap();
        let dirs = crate::map::FieldOfView::default().directions(360, 91);
        let (mut hits, mut misses) = (0, 0);
        for h in [3, 10, 14, 40] {
            let scene = w.scene_at(&activity, SimTime(h * crate::kernel::HOUR_MS));
            for p in [[4.5, 6.5], [1.0, 2.0], [8.0, 9.0], [-3.0, 4.0], [6.0, 1.5]] {
                let o = [p[0], p[1], 1.69];
                let culled = cull::Culled::new(&scene, o, 4.0);
                for d in &dirs {
                    let (a, b) = (scene.cast(o, *d, 4.0), scene.cast_every_box(o, *d, 4.0));
                    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "from {o:?} along {d:?}");
                    let c = culled.cast(*d);
                    assert_eq!(c.map(f64::to_bits), b.map(f64::to_bits), "culled, from {o:?} along {d:?}");
                    if a.is_some() {
                        hits += 1;
                    } else {
                        misses += 1;
                    }
                }
            }
        }
        assert!(hits > 100_000 && misses > 1000, "{hits} hits, {misses} misses");
    }

    #[test]
    fn rays_hit_where_the_geometry_says() {
        let w = World::builtin();
        let scene = Scene::new(w.statics().to_vec());
        // From the middle of the office, straight down: the floor top at z = 0.
        let d = scene.cast([4.5, 6.5, 1.7], [0.0, 0.0, -1.0], 4.0).unwrap();
        assert!((d - 1.7).abs() < 1e-4, "{d}");
        // East from x = 9.0 at 1.7 m: the tall cupboards are 2 m high, so the east wall at 10.5.
        let d = scene.cast([9.0, 5.0, 2.5], [1.0, 0.0, 0.0], 4.0).unwrap();
        assert!((d - 1.5).abs() < 1e-4, "{d}");
        // Up: nothing within 1 m; the ceiling (at 3 m) 1.3 m away.
        assert!(scene.cast([4.5, 6.5, 1.7], [0.0, 0.0, 1.0], 1.0).is_none());
        let d = scene.cast([4.5, 6.5, 1.7], [0.0, 0.0, 1.0], 4.0).unwrap();
        assert!((d - 1.3).abs() < 1e-4, "{d}");
    }

    #[test]
    fn a_sweep_lands_on_the_surfaces_and_is_seeded() {
        let w = World::builtin();
        let scene = Scene::new(w.statics().to_vec());
        let exact = DepthSensor { fov: crate::map::FieldOfView::band_90(), ..Default::default() };
        assert_eq!((exact.noise_at_1m, exact.dropout), (0.0, 0.0), "ideal by default");
        let dirs = [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let mut rng = crate::kernel::Seeds::new(1).stream("robot.sensor");
        let s = exact.sweep(&scene, [4.5, 6.5], SimTime(0), &dirs, &mut rng);
        assert_eq!(s.origin, [4.5, 6.5, 1.7]);
        // Down: the floor's top (z = 0), the point 1 mm inside it (ranges are whole millimetres).
        assert!(s.rays[0].hit && (s.rays[0].end[2] + 0.001).abs() < 1e-5, "{:?}", s.rays[0]);
        // The sweep is rebuilt exactly from its ranges.
        let mut rng = crate::kernel::Seeds::new(1).stream("robot.sensor");
        let ranges = exact.ranges(&scene, [4.5, 6.5], &dirs, &mut rng, 1);
        assert_eq!(rays_from_ranges(s.origin, &dirs, &ranges, exact.fov.range, exact.fov.carve_no_return), s.rays);
        // +x at 1.7 m: nothing within 4 m; +y: nothing either (the north wall is 6.5 m away).
        assert!(!s.rays[1].hit && (s.rays[1].end[0] - 8.5).abs() < 1e-5);
        assert!(!s.rays[2].hit);
        // By default (the authors' unit) a ray that returns nothing carves nothing: it is left out.
        let paper = DepthSensor::default();
        let s2 = paper.sweep(&scene, [4.5, 6.5], SimTime(0), &dirs, &mut crate::kernel::Seeds::new(1).stream("r"));
        assert_eq!(s2.rays.len(), 1, "only the ray down returns: {:?}", s2.rays);
        assert_eq!(s2.origin, [4.5, 6.5, 1.69]);
        // With noise and dropouts, the same seed gives the same sweep.
        let mut noisy = DepthSensor { fov: crate::map::FieldOfView::band_90(), ..Default::default() };
        noisy.apply_preset(SensorPreset::Xtion);
        let dirs = noisy.fov.directions(360, 91);
        let a = noisy.sweep(&scene, [4.5, 6.5], SimTime(0), &dirs, &mut crate::kernel::Seeds::new(3).stream("s"));
        let b = noisy.sweep(&scene, [4.5, 6.5], SimTime(0), &dirs, &mut crate::kernel::Seeds::new(3).stream("s"));
        assert_eq!(a, b);
        // Whatever the number of threads.
        let one = noisy.ranges(&scene, [4.5, 6.5], &dirs, &mut crate::kernel::Seeds::new(3).stream("s"), 1);
        let three = noisy.ranges(&scene, [4.5, 6.5], &dirs, &mut crate::kernel::Seeds::new(3).stream("s"), 3);
        assert_eq!(one, three);
        let dropped = dirs.len() - a.rays.len();
        assert!(dropped > 100 && dropped < 600, "{dropped} of {} dropped", dirs.len());
    }

    #[test]
    fn the_dock_is_free() {
        let w = World::builtin();
        let o = &w.file.office;
        let nav = crate::robot::nav::NavMap::new(w.statics(), o.min, o.max, 0.1, 0.35);
        assert!(nav.is_free([o.dock[0], o.dock[1]]));
    }

    #[test]
    fn voxelization_matches_the_cell_test() {
        let w = World::builtin();
        let geom = GridGeometry::new([-5.5, 1.0, 0.0], 0.1, [160, 120, 30]).unwrap();
        let scene = Scene::new(w.statics().to_vec());
        let mut v = Vec::new();
        scene.voxelize(&geom, &mut v);
        // The desk top (z 0.70-0.75) occupies the cell layer z 0.7-0.8; the air above does not.
        let desk = geom.cell_of([2.8, 10.0, 0.72]).unwrap();
        assert!(v[geom.index(desk[0], desk[1], desk[2])]);
        let air = geom.cell_of([2.8, 10.0, 1.25]).unwrap();
        assert!(!v[geom.index(air[0], air[1], air[2])]);
        let n = v.iter().filter(|&&b| b).count();
        assert!(n > 1000 && n < geom.len() / 4, "{n} occupied cells");
    }

    #[test]
    fn the_truth_at_a_time_is_its_scene_voxelized() {
        let w = World::builtin();
        let geom = GridGeometry::new([-5.55, 0.95, -0.05], 0.1, [161, 121, 30]).unwrap();
        let life = life::generate(&w.file, &life::LifeConfig::default(), 14, &crate::kernel::Seeds::new(3));
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut differ = 0;
        let mut last: Option<Vec<bool>> = None;
        // Every 97 minutes over two weeks: doors open and shut, objects in every state.
        for t in (0..14 * 24 * 60).step_by(97).map(|m| SimTime(m * crate::kernel::MINUTE_MS)) {
            w.voxelize_at(&life, t, &geom, &mut a);
            w.scene_at(&life, t).voxelize(&geom, &mut b);
            assert!(a == b, "at {t:?}");
            differ += usize::from(last.as_ref().is_some_and(|l| *l != a));
            last = Some(a.clone());
        }
        assert!(differ > 50, "only {differ} scenes differed from the one before");
        // Another geometry than the one cached: voxelized afresh.
        let other = GridGeometry::new([-5.5, 1.0, 0.0], 0.2, [80, 60, 15]).unwrap();
        w.voxelize_at(&life, SimTime(0), &other, &mut a);
        w.scene_at(&life, SimTime(0)).voxelize(&other, &mut b);
        assert!(a == b);
    }
}
