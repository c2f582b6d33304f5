//! `twin replay`: a recorded run replays into identical maps; other map settings replay too; a
//! damaged, truncated or foreign log is refused with the file named, without a panic.

mod common;
use common::*;

fn recorded(name: &str) -> std::path::PathBuf {
    let d = scratch(name);
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/small.toml");
    let out = d.join("run");
    twin_ok(&["run", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    out.join("run.mcap")
}

#[test]
fn a_recorded_run_replays_into_identical_maps() {
    let log = recorded("replay-ok");
    let text = twin_ok(&["replay", log.to_str().unwrap()]);
    assert!(text.contains("map digests checked: the replayed maps are identical"), "{text}");
    assert!(text.contains("/st: ") && text.contains("/so: "), "{text}");
    // Into maps of another order.
    let m = log.parent().unwrap().join("order0.toml");
    std::fs::write(&m, "[map]\norigin = [-5.5, 1.0, -0.2]\nsize = [80, 60, 15]\nresolution = 0.2\norder = 0\n")
        .unwrap();
    let text = twin_ok(&["replay", log.to_str().unwrap(), "--map-config", m.to_str().unwrap()]);
    assert!(text.contains("sweeps replayed"), "{text}");
}

#[test]
fn damaged_truncated_and_foreign_logs_are_refused() {
    let log = recorded("replay-bad");
    let bytes = std::fs::read(&log).unwrap();
    let d = log.parent().unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0xff;
    let bad = d.join("flipped.mcap");
    std::fs::write(&bad, &flipped).unwrap();
    let text = d.join("text.mcap");
    std::fs::write(&text, "this is not an MCAP file").unwrap();
    let data = data_dir().join("bad_mcap");
    for f in [cut, bad, text, data.join("rosbag2_talker_valid.mcap"), data.join("rosbag2_wrong_rmw_test_0.mcap")] {
        let out = twin(&["replay", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{} accepted", f.display());
        assert!(!err.contains("panicked"), "{}: {err}", f.display());
        let name = f.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(name), "{name}: {err}");
    }
}
