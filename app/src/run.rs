//! `spall run` and `spall check`: load the scene, run it headless, write the
//! output files, map the outcome to the exit status.

use crate::RunArgs;
use crate::outputs::Outputs;
use crate::ranks::Ranks;
use crate::report::{scene_error, scene_error_text};
use crate::scenes;
use crate::steer::{self, LoopConfig, LoopEnd, Request, Snapshot, Steer};
use crate::{tui, web};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use spall_solver::comm::Comm;
use spall_solver::{Scene, Simulation, SolverError};
use spall_viz::h5::Checkpoint;
use spall_viz::record::{Recorder, RecorderConfig, ServeConfig};
use spall_viz::{RunInfo, Summary};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Exit status for an invalid command line or scene.
pub const EXIT_INVALID: u8 = 2;
/// Exit status for a numerical failure.
pub const EXIT_NUMERICAL: u8 = 3;
/// Exit status for an output that could not be written.
pub const EXIT_IO: u8 = 1;

/// A scene's text and the name to report it by.
pub struct SceneText {
    /// File name (or bundled name).
    pub name: String,
    /// Stem for the default output directory.
    pub stem: String,
    /// The TOML.
    pub text: String,
}

/// Read a scene file, or a bundled scene by name.
pub fn read_scene(arg: &str) -> Result<SceneText, String> {
    let path = Path::new(arg);
    match read_limited(path, SCENE_BYTES_MAX) {
        Ok(text) => Ok(SceneText {
            name: arg.to_string(),
            stem: path
                .file_stem()
                .map_or("scene".into(), |s| s.to_string_lossy().into_owned()),
            text,
        }),
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(format!("cannot read scene {arg}: {e}"))
        }
        Err(e) => match scenes::find(arg) {
            Some(s) => Ok(SceneText {
                name: format!("{} (bundled)", s.path),
                stem: Path::new(s.path)
                    .file_stem()
                    .map_or("scene".into(), |x| x.to_string_lossy().into_owned()),
                text: s.text.to_string(),
            }),
            None => Err(format!(
                "cannot read scene {arg}: {e} (and it is not a bundled scene; see `spall scenes`)"
            )),
        },
    }
}

/// The most worker threads a run may ask for on a machine of `cores` cores:
/// more only adds switching, and a mistyped count (`--threads 100000`) would
/// try to start that many threads.
pub fn max_threads(cores: usize) -> usize {
    (4 * cores).clamp(4, 1024)
}

/// The largest scene file read (a scene is a few kB; tables of thousands of
/// points stay far below this).
pub const SCENE_BYTES_MAX: u64 = 4 << 20;

/// The text of `path` if it is at most `max` bytes of UTF-8. Reads at most
/// `max + 1` bytes, so an endless stream (`/dev/zero`) or a huge file is
/// refused without being read whole.
pub fn read_limited(path: &Path, max: u64) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let file = std::fs::File::open(path)?;
    if file.metadata()?.is_dir() {
        return Err(Error::new(ErrorKind::InvalidInput, "it is a directory"));
    }
    let mut bytes = Vec::new();
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(Error::new(
            ErrorKind::InvalidData,
            format!(
                "it is larger than {} MB, far more than a scene needs",
                max >> 20
            ),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        Error::new(
            ErrorKind::InvalidData,
            format!(
                "it is not UTF-8 text (byte {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// The memory this machine can give a run (bytes; `MemAvailable` of
/// /proc/meminfo), if known.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuse a scene whose base and static levels alone need more memory than
/// `available` (bytes), saying how much it needs.
pub fn fits_in_memory(
    pre: &spall_solver::scene::preflight::Preflight,
    available: Option<u64>,
) -> Result<(), SolverError> {
    match available {
        Some(avail) if pre.bytes > avail => Err(SolverError::scene(
            "mesh.cells",
            format!(
                "the run needs about {:.1} GB ({} cells{} at about {} bytes each, ghost layers included) and this machine has {:.1} GB available",
                pre.bytes as f64 / 1e9,
                pre.cells,
                if pre.static_cells > 0 {
                    format!(" and {} on static AMR levels", pre.static_cells)
                } else {
                    String::new()
                },
                pre.bytes_per_cell,
                avail as f64 / 1e9
            ),
        )),
        _ => Ok(()),
    }
}

/// A scene fitted to the machine's memory, its preflight and the note that
/// says it was made lean ([`fit_memory`]).
pub type Fitted = (
    Scene,
    spall_solver::scene::preflight::Preflight,
    Option<String>,
);

/// The scene to run in `available` bytes: as it is when it fits (or the
/// memory is unknown); lean (`memory.lean = true`, the same results bit for
/// bit, a slower corrector) when only that fits, with a note; else the
/// error of [`fits_in_memory`] for the scene as given.
pub fn fit_memory(
    scene: Scene,
    pre: spall_solver::scene::preflight::Preflight,
    available: Option<u64>,
) -> Result<Fitted, SolverError> {
    let fits = fits_in_memory(&pre, available);
    let lean_applies = spall_solver::scene::preflight::lean_applies(&scene);
    if fits.is_ok() || scene.memory.lean || !lean_applies {
        return fits.map(|()| (scene, pre, None));
    }
    let mut lean = scene.clone();
    lean.memory.lean = true;
    let lean_pre = spall_solver::scene::preflight::preflight(&lean)?;
    if fits_in_memory(&lean_pre, available).is_err() {
        return fits.map(|()| (scene, pre, None));
    }
    let note = format!(
        "the run needs about {:.1} GB and this machine has {:.1} GB available: running lean (`memory.lean = true`, about {:.1} GB: the corrector recomputes the viscous forces instead of keeping them; the same results, a slower step)",
        pre.bytes as f64 / 1e9,
        available.unwrap_or(0) as f64 / 1e9,
        lean_pre.bytes as f64 / 1e9
    );
    Ok((lean, lean_pre, Some(note)))
}

/// A scene read, validated and preflighted.
pub type Loaded = (SceneText, Scene, spall_solver::scene::preflight::Preflight);

/// Read, validate and preflight a scene (nothing allocated for its fields);
/// an error is printed, and its exit status returned.
pub fn load(arg: &str, set: &[String]) -> Result<Loaded, ExitCode> {
    let src = read_scene(arg).map_err(|m| {
        crate::say!("error: {m}");
        ExitCode::from(EXIT_INVALID)
    })?;
    let loaded = spall_solver::scene::load(&src.text, set).and_then(|s| {
        let (s, pre, note) = spall_solver::scene::preflight::preflight(&s)
            .and_then(|pre| fit_memory(s, pre, available_memory()))
            .map_err(|e| spall_solver::scene::attribute(&src.text, set, e))?;
        if let Some(note) = note {
            crate::say!("note: {}: {note}", src.name);
        }
        Ok((s, pre))
    });
    match loaded {
        Ok((s, pre)) => Ok((src, s, pre)),
        Err(SolverError::Scene(issue)) => {
            scene_error(&src.name, &src.text, &issue);
            Err(ExitCode::from(EXIT_INVALID))
        }
        Err(e) => {
            crate::say!("error: {}: {e}", src.name);
            Err(ExitCode::from(EXIT_INVALID))
        }
    }
}

/// Print the scene's settings that have no effect
/// ([`spall_solver::scene::validate::inert`]) or risk a wrong answer
/// ([`spall_solver::scene::validate::risky`]) as notes.
pub fn print_notes(src: &SceneText, scene: &Scene) {
    let notes = spall_solver::scene::validate::inert(scene)
        .into_iter()
        .chain(spall_solver::scene::validate::risky(scene));
    for (key, reason) in notes {
        if reason.starts_with(&key) {
            crate::say!("note: {}: {reason}", src.name);
        } else {
            crate::say!("note: {}: `{key}` {reason}", src.name);
        }
    }
}

/// What a scene models, in a few lines: geometry, each material's laws,
/// AMR, ALE, and the memory a cell needs.
pub fn physics_lines(
    scene: &Scene,
    pre: &spall_solver::scene::preflight::Preflight,
) -> Vec<String> {
    use spall_solver::scene::{EosSpec, StrengthSpec};
    let mut lines = vec![format!("physics: {} geometry", scene.scene.geometry.name())];
    for m in &scene.material {
        let eos = match m.eos {
            EosSpec::Linear { .. } => "linear EOS",
            EosSpec::MieGruneisen { .. } => "Mie-Gruneisen EOS",
            EosSpec::IdealGas { .. } => "ideal gas",
        };
        let strength = match m.strength {
            None => "no strength (a fluid)",
            Some(StrengthSpec::Elastic { .. }) => "elastic",
            Some(StrengthSpec::PerfectPlastic { .. }) => "perfectly plastic",
            Some(StrengthSpec::PowerLaw { .. }) => "power-law hardening",
            Some(StrengthSpec::JohnsonCook { .. }) => "Johnson-Cook strength",
        };
        let failure = if m.failure.is_some() {
            "Johnson-Cook damage and failure"
        } else {
            "no failure"
        };
        lines.push(format!(
            "  material {}: {eos}, {strength}, {failure}",
            m.name
        ));
    }
    let a = &scene.amr;
    lines.push(if a.max_levels > 1 {
        let ind: Vec<String> = a
            .indicator
            .iter()
            .map(|i| format!("{} > {}", i.field, i.threshold))
            .collect();
        format!(
            "  AMR: {} levels at ratio {}{}{}",
            a.max_levels,
            a.ratio,
            if ind.is_empty() {
                String::new()
            } else {
                format!(", tagging {}", ind.join(" or "))
            },
            if a.static_boxes.is_empty() {
                String::new()
            } else {
                format!(", {} static boxes", a.static_boxes.len())
            }
        )
    } else {
        "  one level (no AMR)".into()
    });
    lines.push(if scene.ale.enabled {
        format!(
            "  ALE: {}",
            match scene.ale.mode {
                Some(spall_solver::scene::AleMode::Eulerian) => "Eulerian return",
                _ => "relaxation",
            }
        )
    } else {
        "  Lagrangian (no ALE)".into()
    });
    // Where lean has an effect, say what it would save.
    use spall_solver::scene::preflight::{BYTES_2D_LEAN, lean_applies};
    let choice = match (lean_applies(scene), scene.memory.lean) {
        (false, _) => String::new(),
        (true, true) => "; lean: the corrector recomputes the viscous forces".to_string(),
        (true, false) => format!(
            "; about {} with memory.lean = true, for a slower step",
            pre.bytes_per_cell.saturating_sub(BYTES_2D_LEAN)
        ),
    };
    lines.push(format!(
        "  memory: about {} bytes per cell (estimated for this physics, ghost layers included{choice})",
        pre.bytes_per_cell
    ));
    lines
}

/// `spall check`.
pub fn check(arg: &str, set: &[String]) -> ExitCode {
    let (src, scene, pre) = match load(arg, set) {
        Ok(x) => x,
        Err(code) => return code,
    };
    print_notes(&src, &scene);
    for line in physics_lines(&scene, &pre) {
        crate::say!("{line}");
    }
    // A closed stdout (`| head`) is not an error of the scene.
    let _ = std::io::Write::write_all(
        &mut std::io::stdout().lock(),
        spall_solver::scene::to_toml(&scene).as_bytes(),
    );
    crate::say!("{}: valid", src.name);
    crate::say!(
        "{} cells{}, about {:.1} MB before any finer dynamic level; first step at most {:.3e} us",
        pre.cells,
        if pre.static_cells > 0 {
            format!(" and {} on static levels", pre.static_cells)
        } else {
            String::new()
        },
        pre.bytes as f64 / 1e6,
        pre.first_step
    );
    ExitCode::SUCCESS
}

pub(crate) fn report_build_error(src: &SceneText, e: SolverError) {
    for line in build_error_lines(src, e) {
        crate::say!("{line}");
    }
}

fn build_error_lines(src: &SceneText, e: SolverError) -> Vec<String> {
    // A scene issue the build found gets its span in the text.
    match spall_solver::scene::attribute(&src.text, &[], e) {
        SolverError::Scene(issue) => vec![scene_error_text(&src.name, &src.text, &issue)],
        other => vec![format!("error: {}: {other}", src.name)],
    }
}

/// `spall run`, on this process's rank of the job (one process, or an
/// `mpirun` job: every rank runs this, rank 0 prints, serves and writes).
pub fn run(args: &RunArgs, ranks: &Ranks) -> ExitCode {
    if let Some(n) = args.threads {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let most = max_threads(cores);
        if n == 0 || n > most {
            crate::say!(
                "error: --threads must be in 1..={most} (4 per core on this machine's {cores} cores; got {n})"
            );
            return ExitCode::from(EXIT_INVALID);
        }
    }
    let (src, scene, _) = match load(&args.scene, &args.set) {
        Ok(x) => x,
        Err(code) => return code,
    };
    print_notes(&src, &scene);
    if scene.scene.geometry == spall_solver::kernels::Geometry::ThreeD {
        return crate::run_hex::run(args, ranks, src, scene);
    }
    let comm = ranks.comm.clone();
    let root = ranks.root();
    // What each rank sets up for itself; a failure on any rank stops all
    // of them before the first collective of the solver.
    let restart = match &args.restart {
        Some(file) => read_restart(file, &scene, &*comm)
            .map(Some)
            .map_err(|e| format!("--restart {}: {e}", file.display())),
        None => Ok(None),
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&src.stem));
    let made = std::fs::create_dir_all(&out)
        .map_err(|e| format!("cannot create the output directory {}: {e}", out.display()));
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| format!("cannot start {threads} worker threads: {e}"));
    // The web server and the recording are rank 0's.
    let listener = match (&args.web, root) {
        (Some(addr), true) => web::bind(addr)
            .map(Some)
            .map_err(|e| format!("--web {addr}: {e}")),
        _ => Ok(None),
    };
    let recording = args.rerun.is_some() || args.rerun_serve || args.rerun_connect.is_some();
    let recorder = if recording && root {
        Recorder::new(&recorder_config(args, &out), "spall")
            .map(Some)
            .map_err(|e| e.to_string())
    } else {
        Ok(None)
    };
    let (handle, commands, snapshots, watch) = steer::channels(&scene.scene.title);
    let web = listener.and_then(|l| match l {
        Some(l) => web::serve(l, handle.clone(), watch.clone())
            .map(Some)
            .map_err(|e| format!("--web: {e}")),
        None => Ok(None),
    });
    let setup = (|| Ok((restart?, made?, pool?, web?, recorder?)))();
    let (restart, (), pool, web, recorder) = match spall_solver::comm::first_error(&*comm, setup) {
        Ok(x) => x,
        Err(e) => {
            crate::say!("error: {e}");
            return ExitCode::from(EXIT_INVALID);
        }
    };
    if let Some(url) = recorder.as_ref().and_then(|r| r.viewer_url.as_ref()) {
        crate::say!("rerun: serving the web viewer on {url}");
    }
    let interactive = root && !args.headless && std::io::stdout().is_terminal();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // The first Ctrl-C (SIGTERM, SIGHUP) stops the run, which writes its
        // outputs; a second one while they are written ends the process.
        let handler = move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        };
        if let Err(e) = ctrlc::set_handler(handler) {
            crate::say!("warning: Ctrl-C will not stop the run cleanly: {e}");
        }
    }
    let viewer_url = recorder.as_ref().and_then(|r| r.viewer_url.clone());
    let web_url = web.as_ref().map(|w| w.url.clone());
    if let Some(url) = &web_url
        && !interactive
    {
        crate::say!("web: serving the workbench on {url}");
    }
    // A UI (the TUI, the web page) draws field views and keeps the final
    // state on show until the user leaves; every rank must know, since both
    // take every rank's part.
    let mut ui = vec![interactive || web.is_some()];
    spall_solver::comm::broadcast(&*comm, 0, &mut ui);
    let ui = ui.first().copied().unwrap_or(false);
    let cfg = LoopConfig {
        start_paused: args.paused,
        view_budget: ui.then_some(steer::VIEW_BUDGET),
        ..LoopConfig::default()
    };
    let solver = {
        let stop = stop.clone();
        let out = out.clone();
        std::thread::Builder::new()
            .name("spall-solver".into())
            .spawn(move || {
                pool.install(move || {
                    solve(
                        &src,
                        &scene,
                        &out,
                        threads,
                        &stop,
                        &commands,
                        snapshots,
                        cfg,
                        restart,
                        (recorder, recording),
                        comm,
                        ui,
                    )
                })
            })
    };
    let solver = match solver {
        Ok(j) => j,
        Err(e) => {
            crate::say!("error: cannot start the solver thread: {e}");
            return ExitCode::from(1);
        }
    };
    let ui_error = if interactive {
        let links = [
            web_url.map(|u| format!("web {u}")),
            viewer_url.map(|u| format!("rerun {u}")),
        ]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join("  ");
        tui::run(
            &handle,
            watch,
            &solver,
            (!links.is_empty()).then_some(links),
        )
        .err()
    } else {
        if root {
            let last = progress(watch, &solver);
            if let Some(url) = &web_url
                && !solver.is_finished()
                && last.is_some_and(|s| s != steer::RunStatus::Stopped)
            {
                crate::say!(
                    "web: the run has ended; its final state stays on {url} until quit (the page's quit button, or POST /api/command {{\"cmd\":\"quit\"}}) or Ctrl-C"
                );
            }
        }
        None
    };
    drop(handle);
    let finished = match solver.join() {
        Ok(f) => f,
        Err(_) => {
            // Every rank says so: the others are stopped by the launcher.
            eprintln!("error: the solver thread panicked; see the message above");
            return ExitCode::from(1);
        }
    };
    // No rank ends before rank 0 has written the outputs: a launcher stops
    // the whole job when the first rank exits with a failure status.
    ranks.comm.barrier();
    // The answers in flight (the one to `quit`) reach their clients.
    if let Some(w) = web {
        w.finish(Duration::from_secs(1));
    }
    if let Some(e) = ui_error {
        crate::say!("error: the terminal UI failed: {e}");
    }
    for line in &finished.lines {
        crate::say!("{line}");
    }
    if let Some(url) = finished
        .recorder
        .as_ref()
        .and_then(|r| r.viewer_url.clone())
        && !stop.load(Ordering::SeqCst)
    {
        // The recording stays viewable until the user is done with it.
        crate::say!("rerun: the run has ended; the web viewer stays up on {url} until Ctrl-C");
        while !stop.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    ExitCode::from(finished.code)
}

/// Where `--rerun`, `--rerun-serve` and `--rerun-connect` send the
/// recording (a bare `--rerun` file name is put in the output directory).
pub(crate) fn recorder_config(args: &RunArgs, out: &Path) -> RecorderConfig {
    RecorderConfig {
        file: args.rerun.as_ref().map(|f| {
            if f.is_absolute() || f.parent().is_some_and(|p| !p.as_os_str().is_empty()) {
                f.clone()
            } else {
                out.join(f)
            }
        }),
        serve: args.rerun_serve.then_some(ServeConfig {
            web_port: args.rerun_web_port,
            grpc_port: args.rerun_grpc_port,
        }),
        connect: args.rerun_connect.clone(),
    }
}

/// Read a checkpoint and check that `scene` is the scene that wrote it (only
/// `time.t_end`, `time.max_cycles` and `[output]` may differ). On a
/// distributed run each rank reads the patches it will own only.
fn read_restart(file: &Path, scene: &Scene, comm: &dyn Comm) -> Result<Checkpoint, String> {
    let (rank, ranks) = (comm.rank(), comm.size());
    let mine = |_level: usize, boxes: &[spall_solver::boxes::IBox<2>]| {
        let map = spall_solver::distribution::DistributionMap::for_level(boxes, ranks);
        (0..boxes.len()).map(|k| map.owns(rank, k)).collect()
    };
    let cp = spall_viz::h5::read_checkpoint_selected(file, &mine).map_err(|e| e.to_string())?;
    same_scene(&cp.scene, scene)?;
    left_to_run(cp.state.t, scene)?;
    Ok(cp)
}

/// Whether a run restarted at time `t` has anything to do before the
/// scene's `time.t_end`.
pub(crate) fn left_to_run(t: f64, scene: &Scene) -> Result<(), String> {
    let t_end = scene.time.t_end.get();
    if t >= t_end {
        return Err(format!(
            "the checkpoint is at t = {t:e} us, at or after time.t_end = {t_end:e} us: nothing is left to run (raise it, e.g. --set time.t_end={:e})",
            2.0 * t.max(t_end)
        ));
    }
    Ok(())
}

/// Whether a checkpoint's scene text `then` is `scene` up to what a
/// restart may change (`time.t_end`, `time.max_cycles`, `[output]`); if
/// not, which tables differ.
pub(crate) fn same_scene(then: &str, scene: &Scene) -> Result<(), String> {
    let parse = |text: &str| -> Result<toml::Table, String> {
        let mut t: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        if let Some(toml::Value::Table(time)) = t.get_mut("time") {
            time.remove("t_end");
            time.remove("max_cycles");
        }
        t.remove("output");
        Ok(t)
    };
    let then = parse(then).map_err(|e| format!("its scene text does not parse: {e}"))?;
    let now = parse(&spall_solver::scene::to_toml(scene))?;
    if then != now {
        let mut keys: Vec<&String> = then.keys().chain(now.keys()).collect();
        keys.sort();
        keys.dedup();
        let differ: Vec<String> = keys
            .into_iter()
            .filter(|k| then.get(*k) != now.get(*k))
            .map(|k| format!("[{k}]"))
            .collect();
        return Err(format!(
            "it was written by a different scene ({} differ); only time.t_end, time.max_cycles \
             and [output] may change on a restart",
            differ.join(", ")
        ));
    }
    Ok(())
}

/// What the solver thread hands back: the exit status and the lines to print
/// once the terminal is restored.
pub struct Finished {
    /// Exit status.
    pub code: u8,
    /// Messages for stderr.
    pub lines: Vec<String>,
    /// The recording, kept alive while its web viewer is still wanted.
    pub recorder: Option<Recorder>,
}

/// The headless progress bar: follows the snapshots until the run ends;
/// the status it ended with (`None` if the solver ended without saying).
fn progress(
    mut watch: watch::Receiver<Arc<Snapshot>>,
    solver: &std::thread::JoinHandle<Finished>,
) -> Option<steer::RunStatus> {
    let mut bar: Option<ProgressBar> = None;
    let mut last = None;
    while !solver.is_finished() {
        let snap = watch.borrow_and_update().clone();
        if snap.status.ended() {
            last = Some(snap.status);
            break;
        }
        if snap.status != steer::RunStatus::Starting {
            let b = bar.get_or_insert_with(|| progress_bar(snap.t_end));
            b.set_position((1000.0 * snap.t / snap.t_end.max(1e-300)) as u64);
            b.set_message(format!(
                "t = {:.4e} us, cycle {}, dt = {:.3e}{}",
                snap.t,
                snap.cycle,
                snap.dt,
                if snap.paused { " (paused)" } else { "" }
            ));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    last
}

/// The solver thread: build the simulation, run the steering loop, write the
/// outputs (also after a failure or a quit), publish the final snapshot and,
/// with a UI (`hold`), keep the final state on show until the user leaves.
#[allow(clippy::too_many_arguments)]
fn solve(
    src: &SceneText,
    scene: &Scene,
    out: &Path,
    threads: usize,
    stop: &AtomicBool,
    commands: &mpsc::Receiver<Request>,
    snapshots: watch::Sender<Arc<Snapshot>>,
    cfg: LoopConfig,
    restart: Option<Checkpoint>,
    (recorder, recording): (Option<Recorder>, bool),
    comm: Arc<dyn Comm>,
    hold: bool,
) -> Finished {
    let wall = Instant::now();
    let mut lines = Vec::new();
    let fail = |snapshots: &watch::Sender<Arc<Snapshot>>, lines: Vec<String>, code: u8| {
        let mut s = Snapshot::starting(&scene.scene.title);
        s.status = steer::RunStatus::Failed;
        s.error = lines.first().cloned();
        snapshots.send_replace(Arc::new(s));
        Finished {
            code,
            lines,
            recorder: None,
        }
    };
    let built = match &restart {
        // Every rank has read the data of the patches it owns.
        Some(cp) => Simulation::restore_on(scene, &cp.state, comm),
        // `load` has run the scene's preflight already.
        None => spall_solver::scene::build::build_on(scene, comm),
    };
    let mut sim = match (built, &restart) {
        (Ok(s), _) => s,
        (Err(SolverError::Restart(why)), Some(cp)) => {
            let line = format!("error: --restart {}: {why}", cp.file.display());
            return fail(&snapshots, vec![line], EXIT_INVALID);
        }
        (Err(e), _) => {
            return fail(&snapshots, build_error_lines(src, e), EXIT_INVALID);
        }
    };
    let mut obs = match Outputs::start(out, scene, &mut sim, recorder, recording) {
        Ok(o) => o,
        Err(e) => return fail(&snapshots, vec![format!("error: {e}")], EXIT_INVALID),
    };
    let mut io_error = None;

    let (end, memory) = {
        let mut steer = Steer::new(&mut sim, cfg.clone(), snapshots.clone());
        let end = steer.run(commands, stop, &mut obs);
        (end, steer.into_memory())
    };
    let (failure, numerical) = match &end {
        LoopEnd::Completed => (None, false),
        LoopEnd::Quit => (
            Some(format!(
                "stopped by the user (quit) at t = {:.6e} us, cycle {}",
                sim.time(),
                sim.cycle()
            )),
            false,
        ),
        LoopEnd::Interrupted => (
            Some(format!(
                "interrupted by the user at t = {:.6e} us, cycle {}",
                sim.time(),
                sim.cycle()
            )),
            false,
        ),
        LoopEnd::Failed { message, numerical } => (Some(message.clone()), *numerical),
        LoopEnd::Output(e) => {
            io_error = Some(e.clone());
            (None, false)
        }
    };
    if io_error.is_none()
        && let Err(e) = obs.record(&mut sim)
    {
        io_error = Some(e);
    }
    if io_error.is_none()
        && let Err(e) = obs.finish(&mut sim)
    {
        io_error = Some(e);
    }
    let t = Instant::now();
    let mut write_errors = Vec::new();
    if let Err(e) = obs.flush() {
        write_errors.push(e);
    }
    write_errors.extend(write_tables(&sim, out));
    obs.io_time += t.elapsed();
    // The plots are a convenience: a machine without fonts still gets every
    // contract file and a clean exit status. (They count their own time.)
    if let Err(e) = obs.plots() {
        lines.push(format!("warning: no history plots: {e}"));
    }
    let root = sim.comm().rank() == 0;
    if let Some(e) = io_error.take() {
        write_errors.push(e);
    }
    let error = failure.clone().or_else(|| write_errors.first().cloned());
    let info = RunInfo {
        scene: src.name.clone(),
        error: error.clone(),
        wall_s: wall.elapsed().as_secs_f64(),
        threads,
        io_s: obs.io_time.as_secs_f64(),
        max_cells: obs.max_cells,
        zone_cycles_at_start: restart.as_ref().map_or(0, |c| c.state.zone_cycles),
        cycles_at_start: restart.as_ref().map_or(0, |c| c.state.cycle),
    };
    let summary = Summary::new(&mut sim, &info);
    if root && let Err(e) = summary.write(&out.join("summary.json")) {
        write_errors.push(e.to_string());
    }
    for e in &write_errors {
        lines.push(format!("error: {e}"));
    }
    lines.extend(summary_lines(&summary, out));
    let code = if let Some(f) = &failure {
        lines.push(format!("error: {}: {f}", src.name));
        lines.push(format!(
            "the last good state (t = {:.6e} us) is in {}",
            sim.time(),
            out.display()
        ));
        if numerical { EXIT_NUMERICAL } else { 130 }
    } else if !write_errors.is_empty() {
        1
    } else {
        0
    };
    let status = match (&end, code) {
        (LoopEnd::Completed, 0) => steer::RunStatus::Completed,
        (LoopEnd::Quit | LoopEnd::Interrupted, _) => steer::RunStatus::Stopped,
        _ => steer::RunStatus::Failed,
    };
    let mut steer = Steer::with_memory(&mut sim, cfg, snapshots, memory);
    if hold && status != steer::RunStatus::Stopped {
        // The final state stays on show (TUI, web page) until the user leaves.
        steer.hold(commands, stop, &mut obs, status, error);
    } else {
        steer.publish(status, error);
    }
    Finished {
        code,
        lines,
        recorder: obs.take_recorder(),
    }
}

pub(crate) fn progress_bar(t_end: f64) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr());
    let style =
        ProgressStyle::with_template("{elapsed_precise} [{bar:32}] {percent:>3}% ETA {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(format!("t_end = {t_end:.4e} us"));
    bar
}

pub(crate) fn summary_lines(s: &Summary, out: &Path) -> Vec<String> {
    let mut lines = vec![format!(
        "{}: {} at t = {:.6e} us after {} cycles; {} cells; wall {:.2} s, grind {:.1} ns/cell-cycle on {} thread(s); energy error {:.2e}, mass error {:.1e}; max eps_p {:.4}; outputs in {}",
        s.scene,
        s.status,
        s.t_final,
        s.cycles,
        s.cells.final_cells,
        s.wall_s,
        s.grind_ns,
        s.threads,
        s.energy.relative_error,
        s.mass.relative_error,
        s.max.eps_p,
        out.display()
    )];
    if s.energy.relative_error > 1e-2 && s.cells.per_level.len() > 1 {
        lines.push(format!(
            "warning: the energy error {:.1e} exceeds 1%. On an adaptive hierarchy a larger \
             amr.buffer keeps the coarse-fine interfaces further from steep gradients \
             (docs/verification.md, \"AMR\").",
            s.energy.relative_error
        ));
    }
    lines
}

/// Write `cells.csv` and `nodes.csv`: every rank streams its records, band
/// by band, to rank 0, which writes them in the order of a serial run and
/// never holds more than one band. Every rank takes part to the end even
/// when rank 0 cannot write (it says why, once per file).
fn write_tables(sim: &Simulation, out: &Path) -> Vec<String> {
    use spall_solver::diagnostics::STREAM_BATCH;
    use spall_viz::{Table, VizError};
    let root = sim.comm().rank() == 0;
    // Rank 0's table, or the first reason it could not write; None elsewhere.
    type Sink = Option<Result<Table, String>>;
    let open = |name: &str, make: fn(&Path) -> Result<Table, VizError>| -> Sink {
        root.then(|| make(&out.join(name)).map_err(|e| e.to_string()))
    };
    let feed = |sink: &mut Sink, rows: &mut dyn FnMut(&mut Table) -> Result<(), VizError>| {
        if let Some(Ok(t)) = sink.as_mut()
            && let Err(e) = rows(t)
        {
            *sink = Some(Err(e.to_string()));
        }
    };
    let mut cells = open("cells.csv", Table::cells);
    sim.stream_cell_records(STREAM_BATCH, &mut |piece| {
        feed(&mut cells, &mut |t| t.cell_rows(piece));
    });
    let mut nodes = open("nodes.csv", Table::nodes);
    sim.stream_node_records(STREAM_BATCH, &mut |piece| {
        feed(&mut nodes, &mut |t| t.node_rows(piece));
    });
    [cells, nodes]
        .into_iter()
        .flatten()
        .filter_map(|t| t.and_then(|t| t.finish().map_err(|e| e.to_string())).err())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn impact(sets: &[&str]) -> (Scene, spall_solver::scene::preflight::Preflight) {
        let text = include_str!("../../inputs/paper/impact_2d.toml");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = spall_solver::scene::load(text, &sets).expect("scene");
        let pre = spall_solver::scene::preflight::preflight(&s).expect("preflight");
        (s, pre)
    }

    #[test]
    fn a_run_that_fits_only_lean_runs_lean_and_one_that_does_not_fit_is_refused() {
        let (s, pre) = impact(&[]);
        let (_, lean_pre) = impact(&["memory.lean=true"]);
        assert!(lean_pre.bytes < pre.bytes);
        // Room for it: as it is.
        let (s1, _, note) = fit_memory(s.clone(), pre.clone(), Some(pre.bytes)).expect("fits");
        assert!(!s1.memory.lean && note.is_none());
        // Unknown memory: as it is.
        let (s1, _, _) = fit_memory(s.clone(), pre.clone(), None).expect("unknown");
        assert!(!s1.memory.lean);
        // Room for the lean run only: lean, with a note and its estimate.
        let (s1, p1, note) =
            fit_memory(s.clone(), pre.clone(), Some(lean_pre.bytes)).expect("lean fits");
        assert!(s1.memory.lean && p1 == lean_pre);
        assert!(note.is_some_and(|n| n.contains("running lean")));
        // Not even lean: refused, naming the key and the default's need.
        match fit_memory(s, pre.clone(), Some(lean_pre.bytes - 1)) {
            Err(SolverError::Scene(i)) => {
                assert_eq!(i.key, "mesh.cells");
                assert!(i.reason.contains("GB available"), "{}", i.reason);
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
        // Axisymmetric runs keep their forces: no lean fallback.
        let (rz, rz_pre) = impact(&["scene.geometry='axisymmetric'"]);
        assert!(fit_memory(rz, rz_pre.clone(), Some(rz_pre.bytes - 1)).is_err());
    }
}
