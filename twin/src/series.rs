//! Reading binary time series for `twin fremen eval`, in the forms users have:
//! 1. `time state` lines (times in seconds, any spacing);
//! 2. one state per line, with a separate file of one time per line (the FreMEn benchmark's form);
//! 3. one state per line at `start + k·step` seconds.
//!
//! Blank lines and lines starting with `#` are skipped (and do not count as data lines). Every
//! problem is reported with the file and the line.

use crate::kernel::SimTime;
use std::path::Path;

/// What is wrong with a series file: the file and line first.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SeriesError(String);

type Result<T> = std::result::Result<T, SeriesError>;

macro_rules! bail {
    ($($t:tt)*) => { return Err(SeriesError(format!($($t)*))) };
}

/// `.with_context` for the options this module builds its errors from.
trait Context<T> {
    fn with_context(self, f: impl FnOnce() -> String) -> Result<T>;
}

impl<T> Context<T> for Option<T> {
    fn with_context(self, f: impl FnOnce() -> String) -> Result<T> {
        self.ok_or_else(|| SeriesError(f()))
    }
}

/// Where the times of a one-column file come from.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeSource<'a> {
    /// Line k's time is line k of this file.
    File(&'a Path),
    /// Line k's time is line k of this text, read from the named file.
    Text { text: &'a str, file: &'a str },
    /// Line k is at `start + k·step` seconds.
    Regular { start: f64, step: f64 },
    /// No source: every line must carry its own time.
    None,
}

fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn parse_state(tok: &str, path: &str, line: usize) -> Result<f64> {
    let s: f64 = tok
        .parse()
        .ok()
        .filter(|v: &f64| (0.0..=1.0).contains(v))
        .with_context(|| format!("{path}:{line}: state `{tok}` is not a number between 0 and 1"))?;
    Ok(s)
}

fn parse_time(tok: &str, path: &str, line: usize) -> Result<SimTime> {
    tok.parse::<f64>()
        .ok()
        .and_then(SimTime::from_secs_f64)
        .with_context(|| format!("{path}:{line}: time `{tok}` is not a finite number of seconds"))
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| SeriesError(format!("{}: cannot read: {e}", path.display())))
}

/// Reads a series of (time, state) observations from `path`.
pub fn read_series(path: &Path, times: &TimeSource) -> Result<Vec<(SimTime, f64)>> {
    parse_series(&read(path)?, &path.display().to_string(), times)
}

/// Parses a series from the text of the file `path` (named in errors); the times of a one-column
/// text come from `times` ([`TimeSource::File`] is read here too).
pub fn parse_series(text: &str, path: &str, times: &TimeSource) -> Result<Vec<(SimTime, f64)>> {
    let mut out = Vec::new();
    let mut one_column = Vec::new();
    for (line, l) in data_lines(text) {
        let mut it = l.split_ascii_whitespace();
        let (a, b, c) = (it.next(), it.next(), it.next());
        match (a, b, c) {
            (Some(t), Some(s), None) => {
                if !one_column.is_empty() {
                    bail!("{}:{line}: a `time state` line in a file of one state per line", path);
                }
                out.push((parse_time(t, path, line)?, parse_state(s, path, line)?));
            }
            (Some(s), None, None) => {
                if !out.is_empty() {
                    bail!("{}:{line}: one value in a file of `time state` lines", path);
                }
                one_column.push((line, parse_state(s, path, line)?));
            }
            _ => bail!("{}:{line}: expected `time state` or one state, found `{l}`", path),
        }
    }
    if one_column.is_empty() {
        if out.is_empty() {
            bail!("{}: no observations", path);
        }
        return Ok(out);
    }
    match times {
        TimeSource::None => bail!(
            "{}:{}: one state per line, but no times: give a times file or a start and step",
            path,
            one_column[0].0
        ),
        TimeSource::Regular { start, step } => {
            if !(step.is_finite() && *step > 0.0 && start.is_finite()) {
                bail!("{}: the time step must be a positive number of seconds", path);
            }
            one_column
                .iter()
                .enumerate()
                .map(|(k, &(line, s))| {
                    let t = SimTime::from_secs_f64(start + k as f64 * step)
                        .with_context(|| format!("{}:{line}: time out of range", path))?;
                    Ok((t, s))
                })
                .collect()
        }
        TimeSource::File(tpath) => {
            let ttext = read(tpath)?;
            parse_series(text, path, &TimeSource::Text { text: &ttext, file: &tpath.display().to_string() })
        }
        TimeSource::Text { text: ttext, file: tpath } => {
            let mut tl = data_lines(ttext);
            let mut v = Vec::with_capacity(one_column.len());
            for &(line, s) in &one_column {
                let Some((tline, tok)) = tl.next() else {
                    bail!(
                        "{}: {} times for {} states (state line {line} has no time)",
                        tpath,
                        v.len(),
                        one_column.len()
                    );
                };
                if tok.split_ascii_whitespace().count() != 1 {
                    bail!("{}:{tline}: expected one time, found `{tok}`", tpath);
                }
                v.push((parse_time(tok, tpath, tline)?, s));
            }
            if let Some((tline, _)) = tl.next() {
                bail!("{}:{tline}: more times than the {} states of {}", tpath, v.len(), path);
            }
            Ok(v)
        }
    }
}

/// Parses an order list: `0-5`, `2`, `0,2,4`.
pub fn parse_orders(text: &str) -> Result<Vec<usize>> {
    let mut v = Vec::new();
    for part in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if let Some((a, b)) = part.split_once('-') {
            let (a, b): (usize, usize) = (
                a.trim().parse().ok().with_context(|| format!("orders `{text}`: `{a}` is not an integer"))?,
                b.trim().parse().ok().with_context(|| format!("orders `{text}`: `{b}` is not an integer"))?,
            );
            if a > b {
                bail!("orders `{text}`: empty range {part}");
            }
            v.extend(a..=b);
        } else {
            v.push(part.parse().ok().with_context(|| format!("orders `{text}`: `{part}` is not an integer"))?);
        }
    }
    if v.is_empty() {
        bail!("orders `{text}`: no order given");
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("twin-series-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn the_three_forms() {
        let p = tmp("ts.txt", "# header\n0   1\n\n1.5\t0\n");
        assert_eq!(read_series(&p, &TimeSource::None).unwrap(), vec![(SimTime(0), 1.0), (SimTime(1500), 0.0)]);
        let s = tmp("s.txt", "1\n0\n1\n");
        let t = tmp("t.txt", "10\n20\n35\n");
        assert_eq!(read_series(&s, &TimeSource::File(&t)).unwrap()[2], (SimTime(35_000), 1.0));
        let r = read_series(&s, &TimeSource::Regular { start: 100.0, step: 2.0 }).unwrap();
        assert_eq!(r[2], (SimTime(104_000), 1.0));
    }

    #[test]
    fn bad_lines_name_the_file_and_line() {
        let p = tmp("bad.txt", "0 1\n5 2\n");
        let e = read_series(&p, &TimeSource::None).unwrap_err().to_string();
        assert!(e.ends_with("bad.txt:2: state `2` is not a number between 0 and 1"), "{e}");
        let p = tmp("bad2.txt", "0 1\n1 0 7\n");
        assert!(read_series(&p, &TimeSource::None).unwrap_err().to_string().contains("bad2.txt:2:"));
        let p = tmp("bad3.txt", "1\n0\n");
        let e = read_series(&p, &TimeSource::None).unwrap_err().to_string();
        assert!(e.contains("bad3.txt:1: one state per line, but no times"), "{e}");
        let t = tmp("short.txt", "1\n");
        let e = read_series(&p, &TimeSource::File(&t)).unwrap_err().to_string();
        assert!(e.contains("short.txt: 1 times for 2 states"), "{e}");
        let p = tmp("bad4.txt", "nan 1\n");
        assert!(read_series(&p, &TimeSource::None).unwrap_err().to_string().contains("bad4.txt:1: time `nan`"));
    }

    #[test]
    fn orders() {
        assert_eq!(parse_orders("0-5").unwrap(), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(parse_orders("2, 4").unwrap(), vec![2, 4]);
        assert!(parse_orders("3-1").is_err());
        assert!(parse_orders("x").is_err());
    }
}
