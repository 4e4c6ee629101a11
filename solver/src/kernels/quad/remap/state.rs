//! What the remap keeps per patch between remaps: which cells are real and
//! fluxed, how each node may move, the initial mesh, and the scratch of the
//! sweeps ([`PatchAle`]).

use crate::kernels::quad::lagrange::cells::Fault;
use crate::mesh::patch::{Extent, Patch};

/// How a node may move in a remap.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Mobility {
    /// Stays where the Lagrange step put it (free and driven faces, corners,
    /// material interfaces, ghosts).
    #[default]
    Lagrangian,
    /// Moves freely (interior nodes and periodic faces).
    Free,
    /// Slides along a wall of constant x.
    KeepX,
    /// Slides along a wall of constant y.
    KeepY,
    /// On a free surface that runs along j (a face of constant i): slides
    /// along the surface (relaxation mode only).
    SurfaceJ,
    /// On a free surface that runs along i (a face of constant j).
    SurfaceI,
}

/// Per-patch ALE data: which cells are real, how each node may move, the
/// initial mesh (Eulerian targets), and scratch reused from remap to remap.
#[derive(Clone, Debug, Default)]
pub struct PatchAle {
    /// Whether each cell (ghosts included) is part of the domain.
    pub real: Vec<bool>,
    /// Whether material may cross the faces of each cell: real cells, and in
    /// Eulerian mode the ghosts beyond open (free) faces, whose mirrored
    /// states flow in or out.
    pub fluxed: Vec<bool>,
    /// Each cell's share in the nodal masses of its four corners at the
    /// start of a sweep: a quarter where the cell is fluxed, zero elsewhere
    /// (a weight, not a flag, so the nodal-mass rows are plain
    /// multiply-adds).
    pub(super) nodal_weight: Vec<f64>,
    /// Nodes an Eulerian remap returns to the initial mesh (all but those
    /// on driven or fixed faces and material interfaces).
    pub euler: Vec<bool>,
    /// How each node may move (ghost nodes: Lagrangian).
    pub mobility: Vec<Mobility>,
    /// Whether an Eulerian remap returns each node's x (`take[0]`) and y
    /// (`take[1]`) to the initial mesh: the `euler` nodes, but a node on a
    /// wall keeps its normal coordinate (ghost nodes: neither). 1 where it
    /// does, 0 where not: as floats, so the selection compiles to vector code.
    pub take: [Vec<f64>; 2],
    /// Nodes a relaxation on a hierarchy keeps where they are whatever
    /// their mobility: coarse–fine interface nodes and the nodes of the
    /// region a finer level covers (empty on a single level).
    pub pinned: Vec<bool>,
    /// Initial node x.
    pub x_ref: Vec<f64>,
    /// Initial node y.
    pub y_ref: Vec<f64>,
    /// Transport volumes through the low i- and j-faces of each cell.
    pub(super) vol: [Vec<f64>; 2],
    /// The fluxes and nodal masses of the current sweep (lent by the
    /// sweeping thread; empty between sweeps).
    pub(super) flux: SweepFluxes,
    /// Kinetic energy dissipated at each node in this remap.
    pub dissipated: Vec<f64>,
    /// Its sum over the nodes the patch owns (set at the end of a remap).
    pub(super) dissipated_owned: f64,
    /// Each node's share of its dissipated kinetic energy per cell.
    pub(super) share: Vec<f64>,
    /// The cell masses of the other time level: scratch, and from the
    /// remap's first sweep to its commit the masses before the remap (the
    /// cell fields' `_1` arrays play this part for the other fields, see
    /// `sweep::swap_levels`).
    pub(super) spare_mass: Vec<f64>,
    /// Limited slopes of the transported fields, row by row (density,
    /// energy or u, v, then the five history fields).
    pub(super) slopes: [SlopeRows; 7],
    /// Node positions before a remap of several passes (from its second).
    pub(super) x_start: Vec<f64>,
    pub(super) y_start: Vec<f64>,
    /// Relaxation scratch (targets of a coarsening remap).
    pub(super) tx: Vec<f64>,
    pub(super) ty: Vec<f64>,
    /// The faces whose fluxes an Eulerian remap on a hierarchy refluxes
    /// between levels, and what crossed them (empty elsewhere).
    pub register: FluxRegister,
    /// First fault of the current remap stage on this patch.
    pub fault: Option<Fault>,
}

/// What crossed chosen faces of a patch over the sweeps of one remap: the
/// flux register of Berger–Colella refluxing (paper §4.3). On a coarse
/// patch it holds the faces between its cells outside the next finer level
/// and the cells that level covers; on a fine patch, its faces on the
/// coarse–fine interface. Each sweep adds what its fluxes carried through
/// the faces of its direction ([`FluxRegister::add`]).
#[derive(Clone, Debug, Default)]
pub struct FluxRegister {
    /// The faces: direction (0: faces of constant i, 1: of constant j) and
    /// the storage index of the cell on their high side (the index of a
    /// face in the sweep's flux arrays).
    pub faces: Vec<(u8, usize)>,
    /// Per face, the global index of the cell on its high side (the face's
    /// name across patches and levels).
    pub high: Vec<[i64; 2]>,
    /// How many of the faces, from the first, are on the coarse side of an
    /// interface (the rest are on the fine side of one).
    pub coarse_side: usize,
    /// Per face on the coarse side, whether the finer level covers its
    /// high side (else its low side).
    pub covered_high: Vec<bool>,
    /// Per face, what crossed it from its high side to its low side:
    /// mass, mass × specific energy, then volume × (s_xx, s_yy, s_xy, εp,
    /// damage).
    pub sums: Vec<[f64; REGISTERED]>,
}

/// How many quantities a [`FluxRegister`] keeps per face.
pub const REGISTERED: usize = 7;

impl FluxRegister {
    /// Register faces: those on the coarse side of an interface, then those
    /// on its fine side, each as (direction, storage index of the high-side
    /// cell, its global index); nothing crossed yet.
    /// The coarse-side faces also say whether the finer level covers their
    /// high side.
    pub fn set(&mut self, coarse: &[(u8, usize, [i64; 2], bool)], fine: &[(u8, usize, [i64; 2])]) {
        self.clear();
        for &(d, c, g, covered) in coarse {
            self.faces.push((d, c));
            self.high.push(g);
            self.covered_high.push(covered);
        }
        for &(d, c, g) in fine {
            self.faces.push((d, c));
            self.high.push(g);
        }
        self.coarse_side = coarse.len();
        self.sums.resize(self.faces.len(), [0.0; REGISTERED]);
    }

    /// No faces.
    pub fn clear(&mut self) {
        self.faces.clear();
        self.high.clear();
        self.covered_high.clear();
        self.sums.clear();
        self.coarse_side = 0;
    }

    /// Add what the fluxes of a sweep of direction `d` carried through the
    /// registered faces of that direction.
    pub(super) fn add(&mut self, flux: &SweepFluxes, d: usize) {
        for (&(fd, c), sum) in self.faces.iter().zip(&mut self.sums) {
            if usize::from(fd) != d {
                continue;
            }
            sum[0] += flux.mass[c];
            sum[1] += flux.energy[c];
            for (s, h) in sum[2..].iter_mut().zip(&flux.hist) {
                if let Some(v) = h.get(c) {
                    *s += v;
                }
            }
        }
    }
}

impl PatchAle {
    /// Whether [`prepare_patch`] has set this up for a patch of extent `ext`.
    pub fn is_prepared(&self, ext: Extent) -> bool {
        self.mobility.len() == ext.node_len()
    }

    /// Bytes the patch holds in the buffers a sweep borrows from its thread
    /// (fluxes and nodal masses): zero between sweeps.
    pub fn lent_bytes(&self) -> usize {
        self.flux.arrays().map(Vec::capacity).sum::<usize>() * std::mem::size_of::<f64>()
    }

    /// Start a remap: nothing dissipated yet.
    pub fn begin(&mut self) {
        self.dissipated.iter_mut().for_each(|d| *d = 0.0);
    }

    /// Keep the node positions before a remap of several passes (from the
    /// other time level, where the first pass left them).
    pub fn save_start(&mut self, p: &Patch) {
        self.x_start.clone_from(&p.node.x_1);
        self.y_start.clone_from(&p.node.y_1);
    }

    /// Put back the node positions [`PatchAle::save_start`] kept.
    pub fn restore_start(&self, p: &mut Patch) {
        p.node.x_0.clone_from(&self.x_start);
        p.node.y_0.clone_from(&self.y_start);
    }

    /// Sum the kinetic energy dissipated at the nodes the patch owns (at
    /// the end of a remap); [`PatchAle::dissipated_owned`] has it.
    pub fn sum_dissipated(&mut self, p: &Patch) {
        let ext = p.ext;
        let mut s = 0.0;
        for j in 0..=ext.ny as isize {
            for i in 0..=ext.nx as isize {
                let n = ext.node(i, j);
                if p.owned.get(n).copied().unwrap_or(true) {
                    s += self.dissipated[n];
                }
            }
        }
        self.dissipated_owned = s;
    }

    /// The kinetic energy the last remap dissipated at the owned nodes.
    pub fn dissipated_owned(&self) -> f64 {
        self.dissipated_owned
    }

    /// The targets [`interpolated_targets`] found, into `x_1`, `y_1` (ghost
    /// nodes stay where they are).
    pub fn take_targets(&self, p: &mut Patch) {
        p.node.x_1.clone_from(&p.node.x_0);
        p.node.y_1.clone_from(&p.node.y_0);
        let ext = p.ext;
        for j in 0..=ext.ny as isize {
            for i in 0..=ext.nx as isize {
                let n = ext.node(i, j);
                p.node.x_1[n] = self.tx[n];
                p.node.y_1[n] = self.ty[n];
            }
        }
    }
}

/// What one sweep of one patch computes and then applies: the face fluxes
/// and the nodal masses. They live only through the sweep, so the sweeping
/// thread lends them (`sweep::sweep`): a patch's worth of memory per
/// thread, not 56 bytes per cell (96 with strength).
#[derive(Clone, Debug, Default)]
pub struct SweepFluxes {
    /// Mass, energy, stress (xx, yy, xy), εp and damage fluxes.
    pub(super) mass: Vec<f64>,
    pub(super) energy: Vec<f64>,
    pub(super) hist: [Vec<f64>; 5],
    /// Nodal masses (ghost nodes included) at the start of the sweep.
    pub(super) nm: Vec<f64>,
    /// Dual mass, momentum (u, v) and kinetic-energy fluxes.
    pub(super) dual: Vec<f64>,
    pub(super) mom: [Vec<f64>; 3],
}

impl SweepFluxes {
    /// Size the arrays for a patch of extent `ext` with `histories` history
    /// fields (0 for a fluid); kept storage is reused.
    pub(super) fn fit(&mut self, ext: Extent, histories: usize) {
        let (cl, nl) = (ext.cell_len(), ext.node_len());
        for (k, h) in self.hist.iter_mut().enumerate() {
            h.resize(if k < histories { cl } else { 0 }, 0.0);
        }
        for v in [&mut self.mass, &mut self.energy] {
            v.resize(cl, 0.0);
        }
        for v in [&mut self.nm, &mut self.dual]
            .into_iter()
            .chain(&mut self.mom)
        {
            v.resize(nl, 0.0);
        }
    }

    /// Every array.
    fn arrays(&self) -> impl Iterator<Item = &Vec<f64>> {
        [&self.mass, &self.energy]
            .into_iter()
            .chain(&self.hist)
            .chain([&self.nm, &self.dual])
            .chain(&self.mom)
    }
}

/// The limited slopes of a field on both sides of a row of faces, kept
/// from row to row: each cell's (node's) slope is computed once, not once
/// for each of its two faces (scratch of a patch, [`SlopeRows::new`] long).
#[derive(Clone, Debug, Default)]
pub struct SlopeRows {
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
}

impl SlopeRows {
    /// Storage for rows of up to `n` faces.
    pub fn new(n: usize) -> Self {
        Self {
            lo: vec![0.0; n + 1],
            hi: vec![0.0; n + 1],
        }
    }
}
