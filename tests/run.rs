//! `twin run` end to end on a small configuration: deterministic (byte-identical events and maps
//! for the same seed, different for another), the real activity database accepted, bad
//! configuration refused with the key named.

mod common;
use common::*;

const SMALL: &str = "[experiment]\ndays = 1\nallotted_every_slots = 8\ntours_per_day = 6\n\n[planner]\ngoals = 3\n\n[robot.sensor]\nrays = 5000\n\n[map]\norigin = [-5.5, 1.0, -0.2]\nsize = [80, 60, 15]\nresolution = 0.2\n";

fn run_in(dir: &std::path::Path, config: &str, extra: &[&str]) -> std::process::Output {
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, config).unwrap();
    let out = dir.join("out");
    let mut args = vec!["run", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    twin(&args)
}

#[test]
fn a_day_is_deterministic_and_depends_on_the_seed() {
    let (a, b, c) = (scratch("run-a"), scratch("run-b"), scratch("run-c"));
    for (d, extra) in [(&a, vec![]), (&b, vec![]), (&c, vec!["--seed", "2"])] {
        let o = run_in(d, SMALL, &extra);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let read = |d: &std::path::Path, f: &str| std::fs::read(d.join("out").join(f)).unwrap();
    for f in ["run.mcap", "events_st.json", "events_so.json", "map_st.t4d", "map_so.t4d", "errors.csv", "tours.csv"] {
        assert!(read(&a, f) == read(&b, f), "same seed, different {f}");
    }
    assert!(read(&a, "events_st.json") != read(&c, "events_st.json"), "another seed, the same day");
    for f in [
        "report.md",
        "summary.json",
        "model_error.png",
        "changes_per_tour.png",
        "tours_by_hour.png",
        "tours_by_hour.csv",
    ] {
        assert!(!read(&a, f).is_empty(), "{f} missing");
    }
    let summary: serde_json::Value = serde_json::from_slice(&read(&a, "summary.json")).unwrap();
    assert_eq!(summary["days"].as_array().unwrap().len(), 1);
    assert!(summary["days"][0]["st"]["error"].as_f64().unwrap() > 0.0);
    assert_eq!(summary["seeds"], serde_json::json!([1]));
    let ids: Vec<&str> = summary["claims"].as_array().unwrap().iter().map(|c| c["id"].as_str().unwrap()).collect();
    assert_eq!(
        ids[..6],
        ["error_day1", "error_day2", "error_days_3_5", "changes_days_3_5", "table1", "tours_afternoon"]
    );
    for c in summary["claims"].as_array().unwrap() {
        assert_eq!(c["verdict"], "not comparable", "one day, one seed: {c}");
        assert!(c["paper"].is_string() && c["reason"].is_string() && c.get("p_value").is_some(), "{c}");
    }
    assert_eq!(summary["figures"]["so"]["table1"].as_array().unwrap().len(), 6);
    // No wall clock in what a rerun must give again: it is in timings.json. Every other file of
    // the folder is the same bytes (the Rerun file's row ids carry wall time: `make clients`
    // checks its content).
    assert!(!read(&a, "timings.json").is_empty());
    let mut files: Vec<String> =
        std::fs::read_dir(a.join("out")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    files.sort();
    for f in files.iter().filter(|f| *f != "timings.json" && *f != "run.rrd") {
        assert!(read(&a, f) == read(&b, f), "same seed, different {f}");
    }
    // The MCAP log holds every event of both robots, in time order.
    let logged = events::mcap_log::read_events(&a.join("out/run.mcap")).unwrap();
    let st: Vec<events::Event> = logged.iter().filter(|(t, _)| t == "/st/events").map(|(_, e)| e.clone()).collect();
    let st_json: Vec<events::Event> = serde_json::from_slice(&read(&a, "events_st.json")).unwrap();
    assert_eq!(st, st_json);
    assert!(logged.iter().any(|(t, _)| t == "/so/events"));
    assert!(logged.windows(2).all(|w| w[0].1.time() <= w[1].1.time()));
    let events: serde_json::Value = serde_json::from_slice(&read(&a, "events_st.json")).unwrap();
    let n = |kind: &str| events.as_array().unwrap().iter().filter(|e| e["event"] == kind).count();
    assert_eq!(n("slot_started"), 96);
    assert!(n("sweep_taken") > 10 && n("docked") == 6, "{} sweeps, {} dockings", n("sweep_taken"), n("docked"));
    assert_eq!((n("schedule_made"), n("plan_made")), (1, 6));
}

#[test]
fn timings_give_the_maps_heap_at_each_midnight_and_at_the_end() {
    // Two days: the midnight between them (both robots there), then the run's end, whose figures
    // are the summary's own (`runs.<robot>.map_bytes`). The maps only grow in two days.
    let d = scratch("run-maps-along");
    let o = run_in(&d, &SMALL.replace("days = 1", "days = 2"), &["--logs", "none"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json = |f: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("out").join(f)).unwrap()).unwrap()
    };
    let (timings, summary) = (json("timings.json"), json("summary.json"));
    let maps = timings["maps_along"].as_array().expect("maps_along");
    let days: Vec<i64> = maps.iter().map(|m| m["days"].as_i64().unwrap()).collect();
    assert_eq!(days, [1, 2], "{maps:?}");
    for robot in ["st", "so"] {
        let end = summary["runs"][robot]["map_bytes"].as_f64().unwrap() / 1e6;
        assert_eq!(maps[1][format!("{robot}_mb")].as_f64().unwrap(), end, "{robot}: the end is the summary's");
        let first = maps[0][format!("{robot}_mb")].as_f64().unwrap();
        assert!(first > 0.0 && first <= end, "{robot}: {first} MB at the midnight, {end} MB at the end");
    }
    let sum = maps[1]["st_mb"].as_f64().unwrap() + maps[1]["so_mb"].as_f64().unwrap();
    assert!((maps[1]["mb"].as_f64().unwrap() - sum).abs() < 1e-6);
}

/// `--seeds`: each seed's folder is what a single run of that seed writes, byte for byte (but
/// for its wall-clock timings and the Rerun file's row ids), and the aggregate's figures are the
/// seeds' own.
#[test]
fn seeds_run_as_single_runs_and_aggregate_their_figures() {
    let (one, many) = (scratch("seeds-one"), scratch("seeds-many"));
    let o = run_in(&one, SMALL, &["--seed", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run_in(&many, SMALL, &["--seeds", "1..2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = one.join("out");
    let b = many.join("out/seed-2");
    let mut files: Vec<String> =
        std::fs::read_dir(&a).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    files.sort();
    assert!(files.len() > 15, "{files:?}");
    for f in &files {
        if f == "timings.json" || f == "run.rrd" {
            continue;
        }
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "seed-2/{f} differs from a single run's"
        );
    }
    let agg: serde_json::Value =
        serde_json::from_slice(&std::fs::read(many.join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(agg["seeds"], serde_json::json!([1, 2]));
    for (k, seed) in [1, 2].into_iter().enumerate() {
        let own: serde_json::Value =
            serde_json::from_slice(&std::fs::read(many.join(format!("out/seed-{seed}/summary.json"))).unwrap())
                .unwrap();
        assert_eq!(agg["figures"][k], own["figures"], "seed {seed}");
    }
    // Day 1 over two seeds: its claim is judged (a paired test of two differences).
    let c = agg["claims"].as_array().unwrap().iter().find(|c| c["id"] == "error_day1").unwrap();
    assert!(c["p_value"].as_f64().is_some() && c["verdict"] != "not comparable", "{c}");
    let ours = c["ours"]["mean"].as_f64().unwrap();
    let d: Vec<f64> = (0..2)
        .map(|k| {
            agg["figures"][k]["st"]["error"][0].as_f64().unwrap()
                - agg["figures"][k]["so"]["error"][0].as_f64().unwrap()
        })
        .collect();
    assert!((ours - f64::midpoint(d[0], d[1])).abs() < 1e-12, "{ours} {d:?}");
    assert!(many.join("out/report.md").exists() && many.join("out/model_error.png").exists());
}

#[test]
fn one_shared_map_runs_both_strategies() {
    let d = scratch("shared");
    let cfg = SMALL.replace("[experiment]\n", "[experiment]\nshared_map = true\n");
    let o = run_in(&d, &cfg, &[]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--logs none"));
    let o = run_in(&d, &cfg, &["--logs", "none"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(s["conditions"]["shared_map"], true);
    // One map: both strategies observed the same cells.
    assert_eq!(s["runs"]["st"]["cells_observed"], s["runs"]["so"]["cells_observed"]);
    assert!(s["runs"]["st"]["tours"].as_u64().unwrap() > 0 && s["runs"]["so"]["tours"].as_u64().unwrap() > 0);
}

#[test]
fn the_real_activity_database_drives_the_office() {
    let d = scratch("run-ww");
    let ww = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("twin/data/witham_wharf/ww_july.txt");
    let o = run_in(&d, SMALL, &["--activity", ww.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ww_july.txt"));
}

#[test]
fn bad_configuration_is_refused_with_the_key() {
    let d = scratch("run-bad");
    for (cfg, key) in [
        ("[robot]\ndock_s = -3.0\n", "robot.dock_s"),
        ("[robot]\nspeed = 0.0\n", "robot.speed"),
        ("[map]\norigin = [0.0, 0.0, 0.0]\n", "map.size"),
    ] {
        let o = run_in(&d, cfg, &[]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key) && err.contains("config.toml"), "{cfg}: {err}");
    }
    let bad_ww = d.join("bad.txt");
    std::fs::write(&bad_ww, "0 0 1\n").unwrap();
    let o = run_in(&d, SMALL, &["--activity", bad_ww.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("bad.txt:1: 3 values"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn the_log_is_the_same_on_one_thread_and_on_two() {
    let (a, b) = (scratch("threads-1"), scratch("threads-2"));
    for (d, n) in [(&a, 1), (&b, 2)] {
        let o = run_in(d, &format!("{SMALL}\n[robot]\nthreads = {n}\n"), &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let read = |d: &std::path::Path| std::fs::read(d.join("out/run.mcap")).unwrap();
    assert!(read(&a) == read(&b), "1 and 2 threads gave different logs");
}
