//! The fuzz corpora's seeds and every input a fuzzer found (`fuzz/regressions/<kind>/`), each run
//! through the same reader as its fuzz target (`twin::inputs`): the seeds must be read, and no
//! finding may crash its reader again. A finding's file may have a `NAME.expect` beside it:
//! `read` (a valid input the reader once mishandled) or a phrase its error must contain (the
//! check that now refuses it). The fuzz build reads past checksums; this build does not, so a
//! finding may be refused here earlier than where it crashed (`make fuzz` runs each target over
//! its findings too).

use std::path::{Path, PathBuf};

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(d) => d.map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect(),
        Err(_) => Vec::new(),
    };
    v.sort();
    v
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The seeds of each corpus: the project's own files listed in `fuzz/seeds.txt` (which
/// `make fuzz` reads too) and the hand-made ones in `fuzz/seeds/<kind>/`. A seed the reader
/// refuses would seed nothing.
fn seeds() -> Vec<(String, PathBuf)> {
    let r = root();
    let list = std::fs::read_to_string(r.join("fuzz/seeds.txt")).unwrap();
    let mut v: Vec<(String, PathBuf)> = list
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (kind, path) = l.split_once(' ').unwrap();
            (kind.to_string(), r.join(path.trim()))
        })
        .collect();
    for kind in twin::inputs::KINDS {
        for f in files(&r.join("fuzz/seeds").join(kind)) {
            v.push((kind.to_string(), f));
        }
    }
    v
}

#[test]
fn every_seed_is_read() {
    let seeds = seeds();
    for kind in twin::inputs::KINDS {
        assert!(seeds.iter().any(|(k, _)| *k == kind), "no seed for {kind}");
    }
    for (kind, path) in seeds {
        let data = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        twin::inputs::read(&kind, &data).unwrap_or_else(|e| panic!("{kind} seed {}: {e}", path.display()));
    }
}

#[test]
fn every_finding_is_refused_without_a_crash() {
    let dir = root().join("fuzz/regressions");
    let mut n = 0;
    for kind in twin::inputs::KINDS {
        for path in files(&dir.join(kind)).into_iter().filter(|p| p.extension().is_none_or(|e| e != "expect")) {
            let data = std::fs::read(&path).unwrap();
            let expect = std::fs::read_to_string(path.with_extension("expect")).ok().map(|s| s.trim().to_string());
            let r = std::panic::catch_unwind(|| twin::inputs::read(kind, &data));
            match r {
                Ok(Err(e)) => {
                    println!("{kind} {}: refused: {e}", path.display());
                    if let Some(phrase) = &expect {
                        assert!(
                            e.to_string().contains(phrase.as_str()),
                            "{}: `{e}` does not say `{phrase}`",
                            path.display()
                        );
                    }
                }
                Ok(Ok(())) => {
                    println!("{kind} {}: read", path.display());
                    if let Some(phrase) = &expect {
                        assert_eq!(phrase, "read", "{}: read, but expected refused with `{phrase}`", path.display());
                    }
                }
                Err(_) => panic!("{kind} {}: the reader panicked", path.display()),
            }
            n += 1;
        }
    }
    println!("{n} findings");
}
