//! `twin demo` end to end on a small grid: it runs, it is deterministic (byte-identical saved
//! maps), and bad configuration is rejected with the key named.

mod common;
use common::*;

const SMALL: &str = "[map]\nsize = [80, 60, 15]\nresolution = 0.2\n";

fn demo(dir: &std::path::Path, config: &str) -> std::process::Output {
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, config).unwrap();
    let out = dir.join("out");
    twin(&["demo", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--days", "2", "--rays", "4000"])
}

#[test]
fn demo_runs_predicts_and_is_deterministic() {
    let (a, b) = (scratch("demo-a"), scratch("demo-b"));
    let (oa, ob) = (demo(&a, SMALL), demo(&b, SMALL));
    assert!(oa.status.success(), "{}", String::from_utf8_lossy(&oa.stderr));
    assert!(ob.status.success());
    let text = String::from_utf8_lossy(&oa.stdout);
    assert!(text.contains("predicted occupancy on Wednesday"), "{text}");
    assert!(text.contains("digest") && text.contains("matches"), "{text}");
    let ma = std::fs::read(a.join("out/map.t4d")).unwrap();
    let mb = std::fs::read(b.join("out/map.t4d")).unwrap();
    assert!(ma.len() > 1000);
    assert!(ma == mb, "two runs of the same configuration saved different maps");
    let strip = |o: &std::process::Output, d: &std::path::Path| {
        String::from_utf8_lossy(&o.stdout).replace(d.to_str().unwrap(), "DIR")
    };
    assert_eq!(strip(&oa, &a), strip(&ob, &b));
}

#[test]
fn bad_config_names_the_key() {
    let d = scratch("demo-bad");
    for (cfg, key) in [
        ("[map]\nresolution = -0.1\n", "map.resolution"),
        ("[map]\norder = 30\n", "map.order"),
        ("[map]\nperiods = \"1d/0\"\n", "map.periods"),
        ("[sensor]\nrange = 0.0\n", "sensor.range"),
        ("[map]\nresolutoin = 0.1\n", "resolutoin"),
    ] {
        let out = demo(&d, cfg);
        assert!(!out.status.success(), "{cfg} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(key) && err.contains("config.toml"), "{cfg}: {err}");
    }
}
