//! Foxglove's well-known message types, as JSON values with Foxglove's official JSON Schemas
//! (`viewers/schemas/`, from npm `@foxglove/schemas` 2.1.0 by `make foxglove-schemas`), so that Foxglove
//! shows a run's MCAP log without setup: `foxglove.PoseInFrame` (the robot), `foxglove.FrameTransform`,
//! `foxglove.VoxelGrid` (the 4D map's occupied cells in Foxglove's native 3D grid: static green,
//! periodic red, as the paper's Fig. 1; a third of the bytes of the same cells as `SceneUpdate`
//! cubes), `foxglove.Grid` (the reachability map), `foxglove.PointCloud` (a sweep's
//! points), `foxglove.Log` (the events as text).
//! Times are the twin's simulated time.

use base64::Engine;
use serde_json::{json, Value};

/// Seconds and nanoseconds of a time in milliseconds.
fn stamp(ms: i64) -> Value {
    let ms = ms.max(0);
    json!({ "sec": ms / 1000, "nsec": (ms % 1000) * 1_000_000 })
}

fn yaw_quaternion(yaw: f64) -> Value {
    json!({ "x": 0.0, "y": 0.0, "z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos() })
}

/// Foxglove's official JSON schema of `foxglove.PoseInFrame` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn pose_in_frame_schema() -> String {
    include_str!("../schemas/foxglove.PoseInFrame.json").to_string()
}

/// The robot at (x, y) facing `yaw` (radians), in frame `map`.
pub fn pose_in_frame(ms: i64, x: f64, y: f64, yaw: f64) -> Value {
    json!({
        "timestamp": stamp(ms),
        "frame_id": "map",
        "pose": { "position": { "x": x, "y": y, "z": 0.0 }, "orientation": yaw_quaternion(yaw) }
    })
}

/// Foxglove's official JSON schema of `foxglove.FrameTransform` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn frame_transform_schema() -> String {
    include_str!("../schemas/foxglove.FrameTransform.json").to_string()
}

pub fn frame_transform(ms: i64, parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> Value {
    json!({
        "timestamp": stamp(ms),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": { "x": x, "y": y, "z": 0.0 },
        "rotation": yaw_quaternion(yaw)
    })
}

/// Foxglove's official JSON schema of `foxglove.Log` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn log_schema() -> String {
    include_str!("../schemas/foxglove.Log.json").to_string()
}

/// A log line; `warning` for the things that went wrong (blocked goals, dropped goals).
pub fn log(ms: i64, name: &str, message: &str, warning: bool) -> Value {
    json!({ "timestamp": stamp(ms), "level": if warning { 3 } else { 2 }, "message": message, "name": name, "file": "", "line": 0 })
}

/// Foxglove's official JSON schema of `foxglove.Grid` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn grid_schema() -> String {
    include_str!("../schemas/foxglove.Grid.json").to_string()
}

/// A 2D grid of `values` (row-major, `columns` a row) with one float field `name`.
pub fn grid(ms: i64, origin: [f64; 2], resolution: f64, columns: usize, name: &str, values: &[f32]) -> Value {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    json!({
        "timestamp": stamp(ms),
        "frame_id": "map",
        "pose": { "position": { "x": origin[0], "y": origin[1], "z": 0.0 }, "orientation": yaw_quaternion(0.0) },
        "column_count": columns,
        "cell_size": { "x": resolution, "y": resolution },
        "row_stride": 4 * columns,
        "cell_stride": 4,
        "fields": [{ "name": name, "offset": 0, "type": 7 }],
        "data": base64::engine::general_purpose::STANDARD.encode(bytes)
    })
}

/// Foxglove's official JSON schema of `foxglove.VoxelGrid` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn voxel_grid_schema() -> String {
    include_str!("../schemas/foxglove.VoxelGrid.json").to_string()
}

/// The map's occupied cells (centres, and whether periodic) as a voxel grid of edge `size` over
/// their bounding box: four UINT8 fields per cell, `red`, `green`, `blue`, `alpha` (static green,
/// periodic red, the other cells transparent), in Foxglove's depth-major, row-major order.
pub fn voxel_grid(ms: i64, cells: &[([f64; 3], bool)], size: f64) -> Value {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (c, _) in cells {
        for i in 0..3 {
            lo[i] = lo[i].min(c[i]);
            hi[i] = hi[i].max(c[i]);
        }
    }
    if cells.is_empty() {
        (lo, hi) = ([0.0; 3], [0.0; 3]);
    }
    let dims: [usize; 3] = [0, 1, 2].map(|i| ((hi[i] - lo[i]) / size).round() as usize + 1);
    let mut data = vec![0u8; 4 * dims[0] * dims[1] * dims[2]];
    for (c, periodic) in cells {
        let [x, y, z] = [0, 1, 2].map(|i| (((c[i] - lo[i]) / size).round() as usize).min(dims[i] - 1));
        let at = 4 * (x + dims[0] * (y + dims[1] * z));
        let rgba = if *periodic { [230, 30, 30, 255] } else { [30, 180, 30, 255] };
        data[at..at + 4].copy_from_slice(&rgba);
    }
    let corner = [0, 1, 2].map(|i| lo[i] - size / 2.0);
    json!({
        "timestamp": stamp(ms),
        "frame_id": "map",
        "pose": { "position": { "x": corner[0], "y": corner[1], "z": corner[2] }, "orientation": yaw_quaternion(0.0) },
        "row_count": dims[1],
        "column_count": dims[0],
        "cell_size": { "x": size, "y": size, "z": size },
        "slice_stride": 4 * dims[0] * dims[1],
        "row_stride": 4 * dims[0],
        "cell_stride": 4,
        "fields": [
            { "name": "red", "offset": 0, "type": 1 },
            { "name": "green", "offset": 1, "type": 1 },
            { "name": "blue", "offset": 2, "type": 1 },
            { "name": "alpha", "offset": 3, "type": 1 }
        ],
        "data": base64::engine::general_purpose::STANDARD.encode(data)
    })
}

/// Foxglove's official JSON schema of `foxglove.PointCloud` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn point_cloud_schema() -> String {
    include_str!("../schemas/foxglove.PointCloud.json").to_string()
}

/// Points (x, y, z in frame `map`, metres) as three FLOAT32 fields, 12 bytes a point.
pub fn point_cloud(ms: i64, points: &[[f32; 3]]) -> Value {
    let bytes: Vec<u8> = points.iter().flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes())).collect();
    json!({
        "timestamp": stamp(ms),
        "frame_id": "map",
        "pose": { "position": { "x": 0.0, "y": 0.0, "z": 0.0 }, "orientation": yaw_quaternion(0.0) },
        "point_stride": 12,
        "fields": [
            { "name": "x", "offset": 0, "type": 7 },
            { "name": "y", "offset": 4, "type": 7 },
            { "name": "z", "offset": 8, "type": 7 }
        ],
        "data": base64::engine::general_purpose::STANDARD.encode(bytes)
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_layout_opens_the_map_the_robots_the_clouds_the_error_and_the_log() {
        let l: serde_json::Value = serde_json::from_str(include_str!("../foxglove_layout.json")).unwrap();
        let c = &l["configById"];
        let topics = c["3D!map"]["topics"].as_object().unwrap();
        for t in ["/st/map", "/st/robot", "/so/robot", "/st/cloud"] {
            assert_eq!(topics[t]["visible"], true, "{t}");
        }
        let paths: Vec<&str> =
            c["Plot!error"]["paths"].as_array().unwrap().iter().map(|p| p["value"].as_str().unwrap()).collect();
        assert!(paths.iter().any(|p| p.starts_with("/st/events")) && paths.iter().any(|p| p.starts_with("/so/events")));
        assert_eq!(c["RosOut!log"]["topicToRender"], "/log");
        let text = l["layout"].to_string();
        for panel in ["3D!map", "Plot!error", "RosOut!log"] {
            assert!(text.contains(panel), "{panel} is not in the layout");
        }
    }

    use super::*;

    #[test]
    fn messages_follow_their_schemas_shape() {
        for s in [
            pose_in_frame_schema(),
            frame_transform_schema(),
            log_schema(),
            voxel_grid_schema(),
            grid_schema(),
            point_cloud_schema(),
        ] {
            let v: Value = serde_json::from_str(&s).unwrap();
            assert!(v["title"].as_str().unwrap().starts_with("foxglove."));
        }
        let p = pose_in_frame(1500, 1.0, 2.0, std::f64::consts::PI);
        assert_eq!(p["timestamp"], json!({ "sec": 1, "nsec": 500_000_000 }));
        assert!((p["pose"]["orientation"]["z"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        let g = grid(0, [0.0, 0.0], 0.5, 2, "p", &[1.0, 0.0, 0.5, 0.25]);
        let data = base64::engine::general_purpose::STANDARD.decode(g["data"].as_str().unwrap()).unwrap();
        assert_eq!(data.len(), 16);
        // Two cells 0.2 m apart along x and one above: a 3 × 1 × 2 grid, the corner cell red.
        let v = voxel_grid(0, &[([1.0, 2.0, 3.0], true), ([1.2, 2.0, 3.0], false), ([1.0, 2.0, 3.1], false)], 0.1);
        assert_eq!((v["column_count"].as_u64(), v["row_count"].as_u64()), (Some(3), Some(1)));
        let data = base64::engine::general_purpose::STANDARD.decode(v["data"].as_str().unwrap()).unwrap();
        assert_eq!(data.len(), 4 * 3 * 2);
        assert_eq!(&data[0..4], &[230, 30, 30, 255]);
        assert_eq!(&data[8..12], &[30, 180, 30, 255]);
        assert_eq!(&data[12..16], &[30, 180, 30, 255], "the cell above, in the next slice");
        assert!((v["pose"]["position"]["x"].as_f64().unwrap() - 0.95).abs() < 1e-9);
        let c = point_cloud(0, &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let data = base64::engine::general_purpose::STANDARD.decode(c["data"].as_str().unwrap()).unwrap();
        assert_eq!(data.len(), 2 * c["point_stride"].as_u64().unwrap() as usize);
        assert_eq!(f32::from_le_bytes(data[20..24].try_into().unwrap()), 6.0);
    }
}
