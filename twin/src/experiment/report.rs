//! The experiment's results and report: per-day model errors of ST and SO with Welch's t-tests,
//! changes observed per tour, tours in the morning and the afternoon, Table I (predicted against
//! true occupancy of six workplaces, every hour), information gained against E_G expected; the
//! paper's figures beside ours; `report.md`, `summary.json` and the CSV behind every plot.

use super::{Record, Strategy, Summary};
use crate::kernel::{SimTime, DAY_MS, HOUR_MS};
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::fmt::Write as _;
use std::path::Path;

/// The record and summary of one strategy's run.
#[derive(Clone, Debug, Serialize)]
pub struct StrategyResult {
    pub strategy: Strategy,
    pub record: Record,
    pub summary: Summary,
    #[serde(skip)]
    pub events: Vec<super::Event>,
    #[serde(skip)]
    pub map: Option<crate::map::Map4D>,
}

/// One day's comparison.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DayRow {
    pub day: i64,
    pub st_error: Option<f64>,
    pub so_error: Option<f64>,
    /// Welch's two-sided t-test on the day's per-slot errors, ST against SO.
    pub p_value: Option<f64>,
    pub st_changes: Option<u64>,
    pub so_changes: Option<u64>,
}

#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct TourSplit {
    pub morning: usize,
    pub afternoon: usize,
}

#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ByStrategy<T> {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub st: Option<T>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub so: Option<T>,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SummaryJson {
    pub days: Vec<DayRow>,
    pub tours: ByStrategy<TourSplit>,
    /// Per location: mean absolute deviation of predicted from true occupancy (fraction).
    pub table1: ByStrategy<Vec<f64>>,
    /// Each robot's counts, and its map's memory at the end.
    pub runs: ByStrategy<Summary>,
    pub wall_s: f64,
}

/// Welch's two-sided t-test; `None` when either sample has fewer than two values or both have no
/// spread.
pub fn welch_p(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (n, m, v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0))
    };
    let ((na, ma, va), (nb, mb, vb)) = (stats(a), stats(b));
    let se2 = va / na + vb / nb;
    if se2 <= 0.0 {
        return Some(if ma == mb { 1.0 } else { 0.0 });
    }
    let t = (ma - mb) / se2.sqrt();
    let df = se2 * se2 / ((va / na).powi(2) / (na - 1.0) + (vb / nb).powi(2) / (nb - 1.0));
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    Some(2.0 * (1.0 - dist.cdf(t.abs())))
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Everything the report says, computed from the results.
pub struct Analysis<'a> {
    pub st: Option<&'a StrategyResult>,
    pub so: Option<&'a StrategyResult>,
    pub days: i64,
    pub wall_s: f64,
}

impl<'a> Analysis<'a> {
    pub fn new(results: &'a [StrategyResult], days: i64, wall_s: f64) -> Self {
        let find = |s: Strategy| results.iter().find(|r| r.strategy == s);
        Analysis { st: find(Strategy::St), so: find(Strategy::So), days, wall_s }
    }

    fn day_errors(r: &StrategyResult, day: i64) -> Vec<f64> {
        r.record.errors.iter().filter(|e| e.time.day() == day).map(|e| e.error()).collect()
    }

    fn day_changes(r: &StrategyResult, day: i64) -> u64 {
        r.record.tours.iter().filter(|t| t.start.day() == day).map(|t| t.changes).sum()
    }

    pub fn day_rows(&self) -> Vec<DayRow> {
        (0..self.days)
            .map(|d| {
                let st = self.st.map(|r| Self::day_errors(r, d));
                let so = self.so.map(|r| Self::day_errors(r, d));
                let m = |v: &Option<Vec<f64>>| v.as_ref().filter(|v| !v.is_empty()).map(|v| mean(v));
                DayRow {
                    day: d + 1,
                    st_error: m(&st),
                    so_error: m(&so),
                    p_value: match (&st, &so) {
                        (Some(a), Some(b)) => welch_p(a, b),
                        _ => None,
                    },
                    st_changes: self.st.map(|r| Self::day_changes(r, d)),
                    so_changes: self.so.map(|r| Self::day_changes(r, d)),
                }
            })
            .collect()
    }

    fn split(r: &StrategyResult) -> TourSplit {
        let morning = r.record.tours.iter().filter(|t| t.start.hour_of_day() < 12.0).count();
        TourSplit { morning, afternoon: r.record.tours.len() - morning }
    }

    fn table1(r: &StrategyResult) -> Vec<f64> {
        r.record.table1.iter().map(|v| mean(v)).collect()
    }

    pub fn summary_json(&self) -> SummaryJson {
        SummaryJson {
            days: self.day_rows(),
            tours: ByStrategy { st: self.st.map(Self::split), so: self.so.map(Self::split) },
            table1: ByStrategy { st: self.st.map(Self::table1), so: self.so.map(Self::table1) },
            runs: ByStrategy { st: self.st.map(|r| r.summary), so: self.so.map(|r| r.summary) },
            wall_s: self.wall_s,
        }
    }

    fn results(&self) -> Vec<&StrategyResult> {
        self.st.into_iter().chain(self.so).collect()
    }

    /// `errors.csv`: the model error of each strategy at every slot.
    pub fn errors_csv(&self) -> String {
        let mut s = String::from("strategy,time_ms,day,hour,observed_cells,wrong_cells,error\n");
        for r in self.results() {
            for e in &r.record.errors {
                let _ = writeln!(
                    s,
                    "{},{},{},{:.4},{},{},{:.6}",
                    r.strategy.name(),
                    e.time.ms(),
                    e.time.day() + 1,
                    e.time.hour_of_day(),
                    e.observed,
                    e.wrong,
                    e.error()
                );
            }
        }
        s
    }

    /// `tours.csv`: every tour, with E_G expected and the changes and information it brought.
    pub fn tours_csv(&self) -> String {
        let mut s = String::from("strategy,start_ms,day,hour,sweeps,e_g_bits,info_bits,changes\n");
        for r in self.results() {
            for t in &r.record.tours {
                let _ = writeln!(
                    s,
                    "{},{},{},{:.4},{},{:.3},{:.3},{}",
                    r.strategy.name(),
                    t.start.ms(),
                    t.start.day() + 1,
                    t.start.hour_of_day(),
                    t.sweeps,
                    t.e_g,
                    t.info_bits,
                    t.changes
                );
            }
        }
        s
    }

    /// Tours started in each hour of the day, per strategy.
    pub fn tours_by_hour(&self) -> Vec<(Strategy, [usize; 24])> {
        self.results()
            .iter()
            .map(|r| {
                let mut h = [0usize; 24];
                for t in &r.record.tours {
                    h[(t.start.time_of_day_ms() / HOUR_MS) as usize] += 1;
                }
                (r.strategy, h)
            })
            .collect()
    }

    pub fn tours_by_hour_csv(&self) -> String {
        let by = self.tours_by_hour();
        let mut s = String::from("hour");
        for (st, _) in &by {
            let _ = write!(s, ",{}", st.name());
        }
        s.push('\n');
        for h in 0..24 {
            let _ = write!(s, "{h}");
            for (_, v) in &by {
                let _ = write!(s, ",{}", v[h]);
            }
            s.push('\n');
        }
        s
    }

    /// `report.md`.
    pub fn markdown(&self, title: &str, plots: &[(&str, &str)]) -> String {
        let mut m = String::new();
        let _ = writeln!(m, "# {title}\n");
        let pct = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{:.2} %", 100.0 * v));
        let _ = writeln!(m, "## Model error per day\n");
        let _ = writeln!(
            m,
            "Cells whose state, predicted for the slot's time (ST) or last observed (SO), differs from the ground truth, over the cells observed so far; the mean of the day's 96 slots, and Welch's two-sided t-test of ST against SO on those slots. The paper: ST's error significantly lower on days 3 to 5.\n"
        );
        let _ = writeln!(m, "| day | ST error | SO error | p (ST vs SO) | ST lower? | ST changes | SO changes |");
        let _ = writeln!(m, "|---:|---:|---:|---:|---|---:|---:|");
        for d in self.day_rows() {
            let lower = match (d.st_error, d.so_error, d.p_value) {
                (Some(a), Some(b), Some(p)) if a < b && p < 0.05 => "yes, significantly",
                (Some(a), Some(b), _) if a < b => "yes, not significantly",
                (Some(_), Some(_), _) => "no",
                _ => "–",
            };
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} | {} |",
                d.day,
                pct(d.st_error),
                pct(d.so_error),
                d.p_value.map_or("–".into(), |p| if p < 0.001 { "< 0.001".into() } else { format!("{p:.3}") }),
                lower,
                d.st_changes.map_or("–".into(), |c| c.to_string()),
                d.so_changes.map_or("–".into(), |c| c.to_string())
            );
        }
        let _ = writeln!(m, "\n## Tours\n");
        let _ = writeln!(m, "The paper: about 30 % more tours in the afternoon than in the morning.\n");
        let _ = writeln!(m, "| strategy | tours | morning (before 12:00) | afternoon | afternoon / morning | E_G expected (bits, mean) | information gained (bits, mean) | changes observed per tour (mean) |");
        let _ = writeln!(m, "|---|---:|---:|---:|---:|---:|---:|---:|");
        for r in self.results() {
            let sp = Self::split(r);
            let t = &r.record.tours;
            let f = |g: fn(&super::TourRecord) -> f64| mean(&t.iter().map(g).collect::<Vec<_>>());
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {:.0} | {:.0} | {:.0} |",
                r.strategy.name(),
                t.len(),
                sp.morning,
                sp.afternoon,
                if sp.morning > 0 { format!("{:.2}", sp.afternoon as f64 / sp.morning as f64) } else { "–".into() },
                f(|t| t.e_g),
                f(|t| t.info_bits),
                f(|t| t.changes as f64)
            );
        }
        let _ = writeln!(m, "\n## Table I: predicted occupancy of six workplaces\n");
        let _ = writeln!(
            m,
            "Every hour, the mean predicted occupancy of each workplace's desk region (the cells a sweep can see of the box where its occupant sits) against the share of those cells truly occupied; the mean absolute deviation per location. The paper: SO 28 ± 8 %, ST 20 ± 4 %.\n"
        );
        let _ = writeln!(m, "| strategy | 1 | 2 | 3 | 4 | 5 | 6 | mean ± sd | the paper |");
        let _ = writeln!(m, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in self.results() {
            let v = Self::table1(r);
            let cells: Vec<String> = v.iter().map(|x| format!("{:.0} %", 100.0 * x)).collect();
            let paper = if r.strategy == Strategy::St { "20 ± 4 %" } else { "28 ± 8 %" };
            let _ = writeln!(
                m,
                "| {} | {} | {:.0} ± {:.0} % | {paper} |",
                r.strategy.name(),
                cells.join(" | "),
                100.0 * mean(&v),
                100.0 * sd(&v)
            );
        }
        let _ = writeln!(m, "\n## Runs\n");
        let _ = writeln!(
            m,
            "| strategy | tours | sweeps | goals blocked | goals failed | goals dropped | driven (m) | cells observed | map (MB) | bytes per observed cell | cells seen in both states | shared histories |"
        );
        let _ = writeln!(m, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in self.results() {
            let s = &r.summary;
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} | {:.0} | {} | {:.1} | {:.1} | {} | {} |",
                r.strategy.name(),
                s.tours,
                s.sweeps,
                s.blocked,
                s.failed_goals,
                s.dropped_goals,
                s.driven_m,
                s.cells_observed,
                s.map_bytes as f64 / 1e6,
                s.map_bytes as f64 / s.cells_observed.max(1) as f64,
                s.mixed_cells,
                s.histories
            );
        }
        let _ = writeln!(m, "\n## Against the paper\n");
        let _ = writeln!(m, "{}", self.findings());
        if !plots.is_empty() {
            let _ = writeln!(m, "\n## Plots\n");
            for (file, caption) in plots {
                let _ = writeln!(m, "![{caption}]({file})\n");
            }
        }
        let _ = writeln!(m, "Wall time: {:.1} s. The CSV behind every plot is beside this report.", self.wall_s);
        m
    }

    /// What agrees with the paper and what does not, from the numbers, with what is known of why.
    pub fn findings(&self) -> String {
        let (Some(st), Some(so)) = (self.st, self.so) else {
            return "Only one strategy was run: nothing to compare.".into();
        };
        let mut f = String::new();
        let rows = self.day_rows();
        let lower: Vec<i64> = rows
            .iter()
            .filter(|d| matches!((d.st_error, d.so_error, d.p_value), (Some(a), Some(b), Some(p)) if a < b && p < 0.05))
            .map(|d| d.day)
            .collect();
        let _ = writeln!(
            f,
            "- Model error: ST significantly lower on day{} {:?} (the paper: days 3-5).",
            if lower.len() == 1 { "" } else { "s" },
            lower
        );
        let more: Vec<i64> = rows.iter().filter(|d| d.st_changes > d.so_changes).map(|d| d.day).collect();
        let _ = writeln!(
            f,
            "- Changes observed: ST saw more than SO on day{} {:?} (the paper: from day 3 on). Most of the changes counted are not the office's: a sweep re-observes thousands of surface cells, and depth noise and grazing rays flip many of them between free and occupied (about {:.0} changes a tour for ST, {:.0} for SO), so the count says more about how much surface a tour sees than about what changed.",
            if more.len() == 1 { "" } else { "s" },
            more,
            mean(&st.record.tours.iter().map(|t| t.changes as f64).collect::<Vec<_>>()),
            mean(&so.record.tours.iter().map(|t| t.changes as f64).collect::<Vec<_>>())
        );
        let (ts, to) = (Self::table1(st), Self::table1(so));
        let _ = writeln!(
            f,
            "- Table I: ST {:.0} ± {:.0} %, SO {:.0} ± {:.0} % (the paper: ST 20 ± 4 %, SO 28 ± 8 %), over the cells of each desk region a sweep can see (the shell of the seated person's box). Here SO does well: each tour's six sweeps of 4 m cover much of a 16 × 12 m office, so SO's last look at a desk is rarely old, while ST's order-2 model of a desk seen a few dozen times smooths its hours.",
            100.0 * mean(&ts),
            100.0 * sd(&ts),
            100.0 * mean(&to),
            100.0 * sd(&to)
        );
        let (a, b) = (Self::split(st), Self::split(so));
        let _ = writeln!(
            f,
            "- Tours: afternoon / morning {:.2} for ST and {:.2} for SO (the paper: about 1.3).",
            a.afternoon as f64 / a.morning.max(1) as f64,
            b.afternoon as f64 / b.morning.max(1) as f64
        );
        f
    }

    /// Writes `report.md` (with `plots` already drawn in `dir`), `summary.json` and the CSVs.
    pub fn write(&self, dir: &Path, title: &str, plots: &[(&str, &str)]) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("report.md"), self.markdown(title, plots))?;
        let json = serde_json::to_string_pretty(&self.summary_json()).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("summary.json"), json)?;
        std::fs::write(dir.join("errors.csv"), self.errors_csv())?;
        std::fs::write(dir.join("tours.csv"), self.tours_csv())?;
        std::fs::write(dir.join("tours_by_hour.csv"), self.tours_by_hour_csv())?;
        Ok(())
    }
}

/// Days (from 0) spanned by `days` days from the epoch: helper for plots.
pub fn day_of(t: SimTime) -> f64 {
    t.ms() as f64 / DAY_MS as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welch_matches_a_known_case() {
        // Two samples with means 20 and 22, computed by hand: t = -2.0 / sqrt(4/5 + 4/5) = -1.581,
        // df = 8, two-sided p = 0.1525.
        let a = [18.0, 20.0, 22.0, 18.0, 22.0];
        let b = [20.0, 22.0, 24.0, 20.0, 24.0];
        let p = welch_p(&a, &b).unwrap();
        assert!((p - 0.1525).abs() < 0.001, "{p}");
        assert_eq!(welch_p(&[1.0], &b), None);
        assert_eq!(welch_p(&[1.0, 1.0], &[1.0, 1.0]), Some(1.0));
    }
}
