//! Foxglove's well-known message types, as JSON values with Foxglove's official JSON Schemas
//! (`viewers/schemas/`, from npm `@foxglove/schemas` 2.1.0 by `make foxglove-schemas`), so that Foxglove
//! shows a run's MCAP log without setup: `foxglove.PoseInFrame` (the robot), `foxglove.FrameTransform`,
//! `foxglove.SceneUpdate` (the 4D map's occupied cells as cubes: static green, periodic red, as
//! the paper's Fig. 1), `foxglove.Grid` (the reachability map), `foxglove.PointCloud` (a sweep's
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

/// Foxglove's official JSON schema of `foxglove.SceneUpdate` (npm `@foxglove/schemas` 2.1.0, MIT).
pub fn scene_update_schema() -> String {
    include_str!("../schemas/foxglove.SceneUpdate.json").to_string()
}

/// The map's occupied cells (centres, and whether periodic) as cubes of edge `size`, one entity
/// `id` replacing the previous one.
pub fn scene_update(ms: i64, id: &str, cells: &[([f64; 3], bool)], size: f64) -> Value {
    // Millimetres are plenty for a cube's place, and keep the JSON short.
    let mm = |v: f64| (v * 1000.0).round() / 1000.0;
    let cubes: Vec<Value> = cells
        .iter()
        .map(|(c, periodic)| {
            let (r, g) = if *periodic { (0.9, 0.1) } else { (0.1, 0.7) };
            json!({
                "pose": { "position": { "x": mm(c[0]), "y": mm(c[1]), "z": mm(c[2]) }, "orientation": { "x": 0, "y": 0, "z": 0, "w": 1 } },
                "size": { "x": size, "y": size, "z": size },
                "color": { "r": r, "g": g, "b": 0.1, "a": 0.8 }
            })
        })
        .collect();
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": stamp(ms), "frame_id": "map", "id": id, "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": false,
            "metadata": [], "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [], "lines": [], "triangles": [],
            "texts": [], "models": []
        }]
    })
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
            scene_update_schema(),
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
        let s = scene_update(0, "map", &[([1.0, 2.0, 3.0], true)], 0.1);
        assert_eq!(s["entities"][0]["cubes"].as_array().unwrap().len(), 1);
        let c = point_cloud(0, &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let data = base64::engine::general_purpose::STANDARD.decode(c["data"].as_str().unwrap()).unwrap();
        assert_eq!(data.len(), 2 * c["point_stride"].as_u64().unwrap() as usize);
        assert_eq!(f32::from_le_bytes(data[20..24].try_into().unwrap()), 6.0);
    }
}
