//! Exact (analytic or semi-analytic) reference solutions for hydrodynamics
//! verification.
//!
//! Every solution in this module is a pure function of its physical inputs,
//! uses `f64` throughout and depends on nothing but `std`, so that it can act
//! as an independent oracle for the numerical solver:
//!
//! * [`riemann`] — the exact Riemann solver for the one-dimensional Euler
//!   equations of an ideal gas (E. F. Toro, *Riemann Solvers and Numerical
//!   Methods for Fluid Dynamics*, 3rd ed., Springer 2009, chapter 4).
//! * [`noh`] — the Noh implosion in planar, cylindrical and spherical geometry
//!   (W. F. Noh, *J. Comput. Phys.* 72, 78–120, 1987).
//! * [`sedov`] — the Sedov–Taylor point blast in planar, cylindrical and
//!   spherical geometry (J. R. Kamm & F. X. Timmes, *On efficient generation
//!   of numerically robust Sedov solutions*, LA-UR-07-2849, 2007).

pub mod noh;
pub mod riemann;
pub mod sedov;
