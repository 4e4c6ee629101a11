//! Refinement of one coarse hexahedron into its r³ fine cells (paper eq.
//! 16–20, in three dimensions), from the coarse cell's corners and values
//! and its limited slopes alone; the level driver (which cells, the slopes'
//! neighbours, the node velocities and the kinetic-energy balance) is
//! `amr::hex_hierarchy`.
//!
//! The fine nodes are the trilinear map of the coarse cell at (a, b, c)/r,
//! so the fine cells tile the coarse one exactly (a trilinear map restricted
//! to a sub-box of its parameter cube is the trilinear map of the sub-box's
//! mapped corners) and Σ V_f = V_c. Each field takes the coarse value plus
//! its van Leer-limited slope in each logical direction times the fine
//! cell's offset from the basis-weighted mean offset (eq. 17–19): volume for
//! density and the history (s, εp, damage), mass for the specific energy,
//! so Σ V_f φ_f = V_c φ_c and Σ m_f e_f = m_c e_c to round-off; the masses
//! are scaled to the coarse mass exactly, and the εp and damage slopes are
//! shrunk so no fine value is negative (principle (f)).

use super::geometry::{Hex, hex_volume};

/// Trilinear weights at `xi` ∈ [0, 1]³ of the corners a = (a & 1, (a >> 1)
/// & 1, a >> 2).
#[inline]
pub fn trilinear_weights(xi: [f64; 3]) -> [f64; 8] {
    std::array::from_fn(|a| {
        let f = |d: usize, bit: usize| if bit == 1 { xi[d] } else { 1.0 - xi[d] };
        f(0, a & 1) * f(1, (a >> 1) & 1) * f(2, a >> 2)
    })
}

/// The point of the trilinear hexahedron `p` at `xi`.
#[inline]
pub fn trilinear_point(p: &Hex, xi: [f64; 3]) -> [f64; 3] {
    let w = trilinear_weights(xi);
    std::array::from_fn(|d| (0..8).map(|a| w[a] * p[a][d]).sum())
}

/// What a coarse cell gives its refinement: its corners, mass, density,
/// specific energy, history (s (5), εp, damage) and each field's limited
/// slope per logical direction (zero where a neighbour is missing or of
/// another material).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoarseCell {
    /// The corners.
    pub corners: Hex,
    /// Mass.
    pub mass: f64,
    /// Density, specific energy, then s (5), εp, damage.
    pub values: [f64; 9],
    /// The slopes of `values` per direction (coarse-cell units).
    pub slopes: [[f64; 3]; 9],
}

/// Index of the density in [`CoarseCell::values`].
pub const RHO: usize = 0;
/// Index of the specific energy.
pub const E: usize = 1;
/// Index of the first deviatoric stress component (five follow from it).
pub const S: usize = 2;
/// Index of εp.
pub const EPS_P: usize = 7;
/// Index of the damage.
pub const DAMAGE: usize = 8;

/// One fine cell of a refinement: its local offset (a, b, c) in the coarse
/// cell, volume, mass and values (as [`CoarseCell::values`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FineCell {
    /// Offset in the coarse cell, 0..r per direction.
    pub at: [usize; 3],
    /// Volume.
    pub volume: f64,
    /// Mass.
    pub mass: f64,
    /// Values, as [`CoarseCell::values`].
    pub values: [f64; 9],
}

/// The offset of fine cell `a` of `r` from the coarse cell's centre, in
/// coarse-cell units.
#[inline]
fn offset(a: usize, r: usize) -> f64 {
    (a as f64 + 0.5) / r as f64 - 0.5
}

/// Refine `c` into its r³ fine cells, into `out` (cleared; x fastest).
pub fn refine_cell(c: &CoarseCell, r: usize, out: &mut Vec<FineCell>) {
    out.clear();
    let rf = r as f64;
    let mut vsum = 0.0;
    for k in 0..r {
        for j in 0..r {
            for i in 0..r {
                let at = [i, j, k];
                let p: Hex = std::array::from_fn(|a| {
                    let b = [a & 1, (a >> 1) & 1, a >> 2];
                    trilinear_point(
                        &c.corners,
                        std::array::from_fn(|d| (at[d] + b[d]) as f64 / rf),
                    )
                });
                let volume = hex_volume(&p);
                vsum += volume;
                out.push(FineCell {
                    at,
                    volume,
                    ..Default::default()
                });
            }
        }
    }
    let off = |f: &FineCell| -> [f64; 3] { f.at.map(|a| offset(a, r)) };
    // The basis-weighted mean offset (eq. 19: the slopes' terms then sum to
    // zero over the fine cells).
    let mean = |w: &dyn Fn(&FineCell) -> f64, out: &[FineCell]| -> [f64; 3] {
        let ws: f64 = out.iter().map(w).sum();
        std::array::from_fn(|d| out.iter().map(|f| w(f) * off(f)[d]).sum::<f64>() / ws)
    };
    let mv = mean(&|f: &FineCell| f.volume, out);
    let at = |q: usize, f: &FineCell, m: [f64; 3], s: &[[f64; 3]; 9]| -> f64 {
        let o = off(f);
        c.values[q] + (0..3).map(|d| s[q][d] * (o[d] - m[d])).sum::<f64>()
    };
    // Density by volume, the masses scaled to the coarse mass.
    let mut msum = 0.0;
    for f in out.iter_mut() {
        f.mass = at(RHO, f, mv, &c.slopes).max(0.0) * f.volume;
        msum += f.mass;
    }
    for f in out.iter_mut() {
        f.mass = if msum > 0.0 {
            f.mass * c.mass / msum
        } else {
            c.mass * f.volume / vsum
        };
        f.values[RHO] = f.mass / f.volume;
    }
    // Energy by mass.
    let mm = mean(&|f: &FineCell| f.mass, out);
    // εp and damage stay ≥ 0: their slopes shrink until the lowest fine
    // value is.
    let mut slopes = c.slopes;
    for q in [EPS_P, DAMAGE] {
        let lowest = out
            .iter()
            .map(|f| {
                let o = off(f);
                (0..3).map(|d| slopes[q][d] * (o[d] - mv[d])).sum::<f64>()
            })
            .fold(0.0f64, f64::min);
        if lowest < 0.0 && c.values[q] + lowest < 0.0 {
            let s = (c.values[q] / -lowest).clamp(0.0, 1.0);
            slopes[q] = slopes[q].map(|v| v * s);
        }
    }
    for f in out.iter_mut() {
        f.values[E] = at(E, f, mm, &slopes);
        for q in S..=DAMAGE {
            f.values[q] = at(q, f, mv, &slopes);
        }
        f.values[EPS_P] = f.values[EPS_P].max(0.0);
        f.values[DAMAGE] = f.values[DAMAGE].max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A skewed hexahedron (every corner moved).
    fn skewed() -> Hex {
        std::array::from_fn(|a| {
            let b = [a & 1, (a >> 1) & 1, a >> 2].map(|v| v as f64);
            [
                b[0] * 1.1 + 0.05 * b[1] - 0.03 * b[2] * b[0],
                b[1] * 0.9 + 0.07 * b[2] + 0.02 * b[0] * b[1],
                b[2] * 1.2 - 0.04 * b[0] + 0.05 * b[1] * b[2],
            ]
        })
    }

    fn cell(slopes: [[f64; 3]; 9]) -> CoarseCell {
        let corners = skewed();
        let rho = 2.0;
        CoarseCell {
            corners,
            mass: rho * hex_volume(&corners),
            values: [rho, 3.0, 0.1, -0.2, 0.05, 0.01, -0.03, 0.02, 0.004],
            slopes,
        }
    }

    #[test]
    fn the_fine_cells_tile_the_coarse_one_and_conserve_every_field() {
        let slopes: [[f64; 3]; 9] =
            std::array::from_fn(|q| [0.3, -0.2, 0.1].map(|v| v * (q as f64 + 1.0) * 0.1));
        let c = cell(slopes);
        for r in [3, 5] {
            let mut out = Vec::new();
            refine_cell(&c, r, &mut out);
            assert_eq!(out.len(), r * r * r);
            let v: f64 = out.iter().map(|f| f.volume).sum();
            let vc = hex_volume(&c.corners);
            assert!((v - vc).abs() < 1e-14 * vc, "volume {v} {vc}");
            let m: f64 = out.iter().map(|f| f.mass).sum();
            assert!((m - c.mass).abs() < 1e-14 * c.mass, "mass {m}");
            let me: f64 = out.iter().map(|f| f.mass * f.values[E]).sum();
            assert!((me - c.mass * c.values[E]).abs() < 1e-14 * me, "m e {me}");
            for q in S..=DAMAGE {
                let vs: f64 = out.iter().map(|f| f.volume * f.values[q]).sum();
                let want = vc * c.values[q];
                assert!((vs - want).abs() < 1e-14 * vc, "field {q}: {vs} {want}");
            }
            assert!(
                out.iter()
                    .all(|f| f.values[EPS_P] >= 0.0 && f.values[DAMAGE] >= 0.0)
            );
            // The slopes show: the fine values differ.
            assert!(out[0].values[S] != out[r * r * r - 1].values[S]);
        }
    }

    #[test]
    fn a_constant_cell_refines_to_constant_cells() {
        let c = cell([[0.0; 3]; 9]);
        let mut out = Vec::new();
        refine_cell(&c, 3, &mut out);
        for f in &out {
            for q in 0..9 {
                let e = (f.values[q] - c.values[q]).abs();
                assert!(
                    e <= 1e-14 * c.values[q].abs().max(1.0),
                    "field {q}: off by {e}"
                );
            }
        }
    }

    #[test]
    fn steep_plastic_strain_and_damage_slopes_are_shrunk_to_stay_positive() {
        let mut slopes = [[0.0; 3]; 9];
        slopes[EPS_P] = [0.5, 0.0, 0.0];
        slopes[DAMAGE] = [0.0, -0.9, 0.3];
        let c = cell(slopes);
        let mut out = Vec::new();
        refine_cell(&c, 3, &mut out);
        let low = |q: usize| {
            out.iter()
                .map(|f| f.values[q])
                .fold(f64::INFINITY, f64::min)
        };
        assert!(
            low(EPS_P) >= 0.0 && low(EPS_P) < 1e-15,
            "εp low {}",
            low(EPS_P)
        );
        assert!(
            low(DAMAGE) >= 0.0 && low(DAMAGE) < 1e-15,
            "damage low {}",
            low(DAMAGE)
        );
        let vc = hex_volume(&c.corners);
        for q in [EPS_P, DAMAGE] {
            let vs: f64 = out.iter().map(|f| f.volume * f.values[q]).sum();
            assert!(
                (vs - vc * c.values[q]).abs() < 1e-14 * vc,
                "field {q} conserved"
            );
        }
    }
}
