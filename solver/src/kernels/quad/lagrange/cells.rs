//! The cell stage of the predictor–corrector (paper §3 steps 4–9 and 13–18)
//! over a run of cells of one material, in chunks of two passes each (a
//! vector pass for everything but the return to the yield surface, then that
//! return, damage and failure cell by cell; see [`update_cells`]):
//!
//! 1. strain rate from the time-centred velocities on the time-centred mesh
//!    (steps 4/13, eq. 5);
//! 2. new volume from the new node positions and density ρ = m/V, the mass of
//!    a cell being fixed (steps 5/14);
//! 3. internal energy by the compatible update (steps 6/15): the change of
//!    m e is minus the work of the cell's own corner forces on the time-centred
//!    node velocities, m (e¹ − e⁰) = −Δt Σ_p F_p · ū_p. With the same forces
//!    moving the nodes, total energy is conserved to round-off;
//! 4. deviatoric stress by Hooke's law with the Jaumann rotation and radial
//!    return, and εp (steps 7/16, eq. 7–8);
//! 5. pressure and sound speed from the EOS (steps 9/18).
//!
//! The predictor calls it with the predicted nodes and the forces at n; the
//! corrector with the new nodes and the averaged forces. Both start from time
//! level n. The corrector also offers each cell's stable step (from its
//! characteristic length, sound speed, viscosity and volumetric rate) for the
//! next cycle.

use super::forces::Quads;
use super::strain_rate::strain_rate;
use super::timestep::{DtLimit, stable_step};
use super::volume::{length_of, quad_area, quad_median2, quad_volume};
use crate::material::failure::failed;
use crate::material::{
    Deviator, Eos, FlowStress, JcFailure, StrainRate, Thermal,
    strength::{return_to_yield, trial_deviator},
};
use crate::mesh::chunk::{cut, finite, store};
use crate::mesh::patch::{CellFields, Extent, MaterialRun, NodeFields};

/// Deviatoric stress and plastic strain arrays at one time level.
pub struct StressArrays<'a> {
    /// s_xx.
    pub xx: &'a [f64],
    /// s_yy.
    pub yy: &'a [f64],
    /// s_xy.
    pub xy: &'a [f64],
    /// εp.
    pub eps_p: &'a [f64],
    /// Cached Y_h(εp).
    pub hardening: &'a [f64],
    /// Johnson–Cook damage D.
    pub damage: &'a [f64],
    /// Failure-strain factor (the scatter).
    pub failure_scale: &'a [f64],
}

/// Deviatoric stress and plastic strain arrays being written.
pub struct StressArraysMut<'a> {
    /// s_xx.
    pub xx: &'a mut [f64],
    /// s_yy.
    pub yy: &'a mut [f64],
    /// s_xy.
    pub xy: &'a mut [f64],
    /// εp.
    pub eps_p: &'a mut [f64],
    /// Cached Y_h(εp).
    pub hardening: &'a mut [f64],
    /// Johnson–Cook damage D.
    pub damage: &'a mut [f64],
}

/// What the cell stage reads.
pub struct CellStageInput<'a> {
    /// Time step.
    pub dt: f64,
    /// Node x at n.
    pub x_0: &'a [f64],
    /// Node y at n.
    pub y_0: &'a [f64],
    /// Node u at n.
    pub u_0: &'a [f64],
    /// Node v at n.
    pub v_0: &'a [f64],
    /// Node x at the stage's end.
    pub x_1: &'a [f64],
    /// Node y at the stage's end.
    pub y_1: &'a [f64],
    /// Node u at the stage's end.
    pub u_1: &'a [f64],
    /// Node v at the stage's end.
    pub v_1: &'a [f64],
    /// Corner forces of the stage (n for the predictor, the average for the corrector).
    pub corner: &'a super::forces::Corners,
    /// Cell mass.
    pub mass: &'a [f64],
    /// Volume at n.
    pub volume_0: &'a [f64],
    /// Volume beyond the quadrilateral of cells a finer level covers (empty:
    /// none).
    pub volume_defect: &'a [f64],
    /// Energy at n.
    pub energy_0: &'a [f64],
    /// Edge viscosity of the step (for the time step).
    pub viscosity: &'a [f64],
    /// CFL number.
    pub cfl: f64,
    /// Stress at n (solids).
    pub stress_0: Option<StressArrays<'a>>,
}

/// What the cell stage writes.
pub struct CellStageOutput<'a> {
    /// New volume.
    pub volume_1: &'a mut [f64],
    /// New density.
    pub density_1: &'a mut [f64],
    /// New energy.
    pub energy_1: &'a mut [f64],
    /// New pressure.
    pub pressure_1: &'a mut [f64],
    /// New longitudinal sound speed.
    pub sound_speed_1: &'a mut [f64],
    /// New stress (solids).
    pub stress_1: Option<StressArraysMut<'a>>,
    /// Local buffers of the chunked kernels, made once per band of a stage
    /// and reused by every run (their contents never carry from one chunk
    /// to the next).
    pub scratch: CellScratch,
}

/// The cell stage's views of a patch's node and cell fields for a stage of
/// step `dt` (the stress arrays when the patch carries strength), with
/// fresh chunk buffers.
pub fn stage_views<'a>(
    node: &'a NodeFields,
    cell: &'a mut CellFields,
    s: &'a super::Scratch,
    dt: f64,
    cfl: f64,
) -> (CellStageInput<'a>, CellStageOutput<'a>) {
    let (stress_0, stress_1) = match cell.strength.as_mut() {
        Some(s) => (
            Some(StressArrays {
                xx: &s.stress_xx_0,
                yy: &s.stress_yy_0,
                xy: &s.stress_xy_0,
                eps_p: &s.eps_p_0,
                hardening: &s.hardening_0,
                damage: &s.damage_0,
                failure_scale: &s.failure_scale,
            }),
            Some(StressArraysMut {
                xx: &mut s.stress_xx_1,
                yy: &mut s.stress_yy_1,
                xy: &mut s.stress_xy_1,
                eps_p: &mut s.eps_p_1,
                hardening: &mut s.hardening_1,
                damage: &mut s.damage_1,
            }),
        ),
        None => (None, None),
    };
    let inp = CellStageInput {
        dt,
        x_0: &node.x_0,
        y_0: &node.y_0,
        u_0: &node.u_0,
        v_0: &node.v_0,
        x_1: &node.x_1,
        y_1: &node.y_1,
        u_1: &node.u_1,
        v_1: &node.v_1,
        corner: &s.corner,
        mass: &cell.mass,
        volume_0: &cell.volume_0,
        volume_defect: &cell.volume_defect,
        energy_0: &cell.energy_0,
        viscosity: &s.viscosity,
        cfl,
        stress_0,
    };
    let out = CellStageOutput {
        volume_1: &mut cell.volume_1,
        density_1: &mut cell.density_1,
        energy_1: &mut cell.energy_1,
        pressure_1: &mut cell.pressure_1,
        sound_speed_1: &mut cell.sound_speed_1,
        stress_1,
        scratch: CellScratch::default(),
    };
    (inp, out)
}

/// Local buffers of the chunked cell kernels ([`CellStageOutput::scratch`]).
#[derive(Clone)]
pub struct CellScratch {
    cells: CellChunk,
    solid: SolidChunk,
}

impl Default for CellScratch {
    fn default() -> Self {
        Self {
            cells: CellChunk {
                volume: [0.0; CHUNK],
                quad: [0.0; CHUNK],
                density: [0.0; CHUNK],
                energy: [0.0; CHUNK],
                pressure: [0.0; CHUNK],
                sound_speed: [0.0; CHUNK],
                dt: [0.0; CHUNK],
                area: [0.0; CHUNK],
                median2: [0.0; CHUNK],
            },
            solid: SolidChunk {
                trial_xx: [0.0; CHUNK],
                trial_yy: [0.0; CHUNK],
                trial_xy: [0.0; CHUNK],
                equivalent: [0.0; CHUNK],
            },
        }
    }
}

/// The first bad cell a stage met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CellFault {
    /// Zero or negative volume (the mesh tangled).
    Volume(f64),
    /// A non-finite field value.
    NonFinite(&'static str, f64),
    /// The EOS left its range at this density.
    EosRange(f64),
}

/// A fault and the local cell where it happened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    /// Local cell i.
    pub i: isize,
    /// Local cell j.
    pub j: isize,
    /// What went wrong.
    pub kind: CellFault,
}

/// Run the cell stage over one material run. `RZ` selects axisymmetric volumes;
/// `CORRECTOR` also computes the sound speed and the stable step of every cell
/// (timestep.rs) for the next cycle (the predictor's would be unused).
/// Returns the first fault met (the remaining cells are still updated, so the
/// caller can report, then discard the stage) and the run's stable step.
/// Does not allocate.
///
/// The cells go in chunks. A first loop over a chunk computes, branch-free,
/// everything but the return to the yield surface — volume, density, the
/// compatible energy, the EOS state, sound speed and stable step, and for a
/// material with strength the strain rate (eq. 5) and the elastic trial
/// deviator (eq. 7) — into local buffers (which cannot alias the inputs, so
/// the loop needs no run-time overlap checks and compiles to vector code).
/// A second loop, per cell, returns the trial deviators to the yield surface
/// (eq. 8, an iteration for hardening laws), accumulates damage and applies
/// failure (eq. 9–11), writing the cells' stress, εp, damage and pressure.
/// Then the other buffers are copied out; the stable step and the first
/// fault are found afterwards from the buffers, in cell order, so the same
/// cell is reported.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub fn update_cells<E: Eos, S: FlowStress, const RZ: bool, const CORRECTOR: bool>(
    ext: Extent,
    run: MaterialRun,
    eos: &E,
    law: &S,
    thermal: Option<Thermal>,
    failure: Option<&JcFailure>,
    inp: &CellStageInput<'_>,
    out: &mut CellStageOutput<'_>,
) -> (Option<Fault>, DtLimit) {
    let dt = inp.dt;
    let mut limit = DtLimit::NONE;
    let g43 = 4.0 / 3.0 * law.shear_modulus();
    let g2dt = 2.0 * law.shear_modulus() * dt;
    let mut fault = None;
    let j = run.j;
    let n = (run.i1 - run.i0 + 1) as usize;
    let (sa, sb) = (ext.node(run.i0, j), ext.node(run.i0, j + 1));
    let c0 = ext.cell(run.i0, j);
    let defect = !inp.volume_defect.is_empty();
    // The stress arrays, when the material carries stress (a material
    // without stress reads and writes none).
    let stress_0 = if S::HAS_STRESS {
        inp.stress_0.as_ref()
    } else {
        None
    };
    for k0 in (0..n).step_by(CHUNK) {
        let len = CHUNK.min(n - k0);
        // The chunk buffers live in `out` (set up once per band: zeroing
        // them per run cost as much as a tenth of the stage on short rows).
        let b = &mut out.scratch.cells;
        let sb_ = &mut out.scratch.solid;
        let (sa, sb) = (sa + k0, sb + k0);
        let rows = |v| Quads::new(v, sa, sb, len);
        let (x0r, y0r, x1r, y1r) = (rows(inp.x_0), rows(inp.y_0), rows(inp.x_1), rows(inp.y_1));
        let (u0r, v0r, u1r, v1r) = (rows(inp.u_0), rows(inp.v_0), rows(inp.u_1), rows(inp.v_1));
        let cells = c0 + k0..c0 + k0 + len;
        // Every row the loop reads is exactly `len` long (see `cut`), the
        // corner-force rows each a slice of its own (read through an array,
        // they keep a bounds check in the loop).
        let [f0, f1, f2, f3, f4, f5, f6, f7] = inp.corner.rows(cells.clone()).map(|c| &c[..len]);
        let at = cells.start;
        let mass = cut(inp.mass, at, len);
        let volume_0 = cut(inp.volume_0, at, len);
        let energy_0 = cut(inp.energy_0, at, len);
        let viscosity = cut(inp.viscosity, at, len);
        let volume_defect = if defect {
            cut(inp.volume_defect, at, len)
        } else {
            &ZERO[..len]
        };
        let (s0xx, s0yy, s0xy) = match stress_0 {
            Some(s0) => (
                cut(s0.xx, at, len),
                cut(s0.yy, at, len),
                cut(s0.xy, at, len),
            ),
            None => (&ZERO[..len], &ZERO[..len], &ZERO[..len]),
        };
        let (bv, bq, br, be) = (
            &mut b.volume[..len],
            &mut b.quad[..len],
            &mut b.density[..len],
            &mut b.energy[..len],
        );
        let (bp, bc, bd, ba, bm) = (
            &mut b.pressure[..len],
            &mut b.sound_speed[..len],
            &mut b.dt[..len],
            &mut b.area[..len],
            &mut b.median2[..len],
        );
        let (txx, tyy, txy, teq) = (
            &mut sb_.trial_xx[..len],
            &mut sb_.trial_yy[..len],
            &mut sb_.trial_xy[..len],
            &mut sb_.equivalent[..len],
        );
        let mut bad = false;
        for k in 0..len {
            let x1 = x1r.quad(k);
            let y1 = y1r.quad(k);
            let (u0, u1, v0, v1) = (u0r.quad(k), u1r.quad(k), v0r.quad(k), v1r.quad(k));
            let ub = [0, 1, 2, 3].map(|p| 0.5 * (u0[p] + u1[p]));
            let vb = [0, 1, 2, 3].map(|p| 0.5 * (v0[p] + v1[p]));
            let v_quad = quad_volume::<RZ>(&x1, &y1);
            let defect = volume_defect[k];
            let v_new = v_quad + defect;
            // Compatible energy: m Δe = −Δt Σ_p F_p · ū_p.
            let work = f0[k] * ub[0]
                + f1[k] * vb[0]
                + f2[k] * ub[1]
                + f3[k] * vb[1]
                + f4[k] * ub[2]
                + f5[k] * vb[2]
                + f6[k] * ub[3]
                + f7[k] * vb[3];
            let m = mass[k];
            let inv_m = 1.0 / m;
            let e1 = energy_0[k] - dt * work * inv_m;
            let rho1 = m / v_new;
            let st = eos.state(rho1, e1);
            bv[k] = v_new;
            bq[k] = v_quad;
            br[k] = rho1;
            be[k] = e1;
            bp[k] = st.pressure;
            if S::HAS_STRESS || CORRECTOR {
                let (x0, y0) = (x0r.quad(k), y0r.quad(k));
                let xh = [0, 1, 2, 3].map(|p| 0.5 * (x0[p] + x1[p]));
                let yh = [0, 1, 2, 3].map(|p| 0.5 * (y0[p] + y1[p]));
                // The volume change feeds the stress and the time step only.
                let (dv, vh) = (v_new - volume_0[k], quad_volume::<RZ>(&xh, &yh) + defect);
                if S::HAS_STRESS {
                    let vol_rate = dv / (dt * vh);
                    let rate: StrainRate = strain_rate(&xh, &yh, &ub, &vb, vol_rate);
                    let old = Deviator {
                        xx: s0xx[k],
                        yy: s0yy[k],
                        xy: s0xy[k],
                    };
                    let trial = trial_deviator(old, &rate, g2dt, dt);
                    txx[k] = trial.xx;
                    tyy[k] = trial.yy;
                    txy[k] = trial.xy;
                    teq[k] = if S::SCALED { rate.equivalent() } else { 0.0 };
                }
                if CORRECTOR {
                    let inv_rho = v_new * inv_m;
                    // The longitudinal sound speed (no shear term for a fluid).
                    let c2 = if S::HAS_STRESS {
                        st.sound_speed2 + g43 * inv_rho
                    } else {
                        st.sound_speed2
                    };
                    // In planar geometry the area is the volume.
                    let area = if RZ { quad_area(&x1, &y1) } else { v_quad };
                    let median2 = quad_median2(&x1, &y1);
                    bc[k] = c2.sqrt();
                    ba[k] = area;
                    bm[k] = median2;
                    bd[k] = stable_step(
                        inp.cfl,
                        area,
                        median2,
                        c2,
                        viscosity[k],
                        inv_rho,
                        dt,
                        dv,
                        vh,
                    );
                }
            }
            bad |= !(v_quad > 0.0 && v_new > 0.0 && finite(e1) && finite(st.pressure));
        }
        let o = &mut *out;
        if let (Some(s0), Some(s1)) = (stress_0, o.stress_1.as_mut()) {
            let b = &o.scratch.cells;
            let t = &o.scratch.solid;
            let pressure_1 = &mut o.pressure_1[cells.clone()];
            for k in 0..len {
                let trial = Deviator {
                    xx: t.trial_xx[k],
                    yy: t.trial_yy[k],
                    xy: t.trial_xy[k],
                };
                pressure_1[k] = return_and_fail(
                    law,
                    thermal,
                    failure,
                    s0,
                    s1,
                    c0 + k0 + k,
                    trial,
                    t.equivalent[k],
                    b.energy[k],
                    b.pressure[k],
                    dt,
                );
            }
        }
        let b = &o.scratch.cells;
        let (bv, bq, br, be) = (
            &b.volume[..len],
            &b.quad[..len],
            &b.density[..len],
            &b.energy[..len],
        );
        let (bp, bc, bd) = (&b.pressure[..len], &b.sound_speed[..len], &b.dt[..len]);
        let (ba, bm) = (&b.area[..len], &b.median2[..len]);
        store(&mut o.volume_1[cells.clone()], &b.volume);
        store(&mut o.density_1[cells.clone()], &b.density);
        store(&mut o.energy_1[cells.clone()], &b.energy);
        if stress_0.is_none() || o.stress_1.is_none() {
            store(&mut o.pressure_1[cells.clone()], &b.pressure);
        }
        if CORRECTOR {
            store(&mut o.sound_speed_1[cells], &b.sound_speed);
            for k in 0..len {
                if bd[k] < limit.dt {
                    // The length of the cell that sets the step, for the report.
                    let length = length_of(ba[k], bm[k]);
                    let cell = (run.i0 + (k0 + k) as isize, j);
                    limit.offer(bd[k], cell, bc[k], viscosity[k], length);
                }
            }
        }
        if bad && fault.is_none() {
            fault = (0..len).find_map(|k| {
                let (v_quad, v_new, e1, p, rho1) = (bq[k], bv[k], be[k], bp[k], br[k]);
                let kind = if !(v_quad > 0.0 && v_new > 0.0) {
                    CellFault::Volume(v_quad)
                } else if !e1.is_finite() {
                    CellFault::NonFinite("specific internal energy", e1)
                } else if !p.is_finite() {
                    if rho1.is_finite() {
                        CellFault::EosRange(rho1)
                    } else {
                        CellFault::NonFinite("density", rho1)
                    }
                } else {
                    return None;
                };
                Some(Fault {
                    i: run.i0 + (k0 + k) as isize,
                    j,
                    kind,
                })
            });
        }
    }
    (fault, limit)
}

/// Paper steps 7–8 and 16–17 of one cell `c` of a material with strength,
/// after the vector pass (which computed the EOS state of steps 9/18): the
/// trial deviator returned to the yield surface
/// (eq. 8) at the cell's temperature (from its new energy `e1`), damage
/// accumulated (eq. 9–10) and failure applied (eq. 11: a failed cell
/// carries no deviator, keeps its εp, and takes the failed-material
/// pressure). Writes the cell's new stress, εp, Y_h and damage; returns its
/// pressure from the EOS pressure `p_eos`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn return_and_fail<S: FlowStress>(
    law: &S,
    thermal: Option<Thermal>,
    failure: Option<&JcFailure>,
    s0: &StressArrays<'_>,
    s1: &mut StressArraysMut<'_>,
    c: usize,
    trial: Deviator,
    equivalent: f64,
    e1: f64,
    p_eos: f64,
    dt: f64,
) -> f64 {
    // Damage is only read and written when the material can fail (without
    // a failure model both time levels stay zero).
    let d0 = if failure.is_some() { s0.damage[c] } else { 0.0 };
    if failure.is_some() && failed(d0) {
        s1.xx[c] = 0.0;
        s1.yy[c] = 0.0;
        s1.xy[c] = 0.0;
        s1.eps_p[c] = s0.eps_p[c];
        s1.hardening[c] = s0.hardening[c];
        s1.damage[c] = d0;
    } else {
        let t_star = thermal.map_or(0.0, |t| t.t_star(e1));
        let upd = return_to_yield(law, trial, s0.eps_p[c], s0.hardening[c], equivalent, t_star);
        let mut s = upd.s;
        let mut d1 = d0;
        if let Some(f) = failure {
            // Paper steps 8 and 17: damage (eq. 9-10), then failure.
            d1 = f.damage(
                d0,
                upd.eps_p - s0.eps_p[c],
                dt,
                p_eos,
                s.von_mises(),
                t_star,
                s0.failure_scale[c],
            );
            if failed(d1) {
                s = Deviator::default();
            }
        }
        s1.xx[c] = s.xx;
        s1.yy[c] = s.yy;
        s1.xy[c] = s.xy;
        s1.eps_p[c] = upd.eps_p;
        s1.hardening[c] = upd.hardening;
        if failure.is_some() {
            s1.damage[c] = d1;
        }
    }
    match failure {
        Some(f) if failed(s1.damage[c]) => f.failed_pressure(p_eos),
        _ => p_eos,
    }
}

/// Cells per chunk of [`update_cells`].
const CHUNK: usize = 64;

/// Zero volume defect (or stress of a material without) for a chunk when
/// none is stored (a static apart from the results: a read that may come
/// from the same buffer as the writes needs run-time overlap checks again).
static ZERO: [f64; CHUNK] = [0.0; CHUNK];

/// Local results of one chunk of [`update_cells`], for every material.
#[derive(Clone)]
struct CellChunk {
    volume: [f64; CHUNK],
    quad: [f64; CHUNK],
    density: [f64; CHUNK],
    energy: [f64; CHUNK],
    pressure: [f64; CHUNK],
    sound_speed: [f64; CHUNK],
    dt: [f64; CHUNK],
    area: [f64; CHUNK],
    median2: [f64; CHUNK],
}

/// Local results of one chunk of [`update_cells`] for a material with
/// strength: the elastic trial deviator and the equivalent strain rate.
#[derive(Clone)]
struct SolidChunk {
    trial_xx: [f64; CHUNK],
    trial_yy: [f64; CHUNK],
    trial_xy: [f64; CHUNK],
    equivalent: [f64; CHUNK],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::{Linear, PowerLaw};
    use crate::mesh::patch::Patch;

    /// One stressed aluminium cell whose nodes turn rigidly by `theta` about the
    /// origin in one step (u⁰ = u¹ = (R − I)x⁰/Δt, so the discrete motion is an
    /// exact rotation). The velocity gradient on the mid-step mesh is then skew,
    /// so Hooke adds nothing, the volume is unchanged, and the Hughes–Winget
    /// spin correction turns the stress by exactly `theta`.
    #[test]
    fn a_rigidly_rotating_stressed_cell_keeps_its_invariants() {
        let mut p = Patch::new(crate::boxes::IBox::new([0, 0], [0, 0]), 2, true);
        let ext = p.ext;
        let s = super::super::Scratch::new(ext, false, true);
        let dt = 0.01;
        let theta: f64 = 0.3;
        let (sn, cs) = theta.sin_cos();
        let xs = [0.2, 1.3, 1.1, 0.1];
        let ys = [0.1, 0.0, 0.9, 1.2];
        for (k, &n) in ext.cell_nodes(0, 0).iter().enumerate() {
            let (x, y) = (xs[k], ys[k]);
            let (xr, yr) = (cs * x - sn * y, sn * x + cs * y);
            p.node.x_0[n] = x;
            p.node.y_0[n] = y;
            p.node.x_1[n] = xr;
            p.node.y_1[n] = yr;
            p.node.u_0[n] = (xr - x) / dt;
            p.node.v_0[n] = (yr - y) / dt;
            p.node.u_1[n] = p.node.u_0[n];
            p.node.v_1[n] = p.node.v_0[n];
        }
        let c = ext.cell(0, 0);
        let v0 = quad_volume::<false>(&xs, &ys);
        p.cell.mass[c] = 2.74 * v0;
        p.cell.volume_0[c] = v0;
        let s0 = Deviator {
            xx: 0.002,
            yy: -0.0005,
            xy: 0.0012,
        };
        let law = PowerLaw {
            g: 0.248,
            a: 0.0046,
            b: 0.008,
            c: 0.1,
        };
        {
            let st = p.cell.strength.as_mut().expect("strength");
            st.stress_xx_0[c] = s0.xx;
            st.stress_yy_0[c] = s0.yy;
            st.stress_xy_0[c] = s0.xy;
            st.eps_p_0[c] = 0.3;
            st.hardening_0[c] = law.hardening(0.3).0;
        }
        assert!(
            s0.von_mises() < law.hardening(0.3).0,
            "the test stress must be elastic"
        );
        let run = MaterialRun {
            j: 0,
            i0: 0,
            i1: 0,
            material: 0,
        };
        let eos = Linear {
            k: 0.76,
            rho0: 2.74,
        };
        let (inp, mut out) = stage_views(&p.node, &mut p.cell, &s, dt, 0.5);
        let (fault, _) =
            update_cells::<_, _, false, true>(ext, run, &eos, &law, None, None, &inp, &mut out);
        assert!(fault.is_none());
        let cell = &p.cell;
        let st = cell.strength.as_ref().expect("strength");
        let s1 = Deviator {
            xx: st.stress_xx_1[c],
            yy: st.stress_yy_1[c],
            xy: st.stress_xy_1[c],
        };
        let want = s0.rotated(theta);
        for (a, b) in [(s1.xx, want.xx), (s1.yy, want.yy), (s1.xy, want.xy)] {
            assert!((a - b).abs() < 1e-15, "{s1:?} vs {want:?}");
        }
        assert!((s1.contract() - s0.contract()).abs() < 1e-17);
        assert!((s1.zz() - s0.zz()).abs() < 1e-16);
        assert_eq!(st.eps_p_1[c], 0.3);
        assert!((cell.volume_1[c] - v0).abs() < 1e-15 * v0);
        assert!(
            cell.pressure_1[c].abs() < 1e-13,
            "no volume change, no pressure"
        );
    }

    /// The chunked stage of a material with strength (vector pass, then
    /// the return, damage and failure per cell) against the cell-by-cell
    /// composition of the same kernels, which is what the stage computed
    /// before it was chunked: a row of 150 cells (three chunks, the last
    /// short) of Johnson–Cook tantalum with damage, whose cells are elastic,
    /// plastic, already failed, or failing in this step. Every output must
    /// agree to the last bit.
    #[test]
    fn the_chunked_solid_stage_equals_the_cell_by_cell_composition() {
        use crate::material::failure::FailedMode;
        use crate::material::{JohnsonCook, MieGruneisen, strength::update_stress};
        // Both failed modes: void (no pressure, so a wrongly taken failure
        // shows in any cell) and no tension (the EOS pressure when
        // compressive, so the pressure it is given shows).
        for mode in [FailedMode::Void, FailedMode::NoTension] {
            let n = 150usize;
            let mut p = Patch::new(crate::boxes::IBox::new([0, 0], [n as i64 - 1, 0]), 2, true);
            let ext = p.ext;
            let mut s = super::super::Scratch::new(ext, false, true);
            let dt = 2e-3;
            let law = JohnsonCook {
                g: 0.69,
                a: 0.00185,
                b: 0.00675,
                n: 0.3,
                c: 0.047,
                m: 0.425,
                eps_dot0: 1e-6,
            };
            let eos = MieGruneisen {
                rho0: 16.65,
                c0: 0.341,
                s: 1.2,
                gamma0: 1.67,
            };
            let thermal = Thermal {
                cv: 1.5e-6,
                t_room: 294.0,
                t_melt: 3290.0,
            };
            let fail = JcFailure {
                d: [0.24, 1.0, -1.5, 0.01, 0.0],
                eps_dot0: 1e-6,
                mode,
                scatter: None,
            };
            // A wavy shearing and stretching row: strain rates from elastic to
            // well past yield along it.
            for j in 0..=1isize {
                for i in 0..=n as isize {
                    let k = ext.node(i, j);
                    let (fi, fj) = (i as f64, j as f64);
                    let (x, y) = (0.01 * fi + 1e-3 * (0.7 * fi).sin() * fj, 0.01 * fj);
                    let u = 0.02 * (0.11 * fi).sin() * (1.0 + fj) + 0.004 * fj;
                    let v = -0.03 * (0.05 * fi).cos() * fj;
                    p.node.x_0[k] = x;
                    p.node.y_0[k] = y;
                    p.node.u_0[k] = u;
                    p.node.v_0[k] = v;
                    p.node.u_1[k] = 1.01 * u;
                    p.node.v_1[k] = 0.99 * v;
                    p.node.x_1[k] = x + dt * 0.5 * (u + 1.01 * u);
                    p.node.y_1[k] = y + dt * 0.5 * (v + 0.99 * v);
                }
            }
            for i in 0..n as isize {
                let c = ext.cell(i, 0);
                let f = i as f64;
                let nodes = ext.cell_nodes(i, 0);
                let xs = nodes.map(|k| p.node.x_0[k]);
                let ys = nodes.map(|k| p.node.y_0[k]);
                let v0 = quad_volume::<false>(&xs, &ys);
                p.cell.volume_0[c] = v0;
                p.cell.mass[c] = 16.65 * v0 * (1.0 + 0.01 * (0.3 * f).sin());
                p.cell.energy_0[c] = 1e-3 * (1.0 + (0.2 * f).cos());
                s.viscosity[c] = 1e-4 * (0.4 * f).sin().abs();
                s.corner.set(
                    c,
                    std::array::from_fn(|m| 1e-4 * ((m as f64 + 1.0) * 0.37 * f).sin()),
                );
                let st = p.cell.strength.as_mut().expect("strength");
                st.stress_xx_0[c] = 1.5e-3 * (0.13 * f).sin();
                st.stress_yy_0[c] = -1e-3 * (0.17 * f).cos();
                st.stress_xy_0[c] = 8e-4 * (0.19 * f).sin();
                st.eps_p_0[c] = 0.3 * (0.07 * f).sin().abs();
                st.hardening_0[c] = law.hardening(st.eps_p_0[c]).0;
                // Every 11th cell has failed already; every 5th is a hair from
                // failing (so the plastic ones fail in this step); the others
                // carry some damage.
                st.damage_0[c] = if i % 11 == 0 {
                    1.0
                } else if i % 5 == 2 {
                    1.0 - 1e-9
                } else {
                    0.9 * (0.29 * f).sin().abs()
                };
                st.failure_scale[c] = 1.0;
            }
            let run = MaterialRun {
                j: 0,
                i0: 0,
                i1: n as isize - 1,
                material: 0,
            };
            let (inp, mut out) = stage_views(&p.node, &mut p.cell, &s, dt, 0.5);
            let (fault, limit) = update_cells::<_, _, false, true>(
                ext,
                run,
                &eos,
                &law,
                Some(thermal),
                Some(&fail),
                &inp,
                &mut out,
            );
            assert!(fault.is_none(), "{fault:?}");
            let g43 = 4.0 / 3.0 * law.g;
            let (mut plastic, mut elastic, mut newly_failed) = (0, 0, 0);
            let mut failed_in_tension = 0;
            let (mut best, mut best_cell, mut best_length) = (f64::INFINITY, (0, 0), 0.0);
            for i in 0..n as isize {
                let c = ext.cell(i, 0);
                let nodes = ext.cell_nodes(i, 0);
                let q = |v: &[f64]| nodes.map(|k| v[k]);
                let (x0, y0, x1, y1) = (q(inp.x_0), q(inp.y_0), q(inp.x_1), q(inp.y_1));
                let (u0, v0, u1, v1) = (q(inp.u_0), q(inp.v_0), q(inp.u_1), q(inp.v_1));
                let h = |a: [f64; 4], b: [f64; 4]| [0, 1, 2, 3].map(|m| 0.5 * (a[m] + b[m]));
                let (ub, vb, xh, yh) = (h(u0, u1), h(v0, v1), h(x0, x1), h(y0, y1));
                let v_new = quad_volume::<false>(&x1, &y1);
                let (dv, vh) = (v_new - inp.volume_0[c], quad_volume::<false>(&xh, &yh));
                let vol_rate = dv / (dt * vh);
                let f = inp.corner.get(c);
                let work = f[0] * ub[0]
                    + f[1] * vb[0]
                    + f[2] * ub[1]
                    + f[3] * vb[1]
                    + f[4] * ub[2]
                    + f[5] * vb[2]
                    + f[6] * ub[3]
                    + f[7] * vb[3];
                let m = inp.mass[c];
                let inv_m = 1.0 / m;
                let e1 = inp.energy_0[c] - dt * work * inv_m;
                let rho1 = m / v_new;
                let state = eos.state(rho1, e1);
                let s0 = inp.stress_0.as_ref().expect("stress");
                let d0 = s0.damage[c];
                let (s, eps, hard, d) = if failed(d0) {
                    (Deviator::default(), s0.eps_p[c], s0.hardening[c], d0)
                } else {
                    let rate = strain_rate(&xh, &yh, &ub, &vb, vol_rate);
                    let t_star = thermal.t_star(e1);
                    let old = Deviator {
                        xx: s0.xx[c],
                        yy: s0.yy[c],
                        xy: s0.xy[c],
                    };
                    let upd =
                        update_stress(&law, old, s0.eps_p[c], s0.hardening[c], &rate, dt, t_star);
                    let d1 = fail.damage(
                        d0,
                        upd.eps_p - s0.eps_p[c],
                        dt,
                        state.pressure,
                        upd.s.von_mises(),
                        t_star,
                        1.0,
                    );
                    if upd.eps_p > s0.eps_p[c] {
                        plastic += 1;
                    } else {
                        elastic += 1;
                    }
                    if failed(d1) {
                        newly_failed += 1;
                    }
                    let s = if failed(d1) {
                        Deviator::default()
                    } else {
                        upd.s
                    };
                    (s, upd.eps_p, upd.hardening, d1)
                };
                let pressure = if failed(d) {
                    fail.failed_pressure(state.pressure)
                } else {
                    state.pressure
                };
                let inv_rho = v_new * inv_m;
                let c2 = state.sound_speed2 + g43 * inv_rho;
                let cs = c2.sqrt();
                let (area, median2) = (quad_area(&x1, &y1), quad_median2(&x1, &y1));
                let q = inp.viscosity[c];
                let dt_cell = stable_step(0.5, area, median2, c2, q, inv_rho, dt, dv, vh);
                if dt_cell < best {
                    (best, best_cell) = (dt_cell, (i, 0));
                    best_length = length_of(area, median2);
                }
                if failed(d) && state.pressure < 0.0 {
                    failed_in_tension += 1;
                }
                let what = format!("cell {i}");
                assert_eq!(out.volume_1[c].to_bits(), v_new.to_bits(), "{what} volume");
                assert_eq!(out.density_1[c].to_bits(), rho1.to_bits(), "{what} density");
                assert_eq!(out.energy_1[c].to_bits(), e1.to_bits(), "{what} energy");
                assert_eq!(
                    out.pressure_1[c].to_bits(),
                    pressure.to_bits(),
                    "{what} pressure"
                );
                assert_eq!(
                    out.sound_speed_1[c].to_bits(),
                    cs.to_bits(),
                    "{what} sound speed"
                );
                let s1 = out.stress_1.as_ref().expect("stress");
                for (a, b, name) in [
                    (s1.xx[c], s.xx, "s_xx"),
                    (s1.yy[c], s.yy, "s_yy"),
                    (s1.xy[c], s.xy, "s_xy"),
                    (s1.eps_p[c], eps, "eps_p"),
                    (s1.hardening[c], hard, "hardening"),
                    (s1.damage[c], d, "damage"),
                ] {
                    assert_eq!(a.to_bits(), b.to_bits(), "{what} {name}: {a} vs {b}");
                }
            }
            assert_eq!(limit.dt.to_bits(), best.to_bits(), "stable step");
            assert_eq!(limit.cell, best_cell, "the cell that sets the step");
            assert_eq!(limit.length.to_bits(), best_length.to_bits(), "its length");
            // The row exercises every path.
            assert!(
                plastic > 10 && elastic > 10,
                "plastic {plastic}, elastic {elastic}"
            );
            assert!(newly_failed > 3, "{newly_failed} cells failed in the step");
            assert!(failed_in_tension > 0, "no failed cell in tension");
        }
    }

    #[test]
    fn an_inverted_cell_is_a_volume_fault() {
        let mut p = Patch::new(crate::boxes::IBox::new([0, 0], [0, 0]), 2, false);
        let ext = p.ext;
        let s = super::super::Scratch::new(ext, false, true);
        let xs = [0.0, 1.0, 1.0, 0.0];
        let ys = [0.0, 0.0, 1.0, 1.0];
        // The NE node pushed through the cell to beyond its SW corner.
        let x1 = [0.0, 1.0, -0.5, 0.0];
        let y1 = [0.0, 0.0, -0.5, 1.0];
        for (k, &n) in ext.cell_nodes(0, 0).iter().enumerate() {
            p.node.x_0[n] = xs[k];
            p.node.y_0[n] = ys[k];
            p.node.x_1[n] = x1[k];
            p.node.y_1[n] = y1[k];
        }

        let c = ext.cell(0, 0);
        p.cell.mass[c] = 1.0;
        p.cell.volume_0[c] = 1.0;
        let run = MaterialRun {
            j: 0,
            i0: 0,
            i1: 0,
            material: 0,
        };
        let eos = crate::material::IdealGas { gamma: 1.4 };
        let (inp, mut out) = stage_views(&p.node, &mut p.cell, &s, 0.1, 0.5);
        let (fault, _) = update_cells::<_, crate::material::NoStrength, false, true>(
            ext,
            run,
            &eos,
            &crate::material::NoStrength,
            None,
            None,
            &inp,
            &mut out,
        );
        match fault {
            Some(Fault {
                i: 0,
                j: 0,
                kind: CellFault::Volume(v),
            }) => assert!(v < 0.0),
            other => panic!("expected a volume fault, got {other:?}"),
        }
    }
}
