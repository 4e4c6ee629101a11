//! ALE on a level of patches (paper §3, eq. 12–15; DESIGN §3.3): after a
//! committed Lagrange step, move the nodes to a better mesh (equipotential
//! relaxation, or back to the initial mesh in Eulerian mode) and remap the
//! solution onto it.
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

use super::swept::swept;
use crate::amr::ghost::{FaceFill, Slot};
use crate::amr::level::Level;
use crate::lagrange::cells::{CellFault, Fault};
use crate::material::{Deviator, Eos, EosModel, Material};
use crate::mesh::chunk::{finite, store};
use crate::mesh::ibox::{Domain, IBox};
use crate::mesh::patch::{Along, Drive, Patch};
use rayon::prelude::*;

/// Ghost layers a level needs for ALE.
pub const ALE_GHOSTS: usize = 3;

/// Where the nodes go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Equipotential (Winslow) relaxation of the current mesh.
    Relax,
    /// Back to the initial mesh.
    Eulerian,
}

/// ALE parameters of a run (`[ale]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AleParams {
    /// Relaxation or Eulerian return.
    pub mode: Mode,
    /// Remap every this many cycles.
    pub every: Option<u64>,
    /// Remap when the largest cell distortion (1 − smallest corner sine)
    /// exceeds this.
    pub distortion: Option<f64>,
    /// Jacobi sweeps of the relaxation.
    pub iterations: usize,
    /// Return the kinetic energy the momentum remap dissipates to internal
    /// energy (total energy conserved) instead of only reporting it.
    pub return_kinetic: bool,
    /// Largest node displacement of one remap, as a fraction of the node's
    /// shortest edge (keeps every transport volume inside its donor cell).
    pub limit: f64,
    /// Largest number of relax-and-remap passes per cycle, when the nodes
    /// cannot reach their targets within the displacement limit in one.
    pub max_passes: usize,
}

impl AleParams {
    /// Whether a remap is due after `cycle`, given the level's distortion
    /// (evaluated only when needed).
    pub fn due(&self, cycle: u64, distortion: impl FnOnce() -> f64) -> bool {
        if let Some(n) = self.every
            && n > 0
            && cycle.is_multiple_of(n)
        {
            return true;
        }
        match self.distortion {
            Some(limit) => distortion() > limit,
            None => false,
        }
    }
}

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
    /// Mass, energy, stress (xx, yy, xy), εp and damage fluxes of the
    /// current sweep.
    pub(super) mass: Vec<f64>,
    pub(super) energy: Vec<f64>,
    pub(super) hist: [Vec<f64>; 5],
    /// Nodal masses (ghost nodes included) at the start of the sweep.
    pub(super) nm: Vec<f64>,
    /// Dual mass, momentum (u, v) and kinetic-energy fluxes of the current
    /// sweep.
    pub(super) dual: Vec<f64>,
    pub(super) mom: [Vec<f64>; 3],
    /// Kinetic energy dissipated at each node in this remap.
    pub dissipated: Vec<f64>,
    /// Its sum over the nodes the patch owns (set at the end of a remap).
    dissipated_owned: f64,
    /// Each node's share of its dissipated kinetic energy per cell.
    share: Vec<f64>,
    /// The cell masses of the other time level: scratch, and from the
    /// remap's first sweep to its commit the masses before the remap (the
    /// cell fields' `_1` arrays play this part for the other fields, see
    /// `sweep::swap_levels`).
    pub(super) spare_mass: Vec<f64>,
    /// Limited slopes of the transported fields, row by row (density,
    /// energy or u, v, then the five history fields).
    pub(super) slopes: [super::sweep::SlopeRows; 7],
    /// Node positions before a remap of several passes (from its second).
    x_start: Vec<f64>,
    y_start: Vec<f64>,
    /// Relaxation scratch (targets of a coarsening remap).
    tx: Vec<f64>,
    ty: Vec<f64>,
}

/// What one remap of a level did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RemapOutcome {
    /// Kinetic energy the momentum remap dissipated (per unit depth or per
    /// radian, like the fields).
    pub kinetic_dissipated: f64,
    /// Whether every node reached its target.
    pub reached: bool,
    /// Interior cells remapped (cells × passes).
    pub cell_updates: u64,
}

/// Where a remap failed: patch and fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RemapFailure {
    /// Patch index.
    pub patch: usize,
    /// The fault.
    pub fault: Fault,
}

/// Set up a level for ALE: real cells, node mobilities (from the boundary
/// constraints and materials) and the initial mesh. Call after the level's
/// fields, constraints and ghosts are in place. Returns whether the level
/// has open faces (Eulerian mode: free faces let material in and out).
pub fn prepare_level(level: &mut Level, mode: Mode) -> bool {
    let (domain, faces) = (level.domain, level.faces);
    let mut open = false;
    for p in &mut level.patches {
        open |= prepare_patch(p, &domain, &faces, mode == Mode::Eulerian);
    }
    open
}

fn prepare_patch(p: &mut Patch, domain: &Domain<2>, faces: &[FaceFill; 4], eulerian: bool) -> bool {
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
                    || (gl[d] < domain.cells.lo[d] && faces[2 * d] == FaceFill::Free)
                    || (gl[d] > domain.cells.hi[d] && faces[2 * d + 1] == FaceFill::Free)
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
    let mut mobility = vec![Mobility::Lagrangian; ext.node_len()];
    // Eulerian return: every node without a driven, fixed or curved
    // constraint and off material interfaces (walls and the axis keep their
    // normal coordinate, which the initial mesh shares).
    let mut euler = vec![false; ext.node_len()];
    // The constraints of each constrained node (one pass over the list, not
    // one per node).
    let mut by_node: std::collections::HashMap<usize, Vec<&crate::mesh::patch::Constraint>> =
        std::collections::HashMap::new();
    for c in &p.constraints {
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
            let wall_like = |c: &&crate::mesh::patch::Constraint| {
                c.along == Along::Fixed && c.drive == Drive::Zero
            };
            euler[n] = !interface && cons.len() <= 1 && cons.iter().all(wall_like);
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
    p.ale.take = [Mobility::KeepX, Mobility::KeepY].map(|keep| {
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
    p.ale.real = real;
    p.ale.nodal_weight = fluxed.iter().map(|&f| if f { 0.25 } else { 0.0 }).collect();
    p.ale.fluxed = fluxed;
    p.ale.euler = euler;
    p.ale.mobility = mobility;
    p.ale.x_ref.clone_from(&p.node.x_0);
    p.ale.y_ref.clone_from(&p.node.y_0);
    let (cl, nl) = (ext.cell_len(), ext.node_len());
    p.ale.vol = [vec![0.0; cl], vec![0.0; cl]];
    p.ale.mass = vec![0.0; cl];
    p.ale.spare_mass = vec![0.0; cl];
    // Rows of faces and dual faces run along i in both sweeps.
    let row = ext.node_stride();
    p.ale.slopes = std::array::from_fn(|_| super::sweep::SlopeRows::new(row));
    p.ale.energy = vec![0.0; cl];
    p.ale.hist = std::array::from_fn(|_| vec![0.0; cl]);
    p.ale.nm = vec![0.0; nl];
    p.ale.dual = vec![0.0; nl];
    p.ale.mom = std::array::from_fn(|_| vec![0.0; nl]);
    p.ale.dissipated = vec![0.0; nl];
    p.ale.share = vec![0.0; nl];
    p.ale.tx = vec![0.0; nl];
    p.ale.ty = vec![0.0; nl];
    open
}

/// The largest cell distortion of the level: 1 − the smallest sine of a
/// corner angle over its interior cells (0 for rectangles, ≥ 1 for a
/// degenerate or inverted corner).
pub fn level_distortion(level: &Level) -> f64 {
    level
        .patches
        .iter()
        .map(patch_distortion)
        .fold(0.0, f64::max)
}

fn patch_distortion(p: &Patch) -> f64 {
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

/// Relax (or return) the level's mesh and remap the solution onto it; the
/// state at time level n (`_0` arrays) is replaced. On failure the level's
/// state is the one before (its ghosts are to be refilled), so no copy of
/// it is needed.
pub fn remap_level(
    level: &mut Level,
    materials: &[Material],
    params: &AleParams,
    rz: bool,
    parity: bool,
) -> Result<RemapOutcome, RemapFailure> {
    remap_onto(level, materials, params, rz, parity, |level| {
        targets(level, params)
    })
}

/// The remap of a level onto the mesh `targets` puts into `x_1`, `y_1`
/// (returning whether every node got there within the displacement limit):
/// passes of transport volumes and split sweeps until the targets are
/// reached (Eulerian) or once (relaxation), then [`finish`]. On failure the
/// level is put back as it was (the ghosts excepted, which the caller
/// refills): the first sweep writes into the other time level and keeps the
/// state before the remap there (see `sweep::swap_levels`), so a remap
/// copies nothing up front.
fn remap_onto(
    level: &mut Level,
    materials: &[Material],
    params: &AleParams,
    rz: bool,
    parity: bool,
    targets: impl FnMut(&mut Level) -> bool,
) -> Result<RemapOutcome, RemapFailure> {
    let mut kept = Kept {
        swapped: false,
        positions: Positions::Current,
        finished: false,
    };
    let result = remap_passes(level, materials, params, rz, parity, targets, &mut kept);
    if result.is_err() {
        level.patches.par_iter_mut().for_each(|p| kept.undo(p));
    }
    result
}

/// Where a remap in progress keeps what it replaces.
#[derive(Clone, Copy, Debug)]
struct Kept {
    /// The state before the remap is in the other time level.
    swapped: bool,
    /// Where the node positions before the remap are.
    positions: Positions,
    /// Whether [`finish`] ran (it recomputes the nodal masses).
    finished: bool,
}

/// Where a remap in progress keeps the node positions before it.
#[derive(Clone, Copy, Debug)]
enum Positions {
    /// In `x_0`, `y_0` (no pass completed yet).
    Current,
    /// In `x_1`, `y_1` (after the first pass).
    Other,
    /// In `PatchAle::x_start`, `y_start` (from the second pass).
    Saved,
}

impl Kept {
    /// Put a patch back to its state before the remap.
    fn undo(self, p: &mut Patch) {
        if self.swapped {
            super::sweep::swap_levels(p);
        }
        match self.positions {
            Positions::Current => {}
            Positions::Other => {
                std::mem::swap(&mut p.node.x_0, &mut p.node.x_1);
                std::mem::swap(&mut p.node.y_0, &mut p.node.y_1);
            }
            Positions::Saved => {
                p.node.x_0.clone_from(&p.ale.x_start);
                p.node.y_0.clone_from(&p.ale.y_start);
            }
        }
        if self.finished {
            p.update_nodal_mass();
        }
    }
}

/// The body of [`remap_onto`], noting in `kept` where the state it
/// replaces is.
fn remap_passes(
    level: &mut Level,
    materials: &[Material],
    params: &AleParams,
    rz: bool,
    parity: bool,
    mut targets: impl FnMut(&mut Level) -> bool,
    kept: &mut Kept,
) -> Result<RemapOutcome, RemapFailure> {
    let mut out = RemapOutcome::default();
    // After a Lagrange step the positions and velocities on the ghosts are
    // fresh (the step's own fill); the conserved fields are not all.
    level.fill_remap_ghosts();
    level.patches.par_iter_mut().for_each(|p| {
        p.ale.dissipated.iter_mut().for_each(|d| *d = 0.0);
    });
    for pass in 0..params.max_passes.max(1) {
        if pass == 1 {
            // The next targets go into x_1, where the positions before the
            // remap are.
            level.patches.par_iter_mut().for_each(|p| {
                p.ale.x_start.clone_from(&p.node.x_1);
                p.ale.y_start.clone_from(&p.node.y_1);
            });
            kept.positions = Positions::Saved;
        }
        let reached = targets(level);
        out.reached = reached;
        fluxes(level, rz);
        let order = if parity ^ (pass % 2 == 1) {
            [1, 0]
        } else {
            [0, 1]
        };
        for d in order {
            let first = !kept.swapped;
            level.patches.par_iter_mut().for_each(|p| {
                p.step.fault = super::sweep::sweep(p, d, first);
            });
            kept.swapped = true;
            first_failure(level)?;
            level.fill_remap_ghosts();
        }
        // The nodes are at their new positions (x_1 is scratch again).
        level.patches.par_iter_mut().for_each(|p| {
            std::mem::swap(&mut p.node.x_0, &mut p.node.x_1);
            std::mem::swap(&mut p.node.y_0, &mut p.node.y_1);
        });
        if pass == 0 {
            kept.positions = Positions::Other;
        }
        out.cell_updates += level.num_cells() as u64;
        if reached || params.mode == Mode::Relax {
            break;
        }
        level.fill_ghosts();
    }
    kept.finished = true;
    level.patches.par_iter_mut().for_each(|p| {
        p.step.fault = finish(p, materials, params, rz);
    });
    first_failure(level)?;
    // Per patch in parallel, then over the patches in order (the same sum
    // on any number of threads).
    level.patches.par_iter_mut().for_each(|p| {
        let ext = p.ext;
        let mut s = 0.0;
        for j in 0..=ext.ny as isize {
            for i in 0..=ext.nx as isize {
                let n = ext.node(i, j);
                if p.owned.get(n).copied().unwrap_or(true) {
                    s += p.ale.dissipated[n];
                }
            }
        }
        p.ale.dissipated_owned = s;
    });
    out.kinetic_dissipated = level.patches.iter().map(|p| p.ale.dissipated_owned).sum();
    level.fill_ghosts();
    Ok(out)
}

/// The intermediate step of coarsening (paper §4.2): the fine level's
/// solution is remapped (eq. 13–15, as in [`remap_level`]: mass, internal
/// energy, momentum on the dual mesh with the kinetic energy it dissipates
/// returned, stress, εp and damage by volume, then the return to the yield
/// surface and failure from damage) from its Lagrange mesh onto the fine
/// mesh interpolated bilinearly from the coarse cells, whose corners are the
/// fine nodes at multiples of `r`. The iso-lines of a bilinear map are
/// straight, so the interpolated fine cells tile each coarse quad exactly:
/// the fine volumes of a coarse cell add up to its volume and eq. 21 is
/// then constant preserving and conservative, and a later regrid that
/// uncovers a coarse cell finds in it exactly the fine solution's content.
/// The fine level goes on from the remapped state.
///
/// Nodes that stay: the coarse–fine interface (on the interpolated mesh
/// already), free surfaces, driven faces and material interfaces (their
/// coarse cells keep the surface sliver as a volume defect), and nodes of
/// the region a finer level covers (`finer`: its boxes coarsened to this
/// level), whose positions that level prescribes. Wall nodes slide along
/// the wall. Nothing crosses the level's edge, so the level's mass,
/// momentum and energy are unchanged.
///
/// Up to four passes when the displacement limit (half the shortest edge)
/// bites. Returns `None` when no node moves. On a fault the level's state
/// is the one before (as [`remap_level`]).
pub fn remap_for_coarsening(
    fine: &mut Level,
    finer: &[IBox<2>],
    r: i64,
    materials: &[Material],
    rz: bool,
    parity: bool,
) -> Result<Option<RemapOutcome>, RemapFailure> {
    let (domain, faces) = (fine.domain, fine.faces);
    let moves = fine
        .patches
        .par_iter_mut()
        .map(|p| {
            if p.ale.mobility.len() != p.ext.node_len() {
                prepare_patch(p, &domain, &faces, false);
            }
            interpolated_targets(p, r, finer)
        })
        .reduce(|| false, |a, b| a || b);
    if !moves {
        return Ok(None);
    }
    let params = AleParams {
        mode: Mode::Eulerian,
        every: None,
        distortion: None,
        iterations: 0,
        return_kinetic: true,
        limit: 0.5,
        max_passes: 4,
    };
    let slots = [Slot::NodeX1, Slot::NodeY1];
    let out = remap_onto(fine, materials, &params, rz, parity, |level| {
        let reached = level
            .patches
            .par_iter_mut()
            .map(|p| {
                p.node.x_1.clone_from(&p.node.x_0);
                p.node.y_1.clone_from(&p.node.y_0);
                let ext = p.ext;
                for j in 0..=ext.ny as isize {
                    for i in 0..=ext.nx as isize {
                        let n = ext.node(i, j);
                        p.node.x_1[n] = p.ale.tx[n];
                        p.node.y_1[n] = p.ale.ty[n];
                    }
                }
                limit_motion(p, params.limit)
            })
            .reduce(|| true, |a, b| a && b);
        level.exchange(&slots);
        reached
    });
    out.map(Some)
}

/// Mark in `ale.pinned` the nodes of a patch that the levels around it
/// place: its coarse–fine interface nodes, and the nodes of the region a
/// finer level covers (`finer`: its boxes coarsened to this level), edge
/// included (storage reused from call to call).
fn pin_nodes(p: &mut Patch, finer: &[IBox<2>]) {
    let ext = p.ext;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let (lo, grown) = (p.cells.lo, p.cells.grow(1));
    let pinned = &mut p.ale.pinned;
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

/// ALE relaxation on an AMR hierarchy (paper §4.3), once every level has
/// reached the base level's time: each level relaxes (Winslow) and remaps
/// its own mesh as [`remap_level`] does, keeping its coarse–fine interface
/// nodes and the nodes of the region the next finer level covers in place,
/// so no material crosses from one level to another and every level
/// conserves on its own; then, finest first, each coarser level takes the
/// remapped solution beneath it again (eq. 21) and the fine interface nodes
/// its velocities. Relaxation only: an Eulerian return would move the
/// interface nodes, whose fluxes would then need refluxing between levels.
/// `r` is the refinement ratio. On failure (level, fault); the failed level
/// is as before, the coarser ones are remapped already: the caller
/// restores its copy.
pub fn remap_hierarchy(
    levels: &mut [Level],
    r: i64,
    materials: &[Material],
    params: &AleParams,
    rz: bool,
    parity: bool,
) -> Result<RemapOutcome, (usize, RemapFailure)> {
    debug_assert!(params.mode == Mode::Relax);
    let mut out = RemapOutcome {
        reached: true,
        ..Default::default()
    };
    for l in 0..levels.len() {
        let (lower, upper) = levels.split_at_mut(l + 1);
        let level = &mut lower[l];
        let finer: Vec<IBox<2>> = upper
            .first()
            .map(|f| f.boxes().iter().map(|b| b.coarsen(r)).collect())
            .unwrap_or_default();
        let (domain, faces) = (level.domain, level.faces);
        level.patches.par_iter_mut().for_each(|p| {
            if p.ale.mobility.len() != p.ext.node_len() {
                prepare_patch(p, &domain, &faces, false);
            }
            pin_nodes(p, &finer);
        });
        let o = remap_level(level, materials, params, rz, parity).map_err(|e| (l, e))?;
        out.kinetic_dissipated += o.kinetic_dissipated;
        out.cell_updates += o.cell_updates;
        out.reached &= o.reached;
    }
    for l in (0..levels.len().saturating_sub(1)).rev() {
        let (c, f) = levels.split_at_mut(l + 1);
        crate::amr::interlevel::coarsen_level(&f[0], r, materials, rz, &mut c[l]);
        c[l].fill_ghosts();
        crate::amr::interlevel::interface_velocities(&c[l], &mut f[0]);
    }
    Ok(out)
}

/// The fine mesh interpolated from the coarse cells into `ale.tx`, `ale.ty`
/// (every node of the patch; those that must stay keep their position).
/// The patch is a union of whole coarse cells, so the corners of every
/// node's coarse cell are nodes of the patch. Returns whether a node moves.
fn interpolated_targets(p: &mut Patch, r: i64, finer: &[IBox<2>]) -> bool {
    let ext = p.ext;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let ri = r as isize;
    pin_nodes(p, finer);
    let fixed = &p.ale.pinned;
    let (x, y) = (&p.node.x_0, &p.node.y_0);
    let (tx, ty) = (&mut p.ale.tx, &mut p.ale.ty);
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
            let mob = p.ale.mobility[n];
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

fn first_failure(level: &Level) -> Result<(), RemapFailure> {
    for (k, p) in level.patches.iter().enumerate() {
        if let Some(fault) = p.step.fault {
            return Err(RemapFailure { patch: k, fault });
        }
    }
    Ok(())
}

/// Target positions into `x_1`, `y_1` on every node (ghosts by exchange).
/// Returns whether every node reached its target within the limit.
fn targets(level: &mut Level, params: &AleParams) -> bool {
    let slots = [Slot::NodeX1, Slot::NodeY1];
    if params.mode == Mode::Eulerian {
        let reached = level
            .patches
            .par_iter_mut()
            .map(|p| eulerian_targets(p, params.limit))
            .reduce(|| true, |a, b| a && b);
        level.exchange(&slots);
        return reached;
    }
    level.patches.par_iter_mut().for_each(|p| {
        p.node.x_1.clone_from(&p.node.x_0);
        p.node.y_1.clone_from(&p.node.y_0);
    });
    level.exchange(&slots);
    for _ in 0..params.iterations.max(1) {
        level.patches.par_iter_mut().for_each(winslow);
        level.exchange(&slots);
    }
    let reached = level
        .patches
        .par_iter_mut()
        .map(|p| limit_motion(p, params.limit))
        .reduce(|| true, |a, b| a && b);
    level.exchange(&slots);
    reached
}

/// The Eulerian targets of a patch's nodes into `x_1`, `y_1`, limited as
/// [`limit_motion`] limits them, in one pass: each coordinate the node
/// returns (`PatchAle::take`) goes back to the initial mesh, the others
/// stay; ghost nodes stay (the exchange then fills the same-level ones).
/// Returns whether all were in reach.
#[inline(never)]
fn eulerian_targets(p: &mut Patch, limit: f64) -> bool {
    let ext = p.ext;
    let ny = ext.ny as isize;
    let (s, len) = (ext.node_stride(), ext.nx + 1);
    let nf = &mut p.node;
    let a = &p.ale;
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
fn winslow(p: &mut Patch) {
    let ext = p.ext;
    let s = ext.node_stride();
    let (x, y) = (&p.node.x_1, &p.node.y_1);
    let (tx, ty) = (&mut p.ale.tx, &mut p.ale.ty);
    for j in 0..=ext.ny as isize {
        for i in 0..=ext.nx as isize {
            let c = ext.node(i, j);
            tx[c] = x[c];
            ty[c] = y[c];
            if p.ale.pinned.get(c).copied().unwrap_or(false) {
                continue;
            }
            match p.ale.mobility[c] {
                Mobility::Lagrangian => {}
                Mobility::KeepX => ty[c] = 0.5 * (y[c - s] + y[c + s]),
                Mobility::KeepY => tx[c] = 0.5 * (x[c - 1] + x[c + 1]),
                Mobility::SurfaceI | Mobility::SurfaceJ => {
                    let o = if p.ale.mobility[c] == Mobility::SurfaceI {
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
fn limit_motion(p: &mut Patch, limit: f64) -> bool {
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

/// Transport volumes through the low i- and j-face of every cell (eq. 13),
/// zero next to a cell that is not real.
fn fluxes(level: &mut Level, rz: bool) {
    level.patches.par_iter_mut().for_each(|p| {
        if rz {
            patch_fluxes::<true>(p)
        } else {
            patch_fluxes::<false>(p)
        }
    });
}

/// [`fluxes`] on one patch, the geometry chosen at compile time. A row runs
/// in chunks whose inputs are sliced to the chunk and whose results go
/// through a local buffer, so the loop compiles to vector code (with the
/// twelve node rows and two outputs as slices, the run-time overlap checks
/// alone exceed what the compiler will emit).
#[inline(never)]
fn patch_fluxes<const RZ: bool>(p: &mut Patch) {
    const CHUNK: usize = 64;
    let ext = p.ext;
    let g = ext.ng as isize;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let (cs, ns) = (ext.cell_stride(), ext.node_stride());
    let nf = &p.node;
    let [fi, fj] = &mut p.ale.vol;
    let real = &p.ale.fluxed;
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

/// After the sweeps: volumes from the new mesh, the velocity constraints,
/// the kinetic energy returned, the stress returned to the yield surface,
/// and the derived fields from the equation of state.
#[inline(never)]
fn finish(p: &mut Patch, materials: &[Material], params: &AleParams, rz: bool) -> Option<Fault> {
    let ext = p.ext;
    // Node masses from the remapped cell masses (the active cells: on a
    // fine level, not the coarse cells beyond its interface).
    p.update_nodal_mass();
    let nodes = &mut p.node;
    let cell = &mut p.cell;
    // Velocity constraints (walls, axis) hold after the remap; what
    // projecting them out removes counts as dissipated.
    for c in &p.constraints {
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
        p.ale.dissipated[n] += 0.5 * m * (u * u + v * v - u1 * u1 - v1 * v1);
        nodes.u_0[n] = u1;
        nodes.v_0[n] = v1;
    }
    // Each node's share of its dissipated kinetic energy for each of its
    // four cells (none for a node without mass).
    let share = &mut p.ale.share;
    if params.return_kinetic {
        for ((s, d), m) in share.iter_mut().zip(&p.ale.dissipated).zip(&nodes.mass) {
            *s = if *m > 0.0 { d / (4.0 * m) } else { 0.0 };
        }
    }
    let mut fault = None;
    for run in &p.runs {
        let m = &materials[run.material as usize];
        // The run with the model's equation of state monomorphised.
        macro_rules! with {
            ($eos:expr) => {
                finish_run(ext, *run, $eos, m, &p.ale.share, params, rz, nodes, cell)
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
    params: &AleParams,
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
            if params.return_kinetic {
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
    params: &AleParams,
    rz: bool,
    nodes: &crate::mesh::patch::NodeFields,
    cell: &mut crate::mesh::patch::CellFields,
) -> Option<Fault> {
    let j = run.j;
    let g4 = 4.0 * m.strength.shear_modulus();
    if cell.strength.is_none() && g4 == 0.0 {
        return if rz {
            finish_fluid_run::<E, true>(ext, run, eos, share, params, nodes, cell)
        } else {
            finish_fluid_run::<E, false>(ext, run, eos, share, params, nodes, cell)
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
        if params.return_kinetic {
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
        cell.set_pressure_with_failure(c, m.failure.as_ref(), st.pressure);
        cell.sound_speed_0[c] = cs;
    }
    fault
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Simulation, SolverError};

    /// An elastic-plastic block in uniform motion with a uniform deviator, on
    /// 3 x 2 patches, free faces all round.
    const BLOCK: &str = r#"
[scene]
title = "constant state"
geometry = "planar"
[time]
t_end = 1.0
[[material]]
name = "metal"
rho0 = 2.7
eos = { kind = "linear", k = 0.76 }
strength = { kind = "power_law", g = 0.25, a = 0.005, b = 0.01, c = 0.1 }
[mesh]
kind = "box"
lo = [0.0, 0.0]
hi = [1.2, 0.8]
cells = [24, 16]
max_patch = 8
[[region]]
material = "metal"
velocity = [0.03, -0.02]
energy = 0.001
[ale]
enabled = true
mode = "relax"
iterations = 3
"#;

    /// Displace the interior nodes by a smooth function of their global index
    /// (the same on every patch that holds a node), then make the cells'
    /// volumes, masses and the nodal masses consistent with the new mesh.
    fn distort(sim: &mut Simulation, amp: f64) {
        distort_level(sim, 0, amp);
    }

    /// [`distort`] on level `l` (h: its cell size); on a fine level the
    /// coarse–fine interface nodes and the nodes coinciding with coarse
    /// ones stay.
    fn distort_level(sim: &mut Simulation, l: usize, amp: f64) {
        let level = &mut sim.hierarchy.levels[l];
        let (nx, ny) = (level.domain.cells.len(0), level.domain.cells.len(1));
        let h = 0.05 / 3f64.powi(l as i32);
        for p in &mut level.patches {
            let ext = p.ext;
            for j in 0..=ext.ny as isize {
                for i in 0..=ext.nx as isize {
                    let g = p.global(i, j);
                    if g[0] <= 0 || g[1] <= 0 || g[0] >= nx || g[1] >= ny {
                        continue;
                    }
                    if l > 0
                        && (p.interface.contains(&ext.node(i, j))
                            || (g[0] % 3 == 0 && g[1] % 3 == 0))
                    {
                        continue;
                    }
                    let (a, b) = (g[0] as f64, g[1] as f64);
                    let n = ext.node(i, j);
                    p.node.x_0[n] += amp * h * (1.7 * a + 2.3 * b).sin();
                    p.node.y_0[n] += amp * h * (0.9 * a - 1.3 * b).cos();
                }
            }
        }
        level.fill_ghosts();
        for p in &mut level.patches {
            let ext = p.ext;
            for j in 0..ext.ny as isize {
                for i in 0..ext.nx as isize {
                    let c = ext.cell(i, j);
                    let q = ext.cell_nodes(i, j);
                    let v = crate::remap::swept::measure(
                        &q.map(|n| [p.node.x_0[n], p.node.y_0[n]]),
                        false,
                    );
                    assert!(v > 0.0);
                    p.cell.volume_0[c] = v;
                    p.cell.mass[c] = p.cell.density_0[c] * v;
                    if let Some(s) = p.cell.strength.as_mut() {
                        s.stress_xx_0[c] = 1.0e-3;
                        s.stress_yy_0[c] = -4.0e-4;
                        s.stress_xy_0[c] = 7.0e-4;
                        s.eps_p_0[c] = 0.05;
                    }
                }
            }
        }
        level.fill_ghosts();
        level.patches.iter_mut().for_each(Patch::update_nodal_mass);
        level.fill_ghosts();
    }

    /// Every leaf cell holds the block's density, energy and εp.
    fn assert_leaf_cells_constant(sim: &Simulation) {
        for c in sim.cell_records() {
            let at = (c.level, c.i, c.j);
            assert!((c.rho - 2.7).abs() < 1e-12, "rho {} at {at:?}", c.rho);
            assert!((c.e - 0.001).abs() < 1e-15, "e {} at {at:?}", c.e);
            assert!(
                (c.eps_p - 0.05).abs() < 1e-14,
                "eps_p {} at {at:?}",
                c.eps_p
            );
        }
    }

    fn totals(sim: &Simulation) -> (f64, f64, [f64; 2]) {
        let e = sim.energies().total();
        let (_, m) = sim.masses();
        let mut mom = [0.0; 2];
        for p in &sim.hierarchy.levels[0].patches {
            let ext = p.ext;
            for j in 0..=ext.ny as isize {
                for i in 0..=ext.nx as isize {
                    let n = ext.node(i, j);
                    if p.owned[n] {
                        mom[0] += p.node.mass[n] * p.node.u_0[n];
                        mom[1] += p.node.mass[n] * p.node.v_0[n];
                    }
                }
            }
        }
        (m, e, mom)
    }

    #[test]
    fn relaxation_on_a_hierarchy_keeps_a_constant_state_and_the_totals() {
        let mut sim = Simulation::from_text(
            BLOCK,
            &[
                "amr.max_levels=2".into(),
                "amr.static=[{level=1, box={lo=[0.3, 0.2], hi=[0.9, 0.6]}}]".into(),
            ],
        )
        .expect("scene");
        assert_eq!(sim.hierarchy.levels.len(), 2);
        assert_eq!(sim.hierarchy.levels[1].ng, ALE_GHOSTS);
        // The same deviator and εp on both levels (the fine ghosts beyond
        // the interface from the coarse level), then a distorted fine mesh.
        distort_level(&mut sim, 0, 0.0);
        let (c, f) = sim.hierarchy.levels.split_at_mut(1);
        for p in &mut f[0].patches {
            crate::amr::interlevel::fill_ghosts_from_coarse(&c[0], 1.0, p);
        }
        distort_level(&mut sim, 1, 0.3);
        let d0 = level_distortion(&sim.hierarchy.levels[1]);
        let (m0, e0, _) = totals(&sim);
        for _ in 0..6 {
            sim.remap_now().expect("remap");
        }
        let d1 = level_distortion(&sim.hierarchy.levels[1]);
        assert!(d1 < 0.5 * d0, "the fine mesh must straighten: {d0} -> {d1}");
        let (m1, e1, _) = totals(&sim);
        assert!(((m1 - m0) / m0).abs() < 1e-13, "mass {m0} -> {m1}");
        assert!(((e1 - e0) / e0).abs() < 1e-13, "energy {e0} -> {e1}");
        assert_leaf_cells_constant(&sim);
        for level in &sim.hierarchy.levels {
            for p in &level.patches {
                for j in 0..=p.ext.ny as isize {
                    for i in 0..=p.ext.nx as isize {
                        let n = p.ext.node(i, j);
                        assert!(
                            (p.node.u_0[n] - 0.03).abs() < 1e-15
                                && (p.node.v_0[n] + 0.02).abs() < 1e-15,
                            "level {} node {:?}: {} {}",
                            level.index,
                            p.global(i, j),
                            p.node.u_0[n],
                            p.node.v_0[n]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_constant_state_stays_constant_under_relaxation_and_totals_are_kept() {
        let mut sim = Simulation::from_text(BLOCK, &[]).expect("scene");
        assert_eq!(sim.hierarchy.levels[0].patches.len(), 6);
        assert_eq!(sim.hierarchy.levels[0].ng, ALE_GHOSTS);
        distort(&mut sim, 0.3);
        let d0 = level_distortion(&sim.hierarchy.levels[0]);
        let (m0, e0, p0) = totals(&sim);
        for _ in 0..6 {
            sim.remap_now().expect("remap");
        }
        let d1 = level_distortion(&sim.hierarchy.levels[0]);
        assert!(
            d1 < 0.5 * d0,
            "relaxation must straighten the mesh: {d0} -> {d1}"
        );
        let (m1, e1, p1) = totals(&sim);
        assert!(((m1 - m0) / m0).abs() < 1e-13, "mass {m0} -> {m1}");
        assert!(((e1 - e0) / e0).abs() < 1e-13, "energy {e0} -> {e1}");
        for k in 0..2 {
            assert!(
                (p1[k] - p0[k]).abs() < 1e-13 * m0,
                "momentum {p0:?} -> {p1:?}"
            );
        }
        assert_leaf_cells_constant(&sim);
        for p in &sim.hierarchy.levels[0].patches {
            let s = p.cell.strength.as_ref().expect("strength");
            let ext = p.ext;
            for j in 0..ext.ny as isize {
                for i in 0..ext.nx as isize {
                    let c = ext.cell(i, j);
                    assert!((s.stress_xx_0[c] - 1.0e-3).abs() < 1e-16);
                    assert!((s.stress_yy_0[c] + 4.0e-4).abs() < 1e-16);
                    assert!((s.stress_xy_0[c] - 7.0e-4).abs() < 1e-16);
                }
            }
        }
        for n in sim.node_records() {
            assert!(
                (n.u - 0.03).abs() < 1e-15 && (n.v + 0.02).abs() < 1e-15,
                "{n:?}"
            );
        }
        let a = sim.ale().expect("ale");
        assert_eq!(a.remaps, 6);
        assert!(
            a.kinetic_dissipated.abs() < 1e-18,
            "{}",
            a.kinetic_dissipated
        );
    }

    #[test]
    fn relaxation_recovers_the_uniform_mesh_across_patches() {
        // 10 x 8 cells of 0.05 on 3 x 2 patches: interior nodes perturbed,
        // then relaxed to convergence in one remap with no displacement
        // limit: the Winslow solution with this boundary is the uniform mesh.
        let set = ["mesh.cells=[10,8]", "mesh.hi=[0.5,0.4]", "mesh.max_patch=4"].map(String::from);
        let mut sim = Simulation::from_text(BLOCK, &set).expect("scene");
        assert_eq!(sim.hierarchy.levels[0].patches.len(), 6);
        distort(&mut sim, 0.3);
        let d0 = level_distortion(&sim.hierarchy.levels[0]);
        if let Some(a) = sim.ale.as_mut() {
            a.params.iterations = 400;
            a.params.limit = f64::INFINITY;
        }
        sim.remap_now().expect("remap");
        for n in sim.node_records() {
            let (x, y) = (n.i as f64 * 0.05, n.j as f64 * 0.05);
            assert!((n.x - x).abs() < 1e-6 && (n.y - y).abs() < 1e-6, "{n:?}");
        }
        let d1 = level_distortion(&sim.hierarchy.levels[0]);
        assert!(d0 > 0.1 && d1 < 1e-6, "{d0} -> {d1}");
    }

    #[test]
    fn no_node_moves_more_than_the_limit() {
        let mut sim = Simulation::from_text(BLOCK, &[]).expect("scene");
        distort(&mut sim, 0.45);
        if let Some(a) = sim.ale.as_mut() {
            a.params.iterations = 50;
        }
        let limit = sim.ale.as_ref().map_or(0.0, |a| a.params.limit);
        let before: Vec<(Vec<f64>, Vec<f64>)> = sim.hierarchy.levels[0]
            .patches
            .iter()
            .map(|p| (p.node.x_0.clone(), p.node.y_0.clone()))
            .collect();
        sim.remap_now().expect("remap");
        let mut limited = 0;
        for (p, (x0, y0)) in sim.hierarchy.levels[0].patches.iter().zip(&before) {
            let ext = p.ext;
            let s = ext.node_stride();
            for j in 0..=ext.ny as isize {
                for i in 0..=ext.nx as isize {
                    let c = ext.node(i, j);
                    let h = [c + 1, c - 1, c + s, c - s]
                        .iter()
                        .map(|&o| (x0[o] - x0[c]).hypot(y0[o] - y0[c]))
                        .fold(f64::INFINITY, f64::min);
                    let d = (p.node.x_0[c] - x0[c]).hypot(p.node.y_0[c] - y0[c]);
                    assert!(d <= limit * h * (1.0 + 1e-12), "{d} > {limit} x {h}");
                    limited += usize::from(d > 0.99 * limit * h);
                }
            }
        }
        assert!(limited > 0, "the limit must have bitten somewhere");
    }

    /// Set `field` of interior cell (i, j) of patch 0 to `x` and refresh the
    /// ghosts, so that the state is one a remap can start from.
    fn poison(sim: &mut Simulation, field: &str, i: isize, j: isize, x: f64) {
        let level = &mut sim.hierarchy.levels[0];
        let p = &mut level.patches[0];
        let c = p.ext.cell(i, j);
        match field {
            "mass" => p.cell.mass[c] = x,
            "energy" => p.cell.energy_0[c] = x,
            _ => unreachable!("{field}"),
        }
        level.fill_ghosts();
    }

    #[test]
    fn a_failed_remap_leaves_the_state_as_it_was() {
        // A fault in the first sweep (a cell of infinite mass), in the
        // finish after one pass (infinite energy: no pressure), and in the
        // finish after several Eulerian passes of a limited displacement;
        // on an elastic-plastic block (every strength field in play) and
        // on the same block as a gas (an ideal gas's pressure depends on
        // the energy).
        let metal = BLOCK.replace(
            "eos = { kind = \"linear\", k = 0.76 }",
            "eos = { kind = \"ideal_gas\", gamma = 1.4 }",
        );
        let gas = metal.replace(
            "strength = { kind = \"power_law\", g = 0.25, a = 0.005, b = 0.01, c = 0.1 }\n",
            "",
        );
        assert!(gas.len() < metal.len() && metal != BLOCK);
        for (mode, field, fluid) in [
            ("relax", "mass", false),
            ("relax", "energy", false),
            ("eulerian", "energy", false),
            ("eulerian", "energy", true),
            ("eulerian", "mass", true),
        ] {
            let set = [format!("ale.mode='{mode}'")];
            let text = if fluid { &gas } else { &metal };
            let mut sim = Simulation::from_text(text, &set).expect("scene");
            distort(&mut sim, 0.45);
            if let Some(a) = sim.ale.as_mut() {
                a.params.limit = 0.05;
                a.params.max_passes = 3;
            }
            poison(&mut sim, field, 3, 2, f64::INFINITY);
            let before = sim.run_state();
            let Err(e) = sim.remap_now() else {
                panic!("{mode} {field} (gas: {fluid}): the remap must fail");
            };
            // The error names the poisoned field and its patch, at or next to
            // the poisoned cell (what it spilled into moves at most one cell
            // per sweep and pass).
            let SolverError::Remap(inner) = &e else {
                panic!("{mode} {field}: not a remap error: {e}");
            };
            let SolverError::NonFinite {
                loc, field: bad, ..
            } = inner.as_ref()
            else {
                panic!("{mode} {field}: not a non-finite field: {e}");
            };
            let g = sim.hierarchy.levels[0].patches[0].global(3, 2);
            let far = (0..2).map(|d| (loc.cell[d] - g[d]).abs()).max();
            assert!(
                *bad == field && loc.level == 0 && loc.patch == 0 && far <= Some(3),
                "{mode} {field}: the error names the place: {e}"
            );
            assert!(
                sim.run_state() == before,
                "{mode} {field} (gas: {fluid}): the state after a failed remap is the one before"
            );
            assert_eq!(sim.ale().map(|a| a.remaps), Some(0));
        }
    }

    #[test]
    fn switched_off_the_mesh_stays_lagrangian_until_switched_on() {
        let mut sim = Simulation::from_text(BLOCK, &["time.t_end=1e3".into()]).expect("scene");
        for _ in 0..3 {
            sim.step().expect("step");
        }
        assert_eq!(sim.ale().map(|a| a.remaps), Some(3));
        sim.set_advection(false).expect("switch");
        assert_eq!(sim.advection(), Some(false));
        for _ in 0..4 {
            sim.step().expect("step");
        }
        assert_eq!(sim.ale().map(|a| a.remaps), Some(3), "no remap while off");
        sim.set_advection(true).expect("switch");
        sim.step().expect("step");
        assert_eq!(sim.ale().map(|a| a.remaps), Some(4));
        let mut plain = Simulation::from_text(BLOCK, &["ale.enabled=false".into()]).expect("scene");
        assert_eq!(plain.advection(), None);
        let e = plain.set_advection(true).expect_err("no ALE");
        assert!(e.to_string().contains("no ALE"), "{e}");
    }

    #[test]
    fn a_stress_outside_the_yield_surface_after_a_remap_is_scaled_back() {
        let mut sim = Simulation::from_text(BLOCK, &[]).expect("scene");
        distort(&mut sim, 0.2);
        for p in &mut sim.hierarchy.levels[0].patches {
            let s = p.cell.strength.as_mut().expect("strength");
            s.stress_xx_0.iter_mut().for_each(|v| *v = 0.05);
            s.stress_yy_0.iter_mut().for_each(|v| *v = -0.05);
        }
        sim.hierarchy.levels[0].fill_ghosts();
        sim.remap_now().expect("remap");
        let m = &sim.materials[0];
        for p in &sim.hierarchy.levels[0].patches {
            let s = p.cell.strength.as_ref().expect("strength");
            let ext = p.ext;
            for j in 0..ext.ny as isize {
                for i in 0..ext.nx as isize {
                    let c = ext.cell(i, j);
                    let (xx, yy, xy) = (s.stress_xx_0[c], s.stress_yy_0[c], s.stress_xy_0[c]);
                    let zz = -(xx + yy);
                    let j2x2 = xx * xx + yy * yy + zz * zz + 2.0 * xy * xy;
                    let y = m.strength.hardening(s.eps_p_0[c]);
                    assert!(
                        (j2x2 - 2.0 / 3.0 * y * y).abs() < 1e-12 * y * y,
                        "on the yield surface: {j2x2} vs {}",
                        2.0 / 3.0 * y * y
                    );
                    assert_eq!(s.hardening_0[c], y);
                }
            }
        }
    }

    /// One Eulerian remap of a smooth density on a row of cells whose nodes
    /// the Lagrange step had moved by 0.3 h sin(πx): L1 error of the
    /// remapped densities against the exact averages of f over the initial
    /// cells.
    fn row_error(n: usize) -> f64 {
        // f(x) = 2 + sin(2πx) + x/2 and its antiderivative.
        let tau = 2.0 * std::f64::consts::PI;
        let big_f = |x: f64| 2.0 * x - (tau * x).cos() / tau + 0.25 * x * x;
        let avg = |a: f64, c: f64| (big_f(c) - big_f(a)) / (c - a);
        let text = include_str!("../../../inputs/verify/sod.toml");
        let set = [
            format!("mesh.cells=[{n},1]"),
            "ale.enabled=true".into(),
            "ale.mode='eulerian'".into(),
        ];
        let mut sim = Simulation::from_text(text, &set).expect("scene");
        let h = 1.0 / n as f64;
        let level = &mut sim.hierarchy.levels[0];
        for p in &mut level.patches {
            let ext = p.ext;
            for j in 0..=ext.ny as isize {
                for i in 0..=ext.nx as isize {
                    let q = ext.node(i, j);
                    let x = p.node.x_0[q];
                    p.node.x_0[q] = x + 0.3 * h * (std::f64::consts::PI * x).sin();
                }
            }
        }
        level.fill_ghosts();
        for p in &mut level.patches {
            let ext = p.ext;
            for i in 0..ext.nx as isize {
                let c = ext.cell(i, 0);
                let q = ext.cell_nodes(i, 0);
                let pts = q.map(|k| [p.node.x_0[k], p.node.y_0[k]]);
                let v = crate::remap::swept::measure(&pts, false);
                let rho = avg(pts[0][0], pts[1][0]);
                p.cell.volume_0[c] = v;
                p.cell.density_0[c] = rho;
                p.cell.mass[c] = rho * v;
                p.cell.energy_0[c] = 1.0;
            }
        }
        level.fill_ghosts();
        sim.remap_now().expect("remap");
        sim.cell_records()
            .iter()
            .map(|c| {
                let a = c.i as f64 * h;
                (c.rho - avg(a, a + h)).abs() * h
            })
            .sum()
    }

    #[test]
    fn one_remap_of_a_smooth_field_is_second_order() {
        // With the displacement a fixed fraction of the cell, one remap's
        // error is O(h δ) = O(h²) for a first-order scheme and O(h² δ) =
        // O(h³) for a second-order one in smooth regions (the limiter clips
        // at the two extrema of the sine).
        let e: Vec<f64> = [50, 100, 200].iter().map(|&n| row_error(n)).collect();
        let p1 = (e[0] / e[1]).log2();
        let p2 = (e[1] / e[2]).log2();
        eprintln!("one-remap L1 errors {e:?}: orders {p1:.2}, {p2:.2}");
        assert!(
            p1 > 2.5 && p2 > 2.5,
            "second order: {e:?} orders {p1:.2} {p2:.2}"
        );
    }
}
