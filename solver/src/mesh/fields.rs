//! The field table: every field a patch can carry, with the properties the
//! generic operators (ghost fill, output, and later refine/coarsen/advect) need.
//!
//! Time levels: a field named `x_0` holds time level n (the last good state) and
//! `x_1` holds level n+1 (first the predictor's values, then the corrector's).
//! Nothing else uses numeric suffixes. A step writes only `_1` arrays and swaps
//! them in when the whole step has succeeded, so a failed step leaves level n
//! intact.

/// Where a field lives on the staggered mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Centring {
    /// Node-centred (positions, velocities, nodal mass).
    Node,
    /// Cell-centred (everything else).
    Cell,
}

/// The extensive quantity a field is a density of (paper eq. 17–18), i.e. the
/// basis X of the conservative interlevel operators φX.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// Per unit volume V (ρ, s, εp, D).
    Volume,
    /// Per unit cell mass m (specific internal energy, through total energy).
    Mass,
    /// Per unit nodal mass m̃ (velocity).
    NodalMass,
    /// Not interpolated conservatively: geometry (node positions) or recomputed
    /// from other fields (pressure, sound speed, failure flag).
    Derived,
}

/// Cell fields, in the order of [`CELL_FIELDS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CellField {
    /// Cell mass (g, or g per unit depth / per radian in 2D); constant in Lagrange.
    Mass,
    /// Cell volume.
    Volume,
    /// Density ρ = m/V.
    Density,
    /// Specific internal energy e.
    Energy,
    /// Pressure P.
    Pressure,
    /// Longitudinal sound speed.
    SoundSpeed,
    /// Deviatoric stress s_xx.
    StressXx,
    /// Deviatoric stress s_yy.
    StressYy,
    /// Deviatoric stress s_xy.
    StressXy,
    /// Equivalent plastic strain εp.
    EpsP,
    /// Johnson–Cook damage D (failed when D ≥ 1).
    Damage,
}

/// Static properties of one cell field.
#[derive(Clone, Copy, Debug)]
pub struct FieldInfo {
    /// The field.
    pub field: CellField,
    /// Name used in output files.
    pub name: &'static str,
    /// Interpolation basis (eq. 18).
    pub basis: Basis,
    /// Whether interpolation must keep it non-negative (εp, damage).
    pub positive: bool,
    /// Whether the field is advected in a remap (false: recomputed afterwards).
    pub advected: bool,
    /// The least physics whose patches carry it.
    pub needs: Carried,
}

/// The optional cell fields a patch carries, by the physics of the scene
/// (ordered: each carries the fields of those before it), so a scene pays
/// only for what it models.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Carried {
    /// Fluids only: no deviator, εp or damage arrays.
    #[default]
    Fluid,
    /// A material has strength: deviatoric stress, εp and its hardening.
    Strength,
    /// A material with strength can also fail: Johnson–Cook damage and the
    /// failure-strain scatter too.
    Failure,
}

impl Carried {
    /// Whether deviatoric stress and εp are carried.
    pub fn strength(self) -> bool {
        self >= Carried::Strength
    }

    /// Whether damage and the failure scatter are carried.
    pub fn damage(self) -> bool {
        self == Carried::Failure
    }

    /// Whether the field `f` is carried.
    pub fn has(self, f: CellField) -> bool {
        self >= CELL_FIELDS[f as usize].needs
    }
}

impl From<bool> for Carried {
    /// `true`: every field (strength and failure); `false`: fluids only.
    fn from(strength: bool) -> Self {
        if strength {
            Carried::Failure
        } else {
            Carried::Fluid
        }
    }
}

/// The table of cell fields.
#[rustfmt::skip]
pub const CELL_FIELDS: [FieldInfo; 11] = [
    FieldInfo { field: CellField::Mass, name: "mass", basis: Basis::Derived, positive: true, advected: true, needs: Carried::Fluid },
    FieldInfo { field: CellField::Volume, name: "volume", basis: Basis::Derived, positive: true, advected: true, needs: Carried::Fluid },
    FieldInfo { field: CellField::Density, name: "rho", basis: Basis::Volume, positive: true, advected: false, needs: Carried::Fluid },
    FieldInfo { field: CellField::Energy, name: "e", basis: Basis::Mass, positive: false, advected: true, needs: Carried::Fluid },
    FieldInfo { field: CellField::Pressure, name: "p", basis: Basis::Derived, positive: false, advected: false, needs: Carried::Fluid },
    FieldInfo { field: CellField::SoundSpeed, name: "c", basis: Basis::Derived, positive: true, advected: false, needs: Carried::Fluid },
    FieldInfo { field: CellField::StressXx, name: "s_xx", basis: Basis::Volume, positive: false, advected: true, needs: Carried::Strength },
    FieldInfo { field: CellField::StressYy, name: "s_yy", basis: Basis::Volume, positive: false, advected: true, needs: Carried::Strength },
    FieldInfo { field: CellField::StressXy, name: "s_xy", basis: Basis::Volume, positive: false, advected: true, needs: Carried::Strength },
    FieldInfo { field: CellField::EpsP, name: "eps_p", basis: Basis::Volume, positive: true, advected: true, needs: Carried::Strength },
    FieldInfo { field: CellField::Damage, name: "damage", basis: Basis::Volume, positive: true, advected: true, needs: Carried::Failure },
];

/// Node fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NodeField {
    /// x (r in axisymmetric geometry).
    X,
    /// y (z in axisymmetric geometry).
    Y,
    /// Velocity u (x component).
    U,
    /// Velocity v (y component).
    V,
}

/// All node fields that make up the state.
pub const NODE_FIELDS: [NodeField; 4] = [NodeField::X, NodeField::Y, NodeField::U, NodeField::V];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_in_enum_order_and_names_are_unique() {
        let mut names = std::collections::HashSet::new();
        for info in CELL_FIELDS.iter() {
            assert!(names.insert(info.name));
        }
        assert_eq!(CELL_FIELDS[CellField::EpsP as usize].field, CellField::EpsP);
        for (k, info) in CELL_FIELDS.iter().enumerate() {
            assert_eq!(info.field as usize, k);
        }
    }
}
