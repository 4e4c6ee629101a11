//! `spall run` for a 3D scene (`geometry = "3d"`): one level of blocks of
//! hexahedra, headless, on one process or the ranks of an `mpirun` job
//! (every rank steps its blocks and takes part in every collective; rank 0
//! prints and writes). It writes the contract's files with their 3D
//! columns (`history.csv` with `.z`/`.w` probe columns, `cells.csv` with `k`
//! and `z`, `nodes.csv` with `k`, `z` and `w`, `summary.json`), the history
//! plots, and with `output.fields_every` the field dumps `fields_<n>.h5` and
//! `fields.xdmf` (hexahedra, for ParaView); a numerical failure keeps the last good state in them.
//! With `output.checkpoint_every` it writes `checkpoint_<cycle>.h5`, and
//! `--restart FILE` continues from one bit-identically, on any rank count.
//! What a 3D run cannot do yet (the workbench) is refused up front with the
//! reason. `--rerun` (and `--rerun-serve`, `--rerun-connect`)
//! records the block's outer surface coloured by εp, damage, pressure and
//! density every `output.rerun_every` µs, with the history's scalars.

use crate::RunArgs;
use crate::outputs::Every;
use crate::ranks::Ranks;
use crate::run::{EXIT_INVALID, EXIT_NUMERICAL, SceneText, report_build_error};
use spall_solver::comm::{Comm, any, first_error};
use spall_solver::{HexSimulation, Scene, SolverError};
use spall_viz::h5::hex::{
    Checkpoint3, Dump3, read_checkpoint3, write_checkpoint3, write_fields3, write_xdmf3,
};
use spall_viz::plots::{PlotSeries, write_plots};
use spall_viz::record::Recorder;
use spall_viz::{HistoryRow, HistoryWriter, RunInfo, Summary, Table};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Options of `spall run` a 3D run does not take yet, with the reason.
fn refused(args: &RunArgs) -> Option<String> {
    let why = "is not available for 3D scenes in this build";
    let opts = [("--web", args.web.is_some()), ("--paused", args.paused)];
    opts.iter()
        .find(|(_, on)| *on)
        .map(|(name, _)| format!("{name} {why} (3D runs are headless; record them with --rerun)"))
}

/// Run a validated 3D scene.
pub fn run(args: &RunArgs, ranks: &Ranks, src: SceneText, scene: Scene) -> ExitCode {
    if let Some(why) = refused(args) {
        crate::say!("error: {}: {why}", src.name);
        return ExitCode::from(EXIT_INVALID);
    }
    if !args.headless && ranks.root() && std::io::stdout().is_terminal() {
        crate::say!("note: the terminal workbench does not show 3D runs yet; running headless");
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&src.stem));
    if let Err(e) = std::fs::create_dir_all(&out) {
        crate::say!(
            "error: cannot create the output directory {}: {e}",
            out.display()
        );
        return ExitCode::from(EXIT_INVALID);
    }
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(p) => p,
        Err(e) => {
            crate::say!("error: cannot start {threads} worker threads: {e}");
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let handler = move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        };
        if let Err(e) = ctrlc::set_handler(handler) {
            crate::say!("warning: Ctrl-C will not stop the run cleanly: {e}");
        }
    }
    let restart = match &args.restart {
        Some(file) => match read_checkpoint3(file)
            .map_err(|e| e.to_string())
            .and_then(|cp| crate::run::same_scene(&cp.scene, &scene).map(|()| cp))
            .and_then(|cp| crate::run::left_to_run(cp.state.t, &scene).map(|()| cp))
        {
            Ok(cp) => Some(cp),
            Err(e) => {
                crate::say!("error: --restart {}: {e}", file.display());
                return ExitCode::from(EXIT_INVALID);
            }
        },
        None => None,
    };
    let recording = args.rerun.is_some() || args.rerun_serve || args.rerun_connect.is_some();
    let recorder = if recording && ranks.root() {
        match Recorder::new(&crate::run::recorder_config(args, &out), "spall") {
            Ok(r) => {
                if let Some(url) = &r.viewer_url {
                    crate::say!("rerun: serving the web viewer on {url}");
                }
                Some(r)
            }
            Err(e) => {
                crate::say!("error: {e}");
                return ExitCode::from(EXIT_INVALID);
            }
        }
    } else {
        None
    };
    let job = Job {
        src: &src,
        scene: &scene,
        out: &out,
        threads,
        comm: ranks.comm.clone(),
    };
    let code = pool.install(|| solve(&job, &stop, restart, recording, recorder));
    // No rank ends before rank 0 has written the outputs: a launcher stops
    // the whole job when the first rank exits with a failure status.
    ranks.comm.barrier();
    code
}

/// What a 3D run is: its scene, where it writes, its threads and ranks.
struct Job<'a> {
    src: &'a SceneText,
    scene: &'a Scene,
    out: &'a Path,
    threads: usize,
    comm: Arc<dyn Comm>,
}

/// The outputs of a 3D run as it goes: the history file, the series the
/// plots draw, and the field dumps with their XDMF series.
struct History {
    /// Rank 0, which writes (every rank computes what is written).
    root: bool,
    recorder: Option<Recorder>,
    frames: Option<Every>,
    /// Time of the last frame logged.
    last_frame: Option<f64>,
    scene_toml: String,
    checkpoints: Option<Every>,
    writer: Option<HistoryWriter>,
    series: PlotSeries,
    every: u64,
    io: Duration,
    out: PathBuf,
    cells: [usize; 3],
    fields: Option<Every>,
    dumps: Vec<Dump3>,
}

impl History {
    fn record(&mut self, sim: &mut HexSimulation) -> Result<(), String> {
        let t = Instant::now();
        let row = HistoryRow::observe_hex(sim);
        self.series.push(
            row.t,
            row.kinetic,
            row.internal,
            row.kinetic + row.internal - row.boundary_work,
            row.dt,
            row.max_eps_p,
            vec![row.cells as usize],
        );
        let mut r = match self.writer.as_mut() {
            Some(w) => w.write(&row).map_err(|e| e.to_string()),
            None => Ok(()),
        };
        if let Some(rec) = self.recorder.as_mut()
            && r.is_ok()
        {
            r = rec.scalars(&row).map_err(|e| e.to_string());
        }
        self.io += t.elapsed();
        r
    }

    /// Log a Rerun frame of the level now (when recording; every rank
    /// gathers the records, rank 0 logs them).
    fn frame(&mut self, sim: &HexSimulation) -> Result<(), String> {
        if self.frames.is_none() {
            return Ok(());
        }
        let t = Instant::now();
        self.last_frame = Some(sim.time());
        let (nodes, cells) = (sim.node_records(), sim.cell_records());
        let r = match self.recorder.as_mut() {
            Some(rec) => rec
                .frame3(sim.time(), sim.cycle(), self.cells, &nodes, &cells)
                .map_err(|e| e.to_string()),
            None => Ok(()),
        };
        self.io += t.elapsed();
        r
    }

    /// Write `fields_<n>.h5` and rewrite `fields.xdmf`.
    fn dump(&mut self, sim: &HexSimulation) -> Result<(), String> {
        let t = Instant::now();
        let file = format!("fields_{}.h5", self.dumps.len());
        let (nodes, cells) = (sim.node_records(), sim.cell_records());
        if self.root {
            write_fields3(
                &self.out.join(&file),
                sim.time(),
                sim.cycle(),
                self.cells,
                &nodes,
                &cells,
            )
            .map_err(|e| e.to_string())?;
        }
        self.dumps.push(Dump3 {
            t: sim.time(),
            file,
            cells: sim.cells() as usize,
            nodes: nodes.len(),
        });
        let r = if self.root {
            write_xdmf3(&self.out.join("fields.xdmf"), &self.dumps).map_err(|e| e.to_string())
        } else {
            Ok(())
        };
        self.io += t.elapsed();
        r
    }

    /// Write `checkpoint_<cycle>.h5`.
    fn checkpoint(&mut self, sim: &HexSimulation) -> Result<(), String> {
        let t = Instant::now();
        let path = self.out.join(format!("checkpoint_{}.h5", sim.cycle()));
        let state = sim.run_state();
        let r = if self.root {
            write_checkpoint3(&path, &state, &self.scene_toml).map_err(|e| e.to_string())
        } else {
            Ok(())
        };
        self.io += t.elapsed();
        r
    }

    /// After a step: the history row, and the checkpoint and the dump when
    /// due (the same on every rank: the clock decides).
    fn after_step(&mut self, sim: &mut HexSimulation) -> Result<(), String> {
        if sim.cycle().is_multiple_of(self.every) {
            self.record(sim)?;
        }
        if self.checkpoints.as_mut().is_some_and(|c| c.due(sim.time())) {
            self.checkpoint(sim)?;
        }
        if self.fields.as_mut().is_some_and(|f| f.due(sim.time())) {
            self.dump(sim)?;
        }
        if self.frames.as_mut().is_some_and(|f| f.due(sim.time())) {
            self.frame(sim)?;
        }
        Ok(())
    }
}

fn solve(
    job: &Job<'_>,
    stop: &AtomicBool,
    restart: Option<Checkpoint3>,
    recording: bool,
    recorder: Option<Recorder>,
) -> ExitCode {
    let Job {
        src,
        scene,
        out,
        threads,
        ..
    } = *job;
    let comm = job.comm.clone();
    let root = comm.rank() == 0;
    let wall = Instant::now();
    let built = match &restart {
        Some(cp) => HexSimulation::restore_scene_on(scene, &cp.state, comm.clone()),
        // `load` has run the scene's preflight already.
        None => spall_solver::scene::build_hex::build_hex_on(scene, comm.clone()),
    };
    let mut sim = match (built, &restart) {
        (Ok(s), _) => s,
        (Err(SolverError::Restart(why)), Some(cp)) => {
            crate::say!("error: --restart {}: {why}", cp.file.display());
            return ExitCode::from(EXIT_INVALID);
        }
        (Err(e), _) => {
            report_build_error(src, e);
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let writer = if root {
        HistoryWriter::create(&out.join("history.csv"), &sim.probe_columns())
            .map(Some)
            .map_err(|e| e.to_string())
    } else {
        Ok(None)
    };
    let writer = match first_error(&*comm, writer) {
        Ok(w) => w,
        Err(e) => {
            crate::say!("error: {e}");
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let shape = sim.shape();
    let mut hist = History {
        root,
        last_frame: None,
        frames: recording.then(|| {
            let every = scene
                .output
                .rerun_every
                .map_or(sim.t_end() / 100.0, |q| q.get());
            Every::after(every, sim.time())
        }),
        recorder,
        scene_toml: spall_solver::scene::to_toml(scene),
        checkpoints: scene
            .output
            .checkpoint_every
            .map(|q| Every::after(q.get(), sim.time())),
        writer,
        series: PlotSeries::default(),
        every: scene.output.history_every,
        io: Duration::ZERO,
        out: out.to_path_buf(),
        cells: shape,
        fields: scene
            .output
            .fields_every
            .map(|q| Every::after(q.get(), sim.time())),
        dumps: Vec::new(),
    };
    let bar =
        (root && std::io::stderr().is_terminal()).then(|| crate::run::progress_bar(sim.t_end()));
    let mut failure: Option<(String, u8)> = None;
    // The initial state: the first history row, and the first dump when
    // dumps are asked for (as in 2D).
    let mut io_error = hist.record(&mut sim).err();
    if io_error.is_none() && hist.fields.is_some() {
        io_error = hist.dump(&sim).err();
    }
    if io_error.is_none() {
        io_error = hist.frame(&sim).err();
    }
    // Rank 0's write errors are every rank's before the next gather, so
    // every rank goes on or stops together.
    let agree = |e: Option<String>| first_error(&*comm, e.map_or(Ok(()), Err)).err();
    io_error = agree(io_error);
    while io_error.is_none() && !sim.finished() {
        if any(&*comm, stop.load(Ordering::SeqCst)) {
            failure = Some((
                format!(
                    "interrupted by the user at t = {:.6e} us, cycle {}",
                    sim.time(),
                    sim.cycle()
                ),
                130,
            ));
            break;
        }
        if let Err(e) = sim.step() {
            let code = if e.is_numerical() {
                EXIT_NUMERICAL
            } else {
                EXIT_INVALID
            };
            failure = Some((e.to_string(), code));
            break;
        }
        io_error = first_error(&*comm, hist.after_step(&mut sim)).err();
        if let Some(b) = &bar {
            b.set_position((1000.0 * sim.time() / sim.t_end()) as u64);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    // The last row is the state the files hold (a row for the same cycle
    // is not written twice).
    if io_error.is_none() {
        io_error = agree(hist.record(&mut sim).err());
    }
    // The last frame of the recording, then everything logged on disk.
    if io_error.is_none() && hist.frames.is_some() && hist.last_frame != Some(sim.time()) {
        io_error = hist.frame(&sim).err();
    }
    if let Some(rec) = hist.recorder.as_ref()
        && io_error.is_none()
    {
        io_error = rec.flush().map_err(|e| e.to_string()).err();
    }
    io_error = agree(io_error);
    // A last dump of the state the run ends in, unless one was just written.
    if io_error.is_none()
        && hist.fields.is_some()
        && hist.dumps.last().is_none_or(|d| d.t < sim.time())
    {
        io_error = hist.dump(&sim).err();
    }
    let t = Instant::now();
    let mut write_errors: Vec<String> = io_error.into_iter().collect();
    if let Some(Err(e)) = hist.writer.as_mut().map(|w| w.flush()) {
        write_errors.push(e.to_string());
    }
    let mut lines = Vec::new();
    if root
        && hist.series.len() >= 2
        && let Err(e) = write_plots(out, &hist.series)
    {
        lines.push(format!("warning: no history plots: {e}"));
    }
    write_errors.extend(write_tables(&sim, out, root));
    let io = hist.io + t.elapsed();
    let error = failure
        .as_ref()
        .map(|f| f.0.clone())
        .or_else(|| write_errors.first().cloned());
    let info = RunInfo {
        scene: src.name.clone(),
        error,
        wall_s: wall.elapsed().as_secs_f64(),
        threads,
        io_s: io.as_secs_f64(),
        max_cells: sim.cells(),
        zone_cycles_at_start: restart.as_ref().map_or(0, |c| c.state.zone_cycles),
        cycles_at_start: restart.as_ref().map_or(0, |c| c.state.cycle),
    };
    let summary = Summary::from_hex(&mut sim, &info);
    if root && let Err(e) = summary.write(&out.join("summary.json")) {
        write_errors.push(e.to_string());
    }
    for e in &write_errors {
        lines.push(format!("error: {e}"));
    }
    lines.extend(crate::run::summary_lines(&summary, out));
    let code = if let Some((f, code)) = &failure {
        lines.push(format!("error: {}: {f}", src.name));
        lines.push(format!(
            "the last good state (t = {:.6e} us) is in {}",
            sim.time(),
            out.display()
        ));
        *code
    } else if !write_errors.is_empty() {
        1
    } else {
        0
    };
    for l in &lines {
        crate::say!("{l}");
    }
    ExitCode::from(code)
}

/// Write the 3D `cells.csv` and `nodes.csv` (every rank gathers the
/// records, rank 0 writes them); the reasons they could not be.
fn write_tables(sim: &HexSimulation, out: &Path, root: bool) -> Vec<String> {
    let (cell_rows, node_rows) = (sim.cell_records(), sim.node_records());
    if !root {
        return Vec::new();
    }
    let cells = Table::cells3(&out.join("cells.csv")).and_then(|mut t| {
        t.cell_rows3(&cell_rows)?;
        t.finish()
    });
    let nodes = Table::nodes3(&out.join("nodes.csv")).and_then(|mut t| {
        t.node_rows3(&node_rows)?;
        t.finish()
    });
    [cells, nodes]
        .into_iter()
        .filter_map(|r| r.err().map(|e| e.to_string()))
        .collect()
}
