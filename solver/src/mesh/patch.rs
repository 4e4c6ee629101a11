//! A patch: one logically rectangular block of cells with its node and cell
//! fields in structure-of-arrays form, two ghost layers, and the scratch arrays
//! the Lagrange step needs (so the step loop never allocates).
//!
//! Storage is row-major with x fastest. Local indices count from the patch's
//! first interior cell: cell `(i, j)` for `-ng <= i < nx + ng`, node `(i, j)`
//! for `-ng <= i <= nx + ng` (node `(i, j)` is the lower-left corner of cell
//! `(i, j)`).

use super::fields::{Carried, CellField, NodeField};
use crate::boxes::IBox;

/// Storage extent of a 2D patch: `nx × ny` interior cells and `ng` ghost layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Extent {
    /// Interior cells in x.
    pub nx: usize,
    /// Interior cells in y.
    pub ny: usize,
    /// Ghost layers on every side.
    pub ng: usize,
}

impl Extent {
    /// Stride of a cell row.
    #[inline]
    pub fn cell_stride(&self) -> usize {
        self.nx + 2 * self.ng
    }
    /// Stride of a node row.
    #[inline]
    pub fn node_stride(&self) -> usize {
        self.nx + 1 + 2 * self.ng
    }
    /// Length of a cell array.
    pub fn cell_len(&self) -> usize {
        self.cell_stride() * (self.ny + 2 * self.ng)
    }
    /// Length of a node array.
    pub fn node_len(&self) -> usize {
        self.node_stride() * (self.ny + 1 + 2 * self.ng)
    }
    /// Storage index of local cell `(i, j)`.
    #[inline]
    pub fn cell(&self, i: isize, j: isize) -> usize {
        let g = self.ng as isize;
        debug_assert!(i >= -g && i < self.nx as isize + g && j >= -g && j < self.ny as isize + g);
        ((i + g) + (j + g) * self.cell_stride() as isize) as usize
    }
    /// Storage index of local node `(i, j)`.
    #[inline]
    pub fn node(&self, i: isize, j: isize) -> usize {
        let g = self.ng as isize;
        debug_assert!(i >= -g && i <= self.nx as isize + g && j >= -g && j <= self.ny as isize + g);
        ((i + g) + (j + g) * self.node_stride() as isize) as usize
    }
    /// Local node `(i, j)` of a node storage index.
    #[inline]
    pub fn node_ij(&self, n: usize) -> (isize, isize) {
        let s = self.node_stride();
        let g = self.ng as isize;
        ((n % s) as isize - g, (n / s) as isize - g)
    }
    /// Local cell `(i, j)` of a cell storage index.
    #[inline]
    pub fn cell_ij(&self, c: usize) -> (isize, isize) {
        let s = self.cell_stride();
        let g = self.ng as isize;
        ((c % s) as isize - g, (c / s) as isize - g)
    }
    /// Storage indices of the four nodes of local cell `(i, j)`, counter-clockwise
    /// from the lower left: SW, SE, NE, NW.
    #[inline]
    pub fn cell_nodes(&self, i: isize, j: isize) -> [usize; 4] {
        let sw = self.node(i, j);
        let s = self.node_stride();
        [sw, sw + 1, sw + 1 + s, sw + s]
    }
}

/// The node velocities (time level n) at the corners of a run of cells of
/// one row, as the two node rows below and above it ([`Patch::row_corners`]).
pub struct RowCorners<'a> {
    us: &'a [f64],
    vs: &'a [f64],
    un: &'a [f64],
    vn: &'a [f64],
}

impl RowCorners<'_> {
    /// (u, v) at the corners of cell `k` of the run, in the order of
    /// [`Extent::cell_nodes`]: SW, SE, NE, NW.
    #[inline]
    pub fn of(&self, k: usize) -> [(f64, f64); 4] {
        [
            (self.us[k], self.vs[k]),
            (self.us[k + 1], self.vs[k + 1]),
            (self.un[k + 1], self.vn[k + 1]),
            (self.un[k], self.vn[k]),
        ]
    }
}

/// An inclusive range of local indices `i0..=i1`, `j0..=j1` (cells or nodes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LocalBox {
    /// First i.
    pub i0: isize,
    /// Last i.
    pub i1: isize,
    /// First j.
    pub j0: isize,
    /// Last j.
    pub j1: isize,
}

impl LocalBox {
    /// Whether `(i, j)` is inside.
    #[inline]
    pub fn contains(&self, i: isize, j: isize) -> bool {
        i >= self.i0 && i <= self.i1 && j >= self.j0 && j <= self.j1
    }
}

/// Node fields of a patch.
#[derive(Clone, Debug, Default)]
pub struct NodeFields {
    /// x (r) at time level n.
    pub x_0: Vec<f64>,
    /// y (z) at time level n.
    pub y_0: Vec<f64>,
    /// u at time level n.
    pub u_0: Vec<f64>,
    /// v at time level n.
    pub v_0: Vec<f64>,
    /// x at the predictor, then at n+1.
    pub x_1: Vec<f64>,
    /// y at the predictor, then at n+1.
    pub y_1: Vec<f64>,
    /// u at the predictor, then at n+1.
    pub u_1: Vec<f64>,
    /// v at the predictor, then at n+1.
    pub v_1: Vec<f64>,
    /// Nodal mass m̃ = Σ m_z / 4 over the surrounding cells (constant
    /// through a Lagrange step; 0 on ghost nodes).
    pub mass: Vec<f64>,
}

impl NodeFields {
    fn new(len: usize) -> Self {
        let z = || vec![0.0; len];
        Self {
            x_0: z(),
            y_0: z(),
            u_0: z(),
            v_0: z(),
            x_1: z(),
            y_1: z(),
            u_1: z(),
            v_1: z(),
            mass: z(),
        }
    }

    /// The time-level-n array of a node field.
    pub fn get(&self, f: NodeField) -> &Vec<f64> {
        match f {
            NodeField::X => &self.x_0,
            NodeField::Y => &self.y_0,
            NodeField::U => &self.u_0,
            NodeField::V => &self.v_0,
        }
    }

    /// The time-level-n array of a node field, mutably.
    pub fn get_mut(&mut self, f: NodeField) -> &mut Vec<f64> {
        match f {
            NodeField::X => &mut self.x_0,
            NodeField::Y => &mut self.y_0,
            NodeField::U => &mut self.u_0,
            NodeField::V => &mut self.v_0,
        }
    }

    /// Positions and velocities at time level n: x, y, u, v.
    pub fn state(&self) -> [&Vec<f64>; 4] {
        [&self.x_0, &self.y_0, &self.u_0, &self.v_0]
    }

    /// [`NodeFields::state`], mutably.
    pub fn state_mut(&mut self) -> [&mut Vec<f64>; 4] {
        [&mut self.x_0, &mut self.y_0, &mut self.u_0, &mut self.v_0]
    }

    /// Swap time levels: n+1 becomes n.
    pub fn commit(&mut self) {
        std::mem::swap(&mut self.x_0, &mut self.x_1);
        std::mem::swap(&mut self.y_0, &mut self.y_1);
        std::mem::swap(&mut self.u_0, &mut self.u_1);
        std::mem::swap(&mut self.v_0, &mut self.v_1);
    }
}

/// Deviatoric stress and plastic strain, present only when a material of the
/// scene has strength.
#[derive(Clone, Debug, Default)]
pub struct StrengthFields {
    /// s_xx at n.
    pub stress_xx_0: Vec<f64>,
    /// s_yy at n.
    pub stress_yy_0: Vec<f64>,
    /// s_xy at n.
    pub stress_xy_0: Vec<f64>,
    /// εp at n.
    pub eps_p_0: Vec<f64>,
    /// s_xx at the predictor / n+1.
    pub stress_xx_1: Vec<f64>,
    /// s_yy at the predictor / n+1.
    pub stress_yy_1: Vec<f64>,
    /// s_xy at the predictor / n+1.
    pub stress_xy_1: Vec<f64>,
    /// εp at the predictor / n+1.
    pub eps_p_1: Vec<f64>,
    /// Strain-hardening part of the flow stress Y_h(εp) at n, cached so that an
    /// elastic cell needs no transcendental function. Derived from εp: whoever
    /// changes εp other than the stress update (remap, refinement) recomputes it.
    pub hardening_0: Vec<f64>,
    /// Y_h(εp) at the predictor / n+1.
    pub hardening_1: Vec<f64>,
    /// Johnson–Cook damage D at n (eq. 9; zero without a failure model; the
    /// cell has failed when D ≥ 1, eq. 11). Empty when no material of the
    /// scene can fail (see [`StrengthFields::has_damage`]).
    pub damage_0: Vec<f64>,
    /// D at the predictor / n+1 (empty without a failure model).
    pub damage_1: Vec<f64>,
    /// Failure-strain factor of each cell (the seeded scatter; 1 without),
    /// set from the cell's level-0 index when the patch is filled (empty
    /// without a failure model).
    pub failure_scale: Vec<f64>,
    /// Whether damage and the scatter are carried.
    damage: bool,
}

impl StrengthFields {
    /// The strength state at time level n: s_xx, s_yy, s_xy, εp, hardening,
    /// damage.
    pub fn state(&self) -> [&Vec<f64>; 6] {
        [
            &self.stress_xx_0,
            &self.stress_yy_0,
            &self.stress_xy_0,
            &self.eps_p_0,
            &self.hardening_0,
            &self.damage_0,
        ]
    }

    /// [`StrengthFields::state`], mutably.
    pub fn state_mut(&mut self) -> [&mut Vec<f64>; 6] {
        [
            &mut self.stress_xx_0,
            &mut self.stress_yy_0,
            &mut self.stress_xy_0,
            &mut self.eps_p_0,
            &mut self.hardening_0,
            &mut self.damage_0,
        ]
    }

    /// How many of the [`StrengthFields::state`] arrays the patch carries:
    /// all six, or the first five without damage.
    #[inline]
    pub fn carried_len(&self) -> usize {
        if self.damage { 6 } else { 5 }
    }

    /// The [`StrengthFields::state`] arrays the patch carries, in order.
    pub fn carried_state(&self) -> impl Iterator<Item = &Vec<f64>> {
        let n = self.carried_len();
        self.state().into_iter().take(n)
    }

    /// [`StrengthFields::carried_state`], mutably.
    pub fn carried_state_mut(&mut self) -> impl Iterator<Item = &mut Vec<f64>> {
        let n = self.carried_len();
        self.state_mut().into_iter().take(n)
    }

    fn new(len: usize, damage: bool) -> Self {
        let z = || vec![0.0; len];
        let d = if damage { len } else { 0 };
        Self {
            stress_xx_0: z(),
            stress_yy_0: z(),
            stress_xy_0: z(),
            eps_p_0: z(),
            stress_xx_1: z(),
            stress_yy_1: z(),
            stress_xy_1: z(),
            eps_p_1: z(),
            hardening_0: z(),
            hardening_1: z(),
            damage_0: vec![0.0; d],
            damage_1: vec![0.0; d],
            failure_scale: vec![1.0; d],
            damage,
        }
    }

    /// Whether the patch carries damage and the failure scatter (a
    /// material of the scene can fail); without, every cell's damage is 0
    /// and its scatter factor 1.
    #[inline]
    pub fn has_damage(&self) -> bool {
        self.damage
    }

    /// Damage D of cell `c` at n (0 when not carried).
    #[inline]
    pub fn damage(&self, c: usize) -> f64 {
        if self.damage { self.damage_0[c] } else { 0.0 }
    }

    /// Set the damage of cell `c` at n (nothing when not carried: the
    /// value is then 0, as nothing can damage a cell).
    #[inline]
    pub fn set_damage(&mut self, c: usize, d: f64) {
        if self.damage {
            self.damage_0[c] = d;
        }
    }

    /// The failure-strain factor of cell `c` (1 when not carried).
    #[inline]
    pub fn failure_scale(&self, c: usize) -> f64 {
        if self.damage {
            self.failure_scale[c]
        } else {
            1.0
        }
    }

    /// Set the failure-strain factor of cell `c` (nothing when not
    /// carried).
    #[inline]
    pub fn set_failure_scale(&mut self, c: usize, f: f64) {
        if self.damage {
            self.failure_scale[c] = f;
        }
    }

    fn commit(&mut self) {
        std::mem::swap(&mut self.stress_xx_0, &mut self.stress_xx_1);
        std::mem::swap(&mut self.stress_yy_0, &mut self.stress_yy_1);
        std::mem::swap(&mut self.stress_xy_0, &mut self.stress_xy_1);
        std::mem::swap(&mut self.eps_p_0, &mut self.eps_p_1);
        std::mem::swap(&mut self.hardening_0, &mut self.hardening_1);
        std::mem::swap(&mut self.damage_0, &mut self.damage_1);
    }
}

/// Cell fields of a patch.
#[derive(Clone, Debug, Default)]
pub struct CellFields {
    /// Material index per cell.
    pub material: Vec<u16>,
    /// Cell mass (constant through a Lagrange step).
    pub mass: Vec<f64>,
    /// Volume at n.
    pub volume_0: Vec<f64>,
    /// Volume at the predictor / n+1.
    pub volume_1: Vec<f64>,
    /// Density at n.
    pub density_0: Vec<f64>,
    /// Density at the predictor / n+1.
    pub density_1: Vec<f64>,
    /// Specific internal energy at n.
    pub energy_0: Vec<f64>,
    /// Specific internal energy at the predictor / n+1.
    pub energy_1: Vec<f64>,
    /// Pressure at n.
    pub pressure_0: Vec<f64>,
    /// Pressure at the predictor / n+1.
    pub pressure_1: Vec<f64>,
    /// Longitudinal sound speed at n.
    pub sound_speed_0: Vec<f64>,
    /// Longitudinal sound speed at the predictor / n+1.
    pub sound_speed_1: Vec<f64>,
    /// Strength fields, when a material has strength.
    pub strength: Option<StrengthFields>,
    /// Volume a cell covered by a finer level carries beyond its quadrilateral:
    /// the fine cells' total volume minus the coarse quad's (eq. 21 with the
    /// volume consistency condition, see `amr::interlevel::coarsen_level`).
    /// Constant between synchronisations; empty on a level no finer level
    /// covers, zero on leaf cells.
    pub volume_defect: Vec<f64>,
}

impl CellFields {
    fn new(len: usize, carried: Carried) -> Self {
        let z = || vec![0.0; len];
        Self {
            material: vec![0; len],
            mass: z(),
            volume_0: z(),
            volume_1: z(),
            density_0: z(),
            density_1: z(),
            energy_0: z(),
            energy_1: z(),
            pressure_0: z(),
            pressure_1: z(),
            sound_speed_0: z(),
            sound_speed_1: z(),
            strength: carried
                .strength()
                .then(|| StrengthFields::new(len, carried.damage())),
            volume_defect: Vec::new(),
        }
    }

    /// The time-level-n array of a cell field, `None` when the patch does not
    /// carry it.
    pub fn get(&self, f: CellField) -> Option<&Vec<f64>> {
        let s = self.strength.as_ref();
        match f {
            CellField::Mass => Some(&self.mass),
            CellField::Volume => Some(&self.volume_0),
            CellField::Density => Some(&self.density_0),
            CellField::Energy => Some(&self.energy_0),
            CellField::Pressure => Some(&self.pressure_0),
            CellField::SoundSpeed => Some(&self.sound_speed_0),
            CellField::StressXx => s.map(|s| &s.stress_xx_0),
            CellField::StressYy => s.map(|s| &s.stress_yy_0),
            CellField::StressXy => s.map(|s| &s.stress_xy_0),
            CellField::EpsP => s.map(|s| &s.eps_p_0),
            CellField::Damage => s.filter(|s| s.damage).map(|s| &s.damage_0),
        }
    }

    /// The time-level-n array of a cell field, mutably.
    pub fn get_mut(&mut self, f: CellField) -> Option<&mut Vec<f64>> {
        let s = self.strength.as_mut();
        match f {
            CellField::Mass => Some(&mut self.mass),
            CellField::Volume => Some(&mut self.volume_0),
            CellField::Density => Some(&mut self.density_0),
            CellField::Energy => Some(&mut self.energy_0),
            CellField::Pressure => Some(&mut self.pressure_0),
            CellField::SoundSpeed => Some(&mut self.sound_speed_0),
            CellField::StressXx => s.map(|s| &mut s.stress_xx_0),
            CellField::StressYy => s.map(|s| &mut s.stress_yy_0),
            CellField::StressXy => s.map(|s| &mut s.stress_xy_0),
            CellField::EpsP => s.map(|s| &mut s.eps_p_0),
            CellField::Damage => s.filter(|s| s.damage).map(|s| &mut s.damage_0),
        }
    }

    /// The cell state at time level n: mass, volume, density, energy,
    /// pressure, sound speed.
    pub fn state(&self) -> [&Vec<f64>; 6] {
        [
            &self.mass,
            &self.volume_0,
            &self.density_0,
            &self.energy_0,
            &self.pressure_0,
            &self.sound_speed_0,
        ]
    }

    /// [`CellFields::state`], mutably.
    pub fn state_mut(&mut self) -> [&mut Vec<f64>; 6] {
        [
            &mut self.mass,
            &mut self.volume_0,
            &mut self.density_0,
            &mut self.energy_0,
            &mut self.pressure_0,
            &mut self.sound_speed_0,
        ]
    }

    /// Swap time levels: n+1 becomes n.
    pub fn commit(&mut self) {
        std::mem::swap(&mut self.volume_0, &mut self.volume_1);
        std::mem::swap(&mut self.density_0, &mut self.density_1);
        std::mem::swap(&mut self.energy_0, &mut self.energy_1);
        std::mem::swap(&mut self.pressure_0, &mut self.pressure_1);
        std::mem::swap(&mut self.sound_speed_0, &mut self.sound_speed_1);
        if let Some(s) = self.strength.as_mut() {
            s.commit();
        }
    }
}

/// A copy of a patch's state at time level n (positions, velocities, every
/// cell field and the cell masses), to restore a hierarchy after a failed
/// step. Copying into an existing one reuses its storage.
#[derive(Clone, Debug, Default)]
pub struct PatchState {
    node: [Vec<f64>; 4],
    cell: [Vec<f64>; 6],
    strength: [Vec<f64>; 6],
    material: Vec<u16>,
    defect: Vec<f64>,
}

impl PatchState {
    /// Copy the state of `p` into `self`.
    pub fn capture(&mut self, p: &Patch) {
        for (d, s) in self.node.iter_mut().zip(p.node.state()) {
            d.clone_from(s);
        }
        let c = &p.cell;
        for (d, s) in self.cell.iter_mut().zip(c.state()) {
            d.clone_from(s);
        }
        if let Some(st) = &c.strength {
            for (d, s) in self.strength.iter_mut().zip(st.state()) {
                d.clone_from(s);
            }
        }
        self.material.clone_from(&c.material);
        self.defect.clone_from(&c.volume_defect);
    }

    /// Put the captured state back into `p` (the same patch layout).
    pub fn restore(&self, p: &mut Patch) {
        for (s, d) in self.node.iter().zip(p.node.state_mut()) {
            d.clone_from(s);
        }
        let c = &mut p.cell;
        for (s, d) in self.cell.iter().zip(c.state_mut()) {
            d.clone_from(s);
        }
        if let Some(st) = c.strength.as_mut() {
            for (s, d) in self.strength.iter().zip(st.state_mut()) {
                d.clone_from(s);
            }
        }
        c.material.clone_from(&self.material);
        c.volume_defect.clone_from(&self.defect);
    }
}

/// A run of interior cells of one row that share a material.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MaterialRun {
    /// Local row.
    pub j: isize,
    /// First local cell.
    pub i0: isize,
    /// Last local cell (inclusive).
    pub i1: isize,
    /// Material index.
    pub material: u16,
}

/// One patch of a level.
#[derive(Clone, Debug)]
pub struct Patch {
    /// Interior cells, in the level's index space.
    pub cells: IBox<2>,
    /// Storage extent.
    pub ext: Extent,
    /// Cells (local) whose corner forces and masses act on this patch's nodes:
    /// the interior plus the ghost cells that lie inside the domain (or across a
    /// periodic boundary). Ghost cells beyond a physical boundary do not act.
    pub active: LocalBox,
    /// Cells of `active` that do not act after all (ghosts that no patch of the
    /// level covers: beyond a physical face, or across a coarse–fine interface);
    /// their corner forces are zeroed after each force pass.
    pub inactive: Vec<usize>,
    /// Per cell (storage index): whether it acts on this patch's nodes.
    pub acts: Vec<bool>,
    /// Per cell (storage index): whether no finer level covers it (a leaf of
    /// the composite solution) and it acts on this patch's nodes; empty when
    /// every cell is a leaf (no finer level over this patch).
    pub leaf: Vec<bool>,
    /// The active cells the Lagrange step computes, as disjoint boxes, when a
    /// finer level covers cells of this patch more than one cell deep: those
    /// cells are left out, since the synchronisation after every step replaces
    /// them and nothing the finer level or the uncovered cells read within the
    /// step depends on them (see [`crate::amr::regrid::mark_leaves`]). `None`:
    /// the whole `active` box.
    pub compute: Option<Vec<LocalBox>>,
    /// Nodes (storage indices) of the left-out cells: over a step they move
    /// with their velocity at its start, so the computed cells beside them keep
    /// sane shapes; the synchronisation then injects their state.
    pub frozen: Vec<usize>,
    /// Per cell (storage index): a left-out cell, whose coarsening a
    /// synchronisation inside the coarser level's step may leave out (nothing
    /// reads it before the one that ends that step). Empty: none.
    pub sync_skip_cells: Vec<bool>,
    /// Per node (storage index): a node every cell around it lies three or
    /// more cells deep under the finer level, beyond what the computed cells'
    /// edge limiters read, whose injection such a synchronisation may leave
    /// out. Empty: none.
    pub sync_skip_nodes: Vec<bool>,
    /// Nodes on a coarse–fine interface (storage indices): their motion is
    /// prescribed by the coarser level (paper §4.3).
    pub interface: Vec<usize>,
    /// Per node (storage index): whether this patch owns it for sums over nodes
    /// (each node of the level is owned by exactly one patch: the first that
    /// holds it; periodic images are not owned).
    pub owned: Vec<bool>,
    /// Node fields.
    pub node: NodeFields,
    /// Cell fields.
    pub cell: CellFields,
    /// Material runs over the interior cells, row by row.
    pub runs: Vec<MaterialRun>,
}

impl Patch {
    /// A patch over `cells` with `ng` ghost layers and zeroed fields, with
    /// the optional fields `carried` says (`true`: all of them).
    pub fn new(cells: IBox<2>, ng: usize, carried: impl Into<Carried>) -> Self {
        Self::with_fields(cells, ng, carried.into(), true)
    }

    /// A patch over `cells` without field storage (one another process
    /// owns: see [`Patch::release`]).
    pub fn shell(cells: IBox<2>, ng: usize, carried: impl Into<Carried>) -> Self {
        Self::with_fields(cells, ng, carried.into(), false)
    }

    fn with_fields(cells: IBox<2>, ng: usize, carried: Carried, fields: bool) -> Self {
        let ext = Extent {
            nx: cells.len(0) as usize,
            ny: cells.len(1) as usize,
            ng,
        };
        let (nx, ny) = (ext.nx as isize, ext.ny as isize);
        Self {
            cells,
            ext,
            active: LocalBox {
                i0: 0,
                i1: nx - 1,
                j0: 0,
                j1: ny - 1,
            },
            inactive: Vec::new(),
            acts: Vec::new(),
            interface: Vec::new(),
            compute: None,
            frozen: Vec::new(),
            sync_skip_cells: Vec::new(),
            sync_skip_nodes: Vec::new(),
            leaf: Vec::new(),
            owned: Vec::new(),
            node: NodeFields::new(if fields { ext.node_len() } else { 0 }),
            cell: CellFields::new(if fields { ext.cell_len() } else { 0 }, carried),
            runs: Vec::new(),
        }
    }

    /// Drop the field storage (this process does not own the patch: its
    /// box, extent and masks stay, as every process holds them; a read of
    /// a field is then out of bounds, never a stale value).
    pub fn release(&mut self) {
        let carried = self.carried();
        self.node = NodeFields::new(0);
        self.cell = CellFields::new(0, carried);
        self.runs = Vec::new();
    }

    /// The optional fields the patch carries.
    pub fn carried(&self) -> Carried {
        match &self.cell.strength {
            None => Carried::Fluid,
            Some(s) if s.damage => Carried::Failure,
            Some(_) => Carried::Strength,
        }
    }

    /// Whether the patch holds its fields (see [`Patch::release`]).
    pub fn holds_fields(&self) -> bool {
        !self.node.x_0.is_empty()
    }

    /// Level index of local cell `(i, j)`.
    #[inline]
    pub fn global(&self, i: isize, j: isize) -> [i64; 2] {
        [self.cells.lo[0] + i as i64, self.cells.lo[1] + j as i64]
    }

    /// Local index of level cell (or node) index `g`.
    #[inline]
    pub fn local(&self, g: [i64; 2]) -> (isize, isize) {
        (
            (g[0] - self.cells.lo[0]) as isize,
            (g[1] - self.cells.lo[1]) as isize,
        )
    }

    /// Whether this patch owns local node (i, j).
    #[inline]
    pub fn owns(&self, i: isize, j: isize) -> bool {
        self.owned
            .get(self.ext.node(i, j))
            .copied()
            .unwrap_or(false)
    }

    /// Number of interior cells.
    pub fn num_cells(&self) -> usize {
        self.ext.nx * self.ext.ny
    }

    /// The corner velocities of the `len` cells of row `j` from column `i0`.
    #[inline]
    pub fn row_corners(&self, i0: isize, j: isize, len: usize) -> RowCorners<'_> {
        let (s, n) = (self.ext.node(i0, j), self.ext.node_stride());
        let (u, v) = (&self.node.u_0, &self.node.v_0);
        RowCorners {
            us: &u[s..=s + len],
            vs: &v[s..=s + len],
            un: &u[s + n..=s + n + len],
            vn: &v[s + n..=s + n + len],
        }
    }

    /// Number of interior cells the Lagrange step computes (`compute`).
    pub fn num_computed_cells(&self) -> usize {
        let (nx, ny) = (self.ext.nx as isize, self.ext.ny as isize);
        match &self.compute {
            None => self.num_cells(),
            Some(boxes) => boxes
                .iter()
                .map(|b| {
                    let di = b.i1.min(nx - 1) - b.i0.max(0) + 1;
                    let dj = b.j1.min(ny - 1) - b.j0.max(0) + 1;
                    (di.max(0) * dj.max(0)) as usize
                })
                .sum(),
        }
    }

    /// Rebuild the material runs from the material array.
    pub fn rebuild_runs(&mut self) {
        self.runs.clear();
        for j in 0..self.ext.ny as isize {
            let mut i0 = 0isize;
            let mut mat = self.cell.material[self.ext.cell(0, j)];
            for i in 1..self.ext.nx as isize {
                let m = self.cell.material[self.ext.cell(i, j)];
                if m != mat {
                    self.runs.push(MaterialRun {
                        j,
                        i0,
                        i1: i - 1,
                        material: mat,
                    });
                    i0 = i;
                    mat = m;
                }
            }
            self.runs.push(MaterialRun {
                j,
                i0,
                i1: self.ext.nx as isize - 1,
                material: mat,
            });
        }
    }
}

/// A patch over `cells` with two ghost layers whose interior cells hold
/// energy 1000 i + j and whose nodes sit at x = i, y = j (level indices), so
/// a test can see where a copied or mirrored value came from.
#[cfg(test)]
pub fn with_global_index(cells: IBox<2>) -> Patch {
    let mut p = Patch::new(cells, 2, false);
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extent_indexing_is_consistent() {
        let e = Extent {
            nx: 3,
            ny: 2,
            ng: 2,
        };
        assert_eq!(e.cell(-2, -2), 0);
        assert_eq!(e.cell(0, 0), 2 + 2 * 7);
        assert_eq!(e.node(-2, -2), 0);
        assert_eq!(e.cell_len(), 7 * 6);
        assert_eq!(e.node_len(), 8 * 7);
        let [sw, se, ne, nw] = e.cell_nodes(1, 1);
        assert_eq!(sw, e.node(1, 1));
        assert_eq!(se, e.node(2, 1));
        assert_eq!(ne, e.node(2, 2));
        assert_eq!(nw, e.node(1, 2));
        assert_eq!(e.node_ij(e.node(-2, 3)), (-2, 3));
    }

    #[test]
    fn runs_split_rows_by_material() {
        let mut p = Patch::new(IBox::new([0, 0], [3, 1]), 2, false);
        for i in [2, 3] {
            let c = p.ext.cell(i, 1);
            p.cell.material[c] = 1;
        }
        p.rebuild_runs();
        assert_eq!(p.runs.len(), 3);
        assert_eq!(
            p.runs[1],
            MaterialRun {
                j: 1,
                i0: 0,
                i1: 1,
                material: 0
            }
        );
        assert_eq!(
            p.runs[2],
            MaterialRun {
                j: 1,
                i0: 2,
                i1: 3,
                material: 1
            }
        );
    }
}
