//! Mesh data: index boxes, patches with their fields and scratch, and the
//! field table.

pub mod chunk;
pub mod fields;
pub mod patch;
