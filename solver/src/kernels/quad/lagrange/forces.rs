//! Corner forces from pressure and deviatoric stress (paper §3 step 1, eq. 2;
//! Wilkins 1999 ch. 3), and the axisymmetric area weighting.
//!
//! The stress σ = −P I + s of a cell pushes its node p with F_p = −σ · C_p, where
//! C_p = ∂A/∂x_p is the corner vector (the integral of σ·n over the half edges
//! at p). Because Σ_p F_p · u_p = −A σ : ∇u, the compatible energy update
//! (energy.rs) turns exactly this work into internal energy.
//!
//! Axisymmetric geometry follows Wilkins' area weighting: the in-plane force is
//! the planar one, the hoop stress adds (A/4)(s_rr − s_θθ)/r̄ in the radial
//! direction at each corner, and the acceleration is force over the
//! area-weighted nodal mass m̃_A = Σ m_z A_z / (4 V_z) (so a uniform pressure
//! exerts no spurious radial force, and spherical symmetry is kept on an
//! equal-angle mesh). To keep the scheme compatible, each corner force is
//! scaled by the node's ratio m̃/m̃_A of true to area-weighted mass
//! ([`area_weights`]); then the velocity update uses the constant true
//! mass m̃ and the energy update sees the same forces, so total energy is
//! conserved to round-off in both geometries.

use super::hourglass::cell_hourglass;
use super::viscosity::{EdgeJump, ViscosityCoefficients, cell_viscosity, edge_length};
use super::volume::{corner_vectors, quad_area, quad_volume_rz};
use crate::mesh::chunk::{cut, store};
use crate::mesh::patch::{Extent, LocalBox};

/// The stress of the cells at one stage.
pub struct StressInput<'a> {
    /// Node x at the stage.
    pub x: &'a [f64],
    /// Node y at the stage.
    pub y: &'a [f64],
    /// Cell pressure at the stage.
    pub pressure: &'a [f64],
    /// Deviatoric stress (s_xx, s_yy, s_xy) at the stage, for solids.
    pub deviator: Option<(&'a [f64], &'a [f64], &'a [f64])>,
}

/// The corner forces of one cell (paper steps 2 and 10, F = −σ·C + F_q):
/// from its stress as `axx` = P − s_xx, `ayy` = P − s_yy and `sxy`, its
/// corner vectors `cv`, the axisymmetric hoop term `hoop` (0 in planar
/// geometry), the viscous and hourglass forces `vf`, each corner scaled by
/// its area weight `scale` (1 in planar geometry). The one expression of the
/// predictor's forces at n, the corrector's at the predicted state and the
/// corrector's recomputation of those at n, so the last gives the bits of
/// the first.
#[inline(always)]
fn cell_forces(
    (axx, ayy, sxy): (f64, f64, f64),
    cv: &[[f64; 2]; 4],
    hoop: f64,
    vf: &[f64; 8],
    scale: [f64; 4],
) -> [f64; 8] {
    let mut f = [0.0; 8];
    for m in 0..4 {
        f[2 * m] = scale[m] * (axx * cv[m][0] - sxy * cv[m][1] + hoop + vf[2 * m]);
        f[2 * m + 1] = scale[m] * (ayy * cv[m][1] - sxy * cv[m][0] + vf[2 * m + 1]);
    }
    f
}

/// Paper step 10: the corner forces at the predicted state, from the predicted
/// stress and positions and the viscous forces of time level n (the paper keeps
/// q at n), averaged into `corner`, which holds the forces at n:
/// corner ← ½ (F(n) + F(p)). With `at_n` (the positions and stress at n),
/// the forces at n are recomputed from it and `visc_corner` with the very
/// operations [`forces_n`] made them by (planar only: the same bits), and
/// `corner` is only written. `RZ` adds the hoop term and scales each corner by
/// its node's area weight `force_scale` (see [`area_weights`]). Reads node
/// positions and cell stress on the active cells. Does not allocate. Runs over
/// rows of cells as slices.
pub fn forces_p<const RZ: bool>(
    ext: Extent,
    active: LocalBox,
    inp: &StressInput<'_>,
    at_n: Option<&StressInput<'_>>,
    visc_corner: &Corners,
    force_scale: &[f64],
    corner: &mut Corners,
) {
    macro_rules! run {
        ($dev:literal, $again:literal) => {
            forces_p_rows::<RZ, $dev, $again>(
                ext,
                active,
                inp,
                at_n,
                visc_corner,
                force_scale,
                corner,
            )
        };
    }
    debug_assert!(!(RZ && at_n.is_some()), "area weights at n are gone");
    match (inp.deviator.is_some(), at_n.is_some()) {
        (true, false) => run!(true, false),
        (false, false) => run!(false, false),
        (true, true) => run!(true, true),
        (false, true) => run!(false, true),
    }
}

/// [`forces_p`] with the presence of a deviator (`DEV`) and the
/// recomputation of the forces at n (`AGAIN`) known at compile time, so the
/// cell loop has no branch.
#[inline(always)]
fn forces_p_rows<const RZ: bool, const DEV: bool, const AGAIN: bool>(
    ext: Extent,
    active: LocalBox,
    inp: &StressInput<'_>,
    at_n: Option<&StressInput<'_>>,
    visc_corner: &Corners,
    force_scale: &[f64],
    corner: &mut Corners,
) {
    let n = (active.i1 - active.i0 + 1) as usize;
    let mut buf = [[0.0; CHUNK]; 8];
    let none = StressInput {
        x: &[],
        y: &[],
        pressure: &[],
        deviator: None,
    };
    let old = at_n.unwrap_or(&none);
    for j in active.j0..=active.j1 {
        let (sa, sb) = (ext.node(active.i0, j), ext.node(active.i0, j + 1));
        let xr = Quads::new(inp.x, sa, sb, n);
        let yr = Quads::new(inp.y, sa, sb, n);
        let (xo, yo) = if AGAIN {
            (Quads::new(old.x, sa, sb, n), Quads::new(old.y, sa, sb, n))
        } else {
            (Quads::EMPTY, Quads::EMPTY)
        };
        let fs = if RZ {
            Quads::new(force_scale, sa, sb, n)
        } else {
            Quads::EMPTY
        };
        let c0 = ext.cell(active.i0, j);
        let cells = c0..c0 + n;
        let pressure = &inp.pressure[cells.clone()];
        let (sxx, syy, sxy) = match inp.deviator {
            Some((a, b, d)) if DEV => (&a[cells.clone()], &b[cells.clone()], &d[cells.clone()]),
            _ => (&[][..], &[][..], &[][..]),
        };
        let (pressure_n, (sxx_n, syy_n, sxy_n)) = if AGAIN {
            let dev = match old.deviator {
                Some((a, b, d)) if DEV => (&a[cells.clone()], &b[cells.clone()], &d[cells.clone()]),
                _ => (&[][..], &[][..], &[][..]),
            };
            (&old.pressure[cells.clone()], dev)
        } else {
            (&[][..], (&[][..], &[][..], &[][..]))
        };
        let vc = visc_corner.rows(cells.clone());
        let mut out = corner.rows_mut(cells);
        // In chunks through a local buffer, as in `forces_n_rows`.
        for k0 in (0..n).step_by(CHUNK) {
            let len = CHUNK.min(n - k0);
            let (xr, yr) = (xr.sub(k0, len), yr.sub(k0, len));
            let (xo, yo) = if AGAIN {
                (xo.sub(k0, len), yo.sub(k0, len))
            } else {
                (Quads::EMPTY, Quads::EMPTY)
            };
            let pressure_n = if AGAIN {
                cut(pressure_n, k0, len)
            } else {
                &[][..]
            };
            let dev_n = if AGAIN && DEV {
                (
                    cut(sxx_n, k0, len),
                    cut(syy_n, k0, len),
                    cut(sxy_n, k0, len),
                )
            } else {
                (&[][..], &[][..], &[][..])
            };
            let fs = if RZ { fs.sub(k0, len) } else { Quads::EMPTY };
            // Every row the loop reads is exactly `len` long (see `cut`),
            // each a slice of its own (read through an array, a row keeps a
            // bounds check in the loop); the buffer is indexed below CHUNK.
            let pressure = cut(pressure, k0, len);
            let dev = if DEV {
                (cut(sxx, k0, len), cut(syy, k0, len), cut(sxy, k0, len))
            } else {
                (&[][..], &[][..], &[][..])
            };
            let [v0, v1, v2, v3, v4, v5, v6, v7] = vc.map(|v| cut(v, k0, len));
            // The forces at n, which the average replaces (unless they are
            // recomputed).
            let [n0, n1, n2, n3, n4, n5, n6, n7] = if AGAIN {
                [&[][..]; 8]
            } else {
                out.each_ref().map(|o| cut(o, k0, len))
            };
            for k in 0..len {
                let vc = [v0[k], v1[k], v2[k], v3[k], v4[k], v5[k], v6[k], v7[k]];
                let at_n = if AGAIN {
                    // The planar forces at n, as forces_n_rows made them.
                    let cv = corner_vectors(&xo.quad(k), &yo.quad(k));
                    let p = pressure_n[k];
                    let (sxx, syy, sxy) = if DEV {
                        (dev_n.0[k], dev_n.1[k], dev_n.2[k])
                    } else {
                        (0.0, 0.0, 0.0)
                    };
                    cell_forces((p - sxx, p - syy, sxy), &cv, 0.0, &vc, [1.0; 4])
                } else {
                    [n0[k], n1[k], n2[k], n3[k], n4[k], n5[k], n6[k], n7[k]]
                };
                let x = xr.quad(k);
                let y = yr.quad(k);
                let cv = corner_vectors(&x, &y);
                let p = pressure[k];
                let (sxx, syy, sxy) = if DEV {
                    (dev.0[k], dev.1[k], dev.2[k])
                } else {
                    (0.0, 0.0, 0.0)
                };
                // F_p = −σ·C_p with σ = −P I + s.
                let (axx, ayy) = (p - sxx, p - syy);
                let mut hoop = 0.0;
                if RZ && DEV {
                    let a = quad_area(&x, &y);
                    let rbar = quad_volume_rz(&x, &y) / a;
                    // s_rr − s_θθ with s_θθ = −(s_rr + s_zz).
                    hoop = 0.25 * a * (2.0 * sxx + syy) / rbar;
                }
                let scale = if RZ { fs.quad(k) } else { [1.0; 4] };
                let fp = cell_forces((axx, ayy, sxy), &cv, hoop, &vc, scale);
                for m in 0..8 {
                    buf[m][k] = 0.5 * (at_n[m] + fp[m]);
                }
            }
            for (o, b) in out.iter_mut().zip(&buf) {
                store(&mut o[k0..k0 + len], b);
            }
        }
    }
}

/// Two node rows of a cell row, as the four corners of its `n` cells: cell k
/// has the nodes sw[k], se[k], ne[k], nw[k], i.e. nodes k and k + 1 of the
/// row below and of the row above. The force kernels and the cell stage read
/// node fields through it. Four slices of exactly `n` values (see
/// [`cut`]), so that a loop over the cells needs no bounds check (a loop
/// that keeps one ends its vector code with a vector's worth of scalar
/// iterations).
pub(super) struct Quads<'a> {
    sw: &'a [f64],
    se: &'a [f64],
    ne: &'a [f64],
    nw: &'a [f64],
}

impl<'a> Quads<'a> {
    /// No rows (for a field a kernel variant does not read).
    const EMPTY: Quads<'static> = Quads {
        sw: &[],
        se: &[],
        ne: &[],
        nw: &[],
    };
    /// The corners of the `n` cells whose SW nodes start at `sa` and NW at
    /// `sb`.
    #[inline(always)]
    pub(super) fn new(v: &'a [f64], sa: usize, sb: usize, n: usize) -> Self {
        Self {
            sw: cut(v, sa, n),
            se: cut(v, sa + 1, n),
            ne: cut(v, sb + 1, n),
            nw: cut(v, sb, n),
        }
    }
    /// The corners of the `len` cells from cell `k0`.
    #[inline(always)]
    fn sub(&self, k0: usize, len: usize) -> Self {
        Self {
            sw: cut(self.sw, k0, len),
            se: cut(self.se, k0, len),
            ne: cut(self.ne, k0, len),
            nw: cut(self.nw, k0, len),
        }
    }
    /// Cell k's four nodes, SW, SE, NE, NW.
    #[inline(always)]
    pub(super) fn quad(&self, k: usize) -> [f64; 4] {
        [self.sw[k], self.se[k], self.ne[k], self.nw[k]]
    }
}

/// What the forces at time level n read: node positions and velocities, cell
/// density, sound speed and stress.
pub struct ForcesInput<'a> {
    /// Node x at n.
    pub x: &'a [f64],
    /// Node y at n.
    pub y: &'a [f64],
    /// Node u at n.
    pub u: &'a [f64],
    /// Node v at n.
    pub v: &'a [f64],
    /// Cell density at n.
    pub density: &'a [f64],
    /// Cell sound speed at n.
    pub sound_speed: &'a [f64],
    /// Cell pressure at n.
    pub pressure: &'a [f64],
    /// Deviatoric stress at n, for solids.
    pub deviator: Option<(&'a [f64], &'a [f64], &'a [f64])>,
}

/// Four consecutive node rows from (i, j), `len` nodes each.
#[inline(always)]
fn node_rows(v: &[f64], ext: Extent, i: isize, j: isize, len: usize) -> [&[f64]; 4] {
    [0, 1, 2, 3].map(|r| {
        let s = ext.node(i, j + r);
        &v[s..s + len]
    })
}

/// Scratch of [`forces_n`]: the limited jumps ([`EdgeJump`], four components
/// each) of three rows of edges, one array per component, and the lengths
/// of a row of horizontal edges and of three rows of vertical ones.
pub fn forces_n_scratch(ext: Extent) -> usize {
    16 * (ext.nx + 2 * ext.ng + 1)
}

/// A row of limited edge jumps, one slice per component of [`EdgeJump`].
struct EdgeRow<'a> {
    w: &'a mut [f64],
    du: &'a mut [f64],
    dx: &'a mut [f64],
    dy: &'a mut [f64],
}

impl<'a> EdgeRow<'a> {
    /// Split four rows of `len` entries off the front of `s`.
    fn split(s: &'a mut [f64], len: usize) -> (Self, &'a mut [f64]) {
        let (w, s) = s.split_at_mut(len);
        let (du, s) = s.split_at_mut(len);
        let (dx, s) = s.split_at_mut(len);
        let (dy, s) = s.split_at_mut(len);
        (Self { w, du, dx, dy }, s)
    }
    /// Its first `len` entries, to be written.
    fn first(&mut self, len: usize) -> [&mut [f64]; 4] {
        [
            &mut self.w[..len],
            &mut self.du[..len],
            &mut self.dx[..len],
            &mut self.dy[..len],
        ]
    }
}

/// The lengths of a row of edges from the nodes (`ax`, `ay`) to (`bx`,
/// `by`), into `out` (one square root per edge; each length serves the
/// edge and its two neighbours on the grid line).
#[inline(never)]
fn lengths_into(a: [&[f64]; 2], b: [&[f64]; 2], out: &mut [f64]) {
    let len = out.len();
    let (ax, ay, bx, by) = (&a[0][..len], &a[1][..len], &b[0][..len], &b[1][..len]);
    for k in 0..len {
        out[k] = edge_length(ax[k], ay[k], bx[k], by[k]);
    }
}

/// The lengths of a cell row's top (or bottom) edges, of their left and of
/// their right neighbours, from the lengths of the node row's horizontal
/// edges (which start one node before the cells').
fn sides(l: &[f64]) -> [&[f64]; 3] {
    [&l[1..], l, &l[2..]]
}

/// The limited jumps ([`EdgeJump::new`]) of a row of edges into `out`
/// (w, du, dx, dy): edge k from node k of each of `nodes` = [a, b, l, r],
/// each as (x, y, u, v) slices, with the lengths k of `lengths` = [|ab|,
/// |la|, |br|].
#[inline(always)]
fn edge_row(nodes: [[&[f64]; 4]; 4], lengths: [&[f64]; 3], out: [&mut [f64]; 4]) {
    let [w, du, dx, dy] = out;
    edge_row_into(nodes, lengths, w, du, dx, dy);
}

/// [`edge_row`] with each output its own argument: a function of its own,
/// so that the compiler knows the outputs overlap no input (vector code
/// without run-time checks).
#[inline(never)]
fn edge_row_into(
    nodes: [[&[f64]; 4]; 4],
    lengths: [&[f64]; 3],
    w: &mut [f64],
    du: &mut [f64],
    dx: &mut [f64],
    dy: &mut [f64],
) {
    let len = w.len();
    let (du, dx, dy) = (&mut du[..len], &mut dx[..len], &mut dy[..len]);
    let [a, b, l, r] = nodes.map(|q| q.map(|f| &f[..len]));
    let [le, ll, lr] = lengths.map(|s| &s[..len]);
    let at = |q: &[&[f64]; 4], k: usize| [q[0][k], q[1][k], q[2][k], q[3][k]];
    for k in 0..len {
        let lengths = [le[k], ll[k], lr[k]];
        let e = EdgeJump::new(&at(&a, k), &at(&b, k), &at(&l, k), &at(&r, k), lengths);
        w[k] = e.w;
        du[k] = e.du;
        dx[k] = e.dx;
        dy[k] = e.dy;
    }
}

/// A read view of the first `len` entries of an [`EdgeRow`].
#[derive(Clone, Copy)]
struct EdgeView<'a> {
    w: &'a [f64],
    du: &'a [f64],
    dx: &'a [f64],
    dy: &'a [f64],
}

impl<'a> EdgeView<'a> {
    #[inline(always)]
    fn of(r: &'a EdgeRow<'_>, len: usize) -> Self {
        Self {
            w: &r.w[..len],
            du: &r.du[..len],
            dx: &r.dx[..len],
            dy: &r.dy[..len],
        }
    }
    /// Its entries `k0 .. k0 + len`, each exactly `len` long (see `cut`).
    #[inline(always)]
    fn sub(&self, k0: usize, len: usize) -> Self {
        Self {
            w: cut(self.w, k0, len),
            du: cut(self.du, k0, len),
            dx: cut(self.dx, k0, len),
            dy: cut(self.dy, k0, len),
        }
    }
    /// Whether each component holds `len` entries.
    #[inline(always)]
    fn holds(&self, len: usize) -> bool {
        self.w.len() == len && self.du.len() == len && self.dx.len() == len && self.dy.len() == len
    }
    #[inline(always)]
    fn get(&self, k: usize) -> EdgeJump {
        EdgeJump {
            w: self.w[k],
            du: self.du[k],
            dx: self.dx[k],
            dy: self.dy[k],
        }
    }
}

/// The corners (SW, SE, NE, NW) of the `len` cells from cell `k0` of a row,
/// in its node rows `rows` (from j − 1, one node before the cells; see
/// [`node_rows`]): nodes k + 1 and k + 2 of rows 1 and 2, each corner its
/// own slice of exactly `len` values (see [`Quads`]).
#[inline(always)]
fn corner_slices(rows: [&[f64]; 4], k0: usize, len: usize) -> [&[f64]; 4] {
    [
        cut(rows[1], k0 + 1, len),
        cut(rows[1], k0 + 2, len),
        cut(rows[2], k0 + 2, len),
        cut(rows[2], k0 + 1, len),
    ]
}

/// Paper step 1: every corner force at time level n in one pass over the
/// active cells — edge viscosity (viscosity.rs), hourglass (hourglass.rs) and
/// stress — with the node data loaded once per cell. Each edge's limiter is
/// evaluated once and shared by the two cells it separates (`scratch`, of
/// [`forces_n_scratch`] entries, holds a row of bottom, top and vertical edges).
///
/// Writes `visc_corner` (viscous + hourglass forces, reused by the corrector),
/// `viscosity` (largest edge q) and `corner` (all forces, scaled by the
/// axisymmetric area weight when `RZ`). Reads nodes up to two ghost layers.
/// Does not allocate. Runs over rows of cells as slices, with the hourglass
/// filter and the deviator chosen outside the cell loop.
#[allow(clippy::too_many_arguments)]
pub fn forces_n<const RZ: bool>(
    ext: Extent,
    active: LocalBox,
    visc: &ViscosityCoefficients,
    kappa: f64,
    inp: &ForcesInput<'_>,
    force_scale: &[f64],
    scratch: &mut [f64],
    visc_corner: &mut Corners,
    viscosity: &mut [f64],
    corner: &mut Corners,
) {
    macro_rules! run {
        ($hg:literal, $dev:literal) => {
            forces_n_rows::<RZ, $hg, $dev>(
                ext,
                active,
                visc,
                kappa,
                inp,
                force_scale,
                scratch,
                visc_corner,
                viscosity,
                corner,
            )
        };
    }
    match (kappa > 0.0, inp.deviator.is_some()) {
        (true, true) => run!(true, true),
        (true, false) => run!(true, false),
        (false, true) => run!(false, true),
        (false, false) => run!(false, false),
    }
}

/// [`forces_n`] with the hourglass filter (`HG`) and the deviator (`DEV`)
/// known at compile time.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn forces_n_rows<const RZ: bool, const HG: bool, const DEV: bool>(
    ext: Extent,
    active: LocalBox,
    visc: &ViscosityCoefficients,
    kappa: f64,
    inp: &ForcesInput<'_>,
    force_scale: &[f64],
    scratch: &mut [f64],
    visc_corner: &mut Corners,
    viscosity: &mut [f64],
    corner: &mut Corners,
) {
    debug_assert!(ext.ng >= 2);
    let n = (active.i1 - active.i0 + 1) as usize;
    let w = scratch.len() / 16;
    let (mut bottom, rest) = EdgeRow::split(scratch, w);
    let (mut top, rest) = EdgeRow::split(rest, w);
    let (mut vert, rest) = EdgeRow::split(rest, w);
    // Lengths: a row of horizontal edges (n + 2, from node i0 - 1), and the
    // vertical edges (n + 1, from node i0) between node rows j-1 and j, j
    // and j+1, j+1 and j+2 (rolled from row to row).
    let (horizontal, rest) = rest.split_at_mut(w);
    let (mut v01, rest) = rest.split_at_mut(w);
    let (mut v12, rest) = rest.split_at_mut(w);
    let (mut v23, _) = rest.split_at_mut(w);
    let mut buf = ChunkBuffers {
        visc: [[0.0; CHUNK]; 8],
        force: [[0.0; CHUNK]; 8],
        q: [0.0; CHUNK],
    };
    for j in active.j0..=active.j1 {
        // Node rows j-1 .. j+2 from column i0-1, n + 3 nodes each: the cell
        // k of the row has its SW node at index k + 1 of row 1.
        let xs = node_rows(inp.x, ext, active.i0 - 1, j - 1, n + 3);
        let ys = node_rows(inp.y, ext, active.i0 - 1, j - 1, n + 3);
        let us = node_rows(inp.u, ext, active.i0 - 1, j - 1, n + 3);
        let vs = node_rows(inp.v, ext, active.i0 - 1, j - 1, n + 3);
        // Node row r from index k on (x, y, u, v).
        let from = |r: usize, k: usize| [&xs[r][k..], &ys[r][k..], &us[r][k..], &vs[r][k..]];
        // The horizontal edges of node row 2 (the bottom ones of this cell
        // row are the previous row's top), the vertical edges between rows 1
        // and 2, and their lengths: horizontal edge k of node row r joins
        // its nodes k and k + 1, vertical edge k between rows r and r + 1
        // their nodes k + 1.
        let horizontal_lengths = |r: usize, out: &mut [f64]| {
            lengths_into(
                [xs[r], ys[r]],
                [&xs[r][1..], &ys[r][1..]],
                &mut out[..n + 2],
            );
        };
        let vertical_lengths = |r: usize, out: &mut [f64]| {
            let (a, b) = (
                [&xs[r][1..], &ys[r][1..]],
                [&xs[r + 1][1..], &ys[r + 1][1..]],
            );
            lengths_into(a, b, &mut out[..n + 1]);
        };
        if j == active.j0 {
            horizontal_lengths(1, horizontal);
            edge_row(
                [from(1, 1), from(1, 2), from(1, 0), from(1, 3)],
                sides(horizontal),
                bottom.first(n),
            );
            vertical_lengths(0, v01);
            vertical_lengths(1, v12);
        } else {
            std::mem::swap(&mut bottom, &mut top);
            // The rows of vertical edges move up one.
            std::mem::swap(&mut v01, &mut v12);
            std::mem::swap(&mut v12, &mut v23);
        }
        vertical_lengths(2, v23);
        horizontal_lengths(2, horizontal);
        edge_row(
            [from(2, 1), from(2, 2), from(2, 0), from(2, 3)],
            sides(horizontal),
            top.first(n),
        );
        edge_row(
            [from(1, 1), from(2, 1), from(0, 1), from(3, 1)],
            [&v12[..], &v01[..], &v23[..]],
            vert.first(n + 1),
        );
        let (eb, et, ev) = (
            EdgeView::of(&bottom, n),
            EdgeView::of(&top, n),
            EdgeView::of(&vert, n + 1),
        );
        let c0 = ext.cell(active.i0, j);
        let cells = c0..c0 + n;
        let density = &inp.density[cells.clone()];
        let sound_speed = &inp.sound_speed[cells.clone()];
        let pressure = &inp.pressure[cells.clone()];
        let (sxx, syy, sxy) = match inp.deviator {
            Some((a, b, d)) if DEV => (&a[cells.clone()], &b[cells.clone()], &d[cells.clone()]),
            _ => (&[][..], &[][..], &[][..]),
        };
        let (sa, sb) = (ext.node(active.i0, j), ext.node(active.i0, j + 1));
        let fs = if RZ {
            Quads::new(force_scale, sa, sb, n)
        } else {
            Quads::EMPTY
        };
        let viscosity = &mut viscosity[cells.clone()];
        let vco = visc_corner.rows_mut(cells.clone());
        let out = corner.rows_mut(cells);
        // The cells go in chunks whose results collect in local buffers (which
        // cannot alias the inputs, so the loop needs no run-time overlap checks
        // and compiles to vector code), then are copied out.
        for k0 in (0..n).step_by(CHUNK) {
            let len = CHUNK.min(n - k0);
            let k1 = k0 + len;
            // Every row the loop reads, cut to exactly `len` (see `cut`),
            // and the buffers indexed below CHUNK: no bounds check in the
            // loop. The assert cannot fail; it tells the compiler the
            // lengths of the rows held in arrays and views (without it the
            // step takes 4.5 more instructions per cell-step).
            let row = |v| cut(v, k0, len);
            let corner = |r| corner_slices(r, k0, len);
            let (cx, cy, cu, cvel) = (corner(xs), corner(ys), corner(us), corner(vs));
            let (density, sound_speed, pressure) = (row(density), row(sound_speed), row(pressure));
            let (sxx, syy, sxy) = if DEV {
                (row(sxx), row(syy), row(sxy))
            } else {
                (&[][..], &[][..], &[][..])
            };
            let (eb, et, ew, ee) = (
                eb.sub(k0, len),
                et.sub(k0, len),
                ev.sub(k0, len),
                ev.sub(k0 + 1, len),
            );
            let fs = if RZ { fs.sub(k0, len) } else { Quads::EMPTY };
            assert!(
                [cx, cy, cu, cvel].iter().flatten().all(|r| r.len() == len)
                    && [eb, et, ew, ee].iter().all(|e| e.holds(len))
            );
            for k in 0..len {
                let cn: [[f64; 4]; 4] =
                    std::array::from_fn(|m| [cx[m][k], cy[m][k], cu[m][k], cvel[m][k]]);
                let x = cn.map(|q| q[0]);
                let y = cn.map(|q| q[1]);
                let cv = corner_vectors(&x, &y);
                let a = quad_area(&x, &y);
                let (rho, cs) = (density[k], sound_speed[k]);
                let edges = [eb.get(k), et.get(k), ew.get(k), ee.get(k)];
                let (mut vf, q) = cell_viscosity(&edges, &cn, rho, cs, visc);
                if HG {
                    let h = cell_hourglass(
                        kappa,
                        &x,
                        &y,
                        &cn.map(|q| q[2]),
                        &cn.map(|q| q[3]),
                        &cv,
                        a,
                        rho,
                        cs,
                    );
                    for m in 0..8 {
                        vf[m] += h[m];
                    }
                }
                for m in 0..8 {
                    buf.visc[m][k] = vf[m];
                }
                buf.q[k] = q;
                let p = pressure[k];
                let (sxx, syy, sxy) = if DEV {
                    (sxx[k], syy[k], sxy[k])
                } else {
                    (0.0, 0.0, 0.0)
                };
                let (axx, ayy) = (p - sxx, p - syy);
                let mut hoop = 0.0;
                if RZ && DEV {
                    let rbar = quad_volume_rz(&x, &y) / a;
                    hoop = 0.25 * a * (2.0 * sxx + syy) / rbar;
                }
                let scale = if RZ { fs.quad(k) } else { [1.0; 4] };
                let f = cell_forces((axx, ayy, sxy), &cv, hoop, &vf, scale);
                for m in 0..8 {
                    buf.force[m][k] = f[m];
                }
            }
            for m in 0..8 {
                store(&mut vco[m][k0..k1], &buf.visc[m]);
                store(&mut out[m][k0..k1], &buf.force[m]);
            }
            store(&mut viscosity[k0..k1], &buf.q);
        }
    }
}

/// Cells per chunk of the force kernels' cell loops.
const CHUNK: usize = 64;

/// Local results of one chunk of cells of [`forces_n`].
struct ChunkBuffers {
    visc: [[f64; CHUNK]; 8],
    force: [[f64; CHUNK]; 8],
    q: [f64; CHUNK],
}

/// Axisymmetric area weights: for each patch node the ratio m̃/m̃_A of its true
/// nodal mass to its area-weighted mass m̃_A = Σ m_z A_z/(4 V_z) over the active
/// cells (`acts`) at the stage's positions. Ghost nodes get 0 (their corners are never
/// gathered). Writes `force_scale`. Does not allocate.
#[allow(clippy::too_many_arguments)]
pub fn area_weights(
    ext: Extent,
    active: LocalBox,
    acts: &[bool],
    x: &[f64],
    y: &[f64],
    cell_mass: &[f64],
    node_mass: &[f64],
    force_scale: &mut [f64],
) {
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    force_scale.fill(0.0);
    for j in active.j0..=active.j1 {
        for i in active.i0..=active.i1 {
            let c = ext.cell(i, j);
            if !acts[c] {
                continue;
            }
            let n = ext.cell_nodes(i, j);
            let xs = n.map(|k| x[k]);
            let ys = n.map(|k| y[k]);
            let am = 0.25 * cell_mass[c] * quad_area(&xs, &ys) / quad_volume_rz(&xs, &ys);
            for (k, &node) in n.iter().enumerate() {
                let (ni, nj) = (i + (k == 1 || k == 2) as isize, j + (k >= 2) as isize);
                if (0..=nx).contains(&ni) && (0..=ny).contains(&nj) {
                    force_scale[node] += am;
                }
            }
        }
    }
    for j in 0..=ny {
        for i in 0..=nx {
            let n = ext.node(i, j);
            force_scale[n] = node_mass[n] / force_scale[n];
        }
    }
}

/// The corner forces of every cell of a patch, one array per component and
/// corner (structure of arrays, so a row of cells is eight contiguous slices
/// the kernels read and write as vectors): slot 2p holds f_x and slot 2p + 1
/// holds f_y at corner p = SW, SE, NE, NW.
#[derive(Clone, Debug, Default)]
pub struct Corners {
    slots: [Vec<f64>; 8],
}

impl Corners {
    /// Zero forces for `len` cells.
    pub fn new(len: usize) -> Self {
        Self {
            slots: std::array::from_fn(|_| vec![0.0; len]),
        }
    }
    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.slots[0].len()
    }
    /// Whether there are no cells.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The eight components of cell `c`, in slot order.
    #[inline]
    pub fn get(&self, c: usize) -> [f64; 8] {
        std::array::from_fn(|s| self.slots[s][c])
    }
    /// Set the eight components of cell `c`.
    #[inline]
    pub fn set(&mut self, c: usize, f: [f64; 8]) {
        for (slot, v) in self.slots.iter_mut().zip(f) {
            slot[c] = v;
        }
    }
    /// One component for every cell.
    #[inline]
    pub fn slot(&self, s: usize) -> &[f64] {
        &self.slots[s]
    }
    /// The eight components over a range of cells (a row run).
    #[inline]
    pub fn rows(&self, cells: std::ops::Range<usize>) -> [&[f64]; 8] {
        self.slots.each_ref().map(|v| &v[cells.clone()])
    }
    /// Make room for `len` cells (new cells zero; storage kept when it
    /// shrinks, so growing back allocates nothing).
    pub fn resize(&mut self, len: usize) {
        for v in &mut self.slots {
            v.resize(len, 0.0);
        }
    }
    /// Zero the cells of a patch of extent `ext` outside the box `active`.
    pub fn zero_outside(&mut self, ext: Extent, active: LocalBox) {
        let g = ext.ng as isize;
        let stride = ext.cell_stride();
        for j in -g..ext.ny as isize + g {
            let row = ext.cell(-g, j);
            if j < active.j0 || j > active.j1 {
                for v in &mut self.slots {
                    v[row..row + stride].fill(0.0);
                }
                continue;
            }
            let (a, b) = ((active.i0 + g) as usize, (active.i1 + g) as usize);
            for v in &mut self.slots {
                v[row..row + a].fill(0.0);
                v[row + b + 1..row + stride].fill(0.0);
            }
        }
    }
    /// The eight components over a range of cells, writable.
    #[inline]
    pub fn rows_mut(&mut self, cells: std::ops::Range<usize>) -> [&mut [f64]; 8] {
        self.slots.each_mut().map(|v| &mut v[cells.clone()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::quad::lagrange::volume::quad_area;

    #[test]
    fn the_edge_rows_give_each_cell_the_viscosity_of_its_own_edges() {
        // A distorted 9 x 5 mesh with random velocities; the force kernel
        // computes each edge's length once per row and rolls the rows of
        // vertical edges. Its viscous corners and q must equal, bit for
        // bit, the cell-by-cell composition from each cell's four edges
        // with their neighbours (EdgeJump::of_nodes, cell_viscosity), on
        // every active cell of a box that starts and ends inside the patch.
        let ext = Extent {
            nx: 9,
            ny: 5,
            ng: 2,
        };
        let mut next =
            crate::kernels::quad::lagrange::viscosity::tests::uniform(0x9e37_79b9_7f4a_7c15);
        let nl = ext.node_len();
        let (mut x, mut y, mut u, mut v) =
            (vec![0.0; nl], vec![0.0; nl], vec![0.0; nl], vec![0.0; nl]);
        for j in -2..=ext.ny as isize + 2 {
            for i in -2..=ext.nx as isize + 2 {
                let n = ext.node(i, j);
                x[n] = 0.1 * i as f64 + 0.03 * next();
                y[n] = 0.1 * j as f64 + 0.03 * next() + 0.01 * i as f64;
                // Compression towards the middle with noise: limited and
                // unlimited edges.
                u[n] = -0.5 * (x[n] - 0.45) + 0.2 * (next() - 0.5);
                v[n] = -0.3 * (y[n] - 0.25) + 0.2 * (next() - 0.5);
            }
        }
        let cl = ext.cell_len();
        let density: Vec<f64> = (0..cl).map(|_| 1.0 + next()).collect();
        let sound_speed: Vec<f64> = (0..cl).map(|_| 0.5 + next()).collect();
        let pressure = vec![0.0; cl];
        let inp = ForcesInput {
            x: &x,
            y: &y,
            u: &u,
            v: &v,
            density: &density,
            sound_speed: &sound_speed,
            pressure: &pressure,
            deviator: None,
        };
        let visc = ViscosityCoefficients {
            linear: 0.3,
            quadratic: 1.5,
        };
        let active = LocalBox {
            i0: 1,
            i1: 7,
            j0: 1,
            j1: 4,
        };
        let mut scratch = vec![f64::NAN; forces_n_scratch(ext)];
        let (mut vc, mut corner) = (Corners::new(cl), Corners::new(cl));
        let mut q = vec![0.0; cl];
        forces_n::<false>(
            ext,
            active,
            &visc,
            0.0,
            &inp,
            &[],
            &mut scratch,
            &mut vc,
            &mut q,
            &mut corner,
        );
        let node = |i: isize, j: isize| {
            let n = ext.node(i, j);
            [x[n], y[n], u[n], v[n]]
        };
        let mut on = 0;
        for j in active.j0..=active.j1 {
            for i in active.i0..=active.i1 {
                let c = [
                    node(i, j),
                    node(i + 1, j),
                    node(i + 1, j + 1),
                    node(i, j + 1),
                ];
                let edges = [
                    EdgeJump::of_nodes(&c[0], &c[1], &node(i - 1, j), &node(i + 2, j)),
                    EdgeJump::of_nodes(&c[3], &c[2], &node(i - 1, j + 1), &node(i + 2, j + 1)),
                    EdgeJump::of_nodes(&c[0], &c[3], &node(i, j - 1), &node(i, j + 2)),
                    EdgeJump::of_nodes(&c[1], &c[2], &node(i + 1, j - 1), &node(i + 1, j + 2)),
                ];
                let k = ext.cell(i, j);
                let (f, qmax) = cell_viscosity(&edges, &c, density[k], sound_speed[k], &visc);
                assert_eq!(
                    vc.get(k).map(f64::to_bits),
                    f.map(f64::to_bits),
                    "cell ({i}, {j})"
                );
                assert_eq!(q[k].to_bits(), qmax.to_bits(), "q of cell ({i}, {j})");
                on += usize::from(qmax > 0.0);
            }
        }
        assert!(on > 10, "only {on} cells with viscosity");
    }

    #[test]
    fn uniform_pressure_forces_are_pressure_times_area_gradient() {
        let ext = Extent {
            nx: 1,
            ny: 1,
            ng: 2,
        };
        let mut x = vec![0.0; ext.node_len()];
        let mut y = vec![0.0; ext.node_len()];
        let xs = [0.0, 2.0, 2.1, -0.2];
        let ys = [0.0, 0.1, 1.0, 0.9];
        for (k, &n) in ext.cell_nodes(0, 0).iter().enumerate() {
            x[n] = xs[k];
            y[n] = ys[k];
        }
        let mut pressure = vec![0.0; ext.cell_len()];
        pressure[ext.cell(0, 0)] = 3.0;
        let visc = Corners::new(ext.cell_len());
        let mut corner = Corners::new(ext.cell_len());
        let active = LocalBox {
            i0: 0,
            i1: 0,
            j0: 0,
            j1: 0,
        };
        let inp = StressInput {
            x: &x,
            y: &y,
            pressure: &pressure,
            deviator: None,
        };
        forces_p::<false>(ext, active, &inp, None, &visc, &[], &mut corner);
        // Averaged into zeros: half the force.
        let f = corner.get(ext.cell(0, 0)).map(|v| 2.0 * v);
        // Work of the corner forces on a velocity field = P dA/dt.
        let u = [0.3, -0.1, 0.2, 0.05];
        let v = [0.0, 0.4, -0.2, 0.1];
        let work: f64 = (0..4).map(|k| f[2 * k] * u[k] + f[2 * k + 1] * v[k]).sum();
        let h = 1e-7;
        let xa = [0, 1, 2, 3].map(|k| xs[k] + h * u[k]);
        let ya = [0, 1, 2, 3].map(|k| ys[k] + h * v[k]);
        let da = (quad_area(&xa, &ya) - quad_area(&xs, &ys)) / h;
        assert!((work - 3.0 * da).abs() < 1e-6);
    }
}
