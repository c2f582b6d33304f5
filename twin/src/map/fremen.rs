//! FreMEn, the frequency map enhancement: a binary state s(t) modelled as a mean plus the few
//! strongest periodic components of its spectrum,
//! p(t) = clamp(α0 + Σᵢ αᵢ cos(ωᵢ t + φᵢ), 0.05, 0.95).
//!
//! The model is incremental and accepts non-uniform sampling. For every candidate period it keeps
//! the two sums Σ s(tₖ)·e^(−jωtₖ) and Σ e^(−jωtₖ), so the spectrum of the mean-removed signal,
//! γ = (1/N) Σ (s(tₖ) − α0) e^(−jωtₖ) = (Σ s·e − α0 Σ e) / N, is exact at any time for the
//! current mean α0 (the public reference code resets the second sum on every update, which biases
//! the spectrum as soon as the mean moves; this module does not). For a real signal the
//! one-sided amplitude is αᵢ = 2|γᵢ| and the phase φᵢ = arg γᵢ.
//!
//! Phases are computed from integer milliseconds: a period is a rational number of milliseconds
//! (`base / divisor`), and ωt is reduced modulo 2π in exact integer arithmetic before the single
//! f64 conversion, so t = 10⁹ s loses nothing.
//!
//! (Over 600 lines: the periods and their parser, the learner, its prediction and the entropy
//! it is judged by are one model; some 180 lines are the tests of its exactness.)

use crate::kernel::{SimTime, DAY_MS, HOUR_MS, MINUTE_MS, SECOND_MS, WEEK_MS};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::fmt;

/// Probabilities are clamped into this interval (the paper's model).
pub const P_MIN: f64 = 0.05;
pub const P_MAX: f64 = 0.95;

/// Errors of the FreMEn model and of its configuration.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FremenError {
    #[error("period `{text}`: {reason}")]
    BadPeriod { text: String, reason: String },
    #[error("order {order} is more than the {candidates} candidate periods")]
    OrderTooHigh { order: usize, candidates: usize },
    #[error("no candidate periods")]
    NoPeriods,
}

/// A candidate period of `base_ms / divisor` milliseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Period {
    pub base_ms: u64,
    pub divisor: u32,
}

impl Period {
    pub fn new(base_ms: u64, divisor: u32) -> Result<Self, FremenError> {
        if base_ms == 0 || divisor == 0 {
            return Err(FremenError::BadPeriod {
                text: format!("{base_ms}/{divisor}"),
                reason: "a period must be longer than zero".into(),
            });
        }
        Ok(Period { base_ms, divisor })
    }

    /// One day divided by `i`.
    pub fn day_over(i: u32) -> Self {
        Period { base_ms: DAY_MS as u64, divisor: i }
    }

    /// One week divided by `i`.
    pub fn week_over(i: u32) -> Self {
        Period { base_ms: WEEK_MS as u64, divisor: i }
    }

    pub fn seconds(&self) -> f64 {
        self.base_ms as f64 / self.divisor as f64 / 1000.0
    }

    /// ω·t reduced into [0, 2π): 2π · ((t·divisor) mod base) / base, the reduction done on
    /// integers so that no precision is lost however large t is.
    pub fn phase(&self, t: SimTime) -> f64 {
        let r = (t.ms() as i128 * self.divisor as i128).rem_euclid(self.base_ms as i128);
        TAU * (r as f64 / self.base_ms as f64)
    }

    /// e^(−jωt) as (cos ωt, −sin ωt).
    pub fn unit(&self, t: SimTime) -> [f64; 2] {
        let (s, c) = libm::sincos(self.phase(t));
        [c, -s]
    }
}

impl fmt::Display for Period {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let unit = match self.base_ms as i64 {
            WEEK_MS => "1w".to_string(),
            DAY_MS => "1d".to_string(),
            b if b % HOUR_MS == 0 => format!("{}h", b / HOUR_MS),
            b if b % SECOND_MS == 0 => format!("{}s", b / SECOND_MS),
            b => format!("{}s", b as f64 / 1000.0),
        };
        if self.divisor == 1 {
            write!(f, "{unit}")
        } else {
            write!(f, "{unit}/{}", self.divisor)
        }
    }
}

/// The paper's candidates: one day divided by 1..=24.
pub fn preset_day() -> Vec<Period> {
    (1..=24).map(Period::day_over).collect()
}

/// One week divided by 1..=168.
pub fn preset_week() -> Vec<Period> {
    (1..=168).map(Period::week_over).collect()
}

/// One week divided by 1..=6, together with one day divided by 1..=24.
pub fn preset_day_week() -> Vec<Period> {
    let mut v: Vec<Period> = (1..=6).map(Period::week_over).collect();
    v.extend(preset_day());
    v
}

/// The candidate periods a config names (`[map] periods`: a preset, `day`, `week`, `day+week`, or
/// a list such as `"1d, 1d/2, 8h"`), parsed once when read and written back as the text given.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Periods {
    text: String,
    periods: Vec<Period>,
}

impl Periods {
    /// `text` parsed ([`parse_periods`]).
    pub fn parse(text: &str) -> Result<Periods, FremenError> {
        Ok(Periods { text: text.to_string(), periods: parse_periods(text)? })
    }

    /// The daily preset (the default).
    pub fn day() -> Periods {
        Periods { text: "day".into(), periods: preset_day() }
    }

    /// The periods.
    pub fn periods(&self) -> &[Period] {
        &self.periods
    }

    /// The text they were given as.
    pub fn text(&self) -> &str {
        &self.text
    }
}

/// `[map] periods` that do not parse.
#[derive(Debug, thiserror::Error)]
#[error("key `map.periods`: {0}")]
pub struct PeriodsError(#[from] FremenError);

impl TryFrom<String> for Periods {
    type Error = PeriodsError;
    fn try_from(text: String) -> Result<Self, PeriodsError> {
        Ok(Periods::parse(&text)?)
    }
}

impl From<Periods> for String {
    fn from(p: Periods) -> String {
        p.text
    }
}

impl std::fmt::Display for Periods {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// Parses a period list: a preset (`day`, `week`, `day+week`) or a comma-separated list of
/// durations, each optionally divided by an integer: `1d/3`, `86400/2`, `8h`, `90m`, `3600.5s`,
/// `1w/7`. A bare number is in seconds.
pub fn parse_periods(text: &str) -> Result<Vec<Period>, FremenError> {
    let text = text.trim();
    match text {
        "day" => return Ok(preset_day()),
        "week" => return Ok(preset_week()),
        "day+week" | "week+day" => return Ok(preset_day_week()),
        _ => {}
    }
    let bad = |item: &str, reason: &str| FremenError::BadPeriod { text: item.to_string(), reason: reason.to_string() };
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (dur, div) = match item.split_once('/') {
            Some((d, k)) => {
                let k: u32 = k.trim().parse().map_err(|_| bad(item, "the divisor must be a positive integer"))?;
                (d.trim(), k)
            }
            None => (item, 1),
        };
        let (num, unit_ms) = match dur.char_indices().last() {
            Some((i, 'w')) => (&dur[..i], WEEK_MS),
            Some((i, 'd')) => (&dur[..i], DAY_MS),
            Some((i, 'h')) => (&dur[..i], HOUR_MS),
            Some((i, 'm')) => (&dur[..i], MINUTE_MS),
            Some((i, 's')) => (&dur[..i], SECOND_MS),
            _ => (dur, SECOND_MS),
        };
        let n: f64 = if num.is_empty() { Ok(1.0) } else { num.parse() }
            .map_err(|_| bad(item, "expected a duration like 1d, 8h, 90m or 3600 (seconds)"))?;
        let ms = (n * unit_ms as f64).round();
        if !(1.0..1e15).contains(&ms) {
            return Err(bad(item, "a period must be at least 1 ms and finite"));
        }
        out.push(Period::new(ms as u64, div).map_err(|e| bad(item, &e.to_string()))?);
    }
    if out.is_empty() {
        return Err(FremenError::NoPeriods);
    }
    Ok(out)
}

/// Binary entropy in bits.
pub fn entropy(p: f64) -> f64 {
    if p <= 0.0 || p >= 1.0 {
        return 0.0;
    }
    -(p * libm::log2(p) + (1.0 - p) * libm::log2(1.0 - p))
}

/// Expected information of observing a cell whose predicted probability is `p`:
/// I = H(p) − H(0.95), in bits (zero for a cell as certain as the model can be).
pub fn information(p: f64) -> f64 {
    (entropy(p) - entropy(P_MAX)).max(0.0)
}

/// The surprise of an observation (bits): −log₂ of the probability `p` of occupancy gave the
/// state observed. What a sweep tells a map (the experiment's tours), and a replay's bits score.
pub fn surprisal(p: f64, occupied: bool) -> f64 {
    -libm::log2(if occupied { p } else { 1.0 - p })
}

/// Indices of the `n` largest values of `mags`, largest first; ties go to the lower index, so
/// the choice is deterministic. `out` receives min(n, mags.len()) indices.
pub fn top_n<T: PartialOrd + Copy>(mags: &[T], n: usize, out: &mut Vec<usize>) {
    out.clear();
    if n == 0 {
        return;
    }
    for (i, &m) in mags.iter().enumerate() {
        // Most candidates are no better than the weakest kept: reject them at once.
        if out.len() == n && m.partial_cmp(&mags[out[n - 1]]) != Some(std::cmp::Ordering::Greater) {
            continue;
        }
        let pos = out.iter().position(|&j| m > mags[j]).unwrap_or(out.len());
        if out.len() == n {
            out.pop();
        }
        out.insert(pos, i);
    }
}

/// One periodic component of a learned model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Component {
    pub period: Period,
    /// One-sided amplitude αᵢ = 2|γᵢ|.
    pub amplitude: f64,
    /// φᵢ = arg γᵢ, radians.
    pub phase: f64,
}

impl Component {
    pub fn value(&self, t: SimTime) -> f64 {
        self.amplitude * libm::cos(self.period.phase(t) + self.phase)
    }
}

/// A FreMEn model of a given order, ready to predict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    pub alpha0: f64,
    pub components: Vec<Component>,
}

impl Model {
    /// The clamped probability p(t).
    pub fn predict(&self, t: SimTime) -> f64 {
        let v = self.alpha0 + self.components.iter().map(|c| c.value(t)).sum::<f64>();
        v.clamp(P_MIN, P_MAX)
    }
}

/// Scores of one order on held-back observations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrderScore {
    pub order: usize,
    /// mean((p ≥ 0.5) ≠ (s ≥ 0.5))
    pub error: f64,
    /// mean((p − s)²)
    pub brier: f64,
}

/// The incremental FreMEn learner of one state, in f64 (the 4D map keeps the same sums per cell
/// in a compact layout of its own, see `grid`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fremen {
    periods: Vec<Period>,
    n: u64,
    sum: f64,
    /// Σ s·e^(−jωt), per candidate.
    states: Vec<[f64; 2]>,
    /// Σ e^(−jωt), per candidate (the balance that lets the mean be removed exactly).
    balance: Vec<[f64; 2]>,
}

impl Fremen {
    pub fn new(periods: Vec<Period>) -> Result<Self, FremenError> {
        if periods.is_empty() {
            return Err(FremenError::NoPeriods);
        }
        let k = periods.len();
        Ok(Fremen { periods, n: 0, sum: 0.0, states: vec![[0.0; 2]; k], balance: vec![[0.0; 2]; k] })
    }

    pub fn periods(&self) -> &[Period] {
        &self.periods
    }

    pub fn observations(&self) -> u64 {
        self.n
    }

    /// α0, the mean of the observations (0.5 before the first one).
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.5
        } else {
            self.sum / self.n as f64
        }
    }

    /// Adds one observation of state `s` (0 or 1; values in between are accepted) at time `t`.
    pub fn add(&mut self, t: SimTime, s: f64) {
        self.n += 1;
        self.sum += s;
        for (k, p) in self.periods.iter().enumerate() {
            let e = p.unit(t);
            self.balance[k][0] += e[0];
            self.balance[k][1] += e[1];
            self.states[k][0] += s * e[0];
            self.states[k][1] += s * e[1];
        }
    }

    /// Adds many observations at once: period by period, each summed on its own before being
    /// added, which is both faster and (for long series) more accurate than one at a time.
    pub fn add_batch(&mut self, obs: &[(SimTime, f64)]) {
        for (k, p) in self.periods.iter().enumerate() {
            let mut bal = [0.0f64; 2];
            let mut st = [0.0f64; 2];
            for &(t, s) in obs {
                let e = p.unit(t);
                bal[0] += e[0];
                bal[1] += e[1];
                st[0] += s * e[0];
                st[1] += s * e[1];
            }
            self.balance[k][0] += bal[0];
            self.balance[k][1] += bal[1];
            self.states[k][0] += st[0];
            self.states[k][1] += st[1];
        }
        self.n += obs.len() as u64;
        self.sum += obs.iter().map(|o| o.1).sum::<f64>();
    }

    /// γ for every candidate, in candidate order: (Σ s·e − α0 Σ e) / N.
    pub fn gamma(&self) -> Vec<[f64; 2]> {
        if self.n == 0 {
            return vec![[0.0; 2]; self.periods.len()];
        }
        let a0 = self.mean();
        let n = self.n as f64;
        self.states.iter().zip(&self.balance).map(|(s, b)| [(s[0] - a0 * b[0]) / n, (s[1] - a0 * b[1]) / n]).collect()
    }

    /// The whole spectrum: one component per candidate, in candidate order.
    pub fn spectrum(&self) -> Vec<Component> {
        self.gamma()
            .iter()
            .zip(&self.periods)
            .map(|(g, p)| Component {
                period: *p,
                amplitude: 2.0 * libm::hypot(g[0], g[1]),
                phase: libm::atan2(g[1], g[0]),
            })
            .collect()
    }

    /// The model of order `order`: the mean and the `order` strongest components.
    pub fn model(&self, order: usize) -> Result<Model, FremenError> {
        if order > self.periods.len() {
            return Err(FremenError::OrderTooHigh { order, candidates: self.periods.len() });
        }
        let spec = self.spectrum();
        let mags: Vec<f64> = spec.iter().map(|c| c.amplitude).collect();
        let mut idx = Vec::new();
        top_n(&mags, order, &mut idx);
        Ok(Model { alpha0: self.mean(), components: idx.iter().map(|&i| spec[i]).collect() })
    }

    /// Scores each order on held-back observations `test` (error rate and Brier score).
    pub fn evaluate(&self, test: &[(SimTime, f64)], orders: &[usize]) -> Result<Vec<OrderScore>, FremenError> {
        let mut out = Vec::with_capacity(orders.len());
        for &order in orders {
            let model = self.model(order)?;
            let (mut wrong, mut sq) = (0usize, 0.0f64);
            for &(t, s) in test {
                let p = model.predict(t);
                wrong += usize::from((p >= 0.5) != (s >= 0.5));
                sq += (p - s) * (p - s);
            }
            let n = test.len().max(1) as f64;
            out.push(OrderScore { order, error: wrong as f64 / n, brier: sq / n });
        }
        Ok(out)
    }

    /// The order with the lowest Brier score on `test` among 0..=max_order (ties: the lower order).
    pub fn best_order(&self, test: &[(SimTime, f64)], max_order: usize) -> Result<usize, FremenError> {
        let orders: Vec<usize> = (0..=max_order.min(self.periods.len())).collect();
        let scores = self.evaluate(test, &orders)?;
        let mut best = scores[0];
        for s in &scores[1..] {
            if s.brier < best.brier {
                best = *s;
            }
        }
        Ok(best.order)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{DAY_MS, HOUR_MS};

    /// A deterministic pseudo-random sequence for irregular sampling (no RNG crate needed).
    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A daily square wave: 1 from 08:00 to 16:00, sampled at irregular times over 14 days.
    fn square_wave() -> Vec<(SimTime, f64)> {
        let mut seed = 7;
        let mut t = 0i64;
        let mut obs = Vec::new();
        while t < 14 * DAY_MS {
            t += (lcg(&mut seed) * 40.0 * 60_000.0) as i64 + 1;
            let h = SimTime(t).hour_of_day();
            obs.push((SimTime(t), if (8.0..16.0).contains(&h) { 1.0 } else { 0.0 }));
        }
        obs
    }

    #[test]
    fn square_wave_recovers_the_day_and_its_phase() {
        let mut f = Fremen::new(preset_day()).unwrap();
        for &(t, s) in &square_wave() {
            f.add(t, s);
        }
        let m = f.model(1).unwrap();
        assert_eq!(m.components[0].period, Period::day_over(1));
        // Mean of a wave that is on 8 h of 24.
        assert!((m.alpha0 - 1.0 / 3.0).abs() < 0.02, "alpha0 {}", m.alpha0);
        // Fundamental of a square pulse of width w = T/3 centred at 12:00: amplitude
        // (2/π) sin(π/3), maximum at noon, so ω·12h + φ = 0 (mod 2π), φ = −π.
        let c = m.components[0];
        let expected_amp = 2.0 / std::f64::consts::PI * libm::sin(std::f64::consts::PI / 3.0);
        assert!((c.amplitude - expected_amp).abs() < 0.03, "amplitude {}", c.amplitude);
        let peak = (c.period.phase(SimTime(12 * HOUR_MS)) + c.phase).rem_euclid(TAU);
        assert!(peak.min(TAU - peak) < 0.05, "phase off by {peak}");
        // And the model predicts the wave: high at noon, low at midnight, every day.
        let m2 = f.model(2).unwrap();
        assert!(m2.predict(SimTime(30 * DAY_MS + 12 * HOUR_MS)) > 0.8);
        assert!(m2.predict(SimTime(30 * DAY_MS)) < 0.2);
    }

    #[test]
    fn constant_signal_has_no_periodic_component() {
        for s in [0.0, 1.0] {
            let mut f = Fremen::new(preset_day_week()).unwrap();
            let mut seed = 3;
            for _ in 0..500 {
                f.add(SimTime((lcg(&mut seed) * 1e9) as i64), s);
            }
            for c in f.spectrum() {
                assert!(c.amplitude < 1e-12, "amplitude {} for s = {s}", c.amplitude);
            }
            let m = f.model(3).unwrap();
            assert_eq!(m.predict(SimTime(123_456_789)), s.clamp(P_MIN, P_MAX));
        }
    }

    #[test]
    fn order_zero_is_the_mean() {
        let mut f = Fremen::new(preset_day()).unwrap();
        let obs = square_wave();
        for &(t, s) in &obs {
            f.add(t, s);
        }
        let mean = obs.iter().map(|o| o.1).sum::<f64>() / obs.len() as f64;
        let m = f.model(0).unwrap();
        assert!(m.components.is_empty());
        for h in 0..24 {
            assert_eq!(m.predict(SimTime(h * HOUR_MS)), mean);
        }
    }

    #[test]
    fn incremental_equals_batch() {
        let obs = square_wave();
        let mut one = Fremen::new(preset_day_week()).unwrap();
        for &(t, s) in &obs {
            one.add(t, s);
        }
        let mut batch = Fremen::new(preset_day_week()).unwrap();
        let (a, b) = obs.split_at(obs.len() / 3);
        batch.add_batch(a);
        batch.add_batch(b);
        assert_eq!(one.observations(), batch.observations());
        for (x, y) in one.gamma().iter().zip(batch.gamma()) {
            assert!((x[0] - y[0]).abs() < 1e-12 && (x[1] - y[1]).abs() < 1e-12);
        }
        let (m1, m2) = (one.model(2).unwrap(), batch.model(2).unwrap());
        for h in 0..48 {
            let t = SimTime(h * HOUR_MS);
            assert!((m1.predict(t) - m2.predict(t)).abs() < 1e-12);
        }
    }

    #[test]
    fn exact_mean_removal_is_independent_of_the_observation_order() {
        // The mean changes as observations arrive; with the balance kept, the spectrum does not
        // depend on the order in which observations were added.
        let obs = square_wave();
        let mut fwd = Fremen::new(preset_day()).unwrap();
        let mut rev = Fremen::new(preset_day()).unwrap();
        for &(t, s) in &obs {
            fwd.add(t, s);
        }
        for &(t, s) in obs.iter().rev() {
            rev.add(t, s);
        }
        for (x, y) in fwd.gamma().iter().zip(rev.gamma()) {
            assert!((x[0] - y[0]).abs() < 1e-12 && (x[1] - y[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn phase_reduction_is_exact_at_a_billion_seconds() {
        let p = Period::day_over(7);
        // 10⁹ s is exactly 11574 days + 6400 s; 6400 s · 7 mod 86400 = 44800 s.
        let t = SimTime(1_000_000_000_000);
        let expected = TAU * 44_800.0 / 86_400.0;
        assert!((p.phase(t) - expected).abs() < 1e-15);
        assert_eq!(p.phase(SimTime(-DAY_MS)), 0.0);
    }

    #[test]
    fn period_lists_parse() {
        assert_eq!(parse_periods("day").unwrap().len(), 24);
        assert_eq!(parse_periods("week").unwrap().len(), 168);
        assert_eq!(parse_periods("day+week").unwrap().len(), 30);
        let v = parse_periods("1d/3, 8h, 86400/2, 90m, 1w").unwrap();
        assert_eq!(v[0], Period::day_over(3));
        assert_eq!(v[1], Period::new(8 * HOUR_MS as u64, 1).unwrap());
        assert_eq!(v[2], Period::day_over(2));
        assert_eq!(v[3].seconds(), 5400.0);
        assert_eq!(v[4], Period::week_over(1));
        assert!(matches!(parse_periods("1d/0"), Err(FremenError::BadPeriod { .. })));
        assert!(matches!(parse_periods("-5h"), Err(FremenError::BadPeriod { .. })));
        assert!(matches!(parse_periods("soon"), Err(FremenError::BadPeriod { .. })));
        assert_eq!(parse_periods(" , "), Err(FremenError::NoPeriods));
        assert_eq!(Period::day_over(3).to_string(), "1d/3");
    }

    #[test]
    fn order_above_candidates_is_an_error() {
        let f = Fremen::new(parse_periods("1d, 1d/2").unwrap()).unwrap();
        assert_eq!(f.model(3), Err(FremenError::OrderTooHigh { order: 3, candidates: 2 }));
    }

    #[test]
    fn entropy_and_information() {
        assert_eq!(entropy(0.5), 1.0);
        assert_eq!(information(P_MAX), 0.0);
        assert_eq!(information(P_MIN), 0.0);
        assert!((information(0.5) - (1.0 - entropy(0.95))).abs() < 1e-15);
    }

    #[test]
    fn top_n_is_deterministic() {
        let mut out = Vec::new();
        top_n(&[0.1, 0.5, 0.5, 0.3], 2, &mut out);
        assert_eq!(out, vec![1, 2]);
        top_n(&[0.1, 0.5], 0, &mut out);
        assert!(out.is_empty());
        top_n(&[0.1, 0.5], 5, &mut out);
        assert_eq!(out, vec![1, 0]);
    }

    #[test]
    fn best_order_prefers_the_periodic_model_on_a_periodic_signal() {
        let obs = square_wave();
        let (train, test) = obs.split_at(obs.len() * 2 / 3);
        let mut f = Fremen::new(preset_day()).unwrap();
        f.add_batch(train);
        assert!(f.best_order(test, 4).unwrap() >= 1);
    }
}
