//! `twin campaign`: a campaign file's run matrix (`twin::campaign`) run by an engine, each run
//! exactly as `twin run` makes it, in its folder.
//!
//! - `twin campaign FILE [--engine local|slurm]`: the runs not yet complete (each folder checked),
//!   then `campaign.md` and `campaign.json`. `local` runs them here, a pool of child processes
//!   sized to the cores (a run's two robots are two threads); `slurm` submits one job array
//!   (`sbatch --array --requeue`), each task `twin campaign run-one FILE --index N`.
//! - `twin campaign run-one FILE --index N`: one run (what an engine's worker does).
//! - `twin campaign status DIR`, `twin campaign report DIR`: from the folder alone, whatever ran it.
//!
//! The engines' own output (each child's log, Slurm's job script and task logs) goes into the
//! campaign folder's `engine/`, the only part that depends on the engine.

use crate::run_cmd::{run_one, Logs, RunOpts};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use twin::campaign::{check_run, CampaignReport, Plan, RunState};
use twin::experiment::{Config, Strategy};

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CampaignArgs {
    #[command(subcommand)]
    pub command: Option<CampaignCommand>,
    #[command(flatten)]
    pub start: StartArgs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Engine {
    /// Here, a pool of processes sized to the cores.
    Local,
    /// A Slurm job array (`sbatch`), a task per run.
    Slurm,
}

#[derive(Args, Debug)]
pub struct StartArgs {
    /// The campaign file (see `twin::campaign`).
    pub file: Option<PathBuf>,
    /// The campaign's folder (default: runs/campaigns/<file name without .toml>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Who runs the runs.
    #[arg(long, value_enum, default_value = "local")]
    pub engine: Engine,
    /// Local engine: runs at once (default: the cores over a run's two robot threads, at least 1).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Slurm engine: wait for the job array to end (`sbatch --wait`), then write the report.
    #[arg(long)]
    pub wait: bool,
    /// Slurm engine: more options for `sbatch` (e.g. "--partition=long --time=2:00:00").
    #[arg(long, default_value = "", allow_hyphen_values = true)]
    pub sbatch_args: String,
}

#[derive(Subcommand, Debug)]
pub enum CampaignCommand {
    /// Run one run of the campaign (an engine's worker; a complete run is left as it is).
    RunOne {
        file: PathBuf,
        #[arg(long)]
        index: usize,
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Each run's state in a campaign folder: complete (checked), incomplete (why), missing.
    Status { dir: PathBuf },
    /// Write campaign.md and campaign.json of a campaign folder from its complete runs.
    Report { dir: PathBuf },
}

/// Threads a run keeps busy: its two robots.
const THREADS_PER_RUN: usize = 2;

fn default_out(file: &Path) -> PathBuf {
    let stem = file.file_stem().map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("runs/campaigns").join(stem)
}

pub fn campaign(a: &CampaignArgs) -> Result<()> {
    match &a.command {
        Some(CampaignCommand::RunOne { file, index, out }) => {
            let dir = out.clone().unwrap_or_else(|| default_out(file));
            run_index(file, &dir, *index)
        }
        Some(CampaignCommand::Status { dir }) => status(dir),
        Some(CampaignCommand::Report { dir }) => {
            let plan = Plan::read(dir)?;
            report(dir, &plan)
        }
        None => {
            let Some(file) = &a.start.file else {
                bail!("twin campaign: give a campaign file (or run-one, status, report; see --help)");
            };
            start(file, &a.start)
        }
    }
}

fn logs_of(plan: &Plan) -> Logs {
    Logs::from_name(&plan.logs).unwrap_or(Logs::Mcap)
}

/// One run of the plan into its folder; a complete one is left as it is, an incomplete one made
/// again from nothing.
fn run_index(file: &Path, dir: &Path, index: usize) -> Result<()> {
    let plan = Plan::load(file)?;
    plan.write(dir)?;
    let run = plan.run(index)?;
    let logs = logs_of(&plan);
    if logs.rerun() && !cfg!(feature = "rerun") {
        bail!("{}: logs = \"all\": this build has no Rerun (built without the `rerun` feature)", file.display());
    }
    let folder = dir.join(&run.folder);
    match check_run(dir, run, &plan.logs) {
        RunState::Complete => {
            println!("run {index} ({}): already complete (checked)", run.folder);
            return Ok(());
        }
        RunState::Incomplete(why) => {
            // A run stopped after a midnight (killed, or requeued by Slurm) goes on from its
            // checkpoint; any other is made again from nothing.
            match crate::run_cmd::read_resumed(&folder) {
                Ok(read) if read.2.checkpoint.config == run.config => {
                    eprintln!("run {index} ({}): stopped after day {}: resumed", run.folder, read.2.checkpoint.day);
                    let wall = crate::run_cmd::resume_from(&folder, read)?;
                    println!("run {index} ({}): done in {wall:.1} s (resumed)", run.folder);
                    return Ok(());
                }
                Ok(_) => {
                    eprintln!("run {index} ({}): incomplete, its checkpoint of another config: made again", run.folder);
                }
                Err(e) => eprintln!(
                    "run {index} ({}): incomplete ({why}; no checkpoint to resume: {e:#}): made again",
                    run.folder
                ),
            }
            std::fs::remove_dir_all(&folder).with_context(|| format!("{}: cannot remove", folder.display()))?;
        }
        RunState::Missing => {}
    }
    let cfg = Config::parse(&run.config, &format!("{} run {index}", plan.name))?;
    let strategies = [Strategy::St, Strategy::So];
    let opts = RunOpts { strategies: &strategies, logs, view_stride: 20, quiet: true };
    let (_, wall) = run_one(&cfg, &folder, &opts)?;
    println!("run {index} ({}): done in {wall:.1} s", run.folder);
    Ok(())
}

/// The plan of `file` in `dir`, and the runs not complete.
fn prepare(file: &Path, dir: &Path) -> Result<(Plan, Vec<usize>)> {
    let plan = Plan::load(file)?;
    plan.write(dir)?;
    let todo: Vec<usize> =
        plan.runs.iter().filter(|r| check_run(dir, r, &plan.logs) != RunState::Complete).map(|r| r.index).collect();
    Ok((plan, todo))
}

fn start(file: &Path, a: &StartArgs) -> Result<()> {
    let dir = a.out.clone().unwrap_or_else(|| default_out(file));
    if a.engine == Engine::Slurm {
        // Before anything is written.
        which("sbatch").with_context(|| {
            "--engine slurm: `sbatch` is not on PATH (install Slurm's client commands, or use --engine local)"
        })?;
    }
    let (plan, todo) = prepare(file, &dir)?;
    let done = plan.runs.len() - todo.len();
    println!(
        "campaign {}: {} runs, {done} already complete (checked), {} to run, in {}",
        plan.name,
        plan.runs.len(),
        todo.len(),
        dir.display()
    );
    match a.engine {
        Engine::Local => {
            let failed = local(file, &dir, &plan, &todo, a.jobs)?;
            report(&dir, &plan)?;
            if !failed.is_empty() {
                bail!(
                    "{} run{} failed (their logs in {}): {}",
                    failed.len(),
                    if failed.len() == 1 { "" } else { "s" },
                    dir.join("engine/local").display(),
                    failed.iter().map(|(i, why)| format!("run {i}: {why}")).collect::<Vec<_>>().join("; ")
                );
            }
            Ok(())
        }
        Engine::Slurm => slurm(file, &dir, &plan, &todo, a),
    }
}

/// `name` on PATH.
fn which(name: &str) -> Result<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .ok_or_else(|| anyhow::anyhow!("`{name}` not found"))
}

/// The local engine: `jobs` child processes at a time, each `twin campaign run-one`; the runs that
/// failed, with the last line of their logs.
fn local(file: &Path, dir: &Path, plan: &Plan, todo: &[usize], jobs: Option<usize>) -> Result<Vec<(usize, String)>> {
    let cores = twin::host::cores();
    let jobs = jobs.unwrap_or((cores / THREADS_PER_RUN).max(1)).max(1);
    let exe = std::env::current_exe().context("the program's own path")?;
    let logs = dir.join("engine/local");
    std::fs::create_dir_all(&logs).with_context(|| format!("{}: cannot create", logs.display()))?;
    let bar = ProgressBar::new(plan.runs.len() as u64);
    if std::io::stderr().is_terminal() {
        bar.set_style(ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs ({eta} left) {msg}",
        )?);
    } else {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_position((plan.runs.len() - todo.len()) as u64);
    let mut queue = todo.iter().copied();
    let mut running: Vec<(usize, std::process::Child)> = Vec::new();
    let mut failed = Vec::new();
    loop {
        while running.len() < jobs {
            let Some(i) = queue.next() else { break };
            let log = logs.join(format!("run-{i}.log"));
            let out = std::fs::File::create(&log).with_context(|| format!("{}: cannot create", log.display()))?;
            let child = std::process::Command::new(&exe)
                .args(["campaign", "run-one"])
                .arg(file)
                .args(["--index", &i.to_string(), "--out"])
                .arg(dir)
                .stdout(out.try_clone()?)
                .stderr(out)
                .spawn()
                .with_context(|| format!("cannot start {}", exe.display()))?;
            bar.set_message(plan.runs[i].folder.clone());
            running.push((i, child));
        }
        if running.is_empty() {
            break;
        }
        // Wait for any child: poll (a campaign's runs take seconds to hours).
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (i, _) = running.remove(k);
                bar.inc(1);
                if !status.success() {
                    let log = std::fs::read_to_string(logs.join(format!("run-{i}.log"))).unwrap_or_default();
                    let last = log.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no output").to_string();
                    bar.println(format!("run {i} ({}) failed: {last}", plan.runs[i].folder));
                    failed.push((i, last));
                }
            } else {
                k += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    bar.finish_and_clear();
    Ok(failed)
}

/// Indices as Slurm's `--array` list: `0-3,5,7-9`.
fn array_list(v: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < v.len() {
        let mut j = k;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        parts.push(if j == k { v[k].to_string() } else { format!("{}-{}", v[k], v[j]) });
        k = j + 1;
    }
    parts.join(",")
}

fn slurm(file: &Path, dir: &Path, plan: &Plan, todo: &[usize], a: &StartArgs) -> Result<()> {
    if todo.is_empty() {
        return report(dir, plan);
    }
    let abs = |p: &Path| std::path::absolute(p).with_context(|| format!("{}: no absolute path", p.display()));
    let (exe, file_abs, dir_abs) = (std::env::current_exe()?, abs(file)?, abs(dir)?);
    let engine = dir.join("engine/slurm");
    std::fs::create_dir_all(&engine).with_context(|| format!("{}: cannot create", engine.display()))?;
    let quote = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let script = engine.join("job.sh");
    let text = format!(
        "#!/bin/sh\n# Campaign {}: task N of the job array makes run N (a requeued task resumes or remakes it).\nexec {} campaign run-one {} --index \"$SLURM_ARRAY_TASK_ID\" --out {}\n",
        plan.name,
        quote(&exe),
        quote(&file_abs),
        quote(&dir_abs)
    );
    std::fs::write(&script, text).with_context(|| format!("{}: cannot write", script.display()))?;
    let mut cmd = std::process::Command::new("sbatch");
    cmd.arg("--parsable")
        .arg(format!("--array={}", array_list(todo)))
        .arg("--requeue")
        .arg(format!("--job-name=twin-{}", plan.name.trim_end_matches(".toml")))
        .arg(format!("--cpus-per-task={THREADS_PER_RUN}"))
        .arg(format!("--output={}/%A_%a.out", abs(&engine)?.display()))
        .arg(format!("--chdir={}", std::env::current_dir()?.display()));
    if a.wait {
        cmd.arg("--wait");
    }
    cmd.args(a.sbatch_args.split_whitespace()).arg(&script);
    let out = cmd.output().context("--engine slurm: cannot start sbatch")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job = stdout.lines().next().unwrap_or("").split(';').next().unwrap_or("").trim().to_string();
    if !job.is_empty() {
        std::fs::write(engine.join("job_id"), format!("{job}\n"))?;
        println!("submitted job array {job} ({} tasks): twin campaign status {}", todo.len(), dir.display());
    }
    if !out.status.success() {
        bail!("sbatch: {}", String::from_utf8_lossy(&out.stderr).trim());
    }
    if a.wait {
        report(dir, plan)?;
    }
    Ok(())
}

fn status(dir: &Path) -> Result<()> {
    let plan = Plan::read(dir)?;
    let (mut complete, mut incomplete, mut missing) = (0, Vec::new(), 0);
    for r in &plan.runs {
        match check_run(dir, r, &plan.logs) {
            RunState::Complete => complete += 1,
            RunState::Missing => missing += 1,
            RunState::Incomplete(why) => incomplete.push((r, why)),
        }
    }
    println!(
        "campaign {} in {}: {} runs: {complete} complete (checked), {} incomplete, {missing} not started",
        plan.name,
        dir.display(),
        plan.runs.len(),
        incomplete.len()
    );
    for (r, why) in &incomplete {
        println!("  run {} ({}): {why}", r.index, r.folder);
    }
    if let Ok(job) = std::fs::read_to_string(dir.join("engine/slurm/job_id")) {
        println!("submitted to Slurm as job {} (squeue -j {})", job.trim(), job.trim());
    }
    Ok(())
}

fn report(dir: &Path, plan: &Plan) -> Result<()> {
    let r = CampaignReport::of(dir, plan)?;
    r.write(dir).with_context(|| format!("{}: cannot write the campaign's report", dir.display()))?;
    println!("campaign report ({} of {} runs complete): {}", r.complete, r.runs, dir.join("campaign.md").display());
    Ok(())
}
