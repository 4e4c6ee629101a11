//! The Eulerian remap of one 3D block (paper §3, eq. 12–15, in three
//! dimensions): after a committed Lagrange step the nodes return to the
//! initial mesh and the solution is remapped onto it, conservatively and to
//! second order, by three directional sweeps (x, y, z, the order reversed
//! from remap to remap).
//!
//! Each sweep moves, through the faces of its direction, the transport
//! volumes F of eq. 13–15: the volume a face sweeps from its old to its new
//! position, the trilinear hexahedron between the two (its volume is the
//! same cubic form as a cell's, [`hex_volume`]). A cell's trilinear volume
//! is a sum over its faces of a function of each face's four corners, so
//! the six swept volumes of a cell change its volume by exactly eq. 15, and
//! a face shared by two cells gives one the volume the other loses. The
//! faces carry the mass F ρ_f, the internal energy M e_f (by mass), and by
//! volume the five deviatoric stress components, εp and damage (eq. 14);
//! on the dual mesh the nodal momentum G u_f, with the dual mass flux G the
//! mean of the eight cell-face mass fluxes around the dual face, so that the
//! nodal masses stay the eighth sums of the cell masses. Face values are
//! upwind of the flux with limited slopes (MUSCL, van Leer's monotonized
//! central limiter, as in 2D: [`monotonized_central`], [`upwind`]). A
//! cell's neighbour beyond the level's faces counts as equal to it (no
//! slope from outside), and no flux crosses a face next to one, so nothing
//! leaves the level.
//!
//! After the sweeps ([`finish`]) the nodal masses come from the new cell
//! masses, the walls' zero velocity components are imposed again, the
//! kinetic energy the momentum remap dissipated (node by node: ½ m u²
//! before plus the kinetic-energy fluxes minus ½ m u² after, and what the
//! walls take) is returned to the surrounding cells' internal energy in
//! proportion to their share of the node's mass, so total energy is
//! conserved to round-off (or only reported), the stress goes back to the
//! yield surface (paper step 4), and the pressure and sound speed come from
//! the equation of state (step 5).
//!
//! Which nodes return: those whose level faces are all walls (a wall node
//! keeps its normal coordinate, which the initial mesh shares) and that do
//! not touch two materials. Nodes on clamped, driven or free faces, on
//! material interfaces and driven by a node load stay Lagrangian (3D open faces are not in this
//! build). Nodes move at most `limit` times their shortest edge per pass.
//!
//! Ghosts: a block needs three layers (second-order slopes two cells
//! upwind of the faces its nodes' dual fluxes read); the level driver
//! (`amr::hex_level`) copies them between the sweeps, so a block computes
//! every flux of a face it shares from the same data, in the same order, as
//! its neighbour: the level is the same bits for any cut into blocks.

use super::extent::Extent3;
use super::geometry::{Hex, hex_volume};
use super::lagrange::{Block, Face, Fault, Planes, Stress, planes_range, split_planes};
use crate::kernels::quad::remap::sweep::{monotonized_central, upwind};
use crate::material::failure::failed;

/// Ghost layers a 3D block needs for the remap.
pub const ALE_GHOSTS: usize = 3;

/// History fields carried by volume: s_xx, s_yy, s_xy, s_yz, s_zx, εp and
/// damage.
const HISTORIES: usize = 7;

/// The remap data of one block: which cells are real and which nodes
/// return, the initial mesh, the sweep's fluxes and the state a failed
/// remap restores (with the block's `cell_1` and `stress_1`, which are
/// scratch between Lagrange steps).
#[derive(Clone, Debug, Default)]
pub struct BlockAle {
    /// Node positions of the initial mesh (the Eulerian targets).
    initial: [Vec<f64>; 3],
    /// Whether a cell lies inside the level.
    real: Vec<bool>,
    /// Whether an owned node returns to the initial mesh.
    euler: Vec<bool>,
    /// Transport volume through the low face of direction d of each cell
    /// (the volume the cell below that face gains).
    vol: [Vec<f64>; 3],
    /// Mass, internal energy and history fluxes of the sweep's faces (at
    /// the cell above each face).
    fm: Vec<f64>,
    fe: Vec<f64>,
    fh: [Vec<f64>; HISTORIES],
    /// Nodal masses at the sweep's start.
    nm: Vec<f64>,
    /// Dual mass fluxes between node n and the next along the sweep (at n),
    /// with the momentum and kinetic energy they carry.
    dual: Vec<f64>,
    fp: [Vec<f64>; 3],
    fk: Vec<f64>,
    /// Kinetic energy the remap dissipated at each node.
    dissipated: Vec<f64>,
    /// The state before the remap: node positions and velocities, cell and
    /// nodal masses.
    keep_x: [Vec<f64>; 3],
    keep_u: [Vec<f64>; 3],
    keep_mass: Vec<f64>,
    keep_node_mass: Vec<f64>,
}

/// Storage strides of cells and nodes per direction.
fn strides(e: Extent3) -> ([usize; 3], [usize; 3]) {
    (
        [1, e.cell_row(), e.cell_plane()],
        [1, e.node_row(), e.node_plane()],
    )
}

/// Every `(i, j, k)` of the box `lo..=hi`, x fastest.
fn each(lo: [isize; 3], hi: [isize; 3], mut f: impl FnMut([isize; 3])) {
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                f([i, j, k]);
            }
        }
    }
}

/// Whether the block carries damage (some material can fail).
fn carries_damage(b: &Block) -> bool {
    b.materials.iter().any(|m| m.failure.is_some())
}

impl BlockAle {
    /// The remap data of block `b` (built, with [`ALE_GHOSTS`] ghost
    /// layers): real cells, the nodes that return (every level face they
    /// lie on a wall, one material around), the initial mesh and the
    /// scratch.
    pub fn new(b: &Block) -> Self {
        let e = b.ext;
        assert!(e.ng >= ALE_GHOSTS, "a 3D remap needs {ALE_GHOSTS} ghosts");
        let (faces, level) = b.level_bounds();
        let (cl, nl) = (e.cell_len(), e.node_len());
        let g = e.ng as isize;
        let n = [e.nx, e.ny, e.nz].map(|v| v as isize);
        let mut real = vec![false; cl];
        each([-g; 3], n.map(|v| v + g - 1), |c| {
            let gl = b.global(c);
            real[e.cell(c[0], c[1], c[2])] =
                (0..3).all(|d| (0..level[d] as isize).contains(&gl[d]));
        });
        let mut euler = vec![false; nl];
        each([0; 3], n, |q| {
            let gl = b.global(q);
            let on_walls = (0..3).all(|d| {
                let side = if gl[d] == 0 {
                    Some(0)
                } else if gl[d] == level[d] as isize {
                    Some(1)
                } else {
                    None
                };
                side.is_none_or(|s| faces[2 * d + s] == Face::Wall)
            });
            let mut mats = (0..8).filter_map(|a| {
                let c = [
                    q[0] - 1 + (a & 1),
                    q[1] - 1 + ((a >> 1) & 1),
                    q[2] - 1 + (a >> 2),
                ];
                let s = e.cell(c[0], c[1], c[2]);
                real[s].then(|| b.material[s])
            });
            let first = mats.next();
            let one = mats.all(|m| Some(m) == first);
            euler[e.node(q[0], q[1], q[2])] = on_walls && one;
        });
        // A node a load drives is Lagrangian.
        for l in &b.loads {
            let [i, j, k] = l.node;
            euler[e.node(i, j, k)] = false;
        }
        let zeros = |len: usize| vec![0.0; len];
        BlockAle {
            initial: b.node.x.clone(),
            real,
            euler,
            vol: std::array::from_fn(|_| zeros(cl)),
            fm: zeros(cl),
            fe: zeros(cl),
            // Only the histories the block carries (none for a gas).
            fh: std::array::from_fn(|k| {
                let carried = b.stress.is_some() && (k < HISTORIES - 1 || carries_damage(b));
                if carried { zeros(cl) } else { Vec::new() }
            }),
            nm: zeros(nl),
            dual: zeros(nl),
            fp: std::array::from_fn(|_| zeros(nl)),
            fk: zeros(nl),
            dissipated: zeros(nl),
            keep_x: std::array::from_fn(|_| zeros(nl)),
            keep_u: std::array::from_fn(|_| zeros(nl)),
            keep_mass: zeros(cl),
            keep_node_mass: zeros(nl),
        }
    }
}

/// Copy `src` into `dst` (same lengths).
fn copy(dst: &mut [f64], src: &[f64]) {
    dst.copy_from_slice(src);
}

/// Keep the state a failed remap restores, and clear the dissipation
/// tally: node positions, velocities and masses, cell masses, and the
/// cells' and stresses' fields (into `cell_1`, `stress_1`).
pub fn begin(b: &mut Block, a: &mut BlockAle) {
    for d in 0..3 {
        copy(&mut a.keep_x[d], &b.node.x[d]);
        copy(&mut a.keep_u[d], &b.node.u[d]);
    }
    copy(&mut a.keep_mass, &b.mass);
    copy(&mut a.keep_node_mass, &b.node_mass);
    let (c, c1) = (&b.cell, &mut b.cell_1);
    copy(&mut c1.volume, &c.volume);
    copy(&mut c1.density, &c.density);
    copy(&mut c1.energy, &c.energy);
    copy(&mut c1.pressure, &c.pressure);
    copy(&mut c1.sound_speed, &c.sound_speed);
    if let (Some(s), Some(s1)) = (b.stress.as_ref(), b.stress_1.as_mut()) {
        for k in 0..5 {
            copy(&mut s1.s[k], &s.s[k]);
        }
        copy(&mut s1.eps_p, &s.eps_p);
        copy(&mut s1.hardening, &s.hardening);
        copy(&mut s1.damage, &s.damage);
    }
    a.dissipated.fill(0.0);
}

/// Put the block back to the state [`begin`] kept.
pub fn undo(b: &mut Block, a: &BlockAle) {
    for d in 0..3 {
        copy(&mut b.node.x[d], &a.keep_x[d]);
        copy(&mut b.node.u[d], &a.keep_u[d]);
    }
    copy(&mut b.mass, &a.keep_mass);
    copy(&mut b.node_mass, &a.keep_node_mass);
    std::mem::swap(&mut b.cell, &mut b.cell_1);
    std::mem::swap(&mut b.stress, &mut b.stress_1);
}

/// The Eulerian targets of the owned nodes into `node_1.x`: the initial
/// mesh for the nodes that return, their position for the others, each
/// move cut to `limit` times the node's shortest edge (to its six
/// neighbours). Returns whether every node reached its target.
pub fn eulerian_targets(b: &mut Block, a: &BlockAle, limit: f64) -> bool {
    let e = b.ext;
    let (_, ns) = strides(e);
    let n = [e.nx, e.ny, e.nz].map(|v| v as isize);
    let mut reached = true;
    let (x, x1) = (&b.node.x, &mut b.node_1.x);
    each([0; 3], n, |q| {
        let m = e.node(q[0], q[1], q[2]);
        let p = [x[0][m], x[1][m], x[2][m]];
        let t = if a.euler[m] {
            [a.initial[0][m], a.initial[1][m], a.initial[2][m]]
        } else {
            p
        };
        let dx = [t[0] - p[0], t[1] - p[1], t[2] - p[2]];
        let mut h2 = f64::INFINITY;
        for s in ns {
            for o in [m - s, m + s] {
                let l2 = (0..3).map(|d| (x[d][o] - p[d]).powi(2)).sum::<f64>();
                h2 = h2.min(l2);
            }
        }
        let d2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
        let limited = d2 > limit * limit * h2;
        let f = limit * (h2 / d2).sqrt();
        for d in 0..3 {
            x1[d][m] = if limited { p[d] + f * dx[d] } else { t[d] };
        }
        reached &= !limited;
    });
    reached
}

/// The planes of up to `N` arrays that one run of planes owns (an array a
/// block does not carry is empty), for [`on_planes`].
struct Slabs<'a, const N: usize> {
    k0: isize,
    s: [&'a mut [f64]; N],
}

impl<const N: usize> Planes for Slabs<'_, N> {
    fn split(self, n: usize, plane: usize) -> (Self, Self) {
        let at = n * plane;
        let mut lo: [&mut [f64]; N] = std::array::from_fn(|_| &mut [][..]);
        let mut hi: [&mut [f64]; N] = std::array::from_fn(|_| &mut [][..]);
        for (q, x) in self.s.into_iter().enumerate() {
            if !x.is_empty() {
                (lo[q], hi[q]) = x.split_at_mut(at);
            }
        }
        (
            Slabs { k0: self.k0, s: lo },
            Slabs {
                k0: self.k0 + n as isize,
                s: hi,
            },
        )
    }
}

/// Run `leaf(k, base, slices)` on every plane `k` of `k[0] ..= k[1]` of
/// `arrays` (storage arrays with `plane` entries per plane and `ng` ghost
/// planes), in parallel: `slices` are the arrays' entries of that plane,
/// storage index `base + l` at `l`. The results are combined by `join`,
/// left first, in a tree that depends on the plane count only (so on no
/// thread count).
fn on_planes<const N: usize, R: Send>(
    arrays: [&mut [f64]; N],
    plane: usize,
    ng: usize,
    k: [isize; 2],
    leaf: &(impl Fn(isize, usize, &mut [&mut [f64]; N]) -> R + Sync),
    join: &(impl Fn(R, R) -> R + Sync),
) -> R {
    let (lo, hi) = planes_range(plane, ng, k);
    let s = arrays.map(|a| if a.is_empty() { a } else { &mut a[lo..hi] });
    let planes = (k[1] - k[0] + 1) as usize;
    split_planes(
        Slabs { k0: k[0], s },
        planes,
        plane,
        &|mut o: Slabs<'_, N>| {
            let base = planes_range(plane, ng, [o.k0, o.k0]).0;
            leaf(o.k0, base, &mut o.s)
        },
        join,
    )
}

/// Nothing to combine.
fn none(_: (), _: ()) {}

/// The earlier of two planes' first faults.
fn first_of(a: Option<Fault>, b: Option<Fault>) -> Option<Fault> {
    a.or(b)
}

/// The transport volumes (eq. 13) of the faces the sweeps read: through
/// the low face of direction d of the cells −1 ..= n+1 along d and −1 ..= n
/// across, from the node positions `node.x` to the targets `node_1.x`; zero
/// next to a cell outside the level. Planes in parallel.
pub fn transport_volumes(b: &Block, a: &mut BlockAle) {
    let e = b.ext;
    let (cs, _) = strides(e);
    let n = [e.nx, e.ny, e.nz].map(|v| v as isize);
    let real = &a.real;
    for d in 0..3 {
        let mut lo = [-1; 3];
        let mut hi = n;
        hi[d] = n[d] + 1;
        lo[d] = -1;
        let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 1]| {
            each([lo[0], lo[1], k], [hi[0], hi[1], k], |c| {
                let s = e.cell(c[0], c[1], c[2]);
                let out = &mut o[0][s - base];
                if !(real[s] && real[s - cs[d]]) {
                    *out = 0.0;
                    return;
                }
                let corners = e.cell_nodes(c[0], c[1], c[2]);
                let bit = 1 << d;
                let p: Hex = std::array::from_fn(|q| {
                    let m = corners[q & !bit];
                    let from = if q & bit == 0 { &b.node.x } else { &b.node_1.x };
                    [from[0][m], from[1][m], from[2][m]]
                });
                *out = hex_volume(&p);
            });
        };
        let vol = &mut a.vol[d][..];
        on_planes([vol], e.cell_plane(), e.ng, [lo[2], hi[2]], &leaf, &none);
    }
}

/// The limited slope of `q` at `c` along stride `s`, a neighbour outside
/// the level counting as equal to the cell.
#[inline(always)]
fn cell_slope(q: &[f64], real: &[bool], c: usize, s: usize) -> f64 {
    let below = if real[c - s] { q[c] - q[c - s] } else { 0.0 };
    let above = if real[c + s] { q[c + s] - q[c] } else { 0.0 };
    monotonized_central(below, above)
}

/// The limited slope of `q` at node `m` along stride `s`.
#[inline(always)]
fn node_slope(q: &[f64], m: usize, s: usize) -> f64 {
    monotonized_central(q[m] - q[m - s], q[m + s] - q[m])
}

/// The history arrays a sweep carries, in flux order: s_xx, s_yy, s_xy,
/// s_yz, s_zx, εp, damage (empty where the block carries none).
fn histories(st: Option<&mut Stress>, damage: bool) -> [&mut [f64]; HISTORIES] {
    let mut out: [&mut [f64]; HISTORIES] = std::array::from_fn(|_| &mut [][..]);
    if let Some(st) = st {
        let [s0, s1, s2, s3, s4] = &mut st.s;
        let fields = [s0, s1, s2, s3, s4, &mut st.eps_p];
        for (o, f) in out.iter_mut().zip(fields) {
            *o = &mut f[..];
        }
        if damage {
            out[HISTORIES - 1] = &mut st.damage[..];
        }
    }
    out
}

/// One sweep along `d` (0, 1, 2 = x, y, z) of a block whose three ghost
/// layers are current and whose transport volumes are made
/// ([`transport_volumes`]): the interior cells take the face fluxes of the
/// sweep (volume, mass, energy, stress, εp, damage), the owned nodes the
/// dual fluxes (momentum), in place; each stage's planes in parallel.
/// Returns the first interior cell in storage order left without volume or
/// mass (the block is then part-way, for [`undo`]).
pub fn sweep(b: &mut Block, a: &mut BlockAle, d: usize) -> Option<Fault> {
    let e = b.ext;
    let (cs, ns) = strides(e);
    let n = [e.nx, e.ny, e.nz].map(|v| v as isize);
    let damage = carries_damage(b);
    let hist = if b.stress.is_some() {
        if damage { HISTORIES } else { HISTORIES - 1 }
    } else {
        0
    };
    let (sd, sn) = (cs[d], ns[d]);
    let (cp, np, ng) = (e.cell_plane(), e.node_plane(), e.ng);
    let BlockAle {
        vol,
        real,
        fm,
        fe,
        fh,
        nm,
        dual,
        fp,
        fk,
        dissipated,
        ..
    } = a;
    let (vol, real) = (&vol[d], &*real);
    // Face fluxes: faces −1 ..= n+1 along d, cells −1 ..= n across.
    {
        let mut lo = [-1; 3];
        let mut hi = n;
        hi[d] = n[d] + 1;
        lo[d] = -1;
        let c = &b.cell;
        let mass = &b.mass;
        let st = b.stress.as_ref();
        let fields: [&[f64]; HISTORIES] = std::array::from_fn(|k| match st {
            Some(st) if k < hist => match k {
                0..5 => &st.s[k][..],
                5 => &st.eps_p[..],
                _ => &st.damage[..],
            },
            _ => &[][..],
        });
        let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 2 + HISTORIES]| {
            each([lo[0], lo[1], k], [hi[0], hi[1], k], |q| {
                let s = e.cell(q[0], q[1], q[2]);
                let l = s - base;
                let f = vol[s];
                if f == 0.0 {
                    for out in o.iter_mut().take(2 + hist) {
                        out[l] = 0.0;
                    }
                    return;
                }
                let below = s - sd;
                let (from_hi, half) = upwind(f, c.volume[s], c.volume[below]);
                let donor = if from_hi { s } else { below };
                let rho = c.density[donor] + half * cell_slope(&c.density, real, donor, sd);
                let m = f * rho;
                let (from_hi_m, half_m) = upwind(m, mass[s], mass[below]);
                let donor_m = if from_hi_m { s } else { below };
                let en = c.energy[donor_m] + half_m * cell_slope(&c.energy, real, donor_m, sd);
                o[0][l] = m;
                o[1][l] = m * en;
                for (out, q) in o[2..].iter_mut().zip(fields).take(hist) {
                    out[l] = f * (q[donor] + half * cell_slope(q, real, donor, sd));
                }
            });
        };
        let [h0, h1, h2, h3, h4, h5, h6] = fh;
        let arrays = [
            &mut fm[..],
            &mut fe[..],
            &mut h0[..],
            &mut h1[..],
            &mut h2[..],
            &mut h3[..],
            &mut h4[..],
            &mut h5[..],
            &mut h6[..],
        ];
        on_planes(arrays, cp, ng, [lo[2], hi[2]], &leaf, &none);
    }
    // Nodal masses: nodes −1 ..= n+1 along d, the owned nodes across.
    {
        let mut lo = [0; 3];
        let mut hi = n;
        lo[d] = -1;
        hi[d] = n[d] + 1;
        let mass = &b.mass;
        let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 1]| {
            each([lo[0], lo[1], k], [hi[0], hi[1], k], |q| {
                let m = e.node(q[0], q[1], q[2]);
                let c0 = e.cell(q[0] - 1, q[1] - 1, q[2] - 1);
                let mut sum = 0.0;
                for k in 0..8 {
                    let c = c0 + (k & 1) * cs[0] + ((k >> 1) & 1) * cs[1] + (k >> 2) * cs[2];
                    if real[c] {
                        sum += 0.125 * mass[c];
                    }
                }
                o[0][m - base] = sum;
            });
        };
        on_planes([&mut nm[..]], np, ng, [lo[2], hi[2]], &leaf, &none);
    }
    // Dual fluxes between node a and a + 1 along d (a = −1 ..= n), the
    // owned nodes across: the mean of the eight cell-face mass fluxes
    // around the dual face.
    {
        let mut lo = [0; 3];
        let hi = n;
        lo[d] = -1;
        let (t, u) = ((d + 1) % 3, (d + 2) % 3);
        let (fm, nm, vel) = (&*fm, &*nm, &b.node.u);
        let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 5]| {
            each([lo[0], lo[1], k], [hi[0], hi[1], k], |q| {
                let m = e.node(q[0], q[1], q[2]);
                let l = m - base;
                // The cell whose low d-face is the dual face's low side, at
                // the node's transverse position (the cells −1, 0 across).
                let c = e.cell(q[0], q[1], q[2]);
                let mut g = 0.0;
                for off_d in [0, sd] {
                    for k in 0..4 {
                        let off = (k & 1) * cs[t] + (k >> 1) * cs[u];
                        g += fm[c + off_d - off];
                    }
                }
                let g = 0.125 * g;
                o[0][l] = g;
                if g == 0.0 {
                    for out in o[1..].iter_mut() {
                        out[l] = 0.0;
                    }
                    return;
                }
                let (from_hi, half) = upwind(g, nm[m + sn], nm[m]);
                let donor = if from_hi { m + sn } else { m };
                let mut ke = 0.0;
                for k in 0..3 {
                    let uf = vel[k][donor] + half * node_slope(&vel[k], donor, sn);
                    o[1 + k][l] = g * uf;
                    ke += uf * uf;
                }
                o[4][l] = g * 0.5 * ke;
            });
        };
        let [p0, p1, p2] = fp;
        let arrays = [
            &mut dual[..],
            &mut p0[..],
            &mut p1[..],
            &mut p2[..],
            &mut fk[..],
        ];
        on_planes(arrays, np, ng, [lo[2], hi[2]], &leaf, &none);
    }
    // Cells: histories by volume first, with the volumes before.
    let fault = {
        let (fm, fe, fh) = (&*fm, &*fe, &*fh);
        let c = &mut b.cell;
        let pressure = &c.pressure;
        let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 4 + HISTORIES]| {
            let mut fault = None;
            each([0, 0, k], [n[0] - 1, n[1] - 1, k], |q| {
                let s = e.cell(q[0], q[1], q[2]);
                let l = s - base;
                let above = s + sd;
                let v0 = o[0][l];
                let v1 = v0 + vol[above] - vol[s];
                let inv = 1.0 / v1;
                for (h, (kq, field)) in fh.iter().zip(o[4..].iter_mut().enumerate()).take(hist) {
                    let x = (v0 * field[l] + h[above] - h[s]) * inv;
                    field[l] = if kq >= 5 { x.max(0.0) } else { x };
                }
                let m0 = o[1][l];
                let m1 = m0 + fm[above] - fm[s];
                let e1 = (m0 * o[3][l] + fe[above] - fe[s]) / m1;
                let ok = v1 > 0.0 && m1 > 0.0 && v1.is_finite() && m1.is_finite();
                if !ok && fault.is_none() {
                    fault = Some(if v1 > 0.0 {
                        Fault::NonFinite {
                            cell: q,
                            energy: e1,
                            pressure: pressure[s],
                        }
                    } else {
                        Fault::NegativeVolume {
                            cell: q,
                            volume: v1,
                        }
                    });
                }
                o[0][l] = v1;
                o[1][l] = m1;
                o[2][l] = m1 / v1;
                o[3][l] = e1;
            });
            fault
        };
        let [h0, h1, h2, h3, h4, h5, h6] = histories(b.stress.as_mut(), damage);
        let arrays = [
            &mut c.volume[..],
            &mut b.mass[..],
            &mut c.density[..],
            &mut c.energy[..],
            h0,
            h1,
            h2,
            h3,
            h4,
            h5,
            h6,
        ];
        on_planes(arrays, cp, ng, [0, n[2] - 1], &leaf, &first_of)
    };
    // Nodes: momentum through the dual faces, the kinetic energy lost.
    {
        let (nm, dual, fp, fk) = (&*nm, &*dual, &*fp, &*fk);
        let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 4]| {
            each([0, 0, k], [n[0], n[1], k], |q| {
                let m = e.node(q[0], q[1], q[2]);
                let l = m - base;
                let m0 = nm[m];
                let m1 = m0 + dual[m] - dual[m - sn];
                if !(m1 > 0.0) {
                    return;
                }
                let inv = 1.0 / m1;
                let (mut before, mut after) = (0.0, 0.0);
                for kq in 0..3 {
                    let u0 = o[kq][l];
                    let u1 = (m0 * u0 + fp[kq][m] - fp[kq][m - sn]) * inv;
                    before += u0 * u0;
                    after += u1 * u1;
                    o[kq][l] = u1;
                }
                o[3][l] += 0.5 * m0 * before + fk[m] - fk[m - sn] - 0.5 * m1 * after;
            });
        };
        let [u0, u1, u2] = &mut b.node.u;
        let arrays = [&mut u0[..], &mut u1[..], &mut u2[..], &mut dissipated[..]];
        on_planes(arrays, np, ng, [0, n[2]], &leaf, &none);
    }
    fault
}

/// The end of a block's remap after its sweeps, the nodes at their new
/// positions and the cell masses of the ghost layer current: nodal masses,
/// the walls' zero velocities (what they take counted as dissipated), the
/// dissipated kinetic energy returned to the cells (`return_kinetic`),
/// volumes and densities from the new mesh, the return to the yield
/// surface, failure from the advected damage, the equation of state.
/// Returns the kinetic energy dissipated at the nodes the block counts, or
/// the first interior cell the state does not hold in.
pub fn finish(b: &mut Block, a: &mut BlockAle, return_kinetic: bool) -> Result<f64, Fault> {
    let e = b.ext;
    let n = [e.nx, e.ny, e.nz].map(|v| v as isize);
    b.update_node_mass();
    let mut sum = 0.0;
    each([0; 3], n, |q| {
        let m = e.node(q[0], q[1], q[2]);
        let fixed = b.prescribed_at(q);
        for (k, v) in fixed.into_iter().enumerate() {
            // Driven components are Lagrangian and set by the next step.
            if v == Some(0.0) {
                let u = b.node.u[k][m];
                a.dissipated[m] += 0.5 * b.node_mass[m] * u * u;
                b.node.u[k][m] = 0.0;
            }
        }
        if b.counts_node(q[0], q[1], q[2]) {
            sum += a.dissipated[m];
        }
    });
    // Each node's share of its dissipated energy per unit mass of its
    // cells (none for a node without mass), into `nm` (scratch now).
    for ((s, d), m) in a.nm.iter_mut().zip(&a.dissipated).zip(&b.node_mass) {
        *s = if return_kinetic && *m > 0.0 {
            d / (8.0 * m)
        } else {
            0.0
        };
    }
    // The cells, planes in parallel.
    let solid = b.stress.is_some();
    let (x, mass, share) = (&b.node.x, &b.mass, &a.nm);
    let (materials, material) = (&b.materials, &b.material);
    let leaf = |k: isize, base: usize, o: &mut [&mut [f64]; 13]| {
        let mut fault = None;
        each([0, 0, k], [n[0] - 1, n[1] - 1, k], |q| {
            let s = e.cell(q[0], q[1], q[2]);
            let l = s - base;
            let corners = e.cell_nodes(q[0], q[1], q[2]);
            let p: Hex = corners.map(|m| [x[0][m], x[1][m], x[2][m]]);
            let v = hex_volume(&p);
            if !(v > 0.0) {
                fault.get_or_insert(Fault::NegativeVolume { cell: q, volume: v });
                return;
            }
            o[0][l] = v;
            o[1][l] = mass[s] / v;
            if return_kinetic {
                let mut de = 0.0;
                for m in corners {
                    de += share[m];
                }
                o[2][l] += de;
            }
            let (rho, en) = (o[1][l], o[2][l]);
            let mat = &materials[material[s] as usize];
            let t_star = mat.thermal.map_or(0.0, |t| t.t_star(en));
            let mut broken = false;
            if solid {
                let eps = o[10][l];
                let h = mat.strength.hardening(eps);
                o[11][l] = h;
                broken = mat.failure.is_some() && failed(o[12][l]);
                if broken {
                    for c in 5..10 {
                        o[c][l] = 0.0;
                    }
                } else if mat.strength.has_stress() && h.is_finite() {
                    let y = mat.strength.quasi_static_flow_stress(eps, t_star);
                    let dev = crate::material::deviator3::Deviator3 {
                        xx: o[5][l],
                        yy: o[6][l],
                        xy: o[7][l],
                        yz: o[8][l],
                        zx: o[9][l],
                    };
                    let (two_j, lim) = (dev.contract(), 2.0 / 3.0 * y * y);
                    if two_j > lim && two_j > 0.0 {
                        // Paper step 4 / eq. 8: scale back to the yield surface.
                        let back = dev.scaled((lim / two_j).sqrt());
                        let comps = [back.xx, back.yy, back.xy, back.yz, back.zx];
                        for (c, v) in comps.into_iter().enumerate() {
                            o[5 + c][l] = v;
                        }
                    }
                }
            }
            let state = mat.eos.state(rho, en);
            let g43 = 4.0 * mat.strength.shear_modulus() / 3.0;
            let cs = (state.sound_speed2 + g43 / rho).sqrt();
            if !(en.is_finite() && state.pressure.is_finite() && cs.is_finite()) {
                fault.get_or_insert(Fault::NonFinite {
                    cell: q,
                    energy: en,
                    pressure: state.pressure,
                });
                return;
            }
            o[3][l] = match (broken, mat.failure) {
                (true, Some(f)) => f.failed_pressure(state.pressure),
                _ => state.pressure,
            };
            o[4][l] = cs;
        });
        fault
    };
    let c = &mut b.cell;
    let mut arrays: [&mut [f64]; 13] = std::array::from_fn(|_| &mut [][..]);
    arrays[0] = &mut c.volume[..];
    arrays[1] = &mut c.density[..];
    arrays[2] = &mut c.energy[..];
    arrays[3] = &mut c.pressure[..];
    arrays[4] = &mut c.sound_speed[..];
    if let Some(st) = b.stress.as_mut() {
        let [s0, s1, s2, s3, s4] = &mut st.s;
        for (o, f) in arrays[5..].iter_mut().zip([
            s0,
            s1,
            s2,
            s3,
            s4,
            &mut st.eps_p,
            &mut st.hardening,
            &mut st.damage,
        ]) {
            *o = &mut f[..];
        }
    }
    let fault = on_planes(
        arrays,
        e.cell_plane(),
        e.ng,
        [0, n[2] - 1],
        &leaf,
        &first_of,
    );
    match fault {
        Some(f) => Err(f),
        None => Ok(sum),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::hex::lagrange::Params;
    use crate::material::eos::IdealGas;
    use crate::material::{EosModel, StrengthModel};

    /// A block of `n³` cells of ideal gas on the unit cube, walls on every
    /// face, with ghost layers for the remap.
    fn gas_block(n: usize, init: impl Fn([f64; 3]) -> (f64, f64, [f64; 3])) -> Block {
        let ext = Extent3 {
            nx: n,
            ny: n,
            nz: n,
            ng: ALE_GHOSTS,
        };
        let gas = EosModel::IdealGas(IdealGas { gamma: 1.4 });
        Block::uniform_box(
            ext,
            [0.0; 3],
            [1.0; 3],
            [Face::Wall; 6],
            gas,
            StrengthModel::Fluid,
            init,
        )
    }

    /// A deterministic pseudo-random number in [−1, 1) from `k`.
    fn noise(k: u64) -> f64 {
        let mut x = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
        x ^= x >> 31;
        x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x ^= x >> 29;
        (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    #[test]
    fn the_six_transport_volumes_of_a_cell_change_it_by_eq_15() {
        // Interior nodes moved at random (a tenth of a cell), targets the
        // initial mesh: every interior cell's new volume is its old one
        // plus the transport volumes through its high faces minus those
        // through its low faces.
        let mut b = gas_block(5, |_| (1.0, 1.0, [0.0; 3]));
        let a_init = BlockAle::new(&b);
        let e = b.ext;
        let mut k = 0;
        each([1; 3], [4; 3], |q| {
            let m = e.node(q[0], q[1], q[2]);
            for d in 0..3 {
                k += 1;
                b.node.x[d][m] += 0.02 * noise(k);
            }
        });
        let mut a = a_init;
        let reached = eulerian_targets(&mut b, &a, 1.0);
        assert!(reached);
        transport_volumes(&b, &mut a);
        let (cs, _) = strides(e);
        let mut worst: f64 = 0.0;
        each([0; 3], [4; 3], |q| {
            let s = e.cell(q[0], q[1], q[2]);
            let hex = |x: &[Vec<f64>; 3]| {
                let p: Hex = e
                    .cell_nodes(q[0], q[1], q[2])
                    .map(|m| [x[0][m], x[1][m], x[2][m]]);
                hex_volume(&p)
            };
            let (v0, v1) = (hex(&b.node.x), hex(&b.node_1.x));
            let dv: f64 = (0..3).map(|d| a.vol[d][s + cs[d]] - a.vol[d][s]).sum();
            worst = worst.max((v0 + dv - v1).abs() / v1);
        });
        assert!(worst < 1e-14, "eq. 15 off by {worst:e}");
        // And a face that does not move sweeps nothing: the level's faces.
        for d in 0..3 {
            each([0; 3], [4; 3], |q| {
                if q[d] == 0 {
                    assert_eq!(a.vol[d][e.cell(q[0], q[1], q[2])], 0.0);
                }
            });
        }
    }

    /// A remap of `b` onto the initial mesh with the level driver's steps
    /// for one block: sweeps x, y, z, then the finish.
    fn remap_alone(b: &mut Block, a: &mut BlockAle) -> f64 {
        begin(b, a);
        b.fill_ghost_nodes();
        assert!(eulerian_targets(b, a, 0.5));
        transport_volumes(b, a);
        for d in 0..3 {
            b.fill_ghost_nodes();
            assert!(sweep(b, a, d).is_none());
        }
        std::mem::swap(&mut b.node.x, &mut b.node_1.x);
        finish(b, a, true).expect("a good remap")
    }

    #[test]
    fn a_remap_after_a_lagrange_step_conserves_mass_and_energy_and_returns_the_mesh() {
        // A blast in a closed box, one Lagrange step then one remap, three
        // times: mass to round-off, total energy to round-off (the kinetic
        // energy the momentum remap dissipates goes to the cells), the
        // mesh back where it started.
        let mut b = gas_block(6, |x| {
            let r2: f64 = x.iter().map(|c| (c - 0.5) * (c - 0.5)).sum();
            let e = if r2 < 0.04 { 10.0 } else { 1.0 };
            (1.0, e, [0.3 * x[1], -0.2 * x[2], 0.1 * x[0]])
        });
        let mut a = BlockAle::new(&b);
        let prm = Params::SCENE_DEFAULTS;
        let mass0 = b.total_mass();
        let (k0, i0) = b.energies();
        let mut dt = 0.2 * b.initial_dt(prm.cfl);
        let mut lost = 0.0;
        for _ in 0..3 {
            let lim = b.step(dt, &prm).expect("a good step");
            dt = lim.dt.min(dt);
            lost += remap_alone(&mut b, &mut a);
        }
        let mass1 = b.total_mass();
        assert!(((mass1 - mass0) / mass0).abs() < 1e-14, "{mass0} → {mass1}");
        let (k1, i1) = b.energies();
        let rel = ((k1 + i1) - (k0 + i0)).abs() / (k0 + i0);
        assert!(rel < 1e-14, "energy error {rel:e}");
        assert!(lost > 0.0, "the momentum remap dissipates: {lost}");
        for d in 0..3 {
            for (m, (&x, &x0)) in b.node.x[d].iter().zip(&a.initial[d]).enumerate() {
                let (i, j, k) = b.ext.node_ijk(m);
                if [i, j, k].iter().all(|&v| (0..=6).contains(&v)) {
                    assert_eq!(x, x0, "node {:?}", (i, j, k));
                }
            }
        }
    }

    #[test]
    fn a_uniform_state_translating_through_the_mesh_stays_uniform() {
        // Gas moving at v along x between two pistons that move with it,
        // walls across: each Lagrange step translates the block, each
        // remap brings the interior nodes back (the pistons' nodes are
        // driven, so Lagrangian) and must leave density, energy and
        // velocity as they were, to round-off.
        let v = 0.05;
        let ext = Extent3 {
            nx: 6,
            ny: 4,
            nz: 3,
            ng: ALE_GHOSTS,
        };
        let gas = EosModel::IdealGas(IdealGas { gamma: 1.4 });
        let mut faces = [Face::Wall; 6];
        faces[0] = Face::Piston(v);
        faces[1] = Face::Piston(-v);
        let mut b = Block::uniform_box(
            ext,
            [0.0; 3],
            [1.0, 0.5, 0.4],
            faces,
            gas,
            StrengthModel::Fluid,
            |_| (2.0, 3.0, [v, 0.0, 0.0]),
        );
        let mut a = BlockAle::new(&b);
        let prm = Params::SCENE_DEFAULTS;
        let dt = 0.5 * b.initial_dt(prm.cfl);
        let mass0 = b.total_mass();
        for _ in 0..4 {
            b.step(dt, &prm).expect("a good step");
            remap_alone(&mut b, &mut a);
        }
        let mut worst: f64 = 0.0;
        for (i, j, k) in b.interior() {
            let s = b.ext.cell(i, j, k);
            worst = worst
                .max((b.cell.density[s] / 2.0 - 1.0).abs())
                .max((b.cell.energy[s] / 3.0 - 1.0).abs());
        }
        for (i, j, k) in b.owned_nodes() {
            let m = b.ext.node(i, j, k);
            worst = worst
                .max((b.node.u[0][m] / v - 1.0).abs())
                .max(b.node.u[1][m].abs())
                .max(b.node.u[2][m].abs());
            if (1..6).contains(&i) {
                assert!((b.node.x[0][m] - a.initial[0][m]).abs() < 1e-15);
            }
        }
        // Measured 1.9e-14 after four steps: the transport volumes are
        // differences of positions (round-off of the cell size).
        assert!(worst < 5e-14, "uniform state changed by {worst:e}");
        assert!((b.total_mass() / mass0 - 1.0).abs() < 1e-14);
    }
}
