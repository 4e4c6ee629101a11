//! The simulation: the hierarchy, its materials and boundary drives, the clock,
//! the audits, and `step()`.
//!
//! A step either succeeds as a whole or leaves the last good state untouched:
//! a fault (tangled cell, non-finite value, EOS out of range) first triggers
//! the [`RetryPolicy`] (the step is redone with a smaller Δt, as Laghos does);
//! if that does not help, the error names the cell, level, time and values.

use crate::amr::integrate::{HierarchyContext, HierarchyOutcome, advance};
use crate::amr::level::Hierarchy;
use crate::amr::regrid::{AmrParams, RegridContext, regrid};
use crate::amr::remap::{AleParams, AleTally};
use crate::amr::step::StepFailure;
use crate::amr::tag::{Indicator, TagField};
use crate::bc::{Boundaries, VelocityTable};
use crate::boxes::IBox;
use crate::comm::{Comm, Serial, all_gather};
use crate::diagnostics::{self, CellRecord, Energies, Maxima, NodeRecord};
use crate::error::{CellLoc, SolverError};
use crate::kernels::Geometry;
use crate::kernels::quad::lagrange::StepParams;
use crate::kernels::quad::lagrange::cells::CellFault;
use crate::kernels::quad::lagrange::timestep::DtLimit;
use crate::kernels::quad::lagrange::viscosity::ViscosityCoefficients;
use crate::kernels::quad::lagrange::volume::cell_centroid;
use crate::material::Material;
use crate::mesh::fields::Carried;
use crate::mesh::patch::PatchState;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

pub mod hex;
mod restart;

/// Policy for a step that fails: retry with a smaller time step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RetryPolicy {
    /// Factor applied to Δt on each retry.
    pub shrink: f64,
    /// Retries before the fault is reported.
    pub max_retries: u32,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        Self {
            shrink: 0.5,
            max_retries: 4,
        }
    }
}

impl RetryPolicy {
    /// The step for retry number `attempt` (0-based) after a failure at `dt`,
    /// or `None` when the policy gives up (too many retries, or below `dt_min`).
    pub fn retry(&self, dt: f64, attempt: u32, dt_min: f64) -> Option<f64> {
        if attempt >= self.max_retries {
            return None;
        }
        let next = dt * self.shrink;
        (next >= dt_min).then_some(next)
    }
}

/// What a probe watches.
#[derive(Clone, Debug, PartialEq)]
pub enum ProbeTarget {
    /// A node: level 0, patch, storage index.
    Node {
        /// Patch.
        patch: usize,
        /// Storage index.
        node: usize,
    },
    /// A cell: level 0, patch, storage index.
    Cell {
        /// Patch.
        patch: usize,
        /// Storage index.
        cell: usize,
    },
}

/// A named probe.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    /// Column prefix.
    pub name: String,
    /// Target.
    pub target: ProbeTarget,
}

/// Wall-clock time spent per phase.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timers {
    /// Lagrange steps.
    pub lagrange: Duration,
    /// Relaxation and remap.
    pub remap: Duration,
    /// Regridding.
    pub regrid: Duration,
    /// Interlevel transfers.
    pub interlevel: Duration,
}

/// Time-step controls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeControl {
    /// End time.
    pub t_end: f64,
    /// CFL number.
    pub cfl: f64,
    /// Floor.
    pub dt_min: f64,
    /// Ceiling.
    pub dt_max: f64,
    /// Growth limit per cycle.
    pub growth: f64,
    /// Cycle limit.
    pub max_cycles: Option<u64>,
}

impl TimeControl {
    /// The step after one of `dt` ending at `t` whose stable limit is
    /// `stable`: limited by the growth factor and `dt_max`, and fitted to
    /// the time left.
    pub fn next_step(&self, t: f64, stable: f64, dt: f64) -> f64 {
        let mut next = stable.min(self.growth * dt).min(self.dt_max);
        let remaining = self.t_end - t;
        if next > remaining {
            next = remaining;
        } else if remaining < 1.3 * next {
            // Split the rest into two even steps rather than leave a sliver.
            next = 0.5 * remaining;
        }
        next
    }

    /// Whether a run at time `t` after `cycle` cycles has reached `t_end`
    /// or `max_cycles`.
    pub fn finished(&self, t: f64, cycle: u64) -> bool {
        self.reached_end(t) || self.max_cycles.is_some_and(|m| cycle >= m)
    }

    /// Whether time `t` has reached `t_end`.
    pub fn reached_end(&self, t: f64) -> bool {
        t >= self.t_end * (1.0 - 1e-12)
    }
}

impl EnergyAudit {
    /// The audit of a run that started with total energy `initial`, has
    /// seen totals up to `largest` in magnitude, now holds `now`, has had
    /// `boundary_work` done on it and has lost `lost` (kinetic energy the
    /// remap did not return): the relative error is |E + lost − E₀ − W|
    /// over the larger of |E₀| and the largest |E| (a driven problem that
    /// starts nearly at rest is measured against the energy it reaches).
    pub fn new(initial: f64, largest: f64, now: Energies, boundary_work: f64, lost: f64) -> Self {
        let scale = initial.abs().max(largest.max(now.total().abs()));
        let err = (now.total() + lost - initial - boundary_work).abs();
        EnergyAudit {
            initial,
            now,
            boundary_work,
            relative_error: if scale > 0.0 { err / scale } else { 0.0 },
        }
    }
}

/// The energy audit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyAudit {
    /// Total at t = 0.
    pub initial: f64,
    /// Current kinetic and internal energy.
    pub now: Energies,
    /// Work done on the problem by boundaries and loads so far, plus the
    /// energy that came in through open faces (Eulerian mode).
    pub boundary_work: f64,
    /// |E − E₀ − W| / max(E₀, largest E observed).
    pub relative_error: f64,
}

/// The simulation.
#[derive(Debug)]
pub struct Simulation {
    pub(crate) title: String,
    pub(crate) geometry: Geometry,
    pub(crate) hierarchy: Hierarchy,
    pub(crate) materials: Vec<Material>,
    pub(crate) tables: Vec<VelocityTable>,
    pub(crate) drive: Vec<Option<f64>>,
    pub(crate) probes: Vec<Probe>,
    pub(crate) control: TimeControl,
    pub(crate) viscosity: ViscosityCoefficients,
    pub(crate) kappa: f64,
    pub(crate) retry: RetryPolicy,
    /// Cells per band of the pipelined Lagrange stage (a cache-blocking
    /// knob; results do not depend on it).
    pub(crate) band_cells: usize,
    /// Every patch keeps its corner forces through the step (a check that
    /// the lent ones give the same bits; see [`Simulation::set_keep_corners`]).
    pub(crate) keep_corners: bool,
    /// `[memory] lean`: see [`Simulation::set_lean`].
    pub(crate) lean: bool,
    pub(crate) comm: Arc<dyn Comm>,
    /// 2π in axisymmetric geometry (quantities are stored per radian), else 1.
    pub(crate) measure: f64,
    pub(crate) t: f64,
    pub(crate) cycle: u64,
    pub(crate) dt_last: f64,
    pub(crate) dt_next: f64,
    /// The stable step the last step found (before growth and end-time limits).
    pub(crate) dt_stable: f64,
    pub(crate) dt_limit: (DtLimit, usize, usize),
    pub(crate) amr: AmrParams,
    pub(crate) boundaries: Boundaries,
    pub(crate) carried: Carried,
    pub(crate) interface_work: f64,
    /// The hierarchy's state at the start of the current step (multi-level runs).
    pub(crate) backup: Vec<Vec<PatchState>>,
    pub(crate) initial_energy: f64,
    pub(crate) max_energy: f64,
    pub(crate) initial_mass: f64,
    pub(crate) boundary_work: f64,
    pub(crate) zone_cycles: u64,
    pub(crate) retries: u64,
    pub(crate) timers: Timers,
    /// ALE settings and tallies, when the scene remaps.
    pub(crate) ale: Option<AleRun>,
    /// Time of the step at whose end the first cell had failed (eq. 11).
    pub(crate) first_failure: Option<f64>,
    /// What the coarsening remaps of the synchronisations did.
    pub(crate) coarsening: crate::amr::integrate::CoarseningTally,
}

/// The ALE settings of a run and what its remaps did.
#[derive(Clone, Debug, PartialEq)]
pub struct AleRun {
    /// Settings from `[ale]`.
    pub params: AleParams,
    /// Whether the level has open faces (Eulerian mode, free faces): then
    /// mass and energy cross the boundary in the remap.
    pub open: bool,
    /// What the remaps did (and whether advection is on).
    pub tally: AleTally,
}

impl AleRun {
    /// A run with these settings, advection on, nothing done yet.
    pub fn new(params: AleParams) -> Self {
        Self {
            params,
            open: false,
            tally: AleTally {
                advection: true,
                remaps: 0,
                unreached: 0,
                kinetic_dissipated: 0.0,
                kinetic_lost: 0.0,
                cell_updates: 0,
                inflow_mass: 0.0,
                inflow_energy: 0.0,
            },
        }
    }
}

impl Simulation {
    /// Advance one cycle. On error the state is the last good one.
    pub fn step(&mut self) -> Result<(), SolverError> {
        let started = Instant::now();
        let dt = self.dt_next;
        if dt < self.control.dt_min && !self.finished() {
            return Err(self.collapse(dt));
        }
        // An Eulerian hierarchy: the finer levels' new patches (of a regrid
        // or a restart) keep the mesh they start on as the one they return to.
        if self.hierarchy.levels.len() > 1
            && self.ale_mode() == Some(crate::amr::remap::Mode::Eulerian)
        {
            crate::amr::remap::prepare_eulerian_fine_levels(&mut self.hierarchy.levels);
        }
        // Paper §3 steps 1–18 on every level, finer levels subcycled and
        // synchronised (§4.1–4.3); redone with a smaller Δt if a cell faults.
        let (dt, outcome) = self.lagrange_step(dt, started)?;
        self.advance_clock(dt, &outcome, started);
        // ALE: relax and remap when due (paper §3, eq. 12–15).
        self.maybe_remap()?;
        // Failure (eq. 11): when the first cell failed.
        self.note_first_failure();
        // AMR: tag, cluster and rebuild the finer levels when due (paper §4).
        if self.regrid_due(self.cycle) && !self.finished() {
            self.regrid();
        }
        Ok(())
    }

    /// The Lagrange step of the hierarchy by `dt`, retried with a smaller
    /// step (as the [`RetryPolicy`] says) from the state it started from when
    /// a cell faults. Returns the step taken and what it produced; on an
    /// error the state is the one before.
    fn lagrange_step(
        &mut self,
        mut dt: f64,
        started: Instant,
    ) -> Result<(f64, HierarchyOutcome), SolverError> {
        // A step of a hierarchy commits level by level: keep a copy of the
        // state to restore (storage reused from step to step).
        let multilevel = self.hierarchy.levels.len() > 1;
        if multilevel {
            self.backup
                .resize_with(self.hierarchy.levels.len(), Vec::new);
            for (b, l) in self.backup.iter_mut().zip(&self.hierarchy.levels) {
                b.resize_with(l.patches.len(), PatchState::default);
                for (s, p) in b.iter_mut().zip(&l.patches) {
                    s.capture(p);
                }
            }
        }
        let mut attempt = 0;
        loop {
            let ctx = HierarchyContext {
                materials: &self.materials,
                tables: &self.tables,
                base: StepParams {
                    dt,
                    axisymmetric: self.geometry == Geometry::Axisymmetric,
                    viscosity: self.viscosity,
                    kappa: self.kappa,
                    cfl: self.control.cfl,
                    band_cells: self.band_cells,
                },
                ratio: self.hierarchy.ratio,
                subcycle: self.amr.subcycle,
                coarsen: self.amr.coarsen,
                regrid_follows: self.regrid_due(self.cycle + 1),
                keep_corners: self.keep_corners,
                lean: self.lean,
                parity: self.cycle % 2 == 1,
            };
            let levels = &mut self.hierarchy.levels;
            match advance(levels, 0, self.t, dt, &ctx, &mut self.drive, true, true) {
                Ok(o) => return Ok((dt, o)),
                Err(f) => {
                    if multilevel {
                        for (b, l) in self.backup.iter().zip(&mut self.hierarchy.levels) {
                            l.restore(b);
                        }
                    }
                    match self.retry.retry(dt, attempt, self.control.dt_min) {
                        Some(next) => {
                            attempt += 1;
                            self.retries += 1;
                            dt = next;
                        }
                        None => {
                            self.timers.lagrange += started.elapsed();
                            return Err(self.fault_error(f.level, f.failure, f.t));
                        }
                    }
                }
            }
        }
    }

    /// After a Lagrange step of `dt`: the clock, the audits' accumulators,
    /// the cost counters, and the next step from the stable limit.
    fn advance_clock(&mut self, dt: f64, outcome: &HierarchyOutcome, started: Instant) {
        self.t += dt;
        self.cycle += 1;
        self.dt_last = dt;
        self.boundary_work += outcome.boundary_work * self.measure;
        self.interface_work += outcome.interface_work * self.measure;
        self.zone_cycles += outcome.zone_cycles;
        self.dt_limit = (outcome.limit.0, outcome.limit.1, outcome.limit.2);
        self.timers.interlevel += outcome.interlevel;
        self.coarsening.add(&outcome.coarsening);
        let limit = self.comm.min(outcome.stable);
        self.dt_stable = limit;
        self.dt_next = self.next_step(limit, dt);
        self.timers.lagrange += started.elapsed() - outcome.interlevel;
    }

    /// Record the end of the first step after which a cell had failed.
    fn note_first_failure(&mut self) {
        if self.first_failure.is_none()
            && self.materials.iter().any(|m| m.failure.is_some())
            && self.failed_cells() > 0
        {
            self.first_failure = Some(self.t);
        }
    }

    /// Whether the periodic regrid runs at the end of cycle `cycle`.
    fn regrid_due(&self, cycle: u64) -> bool {
        self.amr.enabled
            && self.amr.max_levels > 1
            && cycle.is_multiple_of(self.amr.regrid_interval)
    }

    /// The step after one of `dt` whose stable limit is `stable`: limited by
    /// the growth factor and `dt_max`, and fitted to the time left.
    pub(crate) fn next_step(&self, stable: f64, dt: f64) -> f64 {
        self.control.next_step(self.t, stable, dt)
    }

    /// Regrid the levels above the base now (also the workbench's "regrid now").
    /// Returns whether the hierarchy changed.
    pub fn regrid(&mut self) -> bool {
        let started = Instant::now();
        let ctx = RegridContext {
            materials: &self.materials,
            rz: self.geometry == Geometry::Axisymmetric,
            carried: self.carried,
            boundaries: &self.boundaries,
        };
        // The cell that limits the step, by level index: the regrid renumbers
        // the patches.
        let (lim, l, k) = self.dt_limit;
        let at = self
            .hierarchy
            .levels
            .get(l)
            .and_then(|lv| lv.boxes().get(k))
            .map(|b| [b.lo[0] + lim.cell.0 as i64, b.lo[1] + lim.cell.1 as i64]);
        let changed = regrid(&mut self.hierarchy.levels, &self.amr, &ctx);
        if changed {
            let moved = at.and_then(|g| self.hierarchy.levels.get(l)?.locate_cell(g));
            self.dt_limit = match moved {
                Some((k, i, j)) => (
                    DtLimit {
                        cell: (i, j),
                        ..lim
                    },
                    l,
                    k,
                ),
                // The level or the cell went: the place is unknown until the
                // next step finds it.
                None => (lim, usize::MAX, 0),
            };
        }
        self.timers.regrid += started.elapsed();
        changed
    }

    /// The AMR error indicators (eq. 22), in scene order.
    pub fn indicators(&self) -> &[Indicator] {
        &self.amr.indicators
    }

    /// Whether the hierarchy can have levels above the base.
    pub fn adaptive(&self) -> bool {
        self.amr.max_levels > 1
    }

    /// AMR indicator `index`, or why the scene has none by that number
    /// (a single level, only static refinement, or too few indicators).
    pub fn indicator(&self, index: usize) -> Result<Indicator, SolverError> {
        if !self.adaptive() {
            return Err(SolverError::Steering(
                "this scene has a single level (amr.max_levels = 1): it has no AMR indicators"
                    .into(),
            ));
        }
        let n = self.amr.indicators.len();
        if n == 0 {
            return Err(SolverError::Steering(
                "this scene has no AMR indicators (only static refinement)".into(),
            ));
        }
        self.amr.indicators.get(index).copied().ok_or_else(|| {
            SolverError::Steering(format!(
                "no AMR indicator {index}: this scene has {n} (numbered from 0)"
            ))
        })
    }

    /// Change indicator `index`'s threshold (takes effect at the next regrid).
    pub fn set_threshold(&mut self, index: usize, value: f64) -> Result<(), SolverError> {
        self.indicator(index)?;
        if !(value.is_finite() && value > 0.0) {
            return Err(SolverError::Steering(format!(
                "an indicator threshold must be a positive number, not {value}"
            )));
        }
        self.amr.indicators[index].threshold = value;
        Ok(())
    }

    /// Change the field indicator `index` watches.
    pub fn set_indicator_field(
        &mut self,
        index: usize,
        field: TagField,
    ) -> Result<(), SolverError> {
        self.indicator(index)?;
        self.amr.indicators[index].field = field;
        Ok(())
    }

    /// Whether regridding runs every `regrid_interval` cycles.
    pub fn regridding(&self) -> bool {
        self.amr.enabled
    }

    /// Switch periodic regridding on or off (the hierarchy is kept as it is).
    pub fn set_regridding(&mut self, on: bool) -> Result<(), SolverError> {
        if !self.adaptive() {
            return Err(SolverError::Steering(
                "this scene has a single level (amr.max_levels = 1): there is no regridding to switch"
                    .into(),
            ));
        }
        self.amr.enabled = on;
        Ok(())
    }

    /// Whether the ALE advection (remap) runs; `None` when the scene has no ALE.
    pub fn advection(&self) -> Option<bool> {
        self.ale.as_ref().map(|a| a.tally.advection)
    }

    /// Switch the ALE advection on or off (between steps; off, the mesh is
    /// Lagrangian until it is switched on again).
    pub fn set_advection(&mut self, on: bool) -> Result<(), SolverError> {
        match self.ale.as_mut() {
            Some(a) => {
                a.tally.advection = on;
                Ok(())
            }
            None => Err(SolverError::Steering(
                "this run has no ALE: set ale.enabled = true in the scene to relax and remap"
                    .into(),
            )),
        }
    }

    /// What the intermediate remaps of the AMR synchronisations (paper
    /// §4.2) have done.
    pub fn coarsening(&self) -> &crate::amr::integrate::CoarseningTally {
        &self.coarsening
    }

    /// What the ALE remaps have done, when the scene remaps.
    pub fn ale(&self) -> Option<&AleTally> {
        self.ale.as_ref().map(|a| &a.tally)
    }

    /// The ALE mode, when the scene remaps.
    pub fn ale_mode(&self) -> Option<crate::amr::remap::Mode> {
        self.ale.as_ref().map(|a| a.params.mode)
    }

    /// Relax and remap now if the ALE trigger says so (after a step).
    fn maybe_remap(&mut self) -> Result<(), SolverError> {
        let Some(ale) = self.ale.as_ref() else {
            return Ok(());
        };
        if !ale.tally.advection {
            return Ok(());
        }
        let params = ale.params;
        let levels = &self.hierarchy.levels;
        let distortion = || {
            levels
                .iter()
                .map(crate::amr::remap::level_distortion)
                .fold(0.0, f64::max)
        };
        if !params.due(self.cycle, distortion) {
            return Ok(());
        }
        self.remap_now()
    }

    /// Relax and remap the mesh now. On failure the state before it is kept.
    pub fn remap_now(&mut self) -> Result<(), SolverError> {
        let started = Instant::now();
        let Some(params) = self.ale.as_ref().map(|a| a.params) else {
            return Err(SolverError::Steering("this run has no ALE".into()));
        };
        let rz = self.geometry == Geometry::Axisymmetric;
        let parity = self.ale.as_ref().is_some_and(|a| a.tally.remaps % 2 == 1);
        let open = self.ale.as_ref().is_some_and(|a| a.open);
        // Open faces: what crosses them is the remap's change of the totals
        // (inside, the remap conserves both to round-off).
        let before = open.then(|| (self.masses().1, self.energies().total()));
        let levels = &mut self.hierarchy.levels;
        // A failed remap of one level puts it back itself; a hierarchy's
        // levels commit one after the other, so it needs a copy.
        let multilevel = levels.len() > 1;
        if multilevel {
            self.backup.resize_with(levels.len(), Vec::new);
            for (backup, level) in self.backup.iter_mut().zip(levels.iter()) {
                backup.resize_with(level.patches.len(), PatchState::default);
                backup
                    .par_iter_mut()
                    .zip(&level.patches)
                    .for_each(|(s, p)| s.capture(p));
            }
        }
        let result = if !multilevel {
            crate::amr::remap::remap_level(&mut levels[0], &self.materials, &params, rz, parity)
                .map_err(|f| (0, f))
        } else {
            crate::amr::remap::remap_hierarchy(
                levels,
                self.hierarchy.ratio,
                &self.materials,
                &params,
                rz,
                parity,
            )
        };
        match result {
            Ok(o) => {
                let measure = self.measure;
                if let Some(a) = self.ale.as_mut().map(|a| &mut a.tally) {
                    a.remaps += 1;
                    a.unreached += u64::from(!o.reached);
                    a.cell_updates += o.cell_updates;
                    a.kinetic_dissipated += o.kinetic_dissipated * measure;
                    if !params.return_kinetic {
                        a.kinetic_lost += o.kinetic_dissipated * measure;
                    }
                }
                if let Some((m0, e0)) = before {
                    let (m1, e1) = (self.masses().1, self.energies().total());
                    if let Some(a) = self.ale.as_mut().map(|a| &mut a.tally) {
                        a.inflow_mass += m1 - m0;
                        let lost = if params.return_kinetic {
                            0.0
                        } else {
                            o.kinetic_dissipated * measure
                        };
                        a.inflow_energy += e1 - e0 + lost;
                    }
                }
                self.timers.remap += started.elapsed();
                Ok(())
            }
            Err((l, f)) => {
                for (k, level) in self.hierarchy.levels.iter_mut().enumerate() {
                    if multilevel {
                        level.restore(&self.backup[k]);
                    }
                    level.fill_ghosts();
                }
                self.timers.remap += started.elapsed();
                let e = self.fault_error(
                    l,
                    StepFailure {
                        patch: f.patch,
                        fault: f.fault,
                    },
                    self.t,
                );
                Err(SolverError::Remap(Box::new(e)))
            }
        }
    }

    /// Whether the run reached `t_end` (or `max_cycles`).
    pub fn finished(&self) -> bool {
        self.control.finished(self.t, self.cycle)
    }

    /// Whether the run ended by reaching `t_end`.
    pub fn reached_end(&self) -> bool {
        self.control.reached_end(self.t)
    }

    /// Current time (µs).
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Completed cycles.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }
    /// Last step taken (µs); before the first step, the step to be taken.
    pub fn dt(&self) -> f64 {
        if self.cycle == 0 {
            self.dt_next
        } else {
            self.dt_last
        }
    }
    /// The step the next cycle will take.
    pub fn dt_next(&self) -> f64 {
        self.dt_next
    }
    /// End time.
    pub fn t_end(&self) -> f64 {
        self.control.t_end
    }
    /// Scene title.
    pub fn title(&self) -> &str {
        &self.title
    }
    /// Geometry.
    pub fn geometry(&self) -> Geometry {
        self.geometry
    }
    /// The hierarchy.
    pub fn hierarchy(&self) -> &Hierarchy {
        &self.hierarchy
    }
    /// The materials.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }
    /// Every cell update so far on every level.
    pub fn zone_cycles(&self) -> u64 {
        self.zone_cycles
    }
    /// Steps redone with a smaller Δt.
    pub fn retries(&self) -> u64 {
        self.retries
    }
    /// Phase timers.
    pub fn timers(&self) -> Timers {
        self.timers
    }
    /// Number of processes.
    pub fn ranks(&self) -> usize {
        self.comm.size()
    }

    /// The communicator the run is spread over (one process: [`Serial`]).
    pub fn comm(&self) -> Arc<dyn Comm> {
        self.comm.clone()
    }

    /// What every rank has communicated so far, by rank (on every rank; a
    /// collective). Empty when the communicator does not count
    /// ([`crate::comm::Metered`] does).
    pub fn comm_stats(&self) -> Vec<crate::comm::CommStats> {
        let mine = self.comm.stats();
        if !crate::comm::all(&*self.comm, mine.is_some()) {
            return Vec::new();
        }
        all_gather(&*self.comm, &mine.into_iter().collect::<Vec<_>>())
    }

    /// Cells each rank owns, per level (`[level][rank]`), from the
    /// distribution maps every rank holds.
    pub fn cells_per_rank(&self) -> Vec<Vec<u64>> {
        self.hierarchy
            .levels
            .iter()
            .map(|l| {
                let map = l.distribution();
                let mut per = vec![0u64; self.comm.size()];
                for (k, b) in l.boxes().iter().enumerate() {
                    per[map.owner(k)] += b.num_cells() as u64;
                }
                per
            })
            .collect()
    }

    /// Kinetic and internal energy now.
    pub fn energies(&self) -> Energies {
        diagnostics::energies(&self.hierarchy.levels, self.hierarchy.ratio, self.measure)
    }

    /// The energy audit now; also records the largest total seen, which
    /// scales the audits after it. Call it at points that do not depend on
    /// the wall clock (the history rows, the end of a run) so the audit is
    /// reproducible; [`Simulation::energy_audit`] looks without recording.
    pub fn audit_energy(&mut self) -> EnergyAudit {
        let audit = self.energy_audit();
        self.max_energy = self.max_energy.max(audit.now.total().abs());
        audit
    }

    /// The energy audit now, without recording the total (for displays
    /// that sample the run at wall-clock times).
    pub fn energy_audit(&self) -> EnergyAudit {
        let lost = self.ale().map_or(0.0, |a| a.kinetic_lost);
        let inflow = self.ale().map_or(0.0, |a| a.inflow_energy);
        EnergyAudit::new(
            self.initial_energy,
            self.max_energy,
            self.energies(),
            self.boundary_work + inflow,
            lost,
        )
    }

    /// Mass that came in through open faces (Eulerian mode), 0 otherwise.
    pub fn mass_inflow(&self) -> f64 {
        self.ale().map_or(0.0, |a| a.inflow_mass)
    }

    /// Total mass at t = 0 and now.
    pub fn masses(&self) -> (f64, f64) {
        (
            self.initial_mass,
            diagnostics::mass(&self.hierarchy.levels, self.hierarchy.ratio, self.measure),
        )
    }

    /// Field maxima over the leaf cells.
    pub fn maxima(&self) -> Maxima {
        diagnostics::maxima(&self.hierarchy.levels, self.hierarchy.ratio)
    }

    /// Failed leaf cells (D ≥ 1, eq. 11); [`Simulation::maxima`] has the
    /// same count with the field maxima.
    pub fn failed_cells(&self) -> u64 {
        self.maxima().failed_cells
    }

    /// Connected bodies of unfailed cells (face neighbours, across patches
    /// and periodic boundaries).
    pub fn fragments(&self) -> u64 {
        diagnostics::fragments(&self.hierarchy.levels, self.hierarchy.ratio)
    }

    /// When the first cell failed (end of that step), if one has.
    pub fn first_failure_time(&self) -> Option<f64> {
        self.first_failure
    }

    /// What the workbench draws now ([`diagnostics::view`]): the leaf cells
    /// with their fields, indicator values and tags, decimated into blocks
    /// when there are more than `budget`, and the patch outlines; on rank 0
    /// (every rank calls it; the others get `None`). Fills every level's
    /// ghosts for the indicators, as a regrid does before tagging, and puts
    /// them back afterwards: the state is left bit for bit as it was.
    pub fn field_view(&mut self, budget: usize) -> Option<diagnostics::view::FieldView> {
        use diagnostics::view;
        // The ghosts are filled for the indicator's differences and put back
        // as they were afterwards, so that drawing leaves every bit of the
        // state as the run left it, on any number of ranks.
        let saved: Vec<Vec<PatchState>> = self
            .hierarchy
            .levels
            .iter()
            .map(|lv| {
                lv.patches
                    .iter()
                    .map(|p| {
                        let mut s = PatchState::default();
                        s.capture(p);
                        s
                    })
                    .collect()
            })
            .collect();
        for lv in &mut self.hierarchy.levels {
            lv.fill_ghosts();
        }
        let levels = &self.hierarchy.levels;
        let mine = view::local_leaf_cells(levels) as u64;
        let total: u64 = crate::comm::all_gather(&*self.comm, &[mine]).iter().sum();
        let block = view::block_size(total as usize, budget);
        let local = view::local_view(
            levels,
            &self.amr.indicators,
            self.amr.max_levels.saturating_sub(1),
            block,
        );
        for (lv, states) in self.hierarchy.levels.iter_mut().zip(&saved) {
            for (p, s) in lv.patches.iter_mut().zip(states) {
                s.restore(p);
            }
        }
        view::gather_view(&*self.comm, local)
    }

    /// The leaf cells (for `cells.csv`), on rank 0 (every rank calls it;
    /// the others get none).
    pub fn cell_records(&self) -> Vec<CellRecord> {
        diagnostics::cell_records(&self.hierarchy.levels, self.hierarchy.ratio, self.measure)
    }

    /// The leaf cells of [`Simulation::cell_records`] this rank owns, in the
    /// same order (no message: for files every rank writes its part of).
    pub fn local_cell_records(&self) -> Vec<CellRecord> {
        diagnostics::local_cell_records(&self.hierarchy.levels, self.hierarchy.ratio, self.measure)
    }

    /// The leaf cells of [`Simulation::cell_records`] handed to rank 0's
    /// `sink` in order, in pieces of about `batch` records streamed from
    /// the ranks that own them (every rank calls it; only rank 0's sink is
    /// called).
    pub fn stream_cell_records(&self, batch: usize, sink: &mut dyn FnMut(&[CellRecord])) {
        diagnostics::stream_cell_records(
            &self.hierarchy.levels,
            self.hierarchy.ratio,
            self.measure,
            batch,
            sink,
        );
    }

    /// The level-0 nodes of [`Simulation::node_records`], streamed as
    /// [`Simulation::stream_cell_records`] streams the cells.
    pub fn stream_node_records(&self, batch: usize, sink: &mut dyn FnMut(&[NodeRecord])) {
        diagnostics::stream_node_records(&self.hierarchy.levels[0], batch, sink);
    }

    /// The level-0 nodes (for `nodes.csv`), on rank 0 (every rank calls
    /// it; the others get none).
    pub fn node_records(&self) -> Vec<NodeRecord> {
        diagnostics::node_records(&self.hierarchy.levels[0])
    }

    /// Names of the probe columns of the history, in order.
    pub fn probe_columns(&self) -> Vec<String> {
        let mut cols = Vec::new();
        for p in &self.probes {
            let q: &[&str] = match p.target {
                ProbeTarget::Node { .. } => &["x", "y", "u", "v"],
                ProbeTarget::Cell { .. } => &["p", "rho", "eps_p", "damage"],
            };
            cols.extend(q.iter().map(|s| format!("{}.{s}", p.name)));
        }
        cols
    }

    /// Probe values now, in the order of [`Simulation::probe_columns`]: each
    /// read on the rank that owns its patch and gathered (every rank calls
    /// it).
    pub fn probe_values(&self) -> Vec<f64> {
        let l = &self.hierarchy.levels[0];
        let mut mine: Vec<(usize, [f64; 4])> = Vec::with_capacity(self.probes.len());
        for (q, p) in self.probes.iter().enumerate() {
            match p.target {
                ProbeTarget::Node { patch, node } if l.owns(patch) => {
                    let n = &l.patches[patch].node;
                    mine.push((q, [n.x_0[node], n.y_0[node], n.u_0[node], n.v_0[node]]));
                }
                ProbeTarget::Cell { patch, cell } if l.owns(patch) => {
                    let c = &l.patches[patch].cell;
                    let (eps, d) = c
                        .strength
                        .as_ref()
                        .map_or((0.0, 0.0), |s| (s.eps_p_0[cell], s.damage(cell)));
                    mine.push((q, [c.pressure_0[cell], c.density_0[cell], eps, d]));
                }
                _ => {}
            }
        }
        if self.comm.size() > 1 {
            mine = all_gather(&*self.comm, &mine);
            mine.sort_by_key(|(q, _)| *q);
        }
        mine.into_iter().flat_map(|(_, v)| v).collect()
    }

    /// Each patch's extent in physical coordinates per level: the bounding
    /// box (lo, hi) of its nodes (the mesh moves, so index boxes do not say
    /// where a patch is), measured by the patch's owner and gathered (every
    /// rank calls it).
    pub fn patch_extents(&self) -> Vec<Vec<PatchExtent>> {
        self.hierarchy
            .levels
            .iter()
            .map(|l| {
                let mut mine: Vec<(usize, PatchExtent)> = Vec::new();
                for (k, p) in l.owned() {
                    let mut lo = [f64::INFINITY; 2];
                    let mut hi = [f64::NEG_INFINITY; 2];
                    for j in 0..=p.ext.ny as isize {
                        for i in 0..=p.ext.nx as isize {
                            let n = p.ext.node(i, j);
                            let (x, y) = (p.node.x_0[n], p.node.y_0[n]);
                            lo = [lo[0].min(x), lo[1].min(y)];
                            hi = [hi[0].max(x), hi[1].max(y)];
                        }
                    }
                    mine.push((k, (lo, hi)));
                }
                if self.comm.size() > 1 {
                    mine = all_gather(&*self.comm, &mine);
                    mine.sort_by_key(|(k, _)| *k);
                }
                mine.into_iter().map(|(_, e)| e).collect()
            })
            .collect()
    }

    /// Patch boxes per level (cheap, for the workbench and recorder).
    pub fn patch_boxes(&self) -> Vec<Vec<IBox<2>>> {
        self.hierarchy
            .levels
            .iter()
            .map(|l| l.boxes().to_vec())
            .collect()
    }

    /// Where cell `(i, j)` of a patch is: its centroid from the patch's
    /// owner (every rank calls it: a fault is found over all ranks).
    /// (A place the hierarchy no longer has, decided from the boxes alone
    /// and so the same on every rank, has no centroid.)
    fn loc(&self, level: usize, patch: usize, i: isize, j: isize) -> CellLoc {
        let Some(b) = self
            .hierarchy
            .levels
            .get(level)
            .and_then(|l| l.boxes().get(patch))
        else {
            return CellLoc {
                level,
                patch,
                cell: [i as i64, j as i64],
                centroid: [f64::NAN; 2],
            };
        };
        let l = &self.hierarchy.levels[level];
        let cell = [b.lo[0] + i as i64, b.lo[1] + j as i64];
        let mut centroid = Vec::new();
        if b.contains(cell) {
            if l.owns(patch) {
                centroid.push(cell_centroid(&l.patches[patch], i, j));
            }
            let owner = l.distribution().owner(patch);
            crate::comm::broadcast(&*self.comm, owner, &mut centroid);
        }
        CellLoc {
            level,
            patch,
            cell,
            centroid: centroid.first().copied().unwrap_or([f64::NAN; 2]),
        }
    }

    fn fault_error(&self, level: usize, f: StepFailure, t: f64) -> SolverError {
        let loc = self.loc(level, f.patch, f.fault.i, f.fault.j);
        match f.fault.kind {
            CellFault::Volume(volume) => SolverError::NegativeVolume { loc, t, volume },
            CellFault::NonFinite(field, value) => SolverError::NonFinite {
                loc,
                t,
                field,
                value,
            },
            CellFault::EosRange(density) => SolverError::EosRange {
                loc,
                t,
                density,
                what: "compression beyond the Mie-Grüneisen limit 1 - (s-1) mu = 0",
            },
        }
    }

    fn collapse(&self, dt: f64) -> SolverError {
        let (lim, level, patch) = self.dt_limit;
        SolverError::TimestepCollapse {
            loc: self.loc(level, patch, lim.cell.0, lim.cell.1),
            t: self.t,
            dt,
            dt_min: self.control.dt_min,
            sound_speed: lim.sound_speed,
            viscosity: lim.viscosity,
            length: lim.length,
        }
    }

    /// Cells per band of the pipelined Lagrange stage (default
    /// [`crate::kernels::quad::lagrange::BAND_CELLS`]): each band of rows runs forces, node
    /// update and cell stage before the next, so what it writes is read back
    /// from cache. A tuning knob only: results are bit-identical for any
    /// value (at least one row per band).
    pub fn set_band_cells(&mut self, cells: usize) {
        self.band_cells = cells;
    }

    /// Keep every patch's corner forces through the step and to the next
    /// (`true`), instead of lending them from a per-thread pool for each
    /// stage where nothing reads them after it (the default: 64 bytes per
    /// cell less; the corrector then recomputes the forces at n,
    /// `kernels::quad::lagrange::CornerPool`). Results are bit-identical
    /// either way.
    pub fn set_keep_corners(&mut self, keep: bool) {
        self.keep_corners = keep;
    }

    /// Recompute, instead of keeping, the viscous and hourglass forces the
    /// corrector reuses, where a patch lends its corner forces (the
    /// scene's `[memory] lean`): 72 bytes per cell less for a second
    /// evaluation of the viscosity and the hourglass filter in the
    /// corrector. Results are bit-identical either way.
    pub fn set_lean(&mut self, lean: bool) {
        self.lean = lean;
    }

    /// Run on the ranks of `comm` (one process by default): the patches of
    /// every level are spread over them, balanced by cell count, and each
    /// rank steps the patches it owns. Distributed: the Lagrange step of
    /// the hierarchy with its coarse–fine fills, reflux and coarsening, the
    /// ALE remap, the regrid (tags gathered, every level rebuilt from
    /// windows of the patches other ranks own, and spread again), the
    /// energies, mass and maxima — ghost exchanges through messages,
    /// reductions in patch order, so every rank's owned patches hold the
    /// same bits as one process's.
    /// A run built over ranks ([`Simulation::from_scene_on`]) or spread
    /// already is refused: its patches' fields are on their owners only.
    pub fn set_comm(&mut self, comm: Arc<dyn Comm>) -> Result<(), SolverError> {
        if self.comm.size() > 1 {
            return Err(SolverError::Steering(format!(
                "the run is spread over {} ranks already",
                self.comm.size()
            )));
        }
        for level in &mut self.hierarchy.levels {
            level.distribute(comm.clone());
        }
        self.comm = comm;
        Ok(())
    }

    pub(crate) fn serial_comm() -> Arc<dyn Comm> {
        Arc::new(Serial)
    }
}

/// A patch's extent in physical coordinates: the (lo, hi) corners of the
/// bounding box of its nodes.
pub type PatchExtent = ([f64; 2], [f64; 2]);

#[cfg(test)]
mod tests {
    use super::*;

    /// The patches a rank does not own hold no fields (a value read from
    /// one directly rather than through a message is out of bounds), the
    /// ones it owns hold theirs.
    fn hold_only_owned(sim: &Simulation) {
        for (l, level) in sim.hierarchy.levels.iter().enumerate() {
            for (k, p) in level.patches.iter().enumerate() {
                assert_eq!(
                    p.holds_fields(),
                    level.owns(k),
                    "patch {k} of level {l} on rank {}",
                    level.comm().rank()
                );
            }
        }
    }

    /// The bits of a patch's state at time level n.
    fn patch_bits(p: &crate::mesh::patch::Patch) -> Vec<u64> {
        let n = &p.node;
        let c = &p.cell;
        let mut fields = vec![
            &n.x_0,
            &n.y_0,
            &n.u_0,
            &n.v_0,
            &c.mass,
            &c.density_0,
            &c.energy_0,
            &c.pressure_0,
            &c.sound_speed_0,
        ];
        if let Some(s) = c.strength.as_ref() {
            fields.extend([&s.stress_xx_0, &s.stress_xy_0, &s.eps_p_0]);
        }
        fields
            .iter()
            .flat_map(|v| v.iter().map(|x| x.to_bits()))
            .collect()
    }

    /// `scene` with `set` (base level of `patches` patches), built and
    /// stepped `steps` times over 2, 3 and 5 ranks (threads of one process,
    /// each building and holding the fields of the patches it owns only,
    /// checked after every step, so for the patches a regrid makes too):
    /// every rank takes the steps one process takes, builds the same
    /// hierarchy, finds its energies, mass, maxima, probes, failed cells and
    /// fragments and writes its cell and node tables and checkpoint, and
    /// every patch it owns on every level holds the same bits. Returns the
    /// patch boxes of every level after each step.
    fn check_over_ranks(
        text: &str,
        set: &[&str],
        patches: usize,
        steps: usize,
    ) -> Vec<Vec<Vec<IBox<2>>>> {
        use crate::comm::threads::ThreadComm;
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let mut one = Simulation::from_text(text, &set).expect("scene");
        assert_eq!(one.hierarchy.levels[0].patches.len(), patches);
        // Per step: the step, the energies, the maxima, the kinetic energy
        // the remaps dissipated (reduced over the ranks) and the patch boxes.
        let observe = |s: &Simulation| {
            let (e, m) = (s.energies(), s.maxima());
            let dissipated = s.ale().map_or(0.0, |a| a.kinetic_dissipated);
            let values = [
                s.dt(),
                e.kinetic,
                e.internal,
                s.masses().1,
                m.eps_p,
                m.pressure,
                dissipated,
            ]
            .map(f64::to_bits);
            let probes: Vec<u64> = s.probe_values().iter().map(|v| v.to_bits()).collect();
            let counts = [s.failed_cells(), s.fragments()];
            (values, probes, counts, s.patch_boxes())
        };
        // At the end: the tables of the output files, the patch extents and
        // the checkpoint's state, gathered from the ranks (on rank 0).
        let tables = |s: &Simulation| {
            let extents: Vec<u64> = s
                .patch_extents()
                .iter()
                .flatten()
                .flat_map(|(lo, hi)| [lo[0], lo[1], hi[0], hi[1]])
                .map(f64::to_bits)
                .collect();
            (
                format!("{:?}", s.cell_records()),
                format!("{:?}", s.node_records()),
                extents,
                format!("{:?}", s.run_state()),
            )
        };
        let mut dts = Vec::new();
        for _ in 0..steps {
            one.step().expect("step");
            dts.push(observe(&one));
        }
        let want: Vec<Vec<Vec<u64>>> = one
            .hierarchy
            .levels
            .iter()
            .map(|l| l.patches.iter().map(patch_bits).collect())
            .collect();
        let want_tables = tables(&one);
        for ranks in [2, 3, 5] {
            let got = ThreadComm::run(ranks, |c| {
                let scene = crate::scene::load(text, &set).expect("scene");
                let mut sim =
                    Simulation::from_scene_on(&scene, Arc::new(c.clone())).expect("build");
                hold_only_owned(&sim);
                let mut dts = Vec::new();
                for _ in 0..steps {
                    sim.step().expect("step");
                    dts.push(observe(&sim));
                    hold_only_owned(&sim);
                }
                let mut owned = Vec::new();
                for (l, level) in sim.hierarchy.levels.iter().enumerate() {
                    for k in (0..level.patches.len()).filter(|&k| level.owns(k)) {
                        owned.push(((l, k), patch_bits(&level.patches[k])));
                    }
                }
                (dts, owned, tables(&sim))
            });
            let mut seen: Vec<Vec<bool>> = want.iter().map(|l| vec![false; l.len()]).collect();
            for (r, (d, owned, t)) in got.iter().enumerate() {
                if r == 0 {
                    assert!(
                        *t == want_tables,
                        "{ranks} ranks: rank 0 wrote other tables"
                    );
                } else {
                    // Only rank 0 holds the tables: the others none of
                    // them, and every rank the patch extents.
                    assert_eq!((t.0.as_str(), t.1.as_str()), ("[]", "[]"), "rank {r}");
                    assert!(t.2 == want_tables.2, "{ranks} ranks: rank {r}'s extents");
                    assert!(t.3 != want_tables.3, "rank {r} holds the whole state");
                }
                for (step, (a, b)) in d.iter().zip(&dts).enumerate() {
                    assert!(a == b, "{ranks} ranks: rank {r} differs at step {step}");
                }
                for ((l, k), bits) in owned {
                    assert!(
                        *bits == want[*l][*k],
                        "{ranks} ranks: patch {k} of level {l} on rank {r} differs"
                    );
                    seen[*l][*k] = true;
                }
            }
            assert!(
                seen.iter().flatten().all(|s| *s),
                "{ranks} ranks: every patch owned once"
            );
        }
        dts.into_iter().map(|(_, _, _, boxes)| boxes).collect()
    }

    #[test]
    fn a_level_stepped_over_ranks_holds_the_bits_of_one_process() {
        let text = include_str!("../../../inputs/paper/impact_2d.toml");
        let set = ["amr.max_levels=1", "mesh.cells=[12,36]", "mesh.max_patch=6"];
        check_over_ranks(text, &set, 12, 60);
    }

    /// The same with the ALE remap after every step: relaxation with
    /// strength (the splash of the ALE impact) and the Eulerian return of a
    /// gas (Sedov's blast), each remap's exchanges and sums over the ranks.
    #[test]
    fn a_remapped_level_over_ranks_holds_the_bits_of_one_process() {
        let text = include_str!("../../../inputs/verify/impact_ale.toml");
        check_over_ranks(text, &["mesh.max_patch=6"], 12, 40);
        let text = include_str!("../../../inputs/verify/sedov.toml");
        let set = [
            "ale.enabled=true",
            "ale.mode='eulerian'",
            "mesh.cells=[24,24]",
            "mesh.max_patch=8",
        ];
        check_over_ranks(text, &set, 9, 30);
    }

    /// The paper's three-level impact regridded after every step over
    /// ranks: tags gathered, levels rebuilt from windows and spread again,
    /// subcycled fine levels with their fills, reflux and coarsening.
    #[test]
    fn a_hierarchy_regridded_every_step_over_ranks_holds_the_bits_of_one_process() {
        let text = include_str!("../../../inputs/paper/impact_2d.toml");
        let set = [
            "mesh.cells=[8,24]",
            "mesh.max_patch=4",
            "amr.max_patch=9",
            "amr.regrid_interval=1",
        ];
        let boxes = check_over_ranks(text, &set, 12, 30);
        // Three levels of several patches, rebuilt many times.
        let last = boxes.last().expect("steps");
        assert!(last.len() == 3 && last[1].len() > 3 && last[2].len() > 3);
        let rebuilt = boxes.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(rebuilt > 10, "{rebuilt} regrids changed the hierarchy");
    }

    /// The ALE impact on two levels over ranks: the relaxation of a
    /// hierarchy (fine nodes on the coarse–fine interface pinned, each
    /// level remapped, the coarse level synchronised from the fine one)
    /// and regrids on the plastic strain.
    #[test]
    fn a_remapped_hierarchy_over_ranks_holds_the_bits_of_one_process() {
        let text = include_str!("../../../inputs/verify/impact_ale.toml");
        let set = [
            "mesh.max_patch=6",
            "amr.max_levels=2",
            "amr.indicator=[{field='eps_p', threshold=0.05}]",
            "amr.regrid_interval=2",
        ];
        let boxes = check_over_ranks(text, &set, 12, 40);
        assert_eq!(boxes.last().map(Vec::len), Some(2));
    }

    /// The Eulerian Sedov blast on three levels regridded every step over
    /// ranks: shared nodes synchronised from their owners, the fine levels'
    /// ghosts from the coarse state, the flux registers' fine sums sent to
    /// the owners of the outside coarse cells and added in one order.
    #[test]
    fn an_eulerian_hierarchy_over_ranks_holds_the_bits_of_one_process() {
        let text = include_str!("../../../inputs/verify/sedov.toml");
        let set = [
            "ale.enabled=true",
            "ale.mode=\"eulerian\"",
            "mesh.cells=[20,20]",
            "mesh.max_patch=5",
            "amr.max_levels=3",
            "amr.max_patch=9",
            "amr.regrid_interval=1",
            "amr.indicator=[{field='density', threshold=0.02}]",
        ];
        let boxes = check_over_ranks(text, &set, 16, 70);
        let last = boxes.last().expect("steps");
        assert!(
            last.len() == 3 && last[1].len() > 1 && last[2].len() > 1,
            "{last:?}"
        );
    }

    /// A Lagrangian impact that tangles, over ranks: every rank stops at
    /// the step one process stops at with the same error, the cell and its
    /// place (from the rank that owns it) included.
    #[test]
    fn a_failure_over_ranks_names_the_cell_one_process_names() {
        use crate::comm::threads::ThreadComm;
        let text = include_str!("../../../inputs/verify/impact_ale.toml");
        let set: Vec<String> = ["ale.enabled=false", "mesh.cells=[6,18]", "mesh.max_patch=4"]
            .map(String::from)
            .to_vec();
        let run = |comm: Option<&ThreadComm>| {
            let mut sim = Simulation::from_text(text, &set).expect("scene");
            if let Some(c) = comm {
                sim.set_comm(Arc::new(c.clone()))
                    .expect("one process's run");
                hold_only_owned(&sim);
            }
            for _ in 0..20_000 {
                if let Err(e) = sim.step() {
                    return (sim.cycle(), e.to_string());
                }
                if comm.is_some() {
                    hold_only_owned(&sim);
                }
            }
            panic!("the Lagrangian mesh must fail");
        };
        let one = run(None);
        assert!(one.1.contains("near ("), "{}", one.1);
        for ranks in [2, 3, 5] {
            for (r, got) in ThreadComm::run(ranks, |c| run(Some(c))).iter().enumerate() {
                assert!(
                    *got == one,
                    "{ranks} ranks, rank {r}: {got:?}, one process {one:?}"
                );
            }
        }
    }

    /// A scene whose initial state fails on some patches (cells in no
    /// region) fails on every rank with the error one process reports (the
    /// first failing patch in order), none of them left waiting.
    #[test]
    fn an_initial_state_failing_on_some_ranks_fails_on_all_alike() {
        use crate::comm::threads::ThreadComm;
        let text = include_str!("../../../inputs/verify/sod.toml");
        let set: Vec<String> = [
            "mesh.cells=[40,4]",
            "mesh.max_patch=4",
            "region=[{material='gas', density=1.0, pressure=1.0, where={box={lo=[0.0, 0.0], hi=[0.5, 0.01]}}}]",
        ]
        .map(String::from)
        .to_vec();
        let scene = crate::scene::load(text, &set).expect("scene");
        let one = Simulation::from_scene(&scene)
            .map(|_| ())
            .expect_err("cells in no region");
        let one = one.to_string();
        assert!(one.contains("lies in no region"), "{one}");
        for ranks in [2, 3, 5] {
            let got = ThreadComm::run(ranks, |c| {
                Simulation::from_scene_on(&scene, Arc::new(c.clone()))
                    .err()
                    .map(|e| (e.to_string(), e.is_numerical()))
            });
            for (r, e) in got.iter().enumerate() {
                assert_eq!(
                    e.as_ref(),
                    Some(&(one.clone(), false)),
                    "{ranks} ranks, rank {r}"
                );
            }
        }
    }

    /// The cell that limits the step keeps its place through a regrid that
    /// renumbers the patches (a collapse on the next step names it).
    #[test]
    fn the_limiting_cell_follows_a_regrid() {
        let text = include_str!("../../../inputs/paper/impact_2d.toml");
        let set: Vec<String> = ["mesh.cells=[8,24]", "mesh.max_patch=4", "amr.max_patch=9"]
            .map(String::from)
            .to_vec();
        let mut sim = Simulation::from_text(text, &set).expect("scene");
        sim.set_regridding(false).expect("levels");
        let mut moved = 0;
        for _ in 0..12 {
            sim.step().expect("step");
            let place = |s: &Simulation| {
                let (lim, l, k) = s.dt_limit;
                let b = s.hierarchy.levels.get(l)?.boxes().get(k).copied()?;
                let g = [b.lo[0] + lim.cell.0 as i64, b.lo[1] + lim.cell.1 as i64];
                b.contains(g).then_some((l, g, k))
            };
            let before = place(&sim).expect("the step's limiting cell");
            if sim.regrid() {
                let after = place(&sim);
                match after {
                    Some((l, g, k)) => {
                        assert_eq!((l, g), (before.0, before.1), "the same cell");
                        moved += usize::from(k != before.2);
                    }
                    None => assert_eq!(sim.dt_limit.1, usize::MAX, "marked unknown"),
                }
            }
        }
        assert!(moved > 0, "some regrid renumbered the limiting patch");
    }

    #[test]
    fn retry_policy_shrinks_then_gives_up() {
        let r = RetryPolicy::default();
        assert_eq!(r.retry(1.0, 0, 1e-9), Some(0.5));
        assert_eq!(r.retry(0.5, 3, 1e-9), Some(0.25));
        assert_eq!(r.retry(0.25, 4, 1e-9), None);
        assert_eq!(r.retry(1e-9, 0, 1e-9), None);
    }

    /// The energy audit is not vacuous: the same Sod run with its internal
    /// energy advanced by the non-compatible p dV form after every step,
    /// e^{n+1} = e^n − p^n (V^{n+1} − V^n) / m (the pressure of the ideal gas
    /// refreshed; no viscous heating, the corner forces' work not matched),
    /// fails the audit by many orders of magnitude where the compatible
    /// update (steps 6/15) passes at round-off.
    #[test]
    fn a_non_compatible_energy_update_fails_the_audit() {
        let text = include_str!("../../../inputs/verify/sod.toml");
        let scene = crate::scene::load(text, &["mesh.cells=[100,1]".to_string()]).expect("scene");
        let mut exact = Simulation::from_scene(&scene).expect("build");
        let mut mutant = Simulation::from_scene(&scene).expect("build");
        for _ in 0..80 {
            exact.step().expect("step");
            mutant.step().expect("step");
            for level in &mut mutant.hierarchy.levels {
                for p in &mut level.patches {
                    let ext = p.ext;
                    let c = &mut p.cell;
                    for j in 0..ext.ny as isize {
                        for i in 0..ext.nx as isize {
                            // After the commit, level n sits in the `_1` arrays.
                            let k = ext.cell(i, j);
                            let dv = c.volume_0[k] - c.volume_1[k];
                            c.energy_0[k] = c.energy_1[k] - c.pressure_1[k] * dv / c.mass[k];
                            c.pressure_0[k] = 0.4 * c.density_0[k] * c.energy_0[k];
                        }
                    }
                }
            }
        }
        let good = exact.audit_energy().relative_error;
        let bad = mutant.audit_energy().relative_error;
        println!("energy audit after 80 Sod steps: compatible {good:.2e}, p dV {bad:.2e}");
        assert!(good < 5e-13, "compatible update: {good:e}");
        assert!(bad > 1e-4, "p dV update: {bad:e}");
    }
}
#[cfg(test)]
mod shared_nodes {
    use super::*;

    /// The largest difference of a node's position or velocity between
    /// the patches of `level` that share it, and how many nodes differ.
    fn apart(level: &crate::amr::level::Level) -> (f64, usize) {
        let mut seen: std::collections::HashMap<[i64; 2], [f64; 4]> = Default::default();
        let (mut worst, mut count) = (0.0f64, 0);
        for (_, p) in level.owned() {
            for j in 0..=p.ext.ny as isize {
                for i in 0..=p.ext.nx as isize {
                    let k = p.ext.node(i, j);
                    let v = [p.node.x_0[k], p.node.y_0[k], p.node.u_0[k], p.node.v_0[k]];
                    let g = p.global(i, j);
                    if let Some(o) = seen.get(&g) {
                        let d = (0..4).map(|q| (o[q] - v[q]).abs()).fold(0.0, f64::max);
                        count += usize::from(d > 0.0);
                        worst = worst.max(d);
                    } else {
                        seen.insert(g, v);
                    }
                }
            }
        }
        (worst, count)
    }

    /// The relaxation of a hierarchy leaves every node that two fine
    /// patches share with one position and one velocity: the interface
    /// nodes' new velocities reach the other patches' ghosts (before, 6 to
    /// 13 of them drifted apart in the last bits from the fourth step on).
    #[test]
    fn a_relaxed_hierarchy_keeps_its_shared_nodes_equal() {
        let text = include_str!("../../../inputs/verify/impact_ale.toml");
        let set: Vec<String> = [
            "mesh.max_patch=8",
            "amr.max_patch=12",
            "amr.max_levels=2",
            "amr.indicator=[{field='eps_p', threshold=0.05}]",
        ]
        .map(String::from)
        .to_vec();
        let mut sim = Simulation::from_text(text, &set).expect("scene");
        for _ in 0..30 {
            sim.step().expect("step");
            let levels = &sim.hierarchy.levels;
            assert!(levels.len() == 2 && levels[1].patches.len() > 1);
            assert_eq!(apart(&levels[1]), (0.0, 0), "cycle {}", sim.cycle);
        }
    }
}
