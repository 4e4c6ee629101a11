//! Boundary conditions on node velocities (paper §4.3: "appropriate boundary
//! conditions are applied to the acceleration field"): walls and the symmetry
//! axis (zero normal velocity), clamped nodes, prescribed velocities from time
//! tables, and node loads. Each is a constraint u·n = value on one component;
//! the work the constraint forces do is accounted as boundary work, so the
//! energy audit closes: E(t) − E(0) = W_boundary to round-off.
//!
//! Walls on the curved surfaces of an annulus keep their nodes exactly on the
//! circle ([`Along::Circle`]). A slip wall on a *convex* surface loaded by a gas
//! (the inner surface of a pressurised ring) is unstable here: the pressure on
//! the boundary polygon is a follower load whose tangential component pushes a
//! displaced node further (negative stiffness ~ P/R). Solids resist it with
//! their shear stiffness; for gases clamp that surface instead.

use super::accelerate::{NodeState, NodeStateMut, gather};
use crate::bc::{Along, Constraint, constraint_value, direction};
use crate::mesh::patch::Extent;

/// Impose the constraints on the new velocities and move the constrained
/// nodes with their corrected velocities, x¹ = x⁰ + ½Δt (u⁰ + u¹). `drive[k]`
/// is the value of velocity table k at the end of the step, or `None` once a
/// table has ended with `after = "free"` (the node is then free). Only the
/// constraints on nodes with storage index in `nodes` act (a band of node
/// rows); each touches its own node alone. Does not allocate.
pub fn apply_constraints(
    constraints: &[Constraint],
    drive: &[Option<f64>],
    dt: f64,
    n0: NodeState<'_>,
    n1: &mut NodeStateMut<'_>,
    nodes: std::ops::Range<usize>,
) {
    for c in constraints.iter().filter(|c| nodes.contains(&c.node)) {
        let Some(value) = constraint_value(c, drive) else {
            continue;
        };
        let n = c.node;
        let (x, y) = (n0.x[n], n0.y[n]);
        if let Along::Circle(radius) = c.along {
            // Keep the tangential part of the mean velocity ū and choose its
            // radial part so that x + Δt ū lies on the circle.
            let r = x.hypot(y);
            let (nx, ny) = (x / r, y / r);
            let ub = 0.5 * (n0.u[n] + n1.u[n]);
            let vb = 0.5 * (n0.v[n] + n1.v[n]);
            let b = -ub * ny + vb * nx;
            let a = ((radius * radius - dt * dt * b * b).max(0.0).sqrt() - r) / dt;
            n1.u[n] = 2.0 * (a * nx - b * ny) - n0.u[n];
            n1.v[n] = 2.0 * (a * ny + b * nx) - n0.v[n];
        } else {
            let dir = direction(c, x, y);
            let un = n1.u[n] * dir[0] + n1.v[n] * dir[1];
            n1.u[n] += (value - un) * dir[0];
            n1.v[n] += (value - un) * dir[1];
        }
        n1.x[n] = n0.x[n] + 0.5 * dt * (n0.u[n] + n1.u[n]);
        n1.y[n] = n0.y[n] + 0.5 * dt * (n0.v[n] + n1.v[n]);
    }
}

/// Work done over the step by the constraint forces on the owned constrained
/// nodes. The reaction R = m̃ (u¹ − u⁰) − Δt F (F the assembled force that
/// moved the node) acts only along the constrained directions, so each
/// constraint contributes (R·n)(ū·n) with ū = ½(u⁰ + u¹): walls, clamps and the
/// axis (ū·n = 0) do no work exactly. With `leaf = Some((is_leaf, cell_mass))`
/// (a level under finer ones) only the leaf cells around a node count in m̃
/// and F: the composite solution's share of that node. `pos` are the node
/// positions at the start of the step (for radial directions); `drive` the
/// velocity tables' values at the step's end (a released constraint does not
/// override an earlier one).
#[allow(clippy::too_many_arguments)]
pub fn boundary_work(
    ext: Extent,
    constraints: &[Constraint],
    dt: f64,
    corner: &super::forces::Corners,
    mass: &[f64],
    pos: [&[f64]; 2],
    u0: [&[f64]; 2],
    u1: [&[f64]; 2],
    leaf: Option<(&[bool], &[f64])>,
    drive: &[Option<f64>],
) -> f64 {
    let mut w = 0.0;
    let mut last = usize::MAX;
    let mut reaction = [0.0; 2];
    for (k, c) in constraints.iter().enumerate() {
        if !c.owned {
            continue;
        }
        // Where a later constraint on the same component of this node acts
        // (two faces meeting at a corner), it is the one `apply_constraints`
        // imposed last: its work counts, this one's not (else twice).
        let overridden = constraints[k + 1..]
            .iter()
            .take_while(|o| o.node == c.node)
            .any(|o| {
                matches!((c.along, o.along), (Along::Fixed, Along::Fixed))
                    && o.n == c.n
                    && constraint_value(o, drive).is_some()
            });
        if overridden {
            continue;
        }
        let n = c.node;
        if n != last {
            last = n;
            let (i, j) = ext.node_ij(n);
            let (m, f) = match leaf {
                None => (mass[n], gather(ext, corner, i, j)),
                Some((is_leaf, cell_mass)) => {
                    let (mut m, mut f) = (0.0, [0.0; 2]);
                    let ne = ext.cell(i, j);
                    for (cell, slot) in [
                        (ne - ext.cell_stride() - 1, 4),
                        (ne - ext.cell_stride(), 6),
                        (ne, 0),
                        (ne - 1, 2),
                    ] {
                        if is_leaf[cell] {
                            m += 0.25 * cell_mass[cell];
                            f[0] += corner.slot(slot)[cell];
                            f[1] += corner.slot(slot + 1)[cell];
                        }
                    }
                    (m, f)
                }
            };
            reaction = [
                m * (u1[0][n] - u0[0][n]) - dt * f[0],
                m * (u1[1][n] - u0[1][n]) - dt * f[1],
            ];
        }
        let d = direction(c, pos[0][n], pos[1][n]);
        let ub = [0.5 * (u0[0][n] + u1[0][n]), 0.5 * (u0[1][n] + u1[1][n])];
        w += (reaction[0] * d[0] + reaction[1] * d[1]) * (ub[0] * d[0] + ub[1] * d[1]);
    }
    w
}

/// Work the coarser level does over the step on the owned interface nodes of
/// a fine patch, Σ (m̃ (u¹ − u⁰) − Δt F) · ½(u⁰ + u¹) as for a boundary; and
/// the impulse Δt F the fine cells exert on each interface node, added to
/// `impulse` (for the coarse level's momentum correction at synchronisation).
#[allow(clippy::too_many_arguments)]
pub fn interface_work(
    ext: Extent,
    interface: &[usize],
    owned: &[bool],
    dt: f64,
    corner: &super::forces::Corners,
    mass: &[f64],
    u0: [&[f64]; 2],
    u1: [&[f64]; 2],
    impulse: &mut [[f64; 2]],
) -> f64 {
    let mut w = 0.0;
    for (k, &n) in interface.iter().enumerate() {
        let (i, j) = ext.node_ij(n);
        let f = gather(ext, corner, i, j);
        impulse[k][0] += dt * f[0];
        impulse[k][1] += dt * f[1];
        if !owned[n] {
            continue;
        }
        let rx = mass[n] * (u1[0][n] - u0[0][n]) - dt * f[0];
        let ry = mass[n] * (u1[1][n] - u0[1][n]) - dt * f[1];
        w += rx * 0.5 * (u0[0][n] + u1[0][n]) + ry * 0.5 * (u0[1][n] + u1[1][n]);
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bc::Drive;

    /// One node (local (0, 0) of a 1x1 patch) with old state zero.
    struct One {
        ext: Extent,
        x0: Vec<f64>,
        u0: Vec<f64>,
        x1: Vec<f64>,
        y1: Vec<f64>,
        u1: Vec<f64>,
        v1: Vec<f64>,
    }

    impl One {
        fn new(u: f64, v: f64) -> (Self, usize) {
            let ext = Extent {
                nx: 1,
                ny: 1,
                ng: 2,
            };
            let n = ext.node_len();
            let k = ext.node(0, 0);
            let mut s = One {
                ext,
                x0: vec![0.0; n],
                u0: vec![0.0; n],
                x1: vec![0.0; n],
                y1: vec![0.0; n],
                u1: vec![0.0; n],
                v1: vec![0.0; n],
            };
            s.u1[k] = u;
            s.v1[k] = v;
            (s, k)
        }
        fn apply(&mut self, c: &[Constraint], drive: &[Option<f64>]) {
            let n0 = NodeState {
                x: &self.x0,
                y: &self.x0,
                u: &self.u0,
                v: &self.u0,
            };
            let mut n1 = NodeStateMut {
                x: &mut self.x1,
                y: &mut self.y1,
                u: &mut self.u1,
                v: &mut self.v1,
            };
            apply_constraints(c, drive, 1.0, n0, &mut n1, 0..usize::MAX);
        }
    }

    #[test]
    fn wall_zeroes_normal_keeps_tangential_and_moves_the_node() {
        let (mut s, k) = One::new(0.3, -0.7);
        let c = [Constraint {
            node: k,
            n: [0.0, 1.0],
            along: Along::Fixed,
            drive: Drive::Zero,
            owned: true,
        }];
        s.apply(&c, &[]);
        assert_eq!((s.u1[k], s.v1[k]), (0.3, 0.0));
        assert_eq!((s.x1[k], s.y1[k]), (0.15, 0.0));
        let _ = s.ext;
    }

    #[test]
    fn a_node_on_a_curved_wall_ends_the_step_on_the_circle() {
        let (mut s, k) = One::new(0.0, 0.0);
        // A node at (2, 0) on the circle r = 2 moving tangentially at 0.5.
        s.x0[k] = 2.0;
        let (y0, u0, v0) = (0.0, 0.0, 0.5);
        let c = [Constraint {
            node: k,
            n: [1.0, 0.0],
            along: Along::Circle(2.0),
            drive: Drive::Zero,
            owned: true,
        }];
        let (mut x1, mut y1, mut u1, mut v1) =
            (s.x1.clone(), s.y1.clone(), s.u1.clone(), s.v1.clone());
        u1[k] = 0.3; // a radial push the wall must cancel
        v1[k] = 0.5;
        let y0s = vec![y0; s.x0.len()];
        let u0s = vec![u0; s.x0.len()];
        let v0s = vec![v0; s.x0.len()];
        let n0 = NodeState {
            x: &s.x0,
            y: &y0s,
            u: &u0s,
            v: &v0s,
        };
        let mut n1 = NodeStateMut {
            x: &mut x1,
            y: &mut y1,
            u: &mut u1,
            v: &mut v1,
        };
        apply_constraints(&c, &[], 0.1, n0, &mut n1, 0..usize::MAX);
        assert!(
            (x1[k].hypot(y1[k]) - 2.0).abs() < 1e-15,
            "off the circle: {} {}",
            x1[k],
            y1[k]
        );
        assert!(
            (0.5 * (v0 + v1[k]) - 0.5).abs() < 1e-15,
            "tangential speed kept"
        );
        let _ = &mut s;
    }

    #[test]
    fn oblique_drive_and_free_after_end() {
        let h = 0.5f64.sqrt();
        let c = [Constraint {
            node: 0,
            n: [h, h],
            along: Along::Fixed,
            drive: Drive::Table(0),
            owned: true,
        }];
        let (mut s, k) = One::new(1.0, 0.0);
        let c = [Constraint { node: k, ..c[0] }];
        s.apply(&c, &[Some(2.0)]);
        assert!((s.u1[k] * h + s.v1[k] * h - 2.0).abs() < 1e-15);
        // Tangential part (1, −1)/√2 · (u, v) unchanged: was 1/√2.
        assert!(((s.u1[k] - s.v1[k]) * h - h).abs() < 1e-15);
        let (mut s, k) = One::new(1.0, 0.0);
        s.apply(&c, &[None]);
        assert_eq!((s.u1[k], s.v1[k]), (1.0, 0.0));
    }

    #[test]
    fn work_of_a_wall_is_zero_and_of_a_drive_is_the_kinetic_energy_it_adds() {
        let ext = Extent {
            nx: 1,
            ny: 1,
            ng: 2,
        };
        let k = ext.node(0, 0);
        let n = ext.node_len();
        let corner = crate::kernels::quad::lagrange::forces::Corners::new(ext.cell_len());
        let mut mass = vec![0.0; n];
        mass[k] = 2.0;
        let zero = vec![0.0; n];
        let mut one = vec![0.0; n];
        one[k] = 1.0;
        let c = [Constraint {
            node: k,
            n: [1.0, 0.0],
            along: Along::Fixed,
            drive: Drive::Zero,
            owned: true,
        }];
        let w = boundary_work(
            ext,
            &c,
            0.1,
            &corner,
            &mass,
            [&zero, &zero],
            [&zero, &zero],
            [&zero, &zero],
            None,
            &[],
        );
        assert_eq!(w, 0.0);
        // Driven from 0 to 1 with no internal force: work = ΔKE = ½ m.
        let w = boundary_work(
            ext,
            &c,
            0.1,
            &corner,
            &mass,
            [&zero, &zero],
            [&zero, &zero],
            [&one, &zero],
            None,
            &[],
        );
        assert!((w - 1.0).abs() < 1e-15);
    }
}
