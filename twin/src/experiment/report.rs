//! The experiment's report: for one run ([`Analysis`]) and for a set of seeds ([`Aggregate`]).
//! Every sentence is computed from the results: the claims and their verdicts come from
//! [`super::aggregate`], the tables from the records; no explanation is written that the figures
//! did not compute. Files: `report.md`, `summary.json` and the CSV behind every plot.
//!
//! (A long file: the report of one run and that of a set of seeds are kept side by side so that
//! their tables say the same things the same way.)

use super::aggregate::{
    claims, interval, interval_text, lifelong, mean, paired_t, Claim, Exploration, SeedFigures, StrategyFigures,
    Verdict,
};
use super::{Config, Strategy, StrategyResult, Summary};
use crate::kernel::{SimTime, DAY_MS, HOUR_MS};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// The header of `tours.csv` (one name per column: a test checks it against the rows).
pub const TOURS_CSV_HEADER: &str = "strategy,start_ms,day,hour,sweeps,e_g_bits,surprisal_bits,never_observed_share,share_observed,share_no_return,share_occluded,share_resolvable,share_inside_objects,share_unseen_surfaces,changes,first,confirmed,noise";

#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct ByStrategy<T> {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub st: Option<T>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub so: Option<T>,
}

/// The conditions of a run, as the report states them.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Conditions {
    pub office: String,
    pub activity: String,
    pub days: i64,
    pub sensor: String,
    pub noise_at_1m: f64,
    pub dropout: f64,
    pub carve_no_return: bool,
    pub tilt_deg: [f64; 2],
    pub order: usize,
    pub periods: String,
    pub components: String,
    pub shared_map: bool,
    /// The Planner's information estimate and the Scheduler's draw.
    #[serde(default)]
    pub gain: String,
    #[serde(default)]
    pub scheduler: String,
}

impl Conditions {
    pub fn of(cfg: &Config, office: &str) -> Self {
        let s = &cfg.robot.sensor;
        Conditions {
            office: office.into(),
            activity: cfg.activity_name(),
            days: cfg.experiment.days,
            sensor: s.preset_name().into(),
            noise_at_1m: s.noise_at_1m,
            dropout: s.dropout,
            carve_no_return: s.fov.carve_no_return,
            tilt_deg: [s.fov.tilt_min_deg, s.fov.tilt_max_deg],
            order: cfg.map.order,
            periods: cfg.map.periods.to_string(),
            components: if cfg.map.order == 0 { "none (order 0)".into() } else { cfg.map.components.to_string() },
            shared_map: cfg.experiment.shared_map,
            gain: cfg.planner.gain.name().into(),
            scheduler: cfg.experiment.scheduler.name().into(),
        }
    }

    pub fn line(&self) -> String {
        format!(
            "{}, activity `{}`, {} day{}; sensor `{}` (noise {} m at 1 m, dropout {}, tilt {:.1}° to {:.1}°, rays with no return {}); map order {}, periods `{}`, components {}; {}; gain `{}`, scheduler `{}`",
            self.office,
            self.activity,
            self.days,
            if self.days == 1 { "" } else { "s" },
            self.sensor,
            self.noise_at_1m,
            self.dropout,
            self.tilt_deg[0],
            self.tilt_deg[1],
            if self.carve_no_return { "carve free space" } else { "carve nothing" },
            self.order,
            self.periods,
            self.components,
            if self.shared_map { "one map fed by both strategies' tours" } else { "each strategy its own map" },
            self.gain,
            self.scheduler
        )
    }
}

/// One day of one run.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DayRow {
    pub day: i64,
    pub st: Option<DayFigures>,
    pub so: Option<DayFigures>,
}

/// A strategy's figures of one day.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct DayFigures {
    pub error: f64,
    pub error_dynamic: f64,
    pub error_static: f64,
    pub changes_per_tour: f64,
    pub first_per_tour: f64,
    pub confirmed_per_tour: f64,
    pub noise_per_tour: f64,
}

fn day_figures(f: &StrategyFigures, d: usize) -> DayFigures {
    DayFigures {
        error: f.error[d],
        error_dynamic: f.error_dynamic[d],
        error_static: f.error_static[d],
        changes_per_tour: f.changes[d],
        first_per_tour: f.first[d],
        confirmed_per_tour: f.confirmed[d],
        noise_per_tour: f.noise[d],
    }
}

/// `summary.json` of one run.
#[derive(Clone, Debug, Serialize)]
pub struct SummaryJson {
    pub seeds: Vec<u64>,
    pub conditions: Conditions,
    pub claims: Vec<Claim>,
    pub figures: SeedFigures,
    pub days: Vec<DayRow>,
    /// Per strategy, the Table I locations (object columns) and their mean absolute deviations.
    pub table1_columns: Vec<usize>,
    /// Each robot's counts, and its map's memory at the end.
    pub runs: ByStrategy<Summary>,
    /// Per strategy and day, where its exploration looks (the census of its plans, distinct
    /// goals, observations of each Table I location, E_G against the office's changes).
    pub exploration: ByStrategy<Exploration>,
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.2} %", 100.0 * v)
    } else {
        "–".into()
    }
}

fn num(v: f64, d: usize) -> String {
    if v.is_finite() {
        format!("{v:.d$}")
    } else {
        "–".into()
    }
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// The claims table (markdown), with a column saying which ablations change each verdict.
pub fn claims_table(claims: &[Claim], ablations: &[(String, Vec<Claim>)]) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "| claim | the paper | ours: mean [95 % CI] over seeds | p | verdict | why | ablations that change the verdict |");
    let _ = writeln!(m, "|---|---|---|---:|---|---|---|");
    for c in claims {
        let ours = c.ours_text().unwrap_or_else(|| "–".into());
        let changed: Vec<String> = ablations
            .iter()
            .filter_map(|(name, cs)| {
                let a = cs.iter().find(|a| a.id == c.id)?;
                (a.verdict != c.verdict).then(|| format!("{name}: {}", a.verdict))
            })
            .collect();
        let _ = writeln!(
            m,
            "| `{}` ({}) | {} | {} | {} | **{}** | {} | {} |",
            c.id,
            c.quantity,
            c.paper,
            ours,
            c.p_value.map_or("–".into(), |p| if p < 0.001 { "< 0.001".into() } else { format!("{p:.3}") }),
            c.verdict,
            c.reason,
            if ablations.is_empty() {
                "(no ablations run)".to_string()
            } else if changed.is_empty() {
                "none".to_string()
            } else {
                changed.join("; ")
            }
        );
    }
    m
}

/// The exploration per day of each strategy (one run, or the mean over seeds of a figure: the
/// figures given): never-observed share of the plans' expected information and its census,
/// distinct goals, Table I observations, E_G against the office's changes.
fn exploration_table(per: &[(&str, &Option<StrategyFigures>)]) -> String {
    let mut m = String::new();
    let _ = writeln!(
        m,
        "Per day: of the information the tour plans expect (the census of the cells their sweeps would see, on the map planned on), the share from cells never observed, and that from cells observed before, and never observed: free along directions where nothing stands within range (no ray returns there: nothing resolves them), free behind a surface from the goal (occluded), free with a surface behind within range (resolvable), inside objects, unseen surfaces (mean over the day's tours; the referee's, with the truth). Distinct goals of the day's tour plans; sweeps that resolved a cell of each Table I location; Pearson's r of the midnight schedule's E_G per hour against the office's changes per hour.\n"
    );
    let _ = writeln!(m, "| day | strategy | never observed | observed | no return | occluded | resolvable | inside objects | unseen surfaces | distinct goals | Table I observations | r(E_G, changes) |");
    let _ = writeln!(m, "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|");
    let days =
        per.iter().filter_map(|(_, f)| f.as_ref()).map(|f| f.exploration.distinct_goals.len()).max().unwrap_or(0);
    for d in 0..days {
        for (name, f) in per {
            let Some(f) = f else { continue };
            let x = &f.exploration;
            let c = &x.census;
            let g = |v: &Vec<f64>| v.get(d).map_or("–".to_string(), |v| pct(*v));
            let obs: Vec<String> = x
                .table1_observations
                .iter()
                .map(|v| v.get(d).map_or("–".into(), std::string::ToString::to_string))
                .collect();
            let _ = writeln!(
                m,
                "| {} | {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                d + 1,
                g(&x.never_observed_share),
                g(&c.observed),
                g(&c.no_return),
                g(&c.occluded),
                g(&c.resolvable),
                g(&c.inside_objects),
                g(&c.unseen_surfaces),
                x.distinct_goals.get(d).map_or("–".into(), std::string::ToString::to_string),
                obs.join(", "),
                x.e_g_office_r.get(d).map_or("–".to_string(), |v| num(*v, 2))
            );
        }
    }
    m
}

/// Everything the report of one run says, computed from its results.
pub struct Analysis<'a> {
    pub st: Option<&'a StrategyResult>,
    pub so: Option<&'a StrategyResult>,
    pub days: i64,
    pub figures: SeedFigures,
    pub conditions: Conditions,
}

impl<'a> Analysis<'a> {
    pub fn new(results: &'a [StrategyResult], cfg: &Config, office: &str) -> Self {
        let find = |s: Strategy| results.iter().find(|r| r.strategy == s);
        Analysis {
            st: find(Strategy::St),
            so: find(Strategy::So),
            days: cfg.experiment.days,
            figures: SeedFigures::of(results, cfg),
            conditions: Conditions::of(cfg, office),
        }
    }

    pub fn claims(&self) -> Vec<Claim> {
        claims(std::slice::from_ref(&self.figures))
    }

    pub fn day_rows(&self) -> Vec<DayRow> {
        (0..self.days as usize)
            .map(|d| DayRow {
                day: d as i64 + 1,
                st: self.figures.st.as_ref().map(|f| day_figures(f, d)),
                so: self.figures.so.as_ref().map(|f| day_figures(f, d)),
            })
            .collect()
    }

    pub fn summary_json(&self) -> SummaryJson {
        SummaryJson {
            seeds: vec![self.figures.seed],
            conditions: self.conditions.clone(),
            claims: self.claims(),
            figures: self.figures.clone(),
            days: self.day_rows(),
            table1_columns: self.results().first().map_or(Vec::new(), |r| r.record.table1_columns.clone()),
            runs: ByStrategy { st: self.st.map(|r| r.summary), so: self.so.map(|r| r.summary) },
            exploration: ByStrategy {
                st: self.figures.st.as_ref().map(|f| f.exploration.clone()),
                so: self.figures.so.as_ref().map(|f| f.exploration.clone()),
            },
        }
    }

    fn results(&self) -> Vec<&StrategyResult> {
        self.st.into_iter().chain(self.so).collect()
    }

    /// `errors.csv`: every slot, each strategy's own error (its observed cells) and its error on
    /// the cells both maps observed, all and dynamic.
    pub fn errors_csv(&self) -> String {
        let mut s = String::from(
            "strategy,time_ms,day,hour,own_observed,own_wrong,own_error,common_cells,common_wrong,common_error,dynamic_cells,dynamic_wrong,dynamic_error\n",
        );
        for r in self.results() {
            let own: std::collections::BTreeMap<i64, &super::SlotError> =
                r.record.errors.iter().map(|e| (e.time.ms(), e)).collect();
            for sc in &r.scores {
                let o = own.get(&sc.time.ms());
                let _ = writeln!(
                    s,
                    "{},{},{},{:.4},{},{},{},{},{},{},{},{},{}",
                    r.strategy.name(),
                    sc.time.ms(),
                    sc.time.day() + 1,
                    sc.time.hour_of_day(),
                    o.map_or(0, |e| e.observed),
                    o.map_or(0, |e| e.wrong),
                    o.map_or("".into(), |e| format!("{:.6}", e.error())),
                    sc.cells,
                    sc.wrong,
                    num(sc.error(), 6),
                    sc.dynamic_cells,
                    sc.dynamic_wrong,
                    num(sc.dynamic_error(), 6)
                );
            }
        }
        s
    }

    /// `tours.csv`: every tour, with E_G (the plan's expected information: entropy, bits), the
    /// surprisal of what its sweeps observed (bits), the census of E_G's cells (shares), and its
    /// changes.
    pub fn tours_csv(&self) -> String {
        let mut s = String::from(TOURS_CSV_HEADER);
        s.push('\n');
        for r in self.results() {
            for t in &r.record.tours {
                let c = t.changes;
                let sh = t.census.shares();
                let _ = writeln!(
                    s,
                    "{},{},{},{:.4},{},{:.3},{:.3},{},{},{},{},{},{},{},{},{},{},{}",
                    r.strategy.name(),
                    t.start.ms(),
                    t.start.day() + 1,
                    t.start.hour_of_day(),
                    t.sweeps,
                    t.e_g,
                    t.info_bits,
                    num(t.unknown_share, 4),
                    num(sh.observed, 4),
                    num(sh.no_return, 4),
                    num(sh.occluded, 4),
                    num(sh.resolvable, 4),
                    num(sh.inside_objects, 4),
                    num(sh.unseen_surfaces, 4),
                    c.changes,
                    c.first,
                    c.confirmed,
                    c.noise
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
    #[expect(
        clippy::too_many_lines,
        reason = "the report's sections in reading order, each a few lines of computed text"
    )]
    pub fn markdown(&self, title: &str, plots: &[(&str, &str)]) -> String {
        let mut m = String::new();
        let _ = writeln!(m, "# {title}\n");
        let _ = writeln!(m, "Conditions: {}.\n", self.conditions.line());
        let _ = writeln!(m, "## Claims\n");
        let _ = writeln!(
            m,
            "One seed: a verdict on a difference needs independent samples (seeds: `twin run --seeds A..B`); the slots of one run are one map seen again and again, so no test is made on them.\n"
        );
        let _ = writeln!(m, "{}", claims_table(&self.claims(), &[]));
        let _ = writeln!(m, "## Model error per day (Fig. 6)\n");
        let _ = writeln!(
            m,
            "Cells whose state, predicted for the slot (ST) or last observed (SO), differs from the visible truth (every free cell and every surface cell of the office at that slot: what noise-free sweeps from everywhere would see), over the cells of it both maps had observed; the mean of the day's slots. Dynamic cells: those whose true state changes during the run.\n"
        );
        let _ = writeln!(m, "| day | ST | SO | ST dynamic | SO dynamic | ST static | SO static |");
        let _ = writeln!(m, "|---:|---:|---:|---:|---:|---:|---:|");
        let rows = self.day_rows();
        for d in &rows {
            let f =
                |x: &Option<DayFigures>, g: fn(&DayFigures) -> f64| x.as_ref().map_or("–".to_string(), |x| pct(g(x)));
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} | {} |",
                d.day,
                f(&d.st, |x| x.error),
                f(&d.so, |x| x.error),
                f(&d.st, |x| x.error_dynamic),
                f(&d.so, |x| x.error_dynamic),
                f(&d.st, |x| x.error_static),
                f(&d.so, |x| x.error_static)
            );
        }
        let _ = writeln!(m, "\n## Changes observed per tour (Fig. 3)\n");
        let _ = writeln!(
            m,
            "The paper's count: cells whose last-observed state, thresholded at 0.5 (a cell never seen at 0.5, so counted occupied), differs after the tour from before it; and its parts: first observations, flips the ground truth confirms (the cell's true state differs between its last two observations), and the others (noise). Means per tour.\n"
        );
        let _ = writeln!(m, "| day | strategy | changes | first observations | confirmed flips | noise flips |");
        let _ = writeln!(m, "|---:|---|---:|---:|---:|---:|");
        for d in &rows {
            for (name, x) in [("ST", &d.st), ("SO", &d.so)] {
                if let Some(x) = x {
                    let _ = writeln!(
                        m,
                        "| {} | {name} | {} | {} | {} | {} |",
                        d.day,
                        num(x.changes_per_tour, 0),
                        num(x.first_per_tour, 0),
                        num(x.confirmed_per_tour, 1),
                        num(x.noise_per_tour, 0)
                    );
                }
            }
        }
        let _ = writeln!(m, "\n## Tours\n");
        let _ = writeln!(
            m,
            "E_G: the information the plan expects, Σ of the chosen goals' E (entropy of the map's cells the sweeps would see, bits). Surprisal: Σ −log₂ p(observed state) of the cells the tour's sweeps observed, under the map planned on (bits): what the observations told the map, a different quantity.\n"
        );
        let _ = writeln!(m, "| strategy | tours | before noon, days 3-5 | after noon, days 3-5 | E_G (bits, mean per tour) | surprisal of the observations (bits, mean per tour) |");
        let _ = writeln!(m, "|---|---:|---:|---:|---:|---:|");
        for (r, f) in self.results().iter().zip([&self.figures.st, &self.figures.so].into_iter().flatten()) {
            let t = &r.record.tours;
            let g = |h: fn(&super::TourRecord) -> f64| mean(&t.iter().map(h).collect::<Vec<_>>());
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} |",
                r.strategy.name(),
                t.len(),
                f.morning,
                f.afternoon,
                num(g(|t| t.e_g), 0),
                num(g(|t| t.info_bits), 0)
            );
        }
        let _ = writeln!(m, "\n## Where the exploration looks\n");
        let _ = writeln!(m, "{}", exploration_table(&[("ST", &self.figures.st), ("SO", &self.figures.so)]));
        let _ = writeln!(m, "\n## Table I: the six workplaces with a regular occupant\n");
        let _ = writeln!(
            m,
            "Every hour, the predicted presence at each place against that person's presence (0 or 1); the mean absolute deviation per location. Read the authors' way: the mean prediction of a 1 m × 1 m box around the seated person, 0.1-1.6 m high, on the scale from the box as a perfect map sees it with nobody seated (0) to the person seated (1). Workplaces seated at the same place (the database gives two the same seated pose) are one location. The person reading (the mean of the person's surface cells a sensor sees) is the last row of each strategy.\n"
        );
        if let Some(r) = self.results().first() {
            let head: Vec<String> = r.record.table1_columns.iter().map(|c| format!("column {c}")).collect();
            let _ = writeln!(m, "| strategy | {} | mean ± sd |", head.join(" | "));
            let _ = writeln!(m, "|---|{}---:|", "---:|".repeat(head.len()));
        }
        let mut t1: Vec<(Strategy, Vec<f64>)> = Vec::new();
        for (r, f) in self.results().iter().zip([&self.figures.st, &self.figures.so].into_iter().flatten()) {
            let cells: Vec<String> = f.table1.iter().map(|x| format!("{:.0} %", 100.0 * x)).collect();
            let _ = writeln!(
                m,
                "| {} | {} | {:.0} ± {:.0} % |",
                r.strategy.name(),
                cells.join(" | "),
                100.0 * mean(&f.table1),
                100.0 * sd(&f.table1)
            );
            t1.push((r.strategy, f.table1.clone()));
            let person: Vec<String> = f.table1_person.iter().map(|x| format!("{:.0} %", 100.0 * x)).collect();
            let _ = writeln!(
                m,
                "| {} (person) | {} | {:.0} ± {:.0} % |",
                r.strategy.name(),
                person.join(" | "),
                100.0 * mean(&f.table1_person),
                100.0 * sd(&f.table1_person)
            );
        }
        if let [(_, a), (_, b)] = &t1[..] {
            let p = paired_t(a, b);
            let _ = writeln!(
                m,
                "\nPaired t-test over the six locations, ST against SO: {} (the locations of one run, not independent runs).",
                p.map_or("–".into(), |p| format!("p = {p:.3}"))
            );
        }
        let _ = writeln!(m, "\n## Runs\n");
        let _ = writeln!(
            m,
            "| strategy | tours | sweeps | goals blocked | goals failed | goals dropped | driven (m) | cells observed | cells seen in both states | periodic cells | map (MB) | bytes per observed cell | scenes voxelized |"
        );
        let _ = writeln!(m, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for r in self.results() {
            let s = &r.summary;
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} | {:.0} | {} | {} | {} | {:.1} | {:.1} | {} |",
                r.strategy.name(),
                s.tours,
                s.sweeps,
                s.blocked,
                s.failed_goals,
                s.dropped_goals,
                s.driven_m,
                s.cells_observed,
                s.mixed_cells,
                s.periodic_cells,
                s.map_bytes as f64 / 1e6,
                s.map_bytes as f64 / s.cells_observed.max(1) as f64,
                s.scenes_voxelized
            );
        }
        if !plots.is_empty() {
            let _ = writeln!(m, "\n## Plots\n");
            for (file, caption) in plots {
                let _ = writeln!(m, "![{caption}]({file})\n");
            }
        }
        let _ = writeln!(m, "The CSV behind every plot is beside this report; wall-clock times are in `timings.json`.");
        m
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

/// One variant of a set of runs (the headline or an ablation): its name, conditions and the
/// figures of each seed.
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq)]
pub struct Variant {
    pub name: String,
    pub description: String,
    pub seeds: Vec<SeedFigures>,
}

/// `summary.json` of a set of seeds.
#[derive(Clone, Debug, Serialize)]
pub struct AggregateJson {
    pub seeds: Vec<u64>,
    pub conditions: Conditions,
    pub claims: Vec<Claim>,
    pub ablations: Vec<AblationJson>,
    /// The lifelong claims (runs of two weeks or more; empty otherwise).
    pub lifelong: Vec<Claim>,
    /// Per seed, the figures the claims are made of.
    pub figures: Vec<SeedFigures>,
}

#[derive(Clone, Debug, Serialize)]
pub struct AblationJson {
    pub name: String,
    pub description: String,
    pub claims: Vec<Claim>,
}

/// The report of a set of seeds (the headline), with its ablations.
pub struct Aggregate<'a> {
    pub headline: &'a Variant,
    pub conditions: Conditions,
    pub ablations: &'a [Variant],
}

impl Aggregate<'_> {
    pub fn claims(&self) -> Vec<Claim> {
        claims(&self.headline.seeds)
    }

    fn ablation_claims(&self) -> Vec<(String, Vec<Claim>)> {
        self.ablations.iter().map(|v| (v.name.clone(), claims(&v.seeds))).collect()
    }

    pub fn json(&self) -> AggregateJson {
        AggregateJson {
            seeds: self.headline.seeds.iter().map(|s| s.seed).collect(),
            conditions: self.conditions.clone(),
            claims: self.claims(),
            ablations: self
                .ablations
                .iter()
                .map(|v| AblationJson {
                    name: v.name.clone(),
                    description: v.description.clone(),
                    claims: claims(&v.seeds),
                })
                .collect(),
            lifelong: lifelong(&self.headline.seeds),
            figures: self.headline.seeds.clone(),
        }
    }

    /// Per day and strategy, a per-seed figure's interval over seeds.
    fn day_interval(
        v: &Variant,
        d: usize,
        s: Strategy,
        f: fn(&StrategyFigures) -> &Vec<f64>,
    ) -> Option<super::aggregate::Interval> {
        let vals: Vec<f64> = v
            .seeds
            .iter()
            .filter_map(|x| if s == Strategy::St { x.st.as_ref() } else { x.so.as_ref() })
            .filter_map(|f_| f(f_).get(d).copied())
            .filter(|x| x.is_finite())
            .collect();
        (!vals.is_empty()).then(|| interval(&vals))
    }

    #[expect(
        clippy::too_many_lines,
        reason = "the report's sections in reading order, each a few lines of computed text"
    )]
    pub fn markdown(&self, title: &str, plots: &[(&str, &str)]) -> String {
        let mut m = String::new();
        let h = self.headline;
        let seeds: Vec<u64> = h.seeds.iter().map(|s| s.seed).collect();
        let _ = writeln!(m, "# {title}\n");
        let _ = writeln!(m, "Conditions: {}. Seeds: {:?} ({} runs).\n", self.conditions.line(), seeds, seeds.len());
        let _ = writeln!(m, "## Claims\n");
        let _ = writeln!(
            m,
            "Each claim over the seeds (independent runs): the mean and its 95 % confidence interval (Student's t), a paired test of ST against SO per seed, and the verdict: `reproduced` when the test finds the paper's direction at the 5 % level (for day 2, when it finds no difference), `not reproduced` otherwise, `not comparable` when the runs cannot measure it.\n"
        );
        let ab = self.ablation_claims();
        let _ = writeln!(m, "{}", claims_table(&self.claims(), &ab));
        if !self.ablations.is_empty() {
            let _ = writeln!(m, "## Ablations\n");
            let _ = writeln!(
                m,
                "The same seeds under one change each; each cell: ours (mean [95 % CI]) and the verdict.\n"
            );
            let _ = writeln!(
                m,
                "| variant | what changes | {} |",
                super::aggregate::CLAIM_IDS.map(|c| format!("`{c}`")).join(" | ")
            );
            let _ = writeln!(m, "|---|---|{}", "---|".repeat(super::aggregate::CLAIM_IDS.len()));
            let row = |name: &str, desc: &str, cs: &[Claim]| -> String {
                let cells: Vec<String> = cs
                    .iter()
                    .map(|c| match c.ours_text() {
                        Some(o) => format!("{o} ({})", c.verdict),
                        None => format!("– ({})", c.verdict),
                    })
                    .collect();
                format!("| {name} | {desc} | {} |", cells.join(" | "))
            };
            let _ = writeln!(m, "{}", row(&h.name, &h.description, &self.claims()));
            for (v, (_, cs)) in self.ablations.iter().zip(&ab) {
                let _ = writeln!(m, "{}", row(&v.name, &v.description, cs));
            }
            let _ = writeln!(m);
        }
        let _ = writeln!(m, "## Model error per day (Fig. 6), over seeds\n");
        let _ = writeln!(m, "On the cells both maps observed, against the visible truth; mean [95 % CI] over seeds.\n");
        let _ = writeln!(m, "| day | ST | SO | ST dynamic cells | SO dynamic cells | ST static cells | SO static cells | changes per tour ST | SO | confirmed flips per tour ST | SO |");
        let _ = writeln!(m, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        let days = h.seeds.iter().map(|s| s.days).min().unwrap_or(0) as usize;
        let show = |i: Option<super::aggregate::Interval>, scale: f64, d: usize| {
            i.map_or("–".to_string(), |i| interval_text(&i, scale, d))
        };
        for d in 0..days {
            let g = |s, f| Self::day_interval(h, d, s, f);
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                d + 1,
                show(g(Strategy::St, |f| &f.error), 100.0, 2),
                show(g(Strategy::So, |f| &f.error), 100.0, 2),
                show(g(Strategy::St, |f| &f.error_dynamic), 100.0, 1),
                show(g(Strategy::So, |f| &f.error_dynamic), 100.0, 1),
                show(g(Strategy::St, |f| &f.error_static), 100.0, 2),
                show(g(Strategy::So, |f| &f.error_static), 100.0, 2),
                show(g(Strategy::St, |f| &f.changes), 1.0, 0),
                show(g(Strategy::So, |f| &f.changes), 1.0, 0),
                show(g(Strategy::St, |f| &f.confirmed), 1.0, 1),
                show(g(Strategy::So, |f| &f.confirmed), 1.0, 1),
            );
        }
        let _ = writeln!(m, "\n## Where the exploration looks, over seeds\n");
        let _ = writeln!(
            m,
            "Per day, mean [95 % CI] over seeds: of the information ST's and SO's tour plans expect, the share from cells never observed, and of it the part along directions that return nothing; distinct goals of the day's plans; r of E_G per hour against the office's changes per hour (each seed's own report splits the census further).\n"
        );
        let _ = writeln!(m, "| day | ST never observed | SO never observed | ST no return | SO no return | ST distinct goals | SO distinct goals | ST r(E_G, changes) | SO r(E_G, changes) |");
        let _ = writeln!(m, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for d in 0..days {
            let f = |s: Strategy, k: usize| -> String {
                let vals: Vec<f64> = h
                    .seeds
                    .iter()
                    .filter_map(|x| if s == Strategy::St { x.st.as_ref() } else { x.so.as_ref() })
                    .map(|f_| {
                        let e = &f_.exploration;
                        match k {
                            0 => e.never_observed_share.get(d).copied().unwrap_or(f64::NAN),
                            1 => e.census.no_return.get(d).copied().unwrap_or(f64::NAN),
                            2 => e.distinct_goals.get(d).map_or(f64::NAN, |&n| n as f64),
                            _ => e.e_g_office_r.get(d).copied().unwrap_or(f64::NAN),
                        }
                    })
                    .filter(|v| v.is_finite())
                    .collect();
                let (scale, digits) = match k {
                    0 | 1 => (100.0, 1),
                    2 => (1.0, 1),
                    _ => (1.0, 2),
                };
                show((!vals.is_empty()).then(|| interval(&vals)), scale, digits)
            };
            let _ = writeln!(
                m,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                d + 1,
                f(Strategy::St, 0),
                f(Strategy::So, 0),
                f(Strategy::St, 1),
                f(Strategy::So, 1),
                f(Strategy::St, 2),
                f(Strategy::So, 2),
                f(Strategy::St, 3),
                f(Strategy::So, 3)
            );
        }
        let life = lifelong(&h.seeds);
        if !life.is_empty() {
            let _ = writeln!(m, "\n## The lifelong claim\n");
            let _ = writeln!(
                m,
                "Week after week, ST's mean model error on the dynamic cells (the mean of the week's days) against the week before, and ST against SO each week; paired over seeds.\n"
            );
            let _ = writeln!(m, "{}", claims_table(&life, &[]));
        }
        if !plots.is_empty() {
            let _ = writeln!(m, "\n## Plots\n");
            for (file, caption) in plots {
                let _ = writeln!(m, "![{caption}]({file})\n");
            }
        }
        let _ = writeln!(m, "Each seed's own report, logs and maps are in its folder (`seed-N/`).");
        m
    }

    /// Fig. 6 (model error per slot) or Fig. 3 (per day) as bands over seeds: (x in days, mean,
    /// low, high) per strategy.
    pub fn bands(
        &self,
        f: fn(&StrategyFigures) -> &Vec<f64>,
        scale: f64,
        x_of: fn(usize) -> f64,
    ) -> Vec<(Strategy, Vec<BandPoint>)> {
        let h = self.headline;
        [Strategy::St, Strategy::So]
            .into_iter()
            .filter_map(|s| {
                let per: Vec<&Vec<f64>> = h
                    .seeds
                    .iter()
                    .filter_map(|x| if s == Strategy::St { x.st.as_ref() } else { x.so.as_ref() })
                    .map(f)
                    .collect();
                let n = per.iter().map(|v| v.len()).min()?;
                let pts = (0..n)
                    .map(|k| {
                        let vals: Vec<f64> = per.iter().map(|v| v[k]).filter(|x| x.is_finite()).collect();
                        if vals.is_empty() {
                            return (x_of(k), f64::NAN, f64::NAN, f64::NAN);
                        }
                        let i = interval(&vals);
                        // One seed has no interval: the band is the line.
                        let (lo, hi) = if i.ci95[0].is_finite() { (i.ci95[0], i.ci95[1]) } else { (i.mean, i.mean) };
                        (x_of(k), i.mean * scale, lo * scale, hi * scale)
                    })
                    .collect();
                Some((s, pts))
            })
            .collect()
    }

    pub fn write(&self, dir: &Path, title: &str, plots: &[(&str, &str)]) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("report.md"), self.markdown(title, plots))?;
        let json = serde_json::to_string_pretty(&self.json()).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("summary.json"), json)
    }
}

/// A point of a band: x, mean, low, high.
pub type BandPoint = (f64, f64, f64, f64);

/// Whether every claim of a set was judged (not `not comparable`): for tests and summaries.
pub fn judged(claims: &[Claim]) -> usize {
    claims.iter().filter(|c| c.verdict != Verdict::NotComparable).count()
}

/// Days (from 0) spanned by `days` days from the epoch: helper for plots.
pub fn day_of(t: SimTime) -> f64 {
    t.ms() as f64 / DAY_MS as f64
}

#[cfg(test)]
mod tests;
