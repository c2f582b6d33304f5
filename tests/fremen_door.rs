//! `twin fremen eval` on the real door of the FreMEn benchmark: learn the week, predict days 8
//! and 9. The public C++ implementations score on day 8 an error of 0.358 at order 0, and at
//! order 2 0.112 with the 24 daily periods and 0.043 with the 168 periods of a week; ours must do
//! at least as well at the same settings. The benchmark states no licence, so it is not vendored:
//! these tests need `../shared/data` and are skipped, saying so, when it is absent (under
//! `CI=true` they fail instead).

mod common;
use common::*;

/// `twin fremen eval --json`, learning the door's week, with the test arguments given.
fn eval_door(d: &std::path::Path, test_args: &[&str]) -> serde_json::Value {
    let train = d.join("door_1hz/test_data_0.txt").display().to_string();
    let mut args = vec!["fremen", "eval", "--json", "--train", &train, "--train-start", "0", "--train-step", "1"];
    args.extend_from_slice(test_args);
    serde_json::from_str(&twin_ok(&args)).expect("one JSON object")
}

/// Day 8, scored at orders 0 to 3 with the given periods.
fn eval(d: &std::path::Path, periods: &str) -> serde_json::Value {
    let day8 = d.join("door_1hz/test_data_1.txt").display().to_string();
    eval_door(
        d,
        &["--test", &day8, "--test-start", "604800", "--test-step", "1", "--periods", periods, "--orders", "0-3"],
    )
}

fn error(v: &serde_json::Value, order: u64) -> f64 {
    let o = v["orders"].as_array().unwrap().iter().find(|o| o["order"] == order).unwrap();
    let e = o["error"].as_f64().unwrap();
    let b = o["brier"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&e) && (0.0..=1.0).contains(&b));
    e
}

#[test]
fn day_periods_match_or_beat_the_reference() {
    let Some(d) = outside_data("day_periods_match_or_beat_the_reference") else { return };
    let v = eval(&d, "day");
    assert_eq!(v["train_observations"], 604_800);
    assert!(v["learn_s"].as_f64().unwrap() >= 0.0 && v["predict_s"].as_f64().unwrap() >= 0.0);
    let e0 = error(&v, 0);
    assert!((e0 - 0.358).abs() < 0.001, "order 0: {e0}");
    let e2 = error(&v, 2);
    assert!(e2 <= 0.112, "order 2 with 24 daily periods: {e2} (reference 0.112)");
}

#[test]
fn week_periods_match_or_beat_the_reference() {
    let Some(d) = outside_data("week_periods_match_or_beat_the_reference") else { return };
    let v = eval(&d, "week");
    let e2 = error(&v, 2);
    assert!(e2 <= 0.043, "order 2 with 168 weekly periods: {e2} (reference 0.043)");
}

#[test]
fn the_benchmark_times_file_form_gives_the_same_scores() {
    let Some(data) = outside_data("the_benchmark_times_file_form_gives_the_same_scores") else { return };
    let d = data.join("door_1hz");
    let dir = scratch("times");
    let times: String = (604_800..604_800 + 86_400).map(|t| format!("{t}\n")).collect();
    std::fs::write(dir.join("times_1.txt"), times).unwrap();
    let pairs: String = std::fs::read_to_string(d.join("test_data_1.txt"))
        .unwrap()
        .lines()
        .enumerate()
        .map(|(k, s)| format!("{}  {s}\n", 604_800 + k))
        .collect();
    std::fs::write(dir.join("pairs_1.txt"), pairs).unwrap();
    let p = d.join("test_data_1.txt").display().to_string();
    let q = |f: &str| dir.join(f).display().to_string();
    let a = eval_door(&data, &["--test", &p, "--test-times", &q("times_1.txt"), "--orders", "2"]);
    let b = eval_door(&data, &["--test", &q("pairs_1.txt"), "--orders", "2"]);
    assert_eq!(a["orders"], b["orders"]);
}

#[test]
fn a_bad_line_is_an_error_naming_file_and_line() {
    let dir = scratch("badline");
    std::fs::write(dir.join("train.txt"), "0 1\n10 0\n20 maybe\n").unwrap();
    let f = dir.join("train.txt").display().to_string();
    let out = twin(&["fremen", "eval", "--train", &f, "--test", &f]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("train.txt:3: state `maybe`"), "{err}");
}
