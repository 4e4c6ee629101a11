//! Exact solution of the Noh implosion problem.
//!
//! Source: W. F. Noh, "Errors for calculations of strong shocks using an
//! artificial viscosity and an artificial heat flux", *J. Comput. Phys.* 72,
//! 78–120 (1987): the infinite-strength shock problems (planar, cylindrical
//! and spherical implosion of a cold ideal gas).
//!
//! A cold (`p = 0`, `e = 0`) ideal gas of uniform density `rho0` moves
//! towards the origin (the plane `x = 0`, the axis or the centre) with the
//! uniform speed `u0`. At `t = 0+` an infinitely strong shock forms at the
//! origin and travels outwards with constant speed `D = (gamma - 1) u0 / 2`,
//! leaving behind gas at rest. With `m = 1, 2, 3` for planar, cylindrical and
//! spherical symmetry and `r` the distance from the origin, the solution is
//!
//! * behind the shock, `r < D t` (strong-shock Rankine–Hugoniot state, the
//!   kinetic energy of the inflow converted entirely into heat):
//!   `rho = rho0 ((gamma + 1)/(gamma - 1))^m`, `u = 0`, `e = u0^2 / 2`,
//!   `p = (gamma - 1) rho e`;
//! * ahead of the shock, `r >= D t` (convergent cold flow, obtained from the
//!   continuity equation along the straight particle paths `r(t) = r_0 - u0 t`):
//!   `rho = rho0 (1 + u0 t / r)^(m - 1)`, `u = -u0`, `p = 0`, `e = 0`.
//!
//! Velocities are radial and signed: negative means towards the origin.

/// The fluid state of the Noh problem at one point, see [`state`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NohState {
    /// Mass density.
    pub rho: f64,
    /// Radial velocity; negative values point towards the origin.
    pub u: f64,
    /// Pressure, `p = (gamma - 1) rho e`.
    pub p: f64,
    /// Specific internal energy.
    pub e: f64,
}

/// Speed of the reflected (outgoing) shock, `D = (gamma - 1) u0 / 2`.
///
/// This follows from the Rankine–Hugoniot conditions for a shock that brings
/// the cold inflow with speed `u0` to rest: mass conservation
/// `rho_2 D = rho_1 (D + u0)` and the strong-shock density ratio
/// `rho_2 / rho_1 = (gamma + 1)/(gamma - 1)` give `D = (gamma - 1) u0 / 2`
/// (Noh 1987). The result does not depend on the geometry.
///
/// # Panics
///
/// Panics if `gamma <= 1`, if `u0 < 0` or if either is not finite.
pub fn shock_speed(gamma: f64, u0: f64) -> f64 {
    check_gas(gamma, u0);
    0.5 * (gamma - 1.0) * u0
}

/// Position of the reflected shock at time `t`, `r_s = D t` with `D` from
/// [`shock_speed`].
///
/// # Panics
///
/// Panics under the conditions listed for [`shock_speed`] or if `t < 0` or is
/// not finite.
pub fn shock_radius(gamma: f64, u0: f64, t: f64) -> f64 {
    assert!(
        t.is_finite() && t >= 0.0,
        "noh: time must be finite and non-negative, got t = {t}"
    );
    shock_speed(gamma, u0) * t
}

/// Exact Noh solution at distance `r >= 0` from the origin and time `t >= 0`.
///
/// `m` selects the geometry (1 planar, 2 cylindrical, 3 spherical), `rho0` is
/// the initial density and `u0 >= 0` the initial inflow speed (a positive
/// number meaning "towards the origin"). The shocked region is the open
/// interval `r < D t`; the point `r = D t` itself is reported with the
/// pre-shock state. The states are (module docs, Noh 1987):
///
/// * post-shock: `rho = rho0 ((gamma+1)/(gamma-1))^m`, `u = 0`,
///   `e = u0^2 / 2`, `p = (gamma - 1) rho e`;
/// * pre-shock: `rho = rho0 (1 + u0 t / r)^(m-1)`, `u = -u0`, `p = e = 0`.
///
/// At `t = 0` every point (including `r = 0`) carries the initial state
/// `rho = rho0`, `u = -u0`, `p = e = 0`.
///
/// # Panics
///
/// Panics if `m` is not 1, 2 or 3, if `gamma <= 1`, `rho0 <= 0`, `u0 < 0`,
/// `r < 0` or `t < 0`, or if any argument is not finite.
pub fn state(m: u32, gamma: f64, rho0: f64, u0: f64, r: f64, t: f64) -> NohState {
    assert!(
        (1..=3).contains(&m),
        "noh: geometry m must be 1 (planar), 2 (cylindrical) or 3 (spherical), got {m}"
    );
    check_gas(gamma, u0);
    assert!(
        rho0.is_finite() && rho0 > 0.0,
        "noh: initial density must be finite and positive, got rho0 = {rho0}"
    );
    assert!(
        r.is_finite() && r >= 0.0,
        "noh: radius must be finite and non-negative, got r = {r}"
    );
    let r_shock = shock_radius(gamma, u0, t);
    // `m` is 1, 2 or 3 here, so the conversion is exact.
    let exponent = m as i32;

    if r < r_shock {
        let compression = (gamma + 1.0) / (gamma - 1.0);
        let rho = rho0 * compression.powi(exponent);
        let e = 0.5 * u0 * u0;
        NohState {
            rho,
            u: 0.0,
            p: (gamma - 1.0) * rho * e,
            e,
        }
    } else {
        // Pre-shock convergent flow. For t = 0 the factor is exactly 1; for
        // t > 0 the pre-shock region has r >= D t > 0 unless u0 = 0, in which
        // case the factor is again exactly 1.
        let focusing = if t == 0.0 || u0 == 0.0 {
            1.0
        } else {
            1.0 + u0 * t / r
        };
        NohState {
            rho: rho0 * focusing.powi(exponent - 1),
            u: -u0,
            p: 0.0,
            e: 0.0,
        }
    }
}

fn check_gas(gamma: f64, u0: f64) {
    assert!(
        gamma.is_finite() && gamma > 1.0,
        "noh: adiabatic index must be finite and > 1, got gamma = {gamma}"
    );
    assert!(
        u0.is_finite() && u0 >= 0.0,
        "noh: inflow speed u0 must be finite and non-negative (positive = inward), got u0 = {u0}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    const GAMMA: f64 = 5.0 / 3.0;
    const T: f64 = 0.6;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn shock_position_for_gamma_five_thirds() {
        assert!(close(shock_speed(GAMMA, 1.0), 1.0 / 3.0, 1e-15));
        assert!(close(shock_radius(GAMMA, 1.0, T), 0.2, 1e-15));
    }

    #[test]
    fn plateau_states_in_all_geometries() {
        let expected_rho = [4.0, 16.0, 64.0];
        for (m, &rho) in (1..=3).zip(expected_rho.iter()) {
            for &r in &[0.0, 0.05, 0.1, 0.199_999] {
                let s = state(m, GAMMA, 1.0, 1.0, r, T);
                assert!(close(s.rho, rho, 1e-14), "m = {m}, r = {r}: {s:?}");
                assert!(close(s.p, rho / 3.0, 1e-14), "m = {m}, r = {r}: {s:?}");
                assert!(close(s.e, 0.5, 1e-15), "m = {m}, r = {r}: {s:?}");
                assert_eq!(s.u, 0.0);
            }
        }
    }

    #[test]
    fn pre_shock_states_in_all_geometries() {
        for m in 1..=3 {
            for &r in &[0.2, 0.3, 0.5, 1.0] {
                let s = state(m, GAMMA, 1.0, 1.0, r, T);
                let expected = (1.0 + T / r).powi(m as i32 - 1);
                assert!(close(s.rho, expected, 1e-14), "m = {m}, r = {r}: {s:?}");
                assert_eq!((s.u, s.p, s.e), (-1.0, 0.0, 0.0));
            }
            // Just ahead of the shock (r = 0.2, t = 0.6) the density is
            // 4^(m - 1): 1, 4 and 16.
            let s = state(m, GAMMA, 1.0, 1.0, 0.2, T);
            assert!(close(s.rho, 4f64.powi(m as i32 - 1), 1e-14));
        }
    }

    #[test]
    fn jump_conditions_hold_across_the_shock() {
        // Mass, momentum and energy fluxes through the shock moving with D,
        // evaluated in the shock frame, must balance (Rankine–Hugoniot).
        for m in 1..=3 {
            let (rho0, u0, gamma, t) = (1.7, 2.3, 1.4, 0.9);
            let d = shock_speed(gamma, u0);
            let rs = d * t;
            let pre = state(m, gamma, rho0, u0, rs * (1.0 + 1e-12), t);
            let post = state(m, gamma, rho0, u0, rs * (1.0 - 1e-12), t);
            let (w1, w2) = (pre.u - d, post.u - d);
            let mass = (pre.rho * w1, post.rho * w2);
            let mom = (pre.rho * w1 * w1 + pre.p, post.rho * w2 * w2 + post.p);
            let en = (
                pre.rho * w1 * (pre.e + 0.5 * w1 * w1) + pre.p * w1,
                post.rho * w2 * (post.e + 0.5 * w2 * w2) + post.p * w2,
            );
            assert!(close(mass.0, mass.1, 1e-9), "m = {m}: {mass:?}");
            assert!(close(mom.0, mom.1, 1e-9), "m = {m}: {mom:?}");
            assert!(close(en.0, en.1, 1e-9), "m = {m}: {en:?}");
        }
    }

    #[test]
    fn initial_state_at_time_zero() {
        for m in 1..=3 {
            for &r in &[0.0, 0.5] {
                let s = state(m, GAMMA, 2.0, 1.5, r, 0.0);
                assert_eq!(
                    s,
                    NohState {
                        rho: 2.0,
                        u: -1.5,
                        p: 0.0,
                        e: 0.0
                    }
                );
            }
        }
    }

    #[test]
    #[should_panic(expected = "geometry m must be 1")]
    fn rejects_unknown_geometry() {
        let _ = state(4, GAMMA, 1.0, 1.0, 0.1, T);
    }
}
