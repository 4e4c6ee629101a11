//! One level of the patch hierarchy: its index domain, its patches (a disjoint
//! cover of the level's region) with what each keeps beside its fields, and
//! the plan that fills their ghosts.

use super::links::{CoarseHalo, CoarseLinks};
use crate::bc::mirror::fill_physical;
use crate::bc::{FaceFill, PatchBc};
use crate::boxes::{BoxArray, Domain, IBox};
use crate::comm::{Comm, Serial, all_gather};
use crate::distribution::DistributionMap;
use crate::distribution::ghost::{ExchangeBuffers, GhostPlan, Slot};
use crate::distribution::layout::Layout;
use crate::kernels::quad::lagrange;
use crate::kernels::quad::lagrange::cells::Fault;
use crate::kernels::quad::remap::state::PatchAle;
use crate::mesh::fields::{CELL_FIELDS, Carried, CellField, NODE_FIELDS, NodeField};
use crate::mesh::patch::{LocalBox, Patch, PatchState};
use rayon::prelude::*;
use std::sync::Arc;

/// What a level keeps beside the fields of each patch, each part owned by
/// the layer that uses it: the patch's boundary conditions, where it takes
/// its values on the coarser level, and the scratch of the kernels that run
/// on it (made with the patch, so a step allocates nothing).
#[derive(Clone, Debug, Default)]
pub struct PatchWork {
    /// Constraints and the coarse–fine interface.
    pub bc: PatchBc,
    /// Sources on the coarser level of the interface nodes and of the ghosts
    /// no patch of the level covers.
    pub links: CoarseLinks,
    /// The coarse values the links read, copied from the coarser level.
    pub halo: CoarseHalo,
    /// The Lagrange step's corner forces, viscosities and results.
    pub lagrange: lagrange::Scratch,
    /// ALE data (empty unless the run remaps).
    pub ale: PatchAle,
}

/// A level of the hierarchy.
#[derive(Clone, Debug)]
pub struct Level {
    /// Level number (0 = coarsest).
    pub index: usize,
    /// The level's index domain and periodicity.
    pub domain: Domain<2>,
    /// Ghost fill at the physical faces x−, x+, y−, y+.
    pub faces: [FaceFill; 4],
    /// Ghost layers per patch.
    pub ng: usize,
    /// The patches' fields.
    pub patches: Vec<Patch>,
    /// What the level keeps beside each patch's fields, in patch order.
    pub work: Vec<PatchWork>,
    /// The patch boxes, who owns each, the ranks, and the same-level ghost
    /// copies.
    layout: Layout<2>,
    /// The copies of [`Level::sync_shared_nodes`] (planned at its first
    /// call: only an Eulerian hierarchy needs them) and their buffers.
    shared: Option<(GhostPlan<2>, ExchangeBuffers)>,
    /// Cell slots of the full ghost fill (the fields the patches carry).
    cell_slots: Vec<CellField>,
    /// Slots of the mid-step exchange.
    mid_slots: Vec<Slot>,
    /// Slots of the full exchange.
    full_slots: Vec<Slot>,
    /// Cell fields the next step reads on ghosts.
    step_cells: Vec<CellField>,
    /// Slots the next step reads on ghosts.
    step_slots: Vec<Slot>,
    /// Cell fields a remap sweep changes.
    remap_cells: Vec<CellField>,
    /// Slots a remap sweep changes.
    remap_slots: Vec<Slot>,
    /// Interior cells the Lagrange step computes on each patch, every rank's
    /// (what [`Patch::num_computed_cells`] says on the owner).
    computed: Vec<usize>,
    /// Corner forces lent to the patches for each Lagrange stage, unless
    /// they keep their own ([`Level::keep_corners`]).
    corners: lagrange::CornerPool,
}

/// What a level is besides its boxes: its number, index domain, physical
/// face fills, ghost layers, the optional fields its patches carry and
/// whether they carry axisymmetric scratch.
#[derive(Clone, Copy, Debug)]
pub struct LevelShape {
    /// Level number (0 = coarsest).
    pub index: usize,
    /// The level's index domain and periodicity.
    pub domain: Domain<2>,
    /// Ghost fill at the physical faces x−, x+, y−, y+.
    pub faces: [FaceFill; 4],
    /// Ghost layers per patch.
    pub ng: usize,
    /// The optional fields the patches carry (strength, damage).
    pub carried: Carried,
    /// Axisymmetric geometry.
    pub axisymmetric: bool,
}

/// Which of a level's ghost fills.
#[derive(Clone, Copy)]
enum Fill {
    Full,
    Step,
    Remap,
    Predicted,
}

/// The patch that owns node `g`, the first in order that holds one of its
/// four cells, and that cell (unwrapped; `wrap` maps an index into the
/// periodic domain).
fn node_owner(
    boxes: &BoxArray<2>,
    g: [i64; 2],
    wrap: impl Fn([i64; 2]) -> [i64; 2],
) -> Option<(usize, [i64; 2])> {
    // A node strictly inside the node box of the patch holding cell `g` has
    // its four cells on that patch alone: one search instead of four.
    let w = wrap(g);
    if w == g
        && let Some(k) = boxes.find(w)
    {
        let lo = boxes.boxes()[k].lo;
        if g[0] > lo[0] && g[1] > lo[1] {
            return Some((k, g));
        }
    }
    [
        [g[0], g[1]],
        [g[0] - 1, g[1]],
        [g[0], g[1] - 1],
        [g[0] - 1, g[1] - 1],
    ]
    .into_iter()
    .filter_map(|c| Some((boxes.find(wrap(c))?, c)))
    .min_by_key(|&(k, _)| k)
}

impl Level {
    /// A level over `boxes` (disjoint, inside `domain`) with zeroed fields,
    /// on one process.
    pub fn new(
        index: usize,
        domain: Domain<2>,
        faces: [FaceFill; 4],
        boxes: &[IBox<2>],
        ng: usize,
        carried: impl Into<Carried>,
        axisymmetric: bool,
    ) -> Self {
        let shape = LevelShape {
            index,
            domain,
            faces,
            ng,
            carried: carried.into(),
            axisymmetric,
        };
        Self::spread(shape, boxes, Arc::new(Serial))
    }

    /// A level over `boxes` spread over the ranks of `comm` (along a
    /// space-filling curve, balanced by cell count): this rank makes the
    /// fields, scratch and masks of the patches it owns only, and every
    /// patch's box and interface nodes.
    pub fn spread(shape: LevelShape, boxes: &[IBox<2>], comm: Arc<dyn Comm>) -> Self {
        let LevelShape {
            index,
            domain,
            faces,
            ng,
            carried,
            axisymmetric,
        } = shape;
        let strength = carried.strength();
        let layout = Layout::new(boxes, &domain, ng, comm);
        let mut patches: Vec<Patch> = boxes
            .iter()
            .enumerate()
            .map(|(k, b)| {
                if layout.owns(k) {
                    Patch::new(*b, ng, carried)
                } else {
                    Patch::shell(*b, ng, carried)
                }
            })
            .collect();
        let work = patches
            .iter()
            .map(|p| PatchWork {
                lagrange: if p.holds_fields() {
                    lagrange::Scratch::new(p.ext, axisymmetric, false)
                } else {
                    lagrange::Scratch::default()
                },
                ..PatchWork::default()
            })
            .collect();
        let shifts = domain.periodic_shifts();
        let in_domain = |g: [i64; 2]| {
            (0..2).all(|d| {
                domain.periodic[d] || (g[d] >= domain.cells.lo[d] && g[d] <= domain.cells.hi[d])
            })
        };
        let array = layout.boxes();
        let covered = |g: [i64; 2]| {
            shifts
                .iter()
                .any(|s| array.find([g[0] - s[0], g[1] - s[1]]).is_some())
        };
        for p in &mut patches {
            let (nx, ny) = (p.ext.nx as isize, p.ext.ny as isize);
            // Coarse–fine interface nodes: a surrounding cell lies in the domain
            // but on no patch of this level. Every patch's (the coarse links of
            // another rank's patch tell this rank what to send it).
            // A node strictly inside the patch has its four cells on it, so
            // only the boundary ring is tested (in the same order).
            p.interface.clear();
            for j in 0..=ny {
                let step = if j == 0 || j == ny {
                    1
                } else {
                    nx.max(1) as usize
                };
                for i in (0..=nx).step_by(step) {
                    let open =
                        [(i - 1, j - 1), (i, j - 1), (i, j), (i - 1, j)]
                            .iter()
                            .any(|&(ci, cj)| {
                                let g = p.global(ci, cj);
                                in_domain(g) && !covered(g)
                            });
                    if open {
                        p.interface.push(p.ext.node(i, j));
                    }
                }
            }
            // The masks below serve the kernels: the patches this rank owns.
            if !p.holds_fields() {
                continue;
            }
            // Active cells: the interior and the first ghost layer where another
            // patch of the level (or a periodic image) covers it. Ghosts beyond a
            // physical face or across a coarse–fine interface exert no force.
            let mut acts = vec![false; p.ext.cell_len()];
            let mut any = [false; 4];
            for j in -1..=ny {
                for i in -1..=nx {
                    let interior = i >= 0 && i < nx && j >= 0 && j < ny;
                    let on = interior || covered(p.global(i, j));
                    acts[p.ext.cell(i, j)] = on;
                    if on && !interior {
                        any[0] |= i < 0;
                        any[1] |= i >= nx;
                        any[2] |= j < 0;
                        any[3] |= j >= ny;
                    }
                }
            }
            p.active = LocalBox {
                i0: if any[0] { -1 } else { 0 },
                i1: if any[1] { nx } else { nx - 1 },
                j0: if any[2] { -1 } else { 0 },
                j1: if any[3] { ny } else { ny - 1 },
            };
            p.inactive.clear();
            for j in p.active.j0..=p.active.j1 {
                for i in p.active.i0..=p.active.i1 {
                    if !acts[p.ext.cell(i, j)] {
                        p.inactive.push(p.ext.cell(i, j));
                    }
                }
            }
            p.acts = acts;
        }
        // Node ownership: each node of the level belongs to the first patch (in
        // order) that holds it; a periodic image is a copy, not the node.
        let wrap = |mut g: [i64; 2]| {
            for d in 0..2 {
                if domain.periodic[d] {
                    let lo = domain.cells.lo[d];
                    g[d] = lo + (g[d] - lo).rem_euclid(domain.period(d));
                }
            }
            g
        };
        for (k, p) in patches.iter_mut().enumerate() {
            if !p.holds_fields() {
                continue;
            }
            let (nx, ny) = (p.ext.nx as isize, p.ext.ny as isize);
            let mut owned = vec![false; p.ext.node_len()];
            for j in 0..=ny {
                for i in 0..=nx {
                    // A node strictly inside holds only this patch's cells (and
                    // lies in the domain, so it is no periodic image).
                    if i > 0 && i < nx && j > 0 && j < ny {
                        owned[p.ext.node(i, j)] = true;
                        continue;
                    }
                    let g = p.global(i, j);
                    let gc = wrap(g);
                    if gc != g {
                        continue;
                    }
                    owned[p.ext.node(i, j)] = node_owner(array, g, wrap).map(|(o, _)| o) == Some(k);
                }
            }
            p.owned = owned;
        }
        let cell_slots: Vec<CellField> = CELL_FIELDS
            .iter()
            .filter(|f| carried.has(f.field))
            .map(|f| f.field)
            .collect();
        let mut mid_slots = vec![Slot::NodeX1, Slot::NodeY1, Slot::Pressure1];
        if strength {
            mid_slots.extend([Slot::StressXx1, Slot::StressYy1, Slot::StressXy1]);
        }
        let mut full_slots: Vec<Slot> = NODE_FIELDS.iter().map(|f| Slot::Node(*f)).collect();
        full_slots.extend(cell_slots.iter().map(|f| Slot::Cell(*f)));
        // What the next Lagrange step reads on ghost cells: density and sound
        // speed (viscosity, hourglass), pressure and deviator (forces). Mass is
        // constant and copied once, by the full fill.
        let step_cells: Vec<CellField> = [
            CellField::Density,
            CellField::Pressure,
            CellField::SoundSpeed,
            CellField::StressXx,
            CellField::StressYy,
            CellField::StressXy,
        ]
        .into_iter()
        .filter(|f| carried.has(*f))
        .collect();
        let mut step_slots: Vec<Slot> = NODE_FIELDS.iter().map(|f| Slot::Node(*f)).collect();
        step_slots.extend(step_cells.iter().map(|f| Slot::Cell(*f)));
        // What a remap sweep changes: the conserved fields and velocities
        // (positions, pressure and sound speed are set after the sweeps).
        let remap_cells: Vec<CellField> = cell_slots
            .iter()
            .copied()
            .filter(|f| !matches!(f, CellField::Pressure | CellField::SoundSpeed))
            .collect();
        let mut remap_slots = vec![Slot::Node(NodeField::U), Slot::Node(NodeField::V)];
        remap_slots.extend(remap_cells.iter().map(|f| Slot::Cell(*f)));
        Self {
            index,
            domain,
            faces,
            ng,
            patches,
            work,
            shared: None,
            cell_slots,
            mid_slots,
            full_slots,
            step_cells,
            step_slots,
            remap_cells,
            remap_slots,
            layout,
            computed: boxes.iter().map(|b| b.num_cells() as usize).collect(),
            corners: lagrange::CornerPool::new(rayon::current_num_threads()),
        }
    }

    /// Fill every ghost of every field at time level n: same-level copies, then
    /// mirrors at the physical faces. Used when a level is built and before
    /// anything reads ghost values the step does not keep fresh.
    pub fn fill_ghosts(&mut self) {
        self.fill(Fill::Full);
    }

    /// Fill the ghosts the next Lagrange step reads (node positions and
    /// velocities, density, sound speed, pressure, deviator). Ghost copies of
    /// energy, volume and εp are left as they were: [`Level::fill_ghosts`]
    /// refreshes them for whoever needs them.
    pub fn fill_step_ghosts(&mut self) {
        self.fill(Fill::Step);
    }

    /// Fill the ghosts of what a remap sweep changed (conserved cell fields
    /// and velocities), same-level copies and physical mirrors.
    pub fn fill_remap_ghosts(&mut self) {
        self.fill(Fill::Remap);
    }

    /// Exchange the predicted positions and stresses the corrector's forces need
    /// on the first ghost layer (same-level copies only: ghosts beyond physical
    /// faces exert no force).
    pub fn exchange_predicted(&mut self) {
        self.fill(Fill::Predicted);
    }

    /// Same-level copies of `slots` only (no mirrors at the physical faces).
    pub fn exchange(&mut self, slots: &[Slot]) {
        self.layout.exchange(&mut self.patches, slots);
    }

    /// Make the nodes patches share (edges and corners) equal to their
    /// owner's copy: positions and velocities at time level n. The Lagrange
    /// step computes a shared node alike on every patch holding it, up to
    /// the last bits where the coarse–fine interface turns a corner; an
    /// Eulerian remap on a hierarchy starts from one value per node so that
    /// the patches on both sides of a face flux the same volume through it.
    pub fn sync_shared_nodes(&mut self) {
        let slots = [
            Slot::Node(NodeField::X),
            Slot::Node(NodeField::Y),
            Slot::Node(NodeField::U),
            Slot::Node(NodeField::V),
        ];
        let (boxes, domain) = (self.layout.boxes(), self.domain);
        let (plan, bufs) = self.shared.get_or_insert_with(|| {
            // The owner from the boxes alone (as [`Level::new`] marks
            // `owned`), so every rank plans the same copies.
            let wrap = |mut g: [i64; 2]| {
                for d in 0..2 {
                    if domain.periodic[d] {
                        let lo = domain.cells.lo[d];
                        g[d] = lo + (g[d] - lo).rem_euclid(domain.period(d));
                    }
                }
                g
            };
            let plan = GhostPlan::shared_nodes(boxes, &domain, |k, g| {
                wrap(g) == g && node_owner(boxes, g, wrap).map(|(o, _)| o) == Some(k)
            });
            (plan, ExchangeBuffers::default())
        });
        self.layout
            .exchange_with(&mut self.patches, plan, bufs, &slots);
        // And the ghost copies of those nodes.
        self.exchange(&slots);
    }

    /// One of the level's ghost fills: the same-level copies of its slots,
    /// then (but for the predicted state) the mirrors beyond the physical
    /// faces on the patches this rank owns.
    fn fill(&mut self, which: Fill) {
        let (slots, cells): (&[Slot], Option<&[CellField]>) = match which {
            Fill::Full => (&self.full_slots, Some(&self.cell_slots)),
            Fill::Step => (&self.step_slots, Some(&self.step_cells)),
            Fill::Remap => (&self.remap_slots, Some(&self.remap_cells)),
            Fill::Predicted => (&self.mid_slots, None),
        };
        self.layout.exchange(&mut self.patches, slots);
        let Some(cells) = cells else {
            return;
        };
        let (domain, faces, dist, me) = (
            &self.domain,
            &self.faces,
            self.layout.dist(),
            self.layout.comm().rank(),
        );
        self.patches
            .par_iter_mut()
            .enumerate()
            .filter(|(k, _)| dist.owns(me, *k))
            .for_each(|(_, p)| fill_physical(p, domain, faces, cells));
    }

    /// Spread the patches over the ranks of `comm` (along a space-filling
    /// curve, balanced by cell count; one rank owns them all). The level must hold every patch's fields
    /// (a level one process built): this rank keeps the fields, scratch and
    /// halos of the patches it owns and drops the others'.
    pub fn distribute(&mut self, comm: Arc<dyn Comm>) {
        assert!(
            self.patches.iter().all(Patch::holds_fields),
            "level {}: a level already spread over ranks is not spread again",
            self.index
        );
        self.layout.spread_over(comm);
        for (k, (p, w)) in self.patches.iter_mut().zip(&mut self.work).enumerate() {
            if !self.layout.owns(k) {
                // The links and the interface stay: they are metadata, and
                // the owners of the sources read them to know what to send.
                p.release();
                w.lagrange = lagrange::Scratch::default();
                w.halo = CoarseHalo::default();
                w.ale = PatchAle::default();
            }
        }
    }

    /// Who owns which patch.
    pub fn distribution(&self) -> &DistributionMap {
        self.layout.dist()
    }

    /// The communicator of the ranks the level is spread over.
    pub fn comm(&self) -> &dyn Comm {
        self.layout.comm()
    }

    /// A handle on the communicator, to spread another level over the same
    /// ranks.
    pub fn shared_comm(&self) -> Arc<dyn Comm> {
        self.layout.shared_comm()
    }

    /// The patches' fields, what the level keeps beside them, who owns them
    /// and the ranks: the parts of the level a driver borrows at once.
    pub fn parts_mut(&mut self) -> (&mut [Patch], &mut [PatchWork], &DistributionMap, &dyn Comm) {
        (
            &mut self.patches,
            &mut self.work,
            self.layout.dist(),
            self.layout.comm(),
        )
    }

    /// Whether the patches keep their corner forces through a step and to
    /// the next: a level a finer one covers must (the finer level's reflux
    /// reads the corrector's corner forces around the interface), and so
    /// must an axisymmetric one or one whose step leaves cells out;
    /// otherwise the level's [`lagrange::CornerPool`] lends them for each
    /// stage. With `lean`, a patch that lends its corner forces keeps no
    /// viscous forces or edge viscosities either: the pool lends those too
    /// and the corrector recomputes them from the state at n (72 bytes
    /// per cell less, for a second evaluation of the viscosity and the
    /// hourglass filter; the same bits). Allocates or frees them when the
    /// answer changes (after a regrid).
    pub fn keep_corners(&mut self, keep: bool, lean: bool) {
        let me = self.layout.comm().rank();
        for (k, (p, w)) in self.patches.iter().zip(&mut self.work).enumerate() {
            if !self.layout.dist().owns(me, k) || !p.holds_fields() {
                continue;
            }
            let keep = keep || p.compute.is_some();
            let len = p.ext.cell_len();
            let s = &mut w.lagrange;
            if keep && s.corner.len() != len {
                s.corner = lagrange::forces::Corners::new(len);
            } else if !keep && !s.corner.is_empty() {
                s.corner = lagrange::forces::Corners::default();
            }
            let keep_visc = keep || !lean;
            if keep_visc && s.visc_corner.len() != len {
                s.visc_corner = lagrange::forces::Corners::new(len);
                s.viscosity = vec![0.0; len];
            } else if !keep_visc && !s.visc_corner.is_empty() {
                s.visc_corner = lagrange::forces::Corners::default();
                s.viscosity = Vec::new();
            }
        }
    }

    /// [`Level::owned_mut`] and the pool that lends corner forces to the
    /// patches that do not keep theirs ([`Level::keep_corners`]).
    pub fn owned_mut_and_corners(
        &mut self,
    ) -> (
        impl ParallelIterator<Item = (&mut Patch, &mut PatchWork)> + '_,
        &lagrange::CornerPool,
    ) {
        let (dist, me) = (self.layout.dist(), self.layout.comm().rank());
        let it = self
            .patches
            .par_iter_mut()
            .zip(&mut self.work)
            .enumerate()
            .filter(move |(k, _)| dist.owns(me, *k))
            .map(|(_, pw)| pw);
        (it, &self.corners)
    }

    /// The patches this rank owns with what the level keeps beside each, in
    /// parallel (in patch order where the order matters to the caller).
    pub fn owned_mut(&mut self) -> impl ParallelIterator<Item = (&mut Patch, &mut PatchWork)> + '_ {
        self.owned_mut_and_corners().0
    }

    /// The first patch, in order over all ranks, whose `fault` (read from
    /// what the level keeps beside it) is set, and that fault.
    pub fn first_fault(
        &self,
        fault: impl Fn(&PatchWork) -> Option<Fault>,
    ) -> Option<(usize, Fault)> {
        let mine = (0..self.work.len())
            .filter(|&k| self.owns(k))
            .find_map(|k| Some((k as u64, fault(&self.work[k])?)));
        let first = if self.layout.comm().size() == 1 {
            mine
        } else {
            all_gather(self.comm(), &mine.into_iter().collect::<Vec<_>>())
                .into_iter()
                .min_by_key(|(k, _)| *k)
        };
        first.map(|(k, f)| (k as usize, f))
    }

    /// The patches this rank owns, with their numbers, in order.
    pub fn owned(&self) -> impl Iterator<Item = (usize, &Patch)> + '_ {
        let me = self.layout.comm().rank();
        self.patches
            .iter()
            .enumerate()
            .filter(move |(k, _)| self.layout.dist().owns(me, *k))
    }

    /// Whether this rank owns patch `k`.
    #[inline]
    pub fn owns(&self, k: usize) -> bool {
        self.layout.dist().owns(self.layout.comm().rank(), k)
    }

    /// Wrap an index into the domain along periodic directions (`node`: the
    /// index is a node index, whose period image of `hi + 1` is `lo`).
    fn wrap(&self, mut g: [i64; 2]) -> [i64; 2] {
        for d in 0..2 {
            if self.domain.periodic[d] {
                let lo = self.domain.cells.lo[d];
                g[d] = lo + (g[d] - lo).rem_euclid(self.domain.period(d));
            }
        }
        g
    }

    /// The patch holding interior cell `g` and its local index.
    pub fn locate_cell(&self, g: [i64; 2]) -> Option<(usize, isize, isize)> {
        let g = self.wrap(g);
        let k = self.layout.boxes().find(g)?;
        let p = &self.patches[k];
        let (i, j) = p.local(g);
        Some((k, i, j))
    }

    /// The patch that owns node `g` (the first, in order, holding one of its
    /// cells; a node shared by several patches has the same value in each)
    /// and its local index there.
    pub fn locate_node(&self, g: [i64; 2]) -> Option<(usize, isize, isize)> {
        let g = self.wrap(g);
        // The node is corner (g − c) of the owner's cell c.
        let (k, c) = node_owner(self.layout.boxes(), g, |c| self.wrap(c))?;
        let (ci, cj) = self.patches[k].local(self.wrap(c));
        Some((k, ci + (g[0] - c[0]) as isize, cj + (g[1] - c[1]) as isize))
    }

    /// Put back the state of every patch from `backup` (as
    /// [`PatchState::capture`] took it, in patch order); the impulses on the
    /// coarse–fine interface restart from zero, as after a synchronisation.
    pub fn restore(&mut self, backup: &[PatchState]) {
        for ((s, p), w) in backup.iter().zip(&mut self.patches).zip(&mut self.work) {
            s.restore(p);
            w.bc.interface
                .impulse
                .iter_mut()
                .for_each(|q| *q = [0.0; 2]);
        }
    }

    /// Interior cells of the level.
    pub fn num_cells(&self) -> usize {
        self.patches.iter().map(Patch::num_cells).sum()
    }

    /// Interior cells the Lagrange step computes: all but those left out deep
    /// under a finer level ([`crate::amr::regrid::skip_deep_cells`]).
    pub fn num_computed_cells(&self) -> usize {
        self.computed.iter().sum()
    }

    /// Record how many cells each patch computes, after the owners have
    /// marked the cells left out ([`crate::amr::regrid::mark_leaves`]): every
    /// rank learns the others' counts in one all-gather.
    pub fn share_computed_cells(&mut self) {
        let mine: Vec<(u64, u64)> = self
            .owned()
            .map(|(k, p)| (k as u64, p.num_computed_cells() as u64))
            .collect();
        let all = if self.layout.comm().size() == 1 {
            mine
        } else {
            all_gather(self.comm(), &mine)
        };
        for (k, n) in all {
            self.computed[k as usize] = n as usize;
        }
    }

    /// The patch boxes.
    pub fn boxes(&self) -> &[IBox<2>] {
        self.layout.boxes().boxes()
    }

    /// The patch boxes with their intersection index (every process holds
    /// them).
    pub fn box_array(&self) -> &BoxArray<2> {
        self.layout.boxes()
    }

    /// Whether local cell `(i, j)` of patch `p` acts on that patch's nodes.
    pub fn is_active(p: &Patch, i: isize, j: isize) -> bool {
        p.active.contains(i, j)
    }
}

/// The patch hierarchy: level 0 covers the domain; finer levels nest inside.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// Levels, coarsest first.
    pub levels: Vec<Level>,
    /// Refinement ratio between consecutive levels.
    pub ratio: i64,
}

impl Hierarchy {
    /// Interior cells over all levels (no allocation, for per-step use).
    pub fn num_cells(&self) -> usize {
        self.levels.iter().map(Level::num_cells).sum()
    }

    /// Interior cells on every level.
    pub fn cells_per_level(&self) -> Vec<usize> {
        self.levels.iter().map(Level::num_cells).collect()
    }

    /// Patches on every level.
    pub fn patches_per_level(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.patches.len()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn active_and_owned_boxes() {
        let domain = Domain {
            cells: IBox::new([0, 0], [7, 5]),
            periodic: [false, true],
        };
        let boxes = domain.cells.chop([4, 6]);
        let l = Level::new(0, domain, [FaceFill::Free; 4], &boxes, 2, false, false);
        let a = &l.patches[0];
        assert_eq!(
            a.active,
            LocalBox {
                i0: 0,
                i1: 4,
                j0: -1,
                j1: 6
            }
        );
        let b = &l.patches[1];
        assert_eq!(
            b.active,
            LocalBox {
                i0: -1,
                i1: 3,
                j0: -1,
                j1: 6
            }
        );
        // Every node of the level is owned exactly once: (8+1) x 6 (periodic in y).
        let owned: usize = l
            .patches
            .iter()
            .map(|p| p.owned.iter().filter(|o| **o).count())
            .sum();
        assert_eq!(owned, 9 * 6);
    }

    /// A node's owner is the first patch in order holding one of its four
    /// cells (indices wrapped into a periodic domain), for every node of an
    /// uneven layout with holes, inside, on and beyond the domain's edges;
    /// the patches' own node masks say the same.
    #[test]
    fn located_nodes_are_owned_by_the_first_patch_holding_one_of_their_cells() {
        let boxes = [
            IBox::new([3, 0], [8, 2]),
            IBox::new([0, 0], [2, 4]),
            IBox::new([3, 3], [5, 7]),
            IBox::new([9, 1], [11, 7]),
            IBox::new([0, 6], [2, 7]),
        ];
        for periodic in [[false, false], [true, false], [true, true]] {
            let domain = Domain {
                cells: IBox::new([0, 0], [11, 7]),
                periodic,
            };
            let l = Level::new(0, domain, [FaceFill::Free; 4], &boxes, 2, false, false);
            let wrap = |mut c: [i64; 2]| {
                for d in 0..2 {
                    if periodic[d] {
                        c[d] = c[d].rem_euclid(domain.period(d));
                    }
                }
                c
            };
            for j in -3..=11 {
                for i in -3..=15 {
                    let g = wrap([i, j]);
                    let owner = [[0, 0], [-1, 0], [0, -1], [-1, -1]]
                        .iter()
                        .filter_map(|o| {
                            let c = wrap([g[0] + o[0], g[1] + o[1]]);
                            boxes.iter().position(|b| b.contains(c))
                        })
                        .min();
                    let found = l.locate_node([i, j]);
                    assert_eq!(
                        found.map(|f| f.0),
                        owner,
                        "node {:?}, periodic {periodic:?}",
                        [i, j]
                    );
                    if let Some((k, li, lj)) = found {
                        let p = &l.patches[k];
                        let back = p.global(li, lj);
                        assert_eq!(wrap(back), g, "node {:?} maps back", [i, j]);
                        if back == g
                            && (0..=p.ext.nx as isize).contains(&li)
                            && (0..=p.ext.ny as isize).contains(&lj)
                        {
                            assert!(p.owned[p.ext.node(li, lj)], "node {g:?} owned by {k}");
                        }
                    }
                }
            }
        }
    }
}
