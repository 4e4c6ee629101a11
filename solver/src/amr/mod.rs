//! The patch hierarchy of block-structured AMR on the moving mesh (paper §4;
//! Berger & Colella 1989), and the drivers that run the per-patch kernels
//! over it:
//!
//! * [`level`] — a level's patches, their boundary conditions and scratch,
//!   its ghost fills; the [`level::Hierarchy`];
//! * [`step`] — the Lagrange step of one level (predict, exchange, correct);
//! * [`integrate`] — the subcycled step of the hierarchy and its
//!   synchronisation;
//! * [`interlevel`] — refinement, coarsening, coarse–fine links, reflux;
//! * [`remap`] — the ALE remap of a level and of a hierarchy;
//! * [`tag`], [`cluster`], [`regrid`] — eq. 22 indicators, Berger–Rigoutsos
//!   clustering, and building the finer levels;
//! * [`hex_hierarchy`] — 3D levels nested on the moving mesh: interface,
//!   reflux, eq. 21, subcycling;
//! * [`hex_level`] — a 3D level of hexahedral blocks over ranks, its step
//!   with the ghost copies between the stages;
//! * [`view`] — what a rank reads of a level's patches while it builds
//!   another over it (its own, and windows of the others').

pub mod cluster;
pub mod hex_hierarchy;
pub mod hex_level;
pub mod integrate;
pub mod interlevel;
pub mod level;
pub mod links;
pub mod regrid;
pub mod remap;
pub mod step;
pub mod tag;
pub mod view;
