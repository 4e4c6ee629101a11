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

/// Christensen's limiter times `s` > 0 from the left and right gradient
/// ratios times `s`: s ψ = max(0, min(½(s r_L + s r_R), 2 s r_L, 2 s r_R, s))
/// (ψ itself with s = 1; the limiter is positively homogeneous).
#[inline(always)]
fn limiter(rl: f64, rr: f64, s: f64) -> f64 {
    (0.5 * (rl + rr))
        .min(2.0 * rl)
        .min(2.0 * rr)
        .max(0.0)
        .min(s)
}

/// The part of an edge's viscosity that depends only on the edge and its
/// grid line, shared by the two cells on either side: with Δu the velocity
/// jump and ψ the limiter, the weight `w` = 1 − ψ (0 when the edge is
/// expanding or the field is linear, ψ = 1), |Δu| and Δu itself. The
/// edge's viscous pressure is then q_e = ρ w (c₂ |Δu| + c₁ c) |Δu| and its
/// force q_e |S| Δu/|Δu| = ρ w (c₂ |Δu| + c₁ c) |S| Δu, with no division.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EdgeJump {
    /// 1 − ψ where the edge carries viscosity, else 0.
    pub w: f64,
    /// |Δu|.
    pub du: f64,
    /// Δu, x.
    pub dx: f64,
    /// Δu, y.
    pub dy: f64,
}

/// Lengths below this count as this (a degenerate neighbour edge).
const MIN_LENGTH: f64 = 1e-150;

impl EdgeJump {
    /// The limited jump of edge (a, b), given the node `l` before a and `r`
    /// after b on the same grid line, and the lengths `[|ab|, |la|, |br|]`
    /// of the three edges (computed once per edge and shared: each edge is
    /// the neighbour of two others). Branch-free (every quantity is
    /// computed and the result selected), so a row of edges compiles to
    /// vector code.
    ///
    /// Christensen's ratios are r = (Δu_nb·Δu) |Δx| / (|Δx_nb| |Δu|²); the
    /// limiter is positively homogeneous, so ψ is evaluated on the ratios
    /// times S = |Δu|² |Δx_l| |Δx_r| and divided by S once: one division
    /// per edge instead of four, and no square root beyond |Δu|.
    #[inline(always)]
    pub fn new(
        a: &NodeValues,
        b: &NodeValues,
        l: &NodeValues,
        r: &NodeValues,
        lengths: [f64; 3],
    ) -> Self {
        let d = [b[2] - a[2], b[3] - a[3]];
        let dx = [b[0] - a[0], b[1] - a[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        // Off in expansion; and a jump so small that |Δu|² underflows (the
        // exponentially small front of a wave) carries no viscosity either.
        let compressing = !(d[0] * dx[0] + d[1] * dx[1] >= 0.0) && dd > f64::MIN_POSITIVE;
        let [le, ll, lr] = lengths;
        let (ll, lr) = (ll.max(MIN_LENGTH), lr.max(MIN_LENGTH));
        let dl = [a[2] - l[2], a[3] - l[3]];
        let dr = [r[2] - b[2], r[3] - b[3]];
        // The ratios times S.
        let rl = (dl[0] * d[0] + dl[1] * d[1]) * le * lr;
        let rr = (dr[0] * d[0] + dr[1] * d[1]) * le * ll;
        let s = dd * ll * lr;
        let psi_s = limiter(rl, rr, s);
        // An S that underflows (a vanishing jump) counts as no viscosity.
        let psi = if s > 0.0 { psi_s / s } else { 1.0 };
        // A linear field (ψ = 1) carries none.
        let on = compressing && !(psi >= 1.0);
        Self {
            w: if on { 1.0 - psi } else { 0.0 },
            du: dd.sqrt(),
            dx: d[0],
            dy: d[1],
        }
    }

    /// [`EdgeJump::new`] with the three lengths computed here: the
    /// cell-by-cell reference the tests compare the force kernel's rows
    /// with (the kernel computes each length once per row).
    #[cfg(test)]
    pub(crate) fn of_nodes(a: &NodeValues, b: &NodeValues, l: &NodeValues, r: &NodeValues) -> Self {
        let len = |p: &NodeValues, q: &NodeValues| edge_length(p[0], p[1], q[0], q[1]);
        Self::new(a, b, l, r, [len(a, b), len(l, a), len(b, r)])
    }
}

/// The length of the edge from (x0, y0) to (x1, y1).
#[inline(always)]
pub fn edge_length(x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    let (dx, dy) = (x1 - x0, y1 - y0);
    (dx * dx + dy * dy).sqrt()
}

/// Edge-viscosity corner forces of one cell at time level n and its largest
/// edge q, from the limited jumps of its edges `[bottom SW→SE, top NW→NE,
/// left SW→NW, right SE→NE]` and its nodes `c` (SW, SE, NE, NW):
/// with t = ρ w (c₂ |Δu| + c₁ c), q_e = t |Δu| and the force t |S| Δu on
/// each edge's first node, minus that on its second.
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
    let linear = k.linear * cs;
    // Edges without viscosity (w = 0) add nothing: selected, not skipped,
    // so a row of cells compiles to vector code.
    for (m, (e, &(ka, kb))) in edges.iter().zip(&NODES).enumerate() {
        let on = e.w != 0.0;
        let t = rho * e.w * (k.quadratic * e.du + linear);
        qmax = qmax.max(if on { t * e.du } else { 0.0 });
        let f = if on { t * half[m / 2] } else { 0.0 };
        out[2 * ka] += f * e.dx;
        out[2 * ka + 1] += f * e.dy;
        out[2 * kb] -= f * e.dx;
        out[2 * kb + 1] -= f * e.dy;
    }
    (out, qmax)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Uniform numbers in [0, 1) from a xorshift generator seeded with
    /// `seed` (reproducible test data).
    pub(crate) fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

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
            EdgeJump::of_nodes(&c[0], &c[1], &node(0, 0), &node(3, 0)),
            EdgeJump::of_nodes(&c[3], &c[2], &node(0, 1), &node(3, 1)),
            EdgeJump::of_nodes(&c[0], &c[3], &node(1, -1), &node(1, 2)),
            EdgeJump::of_nodes(&c[1], &c[2], &node(2, -1), &node(2, 2)),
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

    /// Christensen's limiter evaluated as written, with the ratios
    /// r = (Δu_nb·Δu) |Δx| / (|Δx_nb| |Δu|²): (1 − ψ where on, |Δu|).
    fn direct(a: &NodeValues, b: &NodeValues, l: &NodeValues, r: &NodeValues) -> (f64, f64) {
        let d = [b[2] - a[2], b[3] - a[3]];
        let dx = [b[0] - a[0], b[1] - a[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        let compressing = d[0] * dx[0] + d[1] * dx[1] < 0.0;
        let len = |p: &NodeValues, q: &NodeValues| (q[0] - p[0]).hypot(q[1] - p[1]);
        let ratio = |p: &NodeValues, q: &NodeValues, lnb: f64| {
            let g = [q[2] - p[2], q[3] - p[3]];
            (g[0] * d[0] + g[1] * d[1]) * len(a, b) / (lnb * dd)
        };
        let (rl, rr) = (ratio(l, a, len(l, a)), ratio(b, r, len(b, r)));
        let psi = (0.5 * (rl + rr))
            .min(2.0 * rl)
            .min(2.0 * rr)
            .clamp(0.0, 1.0);
        let on = compressing && psi < 1.0;
        (if on { 1.0 - psi } else { 0.0 }, dd.sqrt())
    }

    #[test]
    fn the_scaled_limiter_is_the_limiter_of_the_ratios() {
        // Pseudo-random edges on a distorted grid line with random
        // velocities: compressing and expanding, smooth and jumping.
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        let (mut on, mut limited) = (0, 0);
        for _ in 0..20_000 {
            // A linear velocity field (slope of either sign) plus noise of
            // a random size: from smooth (ψ near 1) to jumps (ψ = 0).
            let (slope, noise) = (2.0 * next() - 1.0, next());
            let mut node = |x: f64| {
                let u = slope * x + noise * (next() - 0.5);
                [
                    x + 0.3 * next(),
                    0.2 * next(),
                    u,
                    0.3 * slope * x + noise * (next() - 0.5),
                ]
            };
            let (l, a, b, r) = (node(0.0), node(1.0), node(2.0), node(3.0));
            let (w, du) = direct(&a, &b, &l, &r);
            let e = EdgeJump::of_nodes(&a, &b, &l, &r);
            assert_eq!(e.du, du);
            assert_eq!((e.dx, e.dy), (b[2] - a[2], b[3] - a[3]));
            assert!((e.w - w).abs() <= 1e-13, "{} vs {w}", e.w);
            on += usize::from(w > 0.0);
            limited += usize::from(w > 0.0 && w < 1.0);
        }
        // Both branches and partial limiting are exercised.
        assert!(on > 2_000 && limited > 1_000, "on {on}, limited {limited}");
    }

    #[test]
    fn limiter_bounds() {
        assert_eq!(limiter(-1.0, 5.0, 1.0), 0.0);
        assert_eq!(limiter(5.0, 5.0, 1.0), 1.0);
        assert_eq!(limiter(0.25, 1.0, 1.0), 0.5);
        assert_eq!(limiter(0.25 * 8.0, 8.0, 8.0), 4.0);
    }
}
