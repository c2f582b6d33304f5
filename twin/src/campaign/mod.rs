//! Campaigns: a base configuration and axes (config keys, each with a list of values; seeds as a
//! range) expanded into a matrix of runs, each in a folder named by its values; whether a run in
//! its folder is complete (checked, not assumed from a file's presence); and the campaign's
//! aggregate, every cell of the matrix judged over its seeds by `experiment::aggregate` (the
//! aggregation `twin run --seeds` uses), written as `campaign.md` and `campaign.json` from one
//! value. The engines that run the matrix (a local pool, Slurm) are the command line's.
//!
//! ```toml
//! base = "recordings/small.toml"   # optional: a config file, relative to the campaign file
//! seeds = "1..2"                   # "A..B" (both included), N, or a list [1, 5, 9]
//! logs = "mcap"                    # each run's logs: "none", "mcap" (the default) or "all"
//!
//! [config]                         # optional: keys set on top of the base (any config key)
//! experiment.days = 1
//!
//! [axes]                           # any config key, with the list of its values
//! "planner.goals" = [3, 4]
//! ```
//!
//! Runs are numbered cell by cell (the axes in the order of their keys, the last one fastest),
//! seeds innermost; run `i` is in `<cell>/seed-<N>/`, where the cell's folder is `key=value`
//! for each axis, joined by `,` (`base` with no axis).
//!
//! (Over 600 lines: the plan file's parser with an error for each key, the folder checks of
//! complete runs and the aggregate share the plan's types; the engines are the command line's.)

pub mod ablations;

pub use ablations::{ablations, Variant};

use crate::experiment::aggregate::{claims, lifelong, Claim, SeedFigures};
use crate::experiment::Config;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The plan of a campaign, written into its folder: what `status`, `report` and `run-one` read.
pub const PLAN: &str = "plan.json";
/// The plan's format.
pub const PLAN_VERSION: u32 = 1;
/// The most runs a campaign may expand into.
pub const MAX_RUNS: usize = 100_000;

/// A campaign file or folder that cannot be used: the file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("{file}: {reason}")]
    File { file: String, reason: String },
    #[error("{file}: axis `{key}`: {reason}")]
    Axis { file: String, key: String, reason: String },
}

fn file_err(file: &str, reason: impl Into<String>) -> CampaignError {
    CampaignError::File { file: file.into(), reason: reason.into() }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCampaign {
    base: Option<PathBuf>,
    seeds: toml::Value,
    #[serde(default)]
    logs: Option<String>,
    #[serde(default)]
    config: toml::Table,
    #[serde(default)]
    axes: toml::Table,
}

/// One axis: a config key (dotted) and its values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    pub key: String,
    pub values: Vec<toml::Value>,
}

/// One run of the matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedRun {
    pub index: usize,
    /// Its folder in the campaign's, `<cell>/seed-<N>`.
    pub folder: String,
    pub cell: String,
    pub seed: u64,
    /// Each axis's value, in the axes' order.
    pub values: Vec<toml::Value>,
    /// The run's whole configuration (`config.toml` of its folder, as `twin run` writes it).
    pub config: String,
}

/// A campaign expanded: its axes, seeds, and runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub version: u32,
    /// The campaign file's name (without its folder) and its text.
    pub name: String,
    pub source: String,
    pub logs: String,
    pub axes: Vec<Axis>,
    pub seeds: Vec<u64>,
    pub runs: Vec<PlannedRun>,
}

/// `A..B` (both included, A <= B, at most `max_span` apart) or one number: the seeds of a
/// campaign's `seeds` text and of `twin run --seeds`. `None` for anything else.
pub fn seed_range(text: &str, max_span: u64) -> Option<Vec<u64>> {
    match text.split_once("..") {
        Some((a, b)) => {
            let (a, b): (u64, u64) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
            (a <= b && b - a < max_span).then(|| (a..=b).collect())
        }
        None => Some(vec![text.trim().parse().ok()?]),
    }
}

/// The seeds of a campaign: `"A..B"`, `N` or a list of numbers.
fn parse_seeds(v: &toml::Value, file: &str) -> Result<Vec<u64>, CampaignError> {
    let bad = |why: &str| file_err(file, format!("key `seeds`: {why}"));
    let one = |v: &toml::Value| v.as_integer().and_then(|i| u64::try_from(i).ok());
    let seeds: Vec<u64> = match v {
        toml::Value::String(s) => seed_range(s, MAX_RUNS as u64).ok_or_else(|| {
            bad(if s.contains("..") {
                "expected \"A..B\" (both included, A <= B)"
            } else {
                "expected \"A..B\", a number or a list of numbers"
            })
        })?,
        toml::Value::Array(a) => a
            .iter()
            .map(|x| one(x).ok_or_else(|| bad("a list of numbers (0 or more each)")))
            .collect::<Result<_, _>>()?,
        v => vec![one(v).ok_or_else(|| bad("expected \"A..B\", a number or a list of numbers"))?],
    };
    if seeds.is_empty() {
        return Err(bad("no seed"));
    }
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != seeds.len() {
        return Err(bad("a seed twice"));
    }
    Ok(seeds)
}

/// `value` at the dotted `key` of `table` (tables made on the way).
/// Why a dotted key cannot be set.
#[derive(Debug, thiserror::Error)]
enum KeyError {
    #[error("not a config key (expected e.g. `planner.goals`)")]
    NotAKey,
    #[error("`{0}` is a value, not a table")]
    NotATable(String),
}

fn set_key(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), KeyError> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(KeyError::NotAKey);
    }
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        let entry = t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry.as_table_mut().ok_or_else(|| KeyError::NotATable(p.to_string()))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// A value as it appears in a folder's name: numbers and booleans as TOML writes them, strings
/// as they are; any character but letters, digits and `._+-` becomes `_`.
pub fn folder_value(v: &toml::Value) -> String {
    let text = match v {
        toml::Value::String(s) => s.clone(),
        v => v.to_string(),
    };
    text.chars().map(|c| if c.is_ascii_alphanumeric() || "._+-".contains(c) { c } else { '_' }).collect()
}

impl Plan {
    /// Reads and expands a campaign file: each run's configuration is checked as `twin run`
    /// checks a config file, so an unknown key, an empty axis or a value of the wrong type is an
    /// error naming the campaign file (and the axis).
    pub fn load(path: &Path) -> Result<Plan, CampaignError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| file_err(&file, e.to_string()))?;
        let base_dir = path.parent().unwrap_or(Path::new("."));
        let name = path.file_name().map_or("campaign.toml".into(), |n| n.to_string_lossy().into_owned());
        Self::parse(&text, &file, &name, base_dir)
    }

    /// [`Plan::load`] of `text` (`file` names it; `base_dir` is where its `base` is looked for).
    #[expect(clippy::too_many_lines, reason = "the plan file's keys checked in order, each with its own error")]
    pub fn parse(text: &str, file: &str, name: &str, base_dir: &Path) -> Result<Plan, CampaignError> {
        let raw: RawCampaign = toml::from_str(text).map_err(|e| file_err(file, toml_line(&e, text)))?;
        let seeds = parse_seeds(&raw.seeds, file)?;
        let logs = raw.logs.unwrap_or_else(|| "mcap".into());
        if !["none", "mcap", "all"].contains(&logs.as_str()) {
            return Err(file_err(file, format!("key `logs`: `{logs}`: expected \"none\", \"mcap\" or \"all\"")));
        }
        // The base: its file's keys, then the campaign's [config] on top.
        let mut base = match &raw.base {
            Some(b) => {
                let p = base_dir.join(b);
                let t = std::fs::read_to_string(&p)
                    .map_err(|e| file_err(file, format!("key `base`: {}: {e}", p.display())))?;
                let table: toml::Table = toml::from_str(&t)
                    .map_err(|e| file_err(file, format!("key `base`: {}: {}", p.display(), toml_line(&e, &t))))?;
                Config::parse(&t, &p.display().to_string()).map_err(|e| {
                    file_err(
                        file,
                        format!(
                            "key `base`: {}: {}",
                            p.display(),
                            strip_file(&e.to_string(), &p.display().to_string())
                        ),
                    )
                })?;
                table
            }
            None => toml::Table::new(),
        };
        crate::experiment::config::merge(&mut base, raw.config);
        let base_text = toml::to_string(&base).map_err(|e| file_err(file, e.to_string()))?;
        Config::parse(&base_text, file)
            .map_err(|e| file_err(file, format!("table `config`: {}", strip_file(&e.to_string(), file))))?;
        // The axes, in the order of their keys.
        let mut axes = Vec::new();
        for (key, v) in &raw.axes {
            let bad = |reason: String| CampaignError::Axis { file: file.into(), key: key.clone(), reason };
            if key == "experiment.seed" {
                return Err(bad("the seeds are the key `seeds`".into()));
            }
            let values = match v {
                toml::Value::Array(a) => a.clone(),
                _ => return Err(bad("expected a list of values".into())),
            };
            if values.is_empty() {
                return Err(bad("an empty list: an axis needs at least one value".into()));
            }
            let mut names: Vec<String> = values.iter().map(folder_value).collect();
            names.sort();
            names.dedup();
            if names.len() != values.len() {
                return Err(bad("two values with the same folder name".into()));
            }
            axes.push(Axis { key: key.clone(), values });
        }
        let cells: usize = axes.iter().map(|a| a.values.len()).product();
        if cells.saturating_mul(seeds.len()) > MAX_RUNS {
            return Err(file_err(file, format!("{} runs: more than {MAX_RUNS}", cells.saturating_mul(seeds.len()))));
        }
        let mut runs = Vec::new();
        for c in 0..cells {
            // The cell's values: the last axis fastest.
            let mut rest = c;
            let mut pick = vec![0; axes.len()];
            for (k, a) in axes.iter().enumerate().rev() {
                pick[k] = rest % a.values.len();
                rest /= a.values.len();
            }
            let values: Vec<toml::Value> = axes.iter().zip(&pick).map(|(a, &i)| a.values[i].clone()).collect();
            let cell = if axes.is_empty() {
                "base".to_string()
            } else {
                axes.iter()
                    .zip(&values)
                    .map(|(a, v)| format!("{}={}", a.key, folder_value(v)))
                    .collect::<Vec<_>>()
                    .join(",")
            };
            let mut table = base.clone();
            for (a, v) in axes.iter().zip(&values) {
                set_key(&mut table, &a.key, v.clone()).map_err(|reason| CampaignError::Axis {
                    file: file.into(),
                    key: a.key.clone(),
                    reason: reason.to_string(),
                })?;
            }
            for &seed in &seeds {
                let mut t = table.clone();
                set_key(&mut t, "experiment.seed", toml::Value::Integer(seed as i64))
                    .map_err(|reason| file_err(file, reason.to_string()))?;
                let text = toml::to_string(&t).map_err(|e| file_err(file, e.to_string()))?;
                let cfg = Config::parse(&text, file).map_err(|e| match axes.first() {
                    Some(_) => CampaignError::Axis {
                        file: file.into(),
                        key: axes.iter().map(|a| a.key.clone()).collect::<Vec<_>>().join(", "),
                        reason: format!("the cell `{cell}`: {}", strip_file(&e.to_string(), file)),
                    },
                    None => file_err(file, strip_file(&e.to_string(), file)),
                })?;
                runs.push(PlannedRun {
                    index: runs.len(),
                    folder: format!("{cell}/seed-{seed}"),
                    cell: cell.clone(),
                    seed,
                    values: values.clone(),
                    config: config_text(&cfg),
                });
            }
        }
        Ok(Plan { version: PLAN_VERSION, name: name.into(), source: text.into(), logs, axes, seeds, runs })
    }

    /// Reads the plan a campaign wrote into `dir`.
    pub fn read(dir: &Path) -> Result<Plan, CampaignError> {
        let p = dir.join(PLAN);
        let file = p.display().to_string();
        let text = std::fs::read_to_string(&p)
            .map_err(|e| file_err(&file, format!("{e} (not a campaign folder: `twin campaign FILE` writes it)")))?;
        let plan: Plan = serde_json::from_str(&text).map_err(|e| file_err(&file, e.to_string()))?;
        if plan.version != PLAN_VERSION {
            return Err(file_err(&file, format!("plan version {}, this program reads {PLAN_VERSION}", plan.version)));
        }
        Ok(plan)
    }

    /// Writes the plan into `dir`; a plan already there must be this one (a folder holds one
    /// campaign: nothing of another is overwritten).
    pub fn write(&self, dir: &Path) -> Result<(), CampaignError> {
        let p = dir.join(PLAN);
        let file = p.display().to_string();
        std::fs::create_dir_all(dir).map_err(|e| file_err(&dir.display().to_string(), e.to_string()))?;
        if p.exists() {
            let old = Plan::read(dir)?;
            if old.runs != self.runs || old.logs != self.logs {
                return Err(file_err(
                    &file,
                    "holds another campaign's plan (other runs or logs): give another --out, or remove the folder",
                ));
            }
            if old == *self {
                return Ok(());
            }
        }
        let text = serde_json::to_string_pretty(self).map_err(|e| file_err(&file, e.to_string()))? + "\n";
        write_atomic(&p, text.as_bytes()).map_err(|e| file_err(&file, e.to_string()))
    }

    /// Run `index`, or an error naming the plan.
    pub fn run(&self, index: usize) -> Result<&PlannedRun, CampaignError> {
        self.runs.get(index).ok_or_else(|| {
            file_err(
                &self.name,
                format!(
                    "run {index}: the campaign has {} runs (0 to {})",
                    self.runs.len(),
                    self.runs.len().saturating_sub(1)
                ),
            )
        })
    }
}

/// A config error of a generated run's text on one line: its message, without the text's file
/// name, line and snippet (they are those of the generated text, not of the campaign file).
fn strip_file(e: &str, file: &str) -> String {
    let e = e.strip_prefix(&format!("{file}: ")).unwrap_or(e);
    if e.contains('\n') {
        e.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or(e).trim().to_string()
    } else {
        e.to_string()
    }
}

/// A TOML error of the campaign file itself on one line: where, and what.
fn toml_line(e: &toml::de::Error, text: &str) -> String {
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("line {line}, column {column}: {}", e.message().trim())
        }
        None => e.message().trim().to_string(),
    }
}

/// The text of a run's `config.toml`: every key of its configuration.
pub fn config_text(cfg: &Config) -> String {
    toml::to_string(cfg).expect("a config serializes")
}

pub use crate::host::write_atomic;

/// Where a run of a campaign stands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunState {
    /// Its folder holds everything `twin run` writes, each file checked.
    Complete,
    /// No folder yet.
    Missing,
    /// A folder, but not a finished run: why.
    Incomplete(String),
}

/// Checks the folder of `run`: its `config.toml` is the plan's, its `summary.json` holds its
/// seed's figures, its `timings.json` (written last) is there; with logs, `run.mcap` reads to
/// its footer with every CRC right and carries the run's header, each robot's events and map
/// read back, and with `all` the Rerun recording is there.
pub fn check_run(dir: &Path, run: &PlannedRun, logs: &str) -> RunState {
    let d = dir.join(&run.folder);
    if !d.exists() {
        return RunState::Missing;
    }
    match check_files(&d, run, logs) {
        Ok(()) => RunState::Complete,
        Err(why) => RunState::Incomplete(why.to_string()),
    }
}

/// Why a run's folder is not a complete run of its plan: the file and the problem, for a person.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Incomplete(String);

fn check_files(d: &Path, run: &PlannedRun, logs: &str) -> Result<(), Incomplete> {
    let read = |f: &str| std::fs::read(d.join(f)).map_err(|e| Incomplete(format!("{f}: {e}")));
    if read("config.toml")? != run.config.as_bytes() {
        return Err(Incomplete("config.toml is not the plan's configuration of this run".into()));
    }
    let timings: serde_json::Value =
        serde_json::from_slice(&read("timings.json")?).map_err(|e| Incomplete(format!("timings.json: {e}")))?;
    if !timings.is_object() {
        return Err(Incomplete("timings.json: not an object".into()));
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&read("summary.json")?).map_err(|e| Incomplete(format!("summary.json: {e}")))?;
    let figures: SeedFigures = serde_json::from_value(summary["figures"].clone())
        .map_err(|e| Incomplete(format!("summary.json: key `figures`: {e}")))?;
    if figures.seed != run.seed {
        return Err(Incomplete(format!("summary.json: the figures of seed {}, not {}", figures.seed, run.seed)));
    }
    read("report.md")?;
    if logs == "none" {
        return Ok(());
    }
    let mcap = d.join("run.mcap");
    let log = events::mcap_log::read_log(&mcap).map_err(|e| Incomplete(e.to_string()))?;
    let cfg = Config::parse(&run.config, "config.toml").map_err(|e| Incomplete(e.to_string()))?;
    let header = crate::replay::RecordingHeader::of(&cfg).to_metadata();
    if log.metadata.get(crate::replay::HEADER) != Some(&header) {
        return Err(Incomplete("run.mcap: its header is not this run's configuration".into()));
    }
    let strategies = ["st", "so"];
    for s in strategies {
        let f = format!("events_{s}.json");
        let _: Vec<events::Event> = serde_json::from_slice(&read(&f)?).map_err(|e| Incomplete(format!("{f}: {e}")))?;
        crate::map::store::load(&d.join(format!("map_{s}.t4d"))).map_err(|e| Incomplete(e.to_string()))?;
    }
    if logs == "all" && std::fs::metadata(d.join("run.rrd")).map(|m| m.len()).unwrap_or(0) == 0 {
        return Err(Incomplete("run.rrd: missing or empty".into()));
    }
    Ok(())
}

/// One cell of the matrix, judged over its seeds.
#[derive(Clone, Debug, Serialize)]
pub struct CellReport {
    pub cell: String,
    /// Each axis's value.
    pub values: BTreeMap<String, toml::Value>,
    /// The seeds whose runs are complete, and those that are not (left out of the claims).
    pub seeds: Vec<u64>,
    pub missing: Vec<u64>,
    pub claims: Vec<Claim>,
}

/// `campaign.json`: every cell, and the plan's axes and seeds.
#[derive(Clone, Debug, Serialize)]
pub struct CampaignReport {
    pub name: String,
    pub axes: Vec<Axis>,
    pub seeds: Vec<u64>,
    pub runs: usize,
    pub complete: usize,
    pub cells: Vec<CellReport>,
}

impl CampaignReport {
    /// Every cell's complete runs, their figures judged over the seeds (`aggregate::claims`).
    pub fn of(dir: &Path, plan: &Plan) -> Result<CampaignReport, CampaignError> {
        let mut cells: Vec<CellReport> = Vec::new();
        let mut complete = 0;
        let mut figures: BTreeMap<String, Vec<SeedFigures>> = BTreeMap::new();
        for run in &plan.runs {
            if cells.last().is_none_or(|c| c.cell != run.cell) {
                cells.push(CellReport {
                    cell: run.cell.clone(),
                    values: plan.axes.iter().zip(&run.values).map(|(a, v)| (a.key.clone(), v.clone())).collect(),
                    seeds: Vec::new(),
                    missing: Vec::new(),
                    claims: Vec::new(),
                });
            }
            let c = cells.last_mut().expect("pushed");
            if check_run(dir, run, &plan.logs) == RunState::Complete {
                let p = dir.join(&run.folder).join("summary.json");
                let file = p.display().to_string();
                let text = std::fs::read_to_string(&p).map_err(|e| file_err(&file, e.to_string()))?;
                let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| file_err(&file, e.to_string()))?;
                let f: SeedFigures =
                    serde_json::from_value(v["figures"].clone()).map_err(|e| file_err(&file, e.to_string()))?;
                figures.entry(run.cell.clone()).or_default().push(f);
                c.seeds.push(run.seed);
                complete += 1;
            } else {
                c.missing.push(run.seed);
            }
        }
        for c in &mut cells {
            if let Some(f) = figures.get(&c.cell) {
                c.claims = claims(f);
                c.claims.extend(lifelong(f));
            }
        }
        Ok(CampaignReport {
            name: plan.name.clone(),
            axes: plan.axes.clone(),
            seeds: plan.seeds.clone(),
            runs: plan.runs.len(),
            complete,
            cells,
        })
    }

    /// `campaign.md`: per claim, a row per cell.
    pub fn markdown(&self) -> String {
        let mut m = format!("# Campaign `{}`\n\n", self.name);
        let axes: Vec<String> = self
            .axes
            .iter()
            .map(|a| {
                format!(
                    "`{}` ∈ {{{}}}",
                    a.key,
                    a.values.iter().map(std::string::ToString::to_string).collect::<Vec<_>>().join(", ")
                )
            })
            .collect();
        m += &format!(
            "{} runs ({} complete): {} cell{} × {} seed{} ({}). Axes: {}.\n\n",
            self.runs,
            self.complete,
            self.cells.len(),
            if self.cells.len() == 1 { "" } else { "s" },
            self.seeds.len(),
            if self.seeds.len() == 1 { "" } else { "s" },
            seed_text(&self.seeds),
            if axes.is_empty() { "none".to_string() } else { axes.join(", ") }
        );
        m += "Each cell's claims are judged over its complete seeds as `twin run --seeds` judges them \
              (mean and Student's 95 % interval over seeds, the paired t-test of ST against SO).\n\n";
        let ids: Vec<(String, String, String)> = self
            .cells
            .iter()
            .flat_map(|c| c.claims.iter())
            .map(|c| (c.id.clone(), c.paper.clone(), c.quantity.clone()))
            .fold(Vec::new(), |mut v, x| {
                if !v.iter().any(|y: &(String, String, String)| y.0 == x.0) {
                    v.push(x);
                }
                v
            });
        for (id, paper, quantity) in ids {
            m += &format!("## `{id}`: {paper}\n\n{quantity}\n\n| cell | seeds with a value | ours | p | verdict | why |\n|---|---:|---|---:|---|---|\n");
            for c in &self.cells {
                let Some(cl) = c.claims.iter().find(|x| x.id == id) else {
                    m += &format!("| `{}` | 0 | – | – | – | no complete run |\n", c.cell);
                    continue;
                };
                let p = cl.p_value.map_or("–".into(), |p| if p < 0.001 { "< 0.001".into() } else { format!("{p:.3}") });
                m += &format!(
                    "| `{}` | {} | {} | {} | {} | {} |\n",
                    c.cell,
                    cl.seeds,
                    cl.ours_text().unwrap_or("–".into()),
                    p,
                    cl.verdict.text(),
                    cl.reason
                );
            }
            m += "\n";
        }
        let missing: Vec<String> = self
            .cells
            .iter()
            .filter(|c| !c.missing.is_empty())
            .map(|c| format!("`{}` (seeds {})", c.cell, seed_text(&c.missing)))
            .collect();
        if !missing.is_empty() {
            m += &format!("Runs not complete, left out: {}.\n", missing.join(", "));
        }
        m
    }

    /// Writes `campaign.md` and `campaign.json` into `dir`.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let json = serde_json::to_string_pretty(self).map_err(std::io::Error::other)? + "\n";
        write_atomic(&dir.join("campaign.json"), json.as_bytes())?;
        write_atomic(&dir.join("campaign.md"), self.markdown().as_bytes())
    }
}

fn seed_text(s: &[u64]) -> String {
    let contiguous = s.windows(2).all(|w| w[1] == w[0] + 1);
    match (s.first(), s.last()) {
        (Some(a), Some(b)) if contiguous && s.len() > 2 => format!("{a} to {b}"),
        _ => s.iter().map(std::string::ToString::to_string).collect::<Vec<_>>().join(", "),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan, CampaignError> {
        Plan::parse(text, "c.toml", "c.toml", Path::new("."))
    }

    #[test]
    fn axes_expand_into_named_runs() {
        let p = plan("seeds = \"1..2\"\n[config]\nexperiment.days = 1\n[axes]\n\"planner.goals\" = [3, 4]\n\"map.order\" = [0, 2]\n")
            .unwrap();
        assert_eq!(p.runs.len(), 8);
        let folders: Vec<&str> = p.runs.iter().map(|r| r.folder.as_str()).collect();
        assert_eq!(
            folders[..3],
            [
                "map.order=0,planner.goals=3/seed-1",
                "map.order=0,planner.goals=3/seed-2",
                "map.order=0,planner.goals=4/seed-1"
            ]
        );
        assert_eq!(folders[7], "map.order=2,planner.goals=4/seed-2");
        let cfg = Config::parse(&p.runs[7].config, "x").unwrap();
        assert_eq!((cfg.map.order, cfg.planner.goals, cfg.experiment.seed, cfg.experiment.days), (2, 4, 2, 1));
        // The same file, the same plan.
        assert_eq!(p, plan(&p.source).unwrap());
        let none = plan("seeds = [5, 9]\n").unwrap();
        assert_eq!(none.runs.iter().map(|r| r.folder.as_str()).collect::<Vec<_>>(), ["base/seed-5", "base/seed-9"]);
    }

    #[test]
    fn bad_campaigns_are_one_clear_error() {
        for (text, want) in [
            ("seeds = 1\ncolour = 2\n", "c.toml: line 2, column 1: unknown field `colour`"),
            ("seeds = 1\n[axes]\n\"planner.goals\" = []\n", "c.toml: axis `planner.goals`: an empty list"),
            (
                "seeds = 1\n[axes]\n\"planner.goals\" = [\"many\"]\n",
                "c.toml: axis `planner.goals`: the cell `planner.goals=many`: ",
            ),
            ("seeds = 1\n[axes]\n\"planner.colour\" = [1]\n", "unknown field `colour`"),
            ("seeds = 1\n[axes]\n\"robot.dock_s\" = [-1.0]\n", "config key `robot.dock_s`"),
            ("seeds = \"3..1\"\n", "c.toml: key `seeds`"),
            ("seeds = 1\nlogs = \"some\"\n", "c.toml: key `logs`"),
            ("seeds = 1\n[axes]\n\"planner.goals\" = 3\n", "expected a list"),
        ] {
            let e = plan(text).unwrap_err().to_string();
            assert!(e.starts_with("c.toml") && e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_folder_name_says_the_value() {
        assert_eq!(folder_value(&toml::Value::Float(0.5)), "0.5");
        assert_eq!(folder_value(&toml::Value::String("day+week".into())), "day+week");
        assert_eq!(folder_value(&toml::Value::String("a/b c".into())), "a_b_c");
        assert_eq!(folder_value(&toml::Value::Boolean(true)), "true");
    }
}
