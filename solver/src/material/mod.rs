//! Material models: equation of state, strength, and (optionally) failure.
//!
//! A [`Material`] is built from a scene's `[[material]]` table. Kernels never match
//! on the model per cell: the driver matches once per row run and calls a kernel
//! monomorphised for the pair (EOS, strength).

pub mod deviator3;
pub mod eos;
pub mod failure;
pub mod strength;

pub use eos::{Eos, EosState, IdealGas, Linear, MieGruneisen};
pub use failure::{FailedMode, JcFailure, Scatter, ScatterLaw};
pub use strength::{
    Deviator, Elastic, FlowStress, JohnsonCook, NoStrength, PerfectPlastic, PowerLaw, StrainRate,
    StressUpdate,
};

/// The equation of state of a material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EosModel {
    /// P = K (ρ/ρ₀ − 1).
    Linear(Linear),
    /// Mie–Grüneisen on the Us–up Hugoniot.
    MieGruneisen(MieGruneisen),
    /// Ideal gas.
    IdealGas(IdealGas),
}

impl EosModel {
    /// Pressure and squared sound speed (dispatches once; not for inner loops).
    pub fn state(&self, rho: f64, e: f64) -> EosState {
        match self {
            EosModel::Linear(m) => m.state(rho, e),
            EosModel::MieGruneisen(m) => m.state(rho, e),
            EosModel::IdealGas(m) => m.state(rho, e),
        }
    }

    /// Specific internal energy giving pressure `p` at density `rho`, if the
    /// model depends on energy.
    pub fn energy_for_pressure(&self, rho: f64, p: f64) -> Option<f64> {
        match self {
            EosModel::Linear(m) => m.energy_for_pressure(rho, p),
            EosModel::MieGruneisen(m) => m.energy_for_pressure(rho, p),
            EosModel::IdealGas(m) => m.energy_for_pressure(rho, p),
        }
    }
}

/// The deviatoric response of a material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StrengthModel {
    /// No strength (a fluid): no deviatoric stress is stored or computed.
    Fluid,
    /// Elastic, no yield.
    Elastic(Elastic),
    /// Perfectly plastic.
    PerfectPlastic(PerfectPlastic),
    /// Power-law hardening (paper §2).
    PowerLaw(PowerLaw),
    /// Johnson–Cook.
    JohnsonCook(JohnsonCook),
}

impl StrengthModel {
    /// Shear modulus (0 for a fluid).
    pub fn shear_modulus(&self) -> f64 {
        match self {
            StrengthModel::Fluid => 0.0,
            StrengthModel::Elastic(m) => m.shear_modulus(),
            StrengthModel::PerfectPlastic(m) => m.shear_modulus(),
            StrengthModel::PowerLaw(m) => m.shear_modulus(),
            StrengthModel::JohnsonCook(m) => m.shear_modulus(),
        }
    }

    /// Strain-hardening part of the flow stress Y_h(εp) (∞ for elastic, 0 for
    /// a fluid).
    pub fn hardening(&self, eps_p: f64) -> f64 {
        match self {
            StrengthModel::Fluid => 0.0,
            StrengthModel::Elastic(m) => m.hardening(eps_p).0,
            StrengthModel::PerfectPlastic(m) => m.hardening(eps_p).0,
            StrengthModel::PowerLaw(m) => m.hardening(eps_p).0,
            StrengthModel::JohnsonCook(m) => m.hardening(eps_p).0,
        }
    }

    /// Flow stress Y at `eps_p` and homologous temperature `t_star` at the
    /// reference strain rate (for states set outside the stress update, which
    /// know no strain rate: the remap's return to the yield surface).
    pub fn quasi_static_flow_stress(&self, eps_p: f64, t_star: f64) -> f64 {
        match self {
            StrengthModel::JohnsonCook(m) => m.flow(eps_p, 0.0, t_star).0,
            _ => self.hardening(eps_p),
        }
    }

    /// Whether the model carries deviatoric stress.
    pub fn has_stress(&self) -> bool {
        !matches!(self, StrengthModel::Fluid)
    }
}

/// Temperature from internal energy, for the homologous temperature of
/// Johnson–Cook: T = T_room + e / c_v and T* = (T − T_room)/(T_melt − T_room).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thermal {
    /// Specific heat c_v (Mbar·cm³/(g·K)).
    pub cv: f64,
    /// Room temperature (K).
    pub t_room: f64,
    /// Melting temperature (K).
    pub t_melt: f64,
}

impl Thermal {
    /// Homologous temperature T* for specific internal energy `e` (may be < 0).
    #[inline]
    pub fn t_star(&self, e: f64) -> f64 {
        (e / self.cv) / (self.t_melt - self.t_room)
    }
}

/// One material of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name from the scene.
    pub name: String,
    /// Reference density ρ₀ (g/cm³).
    pub rho0: f64,
    /// Equation of state.
    pub eos: EosModel,
    /// Strength.
    pub strength: StrengthModel,
    /// Temperature model, when `cv`, `t_room` and `t_melt` are all given.
    pub thermal: Option<Thermal>,
    /// Johnson–Cook damage and failure, when the scene gives `failure`.
    pub failure: Option<JcFailure>,
}

impl Material {
    /// Squared longitudinal sound speed c_L² = c_bulk² + 4G/(3ρ), the speed that
    /// limits the time step of a solid.
    pub fn longitudinal_c2(&self, rho: f64, e: f64) -> f64 {
        self.eos.state(rho, e).sound_speed2 + 4.0 * self.strength.shear_modulus() / (3.0 * rho)
    }
}
