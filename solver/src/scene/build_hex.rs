//! The build of a 3D scene (`geometry = "3d"`, validated) into a
//! [`HexSimulation`]: the box mesh as a level of hexahedral blocks (one up
//! to `mesh.max_patch` cells a side), the regions'
//! material and initial state cell by cell (by centroid, later regions winning, as in
//! 2D), node velocities as the mass-weighted average of the regions' velocity
//! fields at the node over its cells, the six faces, velocity tables, node
//! loads, probes and the first step.

use super::build::DEFAULT_MAX_PATCH;
use super::build::{first_step, material, time_control};
use super::initial::{check_energy, region_state};
use super::schema::{BoundaryKind, Component, MeshSpec, RegionSpec, Scene, Side, WhereSpec};
use crate::amr::hex_hierarchy::{HexHierarchy, HierarchyError};
use crate::amr::hex_level::HexLevel;
use crate::amr::remap::AleParams;
use crate::bc::VelocityTable;
use crate::boxes::IBox;
use crate::comm::{Comm, Serial};
use crate::error::SolverError;
use crate::kernels::hex::extent::Extent3;
use crate::kernels::hex::lagrange::{Block, Face, HexMaterial, NodeLoad, Params, Placement};
use crate::kernels::quad::lagrange::viscosity::ViscosityCoefficients;
use crate::simulation::AleRun;
use std::sync::Arc;

use crate::simulation::hex::{HexSimulation, Probe3, ProbeTarget3};

/// Ghost layers of a 3D block (the viscosity limiter reads one beyond the
/// faces; two as in the 2D Lagrange patches).
const GHOSTS: usize = 2;

fn v3(v: &[super::quantity::Q<super::quantity::Length>]) -> [f64; 3] {
    [v[0].get(), v[1].get(), v[2].get()]
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|d| (a[d] - b[d]).powi(2)).sum()
}

/// Velocity region `r` gives to a point `x`.
fn region_velocity(r: &RegionSpec, x: [f64; 3]) -> [f64; 3] {
    if let Some(v) = &r.velocity {
        return [v[0].get(), v[1].get(), v[2].get()];
    }
    if let Some(vr) = r.radial_velocity {
        let l = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        if l > 0.0 {
            return x.map(|c| vr.get() * c / l);
        }
    }
    [0.0; 3]
}

/// The box mesh: lower corner, cell size and cells per direction.
struct BoxMesh {
    lo: [f64; 3],
    h: [f64; 3],
    n: [usize; 3],
}

impl BoxMesh {
    fn centre(&self, c: [usize; 3]) -> [f64; 3] {
        std::array::from_fn(|d| self.lo[d] + (c[d] as f64 + 0.5) * self.h[d])
    }
    fn node(&self, c: [usize; 3]) -> [f64; 3] {
        std::array::from_fn(|d| self.lo[d] + c[d] as f64 * self.h[d])
    }
    fn cells(&self) -> impl Iterator<Item = [usize; 3]> + use<> {
        let n = self.n;
        (0..n[2]).flat_map(move |k| (0..n[1]).flat_map(move |j| (0..n[0]).map(move |i| [i, j, k])))
    }
    fn nodes(&self) -> impl Iterator<Item = [usize; 3]> + use<> {
        let n = self.n;
        (0..=n[2])
            .flat_map(move |k| (0..=n[1]).flat_map(move |j| (0..=n[0]).map(move |i| [i, j, k])))
    }
    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.n[0] * (c[1] + self.n[1] * c[2])
    }
}

/// Build the run of a validated 3D scene on one process.
pub fn build_hex(scene: &Scene) -> Result<HexSimulation, SolverError> {
    build_hex_on(scene, Arc::new(Serial))
}

/// Build the run of a validated 3D scene over the ranks of `comm`: each
/// rank builds the blocks it owns.
pub fn build_hex_on(scene: &Scene, comm: Arc<dyn Comm>) -> Result<HexSimulation, SolverError> {
    let MeshSpec::Box {
        lo,
        hi,
        cells,
        max_patch,
    } = &scene.mesh
    else {
        return Err(SolverError::scene(
            "mesh.kind",
            "a 3D scene is a box in this build",
        ));
    };
    let (lo, hi) = (v3(lo), v3(hi));
    let n = [cells[0] as usize, cells[1] as usize, cells[2] as usize];
    let mesh = BoxMesh {
        lo,
        h: std::array::from_fn(|d| (hi[d] - lo[d]) / n[d] as f64),
        n,
    };
    // Every material of the scene, in scene order (the index the failure
    // scatter hashes, as in 2D), and each region's.
    let mats: Vec<HexMaterial> = scene
        .material
        .iter()
        .map(|m| {
            let m = material(m);
            HexMaterial {
                eos: m.eos,
                strength: m.strength,
                thermal: m.thermal,
                failure: m.failure,
            }
        })
        .collect();
    let rho0: Vec<f64> = scene.material.iter().map(|m| m.rho0.get()).collect();
    let material_of = super::initial::region_materials(scene);

    // Each cell's region: the last whose shape holds the centroid; a point
    // region selects the cell whose centroid is nearest its point.
    let mut points = vec![None; scene.region.len()];
    for (k, r) in scene.region.iter().enumerate() {
        if let Some(WhereSpec::Point(p)) = &r.region {
            let p = v3(p);
            let mut best = (f64::INFINITY, 0);
            for c in mesh.cells() {
                let d = dist2(mesh.centre(c), p);
                if d < best.0 {
                    best = (d, mesh.index(c));
                }
            }
            points[k] = Some(best.1);
        }
    }
    let region_of = |c: [usize; 3]| -> Option<usize> {
        let x = mesh.centre(c);
        let mut found = None;
        for (k, r) in scene.region.iter().enumerate() {
            let inside = match &r.region {
                None => true,
                Some(WhereSpec::Box { lo, hi }) => {
                    let (lo, hi) = (v3(lo), v3(hi));
                    (0..3).all(|d| x[d] >= lo[d] && x[d] <= hi[d])
                }
                Some(WhereSpec::Sphere { center, radius }) => {
                    dist2(x, v3(center)) <= radius.get() * radius.get()
                }
                Some(WhereSpec::Circle { .. }) => false,
                Some(WhereSpec::Point(_)) => points[k] == Some(mesh.index(c)),
            };
            if inside {
                found = Some(k);
            }
        }
        found
    };
    let volume = mesh.h[0] * mesh.h[1] * mesh.h[2];
    let mut region = Vec::with_capacity(n[0] * n[1] * n[2]);
    for c in mesh.cells() {
        match region_of(c) {
            Some(k) => region.push(k),
            None => {
                let x = mesh.centre(c);
                return Err(SolverError::scene(
                    "region",
                    format!(
                        "cell ({}, {}, {}) at ({:.4}, {:.4}, {:.4}) lies in no region; add a [[region]] without `where` first",
                        c[0], c[1], c[2], x[0], x[1], x[2]
                    ),
                ));
            }
        }
    }
    // Density and specific energy of each region's cells.
    let mut state = Vec::with_capacity(scene.region.len());
    for (k, r) in scene.region.iter().enumerate() {
        let mat = mats[material_of[k]];
        let (rho, mut e) = region_state(k, r, rho0[material_of[k]], &mat.eos)?;
        if let Some(total) = r.energy_deposit {
            let cells = region.iter().filter(|&&q| q == k).count();
            if cells == 0 {
                return Err(SolverError::scene(
                    format!("region[{k}].where"),
                    "the region selects no cells",
                ));
            }
            e = total.get() / (rho * volume * cells as f64);
        }
        check_energy(k, &mat.eos, e)?;
        state.push((rho, e));
    }

    // Faces x−, x+, y−, y+, z−, z+, and the velocity tables they read (a
    // scene's table gives the driven component along +axis).
    let sides = [
        Side::XLo,
        Side::XHi,
        Side::YLo,
        Side::YHi,
        Side::ZLo,
        Side::ZHi,
    ];
    let mut faces = [Face::Free; 6];
    let mut tables = Vec::new();
    for (f, side) in sides.iter().enumerate() {
        let Some(b) = scene.boundary.iter().find(|b| b.side == *side) else {
            continue;
        };
        faces[f] = match b.kind {
            BoundaryKind::Outflow | BoundaryKind::Inflow => {
                // Open faces belong to the Eulerian mode, which 3D lacks
                // (validation says so first).
                let k = scene
                    .boundary
                    .iter()
                    .position(|x| x.side == *side)
                    .unwrap_or(0);
                return Err(SolverError::scene(
                    format!("boundary[{k}].kind"),
                    "inflow and outflow faces need the Eulerian mode, which 3D runs do not have yet",
                ));
            }
            BoundaryKind::Free => Face::Free,
            BoundaryKind::Wall => Face::Wall,
            BoundaryKind::Fixed => Face::Fixed,
            BoundaryKind::Velocity => {
                let normal = f / 2;
                let axis = match b.component {
                    Component::Normal => normal,
                    Component::X => 0,
                    Component::Y => 1,
                    Component::Z => 2,
                };
                let points = b.table.as_ref().map_or(vec![], |t| {
                    t.iter().map(|(t, v)| (t.get(), v.get())).collect()
                });
                tables.push(VelocityTable {
                    points,
                    after: b.after,
                });
                Face::Drive {
                    table: tables.len() - 1,
                    axis,
                    grip: b.grip,
                }
            }
        };
    }

    // Node loads: the nearest node to each point, held for `until`.
    let nearest_node = |p: [f64; 3]| -> [usize; 3] {
        let mut best = (f64::INFINITY, [0; 3]);
        for q in mesh.nodes() {
            let d = dist2(mesh.node(q), p);
            if d < best.0 {
                best = (d, q);
            }
        }
        best.1
    };
    let loads: Vec<([usize; 3], [f64; 3], f64)> = scene
        .load
        .iter()
        .map(|l| {
            (
                nearest_node(v3(&l.node)),
                [0, 1, 2].map(|d| l.velocity[d].get()),
                l.until.get(),
            )
        })
        .collect();

    // The box cut into blocks of at most `max_patch` cells a side (one
    // block by default up to 128 a side; the fields do not depend on it).
    let whole = IBox::from_shape(n);
    let side = max_patch.unwrap_or(DEFAULT_MAX_PATCH);
    // The remap's second-order sweeps read three ghost layers.
    let ghosts = if scene.ale.enabled {
        crate::kernels::hex::remap::ALE_GHOSTS
    } else {
        GHOSTS
    };
    // The levels: the base box, then each finer level's static boxes
    // (validated: 3D AMR is static in this build), refined by the ratio.
    let ratio = i64::from(scene.amr.ratio);
    let level_boxes: Vec<Vec<IBox<3>>> = std::iter::once(whole.chop([side; 3]))
        .chain(static_levels(scene, &mesh, ratio, side)?)
        .collect();
    // Whether node `g` of level `m` is inside the level's region: every
    // cell of the level's domain around it in one of its boxes.
    let interior = |m: usize, g: [i64; 3]| {
        let shape = n.map(|v| v as i64 * ratio.pow(m as u32));
        (0..8i64).all(|a| {
            let c = [g[0] - (a & 1), g[1] - ((a >> 1) & 1), g[2] - (a >> 2)];
            let in_domain = (0..3).all(|d| c[d] >= 0 && c[d] < shape[d]);
            !in_domain || level_boxes[m].iter().any(|b| b.contains(c))
        })
    };
    let mut levels = Vec::with_capacity(level_boxes.len());
    for (l, boxes) in level_boxes.iter().cloned().enumerate() {
        // Level l's cells are r^l per base cell: a finer level takes the
        // base cells' regions (what refining the base state gives).
        let s = ratio.pow(l as u32);
        // The loads at the level's node nearest each load's point (the base
        // level's found as before; a finer level's by rounding, ties to
        // the lower node as the base's search in storage order).
        let loads_l: Vec<([usize; 3], [f64; 3], f64)> = if l == 0 {
            loads.clone()
        } else {
            scene
                .load
                .iter()
                .zip(&loads)
                .map(|(ld, &(_, velocity, until))| {
                    let p = v3(&ld.node);
                    let q = std::array::from_fn(|d| {
                        let x = (p[d] - lo[d]) / mesh.h[d] * s as f64;
                        ((x - 0.5).ceil().max(0.0) as usize).min(n[d] * s as usize)
                    });
                    (q, velocity, until)
                })
                .collect()
        };
        // One load per node (the first in scene order), its work counted
        // on the finest level whose interior holds the node.
        let loads_l: Vec<([usize; 3], [f64; 3], f64, bool)> = loads_l
            .iter()
            .enumerate()
            .filter(|(k, (q, _, _))| !loads_l[..*k].iter().any(|(p, _, _)| p == q))
            .map(|(_, &(q, velocity, until))| {
                let g = q.map(|v| v as i64);
                let finer = l + 1 < level_boxes.len() && interior(l + 1, g.map(|v| v * ratio));
                (q, velocity, until, interior(l, g) && !finer)
            })
            .collect();

        let ancestor = |c: [isize; 3]| -> [usize; 3] {
            std::array::from_fn(|d| (c[d] as i64).div_euclid(s).clamp(0, n[d] as i64 - 1) as usize)
        };
        let make = |place: Placement, ext: Extent3, faces: [Face; 6]| -> Block {
            let block = Block::materials_box_in(place, ext, lo, hi, faces, mats.clone(), |c, _| {
                let k = region[mesh.index(ancestor(c))];
                let (rho, e) = state[k];
                (material_of[k], rho, e, [0.0; 3])
            });
            let mut block = block.with_tables(tables.clone());
            // Node velocities: the regions' velocity fields at the node,
            // weighted by the masses of the cells around it (in the level).
            let cell_mass = block.mass.clone();
            let origin = block.origin;
            block.set_node_velocities_at(|ijk, x| {
                let (mut mu, mut m) = ([0.0; 3], 0.0);
                for a in 0..8 {
                    let c = [
                        ijk[0] - (a & 1) as isize,
                        ijk[1] - ((a >> 1) & 1) as isize,
                        ijk[2] - (a >> 2) as isize,
                    ];
                    if (0..3).any(|d| c[d] < 0 || c[d] >= n[d] as isize * s as isize) {
                        continue;
                    }
                    let q = mesh.index(ancestor(c));
                    let l: [isize; 3] = std::array::from_fn(|d| c[d] - origin[d] as isize);
                    let w = cell_mass[ext.cell(l[0], l[1], l[2])];
                    let v = region_velocity(&scene.region[region[q]], x);
                    for d in 0..3 {
                        mu[d] += w * v[d];
                    }
                    m += w;
                }
                if m > 0.0 { mu.map(|x| x / m) } else { [0.0; 3] }
            });
            // Each block holding a loaded node drives it (blocks sharing a
            // node compute it alike).
            let shape = [ext.nx, ext.ny, ext.nz];
            let node_box = IBox::new(origin, std::array::from_fn(|d| origin[d] + shape[d] as i64));
            block.loads = loads_l
                .iter()
                .filter(|(q, _, _, _)| node_box.contains(q.map(|v| v as i64)))
                .map(|&(q, velocity, until, counts_work)| NodeLoad {
                    node: std::array::from_fn(|d| q[d] as isize - origin[d] as isize),
                    velocity,
                    until,
                    counts_work,
                })
                .collect();
            block.face_work = l == 0;
            block
        };
        let cells = IBox::new([0; 3], n.map(|v| v as i64 * s - 1));
        levels.push(HexLevel::new(
            cells,
            boxes,
            faces,
            ghosts,
            comm.clone(),
            make,
        ));
    }
    let hier =
        HexHierarchy::new(levels, ratio, scene.amr.subcycle.unwrap_or(true)).map_err(|e| {
            let key = match e {
                HierarchyError::Distributed => "amr.max_levels",
                _ => "amr.static",
            };
            SolverError::scene(key, e.to_string())
        })?;

    // Probes: the nearest node, or the cell whose centroid is nearest.
    let mut probes = Vec::new();
    for pr in &scene.output.probe {
        let target = match (&pr.node, &pr.cell) {
            (Some(x), _) => ProbeTarget3::Node(nearest_node(v3(x)).map(|c| c as i64)),
            (None, Some(x)) => {
                let p = v3(x);
                let mut best = (f64::INFINITY, [0; 3]);
                for c in mesh.cells() {
                    let d = dist2(mesh.centre(c), p);
                    if d < best.0 {
                        best = (d, c);
                    }
                }
                ProbeTarget3::Cell(best.1.map(|v| v as i64))
            }
            _ => continue,
        };
        probes.push(Probe3 {
            name: pr.name.clone(),
            target,
        });
    }

    let t = &scene.time;
    let control = time_control(scene);
    let prm = Params {
        viscosity: ViscosityCoefficients {
            linear: scene.viscosity.linear,
            quadratic: scene.viscosity.quadratic,
        },
        kappa: scene.hourglass.kappa,
        cfl: t.cfl,
    };
    // The first step as in 2D (the levels' sound-speed limit, each finer
    // level's scaled by its steps per base step).
    let initial_dt = hier.initial_dt(control.cfl);
    let dt0 = first_step(t, &control, hier.base().comm().min(initial_dt));
    let sim =
        HexSimulation::with_levels(scene.scene.title.clone(), hier, prm, control, dt0, probes)?;
    // Eulerian mode (validated: the only 3D ALE mode in this build), every
    // cycle unless `ale.every` says otherwise.
    Ok(if scene.ale.enabled {
        sim.with_ale(AleRun::new(AleParams::eulerian(
            scene.ale.every.unwrap_or(1),
            scene.ale.return_kinetic.unwrap_or(true),
        )))
    } else {
        sim
    })
}

/// The boxes of each finer level (level 1 first) of a 3D scene's static
/// refinement: per `amr.static` entry of that level, the cells of the
/// next coarser level whose centroids lie in its box (as in 2D), refined by
/// `ratio`; the entries of a level made disjoint, then cut into blocks of
/// at most `side` cells a side along whole coarse cells.
fn static_levels(
    scene: &Scene,
    mesh: &BoxMesh,
    ratio: i64,
    side: i64,
) -> Result<Vec<Vec<IBox<3>>>, SolverError> {
    let levels = scene.amr.max_levels as usize;
    let mut out = Vec::new();
    for l in 1..levels {
        let s = ratio.pow(l as u32 - 1);
        let mut boxes: Vec<IBox<3>> = Vec::new();
        for (k, st) in scene.amr.static_boxes.iter().enumerate() {
            if st.level as usize != l {
                continue;
            }
            let (blo, bhi) = (v3(&st.region.lo), v3(&st.region.hi));
            let mut lo = [0i64; 3];
            let mut hi = [0i64; 3];
            for d in 0..3 {
                let h = mesh.h[d] / s as f64;
                let last = mesh.n[d] as i64 * s - 1;
                lo[d] = (((blo[d] - mesh.lo[d]) / h - 0.5).ceil() as i64).max(0);
                hi[d] = (((bhi[d] - mesh.lo[d]) / h - 0.5).floor() as i64).min(last);
            }
            let b = IBox::new(lo, hi);
            if b.is_empty() {
                return Err(SolverError::scene(
                    format!("amr.static[{k}].box"),
                    format!("holds the centroid of no cell of level {}", l - 1),
                ));
            }
            // Disjoint from the level's boxes so far.
            let mut parts = vec![b];
            for old in &boxes {
                parts = parts.iter().flat_map(|p| p.difference(old)).collect();
            }
            boxes.extend(parts);
        }
        if boxes.is_empty() {
            return Err(SolverError::scene(
                "amr.static",
                format!(
                    "level {l} has no box; 3D AMR is static boxes in this build (amr.max_levels = {levels})"
                ),
            ));
        }
        let per = (side / ratio).max(1);
        out.push(
            boxes
                .iter()
                .flat_map(|b| b.chop([per; 3]))
                .map(|b| b.refine(ratio))
                .collect(),
        );
    }
    Ok(out)
}
