//! The arithmetic of hexahedral cells (3D, paper §3 in three dimensions):
//! storage of a block ([`extent`]), exact volumes and corner vectors
//! ([`geometry`]), the hourglass filter ([`hourglass`]) and the edge
//! viscosity on the twelve edges ([`viscosity`]), and the Lagrange step of
//! one block ([`lagrange`]) and its Eulerian remap ([`remap`]).

pub mod extent;
pub mod geometry;
pub mod hourglass;
pub mod interlevel;
pub mod lagrange;
pub mod remap;
pub mod viscosity;
