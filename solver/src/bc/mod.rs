//! Boundary conditions: what the scene prescribes at the edges of the
//! domain, as data the kernels apply and the levels build.
//!
//! * [`Constraint`] — one component of one node's velocity, `u · n = value`
//!   (walls, clamps, the symmetry axis, driven faces, node loads), with its
//!   [`Drive`] and the way its direction is found ([`Along`]);
//! * [`VelocityTable`] — the piecewise-linear histories of driven faces and
//!   loads;
//! * [`Boundaries`] and [`build_constraints`] — the scene's faces and loads,
//!   turned into the constraints of the nodes of a patch on any level;
//! * [`Interface`] — the coarse–fine interface nodes of a fine patch, whose
//!   velocities the coarser level prescribes (paper §4.3);
//! * [`FaceFill`] and [`mirror`] — how the ghosts beyond a physical face are
//!   filled (paper §3: "ghost cells are created by a mirror reflection across
//!   the boundary").

pub mod mirror;

use crate::boxes::Domain;
use crate::mesh::patch::Patch;
use serde::{Deserialize, Serialize};

/// Which velocity a constrained node is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// Zero (walls, fixed nodes, the symmetry axis).
    Zero,
    /// Value of velocity table `k` of the simulation at the end of the step.
    Table(usize),
}

/// How a constraint finds its direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Along {
    /// The fixed direction `n`.
    Fixed,
    /// The radial direction from the origin at the node's position at the
    /// start of the step (a driven annulus surface).
    Radial,
    /// A frictionless curved wall: the node slides on the circle of this radius
    /// about the origin and ends every step exactly on it. (Sliding along the
    /// tangent instead would let a pressurised node drift outwards and gain
    /// volume, which feeds an instability.)
    Circle(f64),
}

/// A constraint on one component of one node's velocity: `u · n = value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constraint {
    /// Storage index of the node.
    pub node: usize,
    /// Unit direction of the constrained component.
    pub n: [f64; 2],
    /// How the constrained direction is found.
    pub along: Along,
    /// The value.
    pub drive: Drive,

    /// Whether this patch owns the node (counts its boundary work).
    pub owned: bool,
}

/// The boundary conditions of one patch, as its kernels see them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatchBc {
    /// Velocity constraints on the patch's nodes (boundaries, loads, the
    /// axis), sorted by node.
    pub constraints: Vec<Constraint>,
    /// The coarse–fine interface nodes (empty on level 0).
    pub interface: Interface,
    /// The sides of the patch (x−, x+, y−, y+) that lie on an outflow face,
    /// and how their nodes move.
    pub outflow: [Option<Outlet>; 4],
}

/// How the nodes of an outflow face move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outlet {
    /// With the velocity of the next node inwards (zero gradient).
    Extrapolated,
    /// Pushed by this back pressure through the face edges (a subsonic
    /// outlet).
    BackPressure(f64),
}

impl PatchBc {
    /// The sides whose outflow nodes move as `pick` says.
    pub fn outflow_sides(&self, pick: impl Fn(Outlet) -> bool) -> [bool; 4] {
        self.outflow.map(|o| o.is_some_and(&pick))
    }
}

/// The coarse–fine interface of a fine patch (paper §4.3): the nodes whose
/// motion the coarser level prescribes, the velocity it prescribes for each
/// at the end of the current step, and the impulse the fine cells exerted on
/// each since the last synchronisation (the coarser level's momentum
/// correction, `amr::interlevel::reflux`, reads it and resets it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Interface {
    /// Storage indices of the interface nodes.
    pub nodes: Vec<usize>,
    /// Prescribed velocity of each at the end of the current step.
    pub target: Vec<[f64; 2]>,
    /// Impulse Δt F̄ of the fine cells on each since the last synchronisation.
    pub impulse: Vec<[f64; 2]>,
}

/// A piecewise-linear velocity history for a driven boundary or a load.
#[derive(Clone, Debug, PartialEq)]
pub struct VelocityTable {
    /// (t, v) points, t strictly increasing.
    pub points: Vec<(f64, f64)>,
    /// What happens after the last point.
    pub after: After,
}

impl VelocityTable {
    /// The prescribed value at time `t`, or `None` when the table has ended with
    /// `after = "free"`. Before the first point the first value holds.
    pub fn value(&self, t: f64) -> Option<f64> {
        let pts = &self.points;
        let (t_last, v_last) = *pts.last()?;
        if t > t_last {
            return match self.after {
                After::Hold => Some(v_last),
                After::Free => None,
            };
        }
        if t <= pts[0].0 {
            return Some(pts[0].1);
        }
        let k = pts.partition_point(|p| p.0 < t);
        let (t0, v0) = pts[k - 1];
        let (t1, v1) = pts[k];
        Some(v0 + (v1 - v0) * (t - t0) / (t1 - t0))
    }
}

/// What a velocity table does after its last point.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum After {
    /// Keep the last value.
    #[default]
    Hold,
    /// Release the constraint.
    Free,
}

/// The constrained direction of `c` for a node at (x, y).
#[inline]
pub fn direction(c: &Constraint, x: f64, y: f64) -> [f64; 2] {
    if matches!(c.along, Along::Radial | Along::Circle(_)) {
        let l = x.hypot(y);
        if l > 0.0 {
            return [x / l, y / l];
        }
    }
    c.n
}

/// The imposed value of a constraint, `None` when its table has ended freely.
#[inline]
pub fn constraint_value(c: &Constraint, drive: &[Option<f64>]) -> Option<f64> {
    match c.drive {
        Drive::Zero => Some(0.0),
        Drive::Table(k) => drive[k],
    }
}

/// What a level needs to put boundary constraints on its nodes: the kind of
/// each face, the velocity table of driven faces, the axis, and the loads.
#[derive(Clone, Debug, PartialEq)]
pub struct Boundaries {
    /// Annulus mesh (faces x± are r±; y is periodic).
    pub annulus: bool,
    /// Axisymmetric with the x− face on the axis r = 0.
    pub axis: bool,
    /// Per face (x−, x+, y−, y+): kind, driven component, velocity table, and
    /// whether the face is a grip (its other component then follows table
    /// `k + 1`, zero until released).
    pub faces: [Option<(BoundaryKind, Component, usize, bool)>; 4],
    /// Loads: level-0 node and the first of its two velocity tables.
    pub loads: Vec<([i64; 2], usize)>,
}

/// The boundary constraints on the nodes of patch `p` of a level whose
/// index space is the base level's refined by `scale` (1 on level 0), sorted
/// by node.
pub fn build_constraints(
    p: &Patch,
    domain: &Domain<2>,
    b: &Boundaries,
    scale: i64,
) -> Vec<Constraint> {
    let annulus = b.annulus;
    let ext = p.ext;
    let mut out: Vec<Constraint> = Vec::new();
    for j in 0..=ext.ny as isize {
        for i in 0..=ext.nx as isize {
            let g = p.global(i, j);
            let s = ext.node(i, j);
            let owned = p.owns(i, j);
            let pos = [p.node.x_0[s], p.node.y_0[s]];
            let mut push = |n: [f64; 2], along: Along, drive: Drive| {
                out.push(Constraint {
                    node: s,
                    n,
                    along,
                    drive,
                    owned,
                })
            };
            let fixed = Along::Fixed;
            let on_face = [
                g[0] == domain.cells.lo[0],
                g[0] == domain.cells.hi[0] + 1,
                !annulus && g[1] == domain.cells.lo[1],
                !annulus && g[1] == domain.cells.hi[1] + 1,
            ];
            for f in 0..4 {
                if !on_face[f] {
                    continue;
                }
                let normal = if annulus {
                    let l = (pos[0] * pos[0] + pos[1] * pos[1]).sqrt();
                    [pos[0] / l, pos[1] / l]
                } else if f < 2 {
                    [1.0, 0.0]
                } else {
                    [0.0, 1.0]
                };
                match b.faces[f] {
                    None | Some((BoundaryKind::Free | BoundaryKind::Outflow, ..)) => {
                        if f == 0 && b.axis {
                            push([1.0, 0.0], fixed, Drive::Zero);
                        }
                    }
                    Some((BoundaryKind::Wall, ..)) => {
                        let along = if annulus {
                            Along::Circle(pos[0].hypot(pos[1]))
                        } else {
                            fixed
                        };
                        push(normal, along, Drive::Zero)
                    }
                    Some((BoundaryKind::Fixed, ..)) => {
                        push([1.0, 0.0], fixed, Drive::Zero);
                        push([0.0, 1.0], fixed, Drive::Zero);
                    }
                    Some((BoundaryKind::Velocity, comp, k, grip)) => {
                        let (n, along) = match comp {
                            Component::Normal => {
                                (normal, if annulus { Along::Radial } else { fixed })
                            }
                            Component::X => ([1.0, 0.0], fixed),
                            Component::Y | Component::Z => ([0.0, 1.0], fixed),
                        };
                        push(n, along, Drive::Table(k));
                        if grip {
                            push([n[1], n[0]], fixed, Drive::Table(k + 1));
                        }
                    }
                    Some((BoundaryKind::Inflow, _, k, _)) => {
                        // Both components move with the inflow (tables k
                        // and k + 1, constant).
                        push([1.0, 0.0], fixed, Drive::Table(k));
                        push([0.0, 1.0], fixed, Drive::Table(k + 1));
                    }
                }
            }
            for &(node, k) in &b.loads {
                let node = [node[0] * scale, node[1] * scale];
                let same = if annulus {
                    node[0] == g[0] && (node[1] - g[1]).rem_euclid(domain.cells.len(1)) == 0
                } else {
                    node == g
                };
                if same {
                    push([1.0, 0.0], fixed, Drive::Table(k));
                    push([0.0, 1.0], fixed, Drive::Table(k + 1));
                }
            }
        }
    }
    out.sort_by_key(|c| c.node);
    out
}

/// Boundary condition kinds.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryKind {
    /// Traction free.
    Free,
    /// Clamped: zero velocity.
    Fixed,
    /// Zero normal velocity, free slip.
    Wall,
    /// Prescribed velocity from a table.
    Velocity,
    /// Open face of an Eulerian run through which material leaves (or enters
    /// with the state beside the face): transmissive for the remap, the
    /// ghost cells a zero-gradient copy of the boundary cells; the face
    /// nodes take the velocity of the next node inwards, or, with a back
    /// pressure, are pushed by it (so a uniform state flows through
    /// unchanged).
    Outflow,
    /// Open face of an Eulerian run through which a prescribed state enters:
    /// the ghost cells hold it, the face nodes move with its velocity during
    /// the Lagrange step and return with the remap, which fluxes it in.
    Inflow,
}

/// Which component a velocity boundary drives.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Component {
    /// Along the side's coordinate direction (x for x±, r for r±), positive
    /// towards increasing coordinate.
    #[default]
    Normal,
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

/// How ghost node velocities are mirrored across a physical face (they feed the
/// viscosity limiter only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaceFill {
    /// The face is periodic: filled by copies, no mirror.
    Periodic,
    /// Free surface (and an outflow face): velocities mirrored evenly.
    Free,
    /// Wall, driven face or axis: normal velocity odd about the face's, tangential even.
    Reflect,
    /// Clamped: velocity odd about the face's.
    Clamp,
    /// Inflow: the ghost cells hold the inflowing state and the ghost nodes
    /// its velocity; positions mirrored as for a free face.
    Inflow(InflowState),
}

impl FaceFill {
    /// Whether material crosses the face in an Eulerian run (the remap
    /// fluxes the ghost cells beyond it): free, outflow and inflow faces.
    pub fn is_open(self) -> bool {
        matches!(self, FaceFill::Free | FaceFill::Inflow(_))
    }
}

/// The state an inflow face lets in (constant in time), as the ghost cells
/// beyond it hold it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InflowState {
    /// Density.
    pub density: f64,
    /// Specific internal energy.
    pub energy: f64,
    /// Pressure (from the material's equation of state).
    pub pressure: f64,
    /// Longitudinal sound speed.
    pub sound_speed: f64,
    /// Velocity (u, v).
    pub velocity: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_table_interpolates_holds_and_frees() {
        let t = VelocityTable {
            points: vec![(0.0, 0.0), (12.0, 0.03)],
            after: After::Free,
        };
        assert_eq!(t.value(-1.0), Some(0.0));
        assert!((t.value(6.0).expect("in range") - 0.015).abs() < 1e-15);
        assert_eq!(t.value(12.0), Some(0.03));
        assert_eq!(t.value(12.5), None);
        let h = VelocityTable {
            after: After::Hold,
            ..t
        };
        assert_eq!(h.value(100.0), Some(0.03));
    }
}
