//! spall-viz: the files a run leaves behind: `summary.json`,
//! `history.csv`, `cells.csv` and `nodes.csv` here; HDF5 checkpoints, field
//! dumps and their XDMF in [`h5`]; PNG plots in [`plots`]; Rerun recordings in
//! [`record`].
//!
//! Every writer names the file it failed on. The summary is written atomically
//! (a temporary file, then a rename), so a crash never leaves half a summary.

pub mod h5;
pub mod integrity;
pub mod plots;
pub mod record;

use serde::Serialize;
use spall_solver::checkpoint::AleTally;
use spall_solver::diagnostics::hex::{CellRecord3, NodeRecord3};
use spall_solver::diagnostics::{CellRecord, NodeRecord};
use spall_solver::{HexSimulation, Simulation};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Errors of the output layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VizError {
    /// A file could not be created or written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An HDF5 file could not be written or read (or is not spall's).
    #[error("{path}: {what}")]
    Hdf5 {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        what: String,
    },
    /// The Rerun recording could not be opened or written.
    #[error("Rerun recording: {0}")]
    Recording(String),
    /// A plot could not be drawn or written.
    #[error("cannot draw {path}: {what}")]
    Plot {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        what: String,
    },
    /// The summary could not be encoded.
    #[error("cannot encode {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
}

/// The temporary file an atomic write fills beside `path` (`<path>.tmp`).
pub(crate) fn temporary(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Write `path` atomically: `write` fills the temporary file beside it, which
/// is then renamed over `path`, so a crash never leaves a half-written file
/// under the name.
pub(crate) fn atomic(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), VizError>,
) -> Result<(), VizError> {
    let tmp = temporary(path);
    let _ = std::fs::remove_file(&tmp);
    write(&tmp)?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// [`atomic`] for an HDF5 file: once `write` has filled and closed the
/// temporary file, its integrity record ([`integrity::seal`]) is appended
/// before the rename.
pub(crate) fn atomic_h5(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), VizError>,
) -> Result<(), VizError> {
    atomic(path, |tmp| {
        write(tmp)?;
        integrity::seal(tmp)
    })
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> VizError + '_ {
    move |source| VizError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The fixed history columns of `history.csv`, before the probe columns.
pub const HISTORY_COLUMNS: [&str; 12] = [
    "cycle",
    "t",
    "dt",
    "kinetic",
    "internal",
    "total",
    "boundary_work",
    "max_eps_p",
    "max_damage",
    "failed_cells",
    "cells",
    "patches",
];

/// One history row: the fixed columns and the probe values.
#[derive(Clone, Debug, PartialEq)]
pub struct HistoryRow {
    /// Cycle.
    pub cycle: u64,
    /// Time.
    pub t: f64,
    /// Last step.
    pub dt: f64,
    /// Kinetic energy.
    pub kinetic: f64,
    /// Internal energy.
    pub internal: f64,
    /// Work of boundaries and loads.
    pub boundary_work: f64,
    /// Largest εp.
    pub max_eps_p: f64,
    /// Largest damage.
    pub max_damage: f64,
    /// Failed cells.
    pub failed_cells: u64,
    /// Leaf cells.
    pub cells: u64,
    /// Patches.
    pub patches: u64,
    /// Probe values, in the order of the header.
    pub probes: Vec<f64>,
}

impl HistoryRow {
    /// Observe the simulation now (also records the largest energy for the audit).
    pub fn observe(sim: &mut Simulation) -> Self {
        let audit = sim.audit_energy();
        let max = sim.maxima();
        let h = sim.hierarchy();
        HistoryRow {
            cycle: sim.cycle(),
            t: sim.time(),
            dt: sim.dt(),
            kinetic: audit.now.kinetic,
            internal: audit.now.internal,
            boundary_work: audit.boundary_work,
            max_eps_p: max.eps_p,
            max_damage: max.damage,
            failed_cells: max.failed_cells,
            cells: h.num_cells() as u64,
            patches: h.patches_per_level().iter().sum::<usize>() as u64,
            probes: sim.probe_values(),
        }
    }
}

impl HistoryRow {
    /// Observe a 3D run now (also records the largest energy for the audit).
    pub fn observe_hex(sim: &mut HexSimulation) -> Self {
        let audit = sim.audit_energy();
        let max = sim.maxima();
        HistoryRow {
            cycle: sim.cycle(),
            t: sim.time(),
            dt: sim.dt(),
            kinetic: audit.now.kinetic,
            internal: audit.now.internal,
            boundary_work: audit.boundary_work,
            max_eps_p: max.eps_p,
            max_damage: max.damage,
            failed_cells: max.failed_cells,
            // Every level's cells and blocks, as the 2D rows count them.
            cells: sim.hierarchy().num_cells(),
            patches: sim.hierarchy().num_blocks(),
            probes: sim.probe_values(),
        }
    }
}

/// Streams `history.csv`: a header, then one row per call.
pub struct HistoryWriter {
    path: PathBuf,
    out: BufWriter<File>,
    last_cycle: Option<u64>,
}

impl HistoryWriter {
    /// Create the file and write the header.
    pub fn create(path: &Path, probe_columns: &[String]) -> Result<Self, VizError> {
        let f = File::create(path).map_err(io(path))?;
        let mut out = BufWriter::new(f);
        let mut header: Vec<String> = HISTORY_COLUMNS.iter().map(|s| s.to_string()).collect();
        header.extend(probe_columns.iter().cloned());
        writeln!(out, "{}", header.join(",")).map_err(io(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            out,
            last_cycle: None,
        })
    }

    /// Append a row (a second row for the same cycle is skipped).
    pub fn write(&mut self, r: &HistoryRow) -> Result<(), VizError> {
        if self.last_cycle == Some(r.cycle) {
            return Ok(());
        }
        self.last_cycle = Some(r.cycle);
        let p = &self.path;
        write!(
            self.out,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            r.cycle,
            r.t,
            r.dt,
            r.kinetic,
            r.internal,
            r.kinetic + r.internal,
            r.boundary_work,
            r.max_eps_p,
            r.max_damage,
            r.failed_cells,
            r.cells,
            r.patches
        )
        .map_err(io(p))?;
        for v in &r.probes {
            write!(self.out, ",{v}").map_err(io(p))?;
        }
        writeln!(self.out).map_err(io(p))
    }

    /// Flush to disk.
    pub fn flush(&mut self) -> Result<(), VizError> {
        self.out.flush().map_err(io(&self.path))
    }
}

/// A CSV table written piece by piece (`cells.csv`, `nodes.csv`): the
/// header when created, rows as they come, flushed by [`Table::finish`].
pub struct Table {
    path: PathBuf,
    out: BufWriter<File>,
}

impl Table {
    fn create(path: &Path, header: &str) -> Result<Self, VizError> {
        let f = File::create(path).map_err(io(path))?;
        let mut out = BufWriter::new(f);
        writeln!(out, "{header}").map_err(io(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            out,
        })
    }

    /// Start `cells.csv`: `level,i,j,x,y,volume,mass,rho,p,e,eps_p,damage,failed`.
    pub fn cells(path: &Path) -> Result<Self, VizError> {
        Self::create(
            path,
            "level,i,j,x,y,volume,mass,rho,p,e,eps_p,damage,failed",
        )
    }

    /// Start `nodes.csv`: `i,j,x,y,u,v`.
    pub fn nodes(path: &Path) -> Result<Self, VizError> {
        Self::create(path, "i,j,x,y,u,v")
    }

    /// Start a 3D `cells.csv`:
    /// `level,i,j,k,x,y,z,volume,mass,rho,p,e,eps_p,damage,failed`.
    pub fn cells3(path: &Path) -> Result<Self, VizError> {
        Self::create(
            path,
            "level,i,j,k,x,y,z,volume,mass,rho,p,e,eps_p,damage,failed",
        )
    }

    /// Start a 3D `nodes.csv`: `i,j,k,x,y,z,u,v,w`.
    pub fn nodes3(path: &Path) -> Result<Self, VizError> {
        Self::create(path, "i,j,k,x,y,z,u,v,w")
    }

    /// Append rows of a 3D `cells.csv`.
    pub fn cell_rows3(&mut self, cells: &[CellRecord3]) -> Result<(), VizError> {
        for c in cells {
            let ([i, j, k], [x, y, z]) = (c.ijk, c.centroid);
            writeln!(
                self.out,
                "{},{i},{j},{k},{x},{y},{z},{},{},{},{},{},{},{},{}",
                c.level,
                c.volume,
                c.mass,
                c.rho,
                c.p,
                c.e,
                c.eps_p,
                c.damage,
                u8::from(c.failed)
            )
            .map_err(io(&self.path))?;
        }
        Ok(())
    }

    /// Append rows of a 3D `nodes.csv`.
    pub fn node_rows3(&mut self, nodes: &[NodeRecord3]) -> Result<(), VizError> {
        for n in nodes {
            let ([i, j, k], [x, y, z], [u, v, w]) = (n.ijk, n.x, n.u);
            writeln!(self.out, "{i},{j},{k},{x},{y},{z},{u},{v},{w}").map_err(io(&self.path))?;
        }
        Ok(())
    }

    /// Append rows of `cells.csv`.
    pub fn cell_rows(&mut self, cells: &[CellRecord]) -> Result<(), VizError> {
        for c in cells {
            writeln!(
                self.out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                c.level,
                c.i,
                c.j,
                c.x,
                c.y,
                c.volume,
                c.mass,
                c.rho,
                c.p,
                c.e,
                c.eps_p,
                c.damage,
                u8::from(c.failed)
            )
            .map_err(io(&self.path))?;
        }
        Ok(())
    }

    /// Append rows of `nodes.csv`.
    pub fn node_rows(&mut self, nodes: &[NodeRecord]) -> Result<(), VizError> {
        for n in nodes {
            writeln!(self.out, "{},{},{},{},{},{}", n.i, n.j, n.x, n.y, n.u, n.v)
                .map_err(io(&self.path))?;
        }
        Ok(())
    }

    /// Flush the table to disk.
    pub fn finish(mut self) -> Result<(), VizError> {
        self.out.flush().map_err(io(&self.path))
    }
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    /// Scene file name.
    pub scene: String,
    /// "completed" | "failed".
    pub status: String,
    /// The error, for a failed run.
    pub error: Option<String>,
    /// Geometry.
    pub geometry: String,
    /// Requested end time.
    pub t_end: f64,
    /// Time reached.
    pub t_final: f64,
    /// Cycles.
    pub cycles: u64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Cell updates on every level.
    pub zone_cycles: u64,
    /// Wall ns per zone-cycle.
    pub grind_ns: f64,
    /// Worker threads.
    pub threads: usize,
    /// Processes.
    pub ranks: usize,
    /// Cell counts.
    pub cells: CellCounts,
    /// Patch counts.
    pub patches: PatchCounts,
    /// The mesh's index layout.
    pub mesh: MeshSummary,
    /// Peak resident memory of the process (rank 0 of a distributed run),
    /// MB; null where the system does not say.
    pub peak_rss_mb: Option<f64>,
    /// Energy audit.
    pub energy: EnergySummary,
    /// Mass audit.
    pub mass: MassSummary,
    /// Field maxima.
    pub max: MaxSummary,
    /// Failure and fragments.
    pub failure: FailureSummary,
    /// Phase timers.
    pub timers: TimerSummary,
    /// Steps redone with a smaller Δt after a fault.
    pub retries: u64,
    /// What the ALE relaxation and remap did (null without ALE).
    pub ale: Option<AleSummary>,
    /// What the intermediate remaps of the AMR synchronisations did
    /// (`"remaps"`, `"unreached"`, `"cell_updates"`, `"kinetic_dissipated"`;
    /// null on a single level).
    pub coarsening: Option<spall_solver::amr::integrate::CoarseningTally>,
    /// How a distributed run was spread and what it communicated (absent on
    /// one process).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distribution: Option<DistributionSummary>,
}

/// A distributed run's spread and communication.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DistributionSummary {
    /// Cells each rank owns at the end, per level (`[level][rank]`).
    pub cells_per_rank: Vec<Vec<u64>>,
    /// Load imbalance per level at the end: the most cells on a rank over
    /// the mean (1 is perfect balance).
    pub imbalance: Vec<f64>,
    /// Steps this process ran (the divisor of the per-step figures).
    pub steps: u64,
    /// Per rank: what it communicated in this process's run.
    pub comm: Vec<RankComm>,
}

/// What one rank communicated.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RankComm {
    /// Rank.
    pub rank: usize,
    /// Collective calls (all-gathers, gathers, broadcasts, exchanges,
    /// barriers).
    pub collectives: u64,
    /// All-gathers among them (reductions, minima, tag lists).
    pub all_gathers: u64,
    /// Sparse exchanges among them (ghosts, coarse-fine transfers, regrid
    /// windows).
    pub exchanges: u64,
    /// Messages sent to other ranks.
    pub messages: u64,
    /// Bytes sent to other ranks.
    pub bytes: u64,
    /// Messages per step.
    pub messages_per_step: f64,
    /// Bytes per step.
    pub bytes_per_step: f64,
    /// The exchanges' messages per step (point to point, to neighbours).
    pub exchange_messages_per_step: f64,
    /// The exchanges' bytes per step.
    pub exchange_bytes_per_step: f64,
    /// Wall time inside the communicator (transfers and waiting), s.
    pub comm_s: f64,
}

/// ALE tallies: `"mode"` and every field of [`AleTally`] (`"advection"`,
/// `"remaps"`, `"unreached"`, `"kinetic_dissipated"`, `"kinetic_lost"`,
/// `"cell_updates"`, `"inflow_mass"`, `"inflow_energy"`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AleSummary {
    /// "relax" or "eulerian".
    pub mode: String,
    /// What the remaps did.
    #[serde(flatten)]
    pub tally: AleTally,
}

/// Cell counts: `"final"`, `"max"`, `"per_level"`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct CellCounts {
    /// Leaf cells at the end.
    #[serde(rename = "final")]
    pub final_cells: u64,
    /// Most cells at any time.
    pub max: u64,
    /// Cells per level at the end.
    pub per_level: Vec<u64>,
}

/// The index layout of a run's mesh: level-0 cells per direction and the
/// refinement ratio (what maps a `cells.csv` row's `level,i,j[,k]` to the
/// part of the domain it covers).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MeshSummary {
    /// Level-0 cells per direction.
    pub base_cells: Vec<u64>,
    /// Refinement ratio between consecutive levels.
    pub ratio: u64,
}

/// Peak resident memory of this process so far, in MB (Linux:
/// `VmHWM` of `/proc/self/status`; `None` where that is not readable).
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Patch counts.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PatchCounts {
    /// Patches per level at the end.
    pub per_level: Vec<u64>,
}

/// Energy audit.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EnergySummary {
    /// Total at t = 0.
    pub initial: f64,
    /// Total at the end.
    #[serde(rename = "final")]
    pub final_: f64,
    /// Kinetic at the end.
    pub kinetic: f64,
    /// Internal at the end.
    pub internal: f64,
    /// Work of boundaries and loads.
    pub boundary_work: f64,
    /// |final − initial − boundary_work| / initial (or the largest energy).
    pub relative_error: f64,
}

/// Mass audit.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MassSummary {
    /// At t = 0.
    pub initial: f64,
    /// At the end.
    #[serde(rename = "final")]
    pub final_: f64,
    /// |final − initial| / initial.
    pub relative_error: f64,
}

/// Field maxima.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MaxSummary {
    /// εp.
    pub eps_p: f64,
    /// Damage.
    pub damage: f64,
    /// Pressure.
    pub pressure: f64,
    /// Density.
    pub density: f64,
}

/// Failure and fragments.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FailureSummary {
    /// Failed cells.
    pub failed_cells: u64,
    /// First failure time.
    pub first_failure_time: Option<f64>,
    /// Connected bodies of unfailed cells.
    pub fragments: u64,
}

impl EnergySummary {
    /// The summary of an energy audit.
    pub fn of(audit: &spall_solver::simulation::EnergyAudit) -> Self {
        EnergySummary {
            initial: audit.initial,
            final_: audit.now.total(),
            kinetic: audit.now.kinetic,
            internal: audit.now.internal,
            boundary_work: audit.boundary_work,
            relative_error: audit.relative_error,
        }
    }
}

impl MassSummary {
    /// Mass `m0` at the start and `m1` now, against `m0` plus what came in
    /// through open faces (`inflow`).
    pub fn of(m0: f64, m1: f64, inflow: f64) -> Self {
        MassSummary {
            initial: m0,
            final_: m1,
            relative_error: if m0 > 0.0 {
                (m1 - m0 - inflow).abs() / m0
            } else {
                0.0
            },
        }
    }
}

impl MaxSummary {
    /// The field maxima.
    pub fn of(m: &spall_solver::diagnostics::Maxima) -> Self {
        MaxSummary {
            eps_p: m.eps_p,
            damage: m.damage,
            pressure: m.pressure,
            density: m.density,
        }
    }
}

/// Phase timers (s).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TimerSummary {
    /// Lagrange.
    pub lagrange_s: f64,
    /// Remap.
    pub remap_s: f64,
    /// Regrid.
    pub regrid_s: f64,
    /// Interlevel.
    pub interlevel_s: f64,
    /// Output.
    pub io_s: f64,
}

/// What the caller knows about a run that the simulation does not.
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    /// Scene file name.
    pub scene: String,
    /// The error, for a failed run.
    pub error: Option<String>,
    /// Wall time (s).
    pub wall_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// Time spent writing output (s).
    pub io_s: f64,
    /// Most cells at any time.
    pub max_cells: u64,
    /// Cell updates already done when this process started (a restart).
    pub zone_cycles_at_start: u64,
    /// The cycle this process started at (a restart's checkpoint cycle).
    pub cycles_at_start: u64,
}

impl RunInfo {
    /// Wall ns per cell update of this process: `time` over the updates
    /// since it started (`zone_cycles` counts from the run's start, so a
    /// restart continues it).
    fn grind_ns(&self, time: std::time::Duration, zone_cycles: u64) -> f64 {
        let own = zone_cycles.saturating_sub(self.zone_cycles_at_start);
        if own > 0 {
            time.as_secs_f64() * 1e9 / own as f64
        } else {
            0.0
        }
    }
}

impl Summary {
    /// Assemble the summary of `sim` (at its last good state).
    pub fn new(sim: &mut Simulation, info: &RunInfo) -> Self {
        let audit = sim.audit_energy();
        let (m0, m1) = sim.masses();
        let max = sim.maxima();
        let h = sim.hierarchy();
        let per_level: Vec<u64> = h.cells_per_level().iter().map(|&c| c as u64).collect();
        let final_cells = per_level.iter().sum::<u64>();
        let timers = sim.timers();
        let zc = sim.zone_cycles();
        // This process's updates: a restart continues the count of the run.
        // Lagrange plus remap: an ALE run's cost per cell update includes it.
        let grind = info.grind_ns(timers.lagrange + timers.remap, zc);
        let completed = info.error.is_none() && sim.finished();
        Summary {
            scene: info.scene.clone(),
            status: if completed {
                "completed".into()
            } else {
                "failed".into()
            },
            error: info.error.clone(),
            geometry: sim.geometry().name().into(),
            t_end: sim.t_end(),
            t_final: sim.time(),
            cycles: sim.cycle(),
            wall_s: info.wall_s,
            zone_cycles: zc,
            grind_ns: grind,
            threads: info.threads,
            ranks: sim.ranks(),
            cells: CellCounts {
                final_cells,
                max: info.max_cells.max(final_cells),
                per_level,
            },
            patches: PatchCounts {
                per_level: h.patches_per_level().iter().map(|&c| c as u64).collect(),
            },
            mesh: MeshSummary {
                base_cells: (0..2)
                    .map(|d| h.levels[0].domain.cells.len(d) as u64)
                    .collect(),
                ratio: h.ratio as u64,
            },
            peak_rss_mb: peak_rss_mb(),
            energy: EnergySummary::of(&audit),
            // Against what came in through open faces (Eulerian mode).
            mass: MassSummary::of(m0, m1, sim.mass_inflow()),
            max: MaxSummary::of(&max),
            failure: FailureSummary {
                failed_cells: max.failed_cells,
                first_failure_time: sim.first_failure_time(),
                fragments: sim.fragments(),
            },
            timers: TimerSummary {
                lagrange_s: timers.lagrange.as_secs_f64(),
                remap_s: timers.remap.as_secs_f64(),
                regrid_s: timers.regrid.as_secs_f64(),
                interlevel_s: timers.interlevel.as_secs_f64(),
                io_s: info.io_s,
            },
            retries: sim.retries(),
            ale: sim.ale().zip(sim.ale_mode()).map(|(a, mode)| AleSummary {
                mode: mode.name().into(),
                tally: *a,
            }),
            coarsening: sim.adaptive().then(|| *sim.coarsening()),
            distribution: (sim.ranks() > 1).then(|| {
                let steps = sim.cycle().saturating_sub(info.cycles_at_start);
                let per = |x: u64| {
                    if steps > 0 {
                        x as f64 / steps as f64
                    } else {
                        0.0
                    }
                };
                let cells_per_rank = sim.cells_per_rank();
                DistributionSummary {
                    imbalance: cells_per_rank
                        .iter()
                        .map(|c| {
                            let total: u64 = c.iter().sum();
                            let most = c.iter().copied().max().unwrap_or(0);
                            if total > 0 {
                                most as f64 * c.len() as f64 / total as f64
                            } else {
                                1.0
                            }
                        })
                        .collect(),
                    cells_per_rank,
                    steps,
                    comm: sim
                        .comm_stats()
                        .iter()
                        .enumerate()
                        .map(|(rank, c)| RankComm {
                            rank,
                            collectives: c.collectives,
                            all_gathers: c.all_gathers,
                            exchanges: c.exchanges,
                            messages: c.messages,
                            bytes: c.bytes,
                            messages_per_step: per(c.messages),
                            bytes_per_step: per(c.bytes),
                            exchange_messages_per_step: per(c.exchange_messages),
                            exchange_bytes_per_step: per(c.exchange_bytes),
                            comm_s: c.seconds,
                        })
                        .collect(),
                }
            }),
        }
    }

    /// Assemble the summary of a 3D run (at its last good state): one
    /// level of blocks, with its remaps when it has `[ale]`.
    pub fn from_hex(sim: &mut HexSimulation, info: &RunInfo) -> Self {
        let audit = sim.audit_energy();
        let (m0, m1) = sim.masses();
        let max = sim.maxima();
        let levels = sim.hierarchy().levels();
        // Every level's cells, as the 2D summary counts them.
        let cells = sim.hierarchy().num_cells();
        let timers = sim.timers();
        let zc = sim.zone_cycles();
        let grind = info.grind_ns(timers.lagrange, zc);
        let completed = info.error.is_none() && sim.finished();
        Summary {
            scene: info.scene.clone(),
            status: if completed { "completed" } else { "failed" }.into(),
            error: info.error.clone(),
            geometry: spall_solver::kernels::Geometry::ThreeD.name().into(),
            t_end: sim.t_end(),
            t_final: sim.time(),
            cycles: sim.cycle(),
            wall_s: info.wall_s,
            zone_cycles: zc,
            grind_ns: grind,
            threads: info.threads,
            ranks: sim.level().comm().size(),
            cells: CellCounts {
                final_cells: cells,
                max: info.max_cells.max(cells),
                per_level: levels.iter().map(|l| l.num_cells()).collect(),
            },
            patches: PatchCounts {
                per_level: levels.iter().map(|l| l.blocks.len() as u64).collect(),
            },
            mesh: MeshSummary {
                base_cells: { sim.shape().map(|n| n as u64).to_vec() },
                ratio: if levels.len() > 1 {
                    sim.hierarchy().ratio() as u64
                } else {
                    1
                },
            },
            peak_rss_mb: peak_rss_mb(),
            energy: EnergySummary::of(&audit),
            mass: MassSummary::of(m0, m1, 0.0),
            max: MaxSummary::of(&max),
            failure: FailureSummary {
                failed_cells: max.failed_cells,
                first_failure_time: sim.first_failure_time(),
                fragments: sim.fragments(),
            },
            timers: TimerSummary {
                lagrange_s: timers.lagrange.as_secs_f64(),
                remap_s: timers.remap.as_secs_f64(),
                regrid_s: 0.0,
                interlevel_s: timers.interlevel.as_secs_f64(),
                io_s: info.io_s,
            },
            retries: sim.retries(),
            ale: sim.ale_run().map(|a| AleSummary {
                mode: a.params.mode.name().into(),
                tally: a.tally,
            }),
            coarsening: None,
            distribution: None,
        }
    }

    /// Write the summary atomically.
    pub fn write(&self, path: &Path) -> Result<(), VizError> {
        let text = serde_json::to_string_pretty(self).map_err(|source| VizError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        atomic(path, |tmp| {
            std::fs::write(tmp, text + "\n").map_err(io(tmp))
        })
    }
}
