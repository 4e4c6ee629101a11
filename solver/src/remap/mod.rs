//! ALE remap (paper §3, eq. 12–15; DESIGN §3.3): mesh relaxation
//! ([`relax`]), the edge transport volumes of the advection ([`swept`]), the
//! conservative second-order remap of cell densities ([`advect_cell`]) and of
//! nodal velocities on the dual mesh ([`advect_node`]). The coupling to the
//! step (history variables, return to the yield surface, pressure), to the
//! patches' ghost layers and to the hierarchy comes next (issue 4); these
//! kernels work on one block and are tested on their own.

pub mod advect_cell;
pub mod advect_node;
pub mod relax;
pub mod swept;
