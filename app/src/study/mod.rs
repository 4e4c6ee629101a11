//! `spall study`: speed against accuracy, measured. Every combination of
//! the `--vary` values is run (each a whole `spall run` in its own folder)
//! and compared with a reference — the same scene on one uniform level at
//! the variants' finest resolution, the scene's exact solution, or a
//! finished run's folder — on the scene's quantities of interest (its
//! `[study]` metrics and `--metric`). Writes `study.csv`, `study.json`,
//! one `study_pareto_<metric>.png` per metric and prints the table.

pub(crate) mod exec;
pub(crate) mod measure;
mod plan;
mod report;

use crate::run::{EXIT_INVALID, EXIT_NUMERICAL};
use exec::Job;
use measure::{Exact, RunOutput};
use plan::{Variant, Vary};
use spall_solver::scene::study::{MetricKind, metric_kind, probe_columns};
use spall_solver::scene::{Geometry, StudyReference};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `spall study`.
#[derive(clap::Args, Debug, Clone)]
pub struct StudyArgs {
    /// Scene file (or the name of a bundled scene, see `spall scenes`).
    pub scene: String,
    /// A key to vary and its values as a TOML array (repeatable: every
    /// combination runs), e.g. --vary 'mesh.cells=[[50,1],[100,1]]'.
    #[arg(long = "vary", value_name = "KEY=[V1, V2, ...]", required = true)]
    pub vary: Vec<String>,
    /// An override for every run, the reference's too (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// What the variants are compared with: `uniform` (the scene on one
    /// level at the variants' finest resolution), `exact` (the scene's
    /// [study.exact] solution) or a finished run's output folder. Default:
    /// the scene's [study] reference, else uniform. `none`: values and
    /// costs only.
    #[arg(long, value_name = "exact|uniform|none|DIR")]
    pub reference: Option<String>,
    /// A quantity of interest beside the scene's [study] metrics
    /// (repeatable): max_eps_p, max_damage, max_pressure, max_density,
    /// failed_cells, fragments, first_failure_time, a probe column (tip.y),
    /// max(COLUMN), min(COLUMN), l1_rho, l1_p, l1_e, l1_eps_p, l1_damage.
    #[arg(long = "metric", value_name = "NAME")]
    pub metric: Vec<String>,
    /// Runs side by side (default 1, so that timings are clean).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Runs of each variant (the wall time is the fastest; the median is
    /// reported beside it).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Worker threads of each run (default: all cores, shared out among
    /// --jobs).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder (default out/<scene stem>_study).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Examples shown by `spall study --help`.
pub const STUDY_EXAMPLES: &str = "Examples:
  spall study verify/sod --vary 'mesh.cells=[[50,1],[100,1],[200,1]]' --reference exact
                                                        L1 errors against the exact Riemann solution
  spall study paper/impact_2d --vary 'amr.max_levels=[1,2,3]' --vary 'amr.indicator.0.threshold=[0.02,0.05]'
                                                        AMR against the uniform mesh at the finest resolution
  spall study paper/impact_2d --vary 'time.cfl=[0.3,0.5,0.7]' --reference out/impact_fine
                                                        against a run you made

Files in --out: study.csv and study.json (a row per variant: variant, status, the varied
values, wall_s, zone_cycles, peak_rss_mb, then each metric and its error), study_pareto_<metric>.png
(error against wall time, log axes, the Pareto front marked), a folder per variant with its
run's files, reference/ (the uniform reference run). Exit status: 0 every run completed,
2 bad command line or scene (nothing run), 3 a run failed (its row says so; the files are written),
1 a file could not be written.";

/// The reference of a study.
enum Reference {
    /// Runs the scene on one uniform level with these overrides.
    Uniform(Vec<String>),
    /// The scene's exact solution.
    Exact(Exact),
    /// A finished run's folder.
    Dir(PathBuf),
    /// None: the variants' values and costs only (a sweep, e.g. of the
    /// extremes a scene must survive).
    Nothing,
}

/// One quantity of interest.
#[derive(Clone, Debug)]
pub struct Metric {
    /// Its name (a column of study.csv).
    pub name: String,
    /// What it measures.
    pub kind: MetricKind,
}

/// A metric's value in one variant.
#[derive(Clone, Debug, Default)]
pub struct Measured {
    /// The value (for an L1 metric: the norm of the difference).
    pub value: Option<f64>,
    /// The reference's value (for an L1 metric: the reference field's norm).
    pub reference: Option<f64>,
    /// The error: relative to the reference (the difference where it is 0);
    /// for an L1 metric the norm of the difference over the reference's.
    pub error: Option<f64>,
    /// Why there is no value or no error.
    pub note: Option<String>,
}

/// One variant's row.
#[derive(Clone, Debug)]
pub struct Row {
    /// `v01`, ...
    pub name: String,
    /// The varied values.
    pub values: Vec<String>,
    /// Its overrides.
    pub sets: Vec<String>,
    /// `completed` or `failed`.
    pub status: String,
    /// Why it failed.
    pub error: Option<String>,
    /// The wall time of each repetition without writing its files (s, the
    /// runs' own `wall_s` less their `io_s`).
    pub walls: Vec<f64>,
    /// Cell updates.
    pub zone_cycles: Option<f64>,
    /// Peak resident memory (MB).
    pub peak_rss_mb: Option<f64>,
    /// Share of the wall time in the regrid and interlevel transfers.
    pub amr_overhead: Option<f64>,
    /// Cycles.
    pub cycles: Option<f64>,
    /// Each metric's value and error.
    pub metrics: Vec<Measured>,
}

impl Row {
    /// The fastest repetition's wall time.
    pub fn wall(&self) -> Option<f64> {
        self.walls.iter().copied().reduce(f64::min)
    }

    /// The median of the repetitions' wall times.
    pub fn wall_median(&self) -> Option<f64> {
        let mut w = self.walls.clone();
        if w.is_empty() {
            return None;
        }
        w.sort_by(f64::total_cmp);
        let n = w.len();
        Some(0.5 * (w[(n - 1) / 2] + w[n / 2]))
    }
}

/// `spall study`.
pub fn study(args: &StudyArgs) -> ExitCode {
    match prepare(args) {
        Ok(p) => execute(args, p),
        Err(m) => {
            if !m.is_empty() {
                eprintln!("error: {m}");
            }
            ExitCode::from(EXIT_INVALID)
        }
    }
}

/// Everything decided before the first run.
struct Prepared {
    stem: String,
    varies: Vec<Vary>,
    variants: Vec<Variant>,
    weights: Vec<f64>,
    metrics: Vec<Metric>,
    reference: Reference,
    reference_name: String,
}

/// Parse and check the whole study before anything runs: the varied keys
/// and values (every variant must be a valid scene), the metrics, the
/// reference. An empty error means the message was printed already.
fn prepare(args: &StudyArgs) -> Result<Prepared, String> {
    if args.jobs == 0 {
        return Err("--jobs must be at least 1".into());
    }
    if args.repeat == 0 {
        return Err("--repeat must be at least 1".into());
    }
    if let Some(n) = args.threads {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let most = crate::run::max_threads(cores);
        if n == 0 || n > most {
            return Err(format!("--threads must be in 1..={most} (got {n})"));
        }
    }
    let varies = args
        .vary
        .iter()
        .map(|v| plan::parse_vary(v))
        .collect::<Result<Vec<_>, _>>()?;
    plan::check_keys(&varies, &args.set)?;
    let variants = plan::variants(&varies, &args.set);
    // The base scene (the study's own overrides) names the metrics and the
    // exact solution.
    let (src, base, _) = crate::run::load(&args.scene, &args.set).map_err(|_| String::new())?;
    crate::run::print_notes(&src, &base);
    let mut finest = Vec::new();
    let mut weights = Vec::new();
    for v in &variants {
        let (_, scene, _) = crate::run::load(&args.scene, &v.sets).map_err(|_| {
            eprintln!(
                "error: variant {} ({}) is not a valid scene; nothing was run",
                v.name,
                describe(&varies, &v.values)
            );
            String::new()
        })?;
        let f = plan::finest_cells(&scene);
        weights.push(weight(&f));
        finest.push(f);
    }
    let probes = probe_columns(&base);
    let mut names: Vec<String> = base.study.metrics.clone();
    for m in &args.metric {
        if !names.contains(m) {
            names.push(m.clone());
        }
    }
    if names.is_empty() {
        return Err(format!(
            "{}: no quantities of interest: the scene has no [study] metrics; give --metric NAME (e.g. --metric max_eps_p --metric l1_rho)",
            src.name
        ));
    }
    let metrics = names
        .iter()
        .map(|n| {
            metric_kind(n, &probes)
                .map(|kind| Metric {
                    name: n.clone(),
                    kind,
                })
                .map_err(|r| format!("--metric {n}: {r}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let choice = match args.reference.as_deref() {
        Some("exact") => "exact".to_string(),
        Some("uniform") => "uniform".to_string(),
        Some("none") => "none".to_string(),
        Some(dir) => dir.to_string(),
        None => match base.study.reference {
            Some(StudyReference::Exact) => "exact".into(),
            _ => "uniform".into(),
        },
    };
    let reference = match choice.as_str() {
        "exact" => {
            let Some(spec) = &base.study.exact else {
                return Err(format!(
                    "--reference exact: {} has no [study.exact] solution (give --reference uniform or a run's folder)",
                    src.name
                ));
            };
            Reference::Exact(Exact::new(
                spec,
                base.scene.geometry == Geometry::Axisymmetric,
            ))
        }
        "none" => Reference::Nothing,
        "uniform" => {
            let cells = plan::reference_cells(&finest);
            let sets = plan::uniform_sets(&args.set, &cells);
            crate::run::load(&args.scene, &sets).map_err(|_| {
                eprintln!(
                    "error: the uniform reference ({}) is not a valid scene; give --reference exact or a run's folder",
                    sets.join(" ")
                );
                String::new()
            })?;
            weights.push(weight(&cells));
            Reference::Uniform(sets)
        }
        dir => {
            let d = PathBuf::from(dir);
            let out = RunOutput::read(&d, false).map_err(|e| format!("--reference {dir}: {e}"))?;
            if out.status() != "completed" {
                return Err(format!(
                    "--reference {dir}: that run did not complete ({})",
                    out.error().unwrap_or_default()
                ));
            }
            Reference::Dir(d)
        }
    };
    Ok(Prepared {
        stem: src.stem.clone(),
        varies,
        variants,
        weights,
        metrics,
        reference,
        reference_name: choice,
    })
}

/// `key=value, key=value` of a variant.
fn describe(varies: &[Vary], values: &[String]) -> String {
    varies
        .iter()
        .zip(values)
        .map(|(v, x)| format!("{}={x}", v.key))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A run's relative cost for the time estimate: cells at the finest
/// resolution times the steps they need (their count along a side).
fn weight(finest: &[u64]) -> f64 {
    let n: f64 = finest.iter().map(|&c| c.max(1) as f64).product();
    n * n.powf(1.0 / finest.len().max(1) as f64)
}

fn execute(args: &StudyArgs, p: Prepared) -> ExitCode {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("{}_study", p.stem)));
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("error: cannot create {}: {e}", out.display());
        return ExitCode::from(crate::run::EXIT_IO);
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: cannot find the spall executable: {e}");
            return ExitCode::from(crate::run::EXIT_IO);
        }
    };
    let threads = args.threads.or_else(|| {
        (args.jobs > 1).then(|| {
            let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
            (cores / args.jobs).max(1)
        })
    });
    // Each pass runs the reference (when it is a run) and then the
    // variants; every other pass takes the variants in reverse, so that a
    // drift of the machine's speed reaches all of them alike.
    let mut jobs = Vec::new();
    let mut who = Vec::new();
    for r in 0..args.repeat {
        let label = |name: &str| {
            if args.repeat > 1 {
                format!("{name} ({}/{})", r + 1, args.repeat)
            } else {
                name.to_string()
            }
        };
        let dir = |name: &str| {
            if r == 0 {
                out.join(name)
            } else {
                out.join(name).join(format!("repeat_{}", r + 1))
            }
        };
        if let Reference::Uniform(sets) = &p.reference {
            jobs.push(Job {
                label: label("reference"),
                dir: dir("reference"),
                sets: sets.clone(),
                weight: p.weights[p.variants.len()],
            });
            who.push(None);
        }
        let order: Vec<usize> = if r % 2 == 0 {
            (0..p.variants.len()).collect()
        } else {
            (0..p.variants.len()).rev().collect()
        };
        for k in order {
            let v = &p.variants[k];
            jobs.push(Job {
                label: label(&v.name),
                dir: dir(&v.name),
                sets: v.sets.clone(),
                weight: p.weights[k],
            });
            who.push(Some(k));
        }
    }
    eprintln!(
        "study of {}: {} variants{} against {} ({} runs, {} at a time) into {}",
        args.scene,
        p.variants.len(),
        if args.repeat > 1 {
            format!(" x {} repetitions", args.repeat)
        } else {
            String::new()
        },
        p.reference_name,
        jobs.len(),
        args.jobs,
        out.display()
    );
    let ended = exec::run_all(&exe, &args.scene, &jobs, args.jobs, threads);
    let need_cells = p
        .metrics
        .iter()
        .any(|m| matches!(m.kind, MetricKind::L1(_)));
    // The reference's output (its first run) and every run's wall time.
    let mut reference_walls = Vec::new();
    let reference_out: Result<Option<RunOutput>, String> = match &p.reference {
        Reference::Uniform(_) => match &ended[0].problem {
            Some(m) => Err(m.clone()),
            None => RunOutput::read(&jobs[0].dir, need_cells).map(Some),
        },
        Reference::Dir(d) => RunOutput::read(d, need_cells).map(Some),
        Reference::Exact(_) | Reference::Nothing => Ok(None),
    };
    if let (Reference::Dir(_), Ok(Some(r))) = (&p.reference, &reference_out)
        && let Some(t) = r.compute_wall()
    {
        reference_walls.push(t);
    }
    let reference_out = match reference_out {
        Ok(Some(r)) if r.status() != "completed" => Err(format!(
            "the reference run failed: {}",
            r.error().unwrap_or_default()
        )),
        other => other,
    };
    // Each variant's outputs: the first repetition's files, every
    // repetition's wall time.
    let mut rows: Vec<Row> = p
        .variants
        .iter()
        .map(|v| Row {
            name: v.name.clone(),
            values: v.values.clone(),
            sets: v.sets.clone(),
            status: "failed".into(),
            error: None,
            walls: Vec::new(),
            zone_cycles: None,
            peak_rss_mb: None,
            amr_overhead: None,
            cycles: None,
            metrics: vec![Measured::default(); p.metrics.len()],
        })
        .collect();
    let mut outputs: Vec<Option<RunOutput>> = vec![None; rows.len()];
    for ((job, e), w) in jobs.iter().zip(&ended).zip(&who) {
        let Some(k) = *w else {
            // A repetition of the reference: its wall time.
            if e.problem.is_none()
                && let Ok(o) = RunOutput::read(&job.dir, false)
                && o.status() == "completed"
                && let Some(t) = o.compute_wall()
            {
                reference_walls.push(t);
            }
            continue;
        };
        let row = &mut rows[k];
        let first = outputs[k].is_none() && row.error.is_none();
        if let Some(m) = &e.problem {
            row.error.get_or_insert_with(|| m.clone());
            continue;
        }
        match RunOutput::read(&job.dir, first && need_cells) {
            Ok(o) => {
                if let Some(w) = o.compute_wall() {
                    row.walls.push(w);
                }
                if first {
                    row.status = o.status().to_string();
                    row.error = o.error();
                    row.zone_cycles = o.figure(&["zone_cycles"]);
                    row.peak_rss_mb = o.figure(&["peak_rss_mb"]);
                    row.amr_overhead = o.amr_overhead();
                    row.cycles = o.figure(&["cycles"]);
                    outputs[k] = Some(o);
                } else if o.status() != "completed" && row.status == "completed" {
                    row.status = "failed".into();
                    row.error = o.error();
                }
            }
            Err(m) => {
                row.error.get_or_insert(m);
            }
        }
    }
    for (row, o) in rows.iter_mut().zip(&outputs) {
        let Some(o) = o else { continue };
        if row.status != "completed" {
            continue;
        }
        row.metrics = p
            .metrics
            .iter()
            .map(|m| measure(m, o, &p.reference, &reference_out))
            .collect();
    }
    let reference_figures: Vec<Option<f64>> = p
        .metrics
        .iter()
        .map(|m| match (&reference_out, &m.kind) {
            (Ok(Some(r)), k) if !matches!(k, MetricKind::L1(_)) => r.scalar(k),
            _ => None,
        })
        .collect();
    let study = report::Study {
        scene: args.scene.clone(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        keys: p.varies.iter().map(|v| v.key.clone()).collect(),
        metrics: p.metrics.clone(),
        reference: p.reference_name.clone(),
        reference_dir: match &p.reference {
            Reference::Uniform(_) => Some(out.join("reference")),
            Reference::Dir(d) => Some(d.clone()),
            Reference::Exact(_) | Reference::Nothing => None,
        },
        reference_sets: match &p.reference {
            Reference::Uniform(s) => s.clone(),
            _ => Vec::new(),
        },
        reference_error: reference_out.as_ref().err().cloned(),
        reference_output: reference_out.as_ref().ok().cloned().flatten(),
        reference_figures,
        reference_walls,
        rows,
    };
    let mut code = ExitCode::SUCCESS;
    if let Err(e) = report::write(&out, &study) {
        eprintln!("error: {e}");
        code = ExitCode::from(crate::run::EXIT_IO);
    }
    print!("{}", report::table(&study));
    if let Some(e) = &study.reference_error {
        eprintln!("error: the reference has no results: {e}");
    }
    let failed = study
        .rows
        .iter()
        .filter(|r| r.status != "completed")
        .count();
    if failed > 0 {
        eprintln!(
            "{failed} of {} variants failed (see their rows and run.log)",
            study.rows.len()
        );
    }
    eprintln!("study written to {}", out.display());
    if code == ExitCode::SUCCESS && (failed > 0 || study.reference_error.is_some()) {
        code = ExitCode::from(EXIT_NUMERICAL);
    }
    code
}

/// One metric of a completed variant against the reference.
fn measure(
    m: &Metric,
    run: &RunOutput,
    reference: &Reference,
    reference_out: &Result<Option<RunOutput>, String>,
) -> Measured {
    let mut out = Measured::default();
    match (&m.kind, reference, reference_out) {
        (MetricKind::L1(field), Reference::Exact(ex), _) => {
            match measure::l1_against_exact(run, ex, field) {
                Ok((d, n)) => {
                    out.value = Some(d);
                    out.reference = Some(n);
                    out.error = (n > 0.0).then(|| d / n);
                }
                Err(e) => out.note = Some(e),
            }
        }
        (MetricKind::L1(field), _, Ok(Some(r))) => match measure::l1_against_run(run, r, field) {
            Ok((d, n)) => {
                out.value = Some(d);
                out.reference = Some(n);
                out.error = (n > 0.0).then(|| d / n);
                if n == 0.0 {
                    out.note = Some("the reference field is zero".into());
                }
            }
            Err(e) => out.note = Some(e),
        },
        (MetricKind::L1(_), _, _) => out.note = Some("no reference".into()),
        (k, Reference::Nothing, _) => out.value = run.scalar(k),
        (k, Reference::Exact(_), _) => {
            out.value = run.scalar(k);
            out.note = Some("the exact solution gives cell fields only".into());
        }
        (k, _, Ok(Some(r))) => {
            out.value = run.scalar(k);
            out.reference = r.scalar(k);
            match (out.value, out.reference) {
                (Some(v), Some(rv)) => out.error = Some(measure::scalar_error(v, rv)),
                (None, _) => out.note = Some("the run has no value".into()),
                (_, None) => out.note = Some("the reference has no value".into()),
            }
        }
        (k, _, _) => {
            out.value = run.scalar(k);
            out.note = Some("no reference".into());
        }
    }
    out
}
