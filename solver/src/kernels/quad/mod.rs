//! The arithmetic of quadrilateral cells (2D planar and axisymmetric, paper
//! §3): the Lagrange stages ([`lagrange`]), the remap sweeps, relaxation and
//! transport volumes ([`remap`]), and the interlevel cell operators of
//! eq. 16–21 ([`interlevel`]).

pub mod interlevel;
pub mod lagrange;
pub mod remap;
