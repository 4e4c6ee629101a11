//! Per-patch arithmetic: what one patch and its ghost layers compute, and
//! nothing above them (no level, no hierarchy, no other patch unless it is
//! handed in as data). One folder per cell shape: [`quad`] for the
//! quadrilaterals of 2D planar and axisymmetric meshes, [`hex`] for the
//! hexahedra of 3D meshes.

pub mod hex;
pub mod quad;

use serde::{Deserialize, Serialize};

/// Problem geometry.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Geometry {
    /// 2D plane strain (x, y).
    #[default]
    Planar,
    /// 2D axisymmetric: x is the radius r ≥ 0, y the axis z.
    Axisymmetric,
    /// 3D.
    #[serde(rename = "3d")]
    ThreeD,
}

impl Geometry {
    /// Name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Geometry::Planar => "planar",
            Geometry::Axisymmetric => "axisymmetric",
            Geometry::ThreeD => "3d",
        }
    }
}
