//! Every reader of untrusted bytes, driven as the program drives it: the one entry point per
//! input kind that the fuzz targets (`fuzz/`) and the regression tests (`tests/inputs.rs`) share.
//! Each returns `Err` with the reader's own message for input it refuses; a panic, an abort or a
//! hang in any of them is a bug.

use crate::experiment::config::ConfigError;
use crate::kernel::{Seeds, SimTime};
use crate::map::fremen::FremenError;
use crate::map::store::MapFileError;
use crate::map::{fremen, store, FieldOfView, GridGeometry, Map4D, MapError, Sweep};
use crate::series::{parse_series, SeriesError, TimeSource};
use crate::world::{activity::Activity, SweepDecoder, World, WorldError, WorldFile};

/// Why a reader refused its input: the reader's own error, unchanged.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("no input kind `{0}` (kinds: {kinds})", kinds = KINDS.join(", "))]
    Kind(String),
    #[error("empty")]
    Empty,
    #[error("{0}")]
    Utf8(#[from] std::str::Utf8Error),
    #[error(transparent)]
    Log(#[from] events::mcap_log::LogError),
    #[error(transparent)]
    Sweep(#[from] events::SweepError),
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("its own JSON does not read: {0}")]
    JsonAgain(serde_json::Error),
    #[error(transparent)]
    Bag(#[from] events::ros2::BagError),
    #[error(transparent)]
    Message(#[from] events::ros2::MessageError),
    #[error(transparent)]
    MapFile(#[from] MapFileError),
    #[error("a saved map does not load: {0}")]
    MapAgain(MapFileError),
    #[error(transparent)]
    Map(#[from] MapError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Series(#[from] SeriesError),
    #[error(transparent)]
    Fremen(#[from] FremenError),
}

/// The names of the inputs, each a fuzz target of the same name.
pub const KINDS: [&str; 10] = [
    "mcap_log",
    "sweep_data",
    "event_json",
    "ros2_bag",
    "ros2_cdr",
    "map_file",
    "config",
    "world_file",
    "activity",
    "fremen_series",
];

/// Runs the reader of `kind` on `data`.
pub fn read(kind: &str, data: &[u8]) -> Result<(), InputError> {
    match kind {
        "mcap_log" => mcap_log(data),
        "sweep_data" => sweep_data(data),
        "event_json" => event_json(data),
        "ros2_bag" => ros2_bag(data),
        "ros2_cdr" => ros2_cdr(data),
        "map_file" => map_file(data),
        "config" => config(data),
        "world_file" => world_file(data),
        "activity" => activity(data),
        "fremen_series" => fremen_series(data),
        k => Err(InputError::Kind(k.into())),
    }
}

fn text(data: &[u8]) -> Result<&str, InputError> {
    Ok(std::str::from_utf8(data)?)
}

/// A twin's MCAP log as `twin replay` reads it: every record and CRC, each event's JSON, each
/// sweep's bytes, and the sweeps' rays rebuilt.
pub fn mcap_log(data: &[u8]) -> Result<(), InputError> {
    let log = events::mcap_log::read_log_from(data, "fuzz.mcap")?;
    let mut decoder = SweepDecoder::new(FieldOfView::default());
    for e in &log.entries {
        if let events::mcap_log::Entry::Sweep { sweep, .. } = e {
            decoder.rays(sweep);
        }
    }
    Ok(())
}

/// One logged sweep: its bytes, its rays rebuilt, and the rays folded into a small map.
pub fn sweep_data(data: &[u8]) -> Result<(), InputError> {
    let sweep = events::SweepData::from_bytes(data)?;
    let rays = SweepDecoder::new(FieldOfView::default()).rays(&sweep);
    let geom = GridGeometry::new([-4.0, -4.0, -1.0], 0.5, [16, 16, 8])?;
    let mut map = Map4D::new(geom, fremen::preset_day(), 2)?;
    map.integrate(&Sweep { time: sweep.time, origin: sweep.origin, rays })?;
    Ok(())
}

/// One event's JSON; an event that reads writes the same JSON again.
pub fn event_json(data: &[u8]) -> Result<(), InputError> {
    let e: events::Event = serde_json::from_slice(data)?;
    let again = serde_json::to_vec(&e)?;
    let back: events::Event = serde_json::from_slice(&again).map_err(InputError::JsonAgain)?;
    assert_eq!(serde_json::to_vec(&back).ok(), Some(again), "the JSON of an event is not stable");
    Ok(())
}

/// A ROS 2 bag in MCAP as `twin replay --ros2` reads it.
pub fn ros2_bag(data: &[u8]) -> Result<(), InputError> {
    events::ros2::read_bag_from(data, "fuzz.mcap", &events::ros2::Topics::default())?;
    Ok(())
}

/// One CDR message of a schema the bag reader decodes, the first byte picking the schema.
pub fn ros2_cdr(data: &[u8]) -> Result<(), InputError> {
    const SCHEMAS: [&str; 4] = [
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/PointCloud2",
        "sensor_msgs/msg/CameraInfo",
        "tf2_msgs/msg/TFMessage",
    ];
    const K: [f64; 9] = [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0];
    let (&which, rest) = data.split_first().ok_or(InputError::Empty)?;
    events::ros2::decode_message(SCHEMAS[which as usize % SCHEMAS.len()], rest, &K)?;
    Ok(())
}

/// The largest grid whose prediction the map-file reader is asked for (4 bytes a cell): a valid
/// file may declare a grid of up to 2³² − 1 cells, whose prediction buffer alone is 16 GB.
pub const PREDICT_CELLS_MAX: usize = 1 << 24;

/// A saved map: a map that loads predicts (grids of at most [`PREDICT_CELLS_MAX`] cells), and
/// predicts the same after a save and a load.
pub fn map_file(data: &[u8]) -> Result<(), InputError> {
    let map = store::from_bytes(data)?;
    if map.geometry().len() > PREDICT_CELLS_MAX {
        return Ok(());
    }
    let t = SimTime(36_000_000);
    let mut p = vec![0.0f32; map.geometry().len()];
    map.predict(t, &mut p)?;
    let again = store::from_bytes(&store::to_bytes(&map)).map_err(InputError::MapAgain)?;
    let mut q = vec![0.0f32; p.len()];
    again.predict(t, &mut q)?;
    assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()), "predictions changed on a round trip");
    Ok(())
}

/// A run's config file: TOML, merged onto the defaults, every key checked.
pub fn config(data: &[u8]) -> Result<(), InputError> {
    crate::experiment::Config::parse(text(data)?, "fuzz.toml")?;
    Ok(())
}

/// A world file, and the world built from it.
pub fn world_file(data: &[u8]) -> Result<(), InputError> {
    let file = WorldFile::parse(text(data)?, "fuzz.toml")?;
    World::new(file);
    Ok(())
}

/// An activity database in the Witham Wharf form, read against the built-in office, and the
/// states it gives.
pub fn activity(data: &[u8]) -> Result<(), InputError> {
    let world = WorldFile::builtin();
    let mut rng = Seeds::new(1).stream("fuzz");
    let activity = Activity::parse_ww(text(data)?, "fuzz.txt", &world, &mut rng)?;
    for t in [0, 43_200_000, 400_000_000] {
        activity.door_open(SimTime(t));
        for column in 0..world.objects.len() {
            activity.state(column, SimTime(t));
        }
    }
    Ok(())
}

/// A binary time series (the first byte picks the time source: inline, a times text after the
/// first NUL, or regular), learned and predicted by FreMEn.
pub fn fremen_series(data: &[u8]) -> Result<(), InputError> {
    let (&mode, rest) = data.split_first().ok_or(InputError::Empty)?;
    let all = text(rest)?;
    let (states, times) = all.split_once('\0').unwrap_or((all, ""));
    let source = match mode % 3 {
        0 => TimeSource::None,
        1 => TimeSource::Text { text: times, file: "times.txt" },
        _ => TimeSource::Regular { start: 0.0, step: 60.0 },
    };
    let series = parse_series(states, "states.txt", &source)?;
    let mut model = fremen::Fremen::new(fremen::preset_day_week())?;
    for &(t, s) in &series {
        model.add(t, s);
    }
    let p = model.model(2)?.predict(SimTime(0));
    assert!((0.0..=1.0).contains(&p), "a prediction {p} outside [0, 1]");
    Ok(())
}
