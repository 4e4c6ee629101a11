//! Running a study's runs: each a whole `spall run --headless` in a child
//! process (so a crash or a numerical failure of one run is that run's
//! row, and its peak memory is its own), one at a time or `--jobs` side by
//! side, with a progress bar and an estimate of the time left.

use indicatif::{ProgressBar, ProgressStyle};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// One run to do.
#[derive(Clone, Debug)]
pub struct Job {
    /// What the progress lines call it (`v03`, `reference`, `v03 (2/3)`).
    pub label: String,
    /// Its output folder.
    pub dir: PathBuf,
    /// Its `--set` overrides.
    pub sets: Vec<String>,
    /// Relative cost estimate (for the time left).
    pub weight: f64,
}

/// How a run ended.
#[derive(Clone, Debug)]
pub struct Ended {
    /// The exit status (`None`: killed by a signal or not started).
    pub code: Option<i32>,
    /// Wall time of the whole process (s).
    pub elapsed: f64,
    /// Why it could not start, or the end of its log when it ended
    /// without a summary.
    pub problem: Option<String>,
}

/// The last lines of a run's log.
fn log_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(3)..].join(" | ")
}

/// Run `spall run SCENE --headless --out DIR` with the job's overrides;
/// its output goes to `DIR/run.log`.
pub fn run_one(exe: &Path, scene: &str, threads: Option<usize>, job: &Job) -> Ended {
    let t0 = Instant::now();
    let fail = |m: String| Ended {
        code: None,
        elapsed: t0.elapsed().as_secs_f64(),
        problem: Some(m),
    };
    if let Err(e) = std::fs::create_dir_all(&job.dir) {
        return fail(format!("cannot create {}: {e}", job.dir.display()));
    }
    // A summary left by an earlier study in this folder must not pass for
    // this run's.
    let _ = std::fs::remove_file(job.dir.join("summary.json"));
    let log_path = job.dir.join("run.log");
    let log = match File::create(&log_path) {
        Ok(f) => f,
        Err(e) => return fail(format!("cannot create {}: {e}", log_path.display())),
    };
    let err = match log.try_clone() {
        Ok(f) => f,
        Err(e) => return fail(format!("cannot write {}: {e}", log_path.display())),
    };
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg(scene)
        .arg("--headless")
        .arg("--out")
        .arg(&job.dir)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err);
    if let Some(t) = threads {
        cmd.arg("--threads").arg(t.to_string());
    }
    for s in &job.sets {
        cmd.arg("--set").arg(s);
    }
    match cmd.status() {
        Ok(status) => {
            let code = status.code();
            let has_summary = job.dir.join("summary.json").is_file();
            Ended {
                code,
                elapsed: t0.elapsed().as_secs_f64(),
                problem: (!has_summary).then(|| {
                    format!(
                        "ended with {} and no summary.json: {}",
                        code.map_or("a signal".to_string(), |c| format!("exit status {c}")),
                        log_tail(&log_path)
                    )
                }),
            }
        }
        Err(e) => fail(format!("could not start {}: {e}", exe.display())),
    }
}

/// Run every job, `jobs` at a time, and return how each ended (in job
/// order). `threads` is passed to every run.
pub fn run_all(
    exe: &Path,
    scene: &str,
    jobs: &[Job],
    parallel: usize,
    threads: Option<usize>,
) -> Vec<Ended> {
    let total: f64 = jobs.iter().map(|j| j.weight).sum::<f64>().max(1e-300);
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {msg} (about {eta} left)",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    let next = AtomicUsize::new(0);
    let done = Mutex::new((0usize, 0.0f64));
    let ended: Mutex<Vec<Option<Ended>>> = Mutex::new(vec![None; jobs.len()]);
    let say = |line: String| {
        if bar.is_hidden() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    };
    bar.set_message(format!("0/{} runs", jobs.len()));
    std::thread::scope(|s| {
        for _ in 0..parallel.clamp(1, jobs.len().max(1)) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = jobs.get(k) else { break };
                    let e = run_one(exe, scene, threads, job);
                    let how = match (&e.problem, e.code) {
                        (Some(p), _) => format!("failed: {p}"),
                        (None, Some(0)) => "completed".to_string(),
                        (None, Some(3)) => "stopped on a numerical failure".to_string(),
                        (None, c) => format!(
                            "ended with {}",
                            c.map_or("a signal".into(), |c| format!("exit status {c}"))
                        ),
                    };
                    let (n, w) = {
                        let mut d = done.lock().unwrap_or_else(|p| p.into_inner());
                        d.0 += 1;
                        d.1 += job.weight;
                        *d
                    };
                    say(format!(
                        "[{n}/{}] {} {how} in {:.2} s",
                        jobs.len(),
                        job.label,
                        e.elapsed
                    ));
                    bar.set_message(format!("{n}/{} runs", jobs.len()));
                    bar.set_position((1000.0 * w / total).round() as u64);
                    ended.lock().unwrap_or_else(|p| p.into_inner())[k] = Some(e);
                }
            });
        }
    });
    bar.finish_and_clear();
    ended
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .map(|e| {
            e.unwrap_or(Ended {
                code: None,
                elapsed: 0.0,
                problem: Some("not run".into()),
            })
        })
        .collect()
}
