//! A 3D level of many blocks of hexahedra: the blocks tile the level's box,
//! a distribution map says which rank owns each, and the Lagrange step runs
//! on every owned block with the same-level ghost copies of the 2D levels
//! ([`crate::distribution::ghost::exchange`], generic over the dimension and
//! the patch) between its stages:
//!
//! ```text
//! exchange   nodes x, u and cells ρ, e, P, c, s, εp, Y_h, D at n (two layers)
//! predict    mirrored ghost nodes, F(n), uᵖ, xᵖ          (steps 1–3)
//! exchange   predicted nodes xᵖ, uᵖ
//! predict    cells, F̄ on the interior and one ghost layer (steps 4–10)
//! correct    uⁿ⁺¹, xⁿ⁺¹, cells, the stable step           (steps 11–18)
//! ```
//!
//! A block computes the first layer of cells beyond its faces between
//! blocks exactly as their owner does (same inputs, same arithmetic), so a
//! node on such a face sums the same eight corner forces in the same order
//! as in one block: the level's fields are those of one block of the whole
//! box, bit for bit, on any layout of blocks, any number of ranks and any
//! number of threads. Sums over the level (energies, mass, boundary work)
//! add one partial per block in block order, so they depend on the layout
//! of blocks at round-off only, never on the rank count.

use crate::amr::remap::{AleParams, RemapOutcome};
use crate::boxes::{Domain, IBox};
use crate::comm::{Comm, Serial, all_gather, min_loc, ordered_sum};
use crate::distribution::ghost::{GhostStore, SlotKind, StorageMap};
use crate::distribution::layout::Layout;
use crate::kernels::hex::extent::Extent3;
use crate::kernels::hex::lagrange::{Block, DtLimit3, Face, Fault, Params, Placement};
use crate::kernels::hex::remap::{self, BlockAle};
use rayon::prelude::*;
use std::sync::Arc;

/// The arrays of a block that same-level copies move.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot3 {
    /// Node position component at n.
    X(usize),
    /// Node velocity component at n.
    U(usize),
    /// Predicted node position component.
    X1(usize),
    /// Predicted node velocity component.
    U1(usize),
    /// Density at n.
    Density,
    /// Specific internal energy at n.
    Energy,
    /// Pressure at n.
    Pressure,
    /// Sound speed at n.
    SoundSpeed,
    /// Deviatoric stress component at n (s_xx, s_yy, s_xy, s_yz, s_zx).
    Stress(usize),
    /// Equivalent plastic strain at n.
    EpsP,
    /// Cached hardening at n.
    Hardening,
    /// Damage at n.
    Damage,
    /// Cell mass (changed by the remap).
    Mass,
    /// Cell volume at n.
    Volume,
    /// Cell volume defect (levels a finer one covers).
    Defect,
}

impl SlotKind for Slot3 {
    fn is_node(self) -> bool {
        matches!(
            self,
            Slot3::X(_) | Slot3::U(_) | Slot3::X1(_) | Slot3::U1(_)
        )
    }
}

/// What the step reads on ghosts at level n.
const STEP_SLOTS: [Slot3; 18] = [
    Slot3::X(0),
    Slot3::X(1),
    Slot3::X(2),
    Slot3::U(0),
    Slot3::U(1),
    Slot3::U(2),
    Slot3::Density,
    Slot3::Energy,
    Slot3::Pressure,
    Slot3::SoundSpeed,
    Slot3::Stress(0),
    Slot3::Stress(1),
    Slot3::Stress(2),
    Slot3::Stress(3),
    Slot3::Stress(4),
    Slot3::EpsP,
    Slot3::Hardening,
    Slot3::Damage,
];

/// What the predictor's cell stage reads on ghost nodes.
const PREDICTED_SLOTS: [Slot3; 6] = [
    Slot3::X1(0),
    Slot3::X1(1),
    Slot3::X1(2),
    Slot3::U1(0),
    Slot3::U1(1),
    Slot3::U1(2),
];

/// What a remap's sweep reads on ghosts: the conserved cell fields and the
/// node velocities.
const SWEEP_SLOTS: [Slot3; 14] = [
    Slot3::Mass,
    Slot3::Volume,
    Slot3::Density,
    Slot3::Energy,
    Slot3::Stress(0),
    Slot3::Stress(1),
    Slot3::Stress(2),
    Slot3::Stress(3),
    Slot3::Stress(4),
    Slot3::EpsP,
    Slot3::Damage,
    Slot3::U(0),
    Slot3::U(1),
    Slot3::U(2),
];

/// The node positions and velocities at the remap's start.
const REMAP_NODE_SLOTS: [Slot3; 6] = [
    Slot3::X(0),
    Slot3::X(1),
    Slot3::X(2),
    Slot3::U(0),
    Slot3::U(1),
    Slot3::U(2),
];

/// The storage map of a block: its extent and the level index of its
/// first interior cell.
#[derive(Clone, Copy, Debug)]
pub struct BlockMap {
    ext: Extent3,
    origin: [i64; 3],
}

impl StorageMap<3> for BlockMap {
    #[inline(always)]
    fn index(&self, node: bool, g: [i64; 3]) -> usize {
        let l: [isize; 3] = std::array::from_fn(|d| (g[d] - self.origin[d]) as isize);
        if node {
            self.ext.node(l[0], l[1], l[2])
        } else {
            self.ext.cell(l[0], l[1], l[2])
        }
    }
}

impl GhostStore<3> for Block {
    type Slot = Slot3;
    type Map = BlockMap;

    fn map(&self) -> BlockMap {
        BlockMap {
            ext: self.ext,
            origin: self.origin,
        }
    }

    fn slot(&self, slot: Slot3) -> Option<&[f64]> {
        let s = self.stress.as_ref();
        Some(match slot {
            Slot3::X(d) => &self.node.x[d],
            Slot3::U(d) => &self.node.u[d],
            Slot3::X1(d) => &self.node_1.x[d],
            Slot3::U1(d) => &self.node_1.u[d],
            Slot3::Density => &self.cell.density,
            Slot3::Energy => &self.cell.energy,
            Slot3::Pressure => &self.cell.pressure,
            Slot3::SoundSpeed => &self.cell.sound_speed,
            Slot3::Stress(c) => &s?.s[c],
            Slot3::EpsP => &s?.eps_p,
            Slot3::Hardening => &s?.hardening,
            Slot3::Damage => &s?.damage,
            Slot3::Mass => &self.mass,
            Slot3::Volume => &self.cell.volume,
            Slot3::Defect => (!self.defect.is_empty()).then_some(&self.defect[..])?,
        })
    }

    fn slot_mut(&mut self, slot: Slot3) -> Option<&mut [f64]> {
        Some(match slot {
            Slot3::X(d) => &mut self.node.x[d],
            Slot3::U(d) => &mut self.node.u[d],
            Slot3::X1(d) => &mut self.node_1.x[d],
            Slot3::U1(d) => &mut self.node_1.u[d],
            Slot3::Density => &mut self.cell.density,
            Slot3::Energy => &mut self.cell.energy,
            Slot3::Pressure => &mut self.cell.pressure,
            Slot3::SoundSpeed => &mut self.cell.sound_speed,
            Slot3::Stress(c) => &mut self.stress.as_mut()?.s[c],
            Slot3::EpsP => &mut self.stress.as_mut()?.eps_p,
            Slot3::Hardening => &mut self.stress.as_mut()?.hardening,
            Slot3::Damage => &mut self.stress.as_mut()?.damage,
            Slot3::Mass => &mut self.mass,
            Slot3::Volume => &mut self.cell.volume,
            Slot3::Defect => (!self.defect.is_empty()).then_some(&mut self.defect[..])?,
        })
    }
}

/// A fault of a level's step: the block and the fault, its cell in level
/// indices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelFault {
    /// The block whose interior holds the cell.
    pub block: usize,
    /// The fault, its cell a level index.
    pub fault: Fault,
}

/// A fault on the wire: kind, cell, corner, two values.
type FaultWire = (u64, [i64; 3], u64, [f64; 2]);

fn fault_cell(f: &Fault) -> [isize; 3] {
    match *f {
        Fault::NegativeVolume { cell, .. }
        | Fault::InvertedCorner { cell, .. }
        | Fault::NonFinite { cell, .. } => cell,
    }
}

fn shift_fault(f: Fault, by: [i64; 3]) -> Fault {
    let s = |c: [isize; 3]| -> [isize; 3] { std::array::from_fn(|d| c[d] + by[d] as isize) };
    match f {
        Fault::NegativeVolume { cell, volume } => Fault::NegativeVolume {
            cell: s(cell),
            volume,
        },
        Fault::InvertedCorner {
            cell,
            corner,
            jacobian,
        } => Fault::InvertedCorner {
            cell: s(cell),
            corner,
            jacobian,
        },
        Fault::NonFinite {
            cell,
            energy,
            pressure,
        } => Fault::NonFinite {
            cell: s(cell),
            energy,
            pressure,
        },
    }
}

fn fault_to_wire(f: &Fault) -> FaultWire {
    let c = fault_cell(f).map(|v| v as i64);
    match *f {
        Fault::NegativeVolume { volume, .. } => (0, c, 0, [volume, 0.0]),
        Fault::InvertedCorner {
            corner, jacobian, ..
        } => (1, c, corner as u64, [jacobian, 0.0]),
        Fault::NonFinite {
            energy, pressure, ..
        } => (2, c, 0, [energy, pressure]),
    }
}

fn fault_from_wire((kind, c, corner, v): FaultWire) -> Fault {
    let cell = c.map(|x| x as isize);
    match kind {
        0 => Fault::NegativeVolume { cell, volume: v[0] },
        1 => Fault::InvertedCorner {
            cell,
            corner: corner as usize,
            jacobian: v[0],
        },
        _ => Fault::NonFinite {
            cell,
            energy: v[0],
            pressure: v[1],
        },
    }
}

/// A block's fault: the storage-order key of its level cell, the block,
/// and the fault with its cell a level index.
type Found = ([i64; 3], usize, Fault);

/// Block `k`'s fault `f` (local cell) as found at `origin`.
fn found(k: usize, origin: [i64; 3], f: Fault) -> Found {
    let f = shift_fault(f, origin);
    (order_key(fault_cell(&f)), k, f)
}

/// The fault of the earlier cell.
fn earlier(a: Found, b: Found) -> Found {
    if b.0 < a.0 { b } else { a }
}

/// [`earlier`] of what each side found.
fn earlier_of(a: Option<Found>, b: Option<Found>) -> Option<Found> {
    match (a, b) {
        (Some(a), Some(b)) => Some(earlier(a, b)),
        (a, b) => a.or(b),
    }
}

/// The smaller stable step, ties to the earlier cell.
fn smaller(a: Option<(f64, [i64; 3])>, b: Option<(f64, [i64; 3])>) -> Option<(f64, [i64; 3])> {
    match (a, b) {
        (Some(a), Some(b)) => Some(if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) {
            b
        } else {
            a
        }),
        (a, b) => a.or(b),
    }
}

/// [`HexLevel::index`] for a level of `cells`.
pub fn storage_index(cells: IBox<3>, nodes: bool, g: [isize; 3]) -> usize {
    let n = cells.shape().map(|v| (v + nodes as i64) as usize);
    g[0] as usize + n[0] * (g[1] as usize + n[1] * g[2] as usize)
}

/// Storage order of a level cell: planes, then rows, then cells (as one
/// block of the whole level stores them).
fn order_key(c: [isize; 3]) -> [i64; 3] {
    [c[2] as i64, c[1] as i64, c[0] as i64]
}

/// A 3D level of blocks over the ranks of a communicator.
#[derive(Debug)]
pub struct HexLevel {
    /// The level's cells.
    pub domain: Domain<3>,
    /// The blocks in level order: this rank's with their fields, the
    /// others' as shells (extent and origin only).
    pub blocks: Vec<Block>,
    /// The block boxes, who owns each, the ranks, and the ghost copies.
    layout: Layout<3>,
    /// Time of level n.
    t: f64,
    /// Each block's work of the constraint forces over the step, kept from
    /// its correction to its finish.
    works: Vec<f64>,
    /// Each block's remap data (empty until [`HexLevel::prepare_ale`]).
    ale: Vec<BlockAle>,
}

impl HexLevel {
    /// The level of `cells` cut into `boxes` (disjoint, covering it),
    /// spread over the ranks of `comm` along a space-filling curve balanced
    /// by cell count. `faces` bound the level (x−, x+, y−, y+, z−, z+);
    /// `make(place, ext, faces)` builds a block of the level bounded by
    /// `faces` (as [`Block::materials_box_in`]) and is called for this
    /// rank's blocks only.
    pub fn new(
        cells: IBox<3>,
        boxes: Vec<IBox<3>>,
        faces: [Face; 6],
        ng: usize,
        comm: Arc<dyn Comm>,
        make: impl Fn(Placement, Extent3, [Face; 6]) -> Block + Sync,
    ) -> Self {
        let domain = Domain {
            cells,
            periodic: [false; 3],
        };
        let layout = Layout::new(&boxes, &domain, ng, comm);
        let level = cells.shape().map(|n| n as usize);
        let n = boxes.len();
        let blocks: Vec<Block> = boxes
            .par_iter()
            .enumerate()
            .map(|(k, b)| {
                let ext = Extent3 {
                    nx: b.len(0) as usize,
                    ny: b.len(1) as usize,
                    nz: b.len(2) as usize,
                    ng,
                };
                let place = Placement {
                    origin: b.lo,
                    level,
                };
                if layout.owns(k) {
                    make(place, ext, faces)
                } else {
                    Block::shell(place, ext, faces)
                }
            })
            .collect();
        HexLevel {
            domain,
            blocks,
            layout,
            t: 0.0,
            works: vec![0.0; n],
            ale: Vec::new(),
        }
    }

    /// The level as one block of `ext` made by `make` on one process.
    pub fn single(
        ext: Extent3,
        faces: [Face; 6],
        make: impl Fn(Placement, Extent3, [Face; 6]) -> Block + Sync,
    ) -> Self {
        let cells = IBox::from_shape([ext.nx, ext.ny, ext.nz]);
        Self::new(cells, vec![cells], faces, ext.ng, Arc::new(Serial), make)
    }

    /// The blocks' boxes.
    pub fn boxes(&self) -> &[IBox<3>] {
        self.layout.boxes().boxes()
    }

    /// Time of level n.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Set the time of level n on the level and its blocks (a restart).
    pub fn set_time(&mut self, t: f64) {
        self.t = t;
        for b in &mut self.blocks {
            b.t = t;
        }
    }

    /// Ghost layers of the blocks.
    pub fn ghosts(&self) -> usize {
        self.blocks.first().map_or(0, |b| b.ext.ng)
    }

    /// Interior cells of the level (of its blocks: a finer level of a
    /// hierarchy covers part of its domain).
    pub fn num_cells(&self) -> u64 {
        self.boxes().iter().map(|b| b.num_cells() as u64).sum()
    }

    /// The blocks' boxes and owners (the layout's box index finds the
    /// block holding a cell).
    pub fn layout(&self) -> &Layout<3> {
        &self.layout
    }

    /// The block this rank owns holding level cell `g`, and its storage
    /// index there.
    pub fn cell_at(&self, g: [i64; 3]) -> Option<(&Block, usize)> {
        let k = self.layout.boxes().find(g)?;
        let b = &self.blocks[k];
        self.owns(k).then(|| {
            let l: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
            (b, b.ext.cell(l[0], l[1], l[2]))
        })
    }

    /// A block this rank owns holding level node `g` (every block holding
    /// it computes it alike), and its storage index there.
    pub fn node_at(&self, g: [i64; 3]) -> Option<(&Block, usize)> {
        (0..8)
            .map(|a| [g[0] - (a & 1), g[1] - ((a >> 1) & 1), g[2] - (a >> 2)])
            .filter_map(|c| self.layout.boxes().find(c))
            .find(|&k| self.owns(k))
            .map(|k| {
                let b = &self.blocks[k];
                let l: [isize; 3] = std::array::from_fn(|d| (g[d] - b.origin[d]) as isize);
                (b, b.ext.node(l[0], l[1], l[2]))
            })
    }

    /// `f(block, storage index)` of every interior cell of the level, on
    /// every rank, in the level's storage order (x fastest): each rank's
    /// blocks in block order, gathered. For files and audits that read the
    /// whole level (records, fragments, checkpoints), not for the step.
    pub fn gather_cells<const N: usize>(
        &self,
        f: impl Fn(&Block, usize) -> [f64; N],
    ) -> Vec<[f64; N]> {
        self.gather(false, |b, i, j, k| f(b, b.ext.cell(i, j, k)))
    }

    /// `f(block, storage index)` of every node of the level, on every
    /// rank, in the level's storage order (a node blocks share from the
    /// block that counts it, [`Block::counts_node`]).
    pub fn gather_nodes<const N: usize>(
        &self,
        f: impl Fn(&Block, usize) -> [f64; N],
    ) -> Vec<[f64; N]> {
        self.gather(true, |b, i, j, k| f(b, b.ext.node(i, j, k)))
    }

    /// The cells (or with `nodes` the counted nodes) of a block, local
    /// indices in storage order.
    fn items(b: &Block, nodes: bool) -> Vec<[isize; 3]> {
        let n = [b.ext.nx, b.ext.ny, b.ext.nz].map(|v| v as isize);
        let hi = if nodes { n } else { n.map(|v| v - 1) };
        IBox::new([0; 3], hi.map(|v| v as i64))
            .iter()
            .map(|g| g.map(|v| v as isize))
            .filter(|&[i, j, k]| !nodes || b.counts_node(i, j, k))
            .collect()
    }

    fn gather<const N: usize>(
        &self,
        nodes: bool,
        f: impl Fn(&Block, isize, isize, isize) -> [f64; N],
    ) -> Vec<[f64; N]> {
        let n = self
            .domain
            .cells
            .shape()
            .map(|v| v as usize + nodes as usize);
        let at = |g: [isize; 3]| self.index(nodes, g);
        let mut out = vec![[0.0; N]; n[0] * n[1] * n[2]];
        let mine: Vec<[f64; N]> = self
            .owned()
            .flat_map(|(_, b)| {
                Self::items(b, nodes)
                    .into_iter()
                    .map(|[i, j, k]| f(b, i, j, k))
                    .collect::<Vec<_>>()
            })
            .collect();
        let all = if self.layout.comm().size() == 1 {
            mine
        } else {
            all_gather(self.layout.comm(), &mine)
        };
        // Every rank's blocks in order, each block's items in order.
        let mut values = all.into_iter();
        for r in 0..self.layout.comm().size() {
            for k in self.layout.dist().owned(r) {
                let b = &self.blocks[k];
                for l in Self::items(b, nodes) {
                    if let Some(v) = values.next() {
                        out[at(b.global(l))] = v;
                    }
                }
            }
        }
        out
    }

    /// Where level cell (or with `nodes` node) `g` is in the level's storage
    /// order (x fastest): the index of [`HexLevel::gather_cells`] and
    /// [`HexLevel::gather_nodes`] and of a checkpoint's arrays.
    pub fn index(&self, nodes: bool, g: [isize; 3]) -> usize {
        storage_index(self.domain.cells, nodes, g)
    }

    /// The one value some rank has (`Some` on the rank that owns what it
    /// reads, `None` elsewhere), on every rank; `None` if none has it.
    pub fn share<const N: usize>(&self, local: Option<[f64; N]>) -> Option<[f64; N]> {
        if self.layout.comm().size() == 1 {
            return local;
        }
        let mine: Vec<[f64; N]> = local.into_iter().collect();
        all_gather(self.layout.comm(), &mine).into_iter().next()
    }

    /// Check the mesh at level n: the first inverted corner in the level's
    /// storage order, its cell a level index.
    pub fn check_mesh(&self) -> Result<(), LevelFault> {
        let local = self
            .owned()
            .filter_map(|(k, b)| Some(found(k, b.origin, b.check_mesh().err()?)))
            .reduce(|a, b| if b.0 < a.0 { b } else { a });
        match self.first_fault(local) {
            Some(f) => Err(f),
            None => Ok(()),
        }
    }

    /// Whether this rank owns block `k`.
    pub fn owns(&self, k: usize) -> bool {
        self.layout.owns(k)
    }

    /// The ranks the level is spread over.
    pub fn comm(&self) -> &dyn Comm {
        self.layout.comm()
    }

    /// This rank's blocks and their numbers.
    pub fn owned(&self) -> impl Iterator<Item = (usize, &Block)> + '_ {
        self.blocks
            .iter()
            .enumerate()
            .filter(|(k, _)| self.owns(*k))
    }

    /// Copy the ghosts `slots` name from the neighbouring blocks.
    pub(crate) fn exchange(&mut self, slots: &[Slot3]) {
        self.layout.exchange(&mut self.blocks, slots);
    }

    /// The first of this rank's faults over every rank, the fault of the
    /// first cell in the level's storage order (as one block of the whole
    /// level reports it); every rank agrees.
    fn first_fault(&self, local: Option<Found>) -> Option<LevelFault> {
        let comm = self.layout.comm();
        let (_, block, fault) = if comm.size() == 1 {
            local?
        } else {
            let mine: Vec<([i64; 3], (u64, FaultWire))> = local
                .into_iter()
                .map(|(key, k, f)| (key, (k as u64, fault_to_wire(&f))))
                .collect();
            let (key, (k, w)) = all_gather(comm, &mine)
                .into_iter()
                .min_by_key(|(key, _)| *key)?;
            (key, k as usize, fault_from_wire(w))
        };
        Some(LevelFault { block, fault })
    }

    /// One step of `dt` of every block (the stages as the module describes):
    /// on success the level holds time level n+1 and the stable step of the
    /// next cycle is returned, its cell a level index (the first in the
    /// level's storage order on ties); on failure the first fault, and every
    /// block still holds level n. The blocks run in parallel (each block's
    /// planes in parallel inside); the stages' outcomes are reductions, so
    /// one process allocates nothing.
    pub fn step(&mut self, dt: f64, prm: &Params) -> Result<DtLimit3, LevelFault> {
        self.step_with(dt, prm, &|_, _| {})
    }

    /// [`HexLevel::step`] with `predicted(k, block)` run on each of this
    /// rank's blocks once its nodes are predicted and its same-level ghosts
    /// copied, before its cells are: where a finer level of a hierarchy
    /// sets the predicted ghost nodes the coarser level drives.
    pub fn step_with(
        &mut self,
        dt: f64,
        prm: &Params,
        predicted: &(dyn Fn(usize, &mut Block) + Sync),
    ) -> Result<DtLimit3, LevelFault> {
        self.exchange(&STEP_SLOTS);
        let layout = &self.layout;
        self.blocks
            .par_iter_mut()
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .for_each(|(_, b)| b.predict_nodes(dt, prm));
        self.exchange(&PREDICTED_SLOTS);
        let layout = &self.layout;
        self.blocks
            .par_iter_mut()
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .for_each(|(k, b)| predicted(k, b));
        let layout = &self.layout;
        let predicted = self
            .blocks
            .par_iter_mut()
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .filter_map(|(k, b)| Some(found(k, b.origin, b.predict_cells(dt, prm).err()?)))
            .reduce_with(earlier);
        if let Some(f) = self.first_fault(predicted) {
            return Err(f);
        }
        // The corrector: each block's work kept for its finish, the first
        // fault and the smallest step (ties to the first cell in the
        // level's storage order) reduced.
        let layout = &self.layout;
        let (fault, limit) = self
            .blocks
            .par_iter_mut()
            .zip(self.works.par_iter_mut())
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .map(|(k, (b, work))| match b.correct(dt, prm) {
                Ok((l, w)) => {
                    *work = w;
                    let cell = b.global(l.cell);
                    (None, Some((l.dt, order_key(cell))))
                }
                Err(f) => (Some(found(k, b.origin, f)), None),
            })
            .reduce(
                || (None, None),
                |(fa, la), (fb, lb)| (earlier_of(fa, fb), smaller(la, lb)),
            );
        if let Some(f) = self.first_fault(fault) {
            return Err(f);
        }
        let (layout, works) = (&self.layout, &self.works);
        self.blocks
            .par_iter_mut()
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .for_each(|(k, b)| b.finish(dt, works[k]));
        self.t += dt;
        let limit = if self.layout.comm().size() == 1 {
            limit
        } else {
            min_loc(self.layout.comm(), limit)
        };
        let (dt_next, key) = limit.unwrap_or((f64::INFINITY, [0; 3]));
        Ok(DtLimit3 {
            dt: dt_next,
            cell: [key[2] as isize, key[1] as isize, key[0] as isize],
        })
    }

    /// Make the remap data of this rank's blocks (built with
    /// [`remap::ALE_GHOSTS`] ghost layers): the initial mesh they return to,
    /// which nodes return and the sweeps' scratch.
    pub fn prepare_ale(&mut self) {
        let layout = &self.layout;
        self.ale = self
            .blocks
            .par_iter()
            .enumerate()
            .map(|(k, b)| {
                if layout.owns(k) {
                    BlockAle::new(b)
                } else {
                    BlockAle::default()
                }
            })
            .collect();
    }

    /// Whether the level is prepared for the remap.
    pub fn has_ale(&self) -> bool {
        !self.ale.is_empty()
    }

    /// Copy the cell masses of the ghost layers from the neighbouring
    /// blocks (after a restart of a run whose remaps changed them).
    pub fn exchange_masses(&mut self) {
        self.exchange(&[Slot3::Mass]);
    }

    /// Run `f` on every owned block and its remap data, in parallel; the
    /// first fault in the level's storage order, on every rank.
    fn each_ale(
        &mut self,
        f: impl Fn(&mut Block, &mut BlockAle) -> Option<Fault> + Sync,
    ) -> Option<LevelFault> {
        let layout = &self.layout;
        let local = self
            .blocks
            .par_iter_mut()
            .zip(self.ale.par_iter_mut())
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .filter_map(|(k, (b, a))| Some(found(k, b.origin, f(b, a)?)))
            .reduce_with(earlier);
        self.first_fault(local)
    }

    /// The Eulerian remap of the level (paper §3, eq. 12–15; the kernels
    /// are [`remap`]): the nodes return to the initial mesh (at most
    /// `params.limit` of their shortest edge per pass, up to
    /// `params.max_passes` passes) and every pass sweeps x, y, z (z, y, x
    /// with `parity`, alternating from pass to pass), the ghosts copied
    /// before each sweep; then the finish on every block. Returns what it
    /// did, the dissipated kinetic energy summed one partial per block in
    /// block order; on a fault the level is as before the remap.
    pub fn remap(&mut self, params: &AleParams, parity: bool) -> Result<RemapOutcome, LevelFault> {
        assert!(self.has_ale(), "a remap of a level not prepared for it");
        self.each_ale(|b, a| {
            remap::begin(b, a);
            None
        });
        let result = self.remap_passes(params, parity);
        if result.is_err() {
            self.each_ale(|b, a| {
                remap::undo(b, a);
                None
            });
        }
        result
    }

    /// The body of [`HexLevel::remap`].
    fn remap_passes(
        &mut self,
        params: &AleParams,
        parity: bool,
    ) -> Result<RemapOutcome, LevelFault> {
        let mut out = RemapOutcome::default();
        // After a Lagrange step the ghosts hold predicted positions.
        self.exchange(&REMAP_NODE_SLOTS);
        let limit = params.limit;
        for pass in 0..params.max_passes.max(1) {
            let layout = &self.layout;
            let reached = self
                .blocks
                .par_iter_mut()
                .zip(self.ale.par_iter())
                .enumerate()
                .filter(|(k, _)| layout.owns(*k))
                .map(|(_, (b, a))| {
                    b.fill_ghost_nodes();
                    remap::eulerian_targets(b, a, limit)
                })
                .reduce(|| true, |x, y| x && y);
            let reached = crate::comm::all(self.layout.comm(), reached);
            out.reached = reached;
            self.exchange(&[Slot3::X1(0), Slot3::X1(1), Slot3::X1(2)]);
            self.each_ale(|b, a| {
                remap::transport_volumes(b, a);
                None
            });
            let order = if parity ^ (pass % 2 == 1) {
                [2, 1, 0]
            } else {
                [0, 1, 2]
            };
            for d in order {
                self.exchange(&SWEEP_SLOTS);
                if let Some(f) = self.each_ale(|b, a| {
                    b.fill_ghost_nodes();
                    remap::sweep(b, a, d)
                }) {
                    return Err(f);
                }
            }
            // The nodes are at their targets (ghosts included: copied).
            self.each_ale(|b, _| {
                std::mem::swap(&mut b.node.x, &mut b.node_1.x);
                None
            });
            out.cell_updates += self.num_cells();
            if reached {
                break;
            }
        }
        // The nodal masses of face nodes read the ghost layer's masses.
        self.exchange(&[Slot3::Mass]);
        let return_kinetic = params.return_kinetic;
        // Each block's dissipated energy kept in `works` (scratch between
        // steps), summed in block order below.
        let layout = &self.layout;
        let fault = self
            .blocks
            .par_iter_mut()
            .zip(self.ale.par_iter_mut())
            .zip(self.works.par_iter_mut())
            .enumerate()
            .filter(|(k, _)| layout.owns(*k))
            .filter_map(
                |(k, ((b, a), w))| match remap::finish(b, a, return_kinetic) {
                    Ok(sum) => {
                        *w = sum;
                        None
                    }
                    Err(f) => Some(found(k, b.origin, f)),
                },
            )
            .reduce_with(earlier);
        if let Some(f) = self.first_fault(fault) {
            return Err(f);
        }
        out.kinetic_dissipated = if self.layout.comm().size() == 1 {
            // One process: the same sum in block order, without a list.
            self.works.iter().fold(-0.0, |s, w| s + w)
        } else {
            let parts: Vec<(u64, [f64; 1])> = (0..self.works.len())
                .filter(|&k| self.owns(k))
                .map(|k| (k as u64, [self.works[k]]))
                .collect();
            ordered_sum(self.layout.comm(), &parts)[0]
        };
        Ok(out)
    }

    /// Kinetic and internal energy of the level, one partial per block
    /// added in block order.
    pub fn energies(&self) -> (f64, f64) {
        let parts: Vec<(u64, [f64; 2])> = self
            .owned()
            .map(|(k, b)| {
                let (ke, ie) = b.energies();
                (k as u64, [ke, ie])
            })
            .collect();
        let [ke, ie] = ordered_sum(self.layout.comm(), &parts);
        (ke, ie)
    }

    /// Total mass of the level's cells.
    pub fn total_mass(&self) -> f64 {
        let parts: Vec<(u64, [f64; 1])> = self
            .owned()
            .map(|(k, b)| (k as u64, [b.total_mass()]))
            .collect();
        ordered_sum(self.layout.comm(), &parts)[0]
    }

    /// Work done on the level by its pistons and loads so far.
    pub fn boundary_work(&self) -> f64 {
        let parts: Vec<(u64, [f64; 1])> = self
            .owned()
            .map(|(k, b)| (k as u64, [b.boundary_work]))
            .collect();
        ordered_sum(self.layout.comm(), &parts)[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::threads::ThreadComm;
    use crate::kernels::hex::lagrange::HexMaterial;
    use crate::material::failure::{FailedMode, Scatter, ScatterLaw};
    use crate::material::strength::PowerLaw;
    use crate::material::{EosModel, JcFailure, MieGruneisen, StrengthModel};

    const PRM: Params = Params::SCENE_DEFAULTS;
    const HI: [f64; 3] = [1.1, 0.6, 0.5];

    /// A copper bar pulled apart by pistons on its x faces, spinning and
    /// shearing, its Johnson–Cook failure strain scattered cell by cell.
    fn copper(place: Placement, ext: Extent3, faces: [Face; 6]) -> Block {
        let eos = EosModel::MieGruneisen(MieGruneisen {
            rho0: 8.93,
            c0: 0.394,
            s: 1.489,
            gamma0: 2.02,
        });
        let law = StrengthModel::PowerLaw(PowerLaw {
            g: 0.477,
            a: 0.0012,
            b: 0.01,
            c: 0.3,
        });
        let jc = JcFailure {
            d: [0.054, 0.489, -3.03, 0.014, 1.12],
            eps_dot0: 1e-6,
            mode: FailedMode::NoTension,
            scatter: Some(Scatter {
                law: ScatterLaw::Weibull { modulus: 4.0 },
                seed: 7,
            }),
        };
        Block::materials_box_in(
            place,
            ext,
            [0.0; 3],
            HI,
            faces,
            vec![HexMaterial::new(eos, law)],
            |_, x| {
                let r = [x[0] - 0.55, x[1] - 0.3, x[2] - 0.25];
                let u = [
                    0.004 * r[1] * r[2],
                    0.006 * r[2] - 0.003 * r[0],
                    0.005 * r[0] * r[1],
                ];
                (0, 8.93, 0.0, u)
            },
        )
        .with_failure(None, Some(jc), 0)
    }

    fn copper_faces() -> [Face; 6] {
        [
            Face::Piston(-0.04),
            Face::Piston(-0.04),
            Face::Wall,
            Face::Free,
            Face::Free,
            Face::Fixed,
        ]
    }

    /// A gas at rest with a hot corner, in a box of walls with a piston.
    fn blast(place: Placement, ext: Extent3, faces: [Face; 6]) -> Block {
        let gas = EosModel::IdealGas(crate::material::eos::IdealGas { gamma: 1.4 });
        Block::materials_box_in(
            place,
            ext,
            [0.0; 3],
            HI,
            faces,
            vec![HexMaterial::new(gas, StrengthModel::Fluid)],
            |g, _| {
                let hot = g[0] < 2 && g[1] < 2 && g[2] < 2;
                (0, 1.0, if hot { 50.0 } else { 1e-3 }, [0.0; 3])
            },
        )
    }

    fn blast_faces() -> [Face; 6] {
        [
            Face::Wall,
            Face::Piston(0.3),
            Face::Wall,
            Face::Wall,
            Face::Wall,
            Face::Wall,
        ]
    }

    const CELLS: [usize; 3] = [11, 6, 5];

    fn level_box() -> IBox<3> {
        IBox::from_shape(CELLS)
    }

    /// Blocks cut unevenly, one of them one cell thick at the level's x−
    /// face (its neighbour's ghost nodes reach beyond that face).
    fn uneven() -> Vec<IBox<3>> {
        let xs = [[0, 0], [1, 4], [5, 10]];
        let ys = [[0, 2], [3, 5]];
        let zs = [[0, 1], [2, 4]];
        let mut out = Vec::new();
        for z in zs {
            for y in ys {
                for x in xs {
                    out.push(IBox::new([x[0], y[0], z[0]], [x[1], y[1], z[1]]));
                }
            }
        }
        out
    }

    fn ext(ng: usize) -> Extent3 {
        Extent3 {
            nx: CELLS[0],
            ny: CELLS[1],
            nz: CELLS[2],
            ng,
        }
    }

    /// Ghost layers of the Lagrange step alone and with the remap.
    fn ghosts(ale: bool) -> usize {
        if ale { remap::ALE_GHOSTS } else { 2 }
    }

    /// The remap settings of a 3D scene (`scene/build_hex.rs`).
    const ALE: AleParams = AleParams::eulerian(1, true);

    /// The steps' limits, the fields of every owned block against `whole`
    /// (one block of the level), and the level's energies and work.
    type Run = (Vec<DtLimit3>, Vec<(usize, Vec<u64>)>, [f64; 3]);

    /// The fields of the cells `o ..< o + n` of `b` (local indices) and of
    /// their nodes, as bits, in storage order.
    fn bits_box(b: &Block, o: [isize; 3], n: [isize; 3]) -> Vec<u64> {
        let e = b.ext;
        let mut out = Vec::new();
        let cells = IBox::new([0; 3], [n[0] - 1, n[1] - 1, n[2] - 1].map(|v| v as i64));
        for g in cells.iter() {
            let c = e.cell(
                o[0] + g[0] as isize,
                o[1] + g[1] as isize,
                o[2] + g[2] as isize,
            );
            let mut v = vec![
                b.cell.volume[c],
                b.cell.density[c],
                b.cell.energy[c],
                b.cell.pressure[c],
                b.cell.sound_speed[c],
            ];
            if let Some(s) = &b.stress {
                v.extend((0..5).map(|q| s.s[q][c]));
                v.extend([s.eps_p[c], s.hardening[c], s.damage[c]]);
            }
            out.extend(v.iter().map(|x| x.to_bits()));
        }
        for g in cells.nodes().iter() {
            let m = e.node(
                o[0] + g[0] as isize,
                o[1] + g[1] as isize,
                o[2] + g[2] as isize,
            );
            for d in 0..3 {
                out.push(b.node.x[d][m].to_bits());
                out.push(b.node.u[d][m].to_bits());
            }
        }
        out
    }

    /// Every interior cell's and owned node's fields of `b` as bits.
    fn bits(b: &Block) -> Vec<u64> {
        let n = [b.ext.nx, b.ext.ny, b.ext.nz].map(|v| v as isize);
        bits_box(b, [0; 3], n)
    }

    /// The fields of the cells of `whole` (one block of the level) in `b`,
    /// as [`bits`] reads a block of `b`.
    fn bits_at(whole: &Block, b: &IBox<3>) -> Vec<u64> {
        bits_box(
            whole,
            b.lo.map(|v| v as isize),
            b.shape().map(|v| v as isize),
        )
    }

    /// `cycles` steps of the level of `boxes` over `ranks` simulated ranks,
    /// from the first step `dt0`, each next step the stable one (at most
    /// 1.1 times the last).
    #[allow(clippy::too_many_arguments)]
    fn run_level(
        boxes: &[IBox<3>],
        ranks: usize,
        faces: [Face; 6],
        make: fn(Placement, Extent3, [Face; 6]) -> Block,
        dt0: f64,
        cycles: usize,
        ale: bool,
    ) -> Vec<Run> {
        ThreadComm::run(ranks, |c| {
            let comm: Arc<dyn Comm> = Arc::new(c.clone());
            let ng = ghosts(ale);
            let mut level = HexLevel::new(level_box(), boxes.to_vec(), faces, ng, comm, make);
            if ale {
                level.prepare_ale();
            }
            let mut dt = dt0;
            let mut limits = Vec::new();
            for n in 0..cycles {
                let l = level.step(dt, &PRM).expect("no fault");
                if ale {
                    level.remap(&ALE, n % 2 == 1).expect("no remap fault");
                }
                limits.push(l);
                dt = l.dt.min(1.1 * dt);
            }
            let fields = level.owned().map(|(k, b)| (k, bits(b))).collect();
            let (ke, ie) = level.energies();
            (limits, fields, [ke, ie, level.boundary_work()])
        })
    }

    /// The same steps of one block of the whole level (with the remap, a
    /// level of that one block).
    fn run_whole(
        faces: [Face; 6],
        make: fn(Placement, Extent3, [Face; 6]) -> Block,
        cycles: usize,
        ale: bool,
    ) -> (Block, f64, Vec<DtLimit3>) {
        let e = ext(ghosts(ale));
        let mut b = make(Placement::whole(e), e, faces);
        let dt0 = 0.1 * b.initial_dt(0.5);
        let mut dt = dt0;
        let mut limits = Vec::new();
        if ale {
            let mut level = HexLevel::single(e, faces, make);
            level.prepare_ale();
            for n in 0..cycles {
                let l = level.step(dt, &PRM).expect("no fault");
                level.remap(&ALE, n % 2 == 1).expect("no remap fault");
                limits.push(l);
                dt = l.dt.min(1.1 * dt);
            }
            b = level.blocks.swap_remove(0);
            return (b, dt0, limits);
        }
        for _ in 0..cycles {
            let l = b.step(dt, &PRM).expect("no fault");
            limits.push(l);
            dt = l.dt.min(1.1 * dt);
        }
        (b, dt0, limits)
    }

    fn check_against_whole(
        faces: [Face; 6],
        make: fn(Placement, Extent3, [Face; 6]) -> Block,
        cycles: usize,
        layouts: &[(Vec<IBox<3>>, &[usize])],
        ale: bool,
    ) -> Block {
        let (whole, dt0, limits) = run_whole(faces, make, cycles, ale);
        let (ke, ie) = whole.energies();
        let total = ke + ie - whole.boundary_work;
        for (boxes, rank_counts) in layouts {
            let mut sums: Option<[f64; 3]> = None;
            for &ranks in *rank_counts {
                let runs = run_level(boxes, ranks, faces, make, dt0, cycles, ale);
                let mut seen = vec![false; boxes.len()];
                for (lim, fields, e) in &runs {
                    assert_eq!(
                        lim,
                        &limits,
                        "{} blocks on {ranks} ranks: the steps",
                        boxes.len()
                    );
                    for (k, f) in fields {
                        assert!(
                            *f == bits_at(&whole, &boxes[*k]),
                            "{} blocks on {ranks} ranks: block {k} differs from one block",
                            boxes.len()
                        );
                        seen[*k] = true;
                    }
                    // Sums depend on the layout at round-off, never on the
                    // rank count.
                    match sums {
                        None => sums = Some(*e),
                        Some(s) => assert_eq!(s.map(f64::to_bits), e.map(f64::to_bits)),
                    }
                    let t = e[0] + e[1] - e[2];
                    assert!(
                        ((t - total) / total.abs()).abs() < 1e-13,
                        "{t} against {total}"
                    );
                }
                assert!(seen.iter().all(|&s| s), "every block owned by one rank");
            }
        }
        whole
    }

    #[test]
    fn a_level_of_blocks_holds_the_bits_of_one_block_with_strength_and_failure() {
        let chopped = level_box().chop([4, 4, 4]);
        let whole = check_against_whole(
            copper_faces(),
            copper,
            160,
            &[(uneven(), &[1, 2, 3]), (chopped, &[2])],
            false,
        );
        assert_yields_and_fails(&whole);
    }

    /// The copper bar's run exercises plasticity (over 50 cells yield) and
    /// failure (some cell fails).
    fn assert_yields_and_fails(whole: &Block) {
        let s = whole.stress.as_ref().expect("a solid");
        let failed = s.damage.iter().filter(|&&d| d >= 1.0).count();
        let yielded = s.eps_p.iter().filter(|&&e| e > 0.0).count();
        assert!(
            yielded > 50 && failed > 0,
            "{yielded} yielded, {failed} failed"
        );
    }

    #[test]
    fn a_level_of_gas_blocks_holds_the_bits_of_one_block() {
        check_against_whole(blast_faces(), blast, 60, &[(uneven(), &[1, 3])], false);
    }

    #[test]
    fn an_eulerian_level_of_blocks_holds_the_bits_of_one_block() {
        // A remap after every step: the gas blast (walls and a piston),
        // and the copper bar (strength, damage, failure; its free, fixed
        // and driven faces keep their nodes Lagrangian, the rest return).
        check_against_whole(blast_faces(), blast, 40, &[(uneven(), &[1, 3])], true);
        let whole = check_against_whole(
            copper_faces(),
            copper,
            120,
            &[(uneven(), &[2]), (level_box().chop([4, 4, 4]), &[3])],
            true,
        );
        assert_yields_and_fails(&whole);
    }

    #[test]
    fn an_eulerian_level_is_the_same_bits_on_any_thread_count() {
        // The remap's planes run in parallel: 1, 2 and 5 threads give the
        // same fields (the copper bar, 40 steps and remaps, in blocks).
        let run = |boxes: &[IBox<3>], threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a pool");
            pool.install(|| {
                let runs = run_level(boxes, 1, copper_faces(), copper, 1e-3, 40, true);
                runs.into_iter().next().expect("one rank")
            })
        };
        for boxes in [vec![level_box()], uneven()] {
            let one = run(&boxes, 1);
            for threads in [2, 5] {
                let other = run(&boxes, threads);
                let n = boxes.len();
                assert_eq!(one.0, other.0, "{n} blocks, {threads} threads: the steps");
                assert!(
                    one.1 == other.1,
                    "{n} blocks, {threads} threads: the fields"
                );
                assert_eq!(one.2.map(f64::to_bits), other.2.map(f64::to_bits));
            }
        }
    }

    #[test]
    fn a_fault_is_the_first_in_the_levels_storage_order_and_keeps_level_n() {
        let mut whole = blast(Placement::whole(ext(2)), ext(2), blast_faces());
        let mut level = HexLevel::new(
            level_box(),
            uneven(),
            blast_faces(),
            2,
            Arc::new(Serial),
            blast,
        );
        for _ in 0..5 {
            whole.step(1e-3, &PRM).expect("no fault");
            level.step(1e-3, &PRM).expect("no fault");
        }
        let before: Vec<Vec<u64>> = level.blocks.iter().map(bits).collect();
        let want = whole
            .step(10.0, &PRM)
            .expect_err("a step far too long tangles the mesh");
        let got = level.step(10.0, &PRM).expect_err("the same on the level");
        assert_eq!(got.fault, want);
        assert!(level.boxes()[got.block].contains(fault_cell(&want).map(|v| v as i64)));
        let after: Vec<Vec<u64>> = level.blocks.iter().map(bits).collect();
        assert!(before == after, "a failed step leaves level n");
    }
}
