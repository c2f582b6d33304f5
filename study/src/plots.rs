//! The reports' figures: one run's (changes per tour, the model error, tours by hour, each
//! map from above at the busiest hour of the last day) and a set of seeds' (Fig. 6 and Fig. 3
//! with their bands over seeds), drawn by `viewers` from the series computed here.

use anyhow::Result;
use std::path::Path;
use twin::experiment::report::{day_of, Aggregate, Analysis};
use twin::experiment::{Config, Strategy, StrategyResult};
use twin::world::activity::Activity;
use twin::world::World;
use viewers::{band_plot, hour_bars, line_plot, Band, Series, SO_COLOR, ST_COLOR};

/// One run's plots into `out`: each file and what it shows.
pub fn run_plots(
    results: &[StrategyResult],
    analysis: &Analysis,
    cfg: &Config,
    world: &World,
    activity: &Activity,
    out: &Path,
) -> Result<Vec<(&'static str, &'static str)>> {
    let color = |s: Strategy| if s == Strategy::St { ST_COLOR } else { SO_COLOR };
    let changes: Vec<Series> = results
        .iter()
        .flat_map(|r| {
            let paper = Series {
                name: if r.strategy == Strategy::St { "ST (paper's count)" } else { "SO (paper's count)" },
                points: r.record.tours.iter().map(|t| (day_of(t.start), t.changes.changes as f64)).collect(),
                color: color(r.strategy),
            };
            let confirmed = Series {
                name: if r.strategy == Strategy::St { "ST (confirmed flips)" } else { "SO (confirmed flips)" },
                points: r.record.tours.iter().map(|t| (day_of(t.start), t.changes.confirmed as f64)).collect(),
                color: {
                    let viewers::RGBColor(x, y, z) = color(r.strategy);
                    let light = |v: u8| u16::midpoint(v as u16, 255) as u8;
                    viewers::RGBColor(light(x), light(y), light(z))
                },
            };
            [paper, confirmed]
        })
        .collect();
    let errors: Vec<Series> = results
        .iter()
        .map(|r| Series {
            name: r.strategy.name(),
            points: r.scores.iter().filter(|e| e.cells > 0).map(|e| (day_of(e.time), 100.0 * e.error())).collect(),
            color: color(r.strategy),
        })
        .collect();
    let by_hour = analysis.tours_by_hour();
    let bars: Vec<(&str, [usize; 24], _)> = by_hour.iter().map(|(s, h)| (s.name(), *h, color(*s))).collect();
    line_plot(
        &out.join("changes_per_tour.png"),
        "Changes observed per tour (Fig. 3)",
        "day",
        "cells changed",
        &changes,
    )?;
    line_plot(
        &out.join("model_error.png"),
        "Model error (Fig. 6)",
        "day",
        "error (% of cells both maps observed)",
        &errors,
    )?;
    hour_bars(&out.join("tours_by_hour.png"), "Tours by hour of the day", "tours", &bars)?;
    let mut plots = vec![
        ("changes_per_tour.png", "changes observed per tour over time"),
        ("model_error.png", "model error over time"),
        ("tours_by_hour.png", "tours by hour of the day"),
    ];
    let busy = busiest_hour(cfg, world, activity);
    for r in results {
        if let Some(map) = &r.map {
            let file = if r.strategy == Strategy::St { "map_top_st.png" } else { "map_top_so.png" };
            top_view(map, busy, &out.join(file))?;
            plots.push((
                file,
                if r.strategy == Strategy::St {
                    "ST's map from above at the busiest hour of the last day (static green, periodic red)"
                } else {
                    "SO's map from above at the busiest hour of the last day (static green, periodic red)"
                },
            ));
        }
    }
    Ok(plots)
}

/// The figures of the aggregate report: Fig. 6 and Fig. 3 with their bands over seeds.
pub fn aggregate_plots(agg: &Aggregate, out: &Path) -> Result<Vec<(&'static str, &'static str)>> {
    let color = |s: Strategy| if s == Strategy::St { ST_COLOR } else { SO_COLOR };
    let slot_days = |k: usize| k as f64 / 96.0;
    let day_mid = |k: usize| k as f64 + 0.5;
    let draw = |file: &str,
                title: &str,
                y: &str,
                bands: Vec<(Strategy, Vec<twin::experiment::report::BandPoint>)>,
                extra: &str|
     -> Result<()> {
        let names: Vec<String> = bands.iter().map(|(s, _)| format!("{}{extra}", s.name())).collect();
        let b: Vec<Band> =
            bands.iter().zip(&names).map(|((s, p), n)| Band { name: n, points: p.clone(), color: color(*s) }).collect();
        Ok(band_plot(&out.join(file), title, "day", y, &b)?)
    };
    draw(
        "model_error.png",
        "Model error over seeds, 95 % CI (Fig. 6)",
        "error (% of cells both maps observed)",
        agg.bands(|f| &f.slot_error, 100.0, slot_days),
        "",
    )?;
    // The changes fall by two orders of magnitude after the first day: drawn as log10.
    let log10 = |bands: Vec<(Strategy, Vec<twin::experiment::report::BandPoint>)>| {
        let l = |v: f64| v.max(1.0).log10();
        bands
            .into_iter()
            .map(|(s, p)| (s, p.into_iter().map(|(x, m, lo, hi)| (x, l(m), l(lo), l(hi))).collect()))
            .collect()
    };
    draw(
        "changes_per_tour.png",
        "Changes observed per tour over seeds, 95 % CI (Fig. 3)",
        "log10 of cells per tour",
        log10(agg.bands(|f| &f.changes, 1.0, day_mid)),
        " (paper's count)",
    )?;
    draw(
        "confirmed_flips.png",
        "Confirmed flips per tour over seeds, 95 % CI",
        "cells per tour",
        agg.bands(|f| &f.confirmed, 1.0, day_mid),
        " (confirmed flips)",
    )?;
    Ok(vec![
        ("model_error.png", "model error over seeds (Fig. 6)"),
        ("changes_per_tour.png", "changes observed per tour over seeds (Fig. 3)"),
        ("confirmed_flips.png", "flips the ground truth confirms, per tour, over seeds"),
    ])
}

/// The hour of the last day with the most workplaces in use (the first of equals).
fn busiest_hour(cfg: &Config, world: &World, activity: &Activity) -> twin::kernel::SimTime {
    let day = cfg.experiment.days - 1;
    let hours = (0..24).map(|h| twin::kernel::SimTime((day * 24 + h) * twin::kernel::HOUR_MS));
    let busy = |t: twin::kernel::SimTime| {
        world
            .file
            .objects
            .iter()
            .filter(|o| o.kind == twin::world::kind::Kind::Workplace && activity.state(o.column, t).0 > 0)
            .count()
    };
    hours
        .fold((twin::kernel::SimTime(day * twin::kernel::DAY_MS), 0), |best, t| {
            if busy(t) > best.1 {
                (t, busy(t))
            } else {
                best
            }
        })
        .0
}

/// The map seen from above at `t`: per column, red if a cell between 0.15 m and 2.0 m is
/// predicted occupied and periodic, else green if one is predicted occupied.
fn top_view(map: &twin::map::Map4D, t: twin::kernel::SimTime, path: &Path) -> Result<()> {
    let g = *map.geometry();
    let [nx, ny, _] = g.dims.map(|d| d as usize);
    let mut cols = vec![0u8; nx * ny];
    for (c, periodic) in map.occupied_cells(t) {
        let z = g.center(c)[2];
        if !(0.15..=2.0).contains(&z) {
            continue;
        }
        let k = c[0] as usize + nx * c[1] as usize;
        cols[k] = cols[k].max(if periodic { 2 } else { 1 });
    }
    Ok(viewers::top_view(path, [nx, ny], &cols, 4)?)
}
