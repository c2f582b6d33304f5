//! `twin demo`: the 4D map on a simple room. Builds a 4D map from synthetic 360° sweeps of the
//! built-in scene taken at several times of day over several days, tells what the map predicts
//! for a few cells at several hours next to the scene's ground truth, scores the predicted (ST)
//! and last observed (SO) maps against the truth, and saves the map.

use anyhow::{Context, Result};
use serde::Deserialize;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use twin::demo::{demo_times, Room, DEMO_STOPS};
use twin::kernel::{SimTime, DAY_MS, HOUR_MS};
use twin::map::{store, CellState, FieldOfView, Map4D, MapConfig};

#[derive(Deserialize, Debug)]
#[serde(default, deny_unknown_fields)]
pub struct DemoConfig {
    pub map: MapConfig,
    /// The demo's sensor: the symmetric 360° × 90° band, carving to its range.
    pub sensor: FieldOfView,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig { map: MapConfig::default(), sensor: FieldOfView::band_90() }
    }
}

pub fn load_config(path: &Option<PathBuf>) -> Result<DemoConfig> {
    let Some(p) = path else { return Ok(DemoConfig::default()) };
    let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
    let cfg: DemoConfig = toml::from_str(&text).with_context(|| format!("{}: invalid config", p.display()))?;
    cfg.sensor.validate("sensor").with_context(|| format!("{}", p.display()))?;
    cfg.map.build().with_context(|| format!("{}", p.display()))?;
    Ok(cfg)
}

/// Cells worth watching in the built-in scene.
const PROBES: [(&str, [f64; 3]); 5] = [
    ("person at desk 1 (08-17 on weekdays)", [3.75, 2.405, 1.0]),
    ("person at desk 4 (13-20 on weekdays)", [4.045, 7.1, 1.0]),
    ("door (closed 18-08)", [15.87, 5.9, 1.5]),
    ("top of desk 2 (always)", [7.8, 3.4, 0.72]),
    ("air in the middle of the room", [8.0, 6.0, 1.5]),
];

/// The demo: `days` of sweeps of `rays` rays into a map of `cfg`, saved into `out`; what it
/// prints.
pub fn run(cfg: &DemoConfig, days: i64, rays: usize, out: &Path) -> Result<String> {
    anyhow::ensure!(days >= 1, "--days must be at least 1");
    anyhow::ensure!(rays >= 1, "--rays must be at least 1");
    let mut text = String::new();
    let fov = cfg.sensor;
    let mut map = cfg.map.build()?;
    let g = *map.geometry();
    let scene = Room::builtin();
    let (pan, tilt) = fov.steps_for(rays);
    let dirs = fov.directions(pan, tilt);

    let times = demo_times(days);
    let mut sweeps = 0;
    let mut dropped = 0;
    for &t in &times {
        for s in DEMO_STOPS {
            let st = map.integrate(&scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs))?;
            sweeps += 1;
            dropped += st.dropped_nonfinite + st.missed;
        }
    }
    writeln!(
        text,
        "4D map {}×{}×{} cells at {} m, FreMEn order {} over {} candidate periods ({})",
        g.dims[0],
        g.dims[1],
        g.dims[2],
        g.resolution,
        map.order(),
        map.periods().len(),
        cfg.map.periods
    )?;
    writeln!(
        text,
        "{sweeps} sweeps of {} rays from {} stops, every 2 h for {} days: {} cells observed, {:.1} MB, {dropped} rays dropped",
        dirs.len(),
        DEMO_STOPS.len(),
        days,
        map.observed_cells(),
        map.memory_bytes() as f64 / 1e6
    )?;

    probes(&map, &scene, days, &mut text)?;
    errors(&map, &scene, days, &mut text)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let path = out.join("map.t4d");
    store::save(&map, &path)?;
    let back = store::load(&path)?;
    anyhow::ensure!(back.digest() == map.digest(), "{}: the reloaded map differs", path.display());
    writeln!(
        text,
        "\nsaved the map to {} ({:.1} MB), reloaded it: digest {:016x} matches",
        path.display(),
        std::fs::metadata(&path)?.len() as f64 / 1e6,
        map.digest()
    )?;
    Ok(text)
}

/// What the map predicts for a few cells, on the day after the last observation.
fn probes(map: &Map4D, scene: &Room, day: i64, text: &mut String) -> Result<()> {
    let g = *map.geometry();
    let day_name = day_name(day);
    let hours: Vec<i64> = (0..24).step_by(3).collect();
    let mut pred = vec![0.0f32; g.len()];
    let mut table = vec![vec![0.0f32; hours.len()]; PROBES.len()];
    for (j, &h) in hours.iter().enumerate() {
        map.predict(SimTime(day * DAY_MS + h * HOUR_MS + 30 * 60_000), &mut pred)?;
        for (i, (_, p)) in PROBES.iter().enumerate() {
            let c = g.cell_of(*p).context("probe outside the grid")?;
            table[i][j] = pred[g.index(c[0], c[1], c[2])];
        }
    }
    writeln!(text, "\npredicted occupancy on {day_name} (day {day}, not observed), at hh:30; * = occupied in truth")?;
    write!(text, "| cell |")?;
    for h in &hours {
        write!(text, " {h:02}h |")?;
    }
    writeln!(text, " model |")?;
    writeln!(text, "|---|{}---|", "---:|".repeat(hours.len()))?;
    for (i, (name, p)) in PROBES.iter().enumerate() {
        write!(text, "| {name} |")?;
        for (j, &h) in hours.iter().enumerate() {
            let truth = scene.occupied(*p, SimTime(day * DAY_MS + h * HOUR_MS + 30 * 60_000));
            write!(text, " {:.2}{} |", table[i][j], if truth { "*" } else { " " })?;
        }
        let c = g.cell_of(*p).context("probe outside the grid")?;
        let model = match map.cell_model(c) {
            None => "never observed".to_string(),
            Some(m) => {
                let comps: Vec<String> =
                    m.components.iter().map(|c| format!("{:.2}·cos({})", c.amplitude, c.period)).collect();
                format!("α0 = {:.2} {}", m.alpha0, comps.iter().map(|s| format!("+ {s}")).collect::<String>())
            }
        };
        writeln!(text, " {model} |")?;
    }

    Ok(())
}

/// The predicted (ST) and last observed (SO) maps against the truth, on the observed cells.
fn errors(map: &Map4D, scene: &Room, day: i64, text: &mut String) -> Result<()> {
    let g = *map.geometry();
    let day_name = day_name(day);
    let mut pred = vec![0.0f32; g.len()];
    writeln!(text, "\nerror against ground truth over the {} observed cells, on {day_name}:", map.observed_cells())?;
    let mut states = vec![CellState::Unknown; g.len()];
    map.states(&mut states)?;
    let observed: Vec<usize> = (0..g.len()).filter(|&i| states[i] != CellState::Unknown).collect();
    writeln!(text, "| time | ST (predicted) | SO (last observed) |")?;
    writeln!(text, "|---|---:|---:|")?;
    for h in [3, 10, 15, 21] {
        let t = SimTime(day * DAY_MS + h * HOUR_MS);
        map.predict(t, &mut pred)?;
        let (mut st, mut so) = (0usize, 0usize);
        for &i in &observed {
            let c = g.coords(i);
            let lo = [0, 1, 2].map(|k| g.origin[k] + c[k] as f64 * g.resolution);
            let truth = scene.cell_occupied(lo, lo.map(|v| v + g.resolution), t);
            st += usize::from((pred[i] > 0.5) != truth);
            so += usize::from((states[i] == CellState::Occupied) != truth);
        }
        let n = observed.len().max(1) as f64;
        writeln!(text, "| {h:02}:00 | {:.3} % | {:.3} % |", 100.0 * st as f64 / n, 100.0 * so as f64 / n)?;
    }

    Ok(())
}

fn day_name(day: i64) -> &'static str {
    ["Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday", "Sunday"][day.rem_euclid(7) as usize]
}
