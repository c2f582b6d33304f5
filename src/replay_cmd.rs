//! `twin replay RUN.mcap`: feeds a recorded run's sweeps, in order, into a fresh 4D map per robot
//! and checks, at every recorded map digest, that the replayed map is identical. Exits non-zero at
//! the first divergence, naming the event. With `--map-config FILE`, the same sweeps go into maps
//! of other settings (order, periods, resolution) and the replay reports what those maps observe
//! instead of checking digests.

use anyhow::{bail, Context, Result};
use clap::Args;
use events::mcap_log::{read_log, Entry};
use events::Event;
use std::collections::BTreeMap;
use std::path::PathBuf;
use twin::map::{FieldOfView, Map4D, MapConfig, Sweep};

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// A run's MCAP log (`run.mcap`).
    pub log: PathBuf,
    /// A TOML file with a `[map]` table: replay into maps of these settings instead.
    #[arg(long)]
    pub map_config: Option<PathBuf>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MapOnly {
    map: MapConfig,
}

pub fn replay(a: &ReplayArgs) -> Result<()> {
    let file = a.log.display().to_string();
    let log = read_log(&a.log)?;
    let config = log
        .metadata
        .get("twin.config")
        .with_context(|| format!("{file}: no `twin.config` metadata: not a run of this program"))?;
    let recorded: MapConfig =
        serde_json::from_str(config.get("map").with_context(|| format!("{file}: `twin.config` has no map"))?)
            .with_context(|| format!("{file}: the recorded map configuration"))?;
    let fov: FieldOfView = serde_json::from_str(config.get("sensor_fov").map_or("{}", |s| s.as_str()))
        .with_context(|| format!("{file}: the recorded sensor field of view"))?;
    let (map_cfg, check) = match &a.map_config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
            let m: MapOnly = toml::from_str(&text).with_context(|| format!("{}: invalid map config", p.display()))?;
            m.map.build().with_context(|| p.display().to_string())?;
            (m.map, false)
        }
        None => (recorded, true),
    };
    let mut maps: BTreeMap<String, Map4D> = BTreeMap::new();
    let mut dirs: BTreeMap<(u32, u32, u64, u64), Vec<[f64; 3]>> = BTreeMap::new();
    let (mut sweeps, mut checked) = (BTreeMap::<String, usize>::new(), 0usize);
    for (index, entry) in log.entries.iter().enumerate() {
        match entry {
            Entry::Sweep { topic, sweep, .. } => {
                let robot = topic.trim_end_matches("/sweeps").to_string();
                let map = match maps.get_mut(&robot) {
                    Some(m) => m,
                    None => maps.entry(robot.clone()).or_insert(map_cfg.build()?),
                };
                let key = (sweep.pan, sweep.tilt, sweep.tilt_min_deg.to_bits(), sweep.tilt_max_deg.to_bits());
                let d = dirs.entry(key).or_insert_with(|| {
                    FieldOfView { tilt_min_deg: sweep.tilt_min_deg, tilt_max_deg: sweep.tilt_max_deg, ..fov }
                        .directions(sweep.pan as usize, sweep.tilt as usize)
                });
                let rays = twin::world::rays_from_ranges(sweep.origin, d, &sweep.ranges, sweep.range);
                map.integrate(&Sweep { time: sweep.time, origin: sweep.origin, rays })
                    .with_context(|| format!("{file}: message {index} on {topic}"))?;
                *sweeps.entry(robot).or_default() += 1;
            }
            Entry::Event { topic, event: Event::MapDigest { time, digest, cells_observed } } if check => {
                let robot = topic.trim_end_matches("/events").to_string();
                let (got, cells) =
                    maps.get(&robot).map_or((map_cfg.build()?.digest(), 0), |m| (m.digest(), m.observed_cells()));
                if got != *digest {
                    bail!(
                        "{file}: divergence at message {index} ({topic}, map_digest at {time}): the replayed map's digest is {got:016x} with {cells} cells observed, the recorded one {digest:016x} with {cells_observed}"
                    );
                }
                checked += 1;
            }
            Entry::Event { .. } => {}
        }
    }
    for (robot, n) in &sweeps {
        let m = &maps[robot];
        println!("{robot}: {n} sweeps replayed, {} cells observed, digest {:016x}", m.observed_cells(), m.digest());
    }
    if check {
        if checked == 0 {
            bail!("{file}: no map digest recorded: nothing to check the replay against");
        }
        println!("{checked} recorded map digests checked: the replayed maps are identical");
    } else {
        println!(
            "replayed into maps of {} (no digests to check against other settings)",
            a.map_config.as_ref().unwrap().display()
        );
    }
    Ok(())
}
