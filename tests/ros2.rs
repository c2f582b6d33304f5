//! `twin replay --ros2` on the real Kinect bag (three depth frames, the camera 1.2 m up, looking
//! along +x of `map`): the points land where the camera saw them, the map is built and reported;
//! wrong topics and foreign bags are refused with the file named.

mod common;
use common::*;

#[test]
fn the_kinect_bag_lands_where_the_camera_saw_it() {
    let bag = vendored().join("recorded/kinect_depth_ros2.mcap");
    let b = events::ros2::read_bag(&bag, &Default::default()).unwrap();
    assert_eq!(b.target_frame, "map");
    assert_eq!(b.frames.len(), 3);
    for (k, f) in b.frames.iter().enumerate() {
        // The camera: at the origin of base_link, 1.2 m up.
        assert!(f.origin.iter().zip([0.0, 0.0, 1.2]).all(|(a, b)| (a - b).abs() < 1e-9), "{:?}", f.origin);
        assert!(f.points.len() > 250_000, "{} points", f.points.len());
        // In front of it (the depths run 0.67-1.71 m), within its field of view (fx = fy = 525,
        // 640 × 480 pixels: x/z up to 320/525 across, 240/525 up and down).
        for p in &f.points {
            assert!(p[0] > 0.6 && p[0] < 1.75, "{p:?}");
            assert!(p[1].abs() <= p[0] * 320.0 / 525.0 + 1e-9, "{p:?}");
            assert!((p[2] - 1.2).abs() <= p[0] * 240.0 / 525.0 + 1e-9, "{p:?}");
        }
        // The first image's centre pixel (the principal point) looked straight ahead, at 854 mm.
        if k == 0 {
            let centre: Vec<_> = f.points.iter().filter(|p| p[1].abs() < 1e-9 && (p[2] - 1.2).abs() < 1e-9).collect();
            assert_eq!(centre.len(), 1);
            assert!((centre[0][0] - 0.854).abs() < 1e-9, "{:?}", centre[0]);
        }
    }
    let out = scratch("ros2").join("out");
    twin_ok(&["replay", "--ros2", bag.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("replay.json")).unwrap()).unwrap();
    assert_eq!(report["sweeps_integrated"], 3);
    assert_eq!(report["messages_per_topic"]["/camera/depth/image_raw"], 3);
    assert!(report["cells_occupied"].as_u64().unwrap() > 500 && report["points_used"].as_u64().unwrap() > 750_000);
    assert!(out.join("map.t4d").exists() && out.join("run.mcap").exists());
    assert!(std::fs::metadata(out.join("run.rrd")).unwrap().len() > 10_000, "run.rrd written");
    // The log holds the replay's events, and its digest is the saved map's.
    let events = events::mcap_log::read_events(&out.join("run.mcap")).unwrap();
    let count =
        |kind: &str| events.iter().filter(|(t, e)| t == "/ros2/events" && format!("{e:?}").starts_with(kind)).count();
    assert_eq!((count("SweepTaken"), count("MapUpdated"), count("MapDigest")), (3, 3, 1));
    let map = twin::map::store::load(&out.join("map.t4d")).unwrap();
    let digest = events.iter().find_map(|(_, e)| match e {
        events::Event::MapDigest { digest, .. } => Some(*digest),
        _ => None,
    });
    assert_eq!(digest, Some(map.digest()));
}

#[test]
fn wrong_topics_and_foreign_bags_are_refused() {
    let data = vendored();
    let bag = data.join("recorded/kinect_depth_ros2.mcap");
    let out = twin(&[
        "replay",
        "--ros2",
        bag.to_str().unwrap(),
        "--depth-topic",
        "/nope",
        "--out",
        scratch("ros2-bad").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("kinect_depth_ros2.mcap") && err.contains("/nope"), "{err}");
    let out = twin(&["replay", "--ros2", bag.to_str().unwrap(), "--depth-topic", "/tf_static"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("not sensor_msgs/msg/Image"));
    // The real bag damaged: cut, or a byte flipped here and there.
    let bytes = std::fs::read(&bag).unwrap();
    let d = scratch("ros2-damaged");
    for k in 1..24 {
        let mut f = if k == 1 { bytes[..bytes.len() / 2].to_vec() } else { bytes.clone() };
        if k > 1 {
            let at = 40 + (f.len() - 48) * k / 24;
            f[at] ^= [0x01, 0x80, 0xff][k % 3];
        }
        let p = d.join(format!("kinect{k}.mcap"));
        std::fs::write(&p, &f).unwrap();
        let out = twin(&["replay", "--ros2", p.to_str().unwrap(), "--out", d.join("out").to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "damaged bag {k} accepted");
        assert!(err.contains(&format!("kinect{k}.mcap")) && !err.contains("panicked"), "{err}");
    }
    for f in ["bad_mcap/rosbag2_talker_valid.mcap", "bad_mcap/rosbag2_wrong_rmw_test_0.mcap"] {
        let out = twin(&[
            "replay",
            "--ros2",
            data.join(f).to_str().unwrap(),
            "--out",
            scratch("ros2-foreign").to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(f.rsplit('/').next().unwrap()) && !err.contains("panicked"),
            "{err}"
        );
    }
}
