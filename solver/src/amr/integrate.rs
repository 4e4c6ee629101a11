//! Time integration of the hierarchy (paper §4.1; Berger & Colella 1989 §3):
//!
//! ```text
//! advance(ℓ, t, Δt):  Lagrange step of level ℓ by Δt, commit
//!                     for k in 0..n (n = r when subcycling, else 1):
//!                        fine ghosts from level ℓ at θ = k/n, interface
//!                        velocities at θ = (k+1)/n
//!                        advance(ℓ+1, t + kΔt/n, Δt/n)
//!                     coarsen level ℓ+1 onto level ℓ (eq. 21)
//! ```
//!
//! The coarse level also advances under its fine patches; synchronisation then
//! overwrites it there. With `subcycle = false` every level takes the same Δt
//! (the finest level's stable step) — the global-step mode for comparison.

use super::interlevel::{
    SyncScope, coarsen_level_in, fill_ghosts_from_coarse, interface_targets, reflux,
};
use super::level::Level;
use super::remap::remap_for_coarsening;
use super::step::{StepFailure, advance_level, commit_level};
use crate::bc::VelocityTable;
use crate::kernels::quad::lagrange::StepParams;
use crate::kernels::quad::lagrange::timestep::DtLimit;
use crate::material::Material;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// How synchronisation coarsens a fine level (`amr.coarsen`).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Coarsening {
    /// Paper §4.2 at every synchronisation: the fine solution is first
    /// remapped onto the fine mesh interpolated from the coarse cells, so
    /// that the fine volumes add up to the coarse one; eq. 21 then sums it.
    Remap,
    /// The remap of [`Coarsening::Remap`] at the synchronisations that end a
    /// base step followed by a regrid (when coarse cells may become leaves),
    /// the volume defect of [`Coarsening::Defect`] at the others.
    BeforeRegrid,
    /// Eq. 21 on the Lagrange fine cells; the coarse cell carries the
    /// difference between their volume and its own as a volume defect (the
    /// default: as exactly conservative, and on the paper's impact study
    /// closer to the uniform mesh and cheaper; docs/verification.md, "AMR", has the figures).
    #[default]
    Defect,
}

/// What a hierarchy step needs besides the levels.
pub struct HierarchyContext<'a> {
    /// Materials.
    pub materials: &'a [Material],
    /// Velocity tables of boundaries and loads.
    pub tables: &'a [VelocityTable],
    /// Step parameters (the time step is set per level).
    pub base: StepParams,
    /// Refinement ratio.
    pub ratio: i64,
    /// Subcycle finer levels.
    pub subcycle: bool,
    /// How synchronisations coarsen (`amr.coarsen`).
    pub coarsen: Coarsening,
    /// Whether a regrid follows this base step (for
    /// [`Coarsening::BeforeRegrid`]).
    pub regrid_follows: bool,
    /// Which direction the coarsening remaps sweep first (alternates from
    /// step to step).
    pub parity: bool,
    /// Every level keeps its corner forces ([`crate::amr::level::Level::keep_corners`]).
    pub keep_corners: bool,
    /// A lean run: patches that lend their corner forces keep no viscous
    /// forces either (`[memory] lean`).
    pub lean: bool,
}

/// What a hierarchy step produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HierarchyOutcome {
    /// Work of boundaries and loads on the composite solution: every level's
    /// constrained nodes, each counting only its leaf cells.
    pub boundary_work: f64,
    /// Work the coarser levels did on finer ones through interface nodes.
    pub interface_work: f64,
    /// The largest step the base level may take next (finer levels' stable
    /// steps scaled by the subcycling ratio).
    pub stable: f64,
    /// The limit that sets it, and where (level, patch).
    pub limit: (DtLimit, usize, usize),
    /// Cell updates made.
    pub zone_cycles: u64,
    /// Time spent on interlevel transfers.
    pub interlevel: Duration,
    /// The intermediate remaps of the synchronisations.
    pub coarsening: CoarseningTally,
}

/// What the coarsening remaps of a step (or a run) did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct CoarseningTally {
    /// Synchronisations that remapped the fine solution.
    pub remaps: u64,
    /// Of those, the ones whose nodes did not all reach the interpolated
    /// mesh within the passes (a volume defect remains where they stopped).
    pub unreached: u64,
    /// Fine cells remapped (cells × passes).
    pub cell_updates: u64,
    /// Kinetic energy the momentum remaps dissipated (returned to the
    /// cells' internal energy).
    pub kinetic_dissipated: f64,
}

impl CoarseningTally {
    /// Number of values in [`CoarseningTally::to_values`].
    pub const LEN: usize = 4;

    /// The tally as numbers (exact in f64 below 2^53), for a checkpoint.
    pub fn to_values(&self) -> [f64; Self::LEN] {
        [
            self.remaps as f64,
            self.unreached as f64,
            self.cell_updates as f64,
            self.kinetic_dissipated,
        ]
    }

    /// The tally back from [`CoarseningTally::to_values`]; `None` for
    /// another length.
    pub fn from_values(v: &[f64]) -> Option<Self> {
        let v: &[f64; Self::LEN] = v.try_into().ok()?;
        Some(Self {
            remaps: v[0] as u64,
            unreached: v[1] as u64,
            cell_updates: v[2] as u64,
            kinetic_dissipated: v[3],
        })
    }

    /// Add another tally.
    pub fn add(&mut self, o: &Self) {
        self.remaps += o.remaps;
        self.unreached += o.unreached;
        self.cell_updates += o.cell_updates;
        self.kinetic_dissipated += o.kinetic_dissipated;
    }
}

/// A failed hierarchy step: the level, its failure, and the time it reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HierarchyFailure {
    /// Level.
    pub level: usize,
    /// Where and what.
    pub failure: StepFailure,
    /// The time the failed step would have reached.
    pub t: f64,
}

/// Advance level `l` (and every finer level) from `t` by `dt`. `drive` is
/// scratch for the velocity-table values. On failure the levels hold a mix of
/// times: the caller restores its copy.
/// `at_end`: this advance ends when the base step does; `ends_parent`: it ends
/// when the coarser level's step does (always for the base level).
#[allow(clippy::too_many_arguments)]
pub fn advance(
    levels: &mut [Level],
    l: usize,
    t: f64,
    dt: f64,
    ctx: &HierarchyContext<'_>,
    drive: &mut [Option<f64>],
    at_end: bool,
    ends_parent: bool,
) -> Result<HierarchyOutcome, HierarchyFailure> {
    // Paper §3: the level's own predictor–corrector, then commit.
    for (d, tab) in drive.iter_mut().zip(ctx.tables) {
        *d = tab.value(t + dt);
    }
    let params = StepParams { dt, ..ctx.base };
    let finer = l + 1 < levels.len();
    levels[l].keep_corners(finer || params.axisymmetric || ctx.keep_corners, ctx.lean);
    let o = advance_level(&mut levels[l], ctx.materials, &params, drive).map_err(|failure| {
        HierarchyFailure {
            level: l,
            failure,
            t: t + dt,
        }
    })?;
    commit_level(&mut levels[l]);
    let mut out = HierarchyOutcome {
        boundary_work: o.boundary_work,
        interface_work: o.interface_work,
        stable: o.dt_limit.dt,
        limit: (o.dt_limit, l, o.dt_patch),
        zone_cycles: levels[l].num_computed_cells() as u64,
        interlevel: Duration::ZERO,
        coarsening: CoarseningTally::default(),
    };
    if l + 1 >= levels.len() {
        return Ok(out);
    }
    // Paper §4.1: the finer level's steps over this one, each driven at its
    // coarse–fine interface by this level in space and time (§4.3).
    let n = if ctx.subcycle { ctx.ratio } else { 1 };
    let dtf = dt / n as f64;
    for k in 0..n {
        let started = Instant::now();
        drive_fine_boundary(levels, l, k, n);
        out.interlevel += started.elapsed();
        let last = at_end && k + 1 == n;
        let t_k = t + k as f64 * dtf;
        let fo = advance(levels, l + 1, t_k, dtf, ctx, drive, last, k + 1 == n)?;
        out.add_finer(&fo, n);
    }
    // Paper §4.2: the fine solution replaces the coarse one beneath it.
    let started = Instant::now();
    synchronise(levels, l, t, dt, ctx, drive, at_end, ends_parent, &mut out)?;
    out.interlevel += started.elapsed();
    Ok(out)
}

impl HierarchyOutcome {
    /// Add what a step of the next finer level produced; its stable step,
    /// scaled by the `n` steps it takes per step of this level, limits this
    /// level's.
    fn add_finer(&mut self, fo: &HierarchyOutcome, n: i64) {
        self.interface_work += fo.interface_work;
        self.boundary_work += fo.boundary_work;
        self.zone_cycles += fo.zone_cycles;
        self.interlevel += fo.interlevel;
        self.coarsening.add(&fo.coarsening);
        let scaled = fo.stable * n as f64;
        if scaled < self.stable {
            self.stable = scaled;
            self.limit = fo.limit;
        }
    }
}

/// Before step `k` of the `n` the level above `l` takes over one step of
/// level `l`: its ghosts beyond the coarse–fine interface from level `l` at
/// θ = k/n of that step, and its interface nodes' velocities at θ = (k+1)/n
/// (paper §4.3: linear in time, bilinear in space).
fn drive_fine_boundary(levels: &mut [Level], l: usize, k: i64, n: i64) {
    let (c, f) = levels.split_at_mut(l + 1);
    let theta0 = k as f64 / n as f64;
    let theta1 = (k + 1) as f64 / n as f64;
    let fine = &mut f[0];
    super::interlevel::refresh(&c[l], fine);
    fine.owned_mut().for_each(|(p, w)| {
        fill_ghosts_from_coarse(theta0, &w.links, &w.halo, p);
        interface_targets(theta1, &w.links, &w.halo, &mut w.bc.interface.target);
    });
}

/// Synchronise level `l` with the level above it at the end of its step
/// from `t` by `dt` (paper §4.2): momentum reflux at the interface, the
/// intermediate remap of the fine solution when `amr.coarsen` asks for it,
/// then eq. 21 over the covered cells, and the ghosts of both levels.
#[allow(clippy::too_many_arguments)]
fn synchronise(
    levels: &mut [Level],
    l: usize,
    t: f64,
    dt: f64,
    ctx: &HierarchyContext<'_>,
    drive: &mut [Option<f64>],
    at_end: bool,
    ends_parent: bool,
    out: &mut HierarchyOutcome,
) -> Result<(), HierarchyFailure> {
    let r = ctx.ratio;
    let rz = ctx.base.axisymmetric;
    let (c, f) = levels.split_at_mut(l + 1);
    let (fine, finer) = f.split_at_mut(1);
    let fine = &mut fine[0];
    for (d, tab) in drive.iter_mut().zip(ctx.tables) {
        *d = tab.value(t + dt);
    }
    reflux(fine, r, dt, drive, &mut c[l]);
    // Paper §4.2: the fine solution moves onto the fine mesh interpolated
    // from the coarse cells, whose volumes it then tiles exactly.
    let remap = match ctx.coarsen {
        Coarsening::Remap => true,
        Coarsening::BeforeRegrid => at_end && ctx.regrid_follows,
        Coarsening::Defect => false,
    };
    if remap {
        let under: Vec<_> = finer
            .first()
            .map(|lv| lv.boxes().iter().map(|b| b.coarsen(r)).collect())
            .unwrap_or_default();
        let tally = &mut out.coarsening;
        match remap_for_coarsening(fine, &under, r, ctx.materials, rz, ctx.parity) {
            Ok(Some(o)) => {
                tally.remaps += 1;
                tally.unreached += u64::from(!o.reached);
                tally.cell_updates += o.cell_updates;
                tally.kinetic_dissipated += o.kinetic_dissipated;
            }
            Ok(None) => {}
            // A cell would invert: the step is redone with a smaller
            // Δt, like a failed Lagrange step.
            Err(e) => {
                return Err(HierarchyFailure {
                    level: l + 1,
                    failure: StepFailure {
                        patch: e.patch,
                        fault: e.fault,
                    },
                    t: t + dt,
                });
            }
        }
    }
    // Level l's deep cells are read next by level l - 1's synchronisation
    // (and by regrids and outputs after the base step): until the step
    // that ends level l - 1's, only what level l's next step reads.
    let scope = if ends_parent {
        SyncScope::All
    } else {
        SyncScope::Computed
    };
    coarsen_level_in(fine, r, ctx.materials, rz, &mut c[l], scope);
    c[l].fill_step_ghosts();
    fine.fill_step_ghosts();
    Ok(())
}
