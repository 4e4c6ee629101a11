//! The control loop: one solver thread owns the [`Simulation`];
//! commands arrive over a channel and apply between whole steps; cheap
//! [`Snapshot`]s go out through a watch channel to the TUI, the web server and
//! the progress bar. Headless mode is the same loop with no UI attached.

use serde::Serialize;
use spall_solver::Simulation;
use spall_solver::amr::tag::TagField;
use spall_solver::comm::{Comm, Wire};
use spall_solver::diagnostics::view::FieldView;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tokio::sync::{oneshot, watch};

/// A steering command (a TUI key or a web command). Applied between two whole steps.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Hold the run after the current step.
    Pause,
    /// Continue a paused run.
    Resume,
    /// Pause a running run, resume a paused one (the TUI's space bar).
    TogglePause,
    /// Advance exactly one step while paused (pauses a running run first).
    Step,
    /// Set indicator `index`'s threshold.
    SetThreshold {
        /// Indicator number (scene order, from 0).
        index: usize,
        /// New threshold (> 0).
        value: f64,
    },
    /// Multiply indicator `index`'s threshold by `factor` (the TUI's `+`/`-`).
    ScaleThreshold {
        /// Indicator number.
        index: usize,
        /// Factor (> 0).
        factor: f64,
    },
    /// Make indicator `index` watch `field` (a scene field name).
    SetField {
        /// Indicator number.
        index: usize,
        /// Field name (`internal_energy`, `eps_p`, ...).
        field: String,
    },
    /// Make indicator `index` watch the next field in the list (the TUI's `f`).
    NextField {
        /// Indicator number.
        index: usize,
    },
    /// Switch the ALE advection on or off.
    SetAdvection(bool),
    /// Toggle the ALE advection.
    ToggleAdvection,
    /// Switch periodic AMR regridding on or off.
    SetAmr(bool),
    /// Toggle periodic AMR regridding.
    ToggleAmr,
    /// Regrid now.
    Regrid,
    /// Write a checkpoint now.
    Checkpoint,
    /// Stop the run; the outputs are written as at the end of a run.
    Quit,
}

/// The answer to a command: a message on success, the reason on refusal.
pub type Reply = Result<String, String>;

/// A command and, optionally, where to send its reply.
#[derive(Debug)]
pub struct Request {
    /// The command.
    pub cmd: Command,
    /// Reply channel (the web API waits on it; the TUI reads `Snapshot::message`).
    pub reply: Option<oneshot::Sender<Reply>>,
}

/// A cloneable handle that sends commands to the solver thread.
#[derive(Clone, Debug)]
pub struct Handle {
    tx: mpsc::Sender<Request>,
}

impl Handle {
    /// Send a command without waiting for its reply. False when the solver
    /// thread has ended.
    pub fn send(&self, cmd: Command) -> bool {
        self.tx.send(Request { cmd, reply: None }).is_ok()
    }

    /// Send a command; its reply arrives on the returned receiver. `None` when
    /// the solver thread has ended.
    pub fn request(&self, cmd: Command) -> Option<oneshot::Receiver<Reply>> {
        let (tx, rx) = oneshot::channel();
        self.tx
            .send(Request {
                cmd,
                reply: Some(tx),
            })
            .ok()?;
        Some(rx)
    }
}

/// The state of the run as the UIs show it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// Building the initial state.
    Starting,
    /// Stepping.
    Running,
    /// Held between steps.
    Paused,
    /// Reached `t_end`.
    Completed,
    /// Stopped on a numerical failure or an output error.
    Failed,
    /// Stopped by the user (quit or Ctrl-C).
    Stopped,
}

impl RunStatus {
    /// Lower-case name (the web API's `status`).
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Starting => "starting",
            RunStatus::Running => "running",
            RunStatus::Paused => "paused",
            RunStatus::Completed => "completed",
            RunStatus::Failed => "failed",
            RunStatus::Stopped => "stopped",
        }
    }

    /// Whether the solver loop has ended.
    pub fn ended(self) -> bool {
        matches!(
            self,
            RunStatus::Completed | RunStatus::Failed | RunStatus::Stopped
        )
    }
}

/// One AMR indicator as the UIs show it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IndicatorView {
    /// Field name.
    pub field: &'static str,
    /// Threshold (on level 0).
    pub threshold: f64,
    /// The threshold on level l is `threshold × level_factor^l`.
    pub level_factor: f64,
}

impl IndicatorView {
    /// The threshold that tags cells of level `level` (the regrid's rule,
    /// [`spall_solver::amr::tag::level_threshold`]).
    pub fn threshold_on(&self, level: usize) -> f64 {
        spall_solver::amr::tag::level_threshold(self.threshold, self.level_factor, level)
    }
}

/// One patch's index box on its level (`hi` inclusive).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct PatchBox {
    /// Level (0 = base).
    pub level: usize,
    /// Lower cell index.
    pub lo: [i64; 2],
    /// Upper cell index (inclusive).
    pub hi: [i64; 2],
    /// The rank that owns it (0 on one process).
    pub rank: usize,
}

/// A point of the short histories the UIs plot.
#[derive(Clone, Debug, PartialEq)]
pub struct HistoryPoint {
    /// Cycle.
    pub cycle: u64,
    /// Time (µs).
    pub t: f64,
    /// Step (µs).
    pub dt: f64,
    /// Total energy (Mbar·cm³, per unit depth in planar 2D).
    pub energy: f64,
    /// Energy audit's relative error.
    pub energy_error: f64,
    /// Largest εp over the leaf cells (from the field view; `None` without one).
    pub max_eps_p: Option<f64>,
    /// Cells per level.
    pub cells_per_level: Vec<usize>,
}

/// What the solver thread publishes: scalars, short histories, patch boxes.
/// Cheap to build (no field arrays) and shared as `Arc<Snapshot>`.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Scene title.
    pub title: String,
    /// Run state.
    pub status: RunStatus,
    /// Time (µs).
    pub t: f64,
    /// End time (µs).
    pub t_end: f64,
    /// Completed cycles.
    pub cycle: u64,
    /// Last step (µs).
    pub dt: f64,
    /// Whether the run is held (paused, or ended).
    pub paused: bool,
    /// ALE advection on/off; `None` when the scene has no ALE.
    pub advection: Option<bool>,
    /// Whether periodic regridding runs.
    pub amr: bool,
    /// Whether the scene has levels above the base.
    pub adaptive: bool,
    /// The AMR indicators.
    pub indicators: Vec<IndicatorView>,
    /// Cells per level.
    pub cells_per_level: Vec<usize>,
    /// Patches per level.
    pub patches_per_level: Vec<usize>,
    /// Every patch's box.
    pub boxes: Vec<PatchBox>,
    /// The base level's cells (nx, ny).
    pub base_cells: [i64; 2],
    /// Processes the run is spread over.
    pub ranks: usize,
    /// Refinement ratio.
    pub ratio: i64,
    /// Energy audit's relative error now.
    pub energy_error: f64,
    /// Total energy now.
    pub energy: f64,
    /// Wall ns per cell update over the time spent stepping.
    pub grind_ns: f64,
    /// Regrid + interlevel time as a fraction of the stepping time.
    pub amr_overhead: f64,
    /// Failed cells now; `None` when no material of the scene can fail.
    pub failed_cells: Option<u64>,
    /// Connected bodies of unfailed cells now (recounted only when the
    /// number of failed cells changes); `None` when no material can fail.
    pub fragments: Option<u64>,
    /// The last points of the history (oldest first).
    pub history: Vec<HistoryPoint>,
    /// The reply to the last command (or a notice from the solver thread).
    pub message: Option<String>,
    /// Why the run stopped, when it failed or was stopped.
    pub error: Option<String>,
    /// Snapshot serial number (increases with every publication).
    pub serial: u64,
    /// What the field views draw (leaf cells in physical space, indicator
    /// values, tags, patch outlines), when a UI asked for it
    /// ([`LoopConfig::view_budget`]).
    pub view: Option<Arc<FieldView>>,
}

impl Snapshot {
    /// The placeholder published before the simulation is built.
    pub fn starting(title: &str) -> Self {
        Snapshot {
            title: title.to_string(),
            status: RunStatus::Starting,
            t: 0.0,
            t_end: 0.0,
            cycle: 0,
            dt: 0.0,
            paused: false,
            advection: None,
            amr: false,
            adaptive: false,
            indicators: Vec::new(),
            cells_per_level: Vec::new(),
            patches_per_level: Vec::new(),
            boxes: Vec::new(),
            base_cells: [0, 0],
            ranks: 1,
            ratio: 1,
            energy_error: 0.0,
            energy: 0.0,
            grind_ns: 0.0,
            amr_overhead: 0.0,
            failed_cells: None,
            fragments: None,
            history: Vec::new(),
            message: None,
            error: None,
            serial: 0,
            view: None,
        }
    }

    /// Total cells over the levels.
    pub fn cells(&self) -> usize {
        self.cells_per_level.iter().sum()
    }

    /// Total patches over the levels.
    pub fn patches(&self) -> usize {
        self.patches_per_level.iter().sum()
    }
}

/// The channels of [`channels`].
pub type Channels = (
    Handle,
    mpsc::Receiver<Request>,
    watch::Sender<Arc<Snapshot>>,
    watch::Receiver<Arc<Snapshot>>,
);

/// Make the channels: the command handle, its receiver, and the snapshot
/// watch pair (starting from [`Snapshot::starting`]).
pub fn channels(title: &str) -> Channels {
    let (tx, rx) = mpsc::channel();
    let (stx, srx) = watch::channel(Arc::new(Snapshot::starting(title)));
    (Handle { tx }, rx, stx, srx)
}

/// Called after every step (history rows and other per-cycle outputs).
pub trait Observer {
    /// Observe the state after a step; an error stops the run.
    fn after_step(&mut self, sim: &mut Simulation) -> Result<(), String>;

    /// Write a checkpoint now (the `checkpoint` command); the message says where.
    fn checkpoint(&mut self, _sim: &mut Simulation) -> Result<String, String> {
        Err("this run writes no files, so no checkpoints".into())
    }
}

/// An observer that does nothing.
pub struct NoObserver;

impl Observer for NoObserver {
    fn after_step(&mut self, _sim: &mut Simulation) -> Result<(), String> {
        Ok(())
    }
}

/// How the loop ended.
#[derive(Clone, Debug, PartialEq)]
pub enum LoopEnd {
    /// Reached `t_end` (or `max_cycles`).
    Completed,
    /// A `quit` command.
    Quit,
    /// Ctrl-C (the stop flag).
    Interrupted,
    /// A step failed; `numerical` is false for non-numerical failures.
    Failed {
        /// The error message (place and values).
        message: String,
        /// Whether it is a numerical failure (exit 3).
        numerical: bool,
    },
    /// An output (observer) error.
    Output(String),
}

/// Settings of the loop.
#[derive(Clone, Debug)]
pub struct LoopConfig {
    /// Start held before the first step.
    pub start_paused: bool,
    /// Least time between two snapshots while running.
    pub publish_every: Duration,
    /// How many history points the snapshot keeps.
    pub history_len: usize,
    /// Publish a field view of at most about this many drawn cells with
    /// every snapshot (`None`: no view, nothing draws one).
    pub view_budget: Option<usize>,
}

/// The drawn cells of a field view a UI asks for: enough for a terminal or
/// a canvas of about 300 × 200 pixels of cells, cheap to build every 50 ms.
pub const VIEW_BUDGET: usize = 60_000;

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            start_paused: false,
            publish_every: Duration::from_millis(50),
            history_len: 400,
            view_budget: None,
        }
    }
}

/// The solver side of the workbench: the simulation plus the steering state.
pub struct Steer<'a> {
    sim: &'a mut Simulation,
    cfg: LoopConfig,
    paused: bool,
    memory: Memory,
    snapshots: watch::Sender<Arc<Snapshot>>,
}

/// What the loop remembers between snapshots (kept across [`Steer::into_memory`]
/// and [`Steer::with_memory`], so the final snapshot continues the histories).
#[derive(Clone, Debug, Default)]
pub struct Memory {
    history: VecDeque<HistoryPoint>,
    message: Option<String>,
    busy: Duration,
    serial: u64,
    /// Cell updates when the loop started (a restart continues the count).
    zone_cycles_at_start: u64,
    /// The last fragment count and the failed cells it was counted at.
    fragments: Option<(u64, u64)>,
    /// The last field view, when it was built and what it cost.
    view: Option<(Arc<FieldView>, Instant, Duration)>,
}

/// A field view costs at most this share of the wall time while a run steps:
/// the periodic snapshots reuse the last view until
/// max(publish interval, cost / share) has passed since it was built.
pub const VIEW_SHARE: f64 = 0.02;

impl<'a> Steer<'a> {
    /// Wrap a simulation.
    pub fn new(
        sim: &'a mut Simulation,
        cfg: LoopConfig,
        snapshots: watch::Sender<Arc<Snapshot>>,
    ) -> Self {
        let memory = Memory {
            zone_cycles_at_start: sim.zone_cycles(),
            ..Memory::default()
        };
        Self::with_memory(sim, cfg, snapshots, memory)
    }

    /// Wrap a simulation, continuing an earlier loop's memory.
    pub fn with_memory(
        sim: &'a mut Simulation,
        cfg: LoopConfig,
        snapshots: watch::Sender<Arc<Snapshot>>,
        memory: Memory,
    ) -> Self {
        let paused = cfg.start_paused;
        Steer {
            sim,
            cfg,
            paused,
            memory,
            snapshots,
        }
    }

    /// Release the simulation, keeping what the loop remembers.
    pub fn into_memory(self) -> Memory {
        self.memory
    }

    /// Record a history point and publish a snapshot with this status (and
    /// a fresh field view, when a UI asked for views).
    pub fn publish(&mut self, status: RunStatus, error: Option<String>) {
        let snap = self.snapshot_with(status, error, true);
        self.snapshots.send_replace(Arc::new(snap));
    }

    /// Whether the next periodic snapshot should build a fresh field view
    /// (rank 0 decides for all: see [`VIEW_SHARE`]).
    fn view_due(&self) -> bool {
        self.cfg.view_budget.is_some()
            && self.memory.view.as_ref().is_none_or(|(_, at, cost)| {
                at.elapsed() >= self.cfg.publish_every.max(cost.div_f64(VIEW_SHARE))
            })
    }

    fn record_point(&mut self, max_eps_p: Option<f64>) -> (f64, f64) {
        // A display's sample: it must not change the run's audit.
        let audit = self.sim.energy_audit();
        let point = HistoryPoint {
            cycle: self.sim.cycle(),
            t: self.sim.time(),
            dt: self.sim.dt(),
            energy: audit.now.total(),
            energy_error: audit.relative_error,
            max_eps_p,
            cells_per_level: self.sim.hierarchy().cells_per_level(),
        };
        let r = (point.energy, point.energy_error);
        if self.memory.history.back().map(|p| p.cycle) != Some(point.cycle) {
            if self.memory.history.len() >= self.cfg.history_len.max(1) {
                self.memory.history.pop_front();
            }
            self.memory.history.push_back(point);
        }
        r
    }

    /// Build a snapshot now (also records a history point); `fresh_view`
    /// false reuses the last field view (every rank must pass the same: a
    /// view is built by all of them).
    fn snapshot_with(
        &mut self,
        status: RunStatus,
        error: Option<String>,
        fresh_view: bool,
    ) -> Snapshot {
        let failed_cells = self
            .sim
            .materials()
            .iter()
            .any(|m| m.failure.is_some())
            .then(|| self.sim.failed_cells());
        let fragments = failed_cells.map(|failed| match self.memory.fragments {
            Some((at, n)) if at == failed => n,
            _ => {
                let n = self.sim.fragments();
                self.memory.fragments = Some((failed, n));
                n
            }
        });
        // Building a view is collective: whether to build one is the same
        // on every rank (`fresh_view`), never what a rank happens to hold
        // (only rank 0 keeps the gathered view).
        let view = match (self.cfg.view_budget, fresh_view) {
            (None, _) => None,
            (Some(_), false) => self.memory.view.as_ref().map(|(v, _, _)| v.clone()),
            (Some(b), true) => {
                let started = Instant::now();
                let v = self.sim.field_view(b).map(Arc::new);
                if let Some(v) = &v {
                    self.memory.view = Some((v.clone(), started, started.elapsed()));
                }
                v
            }
        };
        let max_eps_p = view
            .as_ref()
            .map(|v| f64::from(v.range(spall_solver::diagnostics::view::ViewField::EpsP).1));
        let (energy, energy_error) = self.record_point(max_eps_p);
        self.memory.serial += 1;
        let sim = &*self.sim;
        let h = sim.hierarchy();
        let mut boxes = Vec::new();
        for (level, bs) in sim.patch_boxes().iter().enumerate() {
            let map = h.levels[level].distribution();
            boxes.extend(bs.iter().enumerate().map(|(k, b)| PatchBox {
                level,
                lo: b.lo,
                hi: b.hi,
                rank: map.owner(k),
            }));
        }
        let base = h.levels[0].domain.cells;
        let busy = self.memory.busy.as_secs_f64();
        let timers = sim.timers();
        let overhead = (timers.regrid + timers.interlevel).as_secs_f64();
        Snapshot {
            title: sim.title().to_string(),
            status,
            t: sim.time(),
            t_end: sim.t_end(),
            cycle: sim.cycle(),
            dt: sim.dt(),
            paused: self.paused || status.ended(),
            advection: sim.advection(),
            amr: sim.adaptive() && sim.regridding(),
            adaptive: sim.adaptive(),
            indicators: sim
                .indicators()
                .iter()
                .map(|i| IndicatorView {
                    field: i.field.name(),
                    threshold: i.threshold,
                    level_factor: i.level_factor,
                })
                .collect(),
            cells_per_level: h.cells_per_level(),
            patches_per_level: h.patches_per_level(),
            boxes,
            base_cells: [base.len(0), base.len(1)],
            ranks: sim.ranks(),
            ratio: h.ratio,
            energy_error,
            energy,
            grind_ns: if sim.zone_cycles() > self.memory.zone_cycles_at_start {
                1e9 * busy / (sim.zone_cycles() - self.memory.zone_cycles_at_start) as f64
            } else {
                0.0
            },
            amr_overhead: if busy > 0.0 { overhead / busy } else { 0.0 },
            failed_cells,
            fragments,
            history: self.memory.history.iter().cloned().collect(),
            message: self.memory.message.clone(),
            error,
            serial: self.memory.serial,
            view,
        }
    }

    fn status(&self) -> RunStatus {
        if self.paused {
            RunStatus::Paused
        } else {
            RunStatus::Running
        }
    }

    fn step(&mut self, obs: &mut dyn Observer) -> Option<LoopEnd> {
        let started = Instant::now();
        let r = self.sim.step();
        self.memory.busy += started.elapsed();
        if let Err(e) = r {
            return Some(LoopEnd::Failed {
                message: e.to_string(),
                numerical: e.is_numerical(),
            });
        }
        if let Err(e) = obs.after_step(self.sim) {
            return Some(LoopEnd::Output(e));
        }
        None
    }

    /// Apply one command between steps (an accepted `Step` is then taken by
    /// [`Steer::run`]); `checkpoint` goes to the observer, which owns the files.
    pub fn apply(&mut self, cmd: &Command, obs: &mut dyn Observer) -> Result<String, String> {
        let sim = &mut *self.sim;
        match cmd {
            Command::Pause => {
                self.paused = true;
                Ok(format!("paused at cycle {}", sim.cycle()))
            }
            Command::Resume => {
                self.paused = false;
                Ok("resumed".into())
            }
            Command::TogglePause => {
                self.paused = !self.paused;
                Ok(if self.paused {
                    format!("paused at cycle {}", sim.cycle())
                } else {
                    "resumed".into()
                })
            }
            Command::Step => {
                // Taken by the loop after this reply: hold the run, one step.
                if sim.finished() {
                    return Err("the run has reached its end time".to_string());
                }
                self.paused = true;
                Ok(format!("step from cycle {}", sim.cycle()))
            }
            Command::SetThreshold { index, value } => {
                let field = sim.indicator(*index).map_err(|e| e.to_string())?.field;
                sim.set_threshold(*index, *value)
                    .map_err(|e| e.to_string())?;
                Ok(format!(
                    "indicator {index} ({}) threshold {value:.4e} (from the next regrid)",
                    field.name()
                ))
            }
            Command::ScaleThreshold { index, factor } => {
                let ind = sim.indicator(*index).map_err(|e| e.to_string())?;
                let value = ind.threshold * factor;
                sim.set_threshold(*index, value)
                    .map_err(|e| e.to_string())?;
                Ok(format!(
                    "indicator {index} ({}) threshold {value:.4e} (from the next regrid)",
                    ind.field.name()
                ))
            }
            Command::SetField { index, field } => {
                sim.indicator(*index).map_err(|e| e.to_string())?;
                let f = TagField::from_name(field).ok_or_else(|| {
                    let names: Vec<&str> = TagField::ALL.iter().map(|(n, _)| *n).collect();
                    format!(
                        "unknown indicator field {:?}; one of {}",
                        spall_solver::error::clip(field, 40),
                        names.join(", ")
                    )
                })?;
                sim.set_indicator_field(*index, f)
                    .map_err(|e| e.to_string())?;
                Ok(format!("indicator {index} watches {field}"))
            }
            Command::NextField { index } => {
                let next = sim
                    .indicator(*index)
                    .map_err(|e| e.to_string())?
                    .field
                    .next();
                sim.set_indicator_field(*index, next)
                    .map_err(|e| e.to_string())?;
                Ok(format!("indicator {index} watches {}", next.name()))
            }
            Command::SetAdvection(on) => {
                sim.set_advection(*on).map_err(|e| e.to_string())?;
                Ok(format!("advection {}", if *on { "on" } else { "off" }))
            }
            Command::ToggleAdvection => {
                let on = !sim.advection().unwrap_or(false);
                sim.set_advection(on).map_err(|e| e.to_string())?;
                Ok(format!("advection {}", if on { "on" } else { "off" }))
            }
            Command::SetAmr(on) => {
                sim.set_regridding(*on).map_err(|e| e.to_string())?;
                Ok(format!("AMR regridding {}", if *on { "on" } else { "off" }))
            }
            Command::ToggleAmr => {
                let on = !sim.regridding();
                sim.set_regridding(on).map_err(|e| e.to_string())?;
                Ok(format!("AMR regridding {}", if on { "on" } else { "off" }))
            }
            Command::Regrid => {
                if !sim.adaptive() {
                    return Err(
                        "this scene has a single level (amr.max_levels = 1): nothing to regrid"
                            .into(),
                    );
                }
                let started = Instant::now();
                let changed = sim.regrid();
                self.memory.busy += started.elapsed();
                Ok(format!(
                    "regridded ({}): cells per level {:?}",
                    if changed { "changed" } else { "unchanged" },
                    sim.hierarchy().cells_per_level()
                ))
            }
            Command::Checkpoint => obs.checkpoint(sim),
            Command::Quit => Ok(format!("stopping at cycle {}", sim.cycle())),
        }
    }

    /// Run to the end, applying commands between steps. `stop` is the Ctrl-C
    /// flag. The last snapshot is published by the caller (after the outputs
    /// are written), see [`Steer::publish`].
    ///
    /// On a distributed run every rank runs this loop and the ranks must
    /// meet in every collective, so rank 0 (which has the commands, the
    /// clock and the Ctrl-C flag) decides what happens between two steps and
    /// sends that [`Plan`] to the others, which follow it: the same commands,
    /// steps and snapshots on every rank. One process sends nothing.
    pub fn run(
        &mut self,
        commands: &mpsc::Receiver<Request>,
        stop: &AtomicBool,
        obs: &mut dyn Observer,
    ) -> LoopEnd {
        let comm = self.sim.comm();
        let root = comm.rank() == 0;
        let mut last_publish = Instant::now();
        self.publish(self.status(), None);
        let mut connected = true;
        // Whether the last pass asks for a snapshot (rank 0's clock decides).
        let mut due = false;
        loop {
            // Rank 0 takes the commands that are waiting (while held, waits
            // for one a while); a quit ends the list.
            let mut requests = Vec::new();
            let mut plan = Plan::default();
            if root {
                plan.stop = stop.load(Ordering::SeqCst);
                while !plan.stop {
                    let wait = self.paused && requests.is_empty() && connected;
                    let req = if wait {
                        match commands.recv_timeout(Duration::from_millis(100)) {
                            Ok(r) => Some(r),
                            Err(mpsc::RecvTimeoutError::Timeout) => None,
                            Err(mpsc::RecvTimeoutError::Disconnected) => {
                                connected = false;
                                None
                            }
                        }
                    } else {
                        match commands.try_recv() {
                            Ok(r) => Some(r),
                            Err(mpsc::TryRecvError::Empty) => None,
                            Err(mpsc::TryRecvError::Disconnected) => {
                                connected = false;
                                None
                            }
                        }
                    };
                    let Some(req) = req else { break };
                    let quit = req.cmd == Command::Quit;
                    plan.commands.push(req.cmd.clone());
                    requests.push(req);
                    if quit {
                        break;
                    }
                }
                plan.publish = due;
                plan.view = due && self.view_due();
                plan.disconnected = !connected;
            }
            plan.share(&*comm);
            if plan.publish {
                let snap = self.snapshot_with(self.status(), None, plan.view);
                self.snapshots.send_replace(Arc::new(snap));
                last_publish = Instant::now();
            }
            if plan.stop {
                return LoopEnd::Interrupted;
            }
            let mut steps = 0usize;
            let changed = !plan.commands.is_empty();
            let mut replies = requests.into_iter().map(|r| r.reply);
            for cmd in &plan.commands {
                let reply_to = replies.next().flatten();
                let reply = self.apply(cmd, obs);
                if *cmd == Command::Step && reply.is_ok() {
                    steps += 1;
                }
                if self.answer(cmd, reply, reply_to, self.status(), None) {
                    return LoopEnd::Quit;
                }
                last_publish = Instant::now();
            }
            if plan.disconnected && self.paused && steps == 0 {
                // Nobody can resume a held run any more.
                return LoopEnd::Quit;
            }
            if self.sim.finished() {
                return LoopEnd::Completed;
            }
            let todo = if self.paused { steps } else { 1 };
            for _ in 0..todo {
                if let Some(end) = self.step(obs) {
                    return end;
                }
                if self.sim.finished() {
                    return LoopEnd::Completed;
                }
            }
            due = changed || todo > 0 && last_publish.elapsed() >= self.cfg.publish_every;
        }
    }
}

impl Steer<'_> {
    /// Report the answer to a command that was applied: the message the UIs
    /// show, then (but for a quit, which ends the loop: true) a snapshot with
    /// `status` and `error`, published before the reply so that whoever
    /// waited for the reply and then reads the status sees the command's
    /// effect. The requester may have given up waiting; that is fine.
    fn answer(
        &mut self,
        cmd: &Command,
        reply: Reply,
        to: Option<oneshot::Sender<Reply>>,
        status: RunStatus,
        error: Option<String>,
    ) -> bool {
        self.memory.message = Some(match &reply {
            Ok(m) => m.clone(),
            Err(e) => format!("refused: {e}"),
        });
        let quit = *cmd == Command::Quit;
        if !quit {
            self.publish(status, error);
        }
        if let Some(tx) = to {
            let _ = tx.send(reply);
        }
        quit
    }

    /// After the run has ended (outputs written): keep its final state on
    /// show, with `status` and `error`, until the user leaves — a `quit`, the
    /// stop flag (Ctrl-C), or every UI gone. The indicators can still be
    /// tuned and a regrid run on the final state (to see what a threshold
    /// would refine), a checkpoint written; pausing, resuming and stepping
    /// are refused. Every rank takes part (commands travel as in
    /// [`Steer::run`]).
    pub fn hold(
        &mut self,
        commands: &mpsc::Receiver<Request>,
        stop: &AtomicBool,
        obs: &mut dyn Observer,
        status: RunStatus,
        error: Option<String>,
    ) {
        let comm = self.sim.comm();
        let root = comm.rank() == 0;
        self.publish(status, error.clone());
        loop {
            let mut requests = Vec::new();
            let mut plan = Plan::default();
            if root {
                plan.stop = stop.load(Ordering::SeqCst);
                if !plan.stop {
                    match commands.recv_timeout(Duration::from_millis(100)) {
                        Ok(r) => requests.push(r),
                        Err(mpsc::RecvTimeoutError::Timeout) => {}
                        Err(mpsc::RecvTimeoutError::Disconnected) => plan.disconnected = true,
                    }
                    while let Ok(r) = commands.try_recv() {
                        requests.push(r);
                    }
                }
                plan.commands = requests.iter().map(|r| r.cmd.clone()).collect();
            }
            plan.share(&*comm);
            if plan.stop || (plan.disconnected && plan.commands.is_empty()) {
                return;
            }
            let mut replies = requests.into_iter().map(|r| r.reply);
            for cmd in &plan.commands {
                let reply_to = replies.next().flatten();
                let reply = match cmd {
                    Command::Pause | Command::Resume | Command::TogglePause | Command::Step => {
                        Err(format!(
                            "the run has ended ({}); the indicators, regrid, checkpoint and quit still act",
                            status.name()
                        ))
                    }
                    _ => self.apply(cmd, obs),
                };
                if self.answer(cmd, reply, reply_to, status, error.clone()) {
                    return;
                }
            }
        }
    }
}

/// What happens between two steps, as rank 0 decided it: every rank follows
/// the same plan.
#[derive(Debug, Default, PartialEq)]
struct Plan {
    /// Ctrl-C: stop now.
    stop: bool,
    /// Publish a snapshot first (the last pass changed something, or it is
    /// time for one).
    publish: bool,
    /// Whether that periodic snapshot builds a fresh field view.
    view: bool,
    /// The commands to apply, in order (a quit, if any, last).
    commands: Vec<Command>,
    /// Nobody can send commands any more.
    disconnected: bool,
}

impl Plan {
    /// Rank 0's plan, on every rank.
    fn share(&mut self, comm: &dyn Comm) {
        if comm.size() == 1 {
            return;
        }
        let mut bytes = Vec::new();
        if comm.rank() == 0 {
            self.encode(&mut bytes);
        }
        comm.broadcast(0, &mut bytes);
        *self = Plan::decode(&mut bytes.as_slice());
    }
}

impl Wire for Plan {
    fn encode(&self, out: &mut Vec<u8>) {
        (self.stop, self.publish, self.disconnected, self.view).encode(out);
        self.commands.len().encode(out);
        self.commands.iter().for_each(|c| c.encode(out));
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (stop, publish, disconnected, view) = Wire::decode(input);
        let n = usize::decode(input);
        Plan {
            stop,
            publish,
            view,
            disconnected,
            commands: (0..n).map(|_| Command::decode(input)).collect(),
        }
    }
}

/// A command in a plan: its number, then its values (a field name as its
/// length and UTF-8 bytes).
impl Wire for Command {
    fn encode(&self, out: &mut Vec<u8>) {
        let (tag, index, value): (u16, usize, f64) = match self {
            Command::Pause => (0, 0, 0.0),
            Command::Resume => (1, 0, 0.0),
            Command::TogglePause => (2, 0, 0.0),
            Command::Step => (3, 0, 0.0),
            Command::SetThreshold { index, value } => (4, *index, *value),
            Command::ScaleThreshold { index, factor } => (5, *index, *factor),
            Command::SetField { index, .. } => (6, *index, 0.0),
            Command::NextField { index } => (7, *index, 0.0),
            Command::SetAdvection(on) => (8, usize::from(*on), 0.0),
            Command::ToggleAdvection => (9, 0, 0.0),
            Command::SetAmr(on) => (10, usize::from(*on), 0.0),
            Command::ToggleAmr => (11, 0, 0.0),
            Command::Regrid => (12, 0, 0.0),
            Command::Checkpoint => (13, 0, 0.0),
            Command::Quit => (14, 0, 0.0),
        };
        (tag, index, value).encode(out);
        let name = match self {
            Command::SetField { field, .. } => field.as_bytes(),
            _ => &[],
        };
        name.len().encode(out);
        out.extend_from_slice(name);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (tag, index, value): (u16, usize, f64) = Wire::decode(input);
        let len = usize::decode(input);
        let (name, rest) = input.split_at(len);
        *input = rest;
        match tag {
            0 => Command::Pause,
            1 => Command::Resume,
            2 => Command::TogglePause,
            3 => Command::Step,
            4 => Command::SetThreshold { index, value },
            5 => Command::ScaleThreshold {
                index,
                factor: value,
            },
            6 => Command::SetField {
                index,
                field: String::from_utf8_lossy(name).into_owned(),
            },
            7 => Command::NextField { index },
            8 => Command::SetAdvection(index != 0),
            9 => Command::ToggleAdvection,
            10 => Command::SetAmr(index != 0),
            11 => Command::ToggleAmr,
            12 => Command::Regrid,
            13 => Command::Checkpoint,
            _ => Command::Quit,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::type_complexity)]
mod tests {
    use super::*;

    fn sim(text: &str, set: &[&str]) -> Simulation {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let scene = spall_solver::scene::load(text, &set).expect("scene");
        Simulation::from_scene(&scene).expect("build")
    }

    const IMPACT: &str = include_str!("../../inputs/paper/impact_2d.toml");
    const SOD: &str = include_str!("../../inputs/verify/sod.toml");
    const IMPACT_ALE: &str = include_str!("../../inputs/verify/impact_ale.toml");

    /// Run the loop on its own thread; return the handle, the snapshots and
    /// the join handle yielding (end, cycle).
    fn spawn(
        text: &'static str,
        set: &'static [&'static str],
        paused: bool,
    ) -> (
        Handle,
        watch::Receiver<Arc<Snapshot>>,
        std::thread::JoinHandle<(LoopEnd, u64, Vec<f64>)>,
    ) {
        let (handle, rx, stx, srx) = channels("test");
        let join = std::thread::spawn(move || {
            let mut s = sim(text, set);
            let stop = AtomicBool::new(false);
            let cfg = LoopConfig {
                start_paused: paused,
                ..LoopConfig::default()
            };
            let mut steer = Steer::new(&mut s, cfg, stx);
            let end = steer.run(&rx, &stop, &mut NoObserver);
            steer.publish(RunStatus::Stopped, None);
            let th = s.indicators().iter().map(|i| i.threshold).collect();
            (end, s.cycle(), th)
        });
        (handle, srx, join)
    }

    fn ask(h: &Handle, cmd: Command) -> Reply {
        h.request(cmd)
            .expect("solver alive")
            .blocking_recv()
            .expect("reply")
    }

    fn wait_for(
        srx: &mut watch::Receiver<Arc<Snapshot>>,
        f: impl Fn(&Snapshot) -> bool,
    ) -> Arc<Snapshot> {
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let s = srx.borrow_and_update().clone();
            if f(&s) {
                return s;
            }
            assert!(Instant::now() < until, "timed out waiting; last {s:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn every_command_crosses_to_the_other_ranks_unchanged() {
        let plan = Plan {
            stop: false,
            publish: true,
            view: true,
            disconnected: true,
            commands: vec![
                Command::Pause,
                Command::Resume,
                Command::TogglePause,
                Command::Step,
                Command::SetThreshold {
                    index: 2,
                    value: f64::NAN,
                },
                Command::ScaleThreshold {
                    index: 1,
                    factor: 1.25,
                },
                Command::SetField {
                    index: 3,
                    field: "eps_p".into(),
                },
                Command::NextField { index: 4 },
                Command::SetAdvection(true),
                Command::SetAdvection(false),
                Command::ToggleAdvection,
                Command::SetAmr(true),
                Command::ToggleAmr,
                Command::Regrid,
                Command::Checkpoint,
                Command::Quit,
            ],
        };
        let mut bytes = Vec::new();
        plan.encode(&mut bytes);
        let back = Plan::decode(&mut bytes.as_slice());
        // NaN is not equal to itself: compare its bits, the rest as values.
        let nan = |p: &Plan| match p.commands[4] {
            Command::SetThreshold { value, .. } => value.to_bits(),
            _ => 0,
        };
        assert_eq!(nan(&back), nan(&plan));
        let strip = |mut p: Plan| {
            p.commands.remove(4);
            p
        };
        assert_eq!(strip(back), strip(plan));
        // Three ranks as threads: each follows rank 0's plan.
        let got = spall_solver::comm::threads::ThreadComm::run(3, |c| {
            let mut p = Plan::default();
            if c.rank() == 0 {
                p.publish = true;
                p.commands = vec![Command::Step, Command::SetAmr(false)];
            }
            p.share(c);
            p
        });
        for p in got {
            assert!(p.publish && !p.stop);
            assert_eq!(p.commands, vec![Command::Step, Command::SetAmr(false)]);
        }
    }

    #[test]
    fn pause_holds_the_cycle_and_step_advances_exactly_one() {
        let (h, mut srx, join) = spawn(IMPACT, &[], true);
        let s0 = wait_for(&mut srx, |s| s.status == RunStatus::Paused);
        assert_eq!(s0.cycle, 0);
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(srx.borrow().cycle, 0, "a paused run must not step");
        for k in 1..=3u64 {
            assert!(ask(&h, Command::Step).is_ok());
            let s = wait_for(&mut srx, |s| s.cycle >= k);
            assert_eq!(s.cycle, k, "one step per step command");
        }
        std::thread::sleep(Duration::from_millis(200));
        assert_eq!(srx.borrow().cycle, 3);
        assert!(ask(&h, Command::Resume).is_ok());
        wait_for(&mut srx, |s| s.cycle > 10 && s.status == RunStatus::Running);
        assert!(ask(&h, Command::Pause).is_ok());
        let held = wait_for(&mut srx, |s| s.status == RunStatus::Paused).cycle;
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(srx.borrow().cycle, held, "pause holds the cycle count");
        assert!(ask(&h, Command::Quit).is_ok());
        let (end, cycle, _) = join.join().expect("solver thread");
        assert_eq!(end, LoopEnd::Quit);
        assert_eq!(cycle, held);
    }

    #[test]
    fn a_reply_arrives_after_the_snapshot_that_shows_its_effect() {
        // A client that waits for a reply and then reads the status must see
        // the command's effect, not the snapshot from before it (the web API's
        // POST-then-GET relies on this).
        let (h, srx, join) = spawn(IMPACT, &[], true);
        for k in 1..=40 {
            let value = 0.01 * k as f64;
            let r = ask(&h, Command::SetThreshold { index: 0, value });
            assert!(r.is_ok(), "{r:?}");
            let s = srx.borrow().clone();
            assert_eq!(s.indicators[0].threshold, value, "after reply {k}");
            assert!(ask(&h, Command::Pause).is_ok());
        }
        assert!(ask(&h, Command::Quit).is_ok());
        join.join().expect("solver thread");
    }

    #[test]
    fn threshold_changes_reach_the_tagger() {
        let (h, mut srx, join) = spawn(IMPACT, &[], true);
        let s0 = wait_for(&mut srx, |s| s.status == RunStatus::Paused);
        assert_eq!(s0.cells_per_level.len(), 3, "{:?}", s0.cells_per_level);
        assert!(s0.cells_per_level[2] > 0);
        // Some steps first, so the fields have gradients for the indicator.
        for _ in 0..8 {
            assert!(ask(&h, Command::Step).is_ok());
        }
        wait_for(&mut srx, |s| s.cycle == 8);
        // A threshold no cell reaches: the next regrid removes the fine levels.
        let r = ask(
            &h,
            Command::SetThreshold {
                index: 0,
                value: 1e6,
            },
        );
        assert!(r.is_ok(), "{r:?}");
        let r = ask(&h, Command::Regrid);
        assert!(r.is_ok(), "{r:?}");
        // The snapshot after the regrid (its reply is the last message).
        let regridded = |s: &Snapshot| {
            s.message
                .as_deref()
                .is_some_and(|m| m.starts_with("regridded"))
        };
        let s = wait_for(&mut srx, |s| {
            s.indicators[0].threshold == 1e6 && regridded(s)
        });
        assert_eq!(
            s.cells_per_level.iter().skip(1).sum::<usize>(),
            0,
            "{:?}",
            s.cells_per_level
        );
        // Back to a low threshold: the levels return.
        let r = ask(
            &h,
            Command::ScaleThreshold {
                index: 0,
                factor: 1e-8,
            },
        );
        assert!(r.is_ok(), "{r:?}");
        assert!(ask(&h, Command::Regrid).is_ok());
        let s = wait_for(&mut srx, |s| {
            s.indicators[0].threshold < 1e-1 && regridded(s)
        });
        assert!((s.indicators[0].threshold - 1e-2).abs() < 1e-12);
        assert!(
            s.cells_per_level.len() > 1 && s.cells_per_level[1] > 0,
            "{:?}",
            s.cells_per_level
        );
        // A field change reaches it too.
        assert!(
            ask(
                &h,
                Command::SetField {
                    index: 0,
                    field: "eps_p".into()
                }
            )
            .is_ok()
        );
        let s = wait_for(&mut srx, |s| s.indicators[0].field == "eps_p");
        assert_eq!(s.indicators.len(), 1);
        assert!(ask(&h, Command::NextField { index: 0 }).is_ok());
        wait_for(&mut srx, |s| s.indicators[0].field == "damage");
        // Bad values are refused with a reason, the run goes on.
        let e = ask(
            &h,
            Command::SetThreshold {
                index: 0,
                value: -1.0,
            },
        )
        .unwrap_err();
        assert!(e.contains("positive"), "{e}");
        let e = ask(
            &h,
            Command::SetThreshold {
                index: 3,
                value: 1.0,
            },
        )
        .unwrap_err();
        assert!(e.contains("no AMR indicator 3"), "{e}");
        let e = ask(
            &h,
            Command::SetField {
                index: 0,
                field: "colour".into(),
            },
        )
        .unwrap_err();
        assert!(e.contains("eps_p"), "{e}");
        // Regridding off: cells stay put over many cycles.
        assert!(ask(&h, Command::SetAmr(false)).is_ok());
        let before = wait_for(&mut srx, |s| !s.amr).boxes.clone();
        let c = srx.borrow().cycle;
        for _ in 0..12 {
            assert!(ask(&h, Command::Step).is_ok());
        }
        let s = wait_for(&mut srx, |s| s.cycle >= c + 12);
        assert_eq!(s.boxes, before, "no regrid while AMR regridding is off");
        assert!(ask(&h, Command::ToggleAmr).is_ok());
        wait_for(&mut srx, |s| s.amr);
        assert!(ask(&h, Command::Quit).is_ok());
        let (end, _, th) = join.join().expect("solver thread");
        assert_eq!(end, LoopEnd::Quit);
        assert!((th[0] - 1e-2).abs() < 1e-12);
    }

    #[test]
    fn advection_switches_off_and_on_between_steps() {
        let (h, mut srx, join) = spawn(IMPACT_ALE, &["mesh.cells=[4,12]"], true);
        let s0 = wait_for(&mut srx, |s| s.status == RunStatus::Paused);
        assert_eq!(s0.advection, Some(true));
        assert_eq!(
            ask(&h, Command::ToggleAdvection),
            Ok("advection off".into())
        );
        assert_eq!(srx.borrow().advection, Some(false));
        assert_eq!(
            ask(&h, Command::SetAdvection(true)),
            Ok("advection on".into())
        );
        assert_eq!(srx.borrow().advection, Some(true));
        assert!(ask(&h, Command::Quit).is_ok());
        join.join().expect("solver thread");
    }

    #[test]
    fn snapshots_count_failed_cells_when_the_scene_can_fail() {
        const STRIP: &str = include_str!("../../inputs/verify/tension_strip.toml");
        // Run to the end: the last snapshot counts the weak band's 8 cells
        // (tests/tests/verify_failure.rs), none before the first failure.
        let (_h, mut srx, join) = spawn(STRIP, &[], false);
        let first = wait_for(&mut srx, |s| s.failed_cells.is_some());
        assert!(first.t < 29.0 && first.failed_cells == Some(0), "{first:?}");
        assert_eq!(first.fragments, Some(1), "one body before the failure");
        let (end, _, _) = join.join().expect("solver thread");
        assert_eq!(end, LoopEnd::Completed);
        assert_eq!(srx.borrow().failed_cells, Some(8));
        assert_eq!(srx.borrow().fragments, Some(2), "the strip parts in two");
        let (h, mut srx, join) = spawn(SOD, &[], true);
        let s = wait_for(&mut srx, |s| s.status == RunStatus::Paused);
        assert_eq!(s.failed_cells, None);
        assert_eq!(s.fragments, None);
        assert!(ask(&h, Command::Quit).is_ok());
        join.join().expect("solver thread");
    }

    #[test]
    fn commands_the_scene_cannot_honour_are_refused_with_a_reason() {
        let (h, mut srx, join) = spawn(SOD, &[], true);
        wait_for(&mut srx, |s| s.status == RunStatus::Paused);
        let e = ask(&h, Command::ToggleAdvection).unwrap_err();
        assert!(e.contains("no ALE"), "{e}");
        let e = ask(&h, Command::SetAdvection(true)).unwrap_err();
        assert!(e.contains("no ALE"), "{e}");
        let e = ask(&h, Command::ToggleAmr).unwrap_err();
        assert!(e.contains("single level"), "{e}");
        let e = ask(&h, Command::Regrid).unwrap_err();
        assert!(e.contains("single level"), "{e}");
        let e = ask(
            &h,
            Command::ScaleThreshold {
                index: 0,
                factor: 1.1,
            },
        )
        .unwrap_err();
        assert!(e.contains("single level"), "{e}");
        let e = ask(&h, Command::Checkpoint).unwrap_err();
        assert!(e.contains("checkpoint"), "{e}");
        let s = wait_for(&mut srx, |s| {
            s.message
                .as_deref()
                .is_some_and(|m| m.contains("checkpoint"))
        });
        assert!(
            s.message
                .as_deref()
                .is_some_and(|m| m.starts_with("refused"))
        );
        assert_eq!(s.cycle, 0, "refused commands do not step");
        // Resumed, the run reaches its end and the loop reports it.
        assert!(ask(&h, Command::Resume).is_ok());
        let (end, cycle, _) = join.join().expect("solver thread");
        assert_eq!(end, LoopEnd::Completed);
        assert!(cycle > 0);
    }

    #[test]
    fn the_stop_flag_interrupts_between_steps() {
        let (handle, rx, stx, _srx) = channels("test");
        let mut s = sim(IMPACT, &[]);
        let stop = AtomicBool::new(true);
        let mut steer = Steer::new(&mut s, LoopConfig::default(), stx);
        assert_eq!(steer.run(&rx, &stop, &mut NoObserver), LoopEnd::Interrupted);
        drop(handle);
        assert_eq!(s.cycle(), 0);
    }
}
