//! The state that continues a run: [`RunState`] is plain data (no I/O; the viz
//! crate writes it to HDF5). A run restored from it continues bit-identically:
//! it holds every persistent array of every patch (ghost layers included), the
//! hierarchy's boxes, the clock, the audits' accumulators, the boundary drives
//! and the steering state; everything else (links, constraints, masks) is
//! rebuilt from the boxes exactly as a regrid builds it.

use crate::SolverError;
use crate::amr::regrid::{RegridContext, build_fine_level, mark_leaves};
use crate::amr::tag::{Indicator, TagField};
use crate::mesh::ibox::IBox;
use crate::mesh::patch::Patch;
use crate::scene::Scene;
use crate::simulation::Simulation;

/// Version of the layout (bumped when a field is added or changes meaning).
pub const FORMAT_VERSION: u32 = 3;

/// Node arrays of a patch, in [`PatchData::node`] order.
pub const NODE_ARRAYS: [&str; 6] = ["x", "y", "u", "v", "mass", "inv_mass"];
/// Cell arrays of a patch, in [`PatchData::cell`] order.
pub const CELL_ARRAYS: [&str; 7] = [
    "mass",
    "volume",
    "density",
    "energy",
    "pressure",
    "sound_speed",
    "volume_defect",
];
/// Strength arrays of a patch, in [`PatchData::strength`] order.
pub const STRENGTH_ARRAYS: [&str; 6] = [
    "stress_xx",
    "stress_yy",
    "stress_xy",
    "eps_p",
    "hardening",
    "damage",
];

/// One patch's persistent arrays (time level n, ghost layers included).
#[derive(Clone, Debug, PartialEq)]
pub struct PatchData {
    /// [`NODE_ARRAYS`].
    pub node: Vec<Vec<f64>>,
    /// [`CELL_ARRAYS`].
    pub cell: Vec<Vec<f64>>,
    /// [`STRENGTH_ARRAYS`] (empty without strength).
    pub strength: Vec<Vec<f64>>,
    /// Material index per cell.
    pub material: Vec<u16>,
}

/// One level: its patch boxes (level index space) and their data, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelState {
    /// Patch boxes.
    pub boxes: Vec<IBox<2>>,
    /// Patch data, one per box.
    pub patches: Vec<PatchData>,
}

/// An AMR indicator's steering state.
#[derive(Clone, Debug, PartialEq)]
pub struct IndicatorState {
    /// Field name.
    pub field: String,
    /// Threshold.
    pub threshold: f64,
    /// ε₀ of eq. 22.
    pub epsilon: f64,
}

/// Everything needed to continue a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunState {
    /// Time (µs).
    pub t: f64,
    /// Completed cycles.
    pub cycle: u64,
    /// Last step (µs).
    pub dt_last: f64,
    /// Next step (µs).
    pub dt_next: f64,
    /// The stable step the last step found (µs).
    pub dt_stable: f64,
    /// The end time of the run that wrote the state (µs).
    pub t_end: f64,
    /// Energy at t = 0.
    pub initial_energy: f64,
    /// Largest |E| seen.
    pub max_energy: f64,
    /// Mass at t = 0.
    pub initial_mass: f64,
    /// Work done by the boundaries.
    pub boundary_work: f64,
    /// Work done across coarse–fine interfaces (diagnostic).
    pub interface_work: f64,
    /// Cell updates so far.
    pub zone_cycles: u64,
    /// Steps redone so far.
    pub retries: u64,
    /// Drive values of the velocity tables (NaN: none).
    pub drive: Vec<f64>,
    /// AMR indicators as steered.
    pub indicators: Vec<IndicatorState>,
    /// Whether periodic regridding runs.
    pub regridding: bool,
    /// Refinement ratio.
    pub ratio: i64,
    /// The levels.
    pub levels: Vec<LevelState>,
    /// ALE tallies, for a run with `[ale]` (the remap count also sets the
    /// order of the next remap's sweeps, so a restart continues bit for bit).
    pub ale: Option<AleTally>,
    /// When the first cell failed, if one has.
    pub first_failure: Option<f64>,
    /// What the coarsening remaps did so far.
    pub coarsening: crate::amr::integrate::CoarseningTally,
}

pub use crate::amr::integrate::CoarseningTally;
pub use crate::simulation::AleTally;

fn capture(p: &Patch) -> PatchData {
    let n = &p.node;
    let c = &p.cell;
    PatchData {
        node: [&n.x_0, &n.y_0, &n.u_0, &n.v_0, &n.mass, &n.inv_mass]
            .into_iter()
            .cloned()
            .collect(),
        cell: [
            &c.mass,
            &c.volume_0,
            &c.density_0,
            &c.energy_0,
            &c.pressure_0,
            &c.sound_speed_0,
            &c.volume_defect,
        ]
        .into_iter()
        .cloned()
        .collect(),
        strength: c.strength.as_ref().map_or_else(Vec::new, |s| {
            [
                &s.stress_xx_0,
                &s.stress_yy_0,
                &s.stress_xy_0,
                &s.eps_p_0,
                &s.hardening_0,
                &s.damage_0,
            ]
            .into_iter()
            .cloned()
            .collect()
        }),
        material: c.material.clone(),
    }
}

fn mismatch(what: String) -> SolverError {
    SolverError::Restart(what)
}

fn put(dst: &mut [f64], src: &[f64], what: &str, at: &str) -> Result<(), SolverError> {
    if dst.len() != src.len() {
        return Err(mismatch(format!(
            "{at}: {what} has {} values, this scene's patch needs {}",
            src.len(),
            dst.len()
        )));
    }
    dst.copy_from_slice(src);
    Ok(())
}

fn restore_patch(p: &mut Patch, d: &PatchData, at: &str) -> Result<(), SolverError> {
    if d.node.len() != NODE_ARRAYS.len() || d.cell.len() != CELL_ARRAYS.len() {
        return Err(mismatch(format!("{at}: incomplete patch data")));
    }
    let n = &mut p.node;
    for ((dst, src), name) in [
        &mut n.x_0,
        &mut n.y_0,
        &mut n.u_0,
        &mut n.v_0,
        &mut n.mass,
        &mut n.inv_mass,
    ]
    .into_iter()
    .zip(&d.node)
    .zip(NODE_ARRAYS)
    {
        put(dst, src, name, at)?;
    }
    let c = &mut p.cell;
    for ((dst, src), name) in [
        &mut c.mass,
        &mut c.volume_0,
        &mut c.density_0,
        &mut c.energy_0,
        &mut c.pressure_0,
        &mut c.sound_speed_0,
    ]
    .into_iter()
    .zip(&d.cell)
    .zip(CELL_ARRAYS)
    {
        put(dst, src, name, at)?;
    }
    // The volume defect is allocated only where a finer level covers cells.
    let defect = &d.cell[6];
    if !(defect.is_empty() || defect.len() == c.mass.len()) {
        return Err(mismatch(format!(
            "{at}: volume_defect has {} values, this scene's patch needs 0 or {}",
            defect.len(),
            c.mass.len()
        )));
    }
    c.volume_defect.clone_from(defect);
    match (c.strength.as_mut(), d.strength.len()) {
        (Some(s), 6) => {
            for ((dst, src), name) in [
                &mut s.stress_xx_0,
                &mut s.stress_yy_0,
                &mut s.stress_xy_0,
                &mut s.eps_p_0,
                &mut s.hardening_0,
                &mut s.damage_0,
            ]
            .into_iter()
            .zip(&d.strength)
            .zip(STRENGTH_ARRAYS)
            {
                put(dst, src, name, at)?;
            }
        }
        (None, 0) => {}
        (Some(_), _) => {
            return Err(mismatch(format!(
                "{at}: the checkpoint has no strength fields but this scene's materials have strength"
            )));
        }
        (None, _) => {
            return Err(mismatch(format!(
                "{at}: the checkpoint has strength fields but this scene's materials have none"
            )));
        }
    }
    if c.material.len() != d.material.len() {
        return Err(mismatch(format!("{at}: material has the wrong length")));
    }
    c.material.copy_from_slice(&d.material);
    p.rebuild_runs();
    for q in &mut p.interface_impulse {
        *q = [0.0; 2];
    }
    Ok(())
}

impl Simulation {
    /// The state that continues this run (taken between steps).
    pub fn run_state(&self) -> RunState {
        RunState {
            t: self.t,
            cycle: self.cycle,
            dt_last: self.dt_last,
            dt_next: self.dt_next,
            dt_stable: self.dt_stable,
            t_end: self.control.t_end,
            initial_energy: self.initial_energy,
            max_energy: self.max_energy,
            initial_mass: self.initial_mass,
            boundary_work: self.boundary_work,
            interface_work: self.interface_work,
            zone_cycles: self.zone_cycles,
            retries: self.retries,
            drive: self.drive.iter().map(|d| d.unwrap_or(f64::NAN)).collect(),
            indicators: self
                .amr
                .indicators
                .iter()
                .map(|i| IndicatorState {
                    field: i.field.name().to_string(),
                    threshold: i.threshold,
                    epsilon: i.epsilon,
                })
                .collect(),
            regridding: self.amr.enabled,
            ratio: self.hierarchy.ratio,
            levels: self
                .hierarchy
                .levels
                .iter()
                .map(|l| LevelState {
                    boxes: l.boxes(),
                    patches: l.patches.iter().map(capture).collect(),
                })
                .collect(),
            ale: self.ale.as_ref().map(|a| a.tally),
            first_failure: self.first_failure,
            coarsening: self.coarsening,
        }
    }

    /// Continue a run: build `scene` (which must be the scene that wrote the
    /// state, up to its end time and outputs) and put `state` into it.
    pub fn restore(scene: &Scene, state: &RunState) -> Result<Simulation, SolverError> {
        let mut plain = scene.clone();
        plain.amr.look_ahead = Some(false);
        let mut sim = crate::scene::build::build(&plain)?;
        if state.ratio != sim.hierarchy.ratio {
            return Err(mismatch(format!(
                "refinement ratio {} in the checkpoint, {} in the scene",
                state.ratio, sim.hierarchy.ratio
            )));
        }
        if state.levels.is_empty() || state.levels.len() > sim.amr.max_levels.max(1) {
            return Err(mismatch(format!(
                "{} levels in the checkpoint, the scene allows {}",
                state.levels.len(),
                sim.amr.max_levels
            )));
        }
        match (sim.ale.is_some(), state.ale.is_some()) {
            (false, true) => {
                return Err(mismatch(
                    "the checkpoint was written by an ALE run and the scene has ale.enabled = false"
                        .into(),
                ));
            }
            (true, false) => {
                return Err(mismatch(
                    "the checkpoint was written without ALE and the scene has ale.enabled = true (the patches' ghost layers differ)"
                        .into(),
                ));
            }
            _ => {}
        }
        if state.levels[0].boxes != sim.hierarchy.levels[0].boxes() {
            return Err(mismatch(
                "the base level's patches differ (mesh.cells or mesh.max_patch changed)".into(),
            ));
        }
        if state.drive.len() != sim.drive.len() {
            return Err(mismatch(format!(
                "{} boundary drives in the checkpoint, {} in the scene",
                state.drive.len(),
                sim.drive.len()
            )));
        }
        if state.indicators.len() != sim.amr.indicators.len() {
            return Err(mismatch(format!(
                "{} AMR indicators in the checkpoint, {} in the scene",
                state.indicators.len(),
                sim.amr.indicators.len()
            )));
        }
        let mut indicators = Vec::with_capacity(state.indicators.len());
        for (k, i) in state.indicators.iter().enumerate() {
            let field = TagField::from_name(&i.field)
                .ok_or_else(|| mismatch(format!("indicator {k}: unknown field {:?}", i.field)))?;
            indicators.push(Indicator {
                field,
                threshold: i.threshold,
                epsilon: i.epsilon,
            });
        }
        // The structure: finer levels built over the saved boxes exactly as a
        // regrid builds them (their data is overwritten below).
        let r = sim.hierarchy.ratio;
        {
            let ctx = RegridContext {
                materials: &sim.materials,
                rz: sim.geometry == crate::scene::schema::Geometry::Axisymmetric,
                strength: sim.strength,
                boundaries: &sim.boundaries,
            };
            let levels = &mut sim.hierarchy.levels;
            levels.truncate(1);
            for (l, ls) in state.levels.iter().enumerate().skip(1) {
                if ls.boxes.iter().any(|b| !b.is_coarsenable(r)) {
                    return Err(mismatch(format!(
                        "level {l}: a patch is not a union of whole coarse cells"
                    )));
                }
                levels[l - 1].fill_ghosts();
                let fine =
                    build_fine_level(&levels[l - 1], None, &ls.boxes, r, r.pow(l as u32), &ctx);
                levels.push(fine);
            }
            mark_leaves(levels, r, sim.amr.skip_covered);
        }
        for (l, (lv, ls)) in sim
            .hierarchy
            .levels
            .iter_mut()
            .zip(&state.levels)
            .enumerate()
        {
            if lv.patches.len() != ls.patches.len() {
                return Err(mismatch(format!(
                    "level {l}: {} patch boxes but {} patch data",
                    ls.boxes.len(),
                    ls.patches.len()
                )));
            }
            for (k, (p, d)) in lv.patches.iter_mut().zip(&ls.patches).enumerate() {
                restore_patch(p, d, &format!("level {l}, patch {k}"))?;
            }
        }
        sim.t = state.t;
        sim.cycle = state.cycle;
        sim.dt_last = state.dt_last;
        sim.dt_stable = state.dt_stable;
        sim.dt_next = if state.t_end == sim.control.t_end {
            state.dt_next
        } else {
            // A continuation to another end time: the next step is fitted to it.
            sim.next_step(state.dt_stable, state.dt_last)
        };
        sim.initial_energy = state.initial_energy;
        sim.max_energy = state.max_energy;
        sim.initial_mass = state.initial_mass;
        sim.boundary_work = state.boundary_work;
        sim.interface_work = state.interface_work;
        sim.zone_cycles = state.zone_cycles;
        sim.retries = state.retries;
        sim.drive = state
            .drive
            .iter()
            .map(|&d| if d.is_nan() { None } else { Some(d) })
            .collect();
        sim.amr.indicators = indicators;
        sim.amr.enabled = state.regridding;
        sim.first_failure = state.first_failure;
        sim.coarsening = state.coarsening;
        if let (Some(a), Some(t)) = (sim.ale.as_mut(), state.ale) {
            a.tally = t;
        }
        Ok(sim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const IMPACT: &str = include_str!("../../inputs/paper/impact_2d.toml");

    fn run_to(sim: &mut Simulation, cycle: u64) {
        while sim.cycle() < cycle && !sim.finished() {
            sim.step().expect("step");
        }
    }

    fn leaves(sim: &Simulation) -> Vec<[u64; 4]> {
        sim.cell_records()
            .iter()
            .map(|c| {
                [
                    c.x.to_bits(),
                    c.y.to_bits(),
                    c.rho.to_bits(),
                    c.eps_p.to_bits(),
                ]
            })
            .collect()
    }

    fn check_restart(set: &[&str], at: u64, end: u64) {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let scene = crate::scene::load(IMPACT, &set).expect("scene");
        let mut whole = Simulation::from_scene(&scene).expect("build");
        run_to(&mut whole, at);
        let state = whole.run_state();
        let mut resumed = Simulation::restore(&scene, &state).expect("restore");
        assert_eq!(resumed.run_state(), state, "restore reproduces the state");
        run_to(&mut whole, end);
        run_to(&mut resumed, end);
        assert_eq!(whole.cycle(), resumed.cycle());
        assert_eq!(whole.time().to_bits(), resumed.time().to_bits());
        assert_eq!(
            whole.hierarchy().cells_per_level(),
            resumed.hierarchy().cells_per_level()
        );
        assert!(leaves(&whole) == leaves(&resumed), "bit-identical leaves");
        assert_eq!(whole.run_state(), resumed.run_state());
    }

    #[test]
    fn an_amr_run_restored_mid_way_ends_bit_identical() {
        // Restored between regrids (cycle 6) and right after one (cycle 8).
        check_restart(&["time.t_end=8.0"], 6, 200);
        check_restart(&["time.t_end=8.0"], 8, 200);
    }

    #[test]
    fn a_single_level_run_restored_mid_way_ends_bit_identical() {
        check_restart(
            &["amr.max_levels=1", "mesh.cells=[8,24]", "time.t_end=8.0"],
            17,
            400,
        );
    }

    #[test]
    fn an_ale_run_restored_mid_way_ends_bit_identical() {
        // Restored after an odd number of remaps: the sweep order must follow.
        check_restart(
            &[
                "amr.max_levels=1",
                "mesh.cells=[8,24]",
                "time.t_end=8.0",
                "mesh.max_patch=6",
                "region[0].velocity=['0 m/s', '-1300 m/s']",
                "ale.enabled=true",
                "ale.every=1",
            ],
            17,
            400,
        );
    }

    #[test]
    fn a_run_restored_before_its_first_failure_fails_the_same_cells() {
        let text = include_str!("../../inputs/verify/tension_strip.toml");
        let scene = crate::scene::load(text, &[]).expect("scene");
        let mut whole = Simulation::from_scene(&scene).expect("build");
        run_to(&mut whole, 600);
        assert_eq!(whole.failed_cells(), 0);
        let state = whole.run_state();
        let mut resumed = Simulation::restore(&scene, &state).expect("restore");
        run_to(&mut whole, u64::MAX);
        run_to(&mut resumed, u64::MAX);
        assert_eq!(whole.failed_cells(), 8);
        assert_eq!(
            whole.first_failure_time().map(f64::to_bits),
            resumed.first_failure_time().map(f64::to_bits)
        );
        let damage = |s: &Simulation| {
            s.cell_records()
                .iter()
                .map(|c| c.damage.to_bits())
                .collect::<Vec<_>>()
        };
        assert!(damage(&whole) == damage(&resumed), "bit-identical damage");
        assert!(leaves(&whole) == leaves(&resumed), "bit-identical leaves");
    }

    #[test]
    fn an_ale_checkpoint_needs_an_ale_scene() {
        let set = |ale: bool| {
            vec![
                "amr.max_levels=1".to_string(),
                "mesh.cells=[8,24]".to_string(),
                format!("ale.enabled={ale}"),
            ]
        };
        let with = crate::scene::load(IMPACT, &set(true)).expect("scene");
        let without = crate::scene::load(IMPACT, &set(false)).expect("scene");
        let mut sim = Simulation::from_scene(&with).expect("build");
        run_to(&mut sim, 3);
        let e = Simulation::restore(&without, &sim.run_state()).expect_err("mismatch");
        assert!(e.to_string().contains("ALE"), "{e}");
        let mut sim = Simulation::from_scene(&without).expect("build");
        run_to(&mut sim, 3);
        let e = Simulation::restore(&with, &sim.run_state()).expect_err("mismatch");
        assert!(e.to_string().contains("ALE"), "{e}");
    }

    #[test]
    fn a_restart_with_a_later_end_time_continues() {
        let short = crate::scene::load(IMPACT, &["time.t_end=3.0".to_string()]).expect("scene");
        let mut sim = Simulation::from_scene(&short).expect("build");
        run_to(&mut sim, u64::MAX);
        assert!(sim.reached_end());
        let state = sim.run_state();
        let long = crate::scene::load(IMPACT, &["time.t_end=6.0".to_string()]).expect("scene");
        let mut more = Simulation::restore(&long, &state).expect("restore");
        assert!(
            more.dt_next() > 0.1 * state.dt_last,
            "{} vs {}",
            more.dt_next(),
            state.dt_last
        );
        run_to(&mut more, u64::MAX);
        assert!(more.reached_end() && (more.time() - 6.0).abs() < 1e-12);
        // Close to a run straight to 6 us: the step sequence near 3 us, and so
        // the regrid times, differ; measured 0.145% in max eps_p, bound 2x that.
        let mut whole = Simulation::from_scene(&long).expect("build");
        run_to(&mut whole, u64::MAX);
        let (a, b) = (more.maxima().eps_p, whole.maxima().eps_p);
        assert!((a - b).abs() < 3e-3 * b, "{a} vs {b}");
    }

    #[test]
    fn a_state_from_another_scene_is_refused() {
        let scene = crate::scene::load(IMPACT, &[]).expect("scene");
        let state = Simulation::from_scene(&scene).expect("build").run_state();
        let other = crate::scene::load(IMPACT, &["mesh.cells=[6,18]".to_string()]).expect("scene");
        let e = Simulation::restore(&other, &state).expect_err("refused");
        assert!(e.to_string().contains("base level"), "{e}");
        let elastic = crate::scene::load(IMPACT, &["amr.max_levels=1".to_string()]).expect("scene");
        let e = Simulation::restore(&elastic, &state).expect_err("refused");
        assert!(e.to_string().contains("levels"), "{e}");
    }
}
