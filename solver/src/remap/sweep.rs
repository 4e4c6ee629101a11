//! One directional sweep of the split remap (paper eq. 14; DESIGN §3.3):
//! through the faces of one direction, the transport volumes carry mass,
//! internal energy (by mass), deviatoric stress, εp and damage (by volume)
//! between cells, and the dual mass fluxes carry momentum and kinetic energy
//! between nodes. Face values are upwind with a limited slope (MUSCL,
//! Colella's formulation with van Leer's monotonized central limiter).
//!
//! The kernels run over rows of faces, cells or nodes as whole slices and
//! choose the upwind side by selecting between both candidates instead of
//! indexing by it, so a row compiles to vector code; the arithmetic of each
//! value is the same as one face at a time.

use super::ale::PatchAle;
use crate::lagrange::cells::{CellFault, Fault};
use crate::mesh::patch::{CellFields, Extent, NodeFields, Patch};

/// van Leer's monotonized central slope of the one-sided differences a and
/// b: the central difference, limited to twice either one-sided difference,
/// zero at an extremum (no division).
#[inline(always)]
pub fn monotonized_central(a: f64, b: f64) -> f64 {
    // Only used when a b > 0, where nothing is NaN: the plain minimum.
    let m = lesser(lesser((0.5 * (a + b)).abs(), 2.0 * a.abs()), 2.0 * b.abs());
    if a * b > 0.0 { m.copysign(a) } else { 0.0 }
}

/// The lesser of x and y, y when they compare equal or either is NaN (one
/// instruction; `f64::min` adds the NaN handling).
#[inline(always)]
fn lesser(x: f64, y: f64) -> f64 {
    if x < y { x } else { y }
}

/// A field seen from a row of faces (or dual faces) `len` long: the values
/// two and one strides below the face's high side, at it and one above
/// (the stencil of the limited face value from either side).
#[derive(Clone, Copy)]
struct Shifted<'a> {
    m2: &'a [f64],
    m1: &'a [f64],
    c: &'a [f64],
    p1: &'a [f64],
}

impl<'a> Shifted<'a> {
    /// The views of `q` for the faces whose high sides are `start..start + len`.
    #[inline(always)]
    fn new(q: &'a [f64], start: usize, len: usize, s: usize) -> Self {
        Self {
            m2: &q[start - 2 * s..][..len],
            m1: &q[start - s..][..len],
            c: &q[start..][..len],
            p1: &q[start + s..][..len],
        }
    }

    /// The face value of face `k`: from the high side (`hi`) or the low one,
    /// the donor's value plus `half` its limited slope (`half` is ∓½ of the
    /// unswept fraction of the donor, see [`upwind`]).
    #[inline(always)]
    fn face(&self, k: usize, hi: bool, half: f64) -> f64 {
        let (a, b, c, d) = (self.m2[k], self.m1[k], self.c[k], self.p1[k]);
        let from_hi = c + half * monotonized_central(c - b, d - c);
        let from_lo = b + half * monotonized_central(b - a, c - b);
        if hi { from_hi } else { from_lo }
    }
}

/// The upwind side of a face for a flux (positive: the low side gains, so
/// the donor is the high side) and the factor of the donor's slope at the
/// middle of the swept region, from the donor's `basis` (what the flux is a
/// fraction of: volume, mass or nodal mass) on the high and low sides.
#[inline(always)]
fn upwind(flux: f64, basis_hi: f64, basis_lo: f64) -> (bool, f64) {
    let hi = flux > 0.0;
    let b = if hi { basis_hi } else { basis_lo };
    // As `min(1)`, NaN included: a NaN ratio gives 1.
    let ratio = lesser(flux.abs() / b, 1.0);
    let frac = if b > 0.0 { ratio } else { 1.0 };
    let sign = if hi { -0.5 } else { 0.5 };
    (hi, sign * (1.0 - frac))
}

/// Index ranges of a sweep along `d`, as rows: `rows(lo, hi, t_lo, t_hi)`
/// is the rows (outer) and the run of each row (inner, contiguous) of the
/// patch's range widened by (lo, hi) along the sweep and (t_lo, t_hi) across.
#[derive(Clone, Copy)]
struct Ranges {
    d: usize,
    nx: isize,
    ny: isize,
}

impl Ranges {
    /// (first, last) index along i and along j.
    fn rows(&self, lo: isize, hi: isize, t_lo: isize, t_hi: isize) -> ([isize; 2], [isize; 2]) {
        if self.d == 0 {
            ([lo, self.nx + hi], [t_lo, self.ny + t_hi])
        } else {
            ([t_lo, self.nx + t_hi], [lo, self.ny + hi])
        }
    }
}

/// One directional sweep (`d` = 0: through the i-faces, 1: the j-faces) of
/// the cells and nodes of a patch whose three ghost layers are current.
/// Returns the first cell (in row order) that would lose all its volume or
/// mass; the patch is then left part-way.
pub(super) fn sweep(p: &mut Patch, d: usize) -> Option<Fault> {
    let ext = p.ext;
    let r = Ranges {
        d,
        nx: ext.nx as isize,
        ny: ext.ny as isize,
    };
    let (a, cell, node) = (&mut p.ale, &mut p.cell, &mut p.node);
    // Mass on the faces the nodes need, the rest on the same faces.
    face_fluxes(ext, r, a, cell);
    nodal_masses(ext, a, cell);
    dual_fluxes(ext, r, a, node);
    let fault = update_cells(ext, d, a, cell);
    update_nodes(ext, d, a, node);
    fault
}

/// Mass, energy and history fluxes through the faces of direction `d` of
/// cells (−1 ..= n+1 along, −1 ..= n across): zero where no volume moves.
#[inline(never)]
fn face_fluxes(ext: Extent, r: Ranges, a: &mut PatchAle, cell: &mut CellFields) {
    let ca = if r.d == 0 { 1 } else { ext.cell_stride() };
    let ([i0, i1], [j0, j1]) = r.rows(-1, 1, -1, 0);
    let len = (i1 - i0 + 1) as usize;
    for j in j0..=j1 {
        let s = ext.cell(i0, j);
        let vol = &a.vol[r.d][s..][..len];
        let volume = Shifted::new(&cell.volume_0, s, len, ca);
        let density = Shifted::new(&cell.density_0, s, len, ca);
        let mass = Shifted::new(&cell.mass, s, len, ca);
        let energy = Shifted::new(&cell.energy_0, s, len, ca);
        let fm = &mut a.mass[s..][..len];
        let fe = &mut a.energy[s..][..len];
        for k in 0..len {
            let f = vol[k];
            let (hi, half) = upwind(f, volume.c[k], volume.m1[k]);
            let m = f * density.face(k, hi, half);
            let (hi_m, half_m) = upwind(m, mass.c[k], mass.m1[k]);
            let e = m * energy.face(k, hi_m, half_m);
            let moved = f != 0.0;
            fm[k] = if moved { m } else { 0.0 };
            fe[k] = if moved { e } else { 0.0 };
        }
        let Some(st) = cell.strength.as_ref() else {
            continue;
        };
        let fields = [
            &st.stress_xx_0,
            &st.stress_yy_0,
            &st.stress_xy_0,
            &st.eps_p_0,
            &st.damage_0,
        ];
        for (q, out) in fields.into_iter().zip(a.hist.iter_mut()) {
            let q = Shifted::new(q, s, len, ca);
            let out = &mut out[s..][..len];
            for k in 0..len {
                let f = vol[k];
                let (hi, half) = upwind(f, volume.c[k], volume.m1[k]);
                let h = f * q.face(k, hi, half);
                out[k] = if f != 0.0 { h } else { 0.0 };
            }
        }
    }
}

/// Nodal masses at the start of the sweep: quarter sums over the cells that
/// exchange material (every node but the outermost ghost ring).
#[inline(never)]
fn nodal_masses(ext: Extent, a: &mut PatchAle, cell: &CellFields) {
    let g = ext.ng as isize;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let cs = ext.cell_stride();
    let len = (nx + 2 * g - 1) as usize;
    for j in 1 - g..ny + g {
        let (n0, c0) = (ext.node(1 - g, j), ext.cell(1 - g, j));
        let nm = &mut a.nm[n0..][..len];
        nm.fill(0.0);
        // One pass per cell of the four, in order: the same sums as one
        // node at a time (a cell without flux adds +0, which leaves a sum
        // that starts at +0 as it is), as plain vector loops.
        for c in [c0 - cs - 1, c0 - cs, c0, c0 - 1] {
            let (mass, fluxed) = (&cell.mass[c..][..len], &a.fluxed[c..][..len]);
            for k in 0..len {
                nm[k] += if fluxed[k] { 0.25 * mass[k] } else { 0.0 };
            }
        }
    }
}

/// Dual mass fluxes between node (a, t) and (a+1, t) along the sweep (the
/// mean of the four cell-face mass fluxes around the dual face), and the
/// momentum and kinetic energy they carry, on nodes −1 ..= n along and the
/// patch's nodes across.
#[inline(never)]
fn dual_fluxes(ext: Extent, r: Ranges, a: &mut PatchAle, node: &NodeFields) {
    let cs = ext.cell_stride();
    let (ca, ct) = if r.d == 0 { (1, cs) } else { (cs, 1) };
    let na = if r.d == 0 { 1 } else { ext.node_stride() };
    let ([i0, i1], [j0, j1]) = r.rows(-1, 0, 0, 0);
    let len = (i1 - i0 + 1) as usize;
    for j in j0..=j1 {
        let (n0, c0) = (ext.node(i0, j), ext.cell(i0, j));
        let fm = [c0 - ct, c0, c0 + ca - ct, c0 + ca].map(|c| &a.mass[c..][..len]);
        let nm = Shifted::new(&a.nm, n0 + na, len, na);
        let (u, v) = (
            Shifted::new(&node.u_0, n0 + na, len, na),
            Shifted::new(&node.v_0, n0 + na, len, na),
        );
        let dual = &mut a.dual[n0..][..len];
        let [mu, mv, mk] = &mut a.mom;
        let (mu, mv, mk) = (
            &mut mu[n0..][..len],
            &mut mv[n0..][..len],
            &mut mk[n0..][..len],
        );
        for k in 0..len {
            let g = 0.25 * (fm[0][k] + fm[1][k] + fm[2][k] + fm[3][k]);
            dual[k] = g;
            let (hi, half) = upwind(g, nm.c[k], nm.m1[k]);
            let (uf, vf) = (u.face(k, hi, half), v.face(k, hi, half));
            let moved = g != 0.0;
            mu[k] = if moved { g * uf } else { 0.0 };
            mv[k] = if moved { g * vf } else { 0.0 };
            mk[k] = if moved {
                g * 0.5 * (uf * uf + vf * vf)
            } else {
                0.0
            };
        }
    }
}

/// The cell half of a sweep: each cell of the patch takes the face fluxes
/// of the sweep (volume, mass, energy, stress, εp, damage). Returns the
/// first cell in row order that would be left without volume or mass.
#[inline(never)]
fn update_cells(ext: Extent, d: usize, a: &PatchAle, cell: &mut CellFields) -> Option<Fault> {
    let ny = ext.ny as isize;
    let ca = if d == 0 { 1 } else { ext.cell_stride() };
    let len = ext.nx;
    let mut fault = None;
    for j in 0..ny {
        let s = ext.cell(0, j);
        let vol = [&a.vol[d][s..][..len], &a.vol[d][s + ca..][..len]];
        let volume = &mut cell.volume_0[s..][..len];
        // History by volume first, while the volumes are those before.
        if let Some(st) = cell.strength.as_mut() {
            let fields = [
                (&mut st.stress_xx_0, false),
                (&mut st.stress_yy_0, false),
                (&mut st.stress_xy_0, false),
                (&mut st.eps_p_0, true),
                (&mut st.damage_0, true),
            ];
            for ((q, clamp), h) in fields.into_iter().zip(&a.hist) {
                let q = &mut q[s..][..len];
                let (h0, h1) = (&h[s..][..len], &h[s + ca..][..len]);
                for k in 0..len {
                    let v0 = volume[k];
                    let inv_v = 1.0 / (v0 + vol[1][k] - vol[0][k]);
                    let x = (v0 * q[k] + h1[k] - h0[k]) * inv_v;
                    q[k] = if clamp { x.max(0.0) } else { x };
                }
            }
        }
        let fm = [&a.mass[s..][..len], &a.mass[s + ca..][..len]];
        let fe = [&a.energy[s..][..len], &a.energy[s + ca..][..len]];
        let mass = &mut cell.mass[s..][..len];
        let density = &mut cell.density_0[s..][..len];
        let energy = &mut cell.energy_0[s..][..len];
        let mut bad = false;
        for k in 0..len {
            let (v0, m0) = (volume[k], mass[k]);
            let v1 = v0 + vol[1][k] - vol[0][k];
            let m1 = m0 + fm[1][k] - fm[0][k];
            bad |= !(v1 > 0.0 && m1 > 0.0 && v1.is_finite() && m1.is_finite());
            let e1 = (m0 * energy[k] + fe[1][k] - fe[0][k]) / m1;
            let inv_v = 1.0 / v1;
            volume[k] = v1;
            mass[k] = m1;
            density[k] = m1 * inv_v;
            energy[k] = e1;
        }
        if bad && fault.is_none() {
            // The first cell of the row that failed (the row is discarded).
            fault = (0..len).find_map(|k| {
                let (v1, m1) = (volume[k], mass[k]);
                let ok = v1 > 0.0 && m1 > 0.0 && v1.is_finite() && m1.is_finite();
                let kind = if v1 > 0.0 {
                    CellFault::NonFinite("mass", m1)
                } else {
                    CellFault::Volume(v1)
                };
                (!ok).then_some(Fault {
                    i: k as isize,
                    j,
                    kind,
                })
            });
        }
    }
    fault
}

/// The node half of a sweep: each node of the patch takes the dual mass and
/// momentum fluxes, and accounts the kinetic energy the remap dissipates
/// there (½ m u² before, plus the kinetic-energy fluxes, minus ½ m u² after).
#[inline(never)]
fn update_nodes(ext: Extent, d: usize, a: &mut PatchAle, node: &mut NodeFields) {
    let na = if d == 0 { 1 } else { ext.node_stride() };
    let len = ext.nx + 1;
    for j in 0..=ext.ny as isize {
        let n = ext.node(0, j);
        let nm = &a.nm[n..][..len];
        let dual = [&a.dual[n - na..][..len], &a.dual[n..][..len]];
        let [mu, mv, mk] = &a.mom;
        let mu = [&mu[n - na..][..len], &mu[n..][..len]];
        let mv = [&mv[n - na..][..len], &mv[n..][..len]];
        let mk = [&mk[n - na..][..len], &mk[n..][..len]];
        let dissipated = &mut a.dissipated[n..][..len];
        let u = &mut node.u_0[n..][..len];
        let v = &mut node.v_0[n..][..len];
        for k in 0..len {
            let m0 = nm[k];
            let m1 = m0 + dual[1][k] - dual[0][k];
            let (u0, v0) = (u[k], v[k]);
            let inv = 1.0 / m1;
            let u1 = (m0 * u0 + mu[1][k] - mu[0][k]) * inv;
            let v1 = (m0 * v0 + mv[1][k] - mv[0][k]) * inv;
            let lost = 0.5 * m0 * (u0 * u0 + v0 * v0) + mk[1][k]
                - mk[0][k]
                - 0.5 * m1 * (u1 * u1 + v1 * v1);
            // A node without mass (beyond the material) keeps its velocity.
            let keep = !(m1 <= 0.0);
            dissipated[k] += if keep { lost } else { 0.0 };
            u[k] = if keep { u1 } else { u0 };
            v[k] = if keep { v1 } else { v0 };
        }
    }
}
