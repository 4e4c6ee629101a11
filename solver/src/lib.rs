//! spall-solver: the numerics of spall, a staggered-grid Lagrangian and ALE
//! solid-dynamics solver with patch-based adaptive mesh refinement on the
//! moving mesh, for metals under impact.
//!
//! The modules are layers; each imports only from the ones listed before it
//! list (`tests/layers.rs` checks it, `docs/architecture.md` draws it):
//! * [`error`] — the crate's one error type (usable from every layer);
//! * [`exact`] — exact solutions (Riemann, Noh, Sedov) for verification and
//!   `spall study --reference exact`; depends on nothing but `std`;
//! * [`boxes`] — index boxes and domains, the metadata every process holds;
//! * [`mesh`] — the data of one patch: fields, structure of arrays, ghosts;
//! * [`bc`] — boundary conditions: constraints, drives, velocity tables,
//!   the coarse–fine interface, mirror fills;
//! * [`material`] — equations of state, strength and failure;
//! * [`kernels`] — per-patch arithmetic, one folder per cell shape
//!   ([`kernels::quad`]): Lagrange stages, remap sweeps, interlevel cell
//!   operators; they see one patch and its ghosts, nothing above;
//! * [`comm`] — the [`comm::Comm`] trait between processes;
//! * [`distribution`] — copy plans between patches (ghost exchange);
//! * [`amr`] — levels, the hierarchy and their drivers: the level step,
//!   subcycling and synchronisation, regrid, reflux, remap on a hierarchy;
//! * [`diagnostics`] — audits, maxima, probes, fragments, output tables;
//! * [`checkpoint`] — a run's state as plain data;
//! * [`simulation`] — [`Simulation`]: `step()`, audits, observations;
//! * [`scene`] — scene schema, units, `--set` overrides, validation, and
//!   the build of a [`Simulation`] from a scene (imported by nothing below).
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
pub mod bc;
pub mod boxes;
pub mod checkpoint;
pub mod comm;
pub mod diagnostics;
pub mod distribution;
pub mod error;
pub mod exact;
pub mod kernels;
pub mod material;
pub mod mesh;
pub mod scene;
pub mod simulation;

pub use error::{CellLoc, CellLoc3, Result, SceneIssue, SolverError};
pub use scene::Scene;
pub use simulation::Simulation;
pub use simulation::hex::HexSimulation;

impl Simulation {
    /// Build a simulation from a validated scene (after its
    /// [`scene::preflight::preflight`]).
    pub fn from_scene(scene: &Scene) -> Result<Simulation> {
        scene::preflight::preflight(scene)?;
        scene::build::build(scene)
    }

    /// Build a simulation from a validated scene over the ranks of `comm`
    /// (every rank calls it): each level is spread over them as it is made,
    /// and each rank sets up and steps the patches it owns.
    pub fn from_scene_on(
        scene: &Scene,
        comm: std::sync::Arc<dyn comm::Comm>,
    ) -> Result<Simulation> {
        scene::preflight::preflight(scene)?;
        scene::build::build_on(scene, comm)
    }

    /// Continue a run: build `scene` (which must be the scene that wrote the
    /// state, up to its end time and outputs) and put `state` into it.
    pub fn restore(scene: &Scene, state: &checkpoint::RunState) -> Result<Simulation> {
        Self::restore_on(scene, state, Simulation::serial_comm())
    }

    /// [`Simulation::restore`] over the ranks of `comm`: every rank builds
    /// its patches and puts in their data from `state`, which needs to hold
    /// only those (a failure on one rank is a failure on all).
    pub fn restore_on(
        scene: &Scene,
        state: &checkpoint::RunState,
        comm: std::sync::Arc<dyn comm::Comm>,
    ) -> Result<Simulation> {
        let mut plain = scene.clone();
        plain.amr.look_ahead = Some(false);
        let sim = Self::from_scene_on(&plain, comm.clone())?;
        let restored = sim.restore_state(state);
        // Every rank learns whether every rank could restore.
        let ok = comm::all(&*comm, restored.is_ok());
        match restored {
            Err(e) => Err(e),
            Ok(_) if !ok => Err(SolverError::Steering(
                "another rank could not restore its patches from the checkpoint".into(),
            )),
            Ok(s) => Ok(s),
        }
    }

    /// Read, override, validate and build in one call.
    pub fn from_text(text: &str, overrides: &[String]) -> Result<Simulation> {
        let scene = scene::load(text, overrides)?;
        Self::from_scene(&scene).map_err(|e| scene::attribute(text, overrides, e))
    }
}

impl HexSimulation {
    /// Build the 3D run of a validated scene (`geometry = "3d"`).
    pub fn from_scene(scene: &Scene) -> Result<HexSimulation> {
        Self::from_scene_on(scene, std::sync::Arc::new(comm::Serial))
    }

    /// Build the 3D run of a validated scene spread over the ranks of
    /// `comm`: each rank builds the blocks it owns.
    pub fn from_scene_on(
        scene: &Scene,
        comm: std::sync::Arc<dyn comm::Comm>,
    ) -> Result<HexSimulation> {
        scene::preflight::preflight(scene)?;
        scene::build_hex::build_hex_on(scene, comm)
    }

    /// Continue a 3D run: build `scene` (the scene that wrote the state, up
    /// to its end time and outputs) and put `state` into it.
    pub fn restore_scene(scene: &Scene, state: &checkpoint::HexState) -> Result<HexSimulation> {
        Self::from_scene(scene)?.restore(state)
    }

    /// [`HexSimulation::restore_scene`] over the ranks of `comm`: every rank
    /// takes its blocks' part of `state`.
    pub fn restore_scene_on(
        scene: &Scene,
        state: &checkpoint::HexState,
        comm: std::sync::Arc<dyn comm::Comm>,
    ) -> Result<HexSimulation> {
        Self::from_scene_on(scene, comm)?.restore(state)
    }

    /// Read, override, validate and build in one call.
    pub fn from_text(text: &str, overrides: &[String]) -> Result<HexSimulation> {
        let scene = scene::load(text, overrides)?;
        Self::from_scene(&scene).map_err(|e| scene::attribute(text, overrides, e))
    }
}
