//! spall-solver: the numerics of spall, a staggered-grid Lagrangian (and, as it
//! grows, ALE and adaptive) solid-dynamics solver for metals under impact.
//!
//! Module map (the folders are the architecture, see DESIGN.md §3):
//! * [`scene`] — scene schema, units, `--set` overrides, validation, build;
//! * [`mesh`] — index boxes ([`mesh::ibox::IBox`]), patches and their fields;
//! * [`material`] — equations of state and strength models;
//! * [`lagrange`] — the predictor–corrector step, one kernel per file;
//! * [`amr`] — levels, the hierarchy, ghost fill;
//! * [`parallel`] — the [`parallel::Comm`] trait behind patch ownership;
//! * [`diagnostics`] — energy and mass audits, maxima, output tables;
//! * [`simulation`] — [`Simulation`]: `step()`, audits, observations.
//!
//! The solver does no I/O beyond reading scene text and never touches a
//! terminal or the network.
//!
//! # References
//! * \[P\] "Modeling material responses by arbitrary Lagrangian Eulerian
//!   formulation and adaptive mesh refinement method" (LLNL). Equation numbers
//!   "eq. N" and step numbers "step N" in this crate are this paper's.
//! * \[W99\] M. L. Wilkins, *Computer Simulation of Dynamic Phenomena*, Springer 1999.
//! * \[CSW98\] E. J. Caramana, M. J. Shashkov, P. P. Whalen, "Formulations of
//!   artificial viscosity for multidimensional shock wave computations",
//!   J. Comput. Phys. 144 (1998) 70–97.
//! * \[CBSW98\] E. J. Caramana, D. E. Burton, M. J. Shashkov, P. P. Whalen, "The
//!   construction of compatible hydrodynamics algorithms utilizing conservation
//!   of total energy", J. Comput. Phys. 146 (1998) 227–262.
//! * \[FB81\] D. P. Flanagan, T. Belytschko, "A uniform strain hexahedron and
//!   quadrilateral with orthogonal hourglass control", IJNME 17 (1981) 679–706.
//! * \[JC83\] G. R. Johnson, W. H. Cook, 7th Int. Symp. on Ballistics (1983) 541–547.
//! * \[M13\] P.-H. Maire et al., "A nominally second-order cell-centered
//!   Lagrangian scheme for simulating elastic–plastic flows on two-dimensional
//!   unstructured grids", J. Comput. Phys. 235 (2013) 626–665.

// `!(x > 0.0)` is used on purpose throughout: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Numerical loops index several arrays in lockstep; iterators would hide it.
#![allow(clippy::needless_range_loop)]

pub mod amr;
pub mod checkpoint;
pub mod diagnostics;
pub mod error;
pub mod lagrange;
pub mod material;
pub mod mesh;
pub mod parallel;
pub mod remap;
pub mod scene;
pub mod simulation;

pub use error::{CellLoc, Result, SceneIssue, SolverError};
pub use scene::Scene;
pub use simulation::Simulation;

impl Simulation {
    /// Build a simulation from a validated scene.
    pub fn from_scene(scene: &Scene) -> Result<Simulation> {
        scene::build::build(scene)
    }

    /// Read, override, validate and build in one call.
    pub fn from_text(text: &str, overrides: &[String]) -> Result<Simulation> {
        let scene = scene::load(text, overrides)?;
        Self::from_scene(&scene)
    }
}
