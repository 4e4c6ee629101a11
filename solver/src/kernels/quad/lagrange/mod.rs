//! The Lagrange step: the paper's time-centred predictor–corrector (§3, steps
//! 1–18) on the staggered mesh, for one level of patches.
//!
//! ```text
//! predictor (each patch):  q, hourglass at n          viscosity, hourglass
//!                          F(n) = −σⁿ·C + F_q          forces
//!                          uᵖ = uⁿ + Δt F(n)/m̃, BCs    accelerate, boundary
//!                          xᵖ = xⁿ + ½Δt(uⁿ + uᵖ)      move_nodes
//!                          Vᵖ, ρᵖ, eᵖ, sᵖ, εpᵖ, Pᵖ      cells (steps 4–9)
//! exchange xᵖ, Pᵖ, sᵖ on the first ghost layer
//! corrector (each patch):  F̄ = ½(F(n) + F(p))         forces (qⁿ kept, step 10)
//!                          uⁿ⁺¹ = uⁿ + Δt F̄/m̃, BCs     accelerate, boundary
//!                          xⁿ⁺¹ = xⁿ + ½Δt(uⁿ + uⁿ⁺¹)  move_nodes
//!                          Vⁿ⁺¹, ρ, e, s, εp, P        cells (steps 13–18)
//!                          stable Δt                   timestep
//! ```
//!
//! The forces at n the corrector averages with are kept from the predictor,
//! or recomputed from the state at n where a [`CornerPool`] lends the
//! patch its corner forces (and, in a lean run, its viscous forces too).
//!
//! Both stages start from level n and write only level n+1 arrays (`_1`), so a
//! failed step leaves the last good state untouched; the caller commits (swaps
//! the levels) only after every patch succeeded. Energy is compatible: the
//! cells' energy change is the work of the very corner forces that moved the
//! nodes, on the time-centred velocities.

pub mod accelerate;
pub mod boundary;
pub mod cells;
pub mod forces;
pub mod hourglass;
pub mod strain_rate;
pub mod timestep;
pub mod viscosity;
pub mod volume;

use crate::bc::{Outlet, PatchBc};
use crate::material::{
    EosModel, FlowStress, JohnsonCook, Material, NoStrength, PerfectPlastic, PowerLaw,
    StrengthModel, strength::Elastic,
};
use crate::mesh::patch::{Extent, Patch};
use accelerate::{NodeState, NodeStateMut};
use cells::{CellStageInput, CellStageOutput, Fault, update_cells};
use forces::Corners;
use timestep::DtLimit;
use viscosity::ViscosityCoefficients;

/// What the Lagrange step of one patch keeps beside the patch's fields: the
/// corner forces, viscosities and axisymmetric force scales of the current
/// step, and its results. Made with the patch, so the step never allocates.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    /// Corner forces of the current stage: (fx, fy) at SW, SE, NE, NW.
    /// Empty between stages unless the patch keeps them: a [`CornerPool`]
    /// lends them.
    pub corner: Corners,
    /// Whether `corner` is lent for this stage only (the corrector then
    /// recomputes the forces at n instead of reading the predictor's).
    pub lent: bool,
    /// Viscous and hourglass corner forces of the step, evaluated at n.
    /// Empty between stages in a lean run ([`Scratch::visc_lent`]).
    pub visc_corner: Corners,
    /// Whether `visc_corner` and `viscosity` are lent for this stage only
    /// (the corrector then recomputes every force at n, viscosity and
    /// hourglass included, instead of reading the predictor's).
    pub visc_lent: bool,
    /// Limited velocity jumps of three rows of edges (the forces at n, see
    /// [`forces::forces_n_scratch`]).
    pub edge: Vec<f64>,
    /// Largest edge viscosity of each cell in the current step (Mbar).
    pub viscosity: Vec<f64>,
    /// Axisymmetric force scale m̃ / m̃_A (true over area-weighted nodal
    /// mass) of each node in the current stage; empty in planar geometry.
    pub force_scale: Vec<f64>,
    /// Results of the current step.
    pub step: StepScratch,
}

impl Scratch {
    /// Zeroed scratch for a patch of extent `ext`; with `keep_corners`
    /// the patch keeps its own corner and viscous forces, else they are
    /// made by [`crate::amr::level::Level::keep_corners`] before its first
    /// step, as the run keeps them (or a [`CornerPool`] lends them for
    /// each stage).
    pub fn new(ext: Extent, axisymmetric: bool, keep_corners: bool) -> Self {
        let len = if keep_corners { ext.cell_len() } else { 0 };
        Self {
            corner: Corners::new(len),
            lent: false,
            visc_corner: Corners::new(len),
            visc_lent: false,
            edge: vec![0.0; forces::forces_n_scratch(ext)],
            viscosity: vec![0.0; len],
            force_scale: if axisymmetric {
                vec![0.0; ext.node_len()]
            } else {
                Vec::new()
            },
            step: StepScratch::default(),
        }
    }
}

/// Corner-force storage for the patches of a level that need not keep
/// their corner forces between the stages: one buffer per worker thread,
/// lent to a patch for one stage ([`CornerPool::lend`]), so a level's
/// corner forces take a few patches' worth of memory instead of 64 bytes
/// per cell. The corrector then recomputes the forces at n it averages
/// with (paper step 10) from the state at n, which the step leaves intact,
/// bit for bit as the predictor made them ([`forces::forces_p`]). Patches
/// keep their own where a finer level's reflux reads the corrector's
/// corner forces, and in axisymmetric geometry (whose area weights at n
/// the corrector replaces). Buffers grow to the largest patch on first use
/// and are then reused (a step allocates nothing after the first).
#[derive(Debug)]
pub struct CornerPool {
    slots: Vec<std::sync::Mutex<Lent>>,
}

/// One buffer of a [`CornerPool`] and the extent and active box of the
/// patch it was last zeroed for outside the active box (a stage writes only
/// inside, so those zeros stay valid for a patch of the same layout); in a
/// lean run also the viscous forces and edge viscosities of a stage (read
/// only inside the box they are written in, so never zeroed).
#[derive(Debug, Default)]
struct Lent {
    corner: Corners,
    zeroed: Option<(Extent, crate::mesh::patch::LocalBox)>,
    visc_corner: Corners,
    viscosity: Vec<f64>,
}

impl Clone for CornerPool {
    fn clone(&self) -> Self {
        Self::new(self.slots.len())
    }
}

impl CornerPool {
    /// A pool of `threads` empty buffers (at least one).
    pub fn new(threads: usize) -> Self {
        Self {
            slots: (0..threads.max(1))
                .map(|_| std::sync::Mutex::new(Lent::default()))
                .collect(),
        }
    }

    /// Run `f` with `s.corner` holding `ext.cell_len()` cells: the patch's
    /// own corner forces when it keeps them, or else the buffer of the
    /// calling worker thread, with `s.lent` set (a thread of another pool,
    /// or one past the pool's size, waits for a shared buffer: the results
    /// do not depend on which buffer a patch gets). A lent buffer's cells
    /// outside the active box `active`, which no force pass writes and the
    /// node update reads as zero, are zeroed first; a stage writes every
    /// cell inside. The one exception, an outflow face's back pressure in
    /// the ghost cells beyond it (`outflow_traction`), is rewritten by every
    /// stage of every patch with the same `(ext, active)`: on the single
    /// level of an Eulerian run (the only place open faces exist) that box
    /// says which physical faces a patch touches, hence which ghosts carry
    /// it. Open faces on a hierarchy would have to zero them here.
    ///
    /// A patch that keeps no viscous forces either (a lean run, see
    /// [`crate::amr::level::Level::keep_corners`]) is lent those and the
    /// edge viscosities too, with `s.visc_lent` set.
    pub fn lend<R>(
        &self,
        s: &mut Scratch,
        ext: Extent,
        active: crate::mesh::patch::LocalBox,
        f: impl FnOnce(&mut Scratch) -> R,
    ) -> R {
        let len = ext.cell_len();
        if s.corner.len() == len {
            debug_assert_eq!(s.visc_corner.len(), len, "kept corners, no viscous forces");
            return f(s);
        }
        let k = rayon::current_thread_index().unwrap_or(0) % self.slots.len();
        let mut buf = self.slots[k].lock().unwrap_or_else(|e| e.into_inner());
        if buf.zeroed != Some((ext, active)) {
            buf.corner.resize(len);
            buf.corner.zero_outside(ext, active);
            buf.zeroed = Some((ext, active));
        }
        let visc = s.visc_corner.len() != len;
        if visc {
            buf.visc_corner.resize(len);
            buf.viscosity.resize(len, 0.0);
        }
        let swap = |s: &mut Scratch, buf: &mut Lent| {
            std::mem::swap(&mut s.corner, &mut buf.corner);
            if visc {
                std::mem::swap(&mut s.visc_corner, &mut buf.visc_corner);
                std::mem::swap(&mut s.viscosity, &mut buf.viscosity);
            }
        };
        swap(s, &mut buf);
        s.lent = true;
        s.visc_lent = visc;
        let r = f(s);
        s.lent = false;
        s.visc_lent = false;
        swap(s, &mut buf);
        r
    }
}

/// Per-patch results of a step, kept in the patch's [`Scratch`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepScratch {
    /// First fault of the step on this patch.
    pub fault: Option<Fault>,
    /// Work of the constraint forces on the patch's owned nodes.
    pub boundary_work: f64,
    /// Work the coarser level does on this patch through its interface nodes.
    pub interface_work: f64,
    /// Stable step after the corrector.
    pub dt: DtLimit,
}

impl Default for StepScratch {
    fn default() -> Self {
        Self {
            fault: None,
            boundary_work: 0.0,
            interface_work: 0.0,
            dt: DtLimit::NONE,
        }
    }
}

/// Numerical parameters of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepParams {
    /// Time step.
    pub dt: f64,
    /// Axisymmetric geometry.
    pub axisymmetric: bool,
    /// Artificial viscosity.
    pub viscosity: ViscosityCoefficients,
    /// Hourglass coefficient.
    pub kappa: f64,
    /// CFL number, for the next step's limit.
    pub cfl: f64,
    /// Cells per band of rows of the pipelined stages ([`BAND_CELLS`] by
    /// default; results do not depend on it).
    pub band_cells: usize,
}

/// Ghost cells inside the active box that do not act (across a coarse–fine
/// interface where the level's union of patches is not a rectangle) exert no
/// force: the pass over the box computed theirs from coarse ghost data.
/// Only those in the storage range `rows` (a band of rows) are touched.
#[inline]
fn zero_inactive(inactive: &[usize], rows: std::ops::Range<usize>, s: &mut Scratch) {
    for &c in inactive.iter().filter(|c| rows.contains(c)) {
        s.corner.set(c, [0.0; 8]);
        s.visc_corner.set(c, [0.0; 8]);
    }
}

/// The boxes of cells a step computes on a patch: `compute`, or the whole
/// active box.
#[inline]
fn compute_boxes<'a>(
    compute: &'a Option<Vec<crate::mesh::patch::LocalBox>>,
    active: &'a crate::mesh::patch::LocalBox,
) -> &'a [crate::mesh::patch::LocalBox] {
    match compute {
        Some(b) => b,
        None => std::slice::from_ref(active),
    }
}

/// Cells per band of the pipelined stage by default: a band of rows runs
/// forces, node update and cell stage before the next band starts, so the
/// corner forces and the new node state a band writes are read back from
/// cache, not memory (a band of 128-cell rows is then 16 rows, about 0.6 MB of
/// the arrays a stage touches, within a 2 MB L2).
pub const BAND_CELLS: usize = 2048;

/// One band of a stage: the cell rows whose forces it computes, the node rows
/// it then advances (every row whose cells on both sides have forces) and the
/// cell rows it then updates (every row whose nodes above and below are done).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Band {
    forces: (isize, isize),
    nodes: (isize, isize),
    cells: (isize, isize),
}

/// The bands of a stage over cell rows `j0..=j1` (the rows forces are computed
/// on, ghost rows included) of a patch with `ny` interior rows. Node rows
/// `0..=ny` and interior cell rows `0..ny` are each covered exactly once, in
/// increasing order; a band's node rows are those whose cells on both sides
/// have forces by the band's end, its cell rows those whose two node rows are
/// done. In the corrector the forces read the predicted positions the node
/// update overwrites: a band advances node row r only after the forces of
/// every cell row that reads it (r − 1 and r).
fn bands(j0: isize, j1: isize, ny: isize, rows: usize) -> impl Iterator<Item = Band> {
    let rows = rows.max(1) as isize;
    let (mut node_next, mut cell_next) = (0, 0);
    (j0..=j1).step_by(rows as usize).map(move |a| {
        let b = (a + rows - 1).min(j1);
        let node_hi = if b == j1 { ny } else { b.min(ny) };
        let cell_hi = if b == j1 { ny - 1 } else { node_hi - 1 };
        let band = Band {
            forces: (a, b),
            nodes: (node_next, node_hi),
            cells: (cell_next, cell_hi),
        };
        node_next = node_next.max(node_hi + 1);
        cell_next = cell_next.max(cell_hi + 1);
        band
    })
}

/// Rows per band of `cells` cells for a patch whose cell rows are `width`
/// long (at least one).
fn band_rows(cells: usize, width: usize) -> usize {
    (cells / width.max(1)).max(1)
}

/// `b` cut to the cell rows `rows`, if any are left.
fn rows_of(
    b: crate::mesh::patch::LocalBox,
    rows: (isize, isize),
) -> Option<crate::mesh::patch::LocalBox> {
    let (j0, j1) = (b.j0.max(rows.0), b.j1.min(rows.1));
    (j0 <= j1).then_some(crate::mesh::patch::LocalBox { j0, j1, ..b })
}

/// Storage indices of the cells of rows `rows` (ghost columns included).
fn cell_range(ext: crate::mesh::patch::Extent, rows: (isize, isize)) -> std::ops::Range<usize> {
    let g = ext.ng as isize;
    ext.cell(-g, rows.0)..ext.cell(-g, rows.1) + ext.cell_stride()
}

/// Storage indices of the nodes of rows `rows` (ghost columns included).
fn node_range(ext: crate::mesh::patch::Extent, rows: (isize, isize)) -> std::ops::Range<usize> {
    let g = ext.ng as isize;
    ext.node(-g, rows.0)..ext.node(-g, rows.1) + ext.node_stride()
}

/// The axisymmetric area weights at the start-of-step positions, or at the
/// predicted ones (`predicted`, for the corrector).
fn area_weights(patch: &Patch, s: &mut Scratch, predicted: bool) {
    let node = &patch.node;
    let (x, y) = if predicted {
        (&node.x_1, &node.y_1)
    } else {
        (&node.x_0, &node.y_0)
    };
    forces::area_weights(
        patch.ext,
        patch.active,
        &patch.acts,
        x,
        y,
        &patch.cell.mass,
        &node.mass,
        &mut s.force_scale,
    );
}

/// The deviatoric stress (s_xx, s_yy, s_xy) at the start of the step, or the
/// predicted one (`predicted`), when the patch carries strength.
fn deviator(
    strength: Option<&crate::mesh::patch::StrengthFields>,
    predicted: bool,
) -> Option<(&[f64], &[f64], &[f64])> {
    strength.map(|s| {
        if predicted {
            (&s.stress_xx_1[..], &s.stress_yy_1[..], &s.stress_xy_1[..])
        } else {
            (&s.stress_xx_0[..], &s.stress_yy_0[..], &s.stress_xy_0[..])
        }
    })
}

/// The bands of a stage on `patch`, over the rows of its active box (the
/// computed boxes and the inactive cells lie inside it), of about `cells`
/// cells each.
fn stage_bands(patch: &Patch, cells: usize) -> impl Iterator<Item = Band> + use<> {
    let (act, ext) = (patch.active, patch.ext);
    bands(
        act.j0,
        act.j1,
        ext.ny as isize,
        band_rows(cells, ext.cell_stride()),
    )
}

/// Predictor (steps 1–9) on one patch, its boundary conditions `bc` and
/// its scratch `s`.
pub fn predict<const RZ: bool>(
    patch: &mut Patch,
    bc: &mut PatchBc,
    s: &mut Scratch,
    materials: &[Material],
    p: &StepParams,
    drive: &[Option<f64>],
) -> Option<Fault> {
    stage::<RZ, false>(patch, bc, s, materials, p, drive).0
}

/// Corrector (steps 10–18) on one patch: also the work of its constraints
/// and interface and the stable step, into `s.step`.
pub fn correct<const RZ: bool>(
    patch: &mut Patch,
    bc: &mut PatchBc,
    s: &mut Scratch,
    materials: &[Material],
    p: &StepParams,
    drive: &[Option<f64>],
) -> Option<Fault> {
    let (fault, limit) = stage::<RZ, true>(patch, bc, s, materials, p, drive);
    constraint_work(patch, bc, s, p.dt, drive);
    s.step.dt = limit;
    fault
}

/// One stage on one patch, band by band of rows: forces (the predictor's
/// F(n) with viscosity and hourglass, or the corrector's F(p) added to the
/// viscous part, kept or recomputed), node update, cell stage. Returns the
/// first fault and, in the corrector, the stable step.
fn stage<const RZ: bool, const CORRECTOR: bool>(
    patch: &mut Patch,
    bc: &PatchBc,
    s: &mut Scratch,
    materials: &[Material],
    p: &StepParams,
    drive: &[Option<f64>],
) -> (Option<Fault>, DtLimit) {
    let ext = patch.ext;
    let act = patch.active;
    // A lent corner array holds no forces at n: only a whole-box planar
    // corrector can recompute them (see `CornerPool`).
    debug_assert!(!s.lent || (!RZ && patch.compute.is_none()));
    if RZ {
        area_weights(patch, s, CORRECTOR);
    }
    // Out of the patch for the stage, so the bands can borrow it mutably.
    let compute = patch.compute.take();
    let boxes = compute_boxes(&compute, &act);
    let (mut fault, mut limit) = (None, DtLimit::NONE);
    for band in stage_bands(patch, p.band_cells) {
        let node = &patch.node;
        let cell = &patch.cell;
        let deviator_n = deviator(cell.strength.as_ref(), false);
        let deviator = deviator(cell.strength.as_ref(), CORRECTOR);
        for b in boxes.iter().filter_map(|&b| rows_of(b, band.forces)) {
            // Every force at n, as the predictor made it: the predictor's
            // own, and the corrector's when it keeps no viscous forces.
            let forces_at_n = |s: &mut Scratch| {
                let inp = forces::ForcesInput {
                    x: &node.x_0,
                    y: &node.y_0,
                    u: &node.u_0,
                    v: &node.v_0,
                    density: &cell.density_0,
                    sound_speed: &cell.sound_speed_0,
                    pressure: &cell.pressure_0,
                    deviator: deviator_n,
                };
                forces::forces_n::<RZ>(
                    ext,
                    b,
                    &p.viscosity,
                    p.kappa,
                    &inp,
                    &s.force_scale,
                    &mut s.edge,
                    &mut s.visc_corner,
                    &mut s.viscosity,
                    &mut s.corner,
                );
            };
            if !CORRECTOR {
                forces_at_n(s);
                continue;
            }
            // The forces at n the corrector averages with: kept, recomputed
            // whole from the state at n, which the step leaves intact (a
            // lean run: the viscous forces were lent), or their stress part
            // recomputed beside the kept viscous forces (lent corners).
            if s.visc_lent {
                forces_at_n(s);
            }
            let at_n = (s.lent && !s.visc_lent).then(|| forces::StressInput {
                x: &node.x_0,
                y: &node.y_0,
                pressure: &cell.pressure_0,
                deviator: deviator_n,
            });
            let inp = forces::StressInput {
                x: &node.x_1,
                y: &node.y_1,
                pressure: &cell.pressure_1,
                deviator,
            };
            forces::forces_p::<RZ>(
                ext,
                b,
                &inp,
                at_n.as_ref(),
                &s.visc_corner,
                &s.force_scale,
                &mut s.corner,
            );
        }
        zero_inactive(&patch.inactive, cell_range(ext, band.forces), s);
        if bc
            .outflow_sides(|o| matches!(o, Outlet::BackPressure(_)))
            .contains(&true)
        {
            outflow_traction::<CORRECTOR>(patch, bc, s, band.forces);
        }
        move_nodes(patch, bc, s, p.dt, drive, band.nodes);
        let (f, l) = cell_stage::<RZ, CORRECTOR>(
            patch,
            s,
            materials,
            p.dt,
            p.cfl,
            band.cells,
            compute.as_deref(),
        );
        fault = fault.or(f);
        limit = limit.min(l);
    }
    patch.compute = compute;
    (fault, limit)
}

/// Gather forces, advance velocities and positions and impose the
/// constraints on the patch node rows `rows` (inclusive; empty when the first
/// exceeds the last).
fn move_nodes(
    patch: &mut Patch,
    bc: &PatchBc,
    s: &Scratch,
    dt: f64,
    drive: &[Option<f64>],
    rows: (isize, isize),
) {
    if rows.0 > rows.1 {
        return;
    }
    let ext = patch.ext;
    let node = &mut patch.node;
    let n0 = NodeState {
        x: &node.x_0,
        y: &node.y_0,
        u: &node.u_0,
        v: &node.v_0,
    };
    let mut n1 = NodeStateMut {
        x: &mut node.x_1,
        y: &mut node.y_1,
        u: &mut node.u_1,
        v: &mut node.v_1,
    };
    accelerate::accelerate(
        ext,
        dt,
        &s.corner,
        &node.mass,
        n0,
        NodeStateMut {
            x: n1.x,
            y: n1.y,
            u: n1.u,
            v: n1.v,
        },
        rows.0..=rows.1,
    );
    let band = node_range(ext, rows);
    let extrapolated = bc.outflow_sides(|o| o == Outlet::Extrapolated);
    if extrapolated.contains(&true) {
        outflow_velocities(ext, &extrapolated, dt, n0, &mut n1, rows);
        // A y− face's nodes took their velocity with node row 1 (this band):
        // their constraints (a wall across a corner) act again.
        if extrapolated[2] && rows.0 <= 1 && 1 <= rows.1 && rows.0 > 0 {
            let row0 = node_range(ext, (0, 0));
            boundary::apply_constraints(&bc.constraints, drive, dt, n0, &mut n1, row0);
        }
    }
    boundary::apply_constraints(&bc.constraints, drive, dt, n0, &mut n1, band.clone());
    // Coarse–fine interface nodes move as the coarser level prescribes.
    for (k, n) in bc.interface.nodes.iter().enumerate() {
        if !band.contains(n) {
            continue;
        }
        let [u, v] = bc.interface.target[k];
        n1.u[*n] = u;
        n1.v[*n] = v;
        n1.x[*n] = n0.x[*n] + 0.5 * dt * (n0.u[*n] + u);
        n1.y[*n] = n0.y[*n] + 0.5 * dt * (n0.v[*n] + v);
    }
    // Nodes of the cells left out under a finer level coast.
    for &n in patch.frozen.iter().filter(|n| band.contains(n)) {
        n1.u[n] = n0.u[n];
        n1.v[n] = n0.v[n];
        n1.x[n] = n0.x[n] + dt * n0.u[n];
        n1.y[n] = n0.y[n] + dt * n0.v[n];
    }
}

/// The back pressure of the outflow faces that hold one (a subsonic
/// outlet), for the cell rows `rows` of the stage: into the corner slots of
/// the ghost cells beyond each such side of the patch, the force p_b · ½N on
/// both nodes of the face edge, N the ghost cell's outward normal of the
/// edge (eq. 2's corner force of a cell at pressure p_b, with the face
/// edge's share of the corner vector only), so the face nodes feel the
/// difference between the pressure beside them and p_b as an interior node
/// feels its neighbours'. The predictor's traction is at the positions at
/// n; the corrector's is ½(F(n) + F(p)), like every corner force it
/// gathers. Ghost cells across a patch boundary inside the domain (active
/// rows and columns) are included, so a node shared by two patches gets the
/// same traction in both. Planar geometry (validation keeps outflow faces
/// out of axisymmetric runs).
fn outflow_traction<const CORRECTOR: bool>(
    patch: &Patch,
    bc: &PatchBc,
    s: &mut Scratch,
    rows: (isize, isize),
) {
    let ext = patch.ext;
    let act = patch.active;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let node = &patch.node;
    let held = |f: usize| matches!(bc.outflow[f], Some(Outlet::BackPressure(_)));
    // p_b ½N on both ends of the edge from node a to node b (the ghost
    // cell's counter-clockwise order).
    let force = |pb: f64, a: usize, b: usize, predicted: bool| -> [f64; 2] {
        let (x, y) = if predicted {
            (&node.x_1, &node.y_1)
        } else {
            (&node.x_0, &node.y_0)
        };
        [0.5 * pb * (y[b] - y[a]), -0.5 * pb * (x[b] - x[a])]
    };
    let traction = |side: usize, a: usize, b: usize| -> [f64; 2] {
        let Some(Outlet::BackPressure(pb)) = bc.outflow[side] else {
            return [0.0; 2];
        };
        let f = force(pb, a, b, false);
        if CORRECTOR {
            let g = force(pb, a, b, true);
            [0.5 * (f[0] + g[0]), 0.5 * (f[1] + g[1])]
        } else {
            f
        }
    };
    // Ghost cell, boundary cell, the edge's nodes in the ghost's order and
    // the ghost's corner slots at them.
    let mut put = |side: usize, ghost: (isize, isize), a: usize, b: usize, slots: [usize; 2]| {
        let f = traction(side, a, b);
        let mut v = [0.0; 8];
        for k in slots {
            v[2 * k] = f[0];
            v[2 * k + 1] = f[1];
        }
        s.corner.set(ext.cell(ghost.0, ghost.1), v);
    };
    for j in rows.0..=rows.1 {
        if held(0) {
            // x−: the ghost's edge SE → NE.
            put(0, (-1, j), ext.node(0, j), ext.node(0, j + 1), [1, 2]);
        }
        if held(1) {
            // x+: the ghost's edge NW → SW.
            put(1, (nx, j), ext.node(nx, j + 1), ext.node(nx, j), [3, 0]);
        }
    }
    for i in act.i0..=act.i1 {
        if held(2) && (rows.0..=rows.1).contains(&0) {
            // y−: the ghost's edge NE → NW.
            put(2, (i, -1), ext.node(i + 1, 0), ext.node(i, 0), [2, 3]);
        }
        if held(3) && (rows.0..=rows.1).contains(&(ny - 1)) {
            // y+: the ghost's edge SW → SE.
            put(3, (i, ny), ext.node(i, ny), ext.node(i + 1, ny), [0, 1]);
        }
    }
}

/// The velocity of the outflow faces' nodes among the node rows `rows`
/// (moved, constraints not yet imposed): the velocity of the next node
/// inwards (zero gradient across the face), so the face moves with the
/// material beside it; positions x¹ = x⁰ + ½Δt (u⁰ + u¹). A y− face takes
/// node row 1's velocity in the band that moves row 1, a y+ face row
/// ny − 1's in the band that moves row ny (the last). With the boundary
/// cells' stress as the traction (`outflow_traction`), what the face must
/// exert to move so is small; its work is in `outflow_work`.
fn outflow_velocities(
    ext: crate::mesh::patch::Extent,
    outflow: &[bool; 4],
    dt: f64,
    n0: NodeState<'_>,
    n1: &mut NodeStateMut<'_>,
    rows: (isize, isize),
) {
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let mut copy = |to: (isize, isize), from: (isize, isize)| {
        let (t, f) = (ext.node(to.0, to.1), ext.node(from.0, from.1));
        n1.u[t] = n1.u[f];
        n1.v[t] = n1.v[f];
        n1.x[t] = n0.x[t] + 0.5 * dt * (n0.u[t] + n1.u[t]);
        n1.y[t] = n0.y[t] + 0.5 * dt * (n0.v[t] + n1.v[t]);
    };
    for j in rows.0..=rows.1 {
        if outflow[0] {
            copy((0, j), (1, j));
        }
        if outflow[1] {
            copy((nx, j), (nx - 1, j));
        }
    }
    if outflow[2] && rows.0 <= 1 && 1 <= rows.1 {
        for i in 0..=nx {
            copy((i, 0), (i, 1));
        }
    }
    if outflow[3] && rows.1 == ny {
        for i in 0..=nx {
            copy((i, ny), (i, ny - 1));
        }
    }
}

/// The work over the step of what the outflow faces exert on the patch's
/// owned face nodes (the traction and the velocity the face nodes take):
/// (m̃ (u¹ − u⁰) − Δt F)·ū with F the force of the cells on this side of the
/// faces and ū = ½(u⁰ + u¹); less what `boundary::boundary_work` counts for
/// the constraints on those nodes (a wall or an inflow across a corner),
/// which this already holds.
fn outflow_work(
    patch: &Patch,
    outflow: &[bool; 4],
    constraints: &[crate::bc::Constraint],
    s: &Scratch,
    dt: f64,
    drive: &[Option<f64>],
) -> f64 {
    let ext = patch.ext;
    let (nx, ny) = (ext.nx as isize, ext.ny as isize);
    let node = &patch.node;
    let beyond = |ci: isize, cj: isize| {
        (outflow[0] && ci < 0)
            || (outflow[1] && ci >= nx)
            || (outflow[2] && cj < 0)
            || (outflow[3] && cj >= ny)
    };
    let mut w = 0.0;
    let mut at = |i: isize, j: isize| {
        let n = ext.node(i, j);
        if !patch.owned[n] {
            return;
        }
        let mut f = [0.0; 2];
        // The node's cells SW, SE, NE, NW and their corner slot at it.
        for (ci, cj, k) in [(i - 1, j - 1, 2), (i, j - 1, 3), (i, j, 0), (i - 1, j, 1)] {
            if !beyond(ci, cj) {
                let c = ext.cell(ci, cj);
                f[0] += s.corner.slot(2 * k)[c];
                f[1] += s.corner.slot(2 * k + 1)[c];
            }
        }
        let m = node.mass[n];
        let (u0, u1) = ([node.u_0[n], node.v_0[n]], [node.u_1[n], node.v_1[n]]);
        for d in 0..2 {
            let reaction = m * (u1[d] - u0[d]) - dt * f[d];
            w += reaction * 0.5 * (u0[d] + u1[d]);
        }
        // The constraints on this node: their work is in the sum above.
        let lo = constraints.partition_point(|c| c.node < n);
        let hi = constraints.partition_point(|c| c.node <= n);
        if hi > lo {
            // The whole node, as the reaction above (no finer level over
            // an Eulerian run's patches).
            w -= constraints_work(patch, &constraints[lo..hi], s, dt, drive, false);
        }
    };
    for j in 0..=ny {
        if outflow[0] {
            at(0, j);
        }
        if outflow[1] {
            at(nx, j);
        }
    }
    for i in 0..=nx {
        let corner = |i: isize| (i == 0 && outflow[0]) || (i == nx && outflow[1]);
        if corner(i) {
            continue;
        }
        if outflow[2] {
            at(i, 0);
        }
        if outflow[3] {
            at(i, ny);
        }
    }
    w
}

/// The work of `constraints` (a patch's, or those of one node) over the
/// step, once every node has moved (`boundary::boundary_work`; under a finer
/// level only the leaf cells' share when `leaf`).
fn constraints_work(
    patch: &Patch,
    constraints: &[crate::bc::Constraint],
    s: &Scratch,
    dt: f64,
    drive: &[Option<f64>],
    leaf: bool,
) -> f64 {
    let node = &patch.node;
    boundary::boundary_work(
        patch.ext,
        constraints,
        dt,
        &s.corner,
        &node.mass,
        [&node.x_0, &node.y_0],
        [&node.u_0, &node.v_0],
        [&node.u_1, &node.v_1],
        (leaf && !patch.leaf.is_empty())
            .then_some((patch.leaf.as_slice(), patch.cell.mass.as_slice())),
        drive,
    )
}

/// The corrector's work of the constraints and of the coarser level through
/// the interface nodes, once every node has moved.
fn constraint_work(
    patch: &Patch,
    bc: &mut PatchBc,
    s: &mut Scratch,
    dt: f64,
    drive: &[Option<f64>],
) {
    let ext = patch.ext;
    let node = &patch.node;
    let interface = &mut bc.interface;
    if !interface.nodes.is_empty() {
        s.step.interface_work = boundary::interface_work(
            ext,
            &interface.nodes,
            &patch.owned,
            dt,
            &s.corner,
            &node.mass,
            [&node.u_0, &node.v_0],
            [&node.u_1, &node.v_1],
            &mut interface.impulse,
        );
    }
    s.step.boundary_work = constraints_work(patch, &bc.constraints, s, dt, drive, true);
    let outflow = bc.outflow_sides(|_| true);
    if outflow.contains(&true) {
        s.step.boundary_work += outflow_work(patch, &outflow, &bc.constraints, s, dt, drive);
    }
}

/// Run the cell stage over the material runs of the patch on the interior
/// cell rows `rows` (inclusive), in the order of the runs, within the computed
/// boxes `compute` when a finer level leaves some cells out.
fn cell_stage<const RZ: bool, const CORRECTOR: bool>(
    patch: &mut Patch,
    s: &Scratch,
    materials: &[Material],
    dt: f64,
    cfl: f64,
    rows: (isize, isize),
    compute: Option<&[crate::mesh::patch::LocalBox]>,
) -> (Option<Fault>, DtLimit) {
    let ext = patch.ext;
    let (inp, mut out) = cells::stage_views(&patch.node, &mut patch.cell, s, dt, cfl);
    let mut first = None;
    let mut limit = DtLimit::NONE;
    let mut go = |run: crate::mesh::patch::MaterialRun| {
        let m = &materials[run.material as usize];
        let (f, l) = dispatch::<RZ, CORRECTOR>(ext, run, m, &inp, &mut out);
        if first.is_none() {
            first = f;
        }
        limit = limit.min(l);
    };
    // The runs go row by row: those of the band are one slice.
    let first_run = patch.runs.partition_point(|r| r.j < rows.0);
    let runs = patch.runs[first_run..].iter().take_while(|r| r.j <= rows.1);
    match compute {
        None => runs.for_each(|&run| go(run)),
        // Each run's cells inside the computed boxes (disjoint, so no cell
        // twice), in the order of the runs.
        Some(boxes) => {
            for run in runs {
                for b in boxes.iter().filter(|b| b.j0 <= run.j && run.j <= b.j1) {
                    let (i0, i1) = (run.i0.max(b.i0), run.i1.min(b.i1));
                    if i0 <= i1 {
                        go(crate::mesh::patch::MaterialRun { i0, i1, ..*run });
                    }
                }
            }
        }
    }
    (first, limit)
}

/// Match the material's models once per run and call the monomorphised kernel.
fn dispatch<const RZ: bool, const CORRECTOR: bool>(
    ext: crate::mesh::patch::Extent,
    run: crate::mesh::patch::MaterialRun,
    m: &Material,
    inp: &CellStageInput<'_>,
    out: &mut CellStageOutput<'_>,
) -> (Option<Fault>, DtLimit) {
    fn with_eos<E: crate::material::Eos, const RZ: bool, const CORRECTOR: bool>(
        ext: crate::mesh::patch::Extent,
        run: crate::mesh::patch::MaterialRun,
        eos: &E,
        m: &Material,
        inp: &CellStageInput<'_>,
        out: &mut CellStageOutput<'_>,
    ) -> (Option<Fault>, DtLimit) {
        fn go<E: crate::material::Eos, S: FlowStress, const RZ: bool, const CORRECTOR: bool>(
            ext: crate::mesh::patch::Extent,
            run: crate::mesh::patch::MaterialRun,
            eos: &E,
            s: &S,
            m: &Material,
            inp: &CellStageInput<'_>,
            out: &mut CellStageOutput<'_>,
        ) -> (Option<Fault>, DtLimit) {
            update_cells::<E, S, RZ, CORRECTOR>(
                ext,
                run,
                eos,
                s,
                m.thermal,
                m.failure.as_ref(),
                inp,
                out,
            )
        }
        match &m.strength {
            StrengthModel::Fluid => {
                go::<E, NoStrength, RZ, CORRECTOR>(ext, run, eos, &NoStrength, m, inp, out)
            }
            StrengthModel::Elastic(s) => {
                go::<E, Elastic, RZ, CORRECTOR>(ext, run, eos, s, m, inp, out)
            }
            StrengthModel::PerfectPlastic(s) => {
                go::<E, PerfectPlastic, RZ, CORRECTOR>(ext, run, eos, s, m, inp, out)
            }
            StrengthModel::PowerLaw(s) => {
                go::<E, PowerLaw, RZ, CORRECTOR>(ext, run, eos, s, m, inp, out)
            }
            StrengthModel::JohnsonCook(s) => {
                go::<E, JohnsonCook, RZ, CORRECTOR>(ext, run, eos, s, m, inp, out)
            }
        }
    }
    match &m.eos {
        EosModel::Linear(e) => with_eos::<_, RZ, CORRECTOR>(ext, run, e, m, inp, out),
        EosModel::MieGruneisen(e) => with_eos::<_, RZ, CORRECTOR>(ext, run, e, m, inp, out),
        EosModel::IdealGas(e) => with_eos::<_, RZ, CORRECTOR>(ext, run, e, m, inp, out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every node row and interior cell row exactly once and in order; node
    /// row r advanced only once the forces of cell rows r − 1 and r (those
    /// computed) are done, and before no force row that reads it (the
    /// corrector's forces read the predicted positions the advance
    /// overwrites); cell row j updated only once node rows j and j + 1 are.
    #[test]
    fn bands_cover_every_row_once_and_respect_the_dependencies() {
        for ny in [1isize, 2, 5, 17] {
            for (j0, j1) in [(0, ny - 1), (-1, ny - 1), (0, ny), (-2, ny + 1)] {
                for rows in [1, 2, 3, 7, 100] {
                    let what = format!("ny {ny} rows {j0}..={j1} per band {rows}");
                    let (mut nodes, mut cells) = (Vec::new(), Vec::new());
                    let mut forces_done = j0 - 1;
                    for b in bands(j0, j1, ny, rows) {
                        assert_eq!(b.forces.0, forces_done + 1, "{what}");
                        assert!(
                            nodes.last().is_none_or(|&r| r < b.forces.0),
                            "{what}: forces of {:?} after node row {:?} moved",
                            b.forces,
                            nodes.last()
                        );
                        forces_done = b.forces.1;
                        for r in b.nodes.0..=b.nodes.1 {
                            assert!(r.min(j1) <= forces_done, "{what}: node {r} early");
                            nodes.push(r);
                        }
                        for j in b.cells.0..=b.cells.1 {
                            assert!(nodes.contains(&j) && nodes.contains(&(j + 1)), "{what}");
                            cells.push(j);
                        }
                    }
                    assert_eq!(forces_done, j1, "{what}");
                    assert_eq!(nodes, (0..=ny).collect::<Vec<_>>(), "{what}");
                    assert_eq!(cells, (0..ny).collect::<Vec<_>>(), "{what}");
                }
            }
        }
    }
}
