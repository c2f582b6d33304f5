//! `twin demo` (`study::demo`): the 4D map on a simple room. Builds a 4D map from synthetic 360° sweeps of the built-in
//! scene taken at several times of day over several days, prints what the map predicts for a few
//! cells at several hours next to the scene's ground truth, scores the predicted (ST) and last
//! observed (SO) maps against the truth, and saves the map.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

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

pub fn run(a: &DemoArgs) -> Result<()> {
    let cfg = study::demo::load_config(&a.config)?;
    print!("{}", study::demo::run(&cfg, a.days, a.rays, &a.out)?);
    Ok(())
}
