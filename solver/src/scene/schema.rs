//! The scene file schema: serde types, one per table. Unknown keys
//! are errors; every dimensioned number accepts a unit string.

use super::quantity::{
    Density, Dimensionless, Energy, Length, Pressure, Q, SpecificEnergy, SpecificHeat, StrainRate,
    Temperature, Time, Velocity,
};
use serde::{Deserialize, Serialize};

/// A whole scene.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// `[scene]`: title and geometry.
    #[serde(default)]
    pub scene: SceneInfo,
    /// `[time]`.
    pub time: TimeSpec,
    /// `[[material]]`.
    #[serde(default)]
    pub material: Vec<MaterialSpec>,
    /// `[mesh]`.
    pub mesh: MeshSpec,
    /// `[[region]]`: initial state, later regions override earlier ones.
    #[serde(default)]
    pub region: Vec<RegionSpec>,
    /// `[[boundary]]`.
    #[serde(default)]
    pub boundary: Vec<BoundarySpec>,
    /// `[[load]]`.
    #[serde(default)]
    pub load: Vec<LoadSpec>,
    /// `[viscosity]`.
    #[serde(default)]
    pub viscosity: ViscositySpec,
    /// `[hourglass]`.
    #[serde(default)]
    pub hourglass: HourglassSpec,
    /// `[memory]`: memory against speed.
    #[serde(default)]
    pub memory: MemorySpec,
    /// `[ale]`.
    #[serde(default)]
    pub ale: AleSpec,
    /// `[amr]`.
    #[serde(default)]
    pub amr: AmrSpec,
    /// `[output]`.
    #[serde(default)]
    pub output: OutputSpec,
    /// `[study]`: what `spall study` measures (the solver ignores it).
    #[serde(default)]
    pub study: StudySpec,
}

pub use crate::kernels::Geometry;

/// `[scene]`.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SceneInfo {
    /// One-line description.
    #[serde(default)]
    pub title: String,
    /// planar | axisymmetric | 3d.
    #[serde(default)]
    pub geometry: Geometry,
}

/// `[time]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// End time (required).
    pub t_end: Q<Time>,
    /// CFL number, 0 < cfl ≤ 1 (default 0.5).
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// First time step (default: a tenth of the stable step).
    pub dt_initial: Option<Q<Time>>,
    /// Largest time step.
    pub dt_max: Option<Q<Time>>,
    /// Floor below which the run fails (default 1e-12 × t_end).
    pub dt_min: Option<Q<Time>>,
    /// Largest growth of the step from one cycle to the next (default 1.1).
    #[serde(default = "default_growth")]
    pub dt_growth: f64,
    /// Stop after this many cycles.
    pub max_cycles: Option<u64>,
}

fn default_cfl() -> f64 {
    0.5
}
fn default_growth() -> f64 {
    1.1
}

/// `[[material]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Name regions refer to.
    pub name: String,
    /// Reference density.
    pub rho0: Q<Density>,
    /// Equation of state.
    pub eos: EosSpec,
    /// Strength (absent: a fluid).
    pub strength: Option<StrengthSpec>,
    /// Failure (absent: no damage is tracked).
    pub failure: Option<FailureSpec>,
    /// Specific heat, for temperature.
    pub cv: Option<Q<SpecificHeat>>,
    /// Room temperature.
    pub t_room: Option<Q<Temperature>>,
    /// Melting temperature.
    pub t_melt: Option<Q<Temperature>>,
}

/// `eos = { kind = ... }`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EosSpec {
    /// P = K (ρ/ρ₀ − 1).
    Linear {
        /// Bulk modulus.
        k: Q<Pressure>,
    },
    /// Mie–Grüneisen.
    MieGruneisen {
        /// Bulk sound speed.
        c0: Q<Velocity>,
        /// Hugoniot slope.
        s: Q<Dimensionless>,
        /// Grüneisen coefficient.
        gamma0: Q<Dimensionless>,
    },
    /// Ideal gas.
    IdealGas {
        /// Ratio of specific heats.
        gamma: Q<Dimensionless>,
    },
}

/// `strength = { kind = ... }`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StrengthSpec {
    /// Elastic, no yield.
    Elastic {
        /// Shear modulus.
        g: Q<Pressure>,
    },
    /// Perfectly plastic.
    PerfectPlastic {
        /// Shear modulus.
        g: Q<Pressure>,
        /// Yield stress.
        y0: Q<Pressure>,
    },
    /// Y = a (b + εp)^c.
    PowerLaw {
        /// Shear modulus.
        g: Q<Pressure>,
        /// a.
        a: Q<Pressure>,
        /// b.
        b: Q<Dimensionless>,
        /// c.
        c: Q<Dimensionless>,
    },
    /// Johnson–Cook.
    JohnsonCook {
        /// Shear modulus.
        g: Q<Pressure>,
        /// A.
        a: Q<Pressure>,
        /// B.
        b: Q<Pressure>,
        /// n.
        n: Q<Dimensionless>,
        /// C.
        c: Q<Dimensionless>,
        /// m.
        m: Q<Dimensionless>,
        /// Reference strain rate (default 1 /s).
        #[serde(default = "default_eps_dot0")]
        eps_dot0: Q<StrainRate>,
    },
}

fn default_eps_dot0() -> Q<StrainRate> {
    Q::new(1e-6)
}

/// `failure = { kind = "johnson_cook", ... }`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FailureSpec {
    /// Johnson–Cook damage (eq. 9–11).
    JohnsonCook {
        /// D1.
        d1: Q<Dimensionless>,
        /// D2.
        d2: Q<Dimensionless>,
        /// D3.
        d3: Q<Dimensionless>,
        /// D4.
        d4: Q<Dimensionless>,
        /// D5.
        d5: Q<Dimensionless>,
        /// Reference strain rate (default 1 /s).
        #[serde(default = "default_eps_dot0")]
        eps_dot0: Q<StrainRate>,
        /// Cell-by-cell scatter of the failure strain.
        scatter: Option<ScatterSpec>,
        /// What a failed cell carries.
        #[serde(default)]
        failed: FailedMode,
    },
}

/// Scatter of the failure strain.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScatterSpec {
    /// uniform | weibull.
    pub kind: ScatterKind,
    /// Relative half-width (uniform).
    pub width: Option<f64>,
    /// Weibull modulus.
    pub modulus: Option<f64>,
    /// Seed.
    #[serde(default)]
    pub seed: u64,
}

/// Distribution of the scatter.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ScatterKind {
    /// Uniform.
    Uniform,
    /// Weibull.
    Weibull,
}

/// What a failed cell carries.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum FailedMode {
    /// Compressive pressure only.
    #[default]
    NoTension,
    /// No stress at all.
    Void,
}

/// `[mesh]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MeshSpec {
    /// A box.
    Box {
        /// Lower corner.
        lo: Vec<Q<Length>>,
        /// Upper corner.
        hi: Vec<Q<Length>>,
        /// Cells per direction.
        cells: Vec<i64>,
        /// Largest patch side on the base level (default 128): the base level is
        /// split into patches of at most this many cells per side, which the
        /// solver advances in parallel.
        #[serde(default)]
        max_patch: Option<i64>,
    },
    /// An annulus, periodic in angle.
    Annulus {
        /// Inner radius.
        r_inner: Q<Length>,
        /// Outer radius.
        r_outer: Q<Length>,
        /// [n_r, n_theta] (+ n_z in 3d).
        cells: Vec<i64>,
        /// [z0, z1] in 3d.
        z: Option<Vec<Q<Length>>>,
        /// Largest patch side on the base level (default 128).
        #[serde(default)]
        max_patch: Option<i64>,
    },
}

/// `[[region]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// Material name.
    pub material: String,
    /// Where; absent = the whole mesh.
    #[serde(rename = "where")]
    pub region: Option<WhereSpec>,
    /// Velocity vector.
    pub velocity: Option<Vec<Q<Velocity>>>,
    /// Radial velocity about the origin.
    pub radial_velocity: Option<Q<Velocity>>,
    /// Density (default ρ₀).
    pub density: Option<Q<Density>>,
    /// Specific internal energy (default 0).
    pub energy: Option<Q<SpecificEnergy>>,
    /// Pressure (sets the energy through the EOS).
    pub pressure: Option<Q<Pressure>>,
    /// Total internal energy deposited in the region, shared by mass (per unit
    /// depth in planar geometry, for the full 2π in axisymmetric geometry).
    pub energy_deposit: Option<Q<Energy>>,
}

/// A region's shape. A cell belongs to it when its centroid does.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum WhereSpec {
    /// Axis-aligned box.
    Box {
        /// Lower corner.
        lo: Vec<Q<Length>>,
        /// Upper corner.
        hi: Vec<Q<Length>>,
    },
    /// Disc.
    Circle {
        /// Centre.
        center: Vec<Q<Length>>,
        /// Radius.
        radius: Q<Length>,
    },
    /// Ball (3d).
    Sphere {
        /// Centre.
        center: Vec<Q<Length>>,
        /// Radius.
        radius: Q<Length>,
    },
    /// The one cell containing this point (or nearest to it).
    Point(Vec<Q<Length>>),
}

/// Mesh side names.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Hash)]
pub enum Side {
    /// x−.
    #[serde(rename = "x-")]
    XLo,
    /// x+.
    #[serde(rename = "x+")]
    XHi,
    /// y−.
    #[serde(rename = "y-")]
    YLo,
    /// y+.
    #[serde(rename = "y+")]
    YHi,
    /// z−.
    #[serde(rename = "z-")]
    ZLo,
    /// z+.
    #[serde(rename = "z+")]
    ZHi,
    /// Annulus inner surface.
    #[serde(rename = "r-")]
    RLo,
    /// Annulus outer surface.
    #[serde(rename = "r+")]
    RHi,
}

impl Side {
    /// Name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Side::XLo => "x-",
            Side::XHi => "x+",
            Side::YLo => "y-",
            Side::YHi => "y+",
            Side::ZLo => "z-",
            Side::ZHi => "z+",
            Side::RLo => "r-",
            Side::RHi => "r+",
        }
    }
}

pub use crate::bc::{After, BoundaryKind, Component};

/// `[[boundary]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BoundarySpec {
    /// Which side.
    pub side: Side,
    /// free | fixed | wall | velocity | outflow | inflow.
    pub kind: BoundaryKind,
    /// For velocity: the component.
    #[serde(default)]
    pub component: Component,
    /// For velocity: [[t, v], ...], piecewise linear.
    pub table: Option<Vec<(Q<Time>, Q<Velocity>)>>,
    /// For velocity: hold | free after the last point.
    #[serde(default)]
    pub after: After,
    /// For velocity on a box mesh: also hold the component the table does not
    /// drive at zero, so the face moves as a grip (a tensile test's clamped
    /// end, which cannot contract sideways); released with the table when
    /// `after = "free"`. False (the default) leaves that component free.
    #[serde(default)]
    pub grip: bool,
    /// For inflow: the material that enters (default: the scene's only
    /// material).
    pub material: Option<String>,
    /// For inflow: the density that enters.
    pub density: Option<Q<Density>>,
    /// For inflow: the velocity (u, v) it enters with.
    pub velocity: Option<Vec<Q<Velocity>>>,
    /// For inflow: its pressure (sets the energy through the EOS); for
    /// outflow: the back pressure the face holds (without it the face nodes
    /// move with the material beside them).
    pub pressure: Option<Q<Pressure>>,
    /// For inflow: its specific internal energy (default 0, or from `pressure`).
    pub energy: Option<Q<SpecificEnergy>>,
}

/// `[[load]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// node_velocity.
    pub kind: LoadKind,
    /// A point: the nearest node at t = 0.
    pub node: Vec<Q<Length>>,
    /// Velocity vector imposed.
    pub velocity: Vec<Q<Velocity>>,
    /// Until this time (then the node is free).
    pub until: Q<Time>,
}

/// Load kinds.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LoadKind {
    /// Prescribed node velocity.
    NodeVelocity,
}

/// `[viscosity]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ViscositySpec {
    /// Linear coefficient (default 0.5).
    #[serde(default = "default_linear")]
    pub linear: f64,
    /// Quadratic coefficient (default 1.0).
    #[serde(default = "default_quadratic")]
    pub quadratic: f64,
}

impl Default for ViscositySpec {
    fn default() -> Self {
        Self {
            linear: default_linear(),
            quadratic: default_quadratic(),
        }
    }
}
fn default_linear() -> f64 {
    0.5
}
fn default_quadratic() -> f64 {
    1.0
}

/// `[memory]`: what a run keeps in memory and what it recomputes.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MemorySpec {
    /// Recompute in the corrector, instead of keeping from the predictor,
    /// the step's viscous and hourglass forces (72 bytes per cell less on
    /// the patches that lend their corner forces, for a second evaluation
    /// of the viscosity and the hourglass filter; the same results bit for
    /// bit). Default false.
    #[serde(default)]
    pub lean: bool,
}

/// `[hourglass]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HourglassSpec {
    /// Flanagan–Belytschko viscous coefficient κ (default 0.1).
    #[serde(default = "default_kappa")]
    pub kappa: f64,
}

impl Default for HourglassSpec {
    fn default() -> Self {
        Self {
            kappa: default_kappa(),
        }
    }
}
fn default_kappa() -> f64 {
    0.1
}

/// `[ale]`.
#[derive(Clone, Debug, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AleSpec {
    /// Whether relaxation and remap run.
    #[serde(default)]
    pub enabled: bool,
    /// relax | eulerian.
    pub mode: Option<AleMode>,
    /// Relax every N cycles.
    pub every: Option<u64>,
    /// Relax when the distortion measure exceeds this.
    pub distortion: Option<f64>,
    /// Relaxation iterations.
    pub iterations: Option<u32>,
    /// Return the kinetic energy the momentum remap dissipates to internal
    /// energy (default true: total energy is conserved); false only reports it.
    pub return_kinetic: Option<bool>,
}

pub use crate::amr::integrate::Coarsening;

/// ALE modes.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AleMode {
    /// Equipotential relaxation.
    Relax,
    /// Return to the initial mesh.
    Eulerian,
}

/// `[amr]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AmrSpec {
    /// Number of levels (1 = no AMR).
    #[serde(default = "one")]
    pub max_levels: u32,
    /// Refinement ratio (odd, default 3).
    #[serde(default = "three")]
    pub ratio: u32,
    /// Coarse steps between regrids.
    pub regrid_interval: Option<u32>,
    /// Buffer cells around tags, in cells of the tagged level (default 1).
    pub buffer: Option<u32>,
    /// Clustering efficiency.
    pub efficiency: Option<f64>,
    /// Smallest patch side.
    pub min_patch: Option<u32>,
    /// Largest patch side.
    pub max_patch: Option<u32>,
    /// Subcycle finer levels.
    pub subcycle: Option<bool>,
    /// Leave out of the Lagrange step the cells two or more cells deep under a
    /// finer level (default true; the results are the same bit for bit, so
    /// `false` only costs time, for comparison).
    pub skip_covered: Option<bool>,
    /// How a coarse cell takes the fine cells' solution (eq. 21): with the
    /// volume defect (default) or after the paper's intermediate remap.
    pub coarsen: Option<Coarsening>,
    /// Build the initial hierarchy from a short trial run (default true when
    /// there are indicators): see `scene::build::build`.
    pub look_ahead: Option<bool>,
    /// Error indicators.
    #[serde(default)]
    pub indicator: Vec<IndicatorSpec>,
    /// Static refinement boxes.
    #[serde(default, rename = "static")]
    pub static_boxes: Vec<StaticSpec>,
}

impl Default for AmrSpec {
    fn default() -> Self {
        Self {
            max_levels: 1,
            ratio: 3,
            regrid_interval: None,
            buffer: None,
            efficiency: None,
            min_patch: None,
            max_patch: None,
            subcycle: None,
            skip_covered: None,
            coarsen: None,
            look_ahead: None,
            indicator: Vec::new(),
            static_boxes: Vec::new(),
        }
    }
}
fn one() -> u32 {
    1
}
fn three() -> u32 {
    3
}

/// `[[amr.indicator]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct IndicatorSpec {
    /// Field name.
    pub field: String,
    /// Threshold.
    pub threshold: f64,
    /// ε₀ of eq. 22, or Löhner's filter ε.
    pub epsilon: Option<f64>,
    /// `second_difference` (eq. 22, the default) or `lohner`.
    pub detector: Option<String>,
    /// The threshold on level l is `threshold × level_factor^l` (default 1).
    pub level_factor: Option<f64>,
}

/// `[[amr.static]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StaticSpec {
    /// Level to refine to.
    pub level: u32,
    /// Box.
    #[serde(rename = "box")]
    pub region: BoxSpec,
}

/// `{ lo, hi }`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Lower corner.
    pub lo: Vec<Q<Length>>,
    /// Upper corner.
    pub hi: Vec<Q<Length>>,
}

/// `[output]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Cycles between history rows (default 1).
    #[serde(default = "one_u64")]
    pub history_every: u64,
    /// µs between field dumps.
    pub fields_every: Option<Q<Time>>,
    /// µs between checkpoints.
    pub checkpoint_every: Option<Q<Time>>,
    /// µs between Rerun frames (patches, mesh, fields); default t_end / 100.
    pub rerun_every: Option<Q<Time>>,
    /// Probes.
    #[serde(default)]
    pub probe: Vec<ProbeSpec>,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            history_every: 1,
            fields_every: None,
            checkpoint_every: None,
            rerun_every: None,
            probe: Vec::new(),
        }
    }
}
fn one_u64() -> u64 {
    1
}

/// `[[output.probe]]`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Column prefix.
    pub name: String,
    /// Nearest node to this point at t = 0.
    pub node: Option<Vec<Q<Length>>>,
    /// Cell containing (nearest to) this point at t = 0.
    pub cell: Option<Vec<Q<Length>>>,
}

/// `[study]`: the scene's quantities of interest for `spall study`, and its
/// exact solution where it has one. The solver itself ignores the table.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Metric names (`max_eps_p`, `tip.y`, `max(ring.x)`, `l1_rho`, ...;
    /// see [`metric_kind`]).
    #[serde(default)]
    pub metrics: Vec<String>,
    /// The reference a study uses when its command line names none
    /// (default `uniform`).
    pub reference: Option<StudyReference>,
    /// The scene's exact solution (for `--reference exact`).
    pub exact: Option<ExactSpec>,
}

/// What a study compares its variants with.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StudyReference {
    /// The same scene on one uniform level at the finest resolution of the
    /// variants.
    Uniform,
    /// The scene's `[study.exact]` solution.
    Exact,
}

/// `exact = { kind = ... }`: an exact solution sampled at the cell centroids
/// at the run's final time.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ExactSpec {
    /// The Riemann problem of an ideal gas along `direction` (Toro, ch. 4).
    Riemann {
        /// Ratio of specific heats.
        gamma: f64,
        /// Position of the diaphragm along `direction` at t = 0.
        diaphragm: Q<Length>,
        /// State on the low side.
        left: GasState,
        /// State on the high side.
        right: GasState,
        /// Axis of the tube (default x).
        #[serde(default)]
        direction: Axis,
    },
    /// Noh's implosion of a cold ideal gas (Noh 1987).
    Noh {
        /// Planar, cylindrical or spherical.
        symmetry: Symmetry,
        /// Ratio of specific heats.
        gamma: f64,
        /// Initial density.
        rho0: Q<Density>,
        /// Initial inflow speed towards the origin (positive).
        speed: Q<Velocity>,
        /// The plane, axis or centre the gas moves to (default the
        /// coordinate origin).
        #[serde(default)]
        origin: Vec<Q<Length>>,
        /// Normal of the plane for planar symmetry (default x).
        #[serde(default)]
        direction: Axis,
    },
    /// The Sedov–Taylor point blast in a cold ideal gas (Kamm & Timmes 2007).
    Sedov {
        /// Planar, cylindrical or spherical.
        symmetry: Symmetry,
        /// Ratio of specific heats.
        gamma: f64,
        /// Ambient density.
        rho0: Q<Density>,
        /// Energy of the whole blast, internal units: per unit area
        /// (planar, half space), per unit length (cylindrical), total
        /// (spherical). A quarter-plane scene deposits a quarter of it.
        energy: f64,
        /// The blast's plane, axis or centre (default the coordinate origin).
        #[serde(default)]
        origin: Vec<Q<Length>>,
        /// Normal of the plane for planar symmetry (default x).
        #[serde(default)]
        direction: Axis,
    },
}

/// A gas state of a Riemann problem.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GasState {
    /// Density.
    pub density: Q<Density>,
    /// Velocity along the tube.
    #[serde(default)]
    pub velocity: Q<Velocity>,
    /// Pressure.
    pub pressure: Q<Pressure>,
}

/// A coordinate axis.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// x (r in axisymmetric geometry).
    #[default]
    X,
    /// y (z in axisymmetric geometry).
    Y,
    /// z.
    Z,
}

/// The symmetry of an exact solution: distance from a plane, an axis or a
/// point.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Symmetry {
    /// Distance from the plane through `origin` normal to `direction`.
    Planar,
    /// Distance from the axis through `origin` along z (in 2D planar
    /// geometry: from the point `origin` in the x-y plane; axisymmetric: r).
    Cylindrical,
    /// Distance from the point `origin`.
    Spherical,
}

impl Symmetry {
    /// 1, 2 or 3, the exact solutions' geometry index.
    pub fn index(self) -> u32 {
        match self {
            Symmetry::Planar => 1,
            Symmetry::Cylindrical => 2,
            Symmetry::Spherical => 3,
        }
    }
}
