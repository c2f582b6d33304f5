//! The straightforward implementations the fast map is measured against (`twin bench` times
//! both side by side) and checked against in tests: a dense array of f64 FreMEn learners
//! updated cell by cell, and a per-cell prediction that evaluates each component's cosine with
//! its own ω·t. and the gain of a sweep that casts every ray.

use super::fremen::information;
use super::fremen::{preset_day, Fremen, Period, P_MAX, P_MIN};
use super::{raycast, FieldOfView, GridGeometry, Map4D, Sweep};
use crate::kernel::SimTime;

/// Integrates `sweep` at time `t` the straightforward way: walk each ray, and update each cell's
/// own f64 learner (of the daily periods) the first time the sweep sees it, occupied winning,
/// computing e^(−jωt) per cell, in a dense array of learners. Returns the cells observed.
pub fn integrate_naive(geom: &GridGeometry, sweep: &Sweep, t: SimTime) -> usize {
    let n = geom.len();
    let mut cells: Vec<Option<Box<Fremen>>> = (0..n).map(|_| None).collect();
    let mut stamp = vec![0u8; n];
    let periods: Vec<Period> = preset_day();
    let mut observed = 0;
    for r in &sweep.rays {
        let end = r.end.map(|v| v as f64);
        let mut path = Vec::new();
        raycast::traverse(geom, sweep.origin, end, |x, y, z| path.push(geom.index(x, y, z)));
        for (j, &i) in path.iter().enumerate() {
            let occupied = r.hit && j + 1 == path.len();
            if stamp[i] == 2 || (stamp[i] == 1 && !occupied) {
                continue;
            }
            observed += usize::from(stamp[i] == 0);
            stamp[i] = 1 + occupied as u8;
            cells[i]
                .get_or_insert_with(|| Box::new(Fremen::new(periods.clone()).expect("the daily periods")))
                .add(t, occupied as u8 as f64);
        }
    }
    std::hint::black_box(&cells);
    observed
}

/// One cell's model for the naive prediction: α0 and its first `n` components (up to 4) as
/// (ω in rad/s, amplitude, phase), inline.
#[derive(Clone, Debug, PartialEq)]
pub struct NaiveCell {
    pub alpha0: f64,
    pub n: usize,
    pub comps: [(f64, f64, f64); 4],
}

/// Every cell's model of `map` (never-observed cells: α0 = 0.5, no component), in linear order.
pub fn naive_cells(map: &Map4D) -> Vec<NaiveCell> {
    let geom = *map.geometry();
    (0..geom.len())
        .map(|i| match map.cell_model(geom.coords(i)) {
            Some(m) => {
                let mut comps = [(0.0, 0.0, 0.0); 4];
                for (c, slot) in m.components.iter().zip(comps.iter_mut()) {
                    *slot = (std::f64::consts::TAU / c.period.seconds(), c.amplitude, c.phase);
                }
                NaiveCell { alpha0: m.alpha0, n: m.components.len().min(4), comps }
            }
            None => NaiveCell { alpha0: 0.5, n: 0, comps: [(0.0, 0.0, 0.0); 4] },
        })
        .collect()
}

/// Predicts every cell at `t` the straightforward way: per cell, α0 + Σ a·cos(ωt + φ) with ω·t
/// computed per cell, clamped like the map's prediction.
pub fn predict_naive(cells: &[NaiveCell], t: SimTime, out: &mut [f32]) {
    let t = t.ms() as f64 / 1000.0;
    for (o, c) in out.iter_mut().zip(cells) {
        let mut v = c.alpha0;
        for &(w, a, ph) in &c.comps[..c.n] {
            v += a * libm::cos(w * t + ph);
        }
        *o = v.clamp(P_MIN, P_MAX) as f32;
    }
}

/// The straightforward gain, for comparison: cast every ray of `dirs` with the DDA, compute
/// I(p) of each cell the first time any ray sees it, stop each ray at the first occupied cell.
pub fn gain_naive(
    geom: &GridGeometry,
    prob: &[f32],
    fov: &FieldOfView,
    dirs: &[[f64; 3]],
    sensor: [f64; 3],
    stamp: &mut Vec<u32>,
    epoch: u32,
) -> f64 {
    stamp.resize(geom.len(), 0);
    let mut sum = 0.0;
    let thr = fov.occupied_threshold as f32;
    for d in dirs {
        let to = [0, 1, 2].map(|i| sensor[i] + d[i] * fov.range);
        let mut stopped = false;
        raycast::traverse(geom, sensor, to, |x, y, z| {
            if stopped {
                return;
            }
            let i = geom.index(x, y, z);
            if stamp[i] != epoch {
                stamp[i] = epoch;
                sum += information(prob[i] as f64);
            }
            if prob[i] >= thr {
                stopped = true;
            }
        });
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::{demo_times, Room, DEMO_STOPS};
    use crate::map::{FieldOfView, MapConfig};

    /// The naive prediction and the map's agree to f32 rounding on a learned room, and the naive
    /// integration updates each cell the sweep observes once.
    #[test]
    fn the_baselines_agree_with_the_map() {
        let cfg = MapConfig { size: [60, 50, 20], resolution: 0.25, ..MapConfig::default() };
        let mut map = cfg.build().unwrap();
        let scene = Room::builtin();
        let fov = FieldOfView::band_90();
        let dirs = fov.directions(120, 40);
        let mut last = None;
        for t in demo_times(2) {
            for s in DEMO_STOPS {
                let sweep = scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs);
                map.integrate(&sweep).unwrap();
                last = Some(sweep);
            }
        }
        let n = map.geometry().len();
        let (mut fast, mut slow) = (vec![0.0f32; n], vec![0.0f32; n]);
        let t = SimTime::from_hours(24 * 2 + 10);
        map.predict(t, &mut fast).unwrap();
        predict_naive(&naive_cells(&map), t, &mut slow);
        let worst = fast.iter().zip(&slow).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "largest difference {worst}");
        let sweep = last.unwrap();
        let mut fresh = cfg.build().unwrap();
        let mut seen = 0;
        fresh.integrate_with(&sweep, |_, _| seen += 1).unwrap();
        assert_eq!(integrate_naive(fresh.geometry(), &sweep, sweep.time), seen);
    }
}
