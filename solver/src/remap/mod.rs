//! ALE remap (paper §3, eq. 12–15; DESIGN §3.3): mesh relaxation
//! ([`relax`]) and the edge transport volumes of the advection ([`swept`]).
//! The conservative advection of cell and nodal quantities and its coupling to
//! the step come next (issue 4); these kernels are pure geometry, tested on
//! their own.

pub mod relax;
pub mod swept;
