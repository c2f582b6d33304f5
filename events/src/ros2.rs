//! A replay source for ROS 2 bags recorded with `ros2 bag record -s mcap`, read without ROS:
//! depth images (`sensor_msgs/msg/Image`, 16UC1 millimetres or 32FC1 metres) with their
//! `sensor_msgs/msg/CameraInfo`, and point clouds (`sensor_msgs/msg/PointCloud2`), placed in a
//! target frame with `/tf` and `/tf_static` (`tf2_msgs/msg/TFMessage`). Messages are CDR
//! (decoded with `cdr-encoding`). Each frame becomes a [`Frame`]: a time, a sensor origin and the
//! points it saw, in the target frame.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{file}: {reason}")]
    File { file: String, reason: String },
    #[error("{file}: message {index} on {topic}: {reason}")]
    Message { file: String, topic: String, index: usize, reason: MessageError },
}

/// Why one message of a bag cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum MessageError {
    #[error("shorter than a CDR encapsulation header")]
    NoHeader,
    #[error("CDR encapsulation kind {0} is not plain CDR")]
    Encapsulation(u8),
    #[error("{0}")]
    Cdr(#[from] cdr_encoding::Error),
    #[error("schema `{0}` is not one this reader decodes")]
    Schema(String),
    #[error("a depth image before any camera info")]
    NoCameraInfo,
    #[error("no transform from frame `{frame}` towards `{target}`")]
    NoTransform { frame: String, target: String },
    #[error("the transforms from `{0}` loop")]
    TransformLoop(String),
    #[error("camera intrinsics fx = {fx}, fy = {fy}")]
    Intrinsics { fx: f64, fy: f64 },
    #[error("depth encoding `{0}` (16UC1 millimetres or 32FC1 metres expected)")]
    Encoding(String),
    #[error("{bytes} bytes for {width} × {height} pixels with a row step of {step}")]
    ImageSize { bytes: usize, width: usize, height: usize, step: usize },
    #[error("no `{0}` field")]
    NoField(String),
    #[error("field `{name}` of datatype {datatype}: FLOAT32 (7) or FLOAT64 (8) expected")]
    FieldType { name: String, datatype: u8 },
    #[error("field `{name}` at offset {offset} does not fit the point step {step}")]
    FieldOffset { name: String, offset: u32, step: usize },
    #[error("{bytes} bytes for {points} points of {step} bytes (row step {row_step})")]
    CloudSize { bytes: usize, points: usize, step: usize, row_step: u32 },
}

#[derive(Deserialize, Debug, Clone)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Deserialize, Debug, Clone)]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Deserialize, Debug)]
struct Image {
    header: Header,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    data: Vec<u8>,
}

#[derive(Deserialize, Debug)]
struct RegionOfInterest {
    _x_offset: u32,
    _y_offset: u32,
    _height: u32,
    _width: u32,
    _do_rectify: bool,
}

#[derive(Deserialize, Debug)]
struct CameraInfo {
    _header: Header,
    _height: u32,
    _width: u32,
    _distortion_model: String,
    _d: Vec<f64>,
    k: [f64; 9],
    _r: [f64; 9],
    _p: [f64; 12],
    _binning_x: u32,
    _binning_y: u32,
    _roi: RegionOfInterest,
}

#[derive(Deserialize, Debug, Clone, Copy)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Deserialize, Debug, Clone, Copy)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Deserialize, Debug, Clone, Copy)]
struct Transform {
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Deserialize, Debug, Clone)]
struct TransformStamped {
    header: Header,
    child_frame_id: String,
    transform: Transform,
}

#[derive(Deserialize, Debug)]
struct TfMessage {
    transforms: Vec<TransformStamped>,
}

#[derive(Deserialize, Debug)]
struct PointField {
    name: String,
    offset: u32,
    datatype: u8,
    _count: u32,
}

#[derive(Deserialize, Debug)]
struct PointCloud2 {
    header: Header,
    height: u32,
    width: u32,
    fields: Vec<PointField>,
    is_bigendian: bool,
    point_step: u32,
    row_step: u32,
    data: Vec<u8>,
    _is_dense: bool,
}

/// Decodes a CDR message (after its 4-byte encapsulation header).
fn cdr<'a, T: Deserialize<'a>>(data: &'a [u8]) -> Result<T, MessageError> {
    if data.len() < 4 {
        return Err(MessageError::NoHeader);
    }
    match data[1] {
        1 => {
            cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(&data[4..]).map(|r| r.0).map_err(MessageError::from)
        }
        0 => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(&data[4..]).map(|r| r.0).map_err(MessageError::from),
        k => Err(MessageError::Encapsulation(k)),
    }
}

/// A rigid transform: rotation (unit quaternion x, y, z, w) then translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub t: [f64; 3],
    pub q: [f64; 4],
}

impl Pose {
    pub const IDENTITY: Pose = Pose { t: [0.0; 3], q: [0.0, 0.0, 0.0, 1.0] };

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.q;
        // v + 2w (u × v) + 2 u × (u × v), u = (x, y, z).
        let u = [x, y, z];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        };
        let c1 = cross(u, p);
        let c2 = cross(u, c1);
        [0, 1, 2].map(|i| p[i] + 2.0 * w * c1[i] + 2.0 * c2[i] + self.t[i])
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn then(&self, other: &Pose) -> Pose {
        let (a, b) = (self.q, other.q);
        let q = [
            a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
            a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
            a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
            a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2],
        ];
        Pose { t: self.apply(other.t), q }
    }
}

/// One sensor frame in the target frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Nanoseconds of the message's header stamp.
    pub stamp_ns: i64,
    pub topic: String,
    pub origin: [f64; 3],
    pub points: Vec<[f64; 3]>,
    /// Pixels or points without a valid measurement.
    pub dropped: u64,
}

/// What was read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bag {
    pub frames: Vec<Frame>,
    pub messages_per_topic: BTreeMap<String, u64>,
    pub target_frame: String,
}

/// Which topics to use; `None`: the first of the right type found in the file.
#[derive(Clone, Debug, Default)]
pub struct Topics {
    pub depth: Option<String>,
    pub camera_info: Option<String>,
    pub cloud: Option<String>,
    /// The frame to place everything in; `None`: the root of the transform tree.
    pub target_frame: Option<String>,
}

/// Reads a ROS 2 bag in MCAP.
pub fn read_bag(path: &Path, topics: &Topics) -> Result<Bag, BagError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| BagError::File { file: file.clone(), reason: e.to_string() })?;
    read_bag_from(&bytes, &file, topics)
}

/// Reads a ROS 2 bag in MCAP from its bytes; `file` names it in errors.
#[expect(
    clippy::too_many_lines,
    reason = "one pass over the bag in its order: topics, the transform tree, then each frame"
)]
pub fn read_bag_from(bytes: &[u8], file: &str, topics: &Topics) -> Result<Bag, BagError> {
    let file = file.to_string();
    let ferr = |reason: String| BagError::File { file: file.clone(), reason };
    // Every CRC, and record lengths bounded, before anything is decoded.
    crate::mcap_log::check_crcs(bytes).map_err(|e| ferr(e.to_string()))?;
    let stream = mcap::MessageStream::new(bytes).map_err(|e| ferr(e.to_string()))?;
    let mut msgs = Vec::new();
    for (i, m) in stream.enumerate() {
        msgs.push(m.map_err(|e| ferr(format!("record {i}: {e}")))?);
    }
    // Channel types, and the topics to use.
    let mut types: BTreeMap<String, String> = BTreeMap::new();
    let mut bag = Bag::default();
    for m in &msgs {
        let name = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        types.entry(m.channel.topic.clone()).or_insert(name);
        *bag.messages_per_topic.entry(m.channel.topic.clone()).or_default() += 1;
    }
    let pick = |wanted: &Option<String>, ty: &str, flag: &str| -> Result<Option<String>, BagError> {
        match wanted {
            Some(t) => match types.get(t) {
                Some(found) if found == ty => Ok(Some(t.clone())),
                Some(found) => Err(ferr(format!("{flag} {t}: the topic holds {found}, not {ty}"))),
                None => Err(ferr(format!(
                    "{flag} {t}: no such topic (topics: {})",
                    types.keys().cloned().collect::<Vec<_>>().join(", ")
                ))),
            },
            None => Ok(types.iter().find(|(_, v)| *v == ty).map(|(k, _)| k.clone())),
        }
    };
    let depth = pick(&topics.depth, "sensor_msgs/msg/Image", "--depth-topic")?;
    let info = pick(&topics.camera_info, "sensor_msgs/msg/CameraInfo", "--info-topic")?;
    let cloud = pick(&topics.cloud, "sensor_msgs/msg/PointCloud2", "--cloud-topic")?;
    if depth.is_none() && cloud.is_none() {
        return Err(ferr(
            "no depth image (sensor_msgs/msg/Image) or point cloud (sensor_msgs/msg/PointCloud2) topic".into(),
        ));
    }
    if depth.is_some() && info.is_none() {
        return Err(ferr("depth images but no sensor_msgs/msg/CameraInfo topic to project them".into()));
    }
    let merr = |m: &mcap::Message, index: usize, reason: MessageError| BagError::Message {
        file: file.clone(),
        topic: m.channel.topic.clone(),
        index,
        reason,
    };
    // The transforms: parent and pose of every child frame (static ones, then the latest /tf).
    let mut tree: BTreeMap<String, (String, Pose)> = BTreeMap::new();
    for (i, m) in msgs.iter().enumerate() {
        if types.get(&m.channel.topic).map(String::as_str) == Some("tf2_msgs/msg/TFMessage") {
            let tf: TfMessage = cdr(&m.data).map_err(|r| merr(m, i, r))?;
            for t in tf.transforms {
                let r = t.transform.rotation;
                let v = t.transform.translation;
                tree.insert(
                    t.child_frame_id.trim_start_matches('/').to_string(),
                    (
                        t.header.frame_id.trim_start_matches('/').to_string(),
                        Pose { t: [v.x, v.y, v.z], q: [r.x, r.y, r.z, r.w] },
                    ),
                );
            }
        }
    }
    let target = if let Some(f) = &topics.target_frame {
        f.clone()
    } else {
        // The root: a parent that is nobody's child.
        let roots: Vec<&String> = tree.values().map(|(p, _)| p).filter(|p| !tree.contains_key(*p)).collect();
        roots.first().map_or_else(String::new, |r| (*r).clone())
    };
    bag.target_frame.clone_from(&target);
    let pose_of = |frame: &str| -> Result<Pose, MessageError> {
        let mut pose = Pose::IDENTITY;
        let mut f = frame.trim_start_matches('/').to_string();
        for _ in 0..64 {
            if f == target || (target.is_empty() && !tree.contains_key(&f)) {
                return Ok(pose);
            }
            let (parent, p) =
                tree.get(&f).ok_or_else(|| MessageError::NoTransform { frame: f.clone(), target: target.clone() })?;
            pose = p.then(&pose);
            f = parent.clone();
        }
        Err(MessageError::TransformLoop(frame.into()))
    };
    let mut k: Option<[f64; 9]> = None;
    for (i, m) in msgs.iter().enumerate() {
        let topic = &m.channel.topic;
        if Some(topic) == info.as_ref() {
            let ci: CameraInfo = cdr(&m.data).map_err(|r| merr(m, i, r))?;
            k = Some(ci.k);
        } else if Some(topic) == depth.as_ref() {
            let img: Image = cdr(&m.data).map_err(|r| merr(m, i, r))?;
            let k = k.ok_or_else(|| merr(m, i, MessageError::NoCameraInfo))?;
            let pose = pose_of(&img.header.frame_id).map_err(|r| merr(m, i, r))?;
            bag.frames.push(project(&img, &k, &pose, topic).map_err(|r| merr(m, i, r))?);
        } else if Some(topic) == cloud.as_ref() {
            let pc: PointCloud2 = cdr(&m.data).map_err(|r| merr(m, i, r))?;
            let pose = pose_of(&pc.header.frame_id).map_err(|r| merr(m, i, r))?;
            bag.frames.push(cloud_points(&pc, &pose, topic).map_err(|r| merr(m, i, r))?);
        }
    }
    Ok(bag)
}

/// Decodes one message of a schema this reader knows (`sensor_msgs/msg/Image`, `CameraInfo`,
/// `PointCloud2`, `tf2_msgs/msg/TFMessage`) from its CDR bytes, as [`read_bag_from`] does:
/// images are projected through the intrinsics `k`, clouds read in their own frame. A frame for
/// images and clouds, `None` for the others; an error for bytes that do not decode.
pub fn decode_message(schema: &str, data: &[u8], k: &[f64; 9]) -> Result<Option<Frame>, MessageError> {
    match schema {
        "sensor_msgs/msg/Image" => project(&cdr::<Image>(data)?, k, &Pose::IDENTITY, "").map(Some),
        "sensor_msgs/msg/PointCloud2" => cloud_points(&cdr::<PointCloud2>(data)?, &Pose::IDENTITY, "").map(Some),
        "sensor_msgs/msg/CameraInfo" => cdr::<CameraInfo>(data).map(|_| None),
        "tf2_msgs/msg/TFMessage" => cdr::<TfMessage>(data).map(|_| None),
        s => Err(MessageError::Schema(s.into())),
    }
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

/// Back-projects a depth image through the pinhole intrinsics `k` into the target frame.
fn project(img: &Image, k: &[f64; 9], pose: &Pose, topic: &str) -> Result<Frame, MessageError> {
    let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
    if !(fx > 0.0 && fy > 0.0) {
        return Err(MessageError::Intrinsics { fx, fy });
    }
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let bpp = match img.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        e => return Err(MessageError::Encoding(e.into())),
    };
    if step < w * bpp || img.data.len() < step * h {
        return Err(MessageError::ImageSize { bytes: img.data.len(), width: w, height: h, step });
    }
    let mut points = Vec::with_capacity(w * h);
    let mut dropped = 0;
    for v in 0..h {
        for u in 0..w {
            let o = v * step + u * bpp;
            let b = &img.data[o..o + bpp];
            let d = if bpp == 2 {
                let raw = if img.is_bigendian != 0 {
                    u16::from_be_bytes([b[0], b[1]])
                } else {
                    u16::from_le_bytes([b[0], b[1]])
                };
                raw as f64 / 1000.0
            } else {
                let raw = [b[0], b[1], b[2], b[3]];
                (if img.is_bigendian != 0 { f32::from_be_bytes(raw) } else { f32::from_le_bytes(raw) }) as f64
            };
            if !(d.is_finite() && d > 0.0) {
                dropped += 1;
                continue;
            }
            let p = [(u as f64 - cx) * d / fx, (v as f64 - cy) * d / fy, d];
            points.push(pose.apply(p));
        }
    }
    Ok(Frame { stamp_ns: stamp_ns(&img.header), topic: topic.into(), origin: pose.apply([0.0; 3]), points, dropped })
}

/// The x, y, z fields of a point cloud (FLOAT32 or FLOAT64), in the target frame.
fn cloud_points(pc: &PointCloud2, pose: &Pose, topic: &str) -> Result<Frame, MessageError> {
    let field = |n: &str| pc.fields.iter().find(|f| f.name == n).ok_or_else(|| MessageError::NoField(n.into()));
    let (fx, fy, fz) = (field("x")?, field("y")?, field("z")?);
    let size = |f: &PointField| match f.datatype {
        7 => Ok(4),
        8 => Ok(8),
        t => Err(MessageError::FieldType { name: f.name.clone(), datatype: t }),
    };
    let step = pc.point_step as usize;
    for f in [fx, fy, fz] {
        if f.offset as usize + size(f)? > step {
            return Err(MessageError::FieldOffset { name: f.name.clone(), offset: f.offset, step });
        }
    }
    let n = pc.width as usize * pc.height as usize;
    if pc.row_step as usize != pc.width as usize * step && pc.height > 1 || pc.data.len() < n * step {
        return Err(MessageError::CloudSize { bytes: pc.data.len(), points: n, step, row_step: pc.row_step });
    }
    let read = |o: usize, f: &PointField| -> f64 {
        let o = o + f.offset as usize;
        if f.datatype == 7 {
            let b = [pc.data[o], pc.data[o + 1], pc.data[o + 2], pc.data[o + 3]];
            (if pc.is_bigendian { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }) as f64
        } else {
            let b: [u8; 8] = pc.data[o..o + 8].try_into().unwrap();
            if pc.is_bigendian {
                f64::from_be_bytes(b)
            } else {
                f64::from_le_bytes(b)
            }
        }
    };
    let mut points = Vec::with_capacity(n);
    let mut dropped = 0;
    for i in 0..n {
        let o = i * step;
        let p = [read(o, fx), read(o, fy), read(o, fz)];
        if p.iter().all(|v| v.is_finite()) {
            points.push(pose.apply(p));
        } else {
            dropped += 1;
        }
    }
    Ok(Frame { stamp_ns: stamp_ns(&pc.header), topic: topic.into(), origin: pose.apply([0.0; 3]), points, dropped })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_compose() {
        // 90° about z, then 1 m up.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let rot = Pose { t: [0.0; 3], q: [0.0, 0.0, s, s] };
        let up = Pose { t: [0.0, 0.0, 1.0], q: [0.0, 0.0, 0.0, 1.0] };
        let p = up.then(&rot).apply([1.0, 0.0, 0.0]);
        assert!((p[0]).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12 && (p[2] - 1.0).abs() < 1e-12, "{p:?}");
    }
}
