//! Scene numbers with dimensions: a key typed `Q<Pressure>` accepts a plain
//! number (internal units: cm, g, µs, K) or a string with a unit of the right
//! dimension, such as `"76 GPa"`.

use super::units::{Dim, parse_with_dim};
use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::fmt;
use std::marker::PhantomData;

/// A physical dimension known at compile time.
pub trait Dimension {
    /// The dimension.
    const DIM: Dim;
}

macro_rules! dims {
    ($($(#[$m:meta])* $name:ident => $dim:ident;)*) => {$(
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Default)]
        pub struct $name;
        impl Dimension for $name {
            const DIM: Dim = Dim::$dim;
        }
    )*};
}

dims! {
    /// No dimension.
    Dimensionless => DIMENSIONLESS;
    /// cm.
    Length => LENGTH;
    /// µs.
    Time => TIME;
    /// K.
    Temperature => TEMPERATURE;
    /// cm/µs.
    Velocity => VELOCITY;
    /// g/cm³.
    Density => DENSITY;
    /// Mbar.
    Pressure => PRESSURE;
    /// Mbar·cm³/g = cm²/µs².
    SpecificEnergy => SPECIFIC_ENERGY;
    /// Mbar·cm³/(g·K).
    SpecificHeat => SPECIFIC_HEAT;
    /// 1/µs.
    StrainRate => STRAIN_RATE;
    /// g·cm²/µs² (10⁵ J).
    Energy => ENERGY;
}

/// A number in internal units, read from a plain number or a unit string of
/// dimension `D`.
#[derive(Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct Q<D>(pub f64, PhantomData<D>);

impl<D> Q<D> {
    /// Wrap a value already in internal units.
    pub const fn new(v: f64) -> Self {
        Q(v, PhantomData)
    }
    /// The value in internal units.
    #[inline]
    pub fn get(self) -> f64 {
        self.0
    }
}

impl<D> fmt::Debug for Q<D> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl<D> Serialize for Q<D> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.0)
    }
}

struct QVisitor<D>(PhantomData<D>);

impl<'de, D: Dimension> Visitor<'de> for QVisitor<D> {
    type Value = Q<D>;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match D::DIM.example() {
            Some(ex) if D::DIM != Dim::DIMENSIONLESS => {
                write!(
                    f,
                    "a number or a {} with a unit such as \"{ex}\"",
                    D::DIM.name()
                )
            }
            _ => write!(f, "a number"),
        }
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Q<D>, E> {
        if v.is_finite() {
            Ok(Q::new(v))
        } else {
            Err(E::custom(format!("{v} is not a finite number")))
        }
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Q<D>, E> {
        Ok(Q::new(v as f64))
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Q<D>, E> {
        Ok(Q::new(v as f64))
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<Q<D>, E> {
        parse_with_dim(v, D::DIM)
            .map(Q::new)
            .map_err(|e| E::custom(e.message))
    }
}

impl<'de, D: Dimension> Deserialize<'de> for Q<D> {
    fn deserialize<De: Deserializer<'de>>(d: De) -> Result<Self, De::Error> {
        d.deserialize_any(QVisitor(PhantomData))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct T {
        k: Q<Pressure>,
        v: Vec<Q<Velocity>>,
    }

    #[test]
    fn numbers_and_unit_strings() {
        let t: T = toml::from_str("k = \"76 GPa\"\nv = [0, \"-250 m/s\", 1.5]").expect("parses");
        assert!((t.k.get() - 0.76).abs() < 1e-15);
        assert_eq!(
            t.v.iter().map(|q| q.get()).collect::<Vec<_>>(),
            vec![0.0, -0.025, 1.5]
        );
    }

    #[test]
    fn wrong_dimension_is_rejected_with_both_names() {
        let e = toml::from_str::<T>("k = \"250 m/s\"\nv = []")
            .err()
            .expect("fails");
        let m = e.to_string();
        assert!(m.contains("pressure") && m.contains("velocity"), "{m}");
    }
}
