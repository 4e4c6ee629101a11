//! The ALE remap of one patch (paper §3, eq. 12–15): the Winslow stencil
//! and the distortion measure ([`relax`]), the edge transport volumes of the
//! advection ([`swept`]), the patch's setup, targets, transport volumes and
//! finish ([`ale`]), and one directional sweep of the split second-order
//! remap of cells and nodes ([`sweep`]). `amr::remap` runs them over a level
//! and a hierarchy.

pub mod ale;
pub mod relax;
pub mod state;
pub mod sweep;
pub mod swept;
