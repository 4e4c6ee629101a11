//! Exact Sedov–Taylor point-blast solution for planar, cylindrical and
//! spherical geometry.
//!
//! Source: J. R. Kamm and F. X. Timmes, "On efficient generation of
//! numerically robust Sedov solutions", Los Alamos report LA-UR-07-2849
//! (2007), §2, which builds on J. R. Kamm, "Evaluation of the Sedov–von
//! Neumann–Taylor blast wave solution", LA-UR-00-6055 (2000), and on
//! L. I. Sedov, *Similarity and Dimensional Methods in Mechanics* (1959),
//! ch. IV.
//!
//! # Problem
//!
//! An energy `E` is released at `t = 0` at the origin (the plane `x = 0`, the
//! axis or the centre; geometry index `j = 1, 2, 3`) of a cold ideal gas with
//! uniform density `rho0`, zero velocity and zero pressure. The solution is
//! self-similar in `lambda = r / r2(t)` with the shock radius and speed
//!
//! ```text
//! r2(t) = (E / (alpha rho0))^(1/(j+2)) t^(2/(j+2)),     U = dr2/dt = 2 r2 / ((j+2) t),
//! ```
//!
//! where the dimensionless `alpha(j, gamma)` follows from energy
//! conservation
//!
//! ```text
//! E = ∫_0^r2 (rho u^2 / 2 + p / (gamma - 1)) c_j r^(j-1) dr,   c_1 = 1, c_2 = 2 pi, c_3 = 4 pi.
//! ```
//!
//! **Planar energy convention.** With `c_1 = 1` (Kamm & Timmes' choice,
//! which gives `alpha = 0.538743` for `gamma = 1.4`) the planar `E` is the
//! energy per unit area contained in the half space `x >= 0`. The full
//! symmetric slab `-r2 < x < r2` contains `2 E`; a planar problem that
//! deposits `E_slab` in the whole slab must use `energy = E_slab / 2`.
//!
//! # Closed-form solution (Kamm & Timmes 2007, §2, standard case `omega = 0`)
//!
//! Behind the shock the state is `rho = rho2 g`, `u = u2 f`, `p = p2 h` with the
//! strong-shock (Rankine–Hugoniot) values
//! `rho2 = rho0 (gamma+1)/(gamma-1)`, `u2 = 2 U/(gamma+1)`,
//! `p2 = 2 rho0 U^2/(gamma+1)`. The profiles are given parametrically in
//! terms of the similarity velocity `V = u t / r`, which runs from
//! `V0 = 2/((j+2) gamma)` at the centre to `V2 = 4/((j+2)(gamma+1))` at the
//! shock:
//!
//! ```text
//! x1 = (j+2)(gamma+1) V / 4                 x2 = (gamma+1)/(gamma-1) ((j+2) gamma V / 2 - 1)
//! x3 = d (1 - (2 + j(gamma-1)) V / 2)       x4 = (gamma+1)/(gamma-1) (1 - (j+2) V / 2)
//! d  = (j+2)(gamma+1) / ((j+2)(gamma+1) - 2 (2 + j(gamma-1)))
//!
//! a0 = 2/(j+2)                a2 = -(gamma-1)/(2(gamma-1) + j)     a3 = j/(2(gamma-1) + j)
//! a1 = (j+2) gamma/(2 + j(gamma-1)) (2 j (2-gamma)/(gamma (j+2)^2) - a2)
//! a4 = (j+2) a1/(2-gamma)     a5 = -2/(2-gamma)
//!
//! lambda = x1^-a0 x2^-a2 x3^-a1        f = x1 lambda
//! g = x2^a3 x3^a4 x4^a5                h = x1^(j a0) x3^(a4 - 2 a1) x4^(1 + a5)
//! ```
//!
//! All `x_i` equal 1 at the shock, so `lambda = f = g = h = 1` there. For
//! `gamma = 2` the exponents `a4`, `a5` are singular (Kamm & Timmes' special
//! case `omega = omega3 = j (2 - gamma)`); then `x3 = x4` and the limit form
//!
//! ```text
//! lambda = x1^-a0 x2^-a2 x4^-a1,   b0 = 1/(2 + j(gamma-1)),
//! g = x2^a3 x4^(1 - 4 b0) exp(P),  h = x1^(j a0) x4^(2 (j(gamma-1) - gamma) b0) exp(P),
//! P = -j gamma (gamma+1) b0 (1 - x1)/((gamma+1)/2 - x1)
//! ```
//!
//! is used for `|gamma - 2| < 1e-8`.
//!
//! Supported: `gamma > 1` for `j = 1, 2`, and `1 < gamma < 7` for `j = 3`
//! (the standard family of Kamm & Timmes). The spherical singular
//! (`gamma = 7`) and vacuum (`gamma > 7`) families are not implemented and
//! are rejected with a panic.
//!
//! # Numerical method
//!
//! Writing `s = (j+2) gamma V/2 - 1` (so `x2 ∝ s`) and `q = s^beta` with
//! `beta = -a2`, one has `lambda = q exp(L(q))` with `L` smooth and bounded on
//! the whole range `0 <= q <= q2 = ((gamma-1)/(gamma+1))^beta`. All profile
//! functions are evaluated in logarithmic form in this variable, which
//! removes the integrable endpoint singularity of the energy integrands at
//! the centre and the loss of precision in `V - V0` as `r -> 0`. `alpha` is
//! computed by globally adaptive 15-point Gauss–Kronrod quadrature in `q`
//! (relative accuracy ~1e-13; ~1e-8 for `gamma` within ~1e-6 of 2, where the
//! large exponents `a4`, `a5` nearly cancel), and `state` inverts `lambda(q)`
//! by Newton iteration in `ln q`, safeguarded by bisection.

use std::f64::consts::PI;

/// Fluid state of the Sedov solution at one point, see [`Sedov::state`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SedovState {
    /// Mass density.
    pub rho: f64,
    /// Radial velocity (positive = away from the origin).
    pub u: f64,
    /// Pressure.
    pub p: f64,
}

/// The Sedov–Taylor blast wave for one geometry, gas and blast energy.
///
/// Construction evaluates the energy integral once (see [`Sedov::alpha`]);
/// afterwards [`Sedov::state`] is cheap (a few Newton steps).
#[derive(Clone, Debug)]
pub struct Sedov {
    m: u32,
    gamma: f64,
    rho0: f64,
    energy: f64,
    alpha: f64,
    similarity: Similarity,
}

impl Sedov {
    /// Sets up the blast wave for geometry `m` (1 planar, 2 cylindrical,
    /// 3 spherical), adiabatic index `gamma`, ambient density `rho0` and blast
    /// energy `energy`, and computes `alpha(m, gamma)`.
    ///
    /// For `m = 1`, `energy` is the energy per unit area in the half space
    /// `x >= 0`, i.e. half the energy of the full symmetric slab (module docs).
    ///
    /// # Panics
    ///
    /// Panics if `m` is not 1, 2 or 3, if `gamma <= 1`, if `m = 3` and
    /// `gamma >= 7` (singular and vacuum families, not implemented), if
    /// `rho0 <= 0` or `energy <= 0`, or if any argument is not finite.
    pub fn new(m: u32, gamma: f64, rho0: f64, energy: f64) -> Self {
        assert!(
            (1..=3).contains(&m),
            "sedov: geometry m must be 1 (planar), 2 (cylindrical) or 3 (spherical), got {m}"
        );
        assert!(
            gamma.is_finite() && gamma > 1.0,
            "sedov: gamma must be finite and > 1, got {gamma}"
        );
        assert!(
            m != 3 || gamma < 7.0,
            "sedov: spherical blasts with gamma >= 7 (Kamm & Timmes' singular and vacuum \
             families) are not supported, got gamma = {gamma}"
        );
        assert!(
            rho0.is_finite() && rho0 > 0.0,
            "sedov: ambient density must be finite and positive, got {rho0}"
        );
        assert!(
            energy.is_finite() && energy > 0.0,
            "sedov: blast energy must be finite and positive, got {energy}"
        );
        let similarity = Similarity::new(m, gamma);
        let alpha = similarity.alpha();
        Self {
            m,
            gamma,
            rho0,
            energy,
            alpha,
            similarity,
        }
    }

    /// Geometry index `m` (1 planar, 2 cylindrical, 3 spherical).
    pub fn geometry(&self) -> u32 {
        self.m
    }

    /// Adiabatic index `gamma`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Ambient density `rho0`.
    pub fn rho0(&self) -> f64 {
        self.rho0
    }

    /// Blast energy `E` (planar: per unit area in `x >= 0`, see the module
    /// docs).
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// The dimensionless energy constant
    ///
    /// ```text
    /// alpha = c_j [ (gamma+1)/(2 (gamma-1)) ∫_0^1 g V^2 lambda^(j+1) dlambda
    ///             + 8/((j+2)^2 (gamma+1)(gamma-1)) ∫_0^1 h lambda^(j-1) dlambda ],
    /// ```
    ///
    /// i.e. `E = alpha rho0 r2^(j+2) / t^2` (Kamm & Timmes 2007, §2, energy
    /// integrals). For `gamma = 1.4`: 0.538743 (planar), 0.984074
    /// (cylindrical), 0.851072 (spherical).
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Shock radius `r2(t) = (E / (alpha rho0))^(1/(m+2)) t^(2/(m+2))`.
    ///
    /// # Panics
    ///
    /// Panics if `t < 0` or is not finite.
    pub fn shock_radius(&self, t: f64) -> f64 {
        assert!(
            t.is_finite() && t >= 0.0,
            "sedov: time must be finite and non-negative, got {t}"
        );
        let xg2 = f64::from(self.m) + 2.0;
        (self.energy / (self.alpha * self.rho0)).powf(1.0 / xg2) * t.powf(2.0 / xg2)
    }

    /// Shock speed `U = dr2/dt = 2 r2(t) / ((m+2) t)`.
    ///
    /// # Panics
    ///
    /// Panics if `t <= 0` or is not finite.
    pub fn shock_speed(&self, t: f64) -> f64 {
        assert!(
            t.is_finite() && t > 0.0,
            "sedov: time must be finite and positive, got {t}"
        );
        2.0 * self.shock_radius(t) / ((f64::from(self.m) + 2.0) * t)
    }

    /// State immediately behind the shock, from the strong-shock
    /// Rankine–Hugoniot conditions: `rho2 = rho0 (gamma+1)/(gamma-1)`,
    /// `u2 = 2 U/(gamma+1)`, `p2 = 2 rho0 U^2/(gamma+1)`.
    ///
    /// # Panics
    ///
    /// Panics if `t <= 0` or is not finite.
    pub fn post_shock_state(&self, t: f64) -> SedovState {
        let us = self.shock_speed(t);
        let g = self.gamma;
        SedovState {
            rho: self.rho0 * (g + 1.0) / (g - 1.0),
            u: 2.0 * us / (g + 1.0),
            p: 2.0 * self.rho0 * us * us / (g + 1.0),
        }
    }

    /// Exact state at distance `r >= 0` from the origin at time `t > 0`.
    ///
    /// For `r <= r2(t)` this is `rho = rho2 g`, `u = u2 f`, `p = p2 h` with the
    /// self-similar profiles of the module docs evaluated at
    /// `lambda = r / r2(t)` (the shock itself, `r = r2`, carries the
    /// post-shock state of [`Sedov::post_shock_state`]); at the centre
    /// `rho = u = 0` and `p` is finite. Outside the shock the undisturbed
    /// ambient state `rho0`, `u = 0`, `p = 0` is returned.
    ///
    /// # Panics
    ///
    /// Panics if `r < 0`, `t <= 0`, or either is not finite.
    pub fn state(&self, r: f64, t: f64) -> SedovState {
        assert!(
            r.is_finite() && r >= 0.0,
            "sedov: radius must be finite and non-negative, got {r}"
        );
        let post = self.post_shock_state(t);
        let r2 = self.shock_radius(t);
        if r > r2 {
            return SedovState {
                rho: self.rho0,
                u: 0.0,
                p: 0.0,
            };
        }
        let pt = self.similarity.at_lambda(r / r2);
        SedovState {
            rho: post.rho * pt.g,
            u: post.u * pt.f,
            p: post.p * pt.h,
        }
    }
}

/// Which closed form of the similarity solution applies.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Family {
    /// Kamm & Timmes' standard case, `gamma != 2`.
    Standard,
    /// The `omega = omega3` special case, which for uniform ambient density
    /// is `gamma = 2`.
    Omega3,
}

/// Constants of the closed-form similarity solution (module docs), in terms
/// of `s = (j+2) gamma V / 2 - 1`:
/// `x1 = x1c (1 + s)`, `x2 = b s`, `x3 = x3c (x3k - 1 - s)`,
/// `x4 = x4c (gamma - 1 - s)`.
#[derive(Clone, Copy, Debug)]
struct Similarity {
    j: f64,
    gamma: f64,
    family: Family,
    a0: f64,
    a1: f64,
    a3: f64,
    a4: f64,
    a5: f64,
    /// `beta = -a2 = (gamma-1)/(2(gamma-1)+j)`, the exponent in `q = s^beta`.
    beta: f64,
    ln_b: f64,
    x1c: f64,
    x3c: f64,
    x3k: f64,
    x4c: f64,
    /// `(j+2) gamma / 2`, so that `V = (1 + s) / c`.
    c: f64,
    /// `b0 = 1/(2 + j(gamma-1))`, used by the `gamma = 2` form.
    b0: f64,
    /// `ln q` at the shock.
    ln_q2: f64,
    /// `L(0) = ln(lambda/q)` at the centre.
    l_centre: f64,
}

/// Profile functions at one value of the parameter `q`.
#[derive(Clone, Copy, Debug)]
struct Point {
    lambda: f64,
    ln_lambda: f64,
    /// `L(q) = ln(lambda / q)`.
    ln_lambda_over_q: f64,
    /// `d ln(lambda) / d ln(q)`.
    dln_lambda_dln_q: f64,
    /// Similarity velocity `V = u t / r`.
    v: f64,
    f: f64,
    g: f64,
    h: f64,
}

/// Largest number of subintervals of the adaptive quadrature.
const MAX_SEGMENTS: usize = 4000;

impl Similarity {
    fn new(m: u32, gamma: f64) -> Self {
        let j = f64::from(m);
        let xg2 = j + 2.0;
        let gm1 = gamma - 1.0;
        let gp1 = gamma + 1.0;
        let denom2 = 2.0 * gm1 + j;
        let denom3 = j * (2.0 - gamma);
        let family = if (gamma - 2.0).abs() < 1e-8 {
            Family::Omega3
        } else {
            Family::Standard
        };
        let a0 = 2.0 / xg2;
        let a2 = -gm1 / denom2;
        let a1 = xg2 * gamma / (2.0 + j * gm1) * (2.0 * denom3 / (gamma * xg2 * xg2) - a2);
        let (a4, a5) = match family {
            Family::Standard => (xg2 * j * a1 / denom3, -2.0 * j / denom3),
            Family::Omega3 => (0.0, 0.0),
        };
        let b = gp1 / gm1;
        let c = 0.5 * xg2 * gamma;
        let d = xg2 * gp1 / (xg2 * gp1 - 2.0 * (2.0 + j * gm1));
        let e = 0.5 * (2.0 + j * gm1);
        let beta = -a2;
        let mut sim = Self {
            j,
            gamma,
            family,
            a0,
            a1,
            a3: j / denom2,
            a4,
            a5,
            beta,
            ln_b: b.ln(),
            x1c: gp1 / (2.0 * gamma),
            x3c: d * e / c,
            x3k: c / e,
            x4c: b / gamma,
            c,
            b0: 1.0 / (2.0 * e),
            ln_q2: beta * (gm1 / gp1).ln(),
            l_centre: 0.0,
        };
        sim.l_centre = sim.point(f64::NEG_INFINITY).ln_lambda_over_q;
        sim
    }

    /// Profile functions at `ln q` (`-inf` is the centre, `ln_q2` the shock).
    fn point(&self, ln_q: f64) -> Point {
        let s = (ln_q / self.beta).exp();
        let x1 = self.x1c * (1.0 + s);
        let x4 = self.x4c * (self.gamma - 1.0 - s);
        let ln_x1 = x1.ln();
        let ln_x2 = self.ln_b + ln_q / self.beta;
        let ln_x4 = x4.ln();
        // The factor carrying the exponent -a1 in lambda: x3, or x4 (= x3)
        // in the gamma = 2 form; with its logarithmic derivative in s.
        let (x, dx_ds) = match self.family {
            Family::Standard => (self.x3c * (self.x3k - 1.0 - s), -self.x3c),
            Family::Omega3 => (x4, -self.x4c),
        };
        let ln_x = x.ln();
        // ln lambda = -a0 ln x1 - a2 ln x2 - a1 ln x, with -a2 ln x2 = beta ln b + ln q.
        let ln_lambda_over_q = -self.a0 * ln_x1 + self.beta * self.ln_b - self.a1 * ln_x;
        let ln_lambda = ln_q + ln_lambda_over_q;
        let dln_lambda_ds_rest = -self.a0 / (1.0 + s) - self.a1 * dx_ds / x;
        let dln_lambda_dln_q = 1.0 + s * dln_lambda_ds_rest / self.beta;
        let lambda = ln_lambda.exp();
        let (ln_g, ln_h) = match self.family {
            Family::Standard => (
                self.a3 * ln_x2 + self.a4 * ln_x + self.a5 * ln_x4,
                self.a0 * self.j * ln_x1
                    + (self.a4 - 2.0 * self.a1) * ln_x
                    + (1.0 + self.a5) * ln_x4,
            ),
            Family::Omega3 => {
                let g = self.gamma;
                let exp_arg =
                    -self.j * g * (g + 1.0) * self.b0 * (1.0 - x1) / (0.5 * (g + 1.0) - x1);
                (
                    self.a3 * ln_x2 + (1.0 - 4.0 * self.b0) * ln_x4 + exp_arg,
                    self.a0 * self.j * ln_x1
                        + 2.0 * (self.j * (g - 1.0) - g) * self.b0 * ln_x4
                        + exp_arg,
                )
            }
        };
        Point {
            lambda,
            ln_lambda,
            ln_lambda_over_q,
            dln_lambda_dln_q,
            v: (1.0 + s) / self.c,
            f: x1 * lambda,
            g: ln_g.exp(),
            h: ln_h.exp(),
        }
    }

    /// `alpha = c_j (kinetic + internal)` by adaptive quadrature in `q`,
    /// using `dlambda = exp(L(q)) (d ln lambda / d ln q) dq`.
    fn alpha(&self) -> f64 {
        let (j, g) = (self.j, self.gamma);
        let xg2 = j + 2.0;
        let kinetic_factor = 0.5 * (g + 1.0) / (g - 1.0);
        let internal_factor = 8.0 / (xg2 * xg2 * (g + 1.0) * (g - 1.0));
        let integrand = |q: f64| {
            let p = self.point(q.ln());
            let dlambda_dq = p.ln_lambda_over_q.exp() * p.dln_lambda_dln_q;
            let lj1 = p.lambda.powf(j - 1.0);
            (kinetic_factor * p.g * p.v * p.v * p.lambda * p.lambda + internal_factor * p.h)
                * lj1
                * dlambda_dq
        };
        // Near gamma = 2 the large, nearly cancelling exponents a4, a5 limit
        // the attainable accuracy of the integrand; do not ask for more.
        let noise = 64.0 * f64::EPSILON * (1.0 + self.a4.abs() + self.a5.abs());
        let tol = noise.max(1e-13);
        // c_1 = 1 (half space x >= 0), c_2 = 2 pi, c_3 = 4 pi.
        let c_j = if j == 1.0 { 1.0 } else { 2.0 * (j - 1.0) * PI };
        c_j * integrate(&integrand, 0.0, self.ln_q2.exp(), tol)
    }

    /// Profile functions at `lambda = r / r2` in `[0, 1]`: solves
    /// `ln lambda(q) = ln lambda` for `z = ln q` by Newton iteration
    /// safeguarded with bisection (`ln lambda` increases with `z`).
    fn at_lambda(&self, lambda: f64) -> Point {
        if lambda >= 1.0 {
            return self.point(self.ln_q2);
        }
        if lambda <= 0.0 {
            return self.point(f64::NEG_INFINITY);
        }
        let target = lambda.ln();
        let residual = |z: f64| {
            let p = self.point(z);
            (p.ln_lambda - target, p)
        };

        // Bracket [lo, hi] with residual(lo) < 0 <= residual(hi). The
        // small-lambda asymptote lambda ~ q exp(L(0)) gives the first guess.
        let mut hi = self.ln_q2;
        let mut z = (target - self.l_centre).min(hi);
        let (mut res, mut pt) = residual(z);
        let mut lo;
        if res < 0.0 {
            lo = z;
        } else {
            hi = z;
            let mut step = 1.0;
            loop {
                lo = hi - step;
                let (r_lo, p_lo) = residual(lo);
                if r_lo < 0.0 {
                    (z, res, pt) = (lo, r_lo, p_lo);
                    break;
                }
                hi = lo;
                step *= 2.0;
                assert!(
                    step < 1e300,
                    "sedov: failed to bracket lambda = {lambda} (internal error)"
                );
            }
        }

        for _ in 0..200 {
            if res == 0.0 {
                break;
            }
            let newton = z - res / pt.dln_lambda_dln_q;
            let next = if newton.is_finite() && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            let change = (next - z).abs();
            z = next;
            (res, pt) = residual(z);
            if res < 0.0 {
                lo = z;
            } else {
                hi = z;
            }
            let scale = 4.0 * f64::EPSILON * z.abs().max(1.0);
            if change <= scale || hi - lo <= scale {
                break;
            }
        }
        pt
    }
}

/// 15-point Kronrod nodes on `[-1, 1]` (non-negative half, descending).
const KRONROD_NODES: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod weights matching [`KRONROD_NODES`].
const KRONROD_WEIGHTS: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
/// 7-point Gauss weights for the odd-indexed Kronrod nodes.
const GAUSS_WEIGHTS: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// Gauss–Kronrod (7, 15) rule on `[a, b]`: returns the Kronrod estimate and
/// `|K15 - G7|` as error estimate.
fn gauss_kronrod(f: &dyn Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64) {
    let centre = 0.5 * (a + b);
    let half = 0.5 * (b - a);
    let f_centre = f(centre);
    let mut kronrod = KRONROD_WEIGHTS[7] * f_centre;
    let mut gauss = GAUSS_WEIGHTS[3] * f_centre;
    for (i, (&x, &w)) in KRONROD_NODES
        .iter()
        .zip(&KRONROD_WEIGHTS)
        .take(7)
        .enumerate()
    {
        let pair = f(centre - half * x) + f(centre + half * x);
        kronrod += w * pair;
        if i % 2 == 1 {
            gauss += GAUSS_WEIGHTS[i / 2] * pair;
        }
    }
    (kronrod * half, ((kronrod - gauss) * half).abs())
}

/// Globally adaptive Gauss–Kronrod quadrature of `f` over `[a, b]`: the
/// subinterval with the largest error estimate is bisected until the summed
/// estimate is below `rel_tol * |integral|` or [`MAX_SEGMENTS`] is reached.
fn integrate(f: &dyn Fn(f64) -> f64, a: f64, b: f64, rel_tol: f64) -> f64 {
    let (k, e) = gauss_kronrod(f, a, b);
    let mut segments = vec![(a, b, k, e)];
    loop {
        let total: f64 = segments.iter().map(|s| s.2).sum();
        let error: f64 = segments.iter().map(|s| s.3).sum();
        if error <= rel_tol * total.abs() || segments.len() >= MAX_SEGMENTS {
            return total;
        }
        let mut worst = 0;
        for (i, s) in segments.iter().enumerate() {
            if s.3 > segments[worst].3 {
                worst = i;
            }
        }
        let (lo, hi, _, _) = segments.swap_remove(worst);
        let mid = 0.5 * (lo + hi);
        let (k1, e1) = gauss_kronrod(f, lo, mid);
        let (k2, e2) = gauss_kronrod(f, mid, hi);
        segments.push((lo, mid, k1, e1));
        segments.push((mid, hi, k2, e2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel_err(got: f64, want: f64) -> f64 {
        (got - want).abs() / want.abs()
    }

    /// Geometric measure of the energy integral, `c_j r^(j-1)`.
    fn measure(m: u32, r: f64) -> f64 {
        match m {
            1 => 1.0,
            2 => 2.0 * PI * r,
            _ => 4.0 * PI * r * r,
        }
    }

    /// Composite Simpson rule with `n` (even) intervals, independent of the
    /// Gauss–Kronrod code used inside the solver.
    fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let h = (b - a) / n as f64;
        let mut sum = f(a) + f(b);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            sum += w * f(a + h * i as f64);
        }
        sum * h / 3.0
    }

    /// Kamm & Timmes (2007) values for gamma = 1.4.
    #[test]
    fn alpha_matches_kamm_timmes_for_gamma_1_4() {
        for (m, want) in [(1, 0.538743), (2, 0.984074), (3, 0.851072)] {
            let a = Sedov::new(m, 1.4, 1.0, 1.0).alpha();
            assert!(rel_err(a, want) < 1e-5, "m = {m}: alpha = {a}, want {want}");
        }
    }

    #[test]
    fn post_shock_density_is_the_strong_shock_limit() {
        for m in 1..=3 {
            let s = Sedov::new(m, 1.4, 1.0, 1.0);
            let t = 0.7;
            let r2 = s.shock_radius(t);
            let at = s.state(r2, t);
            let post = s.post_shock_state(t);
            assert!((at.rho - 6.0).abs() < 1e-12, "m = {m}: {at:?}");
            assert!(rel_err(at.u, post.u) < 1e-12 && rel_err(at.p, post.p) < 1e-12);
            // Just inside, the profile is continuous with the shock state.
            let inside = s.state(r2 * (1.0 - 1e-9), t);
            assert!(rel_err(inside.rho, 6.0) < 1e-6, "m = {m}: {inside:?}");
            // Outside, the ambient state.
            let out = s.state(r2 * 1.01, t);
            assert_eq!(
                out,
                SedovState {
                    rho: 1.0,
                    u: 0.0,
                    p: 0.0
                }
            );
        }
    }

    /// Kamm & Timmes' cylindrical test: E = 0.311357 puts the shock at 0.75.
    #[test]
    fn cylindrical_shock_radius_for_kamm_timmes_energy() {
        let s = Sedov::new(2, 1.4, 1.0, 0.311357);
        let r = s.shock_radius(1.0);
        assert!((r - 0.75).abs() < 1e-4, "r2 = {r}");
    }

    /// Integrating kinetic plus internal energy of the returned profile over
    /// the blast (measure dx on x >= 0, 2 pi r dr, 4 pi r^2 dr) recovers E.
    #[test]
    fn energy_integral_of_profile_recovers_blast_energy() {
        for (m, gamma, energy) in [
            (1, 1.4, 0.0673185),
            (2, 1.4, 0.311357),
            (3, 1.4, 0.851072),
            (1, 5.0 / 3.0, 2.0),
            (2, 5.0 / 3.0, 0.5),
            (3, 5.0 / 3.0, 1.0),
            (3, 2.0, 1.0),
            (2, 3.0, 1.0),
        ] {
            let s = Sedov::new(m, gamma, 1.3, energy);
            let t = 0.8;
            let r2 = s.shock_radius(t);
            let e = simpson(
                |r| {
                    let q = s.state(r, t);
                    (0.5 * q.rho * q.u * q.u + q.p / (gamma - 1.0)) * measure(m, r)
                },
                0.0,
                r2,
                2000,
            );
            assert!(
                rel_err(e, energy) < 1e-3,
                "m = {m}, gamma = {gamma}: integral {e} vs E = {energy}"
            );
            // In practice the agreement is far better than required.
            assert!(rel_err(e, energy) < 1e-7, "m = {m}, gamma = {gamma}");
        }
    }

    /// The mass inside the shock equals the ambient mass swept up.
    #[test]
    fn mass_integral_of_profile_equals_swept_mass() {
        for m in 1..=3 {
            for gamma in [1.4, 5.0 / 3.0, 2.0] {
                let s = Sedov::new(m, gamma, 0.9, 1.0);
                let t = 1.1;
                let r2 = s.shock_radius(t);
                let mass = simpson(|r| s.state(r, t).rho * measure(m, r), 0.0, r2, 2000);
                let swept = 0.9 * measure(m, r2) * r2 / f64::from(m);
                assert!(
                    rel_err(mass, swept) < 1e-7,
                    "m = {m}, gamma = {gamma}: {mass} vs {swept}"
                );
            }
        }
    }

    #[test]
    fn density_increases_monotonically_towards_the_shock() {
        for m in 1..=3 {
            for gamma in [1.2, 1.4, 5.0 / 3.0, 2.0, 3.0] {
                let s = Sedov::new(m, gamma, 1.0, 1.0);
                let r2 = s.shock_radius(1.0);
                let mut previous = s.state(0.0, 1.0);
                assert_eq!((previous.rho, previous.u), (0.0, 0.0));
                assert!(previous.p > 0.0);
                for k in 1..=1000 {
                    let q = s.state(r2 * f64::from(k) / 1000.0, 1.0);
                    assert!(
                        q.rho >= previous.rho,
                        "m = {m}, gamma = {gamma}, k = {k}: {q:?} after {previous:?}"
                    );
                    previous = q;
                }
                assert!(rel_err(previous.rho, (gamma + 1.0) / (gamma - 1.0)) < 1e-12);
            }
        }
    }

    /// The profiles satisfy the Euler equations in (r, t): continuity,
    /// momentum, and the entropy equation, checked by centred differences.
    /// This validates the closed form independently of the energy integral,
    /// including the separate gamma = 2 branch.
    #[test]
    fn profiles_satisfy_the_euler_equations() {
        for m in 1..=3 {
            for gamma in [1.4, 5.0 / 3.0, 2.0, 2.0 + 1e-4, 3.0] {
                let s = Sedov::new(m, gamma, 1.0, 1.0);
                let t = 1.0;
                let r2 = s.shock_radius(t);
                let post = s.post_shock_state(t);
                let us = s.shock_speed(t);
                let j = f64::from(m);
                for lam in [0.3, 0.5, 0.7, 0.9, 0.97] {
                    let r = lam * r2;
                    let (hr, ht) = (3e-4 * r2, 3e-4 * t);
                    let c = s.state(r, t);
                    // Fourth-order centred differences.
                    let d = |f: &dyn Fn(f64) -> SedovState, h: f64| {
                        let (a, b, cc, dd) = (f(-2.0 * h), f(-h), f(h), f(2.0 * h));
                        let one = |g: fn(&SedovState) -> f64| {
                            (g(&a) - 8.0 * g(&b) + 8.0 * g(&cc) - g(&dd)) / (12.0 * h)
                        };
                        [one(|q| q.rho), one(|q| q.u), one(|q| q.p)]
                    };
                    let [rho_r, u_r, p_r] = d(&|dr| s.state(r + dr, t), hr);
                    let [rho_t, u_t, p_t] = d(&|dt| s.state(r, t + dt), ht);
                    let mass = rho_t + c.u * rho_r + c.rho * (u_r + (j - 1.0) * c.u / r);
                    let momentum = u_t + c.u * u_r + p_r / c.rho;
                    let entropy = p_t + c.u * p_r - gamma * c.p / c.rho * (rho_t + c.u * rho_r);
                    // Observed residuals are below 2e-8 (truncation ~h^4 and
                    // round-off ~1e-16/h, worst for gamma = 2 + 1e-4).
                    let tol = 1e-7;
                    let ctx = format!("m = {m}, gamma = {gamma}, lambda = {lam}");
                    assert!(mass.abs() < tol * post.rho * us / r2, "{ctx}: mass {mass}");
                    assert!(momentum.abs() < tol * us * us / r2, "{ctx}: mom {momentum}");
                    assert!(
                        entropy.abs() < tol * post.p * us / r2,
                        "{ctx}: ent {entropy}"
                    );
                }
            }
        }
    }

    /// alpha(gamma) is smooth through the special value gamma = 2, where
    /// the solver switches to the limit form of the closed solution.
    #[test]
    fn alpha_is_continuous_through_gamma_2() {
        for m in 1..=3 {
            let a = |g: f64| Sedov::new(m, g, 1.0, 1.0).alpha();
            let h = 1e-3;
            let mid = 0.5 * (a(2.0 - h) + a(2.0 + h));
            assert!(rel_err(a(2.0), mid) < 1e-5, "m = {m}");
            let near = a(2.0 + 1e-6);
            assert!(rel_err(a(2.0), near) < 2e-6, "m = {m}");
        }
    }

    #[test]
    fn shock_radius_and_speed_scale_as_similarity_predicts() {
        let s = Sedov::new(3, 1.4, 2.0, 3.0);
        let (r1, r2) = (s.shock_radius(1.0), s.shock_radius(2.0));
        assert!(rel_err(r1, (3.0 / (s.alpha() * 2.0)).powf(0.2)) < 1e-14);
        assert!(rel_err(r2 / r1, 2f64.powf(0.4)) < 1e-14);
        assert!(rel_err(s.shock_speed(2.0), 0.4 * r2 / 2.0) < 1e-14);
        assert_eq!(s.shock_radius(0.0), 0.0);
        assert_eq!(
            (s.geometry(), s.gamma(), s.rho0(), s.energy()),
            (3, 1.4, 2.0, 3.0)
        );
    }

    #[test]
    fn quadrature_is_accurate() {
        let cubic = integrate(&|x: f64| x * x * x - 2.0 * x + 1.0, -1.0, 2.0, 1e-14);
        assert!((cubic - 3.75).abs() < 1e-13, "{cubic}");
        let root = integrate(&|x: f64| x.sqrt(), 0.0, 1.0, 1e-12);
        assert!((root - 2.0 / 3.0).abs() < 1e-11, "{root}");
    }

    #[test]
    #[should_panic(expected = "gamma >= 7")]
    fn rejects_spherical_vacuum_family() {
        let _ = Sedov::new(3, 7.5, 1.0, 1.0);
    }
}
