//! `twin fremen eval`: learn a FreMEn model from a binary time series and score every order on
//! held-back series (error rate and Brier score), with the time to learn and to predict.

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;
use twin::kernel::SimTime;
use twin::map::fremen::{parse_periods, Fremen, OrderScore};
use twin::series::{parse_orders, read_series, TimeSource};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Training series: `time state` lines, or one state per line (then give its times).
    #[arg(long)]
    pub train: PathBuf,
    /// Test series (repeat for several); scored one by one and together.
    #[arg(long, required = true)]
    pub test: Vec<PathBuf>,
    /// Candidate periods: day, week, day+week, or a list such as "1d, 1d/2, 8h".
    #[arg(long, default_value = "day")]
    pub periods: String,
    /// Orders to score: a range `0-5` or a list `0,2,4`.
    #[arg(long, default_value = "0-5")]
    pub orders: String,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// A file of one time (seconds) per line, line k for line k of the training states.
    #[arg(long)]
    pub train_times: Option<PathBuf>,
    /// Times files of the test series, in the order of `--test`.
    #[arg(long)]
    pub test_times: Vec<PathBuf>,
    /// Training line k is at train-start + k·train-step seconds.
    #[arg(long, requires = "train_step")]
    pub train_start: Option<f64>,
    #[arg(long, requires = "train_start")]
    pub train_step: Option<f64>,
    /// Start of each test series (repeat per `--test`; given once, later files follow on).
    #[arg(long, requires = "test_step")]
    pub test_start: Vec<f64>,
    #[arg(long)]
    pub test_step: Option<f64>,
}

#[derive(Serialize)]
struct TestReport {
    file: String,
    observations: usize,
    orders: Vec<OrderScore>,
}

#[derive(Serialize)]
struct Report {
    orders: Vec<OrderScore>,
    learn_s: f64,
    predict_s: f64,
    train: String,
    train_observations: usize,
    periods: String,
    candidates: usize,
    tests: Vec<TestReport>,
}

pub fn eval(a: &EvalArgs) -> Result<()> {
    let periods = parse_periods(&a.periods).context("--periods")?;
    let orders = parse_orders(&a.orders)?;
    if let Some(&o) = orders.iter().find(|&&o| o > periods.len()) {
        bail!("--orders: order {o} is more than the {} candidate periods", periods.len());
    }
    let train_src = match (&a.train_times, a.train_start, a.train_step) {
        (Some(p), _, _) => TimeSource::File(p),
        (None, Some(start), Some(step)) => TimeSource::Regular { start, step },
        _ => TimeSource::None,
    };
    let train = read_series(&a.train, &train_src)?;
    if !a.test_times.is_empty() && a.test_times.len() != a.test.len() {
        bail!("--test-times: {} files for {} test series", a.test_times.len(), a.test.len());
    }
    if a.test_start.len() > 1 && a.test_start.len() != a.test.len() {
        bail!("--test-start: {} starts for {} test series", a.test_start.len(), a.test.len());
    }
    let mut tests = Vec::new();
    let mut next_start = None;
    for (i, path) in a.test.iter().enumerate() {
        let src = if let Some(p) = a.test_times.get(i) {
            TimeSource::File(p)
        } else if let Some(step) = a.test_step {
            let start =
                a.test_start.get(i).copied().or(next_start).context("--test-start is needed with --test-step")?;
            TimeSource::Regular { start, step }
        } else {
            TimeSource::None
        };
        let series = read_series(path, &src)?;
        if let (TimeSource::Regular { start, step }, n) = (&src, series.len()) {
            next_start = Some(start + n as f64 * step);
        }
        tests.push((path.display().to_string(), series));
    }

    let t0 = Instant::now();
    let mut model = Fremen::new(periods.clone())?;
    model.add_batch(&train);
    let learn_s = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let mut reports = Vec::new();
    for (file, series) in &tests {
        reports.push(TestReport {
            file: file.clone(),
            observations: series.len(),
            orders: model.evaluate(series, &orders)?,
        });
    }
    let all: Vec<(SimTime, f64)> = tests.iter().flat_map(|t| t.1.iter().copied()).collect();
    let combined = if tests.len() == 1 { reports[0].orders.clone() } else { model.evaluate(&all, &orders)? };
    let predict_s = t1.elapsed().as_secs_f64();

    let report = Report {
        orders: combined,
        learn_s,
        predict_s,
        train: a.train.display().to_string(),
        train_observations: train.len(),
        periods: a.periods.clone(),
        candidates: periods.len(),
        tests: reports,
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "learned {} observations of {} with {} candidate periods ({}) in {:.3} s",
        report.train_observations, report.train, report.candidates, report.periods, learn_s
    );
    let multi = report.tests.len() > 1;
    print!("| order |");
    for t in &report.tests {
        let name =
            std::path::Path::new(&t.file).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        print!(" {name} error | {name} Brier |");
    }
    if multi {
        print!(" all error | all Brier |");
    }
    println!();
    println!("|---:|{}", "---:|---:|".repeat(report.tests.len() + multi as usize));
    for (i, o) in report.orders.iter().enumerate() {
        print!("| {} |", o.order);
        for t in &report.tests {
            print!(" {:.4} | {:.4} |", t.orders[i].error, t.orders[i].brier);
        }
        if multi {
            print!(" {:.4} | {:.4} |", o.error, o.brier);
        }
        println!();
    }
    println!("predicted {} observations in {:.3} s", all.len(), predict_s);
    Ok(())
}
