//! The one aggregation of runs into claims: per seed, the figures each claim is made of
//! ([`SeedFigures`], computed from one run's results and kept in its `summary.json`); over seeds,
//! each claim's mean, its 95 % confidence interval, a paired test of ST against SO, and a verdict
//! against the paper ([`claims`]).
//!
//! Slots of one run are not independent samples (one map, seen 96 times a day), so no test is
//! ever made over slots: the samples are seeds. One seed gets no significance claim ("one seed:
//! no test").
//!
//! (Over 600 lines because its tests with known answers live beside the statistics they check.)

use super::Strategy;
use super::StrategyResult;
use crate::kernel::{SimTime, DAY_MS};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// A figure an older `summary.json` does not have.
fn nan() -> f64 {
    f64::NAN
}

/// A number written as `null` (JSON has no NaN) is read back as NaN.
fn nan_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nan_vec<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect())
}

/// One strategy's figures in one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StrategyFigures {
    /// Per day (index 0: day 1), the mean over the day's slots of the model error on the cells
    /// every strategy's map had observed (NaN before any): all cells, dynamic cells, static cells.
    #[serde(deserialize_with = "nan_vec")]
    pub error: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub error_dynamic: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub error_static: Vec<f64>,
    /// Every slot's model error on those cells (NaN before any), for Fig. 6.
    #[serde(deserialize_with = "nan_vec")]
    pub slot_error: Vec<f64>,
    /// Per day, the mean per tour of the changes observed (the paper's count), and its parts.
    #[serde(deserialize_with = "nan_vec")]
    pub changes: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub first: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub confirmed: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub noise: Vec<f64>,
    /// Per Table I location, the mean absolute deviation of predicted from true presence.
    #[serde(deserialize_with = "nan_vec")]
    pub table1: Vec<f64>,
    /// Tours started before and after noon on days 3 to 5.
    pub morning: usize,
    pub afternoon: usize,
    /// Slots allotted before and after noon on days 3 to 5 (for the random allotment).
    pub allotted_morning: usize,
    pub allotted_afternoon: usize,
    /// Days 3-5: the E_G of the midnight schedule's slots from 9:00 to 18:00 over that of its
    /// slots from 0:00 to 6:00 (mean over days; NaN without such slots): whether the strategy
    /// expects more information when the office is in use.
    #[serde(default = "nan", deserialize_with = "nan_f64")]
    pub e_g_day_over_night: f64,
    /// Days 3-5: the mean over tours of the share of the plan's expected information that comes
    /// from cells never observed.
    #[serde(default = "nan", deserialize_with = "nan_f64")]
    pub unknown_share: f64,
    /// Per Table I location, the mean absolute deviation read on the seated person's surface
    /// cells (the ablation of the authors' box, `table1`).
    #[serde(default, deserialize_with = "nan_vec")]
    pub table1_person: Vec<f64>,
    /// Where the exploration looks, per day (see [`Exploration`]).
    #[serde(default)]
    pub exploration: Exploration,
}

/// Per day, the shares of a plan's expected information by where it comes from (the referee's
/// [`super::metrics::Census`]), mean over the day's tours (NaN on a day without tours).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CensusByDay {
    #[serde(deserialize_with = "nan_vec")]
    pub observed: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub no_return: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub occluded: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub resolvable: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub inside_objects: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub unseen_surfaces: Vec<f64>,
}

/// Where and when one strategy's exploration looks, per day (index 0: day 1): what the
/// figures of issue 17 are judged by (`summary.json` → `"exploration"`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Exploration {
    /// The mean over the day's tours of the share of the plan's expected information that comes
    /// from cells never observed.
    #[serde(deserialize_with = "nan_vec")]
    pub never_observed_share: Vec<f64>,
    /// The distinct goals of the day's tour plans.
    pub distinct_goals: Vec<usize>,
    /// The census: all the plan's expected information by where it comes from.
    pub census: CensusByDay,
    /// Per Table I location (in `table1_columns` order), per day: the sweeps that resolved a cell
    /// of its region.
    pub table1_observations: Vec<Vec<u32>>,
    /// Per day: Pearson's r between the midnight schedule's E_G per hour (mean of the hour's
    /// allotted slots) and the office's changes in that hour (objects and the door changing
    /// state): whether the Scheduler expects most where the office changes most (NaN when
    /// either does not vary).
    #[serde(deserialize_with = "nan_vec")]
    pub e_g_office_r: Vec<f64>,
    /// Over the run's days, the mean E_G per hour of the day, and the office's mean changes per
    /// hour of the day.
    #[serde(deserialize_with = "nan_vec")]
    pub e_g_by_hour: Vec<f64>,
    #[serde(deserialize_with = "nan_vec")]
    pub office_changes_by_hour: Vec<f64>,
}

/// Pearson's correlation of two series of the same length (NaN if either is constant).
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    // A series constant but for rounding (SO's E_G, the same at every hour of a day, averaged
    // over different numbers of slots) has no correlation: undefined, not a tiny number.
    let flat = |ss: f64, m: f64| ss <= (m * m + f64::MIN_POSITIVE) * 1e-20 * a.len() as f64;
    if flat(saa, ma) || flat(sbb, mb) {
        return f64::NAN;
    }
    sab / (saa * sbb).sqrt()
}

impl Exploration {
    /// From one strategy's results; `per_day` slots a day.
    pub fn of(r: &StrategyResult, days: i64, per_day: u32) -> Self {
        let days_u = days.max(0) as usize;
        let tours_of = |d: usize| r.record.tours.iter().filter(move |t| t.start.day() == d as i64);
        let census_day =
            |d: usize, f: fn(&super::metrics::Census) -> f64| mean_finite(tours_of(d).map(|t| f(&t.census.shares())));
        let by_day = |f: fn(&super::metrics::Census) -> f64| (0..days_u).map(|d| census_day(d, f)).collect();
        let mut distinct = vec![std::collections::BTreeSet::new(); days_u];
        let mut e_g_hours = vec![vec![Vec::new(); 24]; days_u];
        for p in &r.record.plans {
            if let Some(set) = distinct.get_mut(p.time.day().max(0) as usize) {
                set.extend(p.goals.iter().map(|g| (g[0].to_bits(), g[1].to_bits())));
            }
        }
        for sch in &r.record.schedules {
            if let Some(hours) = e_g_hours.get_mut(sch.time.day().max(0) as usize) {
                for (s, v) in sch.slots.iter().zip(&sch.e_g) {
                    let h = ((s % per_day) as usize * 24) / per_day.max(1) as usize;
                    hours[h.min(23)].push(*v);
                }
            }
        }
        let hourly_e_g: Vec<Vec<f64>> = e_g_hours.iter().map(|hours| hours.iter().map(|v| mean(v)).collect()).collect();
        let changes: Vec<Vec<f64>> = (0..days_u)
            .map(|d| (0..24).map(|h| r.record.office_changes.get(d * 24 + h).map_or(f64::NAN, |&c| c as f64)).collect())
            .collect();
        let e_g_office_r = (0..days_u)
            .map(|d| {
                let (a, b): (Vec<f64>, Vec<f64>) = hourly_e_g[d]
                    .iter()
                    .zip(&changes[d])
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .map(|(x, y)| (*x, *y))
                    .unzip();
                pearson(&a, &b)
            })
            .collect();
        let over_days = |v: &[Vec<f64>]| -> Vec<f64> {
            (0..24).map(|h| mean_finite(v.iter().map(|d| d.get(h).copied().unwrap_or(f64::NAN)))).collect()
        };
        Exploration {
            never_observed_share: (0..days_u).map(|d| mean_finite(tours_of(d).map(|t| t.unknown_share))).collect(),
            distinct_goals: distinct.iter().map(std::collections::BTreeSet::len).collect(),
            census: CensusByDay {
                observed: by_day(|c| c.observed),
                no_return: by_day(|c| c.no_return),
                occluded: by_day(|c| c.occluded),
                resolvable: by_day(|c| c.resolvable),
                inside_objects: by_day(|c| c.inside_objects),
                unseen_surfaces: by_day(|c| c.unseen_surfaces),
            },
            table1_observations: r.record.table1_observations.clone(),
            e_g_office_r,
            e_g_by_hour: over_days(&hourly_e_g),
            office_changes_by_hour: over_days(&changes),
        }
    }
}

/// The figures of one run (one seed).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SeedFigures {
    pub seed: u64,
    pub days: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub st: Option<StrategyFigures>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub so: Option<StrategyFigures>,
}

pub(crate) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

/// The mean of the finite values (NaN if none).
fn mean_finite(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    mean(&v)
}

impl StrategyFigures {
    /// From one strategy's results; `per_day` slots a day, `allotted_every` and `offset` the
    /// strategy's allotment.
    pub fn of(r: &StrategyResult, days: i64, per_day: u32, allotted_every: u32, offset: u32) -> Self {
        let by_day = |f: &dyn Fn(&super::metrics::SlotScore) -> f64| -> Vec<f64> {
            (0..days).map(|d| mean_finite(r.scores.iter().filter(|s| s.time.day() == d).map(f))).collect()
        };
        let tours_day = |d: i64, f: &dyn Fn(&super::metrics::ChangeCount) -> u64| -> f64 {
            let v: Vec<f64> =
                r.record.tours.iter().filter(|t| t.start.day() == d).map(|t| f(&t.changes) as f64).collect();
            mean(&v)
        };
        let changes = |f: &dyn Fn(&super::metrics::ChangeCount) -> u64| -> Vec<f64> {
            (0..days).map(|d| tours_day(d, f)).collect()
        };
        let late = |t: SimTime| t.day() >= 2;
        let noon = |t: SimTime| t.time_of_day_ms() < DAY_MS / 2;
        let morning = r.record.tours.iter().filter(|t| late(t.start) && noon(t.start)).count();
        let afternoon = r.record.tours.iter().filter(|t| late(t.start) && !noon(t.start)).count();
        let late_days = (days - 2).max(0) as usize;
        let allotted: usize = (0..per_day).filter(|s| s % allotted_every == offset % allotted_every).count();
        let allotted_m = (0..per_day / 2).filter(|s| s % allotted_every == offset % allotted_every).count();
        let slot_hours = |s: u32| (s % per_day) as f64 * 24.0 / per_day as f64;
        let ratios: Vec<f64> = r
            .record
            .schedules
            .iter()
            .filter(|sch| late(sch.time))
            .map(|sch| {
                let pick = |lo: f64, hi: f64| {
                    let v: Vec<f64> = sch
                        .slots
                        .iter()
                        .zip(&sch.e_g)
                        .filter(|(s, _)| (lo..hi).contains(&slot_hours(**s)))
                        .map(|(_, e)| *e)
                        .collect();
                    mean(&v)
                };
                pick(9.0, 18.0) / pick(0.0, 6.0)
            })
            .collect();
        StrategyFigures {
            e_g_day_over_night: mean_finite(ratios.into_iter()),
            unknown_share: mean_finite(r.record.tours.iter().filter(|t| late(t.start)).map(|t| t.unknown_share)),
            error: by_day(&|s| s.error()),
            error_dynamic: by_day(&|s| s.dynamic_error()),
            error_static: by_day(&|s| s.static_error()),
            slot_error: r.scores.iter().map(super::metrics::SlotScore::error).collect(),
            changes: changes(&|c| c.changes),
            first: changes(&|c| c.first),
            confirmed: changes(&|c| c.confirmed),
            noise: changes(&|c| c.noise),
            table1: r
                .record
                .table1
                .iter()
                .map(|v| mean(&v.iter().map(super::records::Table1Sample::deviation).collect::<Vec<_>>()))
                .collect(),
            morning,
            afternoon,
            allotted_morning: allotted_m * late_days,
            allotted_afternoon: (allotted - allotted_m) * late_days,
            table1_person: r
                .record
                .table1
                .iter()
                .map(|v| mean(&v.iter().map(super::records::Table1Sample::deviation_person).collect::<Vec<_>>()))
                .collect(),
            exploration: Exploration::of(r, days, per_day),
        }
    }
}

impl SeedFigures {
    pub fn of(results: &[StrategyResult], cfg: &super::Config) -> Self {
        let e = &cfg.experiment;
        let per_day = e.slots_per_day();
        let find = |s: Strategy, offset: u32| {
            results
                .iter()
                .find(|r| r.strategy == s)
                .map(|r| StrategyFigures::of(r, e.days, per_day, e.allotted_every_slots, offset))
        };
        SeedFigures { seed: e.seed, days: e.days, st: find(Strategy::St, 0), so: find(Strategy::So, 1) }
    }
}

/// A mean with its 95 % confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub mean: f64,
    pub ci95: [f64; 2],
}

/// The mean of `v` and its 95 % confidence interval (Student's t with n − 1 degrees of freedom;
/// with one value there is no interval: NaN bounds, written `null` and never printed).
pub fn interval(v: &[f64]) -> Interval {
    let n = v.len();
    let m = mean(v);
    if n < 2 {
        return Interval { mean: m, ci95: [f64::NAN, f64::NAN] };
    }
    let sd = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64).sqrt();
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64).map_or(f64::NAN, |d| d.inverse_cdf(0.975));
    let h = t * sd / (n as f64).sqrt();
    Interval { mean: m, ci95: [m - h, m + h] }
}

/// The two-sided p-value of Student's paired t-test of `a` against `b` (the same length, one
/// pair per independent sample); `None` with fewer than two pairs. No spread in the differences:
/// 1 if they are all 0, else 0.
pub fn paired_t(a: &[f64], b: &[f64]) -> Option<f64> {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    one_sample_t(&d, 0.0)
}

/// The two-sided p-value of Student's one-sample t-test of mean(`v`) = `mu`.
pub fn one_sample_t(v: &[f64], mu: f64) -> Option<f64> {
    let n = v.len();
    if n < 2 || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let m = mean(v);
    let sd = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64).sqrt();
    if sd == 0.0 {
        return Some(if m == mu { 1.0 } else { 0.0 });
    }
    let t = (m - mu) / (sd / (n as f64).sqrt());
    let dist = StudentsT::new(0.0, 1.0, (n - 1) as f64).ok()?;
    Some(2.0 * (1.0 - dist.cdf(t.abs())))
}

/// A claim's verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    #[serde(rename = "reproduced")]
    Reproduced,
    #[serde(rename = "not reproduced")]
    NotReproduced,
    #[serde(rename = "not comparable")]
    NotComparable,
}

impl Verdict {
    pub fn text(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::NotReproduced => "not reproduced",
            Verdict::NotComparable => "not comparable",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.text())
    }
}

/// What the paper found, in the direction of a difference (ST − SO, or a ratio above 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Expect {
    Higher,
    Lower,
    NoDifference,
}

/// One claim of the paper, and what our runs say of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    pub id: String,
    /// The paper's figure or finding.
    pub paper: String,
    /// What `ours` measures, and its unit.
    pub quantity: String,
    pub ours: Option<Interval>,
    pub p_value: Option<f64>,
    /// The test behind `p_value`.
    pub test: String,
    pub verdict: Verdict,
    pub reason: String,
    pub seeds: usize,
    /// How reports show `ours`: its values times `scale` (100 for percentage points), with
    /// `digits` decimals.
    #[serde(skip, default = "unit_scale")]
    pub scale: f64,
    #[serde(skip, default = "two_digits")]
    pub digits: usize,
}

fn unit_scale() -> f64 {
    1.0
}

fn two_digits() -> usize {
    2
}

impl Claim {
    /// `ours` as reports show it: mean [low, high], scaled (`None` without a value).
    pub fn ours_text(&self) -> Option<String> {
        self.ours.map(|i| interval_text(&i, self.scale, self.digits))
    }
}

/// The claim ids, in the report's order.
/// The paper's six, then the error claims again on the dynamic cells only (where ST and SO can
/// differ), then Table I read on the person's surface (the ablation of the authors' boxes).
pub const CLAIM_IDS: [&str; 10] = [
    "error_day1",
    "error_day2",
    "error_days_3_5",
    "changes_days_3_5",
    "table1",
    "tours_afternoon",
    "error_dynamic_day1",
    "error_dynamic_day2",
    "error_dynamic_days_3_5",
    "table1_person",
];

fn fmt_p(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".into()
    } else {
        format!("p = {p:.3}")
    }
}

fn fmt_interval(i: &Interval, scale: f64, digits: usize) -> String {
    interval_text(i, scale, digits)
}

/// `mean [low, high]` scaled, with `digits` decimals; the mean alone when there is no interval
/// (one seed).
pub fn interval_text(i: &Interval, scale: f64, digits: usize) -> String {
    let d = digits;
    if i.ci95.iter().all(|v| v.is_finite()) {
        format!("{:.d$} [{:.d$}, {:.d$}]", i.mean * scale, i.ci95[0] * scale, i.ci95[1] * scale)
    } else {
        format!("{:.d$}", i.mean * scale)
    }
}

/// A claim on the paired difference ST − SO of a per-seed figure.
#[allow(clippy::too_many_arguments)]
fn difference_claim(
    id: &str,
    paper: &str,
    quantity: &str,
    expect: Expect,
    pairs: Option<(Vec<f64>, Vec<f64>)>,
    scale: f64,
    unit: &str,
    missing: &str,
) -> Claim {
    paired_claim(id, paper, quantity, expect, pairs, (scale, unit), missing, &ST_AGAINST_SO)
}

/// What a paired claim compares, as its text says it.
struct Labels {
    /// The difference shown (`ST − SO`).
    diff: &'static str,
    /// What is higher or lower (`ST`).
    subject: &'static str,
    test: &'static str,
}

const ST_AGAINST_SO: Labels =
    Labels { diff: "ST − SO", subject: "ST", test: "paired t-test over seeds, ST against SO (two-sided)" };

/// A claim on the paired difference a − b of a per-seed figure (`pairs`: a and b per seed).
#[allow(clippy::too_many_arguments)]
fn paired_claim(
    id: &str,
    paper: &str,
    quantity: &str,
    expect: Expect,
    pairs: Option<(Vec<f64>, Vec<f64>)>,
    (scale, unit): (f64, &str),
    missing: &str,
    labels: &Labels,
) -> Claim {
    let test = labels.test.to_string();
    let (diff, subject) = (labels.diff, labels.subject);
    let base = |ours, p, verdict, reason: String, seeds| Claim {
        id: id.into(),
        paper: paper.into(),
        quantity: quantity.into(),
        ours,
        p_value: p,
        test: test.clone(),
        verdict,
        reason,
        seeds,
        scale,
        digits: if unit == "cells" { 0 } else { 2 },
    };
    let Some((st, so)) = pairs.filter(|(a, b)| !a.is_empty() && a.iter().chain(b).all(|x| x.is_finite())) else {
        return base(None, None, Verdict::NotComparable, missing.into(), 0);
    };
    let d: Vec<f64> = st.iter().zip(&so).map(|(a, b)| a - b).collect();
    let ours = interval(&d);
    let shown = format!("{diff} = {} {unit}", fmt_interval(&ours, scale, 2));
    if d.len() < 2 {
        return base(Some(ours), None, Verdict::NotComparable, format!("one seed: no test ({shown})"), 1);
    }
    let p = paired_t(&st, &so);
    let Some(pv) = p else {
        return base(Some(ours), None, Verdict::NotComparable, format!("no test possible ({shown})"), d.len());
    };
    let significant = pv < 0.05;
    let direction = if ours.mean > 0.0 { "higher" } else { "lower" };
    let (verdict, reason) = match expect {
        Expect::NoDifference if !significant => {
            (Verdict::Reproduced, format!("no significant difference ({shown}, {})", fmt_p(pv)))
        }
        Expect::NoDifference => {
            (Verdict::NotReproduced, format!("{subject} significantly {direction} ({shown}, {})", fmt_p(pv)))
        }
        e => {
            let want = if e == Expect::Higher { ours.mean > 0.0 } else { ours.mean < 0.0 };
            match (significant, want) {
                (true, true) => {
                    (Verdict::Reproduced, format!("{subject} significantly {direction} ({shown}, {})", fmt_p(pv)))
                }
                (true, false) => (
                    Verdict::NotReproduced,
                    format!("the opposite: {subject} significantly {direction} ({shown}, {})", fmt_p(pv)),
                ),
                (false, _) => (
                    Verdict::NotReproduced,
                    format!("no significant difference ({shown}, {}; {} seeds)", fmt_p(pv), d.len()),
                ),
            }
        }
    };
    base(Some(ours), p, verdict, reason, d.len())
}

/// Per seed, the mean over `days` (0-based) of a per-day figure of each strategy.
fn per_seed(
    seeds: &[SeedFigures],
    days: std::ops::Range<usize>,
    f: fn(&StrategyFigures) -> &Vec<f64>,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut st = Vec::new();
    let mut so = Vec::new();
    for s in seeds {
        let (a, b) = (s.st.as_ref()?, s.so.as_ref()?);
        if (s.days as usize) < days.end {
            return None;
        }
        st.push(mean(&f(a)[days.clone()]));
        so.push(mean(&f(b)[days.clone()]));
    }
    Some((st, so))
}

/// The ratio afternoon / morning of tours that random allotments would give for `tours` tours
/// per seed among `morning` + `afternoon` allotted slots per seed (each seed's tours drawn
/// uniformly without replacement): 20,000 draws of the whole set of seeds with a fixed seed;
/// the 2.5 % and 97.5 % quantiles of the pooled ratio, and the share of draws at or above `ours`.
pub fn random_allotment(per_seed: &[(usize, usize, usize)], ours: f64) -> ([f64; 2], f64) {
    let mut rng = crate::kernel::Stream::sub(0x7045_7265, 0);
    let draws = 20_000;
    let mut ratios = Vec::with_capacity(draws);
    for _ in 0..draws {
        let (mut am, mut aa) = (0usize, 0usize);
        for &(tours, m, a) in per_seed {
            // Hypergeometric: draw `tours` of m + a slots one by one.
            let (mut left_m, mut left) = (m, m + a);
            for _ in 0..tours.min(m + a) {
                if rng.below(0, left as i64) < left_m as i64 {
                    left_m -= 1;
                    am += 1;
                } else {
                    aa += 1;
                }
                left -= 1;
            }
        }
        ratios.push(if am == 0 { f64::INFINITY } else { aa as f64 / am as f64 });
    }
    let at_or_above = ratios.iter().filter(|&&r| r >= ours).count() as f64 / draws as f64;
    ratios.sort_by(f64::total_cmp);
    ([ratios[draws * 25 / 1000], ratios[draws * 975 / 1000]], at_or_above)
}

/// The paper's six claims, judged over `seeds`.
pub fn claims(seeds: &[SeedFigures]) -> Vec<Claim> {
    let need5 = "the runs have fewer days than the claim needs, or one strategy only";
    let mut out = vec![
        difference_claim(
            "error_day1",
            "ST's model error significantly higher than SO's on day 1 (Fig. 6)",
            "model error on the cells both maps observed, day 1, ST − SO (percentage points)",
            Expect::Higher,
            per_seed(seeds, 0..1, |f| &f.error),
            100.0,
            "pp",
            need5,
        ),
        difference_claim(
            "error_day2",
            "no significant difference on day 2 (Fig. 6)",
            "model error, day 2, ST − SO (percentage points)",
            Expect::NoDifference,
            per_seed(seeds, 1..2, |f| &f.error),
            100.0,
            "pp",
            need5,
        ),
        difference_claim(
            "error_days_3_5",
            "ST's model error significantly lower than SO's on days 3-5 (Fig. 6)",
            "model error, mean of days 3-5, ST − SO (percentage points)",
            Expect::Lower,
            per_seed(seeds, 2..5, |f| &f.error),
            100.0,
            "pp",
            need5,
        ),
        difference_claim(
            "changes_days_3_5",
            "ST observes more changes per tour than SO from day 3 on (Fig. 3)",
            "changes observed per tour (the paper's count), mean of days 3-5, ST − SO (cells)",
            Expect::Higher,
            per_seed(seeds, 2..5, |f| &f.changes),
            1.0,
            "cells",
            need5,
        ),
    ];
    let table1 = pairs(seeds, |s| Some((mean(&s.st.as_ref()?.table1), mean(&s.so.as_ref()?.table1))));
    out.push(table1_claim(
        "table1",
        "mean absolute deviation of predicted from true presence over the six workplaces (the authors' 1 × 1 m boxes, 0.1-1.6 m), ST − SO (percentage points)",
        table1,
        table1_levels(seeds, |f| &f.table1),
    ));
    out.push(tours_claim(seeds));
    for (id, paper, quantity, expect, days) in [
        (
            "error_dynamic_day1",
            "ST's model error significantly higher than SO's on day 1 (Fig. 6; here on the dynamic cells only)",
            "model error on the dynamic cells both maps observed, day 1, ST − SO (percentage points)",
            Expect::Higher,
            0..1,
        ),
        (
            "error_dynamic_day2",
            "no significant difference on day 2 (Fig. 6; here on the dynamic cells only)",
            "model error on the dynamic cells, day 2, ST − SO (percentage points)",
            Expect::NoDifference,
            1..2,
        ),
        (
            "error_dynamic_days_3_5",
            "ST's model error significantly lower than SO's on days 3-5 (Fig. 6; here on the dynamic cells only)",
            "model error on the dynamic cells, mean of days 3-5, ST − SO (percentage points)",
            Expect::Lower,
            2..5,
        ),
    ] {
        out.push(difference_claim(
            id,
            paper,
            quantity,
            expect,
            per_seed(seeds, days, |f| &f.error_dynamic),
            100.0,
            "pp",
            need5,
        ));
    }
    let person = pairs(seeds, |s| Some((mean(&s.st.as_ref()?.table1_person), mean(&s.so.as_ref()?.table1_person))));
    out.push(table1_claim(
        "table1_person",
        "Table I read on the seated person's surface cells a sensor sees (the ablation of the authors' boxes), ST − SO (percentage points)",
        person,
        table1_levels(seeds, |f| &f.table1_person),
    ));
    out
}

/// Per seed, the pair `f` gives (ST's figure and the other), as two lists; `None` if a seed has
/// none.
fn pairs(seeds: &[SeedFigures], f: impl Fn(&SeedFigures) -> Option<(f64, f64)>) -> Option<(Vec<f64>, Vec<f64>)> {
    seeds.iter().map(f).collect::<Option<Vec<_>>>().map(|v| v.into_iter().unzip())
}

/// The paper's Table I: ST 20 ± 4 %, SO 28 ± 8 % (over the six workplaces).
const TABLE1_PAPER: ([f64; 2], [f64; 2]) = ([0.20, 0.04], [0.28, 0.08]);

/// ST's and SO's mean deviation over seeds (each seed's mean over its locations).
fn table1_levels(seeds: &[SeedFigures], f: fn(&StrategyFigures) -> &Vec<f64>) -> Option<(f64, f64)> {
    let st: Vec<f64> = seeds.iter().filter_map(|s| s.st.as_ref()).map(|x| mean(f(x))).collect();
    let so: Vec<f64> = seeds.iter().filter_map(|s| s.so.as_ref()).map(|x| mean(f(x))).collect();
    (!st.is_empty() && !so.is_empty()).then(|| (mean(&st), mean(&so)))
}

/// Table I, judged on the sign, the level and the effect: reproduced when ST is significantly
/// lower, at a level within the paper's spread (ST 20 ± 4 %), by at least half the paper's
/// effect (8 pp, so 4 pp).
fn table1_claim(id: &str, quantity: &str, pairs: Option<(Vec<f64>, Vec<f64>)>, levels: Option<(f64, f64)>) -> Claim {
    let paper = "ST 20 ± 4 %, SO 28 ± 8 %: ST's predictions of the six workplaces closer to the truth (Table I)";
    let mut c = difference_claim(id, paper, quantity, Expect::Lower, pairs, 100.0, "pp", "one strategy only");
    let Some((st, so)) = levels else { return c };
    let ([pst, sst], [pso, _]) = TABLE1_PAPER;
    let effect = c.ours.map_or(f64::NAN, |i| i.mean);
    let level_ok = (st - pst).abs() <= sst;
    let effect_ok = effect <= -(pso - pst) / 2.0;
    let levels_text = format!(
        "ST at {:.1} % (the paper {:.0} ± {:.0}), SO at {:.1} % (the paper {:.0}), effect {:.1} pp (the paper {:.0})",
        100.0 * st,
        100.0 * pst,
        100.0 * sst,
        100.0 * so,
        100.0 * pso,
        100.0 * effect,
        100.0 * (pst - pso)
    );
    if c.verdict == Verdict::Reproduced && !(level_ok && effect_ok) {
        let what = match (level_ok, effect_ok) {
            (false, false) => "the level and the effect are not the paper's",
            (false, true) => "the level is not the paper's",
            _ => "the effect is less than half the paper's",
        };
        c.verdict = Verdict::NotReproduced;
        c.reason = format!("the sign only: {}; {what}: {levels_text}", c.reason);
    } else {
        c.reason = format!("{}; {levels_text}", c.reason);
    }
    c
}

/// Complete weeks of the runs (all seeds), for the lifelong claims.
fn weeks(seeds: &[SeedFigures]) -> usize {
    seeds.iter().map(|s| s.days).min().unwrap_or(0).max(0) as usize / 7
}

/// The lifelong claims (runs of two weeks or more): week after week, ST's mean dynamic-cell
/// error lower than the week before (paired over seeds), and ST against SO each week. Empty for
/// shorter runs.
pub fn lifelong(seeds: &[SeedFigures]) -> Vec<Claim> {
    const WEEK_ON_WEEK: Labels = Labels {
        diff: "this week − the week before",
        subject: "ST's error",
        test: "paired t-test over seeds, ST's week against its week before (two-sided)",
    };
    let w = weeks(seeds);
    if w < 2 {
        return Vec::new();
    }
    let week_mean = |f: &StrategyFigures, k: usize| mean_finite(f.error_dynamic[7 * k..7 * k + 7].iter().copied());
    let mut out = Vec::new();
    for k in 0..w {
        if k > 0 {
            let st = |s: &SeedFigures| s.st.as_ref().map(|f| (week_mean(f, k), week_mean(f, k - 1)));
            out.push(paired_claim(
                &format!("lifelong_week{}", k + 1),
                "a model that keeps improving: ST's error lower each week than the week before",
                &format!("ST's mean model error on the dynamic cells, week {} − week {k} (percentage points)", k + 1),
                Expect::Lower,
                pairs(seeds, st),
                (100.0, "pp"),
                "one strategy only",
                &WEEK_ON_WEEK,
            ));
        }
        let both = |s: &SeedFigures| Some((week_mean(s.st.as_ref()?, k), week_mean(s.so.as_ref()?, k)));
        out.push(paired_claim(
            &format!("st_vs_so_week{}", k + 1),
            "ST's model error lower than SO's (Fig. 6, from day 3 on)",
            &format!("mean model error on the dynamic cells, week {}, ST − SO (percentage points)", k + 1),
            Expect::Lower,
            pairs(seeds, both),
            (100.0, "pp"),
            "one strategy only",
            &ST_AGAINST_SO,
        ));
    }
    out
}

fn tours_claim(seeds: &[SeedFigures]) -> Claim {
    let base = Claim {
        id: "tours_afternoon".into(),
        paper: "about 30 % more of ST's tours in the afternoon than in the morning after the second day".into(),
        quantity: "ST's tours after / before noon, days 3-5".into(),
        ours: None,
        p_value: None,
        test: "against random allotments of the same tours among the same slots (one-sided, 20,000 draws)".into(),
        verdict: Verdict::NotComparable,
        reason: String::new(),
        seeds: seeds.len(),
        scale: 1.0,
        digits: 2,
    };
    let st: Vec<&StrategyFigures> = seeds.iter().filter_map(|s| s.st.as_ref()).collect();
    if st.is_empty() || seeds.iter().any(|s| s.days < 3) {
        return Claim { reason: "the run has fewer than three days, or no ST".into(), ..base };
    }
    let ratios: Vec<f64> = st.iter().map(|f| f.afternoon as f64 / f.morning.max(1) as f64).collect();
    let ours = interval(&ratios);
    let (m, a): (usize, usize) = st.iter().fold((0, 0), |acc, f| (acc.0 + f.morning, acc.1 + f.afternoon));
    let pooled = a as f64 / m.max(1) as f64;
    let per: Vec<(usize, usize, usize)> =
        st.iter().map(|f| (f.morning + f.afternoon, f.allotted_morning, f.allotted_afternoon)).collect();
    let (range, p) = random_allotment(&per, pooled);
    let shown =
        format!("pooled {pooled:.2} ({a} / {m}); a random allotment gives {:.2}-{:.2} (95 %)", range[0], range[1]);
    let dn: Vec<f64> = st.iter().map(|f| f.e_g_day_over_night).filter(|x| x.is_finite()).collect();
    let shown = if dn.is_empty() {
        shown
    } else {
        let us: Vec<f64> = st.iter().map(|f| f.unknown_share).filter(|x| x.is_finite()).collect();
        let share = if us.is_empty() {
            String::new()
        } else {
            format!(", {:.0} % of what its tours expect from cells never observed", 100.0 * mean(&us))
        };
        format!("{shown}; ST's E_G from 9:00 to 18:00 over that from 0:00 to 6:00: {:.3}{share}", mean(&dn))
    };
    let (verdict, reason) = if p < 0.05 && pooled > 1.0 {
        (Verdict::Reproduced, format!("more tours in the afternoon than chance gives: {shown}, {}", fmt_p(p)))
    } else {
        (Verdict::NotReproduced, format!("no more afternoon tours than chance gives: {shown}, {}", fmt_p(p)))
    };
    Claim { ours: Some(ours), p_value: Some(p), verdict, reason, ..base }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pearson_is_undefined_for_a_series_constant_but_for_rounding() {
        let hours: Vec<f64> = (0..24).map(f64::from).collect();
        assert!((pearson(&hours, &hours.iter().map(|h| 3.0 * h + 1.0).collect::<Vec<_>>()) - 1.0).abs() < 1e-12);
        assert!((pearson(&hours, &hours.iter().map(|h| -h).collect::<Vec<_>>()) + 1.0).abs() < 1e-12);
        // The same E_G at every hour, averaged over different numbers of slots: equal but for
        // their last bits.
        let e = 1234.5f64;
        let flat: Vec<f64> = (0..24).map(|h| e * (1.0 + f64::from(h % 3) * f64::EPSILON)).collect();
        assert!(flat.iter().any(|&v| v != flat[0]), "the series must differ in its last bits");
        assert!(pearson(&flat, &hours).is_nan());
        assert!(pearson(&[1.0; 5], &[1.0, 2.0, 3.0, 4.0, 5.0]).is_nan());
    }

    #[test]
    fn intervals_and_tests_match_known_values() {
        // mean 3, sd 1.5811, t(0.975, 4) = 2.7764: half-width 1.9632.
        let i = interval(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!((i.mean - 3.0).abs() < 1e-12);
        assert!((i.ci95[0] - 1.0368).abs() < 1e-3 && (i.ci95[1] - 4.9632).abs() < 1e-3, "{i:?}");
        // Paired differences 1, 2, 3: mean 2, sd 1, t = 3.464, df 2: two-sided p = 0.0742.
        let p = paired_t(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
        assert!((p - 0.0742).abs() < 1e-3, "{p}");
        assert_eq!(paired_t(&[1.0], &[0.0]), None);
        assert_eq!(paired_t(&[1.0, 2.0], &[1.0, 2.0]), Some(1.0));
    }

    fn figures(seed: u64, st_err: f64, so_err: f64) -> SeedFigures {
        let f = |e: f64| StrategyFigures {
            error: vec![e; 5],
            error_dynamic: vec![e; 5],
            error_static: vec![e; 5],
            slot_error: vec![e; 480],
            changes: vec![100.0; 5],
            first: vec![0.0; 5],
            confirmed: vec![0.0; 5],
            noise: vec![0.0; 5],
            table1: vec![0.1; 6],
            morning: 36,
            afternoon: 36,
            allotted_morning: 72,
            allotted_afternoon: 72,
            e_g_day_over_night: 1.0,
            unknown_share: 0.5,
            table1_person: vec![0.1; 6],
            exploration: Exploration::default(),
        };
        SeedFigures { seed, days: 5, st: Some(f(st_err)), so: Some(f(so_err)) }
    }

    #[test]
    fn verdicts_follow_the_tests() {
        let seeds: Vec<SeedFigures> =
            (0..6).map(|i| figures(i, 0.010 + 0.0001 * i as f64, 0.012 + 0.00013 * i as f64)).collect();
        let c = claims(&seeds);
        let by = |id: &str| c.iter().find(|c| c.id == id).unwrap().clone();
        assert_eq!(by("error_day1").verdict, Verdict::NotReproduced, "ST lower, the paper says higher");
        assert!(by("error_day1").reason.starts_with("the opposite"));
        assert_eq!(by("error_days_3_5").verdict, Verdict::Reproduced);
        assert_eq!(by("error_day2").verdict, Verdict::NotReproduced);
        assert_eq!(by("changes_days_3_5").verdict, Verdict::NotReproduced, "equal changes: no difference");
        assert_eq!(by("tours_afternoon").verdict, Verdict::NotReproduced, "36 / 36 is chance");
        let one = claims(&seeds[..1]);
        assert!(one[..5]
            .iter()
            .chain(&one[6..])
            .all(|c| c.verdict == Verdict::NotComparable && c.reason.starts_with("one seed: no test")));
        assert_eq!(CLAIM_IDS.to_vec(), c.iter().map(|c| c.id.as_str()).collect::<Vec<_>>());
    }

    #[test]
    fn figures_read_back_as_written_nan_included() {
        let mut f = figures(3, 0.01, 0.02);
        f.st.as_mut().unwrap().slot_error[0] = f64::NAN;
        let text = serde_json::to_string(&f).unwrap();
        assert!(text.contains("null"));
        let back: SeedFigures = serde_json::from_str(&text).unwrap();
        assert!(back.st.as_ref().unwrap().slot_error[0].is_nan());
        assert_eq!(serde_json::to_string(&back).unwrap(), text);
    }

    #[test]
    fn random_allotment_is_centred_on_one() {
        let (range, p) = random_allotment(&[(72, 72, 72); 3], 1.0);
        assert!(range[0] < 1.0 && range[1] > 1.0 && range[0] > 0.7 && range[1] < 1.45, "{range:?}");
        assert!(p > 0.3 && p < 0.7, "{p}");
        let (_, p) = random_allotment(&[(72, 72, 72); 3], 1.6);
        assert!(p < 0.01, "{p}");
    }
}
