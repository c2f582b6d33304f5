//! `twin map export` and `twin map inspect`: a saved 4D map (`.t4d`) predicted at a time and
//! written for OctoMap and point-cloud tools, or one of its cells explained. The work is the
//! library's (`twin::map::export`, `Map4D::inspect`); this command parses, calls and prints.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;
use twin::kernel::SimTime;
use twin::map::export::{export, Format};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FormatArg {
    /// OctoMap's binary tree: the maximum-likelihood occupancy at TIME.
    Bt,
    /// OctoMap's full tree: the log-odds of p(TIME) of every observed cell.
    Ot,
    /// PCD (binary): the cells predicted occupied, with p, periodic and colour.
    Pcd,
    /// PLY (binary): the same points.
    Ply,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// A saved map (`map_st.t4d` of a run with logs, `map.t4d` of a demo or a replay).
    pub map: PathBuf,
    /// The time to predict: the office's clock (`fri 15:00`, `tue 14:30:00`, `d9 08:00`) or
    /// milliseconds of sim time.
    #[arg(long)]
    pub at: SimTime,
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// The file to write (default: the map's name with the format's extension, beside it).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// A saved map.
    pub map: PathBuf,
    /// The cell's indices `X,Y,Z` (as the grid counts them from its origin).
    #[arg(long, value_parser = three::<u32>, required_unless_present = "point", conflicts_with = "point")]
    pub cell: Option<[u32; 3]>,
    /// Or a point `x,y,z` in metres: the cell that holds it.
    #[arg(long, value_parser = three::<f64>, allow_hyphen_values = true)]
    pub point: Option<[f64; 3]>,
    /// The day (and week) p(t) is shown over starts at this day's midnight (default Monday).
    #[arg(long, default_value = "0")]
    pub from: SimTime,
    /// A PNG of p(t) over the day and over the week.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Three comma-separated numbers.
fn three<T: std::str::FromStr>(text: &str) -> Result<[T; 3], String> {
    let v: Vec<T> = text
        .split(',')
        .map(|s| s.trim().parse::<T>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{text}`: not three numbers"))?;
    <[T; 3]>::try_from(v).map_err(|_| format!("`{text}`: three numbers, separated by commas"))
}

fn load(path: &std::path::Path) -> Result<twin::map::Map4D> {
    Ok(twin::map::store::load(path)?)
}

pub fn export_cmd(a: &ExportArgs) -> Result<()> {
    let map = load(&a.map)?;
    let format = match a.format {
        FormatArg::Bt => Format::Bt,
        FormatArg::Ot => Format::Ot,
        FormatArg::Pcd => Format::Pcd,
        FormatArg::Ply => Format::Ply,
    };
    let out = a.out.clone().unwrap_or_else(|| a.map.with_extension(format.extension()));
    let mut bytes = Vec::new();
    let w = export(&map, a.at, format, &mut bytes).with_context(|| a.map.display().to_string())?;
    twin::host::write_atomic(&out, &bytes).with_context(|| format!("{}: cannot write", out.display()))?;
    let mut line = format!(
        "{}: {} cells observed, {} predicted occupied at {} ({} periodic)",
        out.display(),
        w.observed,
        w.occupied,
        a.at,
        w.periodic
    );
    match w.frame {
        Some(f) => line.push_str(&format!(
            "; {} octree nodes; octree coordinates = map coordinates − ({:.3}, {:.3}, {:.3}) m (OctoMap aligns its voxels to multiples of the resolution)",
            w.items, f.shift[0], f.shift[1], f.shift[2]
        )),
        None => line.push_str(&format!("; {} points, in the map's frame", w.items)),
    }
    println!("{line}");
    Ok(())
}

pub fn inspect_cmd(a: &InspectArgs) -> Result<()> {
    let map = load(&a.map)?;
    let g = *map.geometry();
    let c = match (&a.cell, &a.point) {
        (Some(c), _) => *c,
        (None, Some(p)) => match g.cell_of(*p) {
            Some(c) => c,
            None => bail!("{}: the point {p:?} is outside the grid", a.map.display()),
        },
        (None, None) => bail!("give --cell X,Y,Z or --point x,y,z"),
    };
    if c.iter().zip(g.dims).any(|(&v, d)| v >= d) {
        bail!("{}: cell {c:?} is outside the grid of {:?} cells", a.map.display(), g.dims);
    }
    let Some(r) = map.inspect(c) else {
        println!("cell {c:?} (centre {:?} m): never observed; predicted 0.5 at every time", g.center(c));
        return Ok(());
    };
    let mut o = std::io::stdout().lock();
    print_model(&mut o, &r)?;
    let day0 = SimTime(a.from.day() * twin::kernel::DAY_MS);
    let hour = twin::kernel::HOUR_MS;
    let day = r.series(day0, SimTime(day0.ms() + 23 * hour), hour);
    write!(o, "p(t) over {}, hourly:", day0)?;
    for (t, p) in &day {
        if t.ms() % (6 * hour) == 0 {
            write!(o, "\n  {:02}:00", (t.ms() - day0.ms()) / hour)?;
        }
        write!(o, " {p:.2}")?;
    }
    writeln!(o)?;
    let week = r.series(day0, SimTime(day0.ms() + 7 * 24 * hour), hour);
    let days: Vec<String> = week
        .chunks(24)
        .take(7)
        .map(|d| {
            let mean = d.iter().map(|x| x.1).sum::<f64>() / d.len() as f64;
            let (lo, hi) = d.iter().fold((1.0f64, 0.0f64), |(lo, hi), x| (lo.min(x.1), hi.max(x.1)));
            format!("{mean:.2} [{lo:.2}, {hi:.2}]")
        })
        .collect();
    writeln!(o, "p(t) over the week from {}, daily mean [min, max]: {}", day0, days.join(", "))?;
    if let Some(path) = &a.plot {
        plot(path, &r, day0)?;
        writeln!(o, "plot: {}", path.display())?;
    }
    Ok(())
}

/// The cell's observations, its candidates' powers against their chance levels, its model.
fn print_model(o: &mut impl Write, r: &twin::map::CellReport) -> Result<()> {
    let ctr = r.center;
    writeln!(o, "cell {:?}, centre ({:.2}, {:.2}, {:.2}) m", r.cell, ctr[0], ctr[1], ctr[2])?;
    writeln!(
        o,
        "observations: {} ({} occupied, {} free); last seen {:?}",
        r.observations,
        r.occupied,
        r.observations - r.occupied,
        r.last_state
    )?;
    let selection = match r.components {
        twin::map::Components::Plain => "plain (the paper's: the strongest, however weak)".to_string(),
        twin::map::Components::Significant { alpha } => {
            format!("significant at {alpha} (|γ|² above {:.2} times its chance level E|γ|²)", r.threshold)
        }
    };
    writeln!(o, "components: at most {}, chosen {selection}", r.order)?;
    writeln!(o, "mean α0 = {:.4}", r.model.alpha0)?;
    if r.candidates.is_empty() {
        writeln!(o, "every observation alike: γ = 0 for every period, the model is its mean")?;
    } else {
        writeln!(
            o,
            "{:>10} {:>10} {:>10} {:>8} {:>10} {:>9}  kept",
            "period", "|γ|²", "E|γ|²", "ratio", "amplitude", "phase"
        )?;
        for k in &r.candidates {
            writeln!(
                o,
                "{:>9.3}h {:>10.3e} {:>10.3e} {:>8.2} {:>10.4} {:>8.3}r  {}",
                k.period.seconds() / 3600.0,
                k.power,
                k.chance,
                k.ratio(),
                k.amplitude,
                k.phase,
                if k.kept { "yes" } else { "" }
            )?;
        }
    }
    if r.model.components.is_empty() {
        writeln!(o, "model: static, p = {:.3} at every time", r.model.predict(SimTime(0)))?;
    } else {
        for m in &r.model.components {
            writeln!(
                o,
                "model component: period {:.3} h, amplitude {:.4}, phase {:.3} rad",
                m.period.seconds() / 3600.0,
                m.amplitude,
                m.phase
            )?;
        }
    }
    Ok(())
}

/// p(t) over the day from `day0` and over the week from it, to a PNG.
fn plot(path: &std::path::Path, r: &twin::map::CellReport, day0: SimTime) -> Result<()> {
    let hour = twin::kernel::HOUR_MS;
    let fine = |from: SimTime, hours: i64, step: i64| -> Vec<(f64, f64)> {
        r.series(from, SimTime(from.ms() + hours * hour), step)
            .into_iter()
            .map(|(t, p)| ((t.ms() - from.ms()) as f64 / hour as f64, p))
            .collect()
    };
    let title_day = format!("cell {:?}: p(t) over {}", r.cell, day0);
    let title_week = format!("cell {:?}: p(t) over the week from {}", r.cell, day0);
    let color = viewers::ST_COLOR;
    viewers::panels_plot(
        path,
        &[
            viewers::Panel {
                title: &title_day,
                x_label: "hour of the day",
                y_label: "p(occupied)",
                y_range: (0.0, 1.0),
                series: vec![viewers::Series { name: "p(t)", points: fine(day0, 24, 5 * 60_000), color }],
            },
            viewers::Panel {
                title: &title_week,
                x_label: "hours from the week's start",
                y_label: "p(occupied)",
                y_range: (0.0, 1.0),
                series: vec![viewers::Series { name: "p(t)", points: fine(day0, 7 * 24, 15 * 60_000), color }],
            },
        ],
    )?;
    Ok(())
}
