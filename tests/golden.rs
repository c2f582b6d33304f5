//! The golden recording: rerunning `recordings/small.toml` must give `recordings/small/run.mcap`,
//! event for event and byte for byte. After a deliberate change of behaviour, `make golden`.

mod common;
use common::*;
use events::mcap_log::{read_log, Entry};

#[test]
fn the_small_run_matches_its_recording() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let golden = root.join("recordings/small/run.mcap");
    let d = scratch("golden");
    let out = d.join("run");
    twin_ok(&["run", "--config", root.join("recordings/small.toml").to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let (now, then) = (read_log(&out.join("run.mcap")).unwrap(), read_log(&golden).unwrap());
    // First the decoded stream, for a message that says what changed.
    for (i, (a, b)) in now.entries.iter().zip(&then.entries).enumerate() {
        let what = |e: &Entry| match e {
            Entry::Event { topic, event } => format!("{topic}: {event:?}"),
            Entry::Sweep { topic, at, sweep } => {
                format!("{topic} at {at}: sweep of {} rays from {:?}", sweep.ranges.len(), sweep.origin)
            }
        };
        assert!(
            a == b,
            "message {i} differs from the recording (make golden if the change is meant):\n now: {}\n was: {}",
            what(a),
            what(b)
        );
    }
    assert_eq!(
        now.entries.len(),
        then.entries.len(),
        "message count differs from the recording (make golden if meant)"
    );
    assert_eq!(now.metadata, then.metadata);
    // Then the bytes.
    assert!(
        std::fs::read(out.join("run.mcap")).unwrap() == std::fs::read(&golden).unwrap(),
        "same messages, different bytes"
    );
    // And the recording replays into identical maps.
    let text = twin_ok(&["replay", golden.to_str().unwrap()]);
    assert!(text.contains("the replayed maps are identical"), "{text}");
}
