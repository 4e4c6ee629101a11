//! ALE remap (paper §3, eq. 12–15; DESIGN §3.3): mesh relaxation
//! ([`relax`]), the edge transport volumes of the advection ([`swept`]), the
//! conservative second-order remap of cell densities ([`advect_cell`]) and of
//! nodal velocities on the dual mesh ([`advect_node`]). These
//! block kernels are tested on their own; [`ale`] applies the method to a
//! level of patches after a Lagrange step.

pub mod advect_cell;
pub mod advect_node;
pub mod ale;
pub mod relax;
pub mod swept;
