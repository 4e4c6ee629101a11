//! Interlevel transfer on the moving mesh (paper §4.2–4.3, eq. 16–21), for an
//! odd refinement ratio r, so that every coarse node coincides with a fine node
//! and the fine nodes r·I + {−h..h}² (h = (r−1)/2) belong to coarse node I alone.
//!
//! * **Refinement** (new fine cells, eq. 16–20). Fine node positions and
//!   velocities are the bilinear interpolation of the coarse cell's corners, so
//!   fine nodes on a coarse edge lie on it and the fine cells tile the coarse
//!   cell exactly: Σ V_f = V_c (the basis consistency of eq. 20 for V). Cell
//!   fields take a van Leer-limited slope in each logical direction (eq. 16),
//!   measured from the basis-weighted mean offset, so that Σ φ_f X_f = φ_c X_c
//!   (eq. 19) holds to round-off with X = V for ρ, s, εp and X = m for e;
//!   slopes across a material boundary are zero, and the εp slope is limited
//!   further so no fine value is negative. The kinetic energy that bilinear
//!   velocities do not carry over is added to the fine cells' internal energy
//!   (as in a remap: "internal energy is constructed from the total energy and
//!   the kinetic energy of the interpolated velocity"), so total energy is
//!   conserved cell by cell.
//! * **Coarsening** (synchronisation, eq. 21). Coarse nodes inside the fine
//!   region take the position of their coincident fine node (injection) and the
//!   nodal-mass-weighted mean velocity of their r×r block of fine nodes; coarse
//!   cells take the sums of mass and internal energy and the volume-weighted
//!   mean of the history variables; again the kinetic energy difference goes to
//!   internal energy. Mass and total energy are conserved to round-off.
//!   (The paper first remaps the fine solution onto the fine mesh interpolated
//!   from the coarse cell so the volumes agree; without the ALE remap the
//!   coarse cell's density is its exact mass over its own geometric volume.)
//! * **Interface**. Fine nodes on a coarse–fine interface move with the
//!   coarser level: their velocity is prescribed, bilinear in space within the
//!   coarse cell and linear in time over the coarse step. Because the coarse
//!   node positions follow the trapezoid rule over the same interval, the fine
//!   interface nodes stay exactly on the interpolated coarse edges: every
//!   element stays a quadrilateral. Ghost nodes and cells across the interface
//!   are filled from the coarse level likewise (they feed stencils only).

use super::level::Level;
use super::links::{CELL_VALUES, NODE_VALUES, U, V, X, Y, cell_values, node_values};
pub use super::links::{CoarseHalo, CoarseLinks, CoarseSource};
use super::view::LevelView;
use crate::bc::{Interface, constraint_value, direction};
use crate::boxes::{BoxArray, IBox};
use crate::comm::Wire;
use crate::kernels::quad::interlevel::{
    BlockSums, NodeSums, bilinear_weights, block_sums, finish_coarse_cell, for_each_block_node,
    node_sums, refine_cell, van_leer,
};
use crate::material::Material;
use crate::mesh::patch::Patch;
use rayon::prelude::*;

/// The coarse cell holding fine node `g` and the node's bilinear coordinates in
/// it. A node on a coarse edge is given to the cell above/right of it unless
/// that cell is beyond the coarse domain's high face.
pub fn node_in_coarse(g: [i64; 2], r: i64, coarse: &Level) -> ([i64; 2], [f64; 2]) {
    let mut c = [0i64; 2];
    let mut xi = [0.0; 2];
    for d in 0..2 {
        let mut cc = g[d].div_euclid(r);
        if !coarse.domain.periodic[d] && cc > coarse.domain.cells.hi[d] {
            cc = coarse.domain.cells.hi[d];
        }
        c[d] = cc;
        xi[d] = (g[d] - r * cc) as f64 / r as f64;
    }
    (c, xi)
}

/// The source of fine node `g` in the coarse level: the coarse patch, the
/// storage indices of its cell's four nodes, and the bilinear weights.
fn node_source(g: [i64; 2], r: i64, coarse: &Level) -> Option<(usize, [usize; 4], [f64; 4])> {
    let (c, xi) = node_in_coarse(g, r, coarse);
    let (patch, i, j) = coarse.locate_cell(c)?;
    let p = &coarse.patches[patch];
    Some((
        patch,
        p.ext.cell_nodes(i, j),
        bilinear_weights(xi[0], xi[1]),
    ))
}

/// Interpolate node data of one patch: (1 − θ)·old + θ·new at the corners
/// `nodes` with weights `w` (the arithmetic of [`CoarseHalo::interp`]).
#[inline]
fn interp(nodes: &[usize; 4], w: &[f64; 4], old: &[f64], new: &[f64], theta: f64) -> f64 {
    let mut v = 0.0;
    for k in 0..4 {
        let n = nodes[k];
        v += w[k] * ((1.0 - theta) * old[n] + theta * new[n]);
    }
    v
}

/// Refinement, first phase (eq. 16–20): the fine node positions (bilinear in
/// the coarse cell) and the cell fields of every fine cell whose coarse cell
/// satisfies `refine(coarse cell)`. Velocities and the kinetic-energy
/// correction follow in [`refine_velocities`] once nodal masses exist. The
/// coarse level's ghosts must be filled (slopes read the coarse neighbours);
/// `fine.cells` must be a union of whole coarse cells. Returns the coarse cells
/// refined.
pub fn refine_cells(
    coarse: &LevelView<'_>,
    r: i64,
    materials: &[Material],
    rz: bool,
    fine: &mut Patch,
    refine: impl Fn([i64; 2]) -> bool,
    keep_node: impl Fn(usize) -> bool,
) -> Vec<[i64; 2]> {
    debug_assert!(r % 2 == 1 && fine.cells.is_coarsenable(r));
    let ext = fine.ext;
    let cbox = fine.cells.coarsen(r);
    let mut done = Vec::new();
    for cg in cbox.iter() {
        if !refine(cg) {
            continue;
        }
        let Some((cp, ci, cj)) = coarse.cell(cg) else {
            continue;
        };
        // The fine nodes of this coarse cell.
        let nodes = cp.ext.cell_nodes(ci, cj);
        for b in 0..=r {
            for a in 0..=r {
                let g = [cg[0] * r + a, cg[1] * r + b];
                let (i, j) = fine.local(g);
                let w = bilinear_weights(a as f64 / r as f64, b as f64 / r as f64);
                let n = ext.node(i, j);
                if keep_node(n) {
                    continue;
                }
                fine.node.x_0[n] = interp(&nodes, &w, &cp.node.x_0, &cp.node.x_0, 1.0);
                fine.node.y_0[n] = interp(&nodes, &w, &cp.node.y_0, &cp.node.y_0, 1.0);
            }
        }
        refine_cell(cp, ci, cj, r, cg, materials, rz, fine);
        done.push(cg);
    }
    fine.rebuild_runs();
    done
}

/// Refinement, second phase: velocities of the nodes of patch `k` of the new
/// fine level that `refine_node` selects, by conservative distribution of each
/// coarse node's velocity over its r×r block of fine nodes (eq. 16 with the
/// nodal-mass basis): van Leer slopes between coarse nodes, measured from the
/// block's mass-weighted mean offset, so the block's mass-weighted mean is the
/// coarse velocity and the block average of coarsening inverts it exactly.
/// Needs the fine level's nodal masses (blocks may straddle its patches).
/// Returns (node, u, v) for the caller to write.
pub fn refine_velocities(
    coarse: &LevelView<'_>,
    r: i64,
    fine: &LevelView<'_>,
    k: usize,
    refine_node: impl Fn([i64; 2]) -> bool,
) -> Vec<(usize, f64, f64)> {
    let h = (r - 1) / 2;
    let p = fine.patch(k);
    let ext = p.ext;
    let mut out = Vec::new();
    // The coarse nodes owning this patch's fine nodes, and each one's block
    // mass-weighted mean offset once (its r×r fine nodes share it).
    let blocks = IBox::new(
        [
            (p.cells.lo[0] + h).div_euclid(r),
            (p.cells.lo[1] + h).div_euclid(r),
        ],
        [
            (p.cells.hi[0] + 1 + h).div_euclid(r),
            (p.cells.hi[1] + 1 + h).div_euclid(r),
        ],
    );
    let mut means: Vec<Option<(f64, f64)>> = vec![None; blocks.num_cells() as usize];
    // A node strictly inside this patch is its own (no search needed).
    let inner = p.cells.nodes().grow(-1);
    let mean_offset = |cn: [i64; 2]| {
        let (mut sm, mut sa, mut sb) = (0.0, 0.0, 0.0);
        for b in -h..=h {
            for a in -h..=h {
                let g = [cn[0] * r + a, cn[1] * r + b];
                let m = if inner.contains(g) {
                    let (qi, qj) = p.local(g);
                    p.node.mass[ext.node(qi, qj)]
                } else {
                    let Some((qp, qi, qj)) = fine.node(g) else {
                        continue;
                    };
                    qp.node.mass[qp.ext.node(qi, qj)]
                };
                sm += m;
                sa += m * a as f64 / r as f64;
                sb += m * b as f64 / r as f64;
            }
        }
        if sm > 0.0 {
            (sa / sm, sb / sm)
        } else {
            (0.0, 0.0)
        }
    };
    for j in 0..=ext.ny as isize {
        for i in 0..=ext.nx as isize {
            let g = p.global(i, j);
            if !refine_node(g) {
                continue;
            }
            // The coarse node owning this fine node, and the offset within its block.
            let cn = [(g[0] + h).div_euclid(r), (g[1] + h).div_euclid(r)];
            let Some((cp, ci, cj)) = coarse.node(cn) else {
                continue;
            };
            let ce = cp.ext;
            let at = ((cn[1] - blocks.lo[1]) * blocks.len(0) + cn[0] - blocks.lo[0]) as usize;
            let (ma, mb) = *means[at].get_or_insert_with(|| mean_offset(cn));
            let off = [
                (g[0] - cn[0] * r) as f64 / r as f64 - ma,
                (g[1] - cn[1] * r) as f64 / r as f64 - mb,
            ];
            // Keep the value within the neighbours' range: the offsets reach at
            // most half a coarse spacing.
            let reach = off[0].abs().max(off[1].abs());
            let f = if reach > 0.5 { 0.5 / reach } else { 1.0 };
            let val = |arr: &[f64]| {
                let c0 = arr[ce.node(ci, cj)];
                let sx = van_leer(arr[ce.node(ci - 1, cj)], c0, arr[ce.node(ci + 1, cj)]);
                let sy = van_leer(arr[ce.node(ci, cj - 1)], c0, arr[ce.node(ci, cj + 1)]);
                c0 + f * (sx * off[0] + sy * off[1])
            };
            out.push((ext.node(i, j), val(&cp.node.u_0), val(&cp.node.v_0)));
        }
    }
    out
}

/// Refinement, last phase: for each coarse cell of `cells`, the kinetic energy
/// the fine velocities do not carry goes into the fine cells' internal energy
/// (total energy conserved cell by cell), and pressure and sound speed follow.
pub fn refine_kinetic_energy(
    coarse: &LevelView<'_>,
    r: i64,
    materials: &[Material],
    fine: &mut Patch,
    cells: &[[i64; 2]],
) {
    let fe = fine.ext;
    for &cg in cells {
        let Some((cp, ci, cj)) = coarse.cell(cg) else {
            continue;
        };
        let ce = cp.ext;
        let cc = ce.cell(ci, cj);
        let m_c = cp.cell.mass[cc];
        let ke_c: f64 = ce
            .cell_nodes(ci, cj)
            .iter()
            .map(|&q| 0.125 * m_c * (cp.node.u_0[q].powi(2) + cp.node.v_0[q].powi(2)))
            .sum();
        let mut ke_f = 0.0;
        for b in 0..r {
            for a in 0..r {
                let (fi, fj) = fine.local([cg[0] * r + a, cg[1] * r + b]);
                let c = fe.cell(fi, fj);
                let m = fine.cell.mass[c];
                for &q in &fe.cell_nodes(fi, fj) {
                    ke_f += 0.125 * m * (fine.node.u_0[q].powi(2) + fine.node.v_0[q].powi(2));
                }
            }
        }
        let de = if m_c > 0.0 { (ke_c - ke_f) / m_c } else { 0.0 };
        for b in 0..r {
            for a in 0..r {
                let (fi, fj) = fine.local([cg[0] * r + a, cg[1] * r + b]);
                let c = fe.cell(fi, fj);
                fine.cell.energy_0[c] += de;
                let m = &materials[fine.cell.material[c] as usize];
                let (rho, e) = (fine.cell.density_0[c], fine.cell.energy_0[c]);
                fine.cell.pressure_0[c] = m.eos.state(rho, e).pressure;
                fine.cell.sound_speed_0[c] = m.longitudinal_c2(rho, e).max(0.0).sqrt();
            }
        }
    }
}

/// Copy into `fine` (a new patch) the cell data of the old fine level where
/// their interiors overlap (the nodes of those cells, and of copied cells of
/// the other new patches, come from `regrid::copy_kept_nodes`). Returns the
/// number of cells copied.
pub fn copy_overlap(old: &LevelView<'_>, fine: &mut Patch) -> usize {
    let mut copied = 0;
    for (k, common) in old.level().box_array().intersecting(&fine.cells) {
        let op = old.patch(k);
        for g in common.iter() {
            let (si, sj) = op.local(g);
            let (di, dj) = fine.local(g);
            let (s, d) = (op.ext.cell(si, sj), fine.ext.cell(di, dj));
            let (oc, fc) = (&op.cell, &mut fine.cell);
            fc.material[d] = oc.material[s];
            fc.mass[d] = oc.mass[s];
            fc.volume_0[d] = oc.volume_0[s];
            if !oc.volume_defect.is_empty() {
                if fc.volume_defect.is_empty() {
                    fc.volume_defect = vec![0.0; fc.mass.len()];
                }
                fc.volume_defect[d] = oc.volume_defect[s];
            }
            fc.density_0[d] = oc.density_0[s];
            fc.energy_0[d] = oc.energy_0[s];
            fc.pressure_0[d] = oc.pressure_0[s];
            fc.sound_speed_0[d] = oc.sound_speed_0[s];
            if let (Some(os), Some(fs)) = (oc.strength.as_ref(), fc.strength.as_mut()) {
                fs.stress_xx_0[d] = os.stress_xx_0[s];
                fs.stress_yy_0[d] = os.stress_yy_0[s];
                fs.stress_xy_0[d] = os.stress_xy_0[s];
                fs.eps_p_0[d] = os.eps_p_0[s];
                fs.hardening_0[d] = os.hardening_0[s];
                fs.set_damage(d, os.damage(s));
                fs.set_failure_scale(d, os.failure_scale(s));
            }
            copied += 1;
        }
    }
    fine.rebuild_runs();
    copied
}

/// Synchronise the coarse level with the fine one (eq. 21): every coarse node
/// whose four cells the fine level covers takes its coincident fine node's
/// position and its block's mass-weighted velocity; every covered coarse cell
/// takes the fine cells' total mass and internal energy (plus the kinetic
/// energy the averaged velocities lose) and their volume-weighted history.
///
/// Volume consistency. The paper remaps the fine solution onto the fine mesh
/// interpolated linearly from the coarse cell before summing, so that the fine
/// volumes add up to the coarse one. Without that remap (it needs the ALE
/// advection) the fine cells' total volume differs from the coarse quad's
/// wherever the fine mesh bends (by several per cent in the impact's plastic
/// zone), and a coarse density m/V_quad would put pressures of the order of
/// K times that error on the coarse cells that drive the coarse-fine
/// interface. So a covered coarse cell takes the fine cells' total volume and
/// keeps the difference as its `volume_defect` through the coarse steps until
/// the next synchronisation: its density is the fine cells' mean density.
/// A regrid that uncovers it drops the defect ([`drop_leaf_defects`]).
/// Returns the number of coarse cells updated. Does not fill ghosts.
pub fn coarsen_level(
    fine: &Level,
    r: i64,
    materials: &[Material],
    rz: bool,
    coarse: &mut Level,
) -> usize {
    coarsen_level_in(fine, r, materials, rz, coarse, SyncScope::All)
}

/// Which covered coarse cells and nodes a synchronisation updates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SyncScope {
    /// All of them.
    All,
    /// Only what the coarse level's next Lagrange step reads: the computed
    /// covered cells and the nodes their forces read (a synchronisation inside
    /// the coarser level's step, when the coarse level leaves its deep cells
    /// out: [`crate::amr::regrid::skip_deep_cells`]). The rest waits for the
    /// synchronisation that ends the coarser level's step, before anything
    /// else reads the coarse level.
    Computed,
}

/// [`coarsen_level`] over `scope`: the fine side of eq. 21 where the fine
/// data is (the sums of each coarse node's block and of each coarse cell's
/// r×r cells, on the fine patches this rank owns; a block's nodes beyond
/// the patch from their owners, through messages when another rank owns
/// them), sent to the owners of the coarse patches, which apply them in the
/// order one process goes through its coarse patches and their parts.
pub fn coarsen_level_in(
    fine: &Level,
    r: i64,
    materials: &[Material],
    rz: bool,
    coarse: &mut Level,
    scope: SyncScope,
) -> usize {
    let h = (r - 1) / 2;
    let (nodes_todo, cells_todo) = coarsening_work(fine, r, coarse, scope == SyncScope::Computed);
    let comm = fine.comm();
    let (me, distributed) = (comm.rank(), comm.size() > 1);
    // A block node beyond its fine patch: the owner's mass and velocity
    // (nothing beyond a physical face or where no fine patch holds it).
    let owner_of = |g: [i64; 2]| {
        if !fine.domain.holds_node(g) {
            return None;
        }
        let (q, qi, qj) = fine.locate_node(g)?;
        Some((q, fine.patches[q].ext.node(qi, qj)))
    };
    let remote = if distributed {
        block_nodes_from_owners(fine, r, h, &nodes_todo, owner_of)
    } else {
        Default::default()
    };
    let outside = |g: [i64; 2]| {
        let (q, n) = owner_of(g)?;
        if fine.owns(q) {
            let p = &fine.patches[q];
            Some([p.node.mass[n], p.node.u_0[n], p.node.v_0[n]])
        } else {
            remote.get(&(q, n)).copied()
        }
    };
    // Per coarse patch: its node and cell entries, each with its order
    // (part, position in the part).
    let mut nodes: Vec<Vec<CoarseNodeEntry>> = vec![Vec::new(); coarse.patches.len()];
    let mut cells: Vec<Vec<CoarseCellEntry>> = vec![Vec::new(); coarse.patches.len()];
    let mut out: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    for &(k, order, n, f, g) in &nodes_todo {
        let sums = node_sums(&fine.patches[f], [g[0] * r, g[1] * r], h, outside);
        let to = coarse.distribution().owner(k);
        if !distributed || to == me {
            nodes[k].push((order, n as u64, sums));
        } else {
            (0u64, k as u64, order, n as u64).encode(&mut out[to]);
            (sums.x, sums.u, sums.sums).encode(&mut out[to]);
        }
    }
    // Mass per material of one block, reused from cell to cell.
    let mut mat_mass: Vec<(u16, f64)> = Vec::new();
    for &(k, order, ij, f, cg) in &cells_todo {
        let sums = block_sums(&fine.patches[f], r, cg, &mut mat_mass);
        let to = coarse.distribution().owner(k);
        if !distributed || to == me {
            cells[k].push((order, ij, sums));
        } else {
            (1u64, k as u64, order, ij).encode(&mut out[to]);
            encode_block(&sums, &mut out[to]);
        }
    }
    if distributed {
        for (_, bytes) in crate::comm::exchange_per_rank(comm, out) {
            let mut rest = bytes.as_slice();
            while !rest.is_empty() {
                let kind = u64::decode(&mut rest);
                let k = u64::decode(&mut rest) as usize;
                let order = <(u64, u64)>::decode(&mut rest);
                if kind == 0 {
                    let n = u64::decode(&mut rest);
                    let (x, u, sums) = <([f64; 2], [f64; 2], [f64; 3])>::decode(&mut rest);
                    nodes[k].push((order, n, NodeSums { x, u, sums }));
                } else {
                    let at = <(i64, i64)>::decode(&mut rest);
                    cells[k].push((order, at, decode_block(&mut rest)));
                }
            }
        }
        for v in &mut nodes {
            v.sort_by_key(|e| e.0);
        }
        for v in &mut cells {
            v.sort_by_key(|e| e.0);
        }
    }
    // The coarse side: nodes first (cells need the new corner positions
    // and velocities), in the order of the parts.
    let mut count = 0;
    let (patches, work, dist, comm) = coarse.parts_mut();
    let me = comm.rank();
    for (k, (cp, cw)) in patches.iter_mut().zip(&*work).enumerate() {
        if !dist.owns(me, k) {
            continue;
        }
        let constraints = &cw.bc.constraints;
        for &(_, n, sums) in &nodes[k] {
            let n = n as usize;
            [cp.node.x_0[n], cp.node.y_0[n]] = sums.x;
            let [mu, mv, ms] = sums.sums;
            if ms > 0.0 {
                cp.node.u_0[n] = mu / ms;
                cp.node.v_0[n] = mv / ms;
            }
            // A constrained node (a wall, a driven face, a grip) keeps its
            // coincident fine node's velocity along each constrained
            // direction: that node obeys the same constraint, while the
            // block average mixes in the free nodes beside the face.
            let first = constraints.partition_point(|c| c.node < n);
            for c in constraints[first..].iter().take_while(|c| c.node == n) {
                let dir = direction(c, cp.node.x_0[n], cp.node.y_0[n]);
                let [uf, vf] = sums.u;
                let d = (uf - cp.node.u_0[n]) * dir[0] + (vf - cp.node.v_0[n]) * dir[1];
                cp.node.u_0[n] += d * dir[0];
                cp.node.v_0[n] += d * dir[1];
            }
        }
        for (_, (i, j), sums) in &cells[k] {
            finish_coarse_cell(sums, materials, rz, cp, *i as isize, *j as isize);
            count += 1;
        }
    }
    count
}

/// A coarse node the synchronisation injects: (coarse patch, order (part,
/// position in the part), storage index, fine patch, coarse level index).
type NodeWork = (usize, (u64, u64), usize, usize, [i64; 2]);
/// A coarse cell it coarsens: (coarse patch, order, local cell, fine patch,
/// coarse level index).
type CellWork = (usize, (u64, u64), (i64, i64), usize, [i64; 2]);

/// What a synchronisation does on the fine patches this rank owns, from the
/// boxes and masks alone: per coarse patch (all of them, in order) and each
/// part a fine patch covers, the coarse nodes whose four cells the fine level
/// covers (or that lie beyond a physical face) and the covered coarse cells,
/// leaving out (`partial`) those the coarse level's next step does not read.
fn coarsening_work(
    fine: &Level,
    r: i64,
    coarse: &Level,
    partial: bool,
) -> (Vec<NodeWork>, Vec<CellWork>) {
    let covered = |cg: [i64; 2]| fine.locate_cell([cg[0] * r, cg[1] * r]).is_some();
    let coarse_domain = coarse.domain;
    // Only coarse cells under a fine patch change: visit, per coarse patch,
    // the coarsened boxes of the fine patches it meets.
    let under = BoxArray::new(fine.boxes().iter().map(|b| b.coarsen(r)).collect());
    let (mut nodes, mut cells) = (Vec::new(), Vec::new());
    for (k, cp) in coarse.patches.iter().enumerate() {
        let ext = cp.ext;
        for (part_no, (f, part)) in under.intersecting(&cp.cells).into_iter().enumerate() {
            if !fine.owns(f) {
                continue;
            }
            for (at, g) in part.nodes().iter().enumerate() {
                // Cells beyond a physical face do not count: a boundary node
                // of the fine region is injected too. A node strictly inside
                // `part` has its four cells in it.
                let strictly = (0..2).all(|d| g[d] > part.lo[d] && g[d] <= part.hi[d]);
                let inside = strictly
                    || [
                        (g[0] - 1, g[1] - 1),
                        (g[0], g[1] - 1),
                        (g[0], g[1]),
                        (g[0] - 1, g[1]),
                    ]
                    .iter()
                    .all(|&(a, b)| !coarse_domain.holds_cell([a, b]) || covered([a, b]));
                if !inside {
                    continue;
                }
                let (i, j) = cp.local(g);
                let n = ext.node(i, j);
                if partial && cp.sync_skip_nodes.get(n).copied().unwrap_or(false) {
                    continue;
                }
                nodes.push((k, (part_no as u64, at as u64), n, f, g));
            }
            for (at, cg) in part.iter().enumerate() {
                let (i, j) = cp.local(cg);
                if partial
                    && cp
                        .sync_skip_cells
                        .get(ext.cell(i, j))
                        .copied()
                        .unwrap_or(false)
                {
                    continue;
                }
                cells.push((k, (part_no as u64, at as u64), (i as i64, j as i64), f, cg));
            }
        }
    }
    (nodes, cells)
}

/// The owners' nodal mass and velocity of the block nodes beyond their
/// fine patches that other ranks own: asked of those ranks by (patch,
/// storage index), answered in the order asked.
fn block_nodes_from_owners(
    fine: &Level,
    r: i64,
    h: i64,
    todo: &[NodeWork],
    owner_of: impl Fn([i64; 2]) -> Option<(usize, usize)>,
) -> std::collections::BTreeMap<(usize, usize), [f64; 3]> {
    let comm = fine.comm();
    let mut ask: Vec<Vec<(usize, usize)>> = vec![Vec::new(); comm.size()];
    for &(_, _, _, f, g) in todo {
        for_each_block_node(&fine.patches[f], [g[0] * r, g[1] * r], h, |inside, q| {
            if inside.is_none()
                && let Some((q, n)) = owner_of(q)
                && !fine.owns(q)
            {
                ask[fine.distribution().owner(q)].push((q, n));
            }
        });
    }
    for a in &mut ask {
        a.sort_unstable();
        a.dedup();
    }
    let asked: Vec<(usize, Vec<u8>)> = ask
        .iter()
        .enumerate()
        .filter(|(_, a)| !a.is_empty())
        .map(|(to, a)| (to, crate::comm::encode_all(a)))
        .collect();
    let requests = comm.exchange(asked);
    let answers = requests
        .iter()
        .map(|(from, bytes)| {
            let wanted: Vec<(usize, usize)> = crate::comm::decode_all(bytes);
            let values: Vec<[f64; 3]> = wanted
                .iter()
                .map(|&(q, n)| {
                    let p = &fine.patches[q];
                    [p.node.mass[n], p.node.u_0[n], p.node.v_0[n]]
                })
                .collect();
            (*from, crate::comm::encode_all(&values))
        })
        .collect();
    let mut got = std::collections::BTreeMap::new();
    for (from, bytes) in comm.exchange(answers) {
        let values: Vec<[f64; 3]> = crate::comm::decode_all(&bytes);
        for (key, v) in ask[from].iter().zip(values) {
            got.insert(*key, v);
        }
    }
    got
}

/// A coarse node's entry of [`coarsen_level_in`]: order, storage index, sums.
type CoarseNodeEntry = ((u64, u64), u64, NodeSums);
/// A coarse cell's entry of [`coarsen_level_in`]: order, local cell, sums.
type CoarseCellEntry = ((u64, u64), (i64, i64), BlockSums);

fn encode_block(s: &BlockSums, out: &mut Vec<u8>) {
    (s.mass, s.mass_energy, s.volume).encode(out);
    (s.kinetic, s.hist, s.material).encode(out);
}

fn decode_block(input: &mut &[u8]) -> BlockSums {
    let (mass, mass_energy, volume) = <(f64, f64, f64)>::decode(input);
    let (kinetic, hist, material) = <(f64, [f64; 5], u16)>::decode(input);
    BlockSums {
        mass,
        mass_energy,
        volume,
        kinetic,
        hist,
        material,
    }
}

/// Build the coarse links of fine patch `p` of `fine`, and the patch's
/// interface (the interface nodes with a coarse source, no impulse yet).
/// Reads only the levels' boxes and extents, so any rank can build the links
/// of any patch.
pub fn coarse_links(coarse: &Level, r: i64, fine: &Level, p: &Patch) -> (CoarseLinks, Interface) {
    let mut interface = Interface::default();
    let mut raw_interface = Vec::new();
    for &n in &p.interface {
        let (i, j) = p.ext.node_ij(n);
        if let Some(s) = node_source(p.global(i, j), r, coarse) {
            interface.nodes.push(n);
            raw_interface.push(s);
        }
    }
    interface.impulse = vec![[0.0; 2]; interface.nodes.len()];
    let g = p.ext.ng as isize;
    let (nx, ny) = (p.ext.nx as isize, p.ext.ny as isize);
    let in_domain_cell = |c: [i64; 2]| fine.domain.holds_cell(c);
    let in_domain_node = |c: [i64; 2]| fine.domain.holds_node(c);
    let mut raw_ghost_nodes = Vec::new();
    for j in -g..=ny + g {
        for i in -g..=nx + g {
            let interior = i >= 0 && i <= nx && j >= 0 && j <= ny;
            if interior {
                continue;
            }
            let gn = p.global(i, j);
            if !in_domain_node(gn) || fine.locate_node(gn).is_some() {
                continue;
            }
            if let Some(s) = node_source(gn, r, coarse) {
                raw_ghost_nodes.push((p.ext.node(i, j), s));
            }
        }
    }
    let mut raw_ghost_cells = Vec::new();
    for j in -g..ny + g {
        for i in -g..nx + g {
            let interior = i >= 0 && i < nx && j >= 0 && j < ny;
            if interior {
                continue;
            }
            let gc = p.global(i, j);
            if !in_domain_cell(gc) || fine.locate_cell(gc).is_some() {
                continue;
            }
            let cg = [gc[0].div_euclid(r), gc[1].div_euclid(r)];
            if let Some((cp, ci, cj)) = coarse.locate_cell(cg) {
                let c = coarse.patches[cp].ext.cell(ci, cj);
                raw_ghost_cells.push((p.ext.cell(i, j), (cp as u32, c as u32)));
            }
        }
    }
    // The coarse nodes and cells read, each once, and the sources as
    // entries of those lists.
    let mut nodes: Vec<(u32, u32)> = raw_interface
        .iter()
        .chain(raw_ghost_nodes.iter().map(|(_, s)| s))
        .flat_map(|(cp, ns, _)| ns.map(|n| (*cp as u32, n as u32)))
        .collect();
    nodes.sort_unstable();
    nodes.dedup();
    let mut cells: Vec<(u32, u32)> = raw_ghost_cells.iter().map(|(_, c)| *c).collect();
    cells.sort_unstable();
    cells.dedup();
    let entry = |list: &[(u32, u32)], key: (u32, u32)| list.partition_point(|e| *e < key) as u32;
    let source = |(cp, ns, w): &(usize, [usize; 4], [f64; 4])| CoarseSource {
        nodes: ns.map(|n| entry(&nodes, (*cp as u32, n as u32))),
        w: *w,
    };
    let links = CoarseLinks {
        interface: raw_interface.iter().map(source).collect(),
        ghost_nodes: raw_ghost_nodes
            .iter()
            .map(|(n, s)| (*n, source(s)))
            .collect(),
        ghost_cells: raw_ghost_cells
            .iter()
            .map(|(c, key)| (*c, entry(&cells, *key)))
            .collect(),
        nodes,
        cells,
    };
    (links, interface)
}

/// Velocities the coarse level prescribes for the interface nodes of a fine
/// patch with `links` at fraction `theta` of its last step (0: its previous
/// state, 1: its current one), into `out`, from the patch's `halo`.
pub fn interface_targets(
    theta: f64,
    links: &CoarseLinks,
    halo: &CoarseHalo,
    out: &mut Vec<[f64; 2]>,
) {
    out.clear();
    for s in &links.interface {
        out.push([halo.interp(s, U, theta), halo.interp(s, V, theta)]);
    }
}

/// Fill the ghosts of a fine patch that the coarse level owns, at fraction
/// `theta` of the coarse level's last step: node positions and velocities
/// (bilinear in space, linear in time) and cell fields (the coarse cell's).
pub fn fill_ghosts_from_coarse(theta: f64, links: &CoarseLinks, halo: &CoarseHalo, p: &mut Patch) {
    for (n, s) in &links.ghost_nodes {
        p.node.x_0[*n] = halo.interp(s, X, theta);
        p.node.y_0[*n] = halo.interp(s, Y, theta);
        p.node.u_0[*n] = halo.interp(s, U, theta);
        p.node.v_0[*n] = halo.interp(s, V, theta);
    }
    for &(fc, e) in &links.ghost_cells {
        let c = &halo.cells[e as usize];
        let f = &mut p.cell;
        f.density_0[fc] = c[0];
        f.pressure_0[fc] = c[1];
        f.sound_speed_0[fc] = c[2];
        f.energy_0[fc] = c[3];
        f.material[fc] = c[4] as u16;
        if let Some(fs) = f.strength.as_mut() {
            fs.stress_xx_0[fc] = c[5];
            fs.stress_yy_0[fc] = c[6];
            fs.stress_xy_0[fc] = c[7];
            fs.eps_p_0[fc] = c[8];
            fs.set_damage(fc, c[9]);
        }
    }
}

/// Copy into the halo of every fine patch this rank owns the coarse values
/// its links read: from the coarse patches this rank owns directly, from the
/// others through one message per rank (each entry sent by the coarse
/// patch's owner, in the order of the links).
pub fn refresh(coarse: &Level, fine: &mut Level) {
    let (_, work, fine_dist, comm) = fine.parts_mut();
    let me = comm.rank();
    for (k, w) in work.iter_mut().enumerate() {
        if !fine_dist.owns(me, k) {
            continue;
        }
        let (links, halo) = (&w.links, &mut w.halo);
        halo.nodes.resize(links.nodes.len(), [0.0; NODE_VALUES]);
        halo.cells.resize(links.cells.len(), [0.0; CELL_VALUES]);
        for (e, &(cp, n)) in links.nodes.iter().enumerate() {
            if coarse.owns(cp as usize) {
                halo.nodes[e] = node_values(&coarse.patches[cp as usize], n as usize);
            }
        }
        for (e, &(cp, c)) in links.cells.iter().enumerate() {
            if coarse.owns(cp as usize) {
                halo.cells[e] = cell_values(&coarse.patches[cp as usize], c as usize);
            }
        }
    }
    if comm.size() == 1 {
        return;
    }
    // The entries this rank's coarse patches hold for fine patches other
    // ranks own: (fine patch, kind (0 node, 1 cell), entry), then the values.
    let mut out: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    for (k, w) in work.iter().enumerate() {
        let to = fine_dist.owner(k);
        if to == me {
            continue;
        }
        for (e, &(cp, n)) in w.links.nodes.iter().enumerate() {
            if coarse.owns(cp as usize) {
                (k as u64, 0u64, e as u64).encode(&mut out[to]);
                node_values(&coarse.patches[cp as usize], n as usize).encode(&mut out[to]);
            }
        }
        for (e, &(cp, c)) in w.links.cells.iter().enumerate() {
            if coarse.owns(cp as usize) {
                (k as u64, 1u64, e as u64).encode(&mut out[to]);
                cell_values(&coarse.patches[cp as usize], c as usize).encode(&mut out[to]);
            }
        }
    }
    for (_, bytes) in crate::comm::exchange_per_rank(comm, out) {
        let mut rest = bytes.as_slice();
        while !rest.is_empty() {
            let (k, kind, e) = <(u64, u64, u64)>::decode(&mut rest);
            let halo = &mut work[k as usize].halo;
            if kind == 0 {
                halo.nodes[e as usize] = Wire::decode(&mut rest);
            } else {
                halo.cells[e as usize] = Wire::decode(&mut rest);
            }
        }
    }
}

/// Momentum reflux at synchronisation (the staggered-mesh analogue of
/// Berger–Colella refluxing). Over a coarse step, the coarse level moved each
/// coarse–fine interface node with the forces and the nodal mass of the coarse
/// cells on both sides, while the fine cells pushed the fine interface nodes
/// with their own forces and carried their own share of the interface mass. The
/// composite solution's interface node has the outside coarse cells' mass and
/// forces plus the fine ones: so the coarse velocity change is recomputed as
///
///   Δu = (Δt F_out + G) / (m_out + M_f),
///
/// where Δt F_out = m̃ Δu_coarse − Δt F̄_covered is the outside impulse of the
/// coarse step, and G and M_f are the fine interface nodes' impulses and masses
/// carried to the coarse node with the bilinear weights that drove them (the
/// transpose of the interpolation, which keeps virtual work consistent). The
/// kinetic energy then balances across the interface to second order. The
/// corrected velocities are put back under the node's constraints (`drive`:
/// the velocity tables at the end of the step), the fine interface nodes take
/// them, and the impulses restart from zero. Returns the largest change.
pub fn reflux(fine: &mut Level, r: i64, dt: f64, drive: &[Option<f64>], coarse: &mut Level) -> f64 {
    use std::collections::BTreeMap;
    // Per coarse interface node: fine impulse (2) and fine mass, added in
    // the order of (fine patch, interface node, corner) over all ranks.
    let mut g: BTreeMap<[i64; 2], [f64; 3]> = BTreeMap::new();
    for (_, key, v) in reflux_contributions(fine, coarse) {
        let e = g.entry(key).or_insert([0.0; 3]);
        e[0] += v[0];
        e[1] += v[1];
        e[2] += v[2];
    }
    let mut largest: f64 = 0.0;
    let covered = |fine: &Level, c: [i64; 2]| fine.locate_cell([c[0] * r, c[1] * r]).is_some();
    let (patches, work, dist, comm) = coarse.parts_mut();
    let me = comm.rank();
    for (k, (cp, cw)) in patches.iter_mut().zip(&*work).enumerate() {
        if !dist.owns(me, k) {
            continue;
        }
        let corner = &cw.lagrange.corner;
        let ext = cp.ext;
        let mut touched = false;
        // The patch's nodes with a fine contribution, column by column (each
        // node's update reads only its own values, so the order is free):
        // a range of the map per column instead of a lookup per node.
        let (lo, hi) = (cp.global(0, 0), cp.global(ext.nx as isize, ext.ny as isize));
        for gi in lo[0]..=hi[0] {
            for (&gn, &[gx, gy, mf]) in g.range([gi, lo[1]]..=[gi, hi[1]]) {
                let (i, j) = ((gn[0] - lo[0]) as isize, (gn[1] - lo[1]) as isize);
                // Impulse and mass of the covered coarse cells at this node.
                let ne = ext.cell(i, j);
                let cells = [
                    (ne - ext.cell_stride() - 1, 4usize),
                    (ne - ext.cell_stride(), 6),
                    (ne, 0),
                    (ne - 1, 2),
                ];
                let offsets = [(i - 1, j - 1), (i, j - 1), (i, j), (i - 1, j)];
                let (mut fin, mut min) = ([0.0; 2], 0.0);
                for (&(c, slot), &(ci, cj)) in cells.iter().zip(&offsets) {
                    if covered(fine, cp.global(ci, cj)) {
                        fin[0] += corner.slot(slot)[c];
                        fin[1] += corner.slot(slot + 1)[c];
                        min += 0.25 * cp.cell.mass[c];
                    }
                }
                let n = ext.node(i, j);
                let m = cp.node.mass[n];
                let m_eff = m - min + mf;
                if !(m_eff > 0.0) {
                    continue;
                }
                let (du_c, dv_c) = (
                    cp.node.u_0[n] - cp.node.u_1[n],
                    cp.node.v_0[n] - cp.node.v_1[n],
                );
                let out = [m * du_c - dt * fin[0], m * dv_c - dt * fin[1]];
                let du = (out[0] + gx) / m_eff;
                let dv = (out[1] + gy) / m_eff;
                let (u, v) = (cp.node.u_1[n] + du, cp.node.v_1[n] + dv);
                largest = largest.max((u - cp.node.u_0[n]).hypot(v - cp.node.v_0[n]));
                cp.node.u_0[n] = u;
                cp.node.v_0[n] = v;
                touched = true;
            }
        }
        if touched {
            // Re-impose the node's boundary constraints on the corrected velocity.
            for c in &cw.bc.constraints {
                let Some(value) = constraint_value(c, drive) else {
                    continue;
                };
                let n = c.node;
                let (i, j) = ext.node_ij(n);
                if !g.contains_key(&cp.global(i, j)) {
                    continue;
                }
                let dir = direction(c, cp.node.x_1[n], cp.node.y_1[n]);
                let un = cp.node.u_0[n] * dir[0] + cp.node.v_0[n] * dir[1];
                cp.node.u_0[n] += (value - un) * dir[0];
                cp.node.v_0[n] += (value - un) * dir[1];
            }
        }
    }
    refresh(coarse, fine);
    interface_velocities(fine);
    largest
}

/// One contribution to [`reflux`]: its order (fine patch, interface node,
/// corner), the coarse node, and the weighted impulse and mass.
type RefluxEntry = ((u64, u64, u64), [i64; 2], [f64; 3]);

/// The fine side of [`reflux`]: for each owned interface node of each fine
/// patch and each corner of its coarse source with a weight, the coarse
/// node (level index, as the coarse patch holding the source numbers it)
/// and the weighted impulse and mass, in the order (fine patch, interface
/// node, corner); the entries for coarse nodes this rank's coarse patches
/// hold, from every rank (each rank sends its entries to the owners of the
/// coarse patches whose nodes they are).
fn reflux_contributions(fine: &Level, coarse: &Level) -> Vec<RefluxEntry> {
    let comm = fine.comm();
    let me = comm.rank();
    let distributed = comm.size() > 1;
    let mut mine = Vec::new();
    let mut out: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    let mut to: Vec<usize> = Vec::new();
    for (f, (p, w)) in fine.patches.iter().zip(&fine.work).enumerate() {
        if !fine.owns(f) {
            continue;
        }
        let interface = &w.bc.interface;
        for (k, (n, s)) in interface.nodes.iter().zip(&w.links.interface).enumerate() {
            if !p.owned[*n] {
                continue;
            }
            let imp = interface.impulse[k];
            let m = p.node.mass[*n];
            for (q, &e) in s.nodes.iter().enumerate() {
                if s.w[q] == 0.0 {
                    continue;
                }
                let (patch, cn) = w.links.nodes[e as usize];
                let cp = &coarse.patches[patch as usize];
                let (ci, cj) = cp.ext.node_ij(cn as usize);
                let key = cp.global(ci, cj);
                let order = (f as u64, k as u64, q as u64);
                let v = [s.w[q] * imp[0], s.w[q] * imp[1], s.w[q] * m];
                if !distributed {
                    mine.push((order, key, v));
                    continue;
                }
                // The coarse patches that hold this node: those holding one
                // of the four cells around it; only the linked patch when
                // it holds all four (the boxes are disjoint).
                let around = IBox::new([key[0] - 1, key[1] - 1], key);
                to.clear();
                if cp.cells.contains_box(&around) {
                    to.push(coarse.distribution().owner(patch as usize));
                } else {
                    to.extend(
                        coarse
                            .box_array()
                            .intersecting(&around)
                            .into_iter()
                            .map(|(c, _)| coarse.distribution().owner(c)),
                    );
                    to.sort_unstable();
                    to.dedup();
                }
                for &rank in &to {
                    if rank == me {
                        mine.push((order, key, v));
                    } else {
                        (order, key, v).encode(&mut out[rank]);
                    }
                }
            }
        }
    }
    if distributed {
        for (_, bytes) in crate::comm::exchange_per_rank(comm, out) {
            let got = crate::comm::decode_all::<RefluxEntry>(&bytes);
            mine.extend(got);
        }
        mine.sort_by_key(|(o, _, _)| *o);
    }
    mine
}

/// The fine level's interface nodes take the coarse level's current
/// velocities (bilinear in space, from the halos: refresh them first) and
/// their impulses restart from zero, on the patches this rank owns.
pub fn interface_velocities(fine: &mut Level) {
    fine.owned_mut().for_each(|(p, w)| {
        let interface = &mut w.bc.interface;
        for (k, s) in w.links.interface.iter().enumerate() {
            let n = interface.nodes[k];
            p.node.u_0[n] = w.halo.interp_current(s, U);
            p.node.v_0[n] = w.halo.interp_current(s, V);
            interface.impulse[k] = [0.0; 2];
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::amr::regrid::{RegridContext, build_fine_level};
    use crate::bc::{Boundaries, FaceFill};
    use crate::boxes::{Domain, IBox};
    use crate::kernels::quad::lagrange::accelerate::update_nodal_mass;
    use crate::material::{EosModel, IdealGas, Material, PowerLaw, StrengthModel};
    use crate::mesh::fields::Carried;

    fn material() -> Material {
        Material {
            name: "m".into(),
            rho0: 2.0,
            eos: EosModel::IdealGas(IdealGas { gamma: 1.4 }),
            strength: StrengthModel::PowerLaw(PowerLaw {
                g: 0.3,
                a: 0.004,
                b: 0.01,
                c: 0.1,
            }),
            thermal: None,
            failure: None,
        }
    }

    fn boundaries() -> Boundaries {
        Boundaries {
            annulus: false,
            axis: false,
            faces: [None; 4],
            loads: Vec::new(),
        }
    }

    /// A 12x10 coarse level on a smoothly distorted mesh with fields given by
    /// `f(x, y)` = (rho, e, u, v, eps_p, s_xx), split into four patches.
    fn coarse(f: impl Fn(f64, f64) -> [f64; 6]) -> Level {
        coarse_with_ghosts(f, 2)
    }

    /// [`coarse`] with `ng` ghost layers (3 for the remap of coarsening).
    fn coarse_with_ghosts(f: impl Fn(f64, f64) -> [f64; 6], ng: usize) -> Level {
        let domain = Domain {
            cells: IBox::new([0, 0], [11, 9]),
            periodic: [false, false],
        };
        let boxes = domain.cells.chop([6, 5]);
        let mut l = Level::new(0, domain, [FaceFill::Free; 4], &boxes, ng, true, false);
        let m = material();
        for p in &mut l.patches {
            let g = p.ext.ng as isize;
            for j in -g..=p.ext.ny as isize + g {
                for i in -g..=p.ext.nx as isize + g {
                    let [a, b] = p.global(i, j).map(|v| v as f64 * 0.1);
                    let n = p.ext.node(i, j);
                    p.node.x_0[n] = a + 0.01 * (3.0 * b).sin();
                    p.node.y_0[n] = b + 0.012 * (2.0 * a).cos();
                    let v = f(a, b);
                    p.node.u_0[n] = v[2];
                    p.node.v_0[n] = v[3];
                }
            }
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let c = p.ext.cell(i, j);
                    let [x, y] = crate::kernels::quad::lagrange::volume::cell_centroid(p, i, j);
                    let v = f(x, y);
                    let nd = p.ext.cell_nodes(i, j);
                    let vol = crate::kernels::quad::lagrange::volume::quad_area(
                        &nd.map(|k| p.node.x_0[k]),
                        &nd.map(|k| p.node.y_0[k]),
                    );
                    p.cell.volume_0[c] = vol;
                    p.cell.density_0[c] = v[0];
                    p.cell.mass[c] = v[0] * vol;
                    p.cell.energy_0[c] = v[1];
                    let s = p.cell.strength.as_mut().expect("strength");
                    s.eps_p_0[c] = v[4];
                    s.stress_xx_0[c] = v[5];
                    s.hardening_0[c] = m.strength.hardening(v[4]);
                }
            }
            p.rebuild_runs();
        }
        l.fill_ghosts();
        l.patches.iter_mut().for_each(update_nodal_mass);
        l
    }

    fn refine(c: &Level, fine_box: IBox<2>) -> Level {
        let mats = [material()];
        let b = boundaries();
        let ctx = RegridContext {
            materials: &mats,
            rz: false,
            carried: Carried::Failure,
            boundaries: &b,
        };
        let boxes: Vec<IBox<2>> = fine_box
            .coarsen(3)
            .chop([3, 3])
            .iter()
            .map(|b| b.refine(3))
            .collect();
        build_fine_level(c, None, &boxes, 3, 3, &ctx)
    }

    /// Per coarse cell of `region`: (mass, IE + corner KE, Σ V εp, Σ V s_xx) on
    /// the coarse level and summed over its fine cells.
    fn budgets(c: &Level, f: &Level, region: IBox<2>) -> Vec<([f64; 4], [f64; 4])> {
        let mut out = Vec::new();
        for cg in region.iter() {
            let (cp, ci, cj) = c.locate_cell(cg).expect("coarse cell");
            let p = &c.patches[cp];
            let cc = p.ext.cell(ci, cj);
            let ke = |p: &Patch, i: isize, j: isize, m: f64| -> f64 {
                p.ext
                    .cell_nodes(i, j)
                    .iter()
                    .map(|&q| 0.125 * m * (p.node.u_0[q].powi(2) + p.node.v_0[q].powi(2)))
                    .sum()
            };
            let s = p.cell.strength.as_ref().expect("s");
            let m = p.cell.mass[cc];
            let coarse = [
                m,
                m * p.cell.energy_0[cc] + ke(p, ci, cj, m),
                p.cell.volume_0[cc] * s.eps_p_0[cc],
                p.cell.volume_0[cc] * s.stress_xx_0[cc],
            ];
            let mut fine = [0.0; 4];
            for b in 0..3 {
                for a in 0..3 {
                    let (fp, fi, fj) = f
                        .locate_cell([cg[0] * 3 + a, cg[1] * 3 + b])
                        .expect("fine cell");
                    let q = &f.patches[fp];
                    let fc = q.ext.cell(fi, fj);
                    let qs = q.cell.strength.as_ref().expect("s");
                    let mf = q.cell.mass[fc];
                    fine[0] += mf;
                    fine[1] += mf * q.cell.energy_0[fc] + ke(q, fi, fj, mf);
                    fine[2] += q.cell.volume_0[fc] * qs.eps_p_0[fc];
                    fine[3] += q.cell.volume_0[fc] * qs.stress_xx_0[fc];
                }
            }
            out.push((coarse, fine));
        }
        out
    }

    #[test]
    fn refinement_preserves_constant_fields() {
        let c = coarse(|_, _| [2.5, 0.7, 0.01, -0.02, 0.3, 0.001]);
        let f = refine(&c, IBox::new([6, 6], [23, 20]));
        for p in &f.patches {
            let s = p.cell.strength.as_ref().expect("s");
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let k = p.ext.cell(i, j);
                    assert!((p.cell.density_0[k] - 2.5).abs() < 1e-13);
                    assert!(
                        (p.cell.energy_0[k] - 0.7).abs() < 1e-13,
                        "e {} at {:?}",
                        p.cell.energy_0[k],
                        p.global(i, j)
                    );
                    assert!((s.eps_p_0[k] - 0.3).abs() < 1e-13);
                    assert!((s.stress_xx_0[k] - 0.001).abs() < 1e-16);
                }
            }
            for j in 0..=p.ext.ny as isize {
                for i in 0..=p.ext.nx as isize {
                    let n = p.ext.node(i, j);
                    assert!(
                        (p.node.u_0[n] - 0.01).abs() < 1e-16
                            && (p.node.v_0[n] + 0.02).abs() < 1e-16
                    );
                }
            }
        }
    }

    fn smooth(x: f64, y: f64) -> [f64; 6] {
        [
            2.0 + 0.5 * (3.0 * x).sin() * (2.0 * y).cos(),
            1.0 + 0.3 * x * y,
            0.02 * (2.0 * x + y).sin(),
            -0.01 * (x - y).cos(),
            0.2 + 0.15 * (4.0 * x).sin(),
            0.002 * (y - 0.5 * x),
        ]
    }

    #[test]
    fn refinement_conserves_mass_total_energy_and_history() {
        let c = coarse(smooth);
        let region = IBox::new([2, 2], [8, 7]);
        let f = refine(&c, region.refine(3));
        for (k, (co, fi)) in budgets(&c, &f, region).iter().enumerate() {
            assert!(
                (co[0] - fi[0]).abs() < 1e-14 * co[0],
                "cell {k}: mass {} vs {}",
                co[0],
                fi[0]
            );
            assert!(
                (co[1] - fi[1]).abs() < 1e-13 * co[1],
                "cell {k}: total energy {} vs {}",
                co[1],
                fi[1]
            );
            assert!(
                (co[2] - fi[2]).abs() < 1e-13 * co[2].abs().max(1e-12),
                "cell {k}: V eps_p"
            );
            assert!(
                (co[3] - fi[3]).abs() < 1e-13 * co[3].abs().max(1e-9),
                "cell {k}: V s_xx"
            );
        }
    }

    #[test]
    fn coarsening_inverts_refinement() {
        let mut c = coarse(smooth);
        let before = c.clone();
        let region = IBox::new([3, 2], [8, 7]);
        let f = refine(&c, region.refine(3));
        let mats = [material()];
        coarsen_level(&f, 3, &mats, false, &mut c);
        for (p, q) in c.patches.iter().zip(&before.patches) {
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let k = p.ext.cell(i, j);
                    for (a, b, what) in [
                        (p.cell.mass[k], q.cell.mass[k], "mass"),
                        (p.cell.energy_0[k], q.cell.energy_0[k], "energy"),
                        (p.cell.density_0[k], q.cell.density_0[k], "density"),
                        (
                            p.cell.strength.as_ref().expect("s").eps_p_0[k],
                            q.cell.strength.as_ref().expect("s").eps_p_0[k],
                            "eps_p",
                        ),
                    ] {
                        assert!(
                            (a - b).abs() <= 1e-13 * b.abs().max(1e-12),
                            "{what} at {:?}: {a} vs {b}",
                            p.global(i, j)
                        );
                    }
                }
            }
            for j in 0..=p.ext.ny as isize {
                for i in 0..=p.ext.nx as isize {
                    let n = p.ext.node(i, j);
                    assert!((p.node.x_0[n] - q.node.x_0[n]).abs() < 1e-15);
                    assert!(
                        (p.node.u_0[n] - q.node.u_0[n]).abs() < 1e-15,
                        "u at {:?}",
                        p.global(i, j)
                    );
                    assert!(
                        (p.node.v_0[n] - q.node.v_0[n]).abs() < 1e-15,
                        "v at {:?}",
                        p.global(i, j)
                    );
                }
            }
        }
    }

    #[test]
    fn refinement_keeps_eps_p_positive_and_makes_no_new_extrema() {
        // A plastic strain that drops to zero in a kink, and a density jump.
        let c = coarse(|x, y| {
            let mut v = smooth(x, y);
            v[4] = (0.6 * (x - 0.55)).abs().max(0.0) * if x < 0.55 { 0.0 } else { 1.0 };
            v[0] = if x < 0.6 { 1.0 } else { 4.0 };
            v
        });
        let region = IBox::new([2, 2], [9, 7]);
        let f = refine(&c, region.refine(3));
        for p in &f.patches {
            let s = p.cell.strength.as_ref().expect("s");
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let k = p.ext.cell(i, j);
                    assert!(s.eps_p_0[k] >= 0.0, "negative eps_p {}", s.eps_p_0[k]);
                    let rho = p.cell.density_0[k];
                    assert!(
                        (1.0 - 1e-12..=4.0 + 1e-12).contains(&rho),
                        "new extremum {rho}"
                    );
                }
            }
        }
    }

    /// Move the fine nodes that neither coincide with coarse nodes nor lie
    /// on the coarse–fine interface by a smooth function of their global
    /// index (`amp` fine cells), as a Lagrange step would: masses stay, the
    /// volumes follow the mesh. With `constant`, the masses are reset so
    /// the density stays uniform on the new mesh.
    fn distort_fine(f: &mut Level, amp: f64, constant: bool) {
        let h = 0.1 / 3.0;
        for p in &mut f.patches {
            let ext = p.ext;
            for j in 0..=ext.ny as isize {
                for i in 0..=ext.nx as isize {
                    let g = p.global(i, j);
                    let n = ext.node(i, j);
                    if (g[0] % 3 == 0 && g[1] % 3 == 0) || p.interface.contains(&n) {
                        continue;
                    }
                    let (a, b) = (g[0] as f64, g[1] as f64);
                    p.node.x_0[n] += amp * h * (1.3 * a + 0.7 * b).sin();
                    p.node.y_0[n] += amp * h * (0.9 * a - 1.1 * b).cos();
                }
            }
        }
        f.fill_ghosts();
        for p in &mut f.patches {
            let ext = p.ext;
            for j in 0..ext.ny as isize {
                for i in 0..ext.nx as isize {
                    let c = ext.cell(i, j);
                    let q = ext.cell_nodes(i, j);
                    let v = crate::kernels::quad::lagrange::volume::quad_area(
                        &q.map(|k| p.node.x_0[k]),
                        &q.map(|k| p.node.y_0[k]),
                    );
                    assert!(v > 0.0);
                    if constant {
                        p.cell.mass[c] = p.cell.density_0[c] * v;
                    }
                    p.cell.volume_0[c] = v;
                    p.cell.density_0[c] = p.cell.mass[c] / v;
                }
            }
        }
        f.fill_ghosts();
        f.patches.iter_mut().for_each(update_nodal_mass);
    }

    /// Mass, x and y momentum and total energy of a level's own cells and
    /// nodes (each node once, by its owner).
    fn totals(l: &Level) -> [f64; 4] {
        let mut t = [0.0; 4];
        for p in &l.patches {
            let ext = p.ext;
            for j in 0..ext.ny as isize {
                for i in 0..ext.nx as isize {
                    let c = ext.cell(i, j);
                    t[0] += p.cell.mass[c];
                    t[3] += p.cell.mass[c] * p.cell.energy_0[c];
                }
            }
            for j in 0..=ext.ny as isize {
                for i in 0..=ext.nx as isize {
                    let n = ext.node(i, j);
                    if p.owned[n] {
                        let (m, u, v) = (p.node.mass[n], p.node.u_0[n], p.node.v_0[n]);
                        t[1] += m * u;
                        t[2] += m * v;
                        t[3] += 0.5 * m * (u * u + v * v);
                    }
                }
            }
        }
        t
    }

    /// The largest |Σ fine volume − coarse quad volume| / coarse volume over
    /// the coarse cells of `region`.
    fn worst_volume_gap(c: &Level, f: &Level, region: IBox<2>) -> f64 {
        let mut worst: f64 = 0.0;
        for cg in region.iter() {
            let (cp, ci, cj) = c.locate_cell(cg).expect("coarse cell");
            let p = &c.patches[cp];
            let q = p.ext.cell_nodes(ci, cj);
            let vc = crate::kernels::quad::lagrange::volume::quad_area(
                &q.map(|k| p.node.x_0[k]),
                &q.map(|k| p.node.y_0[k]),
            );
            let mut vf = 0.0;
            for b in 0..3 {
                for a in 0..3 {
                    let (fp, fi, fj) = f
                        .locate_cell([cg[0] * 3 + a, cg[1] * 3 + b])
                        .expect("fine cell");
                    let fq = &f.patches[fp];
                    vf += fq.cell.volume_0[fq.ext.cell(fi, fj)];
                }
            }
            worst = worst.max((vf - vc).abs() / vc);
        }
        worst
    }

    #[test]
    fn the_coarsening_remap_tiles_the_coarse_cells_and_conserves() {
        let mut c = coarse_with_ghosts(smooth, 3);
        let region = IBox::new([2, 2], [8, 7]);
        let mut f = refine(&c, region.refine(3));
        assert_eq!(f.ng, 3);
        distort_fine(&mut f, 0.2, false);
        let before = totals(&f);
        let gap = worst_volume_gap(&c, &f, region);
        assert!(gap > 1e-3, "the distortion must open a gap: {gap:e}");
        let mats = [material()];
        let out = crate::amr::remap::remap_for_coarsening(&mut f, &[], 3, &mats, false, false)
            .expect("remap")
            .expect("nodes move");
        assert!(out.reached && out.cell_updates > 0);
        let after = totals(&f);
        for (k, what) in ["mass", "x momentum", "y momentum", "energy"]
            .iter()
            .enumerate()
        {
            let scale = if k == 0 || k == 3 {
                before[k].abs()
            } else {
                before[0] * 0.02
            };
            assert!(
                (after[k] - before[k]).abs() < 1e-13 * scale,
                "{what}: {} -> {}",
                before[k],
                after[k]
            );
        }
        let gap = worst_volume_gap(&c, &f, region);
        assert!(gap < 1e-13, "fine volumes vs coarse quad: {gap:e}");
        // Eq. 21 on the remapped cells: no volume defect is left.
        coarsen_level(&f, 3, &mats, false, &mut c);
        for cg in region.iter() {
            let (cp, ci, cj) = c.locate_cell(cg).expect("coarse cell");
            let p = &c.patches[cp];
            let k = p.ext.cell(ci, cj);
            let d = p.cell.volume_defect[k] / p.cell.volume_0[k];
            assert!(d.abs() < 1e-13, "defect {d:e} at {cg:?}");
        }
    }

    #[test]
    fn the_coarsening_remap_keeps_a_constant_state() {
        let c = coarse_with_ghosts(|_, _| [2.5, 0.7, 0.01, -0.02, 0.3, 0.001], 3);
        let region = IBox::new([2, 2], [8, 7]);
        let mut f = refine(&c, region.refine(3));
        distort_fine(&mut f, 0.25, true);
        let mats = [material()];
        crate::amr::remap::remap_for_coarsening(&mut f, &[], 3, &mats, false, true)
            .expect("remap")
            .expect("nodes move");
        for p in &f.patches {
            let s = p.cell.strength.as_ref().expect("s");
            for j in 0..p.ext.ny as isize {
                for i in 0..p.ext.nx as isize {
                    let k = p.ext.cell(i, j);
                    assert!(
                        (p.cell.density_0[k] - 2.5).abs() < 1e-12,
                        "rho {}",
                        p.cell.density_0[k]
                    );
                    assert!(
                        (p.cell.energy_0[k] - 0.7).abs() < 1e-12,
                        "e {}",
                        p.cell.energy_0[k]
                    );
                    assert!((s.eps_p_0[k] - 0.3).abs() < 1e-13);
                    assert!((s.stress_xx_0[k] - 0.001).abs() < 1e-15);
                }
            }
            for j in 0..=p.ext.ny as isize {
                for i in 0..=p.ext.nx as isize {
                    let n = p.ext.node(i, j);
                    assert!((p.node.u_0[n] - 0.01).abs() < 1e-15);
                    assert!((p.node.v_0[n] + 0.02).abs() < 1e-15);
                }
            }
        }
    }
}
