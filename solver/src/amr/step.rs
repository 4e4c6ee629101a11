//! The Lagrange step of one level (paper §3, steps 1–18): the predictor on
//! every patch, the exchange of the predicted positions and stresses, the
//! corrector on every patch, then the reduction of the patches' results in
//! patch order. The per-patch arithmetic is `kernels::quad::lagrange`.

use super::level::Level;
use crate::kernels::quad::lagrange::cells::Fault;
use crate::kernels::quad::lagrange::timestep::DtLimit;
use crate::kernels::quad::lagrange::{StepParams, StepScratch, correct, predict};
use crate::material::Material;
use rayon::prelude::*;

/// Where a step failed: patch index and fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepFailure {
    /// Patch.
    pub patch: usize,
    /// Fault.
    pub fault: Fault,
}

/// What a successful level step produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelOutcome {
    /// Work of the boundary constraints over the step.
    pub boundary_work: f64,
    /// Work of the coarser level on this level's interface nodes.
    pub interface_work: f64,
    /// The stable step for the next cycle and the patch that sets it.
    pub dt_limit: DtLimit,
    /// Patch that sets `dt_limit`.
    pub dt_patch: usize,
}

/// Advance one level by `p.dt` into its `_1` arrays (no commit): predict,
/// exchange the predicted state, correct. `drive` holds the velocity-table
/// values at the end of the step.
pub fn advance_level(
    level: &mut Level,
    materials: &[Material],
    p: &StepParams,
    drive: &[Option<f64>],
) -> Result<LevelOutcome, StepFailure> {
    let rz = p.axisymmetric;
    level
        .patches
        .par_iter_mut()
        .zip(&mut level.work)
        .for_each(|(patch, w)| {
            let s = &mut w.lagrange;
            s.step = StepScratch::default();
            s.step.fault = if rz {
                predict::<true>(patch, &mut w.bc, s, materials, p, drive)
            } else {
                predict::<false>(patch, &mut w.bc, s, materials, p, drive)
            };
        });
    first_failure(level)?;
    level.exchange_predicted();
    level
        .patches
        .par_iter_mut()
        .zip(&mut level.work)
        .for_each(|(patch, w)| {
            let s = &mut w.lagrange;
            s.step.fault = if rz {
                correct::<true>(patch, &mut w.bc, s, materials, p, drive)
            } else {
                correct::<false>(patch, &mut w.bc, s, materials, p, drive)
            };
        });
    first_failure(level)?;
    let mut out = LevelOutcome {
        boundary_work: 0.0,
        interface_work: 0.0,
        dt_limit: DtLimit::NONE,
        dt_patch: 0,
    };
    for (k, w) in level.work.iter().enumerate() {
        let step = &w.lagrange.step;
        out.boundary_work += step.boundary_work;
        out.interface_work += step.interface_work;
        if step.dt.dt < out.dt_limit.dt {
            out.dt_limit = step.dt;
            out.dt_patch = k;
        }
    }
    Ok(out)
}

/// Swap time levels on every patch and refill the ghosts: level n+1 becomes n.
pub fn commit_level(level: &mut Level) {
    level.patches.par_iter_mut().for_each(|p| {
        p.node.commit();
        p.cell.commit();
    });
    level.fill_step_ghosts();
}

/// The first patch, in order, whose step failed.
fn first_failure(level: &Level) -> Result<(), StepFailure> {
    for (k, w) in level.work.iter().enumerate() {
        if let Some(fault) = w.lagrange.step.fault {
            return Err(StepFailure { patch: k, fault });
        }
    }
    Ok(())
}
