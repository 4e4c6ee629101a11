//! Exact Riemann solver for the one-dimensional Euler equations of an ideal
//! (gamma-law) gas.
//!
//! Source: E. F. Toro, *Riemann Solvers and Numerical Methods for Fluid
//! Dynamics*, 3rd ed., Springer 2009, chapter 4 ("The Riemann problem for the
//! Euler equations"; equation numbers refer to this edition): §4.2 (the
//! pressure function, eqs. 4.5–4.9), §4.3 (its numerical solution by
//! Newton–Raphson iteration, eqs. 4.44–4.48) and §4.5 (sampling the complete
//! solution, eqs. 4.50–4.63).
//!
//! The initial data are a left state `W_L` for `x < x0` and a right state
//! `W_R` for `x > x0`. The solution is self-similar in `xi = (x - x0) / t` and
//! consists of a left wave (shock or rarefaction), a contact discontinuity
//! moving with `u*`, and a right wave (shock or rarefaction). The star-region
//! pressure `p*` is the unique root of the monotone, concave pressure
//! function (Toro eq. 4.5)
//!
//! ```text
//! f(p) = f_L(p, W_L) + f_R(p, W_R) + (u_R - u_L),
//! ```
//!
//! with, for `K = L, R` (Toro eqs. 4.6–4.8),
//!
//! ```text
//! f_K(p) = (p - p_K) sqrt(A_K / (p + B_K))                      if p > p_K (shock),
//! f_K(p) = 2 a_K / (gamma - 1) ((p / p_K)^((gamma-1)/(2 gamma)) - 1)  if p <= p_K (rarefaction),
//! A_K = 2 / ((gamma + 1) rho_K),   B_K = (gamma - 1) / (gamma + 1) p_K,
//! ```
//!
//! and then `u* = (u_L + u_R)/2 + (f_R(p*) - f_L(p*))/2` (Toro eq. 4.9).
//!
//! Vacuum is not supported: if the initial data violate the pressure
//! positivity condition (Toro eq. 4.40)
//! `2 (a_L + a_R) / (gamma - 1) > u_R - u_L`, a vacuum would be generated and
//! [`RiemannSolution::solve`] panics with a message saying so.

/// Primitive variables of the one-dimensional Euler equations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    /// Mass density.
    pub rho: f64,
    /// Velocity.
    pub u: f64,
    /// Pressure.
    pub p: f64,
}

impl Primitive {
    /// Creates a primitive state from density, velocity and pressure.
    pub fn new(rho: f64, u: f64, p: f64) -> Self {
        Self { rho, u, p }
    }

    /// Ideal-gas sound speed `a = sqrt(gamma p / rho)` (Toro §3.1).
    pub fn sound_speed(&self, gamma: f64) -> f64 {
        (gamma * self.p / self.rho).sqrt()
    }

    /// Specific internal energy `e = p / ((gamma - 1) rho)` of the ideal gas.
    pub fn internal_energy(&self, gamma: f64) -> f64 {
        self.p / ((gamma - 1.0) * self.rho)
    }

    /// The state seen in a mirrored frame `x -> -x`: same density and
    /// pressure, opposite velocity.
    pub fn mirrored(&self) -> Self {
        Self {
            rho: self.rho,
            u: -self.u,
            p: self.p,
        }
    }
}

/// One of the two nonlinear (acoustic) waves of the Riemann solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NonlinearWave {
    /// A shock travelling with the given speed: Toro eq. 4.52 for the left
    /// wave, `S_L = u_L - a_L sqrt((gamma+1)/(2 gamma) p*/p_L + (gamma-1)/(2 gamma))`,
    /// and eq. 4.59 for the right wave,
    /// `S_R = u_R + a_R sqrt((gamma+1)/(2 gamma) p*/p_R + (gamma-1)/(2 gamma))`.
    Shock {
        /// Shock speed.
        speed: f64,
    },
    /// A centred rarefaction fan (Toro eqs. 4.55 and 4.62). `head` is the
    /// speed of the characteristic bounding the fan on the side of the
    /// undisturbed initial state (`u_L - a_L` on the left, `u_R + a_R` on the
    /// right) and `tail` the one bounding it on the side of the star region
    /// (`u* - a*_L` on the left, `u* + a*_R` on the right).
    Rarefaction {
        /// Speed of the fan edge adjacent to the undisturbed state.
        head: f64,
        /// Speed of the fan edge adjacent to the star region.
        tail: f64,
    },
}

impl NonlinearWave {
    /// Returns `true` for a shock.
    pub fn is_shock(&self) -> bool {
        matches!(self, Self::Shock { .. })
    }

    /// Smallest and largest signal speed occupied by the wave, `(min, max)`.
    /// For a shock both equal the shock speed.
    pub fn extent(&self) -> (f64, f64) {
        match *self {
            Self::Shock { speed } => (speed, speed),
            Self::Rarefaction { head, tail } => (head.min(tail), head.max(tail)),
        }
    }
}

/// Speeds of the three waves of a solved Riemann problem, see
/// [`RiemannSolution::wave_speeds`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaveSpeeds {
    /// The left-facing (1-) wave.
    pub left: NonlinearWave,
    /// Speed of the contact discontinuity, equal to `u*`.
    pub contact: f64,
    /// The right-facing (3-) wave.
    pub right: NonlinearWave,
}

/// Complete exact solution of a Riemann problem for an ideal gas.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RiemannSolution {
    /// Ratio of specific heats.
    pub gamma: f64,
    /// Initial state for `x < x0`.
    pub left: Primitive,
    /// Initial state for `x > x0`.
    pub right: Primitive,
    /// Pressure in the star region (root of Toro eq. 4.5).
    pub p_star: f64,
    /// Velocity in the star region, equal to the contact speed (Toro eq. 4.9).
    pub u_star: f64,
    /// Density between the left wave and the contact (Toro eq. 4.50 for a
    /// shock, eq. 4.53 for a rarefaction).
    pub rho_star_left: f64,
    /// Density between the contact and the right wave (Toro eq. 4.57 for a
    /// shock, eq. 4.60 for a rarefaction).
    pub rho_star_right: f64,
    /// Number of pressure-function evaluations (bracketing plus safeguarded
    /// Newton steps) used to find `p_star`.
    pub iterations: u32,
}

/// Upper bound on root-finding iterations; bracketed Newton converges in far
/// fewer (typically fewer than ten).
const MAX_ITERATIONS: u32 = 400;

impl RiemannSolution {
    /// Solves the Riemann problem with initial data `left | right` for an
    /// ideal gas with ratio of specific heats `gamma`.
    ///
    /// The star pressure is found with Newton–Raphson iteration on the
    /// pressure function (Toro eq. 4.44), started from Toro's adaptive
    /// initial guess (PVRS, TRRS or TSRS, eqs. 4.46–4.48) and safeguarded by
    /// bisection on a bracket `[p_lo, p_hi]` with `f(p_lo) < 0 < f(p_hi)`, so
    /// convergence is guaranteed. It is iterated to a relative change below
    /// `4 f64::EPSILON` rather than Toro's `1e-6`.
    ///
    /// # Panics
    ///
    /// * if `gamma <= 1` or any input is not finite;
    /// * if a density or pressure is not strictly positive (vacuum initial
    ///   states are not supported);
    /// * if the data generate a vacuum, i.e. violate the pressure positivity
    ///   condition `2 (a_L + a_R) / (gamma - 1) > u_R - u_L` (Toro eq. 4.40).
    pub fn solve(left: Primitive, right: Primitive, gamma: f64) -> Self {
        assert!(
            gamma.is_finite() && gamma > 1.0,
            "riemann: gamma must be finite and > 1, got {gamma}"
        );
        for (side, s) in [("left", &left), ("right", &right)] {
            assert!(
                s.rho.is_finite() && s.u.is_finite() && s.p.is_finite(),
                "riemann: {side} state must be finite, got {s:?}"
            );
            assert!(
                s.rho > 0.0 && s.p > 0.0,
                "riemann: {side} state must have positive density and pressure \
                 (vacuum states are not supported), got {s:?}"
            );
        }

        let gas = Gas::new(gamma);
        let a_l = left.sound_speed(gamma);
        let a_r = right.sound_speed(gamma);
        let du = right.u - left.u;
        let du_crit = 2.0 * (a_l + a_r) / (gamma - 1.0);
        assert!(
            du_crit > du,
            "riemann: the initial data generate a vacuum (pressure positivity \
             condition, Toro eq. 4.40, violated: 2 (a_L + a_R)/(gamma - 1) = {du_crit} \
             <= u_R - u_L = {du}); vacuum generation is not supported"
        );

        let pressure_function = |p: f64| -> (f64, f64) {
            let (fl, dfl) = gas.f_k(p, &left, a_l);
            let (fr, dfr) = gas.f_k(p, &right, a_r);
            (fl + fr + du, dfl + dfr)
        };

        let (p_star, iterations) = find_star_pressure(
            pressure_function,
            gas.initial_guess(&left, &right, a_l, a_r),
        );

        let (fl, _) = gas.f_k(p_star, &left, a_l);
        let (fr, _) = gas.f_k(p_star, &right, a_r);
        let u_star = 0.5 * (left.u + right.u) + 0.5 * (fr - fl);

        Self {
            gamma,
            left,
            right,
            p_star,
            u_star,
            rho_star_left: gas.star_density(p_star, &left),
            rho_star_right: gas.star_density(p_star, &right),
            iterations,
        }
    }

    /// Samples the solution at the similarity coordinate `xi = (x - x0) / t`
    /// (Toro §4.5, fig. 4.14; eqs. 4.50–4.63).
    ///
    /// A point exactly on a shock or on the contact (`xi == u*`) is assigned
    /// the state on its left; the solution is continuous across fan edges.
    pub fn sample(&self, xi: f64) -> Primitive {
        let g = Gas::new(self.gamma);
        let (ps, us) = (self.p_star, self.u_star);
        if xi <= us {
            let w = self.left;
            let a = w.sound_speed(self.gamma);
            let star = Primitive::new(self.rho_star_left, us, ps);
            if ps > w.p {
                // Left shock, Toro eqs. 4.50 and 4.52.
                let s_l = w.u - a * (g.g2 * ps / w.p + g.g1).sqrt();
                if xi <= s_l { w } else { star }
            } else {
                // Left rarefaction, Toro eqs. 4.53–4.56.
                let a_star = a * (ps / w.p).powf(g.g1);
                let head = w.u - a;
                let tail = us - a_star;
                if xi <= head {
                    w
                } else if xi >= tail {
                    star
                } else {
                    let c = g.g5 + g.g6 / a * (w.u - xi);
                    Primitive::new(
                        w.rho * c.powf(g.g4),
                        g.g5 * (a + g.g7 * w.u + xi),
                        w.p * c.powf(g.g3),
                    )
                }
            }
        } else {
            let w = self.right;
            let a = w.sound_speed(self.gamma);
            let star = Primitive::new(self.rho_star_right, us, ps);
            if ps > w.p {
                // Right shock, Toro eqs. 4.57 and 4.59.
                let s_r = w.u + a * (g.g2 * ps / w.p + g.g1).sqrt();
                if xi <= s_r { star } else { w }
            } else {
                // Right rarefaction, Toro eqs. 4.60–4.63.
                let a_star = a * (ps / w.p).powf(g.g1);
                let head = w.u + a;
                let tail = us + a_star;
                if xi > head {
                    w
                } else if xi <= tail {
                    star
                } else {
                    let c = g.g5 - g.g6 / a * (w.u - xi);
                    Primitive::new(
                        w.rho * c.powf(g.g4),
                        g.g5 * (-a + g.g7 * w.u + xi),
                        w.p * c.powf(g.g3),
                    )
                }
            }
        }
    }

    /// Samples the solution at position `x` and time `t > 0` for a
    /// discontinuity initially at `x0`; equivalent to
    /// `self.sample((x - x0) / t)`.
    ///
    /// # Panics
    ///
    /// Panics if `t` is not strictly positive and finite.
    pub fn sample_at(&self, x: f64, t: f64, x0: f64) -> Primitive {
        assert!(
            t.is_finite() && t > 0.0,
            "riemann: sampling time must be finite and positive, got {t}"
        );
        self.sample((x - x0) / t)
    }

    /// Speeds of the left wave, the contact and the right wave.
    ///
    /// A wave is a shock when `p* > p_K` and a rarefaction otherwise (Toro
    /// §4.2). Shock speeds follow Toro eqs. 4.52 / 4.59; rarefaction head and
    /// tail speeds eqs. 4.55 / 4.62 with `a*_K = a_K (p*/p_K)^((gamma-1)/(2 gamma))`
    /// (eqs. 4.54 / 4.61).
    pub fn wave_speeds(&self) -> WaveSpeeds {
        let g = Gas::new(self.gamma);
        let wave = |w: &Primitive, sign: f64| -> NonlinearWave {
            let a = w.sound_speed(self.gamma);
            if self.p_star > w.p {
                NonlinearWave::Shock {
                    speed: w.u + sign * a * (g.g2 * self.p_star / w.p + g.g1).sqrt(),
                }
            } else {
                let a_star = a * (self.p_star / w.p).powf(g.g1);
                NonlinearWave::Rarefaction {
                    head: w.u + sign * a,
                    tail: self.u_star + sign * a_star,
                }
            }
        };
        WaveSpeeds {
            left: wave(&self.left, -1.0),
            contact: self.u_star,
            right: wave(&self.right, 1.0),
        }
    }
}

/// Gamma-dependent constants, named after Toro's `G1..G8`.
#[derive(Clone, Copy, Debug)]
struct Gas {
    gamma: f64,
    /// `(gamma - 1) / (2 gamma)`
    g1: f64,
    /// `(gamma + 1) / (2 gamma)`
    g2: f64,
    /// `2 gamma / (gamma - 1)`
    g3: f64,
    /// `2 / (gamma - 1)`
    g4: f64,
    /// `2 / (gamma + 1)`
    g5: f64,
    /// `(gamma - 1) / (gamma + 1)`
    g6: f64,
    /// `(gamma - 1) / 2`
    g7: f64,
}

impl Gas {
    fn new(gamma: f64) -> Self {
        Self {
            gamma,
            g1: (gamma - 1.0) / (2.0 * gamma),
            g2: (gamma + 1.0) / (2.0 * gamma),
            g3: 2.0 * gamma / (gamma - 1.0),
            g4: 2.0 / (gamma - 1.0),
            g5: 2.0 / (gamma + 1.0),
            g6: (gamma - 1.0) / (gamma + 1.0),
            g7: 0.5 * (gamma - 1.0),
        }
    }

    /// `f_K(p)` and its derivative (Toro eqs. 4.6–4.8; derivative as in §4.3.1).
    fn f_k(&self, p: f64, w: &Primitive, a: f64) -> (f64, f64) {
        if p > w.p {
            let ak = self.g5 / w.rho;
            let bk = self.g6 * w.p;
            let q = (ak / (bk + p)).sqrt();
            ((p - w.p) * q, q * (1.0 - 0.5 * (p - w.p) / (bk + p)))
        } else {
            let ratio = p / w.p;
            (
                self.g4 * a * (ratio.powf(self.g1) - 1.0),
                ratio.powf(-self.g2) / (w.rho * a),
            )
        }
    }

    /// Density on the star side of the wave adjacent to `w`: Toro eq. 4.50 /
    /// 4.57 (shock) or the isentrope, eq. 4.53 / 4.60 (rarefaction).
    fn star_density(&self, p_star: f64, w: &Primitive) -> f64 {
        let ratio = p_star / w.p;
        if p_star > w.p {
            w.rho * (ratio + self.g6) / (self.g6 * ratio + 1.0)
        } else {
            w.rho * ratio.powf(1.0 / self.gamma)
        }
    }

    /// Toro's adaptive initial guess for `p*` (§4.3.2): the
    /// primitive-variable estimate (eq. 4.47) when the pressure ratio is
    /// small and it lies between the data, otherwise the two-rarefaction
    /// (eq. 4.46) or two-shock (eq. 4.48) approximation.
    fn initial_guess(&self, l: &Primitive, r: &Primitive, a_l: f64, a_r: f64) -> f64 {
        const Q_USER: f64 = 2.0;
        let du = r.u - l.u;
        let p_pv = (0.5 * (l.p + r.p) - 0.125 * du * (l.rho + r.rho) * (a_l + a_r)).max(0.0);
        let (p_min, p_max) = (l.p.min(r.p), l.p.max(r.p));
        let guess = if p_max / p_min <= Q_USER && (p_min..=p_max).contains(&p_pv) {
            p_pv
        } else if p_pv < p_min {
            // Two-rarefaction approximation, positive because the pressure
            // positivity condition holds.
            let num = a_l + a_r - self.g7 * du;
            let den = a_l / l.p.powf(self.g1) + a_r / r.p.powf(self.g1);
            (num / den).powf(self.g3)
        } else {
            let gl = (self.g5 / l.rho / (self.g6 * l.p + p_pv)).sqrt();
            let gr = (self.g5 / r.rho / (self.g6 * r.p + p_pv)).sqrt();
            (gl * l.p + gr * r.p - du) / (gl + gr)
        };
        if guess.is_finite() && guess > 0.0 {
            guess
        } else {
            0.5 * (l.p + r.p)
        }
    }
}

/// Finds the root of the increasing pressure function `f` on `(0, inf)` by
/// Newton iteration safeguarded with bisection. `f(0+) < 0` is guaranteed by
/// the pressure positivity condition; `f` grows like `sqrt(p)` for large `p`.
fn find_star_pressure(f: impl Fn(f64) -> (f64, f64), guess: f64) -> (f64, u32) {
    let mut evaluations = 0_u32;
    let mut eval = |p: f64| {
        evaluations += 1;
        f(p)
    };

    // Bracket the root: lo with f(lo) < 0 (lo = 0 is always valid), hi with
    // f(hi) >= 0, found by doubling from the initial guess.
    let mut lo = 0.0_f64;
    let mut p = guess;
    let (mut fp, mut dfp) = eval(p);
    let mut hi = p;
    let mut doublings = 0;
    while fp < 0.0 {
        lo = hi;
        hi *= 2.0;
        doublings += 1;
        assert!(
            doublings < 2100 && hi.is_finite(),
            "riemann: could not bracket the star pressure (non-finite input?)"
        );
        (fp, dfp) = eval(hi);
        p = hi;
    }
    if fp == 0.0 {
        return (p, evaluations);
    }

    for _ in 0..MAX_ITERATIONS {
        let newton = p - fp / dfp;
        let next = if newton.is_finite() && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        let change = (next - p).abs();
        p = next;
        (fp, dfp) = eval(p);
        if fp == 0.0 {
            break;
        }
        if fp < 0.0 {
            lo = p;
        } else {
            hi = p;
        }
        if change <= 4.0 * f64::EPSILON * p || hi - lo <= 4.0 * f64::EPSILON * hi {
            break;
        }
    }
    (p, evaluations)
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 1.4;

    fn sod() -> RiemannSolution {
        RiemannSolution::solve(
            Primitive::new(1.0, 0.0, 1.0),
            Primitive::new(0.125, 0.0, 0.1),
            G,
        )
    }

    fn assert_abs(name: &str, got: f64, want: f64, tol: f64) {
        assert!(
            (got - want).abs() <= tol,
            "{name}: got {got}, want {want} (abs tol {tol})"
        );
    }

    fn assert_rel(name: &str, got: f64, want: f64, tol: f64) {
        assert!(
            (got - want).abs() <= tol * want.abs(),
            "{name}: got {got}, want {want} (rel tol {tol})"
        );
    }

    /// Toro Table 4.3, test 1 (Sod), plus the wave speeds.
    #[test]
    fn sod_star_state_and_wave_speeds() {
        let s = sod();
        assert_abs("p*", s.p_star, 0.30313, 5e-5);
        assert_abs("u*", s.u_star, 0.92745, 5e-5);
        assert_abs("rho*L", s.rho_star_left, 0.42632, 5e-5);
        assert_abs("rho*R", s.rho_star_right, 0.26557, 5e-5);
        let w = s.wave_speeds();
        match w.left {
            NonlinearWave::Rarefaction { head, tail } => {
                assert_abs("left head", head, -1.18322, 5e-5);
                assert_abs("left tail", tail, -0.07027, 5e-5);
            }
            other => panic!("Sod left wave must be a rarefaction, got {other:?}"),
        }
        match w.right {
            NonlinearWave::Shock { speed } => assert_abs("right shock", speed, 1.75216, 5e-5),
            other => panic!("Sod right wave must be a shock, got {other:?}"),
        }
        assert_eq!(w.contact, s.u_star);
        assert!(s.iterations < 20, "iterations = {}", s.iterations);
    }

    /// Toro Table 4.3, test 2 (the "123" problem: two strong rarefactions).
    #[test]
    fn toro_test_2_two_rarefactions() {
        let s = RiemannSolution::solve(
            Primitive::new(1.0, -2.0, 0.4),
            Primitive::new(1.0, 2.0, 0.4),
            G,
        );
        assert_abs("p*", s.p_star, 0.00189, 5e-6);
        assert_abs("u*", s.u_star, 0.0, 1e-12);
        assert_abs("rho*L", s.rho_star_left, 0.02185, 5e-6);
        assert_abs("rho*R", s.rho_star_right, 0.02185, 5e-6);
        let w = s.wave_speeds();
        assert!(!w.left.is_shock() && !w.right.is_shock());
    }

    /// Toro Table 4.3, test 3 (left half of the blast-wave problem of
    /// Woodward & Colella): strong right shock, left rarefaction.
    #[test]
    fn toro_test_3_strong_shock() {
        let s = RiemannSolution::solve(
            Primitive::new(1.0, 0.0, 1000.0),
            Primitive::new(1.0, 0.0, 0.01),
            G,
        );
        assert_rel("p*", s.p_star, 460.894, 2e-6);
        assert_rel("u*", s.u_star, 19.5975, 5e-6);
        assert_rel("rho*L", s.rho_star_left, 0.57506, 2e-5);
        assert_rel("rho*R", s.rho_star_right, 5.99924, 2e-6);
        let w = s.wave_speeds();
        assert!(!w.left.is_shock() && w.right.is_shock());
    }

    /// Toro Table 4.3, test 5: collision of two strong shocks. Both waves are
    /// shocks: p* = 1691.64, u* = 8.68975, rho*L = 14.2823, rho*R = 31.0426.
    #[test]
    fn toro_test_5_two_shocks() {
        let s = RiemannSolution::solve(
            Primitive::new(5.99924, 19.5975, 460.894),
            Primitive::new(5.99242, -6.19633, 46.0950),
            G,
        );
        assert_rel("p*", s.p_star, 1691.64, 5e-6);
        assert_rel("u*", s.u_star, 8.68975, 5e-6);
        assert_rel("rho*L", s.rho_star_left, 14.2823, 5e-6);
        assert_rel("rho*R", s.rho_star_right, 31.0426, 5e-6);
        let w = s.wave_speeds();
        assert!(w.left.is_shock() && w.right.is_shock(), "{w:?}");
    }

    /// The Rankine–Hugoniot conditions `F(W_b) - F(W_a) = S (U_b - U_a)`
    /// hold across every shock of the sampled solution.
    #[test]
    fn shocks_satisfy_rankine_hugoniot() {
        let cases = [
            sod(),
            RiemannSolution::solve(
                Primitive::new(5.99924, 19.5975, 460.894),
                Primitive::new(5.99242, -6.19633, 46.0950),
                G,
            ),
            RiemannSolution::solve(
                Primitive::new(1.0, 0.0, 0.01),
                Primitive::new(1.0, 0.0, 100.0),
                5.0 / 3.0,
            ),
        ];
        let conserved = |w: Primitive, g: f64| {
            let e = w.p / (g - 1.0) + 0.5 * w.rho * w.u * w.u;
            (
                [w.rho, w.rho * w.u, e],
                [w.rho * w.u, w.rho * w.u * w.u + w.p, w.u * (e + w.p)],
            )
        };
        let mut shocks = 0;
        for s in cases {
            let w = s.wave_speeds();
            for wave in [w.left, w.right] {
                if let NonlinearWave::Shock { speed } = wave {
                    shocks += 1;
                    let eps = 1e-9 * (1.0 + speed.abs());
                    let (ua, fa) = conserved(s.sample(speed - eps), s.gamma);
                    let (ub, fb) = conserved(s.sample(speed + eps), s.gamma);
                    for k in 0..3 {
                        let lhs = fb[k] - fa[k];
                        let rhs = speed * (ub[k] - ua[k]);
                        let scale = fa[k].abs() + fb[k].abs() + 1.0;
                        assert!(
                            (lhs - rhs).abs() <= 1e-10 * scale,
                            "component {k}: {lhs} vs {rhs} ({s:?})"
                        );
                    }
                }
            }
        }
        assert_eq!(shocks, 4);
    }

    /// Inside a left fan the solution follows `u - a = xi`, inside a right
    /// fan `u + a = xi`, and it is continuous at the fan edges.
    #[test]
    fn rarefaction_fans_are_centred_and_continuous() {
        let s = RiemannSolution::solve(
            Primitive::new(1.0, -2.0, 0.4),
            Primitive::new(1.0, 2.0, 0.4),
            G,
        );
        let w = s.wave_speeds();
        for (wave, sign) in [(w.left, -1.0), (w.right, 1.0)] {
            let (lo, hi) = wave.extent();
            for k in 1..20 {
                let xi = lo + (hi - lo) * f64::from(k) / 20.0;
                let q = s.sample(xi);
                let a = q.sound_speed(G);
                assert!((q.u + sign * a - xi).abs() < 1e-12, "xi = {xi}: {q:?}");
            }
            for edge in [lo, hi] {
                let (a, b) = (s.sample(edge - 1e-9), s.sample(edge + 1e-9));
                assert!((a.rho - b.rho).abs() < 1e-7, "{a:?} vs {b:?}");
                assert!((a.u - b.u).abs() < 1e-7, "{a:?} vs {b:?}");
                assert!((a.p - b.p).abs() < 1e-7, "{a:?} vs {b:?}");
            }
        }
    }

    /// Mirroring the initial data (`x -> -x`) mirrors the solution:
    /// `p*` is unchanged, `u*` changes sign, the star densities swap and
    /// `W(xi)` maps to `mirror(W(-xi))`.
    #[test]
    fn mirrored_states_give_mirrored_solution() {
        let pairs = [
            (
                Primitive::new(1.0, 0.0, 1.0),
                Primitive::new(0.125, 0.0, 0.1),
            ),
            (
                Primitive::new(5.99924, 19.5975, 460.894),
                Primitive::new(5.99242, -6.19633, 46.0950),
            ),
            (
                Primitive::new(1.0, 0.75, 1.0),
                Primitive::new(0.125, 0.0, 0.1),
            ),
        ];
        for (l, r) in pairs {
            let a = RiemannSolution::solve(l, r, G);
            let b = RiemannSolution::solve(r.mirrored(), l.mirrored(), G);
            let tol = 1e-12;
            assert_rel("p*", b.p_star, a.p_star, tol);
            assert!((b.u_star + a.u_star).abs() <= tol * (1.0 + a.u_star.abs()));
            assert_rel("rho*L", b.rho_star_left, a.rho_star_right, tol);
            assert_rel("rho*R", b.rho_star_right, a.rho_star_left, tol);
            for k in -200..=200 {
                // Offset avoids landing exactly on a discontinuity.
                let xi = 0.1 * f64::from(k) + 1.234_567e-4;
                let qa = a.sample(xi);
                let qb = b.sample(-xi).mirrored();
                assert!((qa.rho - qb.rho).abs() <= tol * (1.0 + qa.rho), "xi {xi}");
                assert!((qa.u - qb.u).abs() <= tol * (1.0 + qa.u.abs()), "xi {xi}");
                assert!((qa.p - qb.p).abs() <= tol * (1.0 + qa.p), "xi {xi}");
            }
        }
    }

    #[test]
    fn far_field_is_the_initial_data_and_uniform_data_are_preserved() {
        let s = sod();
        assert_eq!(s.sample(-10.0), s.left);
        assert_eq!(s.sample(10.0), s.right);
        assert_eq!(s.sample_at(0.5 + 10.0 * 0.2, 0.2, 0.5), s.right);

        let w = Primitive::new(0.7, 0.3, 2.5);
        let u = RiemannSolution::solve(w, w, G);
        assert_rel("p*", u.p_star, w.p, 1e-14);
        assert!((u.u_star - w.u).abs() < 1e-14);
        for xi in [-3.0, 0.0, 0.3, 3.0] {
            let q = u.sample(xi);
            assert_rel("rho", q.rho, w.rho, 1e-13);
            assert_rel("p", q.p, w.p, 1e-13);
        }
    }

    #[test]
    #[should_panic(expected = "generate a vacuum")]
    fn vacuum_generation_panics() {
        let _ = RiemannSolution::solve(
            Primitive::new(1.0, -5.0, 0.4),
            Primitive::new(1.0, 5.0, 0.4),
            G,
        );
    }
}
