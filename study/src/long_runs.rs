//! `twin bench --long`: whole runs timed as a user runs them, each a child process (`twin run
//! --logs none`, seed 1): the real week's 5 days, then N days of generated life for each N asked
//! (a year: 365). For each: the wall time, the peak resident memory, the seconds per simulated
//! day, the resident memory, both maps' heap and the seconds per day along the run (from its
//! `timings.json`), and the size of its checkpoint along the run (polled). With `--before
//! OLD_TWIN` the 5-day run is made by that earlier build too, beside this one, in the same bench
//! run. Draws `along.png`.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// One long run's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LongRun {
    pub label: String,
    pub days: i64,
    pub wall_s: f64,
    pub peak_rss_mb: f64,
    pub s_per_day: f64,
    /// Along the run: (simulated days done, wall s, resident MB) at the end of each day.
    pub along: Vec<(f64, f64, f64)>,
    /// At each midnight both robots reached (and at the run's end): (day, both maps' heap MB).
    pub maps: Vec<(f64, f64)>,
    /// The checkpoint's largest size (MB), and its size at the last poll before the run ended.
    pub checkpoint_max_mb: f64,
    pub checkpoint_last_mb: f64,
}

impl LongRun {
    /// The resident memory at the end of day `d` (none if the run was shorter).
    pub fn rss_at(&self, d: f64) -> Option<f64> {
        self.along.iter().find(|a| (a.0 - d).abs() < 0.5).map(|a| a.2)
    }

    /// Both robots' maps' heap MB at the midnight ending day `d` (none if the run was shorter).
    pub fn maps_at(&self, d: f64) -> Option<f64> {
        self.maps.iter().find(|a| (a.0 - d).abs() < 0.5).map(|a| a.1)
    }

    /// Seconds per simulated day over the day ending at `d`.
    pub fn s_per_day_at(&self, d: f64) -> Option<f64> {
        let i = self.along.iter().position(|a| (a.0 - d).abs() < 0.5)?;
        let before = if i == 0 { 0.0 } else { self.along[i - 1].1 };
        Some(self.along[i].1 - before)
    }
}

/// Runs `exe run` with `args` into `dir/label`, polling its checkpoint.
fn one(exe: &Path, label: &str, days: i64, args: &[String], dir: &Path) -> Result<LongRun> {
    let out = dir.join(label);
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("{}: cannot remove", out.display()))?;
    }
    let log = dir.join(format!("{label}.log"));
    let f = std::fs::File::create(&log).with_context(|| format!("{}: cannot create", log.display()))?;
    let mut cmd = std::process::Command::new(exe);
    cmd.arg("run").args(args).arg("--logs").arg("none").arg("--out").arg(&out);
    cmd.stdout(f.try_clone()?).stderr(f);
    eprintln!("bench --long: {label}: {} {}", exe.display(), args.join(" "));
    let start = Instant::now();
    let mut child = cmd.spawn().with_context(|| format!("{}: cannot start", exe.display()))?;
    let ckpt = out.join(twin::experiment::checkpoint::CHECKPOINT);
    let (mut max, mut last) = (0u64, 0u64);
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if let Ok(m) = std::fs::metadata(&ckpt) {
            last = m.len();
            max = max.max(last);
        }
        std::thread::sleep(Duration::from_millis(500));
    };
    if !status.success() {
        bail!("{label}: {} exited with {status} (its output: {})", exe.display(), log.display());
    }
    let t = out.join("timings.json");
    let timings: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&t).with_context(|| format!("{}: cannot read", t.display()))?)?;
    let wall_s = timings["wall_s"].as_f64().unwrap_or_else(|| start.elapsed().as_secs_f64());
    let along = timings["along"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|d| {
                    let f = |k: &str| d[k].as_f64().unwrap_or(f64::NAN);
                    (f("days"), f("wall_s"), f("rss_mb"))
                })
                .collect()
        })
        .unwrap_or_default();
    let maps = timings["maps_along"]
        .as_array()
        .map(|a| {
            a.iter().map(|d| (d["days"].as_f64().unwrap_or(f64::NAN), d["mb"].as_f64().unwrap_or(f64::NAN))).collect()
        })
        .unwrap_or_default();
    Ok(LongRun {
        label: label.to_string(),
        days,
        wall_s,
        peak_rss_mb: timings["peak_rss_mb"].as_f64().unwrap_or(f64::NAN),
        s_per_day: wall_s / days.max(1) as f64,
        along,
        maps,
        checkpoint_max_mb: max as f64 / 1e6,
        checkpoint_last_mb: last as f64 / 1e6,
    })
}

/// The long runs: the real week's 5 days (by `before` too, when given), then each of `days` of
/// generated life, into `dir`.
pub fn run(before: Option<&Path>, days: &[i64], dir: &Path) -> Result<Vec<LongRun>> {
    let exe: PathBuf = std::env::current_exe().context("this program's path")?;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let week: Vec<String> = ["--seed", "1"].iter().map(|s| (*s).to_string()).collect();
    let mut out = Vec::new();
    if let Some(old) = before {
        out.push(one(old, "week-before", 5, &week, dir)?);
    }
    out.push(one(&exe, "week", 5, &week, dir)?);
    for &d in days {
        let args: Vec<String> = ["--seed", "1", "--days", &d.to_string(), "--activity", "generated"]
            .iter()
            .map(|s| (*s).to_string())
            .collect();
        out.push(one(&exe, &format!("generated-{d}"), d, &args, dir)?);
    }
    plot(&out, &dir.join("along.png"))?;
    Ok(out)
}

/// The table of the long runs.
pub fn table(runs: &[LongRun]) -> String {
    let mut s = String::new();
    s.push_str("| run | days | wall (s) | s / simulated day | peak resident (MB) | resident at day 30 / 90 / 180 / 365 (MB) | both maps' heap at day 30 / 90 / 180 / 365 (MB) | s / day at day 30 / 90 / 180 / 365 | checkpoint, largest (MB) |\n");
    s.push_str("|---|---:|---:|---:|---:|---|---|---|---:|\n");
    let at = |r: &LongRun, f: fn(&LongRun, f64) -> Option<f64>, digits: usize| {
        [30.0, 90.0, 180.0, 365.0]
            .iter()
            .map(|&d| f(r, d).map_or("–".to_string(), |v| format!("{v:.digits$}")))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    for r in runs {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.2} | {:.0} | {} | {} | {} | {:.1} |\n",
            r.label,
            r.days,
            r.wall_s,
            r.s_per_day,
            r.peak_rss_mb,
            at(r, LongRun::rss_at, 0),
            at(r, LongRun::maps_at, 1),
            at(r, LongRun::s_per_day_at, 2),
            r.checkpoint_max_mb
        ));
    }
    if let (Some(b), Some(n)) =
        (runs.iter().find(|r| r.label == "week-before"), runs.iter().find(|r| r.label == "week"))
    {
        s.push_str(&format!(
            "\nThe real week, this build against the earlier one: wall {:.2}×, peak resident memory {:.2}× (earlier / this).\n",
            b.wall_s / n.wall_s,
            b.peak_rss_mb / n.peak_rss_mb
        ));
    }
    s
}

fn plot(runs: &[LongRun], path: &Path) -> Result<()> {
    let colors = [
        viewers::RGBColor(31, 119, 180),
        viewers::RGBColor(214, 39, 40),
        viewers::RGBColor(44, 160, 44),
        viewers::RGBColor(148, 103, 189),
    ];
    // Each run's resident memory, and under it (a lighter line of its colour) its maps' heap.
    let lighter =
        |viewers::RGBColor(r, g, b): viewers::RGBColor| viewers::RGBColor(r / 2 + 128, g / 2 + 128, b / 2 + 128);
    let names: Vec<String> = runs.iter().map(|r| format!("{}: both maps' heap", r.label)).collect();
    let mut rss: Vec<viewers::Series> = runs
        .iter()
        .zip(colors.iter().cycle())
        .map(|(r, &color)| viewers::Series {
            name: &r.label,
            points: r.along.iter().map(|a| (a.0, a.2)).collect(),
            color,
        })
        .collect();
    for ((r, &color), name) in runs.iter().zip(colors.iter().cycle()).zip(&names) {
        if !r.maps.is_empty() {
            rss.push(viewers::Series { name, points: r.maps.clone(), color: lighter(color) });
        }
    }
    viewers::line_plot(path, "Resident memory along the run (and both maps' heap)", "simulated day", "MB", &rss)?;
    let per_day: Vec<viewers::Series> = runs
        .iter()
        .zip(colors.iter().cycle())
        .map(|(r, &color)| viewers::Series {
            name: &r.label,
            points: r.along.iter().filter_map(|a| r.s_per_day_at(a.0).map(|s| (a.0, s))).collect(),
            color,
        })
        .collect();
    let p2 = path.with_file_name("along_speed.png");
    viewers::line_plot(
        &p2,
        "Seconds per simulated day along the run",
        "simulated day",
        "wall seconds per day",
        &per_day,
    )?;
    Ok(())
}
