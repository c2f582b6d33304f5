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
    assert!(text.contains("the replayed maps are identical"), "{text}");
    // The library's typed result: a digest after every sweep, and at midnight and the end.
    let file = log.display().to_string();
    let r = twin::replay::replay_log(&events::mcap_log::read_log(&log).unwrap(), &file, None).unwrap();
    let sweeps: usize = r.robots.values().map(|x| x.sweeps).sum();
    assert_eq!(r.robots.keys().collect::<Vec<_>>(), ["/so", "/st"]);
    assert_eq!(
        r.digests_checked,
        sweeps + 2,
        "one digest per sweep, and each robot's at the end (one day: no midnight)"
    );
    assert!(sweeps > 10, "{sweeps} sweeps");
    assert!(text.contains(&format!("{} recorded map digests checked", r.digests_checked)), "{text}");
    let cfg =
        twin::experiment::Config::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/small.toml"))
            .unwrap();
    assert_eq!(r.header, twin::replay::RecordingHeader::of(&cfg), "the header is the run's");
    // Into maps whose components are chosen another way (the paper's plain order 2, no test).
    let m = log.parent().unwrap().join("order0.toml");
    std::fs::write(
        &m,
        "[map]\norigin = [-5.5, 1.0, -0.2]\nsize = [80, 60, 15]\nresolution = 0.2\ncomponents = \"plain\"\n",
    )
    .unwrap();
    let out = log.parent().unwrap().join("cmp-order0");
    let text = twin_ok(&[
        "replay",
        log.to_str().unwrap(),
        "--map-config",
        m.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(text.contains("sweeps replayed") && text.contains("map digests checked"), "{text}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("periods `day`, order 2, components `plain`"), "{report}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap();
    let all =
        |v: &serde_json::Value, robot: &str| v["robots"][robot]["days"].as_array().unwrap().last().unwrap().clone();
    for robot in ["/st", "/so"] {
        let a = all(&json, robot);
        assert_eq!(a["day"], "all");
        let n = a["recorded"]["observations"].as_u64().unwrap();
        assert!(n > 10_000, "{robot}: {n} observations scored");
        assert_eq!(a["recorded"]["observations"], a["other"]["observations"], "same geometry, same cells scored");
        for m in ["recorded", "other"] {
            let e = a[m]["error"].as_f64().unwrap();
            assert!(e > 0.0 && e < 0.5, "{robot} {m}: error {e}");
        }
        // The plain model is not the recorded one (components kept only where significant).
        assert_ne!(a["recorded"]["brier"], a["other"]["brier"], "{robot}");
    }
    // The same settings as recorded score the same, number for number.
    let same = log.parent().unwrap().join("same.toml");
    std::fs::write(&same, "[map]\norigin = [-5.5, 1.0, -0.2]\nsize = [80, 60, 15]\nresolution = 0.2\n").unwrap();
    let out2 = log.parent().unwrap().join("cmp-same");
    twin_ok(&[
        "replay",
        log.to_str().unwrap(),
        "--map-config",
        same.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    let json2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("replay.json")).unwrap()).unwrap();
    for robot in ["/st", "/so"] {
        let a = all(&json2, robot);
        assert_eq!(a["recorded"], a["other"], "{robot}");
        assert_eq!(json2["robots"][robot]["recorded_map"], json2["robots"][robot]["other_map"]);
    }
    // The same replay again: the same folder, byte for byte, but for its wall-clock timings.
    let out3 = log.parent().unwrap().join("cmp-order0-again");
    twin_ok(&["replay", log.to_str().unwrap(), "--map-config", m.to_str().unwrap(), "--out", out3.to_str().unwrap()]);
    same_folders(&out, &out3);
}

/// Two folders hold the same files with the same bytes, but for `timings.json`.
fn same_folders(a: &std::path::Path, b: &std::path::Path) {
    let names = |d: &std::path::Path| {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        v.sort();
        v
    };
    assert_eq!(names(a), names(b));
    for f in names(a).into_iter().filter(|f| f != "timings.json") {
        assert!(std::fs::read(a.join(&f)).unwrap() == std::fs::read(b.join(&f)).unwrap(), "{f} differs on a rerun");
    }
}

/// One range of one recorded sweep changed: the replay stops at that sweep's `map_updated`.
#[test]
fn a_changed_sweep_is_a_divergence_named_at_its_map_update() {
    use events::mcap_log::{read_log, Entry, McapLog};
    let log = recorded("replay-diverge");
    let recorded_log = read_log(&log).unwrap();
    let bad = log.parent().unwrap().join("changed.mcap");
    let mut out = McapLog::create(&bad).unwrap();
    for (name, values) in &recorded_log.metadata {
        if name != "twin" {
            out.write_metadata(name, values.clone()).unwrap();
        }
    }
    let mut st_sweeps = 0;
    for e in &recorded_log.entries {
        match e {
            Entry::Event { topic, event } => out.write(topic, event).unwrap(),
            Entry::Sweep { topic, at, sweep } => {
                let mut sweep = sweep.clone();
                if topic == "/st/sweeps" {
                    st_sweeps += 1;
                    if st_sweeps == 3 {
                        let r = sweep.ranges.iter().position(|&r| r > 500 && r < 3000).unwrap();
                        sweep.ranges[r] -= 300;
                    }
                }
                out.write_sweep(topic, *at, &sweep).unwrap();
            }
        }
    }
    out.finish().unwrap();
    let o = twin(&["replay", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a changed sweep replayed as identical");
    assert!(
        err.contains("changed.mcap") && err.contains("divergence") && err.contains("/st/events, map_updated"),
        "{err}"
    );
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
    // A byte flipped anywhere after the header (chunks, message indexes, the summary) is caught:
    // every section of the file carries a CRC.
    for k in 1..80 {
        let mut f = bytes.clone();
        let at = 40 + (f.len() - 48) * k / 80;
        f[at] ^= [0x01, 0x80, 0xff, 0x10][k % 4];
        let p = d.join(format!("flip{k}.mcap"));
        std::fs::write(&p, &f).unwrap();
        let out = twin(&["replay", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "byte {at} of {} flipped: accepted", f.len());
        assert!(!err.contains("panicked") && err.contains(&format!("flip{k}.mcap")), "{err}");
    }
    let text = d.join("text.mcap");
    std::fs::write(&text, "this is not an MCAP file").unwrap();
    let data = vendored().join("bad_mcap");
    for f in [cut, bad, text, data.join("rosbag2_talker_valid.mcap"), data.join("rosbag2_wrong_rmw_test_0.mcap")] {
        let out = twin(&["replay", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{} accepted", f.display());
        assert!(!err.contains("panicked"), "{}: {err}", f.display());
        let name = f.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(name), "{name}: {err}");
    }
}
