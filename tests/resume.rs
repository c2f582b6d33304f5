//! `twin run --resume`: a run killed with SIGKILL during its second day goes on from its
//! checkpoint, and its folder is then what the run uninterrupted writes, file for file (the Rerun
//! recording by content: `tests/resume.sh`, run by CI with the official `rerun`); a damaged
//! checkpoint is refused in one line and nothing of the stopped run is lost.

mod common;
use common::*;
use std::path::Path;

const SMALL3: &str = "[experiment]\ndays = 3\nallotted_every_slots = 8\ntours_per_day = 6\n\n[planner]\ngoals = 3\n\n[robot.sensor]\nrays = 5000\n\n[map]\norigin = [-5.5, 1.0, -0.2]\nsize = [80, 60, 15]\nresolution = 0.2\n";

fn files(d: &Path) -> Vec<String> {
    let mut f: Vec<String> =
        std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    f.sort();
    f
}

/// Starts the run into `out` and kills it (SIGKILL) as soon as its first checkpoint is there.
fn killed_after_first_midnight(cfg: &Path, out: &Path, logs: &str) {
    let ckpt = out.join("checkpoint.bin");
    let args = ["run", "--config", cfg.to_str().unwrap(), "--logs", logs, "--out", out.to_str().unwrap()];
    let mut child = started_until(&args, std::process::Stdio::null(), &ckpt);
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "killed, not finished");
    let c = twin::experiment::checkpoint::read(&ckpt).unwrap();
    assert!(c.day >= 1 && c.day < 3, "a checkpoint at a midnight inside the run: day {}", c.day);
}

#[test]
fn a_run_killed_in_its_second_day_resumes_to_the_same_files() {
    for logs in ["all", "none"] {
        let d = scratch(&format!("resume-{logs}"));
        let cfg = d.join("small3.toml");
        std::fs::write(&cfg, SMALL3).unwrap();
        let (whole, cut) = (d.join("whole"), d.join("cut"));
        twin_ok(&["run", "--config", cfg.to_str().unwrap(), "--logs", logs, "--out", whole.to_str().unwrap()]);
        killed_after_first_midnight(&cfg, &cut, logs);
        if logs == "all" {
            // A damaged checkpoint: refused in one line, the stopped run's files untouched.
            let ckpt = cut.join("checkpoint.bin");
            let good = std::fs::read(&ckpt).unwrap();
            let mut bad = good.clone();
            let k = bad.len() / 2;
            bad[k] ^= 0x40;
            std::fs::write(&ckpt, &bad).unwrap();
            let before: Vec<(String, Vec<u8>)> =
                files(&cut).into_iter().map(|f| (f.clone(), std::fs::read(cut.join(&f)).unwrap())).collect();
            let o = twin(&["run", "--resume", cut.to_str().unwrap()]);
            let e = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success() && e.trim_end().lines().count() == 1, "{e}");
            assert!(e.contains("checkpoint.bin: the checksum does not match"), "{e}");
            let after: Vec<(String, Vec<u8>)> =
                files(&cut).into_iter().map(|f| (f.clone(), std::fs::read(cut.join(&f)).unwrap())).collect();
            assert!(before == after, "a refused resume changed the folder");
            std::fs::write(&ckpt, &good).unwrap();
        }
        let text = twin_ok(&["run", "--resume", cut.to_str().unwrap()]);
        assert!(text.contains("resumed and finished"), "{text}");
        assert_eq!(files(&whole), files(&cut), "logs {logs}: the same files (no checkpoint or journal left)");
        for f in files(&whole).iter().filter(|f| *f != "timings.json" && *f != "run.rrd") {
            assert!(
                std::fs::read(whole.join(f)).unwrap() == std::fs::read(cut.join(f)).unwrap(),
                "logs {logs}: {f} differs after the resume"
            );
        }
    }
}

/// Every file of `a` and `b` the same (the Rerun recording by content: `tests/resume.sh`).
fn same_files(a: &Path, b: &Path, what: &str) {
    assert_eq!(files(a), files(b), "{what}: the same files (no checkpoint or journal left)");
    for f in files(a).iter().filter(|f| *f != "timings.json" && *f != "run.rrd") {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{what}: {f} differs");
    }
}

/// A checkpoint every 6 simulated hours; SIGTERM just after the first: the run checkpoints at
/// the next slot start (not at a midnight), exits 75 saying how to resume, and `--resume` gives
/// the uninterrupted run's files.
#[test]
fn sigterm_checkpoints_where_the_run_stands_and_the_resume_is_the_whole_run() {
    for logs in ["all", "none"] {
        let d = scratch(&format!("sigterm-{logs}"));
        let cfg = d.join("small3.toml");
        std::fs::write(&cfg, SMALL3).unwrap();
        let (whole, cut) = (d.join("whole"), d.join("cut"));
        let args = |out: &Path| {
            let (c, o) = (cfg.to_str().unwrap().to_string(), out.to_str().unwrap().to_string());
            ["run", "--config", &c, "--logs", logs, "--checkpoint-hours", "6", "--out", &o].map(String::from)
        };
        twin_ok(&args(&whole).iter().map(String::as_str).collect::<Vec<_>>());
        let ckpt = cut.join("checkpoint.bin");
        let child = started_until(&args(&cut), std::process::Stdio::piped(), &ckpt);
        let first = twin::experiment::checkpoint::read(&ckpt).unwrap();
        assert!(first.slot.is_multiple_of(24) && first.every_slots == 24, "every 6 h: slot {}", first.slot);
        let kill = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
        assert!(kill.success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(75), "{err}");
        assert!(err.contains("stopped on request at") && err.contains("twin run --resume"), "{err}");
        let c = twin::experiment::checkpoint::read(&ckpt).unwrap();
        assert!(c.slot > first.slot, "the stop's checkpoint, at slot {}, after the first at {}", c.slot, first.slot);
        assert_eq!(c.day, c.slot / 96, "the midnights before it");
        twin_ok(&["run", "--resume", cut.to_str().unwrap()]);
        same_files(&whole, &cut, &format!("logs {logs}, stopped at slot {}", c.slot));
    }
}

#[test]
fn a_checkpoint_interval_that_is_not_whole_slots_is_refused() {
    let o = twin(&["run", "--checkpoint-hours", "0.3", "--days", "1", "--out", scratch("every").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--checkpoint-hours 0.3: expected 0"), "{err}");
}

#[test]
fn a_checkpoint_of_another_program_or_none_is_one_clear_line() {
    let d = scratch("resume-bad");
    let e = twin(&["run", "--resume", d.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success() && err.contains("checkpoint.bin") && err.contains("no checkpoint"), "{err}");
    let mut c = twin::experiment::checkpoint::Checkpoint {
        program: "twin 0.0.1".into(),
        config: String::new(),
        logs: "none".into(),
        view_stride: 20,
        every_slots: 96,
        slot: 96,
        day: 1,
        items: 0,
        robots: Vec::new(),
        records_len: 0,
        scores: Vec::new(),
    };
    twin::experiment::checkpoint::write(&d.join("checkpoint.bin"), &c).unwrap();
    let e = twin(&["run", "--resume", d.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(err.trim_end().lines().count() == 1 && err.contains("written by twin 0.0.1"), "{err}");
    c.program = twin::experiment::checkpoint::PROGRAM.into();
    let mut bytes = Vec::new();
    twin::experiment::checkpoint::write(&d.join("checkpoint.bin"), &c).unwrap();
    bytes.extend(std::fs::read(d.join("checkpoint.bin")).unwrap());
    // A version this program does not read (the one before its own).
    let old = twin::experiment::checkpoint::VERSION - 1;
    bytes[8..12].copy_from_slice(&old.to_le_bytes());
    std::fs::write(d.join("checkpoint.bin"), &bytes).unwrap();
    let e = twin(&["run", "--resume", d.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&e.stderr);
    let want = format!(
        "checkpoint format version {old}; this program reads version {}",
        twin::experiment::checkpoint::VERSION
    );
    assert!(err.contains(&want), "{err}");
}
