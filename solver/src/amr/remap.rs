//! ALE on a level and on a hierarchy (paper §3, eq. 12–15, and §4.2–4.3):
//! the passes of targets, transport volumes and split sweeps over the
//! patches of a level, with the ghost exchanges between them, the finish,
//! and the ordered sums of what the patches did; relaxation on a hierarchy;
//! and the intermediate remap of coarsening (paper §4.2). What one patch
//! computes is `kernels::quad::remap`.

use super::level::Level;
use crate::boxes::IBox;
use crate::comm;
use crate::comm::Wire;
use crate::distribution::ghost::Slot;
use crate::kernels::quad::lagrange::accelerate::update_nodal_mass;
use crate::kernels::quad::lagrange::cells::{CellFault, Fault};
use crate::kernels::quad::remap::ale::{
    eulerian_targets, finish, interpolated_targets, limit_motion, patch_distortion, patch_fluxes,
    pin_nodes, prepare_patch, winslow,
};
use crate::kernels::quad::remap::state::{FluxRegister, PatchAle, REGISTERED};
use crate::kernels::quad::remap::sweep::{swap_levels, sweep};
use crate::material::Material;
use crate::mesh::patch::Patch;
use rayon::prelude::*;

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

impl Mode {
    /// The mode as scenes and summaries spell it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Relax => "relax",
            Mode::Eulerian => "eulerian",
        }
    }
}

impl AleParams {
    /// The Eulerian return of a scene's `[ale]` (`mode = "eulerian"`):
    /// every `every` cycles, the dissipated kinetic energy returned or not,
    /// at most half an edge per pass, up to eight passes.
    pub const fn eulerian(every: u64, return_kinetic: bool) -> Self {
        Self {
            mode: Mode::Eulerian,
            every: Some(every),
            distortion: None,
            iterations: 0,
            return_kinetic,
            limit: 0.5,
            max_passes: 8,
        }
    }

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
/// fields, constraints and ghosts are in place (on the patches this rank
/// owns). Returns whether the level has open faces (Eulerian mode: free
/// faces let material in and out), on any rank.
pub fn prepare_level(level: &mut Level, mode: Mode) -> bool {
    let (domain, faces) = (level.domain, level.faces);
    let eulerian = mode == Mode::Eulerian;
    let open = level
        .owned_mut()
        .map(|(p, w)| prepare_patch(p, &w.bc.constraints, &mut w.ale, &domain, &faces, eulerian))
        .reduce(|| false, |a, b| a || b);
    comm::any(level.comm(), open)
}

/// The largest cell distortion of the level: 1 − the smallest sine of a
/// corner angle over its interior cells (0 for rectangles, ≥ 1 for a
/// degenerate or inverted corner).
pub fn level_distortion(level: &Level) -> f64 {
    let mine = (0..level.patches.len())
        .filter(|&k| level.owns(k))
        .map(|k| patch_distortion(&level.patches[k]))
        .fold(0.0, f64::max);
    // -(the least of the negated): the largest, on every rank.
    -level.comm().min(-mine)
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
        level
            .owned_mut()
            .for_each(|(p, w)| kept.undo(p, &mut w.ale));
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
    fn undo(self, p: &mut Patch, a: &mut PatchAle) {
        if self.swapped {
            swap_levels(p, a);
        }
        match self.positions {
            Positions::Current => {}
            Positions::Other => {
                std::mem::swap(&mut p.node.x_0, &mut p.node.x_1);
                std::mem::swap(&mut p.node.y_0, &mut p.node.y_1);
            }
            Positions::Saved => a.restore_start(p),
        }
        if self.finished {
            update_nodal_mass(p);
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
    targets: impl FnMut(&mut Level) -> bool,
    kept: &mut Kept,
) -> Result<RemapOutcome, RemapFailure> {
    let mut out = sweep_passes(level, params, rz, parity, targets, kept)?;
    out.kinetic_dissipated = finish_level(level, materials, params, rz, kept)?;
    Ok(out)
}

/// The passes of a level's remap: targets, transport volumes and the split
/// sweeps (eq. 13–14) until the targets are reached (Eulerian) or once
/// (relaxation), the nodes left at their new positions; [`finish_level`]
/// is still to come.
fn sweep_passes(
    level: &mut Level,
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
    level.owned_mut().for_each(|(_, w)| w.ale.begin());
    for pass in 0..params.max_passes.max(1) {
        if pass == 1 {
            // The next targets go into x_1, where the positions before the
            // remap are.
            level.owned_mut().for_each(|(p, w)| w.ale.save_start(p));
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
            level
                .owned_mut()
                .for_each(|(p, w)| w.ale.fault = sweep(p, &mut w.ale, d, first));
            kept.swapped = true;
            first_failure(level)?;
            level.fill_remap_ghosts();
        }
        // The nodes are at their new positions (x_1 is scratch again).
        level.owned_mut().for_each(|(p, _)| {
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
    Ok(out)
}

/// The end of a level's remap after its sweeps: nodal masses, constraints,
/// the equation of state, the return to the yield surface and the kinetic
/// energy the momentum remap dissipated ([`finish`] on every owned patch),
/// then the level's ghosts. Returns that kinetic energy, summed over the
/// patches in order.
fn finish_level(
    level: &mut Level,
    materials: &[Material],
    params: &AleParams,
    rz: bool,
    kept: &mut Kept,
) -> Result<f64, RemapFailure> {
    kept.finished = true;
    level.owned_mut().for_each(|(p, w)| {
        let c = &w.bc.constraints;
        w.ale.fault = finish(p, c, &mut w.ale, materials, params.return_kinetic, rz);
    });
    first_failure(level)?;
    // Per patch in parallel, then over the patches in order (the same sum
    // on any number of threads).
    level.owned_mut().for_each(|(p, w)| w.ale.sum_dissipated(p));
    let dissipated = if level.comm().size() == 1 {
        // One process: the same sum in patch order, without a list.
        level.work.iter().map(|w| w.ale.dissipated_owned()).sum()
    } else {
        let parts: Vec<(u64, [f64; 1])> = (0..level.work.len())
            .filter(|&k| level.owns(k))
            .map(|k| (k as u64, [level.work[k].ale.dissipated_owned()]))
            .collect();
        comm::ordered_sum(level.comm(), &parts)[0]
    };
    level.fill_ghosts();
    Ok(dissipated)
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
        .owned_mut()
        .map(|(p, w)| {
            if !w.ale.is_prepared(p.ext) {
                prepare_patch(p, &w.bc.constraints, &mut w.ale, &domain, &faces, false);
            }
            interpolated_targets(p, &mut w.ale, r, finer)
        })
        .reduce(|| false, |a, b| a || b);
    let moves = comm::any(fine.comm(), moves);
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
            .owned_mut()
            .map(|(p, w)| {
                w.ale.take_targets(p);
                limit_motion(p, params.limit)
            })
            .reduce(|| true, |a, b| a && b);
        level.exchange(&slots);
        comm::all(level.comm(), reached)
    });
    out.map(Some)
}

/// ALE relaxation on an AMR hierarchy (paper §4.3), once every level has
/// reached the base level's time: each level relaxes (Winslow) and remaps
/// its own mesh as [`remap_level`] does, keeping its coarse–fine interface
/// nodes and the nodes of the region the next finer level covers in place,
/// so no material crosses from one level to another and every level
/// conserves on its own; then, finest first, each coarser level takes the
/// remapped solution beneath it again (eq. 21) and the fine interface nodes
/// its velocities. An Eulerian return goes to [`eulerian_hierarchy`].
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
    if params.mode == Mode::Eulerian {
        return eulerian_hierarchy(levels, r, materials, params, rz, parity);
    }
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
        level.owned_mut().for_each(|(p, w)| {
            if !w.ale.is_prepared(p.ext) {
                prepare_patch(p, &w.bc.constraints, &mut w.ale, &domain, &faces, false);
            }
            pin_nodes(p, &mut w.ale, &finer);
        });
        let o = remap_level(level, materials, params, rz, parity).map_err(|e| (l, e))?;
        out.kinetic_dissipated += o.kinetic_dissipated;
        out.cell_updates += o.cell_updates;
        out.reached &= o.reached;
    }
    synchronise_remapped(levels, r, materials, rz);
    Ok(out)
}

/// After every level of a hierarchy remapped its own mesh: finest first,
/// each coarser level takes the solution beneath it (eq. 21), the fine
/// interface nodes the coarse velocities, and the other patches' ghost
/// copies of those nodes their new values (else the next Lagrange step
/// moves nodes two patches share apart).
fn synchronise_remapped(levels: &mut [Level], r: i64, materials: &[Material], rz: bool) {
    for l in (0..levels.len().saturating_sub(1)).rev() {
        let (c, f) = levels.split_at_mut(l + 1);
        super::interlevel::coarsen_level(&f[0], r, materials, rz, &mut c[l]);
        c[l].fill_ghosts();
        super::interlevel::refresh(&c[l], &mut f[0]);
        super::interlevel::interface_velocities(&mut f[0]);
        f[0].fill_ghosts();
    }
}

/// The Eulerian return of an AMR hierarchy, once every level has reached
/// the base level's time: every level, its coarse–fine interface nodes
/// included, goes back to its initial mesh (the bilinear refinement of the
/// coarser one) with the passes of [`remap_level`], the fine levels drawing
/// what enters them across their interfaces from ghosts holding the coarse
/// state before the remap. The coarse level's own fluxes through the faces
/// of the region a finer level covers are then replaced by the fine level's
/// (Berger–Colella refluxing: the cells outside that region take the
/// difference, eq. 14's mass, energy and history by volume), finest first,
/// before each level's finish; then, finest first, each coarser level takes
/// the remapped solution beneath it (eq. 21) and the fine interface nodes
/// its velocities, as after a relaxation. Mass and internal energy are
/// conserved across the levels to round-off; momentum and kinetic energy
/// at the interface nodes only to the truncation error of the coarse
/// level's remap there. On failure (level, fault), the levels partly
/// remapped: the caller restores its copy.
fn eulerian_hierarchy(
    levels: &mut [Level],
    r: i64,
    materials: &[Material],
    params: &AleParams,
    rz: bool,
    parity: bool,
) -> Result<RemapOutcome, (usize, RemapFailure)> {
    let n = levels.len();
    let mut out = RemapOutcome {
        reached: true,
        ..Default::default()
    };
    // One value per shared node: both sides of a face flux the same volume.
    for level in levels.iter_mut() {
        level.sync_shared_nodes();
    }
    // What enters a fine level across its interface comes from the coarse
    // state before the remap: into its ghosts beyond the interface, with
    // the volumes and masses of the fine ghost cells.
    for l in 1..n {
        let (c, f) = levels.split_at_mut(l);
        super::interlevel::refresh(&c[l - 1], &mut f[0]);
        f[0].owned_mut().for_each(|(p, w)| {
            super::interlevel::fill_ghosts_from_coarse(1.0, &w.links, &w.halo, p);
            coarse_ghost_masses(p, &w.links, rz);
        });
    }
    // Patches a steering regrid made since the last step (the step
    // prepares the others before it moves them).
    prepare_eulerian_fine_levels(levels);
    for l in 0..n {
        let (lower, upper) = levels.split_at_mut(l + 1);
        set_registers(&mut lower[l], upper.first(), r);
    }
    let mut kept = vec![
        Kept {
            swapped: false,
            positions: Positions::Current,
            finished: false,
        };
        n
    ];
    for (l, (level, kept)) in levels.iter_mut().zip(&mut kept).enumerate() {
        let o = sweep_passes(level, params, rz, parity, |lv| targets(lv, params), kept)
            .map_err(|e| (l, e))?;
        out.cell_updates += o.cell_updates;
        out.reached &= o.reached;
    }
    for l in (0..n).rev() {
        if l + 1 < n {
            let (c, f) = levels.split_at_mut(l + 1);
            reflux_remap(&f[0], r, &mut c[l]).map_err(|e| (l, e))?;
        }
        let (lower, upper) = levels.split_at_mut(l + 1);
        keep_visible_dissipation(&mut lower[l], upper.first(), r);
        out.kinetic_dissipated += finish_level(&mut levels[l], materials, params, rz, &mut kept[l])
            .map_err(|e| (l, e))?;
    }
    for level in levels.iter_mut() {
        level.owned_mut().for_each(|(_, w)| w.ale.register.clear());
    }
    synchronise_remapped(levels, r, materials, rz);
    Ok(out)
}

/// Drop the kinetic energy the sweeps dissipated at nodes whose velocity
/// another level sets after the remap: a fine level's interface nodes (the
/// coarse level's node there counts) and the nodes all of whose cells the
/// next finer level covers, so that each node of the composite mesh counts
/// its dissipation once and returns it once.
fn keep_visible_dissipation(level: &mut Level, finer: Option<&Level>, r: i64) {
    let fine = level.index > 0;
    let covered: Vec<IBox<2>> = finer
        .map(|f| f.boxes().iter().map(|b| b.coarsen(r)).collect())
        .unwrap_or_default();
    let in_finer =
        |g: [i64; 2]| finer.is_some_and(|f| f.locate_cell([g[0] * r, g[1] * r]).is_some());
    level.owned_mut().for_each(|(p, w)| {
        let d = &mut w.ale.dissipated;
        if fine {
            for &n in &p.interface {
                d[n] = 0.0;
            }
        }
        let ext = p.ext;
        let lo = p.cells.lo;
        for b in &covered {
            let Some(o) = b.nodes().intersect(&p.cells.nodes()) else {
                continue;
            };
            for g in o.iter() {
                let hidden = [[-1, -1], [0, -1], [0, 0], [-1, 0]]
                    .iter()
                    .all(|c| in_finer([g[0] + c[0], g[1] + c[1]]));
                if hidden {
                    d[ext.node((g[0] - lo[0]) as isize, (g[1] - lo[1]) as isize)] = 0.0;
                }
            }
        }
    });
}

/// Prepare for an Eulerian return the patches of the finer levels that are
/// not yet (new patches of a regrid or a restart): their initial mesh is
/// the one they have now, which must be the bilinear refinement of the
/// coarser level's initial mesh (call between steps, after a remap).
pub fn prepare_eulerian_fine_levels(levels: &mut [Level]) {
    for level in levels.iter_mut().skip(1) {
        let (domain, faces) = (level.domain, level.faces);
        level.owned_mut().for_each(|(p, w)| {
            if w.ale.x_ref.len() != p.ext.node_len() {
                prepare_patch(p, &w.bc.constraints, &mut w.ale, &domain, &faces, true);
            }
        });
    }
}

/// The volumes (from the ghost nodes) and masses (density × volume) of the
/// ghost cells of a fine patch that the coarse level fills (`links`), after
/// their fields were filled: the donors' volumes and masses the sweeps'
/// upwind fractions read.
fn coarse_ghost_masses(p: &mut Patch, links: &super::links::CoarseLinks, rz: bool) {
    use crate::kernels::quad::lagrange::volume::{quad_area, quad_volume_rz};
    let ext = p.ext;
    for &(c, _) in &links.ghost_cells {
        let (i, j) = ext.cell_ij(c);
        let nodes = ext.cell_nodes(i, j);
        let x = nodes.map(|n| p.node.x_0[n]);
        let y = nodes.map(|n| p.node.y_0[n]);
        let v = if rz {
            quad_volume_rz(&x, &y)
        } else {
            quad_area(&x, &y)
        };
        p.cell.volume_0[c] = v;
        p.cell.mass[c] = p.cell.density_0[c] * v;
    }
}

/// The faces of a level's flux registers, on the patches this rank owns:
/// on the coarse side, the faces between a cell outside the next finer
/// level (`finer`) and one it covers, held by the patch of the outside
/// cell; on the fine side, the faces between a patch's cell and a ghost no
/// patch of the level holds (the coarse level fills it) inside the domain.
fn set_registers(level: &mut Level, finer: Option<&Level>, r: i64) {
    type CoarseFaces = Vec<(u8, usize, [i64; 2], bool)>;
    type FineFaces = Vec<(u8, usize, [i64; 2])>;
    let covered: Vec<IBox<2>> = finer
        .map(|f| f.boxes().iter().map(|b| b.coarsen(r)).collect())
        .unwrap_or_default();
    let fine_level = level.index > 0;
    let domain = level.domain;
    let in_finer =
        |g: [i64; 2]| finer.is_some_and(|f| f.locate_cell([g[0] * r, g[1] * r]).is_some());
    let faces: Vec<(usize, CoarseFaces, FineFaces)> = level
        .owned()
        .map(|(k, p)| {
            let ext = p.ext;
            let lo = p.cells.lo;
            let local = |g: [i64; 2]| ext.cell((g[0] - lo[0]) as isize, (g[1] - lo[1]) as isize);
            let mut coarse_faces = Vec::new();
            // Coarse side: the strips just outside each covered box.
            for b in &covered {
                for d in 0..2 {
                    let t = 1 - d;
                    for high_side in [false, true] {
                        // The outside cells' index along d, and the covered
                        // cells' next to them.
                        let (outside, inside) = if high_side {
                            (b.hi[d] + 1, b.hi[d])
                        } else {
                            (b.lo[d] - 1, b.lo[d])
                        };
                        for s in b.lo[t]..=b.hi[t] {
                            let mut o = [0; 2];
                            o[d] = outside;
                            o[t] = s;
                            if !p.cells.contains(o) || !domain.holds_cell(o) || in_finer(o) {
                                continue;
                            }
                            let mut c = o;
                            c[d] = inside;
                            // The face's high-side cell.
                            let high = if high_side { o } else { c };
                            coarse_faces.push((d as u8, local(high), high, !high_side));
                        }
                    }
                }
            }
            // Fine side: the patch's faces towards ghosts the coarse level
            // fills.
            let mut fine_faces = Vec::new();
            if fine_level {
                let (nx, ny) = (ext.nx as isize, ext.ny as isize);
                for d in 0..2 {
                    let (n_along, n_across) = if d == 0 { (nx, ny) } else { (ny, nx) };
                    let at = |a: isize, s: isize| if d == 0 { (a, s) } else { (s, a) };
                    for s in 0..n_across {
                        for (ghost, high) in [(-1, 0), (n_along, n_along)] {
                            let (gi, gj) = at(ghost, s);
                            let g = p.global(gi, gj);
                            if !domain.holds_cell(g) || level.locate_cell(g).is_some() {
                                continue;
                            }
                            let (hi, hj) = at(high, s);
                            fine_faces.push((d as u8, ext.cell(hi, hj), p.global(hi, hj)));
                        }
                    }
                }
            }
            (k, coarse_faces, fine_faces)
        })
        .collect();
    for (k, coarse_faces, fine_faces) in faces {
        level.work[k].ale.register.set(&coarse_faces, &fine_faces);
    }
}

/// One fine face's part in [`reflux_remap`]: its order (fine patch, face),
/// the coarse face it lies in (direction, high-side coarse cell) and what
/// crossed it.
type RemapReflux = ((u64, u64), (u64, [i64; 2]), [f64; REGISTERED]);

/// Berger–Colella refluxing of a remap (after the sweeps of both levels,
/// before the coarse level's finish): each cell of `coarse` outside the
/// region `fine` covers, next to it, takes what the fine level's faces
/// carried across their coarse face in place of what the coarse face
/// carried: mass, mass × energy, and the history fields by volume. The fine
/// faces' sums are added per coarse face in the order (fine patch, face)
/// over all ranks, on the rank owning the outside cell.
fn reflux_remap(fine: &Level, r: i64, coarse: &mut Level) -> Result<(), RemapFailure> {
    use std::collections::BTreeMap;
    let comm = fine.comm();
    let me = comm.rank();
    let distributed = comm.size() > 1;
    let mut mine: Vec<RemapReflux> = Vec::new();
    let mut out: Vec<Vec<u8>> = vec![Vec::new(); comm.size()];
    for (f, (_, w)) in fine.patches.iter().zip(&fine.work).enumerate() {
        if !fine.owns(f) {
            continue;
        }
        let reg = &w.ale.register;
        for e in reg.coarse_side..reg.faces.len() {
            let d = reg.faces[e].0 as usize;
            let g = reg.high[e];
            let high = [g[0].div_euclid(r), g[1].div_euclid(r)];
            let entry = ((f as u64, e as u64), (d as u64, high), reg.sums[e]);
            if !distributed {
                mine.push(entry);
                continue;
            }
            // The outside coarse cell: on the side of the face the fine
            // patch does not hold.
            let mut outside = high;
            if fine.locate_cell(g).is_some() {
                outside[d] -= 1;
            }
            match coarse.locate_cell(outside) {
                Some((cp, _, _)) => {
                    let rank = coarse.distribution().owner(cp);
                    if rank == me {
                        mine.push(entry);
                    } else {
                        entry.encode(&mut out[rank]);
                    }
                }
                None => continue,
            }
        }
    }
    if distributed {
        for (_, bytes) in crate::comm::exchange_per_rank(comm, out) {
            mine.extend(crate::comm::decode_all::<RemapReflux>(&bytes));
        }
        mine.sort_by_key(|(o, _, _)| *o);
    }
    let mut sums: BTreeMap<(u64, [i64; 2]), [f64; REGISTERED]> = BTreeMap::new();
    for (_, key, v) in mine {
        let s = sums.entry(key).or_insert([0.0; REGISTERED]);
        for (a, b) in s.iter_mut().zip(v) {
            *a += b;
        }
    }
    coarse
        .owned_mut()
        .for_each(|(p, w)| w.ale.fault = reflux_patch(p, &w.ale.register, &sums));
    first_failure(coarse)
}

/// The coarse side of [`reflux_remap`] on one patch: each registered face
/// on the coarse side of an interface gives its outside cell the fine
/// faces' sum `sums` in place of its own flux. Returns the first cell left
/// without a positive, finite mass.
fn reflux_patch(
    p: &mut Patch,
    reg: &FluxRegister,
    sums: &std::collections::BTreeMap<(u64, [i64; 2]), [f64; REGISTERED]>,
) -> Option<Fault> {
    let ext = p.ext;
    let mut fault = None;
    for e in 0..reg.coarse_side {
        let (d, c) = reg.faces[e];
        let g = reg.high[e];
        let Some(fine) = sums.get(&(u64::from(d), g)) else {
            continue;
        };
        // What crosses a face moves from its high side to its low side: the
        // low side gains it. The outside cell is the face's low side when
        // its high side is covered.
        let stride = if d == 0 { 1 } else { ext.cell_stride() };
        let (o, sign) = if reg.covered_high[e] {
            (c - stride, 1.0)
        } else {
            (c, -1.0)
        };
        let delta: [f64; REGISTERED] = std::array::from_fn(|q| sign * (fine[q] - reg.sums[e][q]));
        let cell = &mut p.cell;
        let m0 = cell.mass[o];
        let m1 = m0 + delta[0];
        let v = cell.volume_0[o];
        if !(m1 > 0.0 && m1.is_finite()) {
            if fault.is_none() {
                let (i, j) = ext.cell_ij(o);
                fault = Some(Fault {
                    i,
                    j,
                    kind: CellFault::NonFinite("mass", m1),
                });
            }
            continue;
        }
        cell.energy_0[o] = (m0 * cell.energy_0[o] + delta[1]) / m1;
        cell.mass[o] = m1;
        cell.density_0[o] = m1 / v;
        if let Some(st) = cell.strength.as_mut() {
            let damage = st.has_damage();
            let fields = [
                (&mut st.stress_xx_0, false),
                (&mut st.stress_yy_0, false),
                (&mut st.stress_xy_0, false),
                (&mut st.eps_p_0, true),
            ];
            for (k, (q, clamp)) in fields.into_iter().enumerate() {
                let x = q[o] + delta[2 + k] / v;
                q[o] = if clamp { x.max(0.0) } else { x };
            }
            if damage {
                st.damage_0[o] = (st.damage_0[o] + delta[6] / v).max(0.0);
            }
        }
    }
    fault
}

/// The first patch, in order over all ranks, whose remap stage failed.
fn first_failure(level: &Level) -> Result<(), RemapFailure> {
    match level.first_fault(|w| w.ale.fault) {
        Some((patch, fault)) => Err(RemapFailure { patch, fault }),
        None => Ok(()),
    }
}

/// Target positions into `x_1`, `y_1` on every node (ghosts by exchange).
/// Returns whether every node reached its target within the limit.
fn targets(level: &mut Level, params: &AleParams) -> bool {
    let slots = [Slot::NodeX1, Slot::NodeY1];
    if params.mode == Mode::Eulerian {
        let reached = level
            .owned_mut()
            .map(|(p, w)| eulerian_targets(p, &w.ale, params.limit))
            .reduce(|| true, |a, b| a && b);
        level.exchange(&slots);
        return comm::all(level.comm(), reached);
    }
    level.owned_mut().for_each(|(p, _)| {
        p.node.x_1.clone_from(&p.node.x_0);
        p.node.y_1.clone_from(&p.node.y_0);
    });
    level.exchange(&slots);
    for _ in 0..params.iterations.max(1) {
        level.owned_mut().for_each(|(p, w)| winslow(p, &mut w.ale));
        level.exchange(&slots);
    }
    let reached = level
        .owned_mut()
        .map(|(p, _)| limit_motion(p, params.limit))
        .reduce(|| true, |a, b| a && b);
    level.exchange(&slots);
    comm::all(level.comm(), reached)
}

/// Transport volumes through the low i- and j-face of every cell (eq. 13),
/// zero next to a cell that is not real.
fn fluxes(level: &mut Level, rz: bool) {
    level.owned_mut().for_each(|(p, w)| {
        if rz {
            patch_fluxes::<true>(p, &mut w.ale)
        } else {
            patch_fluxes::<false>(p, &mut w.ale)
        }
    });
}

/// What a run's ALE remaps have done: kept by the run, saved in checkpoints
/// and reported in `summary.json` (`"ale"`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AleTally {
    /// Whether the advection runs (the workbench switches it).
    pub advection: bool,
    /// Remaps done (their parity sets the next remap's sweep order).
    pub remaps: u64,
    /// Remaps whose nodes could not all reach their targets within the
    /// displacement limit (Eulerian mode: the mesh catches up later).
    pub unreached: u64,
    /// Kinetic energy the momentum remap dissipated, in total.
    pub kinetic_dissipated: f64,
    /// The part of it not returned to internal energy (the audit's sink).
    pub kinetic_lost: f64,
    /// Cell updates of the remaps.
    pub cell_updates: u64,
    /// Mass that came in through open faces (net).
    pub inflow_mass: f64,
    /// Energy that came in through open faces (net, internal and kinetic).
    pub inflow_energy: f64,
}

impl AleTally {
    /// Number of values in [`AleTally::to_values`].
    pub const LEN: usize = 8;

    /// The tally as numbers, in field order (counts are exact in f64 below
    /// 2^53), for a checkpoint.
    pub fn to_values(&self) -> [f64; Self::LEN] {
        [
            f64::from(u8::from(self.advection)),
            self.remaps as f64,
            self.unreached as f64,
            self.kinetic_dissipated,
            self.kinetic_lost,
            self.cell_updates as f64,
            self.inflow_mass,
            self.inflow_energy,
        ]
    }

    /// The tally back from [`AleTally::to_values`]; `None` for another length.
    pub fn from_values(v: &[f64]) -> Option<Self> {
        let v: &[f64; Self::LEN] = v.try_into().ok()?;
        Some(Self {
            advection: v[0] != 0.0,
            remaps: v[1] as u64,
            unreached: v[2] as u64,
            kinetic_dissipated: v[3],
            kinetic_lost: v[4],
            cell_updates: v[5] as u64,
            inflow_mass: v[6],
            inflow_energy: v[7],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::quad::remap::ale::ALE_GHOSTS;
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
                    let v = crate::kernels::quad::remap::swept::measure(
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
        level.patches.iter_mut().for_each(update_nodal_mass);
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
        let fine = &mut f[0];
        crate::amr::interlevel::refresh(&c[0], fine);
        for (p, w) in fine.patches.iter_mut().zip(&fine.work) {
            crate::amr::interlevel::fill_ghosts_from_coarse(1.0, &w.links, &w.halo, p);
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
                let v = crate::kernels::quad::remap::swept::measure(&pts, false);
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
