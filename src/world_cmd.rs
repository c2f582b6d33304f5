//! `twin world profile`: the hourly occupancy profile of the generated office life beside the real
//! database's, per kind of object, on working days.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use twin::kernel::Seeds;
use twin::world::activity::Activity;
use twin::world::kind::Kind;
use twin::world::life::{generate, LifeConfig};
use twin::world::WorldFile;

#[derive(Args, Debug)]
pub struct ProfileArgs {
    /// The real database's activity: `witham-july` (built in) or a file of its format.
    #[arg(long, default_value = "witham-july")]
    pub activity: PathBuf,
    /// Days of generated life (weekends included as they fall).
    #[arg(long, default_value_t = 28)]
    pub days: i64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn profile(a: &ProfileArgs) -> Result<()> {
    let world = WorldFile::builtin();
    let seeds = Seeds::new(a.seed);
    let mut rng = seeds.stream(twin::kernel::streams::ACTIVITY);
    let real = if a.activity.as_os_str() == twin::experiment::config::WITHAM_JULY {
        Activity::parse_ww(twin::world::activity::WITHAM_JULY_TEXT, "witham-july", &world, &mut rng)?
    } else {
        Activity::read_ww(&a.activity, &world, &mut rng)?
    };
    let life = generate(&world, &LifeConfig::default(), a.days, &seeds);
    let wd = [0, 1, 2, 3, 4];
    let kinds = [Kind::Workplace, Kind::SofaSeat, Kind::CupboardDoor];
    let r: Vec<[f64; 24]> = kinds.iter().map(|&k| real.hourly_profile(&world, k, &wd)).collect();
    let g: Vec<[f64; 24]> = kinds.iter().map(|&k| life.hourly_profile(&world, k, &wd)).collect();
    println!("share of objects in use on working days: the real database ({}, 5 days) beside the generator ({} days, seed {})", a.activity.display(), a.days, a.seed);
    println!("| hour | workplaces, real | workplaces, generated | sofa seats, real | sofa seats, generated | cupboard doors, real | cupboard doors, generated |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for h in 0..24 {
        println!(
            "| {h:02} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            r[0][h], g[0][h], r[1][h], g[1][h], r[2][h], g[2][h]
        );
    }
    let mean = |p: &[f64; 24]| p.iter().sum::<f64>() / 24.0;
    let mad = |x: &[f64; 24], y: &[f64; 24]| x.iter().zip(y).map(|(a, b)| (a - b).abs()).sum::<f64>() / 24.0;
    println!(
        "| mean | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
        mean(&r[0]),
        mean(&g[0]),
        mean(&r[1]),
        mean(&g[1]),
        mean(&r[2]),
        mean(&g[2])
    );
    println!(
        "mean absolute difference per hour: workplaces {:.3}, sofa seats {:.3}, cupboard doors {:.3}",
        mad(&r[0], &g[0]),
        mad(&r[1], &g[1]),
        mad(&r[2], &g[2])
    );
    Ok(())
}
