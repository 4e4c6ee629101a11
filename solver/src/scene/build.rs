//! Scene → Simulation: materials, the base-level mesh split into patches,
//! the initial state from the regions, boundary constraints, probes, and the
//! first time step.

use super::initial::{InitialState, apply_initial_constraints};
use super::schema::AleMode;
use super::schema::*;
use crate::amr::cluster::ClusterParams;
use crate::amr::cluster::TagMap;
use crate::amr::interlevel::refresh;
use crate::amr::interlevel::{coarsen_level, fill_ghosts_from_coarse};
use crate::amr::level::{Hierarchy, Level, LevelShape};
use crate::amr::regrid::{AmrParams, RegridContext, RegridHooks, StaticBox, regrid_with};
use crate::amr::remap::{AleParams, Mode};
use crate::amr::tag::{Detector, Indicator, TagField};
use crate::bc::{Boundaries, FaceFill, VelocityTable, build_constraints};
use crate::boxes::{Domain, IBox};
use crate::comm::{Comm, Wire, broadcast, min_loc, ordered_sum};
use crate::error::SolverError;
use crate::kernels::quad::lagrange::accelerate::nodal_mass;
use crate::kernels::quad::lagrange::timestep::{DtLimit, cell_dt};
use crate::kernels::quad::lagrange::viscosity::ViscosityCoefficients;
use crate::kernels::quad::lagrange::volume::{
    corner_vectors, quad_area, quad_centroid, quad_length, quad_volume,
};
use crate::material::{
    Elastic, EosModel, IdealGas, JcFailure, JohnsonCook, Linear, Material, MieGruneisen,
    PerfectPlastic, PowerLaw, StrengthModel, Thermal,
};
use crate::mesh::fields::Carried;
use crate::mesh::patch::Patch;
use crate::simulation::AleRun;
use crate::simulation::{Probe, ProbeTarget, RetryPolicy, Simulation, TimeControl, Timers};
use std::f64::consts::PI;
use std::sync::Arc;

/// Ghost layers of every patch.
pub const GHOSTS: usize = 2;
/// Default largest patch side of the base level.
pub const DEFAULT_MAX_PATCH: i64 = 128;

/// The initial mesh: node positions as a function of the level-0 node index.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mapping {
    /// Uniform box.
    Box {
        /// Lower corner.
        lo: [f64; 2],
        /// Cell size.
        h: [f64; 2],
    },
    /// Annulus, i radial, j angular (periodic).
    Annulus {
        /// Inner radius.
        r0: f64,
        /// Radial cell size.
        dr: f64,
        /// Angular cell size (rad).
        dtheta: f64,
        /// Cells around the ring (the angular period).
        n_theta: i64,
    },
}

impl Mapping {
    /// Position of level-0 node (i, j); defined for ghost indices too.
    pub fn node(&self, i: i64, j: i64) -> [f64; 2] {
        match *self {
            Mapping::Box { lo, h } => [lo[0] + i as f64 * h[0], lo[1] + j as f64 * h[1]],
            Mapping::Annulus {
                r0,
                dr,
                dtheta,
                n_theta,
            } => {
                // Periodic images of a node must be bit-identical copies: the
                // angle of j and of j ± n_theta is the same number.
                let r = r0 + i as f64 * dr;
                let (s, c) = (j.rem_euclid(n_theta) as f64 * dtheta).sin_cos();
                [r * c, r * s]
            }
        }
    }
}

/// The level-0 mapping of a 2D mesh, its cells per direction, the largest
/// patch side and whether it is an annulus.
pub(super) fn mapping(mesh: &MeshSpec) -> (Mapping, [i64; 2], i64, bool) {
    match mesh {
        MeshSpec::Box {
            lo,
            hi,
            cells,
            max_patch,
        } => {
            let (lo, hi) = (v2(lo), v2(hi));
            let h = [
                (hi[0] - lo[0]) / cells[0] as f64,
                (hi[1] - lo[1]) / cells[1] as f64,
            ];
            (
                Mapping::Box { lo, h },
                [cells[0], cells[1]],
                max_patch.unwrap_or(DEFAULT_MAX_PATCH),
                false,
            )
        }
        MeshSpec::Annulus {
            r_inner,
            r_outer,
            cells,
            max_patch,
            ..
        } => {
            let dr = (r_outer.get() - r_inner.get()) / cells[0] as f64;
            let dtheta = 2.0 * PI / cells[1] as f64;
            (
                Mapping::Annulus {
                    r0: r_inner.get(),
                    dr,
                    dtheta,
                    n_theta: cells[1],
                },
                [cells[0], cells[1]],
                max_patch.unwrap_or(DEFAULT_MAX_PATCH),
                true,
            )
        }
    }
}

/// The step controls of a scene's `[time]`: its CFL number no larger than
/// the largest measured stable with the scene's hourglass filter
/// ([`super::validate::stable_cfl`]; a note says when it is lowered).
pub(super) fn time_control(s: &Scene) -> TimeControl {
    let t = &s.time;
    let t_end = t.t_end.get();
    TimeControl {
        t_end,
        cfl: t.cfl.min(super::validate::stable_cfl(
            s.scene.geometry,
            s.hourglass.kappa,
        )),
        dt_min: t.dt_min.map_or(1e-12 * t_end, |d| d.get()),
        dt_max: t.dt_max.map_or(f64::INFINITY, |d| d.get()),
        growth: t.dt_growth,
        max_cycles: t.max_cycles,
    }
}

/// The first step of a run whose initial state is stable up to `stable`:
/// `dt_initial` (at most the stable step) or a tenth of the stable step,
/// within `dt_max` and the end time.
pub(super) fn first_step(t: &TimeSpec, control: &TimeControl, stable: f64) -> f64 {
    let t_end = control.t_end;
    let mut dt0 = match t.dt_initial {
        Some(d) => d.get().min(stable),
        None => 0.1 * stable,
    };
    dt0 = dt0.min(control.dt_max).min(t_end);
    if !dt0.is_finite() {
        dt0 = 1e-4 * t_end;
    }
    dt0
}

/// The solver's material of a scene's `[[material]]`.
/// The optional cell fields a scene's materials need (a scene pays only
/// for the physics it models): the deviator and εp where one has strength,
/// damage and the failure scatter where one with strength can fail.
pub(super) fn carried(materials: &[Material]) -> Carried {
    let solids = || materials.iter().filter(|m| m.strength.has_stress());
    if solids().any(|m| m.failure.is_some()) {
        Carried::Failure
    } else if solids().next().is_some() {
        Carried::Strength
    } else {
        Carried::Fluid
    }
}

pub(super) fn material(m: &MaterialSpec) -> Material {
    let rho0 = m.rho0.get();
    let eos = match &m.eos {
        EosSpec::Linear { k } => EosModel::Linear(Linear { k: k.get(), rho0 }),
        EosSpec::MieGruneisen { c0, s, gamma0 } => EosModel::MieGruneisen(MieGruneisen {
            rho0,
            c0: c0.get(),
            s: s.get(),
            gamma0: gamma0.get(),
        }),
        EosSpec::IdealGas { gamma } => EosModel::IdealGas(IdealGas { gamma: gamma.get() }),
    };
    let strength = match &m.strength {
        None => StrengthModel::Fluid,
        Some(StrengthSpec::Elastic { g }) => StrengthModel::Elastic(Elastic { g: g.get() }),
        Some(StrengthSpec::PerfectPlastic { g, y0 }) => {
            StrengthModel::PerfectPlastic(PerfectPlastic {
                g: g.get(),
                y0: y0.get(),
            })
        }
        Some(StrengthSpec::PowerLaw { g, a, b, c }) => StrengthModel::PowerLaw(PowerLaw {
            g: g.get(),
            a: a.get(),
            b: b.get(),
            c: c.get(),
        }),
        Some(StrengthSpec::JohnsonCook {
            g,
            a,
            b,
            n,
            c,
            m: mm,
            eps_dot0,
        }) => StrengthModel::JohnsonCook(JohnsonCook {
            g: g.get(),
            a: a.get(),
            b: b.get(),
            n: n.get(),
            c: c.get(),
            m: mm.get(),
            eps_dot0: eps_dot0.get(),
        }),
    };
    let thermal = match (m.cv, m.t_room, m.t_melt) {
        (Some(cv), Some(tr), Some(tm)) => Some(Thermal {
            cv: cv.get(),
            t_room: tr.get(),
            t_melt: tm.get(),
        }),
        _ => None,
    };
    let failure = m.failure.as_ref().map(|f| match f {
        FailureSpec::JohnsonCook {
            d1,
            d2,
            d3,
            d4,
            d5,
            eps_dot0,
            failed,
            scatter,
        } => JcFailure {
            d: [d1.get(), d2.get(), d3.get(), d4.get(), d5.get()],
            eps_dot0: eps_dot0.get(),
            mode: match failed {
                FailedMode::NoTension => crate::material::FailedMode::NoTension,
                FailedMode::Void => crate::material::FailedMode::Void,
            },
            scatter: scatter.as_ref().map(|s| crate::material::Scatter {
                law: match s.kind {
                    ScatterKind::Uniform => crate::material::ScatterLaw::Uniform {
                        width: s.width.unwrap_or(0.0),
                    },
                    ScatterKind::Weibull => crate::material::ScatterLaw::Weibull {
                        modulus: s.modulus.unwrap_or(1.0),
                    },
                },
                seed: s.seed,
            }),
        },
    });
    Material {
        name: m.name.clone(),
        rho0,
        eos,
        strength,
        thermal,
        failure,
    }
}

fn v2(v: &[super::quantity::Q<super::quantity::Length>]) -> [f64; 2] {
    [v[0].get(), v[1].get()]
}

/// The centroid of level-0 cell `g` of the mesh `map`.
pub(super) fn cell_centroid(map: &Mapping, g: [i64; 2]) -> [f64; 2] {
    let p = [
        map.node(g[0], g[1]),
        map.node(g[0] + 1, g[1]),
        map.node(g[0] + 1, g[1] + 1),
        map.node(g[0], g[1] + 1),
    ];
    quad_centroid(&p.map(|q| q[0]), &p.map(|q| q[1]))
}

/// Build the simulation of a validated scene.
///
/// With dynamic AMR indicators and `amr.look_ahead` (the default), the
/// initial hierarchy looks ahead: an impact starts from uniform fields the
/// indicators cannot see, so a trial run takes the base steps of one regrid
/// per finer level, the boxes its hierarchy reaches are recorded, and the
/// run is built again from t = 0 with its finer levels covering them, each
/// initialised from the scene at its own resolution.
pub fn build(scene: &Scene) -> Result<Simulation, SolverError> {
    build_on(scene, Simulation::serial_comm())
}

/// [`build`] spread over the ranks of `comm` (every rank calls it): each
/// level's patches are spread by cell count as they are made, and each rank
/// sets up the patches it owns, so no rank ever holds another's fields.
pub fn build_on(scene: &Scene, comm: Arc<dyn Comm>) -> Result<Simulation, SolverError> {
    if scene.scene.geometry == Geometry::ThreeD {
        return Err(SolverError::scene(
            "scene.geometry",
            "a 3D scene runs as a HexSimulation (HexSimulation::from_scene), not on the 2D hierarchy",
        ));
    }
    let a = &scene.amr;
    let dynamic = a.max_levels > 1 && !a.indicator.is_empty();
    if !(dynamic && a.look_ahead.unwrap_or(true)) {
        return build_ahead(scene, &[], &comm);
    }
    let mut trial = build_ahead(scene, &[], &comm)?;
    let cycles = u64::from(a.max_levels - 1) * trial.amr.regrid_interval;
    let mut seen: Vec<Vec<IBox<2>>> = Vec::new();
    while trial.cycle() < cycles && !trial.finished() {
        if trial.step().is_err() {
            // A trial that fails early still says where refinement starts;
            // the run itself will report the failure.
            break;
        }
        for (l, boxes) in trial.patch_boxes().into_iter().enumerate() {
            if seen.len() <= l {
                seen.push(Vec::new());
            }
            for b in boxes {
                if !seen[l].contains(&b) {
                    seen[l].push(b);
                }
            }
        }
    }
    build_ahead(scene, &seen, &comm)
}

/// The same outcome on every rank of `comm`: the failure first in patch
/// order (the key each failure carries) over all ranks is every rank's
/// error, as one process would report it, so that no rank goes on to a
/// collective step alone. The rank that failed returns its own error, the
/// others [`SolverError::OnRank`] with its text.
fn agree<T>(comm: &dyn Comm, r: Result<T, (u64, SolverError)>) -> Result<T, SolverError> {
    if comm.size() == 1 {
        return r.map_err(|(_, e)| e);
    }
    let mut mine = Vec::new();
    if let Err((key, e)) = &r {
        (*key, e.is_numerical()).encode(&mut mine);
        mine.extend_from_slice(e.to_string().as_bytes());
    }
    let first = comm
        .all_gather(&mine)
        .into_iter()
        .enumerate()
        .filter(|(_, b)| !b.is_empty())
        .map(|(rank, b)| {
            let mut rest = b.as_slice();
            let (key, numerical) = <(u64, bool)>::decode(&mut rest);
            (
                key,
                rank,
                numerical,
                String::from_utf8_lossy(rest).into_owned(),
            )
        })
        .min_by_key(|(key, rank, ..)| (*key, *rank));
    match (r, first) {
        (Ok(v), None) => Ok(v),
        (Err((_, e)), Some((_, rank, ..))) if rank == comm.rank() => Err(e),
        (_, Some((_, rank, numerical, message))) => Err(SolverError::OnRank {
            rank,
            message,
            numerical,
        }),
        (Err((_, e)), None) => Err(e),
    }
}

/// The patches of `level` this rank owns (holds the fields of).
fn owned_patches(level: &mut Level) -> impl Iterator<Item = (usize, &mut Patch)> {
    level
        .patches
        .iter_mut()
        .enumerate()
        .filter(|(_, p)| p.holds_fields())
}

/// Build with the initial hierarchy also covering `ahead[l]` on level `l`
/// (boxes in that level's index space), over the ranks of `comm`.
fn build_ahead(
    scene: &Scene,
    ahead: &[Vec<IBox<2>>],
    comm: &Arc<dyn Comm>,
) -> Result<Simulation, SolverError> {
    let geometry = scene.scene.geometry;
    let rz = geometry == Geometry::Axisymmetric;
    let measure = if rz { 2.0 * PI } else { 1.0 };
    let materials: Vec<Material> = scene.material.iter().map(material).collect();
    let carried = carried(&materials);

    // Mesh, domain, faces.
    let (map, n, max_patch, annulus) = mapping(&scene.mesh);
    let domain = Domain {
        cells: IBox::new([0, 0], [n[0] - 1, n[1] - 1]),
        periodic: [false, annulus],
    };
    let side_of_face: [Side; 4] = if annulus {
        [Side::RLo, Side::RHi, Side::YLo, Side::YHi]
    } else {
        [Side::XLo, Side::XHi, Side::YLo, Side::YHi]
    };
    let spec_of = |s: Side| scene.boundary.iter().find(|b| b.side == s);
    let axis = rz && matches!(map, Mapping::Box { lo, .. } if lo[0] == 0.0);
    let mut faces = [FaceFill::Free; 4];
    for f in 0..4 {
        if annulus && f >= 2 {
            faces[f] = FaceFill::Periodic;
            continue;
        }
        faces[f] = match spec_of(side_of_face[f]) {
            None => FaceFill::Free,
            Some(b) => match b.kind {
                BoundaryKind::Free | BoundaryKind::Outflow => FaceFill::Free,
                BoundaryKind::Wall | BoundaryKind::Velocity => FaceFill::Reflect,
                BoundaryKind::Fixed => FaceFill::Clamp,
                BoundaryKind::Inflow => FaceFill::Inflow(inflow_state(scene, b, &materials)?),
            },
        };
    }
    if axis {
        faces[0] = FaceFill::Reflect;
    }
    let boxes = domain.cells.chop([max_patch, max_patch]);
    // The remap reads three ghost layers: ALE, and the intermediate remap of
    // coarsening (paper §4.2) on a hierarchy.
    let remaps_levels = scene.amr.max_levels > 1
        && scene.amr.coarsen.unwrap_or_default() != super::schema::Coarsening::Defect;
    let ghosts = if scene.ale.enabled || remaps_levels {
        crate::kernels::quad::remap::ale::ALE_GHOSTS
    } else {
        GHOSTS
    };
    let shape = LevelShape {
        index: 0,
        domain,
        faces,
        ng: ghosts,
        carried,
        axisymmetric: rz,
    };
    let mut level = Level::spread(shape, &boxes, comm.clone());

    // Point regions pick the cell whose centroid is nearest.
    let mut points = vec![None; scene.region.len()];
    for (k, r) in scene.region.iter().enumerate() {
        if let Some(WhereSpec::Point(p)) = &r.region {
            let p = v2(p);
            let mut best = (f64::INFINITY, [0, 0]);
            for g in domain.cells.iter() {
                let c = cell_centroid(&map, g);
                let d = (c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2);
                if d < best.0 {
                    best = (d, g);
                }
            }
            points[k] = Some(best.1);
        }
    }
    let mut init = InitialState {
        specs: &scene.region,
        material_of: super::initial::region_materials(scene),
        materials: &materials,
        points,
        deposit: vec![None; scene.region.len()],
        rz,
    };

    // Geometry and the initial cell state, on the patches this rank owns.
    let filled = owned_patches(&mut level).try_for_each(|(k, p)| {
        let ext = p.ext;
        let g = ext.ng as isize;
        for j in -g..=ext.ny as isize + g {
            for i in -g..=ext.nx as isize + g {
                let gi = p.global(i, j);
                let [x, y] = map.node(gi[0], gi[1]);
                let s = ext.node(i, j);
                p.node.x_0[s] = x;
                p.node.y_0[s] = y;
            }
        }
        init.fill_cells(p, 1).map_err(|e| (k as u64, e))
    });
    agree(&**comm, filled)?;
    // Energy deposits: shared by mass over the region's level-0 cells; finer
    // levels of the initial hierarchy take the same specific energy.
    for (k, r) in scene.region.iter().enumerate() {
        let Some(total) = r.energy_deposit else {
            continue;
        };
        // Added in patch order over the ranks.
        let parts: Vec<(u64, [f64; 1])> = (0..level.patches.len())
            .filter(|&q| level.owns(q))
            .map(|q| (q as u64, [init.region_mass(&level.patches[q], k, 1)]))
            .collect();
        let [mass] = ordered_sum(&**comm, &parts);
        if mass <= 0.0 {
            return Err(SolverError::scene(
                format!("region[{k}].where"),
                "the region selects no cells",
            ));
        }
        init.deposit[k] = Some(total.get() / (measure * mass));
    }
    if init.deposit.iter().any(Option::is_some) {
        let filled = owned_patches(&mut level)
            .try_for_each(|(k, p)| init.fill_cells(p, 1).map_err(|e| (k as u64, e)));
        agree(&**comm, filled)?;
    }
    level.fill_ghosts();
    let filled = owned_patches(&mut level).try_for_each(|(k, p)| {
        init.fill_velocities(p, 1, |_| false);
        init.fill_state(p).map_err(|e| (k as u64, e))
    });
    agree(&**comm, filled)?;

    // Velocity tables and constraints.
    let mut tables: Vec<VelocityTable> = Vec::new();
    let mut side_table = std::collections::HashMap::new();
    for b in &scene.boundary {
        if b.kind == BoundaryKind::Inflow {
            // Both components of the face nodes' velocity, constant.
            let v = b
                .velocity
                .as_ref()
                .map_or([0.0; 2], |v| [v[0].get(), v[1].get()]);
            side_table.insert(b.side, tables.len());
            for c in v {
                tables.push(VelocityTable {
                    points: vec![(0.0, c)],
                    after: After::Hold,
                });
            }
        }
        if b.kind == BoundaryKind::Velocity {
            let points = b.table.as_ref().map_or(vec![], |t| {
                t.iter().map(|(t, v)| (t.get(), v.get())).collect()
            });
            let last = points.last().map_or(0.0, |p| p.0);
            side_table.insert(b.side, tables.len());
            tables.push(VelocityTable {
                points,
                after: b.after,
            });
            if b.grip {
                // The held component: zero until the table ends, then what
                // the table does (held, or released with it).
                tables.push(VelocityTable {
                    points: vec![(last, 0.0)],
                    after: b.after,
                });
            }
        }
    }
    let nn = [n[0], n[1]];
    let mut load_nodes = Vec::new();
    for l in &scene.load {
        let target = v2(&l.node);
        let mut best = (f64::INFINITY, [0, 0]);
        let jmax = if annulus { nn[1] - 1 } else { nn[1] };
        for j in 0..=jmax {
            for i in 0..=nn[0] {
                let q = map.node(i, j);
                let d = (q[0] - target[0]).powi(2) + (q[1] - target[1]).powi(2);
                if d < best.0 {
                    best = (d, [i, j]);
                }
            }
        }
        let kx = tables.len();
        let until = l.until.get();
        for d in 0..2 {
            let v = l.velocity[d].get();
            tables.push(VelocityTable {
                points: vec![(0.0, v), (until, v)],
                after: After::Free,
            });
        }
        load_nodes.push((best.1, kx));
    }
    let mut faces_b = [None; 4];
    for f in 0..4 {
        if let Some(b) = spec_of(side_of_face[f]) {
            let k = side_table.get(&side_of_face[f]).copied().unwrap_or(0);
            faces_b[f] = Some((b.kind, b.component, k, b.grip));
        }
    }
    let boundaries = Boundaries {
        annulus,
        axis,
        faces: faces_b,
        loads: load_nodes,
    };
    let drive0: Vec<Option<f64>> = tables.iter().map(|t| t.value(0.0)).collect();
    let outflow: [Option<crate::bc::Outlet>; 4] = std::array::from_fn(|f| {
        spec_of(side_of_face[f])
            .filter(|b| b.kind == BoundaryKind::Outflow)
            .map(|b| match b.pressure {
                Some(p) => crate::bc::Outlet::BackPressure(p.get()),
                None => crate::bc::Outlet::Extrapolated,
            })
    });
    for (p, w) in level.patches.iter_mut().zip(&mut level.work) {
        if p.holds_fields() {
            w.bc.constraints = build_constraints(p, &domain, &boundaries, 1);
            apply_initial_constraints(p, &w.bc.constraints, &drive0);
        }
        // The patch's sides on an outflow face.
        let touches = [
            p.cells.lo[0] == domain.cells.lo[0],
            p.cells.hi[0] == domain.cells.hi[0],
            p.cells.lo[1] == domain.cells.lo[1],
            p.cells.hi[1] == domain.cells.hi[1],
        ];
        w.bc.outflow = std::array::from_fn(|f| outflow[f].filter(|_| touches[f]));
    }
    level.fill_ghosts();

    // Probes.
    let mut probes = Vec::new();
    for pr in &scene.output.probe {
        let (target, want_node) = match (&pr.node, &pr.cell) {
            (Some(x), _) => (v2(x), true),
            (None, Some(x)) => (v2(x), false),
            _ => continue,
        };
        // The nearest over every rank's patches, the first in patch and
        // storage order on a tie (as one process finds it).
        let mut best = (f64::INFINITY, ProbeTarget::Node { patch: 0, node: 0 });
        for (k, p) in level.patches.iter().enumerate() {
            if !p.holds_fields() {
                continue;
            }
            if want_node {
                for j in 0..=p.ext.ny as isize {
                    for i in 0..=p.ext.nx as isize {
                        if !p.owns(i, j) {
                            continue;
                        }
                        let s = p.ext.node(i, j);
                        let d = (p.node.x_0[s] - target[0]).powi(2)
                            + (p.node.y_0[s] - target[1]).powi(2);
                        if d < best.0 {
                            best = (d, ProbeTarget::Node { patch: k, node: s });
                        }
                    }
                }
            } else {
                for j in 0..p.ext.ny as isize {
                    for i in 0..p.ext.nx as isize {
                        let c = crate::kernels::quad::lagrange::volume::cell_centroid(p, i, j);
                        let d = (c[0] - target[0]).powi(2) + (c[1] - target[1]).powi(2);
                        if d < best.0 {
                            best = (
                                d,
                                ProbeTarget::Cell {
                                    patch: k,
                                    cell: p.ext.cell(i, j),
                                },
                            );
                        }
                    }
                }
            }
        }
        let at = |t: &ProbeTarget| match *t {
            ProbeTarget::Node { patch, node } => (patch, node),
            ProbeTarget::Cell { patch, cell } => (patch, cell),
        };
        let mine = best.0.is_finite().then(|| (best.0, at(&best.1)));
        let target = match min_loc(&**comm, mine) {
            Some((_, (patch, node))) if want_node => ProbeTarget::Node { patch, node },
            Some((_, (patch, cell))) => ProbeTarget::Cell { patch, cell },
            None => best.1,
        };
        probes.push(Probe {
            name: pr.name.clone(),
            target,
        });
    }

    // The first step.
    let t = &scene.time;
    let control = time_control(scene);
    let amr = amr_params(scene, &map, &domain);
    let ratio = amr.ratio;
    let mut levels = vec![level];
    if amr.max_levels > 1 {
        let ctx = RegridContext {
            materials: &materials,
            rz,
            carried,
            boundaries: &boundaries,
        };
        let mut hooks = InitialHooks {
            init: &init,
            ahead,
            ratio,
            drive0: &drive0,
            error: None,
        };
        regrid_with(&mut levels, &amr, &ctx, &mut hooks);
        agree(&**comm, hooks.error.map_or(Ok(()), Err))?;
        synchronise_initial(&mut levels, ratio, &materials, rz, &drive0);
    }
    // The first step: the stable step of every level, scaled by the subcycling.
    let mut limit = (DtLimit::NONE, 0usize, 0usize);
    let mut stable = f64::INFINITY;
    for (l, lv) in levels.iter().enumerate() {
        let factor = if amr.subcycle {
            (ratio as f64).powi(l as i32)
        } else {
            1.0
        };
        for (k, p) in lv.patches.iter().enumerate() {
            if !p.holds_fields() {
                continue;
            }
            let lim = initial_limit(p, rz, control.cfl);
            if lim.dt * factor < stable {
                stable = lim.dt * factor;
                limit = (lim, l, k);
            }
        }
    }
    if comm.size() > 1 {
        // The first limit in (level, patch) order over the ranks, with the
        // limiting cell's figures from its owner.
        let mine = stable.is_finite().then_some((stable, (limit.1, limit.2)));
        if let Some((s, (l, k))) = min_loc(&**comm, mine) {
            let lim = limit.0;
            let mut figures = Vec::new();
            if levels[l].owns(k) {
                figures.push((
                    [lim.dt, lim.sound_speed, lim.viscosity, lim.length],
                    [lim.cell.0 as i64, lim.cell.1 as i64],
                ));
            }
            broadcast(&**comm, levels[l].distribution().owner(k), &mut figures);
            let ([dt, sound_speed, viscosity, length], [i, j]) = figures[0];
            let lim = DtLimit {
                dt,
                cell: (i as isize, j as isize),
                sound_speed,
                viscosity,
                length,
            };
            (stable, limit) = (s, (lim, l, k));
        }
    }
    let dt0 = first_step(t, &control, stable);
    let ale = scene.ale.enabled.then(|| {
        let eulerian = scene.ale.mode == Some(AleMode::Eulerian);
        let mode = if eulerian {
            Mode::Eulerian
        } else {
            Mode::Relax
        };
        let open = crate::amr::remap::prepare_level(&mut levels[0], mode);
        let mut run = AleRun::new(AleParams {
            mode: if eulerian {
                Mode::Eulerian
            } else {
                Mode::Relax
            },
            every: match (scene.ale.every, scene.ale.distortion) {
                (None, None) => Some(1),
                (e, _) => e,
            },
            distortion: scene.ale.distortion,
            iterations: scene.ale.iterations.unwrap_or(2) as usize,
            return_kinetic: scene.ale.return_kinetic.unwrap_or(true),
            limit: 0.5,
            max_passes: 8,
        });
        run.open = open;
        run
    });
    let hierarchy = Hierarchy { levels, ratio };
    let drive = vec![None; tables.len()];
    let mut sim = Simulation {
        title: scene.scene.title.clone(),
        geometry,
        hierarchy,
        materials,
        tables,
        drive,
        probes,
        control,
        viscosity: ViscosityCoefficients {
            linear: scene.viscosity.linear,
            quadratic: scene.viscosity.quadratic,
        },
        kappa: scene.hourglass.kappa,
        retry: RetryPolicy::default(),
        band_cells: crate::kernels::quad::lagrange::BAND_CELLS,
        keep_corners: false,
        lean: scene.memory.lean,
        comm: comm.clone(),
        measure,
        t: 0.0,
        cycle: 0,
        dt_last: 0.0,
        dt_next: dt0,
        dt_stable: stable,
        dt_limit: limit,
        amr,
        boundaries,
        carried,
        interface_work: 0.0,
        backup: Vec::new(),
        initial_energy: 0.0,
        max_energy: 0.0,
        initial_mass: 0.0,
        boundary_work: 0.0,
        zone_cycles: 0,
        retries: 0,
        timers: Timers::default(),
        ale,
        first_failure: None,
        coarsening: Default::default(),
    };
    let e0 = sim.energies().total();
    sim.initial_energy = e0;
    sim.max_energy = e0.abs();
    sim.initial_mass = sim.masses().1;
    Ok(sim)
}

/// The AMR settings of a validated scene.
fn amr_params(scene: &Scene, map: &Mapping, domain: &Domain<2>) -> AmrParams {
    let a = &scene.amr;
    let r = i64::from(a.ratio);
    let _ = (map, domain);
    let min_fine = i64::from(a.min_patch.unwrap_or(6));
    AmrParams {
        max_levels: a.max_levels as usize,
        ratio: r,
        regrid_interval: u64::from(a.regrid_interval.unwrap_or(4)),
        buffer: i64::from(a.buffer.unwrap_or(1)),
        cluster: ClusterParams {
            efficiency: a.efficiency.unwrap_or(0.7),
            min_patch: ((min_fine + r - 1) / r).max(1),
            max_patch: i64::MAX / 4,
        },
        max_patch: i64::from(a.max_patch.unwrap_or(128)),
        subcycle: a.subcycle.unwrap_or(true),
        skip_covered: a.skip_covered.unwrap_or(true),
        coarsen: a.coarsen.unwrap_or_default(),
        indicators: a
            .indicator
            .iter()
            .filter_map(|i| {
                let detector = match &i.detector {
                    Some(d) => Detector::from_name(d)?,
                    None => Detector::default(),
                };
                Some(Indicator {
                    field: TagField::from_name(&i.field)?,
                    threshold: i.threshold,
                    epsilon: i.epsilon.unwrap_or(detector.default_epsilon()),
                    detector,
                    level_factor: i.level_factor.unwrap_or(1.0),
                })
            })
            .collect(),
        statics: a
            .static_boxes
            .iter()
            .map(|s| StaticBox {
                level: s.level as usize,
                lo: v2(&s.region.lo),
                hi: v2(&s.region.hi),
            })
            .collect(),
        nest: 1,
        enabled: true,
    }
}

/// The stable step at t = 0 (no viscosity yet): the sound-speed limit and the
/// volume change the initial velocities imply.
fn initial_limit(p: &Patch, rz: bool, cfl: f64) -> DtLimit {
    let ext = p.ext;
    let mut limit = DtLimit::NONE;
    for j in 0..ext.ny as isize {
        for i in 0..ext.nx as isize {
            let c = ext.cell(i, j);
            let n = ext.cell_nodes(i, j);
            let x = n.map(|k| p.node.x_0[k]);
            let y = n.map(|k| p.node.y_0[k]);
            let u = n.map(|k| p.node.u_0[k]);
            let v = n.map(|k| p.node.v_0[k]);
            let cv = corner_vectors(&x, &y);
            let a = quad_area(&x, &y);
            let mut div = (0..4)
                .map(|k| u[k] * cv[k][0] + v[k] * cv[k][1])
                .sum::<f64>()
                / a;
            if rz {
                let rbar = quad_volume::<true>(&x, &y) / a;
                div += 0.25 * (u[0] + u[1] + u[2] + u[3]) / rbar;
            }
            let len = quad_length(&x, &y);
            let cs = p.cell.sound_speed_0[c];
            limit.offer(
                cell_dt(cfl, len, cs, 0.0, p.cell.density_0[c], div),
                (i, j),
                cs,
                0.0,
                len,
            );
        }
    }
    limit
}

/// The initial regrid's hooks: the look-ahead boxes as tags, and every new
/// level initialised from the scene (cells, then velocities of all but the
/// interface nodes, which the coarse level prescribes, then constraints).
struct InitialHooks<'a> {
    init: &'a InitialState<'a>,
    ahead: &'a [Vec<IBox<2>>],
    ratio: i64,
    drive0: &'a [Option<f64>],
    /// The first failure: its key (level and patch, in patch order) and
    /// the error.
    error: Option<(u64, SolverError)>,
}

impl RegridHooks for InitialHooks<'_> {
    fn extra_tags(&mut self, level: usize, tags: &mut TagMap<2>) {
        if let Some(boxes) = self.ahead.get(level + 1) {
            for b in boxes {
                tags.set_box(&b.coarsen(self.ratio));
            }
        }
    }

    fn new_level(&mut self, coarse: &Level, fine: &mut Level) {
        // A failure is kept and the level finished (its steps are
        // collective over the ranks); the build reports it after the regrid.
        let scale = self.ratio.pow(fine.index as u32);
        let index = fine.index as u64;
        let key = move |k: usize| (index << 32) | k as u64;
        for (k, p) in fine.patches.iter_mut().enumerate() {
            if !p.holds_fields() {
                continue;
            }
            if let Err(e) = self.init.fill_cells(p, scale) {
                self.error.get_or_insert((key(k), e));
                break;
            }
        }
        fine.fill_ghosts();
        refresh(coarse, fine);
        for (k, (p, w)) in fine.patches.iter_mut().zip(&fine.work).enumerate() {
            if !p.holds_fields() || self.error.is_some() {
                continue;
            }
            fill_ghosts_from_coarse(1.0, &w.links, &w.halo, p);
            let mut keep = vec![false; p.node.u_0.len()];
            for &n in &p.interface {
                keep[n] = true;
            }
            self.init.fill_velocities(p, scale, |n| keep[n]);
            apply_initial_constraints(p, &w.bc.constraints, self.drive0);
            if let Err(e) = self.init.fill_state(p) {
                self.error.get_or_insert((key(k), e));
            }
        }
        fine.fill_ghosts();
    }
}

/// Make the initial hierarchy consistent: each coarser level takes its finer
/// level's data where covered (eq. 21), with nodal masses and constraints
/// redone, finest first; then every fine level's ghosts are refilled from the
/// updated coarse level.
fn synchronise_initial(
    levels: &mut [Level],
    r: i64,
    materials: &[Material],
    rz: bool,
    drive0: &[Option<f64>],
) {
    for l in (1..levels.len()).rev() {
        let (c, f) = levels.split_at_mut(l);
        let coarse = &mut c[l - 1];
        coarsen_level(&f[0], r, materials, rz, coarse);
        coarse.fill_ghosts();
        for (p, w) in coarse.patches.iter_mut().zip(&coarse.work) {
            if !p.holds_fields() {
                continue;
            }
            let ext = p.ext;
            nodal_mass(ext, p.active, &p.acts, &p.cell.mass, &mut p.node.mass);
            apply_initial_constraints(p, &w.bc.constraints, drive0);
        }
        coarse.fill_ghosts();
    }
    for l in 1..levels.len() {
        let (c, f) = levels.split_at_mut(l);
        let fine = &mut f[0];
        refresh(&c[l - 1], fine);
        for (p, w) in fine.patches.iter_mut().zip(&fine.work) {
            if p.holds_fields() {
                fill_ghosts_from_coarse(1.0, &w.links, &w.halo, p);
            }
        }
        f[0].fill_ghosts();
    }
}

/// The state an inflow face `b` lets in: its density (default ρ₀), velocity
/// and energy (or the energy its pressure needs), the pressure and sound
/// speed from the material's equation of state.
fn inflow_state(
    scene: &Scene,
    b: &super::schema::BoundarySpec,
    materials: &[Material],
) -> Result<crate::bc::InflowState, SolverError> {
    let k = scene
        .boundary
        .iter()
        .position(|x| x.side == b.side)
        .unwrap_or(0);
    let m = match &b.material {
        Some(name) => scene
            .material
            .iter()
            .position(|m| &m.name == name)
            .ok_or_else(|| {
                SolverError::scene(
                    format!("boundary[{k}].material"),
                    format!("no material named {name:?}"),
                )
            })?,
        None => 0,
    };
    let mat = &materials[m];
    let (rho, e) = super::initial::density_and_energy(
        &format!("boundary[{k}]"),
        [
            b.density.map(|d| d.get()),
            b.energy.map(|e| e.get()),
            b.pressure.map(|p| p.get()),
        ],
        scene.material[m].rho0.get(),
        &mat.eos,
    )?;
    let velocity = b
        .velocity
        .as_ref()
        .map_or([0.0; 2], |v| [v[0].get(), v[1].get()]);
    let st = mat.eos.state(rho, e);
    let c = mat.longitudinal_c2(rho, e).max(0.0).sqrt();
    if !(st.pressure.is_finite() && c.is_finite()) {
        return Err(SolverError::scene(
            format!("boundary[{k}]"),
            format!(
                "the inflow state (density {rho}, energy {e}) is outside the equation of state's range"
            ),
        ));
    }
    Ok(crate::bc::InflowState {
        density: rho,
        energy: e,
        pressure: st.pressure,
        sound_speed: c,
        velocity,
    })
}
