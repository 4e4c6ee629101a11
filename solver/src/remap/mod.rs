//! ALE remap (paper §3, eq. 12–15; DESIGN §3.3): the Winslow stencil and
//! the distortion measure ([`relax`]), the edge transport volumes of the
//! advection ([`swept`]), and their application to a level of patches after
//! a Lagrange step — relaxation or Eulerian return, the return to the yield
//! surface ([`ale`]) — and one directional sweep of the split second-order
//! remap of cells and nodes ([`sweep`]).

pub mod ale;
pub mod relax;
pub mod sweep;
pub mod swept;
