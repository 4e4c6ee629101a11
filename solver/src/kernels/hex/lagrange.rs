//! The Lagrange step of one 3D block of hexahedra: the
//! paper's time-centred predictor–corrector (§3, steps 1–18) with pressure,
//! artificial viscosity, hourglass filter and, for solids, the deviatoric
//! stress (Hooke's law with the Jaumann rotation and the radial return, eq.
//! 7–8, all six components).
//!
//! ```text
//! predictor:  q, hourglass at n (edge viscosity, FB filter)
//!             F(n) = −σⁿ·B(xⁿ) + F_q + F_hg        corner forces
//!             uᵖ = uⁿ + Δt ΣF(n)/m̃, walls           accelerate
//!             xᵖ = xⁿ + ½Δt(uⁿ + uᵖ)
//!             Vᵖ, ρᵖ, eᵖ (compatible), sᵖ, εpᵖ, Pᵖ   cells (steps 4–9)
//! corrector:  F̄ = ½(F(n) + F(p)), q kept at n      (step 10)
//!             uⁿ⁺¹, xⁿ⁺¹, Vⁿ⁺¹, ρ, e, s, εp, P, c     (steps 11–18)
//!             stable Δt per cell
//! ```
//!
//! Energy is compatible as in 2D: a cell's m Δe is minus the work of its own
//! corner forces on the time-centred velocities of its corners, the very
//! forces that moved the nodes, so kinetic plus internal energy is conserved
//! to round-off in a closed block (walls and free faces do no work; a
//! moving face's work is tallied). Both
//! stages start from time level n and write only level n+1 arrays, so a
//! failed step leaves the last good state untouched.
//!
//! Boundaries: every face is a wall (zero normal velocity, slip; also a
//! symmetry plane), fixed (clamped), a piston (a prescribed normal velocity,
//! slip; constant or from a velocity table read at the step's end, released
//! by `after = "free"`), a drive of any one velocity component from a table
//! (a shear drive when tangential), optionally a grip holding the other two
//! at zero, or free (no traction); node loads prescribe single
//! nodes' velocities for a time. Ghost nodes beyond the level's faces are
//! mirror images (paper §3) and feed only the viscosity limiter.
//!
//! A block is its whole level or one of several ([`Placement`]): beyond a
//! face it shares with another block ([`Face::Interior`]) its ghosts are
//! copied from that block between the step's stages ([`Block::predict_nodes`],
//! [`Block::predict_cells`], [`Block::correct`], [`Block::finish`]; the
//! driver is `amr::hex_level`), and the predictor computes the first layer
//! of cells beyond it as the neighbour does, so every node sums the corner
//! forces of all its cells in the same order as in one block: the fields of
//! a level are the same bits for any cut into blocks.
//!
//! Johnson–Cook damage (eq. 9–10, with the seeded scatter of the failure
//! strain hashed from the 3D cell index) and failure (eq. 11) follow each
//! stress update as in 2D, and Johnson–Cook's thermal softening reads the
//! temperature from the new energy when the material has a thermal model.
//! Not yet here (the 3D issue's next steps): the row-vectorised
//! form of the 2D kernels (this one runs cell by cell, planes in parallel).

use super::extent::Extent3;
use super::geometry::{
    Hex, corner_jacobians, corner_vectors, hex_volume, largest_section2, mid_sections,
    velocity_gradient,
};
use super::hourglass::cell_hourglass;
use super::viscosity::{EDGES, EdgeJump3, NodeValues3, cell_viscosity};
use crate::bc::VelocityTable;
use crate::kernels::quad::lagrange::timestep::stable_step;
use crate::kernels::quad::lagrange::viscosity::ViscosityCoefficients;
use crate::material::deviator3::{Deviator3, Rate3, trial_deviator3};
use crate::material::failure::failed;
use crate::material::strength::{FlowStress, StressUpdate, return_to_yield};
use crate::material::{EosModel, JcFailure, StrengthModel, Thermal};

/// What bounds a face of the block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Face {
    /// Zero normal velocity, free slip (a symmetry plane).
    Wall,
    /// No traction.
    Free,
    /// Normal velocity prescribed (into the block when positive), free slip.
    Piston(f64),
    /// Clamped: every velocity component zero.
    Fixed,
    /// Normal velocity (into the block when positive) from velocity table
    /// `n` of [`Block::tables`] at each step's end time; free once a table
    /// with `after = "free"` has ended.
    Table(usize),
    /// Velocity component `axis` (along +axis: the face's normal or a
    /// tangential component, a shear drive) from velocity table `table` at
    /// each step's end time; with `grip` the other two components are held
    /// at zero as well (a gripped end that cannot contract sideways). Free
    /// once a table with `after = "free"` has ended.
    Drive {
        /// Velocity table of [`Block::tables`].
        table: usize,
        /// The driven component (0, 1, 2 = x, y, z).
        axis: usize,
        /// Hold the other components at zero.
        grip: bool,
    },
    /// Another block of the same level lies beyond: the ghosts are copied
    /// from it (a same-level exchange), not mirrored, and the block computes
    /// the first layer of cells beyond as its neighbour does, so that its
    /// nodes on the face gather every adjacent cell's force.
    Interior,
    /// A [`Face::Drive`] as it acts in a step: component `axis` at `v`.
    Driven {
        /// The driven component.
        axis: usize,
        /// Its velocity (along +axis).
        v: f64,
        /// The other components held at zero.
        grip: bool,
    },
}

/// A node whose velocity is prescribed for a while (a point drive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeLoad {
    /// Local node.
    pub node: [isize; 3],
    /// Its velocity.
    pub velocity: [f64; 3],
    /// Time until which it holds (steps that start before it).
    pub until: f64,
    /// Whether its work counts in the block's boundary work (in a
    /// hierarchy, the load counts on the finest level whose interior holds
    /// the node).
    pub counts_work: bool,
}

impl Face {
    /// Whether the face prescribes the normal velocity.
    fn constrains(self) -> bool {
        !matches!(self, Face::Free)
    }
}

/// Numerical parameters of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Artificial viscosity.
    pub viscosity: ViscosityCoefficients,
    /// Hourglass coefficient κ.
    pub kappa: f64,
    /// CFL number of the next step's limit.
    pub cfl: f64,
}

impl Params {
    /// What a scene gets without `[viscosity]`, `[hourglass]` or `cfl`:
    /// c₁ = 0.5, c₂ = 1.0, κ = 0.1, CFL 0.5.
    pub const SCENE_DEFAULTS: Params = Params {
        viscosity: ViscosityCoefficients {
            linear: 0.5,
            quadratic: 1.0,
        },
        kappa: 0.1,
        cfl: 0.5,
    };
}

/// Why a step failed: the first bad cell in storage order and its value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// The cell's volume became zero or negative (the mesh tangled).
    NegativeVolume {
        /// Local cell.
        cell: [isize; 3],
        /// The volume reached.
        volume: f64,
    },
    /// A corner of the cell is inverted (a non-positive corner Jacobian,
    /// [`super::geometry::corner_jacobians`]): the mesh given is tangled.
    InvertedCorner {
        /// Local cell.
        cell: [isize; 3],
        /// Its corner.
        corner: usize,
        /// The Jacobian there.
        jacobian: f64,
    },
    /// The cell's energy or pressure became non-finite.
    NonFinite {
        /// Local cell.
        cell: [isize; 3],
        /// Its specific internal energy.
        energy: f64,
        /// Its pressure.
        pressure: f64,
    },
}

/// The stable step after the corrector and the cell that sets it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DtLimit3 {
    /// Largest stable step.
    pub dt: f64,
    /// Local cell that sets it.
    pub cell: [isize; 3],
}

/// Node fields at one time level: positions and velocities per direction.
#[derive(Clone, Debug, Default)]
pub struct Nodes {
    /// x, y, z.
    pub x: [Vec<f64>; 3],
    /// u, v, w.
    pub u: [Vec<f64>; 3],
}

impl Nodes {
    fn new(len: usize) -> Self {
        Self {
            x: std::array::from_fn(|_| vec![0.0; len]),
            u: std::array::from_fn(|_| vec![0.0; len]),
        }
    }

    /// The eight corners `n` (storage indices) as a hexahedron.
    #[inline(always)]
    pub fn hex(&self, n: &[usize; 8]) -> Hex {
        let mut p = [[0.0; 3]; 8];
        for a in 0..8 {
            let k = n[a];
            p[a] = [self.x[0][k], self.x[1][k], self.x[2][k]];
        }
        p
    }
}

/// Cell fields at one time level.
#[derive(Clone, Debug, Default)]
pub struct Cells {
    /// Volume.
    pub volume: Vec<f64>,
    /// Density.
    pub density: Vec<f64>,
    /// Specific internal energy.
    pub energy: Vec<f64>,
    /// Pressure.
    pub pressure: Vec<f64>,
    /// Sound speed.
    pub sound_speed: Vec<f64>,
}

impl Cells {
    fn new(len: usize) -> Self {
        Self {
            volume: vec![0.0; len],
            density: vec![0.0; len],
            energy: vec![0.0; len],
            pressure: vec![0.0; len],
            sound_speed: vec![0.0; len],
        }
    }
}

/// Deviatoric stress, plastic strain and the cached hardening of every cell
/// at one time level.
#[derive(Clone, Debug, Default)]
pub struct Stress {
    /// s_xx, s_yy, s_xy, s_yz, s_zx.
    pub s: [Vec<f64>; 5],
    /// Equivalent plastic strain εp.
    pub eps_p: Vec<f64>,
    /// Y_h(εp), cached.
    pub hardening: Vec<f64>,
    /// Johnson–Cook damage D (zero without a failure model).
    pub damage: Vec<f64>,
}

impl Stress {
    fn new(len: usize, hardening: f64) -> Self {
        Self {
            s: std::array::from_fn(|_| vec![0.0; len]),
            eps_p: vec![0.0; len],
            hardening: vec![hardening; len],
            damage: vec![0.0; len],
        }
    }

    #[inline(always)]
    fn get(&self, c: usize) -> Deviator3 {
        Deviator3 {
            xx: self.s[0][c],
            yy: self.s[1][c],
            xy: self.s[2][c],
            yz: self.s[3][c],
            zx: self.s[4][c],
        }
    }
}

/// F_a = −σ·B_a with σ = −P I + s.
#[inline(always)]
fn stress_force(p: f64, s: &Deviator3, b: &[f64; 3]) -> [f64; 3] {
    let m = s.matrix();
    std::array::from_fn(|i| p * b[i] - (m[i][0] * b[0] + m[i][1] * b[1] + m[i][2] * b[2]))
}

/// The laws of one material of a block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HexMaterial {
    /// Equation of state.
    pub eos: EosModel,
    /// Strength.
    pub strength: StrengthModel,
    /// Temperature model (Johnson–Cook's T*), if any.
    pub thermal: Option<Thermal>,
    /// Johnson–Cook damage and failure, if the material fails.
    pub failure: Option<JcFailure>,
}

impl HexMaterial {
    /// A material without temperature or failure.
    pub fn new(eos: EosModel, strength: StrengthModel) -> Self {
        Self {
            eos,
            strength,
            thermal: None,
            failure: None,
        }
    }
}

/// Where a block lies in its level: the level index of its first interior
/// cell and the level's cell counts (the mesh spacing is the level's box
/// over these, so every block computes a shared node's position alike).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Placement {
    /// Level index of the block's first interior cell.
    pub origin: [i64; 3],
    /// Cells of the level per direction.
    pub level: [usize; 3],
}

impl Placement {
    /// A block that is its whole level.
    pub fn whole(ext: Extent3) -> Self {
        Placement {
            origin: [0; 3],
            level: [ext.nx, ext.ny, ext.nz],
        }
    }

    /// The faces of a block of `ext` here in a level bounded by `faces`:
    /// the level's where the block reaches its boundary, else
    /// [`Face::Interior`].
    pub fn block_faces(&self, ext: Extent3, faces: [Face; 6]) -> [Face; 6] {
        let n = [ext.nx, ext.ny, ext.nz];
        std::array::from_fn(|f| {
            let d = f / 2;
            let edge = if f % 2 == 0 {
                self.origin[d] == 0
            } else {
                self.origin[d] + n[d] as i64 == self.level[d] as i64
            };
            if edge { faces[f] } else { Face::Interior }
        })
    }
}

/// One block of hexahedra, each cell of one of the block's materials, with
/// its step's scratch (so the step never allocates).
#[derive(Clone, Debug)]
pub struct Block {
    /// Storage extent.
    pub ext: Extent3,
    /// Index in the level of the block's first interior cell (zero for a
    /// block that is the whole level).
    pub origin: [i64; 3],
    /// The cells the predictor computes, inclusive local ranges per
    /// direction: the interior and, beyond each [`Face::Interior`], the
    /// first ghost layer.
    computed: [[isize; 2]; 3],
    /// The level's faces and cell counts: ghost nodes beyond the level's
    /// faces are mirrored wherever the block's storage reaches them.
    level: ([Face; 6], [usize; 3]),
    /// Faces x−, x+, y−, y+, z−, z+.
    pub faces: [Face; 6],
    /// The materials.
    pub materials: Vec<HexMaterial>,
    /// Each cell's material (an index into [`Block::materials`]).
    pub material: Vec<u16>,
    /// Failure-strain factor of each cell (the scatter; 1 without).
    pub failure_scale: Vec<f64>,
    /// Nodes at time level n.
    pub node: Nodes,
    /// Nodes at the stage's end (predicted, then n+1).
    pub node_1: Nodes,
    /// Nodal mass m̃ = Σ m_z / 8 over the adjacent cells (constant).
    pub node_mass: Vec<f64>,
    /// Cell mass (constant).
    pub mass: Vec<f64>,
    /// Cells at time level n.
    pub cell: Cells,
    /// Cells at the stage's end.
    pub cell_1: Cells,
    /// Stress at time level n (solids only).
    pub stress: Option<Stress>,
    /// Stress at the stage's end.
    pub stress_1: Option<Stress>,
    /// Work done on the block by its pistons and loads so far.
    pub boundary_work: f64,
    /// Whether the faces' work counts in `boundary_work` (a finer level of
    /// a hierarchy leaves it to the base level, whose nodes under it are
    /// synchronised with it).
    pub face_work: bool,
    /// Node loads.
    pub loads: Vec<NodeLoad>,
    /// Velocity tables of [`Face::Table`] faces.
    pub tables: Vec<VelocityTable>,
    /// The faces as they act in the current step (tables evaluated).
    active: [Face; 6],
    /// Time of level n.
    pub t: f64,
    /// Viscous and hourglass corner forces of the step (at n).
    visc: Vec<[[f64; 3]; 8]>,
    /// Corner forces of the stage: F(n), then in place ½(F(n) + F(p)).
    corner: Vec<[[f64; 3]; 8]>,
    qmax: Vec<f64>,
    /// Each cell's volume defect (empty: none): the volume a cell carries
    /// beyond its hexahedron's, set when a synchronisation makes a coarse
    /// cell stand for fine cells whose faces bend where its own are
    /// bilinear (eq. 21 with the volume of the fine cells); its density is
    /// then its mass over the hexahedron's volume plus the defect.
    pub defect: Vec<f64>,
    /// Nodes on a coarse–fine interface (storage index) and the velocity
    /// the coarser level prescribes for them at the step's end (paper
    /// §4.3); set by the hierarchy before each step, applied after the
    /// faces and loads in both stages, their work not counted (the coarser
    /// level accounts for it).
    pub interface: Vec<(usize, [f64; 3])>,
}

impl Block {
    /// A block of `ext` of one material on a uniform box mesh from `lo` to
    /// `hi`, filled by `init(centre) -> (density, specific internal energy,
    /// velocity)` at each cell centre (velocities: the mean of the adjacent
    /// cells' values at each node).
    pub fn uniform_box(
        ext: Extent3,
        lo: [f64; 3],
        hi: [f64; 3],
        faces: [Face; 6],
        eos: EosModel,
        strength: StrengthModel,
        init: impl Fn([f64; 3]) -> (f64, f64, [f64; 3]),
    ) -> Self {
        Self::materials_box(
            ext,
            lo,
            hi,
            faces,
            vec![HexMaterial::new(eos, strength)],
            |_, x| {
                let (rho, e, u) = init(x);
                (0, rho, e, u)
            },
        )
    }

    /// A block of `ext` on a uniform box mesh from `lo` to `hi` with these
    /// materials, filled by `init((i, j, k), centre) -> (material, density,
    /// specific internal energy, velocity)` for each cell (velocities: the mean
    /// of the adjacent cells' values at each node). Each failing cell's
    /// failure strain is scaled by its material's scatter, hashed from the
    /// material's index in `materials` and the cell's index.
    pub fn materials_box(
        ext: Extent3,
        lo: [f64; 3],
        hi: [f64; 3],
        faces: [Face; 6],
        materials: Vec<HexMaterial>,
        init: impl Fn([isize; 3], [f64; 3]) -> (usize, f64, f64, [f64; 3]),
    ) -> Self {
        Self::materials_box_in(Placement::whole(ext), ext, lo, hi, faces, materials, init)
    }

    /// [`Block::materials_box`] for a block at `place` of a level whose
    /// uniform mesh spans `lo` to `hi` and whose faces are `level_faces`
    /// (the block's faces between blocks are [`Face::Interior`]): `init`
    /// takes level cell indices, and the block initialises the first ghost
    /// layer beyond its interior faces too, so its face nodes sum the same
    /// masses as the neighbour's.
    pub fn materials_box_in(
        place: Placement,
        ext: Extent3,
        lo: [f64; 3],
        hi: [f64; 3],
        level_faces: [Face; 6],
        materials: Vec<HexMaterial>,
        init: impl Fn([isize; 3], [f64; 3]) -> (usize, f64, f64, [f64; 3]),
    ) -> Self {
        let faces = place.block_faces(ext, level_faces);
        let (nl, cl) = (ext.node_len(), ext.cell_len());
        let n = [ext.nx as isize, ext.ny as isize, ext.nz as isize];
        let computed = std::array::from_fn(|d| {
            [
                -((faces[2 * d] == Face::Interior) as isize),
                n[d] - 1 + (faces[2 * d + 1] == Face::Interior) as isize,
            ]
        });
        let stress = materials
            .iter()
            .any(|m| m.strength.has_stress())
            .then(|| Stress::new(cl, 0.0));
        let mut b = Block {
            ext,
            origin: place.origin,
            computed,
            level: (level_faces, place.level),
            faces,
            materials,
            material: vec![0; cl],
            failure_scale: vec![1.0; cl],
            stress_1: stress.clone(),
            stress,
            boundary_work: 0.0,
            face_work: true,
            loads: Vec::new(),
            tables: Vec::new(),
            active: faces,
            t: 0.0,
            node: Nodes::new(nl),
            node_1: Nodes::new(nl),
            node_mass: vec![0.0; nl],
            mass: vec![0.0; cl],
            cell: Cells::new(cl),
            cell_1: Cells::new(cl),
            visc: vec![[[0.0; 3]; 8]; cl],
            corner: vec![[[0.0; 3]; 8]; cl],
            qmax: vec![0.0; cl],
            defect: Vec::new(),
            interface: Vec::new(),
        };
        b.active = b.resolve(0.0);
        let h: [f64; 3] = std::array::from_fn(|d| (hi[d] - lo[d]) / place.level[d] as f64);
        let g = ext.ng as isize;
        for k in -g..=ext.nz as isize + g {
            for j in -g..=ext.ny as isize + g {
                for i in -g..=ext.nx as isize + g {
                    let m = ext.node(i, j, k);
                    let ijk = b.global([i, j, k]);
                    for d in 0..3 {
                        b.node.x[d][m] = lo[d] + ijk[d] as f64 * h[d];
                    }
                }
            }
        }
        let mut vel_sum = [vec![0.0; nl], vec![0.0; nl], vec![0.0; nl]];
        let mut count = vec![0u32; nl];
        for (i, j, k) in b.computed_cells() {
            let c = ext.cell(i, j, k);
            let nodes = ext.cell_nodes(i, j, k);
            let p = b.node.hex(&nodes);
            let centre: [f64; 3] =
                std::array::from_fn(|d| p.iter().map(|q| q[d]).sum::<f64>() / 8.0);
            let (mat, rho, e, u) = init(b.global([i, j, k]), centre);
            let v = hex_volume(&p);
            b.material[c] = mat as u16;
            b.cell.volume[c] = v;
            b.cell.density[c] = rho;
            b.cell.energy[c] = e;
            b.mass[c] = rho * v;
            for &m in &nodes {
                b.node_mass[m] += rho * v / 8.0;
                for d in 0..3 {
                    vel_sum[d][m] += u[d];
                }
                count[m] += 1;
            }
        }
        for m in 0..nl {
            if count[m] > 0 {
                for d in 0..3 {
                    b.node.u[d][m] = vel_sum[d][m] / count[m] as f64;
                }
            }
        }
        for (i, j, k) in b.computed_cells() {
            let c = ext.cell(i, j, k);
            let m = b.materials[b.material[c] as usize];
            let rho = b.cell.density[c];
            let st = m.eos.state(rho, b.cell.energy[c]);
            b.cell.pressure[c] = st.pressure;
            let shear = 4.0 * m.strength.shear_modulus() / (3.0 * rho);
            b.cell.sound_speed[c] = (st.sound_speed2 + shear).sqrt();
            if let Some(s) = b.stress.as_mut() {
                s.hardening[c] = m.strength.hardening(0.0);
            }
            if let Some(f) = m.failure {
                b.failure_scale[c] = f.factor(
                    b.material[c] as usize,
                    b.global([i, j, k]).map(|v| v as i64),
                );
            }
        }
        b.stress_1.clone_from(&b.stress);
        for (i, j, k) in b.owned_nodes() {
            let m = ext.node(i, j, k);
            for (d, v) in prescribed(b.ext, &b.active, [i, j, k])
                .into_iter()
                .enumerate()
            {
                if let Some(v) = v {
                    b.node.u[d][m] = v;
                }
            }
        }
        b
    }

    /// A block another rank owns: its extent, place and faces, no fields.
    pub fn shell(place: Placement, ext: Extent3, level_faces: [Face; 6]) -> Self {
        let faces = place.block_faces(ext, level_faces);
        Block {
            ext,
            origin: place.origin,
            computed: [[0, -1]; 3],
            level: (level_faces, place.level),
            faces,
            materials: Vec::new(),
            material: Vec::new(),
            failure_scale: Vec::new(),
            node: Nodes::default(),
            node_1: Nodes::default(),
            node_mass: Vec::new(),
            mass: Vec::new(),
            cell: Cells::default(),
            cell_1: Cells::default(),
            stress: None,
            stress_1: None,
            boundary_work: 0.0,
            face_work: true,
            loads: Vec::new(),
            tables: Vec::new(),
            active: faces,
            t: 0.0,
            visc: Vec::new(),
            corner: Vec::new(),
            qmax: Vec::new(),
            defect: Vec::new(),
            interface: Vec::new(),
        }
    }

    /// The block (of one material) with a temperature model and
    /// Johnson–Cook damage and failure; each cell's failure strain scaled by
    /// the scatter's factor for material `material` and the cell's index.
    pub fn with_failure(
        mut self,
        thermal: Option<Thermal>,
        failure: Option<JcFailure>,
        material: usize,
    ) -> Self {
        for m in &mut self.materials {
            m.thermal = thermal;
            m.failure = failure;
        }
        if let Some(f) = failure {
            for (i, j, k) in self.computed_cells() {
                let c = self.ext.cell(i, j, k);
                self.failure_scale[c] =
                    f.factor(material, self.global([i, j, k]).map(|v| v as i64));
            }
        }
        self
    }

    /// Whether any material of the block fails.
    pub fn fails(&self) -> bool {
        self.materials.iter().any(|m| m.failure.is_some())
    }

    /// The faces as they act at time `t`: tables evaluated into pistons, or
    /// free once ended with `after = "free"` (a table index without a table
    /// counts as free).
    fn resolve(&self, t: f64) -> [Face; 6] {
        let value = |n: usize| self.tables.get(n).and_then(|tab| tab.value(t));
        self.faces.map(|f| match f {
            Face::Table(n) => value(n).map_or(Face::Free, Face::Piston),
            Face::Drive { table, axis, grip } => {
                value(table).map_or(Face::Free, |v| Face::Driven { axis, v, grip })
            }
            other => other,
        })
    }

    /// The block with the velocity tables its [`Face::Table`] faces read;
    /// the driven nodes take the tables' values at the current time.
    pub fn with_tables(mut self, tables: Vec<VelocityTable>) -> Self {
        self.tables = tables;
        self.active = self.resolve(self.t);
        for (i, j, k) in self.owned_nodes() {
            let m = self.ext.node(i, j, k);
            for (d, v) in prescribed(self.ext, &self.active, [i, j, k])
                .into_iter()
                .enumerate()
            {
                if let Some(v) = v {
                    self.node.u[d][m] = v;
                }
            }
        }
        self
    }

    /// Check the mesh at level n: every corner Jacobian of every interior
    /// cell positive; else the first inverted corner in storage order.
    pub fn check_mesh(&self) -> Result<(), Fault> {
        for (i, j, k) in self.interior() {
            let p = self.node.hex(&self.ext.cell_nodes(i, j, k));
            let jac = corner_jacobians(&p);
            if let Some(corner) = (0..8).find(|&a| !(jac[a] > 0.0)) {
                return Err(Fault::InvertedCorner {
                    cell: [i, j, k],
                    corner,
                    jacobian: jac[corner],
                });
            }
        }
        Ok(())
    }

    /// Set every owned node's velocity from its position, `u = f(x)`, then
    /// the walls' and pistons' normal velocities.
    pub fn set_node_velocities(&mut self, f: impl Fn([f64; 3]) -> [f64; 3]) {
        self.set_node_velocities_at(|_, x| f(x));
    }

    /// Set every owned node's velocity from its level index and position,
    /// `u = f((i, j, k), x)`, then the walls' and pistons' normal velocities.
    pub fn set_node_velocities_at(&mut self, f: impl Fn([isize; 3], [f64; 3]) -> [f64; 3]) {
        for (i, j, k) in self.owned_nodes() {
            let m = self.ext.node(i, j, k);
            let u = f(self.global([i, j, k]), [0, 1, 2].map(|d| self.node.x[d][m]));
            for (d, v) in prescribed(self.ext, &self.active, [i, j, k])
                .into_iter()
                .enumerate()
            {
                self.node.u[d][m] = v.unwrap_or(u[d]);
            }
        }
    }

    /// The faces of the level the block belongs to (x−, x+, y−, y+, z−, z+)
    /// and the level's cell counts.
    pub fn level_bounds(&self) -> ([Face; 6], [usize; 3]) {
        self.level
    }

    /// The velocity components faces prescribe at local node `ijk` in the
    /// current step (walls, pistons, clamps, drives; `None` where free).
    pub fn prescribed_at(&self, ijk: [isize; 3]) -> [Option<f64>; 3] {
        prescribed(self.ext, &self.active, ijk)
    }

    /// Nodal masses m̃ = Σ m_z / 8 from the cell masses, over the cells the
    /// block computes, in the order the block was built with (a remap
    /// changes the cell masses).
    pub fn update_node_mass(&mut self) {
        self.node_mass.fill(0.0);
        for (i, j, k) in self.computed_cells() {
            let c = self.ext.cell(i, j, k);
            let m = self.mass[c] / 8.0;
            for n in self.ext.cell_nodes(i, j, k) {
                self.node_mass[n] += m;
            }
        }
    }

    /// Interior cells `(i, j, k)`, x fastest.
    pub fn interior(&self) -> impl Iterator<Item = (isize, isize, isize)> + use<> {
        let e = self.ext;
        (0..e.nz as isize).flat_map(move |k| {
            (0..e.ny as isize).flat_map(move |j| (0..e.nx as isize).map(move |i| (i, j, k)))
        })
    }

    /// Owned nodes `(i, j, k)` (interior and boundary), x fastest.
    pub fn owned_nodes(&self) -> impl Iterator<Item = (isize, isize, isize)> + use<> {
        let e = self.ext;
        (0..=e.nz as isize).flat_map(move |k| {
            (0..=e.ny as isize).flat_map(move |j| (0..=e.nx as isize).map(move |i| (i, j, k)))
        })
    }

    /// The cells the predictor computes (the interior and the first ghost
    /// layer beyond each interior face), x fastest.
    pub fn computed_cells(&self) -> impl Iterator<Item = (isize, isize, isize)> + use<> {
        let [ci, cj, ck] = self.computed;
        (ck[0]..=ck[1]).flat_map(move |k| {
            (cj[0]..=cj[1]).flat_map(move |j| (ci[0]..=ci[1]).map(move |i| (i, j, k)))
        })
    }

    /// Level index of local index `ijk` (cell or node).
    #[inline]
    pub fn global(&self, ijk: [isize; 3]) -> [isize; 3] {
        std::array::from_fn(|d| self.origin[d] as isize + ijk[d])
    }

    /// Whether the block counts owned node `(i, j, k)` in the level's sums:
    /// a node on an interior face between blocks is counted by the block on
    /// its high side only, so each node of the level is counted once.
    #[inline]
    pub fn counts_node(&self, i: isize, j: isize, k: isize) -> bool {
        let e = self.ext;
        let top = |d: usize, at: isize, n: usize| {
            at < n as isize || self.faces[2 * d + 1] != Face::Interior
        };
        top(0, i, e.nx) && top(1, j, e.ny) && top(2, k, e.nz)
    }

    /// Mirror the first ghost layer of nodes at level n beyond every face
    /// of the level the block's storage reaches: positions point-reflected
    /// through the boundary node, velocities copied (free) or with the
    /// normal part of the velocity relative to the boundary node reversed
    /// (wall). Directions in turn, over the whole width of the others, so
    /// edges and corners reflect twice.
    pub(crate) fn fill_ghost_nodes(&mut self) {
        let e = self.ext;
        let g = e.ng as isize;
        let n = [e.nx as isize, e.ny as isize, e.nz as isize];
        let (faces, level) = self.level;
        for d in 0..3 {
            let (a, b) = ((d + 1) % 3, (d + 2) % 3);
            for side in 0..2 {
                // The declared face decides the mirror rule (a driven face
                // keeps reflecting after its table releases it, as in 2D).
                let face = faces[2 * d + side];
                let wall = face.constrains();
                let clamp = face == Face::Fixed;
                // The level's face, in the block's local index.
                let o = self.origin[d] as isize;
                let (bnd, step) = if side == 0 {
                    (-o, -1)
                } else {
                    (level[d] as isize - o, 1)
                };
                let reach = -g..=n[d] + g;
                if !(reach.contains(&(bnd + step)) && reach.contains(&(bnd - step))) {
                    continue;
                }
                for s in -g..=n[b] + g {
                    for r in -g..=n[a] + g {
                        let at = |t: isize| {
                            let mut ijk = [0; 3];
                            ijk[d] = t;
                            ijk[a] = r;
                            ijk[b] = s;
                            e.node(ijk[0], ijk[1], ijk[2])
                        };
                        let (kb, km, kg) = (at(bnd), at(bnd - step), at(bnd + step));
                        let xb = [0, 1, 2].map(|c| self.node.x[c][kb]);
                        let xm = [0, 1, 2].map(|c| self.node.x[c][km]);
                        let ub = [0, 1, 2].map(|c| self.node.u[c][kb]);
                        let um = [0, 1, 2].map(|c| self.node.u[c][km]);
                        let mut ug = um;
                        if clamp {
                            ug = [0, 1, 2].map(|c| 2.0 * ub[c] - um[c]);
                        } else if wall {
                            let nv = [0, 1, 2].map(|c| xb[c] - xm[c]);
                            let l = (nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]).sqrt();
                            if l > 0.0 {
                                let nv = nv.map(|c| c / l);
                                let rel = (0..3).map(|c| (um[c] - ub[c]) * nv[c]).sum::<f64>();
                                ug = [0, 1, 2].map(|c| um[c] - 2.0 * rel * nv[c]);
                            }
                        }
                        for c in 0..3 {
                            self.node.x[c][kg] = 2.0 * xb[c] - xm[c];
                            self.node.u[c][kg] = ug[c];
                        }
                    }
                }
            }
        }
    }

    /// Total kinetic and internal energy of the block.
    pub fn energies(&self) -> (f64, f64) {
        let mut ke = 0.0;
        for (i, j, k) in self.owned_nodes() {
            if !self.counts_node(i, j, k) {
                continue;
            }
            let m = self.ext.node(i, j, k);
            let u2: f64 = (0..3).map(|d| self.node.u[d][m] * self.node.u[d][m]).sum();
            ke += 0.5 * self.node_mass[m] * u2;
        }
        let mut ie = 0.0;
        for (i, j, k) in self.interior() {
            let c = self.ext.cell(i, j, k);
            ie += self.mass[c] * self.cell.energy[c];
        }
        (ke, ie)
    }

    /// Total mass of the cells.
    pub fn total_mass(&self) -> f64 {
        self.interior()
            .map(|(i, j, k)| self.mass[self.ext.cell(i, j, k)])
            .sum()
    }

    /// The stable step of the current state (no viscosity yet): the
    /// sound-speed limit, for the first step.
    pub fn initial_dt(&self, cfl: f64) -> f64 {
        let mut dt = f64::INFINITY;
        for (i, j, k) in self.interior() {
            let c = self.ext.cell(i, j, k);
            let p = self.node.hex(&self.ext.cell_nodes(i, j, k));
            let cs = self.cell.sound_speed[c];
            if cs > 0.0 {
                dt = dt.min(cfl * hex_volume(&p) / (largest_section2(&p).sqrt() * cs));
            }
        }
        dt
    }

    /// One step of `dt`: on success the block holds time level n+1 and the
    /// stable step for the next cycle is returned; on failure the block
    /// still holds level n.
    pub fn step(&mut self, dt: f64, prm: &Params) -> Result<DtLimit3, Fault> {
        self.predict_nodes(dt, prm);
        self.predict_cells(dt, prm)?;
        let (limit, work) = self.correct(dt, prm)?;
        self.finish(dt, work);
        Ok(limit)
    }

    /// Steps 1–3 of [`Block::step`]: the faces as they act in the step
    /// (tables read at its end, as in 2D), the mirrored ghost nodes, the
    /// corner forces at n and the predicted node velocities and positions.
    /// A block of a level of many runs this after the ghosts of level n are
    /// copied from its neighbours.
    pub fn predict_nodes(&mut self, dt: f64, prm: &Params) {
        self.active = self.resolve(self.t + dt);
        self.fill_ghost_nodes();
        self.forces_n(prm);
        self.accelerate(dt);
    }

    /// Steps 4–10: the predicted cells (and the corner forces averaged with
    /// those of the predicted state), on the cells the block computes. A
    /// block of a level of many runs this after the predicted ghost nodes
    /// are copied from its neighbours. A fault is an interior cell's (a
    /// ghost cell's is its owner's to report).
    pub fn predict_cells(&mut self, dt: f64, prm: &Params) -> Result<(), Fault> {
        self.cells::<false>(dt, prm.cfl).map(|_| ())
    }

    /// Steps 11–18: the corrected nodes and interior cells; the stable step
    /// of the next cycle and the work of the constraint forces over the
    /// step (on the nodes the block counts).
    pub fn correct(&mut self, dt: f64, prm: &Params) -> Result<(DtLimit3, f64), Fault> {
        let work = self.accelerate(dt);
        let limit = self.cells::<true>(dt, prm.cfl)?;
        Ok((limit, work))
    }

    /// The corner forces of the last step, ½(F(n) + F(p)) per cell and
    /// corner (corner `a` at offset (a & 1, (a >> 1) & 1, a >> 2) from the
    /// cell's lowest node), on the cells the block computes: what moved
    /// the nodes (the hierarchy's reflux reads them).
    pub fn corner_forces(&self) -> &[[[f64; 3]; 8]] {
        &self.corner
    }

    /// Copy the state of level n from `o` (a block of the same extent):
    /// nodes, cells, stress, masses, volume defects, the faces' work and the
    /// clock, into the arrays already there (no allocation); what a step
    /// recomputes (its stage arrays, forces) is left.
    pub fn copy_state_from(&mut self, o: &Block) {
        for d in 0..3 {
            self.node.x[d].copy_from_slice(&o.node.x[d]);
            self.node.u[d].copy_from_slice(&o.node.u[d]);
        }
        let (c, oc) = (&mut self.cell, &o.cell);
        for (to, from) in [
            (&mut c.volume, &oc.volume),
            (&mut c.density, &oc.density),
            (&mut c.energy, &oc.energy),
            (&mut c.pressure, &oc.pressure),
            (&mut c.sound_speed, &oc.sound_speed),
            (&mut self.mass, &o.mass),
            (&mut self.node_mass, &o.node_mass),
            (&mut self.defect, &o.defect),
        ] {
            to.copy_from_slice(from);
        }
        if let (Some(s), Some(os)) = (self.stress.as_mut(), o.stress.as_ref()) {
            for q in 0..5 {
                s.s[q].copy_from_slice(&os.s[q]);
            }
            s.eps_p.copy_from_slice(&os.eps_p);
            s.hardening.copy_from_slice(&os.hardening);
            s.damage.copy_from_slice(&os.damage);
        }
        self.boundary_work = o.boundary_work;
        self.t = o.t;
    }

    /// The step's end: level n+1 becomes level n.
    pub fn finish(&mut self, dt: f64, work: f64) {
        std::mem::swap(&mut self.node, &mut self.node_1);
        std::mem::swap(&mut self.cell, &mut self.cell_1);
        std::mem::swap(&mut self.stress, &mut self.stress_1);
        self.boundary_work += work;
        self.t += dt;
    }

    /// Step 1: corner forces at n, F(n) = P B + viscous + hourglass; the
    /// viscous and hourglass parts kept for the corrector. Planes of cells
    /// in parallel.
    fn forces_n(&mut self, prm: &Params) {
        let ext = self.ext;
        let [ci, cj, ck] = self.computed;
        let (lo, hi) = planes_range(ext.cell_plane(), ext.ng, ck);
        let out = ForceOut {
            k0: ck[0],
            corner: &mut self.corner[lo..hi],
            visc: &mut self.visc[lo..hi],
            qmax: &mut self.qmax[lo..hi],
        };
        let ctx = ForceCtx {
            ext,
            cols: ci,
            rows: cj,
            node: &self.node,
            cell: &self.cell,
            stress: self.stress.as_ref(),
            prm,
        };
        split_planes(
            out,
            (ck[1] - ck[0] + 1) as usize,
            ext.cell_plane(),
            &|o| force_planes(&ctx, o),
            &|(), ()| (),
        );
    }

    /// u¹ = uⁿ + Δt ΣF/m̃ on every owned node (forces gathered from the
    /// adjacent interior cells in a fixed order), the walls' and pistons'
    /// normal velocities imposed, the node loads, then
    /// x¹ = xⁿ + ½Δt(uⁿ + u¹). Planes of nodes in parallel. Returns the work
    /// of the constraint forces over the step, Σ m̃ (u_prescribed − u_free) ū
    /// (summed plane by plane in a fixed tree, so for any thread count the
    /// same).
    fn accelerate(&mut self, dt: f64) -> f64 {
        let ext = self.ext;
        let (lo, hi) = interior_planes(ext.node_plane(), ext.ng, ext.nz + 1);
        let [u0, u1, u2] = &mut self.node_1.u;
        let out = NodeOut {
            k0: 0,
            u: [&mut u0[lo..hi], &mut u1[lo..hi], &mut u2[lo..hi]],
        };
        let ctx = NodeCtx {
            ext,
            faces: self.active,
            counts_top: [0, 1, 2].map(|d| self.faces[2 * d + 1] != Face::Interior),
            node: &self.node,
            node_mass: &self.node_mass,
            corner: &self.corner,
            dt,
        };
        let mut work = split_planes(
            out,
            ext.nz + 1,
            ext.node_plane(),
            &|o| accelerate_planes(&ctx, o),
            &|a, b| a + b,
        );
        if !self.face_work {
            work = 0.0;
        }
        // Node loads override the faces; their work counts from the
        // unconstrained update, the faces' share of it taken back.
        for l in 0..self.loads.len() {
            let load = self.loads[l];
            if !(self.t < load.until) {
                continue;
            }
            let [i, j, k] = load.node;
            let m = ext.node(i, j, k);
            let f = node_force(ext, &self.corner, i, j, k);
            let mass = self.node_mass[m];
            let fixed = prescribed(ext, &self.active, [i, j, k]);
            let counted = self.counts_node(i, j, k);
            for d in 0..3 {
                let u0 = self.node.u[d][m];
                let free = u0 + f[d] * dt / mass;
                let v = load.velocity[d];
                if counted
                    && self.face_work
                    && let Some(v) = fixed[d]
                {
                    work -= mass * (v - free) * 0.5 * (u0 + v);
                }
                if counted && load.counts_work {
                    work += mass * (v - free) * 0.5 * (u0 + v);
                }
                self.node_1.u[d][m] = v;
            }
        }
        for &(m, u) in &self.interface {
            for (d, v) in u.into_iter().enumerate() {
                self.node_1.u[d][m] = v;
            }
        }
        let [x0, x1, x2] = &mut self.node_1.x;
        let out = NodeOut {
            k0: 0,
            u: [&mut x0[lo..hi], &mut x1[lo..hi], &mut x2[lo..hi]],
        };
        let (node, node_1u) = (&self.node, &self.node_1.u);
        split_planes(
            out,
            ext.nz + 1,
            ext.node_plane(),
            &|o| {
                let base = (o.k0 + ext.ng as isize) as usize * ext.node_plane();
                for (d, x) in o.u.into_iter().enumerate() {
                    for (l, xv) in x.iter_mut().enumerate() {
                        let m = base + l;
                        *xv = node.x[d][m] + 0.5 * dt * (node.u[d][m] + node_1u[d][m]);
                    }
                }
            },
            &|(), ()| (),
        );
        work
    }

    /// Steps 5–9 (predictor) and 14–18 (corrector): new volume, density,
    /// compatible energy, stress, pressure and sound speed of every interior
    /// cell, and in the corrector the stable step of the next cycle; in the
    /// predictor also the averaged corner forces of step 10. Planes of cells
    /// in parallel; the first fault and the smallest step are those of the
    /// first cell in storage order, as in one pass.
    fn cells<const CORRECTOR: bool>(&mut self, dt: f64, cfl: f64) -> Result<DtLimit3, Fault> {
        let ext = self.ext;
        // The corrector computes the interior; the predictor also the
        // ghost layer beyond interior faces.
        let [ci, cj, ck] = if CORRECTOR {
            [ext.nx, ext.ny, ext.nz].map(|n| [0, n as isize - 1])
        } else {
            self.computed
        };
        let (lo, hi) = planes_range(ext.cell_plane(), ext.ng, ck);
        let c1 = &mut self.cell_1;
        let out = CellOut {
            k0: ck[0],
            volume: &mut c1.volume[lo..hi],
            density: &mut c1.density[lo..hi],
            energy: &mut c1.energy[lo..hi],
            pressure: &mut c1.pressure[lo..hi],
            sound_speed: &mut c1.sound_speed[lo..hi],
            corner: &mut self.corner[lo..hi],
            stress: self.stress_1.as_mut().map(|s| {
                let [a, b, c, d, e] = &mut s.s;
                StressOut {
                    s: [
                        &mut a[lo..hi],
                        &mut b[lo..hi],
                        &mut c[lo..hi],
                        &mut d[lo..hi],
                        &mut e[lo..hi],
                    ],
                    eps_p: &mut s.eps_p[lo..hi],
                    hardening: &mut s.hardening[lo..hi],
                    damage: &mut s.damage[lo..hi],
                }
            }),
        };
        let ctx = CellCtx {
            ext,
            cols: ci,
            rows: cj,
            node: &self.node,
            node_1: &self.node_1,
            cell: &self.cell,
            stress: self.stress.as_ref(),
            mass: &self.mass,
            qmax: &self.qmax,
            visc: &self.visc,
            failure_scale: &self.failure_scale,
            materials: &self.materials,
            material: &self.material,
            defect: &self.defect,
            dt,
            cfl,
        };
        split_planes(
            out,
            (ck[1] - ck[0] + 1) as usize,
            ext.cell_plane(),
            &|o| cell_planes::<CORRECTOR>(&ctx, o),
            &|a, b| match (a, b) {
                (Err(f), _) => Err(f),
                (Ok(_), Err(f)) => Err(f),
                (Ok(a), Ok(b)) => Ok(if b.dt < a.dt { b } else { a }),
            },
        )
    }
}

/// The storage range of the interior planes (`n` of them after `ng` ghost
/// planes) of arrays with `plane` entries per plane.
fn interior_planes(plane: usize, ng: usize, n: usize) -> (usize, usize) {
    (ng * plane, (ng + n) * plane)
}

/// The storage range of local planes `k[0] ..= k[1]` of arrays with `plane`
/// entries per plane and `ng` ghost planes.
pub(crate) fn planes_range(plane: usize, ng: usize, k: [isize; 2]) -> (usize, usize) {
    let at = |k: isize| (k + ng as isize) as usize * plane;
    (at(k[0]), at(k[1] + 1))
}

/// Outputs that a run of consecutive planes owns, split in two at a plane.
pub(crate) trait Planes: Sized + Send {
    /// The first `n` planes (of `plane` entries each) and the rest.
    fn split(self, n: usize, plane: usize) -> (Self, Self);
}

/// Run `leaf` over `planes` planes of `out`, halving the run with
/// rayon::join down to single planes, and combine the halves' results with
/// `join` (left first). The tree depends on the plane count only, so the
/// results do not depend on the number of threads.
pub(crate) fn split_planes<O: Planes, R: Send>(
    out: O,
    planes: usize,
    plane: usize,
    leaf: &(impl Fn(O) -> R + Sync),
    join: &(impl Fn(R, R) -> R + Sync),
) -> R {
    if planes <= 1 {
        return leaf(out);
    }
    let half = planes / 2;
    let (a, b) = out.split(half, plane);
    let (ra, rb) = rayon::join(
        || split_planes(a, half, plane, leaf, join),
        || split_planes(b, planes - half, plane, leaf, join),
    );
    join(ra, rb)
}

/// What the forces at n write, for a run of planes starting at interior
/// plane `k0`.
struct ForceOut<'a> {
    k0: isize,
    corner: &'a mut [[[f64; 3]; 8]],
    visc: &'a mut [[[f64; 3]; 8]],
    qmax: &'a mut [f64],
}

impl Planes for ForceOut<'_> {
    fn split(self, n: usize, plane: usize) -> (Self, Self) {
        let at = n * plane;
        let (c0, c1) = self.corner.split_at_mut(at);
        let (v0, v1) = self.visc.split_at_mut(at);
        let (q0, q1) = self.qmax.split_at_mut(at);
        (
            ForceOut {
                k0: self.k0,
                corner: c0,
                visc: v0,
                qmax: q0,
            },
            ForceOut {
                k0: self.k0 + n as isize,
                corner: c1,
                visc: v1,
                qmax: q1,
            },
        )
    }
}

/// What the forces at n read.
struct ForceCtx<'a> {
    ext: Extent3,
    /// Local cells i of each computed row, inclusive.
    cols: [isize; 2],
    /// Local rows j computed, inclusive.
    rows: [isize; 2],
    node: &'a Nodes,
    cell: &'a Cells,
    stress: Option<&'a Stress>,
    prm: &'a Params,
}

/// Offsets (dj, dk) of the node rows around a row of cells: the four rows
/// of its corners (corner a in row (a₁, a₂), index a₁ + 2a₂), then the rows
/// before and after along y (for the y-edges' limiter) and along z (for the
/// z-edges').
const ROWS: [(isize, isize); 12] = [
    (0, 0),
    (1, 0),
    (0, 1),
    (1, 1),
    (-1, 0),
    (2, 0),
    (-1, 1),
    (2, 1),
    (0, -1),
    (1, -1),
    (0, 2),
    (1, 2),
];

/// The nodes i = i₀ − 1 ..= i₀ + w + 1 of the twelve [`ROWS`] around the run
/// of `w` cells from i₀ of cell row (j, k), for positions and velocities:
/// slices of one length, so the cell loop's reads need no bounds checks.
struct NodeRows<'a> {
    r: [[&'a [f64]; 6]; 12],
}

impl<'a> NodeRows<'a> {
    #[inline(always)]
    fn new(e: Extent3, node: &'a Nodes, i0: isize, w: usize, j: isize, k: isize) -> Self {
        let len = w + 3;
        let r = ROWS.map(|(dj, dk)| {
            let s = e.node(i0 - 1, j + dj, k + dk);
            [
                &node.x[0][s..s + len],
                &node.x[1][s..s + len],
                &node.x[2][s..s + len],
                &node.u[0][s..s + len],
                &node.u[1][s..s + len],
                &node.u[2][s..s + len],
            ]
        });
        Self { r }
    }

    /// Position and velocity of the node at slice index `at` of row `row`.
    #[inline(always)]
    fn values(&self, row: usize, at: usize) -> NodeValues3 {
        let r = &self.r[row];
        [r[0][at], r[1][at], r[2][at], r[3][at], r[4][at], r[5][at]]
    }
}

/// Step 1 over the planes of `o`.
fn force_planes(ctx: &ForceCtx<'_>, o: ForceOut<'_>) {
    let e = ctx.ext;
    let base = (o.k0 + e.ng as isize) as usize * e.cell_plane();
    let planes = o.qmax.len() / e.cell_plane();
    let (i0, nx) = (ctx.cols[0], (ctx.cols[1] - ctx.cols[0] + 1) as usize);
    for k in o.k0..o.k0 + planes as isize {
        for j in ctx.rows[0]..ctx.rows[1] + 1 {
            let rows = NodeRows::new(e, ctx.node, i0, nx, j, k);
            let c0 = e.cell(i0, j, k);
            let density = &ctx.cell.density[c0..c0 + nx];
            let sound = &ctx.cell.sound_speed[c0..c0 + nx];
            let pressure = &ctx.cell.pressure[c0..c0 + nx];
            let l0 = c0 - base;
            let visc_out = &mut o.visc[l0..l0 + nx];
            let corner_out = &mut o.corner[l0..l0 + nx];
            let q_out = &mut o.qmax[l0..l0 + nx];
            for i in 0..nx {
                // Corner a of cell i is at slice index i + 1 + a₀ of its row.
                let corner: [NodeValues3; 8] =
                    std::array::from_fn(|a| rows.values((a >> 1) & 3, i + 1 + (a & 1)));
                let p: Hex = corner.map(|n| [n[0], n[1], n[2]]);
                let u: [[f64; 3]; 8] = corner.map(|n| [n[3], n[4], n[5]]);
                let (b, v) = corner_vectors(&p);
                let (rho, cs) = (density[i], sound[i]);
                // The twelve edges with the nodes before and after on their
                // lines.
                let jumps: [EdgeJump3; 12] = std::array::from_fn(|m| {
                    let (a, bb) = EDGES[m];
                    let (ia, ib) = (i + 1 + (a & 1), i + 1 + (bb & 1));
                    let (before, after) = match m / 4 {
                        0 => (rows.values(a >> 1, ia - 1), rows.values(bb >> 1, ib + 1)),
                        // a has a₁ = 0: the rows before and after along y
                        // at its a₂.
                        1 => {
                            let dk = a >> 2;
                            (rows.values(4 + 2 * dk, ia), rows.values(5 + 2 * dk, ib))
                        }
                        _ => {
                            let dj = (a >> 1) & 1;
                            (rows.values(8 + dj, ia), rows.values(10 + dj, ib))
                        }
                    };
                    EdgeJump3::new(&corner[a], &corner[bb], &before, &after)
                });
                let sec =
                    mid_sections(&p).map(|s| (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt());
                let (fq, q) = cell_viscosity(&jumps, sec, rho, cs, &ctx.prm.viscosity);
                let fh = cell_hourglass(ctx.prm.kappa, &p, &b, v, &u, rho, cs);
                let pr = pressure[i];
                let sd = ctx.stress.map_or(Deviator3::default(), |s| s.get(c0 + i));
                let mut visc = [[0.0; 3]; 8];
                let mut f = [[0.0; 3]; 8];
                for a in 0..8 {
                    let fs = stress_force(pr, &sd, &b[a]);
                    for d in 0..3 {
                        visc[a][d] = fq[a][d] + fh[a][d];
                        f[a][d] = fs[d] + visc[a][d];
                    }
                }
                visc_out[i] = visc;
                corner_out[i] = f;
                q_out[i] = q;
            }
        }
    }
}

/// Node velocity components (or positions) a run of node planes owns.
struct NodeOut<'a> {
    k0: isize,
    u: [&'a mut [f64]; 3],
}

impl Planes for NodeOut<'_> {
    fn split(self, n: usize, plane: usize) -> (Self, Self) {
        let at = n * plane;
        let [a, b, c] = self.u;
        let (a0, a1) = a.split_at_mut(at);
        let (b0, b1) = b.split_at_mut(at);
        let (c0, c1) = c.split_at_mut(at);
        (
            NodeOut {
                k0: self.k0,
                u: [a0, b0, c0],
            },
            NodeOut {
                k0: self.k0 + n as isize,
                u: [a1, b1, c1],
            },
        )
    }
}

/// What the node update reads.
struct NodeCtx<'a> {
    ext: Extent3,
    faces: [Face; 6],
    /// Whether the nodes on each high face count in the work (not on an
    /// interior face: the neighbour counts them).
    counts_top: [bool; 3],
    node: &'a Nodes,
    node_mass: &'a [f64],
    corner: &'a [[[f64; 3]; 8]],
    dt: f64,
}

/// The velocity update of the owned nodes in the planes of `o`; returns
/// the constraint work there.
fn accelerate_planes(ctx: &NodeCtx<'_>, o: NodeOut<'_>) -> f64 {
    let e = ctx.ext;
    let base = (o.k0 + e.ng as isize) as usize * e.node_plane();
    let planes = o.u[0].len() / e.node_plane();
    let [o0, o1, o2] = o.u;
    let out = [o0, o1, o2];
    let (nx, len) = (e.nx + 1, e.nx + 2);
    let mut work = 0.0;
    let n = [e.nx as isize, e.ny as isize, e.nz as isize];
    for k in o.k0..o.k0 + planes as isize {
        for j in 0..=e.ny as isize {
            let row_counts = (j < n[1] || ctx.counts_top[1]) && (k < n[2] || ctx.counts_top[2]);
            // The corner forces of the four cell rows around node row
            // (j, k), from cell i = −1: corner a of cell i − a₀ in row
            // (j − a₁, k − a₂). Ghost cells' entries are never written and
            // stay zero, so the boundary nodes sum only their interior cells.
            let rows: [&[[[f64; 3]; 8]]; 4] = [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(dj, dk)| {
                let s = e.cell(-1, j - dj, k - dk);
                &ctx.corner[s..s + len]
            });
            let m0 = e.node(0, j, k);
            let mass_row = &ctx.node_mass[m0..m0 + nx];
            let u_row = [0, 1, 2].map(|d| &ctx.node.u[d][m0..m0 + nx]);
            let l0 = m0 - base;
            for (i, &mass) in mass_row.iter().enumerate() {
                let mut f = [0.0; 3];
                for a in 0..8 {
                    let fc = &rows[(a >> 1) & 3][i + 1 - (a & 1)][a];
                    for d in 0..3 {
                        f[d] += fc[d];
                    }
                }
                let inv = ctx.dt / mass;
                let fixed = prescribed(e, &ctx.faces, [i as isize, j, k]);
                for d in 0..3 {
                    let u0 = u_row[d][i];
                    let free = u0 + f[d] * inv;
                    out[d][l0 + i] = match fixed[d] {
                        Some(v) => {
                            if row_counts && ((i as isize) < n[0] || ctx.counts_top[0]) {
                                work += mass * (v - free) * 0.5 * (u0 + v);
                            }
                            v
                        }
                        None => free,
                    };
                }
            }
        }
    }
    work
}

/// The velocity components the faces prescribe at owned node
/// `(i, j, k)`: the normal one on walls (zero) and pistons, the driven one
/// (and with a grip the other two, zero) on driven faces, all three on
/// fixed faces.
#[inline(always)]
fn prescribed(e: Extent3, faces: &[Face; 6], ijk: [isize; 3]) -> [Option<f64>; 3] {
    let n = [e.nx as isize, e.ny as isize, e.nz as isize];
    let mut out = [None; 3];
    let mut fixed = false;
    for d in 0..3 {
        for (side, at) in [(0, 0), (1, n[d])] {
            if ijk[d] != at {
                continue;
            }
            match faces[2 * d + side] {
                Face::Wall => out[d] = Some(0.0),
                Face::Piston(v) => out[d] = Some(if side == 0 { v } else { -v }),
                Face::Fixed => fixed = true,
                Face::Driven { axis, v, grip } => {
                    if grip {
                        // Held at zero unless another face prescribes them.
                        for o in out.iter_mut() {
                            o.get_or_insert(0.0);
                        }
                    }
                    out[axis] = Some(v);
                }
                Face::Free | Face::Table(_) | Face::Drive { .. } | Face::Interior => {}
            }
        }
    }
    if fixed { [Some(0.0); 3] } else { out }
}

/// The sum of the corner forces of the stage at owned node `(i, j, k)`,
/// gathered from the adjacent interior cells in a fixed order.
#[inline(always)]
fn node_force(e: Extent3, corner: &[[[f64; 3]; 8]], i: isize, j: isize, k: isize) -> [f64; 3] {
    let n = [e.nx as isize, e.ny as isize, e.nz as isize];
    let mut f = [0.0; 3];
    for a in 0..8 {
        let (ci, cj, ck) = (
            i - (a & 1) as isize,
            j - ((a >> 1) & 1) as isize,
            k - (a >> 2) as isize,
        );
        if ci < 0 || cj < 0 || ck < 0 || ci >= n[0] || cj >= n[1] || ck >= n[2] {
            continue;
        }
        let fc = &corner[e.cell(ci, cj, ck)][a];
        for d in 0..3 {
            f[d] += fc[d];
        }
    }
    f
}

/// The stress arrays of a run of cell planes.
struct StressOut<'a> {
    s: [&'a mut [f64]; 5],
    eps_p: &'a mut [f64],
    hardening: &'a mut [f64],
    damage: &'a mut [f64],
}

impl StressOut<'_> {
    #[inline(always)]
    fn set(&mut self, l: usize, u: &StressUpdate<Deviator3>, damage: f64) {
        let d = u.s;
        for (a, v) in self.s.iter_mut().zip([d.xx, d.yy, d.xy, d.yz, d.zx]) {
            a[l] = v;
        }
        self.eps_p[l] = u.eps_p;
        self.hardening[l] = u.hardening;
        self.damage[l] = damage;
    }

    #[inline(always)]
    fn get(&self, l: usize) -> Deviator3 {
        Deviator3 {
            xx: self.s[0][l],
            yy: self.s[1][l],
            xy: self.s[2][l],
            yz: self.s[3][l],
            zx: self.s[4][l],
        }
    }
}

/// What the cell stage writes for a run of planes starting at interior
/// plane `k0`.
struct CellOut<'a> {
    k0: isize,
    volume: &'a mut [f64],
    density: &'a mut [f64],
    energy: &'a mut [f64],
    pressure: &'a mut [f64],
    sound_speed: &'a mut [f64],
    corner: &'a mut [[[f64; 3]; 8]],
    stress: Option<StressOut<'a>>,
}

impl Planes for CellOut<'_> {
    fn split(self, n: usize, plane: usize) -> (Self, Self) {
        let at = n * plane;
        let (v0, v1) = self.volume.split_at_mut(at);
        let (r0, r1) = self.density.split_at_mut(at);
        let (e0, e1) = self.energy.split_at_mut(at);
        let (p0, p1) = self.pressure.split_at_mut(at);
        let (c0, c1) = self.sound_speed.split_at_mut(at);
        let (f0, f1) = self.corner.split_at_mut(at);
        let (s0, s1) = match self.stress {
            Some(s) => {
                let [a, b, c, d, e] = s.s;
                let (a0, a1) = a.split_at_mut(at);
                let (b0, b1) = b.split_at_mut(at);
                let (c0, c1) = c.split_at_mut(at);
                let (d0, d1) = d.split_at_mut(at);
                let (e0, e1) = e.split_at_mut(at);
                let (q0, q1) = s.eps_p.split_at_mut(at);
                let (h0, h1) = s.hardening.split_at_mut(at);
                let (g0, g1) = s.damage.split_at_mut(at);
                (
                    Some(StressOut {
                        s: [a0, b0, c0, d0, e0],
                        eps_p: q0,
                        hardening: h0,
                        damage: g0,
                    }),
                    Some(StressOut {
                        s: [a1, b1, c1, d1, e1],
                        eps_p: q1,
                        hardening: h1,
                        damage: g1,
                    }),
                )
            }
            None => (None, None),
        };
        (
            CellOut {
                k0: self.k0,
                volume: v0,
                density: r0,
                energy: e0,
                pressure: p0,
                sound_speed: c0,
                corner: f0,
                stress: s0,
            },
            CellOut {
                k0: self.k0 + n as isize,
                volume: v1,
                density: r1,
                energy: e1,
                pressure: p1,
                sound_speed: c1,
                corner: f1,
                stress: s1,
            },
        )
    }
}

/// What the cell stage reads.
struct CellCtx<'a> {
    ext: Extent3,
    /// Local cells i of each computed row, inclusive.
    cols: [isize; 2],
    /// Local rows j computed, inclusive.
    rows: [isize; 2],
    node: &'a Nodes,
    node_1: &'a Nodes,
    cell: &'a Cells,
    stress: Option<&'a Stress>,
    mass: &'a [f64],
    qmax: &'a [f64],
    visc: &'a [[[f64; 3]; 8]],
    failure_scale: &'a [f64],
    materials: &'a [HexMaterial],
    material: &'a [u16],
    /// Volume defects (empty: none).
    defect: &'a [f64],
    dt: f64,
    cfl: f64,
}

/// The cell stage over the planes of `o`.
fn cell_planes<const CORRECTOR: bool>(
    ctx: &CellCtx<'_>,
    mut o: CellOut<'_>,
) -> Result<DtLimit3, Fault> {
    let e = ctx.ext;
    let dt = ctx.dt;
    let base = (o.k0 + e.ng as isize) as usize * e.cell_plane();
    let planes = o.volume.len() / e.cell_plane();
    let mut limit = DtLimit3 {
        dt: f64::INFINITY,
        cell: [0; 3],
    };
    let (i0, w) = (ctx.cols[0], (ctx.cols[1] - ctx.cols[0] + 1) as usize);
    let n = [e.nx as isize, e.ny as isize, e.nz as isize];
    // A ghost cell's fault is its owner's to report; the ghost is left as
    // it is (asked on the fault's path only).
    let interior = |i: isize, j: isize, k: isize| {
        CORRECTOR || (0..n[0]).contains(&i) && (0..n[1]).contains(&j) && (0..n[2]).contains(&k)
    };
    for k in o.k0..o.k0 + planes as isize {
        for j in ctx.rows[0]..ctx.rows[1] + 1 {
            let (rows0, rows1) = (
                NodeRows::new(e, ctx.node, i0, w, j, k),
                NodeRows::new(e, ctx.node_1, i0, w, j, k),
            );
            for i in ctx.cols[0]..ctx.cols[1] + 1 {
                let c = e.cell(i, j, k);
                let l = c - base;
                let iu = (i - i0) as usize;
                let n0: [NodeValues3; 8] =
                    std::array::from_fn(|a| rows0.values((a >> 1) & 3, iu + 1 + (a & 1)));
                let n1: [NodeValues3; 8] =
                    std::array::from_fn(|a| rows1.values((a >> 1) & 3, iu + 1 + (a & 1)));
                let p1: Hex = n1.map(|n| [n[0], n[1], n[2]]);
                let u0: [[f64; 3]; 8] = n0.map(|n| [n[3], n[4], n[5]]);
                let u1: [[f64; 3]; 8] = n1.map(|n| [n[3], n[4], n[5]]);
                // The predictor needs the corner vectors of the predicted mesh
                // for its forces; the corrector only the volume.
                let (b1, vg) = if CORRECTOR {
                    ([[0.0; 3]; 8], hex_volume(&p1))
                } else {
                    corner_vectors(&p1)
                };
                if !(vg > 0.0) {
                    if !interior(i, j, k) {
                        continue;
                    }
                    return Err(Fault::NegativeVolume {
                        cell: [i, j, k],
                        volume: vg,
                    });
                }
                let v1 = ctx.defect.get(c).map_or(vg, |d| vg + d);
                // Compatible energy: m Δe = −Δt Σ_a F_a · ū_a.
                let f = &o.corner[l];
                let mut work = 0.0;
                for a in 0..8 {
                    for d in 0..3 {
                        work += f[a][d] * 0.5 * (u0[a][d] + u1[a][d]);
                    }
                }
                let m = ctx.mass[c];
                let e1 = ctx.cell.energy[c] - dt * work / m;
                let rho1 = m / v1;
                let mat = &ctx.materials[ctx.material[c] as usize];
                let st = mat.eos.state(rho1, e1);
                if !(e1.is_finite() && st.pressure.is_finite()) {
                    if !interior(i, j, k) {
                        continue;
                    }
                    return Err(Fault::NonFinite {
                        cell: [i, j, k],
                        energy: e1,
                        pressure: st.pressure,
                    });
                }
                o.volume[l] = v1;
                o.density[l] = rho1;
                o.energy[l] = e1;
                o.pressure[l] = st.pressure;
                let g43 = 4.0 * mat.strength.shear_modulus() / 3.0;
                let c2 = st.sound_speed2 + g43 / rho1;
                o.sound_speed[l] = c2.sqrt();
                let p0: Hex = n0.map(|n| [n[0], n[1], n[2]]);
                let ph: Hex =
                    std::array::from_fn(|a| std::array::from_fn(|d| 0.5 * (p0[a][d] + p1[a][d])));
                let mut s_new = Deviator3::default();
                if let (Some(s0), Some(s1)) = (ctx.stress, o.stress.as_mut()) {
                    // Steps 7–8 / 16–17: the rate from the time-centred
                    // velocities on the time-centred mesh, Hooke's law with the
                    // Jaumann rotation, the return to the yield surface, then
                    // damage and failure. A failed cell carries no deviator and
                    // keeps its εp and damage.
                    let d0 = s0.damage[c];
                    if mat.failure.is_some() && failed(d0) {
                        let kept = StressUpdate {
                            s: Deviator3::default(),
                            eps_p: s0.eps_p[c],
                            hardening: s0.hardening[c],
                        };
                        s1.set(l, &kept, d0);
                    } else {
                        let ub: [[f64; 3]; 8] = std::array::from_fn(|a| {
                            std::array::from_fn(|d| 0.5 * (u0[a][d] + u1[a][d]))
                        });
                        let (bh, vh) = corner_vectors(&ph);
                        let rate = Rate3::from_gradient(&velocity_gradient(&bh, vh, &ub));
                        let g2dt = 2.0 * mat.strength.shear_modulus() * dt;
                        let trial = trial_deviator3(s0.get(c), &rate, g2dt, dt);
                        let t_star = mat.thermal.map_or(0.0, |t| t.t_star(e1));
                        let mut upd = update3(
                            &mat.strength,
                            trial,
                            s0.eps_p[c],
                            s0.hardening[c],
                            rate.equivalent(),
                            t_star,
                        );
                        let mut d1 = d0;
                        if let Some(f) = mat.failure {
                            d1 = f.damage(
                                d0,
                                upd.eps_p - s0.eps_p[c],
                                dt,
                                st.pressure,
                                upd.s.von_mises(),
                                t_star,
                                ctx.failure_scale[c],
                            );
                            if failed(d1) {
                                upd.s = Deviator3::default();
                            }
                        }
                        s1.set(l, &upd, d1);
                    }
                    if let Some(f) = mat.failure
                        && failed(s1.damage[l])
                    {
                        o.pressure[l] = f.failed_pressure(st.pressure);
                    }
                    s_new = s1.get(l);
                }
                if !CORRECTOR {
                    // Step 10: F̄ = ½(F(n) + F(p)), F(p) from the predicted
                    // stress and mesh and the viscous forces of n.
                    let pr = o.pressure[l];
                    for a in 0..8 {
                        let fs = stress_force(pr, &s_new, &b1[a]);
                        for d in 0..3 {
                            let fp = fs[d] + ctx.visc[c][a][d];
                            o.corner[l][a][d] = 0.5 * (o.corner[l][a][d] + fp);
                        }
                    }
                }
                if CORRECTOR {
                    let (dv, vh) = (v1 - ctx.cell.volume[c], hex_volume(&ph));
                    let dtc = stable_step(
                        ctx.cfl,
                        vg,
                        largest_section2(&p1),
                        c2,
                        ctx.qmax[c],
                        v1 / m,
                        dt,
                        dv,
                        vh,
                    );
                    if dtc < limit.dt {
                        limit = DtLimit3 {
                            dt: dtc,
                            cell: [i, j, k],
                        };
                    }
                }
            }
        }
    }
    Ok(limit)
}

/// The return to the yield surface of the block's strength law at
/// homologous temperature `t_star`.
#[inline]
fn update3(
    model: &StrengthModel,
    trial: Deviator3,
    eps_p: f64,
    hardening: f64,
    equivalent: f64,
    t_star: f64,
) -> StressUpdate<Deviator3> {
    fn run<F: FlowStress>(
        law: &F,
        trial: Deviator3,
        eps_p: f64,
        hardening: f64,
        equivalent: f64,
        t_star: f64,
    ) -> StressUpdate<Deviator3> {
        return_to_yield(law, trial, eps_p, hardening, equivalent, t_star)
    }
    match model {
        StrengthModel::Fluid => StressUpdate {
            s: Deviator3::default(),
            eps_p,
            hardening,
        },
        StrengthModel::Elastic(m) => run(m, trial, eps_p, hardening, equivalent, t_star),
        StrengthModel::PerfectPlastic(m) => run(m, trial, eps_p, hardening, equivalent, t_star),
        StrengthModel::PowerLaw(m) => run(m, trial, eps_p, hardening, equivalent, t_star),
        StrengthModel::JohnsonCook(m) => run(m, trial, eps_p, hardening, equivalent, t_star),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::eos::IdealGas;

    const PRM: Params = Params::SCENE_DEFAULTS;

    fn gas() -> EosModel {
        EosModel::IdealGas(IdealGas { gamma: 1.4 })
    }

    fn ext(nx: usize, ny: usize, nz: usize) -> Extent3 {
        Extent3 { nx, ny, nz, ng: 2 }
    }

    #[test]
    fn a_uniform_state_in_translation_stays_uniform() {
        // Free faces everywhere: a block of gas at rest pressure-free
        // would fly apart, so use a uniform velocity in zero pressure.
        let mut b = Block::uniform_box(
            ext(3, 4, 2),
            [0.0; 3],
            [1.0, 1.2, 0.7],
            [Face::Free; 6],
            gas(),
            StrengthModel::Fluid,
            |_| (1.0, 0.0, [0.3, -0.2, 0.1]),
        );
        let mut t = 0.0;
        for _ in 0..10 {
            b.step(0.05, &PRM).unwrap();
            t += 0.05;
        }
        for (i, j, k) in b.owned_nodes() {
            let m = b.ext.node(i, j, k);
            let ijk = [i, j, k];
            let h = [1.0 / 3.0, 0.3, 0.35];
            let u = [0.3, -0.2, 0.1];
            for d in 0..3 {
                assert!((b.node.u[d][m] - u[d]).abs() < 1e-15);
                let x = ijk[d] as f64 * h[d] + u[d] * t;
                assert!((b.node.x[d][m] - x).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn a_closed_box_conserves_energy_to_round_off() {
        // A hot cube in a cold box of walls, off-centre so every direction
        // moves: a 3D blast.
        let mut b = Block::uniform_box(
            ext(6, 5, 4),
            [0.0; 3],
            [1.0, 0.9, 0.8],
            [Face::Wall; 6],
            gas(),
            StrengthModel::Fluid,
            |x| {
                let hot = x[0] < 0.4 && x[1] < 0.3 && x[2] < 0.5;
                (1.0, if hot { 2.5 } else { 0.25 }, [0.0; 3])
            },
        );
        let m0 = b.total_mass();
        let (k0, i0) = b.energies();
        let mut dt = 0.1 * b.initial_dt(0.5);
        for _ in 0..200 {
            let lim = b.step(dt, &PRM).unwrap();
            dt = lim.dt.min(1.1 * dt);
        }
        let (k1, i1) = b.energies();
        assert!(k1 > 1e-3 * i1, "the gas moved: {k1}");
        let rel = ((k1 + i1) - (k0 + i0)).abs() / (k0 + i0);
        assert!(rel < 1e-13, "energy error {rel}");
        assert_eq!(b.total_mass(), m0);
        // Volume is conserved too: the walls do not move.
        let v: f64 = b
            .interior()
            .map(|(i, j, k)| b.cell.volume[b.ext.cell(i, j, k)])
            .sum();
        assert!((v - 0.72).abs() < 1e-13, "{v}");
    }

    #[test]
    fn a_spinning_shearing_elastic_plastic_block_conserves_energy_and_momentum() {
        use crate::material::strength::PowerLaw;
        // Aluminium (paper §6) with free faces, set spinning about an
        // oblique axis and shearing, hard enough to yield.
        let eos = EosModel::Linear(crate::material::eos::Linear {
            k: 0.752,
            rho0: 2.7,
        });
        let law = StrengthModel::PowerLaw(PowerLaw {
            g: 0.248,
            a: 0.0046,
            b: 0.008,
            c: 0.1,
        });
        let mut b = Block::uniform_box(
            ext(4, 5, 3),
            [0.0; 3],
            [1.0, 1.2, 0.8],
            [Face::Free; 6],
            eos,
            law,
            |x| {
                let r = [x[0] - 0.5, x[1] - 0.6, x[2] - 0.4];
                let w = [0.01, -0.02, 0.015];
                let spin = [
                    w[1] * r[2] - w[2] * r[1],
                    w[2] * r[0] - w[0] * r[2],
                    w[0] * r[1] - w[1] * r[0],
                ];
                (
                    2.7,
                    0.0,
                    [
                        spin[0] + 0.03 * r[1] * r[2],
                        spin[1] - 0.02 * r[0],
                        spin[2] + 0.01 * r[0] * r[1],
                    ],
                )
            },
        );
        let momentum = |b: &Block| -> [f64; 3] {
            let mut p = [0.0; 3];
            for (i, j, k) in b.owned_nodes() {
                let m = b.ext.node(i, j, k);
                for d in 0..3 {
                    p[d] += b.node_mass[m] * b.node.u[d][m];
                }
            }
            p
        };
        let (k0, i0) = b.energies();
        let p0 = momentum(&b);
        let mut dt = 0.1 * b.initial_dt(0.5);
        for _ in 0..300 {
            let lim = b.step(dt, &PRM).unwrap();
            dt = lim.dt.min(1.1 * dt);
        }
        let (k1, i1) = b.energies();
        let eps_max = b
            .stress
            .as_ref()
            .unwrap()
            .eps_p
            .iter()
            .fold(0.0f64, |a, &e| a.max(e));
        assert!(eps_max > 1e-4, "it yields: {eps_max}");
        assert!(i1 > 0.1 * k0, "work went into the solid: {i1} of {k0}");
        let rel = ((k1 + i1) - (k0 + i0)).abs() / (k0 + i0);
        assert!(rel < 1e-13, "energy error {rel:e}");
        let p1 = momentum(&b);
        for d in 0..3 {
            assert!(
                (p1[d] - p0[d]).abs() < 1e-15,
                "momentum {d}: {} vs {}",
                p1[d],
                p0[d]
            );
        }
    }

    /// A copper bar (power-law hardening, Johnson–Cook failure with a
    /// tenth of OFHC copper's D1–D2 and a Weibull scatter) pulled at both
    /// ends along `axis`, free across, for `cycles` steps.
    fn pulled_bar(axis: usize, failure: Option<JcFailure>, cycles: usize) -> Block {
        use crate::material::MieGruneisen;
        use crate::material::strength::PowerLaw;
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
        let mut n = [3, 3, 3];
        n[axis] = 12;
        let mut hi = [0.3; 3];
        hi[axis] = 1.2;
        let mut faces = [Face::Free; 6];
        faces[2 * axis] = Face::Piston(-0.01);
        faces[2 * axis + 1] = Face::Piston(-0.01);
        let mut b =
            Block::uniform_box(ext(n[0], n[1], n[2]), [0.0; 3], hi, faces, eos, law, |_| {
                (8.93, 0.0, [0.0; 3])
            })
            .with_failure(None, failure, 0);
        let mut dt = 0.1 * b.initial_dt(0.5);
        for _ in 0..cycles {
            let lim = b.step(dt, &PRM).unwrap();
            dt = lim.dt.min(1.1 * dt);
        }
        b
    }

    #[test]
    fn damage_accumulates_and_failed_cells_carry_no_deviator_or_tension() {
        use crate::material::{FailedMode, Scatter, ScatterLaw};
        let jc = JcFailure {
            d: [0.054, 0.489, -3.03, 0.014, 1.12],
            eps_dot0: 1e-6,
            mode: FailedMode::NoTension,
            scatter: Some(Scatter {
                law: ScatterLaw::Weibull { modulus: 4.0 },
                seed: 7,
            }),
        };
        // Without a failure model, no damage.
        let b = pulled_bar(0, None, 400);
        let st = b.stress.as_ref().unwrap();
        assert!(st.damage.iter().all(|&d| d == 0.0));
        let eps_max = st.eps_p.iter().fold(0.0f64, |a, &e| a.max(e));
        assert!(eps_max > 0.02, "the bar yields: {eps_max}");
        for axis in 0..3 {
            let b = pulled_bar(axis, Some(jc), 400);
            let st = b.stress.as_ref().unwrap();
            let mut n_failed = 0;
            for (i, j, k) in b.interior() {
                let c = b.ext.cell(i, j, k);
                assert!(st.damage[c] >= 0.0);
                if failed(st.damage[c]) {
                    n_failed += 1;
                    assert!(
                        (0..5).all(|m| st.s[m][c] == 0.0),
                        "failed cell {:?} keeps a deviator",
                        (i, j, k)
                    );
                    assert!(b.cell.pressure[c] >= 0.0, "failed cell in tension");
                }
            }
            assert!(n_failed > 0, "axis {axis}: the bar fails");
            assert!(
                n_failed < b.ext.interior_cells(),
                "axis {axis}: the scatter spreads failure"
            );
        }
        // The scatter hashes the 3D index: cells differ, and reproducibly.
        let f = |c: [i64; 3]| jc.factor(0, c);
        assert_ne!(f([1, 2, 3]), f([1, 2, 4]));
        assert_eq!(f([1, 2, 3]), f([1, 2, 3]));
    }

    #[test]
    fn any_thread_count_gives_the_same_bits() {
        use crate::material::strength::PowerLaw;
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let eos = EosModel::Linear(crate::material::eos::Linear {
                    k: 0.752,
                    rho0: 2.7,
                });
                let law = StrengthModel::PowerLaw(PowerLaw {
                    g: 0.248,
                    a: 0.0046,
                    b: 0.008,
                    c: 0.1,
                });
                let mut faces = [Face::Free; 6];
                faces[4] = Face::Wall;
                let mut b = Block::uniform_box(
                    ext(5, 4, 7),
                    [0.0; 3],
                    [1.0, 0.8, 1.4],
                    faces,
                    eos,
                    law,
                    |x| (2.7, 0.0, [0.02 * x[1], -0.01 * x[2], -0.05 - 0.02 * x[0]]),
                );
                let mut dt = 0.1 * b.initial_dt(0.5);
                for _ in 0..60 {
                    dt = b.step(dt, &PRM).unwrap().dt.min(1.1 * dt);
                }
                (
                    b.node.x.clone(),
                    b.cell.energy.clone(),
                    b.stress.unwrap().eps_p,
                    b.boundary_work,
                    dt,
                )
            })
        };
        let a = run(1);
        assert!(a.2.iter().any(|&e| e > 0.0), "it yields");
        // Seven planes of cells over 2, 3 and 8 threads: even, uneven and
        // more threads than planes.
        for threads in [2, 3, 8] {
            let b = run(threads);
            assert_eq!(a.0, b.0, "{threads} threads: positions");
            assert_eq!(a.1, b.1, "{threads} threads: energies");
            assert_eq!(a.2, b.2, "{threads} threads: eps_p");
            assert_eq!(a.3.to_bits(), b.3.to_bits(), "{threads} threads: work");
            assert_eq!(a.4.to_bits(), b.4.to_bits(), "{threads} threads: step");
        }
    }

    #[test]
    fn a_tangled_mesh_is_reported_with_its_cell_and_corner() {
        let mut b = Block::uniform_box(
            ext(3, 3, 3),
            [0.0; 3],
            [1.0; 3],
            [Face::Free; 6],
            gas(),
            StrengthModel::Fluid,
            |_| (1.0, 1.0, [0.0; 3]),
        );
        assert_eq!(b.check_mesh(), Ok(()));
        // Push node (2, 1, 1) back past node (1, 1, 1): it is corner 7 of
        // cell (1, 0, 0), the first cell in storage order that has it.
        let m = b.ext.node(2, 1, 1);
        b.node.x[0][m] = 0.2;
        match b.check_mesh() {
            Err(Fault::InvertedCorner { cell, jacobian, .. }) => {
                assert!(jacobian <= 0.0);
                assert_eq!(cell, [1, 0, 0]);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_failed_step_keeps_the_last_good_state() {
        let mut b = Block::uniform_box(
            ext(2, 2, 2),
            [0.0; 3],
            [1.0; 3],
            [Face::Free; 6],
            gas(),
            StrengthModel::Fluid,
            |x| (1.0, 1.0, [if x[0] < 0.5 { 50.0 } else { -50.0 }, 0.0, 0.0]),
        );
        let before = b.node.x.clone();
        // Without viscosity nothing stops the two halves passing through.
        let inviscid = Params {
            viscosity: ViscosityCoefficients {
                linear: 0.0,
                quadratic: 0.0,
            },
            kappa: 0.0,
            ..PRM
        };
        let err = b.step(0.1, &inviscid).unwrap_err();
        assert!(matches!(err, Fault::NegativeVolume { .. }), "{err:?}");
        assert_eq!(b.node.x, before);
    }
}
