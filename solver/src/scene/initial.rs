//! The initial state of a scene on any level: cells take their material,
//! density and energy from the region that contains their centroid, nodes the
//! mass-weighted velocity of the regions around them, constrained nodes their
//! prescribed values. Level 0 is built from it, and so is every finer level of
//! the initial hierarchy, so a refined level starts from the scene itself at
//! its own resolution (a sharp material interface, a wall at rest under the
//! first fine row) rather than from an interpolation of the coarse level.

use super::schema::{RegionSpec, Scene, WhereSpec};
use crate::bc::{Constraint, constraint_value, direction};
use crate::boxes::div_floor;
use crate::error::SolverError;
use crate::kernels::quad::lagrange::accelerate::nodal_mass;
use crate::kernels::quad::lagrange::volume::cell_centroid;
use crate::kernels::quad::lagrange::volume::quad_volume;
use crate::material::{EosModel, Material};
use crate::mesh::patch::Patch;

fn v2(v: &[super::quantity::Q<super::quantity::Length>]) -> [f64; 2] {
    [v[0].get(), v[1].get()]
}

/// The material (index in `[[material]]`) of each region of `scene`, in
/// region order (validation has checked that every name exists).
pub fn region_materials(scene: &Scene) -> Vec<usize> {
    scene
        .region
        .iter()
        .map(|r| {
            scene
                .material
                .iter()
                .position(|m| m.name == r.material)
                .unwrap_or(0)
        })
        .collect()
}

/// Refuse the specific energy `e` region `k` gives a material whose
/// equation of state `eos` cannot take it (an ideal gas below 0).
pub fn check_energy(k: usize, eos: &EosModel, e: f64) -> Result<(), SolverError> {
    if matches!(eos, EosModel::IdealGas(_)) && !(e >= 0.0) {
        return Err(SolverError::scene(
            format!("region[{k}]"),
            format!(
                "an ideal gas needs a non-negative internal energy (this region gives e = {e})"
            ),
        ));
    }
    Ok(())
}

/// Density and specific internal energy of region `k` (`r`) of a material
/// of reference density `rho0` and equation of state `eos`
/// ([`density_and_energy`] with the region's keys).
pub fn region_state(
    k: usize,
    r: &RegionSpec,
    rho0: f64,
    eos: &EosModel,
) -> Result<(f64, f64), SolverError> {
    density_and_energy(
        &format!("region[{k}]"),
        [
            r.density.map(|d| d.get()),
            r.energy.map(|e| e.get()),
            r.pressure.map(|p| p.get()),
        ],
        rho0,
        eos,
    )
}

/// Density and specific internal energy of a state given (under `key`) as
/// `[density, energy, pressure]`: the density (default ρ₀) and energy
/// (default 0), or the energy the pressure needs (with a linear EOS, whose
/// pressure fixes the density, the density). A region's and an inflow
/// face's state alike.
pub fn density_and_energy(
    key: &str,
    [density, energy, pressure]: [Option<f64>; 3],
    rho0: f64,
    eos: &EosModel,
) -> Result<(f64, f64), SolverError> {
    let mut rho = density.unwrap_or(rho0);
    let mut e = energy.unwrap_or(0.0);
    if let Some(pr) = pressure {
        match eos.energy_for_pressure(rho, pr) {
            Some(en) => e = en,
            None => {
                if density.is_some() {
                    return Err(SolverError::scene(
                        format!("{key}.pressure"),
                        "with a linear EOS pressure fixes the density; give pressure or density, not both",
                    ));
                }
                if let EosModel::Linear(l) = eos {
                    rho = l.rho0 * (1.0 + pr / l.k);
                }
            }
        }
    }
    Ok((rho, e))
}

/// Velocity a region gives to a point.
fn region_velocity(r: &RegionSpec, x: [f64; 2]) -> [f64; 2] {
    if let Some(v) = &r.velocity {
        return [v[0].get(), v[1].get()];
    }
    if let Some(vr) = r.radial_velocity {
        let l = (x[0] * x[0] + x[1] * x[1]).sqrt();
        if l > 0.0 {
            return [vr.get() * x[0] / l, vr.get() * x[1] / l];
        }
    }
    [0.0, 0.0]
}

/// The scene's regions and materials, ready to initialise patches of any level.
pub struct InitialState<'a> {
    /// The regions, in scene order (later ones win).
    pub specs: &'a [RegionSpec],
    /// Material index of each region.
    pub material_of: Vec<usize>,
    /// The materials.
    pub materials: &'a [Material],
    /// Level-0 cell chosen by each `point` region.
    pub points: Vec<Option<[i64; 2]>>,
    /// Specific internal energy of each region with an `energy_deposit`
    /// (set once level 0 is built: the deposit over the level-0 mass).
    pub deposit: Vec<Option<f64>>,
    /// Axisymmetric volumes.
    pub rz: bool,
}

impl InitialState<'_> {
    /// The last region containing a cell whose level-0 ancestor is `g0` and
    /// whose centroid is `c`, if any (a point region selects by ancestor).
    pub fn region_of(&self, g0: [i64; 2], c: [f64; 2]) -> Option<usize> {
        let mut found = None;
        for (k, r) in self.specs.iter().enumerate() {
            let inside = match &r.region {
                None => true,
                Some(WhereSpec::Box { lo, hi }) => {
                    let (lo, hi) = (v2(lo), v2(hi));
                    (0..2).all(|d| c[d] >= lo[d] && c[d] <= hi[d])
                }
                Some(WhereSpec::Circle { center, radius }) => {
                    let o = v2(center);
                    let (dx, dy) = (c[0] - o[0], c[1] - o[1]);
                    dx * dx + dy * dy <= radius.get() * radius.get()
                }
                Some(WhereSpec::Sphere { .. }) => false,
                Some(WhereSpec::Point(_)) => self.points[k] == Some(g0),
            };
            if inside {
                found = Some(k);
            }
        }
        found
    }

    /// The region of interior cell (i, j) of `p` on a level refined by
    /// `scale` from the base.
    fn region_at(&self, p: &Patch, i: isize, j: isize, scale: i64) -> Option<usize> {
        let g = p.global(i, j);
        let g0 = [div_floor(g[0], scale), div_floor(g[1], scale)];
        self.region_of(g0, cell_centroid(p, i, j))
    }

    /// Material, volume, density, mass and specific energy of every interior
    /// cell of `p` (node positions must be set), with the energy deposits
    /// known so far.
    pub fn fill_cells(&self, p: &mut Patch, scale: i64) -> Result<(), SolverError> {
        let ext = p.ext;
        for j in 0..ext.ny as isize {
            for i in 0..ext.nx as isize {
                let Some(k) = self.region_at(p, i, j, scale) else {
                    let (g, cen) = (p.global(i, j), cell_centroid(p, i, j));
                    return Err(SolverError::scene(
                        "region",
                        format!(
                            "cell ({}, {}) at ({:.4}, {:.4}) lies in no region; add a [[region]] without `where` first",
                            g[0], g[1], cen[0], cen[1]
                        ),
                    ));
                };
                let r = &self.specs[k];
                let mat = self.material_of[k];
                let m = &self.materials[mat];
                let nodes = ext.cell_nodes(i, j);
                let xs = nodes.map(|q| p.node.x_0[q]);
                let ys = nodes.map(|q| p.node.y_0[q]);
                let vol = if self.rz {
                    quad_volume::<true>(&xs, &ys)
                } else {
                    quad_volume::<false>(&xs, &ys)
                };
                let (rho, mut e) = region_state(k, r, m.rho0, &m.eos)?;
                if let Some(d) = self.deposit[k] {
                    e = d;
                }
                check_energy(k, &m.eos, e)?;
                let c = ext.cell(i, j);
                p.cell.material[c] = mat as u16;
                p.cell.volume_0[c] = vol;
                p.cell.density_0[c] = rho;
                p.cell.mass[c] = rho * vol;
                p.cell.energy_0[c] = e;
                let g = p.global(i, j);
                let g0 = [g[0].div_euclid(scale), g[1].div_euclid(scale)];
                if let Some(s) = p.cell.strength.as_mut() {
                    s.stress_xx_0[c] = 0.0;
                    s.stress_yy_0[c] = 0.0;
                    s.stress_xy_0[c] = 0.0;
                    s.eps_p_0[c] = 0.0;
                    s.set_failure_scale(c, m.failure.map_or(1.0, |f| f.factor(mat, g0)));
                }
            }
        }
        p.rebuild_runs();
        Ok(())
    }

    /// Mass of the interior cells of `p` that region `k` selects.
    pub fn region_mass(&self, p: &Patch, k: usize, scale: i64) -> f64 {
        let mut mass = 0.0;
        for j in 0..p.ext.ny as isize {
            for i in 0..p.ext.nx as isize {
                if self.region_at(p, i, j, scale) == Some(k) {
                    mass += p.cell.mass[p.ext.cell(i, j)];
                }
            }
        }
        mass
    }

    /// Nodal masses over the active cells (cell ghosts must be filled), then
    /// every interior node's velocity as the mass-weighted average of the
    /// regions' velocity fields over its cells, except the nodes `keep`
    /// selects (the coarse level prescribes a fine level's interface nodes).
    pub fn fill_velocities(&self, p: &mut Patch, scale: i64, keep: impl Fn(usize) -> bool) {
        let ext = p.ext;
        let act = p.active;
        let acts = p.acts.clone();
        let active = |i: isize, j: isize| {
            act.contains(i, j) && acts.get(ext.cell(i, j)).copied().unwrap_or(true)
        };
        nodal_mass(ext, p.active, &p.acts, &p.cell.mass, &mut p.node.mass);
        for j in 0..=ext.ny as isize {
            for i in 0..=ext.nx as isize {
                let s = ext.node(i, j);
                if keep(s) {
                    continue;
                }
                let x = [p.node.x_0[s], p.node.y_0[s]];
                let (mut mu, mut mv) = (0.0, 0.0);
                for (ci, cj) in [(i - 1, j - 1), (i, j - 1), (i, j), (i - 1, j)] {
                    if !active(ci, cj) {
                        continue;
                    }
                    let Some(k) = self.region_at(p, ci, cj, scale) else {
                        continue;
                    };
                    let w = 0.25 * p.cell.mass[ext.cell(ci, cj)];
                    let v = region_velocity(&self.specs[k], x);
                    mu += w * v[0];
                    mv += w * v[1];
                }
                let m = p.node.mass[s];
                if m > 0.0 {
                    p.node.u_0[s] = mu / m;
                    p.node.v_0[s] = mv / m;
                }
            }
        }
    }

    /// Pressure, sound speed and flow stress of every interior cell.
    pub fn fill_state(&self, p: &mut Patch) -> Result<(), SolverError> {
        for run in p.runs.clone() {
            let m = &self.materials[run.material as usize];
            for i in run.i0..=run.i1 {
                let c = p.ext.cell(i, run.j);
                let (rho, e) = (p.cell.density_0[c], p.cell.energy_0[c]);
                let st = m.eos.state(rho, e);
                if !st.pressure.is_finite() {
                    return Err(SolverError::scene(
                        format!("material[{}]", run.material),
                        format!(
                            "the initial state (density {rho}, energy {e}) is outside the equation of state's range"
                        ),
                    ));
                }
                p.cell.pressure_0[c] = st.pressure;
                p.cell.sound_speed_0[c] = m.longitudinal_c2(rho, e).max(0.0).sqrt();
                if let Some(s) = p.cell.strength.as_mut() {
                    s.hardening_0[c] = m.strength.hardening(s.eps_p_0[c]);
                }
            }
        }
        Ok(())
    }
}

/// Make the initial velocities obey the constraints (a wall node starts at
/// rest, a driven node at its table's value at t = 0).
pub fn apply_initial_constraints(
    p: &mut Patch,
    constraints: &[Constraint],
    drive0: &[Option<f64>],
) {
    for c in constraints {
        if let Some(value) = constraint_value(c, drive0) {
            let dir = direction(c, p.node.x_0[c.node], p.node.y_0[c.node]);
            let (u, v) = (&mut p.node.u_0[c.node], &mut p.node.v_0[c.node]);
            let un = *u * dir[0] + *v * dir[1];
            *u += (value - un) * dir[0];
            *v += (value - un) * dir[1];
        }
    }
}
