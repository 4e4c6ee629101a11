//! Same-level ghost copies: every patch's ghost cells and ghost nodes from
//! the other patches of its level (through periodic boundaries too). The
//! mirrors beyond physical faces are `bc::mirror`.
//!
//! A [`GhostPlan`] is computed once per patch layout. Each copy moves the
//! intersection of a destination patch's ghost region with a source patch's
//! interior (shifted by a period where needed). Nodes on a shared patch edge
//! belong to both patches and are computed identically in both, so only nodes
//! outside a patch's own node box are copied. [`exchange`] packs each copy
//! into a message from its source and unpacks it into its destination, the
//! shape of a distributed exchange.

use super::DistributionMap;
use crate::boxes::{BoxArray, Domain, IBox, IVec};
use crate::comm::{Comm, Wire};
use crate::mesh::fields::{CellField, NodeField};
use crate::mesh::patch::Patch;
use rayon::prelude::*;

/// One copy from a source patch to a destination patch.
#[derive(Clone, Debug, PartialEq)]
pub struct CopyOp<const D: usize> {
    /// Source patch.
    pub src: usize,
    /// Destination patch.
    pub dst: usize,
    /// Index shift: destination index = source index + shift.
    pub shift: IVec<D>,
    /// Regions to fill, in the destination's index space.
    pub boxes: Vec<IBox<D>>,
}

/// The copies that fill every patch's ghost cells and ghost nodes from the
/// other patches of its level.
#[derive(Clone, Debug, PartialEq)]
pub struct GhostPlan<const D: usize> {
    /// Cell copies.
    pub cells: Vec<CopyOp<D>>,
    /// Node copies.
    pub nodes: Vec<CopyOp<D>>,
    /// For each destination patch, the indices of its cell copies in `cells`.
    pub cells_into: Vec<Vec<usize>>,
    /// For each destination patch, the indices of its node copies in `nodes`.
    pub nodes_into: Vec<Vec<usize>>,
}

impl<const D: usize> GhostPlan<D> {
    /// No copies, for `n` patches.
    fn empty(n: usize) -> Self {
        GhostPlan {
            cells: Vec::new(),
            nodes: Vec::new(),
            cells_into: vec![Vec::new(); n],
            nodes_into: vec![Vec::new(); n],
        }
    }

    /// Plan the same-level copies for patches with interiors `boxes` and `ng`
    /// ghost layers: for each destination patch, for each periodic image
    /// (the unshifted one first), the source patches in order whose cells
    /// or nodes meet its ghost region, found through the box array's index.
    pub fn build(boxes: &BoxArray<D>, domain: &Domain<D>, ng: i64) -> Self {
        let shifts = domain.periodic_shifts();
        let mut plan = Self::empty(boxes.len());
        let all = boxes.boxes();
        for (dst, db) in all.iter().enumerate() {
            let grown = db.grow(ng);
            let grown_nodes = db.nodes().grow(ng);
            // A source's node box meets `grown_nodes` exactly when its cell
            // box meets the cells one layer further out.
            let reach = db.grow(ng + 1);
            for &shift in &shifts {
                let back = std::array::from_fn(|d| -shift[d]);
                for (src, _) in boxes.intersecting(&reach.shift(back)) {
                    if src == dst && shift == [0; D] {
                        continue;
                    }
                    let shifted = all[src].shift(shift);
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

impl GhostPlan<2> {
    /// The copies that make the nodes patches share on their common edges
    /// and corners equal to the copy of the patch that owns them
    /// (`owns(patch, node)`, a node in global index space), in the shape of
    /// a ghost plan (no cell copies): for each patch, for each neighbour in
    /// order whose node box meets its own, the shared nodes that neighbour
    /// owns, as single-node boxes in runs along i. A level's patches compute
    /// their shared nodes alike and need no such copy; a remap that fluxes
    /// across them uses it to start from one value per node.
    pub fn shared_nodes(
        boxes: &BoxArray<2>,
        domain: &Domain<2>,
        owns: impl Fn(usize, IVec<2>) -> bool,
    ) -> Self {
        let mut plan = Self::empty(boxes.len());
        let all = boxes.boxes();
        for (dst, db) in all.iter().enumerate() {
            for &shift in &domain.periodic_shifts() {
                let back = [-shift[0], -shift[1]];
                for (src, _) in boxes.intersecting(&db.grow(1).shift(back)) {
                    if src == dst && shift == [0; 2] {
                        continue;
                    }
                    let shifted = all[src].shift(shift);
                    let Some(common) = db.nodes().intersect(&shifted.nodes()) else {
                        continue;
                    };
                    // Runs along i of the shared nodes the source owns.
                    let mut parts = Vec::new();
                    for j in common.lo[1]..=common.hi[1] {
                        let mut run: Option<i64> = None;
                        for i in common.lo[0]..=common.hi[0] + 1 {
                            let own = i <= common.hi[0] && owns(src, [i - shift[0], j - shift[1]]);
                            match (run, own) {
                                (None, true) => run = Some(i),
                                (Some(a), false) => {
                                    parts.push(IBox::new([a, j], [i - 1, j]));
                                    run = None;
                                }
                                _ => {}
                            }
                        }
                    }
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

/// What names one array of a patch for [`exchange`]: its centring.
pub trait SlotKind: Copy + Send + Sync {
    /// Whether the array is node-centred.
    fn is_node(self) -> bool;
}

/// Where a patch stores the cells and nodes of the level's index space.
pub trait StorageMap<const D: usize>: Copy {
    /// Storage index of level cell (or node, with `node`) `g`.
    fn index(&self, node: bool, g: IVec<D>) -> usize;
}

/// The arrays of a patch that same-level copies move, addressed in the
/// level's index space: what [`exchange`] needs of a patch of any dimension
/// (the 2D [`Patch`] and the 3D hexahedral block implement it). Storage
/// rows must be contiguous along direction 0.
pub trait GhostStore<const D: usize>: Send + Sync {
    /// Names one of the patch's arrays.
    type Slot: SlotKind;
    /// The patch's storage map.
    type Map: StorageMap<D>;
    /// Where the patch stores each index.
    fn map(&self) -> Self::Map;
    /// The array `slot` names, if the patch has it.
    fn slot(&self, slot: Self::Slot) -> Option<&[f64]>;
    /// The array `slot` names, mutably, if the patch has it.
    fn slot_mut(&mut self, slot: Self::Slot) -> Option<&mut [f64]>;
}

/// The storage map of a 2D patch: its extent and interior origin.
#[derive(Clone, Copy, Debug)]
pub struct PatchMap {
    ext: crate::mesh::patch::Extent,
    lo: IVec<2>,
}

impl StorageMap<2> for PatchMap {
    #[inline(always)]
    fn index(&self, node: bool, g: IVec<2>) -> usize {
        let (li, lj) = ((g[0] - self.lo[0]) as isize, (g[1] - self.lo[1]) as isize);
        if node {
            self.ext.node(li, lj)
        } else {
            self.ext.cell(li, lj)
        }
    }
}

impl SlotKind for Slot {
    fn is_node(self) -> bool {
        matches!(self, Slot::Node(_) | Slot::NodeX1 | Slot::NodeY1)
    }
}

impl GhostStore<2> for Patch {
    type Slot = Slot;
    type Map = PatchMap;

    #[inline(always)]
    fn map(&self) -> PatchMap {
        PatchMap {
            ext: self.ext,
            lo: self.cells.lo,
        }
    }

    fn slot(&self, slot: Slot) -> Option<&[f64]> {
        let s = self.cell.strength.as_ref();
        Some(match slot {
            Slot::Node(f) => self.node.get(f),
            Slot::NodeX1 => &self.node.x_1,
            Slot::NodeY1 => &self.node.y_1,
            Slot::Cell(f) => return self.cell.get(f).map(|v| v.as_slice()),
            Slot::Pressure1 => &self.cell.pressure_1,
            Slot::StressXx1 => &s?.stress_xx_1,
            Slot::StressYy1 => &s?.stress_yy_1,
            Slot::StressXy1 => &s?.stress_xy_1,
        })
    }

    fn slot_mut(&mut self, slot: Slot) -> Option<&mut [f64]> {
        Some(match slot {
            Slot::Node(f) => self.node.get_mut(f),
            Slot::NodeX1 => &mut self.node.x_1,
            Slot::NodeY1 => &mut self.node.y_1,
            Slot::Cell(f) => return self.cell.get_mut(f).map(|v| v.as_mut_slice()),
            Slot::Pressure1 => &mut self.cell.pressure_1,
            Slot::StressXx1 => &mut self.cell.strength.as_mut()?.stress_xx_1,
            Slot::StressYy1 => &mut self.cell.strength.as_mut()?.stress_yy_1,
            Slot::StressXy1 => &mut self.cell.strength.as_mut()?.stress_xy_1,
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

/// The rows a copy fills, box after box: (first index, length) in the
/// destination's index space, rows along direction 0.
fn op_rows<const D: usize>(op: &CopyOp<D>) -> impl Iterator<Item = (IVec<D>, usize)> + '_ {
    op.boxes.iter().flat_map(|b| {
        let mut starts = *b;
        starts.hi[0] = b.lo[0];
        let w = b.len(0) as usize;
        starts.iter().map(move |g| (g, w))
    })
}

/// `g` less `shift`: the source index of destination index `g`.
#[inline(always)]
fn unshift<const D: usize>(g: IVec<D>, shift: IVec<D>) -> IVec<D> {
    std::array::from_fn(|d| g[d] - shift[d])
}

/// Values one copy moves per slot.
fn op_len<const D: usize>(op: &CopyOp<D>) -> usize {
    op.boxes.iter().map(|b| b.num_cells() as usize).sum()
}

/// Pack the values `op` moves out of its source patch, slot after slot.
fn pack<const D: usize, P: GhostStore<D>>(
    patches: &[P],
    op: &CopyOp<D>,
    node: bool,
    slots: &[P::Slot],
    msg: &mut Message,
) {
    let sp = &patches[op.src];
    let map = sp.map();
    let len = op_len(op);
    msg.packed = 0;
    let present = slots
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_node() == node)
        .filter_map(|(k, s)| Some((k, sp.slot(*s)?)));
    msg.values.resize(present.clone().count() * len, 0.0);
    let mut at = 0;
    for (k, src) in present {
        msg.packed |= 1 << k;
        for (g, w) in op_rows(op) {
            let s = map.index(node, unshift(g, op.shift));
            copy_run(&mut msg.values[at..at + w], &src[s..s + w]);
            at += w;
        }
    }
}

/// Unpack a message of `op` into its destination patch `dp`.
fn unpack<const D: usize, P: GhostStore<D>>(
    dp: &mut P,
    op: &CopyOp<D>,
    node: bool,
    slots: &[P::Slot],
    msg: &Message,
) {
    let map = dp.map();
    let mut at = 0;
    for (k, slot) in slots.iter().enumerate() {
        if slot.is_node() != node || msg.packed & (1 << k) == 0 {
            continue;
        }
        let Some(dst) = dp.slot_mut(*slot) else {
            at += op_len(op);
            continue;
        };
        for (g, w) in op_rows(op) {
            let d = map.index(node, g);
            copy_run(&mut dst[d..d + w], &msg.values[at..at + w]);
            at += w;
        }
    }
}

/// Apply the same-level copies of `plan` to each slot (at most 64 slots),
/// for the patches this rank owns (`dist`, `comm`).
///
/// Every copy whose source this rank owns packs its values into its message
/// (in parallel: sources are only read); the messages whose destination
/// another rank owns go to it through `comm` (one message per rank); then
/// every destination patch this rank owns unpacks its messages in parallel,
/// in plan order. Copies read patch interiors and write ghosts, so the
/// result depends neither on the order of the copies nor on the thread or
/// rank count. On one thread the copies between this rank's own patches go
/// straight across instead (the same values), and only what goes to other
/// ranks is packed. Allocates only while the buffers grow (and for the
/// messages between ranks).
pub fn exchange<const D: usize, P: GhostStore<D>>(
    patches: &mut [P],
    plan: &GhostPlan<D>,
    dist: &DistributionMap,
    comm: &dyn Comm,
    bufs: &mut ExchangeBuffers,
    slots: &[P::Slot],
) {
    debug_assert!(slots.len() <= 64);
    let distributed = comm.size() > 1;
    let me = comm.rank();
    let mine = |k: usize| !distributed || dist.owns(me, k);
    let (has_cells, has_nodes) = (
        slots.iter().any(|s| !s.is_node()),
        slots.iter().any(|s| s.is_node()),
    );
    // One thread gains nothing from packing its own copies: it packs only
    // what goes to other ranks and copies the rest straight across
    // ([`local_and_remote`]).
    let one_thread = rayon::current_num_threads() == 1;
    let packs = |op: &CopyOp<D>| mine(op.src) && (!one_thread || !mine(op.dst));
    if distributed || !one_thread {
        bufs.cells.resize_with(plan.cells.len(), Message::default);
        bufs.nodes.resize_with(plan.nodes.len(), Message::default);
        let shared: &[P] = patches;
        if has_cells {
            bufs.cells
                .par_iter_mut()
                .zip(&plan.cells)
                .filter(|(_, op)| packs(op))
                .for_each(|(msg, op)| pack(shared, op, false, slots, msg));
        }
        if has_nodes {
            bufs.nodes
                .par_iter_mut()
                .zip(&plan.nodes)
                .filter(|(_, op)| packs(op))
                .for_each(|(msg, op)| pack(shared, op, true, slots, msg));
        }
    }
    if distributed {
        send_remote(plan, dist, comm, bufs, has_cells, has_nodes);
    }
    if one_thread {
        local_and_remote(patches, plan, &mine, bufs, slots, has_cells, has_nodes);
        return;
    }
    let bufs = &*bufs;
    patches
        .par_iter_mut()
        .enumerate()
        .filter(|(d, _)| mine(*d))
        .for_each(|(d, dp)| {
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

/// Send the packed messages of the copies from this rank's patches into
/// other ranks' patches, and receive theirs into the buffers: per copy, its
/// kind (cells 0, nodes 1), number, packed slots and values.
fn send_remote<const D: usize>(
    plan: &GhostPlan<D>,
    dist: &DistributionMap,
    comm: &dyn Comm,
    bufs: &mut ExchangeBuffers,
    has_cells: bool,
    has_nodes: bool,
) {
    let me = comm.rank();
    let mut out: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    let kinds = [
        (has_cells, &plan.cells, &bufs.cells),
        (has_nodes, &plan.nodes, &bufs.nodes),
    ];
    for (kind, (on, ops, msgs)) in kinds.into_iter().enumerate() {
        if !on {
            continue;
        }
        for (k, op) in ops.iter().enumerate() {
            let to = dist.owner(op.dst);
            if dist.owns(me, op.src) && to != me {
                let msg = &msgs[k];
                let o = &mut out[to];
                (kind as u64, k as u64, msg.packed, msg.values.len() as u64).encode(o);
                o.reserve(8 * msg.values.len());
                msg.values
                    .iter()
                    .for_each(|v| o.extend_from_slice(&v.to_le_bytes()));
            }
        }
    }
    for (_, bytes) in crate::comm::exchange_per_rank(comm, out) {
        let mut rest = bytes.as_slice();
        while !rest.is_empty() {
            let (kind, k, packed, len) = <(u64, u64, u64, u64)>::decode(&mut rest);
            let msg = if kind == 0 {
                &mut bufs.cells[k as usize]
            } else {
                &mut bufs.nodes[k as usize]
            };
            msg.packed = packed;
            msg.values.clear();
            let (values, after) = rest.split_at(8 * len as usize);
            msg.values.extend(
                values
                    .chunks_exact(8)
                    .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
            );
            rest = after;
        }
    }
}

/// The destination side of [`exchange`] on one thread: each destination
/// patch this rank owns takes its copies in plan order,
/// straight from the source patch when this rank owns it, else from the
/// message received (the order of the copies into one patch is the plan's,
/// as on any rank count, so a ghost node two sources share ends with the
/// same source's bits).
fn local_and_remote<const D: usize, P: GhostStore<D>>(
    patches: &mut [P],
    plan: &GhostPlan<D>,
    mine: &dyn Fn(usize) -> bool,
    bufs: &ExchangeBuffers,
    slots: &[P::Slot],
    has_cells: bool,
    has_nodes: bool,
) {
    let kinds = [
        (has_cells, false, &plan.cells, &plan.cells_into, &bufs.cells),
        (has_nodes, true, &plan.nodes, &plan.nodes_into, &bufs.nodes),
    ];
    for d in (0..patches.len()).filter(|&d| mine(d)) {
        for &(on, node, ops, into, msgs) in &kinds {
            if !on {
                continue;
            }
            for &k in &into[d] {
                let op = &ops[k];
                if !mine(op.src) {
                    unpack(&mut patches[d], op, node, slots, &msgs[k]);
                    continue;
                }
                for &slot in slots.iter().filter(|s| s.is_node() == node) {
                    copy_op(patches, op, slot);
                }
            }
        }
    }
}

/// One copy of one slot, straight from the source patch to the destination.
fn copy_op<const D: usize, P: GhostStore<D>>(patches: &mut [P], op: &CopyOp<D>, slot: P::Slot) {
    let node = slot.is_node();
    if op.src == op.dst {
        let p = &mut patches[op.dst];
        let map = p.map();
        let Some(arr) = p.slot_mut(slot) else { return };
        for (g, w) in op_rows(op) {
            let d = map.index(node, g);
            let s = map.index(node, unshift(g, op.shift));
            arr.copy_within(s..s + w, d);
        }
    } else {
        let (sp, dp) = pair(patches, op.src, op.dst);
        let (smap, dmap) = (sp.map(), dp.map());
        let (Some(src), Some(dst)) = (sp.slot(slot), dp.slot_mut(slot)) else {
            return;
        };
        for (g, w) in op_rows(op) {
            let d = dmap.index(node, g);
            let s = smap.index(node, unshift(g, op.shift));
            copy_run(&mut dst[d..d + w], &src[s..s + w]);
        }
    }
}

/// Two distinct patches, one shared and one mutable.
fn pair<P>(patches: &mut [P], src: usize, dst: usize) -> (&P, &mut P) {
    debug_assert_ne!(src, dst);
    if src < dst {
        let (a, b) = patches.split_at_mut(dst);
        (&a[src], &mut b[0])
    } else {
        let (a, b) = patches.split_at_mut(src);
        (&b[0], &mut a[dst])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::Serial;

    fn domain(nx: i64, ny: i64, periodic: [bool; 2]) -> Domain<2> {
        Domain {
            cells: IBox::new([0, 0], [nx - 1, ny - 1]),
            periodic,
        }
    }

    fn patches_with_global_index(boxes: &[IBox<2>]) -> Vec<Patch> {
        boxes
            .iter()
            .map(|b| crate::mesh::patch::with_global_index(*b))
            .collect()
    }

    /// The plan as the definition reads: every destination, every periodic
    /// image, every source in order (no index).
    fn brute_force_plan(boxes: &[IBox<2>], domain: &Domain<2>, ng: i64) -> GhostPlan<2> {
        let mut plan = GhostPlan {
            cells: Vec::new(),
            nodes: Vec::new(),
            cells_into: vec![Vec::new(); boxes.len()],
            nodes_into: vec![Vec::new(); boxes.len()],
        };
        for (dst, db) in boxes.iter().enumerate() {
            for &shift in &domain.periodic_shifts() {
                for (src, sb) in boxes.iter().enumerate() {
                    if src == dst && shift == [0, 0] {
                        continue;
                    }
                    let shifted = sb.shift(shift);
                    if let Some(c) = db.grow(ng).intersect(&shifted) {
                        let parts = c.difference(db);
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
                    if let Some(c) = db.nodes().grow(ng).intersect(&shifted.nodes()) {
                        let parts = c.difference(&db.nodes());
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

    proptest::proptest! {
        #[test]
        fn the_indexed_plan_is_the_brute_force_plan(
            nx in 1i64..40,
            ny in 1i64..40,
            mx in 1i64..12,
            my in 1i64..12,
            periodic in proptest::prelude::any::<[bool; 2]>(),
            ng in 1i64..4,
            keep in proptest::collection::vec(proptest::prelude::any::<bool>(), 0..60),
        ) {
            let dom = domain(nx, ny, periodic);
            let boxes: Vec<IBox<2>> = dom
                .cells
                .chop([mx, my])
                .into_iter()
                .enumerate()
                .filter(|(k, _)| keep.get(*k).copied().unwrap_or(true))
                .map(|(_, b)| b)
                .collect();
            let plan = GhostPlan::build(&BoxArray::new(boxes.clone()), &dom, ng);
            proptest::prop_assert_eq!(plan, brute_force_plan(&boxes, &dom, ng));
        }
    }

    #[test]
    fn copies_fill_ghosts_from_neighbours_and_periodic_images() {
        let dom = domain(8, 6, [false, true]);
        let boxes = dom.cells.chop([3, 4]);
        let plan = GhostPlan::build(&BoxArray::new(boxes.clone()), &dom, 2);
        let mut patches = patches_with_global_index(&boxes);
        let mut bufs = ExchangeBuffers::default();
        let one = DistributionMap::single(boxes.len());
        exchange(
            &mut patches,
            &plan,
            &one,
            &Serial,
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

    /// Over 1 to 4 ranks (threads of one process), round robin, each rank
    /// on one worker thread (its own copies straight across) and on two
    /// (every copy packed): every patch a rank owns gets the same ghosts as
    /// in one process, although the patches it does not own hold no fields
    /// (so a copy read from them directly, not through a message, is out
    /// of bounds).
    #[test]
    fn a_distributed_exchange_fills_the_owned_patches_as_one_process_does() {
        use crate::comm::threads::ThreadComm;
        let dom = domain(11, 7, [false, true]);
        let boxes = dom.cells.chop([4, 3]);
        let plan = GhostPlan::build(&BoxArray::new(boxes.clone()), &dom, 2);
        let slots = [
            Slot::Cell(CellField::Energy),
            Slot::Node(NodeField::X),
            Slot::Node(NodeField::Y),
        ];
        let serial = {
            let mut patches = patches_with_global_index(&boxes);
            let one = DistributionMap::single(boxes.len());
            let mut bufs = ExchangeBuffers::default();
            exchange(&mut patches, &plan, &one, &Serial, &mut bufs, &slots);
            patches
        };
        for (ranks, threads) in (1..=4).flat_map(|r| [(r, 1), (r, 2)]) {
            let dist = DistributionMap::round_robin(boxes.len(), ranks);
            let per_rank = ThreadComm::run(ranks, |c| {
                let mut patches = patches_with_global_index(&boxes);
                for (k, p) in patches.iter_mut().enumerate() {
                    if !dist.owns(c.rank(), k) {
                        p.release();
                    }
                }
                let mut bufs = ExchangeBuffers::default();
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .expect("thread pool")
                    .install(|| {
                        exchange(&mut patches, &plan, &dist, c, &mut bufs, &slots);
                        exchange(&mut patches, &plan, &dist, c, &mut bufs, &slots);
                    });
                patches
            });
            for (r, patches) in per_rank.iter().enumerate() {
                for k in dist.owned(r) {
                    let (a, b) = (&patches[k], &serial[k]);
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(&a.cell.energy_0),
                        bits(&b.cell.energy_0),
                        "{ranks} ranks of {threads} threads, patch {k}"
                    );
                    assert_eq!(
                        bits(&a.node.x_0),
                        bits(&b.node.x_0),
                        "{ranks} ranks of {threads} threads, patch {k}"
                    );
                    assert_eq!(
                        bits(&a.node.y_0),
                        bits(&b.node.y_0),
                        "{ranks} ranks of {threads} threads, patch {k}"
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
        let plan = GhostPlan::build(&BoxArray::new(boxes.to_vec()), dom, 2);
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
                    let one = DistributionMap::single(boxes.len());
                    exchange(&mut patches, &plan, &one, &Serial, &mut bufs, &slots);
                    exchange(&mut patches, &plan, &one, &Serial, &mut bufs, &slots);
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
}
