//! The Lagrange step of one level (paper §3, steps 1–18): the predictor on
//! every patch, the exchange of the predicted positions and stresses, the
//! corrector on every patch, then the reduction of the patches' results in
//! patch order. The per-patch arithmetic is `kernels::quad::lagrange`.

use super::level::Level;
use crate::comm::{Wire, all_gather, sum_in_key_order};
use crate::kernels::quad::lagrange::cells::{CellFault, Fault};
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
/// exchange the predicted state, correct, on the patches this rank owns;
/// then the results reduced over the ranks in patch order (the same bits on
/// any number of ranks). `drive` holds the velocity-table values at the end
/// of the step.
pub fn advance_level(
    level: &mut Level,
    materials: &[Material],
    p: &StepParams,
    drive: &[Option<f64>],
) -> Result<LevelOutcome, StepFailure> {
    let rz = p.axisymmetric;
    let (patches, pool) = level.owned_mut_and_corners();
    patches.for_each(|(patch, w)| {
        let bc = &mut w.bc;
        pool.lend(&mut w.lagrange, patch.ext, patch.active, |s| {
            s.step = StepScratch::default();
            s.step.fault = if rz {
                predict::<true>(patch, bc, s, materials, p, drive)
            } else {
                predict::<false>(patch, bc, s, materials, p, drive)
            };
        });
    });
    first_failure(level)?;
    level.exchange_predicted();
    let (patches, pool) = level.owned_mut_and_corners();
    patches.for_each(|(patch, w)| {
        let bc = &mut w.bc;
        pool.lend(&mut w.lagrange, patch.ext, patch.active, |s| {
            s.step.fault = if rz {
                correct::<true>(patch, bc, s, materials, p, drive)
            } else {
                correct::<false>(patch, bc, s, materials, p, drive)
            };
        });
    });
    let (work, dist, comm) = (&level.work, level.distribution(), level.comm());
    let me = comm.rank();
    let mut out = LevelOutcome {
        boundary_work: 0.0,
        interface_work: 0.0,
        dt_limit: DtLimit::NONE,
        dt_patch: 0,
    };
    let owned = || (0..work.len()).filter(|&k| dist.owns(me, k));
    for k in owned() {
        let step = &work[k].lagrange.step;
        if step.dt.dt < out.dt_limit.dt {
            out.dt_limit = step.dt;
            out.dt_patch = k;
        }
    }
    if comm.size() == 1 {
        first_failure(level)?;
        for w in work.iter() {
            out.boundary_work += w.lagrange.step.boundary_work;
            out.interface_work += w.lagrange.step.interface_work;
        }
        return Ok(out);
    }
    // One message from every rank after the corrector: its first faulted
    // patch, its patches' works and its least stable step.
    let mut items: Vec<Report> = owned()
        .find_map(|k| Some(Report::Fault(k as u64, work[k].lagrange.step.fault?)))
        .into_iter()
        .collect();
    items.extend(owned().map(|k| {
        let st = &work[k].lagrange.step;
        Report::Work(k as u64, [st.boundary_work, st.interface_work])
    }));
    if out.dt_limit.dt < f64::INFINITY {
        items.push(Report::Dt(out.dt_patch as u64, out.dt_limit));
    }
    let (mut fault, mut works, mut best) = (None, Vec::new(), None);
    for item in all_gather(comm, &items) {
        match item {
            // The first patch in order whose step failed.
            Report::Fault(k, f) => {
                if fault.is_none_or(|(first, _)| k < first) {
                    fault = Some((k, f));
                }
            }
            Report::Work(k, w) => works.push((k, w)),
            // The least stable step of all, the lower patch on a tie (as one
            // process finds it going through its patches in order).
            Report::Dt(k, l) => {
                if best.is_none_or(|(bk, bl): (u64, DtLimit)| {
                    l.dt < bl.dt || (l.dt == bl.dt && k < bk)
                }) {
                    best = Some((k, l));
                }
            }
        }
    }
    if let Some((k, fault)) = fault {
        return Err(StepFailure {
            patch: k as usize,
            fault,
        });
    }
    [out.boundary_work, out.interface_work] = sum_in_key_order(works);
    (out.dt_patch, out.dt_limit) = best.map_or((0, DtLimit::NONE), |(k, l)| (k as usize, l));
    Ok(out)
}

/// What a rank reports of its patches after the corrector of a distributed
/// level step.
enum Report {
    /// Its first patch whose step failed, and the fault.
    Fault(u64, Fault),
    /// A patch's boundary and interface work.
    Work(u64, [f64; 2]),
    /// Its least stable step and the patch that sets it.
    Dt(u64, DtLimit),
}

impl Wire for Report {
    fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Report::Fault(k, f) => {
                (0u64, *k).encode(out);
                f.encode(out);
            }
            Report::Work(k, w) => {
                (1u64, *k).encode(out);
                w.encode(out);
            }
            Report::Dt(k, l) => {
                (2u64, *k).encode(out);
                l.encode(out);
            }
        }
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (tag, k) = <(u64, u64)>::decode(input);
        match tag {
            0 => Report::Fault(k, Fault::decode(input)),
            1 => Report::Work(k, <[f64; 2]>::decode(input)),
            _ => Report::Dt(k, DtLimit::decode(input)),
        }
    }
}

/// Swap time levels on every patch this rank owns and refill the ghosts:
/// level n+1 becomes n.
pub fn commit_level(level: &mut Level) {
    level.owned_mut().for_each(|(p, _)| {
        p.node.commit();
        p.cell.commit();
    });
    level.fill_step_ghosts();
}

/// The first patch, in order over all ranks, whose step failed.
fn first_failure(level: &Level) -> Result<(), StepFailure> {
    match level.first_fault(|w| w.lagrange.step.fault) {
        Some((patch, fault)) => Err(StepFailure { patch, fault }),
        None => Ok(()),
    }
}

/// The names of the fields a [`CellFault::NonFinite`] can name, so a fault
/// travels between ranks as numbers.
const FAULT_FIELDS: [&str; 5] = [
    "density",
    "energy",
    "mass",
    "pressure",
    "specific internal energy",
];

impl Wire for Fault {
    fn encode(&self, out: &mut Vec<u8>) {
        (self.i as i64, self.j as i64).encode(out);
        let (tag, field, value) = match self.kind {
            CellFault::Volume(v) => (0u64, 0u64, v),
            CellFault::NonFinite(name, v) => {
                let f = FAULT_FIELDS.iter().position(|n| *n == name);
                debug_assert!(f.is_some(), "fault field {name} missing from FAULT_FIELDS");
                (1, f.unwrap_or(0) as u64, v)
            }
            CellFault::EosRange(rho) => (2, 0, rho),
        };
        (tag, field, value).encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (i, j) = <(i64, i64)>::decode(input);
        let (tag, field, value) = <(u64, u64, f64)>::decode(input);
        let kind = match tag {
            0 => CellFault::Volume(value),
            1 => CellFault::NonFinite(FAULT_FIELDS[field as usize], value),
            _ => CellFault::EosRange(value),
        };
        Fault {
            i: i as isize,
            j: j as isize,
            kind,
        }
    }
}

impl Wire for DtLimit {
    fn encode(&self, out: &mut Vec<u8>) {
        let (i, j) = self.cell;
        (self.dt, i as i64, j as i64).encode(out);
        (self.sound_speed, self.viscosity, self.length).encode(out);
    }
    fn decode(input: &mut &[u8]) -> Self {
        let (dt, i, j) = <(f64, i64, i64)>::decode(input);
        let (sound_speed, viscosity, length) = <(f64, f64, f64)>::decode(input);
        DtLimit {
            dt,
            cell: (i as isize, j as isize),
            sound_speed,
            viscosity,
            length,
        }
    }
}
