//! Ghost fill on one level: copies from the other patches of the level
//! (through periodic boundaries too), then mirror reflection across physical
//! boundaries (paper §3: "ghost cells are created by a mirror reflection across
//! the boundary").
//!
//! A [`GhostPlan`] is computed once per patch layout. Each copy moves the
//! intersection of a destination patch's ghost region with a source patch's
//! interior (shifted by a period where needed). Nodes on a shared patch edge
//! belong to both patches and are computed identically in both, so only nodes
//! outside a patch's own node box are copied.
//!
//! Mirror values beyond physical boundaries feed only stencils (the viscosity
//! limiter, gradients); they never act as forces: see `Patch::active`.

use crate::mesh::fields::{CellField, NodeField};
use crate::mesh::ibox::{Domain, IBox};
use crate::mesh::patch::Patch;
use rayon::prelude::*;

/// One copy from a source patch to a destination patch.
#[derive(Clone, Debug, PartialEq)]
pub struct CopyOp {
    /// Source patch.
    pub src: usize,
    /// Destination patch.
    pub dst: usize,
    /// Index shift: destination index = source index + shift.
    pub shift: [i64; 2],
    /// Regions to fill, in the destination's index space.
    pub boxes: Vec<IBox<2>>,
}

/// The copies that fill every patch's ghost cells and ghost nodes from the
/// other patches of its level.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GhostPlan {
    /// Cell copies.
    pub cells: Vec<CopyOp>,
    /// Node copies.
    pub nodes: Vec<CopyOp>,
    /// For each destination patch, the indices of its cell copies in `cells`.
    pub cells_into: Vec<Vec<usize>>,
    /// For each destination patch, the indices of its node copies in `nodes`.
    pub nodes_into: Vec<Vec<usize>>,
}

impl GhostPlan {
    /// Plan the same-level copies for patches with interiors `boxes` and `ng`
    /// ghost layers.
    pub fn build(boxes: &[IBox<2>], domain: &Domain<2>, ng: i64) -> Self {
        let shifts = domain.periodic_shifts();
        let mut plan = GhostPlan {
            cells_into: vec![Vec::new(); boxes.len()],
            nodes_into: vec![Vec::new(); boxes.len()],
            ..GhostPlan::default()
        };
        for (dst, db) in boxes.iter().enumerate() {
            let grown = db.grow(ng);
            let grown_nodes = db.nodes().grow(ng);
            for &shift in &shifts {
                for (src, sb) in boxes.iter().enumerate() {
                    if src == dst && shift == [0, 0] {
                        continue;
                    }
                    let shifted = sb.shift(shift);
                    if let Some(common) = grown.intersect(&shifted) {
                        let parts = common.difference(db);
                        if !parts.is_empty() {
                            plan.cells_into[dst].push(plan.cells.len());
                            plan.cells.push(CopyOp {
                                src,
                                dst,
                                shift,
                                boxes: parts,
                            });
                        }
                    }
                    if let Some(common) = grown_nodes.intersect(&shifted.nodes()) {
                        let parts = common.difference(&db.nodes());
                        if !parts.is_empty() {
                            plan.nodes_into[dst].push(plan.nodes.len());
                            plan.nodes.push(CopyOp {
                                src,
                                dst,
                                shift,
                                boxes: parts,
                            });
                        }
                    }
                }
            }
        }
        plan
    }
}

/// Which array of a patch a ghost operation moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// A node field at time level n.
    Node(NodeField),
    /// Predicted node x (the mid-step exchange).
    NodeX1,
    /// Predicted node y.
    NodeY1,
    /// A cell field at time level n.
    Cell(CellField),
    /// Predicted pressure.
    Pressure1,
    /// Predicted s_xx.
    StressXx1,
    /// Predicted s_yy.
    StressYy1,
    /// Predicted s_xy.
    StressXy1,
}

impl Slot {
    /// Whether the slot is node-centred.
    pub fn is_node(self) -> bool {
        matches!(self, Slot::Node(_) | Slot::NodeX1 | Slot::NodeY1)
    }

    fn get(self, p: &Patch) -> Option<&[f64]> {
        let s = p.cell.strength.as_ref();
        Some(match self {
            Slot::Node(f) => p.node.get(f),
            Slot::NodeX1 => &p.node.x_1,
            Slot::NodeY1 => &p.node.y_1,
            Slot::Cell(f) => return p.cell.get(f).map(|v| v.as_slice()),
            Slot::Pressure1 => &p.cell.pressure_1,
            Slot::StressXx1 => &s?.stress_xx_1,
            Slot::StressYy1 => &s?.stress_yy_1,
            Slot::StressXy1 => &s?.stress_xy_1,
        })
    }

    fn get_mut(self, p: &mut Patch) -> Option<&mut [f64]> {
        Some(match self {
            Slot::Node(f) => p.node.get_mut(f),
            Slot::NodeX1 => &mut p.node.x_1,
            Slot::NodeY1 => &mut p.node.y_1,
            Slot::Cell(f) => return p.cell.get_mut(f).map(|v| v.as_mut_slice()),
            Slot::Pressure1 => &mut p.cell.pressure_1,
            Slot::StressXx1 => &mut p.cell.strength.as_mut()?.stress_xx_1,
            Slot::StressYy1 => &mut p.cell.strength.as_mut()?.stress_yy_1,
            Slot::StressXy1 => &mut p.cell.strength.as_mut()?.stress_xy_1,
        })
    }
}

/// Message buffers of the same-level exchange: for each copy of the plan, the
/// values it moves (slot after slot, box after box, row after row), and which
/// slots its source had. Kept between exchanges so that a step does not
/// allocate once they have grown.
#[derive(Clone, Debug, Default)]
pub struct ExchangeBuffers {
    cells: Vec<Message>,
    nodes: Vec<Message>,
}

/// The packed values of one copy.
#[derive(Clone, Debug, Default)]
struct Message {
    values: Vec<f64>,
    /// Bit s is set when slot s of the exchange was packed.
    packed: u64,
}

/// Copy a run of a row. Ghost strips across a vertical patch edge are one to
/// three values long per row, where a call to `memcpy` costs more than the
/// copy: those lengths are copied as fixed-size arrays.
#[inline(always)]
fn copy_run(dst: &mut [f64], src: &[f64]) {
    match src.len() {
        1 => dst[0] = src[0],
        2 => dst[..2].copy_from_slice(&src[..2]),
        3 => dst[..3].copy_from_slice(&src[..3]),
        4 => dst[..4].copy_from_slice(&src[..4]),
        _ => dst.copy_from_slice(src),
    }
}

/// Storage index of level index (i, j) in a patch with extent `ext` and
/// interior origin `lo`; rows are contiguous in i.
#[inline(always)]
fn storage(ext: crate::mesh::patch::Extent, lo: [i64; 2], node: bool, i: i64, j: i64) -> usize {
    let (li, lj) = ((i - lo[0]) as isize, (j - lo[1]) as isize);
    if node {
        ext.node(li, lj)
    } else {
        ext.cell(li, lj)
    }
}

/// The rows a copy fills, box after box: (first i, j, length) in the
/// destination's index space.
fn op_rows(op: &CopyOp) -> impl Iterator<Item = (i64, i64, usize)> + '_ {
    op.boxes
        .iter()
        .flat_map(|b| (b.lo[1]..=b.hi[1]).map(move |j| (b.lo[0], j, b.len(0) as usize)))
}

/// Values one copy moves per slot.
fn op_len(op: &CopyOp) -> usize {
    op.boxes.iter().map(|b| b.num_cells() as usize).sum()
}

/// Pack the values `op` moves out of its source patch, slot after slot.
fn pack(patches: &[Patch], op: &CopyOp, node: bool, slots: &[Slot], msg: &mut Message) {
    let sp = &patches[op.src];
    let (ext, lo) = (sp.ext, sp.cells.lo);
    let [sx, sy] = op.shift;
    let len = op_len(op);
    msg.packed = 0;
    let present = slots
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_node() == node)
        .filter_map(|(k, s)| Some((k, s.get(sp)?)));
    msg.values.resize(present.clone().count() * len, 0.0);
    let mut at = 0;
    for (k, src) in present {
        msg.packed |= 1 << k;
        for (i, j, w) in op_rows(op) {
            let s = storage(ext, lo, node, i - sx, j - sy);
            copy_run(&mut msg.values[at..at + w], &src[s..s + w]);
            at += w;
        }
    }
}

/// Unpack a message of `op` into its destination patch `dp`.
fn unpack(dp: &mut Patch, op: &CopyOp, node: bool, slots: &[Slot], msg: &Message) {
    let (ext, lo) = (dp.ext, dp.cells.lo);
    let mut at = 0;
    for (k, slot) in slots.iter().enumerate() {
        if slot.is_node() != node || msg.packed & (1 << k) == 0 {
            continue;
        }
        let Some(dst) = slot.get_mut(dp) else {
            at += op_len(op);
            continue;
        };
        for (i, j, w) in op_rows(op) {
            let d = storage(ext, lo, node, i, j);
            copy_run(&mut dst[d..d + w], &msg.values[at..at + w]);
            at += w;
        }
    }
}

/// Apply the same-level copies of `plan` to each slot (at most 64 slots).
///
/// The shape of a distributed exchange: every copy packs its values into its
/// message in parallel (sources are only read), then every destination patch
/// unpacks its messages in parallel, in plan order. Copies read patch
/// interiors and write ghosts, so the result does not depend on the order of
/// the copies or on the thread count. On one thread the copies go straight
/// across instead (the same values). Allocates only while the buffers grow.
pub fn exchange(
    patches: &mut [Patch],
    plan: &GhostPlan,
    bufs: &mut ExchangeBuffers,
    slots: &[Slot],
) {
    debug_assert!(slots.len() <= 64);
    if rayon::current_num_threads() == 1 {
        // One thread gains nothing from messages: copy straight across.
        direct(patches, plan, slots);
        return;
    }
    let (has_cells, has_nodes) = (
        slots.iter().any(|s| !s.is_node()),
        slots.iter().any(|s| s.is_node()),
    );
    bufs.cells.resize_with(plan.cells.len(), Message::default);
    bufs.nodes.resize_with(plan.nodes.len(), Message::default);
    {
        let shared: &[Patch] = patches;
        if has_cells {
            bufs.cells
                .par_iter_mut()
                .zip(&plan.cells)
                .for_each(|(msg, op)| pack(shared, op, false, slots, msg));
        }
        if has_nodes {
            bufs.nodes
                .par_iter_mut()
                .zip(&plan.nodes)
                .for_each(|(msg, op)| pack(shared, op, true, slots, msg));
        }
    }
    let bufs = &*bufs;
    patches.par_iter_mut().enumerate().for_each(|(d, dp)| {
        if has_cells {
            for &k in &plan.cells_into[d] {
                unpack(dp, &plan.cells[k], false, slots, &bufs.cells[k]);
            }
        }
        if has_nodes {
            for &k in &plan.nodes_into[d] {
                unpack(dp, &plan.nodes[k], true, slots, &bufs.nodes[k]);
            }
        }
    });
}

/// Two distinct patches, one shared and one mutable.
fn pair(patches: &mut [Patch], src: usize, dst: usize) -> (&Patch, &mut Patch) {
    debug_assert_ne!(src, dst);
    if src < dst {
        let (a, b) = patches.split_at_mut(dst);
        (&a[src], &mut b[0])
    } else {
        let (a, b) = patches.split_at_mut(src);
        (&b[0], &mut a[dst])
    }
}

/// [`exchange`] on one thread: each copy straight from source to destination,
/// slot after slot, copy after copy in plan order.
fn direct(patches: &mut [Patch], plan: &GhostPlan, slots: &[Slot]) {
    for &slot in slots {
        let node = slot.is_node();
        let ops = if node { &plan.nodes } else { &plan.cells };
        for op in ops {
            let [sx, sy] = op.shift;
            if op.src == op.dst {
                let p = &mut patches[op.dst];
                let (ext, lo) = (p.ext, p.cells.lo);
                let Some(arr) = slot.get_mut(p) else { continue };
                for (i, j, w) in op_rows(op) {
                    let d = storage(ext, lo, node, i, j);
                    let s = storage(ext, lo, node, i - sx, j - sy);
                    arr.copy_within(s..s + w, d);
                }
            } else {
                let (sp, dp) = pair(patches, op.src, op.dst);
                let (sext, slo) = (sp.ext, sp.cells.lo);
                let (dext, dlo) = (dp.ext, dp.cells.lo);
                let (Some(src), Some(dst)) = (slot.get(sp), slot.get_mut(dp)) else {
                    continue;
                };
                for (i, j, w) in op_rows(op) {
                    let d = storage(dext, dlo, node, i, j);
                    let s = storage(sext, slo, node, i - sx, j - sy);
                    copy_run(&mut dst[d..d + w], &src[s..s + w]);
                }
            }
        }
    }
}

/// How ghost node velocities are mirrored across a physical face (they feed the
/// viscosity limiter only).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaceFill {
    /// The face is periodic: filled by copies, no mirror.
    Periodic,
    /// Free surface: velocities mirrored evenly.
    Free,
    /// Wall, driven face or axis: normal velocity odd about the face's, tangential even.
    Reflect,
    /// Clamped: velocity odd about the face's.
    Clamp,
}

/// Mirror-fill the ghost cells and nodes of `p` that lie beyond the physical
/// faces of `domain` (faces ordered x−, x+, y−, y+). X-faces first over all
/// rows, then y-faces over all columns, so corner regions come out mirrored
/// twice. Cell fields are copied evenly; node positions are point-reflected
/// through the boundary node, x_g = 2 x_b − x_m. Does not allocate.
pub fn fill_physical(
    p: &mut Patch,
    domain: &Domain<2>,
    faces: &[FaceFill; 4],
    cell_slots: &[CellField],
) {
    let ng = p.ext.ng as isize;
    for d in 0..2 {
        if domain.periodic[d] {
            continue;
        }
        for side in 0..2 {
            let face = faces[2 * d + side];
            let touches = if side == 0 {
                p.cells.lo[d] == domain.cells.lo[d]
            } else {
                p.cells.hi[d] == domain.cells.hi[d]
            };
            if !touches || face == FaceFill::Periodic {
                continue;
            }
            mirror(p, d, side, face, domain, ng, cell_slots);
        }
    }
}

/// The mirror image of boundary node b's neighbour m across b: position
/// point-reflected, velocity by the face's rule.
#[inline(always)]
fn ghost_node(
    face: FaceFill,
    (xb, yb): (f64, f64),
    (xm, ym): (f64, f64),
    (ub, vb): (f64, f64),
    (um, vm): (f64, f64),
) -> [f64; 4] {
    let (ug, vg) = match face {
        FaceFill::Free | FaceFill::Periodic => (um, vm),
        FaceFill::Clamp => (2.0 * ub - um, 2.0 * vb - vm),
        FaceFill::Reflect => {
            let (nx, ny) = (xb - xm, yb - ym);
            let l = (nx * nx + ny * ny).sqrt();
            if l > 0.0 {
                let (nx, ny) = (nx / l, ny / l);
                let rel = (um - ub) * nx + (vm - vb) * ny;
                (um - 2.0 * rel * nx, vm - 2.0 * rel * ny)
            } else {
                (um, vm)
            }
        }
    };
    [2.0 * xb - xm, 2.0 * yb - ym, ug, vg]
}

/// Row `g` of `arr` (length `len`, mutable) beside rows `a` and `b` (read),
/// all three disjoint and `g` either before or after both.
fn rows3(
    arr: &mut [f64],
    g: usize,
    a: usize,
    b: usize,
    len: usize,
) -> (&mut [f64], &[f64], &[f64]) {
    let base = a.min(b);
    if g < base {
        let (lo, hi) = arr.split_at_mut(base);
        let hi: &[f64] = hi;
        (
            &mut lo[g..g + len],
            &hi[a - base..a - base + len],
            &hi[b - base..b - base + len],
        )
    } else {
        let (lo, hi) = arr.split_at_mut(g);
        let lo: &[f64] = lo;
        (&mut hi[..len], &lo[a..a + len], &lo[b..b + len])
    }
}

fn mirror(
    p: &mut Patch,
    d: usize,
    side: usize,
    face: FaceFill,
    domain: &Domain<2>,
    ng: isize,
    cell_slots: &[CellField],
) {
    let ext = p.ext;
    let n_cells = [ext.nx as isize, ext.ny as isize];
    // Local index range of the other direction, ghosts included.
    let o = 1 - d;
    let (o0, o1_cells, o1_nodes) = (-ng, n_cells[o] + ng - 1, n_cells[o] + ng);
    // Cell layers: boundary cell b (local), inward step `inw`.
    let (bcell, inw): (isize, isize) = if side == 0 {
        (0, 1)
    } else {
        (n_cells[d] - 1, -1)
    };
    // The domain's extent in d in local cell indices, to clamp partners.
    let dom_lo = (domain.cells.lo[d] - p.cells.lo[d]) as isize;
    let dom_hi = (domain.cells.hi[d] - p.cells.lo[d]) as isize;
    let at = |a: isize, b: isize| if d == 0 { (a, b) } else { (b, a) };
    // A layer of ghost cells is a row (y-faces, contiguous) or a column
    // (x-faces: the same position in every row of the storage, since the
    // layer spans the ghost rows too).
    let len = (o1_cells - o0 + 1) as usize;
    let cs = ext.cell_stride();
    for &f in cell_slots {
        let Some(arr) = p.cell.get_mut(f) else {
            continue;
        };
        for k in 0..ng {
            let ghost = bcell - inw * (k + 1);
            let partner = (bcell + inw * k).clamp(dom_lo, dom_hi);
            let (gi, gj) = at(ghost, o0);
            let (pi, pj) = at(partner, o0);
            let (g0, p0) = (ext.cell(gi, gj), ext.cell(pi, pj));
            if d == 1 {
                arr.copy_within(p0..p0 + len, g0);
            } else {
                for row in arr.chunks_exact_mut(cs) {
                    row[g0] = row[p0];
                }
            }
        }
    }
    // Node layers: boundary node b, ghosts b − inw·k, partners b + inw·k.
    let bnode = if side == 0 { 0 } else { n_cells[d] };
    let nd_lo = dom_lo;
    let nd_hi = dom_hi + 1;
    let nf = &mut p.node;
    let ns = ext.node_stride();
    let nlen = (o1_nodes - o0 + 1) as usize;
    for k in 1..=ng {
        let ghost = bnode - inw * k;
        let partner = (bnode + inw * k).clamp(nd_lo, nd_hi);
        let first = |a: isize| {
            let (i, j) = at(a, o0);
            ext.node(i, j)
        };
        let (g0, m0, b0) = (first(ghost), first(partner), first(bnode));
        if d == 0 {
            // Columns: the ghost, partner and boundary nodes of every row.
            let rows = nf
                .x_0
                .chunks_exact_mut(ns)
                .zip(nf.y_0.chunks_exact_mut(ns))
                .zip(nf.u_0.chunks_exact_mut(ns))
                .zip(nf.v_0.chunks_exact_mut(ns));
            for (((x, y), u), v) in rows {
                let n = ghost_node(
                    face,
                    (x[b0], y[b0]),
                    (x[m0], y[m0]),
                    (u[b0], v[b0]),
                    (u[m0], v[m0]),
                );
                (x[g0], y[g0], u[g0], v[g0]) = (n[0], n[1], n[2], n[3]);
            }
        } else {
            // Rows: the ghost row beyond the partner and boundary rows.
            let (xg, xm, xb) = rows3(&mut nf.x_0, g0, m0, b0, nlen);
            let (yg, ym, yb) = rows3(&mut nf.y_0, g0, m0, b0, nlen);
            let (ug, um, ub) = rows3(&mut nf.u_0, g0, m0, b0, nlen);
            let (vg, vm, vb) = rows3(&mut nf.v_0, g0, m0, b0, nlen);
            for t in 0..nlen {
                let n = ghost_node(
                    face,
                    (xb[t], yb[t]),
                    (xm[t], ym[t]),
                    (ub[t], vb[t]),
                    (um[t], vm[t]),
                );
                (xg[t], yg[t], ug[t], vg[t]) = (n[0], n[1], n[2], n[3]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn domain(nx: i64, ny: i64, periodic: [bool; 2]) -> Domain<2> {
        Domain {
            cells: IBox::new([0, 0], [nx - 1, ny - 1]),
            periodic,
        }
    }

    fn patches_with_global_index(boxes: &[IBox<2>]) -> Vec<Patch> {
        boxes
            .iter()
            .map(|b| {
                let mut p = Patch::new(*b, 2, false, false);
                for j in 0..p.ext.ny as isize {
                    for i in 0..p.ext.nx as isize {
                        let g = p.global(i, j);
                        let c = p.ext.cell(i, j);
                        p.cell.energy_0[c] = (g[0] * 1000 + g[1]) as f64;
                    }
                }
                for j in 0..=p.ext.ny as isize {
                    for i in 0..=p.ext.nx as isize {
                        let g = p.global(i, j);
                        let n = p.ext.node(i, j);
                        p.node.x_0[n] = g[0] as f64;
                        p.node.y_0[n] = g[1] as f64;
                    }
                }
                p
            })
            .collect()
    }

    #[test]
    fn copies_fill_ghosts_from_neighbours_and_periodic_images() {
        let dom = domain(8, 6, [false, true]);
        let boxes = dom.cells.chop([3, 4]);
        let plan = GhostPlan::build(&boxes, &dom, 2);
        let mut patches = patches_with_global_index(&boxes);
        let mut bufs = ExchangeBuffers::default();
        exchange(
            &mut patches,
            &plan,
            &mut bufs,
            &[Slot::Cell(CellField::Energy), Slot::Node(NodeField::X)],
        );
        for p in &patches {
            for j in -2..p.ext.ny as isize + 2 {
                for i in -2..p.ext.nx as isize + 2 {
                    let g = p.global(i, j);
                    if g[0] < 0 || g[0] > 7 {
                        continue; // beyond the physical x faces
                    }
                    let gj = g[1].rem_euclid(6);
                    let want = (g[0] * 1000 + gj) as f64;
                    assert_eq!(
                        p.cell.energy_0[p.ext.cell(i, j)],
                        want,
                        "patch {:?} cell {:?}",
                        p.cells,
                        g
                    );
                }
            }
        }
    }

    #[test]
    fn exchange_is_the_same_on_any_thread_count_and_skips_absent_slots() {
        // Uneven patches (ghost strips of one, two and many values per row),
        // and one patch copying onto itself across the period; periodic in y,
        // a slot no patch has (strength) among present ones.
        let dom = domain(11, 7, [false, true]);
        for boxes in [dom.cells.chop([4, 3]), vec![dom.cells]] {
            check_exchange(&dom, &boxes);
        }
    }

    fn check_exchange(dom: &Domain<2>, boxes: &[IBox<2>]) {
        let plan = GhostPlan::build(boxes, dom, 2);
        let slots = [
            Slot::Cell(CellField::Energy),
            Slot::StressXx1,
            Slot::Node(NodeField::X),
            Slot::Node(NodeField::Y),
        ];
        let run = |threads: usize| {
            let mut patches = patches_with_global_index(boxes);
            let mut bufs = ExchangeBuffers::default();
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool")
                .install(|| {
                    // Twice through the same buffers: the second exchange
                    // reuses what the first grew.
                    exchange(&mut patches, &plan, &mut bufs, &slots);
                    exchange(&mut patches, &plan, &mut bufs, &slots);
                });
            patches
                .iter()
                .map(|p| {
                    (
                        p.cell.energy_0.clone(),
                        p.node.x_0.clone(),
                        p.node.y_0.clone(),
                    )
                })
                .collect::<Vec<_>>()
        };
        let one = run(1);
        assert_eq!(one, run(3));
        // And it is the copy: every ghost node inside the domain holds its
        // global index.
        for (p, (_, x, _)) in patches_with_global_index(boxes).iter().zip(&one) {
            for j in -2..=p.ext.ny as isize + 2 {
                for i in -2..=p.ext.nx as isize + 2 {
                    let g = p.global(i, j);
                    if (0..=11).contains(&g[0]) {
                        assert_eq!(x[p.ext.node(i, j)], g[0] as f64, "node {g:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn mirror_reflects_positions_through_the_boundary_node() {
        let dom = domain(4, 3, [false, false]);
        let boxes = [dom.cells];
        let mut patches = patches_with_global_index(&boxes);
        let p = &mut patches[0];
        fill_physical(p, &dom, &[FaceFill::Free; 4], &[CellField::Energy]);
        // x_g(−k) = −k, x_g(4 + k) = 4 + k: a straight mesh continues straight.
        assert_eq!(p.node.x_0[p.ext.node(-2, 1)], -2.0);
        assert_eq!(p.node.x_0[p.ext.node(6, 1)], 6.0);
        assert_eq!(p.node.y_0[p.ext.node(-2, -2)], -2.0);
        // Cells: ghost −1 copies cell 0, ghost −2 copies cell 1.
        assert_eq!(p.cell.energy_0[p.ext.cell(-1, 0)], 0.0);
        assert_eq!(p.cell.energy_0[p.ext.cell(-2, 0)], 1000.0);
        assert_eq!(p.cell.energy_0[p.ext.cell(-2, -2)], 1001.0);
    }
}
