//! Helpers shared by the integration tests: the `twin` binary, the real data, scratch folders.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// `../shared/data` relative to the project root. CI always has it; elsewhere a test that needs
/// it says so clearly and fails, rather than passing without having looked.
pub fn data_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    assert!(
        d.is_dir(),
        "the real data is absent: expected it at {} (the project's sibling folder shared/data)",
        d.display()
    );
    d
}

pub fn twin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_twin")).args(args).output().expect("run twin")
}

/// Runs `twin` and returns its standard output, failing the test with its stderr if it fails.
pub fn twin_ok(args: &[&str]) -> String {
    let out = twin(args);
    assert!(out.status.success(), "twin {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("utf-8 output")
}

/// A fresh scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("twin-it-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
