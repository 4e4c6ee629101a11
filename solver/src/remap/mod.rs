//! ALE remap (paper §3, eq. 12–15; DESIGN §3.3): mesh relaxation
//! ([`relax`]), the edge transport volumes of the advection ([`swept`]) and
//! the conservative second-order remap of cell densities ([`advect_cell`]).
//! The nodal (momentum) remap and the coupling to the step and the hierarchy
//! come next (issue 4); these kernels work on one block and are tested on
//! their own.

pub mod advect_cell;
pub mod relax;
pub mod swept;
