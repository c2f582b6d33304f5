//! `twin demo`: the 4D map on a simple room. Builds a 4D map from synthetic 360° sweeps of the built-in
//! scene taken at several times of day over several days, prints what the map predicts for a few
//! cells at several hours next to the scene's ground truth, scores the predicted (ST) and last
//! observed (SO) maps against the truth, and saves the map.

use anyhow::{Context, Result};
use clap::Args;
use serde::Deserialize;
use std::path::PathBuf;
use twin::demo::{demo_times, Room, DEMO_STOPS};
use twin::kernel::{SimTime, DAY_MS, HOUR_MS};
use twin::map::{store, CellState, FieldOfView, MapConfig};

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output directory (the saved map goes there).
    #[arg(long, default_value = "runs/demo")]
    pub out: PathBuf,
    /// Days of observations (from Monday).
    #[arg(long, default_value_t = 4)]
    pub days: i64,
    /// Rays per sweep.
    #[arg(long, default_value_t = 40_000)]
    pub rays: usize,
    /// A TOML file with `[map]` and `[sensor]` tables (every key optional).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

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

#[expect(clippy::too_many_lines, reason = "the demo's steps in order; to be moved into the study layer (issue 18)")]
pub fn run(a: &DemoArgs) -> Result<()> {
    anyhow::ensure!(a.days >= 1, "--days must be at least 1");
    anyhow::ensure!(a.rays >= 1, "--rays must be at least 1");
    let cfg = load_config(&a.config)?;
    let fov = cfg.sensor;
    let mut map = cfg.map.build()?;
    let g = *map.geometry();
    let scene = Room::builtin();
    let (pan, tilt) = fov.steps_for(a.rays);
    let dirs = fov.directions(pan, tilt);

    let times = demo_times(a.days);
    let mut sweeps = 0;
    let mut dropped = 0;
    for &t in &times {
        for s in DEMO_STOPS {
            let st = map.integrate(&scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs))?;
            sweeps += 1;
            dropped += st.dropped_nonfinite + st.missed;
        }
    }
    println!(
        "4D map {}×{}×{} cells at {} m, FreMEn order {} over {} candidate periods ({})",
        g.dims[0],
        g.dims[1],
        g.dims[2],
        g.resolution,
        map.order(),
        map.periods().len(),
        cfg.map.periods
    );
    println!(
        "{sweeps} sweeps of {} rays from {} stops, every 2 h for {} days: {} cells observed, {:.1} MB, {dropped} rays dropped",
        dirs.len(),
        DEMO_STOPS.len(),
        a.days,
        map.observed_cells(),
        map.memory_bytes() as f64 / 1e6
    );

    // What the map predicts for a few cells, on the day after the last observation.
    let day = a.days;
    let day_name = ["Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday", "Sunday"][(day % 7) as usize];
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
    println!("\npredicted occupancy on {day_name} (day {day}, not observed), at hh:30; * = occupied in truth");
    print!("| cell |");
    for h in &hours {
        print!(" {h:02}h |");
    }
    println!(" model |");
    println!("|---|{}---|", "---:|".repeat(hours.len()));
    for (i, (name, p)) in PROBES.iter().enumerate() {
        print!("| {name} |");
        for (j, &h) in hours.iter().enumerate() {
            let truth = scene.occupied(*p, SimTime(day * DAY_MS + h * HOUR_MS + 30 * 60_000));
            print!(" {:.2}{} |", table[i][j], if truth { "*" } else { " " });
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
        println!(" {model} |");
    }

    // Error of the predicted (ST) and last observed (SO) maps against the truth, on observed cells.
    println!("\nerror against ground truth over the {} observed cells, on {day_name}:", map.observed_cells());
    let mut states = vec![CellState::Unknown; g.len()];
    map.states(&mut states)?;
    let observed: Vec<usize> = (0..g.len()).filter(|&i| states[i] != CellState::Unknown).collect();
    println!("| time | ST (predicted) | SO (last observed) |");
    println!("|---|---:|---:|");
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
        println!("| {h:02}:00 | {:.3} % | {:.3} % |", 100.0 * st as f64 / n, 100.0 * so as f64 / n);
    }

    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let path = a.out.join("map.t4d");
    store::save(&map, &path)?;
    let back = store::load(&path)?;
    anyhow::ensure!(back.digest() == map.digest(), "{}: the reloaded map differs", path.display());
    println!(
        "\nsaved the map to {} ({:.1} MB), reloaded it: digest {:016x} matches",
        path.display(),
        std::fs::metadata(&path)?.len() as f64 / 1e6,
        map.digest()
    );
    Ok(())
}
