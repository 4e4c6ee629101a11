//! Monotonic edge artificial viscosity (paper §3 "monotonic artificial
//! viscosity [9]"; Benson 1992 §6; in the edge form of Caramana, Shashkov &
//! Whalen, J. Comput. Phys. 144 (1998) 70–97, with Christensen's limiter).
//!
//! For each edge (a, b) of a cell, with velocity jump Δu = u_b − u_a and edge
//! vector Δx = x_b − x_a, the edge is compressing when Δu·Δx < 0. Then
//!
//!   q_e = ρ (1 − ψ) (c₂ |Δu| + c₁ c) |Δu|,
//!
//! and equal and opposite forces q_e |S| Δu/|Δu| act on a and b, where |S| is the
//! length of the median segment from the cell centre to the edge midpoint (the
//! face between the corners of a and b). ψ ∈ [0, 1] is Christensen's limiter on
//! the ratios r of the neighbouring velocity gradients along the same logical
//! direction: ψ = max(0, min(½(r_L + r_R), 2 r_L, 2 r_R, 1)). The viscosity is
//! off in expansion and vanishes for linear velocity fields (ψ = 1).
//! The forces do negative work Σ f·u = −Σ q_e |S| |Δu| ≤ 0: the compatible
//! energy update turns that work into internal energy.

/// Coefficients of the edge viscosity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViscosityCoefficients {
    /// Linear coefficient c₁ (multiplies the sound speed).
    pub linear: f64,
    /// Quadratic coefficient c₂.
    pub quadratic: f64,
}

/// A node's position and velocity (x, y, u, v).
pub type NodeValues = [f64; 4];

/// Christensen's limiter from the left and right gradient ratios.
#[inline(always)]
fn limiter(rl: f64, rr: f64) -> f64 {
    (0.5 * (rl + rr))
        .min(2.0 * rl)
        .min(2.0 * rr)
        .clamp(0.0, 1.0)
}

/// The part of an edge's viscosity that depends only on the edge and its
/// grid line, shared by the two cells on either side: with Δu the velocity
/// jump and ψ the limiter, `g` = (1 − ψ)|Δu| and `gu` = (1 − ψ)|Δu|², and the
/// unit jump direction. `g = 0` when the edge is expanding or the field is
/// linear (ψ = 1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EdgeJump {
    /// (1 − ψ)|Δu|.
    pub g: f64,
    /// (1 − ψ)|Δu|².
    pub gu: f64,
    /// Δu/|Δu|, x.
    pub dx: f64,
    /// Δu/|Δu|, y.
    pub dy: f64,
}

impl EdgeJump {
    /// The limited jump of edge (a, b), given the node `l` before a and `r`
    /// after b on the same grid line. Branch-free (every quantity is computed
    /// and the result selected), so a row of edges compiles to vector code.
    #[inline(always)]
    pub fn new(a: &NodeValues, b: &NodeValues, l: &NodeValues, r: &NodeValues) -> Self {
        let d = [b[2] - a[2], b[3] - a[3]];
        let dx = [b[0] - a[0], b[1] - a[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        // Off in expansion; and a jump so small that |Δu|² underflows (the
        // exponentially small front of a wave) carries no viscosity either.
        let compressing = !(d[0] * dx[0] + d[1] * dx[1] >= 0.0) && dd > f64::MIN_POSITIVE;
        let dx2 = dx[0] * dx[0] + dx[1] * dx[1];
        let dl = [a[2] - l[2], a[3] - l[3]];
        let dr = [r[2] - b[2], r[3] - b[3]];
        let dxl2 = (a[0] - l[0]).powi(2) + (a[1] - l[1]).powi(2);
        let dxr2 = (r[0] - b[0]).powi(2) + (r[1] - b[1]).powi(2);
        // Ratios of gradients: (Δu_nb/|Δx_nb|)·(Δu/|Δx|) / |Δu/|Δx||².
        let inv = 1.0 / dd;
        let rl = (dl[0] * d[0] + dl[1] * d[1]) * inv * (dx2 / dxl2.max(1e-300)).sqrt();
        let rr = (dr[0] * d[0] + dr[1] * d[1]) * inv * (dx2 / dxr2.max(1e-300)).sqrt();
        let psi = limiter(rl, rr);
        let du = dd.sqrt();
        let g = (1.0 - psi) * du;
        let inv = 1.0 / du;
        // A linear field (ψ = 1) carries none.
        let on = compressing && !(psi >= 1.0);
        Self {
            g: if on { g } else { 0.0 },
            gu: if on { g * du } else { 0.0 },
            dx: if on { d[0] * inv } else { 0.0 },
            dy: if on { d[1] * inv } else { 0.0 },
        }
    }
}

/// Edge-viscosity corner forces of one cell at time level n and its largest
/// edge q, from the limited jumps of its edges `[bottom SW→SE, top NW→NE,
/// left SW→NW, right SE→NE]` and its nodes `c` (SW, SE, NE, NW):
/// q_e = ρ (c₂ gu + c₁ c g) and the force q_e |S| Δu/|Δu| on each edge's first
/// node, minus that on its second.
#[inline(always)]
pub fn cell_viscosity(
    edges: &[EdgeJump; 4],
    c: &[NodeValues; 4],
    rho: f64,
    cs: f64,
    k: &ViscosityCoefficients,
) -> ([f64; 8], f64) {
    const NODES: [(usize, usize); 4] = [(0, 1), (3, 2), (0, 3), (1, 2)];
    let mut out = [0.0; 8];
    let mut qmax: f64 = 0.0;
    // The median segment from the cell centre (the node average) to an edge's
    // midpoint is half the median joining that edge's midpoint to the opposite
    // one's: |S| = ½|m_j| for the bottom and top edges, ½|m_i| for the sides.
    let mjx = 0.5 * (c[2][0] + c[3][0] - c[0][0] - c[1][0]);
    let mjy = 0.5 * (c[2][1] + c[3][1] - c[0][1] - c[1][1]);
    let mix = 0.5 * (c[1][0] + c[2][0] - c[0][0] - c[3][0]);
    let miy = 0.5 * (c[1][1] + c[2][1] - c[0][1] - c[3][1]);
    let half = [
        0.5 * (mjx * mjx + mjy * mjy).sqrt(),
        0.5 * (mix * mix + miy * miy).sqrt(),
    ];
    // Edges without viscosity (g = 0) add nothing: selected, not skipped,
    // so a row of cells compiles to vector code.
    for (m, (e, &(ka, kb))) in edges.iter().zip(&NODES).enumerate() {
        let on = e.g != 0.0;
        let q = rho * (k.quadratic * e.gu + k.linear * cs * e.g);
        qmax = qmax.max(if on { q } else { 0.0 });
        let f = if on { q * half[m / 2] } else { 0.0 };
        out[2 * ka] += f * e.dx;
        out[2 * ka + 1] += f * e.dy;
        out[2 * kb] -= f * e.dx;
        out[2 * kb + 1] -= f * e.dy;
    }
    (out, qmax)
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: ViscosityCoefficients = ViscosityCoefficients {
        linear: 0.5,
        quadratic: 1.0,
    };

    /// The unit-square cell with SW node (i, j) = (1, 0) of a mesh of unit
    /// squares with node velocity u(i).
    fn cell_q(u_of_i: impl Fn(isize) -> f64) -> ([f64; 8], f64) {
        let node = |i: isize, j: isize| [i as f64, j as f64, u_of_i(i), 0.0];
        let c = [node(1, 0), node(2, 0), node(2, 1), node(1, 1)];
        let edges = [
            EdgeJump::new(&c[0], &c[1], &node(0, 0), &node(3, 0)),
            EdgeJump::new(&c[3], &c[2], &node(0, 1), &node(3, 1)),
            EdgeJump::new(&c[0], &c[3], &node(1, -1), &node(1, 2)),
            EdgeJump::new(&c[1], &c[2], &node(2, -1), &node(2, 2)),
        ];
        cell_viscosity(&edges, &c, 2.0, 0.3, &K)
    }

    #[test]
    fn off_in_expansion_and_for_linear_fields() {
        assert_eq!(cell_q(|i| 0.1 * i as f64).1, 0.0, "expansion");
        assert_eq!(
            cell_q(|i| -0.1 * i as f64).1,
            0.0,
            "uniform compression is linear: limiter 1"
        );
    }

    #[test]
    fn a_jump_gets_full_viscosity_that_dissipates() {
        // u = 1 left of node 2, 0 from node 2 on: the cell (1, 0) spans the jump.
        let (f, q) = cell_q(|i| if i < 2 { 1.0 } else { 0.0 });
        let du: f64 = 1.0;
        let want = 2.0 * (K.quadratic * du + K.linear * 0.3) * du;
        assert!((q - want).abs() < 1e-14, "{q} vs {want}");
        // Work on the cell's nodes: u = 1 at SW and NW, 0 at SE and NE.
        let work = f[0] * 1.0 + f[6] * 1.0;
        assert!(work < 0.0, "viscosity must dissipate: {work}");
        // Momentum: the corner forces sum to zero.
        let sx: f64 = (0..4).map(|k| f[2 * k]).sum();
        assert!(sx.abs() < 1e-15);
    }

    #[test]
    fn an_underflowing_jump_gives_no_force_and_no_nan() {
        let (f, q) = cell_q(|i| if i < 2 { 1e-170 } else { 0.0 });
        assert_eq!(q, 0.0);
        assert!(f.iter().all(|v| *v == 0.0));
    }

    #[test]
    fn limiter_bounds() {
        assert_eq!(limiter(-1.0, 5.0), 0.0);
        assert_eq!(limiter(5.0, 5.0), 1.0);
        assert_eq!(limiter(0.25, 1.0), 0.5);
    }
}
