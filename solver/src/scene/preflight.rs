//! What can be known of a validated scene before any field is allocated:
//! whether each region and static AMR box selects a cell of the mesh, whether
//! each region's initial state is inside its equation of state, whether the
//! first step can be longer than `time.dt_min` (else the run would stop at
//! t = 0 with a collapsed step), and about how much memory the run needs.
//! `spall check` runs this instead of building the simulation, and every
//! build runs it first, so both refuse the same scenes with the same words.

use super::build::{Mapping, carried, cell_centroid, first_step, mapping, material, time_control};
// (The builds do not call this module: the layers test forbids the cycle;
// `Simulation::from_scene` and `HexSimulation::from_scene` run it first.)
use super::initial::{check_energy, region_materials, region_state};
use super::schema::{Geometry, MeshSpec, Scene, WhereSpec};
use crate::error::SolverError;
use crate::material::Material;
use crate::mesh::fields::Carried;

/// Bytes a 2D run holds per allocated cell (ghost layers included) of a
/// fluid: the patch's node and cell arrays at two time levels, the step's
/// scratch and the diagnostics. Measured by `spall bench`'s memory study as
/// the growth of the peak resident memory from 256 to 10⁶ cells of a gas
/// (cylindrical Noh, one thread, outputs included): 259.
pub const BYTES_2D_FLUID: u64 = 260;
/// [`BYTES_2D_FLUID`] for a solid without a failure model (deviator, εp,
/// hardening and their scratch), measured the same way on
/// `paper/impact_2d` on one level: 342.
pub const BYTES_2D_SOLID: u64 = 345;
/// [`BYTES_2D_SOLID`] with a failure model (damage at two time levels and
/// the scatter), measured on `paper/impact_2d` with Johnson–Cook damage:
/// 368.
pub const BYTES_2D_FAILURE: u64 = 370;
/// What the ALE remap adds per allocated cell (its transport volumes,
/// slopes, the Eulerian return's start mesh and selections, a third ghost
/// layer), measured on the Eulerian Noh: 365 against the Lagrangian 259.
pub const BYTES_2D_ALE: u64 = 105;
/// What `memory.lean` saves per allocated cell in planar geometry (the
/// step's viscous and hourglass corner forces and edge viscosities, which
/// the corrector then recomputes), measured by the same study: 76 on the
/// gas, 79 with the Eulerian remap, 70 on the solid, 68 with damage.
pub const BYTES_2D_LEAN: u64 = 70;
/// Bytes per allocated cell (two ghost layers included) of a 3D fluid
/// block (`verify/sod_3d` at 400 × 20 × 20 and 800 × 20 × 20).
pub const BYTES_3D_FLUID: u64 = 540;
/// Bytes per allocated cell of a 3D solid block (`paper/impact_3d` at
/// 20 × 100 × 50 and 40 × 100 × 50).
pub const BYTES_3D_SOLID: u64 = 800;

/// Whether `memory.lean` changes what a run of `scene` holds: in planar 2D
/// (axisymmetric patches keep their corner forces; 3D has its own kernels).
pub fn lean_applies(scene: &Scene) -> bool {
    scene.scene.geometry == Geometry::Planar
}

/// The largest and smallest mesh lengths (cm) a run computes with: the
/// geometry multiplies up to four lengths, and node positions must differ
/// in double precision by many units in the last place.
pub const LENGTH_RANGE: [f64; 2] = [1e-30, 1e30];

/// What the preflight found.
#[derive(Clone, Debug, PartialEq)]
pub struct Preflight {
    /// Cells of the base level.
    pub cells: u64,
    /// Cells of the static AMR levels (an estimate from the boxes' extent).
    pub static_cells: u64,
    /// Memory the base and static levels need (bytes, estimated): finer
    /// dynamic levels add to it as they appear.
    pub bytes: u64,
    /// Bytes per further cell (what each cell a dynamic level adds costs).
    pub bytes_per_cell: u64,
    /// The longest the first step can be (µs).
    pub first_step: f64,
}

fn err(key: impl Into<String>, reason: impl Into<String>) -> SolverError {
    SolverError::scene(key, reason)
}

/// The base mesh of a scene, as the preflight sees it.
enum Mesh {
    Two {
        map: Mapping,
        n: [i64; 2],
    },
    Three {
        lo: [f64; 3],
        h: [f64; 3],
        n: [i64; 3],
    },
}

impl Mesh {
    fn of(scene: &Scene) -> Mesh {
        match (&scene.mesh, scene.scene.geometry) {
            (MeshSpec::Box { lo, hi, cells, .. }, Geometry::ThreeD) => {
                let n = [cells[0], cells[1], cells[2]];
                Mesh::Three {
                    lo: std::array::from_fn(|d| lo[d].get()),
                    h: std::array::from_fn(|d| (hi[d].get() - lo[d].get()) / n[d] as f64),
                    n,
                }
            }
            (m, _) => {
                let (map, n, ..) = mapping(m);
                Mesh::Two { map, n }
            }
        }
    }

    /// Whether any base cell's centroid satisfies `inside`.
    fn any_centre(&self, inside: impl Fn(&[f64]) -> bool) -> bool {
        match self {
            Mesh::Two { map, n } => {
                (0..n[1]).any(|j| (0..n[0]).any(|i| inside(&cell_centroid(map, [i, j]))))
            }
            Mesh::Three { lo, h, n } => (0..n[2]).any(|k| {
                (0..n[1]).any(|j| {
                    (0..n[0]).any(|i| {
                        let c = [i, j, k];
                        let x: [f64; 3] =
                            std::array::from_fn(|d| lo[d] + (c[d] as f64 + 0.5) * h[d]);
                        inside(&x)
                    })
                })
            }),
        }
    }

    /// Whether a point lies on the mesh (inside or on its boundary).
    fn holds_point(&self, p: &[f64]) -> bool {
        match self {
            Mesh::Two {
                map: Mapping::Box { lo, h },
                n,
            } => (0..2).all(|d| p[d] >= lo[d] && p[d] <= lo[d] + n[d] as f64 * h[d]),
            Mesh::Two {
                map: Mapping::Annulus { r0, dr, .. },
                n,
            } => {
                let r = p[0].hypot(p[1]);
                r >= *r0 && r <= r0 + n[0] as f64 * dr
            }
            Mesh::Three { lo, h, n } => {
                (0..3).all(|d| p[d] >= lo[d] && p[d] <= lo[d] + n[d] as f64 * h[d])
            }
        }
    }

    /// The longest side of a base cell (cm).
    fn longest_side(&self) -> f64 {
        match self {
            Mesh::Two {
                map: Mapping::Box { h, .. },
                ..
            } => h[0].max(h[1]),
            Mesh::Two {
                map: Mapping::Annulus { r0, dr, dtheta, .. },
                n,
            } => dr.max((r0 + n[0] as f64 * dr) * dtheta),
            Mesh::Three { h, .. } => h[0].max(h[1]).max(h[2]),
        }
    }

    fn cells(&self) -> u64 {
        match self {
            Mesh::Two { n, .. } => (n[0] * n[1]) as u64,
            Mesh::Three { n, .. } => (n[0] * n[1] * n[2]) as u64,
        }
    }
}

/// Cells (ghost layers included) of `n` cells per direction chopped into
/// patches of at most `max_patch` with `ng` ghost layers.
fn allocated(n: &[i64], max_patch: i64, ng: i64) -> u64 {
    n.iter()
        .map(|&k| (k + 2 * ng * ((k + max_patch - 1) / max_patch)) as u64)
        .product()
}

/// The checks and estimates of the module doc, for a scene that passed
/// [`super::validate::validate`].
pub fn preflight(scene: &Scene) -> Result<Preflight, SolverError> {
    lengths(scene)?;
    let mesh = Mesh::of(scene);
    let three = scene.scene.geometry == Geometry::ThreeD;
    let materials: Vec<Material> = scene.material.iter().map(material).collect();

    // Each region selects a cell, and its initial state is one its equation
    // of state can take.
    let mut fastest: f64 = 0.0;
    let material_of = region_materials(scene);
    for (k, r) in scene.region.iter().enumerate() {
        let covers = match &r.region {
            None => true,
            Some(WhereSpec::Box { lo, hi }) => {
                let (lo, hi): (Vec<f64>, Vec<f64>) = (
                    lo.iter().map(|q| q.get()).collect(),
                    hi.iter().map(|q| q.get()).collect(),
                );
                mesh.any_centre(|c| (0..c.len()).all(|d| c[d] >= lo[d] && c[d] <= hi[d]))
            }
            Some(WhereSpec::Circle { center, radius } | WhereSpec::Sphere { center, radius }) => {
                let o: Vec<f64> = center.iter().map(|q| q.get()).collect();
                let r2 = radius.get() * radius.get();
                mesh.any_centre(|c| (0..c.len()).map(|d| (c[d] - o[d]).powi(2)).sum::<f64>() <= r2)
            }
            Some(WhereSpec::Point(p)) => {
                let p: Vec<f64> = p.iter().map(|q| q.get()).collect();
                mesh.holds_point(&p)
            }
        };
        if !covers {
            let what = if matches!(r.region, Some(WhereSpec::Point(_))) {
                "the point lies outside the mesh"
            } else {
                "it selects no cell of the mesh (no cell centroid lies inside it)"
            };
            return Err(err(format!("region[{k}].where"), what.to_string()));
        }
        let m = &materials[material_of[k]];
        let (rho, mut e) = region_state(k, r, m.rho0, &m.eos)?;
        if r.energy_deposit.is_some() {
            e = e.max(0.0);
        }
        check_energy(k, &m.eos, e)?;
        let st = m.eos.state(rho, e);
        if !st.pressure.is_finite() || !st.sound_speed2.is_finite() {
            return Err(err(
                format!("region[{k}]"),
                format!(
                    "the initial state (density {rho}, energy {e}) is outside material \"{}\"'s equation of state",
                    m.name
                ),
            ));
        }
        fastest = fastest.max(m.longitudinal_c2(rho, e).max(0.0).sqrt());
    }

    // Static boxes refine cells whose centroid they hold.
    let a = &scene.amr;
    for (k, st) in a.static_boxes.iter().enumerate() {
        let (lo, hi): (Vec<f64>, Vec<f64>) = (
            st.region.lo.iter().map(|q| q.get()).collect(),
            st.region.hi.iter().map(|q| q.get()).collect(),
        );
        if !mesh.any_centre(|c| (0..c.len()).all(|d| c[d] >= lo[d] && c[d] <= hi[d])) {
            return Err(err(
                format!("amr.static[{k}].box"),
                "it holds no cell centroid of the mesh, so it refines nothing",
            ));
        }
    }

    // The first step against dt_min.
    let control = time_control(scene);
    let side = mesh.longest_side();
    let stable = if fastest > 0.0 {
        control.cfl * side / fastest
    } else {
        f64::INFINITY
    };
    let dt0 = first_step(&scene.time, &control, stable);
    if dt0 < control.dt_min {
        let (key, whose) = if scene.time.dt_min.is_some() {
            ("time.dt_min", "time.dt_min".to_string())
        } else {
            ("time.t_end", "its default, 1e-12 × time.t_end".to_string())
        };
        return Err(err(
            key,
            format!(
                "the first step can be at most {dt0:.3e} us (a tenth of CFL {} × the longest cell side {side:.3e} cm / the fastest sound speed {fastest:.3e} cm/us), below dt_min = {:.3e} us ({whose}): the run would stop at t = 0; use a coarser mesh, a smaller t_end or set time.dt_min",
                control.cfl, control.dt_min
            ),
        ));
    }

    // Memory: the base level and the static levels.
    let per_cell = match (three, carried(&materials)) {
        (true, Carried::Fluid) => BYTES_3D_FLUID,
        (true, _) => BYTES_3D_SOLID,
        (false, Carried::Fluid) => BYTES_2D_FLUID,
        (false, Carried::Strength) => BYTES_2D_SOLID,
        (false, Carried::Failure) => BYTES_2D_FAILURE,
    } + if scene.ale.enabled { BYTES_2D_ALE } else { 0 }
        - if scene.memory.lean && lean_applies(scene) {
            BYTES_2D_LEAN
        } else {
            0
        };
    let (n, max_patch) = match &scene.mesh {
        MeshSpec::Box {
            cells, max_patch, ..
        }
        | MeshSpec::Annulus {
            cells, max_patch, ..
        } => (
            cells.clone(),
            max_patch.unwrap_or(super::build::DEFAULT_MAX_PATCH),
        ),
    };
    let ng = if scene.ale.enabled { 3 } else { 2 };
    // A 3D run is one block with two ghost layers on every face.
    let base = if three {
        allocated(&n, i64::MAX / 4, 2)
    } else {
        allocated(&n, max_patch, ng)
    };
    let static_cells = static_cells(scene, &n);
    Ok(Preflight {
        cells: mesh.cells(),
        static_cells,
        bytes: (base + static_cells).saturating_mul(per_cell),
        bytes_per_cell: per_cell,
        first_step: dt0,
    })
}

/// Cells of the static levels: each box's share of the mesh's extent, in
/// cells of its level (overlaps between boxes counted twice).
fn static_cells(scene: &Scene, n: &[i64]) -> u64 {
    let MeshSpec::Box { lo, hi, .. } = &scene.mesh else {
        return 0;
    };
    let r = f64::from(scene.amr.ratio);
    scene
        .amr
        .static_boxes
        .iter()
        .map(|st| {
            let scale = r.powi(st.level as i32);
            (0..n.len())
                .map(|d| {
                    let (a, b) = (lo[d].get(), hi[d].get());
                    let (p, q) = (st.region.lo[d].get().max(a), st.region.hi[d].get().min(b));
                    let frac = ((q - p) / (b - a)).clamp(0.0, 1.0);
                    (frac * n[d] as f64 * scale).ceil()
                })
                .product::<f64>() as u64
        })
        .sum()
}

/// Mesh lengths inside [`LENGTH_RANGE`], and cells long enough against the
/// coordinates that neighbouring nodes stay distinct numbers.
fn lengths(scene: &Scene) -> Result<(), SolverError> {
    let [small, large] = LENGTH_RANGE;
    let (ends, sides): (Vec<f64>, Vec<f64>) = match &scene.mesh {
        MeshSpec::Box { lo, hi, cells, .. } => (
            lo.iter().chain(hi).map(|q| q.get().abs()).collect(),
            (0..cells.len())
                .map(|d| (hi[d].get() - lo[d].get()) / cells[d] as f64)
                .collect(),
        ),
        MeshSpec::Annulus {
            r_inner,
            r_outer,
            cells,
            ..
        } => (
            vec![r_outer.get()],
            vec![
                (r_outer.get() - r_inner.get()) / cells[0] as f64,
                r_inner.get() * 2.0 * std::f64::consts::PI / cells[1] as f64,
            ],
        ),
    };
    let far = ends.iter().fold(0.0f64, |a, &b| a.max(b));
    if far > large {
        return Err(err(
            "mesh",
            format!(
                "a mesh coordinate of {far:e} cm is beyond {large:e} cm: the geometry's products of lengths would overflow"
            ),
        ));
    }
    for (d, &h) in sides.iter().enumerate() {
        if !(h >= small) {
            return Err(err(
                "mesh.cells",
                format!(
                    "the cells are {h:e} cm long in direction {d}, below {small:e} cm: the geometry's products of lengths would underflow"
                ),
            ));
        }
        if h < 1e-12 * far {
            return Err(err(
                "mesh.cells",
                format!(
                    "the cells are {h:e} cm long in direction {d} at coordinates up to {far:e} cm: neighbouring nodes would be the same number to within a few units in the last place (cells must be longer than 1e-12 of the coordinates)"
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOD: &str = include_str!("../../../inputs/verify/sod.toml");
    const IMPACT: &str = include_str!("../../../inputs/paper/impact_2d.toml");

    fn pre(text: &str, sets: &[&str]) -> Result<Preflight, SolverError> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scene = super::super::load(text, &sets)?;
        preflight(&scene)
    }

    fn key(r: Result<Preflight, SolverError>) -> String {
        match r {
            Err(SolverError::Scene(i)) => i.key,
            other => panic!("expected a scene error, got {other:?}"),
        }
    }

    #[test]
    fn bundled_scenes_pass_and_estimate_their_memory() {
        let p = pre(SOD, &[]).expect("sod");
        assert_eq!(p.cells, 200);
        // 200 cells in two patches of 100 with 2 ghosts each side: 208 × 5.
        assert_eq!(p.bytes, 208 * 5 * BYTES_2D_FLUID);
        // A 3D block: two ghost layers on each face, 10 × 64 × 10.
        let b = pre(include_str!("../../../inputs/paper/impact_3d.toml"), &[]).expect("3d");
        assert_eq!(
            (b.cells, b.bytes),
            (6 * 60 * 6, 10 * 64 * 10 * BYTES_3D_SOLID)
        );
        let q = pre(IMPACT, &[]).expect("impact");
        assert_eq!(q.bytes_per_cell, BYTES_2D_SOLID);
        assert!(q.static_cells == 0);
        // The estimate follows the physics in use: damage arrays with a
        // failure model, the remap's with ALE, less in a lean planar run
        // (none in axisymmetric geometry, where corner forces are kept).
        let jc =
            "material.0.failure={kind='johnson_cook', d1=0.13, d2=0.13, d3=-1.5, d4=0.011, d5=0.0}";
        let per = |sets: &[&str]| pre(IMPACT, sets).expect("impact").bytes_per_cell;
        assert_eq!(per(&[jc]), BYTES_2D_FAILURE);
        assert_eq!(per(&["ale.enabled=true"]), BYTES_2D_SOLID + BYTES_2D_ALE);
        assert_eq!(per(&["memory.lean=true"]), BYTES_2D_SOLID - BYTES_2D_LEAN);
        let rz = per(&["memory.lean=true", "scene.geometry='axisymmetric'"]);
        assert_eq!(rz, BYTES_2D_SOLID);
        assert_eq!(
            pre(SOD, &["memory.lean=true"]).expect("sod").bytes_per_cell,
            BYTES_2D_FLUID - BYTES_2D_LEAN
        );
    }

    #[test]
    fn regions_and_static_boxes_that_select_nothing_are_refused() {
        let r = pre(
            SOD,
            &[
                "region.1.where.box.lo=[5.0, 0.0]",
                "region.1.where.box.hi=[6.0, 0.01]",
            ],
        );
        assert_eq!(key(r), "region[1].where");
        // A box between two rows of centroids selects nothing either.
        let r = pre(
            SOD,
            &[
                "region.1.where.box.lo=[0.5, 0.0]",
                "region.1.where.box.hi=[0.501, 0.004]",
            ],
        );
        assert_eq!(key(r), "region[1].where");
        // One centroid (0.5025, 0.005) is enough.
        pre(
            SOD,
            &[
                "region.1.where.box.lo=[0.5, 0.0]",
                "region.1.where.box.hi=[0.503, 0.006]",
            ],
        )
        .expect("one cell");
    }

    #[test]
    fn a_first_step_below_dt_min_is_refused_at_validation() {
        // dt_min defaults to 1e-12 t_end: 1e300 us makes it 1e288.
        assert_eq!(key(pre(SOD, &["time.t_end=1e300"])), "time.t_end");
        assert_eq!(key(pre(SOD, &["time.dt_min=0.01"])), "time.dt_min");
        // The largest t_end that passes: the first step is 0.1 × 0.5 × 0.01 / 1.1832.
        let dt0 = 0.1 * 0.5 * 0.01 / (1.4f64 * 1.0 / 0.4 * 0.4 / 1.0).sqrt();
        let ok = format!("time.t_end={:e}", 0.99 * dt0 / 1e-12);
        pre(SOD, &[&ok]).expect("passes");
        let no = format!("time.t_end={:e}", 1.01 * dt0 / 1e-12);
        assert_eq!(key(pre(SOD, &[&no])), "time.t_end");
    }

    #[test]
    fn mesh_lengths_outside_double_precision_are_refused() {
        assert_eq!(key(pre(SOD, &["mesh.hi=[1e-300, 0.01]"])), "mesh.cells");
        // (1e300 is refused by validation already, naming the number.)
        assert_eq!(key(pre(SOD, &["mesh.hi=[1e300, 0.01]"])), "mesh.hi[0]");
        assert_eq!(
            key(pre(
                SOD,
                &["mesh.lo=[1e10, 0.0]", "mesh.hi=[1.0000000001e10, 0.01]"]
            )),
            "mesh.cells"
        );
    }
}
