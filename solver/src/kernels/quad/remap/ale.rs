//! ALE on one patch (paper §3, eq. 12–15): after a committed Lagrange step,
//! the nodes move to a better mesh (equipotential relaxation, or back to the
//! initial mesh in Eulerian mode) and the solution is remapped onto it. This
//! module holds what one patch computes (its setup, targets, transport
//! volumes and the finish after the sweeps); `amr::remap` runs them over a
//! level and a hierarchy, with the ghost exchanges between them.
//!
//! The remap is conservative and second order, directionally split: a sweep
//! along i, then one along j (the order alternates from remap to remap). Each
//! sweep moves, through the faces of that direction, the edge transport
//! volumes F of eq. 13–15 (computed once from the old and new node
//! positions, so the two sweeps together change every cell volume by exactly
//! eq. 15), the mass F ρ_f, the internal energy M e_f (by mass), the
//! deviatoric stress and εp by volume (eq. 14), and on the dual mesh the
//! nodal momentum G u_f, with G the dual mass fluxes built from the cell-edge
//! mass fluxes so that the nodal masses stay the quarter sums of the cell
//! masses. Face values are upwind of the flux with limited slopes (MUSCL,
//! Colella's formulation with van Leer's monotonized central limiter). After the sweeps the stress is returned
//! to the yield surface (paper step 4) and the pressure and sound speed come
//! from the equation of state (step 5).
//!
//! The kinetic energy the momentum remap dissipates is computed node by node
//! from the same face values (½ m u² before, plus the kinetic-energy fluxes,
//! minus ½ m u² after; its sum over the level is exactly the loss) and is
//! either returned to the surrounding cells' internal energy, so that total
//! energy is conserved to round-off, or reported.
//!
//! Ghosts: the patches carry three ghost layers for ALE, so that every flux a
//! patch computes for its own cells and nodes is computed from the same data,
//! in the same order, as the neighbour that shares it; ghost values are
//! refreshed between the sweeps. Cells beyond a physical face are not real:
//! no flux crosses a face next to one, so material never leaves the domain.
//! Nodes on a wall slide along it; nodes on a free surface slide along the
//! surface's polyline in relaxation mode (the surface cells' volumes then
//! follow the new mesh: mass and energy stay exact, the density adjusts by
//! the sliver the chord cuts); driven faces, corners and material interfaces
//! stay Lagrangian, so material never crosses an interface. In Eulerian
//! mode a free face is open: its nodes return to the initial mesh and the
//! mirrored ghost states beyond it flow in or out (the caller tallies what
//! crosses).

use super::state::{Mobility, PatchAle, SlopeRows};
use super::swept::swept;

use crate::bc::{Along, Constraint, Drive, FaceFill};

use crate::boxes::{Domain, IBox};

use crate::kernels::quad::lagrange::accelerate::update_nodal_mass;

use crate::kernels::quad::lagrange::cells::{CellFault, Fault};

use crate::material::{Deviator, Eos, EosModel, Material};

use crate::mesh::chunk::{finite, store};

use crate::mesh::patch::Patch;

/// Ghost layers a level needs for ALE.
pub const ALE_GHOSTS: usize = 3;

/// Set up the ALE data `a` of patch `p`: real and fluxed cells, node
/// mobilities (from its `constraints` and materials), the initial mesh and
/// the scratch. Returns whether the patch has open faces (Eulerian mode:
/// free faces let material in and out).
pub fn prepare_patch(
    p: &Patch,
    constraints: &[Constraint],
    a: &mut PatchAle,
    domain: &Domain<2>,
    faces: &[FaceFill; 4],
    eulerian: bool,
) -> bool {
    let ext = p.ext;
    let g = ext.ng as isize;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let mut real = vec![false; ext.cell_len()];
    let mut fluxed = vec![false; ext.cell_len()];
    let mut open = false;
    for j in -g..ny + g {
        for i in -g..nx + g {
            let gl = p.global(i, j);
            let c = ext.cell(i, j);
            real[c] = (0..2).all(|d| {
                domain.periodic[d] || (gl[d] >= domain.cells.lo[d] && gl[d] <= domain.cells.hi[d])
            });
            // Beyond open faces only: every face the cell lies beyond is free.
            let beyond_open = (0..2).all(|d| {
                domain.periodic[d]
                    || (gl[d] >= domain.cells.lo[d] && gl[d] <= domain.cells.hi[d])
                    || (gl[d] < domain.cells.lo[d] && faces[2 * d].is_open())
                    || (gl[d] > domain.cells.hi[d] && faces[2 * d + 1].is_open())
            });
            fluxed[c] = real[c] || (eulerian && beyond_open);
            open |= fluxed[c] && !real[c];
        }
    }
    // A node on face d at global index gl: whether that face is free.
    let free_face = |d: usize, gl: [i64; 2]| {
        let side = usize::from(gl[d] != domain.cells.lo[d]);
        faces[2 * d + side] == FaceFill::Free
    };
    let fills = faces;
    let mut mobility = vec![Mobility::Lagrangian; ext.node_len()];
    // Eulerian return: every node without a driven, fixed or curved
    // constraint and off material interfaces (walls and the axis keep their
    // normal coordinate, which the initial mesh shares).
    let mut euler = vec![false; ext.node_len()];
    // The constraints of each constrained node (one pass over the list, not
    // one per node).
    let mut by_node: std::collections::HashMap<usize, Vec<&Constraint>> =
        std::collections::HashMap::new();
    for c in constraints {
        by_node.entry(c.node).or_default().push(c);
    }
    for j in 0..=ny {
        for i in 0..=nx {
            let n = ext.node(i, j);
            let gl = p.global(i, j);
            let faces: Vec<usize> = (0..2)
                .filter(|&d| {
                    !domain.periodic[d]
                        && (gl[d] == domain.cells.lo[d] || gl[d] == domain.cells.hi[d] + 1)
                })
                .collect();
            let cells = [(i - 1, j - 1), (i, j - 1), (i, j), (i - 1, j)];
            let mats: Vec<u16> = cells
                .iter()
                .filter(|&&(ci, cj)| real[ext.cell(ci, cj)])
                .map(|&(ci, cj)| p.cell.material[ext.cell(ci, cj)])
                .collect();
            let interface = mats.windows(2).any(|w| w[0] != w[1]);
            let cons = by_node.get(&n).map_or(&[][..], Vec::as_slice);
            let wall_like = |c: &&Constraint| c.along == Along::Fixed && c.drive == Drive::Zero;
            // Inflow faces move their nodes with the inflow in the Lagrange
            // step; the return brings them back and fluxes the state in.
            let inflow_face = faces.iter().any(|&d| {
                let side = usize::from(gl[d] != domain.cells.lo[d]);
                matches!(fills[2 * d + side], FaceFill::Inflow(_))
            });
            euler[n] =
                !interface && (inflow_face || (cons.len() <= 1 && cons.iter().all(wall_like)));
            mobility[n] = if interface {
                Mobility::Lagrangian
            } else {
                match faces.as_slice() {
                    [] if cons.is_empty() => Mobility::Free,
                    [d] => match cons {
                        [c] if wall_like(c) && c.n[*d] == 1.0 && c.n[1 - *d] == 0.0 => {
                            if *d == 0 {
                                Mobility::KeepX
                            } else {
                                Mobility::KeepY
                            }
                        }
                        [] if free_face(*d, gl) => {
                            if *d == 0 {
                                Mobility::SurfaceJ
                            } else {
                                Mobility::SurfaceI
                            }
                        }
                        _ => Mobility::Lagrangian,
                    },
                    _ => Mobility::Lagrangian,
                }
            };
        }
    }
    // The Eulerian return's selections and the initial mesh it returns to
    // exist in Eulerian mode only; the relaxations' targets (`tx`, `ty`)
    // are made by the relaxations that use them.
    a.take = [Mobility::KeepX, Mobility::KeepY].map(|keep| {
        if !eulerian {
            return Vec::new();
        }
        let mut t = vec![0.0; ext.node_len()];
        for j in 0..=ny {
            for i in 0..=nx {
                let n = ext.node(i, j);
                if euler[n] && mobility[n] != keep {
                    t[n] = 1.0;
                }
            }
        }
        t
    });
    a.real = real;
    a.nodal_weight = fluxed.iter().map(|&f| if f { 0.25 } else { 0.0 }).collect();
    a.fluxed = fluxed;
    a.euler = euler;
    a.mobility = mobility;
    if eulerian {
        a.x_ref.clone_from(&p.node.x_0);
        a.y_ref.clone_from(&p.node.y_0);
    } else {
        (a.x_ref, a.y_ref) = (Vec::new(), Vec::new());
    }
    let (cl, nl) = (ext.cell_len(), ext.node_len());
    a.vol = [vec![0.0; cl], vec![0.0; cl]];
    a.spare_mass = vec![0.0; cl];
    // Rows of faces and dual faces run along i in both sweeps.
    let row = ext.node_stride();
    a.slopes = std::array::from_fn(|_| SlopeRows::new(row));
    // The fluxes and nodal masses of a sweep are lent by the sweeping
    // thread (see `sweep::sweep`).
    a.dissipated = vec![0.0; nl];
    a.share = vec![0.0; nl];
    (a.tx, a.ty) = (Vec::new(), Vec::new());
    open
}

/// The largest cell distortion of the patch: 1 − the smallest sine of a
/// corner angle over its interior cells (0 for rectangles, ≥ 1 for a
/// degenerate or inverted corner).
pub fn patch_distortion(p: &Patch) -> f64 {
    let ext = p.ext;
    let mut worst: f64 = 0.0;
    for j in 0..ext.ny as isize {
        for i in 0..ext.nx as isize {
            let q = ext.cell_nodes(i, j).map(|n| [p.node.x_0[n], p.node.y_0[n]]);
            worst = worst.max(super::relax::corner_distortion(&q));
        }
    }
    worst
}

/// Mark in `ale.pinned` the nodes of a patch that the levels around it
/// place: its coarse–fine interface nodes, and the nodes of the region a
/// finer level covers (`finer`: its boxes coarsened to this level), edge
/// included (storage reused from call to call).
pub fn pin_nodes(p: &Patch, a: &mut PatchAle, finer: &[IBox<2>]) {
    let ext = p.ext;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let (lo, grown) = (p.cells.lo, p.cells.grow(1));
    let pinned = &mut a.pinned;
    pinned.clear();
    pinned.resize(ext.node_len(), false);
    for &n in &p.interface {
        pinned[n] = true;
    }
    for b in finer {
        let Some(o) = b.intersect(&grown) else {
            continue;
        };
        for g in o.nodes().iter() {
            let (i, j) = ((g[0] - lo[0]) as isize, (g[1] - lo[1]) as isize);
            if (0..=nx).contains(&i) && (0..=ny).contains(&j) {
                pinned[ext.node(i, j)] = true;
            }
        }
    }
}

/// The fine mesh interpolated from the coarse cells into `ale.tx`, `ale.ty`
/// (every node of the patch; those that must stay keep their position).
/// The patch is a union of whole coarse cells, so the corners of every
/// node's coarse cell are nodes of the patch. Returns whether a node moves.
pub fn interpolated_targets(p: &Patch, a: &mut PatchAle, r: i64, finer: &[IBox<2>]) -> bool {
    let ext = p.ext;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let ri = r as isize;
    pin_nodes(p, a, finer);
    let fixed = &a.pinned;
    let (x, y) = (&p.node.x_0, &p.node.y_0);
    let (tx, ty) = (&mut a.tx, &mut a.ty);
    tx.clone_from(x);
    ty.clone_from(y);
    let mut moves = false;
    // The coarse cell of local node index i along a direction of n cells:
    // its low corner and the fraction across it.
    let corner = |i: isize, n: isize| {
        let k = i.rem_euclid(ri);
        if k == 0 && i == n {
            (i - ri, 1.0)
        } else {
            (i - k, k as f64 / r as f64)
        }
    };
    for j in 0..=ny {
        for i in 0..=nx {
            let n = ext.node(i, j);
            let mob = a.mobility[n];
            if fixed[n] || !matches!(mob, Mobility::Free | Mobility::KeepX | Mobility::KeepY) {
                continue;
            }
            let ((i0, s), (j0, t)) = (corner(i, nx), corner(j, ny));
            if (i - i0) % ri == 0 && (j - j0) % ri == 0 {
                continue;
            }
            let q = [
                ext.node(i0, j0),
                ext.node(i0 + ri, j0),
                ext.node(i0 + ri, j0 + ri),
                ext.node(i0, j0 + ri),
            ];
            let w = [(1.0 - s) * (1.0 - t), s * (1.0 - t), s * t, (1.0 - s) * t];
            let bx: f64 = (0..4).map(|k| w[k] * x[q[k]]).sum();
            let by: f64 = (0..4).map(|k| w[k] * y[q[k]]).sum();
            // Wall nodes keep their normal coordinate exactly.
            if mob != Mobility::KeepX {
                tx[n] = bx;
            }
            if mob != Mobility::KeepY {
                ty[n] = by;
            }
            moves |= tx[n] != x[n] || ty[n] != y[n];
        }
    }
    moves
}

/// The Eulerian targets of a patch's nodes into `x_1`, `y_1`, limited as
/// [`limit_motion`] limits them, in one pass: each coordinate the node
/// returns (`PatchAle::take`) goes back to the initial mesh, the others
/// stay; ghost nodes stay (the exchange then fills the same-level ones).
/// Returns whether all were in reach.
#[inline(never)]
pub fn eulerian_targets(p: &mut Patch, a: &PatchAle, limit: f64) -> bool {
    let ext = p.ext;
    assert!(
        a.x_ref.len() == ext.node_len(),
        "an Eulerian return on a patch prepared for relaxation"
    );
    let ny = ext.ny as isize;
    let (s, len) = (ext.node_stride(), ext.nx + 1);
    let nf = &mut p.node;
    // Ghost nodes stay where they are.
    let first = ext.node(0, 0);
    super::sweep::copy_ring(first, s, len, ext.ny + 1, &nf.x_0, &mut nf.x_1);
    super::sweep::copy_ring(first, s, len, ext.ny + 1, &nf.y_0, &mut nf.y_1);
    let mut reached = true;
    for j in 0..=ny {
        let c = ext.node(0, j);
        // The node and its four neighbours (E, W, N, S) along the row.
        let x0 = [c, c + 1, c - 1, c + s, c - s].map(|o| &nf.x_0[o..][..len]);
        let y0 = [c, c + 1, c - 1, c + s, c - s].map(|o| &nf.y_0[o..][..len]);
        let (tkx, tky) = (&a.take[0][c..][..len], &a.take[1][c..][..len]);
        let (rx, ry) = (&a.x_ref[c..][..len], &a.y_ref[c..][..len]);
        let x1 = &mut nf.x_1[c..][..len];
        let y1 = &mut nf.y_1[c..][..len];
        // As in `limit_motion`, from the targets selected (not branched on,
        // so the row compiles to vector code).
        for k in 0..len {
            let tx = std::hint::select_unpredictable(tkx[k] != 0.0, rx[k], x0[0][k]);
            let ty = std::hint::select_unpredictable(tky[k] != 0.0, ry[k], y0[0][k]);
            let (limited, f, dx, dy) = limit_factor(&x0, &y0, k, tx, ty, limit);
            x1[k] = std::hint::select_unpredictable(limited, x0[0][k] + f * dx, tx);
            y1[k] = std::hint::select_unpredictable(limited, y0[0][k] + f * dy, ty);
            reached &= !limited;
        }
    }
    reached
}

/// One Jacobi sweep of equipotential smoothing of the patch nodes' `x_1`,
/// `y_1` ([`super::relax::winslow_point`]); wall nodes smooth their
/// tangential coordinate only, free-surface nodes slide along the surface.
#[inline(never)]
pub fn winslow(p: &mut Patch, a: &mut PatchAle) {
    let ext = p.ext;
    let s = ext.node_stride();
    let (x, y) = (&p.node.x_1, &p.node.y_1);
    let (tx, ty) = (&mut a.tx, &mut a.ty);
    // Made on first use (ghost nodes: never read).
    tx.resize(ext.node_len(), 0.0);
    ty.resize(ext.node_len(), 0.0);
    for j in 0..=ext.ny as isize {
        for i in 0..=ext.nx as isize {
            let c = ext.node(i, j);
            tx[c] = x[c];
            ty[c] = y[c];
            if a.pinned.get(c).copied().unwrap_or(false) {
                continue;
            }
            match a.mobility[c] {
                Mobility::Lagrangian => {}
                Mobility::KeepX => ty[c] = 0.5 * (y[c - s] + y[c + s]),
                Mobility::KeepY => tx[c] = 0.5 * (x[c - 1] + x[c + 1]),
                Mobility::SurfaceI | Mobility::SurfaceJ => {
                    let o = if a.mobility[c] == Mobility::SurfaceI {
                        1
                    } else {
                        s
                    };
                    [tx[c], ty[c]] =
                        along_surface([x[c - o], y[c - o]], [x[c], y[c]], [x[c + o], y[c + o]]);
                }
                Mobility::Free => {
                    let at = |k: usize| [x[k], y[k]];
                    let (e, w, n, so) = (c + 1, c - 1, c + s, c - s);
                    let nb = [
                        at(e),
                        at(w),
                        at(n),
                        at(so),
                        at(n + 1),
                        at(n - 1),
                        at(so + 1),
                        at(so - 1),
                    ];
                    if let Some([px, py]) = super::relax::winslow_point(&nb) {
                        tx[c] = px;
                        ty[c] = py;
                    }
                }
            }
        }
    }
    for j in 0..=ext.ny as isize {
        for i in 0..=ext.nx as isize {
            let c = ext.node(i, j);
            p.node.x_1[c] = tx[c];
            p.node.y_1[c] = ty[c];
        }
    }
}

/// The point halfway along the polyline a → c → b: a free-surface node
/// evens out its two boundary edges without leaving the surface.
fn along_surface(a: [f64; 2], c: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let la = (c[0] - a[0]).hypot(c[1] - a[1]);
    let lb = (b[0] - c[0]).hypot(b[1] - c[1]);
    let half = 0.5 * (la + lb);
    if !(half > 0.0) {
        return c;
    }
    if la < half {
        // On c → b, at (half − la) from c.
        let f = (half - la) / lb;
        [c[0] + f * (b[0] - c[0]), c[1] + f * (b[1] - c[1])]
    } else {
        let f = half / la;
        [a[0] + f * (c[0] - a[0]), a[1] + f * (c[1] - a[1])]
    }
}

/// Pull each patch node's target back towards its position so it moves at
/// most `limit` times its shortest edge. Returns whether all were in reach.
#[inline(never)]
pub fn limit_motion(p: &mut Patch, limit: f64) -> bool {
    let ext = p.ext;
    let s = ext.node_stride();
    let nf = &mut p.node;
    let len = ext.nx + 1;
    let mut reached = true;
    for j in 0..=ext.ny as isize {
        let c = ext.node(0, j);
        // The node and its four neighbours (E, W, N, S) along the row.
        let x0 = [c, c + 1, c - 1, c + s, c - s].map(|o| &nf.x_0[o..][..len]);
        let y0 = [c, c + 1, c - 1, c + s, c - s].map(|o| &nf.y_0[o..][..len]);
        let x1 = &mut nf.x_1[c..][..len];
        let y1 = &mut nf.y_1[c..][..len];
        for k in 0..len {
            let (tx, ty) = (x1[k], y1[k]);
            let (limited, f, dx, dy) = limit_factor(&x0, &y0, k, tx, ty, limit);
            x1[k] = std::hint::select_unpredictable(limited, x0[0][k] + f * dx, tx);
            y1[k] = std::hint::select_unpredictable(limited, y0[0][k] + f * dy, ty);
            reached &= !limited;
        }
    }
    reached
}

/// Whether node `k` of a row, moving to (`tx`, `ty`), goes further than
/// `limit` times its shortest edge, the fraction `f` of its move (dx, dy)
/// it may make if so, and that move: `x0`, `y0` are the row's positions
/// and its east, west, north and south neighbours'.
#[inline(always)]
fn limit_factor(
    x0: &[&[f64]; 5],
    y0: &[&[f64]; 5],
    k: usize,
    tx: f64,
    ty: f64,
    limit: f64,
) -> (bool, f64, f64, f64) {
    let (dx, dy) = (tx - x0[0][k], ty - y0[0][k]);
    // Squared lengths; a node that does not move is never limited.
    let mut h2 = f64::INFINITY;
    for o in 1..5 {
        let (ex, ey) = (x0[o][k] - x0[0][k], y0[o][k] - y0[0][k]);
        h2 = h2.min(ex * ex + ey * ey);
    }
    let d2 = dx * dx + dy * dy;
    (d2 > limit * limit * h2, limit * (h2 / d2).sqrt(), dx, dy)
}

/// [`fluxes`] on one patch, the geometry chosen at compile time. A row runs
/// in chunks whose inputs are sliced to the chunk and whose results go
/// through a local buffer, so the loop compiles to vector code (with the
/// twelve node rows and two outputs as slices, the run-time overlap checks
/// alone exceed what the compiler will emit).
#[inline(never)]
pub fn patch_fluxes<const RZ: bool>(p: &Patch, a: &mut PatchAle) {
    const CHUNK: usize = 64;
    let ext = p.ext;
    let g = ext.ng as isize;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let (cs, ns) = (ext.cell_stride(), ext.node_stride());
    let nf = &p.node;
    let [fi, fj] = &mut a.vol;
    let real = &a.fluxed;
    let len = (nx + 2 * g - 2) as usize;
    // The loop below writes every cell but the outermost ghost ring; the
    // ring's fluxes are zero (only it, not the whole array, is cleared).
    for v in [&mut *fi, &mut *fj] {
        let (first, last) = (ext.cell(-g, -g), ext.cell(-g, ny + g - 1));
        v[first..first + cs].fill(0.0);
        v[last..last + cs].fill(0.0);
        for j in 1 - g..ny + g - 1 {
            v[ext.cell(-g, j)] = 0.0;
            v[ext.cell(nx + g - 1, j)] = 0.0;
        }
    }
    let [x0, y0, x1, y1] = [&nf.x_0, &nf.y_0, &nf.x_1, &nf.y_1];
    let (mut out_i, mut out_j) = ([0.0; CHUNK], [0.0; CHUNK]);
    fn r(v: &[f64], s: usize, m: usize) -> &[f64] {
        &v[s..][..m]
    }
    for j in 1 - g..ny + g - 1 {
        let (c, n) = (ext.cell(1 - g, j), ext.node(1 - g, j));
        let mut k0 = 0;
        while k0 < len {
            let m = CHUNK.min(len - k0);
            let (c, n) = (c + k0, n + k0);
            // Node (i, j), its east neighbour (i+1, j) and north one (i, j+1).
            let (x0a, x0e, x0n) = (r(x0, n, m), r(x0, n + 1, m), r(x0, n + ns, m));
            let (y0a, y0e, y0n) = (r(y0, n, m), r(y0, n + 1, m), r(y0, n + ns, m));
            let (x1a, x1e, x1n) = (r(x1, n, m), r(x1, n + 1, m), r(x1, n + ns, m));
            let (y1a, y1e, y1n) = (r(y1, n, m), r(y1, n + 1, m), r(y1, n + ns, m));
            let (here, west, south) = (&real[c..][..m], &real[c - 1..][..m], &real[c - cs..][..m]);
            let (oi, oj) = (&mut out_i[..m], &mut out_j[..m]);
            for k in 0..m {
                let (a0, a1) = ([x0a[k], y0a[k]], [x1a[k], y1a[k]]);
                // Edge from node (i, j) up to (i, j+1): positive towards +i.
                let vi = -swept(a0, [x0n[k], y0n[k]], a1, [x1n[k], y1n[k]], RZ);
                // Edge from node (i, j) to (i+1, j): positive towards +j.
                let vj = swept(a0, [x0e[k], y0e[k]], a1, [x1e[k], y1e[k]], RZ);
                oi[k] = if here[k] & west[k] { vi } else { 0.0 };
                oj[k] = if here[k] & south[k] { vj } else { 0.0 };
            }
            store(&mut fi[c..][..m], &out_i);
            store(&mut fj[c..][..m], &out_j);
            k0 += m;
        }
    }
}

/// After the sweeps: volumes from the new mesh, the velocity `constraints`,
/// the kinetic energy returned (`return_kinetic`), the stress returned to
/// the yield surface, and the derived fields from the equation of state.
#[inline(never)]
pub fn finish(
    p: &mut Patch,
    constraints: &[Constraint],
    a: &mut PatchAle,
    materials: &[Material],
    return_kinetic: bool,
    rz: bool,
) -> Option<Fault> {
    let ext = p.ext;
    // Node masses from the remapped cell masses (the active cells: on a
    // fine level, not the coarse cells beyond its interface).
    update_nodal_mass(p);
    let nodes = &mut p.node;
    let cell = &mut p.cell;
    // Velocity constraints (walls, axis) hold after the remap; what
    // projecting them out removes counts as dissipated.
    for c in constraints {
        let n = c.node;
        let normal = match c.along {
            Along::Fixed => c.n,
            Along::Radial | Along::Circle(_) => {
                let (x, y) = (nodes.x_0[n], nodes.y_0[n]);
                let l = x.hypot(y);
                [x / l, y / l]
            }
        };
        let value = match c.drive {
            Drive::Zero => 0.0,
            // A driven node is Lagrangian: keep the component it had.
            Drive::Table(_) => continue,
        };
        let (u, v) = (nodes.u_0[n], nodes.v_0[n]);
        let un = u * normal[0] + v * normal[1] - value;
        let (u1, v1) = (u - un * normal[0], v - un * normal[1]);
        let m = nodes.mass[n];
        a.dissipated[n] += 0.5 * m * (u * u + v * v - u1 * u1 - v1 * v1);
        nodes.u_0[n] = u1;
        nodes.v_0[n] = v1;
    }
    // Each node's share of its dissipated kinetic energy for each of its
    // four cells (none for a node without mass).
    let share = &mut a.share;
    if return_kinetic {
        for ((s, d), m) in share.iter_mut().zip(&a.dissipated).zip(&nodes.mass) {
            *s = if *m > 0.0 { d / (4.0 * m) } else { 0.0 };
        }
    }
    let mut fault = None;
    for run in &p.runs {
        let m = &materials[run.material as usize];
        // The run with the model's equation of state monomorphised.
        macro_rules! with {
            ($eos:expr) => {
                finish_run(
                    ext,
                    *run,
                    $eos,
                    m,
                    &a.share,
                    return_kinetic,
                    rz,
                    nodes,
                    cell,
                )
            };
        }
        let f = match &m.eos {
            EosModel::Linear(e) => with!(e),
            EosModel::MieGruneisen(e) => with!(e),
            EosModel::IdealGas(e) => with!(e),
        };
        if fault.is_none() {
            fault = f;
        }
    }
    fault
}

/// [`finish_run`] for a fluid on a patch without strength fields, over the
/// run as slices (vector code): the same values, the first fault found
/// afterwards (the patch is then discarded).
#[allow(clippy::too_many_arguments)]
fn finish_fluid_run<E: Eos, const RZ: bool>(
    ext: crate::mesh::patch::Extent,
    run: crate::mesh::patch::MaterialRun,
    eos: &E,
    share: &[f64],
    return_kinetic: bool,
    nodes: &crate::mesh::patch::NodeFields,
    cell: &mut crate::mesh::patch::CellFields,
) -> Option<Fault> {
    let j = run.j;
    let len = (run.i1 - run.i0 + 1) as usize;
    let (sa, sb) = (ext.node(run.i0, j), ext.node(run.i0, j + 1));
    let c0 = ext.cell(run.i0, j);
    // In chunks whose inputs are sliced to the chunk and whose results go
    // through local buffers: vector code (with the five output slices the
    // run-time overlap checks exceed what the compiler will emit).
    const CHUNK: usize = 32;
    let [
        mut volume,
        mut density,
        mut energy,
        mut pressure,
        mut sound_speed,
    ] = [[0.0; CHUNK]; 5];
    fn rows(v: &[f64], sa: usize, sb: usize, len: usize) -> [&[f64]; 2] {
        [&v[sa..][..len], &v[sb..][..len]]
    }
    let mut bad = false;
    let mut k0 = 0;
    while k0 < len {
        let m = CHUNK.min(len - k0);
        let (sa, sb, c) = (sa + k0, sb + k0, c0 + k0);
        let (x, y) = (
            rows(&nodes.x_0, sa, sb, m + 1),
            rows(&nodes.y_0, sa, sb, m + 1),
        );
        let sh = rows(share, sa, sb, m + 1);
        let mass = &cell.mass[c..][..m];
        let e0 = &cell.energy_0[c..][..m];
        let (vo, de, en, pr, so) = (
            &mut volume[..m],
            &mut density[..m],
            &mut energy[..m],
            &mut pressure[..m],
            &mut sound_speed[..m],
        );
        let mut bad_chunk = false;
        for k in 0..m {
            // SW, SE, NE, NW as `Extent::cell_nodes`.
            let pts = [
                [x[0][k], y[0][k]],
                [x[0][k + 1], y[0][k + 1]],
                [x[1][k + 1], y[1][k + 1]],
                [x[1][k], y[1][k]],
            ];
            let v = super::swept::measure(&pts, RZ);
            let rho = mass[k] / v;
            let mut e = e0[k];
            if return_kinetic {
                let mut d = 0.0;
                for s in [sh[0][k], sh[0][k + 1], sh[1][k + 1], sh[1][k]] {
                    d += s;
                }
                e += d;
            }
            let st = eos.state(rho, e);
            let cs = st.sound_speed2.sqrt();
            bad_chunk |= !(v > 0.0 && finite(st.pressure) && finite(cs));
            vo[k] = v;
            de[k] = rho;
            en[k] = e;
            pr[k] = st.pressure;
            so[k] = cs;
        }
        store(&mut cell.volume_0[c..][..m], &volume);
        store(&mut cell.density_0[c..][..m], &density);
        store(&mut cell.energy_0[c..][..m], &energy);
        store(&mut cell.pressure_0[c..][..m], &pressure);
        store(&mut cell.sound_speed_0[c..][..m], &sound_speed);
        bad |= bad_chunk;
        k0 += m;
    }
    let volume = &cell.volume_0[c0..][..len];
    let energy = &cell.energy_0[c0..][..len];
    let pressure = &cell.pressure_0[c0..][..len];
    let sound_speed = &cell.sound_speed_0[c0..][..len];
    if !bad {
        return None;
    }
    (0..len).find_map(|k| {
        let (v, e, p) = (volume[k], energy[k], pressure[k]);
        let kind = if !(v > 0.0) {
            CellFault::Volume(v)
        } else if !(p.is_finite() && sound_speed[k].is_finite()) {
            if e.is_finite() {
                CellFault::NonFinite("pressure", p)
            } else {
                CellFault::NonFinite("energy", e)
            }
        } else {
            return None;
        };
        Some(Fault {
            i: run.i0 + k as isize,
            j,
            kind,
        })
    })
}

/// The cell part of [`finish`] on one material run (the equation of state
/// monomorphised): volume and density from the new mesh, the kinetic energy
/// returned from the nodes' `share`, the return to the yield surface, the
/// pressure (with failure) and sound speed.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn finish_run<E: Eos>(
    ext: crate::mesh::patch::Extent,
    run: crate::mesh::patch::MaterialRun,
    eos: &E,
    m: &Material,
    share: &[f64],
    return_kinetic: bool,
    rz: bool,
    nodes: &crate::mesh::patch::NodeFields,
    cell: &mut crate::mesh::patch::CellFields,
) -> Option<Fault> {
    let j = run.j;
    let g4 = 4.0 * m.strength.shear_modulus();
    if cell.strength.is_none() && g4 == 0.0 {
        return if rz {
            finish_fluid_run::<E, true>(ext, run, eos, share, return_kinetic, nodes, cell)
        } else {
            finish_fluid_run::<E, false>(ext, run, eos, share, return_kinetic, nodes, cell)
        };
    }
    let mut fault = None;
    for i in run.i0..=run.i1 {
        let c = ext.cell(i, j);
        let q = ext.cell_nodes(i, j);
        let pts = q.map(|n| [nodes.x_0[n], nodes.y_0[n]]);
        let v = super::swept::measure(&pts, rz);
        if !(v > 0.0) {
            fault.get_or_insert(Fault {
                i,
                j,
                kind: CellFault::Volume(v),
            });
            continue;
        }
        cell.volume_0[c] = v;
        cell.density_0[c] = cell.mass[c] / v;
        if return_kinetic {
            let mut de = 0.0;
            for n in q {
                de += share[n];
            }
            cell.energy_0[c] += de;
        }
        let rho = cell.density_0[c];
        let e = cell.energy_0[c];
        if let Some(s) = cell.strength.as_mut() {
            let eps = s.eps_p_0[c];
            let h = m.strength.hardening(eps);
            s.hardening_0[c] = h;
            if m.strength.has_stress() && h.is_finite() {
                let t_star = m.thermal.map_or(0.0, |t| t.t_star(e));
                let y = m.strength.quasi_static_flow_stress(eps, t_star);
                let dev = Deviator {
                    xx: s.stress_xx_0[c],
                    yy: s.stress_yy_0[c],
                    xy: s.stress_xy_0[c],
                };
                let (two_j, lim) = (dev.contract(), 2.0 / 3.0 * y * y);
                if two_j > lim && two_j > 0.0 {
                    // Paper step 4 / eq. 8: scale back to the yield surface.
                    let back = dev.scaled((lim / two_j).sqrt());
                    s.stress_xx_0[c] = back.xx;
                    s.stress_yy_0[c] = back.yy;
                    s.stress_xy_0[c] = back.xy;
                }
            }
        }
        let st = eos.state(rho, e);
        let cs = (st.sound_speed2 + g4 / (3.0 * rho)).sqrt();
        if !(st.pressure.is_finite() && cs.is_finite()) {
            let kind = if e.is_finite() {
                CellFault::NonFinite("pressure", st.pressure)
            } else {
                CellFault::NonFinite("energy", e)
            };
            fault.get_or_insert(Fault { i, j, kind });
            continue;
        }
        // Failure from the advected damage (eq. 11): no deviator.
        crate::material::failure::set_pressure_with_failure(
            cell,
            c,
            m.failure.as_ref(),
            st.pressure,
        );
        cell.sound_speed_0[c] = cs;
    }
    fault
}
