//! The sensor's field of view: height, range, tilt band, the threshold that stops a ray, and
//! whether a ray with no return carves; the directions of a sweep.

use crate::map::MapError;
use serde::{Deserialize, Serialize};

/// The sensor's field of view, for sweeps and for their expected gain.
///
/// The defaults are the paper's unit, as the authors' code states it (`CFremenGrid.cpp`, the
/// information estimate: elevation ψ from −0.6 to 0.9 rad with z = −r·sin ψ, sensor at 1.69 m,
/// range 4 m): 0.6 rad (34.4°) above the horizontal and 0.9 rad (51.6°) below it, 86° in all.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FieldOfView {
    /// Height of the pan-tilt unit above the floor, metres.
    pub height: f64,
    /// Maximum range, metres.
    pub range: f64,
    /// Lowest and highest tilt, degrees from horizontal.
    pub tilt_min_deg: f64,
    pub tilt_max_deg: f64,
    /// A cell predicted at least this likely to be occupied stops a ray (for the gain).
    pub occupied_threshold: f64,
    /// Whether a ray that returns nothing (no surface within the range) carves free space out to
    /// the range. Off by default: a depth camera returns no depth there, and the authors' code
    /// (`fremenGrid.cpp`, the subscribed depth callback) gives such a pixel a ray of length zero.
    pub carve_no_return: bool,
}

impl Default for FieldOfView {
    fn default() -> Self {
        FieldOfView {
            height: 1.69,
            range: 4.0,
            tilt_min_deg: -(0.9f64.to_degrees()),
            tilt_max_deg: 0.6f64.to_degrees(),
            occupied_threshold: 0.7,
            carve_no_return: false,
        }
    }
}

impl FieldOfView {
    /// The symmetric 360° × 90° band (±45°) at 1.7 m, carving to the range: the map's benchmark
    /// sweeps and the demo room.
    pub fn band_90() -> Self {
        FieldOfView { height: 1.7, tilt_min_deg: -45.0, tilt_max_deg: 45.0, carve_no_return: true, ..Self::default() }
    }
}

impl FieldOfView {
    pub fn validate(&self, prefix: &str) -> Result<(), MapError> {
        let bad = |k: &str, r: &str| Err(MapError::Config { key: format!("{prefix}.{k}"), reason: r.into() });
        if !(self.range.is_finite() && self.range > 0.0) {
            return bad("range", "must be a positive number of metres");
        }
        if !self.height.is_finite() {
            return bad("height", "must be finite");
        }
        if !(self.tilt_min_deg >= -90.0 && self.tilt_min_deg < self.tilt_max_deg && self.tilt_max_deg <= 90.0) {
            return bad("tilt_min_deg", "tilt must satisfy -90 <= tilt_min_deg < tilt_max_deg <= 90");
        }
        if !(self.occupied_threshold > 0.0 && self.occupied_threshold <= 1.0) {
            return bad("occupied_threshold", "must be in (0, 1]");
        }
        Ok(())
    }

    /// Unit ray directions of a sweep: `pan` steps over 360°, `tilt` steps over the tilt band
    /// (both ends included), pan-major.
    pub fn directions(&self, pan: usize, tilt: usize) -> Vec<[f64; 3]> {
        let mut v = Vec::with_capacity(pan * tilt);
        let (t0, t1) = (self.tilt_min_deg.to_radians(), self.tilt_max_deg.to_radians());
        for i in 0..pan {
            let a = std::f64::consts::TAU * i as f64 / pan as f64;
            for j in 0..tilt {
                let e = if tilt == 1 { 0.0 } else { t0 + (t1 - t0) * j as f64 / (tilt - 1) as f64 };
                v.push([libm::cos(e) * libm::cos(a), libm::cos(e) * libm::sin(a), libm::sin(e)]);
            }
        }
        v
    }

    /// Pan and tilt steps for about `rays` rays with square angular spacing.
    pub fn steps_for(&self, rays: usize) -> (usize, usize) {
        let band = self.tilt_max_deg - self.tilt_min_deg;
        let step = (360.0 * band / rays.max(1) as f64).sqrt();
        let pan = ((360.0 / step).round() as usize).max(1);
        let tilt = ((band / step).round() as usize + 1).max(2);
        (pan, tilt)
    }
}
