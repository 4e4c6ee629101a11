//! One directional sweep of the split remap (paper eq. 14):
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

use super::state::{PatchAle, SlopeRows, SweepFluxes};
use crate::kernels::quad::lagrange::cells::{CellFault, Fault};
use crate::mesh::chunk::finite;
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

/// A field seen from a row of faces (or dual faces) `len` long: its values
/// on the low and high sides of each face.
#[derive(Clone, Copy)]
struct Sides<'a> {
    lo: &'a [f64],
    hi: &'a [f64],
}

impl<'a> Sides<'a> {
    /// The views of `q` for the faces whose high sides are `start..start + len`
    /// and low sides `s` below.
    #[inline(always)]
    fn new(q: &'a [f64], start: usize, len: usize, s: usize) -> Self {
        Self {
            lo: &q[start - s..][..len],
            hi: &q[start..][..len],
        }
    }

    /// The same views cut to `len` (so a row loop has no bounds checks).
    #[inline(always)]
    fn cut(self, len: usize) -> Self {
        Self {
            lo: &self.lo[..len],
            hi: &self.hi[..len],
        }
    }

    /// The face value of face `k` with the limited slopes `slope` of the
    /// two sides: from the high side (`hi`) or the low one, the donor's value
    /// plus `half` its slope (`half` is ∓½ of the unswept fraction of the
    /// donor, see [`upwind`]).
    #[inline(always)]
    fn face(&self, slope: &Sides<'_>, k: usize, hi: bool, half: f64) -> f64 {
        let from_hi = self.hi[k] + half * slope.hi[k];
        let from_lo = self.lo[k] + half * slope.lo[k];
        // A select, not a branch (a branch keeps the row loop scalar).
        std::hint::select_unpredictable(hi, from_hi, from_lo)
    }
}

impl SlopeRows {
    /// The slopes of `q` on the sides of the faces whose high sides are
    /// `start..start + len`, low sides `s` below. Along a row (`s` = 1) both
    /// sides come from one pass over `len + 1` cells; across rows the high
    /// side of the previous row of faces, when it was the one just below
    /// (`follows`), is this row's low side.
    #[inline(always)]
    fn update(
        &mut self,
        q: &[f64],
        start: usize,
        len: usize,
        s: usize,
        follows: bool,
    ) -> Sides<'_> {
        if s == 1 {
            slopes(q, start - 1, 1, &mut self.hi[..len + 1]);
            return Sides {
                lo: &self.hi[..len],
                hi: &self.hi[1..len + 1],
            };
        }
        if follows {
            std::mem::swap(&mut self.lo, &mut self.hi);
        } else {
            slopes(q, start - s, s, &mut self.lo[..len]);
        }
        slopes(q, start, s, &mut self.hi[..len]);
        Sides {
            lo: &self.lo[..len],
            hi: &self.hi[..len],
        }
    }
}

/// van Leer's monotonized central slope of `q` at `first + k` along stride
/// `s`, for each k of `out`.
#[inline(never)]
fn slopes(q: &[f64], first: usize, s: usize, out: &mut [f64]) {
    let len = out.len();
    let (m, c, p) = (
        &q[first - s..][..len],
        &q[first..][..len],
        &q[first + s..][..len],
    );
    for k in 0..len {
        out[k] = monotonized_central(c[k] - m[k], p[k] - c[k]);
    }
}

/// The upwind side of a face for a flux (positive: the low side gains, so
/// the donor is the high side) and the factor of the donor's slope at the
/// middle of the swept region, from the donor's `basis` (what the flux is a
/// fraction of: volume, mass or nodal mass) on the high and low sides.
#[inline(always)]
pub fn upwind(flux: f64, basis_hi: f64, basis_lo: f64) -> (bool, f64) {
    let hi = flux > 0.0;
    let b = std::hint::select_unpredictable(hi, basis_hi, basis_lo);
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
/// The remap's first sweep (`first`) writes the swept state into the arrays
/// of the other time level (see [`swap_levels`]) and then swaps the levels,
/// so that the state before the remap is kept, untouched, until the remap
/// commits; later sweeps update in place. Returns the first cell (in row
/// order) that would lose all its volume or mass; the patch is then left
/// part-way.
pub fn sweep(p: &mut Patch, a: &mut PatchAle, d: usize, first: bool) -> Option<Fault> {
    // The fluxes and nodal masses live only through one sweep of one
    // patch: the worker thread's are lent for it (every entry a sweep reads
    // it writes first; see `SweepFluxes`).
    thread_local! {
        static LENT: std::cell::RefCell<SweepFluxes> = std::cell::RefCell::default();
    }
    LENT.with_borrow_mut(|lent| {
        std::mem::swap(&mut a.flux, lent);
        a.flux
            .fit(p.ext, p.cell.strength.as_ref().map_or(0, histories));
        let fault = sweep_patch(p, a, d, first);
        if !a.register.faces.is_empty() {
            a.register.add(&a.flux, d);
        }
        std::mem::swap(&mut a.flux, lent);
        fault
    })
}

/// How many history fields a sweep advects: s_xx, s_yy, s_xy, εp, and
/// damage where a material can fail (else it is not carried).
fn histories(st: &crate::mesh::patch::StrengthFields) -> usize {
    if st.has_damage() { 5 } else { 4 }
}

/// [`sweep`] with the patch's flux buffers in place.
fn sweep_patch(p: &mut Patch, a: &mut PatchAle, d: usize, first: bool) -> Option<Fault> {
    let ext = p.ext;
    let r = Ranges {
        d,
        nx: ext.nx as isize,
        ny: ext.ny as isize,
    };
    let (cell, node) = (&mut p.cell, &mut p.node);
    // Mass on the faces the nodes need, the rest on the same faces.
    face_fluxes(ext, r, a, cell);
    nodal_masses(ext, a, cell);
    dual_fluxes(ext, r, a, node);
    if first {
        // What the sweep does not write (the ghosts) is the state's own.
        for_each_level_pair(p, a, |ext, node, now, other| {
            let (first, stride, nx, ny) = if node {
                (ext.node(0, 0), ext.node_stride(), ext.nx + 1, ext.ny + 1)
            } else {
                (ext.cell(0, 0), ext.cell_stride(), ext.nx, ext.ny)
            };
            copy_ring(first, stride, nx, ny, now, other);
        });
    }
    let (cell, node) = (&mut p.cell, &mut p.node);
    let fault = update_cells(ext, d, a, cell, first);
    update_nodes(ext, d, a, node, first);
    if first {
        swap_levels(p, a);
    }
    fault
}

/// Apply `f(ext, is_node, now, other)` to each field of the state a remap
/// replaces and the array of the other time level it pairs with: cell
/// volume, density, specific energy, pressure and sound speed with their
/// `_1` arrays, the cell mass with `PatchAle::spare_mass`, the strength
/// fields (deviator, εp, hardening, damage) with theirs, and the node
/// velocities with `u_1`, `v_1`. Between Lagrange steps the `_1` arrays are
/// scratch.
fn for_each_level_pair(
    p: &mut Patch,
    a: &mut PatchAle,
    mut f: impl FnMut(Extent, bool, &mut Vec<f64>, &mut Vec<f64>),
) {
    let (ext, c, n) = (p.ext, &mut p.cell, &mut p.node);
    f(ext, false, &mut c.mass, &mut a.spare_mass);
    f(ext, false, &mut c.volume_0, &mut c.volume_1);
    f(ext, false, &mut c.density_0, &mut c.density_1);
    f(ext, false, &mut c.energy_0, &mut c.energy_1);
    f(ext, false, &mut c.pressure_0, &mut c.pressure_1);
    f(ext, false, &mut c.sound_speed_0, &mut c.sound_speed_1);
    if let Some(s) = c.strength.as_mut() {
        f(ext, false, &mut s.stress_xx_0, &mut s.stress_xx_1);
        f(ext, false, &mut s.stress_yy_0, &mut s.stress_yy_1);
        f(ext, false, &mut s.stress_xy_0, &mut s.stress_xy_1);
        f(ext, false, &mut s.eps_p_0, &mut s.eps_p_1);
        f(ext, false, &mut s.hardening_0, &mut s.hardening_1);
        if s.has_damage() {
            f(ext, false, &mut s.damage_0, &mut s.damage_1);
        }
    }
    f(ext, true, &mut n.u_0, &mut n.u_1);
    f(ext, true, &mut n.v_0, &mut n.v_1);
}

/// Swap the state a remap replaces with the arrays of the other time level
/// (see [`for_each_level_pair`]): after the remap's first sweep the swept
/// state becomes the current one and the state before the remap is held in
/// the other level, where a failed remap finds it again by swapping back.
/// The pressure, sound speed and hardening of the interior cells are those
/// of the other level until the remap's finish sets them.
pub fn swap_levels(p: &mut Patch, a: &mut PatchAle) {
    for_each_level_pair(p, a, |_, _, now, other| std::mem::swap(now, other));
}

/// Copy what lies outside the interior block of a row-major array (`nx` by
/// `ny` items, rows `stride` apart, the first at `first`) from `src` into
/// `dst`: the ghost ring, in contiguous runs.
pub(super) fn copy_ring(
    first: usize,
    stride: usize,
    nx: usize,
    ny: usize,
    src: &[f64],
    dst: &mut [f64],
) {
    let mut at = 0;
    for j in 0..ny {
        let row = first + j * stride;
        dst[at..row].copy_from_slice(&src[at..row]);
        at = row + nx;
    }
    dst[at..].copy_from_slice(&src[at..]);
}

/// Mass, energy and history fluxes through the faces of direction `d` of
/// cells (−1 ..= n+1 along, −1 ..= n across): zero where no volume moves.
#[inline(never)]
fn face_fluxes(ext: Extent, r: Ranges, a: &mut PatchAle, cell: &mut CellFields) {
    let ca = if r.d == 0 { 1 } else { ext.cell_stride() };
    let ([i0, i1], [j0, j1]) = r.rows(-1, 1, -1, 0);
    let len = (i1 - i0 + 1) as usize;
    let PatchAle {
        vol,
        flux:
            SweepFluxes {
                mass: fm,
                energy: fe,
                hist,
                ..
            },
        slopes,
        ..
    } = a;
    let [s_rho, s_e, s_hist @ ..] = slopes;
    for j in j0..=j1 {
        let s = ext.cell(i0, j);
        let follows = j > j0;
        let vol = &vol[r.d][s..][..len];
        let volume = Sides::new(&cell.volume_0, s, len, ca);
        let density = Sides::new(&cell.density_0, s, len, ca);
        let mass = Sides::new(&cell.mass, s, len, ca);
        let energy = Sides::new(&cell.energy_0, s, len, ca);
        let slope_rho = s_rho.update(&cell.density_0, s, len, ca, follows);
        let slope_e = s_e.update(&cell.energy_0, s, len, ca, follows);
        mass_energy_row(
            vol,
            [volume, mass],
            [density, slope_rho],
            [energy, slope_e],
            &mut fm[s..][..len],
            &mut fe[s..][..len],
        );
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
        for ((q, out), sl) in fields
            .into_iter()
            .take(histories(st))
            .zip(hist.iter_mut())
            .zip(s_hist.iter_mut())
        {
            let slope = sl.update(q, s, len, ca, follows);
            let q = Sides::new(q, s, len, ca);
            history_flux_row(vol, volume, [q, slope], &mut out[s..][..len]);
        }
    }
}

/// The mass and energy fluxes of a row of faces from their transport
/// volumes `vol`, the volumes and masses on their sides (`basis`), and the
/// density and specific energy with their slopes. The row kernels take
/// their outputs as arguments of their own, so that the compiler knows
/// that nothing else writes there (vector code without run-time checks).
#[inline(never)]
fn mass_energy_row(
    vol: &[f64],
    basis: [Sides<'_>; 2],
    density: [Sides<'_>; 2],
    energy: [Sides<'_>; 2],
    fm: &mut [f64],
    fe: &mut [f64],
) {
    let len = fm.len();
    let (vol, fe) = (&vol[..len], &mut fe[..len]);
    let [volume, mass] = basis.map(|b| b.cut(len));
    let (density, energy) = (density.map(|q| q.cut(len)), energy.map(|q| q.cut(len)));
    for k in 0..len {
        let f = vol[k];
        let (hi, half) = upwind(f, volume.hi[k], volume.lo[k]);
        let m = f * density[0].face(&density[1], k, hi, half);
        let (hi_m, half_m) = upwind(m, mass.hi[k], mass.lo[k]);
        let e = m * energy[0].face(&energy[1], k, hi_m, half_m);
        let moved = f != 0.0;
        fm[k] = if moved { m } else { 0.0 };
        fe[k] = if moved { e } else { 0.0 };
    }
}

/// The flux of a history field (by volume) through a row of faces, from
/// the field and its slopes (`q`).
#[inline(never)]
fn history_flux_row(vol: &[f64], volume: Sides<'_>, q: [Sides<'_>; 2], out: &mut [f64]) {
    let len = out.len();
    let (vol, volume, q) = (&vol[..len], volume.cut(len), q.map(|q| q.cut(len)));
    for k in 0..len {
        let f = vol[k];
        let (hi, half) = upwind(f, volume.hi[k], volume.lo[k]);
        let h = f * q[0].face(&q[1], k, hi, half);
        out[k] = if f != 0.0 { h } else { 0.0 };
    }
}

/// Nodal masses at the start of the sweep: quarter sums over the cells that
/// exchange material (every node but the outermost ghost ring), weighted by
/// `nodal_weight`.
#[inline(never)]
fn nodal_masses(ext: Extent, a: &mut PatchAle, cell: &CellFields) {
    let g = ext.ng as isize;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let cs = ext.cell_stride();
    let len = (nx + 2 * g - 1) as usize;
    for j in 1 - g..ny + g {
        let (n0, c0) = (ext.node(1 - g, j), ext.cell(1 - g, j));
        let nm = &mut a.flux.nm[n0..][..len];
        nm.fill(0.0);
        // One pass per cell of the four, in order: the same sums as one
        // node at a time (a cell without flux adds 0 × its finite,
        // non-negative mass, +0, which leaves a sum that starts at +0 as
        // it is), as plain vector loops.
        for c in [c0 - cs - 1, c0 - cs, c0, c0 - 1] {
            let (mass, weight) = (&cell.mass[c..][..len], &a.nodal_weight[c..][..len]);
            for k in 0..len {
                nm[k] += weight[k] * mass[k];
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
    let PatchAle {
        flux:
            SweepFluxes {
                mass: face_mass,
                nm,
                dual,
                mom,
                ..
            },
        slopes,
        ..
    } = a;
    let [s_u, s_v, ..] = slopes;
    for j in j0..=j1 {
        let (n0, c0) = (ext.node(i0, j), ext.cell(i0, j));
        let follows = j > j0;
        let fm = [c0 - ct, c0, c0 + ca - ct, c0 + ca].map(|c| &face_mass[c..][..len]);
        let nm = Sides::new(nm, n0 + na, len, na);
        let (u, v) = (
            Sides::new(&node.u_0, n0 + na, len, na),
            Sides::new(&node.v_0, n0 + na, len, na),
        );
        let slope_u = s_u.update(&node.u_0, n0 + na, len, na, follows);
        let slope_v = s_v.update(&node.v_0, n0 + na, len, na, follows);
        let [mu, mv, mk] = mom;
        dual_row(
            fm,
            nm,
            [u, slope_u],
            [v, slope_v],
            &mut dual[n0..][..len],
            &mut mu[n0..][..len],
            &mut mv[n0..][..len],
            &mut mk[n0..][..len],
        );
    }
}

/// The dual mass fluxes of a row of dual faces (the mean of the four
/// cell-face mass fluxes `fm` around each) and the momentum and kinetic
/// energy they carry, from the nodal masses `nm` on their sides and the
/// velocities with their slopes (into `dual` and the momentum and kinetic
/// energy fluxes `mu`, `mv`, `mk`).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn dual_row(
    fm: [&[f64]; 4],
    nm: Sides<'_>,
    u: [Sides<'_>; 2],
    v: [Sides<'_>; 2],
    dual: &mut [f64],
    mu: &mut [f64],
    mv: &mut [f64],
    mk: &mut [f64],
) {
    let len = dual.len();
    let (mu, mv, mk) = (&mut mu[..len], &mut mv[..len], &mut mk[..len]);
    let fm = fm.map(|f| &f[..len]);
    let (nm, u, v) = (nm.cut(len), u.map(|q| q.cut(len)), v.map(|q| q.cut(len)));
    for k in 0..len {
        let g = 0.25 * (fm[0][k] + fm[1][k] + fm[2][k] + fm[3][k]);
        dual[k] = g;
        let (hi, half) = upwind(g, nm.hi[k], nm.lo[k]);
        let (uf, vf) = (u[0].face(&u[1], k, hi, half), v[0].face(&v[1], k, hi, half));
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

/// The cell half of a sweep: each cell of the patch takes the face fluxes
/// of the sweep (volume, mass, energy, stress, εp, damage), into the
/// arrays of the other time level on the remap's first sweep (`first`),
/// in place after it. Returns the first cell in row order that would be
/// left without volume or mass.
#[inline(never)]
fn update_cells(
    ext: Extent,
    d: usize,
    a: &mut PatchAle,
    cell: &mut CellFields,
    first: bool,
) -> Option<Fault> {
    let ny = ext.ny as isize;
    let ca = if d == 0 { 1 } else { ext.cell_stride() };
    let len = ext.nx;
    let PatchAle {
        vol,
        flux:
            SweepFluxes {
                mass: fmass,
                energy: fenergy,
                hist,
                ..
            },
        spare_mass,
        ..
    } = a;
    let mut fault = None;
    for j in 0..ny {
        let s = ext.cell(0, j);
        let vol = [&vol[d][s..][..len], &vol[d][s + ca..][..len]];
        // History by volume first, while the volumes are those before.
        if let Some(st) = cell.strength.as_mut() {
            let carried = histories(st);
            let fields = [
                (&mut st.stress_xx_0, &mut st.stress_xx_1, false),
                (&mut st.stress_yy_0, &mut st.stress_yy_1, false),
                (&mut st.stress_xy_0, &mut st.stress_xy_1, false),
                (&mut st.eps_p_0, &mut st.eps_p_1, true),
                (&mut st.damage_0, &mut st.damage_1, true),
            ];
            let volume = &cell.volume_0[s..][..len];
            for ((q0, q1, clamp), h) in fields.into_iter().take(carried).zip(hist.iter()) {
                let h = [&h[s..][..len], &h[s + ca..][..len]];
                if first {
                    history_row(vol, h, volume, &q0[s..][..len], &mut q1[s..][..len], clamp);
                } else {
                    history_row_in_place(vol, h, volume, &mut q0[s..][..len], clamp);
                }
            }
        }
        let fm = [&fmass[s..][..len], &fmass[s + ca..][..len]];
        let fe = [&fenergy[s..][..len], &fenergy[s + ca..][..len]];
        let (bad, volume, mass) = if first {
            let to = CellRow {
                volume: &mut cell.volume_1[s..][..len],
                mass: &mut spare_mass[s..][..len],
                density: &mut cell.density_1[s..][..len],
                energy: &mut cell.energy_1[s..][..len],
            };
            let bad = cell_row(
                vol,
                fm,
                fe,
                [
                    &cell.volume_0[s..][..len],
                    &cell.mass[s..][..len],
                    &cell.energy_0[s..][..len],
                ],
                to,
            );
            (bad, &cell.volume_1[s..][..len], &spare_mass[s..][..len])
        } else {
            let to = CellRow {
                volume: &mut cell.volume_0[s..][..len],
                mass: &mut cell.mass[s..][..len],
                density: &mut cell.density_0[s..][..len],
                energy: &mut cell.energy_0[s..][..len],
            };
            let bad = cell_row_in_place(vol, fm, fe, to);
            (bad, &cell.volume_0[s..][..len], &cell.mass[s..][..len])
        };
        if bad && fault.is_none() {
            // The first cell of the row that failed (the row is discarded).
            fault = (0..len).find_map(|k| {
                let (v1, m1) = (volume[k], mass[k]);
                let ok = keeps_volume_and_mass(v1, m1);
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

/// Where a row of the cell update goes.
struct CellRow<'a> {
    volume: &'a mut [f64],
    mass: &'a mut [f64],
    density: &'a mut [f64],
    energy: &'a mut [f64],
}

impl<'a> CellRow<'a> {
    /// Volume, mass, density and energy cut to `len` (no bounds checks in
    /// the row loop).
    #[inline(always)]
    fn cut(self, len: usize) -> [&'a mut [f64]; 4] {
        [
            &mut self.volume[..len],
            &mut self.mass[..len],
            &mut self.density[..len],
            &mut self.energy[..len],
        ]
    }
}

/// A history field by volume (eq. 14) in a cell: from its volume `v0` and
/// value `q` before, the transport volumes `dv` and history fluxes `h`
/// through its low and high faces (clamped at zero for εp and damage).
#[inline(always)]
fn history_value(v0: f64, q: f64, dv: [f64; 2], h: [f64; 2], clamp: bool) -> f64 {
    let inv_v = 1.0 / (v0 + dv[1] - dv[0]);
    let x = (v0 * q + h[1] - h[0]) * inv_v;
    if clamp { x.max(0.0) } else { x }
}

/// [`history_value`] on a row of cells, from `q` into `out`. The row
/// kernels are functions of their own so that the compiler knows the
/// output overlaps no input (vector code without run-time checks).
#[inline(never)]
fn history_row(
    vol: [&[f64]; 2],
    h: [&[f64]; 2],
    volume: &[f64],
    q: &[f64],
    out: &mut [f64],
    clamp: bool,
) {
    let len = out.len();
    let (vol0, vol1, h0, h1) = (&vol[0][..len], &vol[1][..len], &h[0][..len], &h[1][..len]);
    let (volume, q) = (&volume[..len], &q[..len]);
    for k in 0..len {
        out[k] = history_value(volume[k], q[k], [vol0[k], vol1[k]], [h0[k], h1[k]], clamp);
    }
}

/// [`history_row`] in place.
#[inline(never)]
fn history_row_in_place(
    vol: [&[f64]; 2],
    h: [&[f64]; 2],
    volume: &[f64],
    q: &mut [f64],
    clamp: bool,
) {
    let len = q.len();
    let (vol0, vol1, h0, h1) = (&vol[0][..len], &vol[1][..len], &h[0][..len], &h[1][..len]);
    let volume = &volume[..len];
    for k in 0..len {
        q[k] = history_value(volume[k], q[k], [vol0[k], vol1[k]], [h0[k], h1[k]], clamp);
    }
}

/// The fluxes through the low and high faces of one cell: volume, mass and
/// energy.
#[derive(Clone, Copy)]
struct CellFlux {
    dv: [f64; 2],
    dm: [f64; 2],
    de: [f64; 2],
}

/// Volume, mass, density and specific energy of a cell (eq. 14) from its
/// volume, mass and specific energy before and the fluxes through its faces,
/// and whether it keeps a positive, finite volume and mass.
#[inline(always)]
fn cell_value(v0: f64, m0: f64, e0: f64, f: CellFlux) -> ([f64; 4], bool) {
    let v1 = v0 + f.dv[1] - f.dv[0];
    let m1 = m0 + f.dm[1] - f.dm[0];
    let ok = keeps_volume_and_mass(v1, m1);
    let e1 = (m0 * e0 + f.de[1] - f.de[0]) / m1;
    let inv_v = 1.0 / v1;
    ([v1, m1, m1 * inv_v, e1], ok)
}

/// Whether a remapped cell keeps a positive, finite volume `v1` and mass
/// `m1`.
#[inline(always)]
fn keeps_volume_and_mass(v1: f64, m1: f64) -> bool {
    v1 > 0.0 && m1 > 0.0 && finite(v1) && finite(m1)
}

/// The flux slices of a row of cells, cut to `len`, and the fluxes of cell
/// `k` of them.
struct RowFlux<'a> {
    v: [&'a [f64]; 2],
    m: [&'a [f64]; 2],
    e: [&'a [f64]; 2],
}

impl<'a> RowFlux<'a> {
    #[inline(always)]
    fn new(vol: [&'a [f64]; 2], fm: [&'a [f64]; 2], fe: [&'a [f64]; 2], len: usize) -> Self {
        let cut = |s: [&'a [f64]; 2]| [&s[0][..len], &s[1][..len]];
        Self {
            v: cut(vol),
            m: cut(fm),
            e: cut(fe),
        }
    }

    #[inline(always)]
    fn at(&self, k: usize) -> CellFlux {
        CellFlux {
            dv: [self.v[0][k], self.v[1][k]],
            dm: [self.m[0][k], self.m[1][k]],
            de: [self.e[0][k], self.e[1][k]],
        }
    }
}

/// [`cell_value`] on a row of cells, from their values before (`from`:
/// volume, mass, energy) into `to`. Returns whether a cell is left without
/// volume or mass (or with a non-finite one).
#[inline(never)]
fn cell_row(
    vol: [&[f64]; 2],
    fm: [&[f64]; 2],
    fe: [&[f64]; 2],
    from: [&[f64]; 3],
    to: CellRow<'_>,
) -> bool {
    let len = to.volume.len();
    let f = RowFlux::new(vol, fm, fe, len);
    let [volume, mass, density, energy] = to.cut(len);
    let (v_in, m_in, e_in) = (&from[0][..len], &from[1][..len], &from[2][..len]);
    let mut bad = false;
    for k in 0..len {
        let ([v, m, rho, e], ok) = cell_value(v_in[k], m_in[k], e_in[k], f.at(k));
        bad |= !ok;
        (volume[k], mass[k], density[k], energy[k]) = (v, m, rho, e);
    }
    bad
}

/// [`cell_row`] in place.
#[inline(never)]
fn cell_row_in_place(vol: [&[f64]; 2], fm: [&[f64]; 2], fe: [&[f64]; 2], to: CellRow<'_>) -> bool {
    let len = to.volume.len();
    let f = RowFlux::new(vol, fm, fe, len);
    let [volume, mass, density, energy] = to.cut(len);
    let mut bad = false;
    for k in 0..len {
        let ([v, m, rho, e], ok) = cell_value(volume[k], mass[k], energy[k], f.at(k));
        bad |= !ok;
        (volume[k], mass[k], density[k], energy[k]) = (v, m, rho, e);
    }
    bad
}

/// The node half of a sweep: each node of the patch takes the dual mass and
/// momentum fluxes (into `u_1`, `v_1` on the remap's first sweep, in place
/// after it), and accounts the kinetic energy the remap dissipates there
/// (½ m u² before, plus the kinetic-energy fluxes, minus ½ m u² after).
#[inline(never)]
fn update_nodes(ext: Extent, d: usize, a: &mut PatchAle, node: &mut NodeFields, first: bool) {
    let na = if d == 0 { 1 } else { ext.node_stride() };
    let len = ext.nx + 1;
    let PatchAle {
        flux: SweepFluxes { nm, dual, mom, .. },
        dissipated,
        ..
    } = a;
    for j in 0..=ext.ny as isize {
        let n = ext.node(0, j);
        let [mu, mv, mk] = &*mom;
        let fluxes = NodeFluxes {
            nm: &nm[n..][..len],
            dual: [&dual[n - na..][..len], &dual[n..][..len]],
            mu: [&mu[n - na..][..len], &mu[n..][..len]],
            mv: [&mv[n - na..][..len], &mv[n..][..len]],
            mk: [&mk[n - na..][..len], &mk[n..][..len]],
        };
        let dissipated = &mut dissipated[n..][..len];
        if first {
            node_row(
                &fluxes,
                [&node.u_0[n..][..len], &node.v_0[n..][..len]],
                dissipated,
                &mut node.u_1[n..][..len],
                &mut node.v_1[n..][..len],
            );
        } else {
            node_row_in_place(
                &fluxes,
                dissipated,
                &mut node.u_0[n..][..len],
                &mut node.v_0[n..][..len],
            );
        }
    }
}

/// The dual fluxes of a row of nodes: the nodal masses at the start of the
/// sweep, and the dual mass, momentum and kinetic-energy fluxes through the
/// low and high dual faces.
struct NodeFluxes<'a> {
    nm: &'a [f64],
    dual: [&'a [f64]; 2],
    mu: [&'a [f64]; 2],
    mv: [&'a [f64]; 2],
    mk: [&'a [f64]; 2],
}

impl<'a> NodeFluxes<'a> {
    /// The same slices cut to `len` (so the row loop has no bounds checks).
    #[inline(always)]
    fn cut(&self, len: usize) -> NodeFluxes<'a> {
        let two = |s: [&'a [f64]; 2]| [&s[0][..len], &s[1][..len]];
        NodeFluxes {
            nm: &self.nm[..len],
            dual: two(self.dual),
            mu: two(self.mu),
            mv: two(self.mv),
            mk: two(self.mk),
        }
    }
}

/// The velocity of a node from its velocity before and the dual fluxes of
/// row position `k`, with the kinetic energy dissipated added to
/// `dissipated` (a node without mass, beyond the material, keeps its
/// velocity).
#[inline(always)]
fn node_value(f: &NodeFluxes<'_>, k: usize, u0: f64, v0: f64, dissipated: &mut f64) -> (f64, f64) {
    let m0 = f.nm[k];
    let m1 = m0 + f.dual[1][k] - f.dual[0][k];
    let inv = 1.0 / m1;
    let u1 = (m0 * u0 + f.mu[1][k] - f.mu[0][k]) * inv;
    let v1 = (m0 * v0 + f.mv[1][k] - f.mv[0][k]) * inv;
    let lost =
        0.5 * m0 * (u0 * u0 + v0 * v0) + f.mk[1][k] - f.mk[0][k] - 0.5 * m1 * (u1 * u1 + v1 * v1);
    let keep = !(m1 <= 0.0);
    *dissipated += if keep { lost } else { 0.0 };
    if keep { (u1, v1) } else { (u0, v0) }
}

/// [`node_value`] on a row of nodes, from the velocities before (`from`)
/// into `u`, `v`.
#[inline(never)]
fn node_row(
    f: &NodeFluxes<'_>,
    from: [&[f64]; 2],
    dissipated: &mut [f64],
    u: &mut [f64],
    v: &mut [f64],
) {
    let len = u.len();
    let f = f.cut(len);
    let (v, dissipated) = (&mut v[..len], &mut dissipated[..len]);
    let (u_in, v_in) = (&from[0][..len], &from[1][..len]);
    for k in 0..len {
        (u[k], v[k]) = node_value(&f, k, u_in[k], v_in[k], &mut dissipated[k]);
    }
}

/// [`node_row`] in place.
#[inline(never)]
fn node_row_in_place(f: &NodeFluxes<'_>, dissipated: &mut [f64], u: &mut [f64], v: &mut [f64]) {
    let len = u.len();
    let f = f.cut(len);
    let (v, dissipated) = (&mut v[..len], &mut dissipated[..len]);
    for k in 0..len {
        (u[k], v[k]) = node_value(&f, k, u[k], v[k], &mut dissipated[k]);
    }
}
