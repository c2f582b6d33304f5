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
    /// A run's MCAP log (`run.mcap`), or with `--ros2` a ROS 2 bag in MCAP.
    pub log: PathBuf,
    /// A TOML file with a `[map]` table: replay into maps of these settings instead.
    #[arg(long)]
    pub map_config: Option<PathBuf>,
    /// The file is a ROS 2 bag (`ros2 bag record -s mcap`): depth images or point clouds.
    #[arg(long)]
    pub ros2: bool,
    /// ROS 2: the depth image topic (default: the first sensor_msgs/msg/Image).
    #[arg(long)]
    pub depth_topic: Option<String>,
    /// ROS 2: the camera info topic (default: the first sensor_msgs/msg/CameraInfo).
    #[arg(long)]
    pub info_topic: Option<String>,
    /// ROS 2: the point cloud topic (default: the first sensor_msgs/msg/PointCloud2).
    #[arg(long)]
    pub cloud_topic: Option<String>,
    /// ROS 2: the frame to map in (default: the root of the transforms).
    #[arg(long)]
    pub frame: Option<String>,
    /// ROS 2: where the map, `replay.json` and `run.mcap` go.
    #[arg(long, default_value = "runs/ros2")]
    pub out: PathBuf,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MapOnly {
    map: MapConfig,
}

pub fn replay(a: &ReplayArgs) -> Result<()> {
    if a.ros2 {
        return replay_ros2(a);
    }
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

/// What a ROS 2 replay read and built (`replay.json`).
#[derive(serde::Serialize)]
struct Ros2Report {
    file: String,
    target_frame: String,
    messages_per_topic: BTreeMap<String, u64>,
    sweeps_integrated: usize,
    points_used: u64,
    points_dropped: u64,
    rays_outside_grid: u64,
    cells_observed: usize,
    cells_occupied: usize,
    map: MapConfig,
}

/// `twin replay --ros2 BAG.mcap`: every depth frame or cloud into a fresh 4D map.
fn replay_ros2(a: &ReplayArgs) -> Result<()> {
    use events::ros2::{read_bag, Topics};
    let file = a.log.display().to_string();
    let topics = Topics {
        depth: a.depth_topic.clone(),
        camera_info: a.info_topic.clone(),
        cloud: a.cloud_topic.clone(),
        target_frame: a.frame.clone(),
    };
    let bag = read_bag(&a.log, &topics)?;
    if bag.frames.is_empty() {
        bail!("{file}: no depth frame or point cloud to replay");
    }
    // The map: the configured one, or a 5 cm grid around everything seen.
    let map_cfg = match &a.map_config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
            let m: MapOnly = toml::from_str(&text).with_context(|| format!("{}: invalid map config", p.display()))?;
            m.map
        }
        None => {
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for f in &bag.frames {
                for p in f.points.iter().chain(std::iter::once(&f.origin)) {
                    for i in 0..3 {
                        lo[i] = lo[i].min(p[i]);
                        hi[i] = hi[i].max(p[i]);
                    }
                }
            }
            let res = 0.05;
            let origin = lo.map(|v| (v / res).floor() * res - res);
            let size = [0, 1, 2].map(|i| (((hi[i] - origin[i]) / res).ceil() as u32 + 2).min(4096));
            MapConfig { origin, size, resolution: res, ..MapConfig::default() }
        }
    };
    let mut map = map_cfg.build().with_context(|| format!("{file}: the map for the replay"))?;
    let t0 = bag.frames[0].stamp_ns;
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    let mut log = events::mcap_log::McapLog::create(&a.out.join("run.mcap"))?;
    let (mut used, mut dropped, mut outside) = (0u64, 0u64, 0u64);
    let mut last = twin::kernel::SimTime(0);
    for (k, f) in bag.frames.iter().enumerate() {
        let time = twin::kernel::SimTime((f.stamp_ns - t0).max(0) / 1_000_000);
        last = time;
        let rays: Vec<twin::map::Ray> =
            f.points.iter().map(|p| twin::map::Ray { end: p.map(|v| v as f32), hit: true }).collect();
        let stats = map.integrate(&Sweep { time, origin: f.origin, rays })?;
        used += f.points.len() as u64 - stats.dropped_nonfinite - stats.end_outside - stats.missed;
        dropped += f.dropped + stats.dropped_nonfinite;
        outside += stats.end_outside + stats.missed;
        let position = [f.origin[0], f.origin[1]];
        log.write(
            "/ros2/events",
            &Event::SweepTaken { time, goal: k, position, rays: f.points.len(), hits: f.points.len() },
        )?;
        log.write("/ros2/events", &Event::MapUpdated { time, stats })?;
    }
    let (digest, cells_observed) = (map.digest(), map.observed_cells() as u64);
    log.write("/ros2/events", &Event::MapDigest { time: last, digest, cells_observed })?;
    let cells = map.occupied_cells(last);
    let geom = *map.geometry();
    let centres: Vec<([f64; 3], bool)> = cells.iter().map(|(c, p)| (geom.center(*c), *p)).collect();
    let scene = viewers::foxglove::scene_update(last.ms(), "ros2/map", &centres, geom.resolution);
    log.write_json("/ros2/map", "foxglove.SceneUpdate", &viewers::foxglove::scene_update_schema(), last, &scene)?;
    log.finish()?;
    twin::map::store::save(&map, &a.out.join("map.t4d"))?;
    let report = Ros2Report {
        file: file.clone(),
        target_frame: bag.target_frame.clone(),
        messages_per_topic: bag.messages_per_topic.clone(),
        sweeps_integrated: bag.frames.len(),
        points_used: used,
        points_dropped: dropped,
        rays_outside_grid: outside,
        cells_observed: map.observed_cells(),
        cells_occupied: cells.len(),
        map: map_cfg,
    };
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(a.out.join("replay.json"), &json).with_context(|| format!("{}: cannot write", a.out.display()))?;
    println!(
        "{file}: {} frames in `{}`, {} points used, {} dropped, {} cells observed, {} occupied; map, replay.json and run.mcap in {}",
        report.sweeps_integrated,
        report.target_frame,
        used,
        dropped,
        report.cells_observed,
        report.cells_occupied,
        a.out.display()
    );
    Ok(())
}
