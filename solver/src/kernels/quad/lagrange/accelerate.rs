//! Node update of the predictor–corrector (paper §3 steps 1–3 and 10–12): the
//! nodal force is the sum of the corner forces of the four surrounding cells
//! (the integral over the node's dual cell, Fig. 1a), the velocity advances with
//! the constant nodal mass, and the position with the time-centred velocity.
//!
//! The sum runs in a fixed order (the cells SW, SE, NE, NW of the node), so a
//! node shared by two patches gets bit-identical values in both.

use super::forces::Corners;
use crate::mesh::chunk::store;
use crate::mesh::patch::{Extent, LocalBox, Patch};

/// The assembled force on local node (i, j): the corner forces of the four
/// cells around it, summed in the fixed order SW, SE, NE, NW cell.
#[inline(always)]
pub fn gather(ext: Extent, corner: &Corners, i: isize, j: isize) -> [f64; 2] {
    let ne = ext.cell(i, j); // the cell to the north-east of the node
    let nw = ne - 1;
    let se = ne - ext.cell_stride();
    let sw = se - 1;
    // Corner slots: 0 SW, 1 SE, 2 NE, 3 NW of each cell.
    [
        corner.slot(4)[sw] + corner.slot(6)[se] + corner.slot(0)[ne] + corner.slot(2)[nw],
        corner.slot(5)[sw] + corner.slot(7)[se] + corner.slot(1)[ne] + corner.slot(3)[nw],
    ]
}

/// Velocities and positions at the end of a stage, for the patch nodes of a
/// band of rows:
/// u¹ = u⁰ + Δt F / m̃ with the gathered force F (step 2 with F = F(n); step 11
/// with F = ½(F(n) + F(p))), then x¹ = x⁰ + ½Δt (u⁰ + u¹) (steps 3 and 12).
/// Constrained nodes are corrected afterwards (boundary.rs).
///
/// Runs over the patch node rows `rows` (within `0..=ny`), as slices (the
/// sums as in [`gather`]); they read `corner` of the cell rows on both sides.
/// Does not allocate.
pub fn accelerate(
    ext: Extent,
    dt: f64,
    corner: &Corners,
    mass: &[f64],
    n0: NodeState<'_>,
    n1: NodeStateMut<'_>,
    rows: std::ops::RangeInclusive<isize>,
) {
    debug_assert!(*rows.start() >= 0 && *rows.end() <= ext.ny as isize);
    let h = 0.5 * dt;
    let cs = ext.cell_stride();
    let len = ext.nx + 1;
    let mut buf = [[0.0; CHUNK]; 4];
    for j in rows {
        let (n, c) = (ext.node(0, j), ext.cell(0, j));
        // The slots of the node's corner in each of its four cells.
        let part = |slot: usize, c: usize| &corner.slot(slot)[c..][..len];
        let (sw, se, ne, nw) = (c - cs - 1, c - cs, c, c - 1);
        let fxs = [part(4, sw), part(6, se), part(0, ne), part(2, nw)];
        let fys = [part(5, sw), part(7, se), part(1, ne), part(3, nw)];
        let mass = &mass[n..][..len];
        let (x0, y0, u0, v0) = (
            &n0.x[n..][..len],
            &n0.y[n..][..len],
            &n0.u[n..][..len],
            &n0.v[n..][..len],
        );
        let (x1, y1) = (&mut n1.x[n..][..len], &mut n1.y[n..][..len]);
        let (u1, v1) = (&mut n1.u[n..][..len], &mut n1.v[n..][..len]);
        // In chunks whose results collect in a local buffer (which cannot
        // alias the inputs, so the loop needs no run-time overlap checks and
        // compiles to vector code), then are copied out.
        for k0 in (0..len).step_by(CHUNK) {
            let m = CHUNK.min(len - k0);
            let r = k0..k0 + m;
            let (fx, fy) = (fxs.map(|f| &f[r.clone()]), fys.map(|f| &f[r.clone()]));
            let (x0, y0, u0, v0) = (
                &x0[r.clone()],
                &y0[r.clone()],
                &u0[r.clone()],
                &v0[r.clone()],
            );
            let mass = &mass[r.clone()];
            let [bu, bv, bx, by] = buf.each_mut().map(|b| &mut b[..m]);
            for k in 0..m {
                let fx = fx[0][k] + fx[1][k] + fx[2][k] + fx[3][k];
                let fy = fy[0][k] + fy[1][k] + fy[2][k] + fy[3][k];
                // 1/m̃ each time (not stored: 8 bytes per node): the bits
                // of a stored inverse, for a division per node and stage.
                let w = dt * (1.0 / mass[k]);
                let u = u0[k] + w * fx;
                let v = v0[k] + w * fy;
                bu[k] = u;
                bv[k] = v;
                bx[k] = x0[k] + h * (u0[k] + u);
                by[k] = y0[k] + h * (v0[k] + v);
            }
            let [bu, bv, bx, by] = &buf;
            store(&mut u1[r.clone()], bu);
            store(&mut v1[r.clone()], bv);
            store(&mut x1[r.clone()], bx);
            store(&mut y1[r], by);
        }
    }
}

/// Nodes per chunk of [`accelerate`]'s row loop.
const CHUNK: usize = 64;

/// Node positions and velocities at one time level.
#[derive(Clone, Copy)]
pub struct NodeState<'a> {
    /// x.
    pub x: &'a [f64],
    /// y.
    pub y: &'a [f64],
    /// u.
    pub u: &'a [f64],
    /// v.
    pub v: &'a [f64],
}

/// Node positions and velocities being written.
pub struct NodeStateMut<'a> {
    /// x.
    pub x: &'a mut [f64],
    /// y.
    pub y: &'a mut [f64],
    /// u.
    pub u: &'a mut [f64],
    /// v.
    pub v: &'a mut [f64],
}

/// Nodal mass m̃ = Σ m_z / 4 over the active cells around each patch node:
/// the cells of the box `active` that `acts` marks (every cell
/// of the box when `acts` does not cover the patch). Sums in the order SW,
/// SE, NE, NW cell, over node rows as slices.
pub fn nodal_mass(
    ext: Extent,
    active: LocalBox,
    acts: &[bool],
    cell_mass: &[f64],
    mass: &mut [f64],
) {
    // Without per-cell marks every cell of the box acts (no allocation).
    if acts.len() >= ext.cell_len() {
        nodal_mass_rows::<true>(ext, active, acts, cell_mass, mass);
    } else {
        nodal_mass_rows::<false>(ext, active, acts, cell_mass, mass);
    }
}

/// [`nodal_mass`] with or without the per-cell marks chosen at compile time
/// (the loop then reads no marks it does not need and compiles to vector
/// code).
fn nodal_mass_rows<const MARKED: bool>(
    ext: Extent,
    active: LocalBox,
    acts: &[bool],
    cell_mass: &[f64],
    mass: &mut [f64],
) {
    let cs = ext.cell_stride();
    let len = ext.nx + 1;
    for j in 0..=ext.ny as isize {
        let (n, c) = (ext.node(0, j), ext.cell(0, j));
        // The four cells around node (k, j), their rows and columns − k.
        let cells = [c - cs - 1, c - cs, c, c - 1];
        let rows = [j - 1, j - 1, j, j].map(|r| active.j0 <= r && r <= active.j1);
        let cols = [-1, 0, 0, -1];
        let mass = &mut mass[n..][..len];
        mass.fill(0.0);
        // One pass per cell of the four, in order: each node's sum takes
        // its terms in the same order as one node at a time (a cell that
        // does not act adds +0, which leaves a sum that starts at +0 as it
        // is), and each pass is a plain vector loop over the nodes whose
        // cell column lies in the active box.
        for q in 0..4 {
            if !rows[q] {
                continue;
            }
            let lo = (active.i0 - cols[q]).max(0) as usize;
            let hi = (active.i1 - cols[q] + 1).clamp(0, len as isize) as usize;
            if lo >= hi {
                continue;
            }
            let m_of = &cell_mass[cells[q] + lo..][..hi - lo];
            let sum = &mut mass[lo..hi];
            if MARKED {
                let on = &acts[cells[q] + lo..][..hi - lo];
                for k in 0..hi - lo {
                    sum[k] += if on[k] { 0.25 * m_of[k] } else { 0.0 };
                }
            } else {
                for k in 0..hi - lo {
                    sum[k] += 0.25 * m_of[k];
                }
            }
        }
    }
}
/// Nodal masses as the quarter sums of the masses
/// of the active cells (eq. 2's lumped mass; ghost cells across a
/// coarse–fine interface or a physical face do not count).
pub fn update_nodal_mass(p: &mut Patch) {
    let (ext, act) = (p.ext, p.active);
    // Every cell of the active box acts unless some are listed inactive:
    // then the marks need not be read.
    let marks: &[bool] = if p.inactive.is_empty() { &[] } else { &p.acts };
    nodal_mass(ext, act, marks, &p.cell.mass, &mut p.node.mass);
}
