//! A run's state for a checkpoint and back: [`Simulation::run_state`]
//! captures every persistent array and accumulator
//! ([`crate::checkpoint::RunState`]); [`Simulation::restore_state`] puts one
//! into a simulation freshly built from the scene, rebuilding the finer
//! levels over the saved boxes exactly as a regrid builds them.

use super::Simulation;
use crate::SolverError;
use crate::amr::regrid::{RegridContext, build_fine_level, mark_leaves};
use crate::amr::tag::{Indicator, TagField};
use crate::boxes::IBox;
use crate::checkpoint::{
    IndicatorState, LevelState, PatchData, RunState, capture, mismatch, restore_patch,
};

/// Every patch's data of `level`, each captured by its owner and gathered
/// on rank 0 (the other ranks get none); or, `local`, this rank's patches'
/// data in place and the others' empty (nothing communicated).
fn patch_data(level: &crate::amr::level::Level, local: bool) -> Vec<PatchData> {
    if local {
        let mut all = vec![PatchData::default(); level.patches.len()];
        for (k, p) in level.owned() {
            all[k] = capture(p);
        }
        return all;
    }
    let mut mine: Vec<(usize, PatchData)> = level.owned().map(|(k, p)| (k, capture(p))).collect();
    if level.comm().size() > 1 {
        mine = crate::comm::gather(level.comm(), 0, &mine);
        mine.sort_by_key(|(k, _)| *k);
    }
    mine.into_iter().map(|(_, d)| d).collect()
}

impl Simulation {
    /// The state that continues this run (taken between steps; every rank
    /// calls it; rank 0 gets the whole state, each patch from its owner,
    /// the other ranks the state without the patches' data).
    pub fn run_state(&self) -> RunState {
        self.state(false)
    }

    /// The state with this rank's patches' data only (the others' empty):
    /// what this rank writes of a checkpoint that every rank writes its part
    /// of. No communication; on one process, [`Simulation::run_state`].
    pub fn local_run_state(&self) -> RunState {
        self.state(true)
    }

    fn state(&self, local: bool) -> RunState {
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
                    boxes: l.boxes().to_vec(),
                    patches: patch_data(l, local),
                })
                .collect(),
            ale: self.ale.as_ref().map(|a| a.tally),
            first_failure: self.first_failure,
            coarsening: self.coarsening,
        }
    }

    /// Continue a run: put `state` into `self`, freshly built (without the
    /// look-ahead hierarchy) from the scene that wrote the state, up to its
    /// end time and outputs. On a run spread over ranks every rank calls it
    /// (the finer levels are rebuilt over the ranks as a regrid builds
    /// them) and `state` needs the data of this rank's patches only (as
    /// [`crate::distribution::DistributionMap::for_level`] assigns them);
    /// the others' may be empty.
    pub fn restore_state(self, state: &RunState) -> Result<Simulation, SolverError> {
        let mut sim = self;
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
        check_clock(state)?;
        let mut indicators = Vec::with_capacity(state.indicators.len());
        for (k, i) in state.indicators.iter().enumerate() {
            let field = TagField::from_name(&i.field)
                .ok_or_else(|| mismatch(format!("indicator {k}: unknown field {:?}", i.field)))?;
            if !(i.threshold > 0.0
                && i.threshold.is_finite()
                && i.epsilon > 0.0
                && i.epsilon.is_finite())
            {
                return Err(mismatch(format!(
                    "indicator {k}: threshold {} and epsilon {} must be > 0 and finite",
                    i.threshold, i.epsilon
                )));
            }
            indicators.push(Indicator {
                field,
                threshold: i.threshold,
                epsilon: i.epsilon,
                // Not steerable: the scene's.
                detector: sim.amr.indicators[k].detector,
                level_factor: sim.amr.indicators[k].level_factor,
            });
        }
        // The structure: finer levels built over the saved boxes exactly as a
        // regrid builds them (their data is overwritten below).
        let r = sim.hierarchy.ratio;
        {
            let ctx = RegridContext {
                materials: &sim.materials,
                rz: sim.geometry == crate::kernels::Geometry::Axisymmetric,
                carried: sim.carried,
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
                let domain = state.levels[0]
                    .boxes
                    .iter()
                    .fold(state.levels[0].boxes[0], |a, b| a.bounding(b))
                    .refine(r.pow(l as u32));
                check_nesting(l, &ls.boxes, &state.levels[l - 1].boxes, domain, r)?;
                levels[l - 1].fill_ghosts();
                let fine =
                    build_fine_level(&levels[l - 1], None, &ls.boxes, r, r.pow(l as u32), &ctx);
                levels.push(fine);
            }
            mark_leaves(levels, r, sim.amr.skip_covered);
        }
        let materials = sim.materials.len();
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
            let me = lv.comm().rank();
            let dist = lv.distribution().clone();
            for (k, ((p, w), d)) in lv
                .patches
                .iter_mut()
                .zip(&mut lv.work)
                .zip(&ls.patches)
                .enumerate()
                .filter(|(k, _)| dist.owns(me, *k))
            {
                restore_patch(p, d, materials, &format!("level {l}, patch {k}"))?;
                w.bc.interface
                    .impulse
                    .iter_mut()
                    .for_each(|q| *q = [0.0; 2]);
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

/// Whether the clock of a checkpoint is one a run can continue from: a
/// finite time ≥ 0 and steps, accumulators and drives that are numbers.
fn check_clock(state: &RunState) -> Result<(), SolverError> {
    let bad = |what: &str, v: f64| {
        mismatch(format!(
            "{what} = {v} in the checkpoint is not a state a run continues from"
        ))
    };
    if !(state.t >= 0.0 && state.t.is_finite()) {
        return Err(bad("t", state.t));
    }
    for (what, v) in [
        ("dt_last", state.dt_last),
        ("dt_next", state.dt_next),
        ("dt_stable", state.dt_stable),
    ] {
        if !(v >= 0.0) || v.is_nan() {
            return Err(bad(what, v));
        }
    }
    for (what, v) in [
        ("initial_energy", state.initial_energy),
        ("max_energy", state.max_energy),
        ("initial_mass", state.initial_mass),
        ("boundary_work", state.boundary_work),
        ("interface_work", state.interface_work),
    ] {
        if !v.is_finite() {
            return Err(bad(what, v));
        }
    }
    if let Some(d) = state.drive.iter().find(|d| d.is_infinite()) {
        return Err(bad("a boundary drive", *d));
    }
    Ok(())
}

/// Whether the patch boxes of level `l` (`boxes`) are properly nested in
/// those of level `l - 1` (`coarse`, refined by `r`): each non-empty and
/// inside the domain (`domain`, in level `l`'s index space), no two
/// overlapping, each one's coarse cells covered by the coarser level.
fn check_nesting(
    l: usize,
    boxes: &[IBox<2>],
    coarse: &[IBox<2>],
    domain: IBox<2>,
    r: i64,
) -> Result<(), SolverError> {
    let under = crate::boxes::BoxArray::new(coarse.to_vec());
    for (k, b) in boxes.iter().enumerate() {
        if b.is_empty() {
            return Err(mismatch(format!("level {l}, patch {k}: an empty box")));
        }
        if !domain.contains_box(b) {
            return Err(mismatch(format!(
                "level {l}, patch {k}: its box {b:?} reaches outside the mesh ({domain:?} at this level)"
            )));
        }
        if !under.covers(&b.coarsen(r)) {
            return Err(mismatch(format!(
                "level {l}, patch {k}: its box {b:?} is not inside level {}'s patches",
                l - 1
            )));
        }
        if let Some(q) = boxes[..k].iter().position(|o| o.intersects(b)) {
            return Err(mismatch(format!("level {l}: patches {q} and {k} overlap")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    const IMPACT: &str = include_str!("../../../inputs/paper/impact_2d.toml");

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

    /// A state restored over 2 and 3 ranks, each rank given the data of
    /// the patches it will own only: the serial run's end, bit for bit.
    #[test]
    fn a_state_restored_over_ranks_from_their_own_patches_ends_bit_identical() {
        use crate::comm::Comm;
        use crate::comm::threads::ThreadComm;
        use crate::distribution::DistributionMap;
        let set: Vec<String> = ["mesh.max_patch=4", "amr.max_patch=8", "time.t_end=8.0"]
            .map(String::from)
            .to_vec();
        let scene = crate::scene::load(IMPACT, &set).expect("scene");
        let mut whole = Simulation::from_scene(&scene).expect("build");
        run_to(&mut whole, 6);
        let state = whole.run_state();
        assert!(state.levels.len() > 1 && state.levels[1].boxes.len() > 1);
        run_to(&mut whole, 200);
        let want = whole.run_state();
        for ranks in [2, 3] {
            let got = ThreadComm::run(ranks, |c| {
                let mut mine = state.clone();
                for lv in &mut mine.levels {
                    let map = DistributionMap::for_level(&lv.boxes, ranks);
                    for (k, p) in lv.patches.iter_mut().enumerate() {
                        if !map.owns(c.rank(), k) {
                            *p = PatchData::default();
                        }
                    }
                }
                let mut sim =
                    Simulation::restore_on(&scene, &mine, Arc::new(c.clone())).expect("restore");
                run_to(&mut sim, 200);
                sim.run_state()
            });
            assert!(got[0] == want, "{ranks} ranks end elsewhere");
        }
        // A rank without the data of a patch it owns: every rank fails.
        let got = ThreadComm::run(2, |c| {
            let mut mine = state.clone();
            if c.rank() == 1 {
                for p in &mut mine.levels[0].patches {
                    *p = PatchData::default();
                }
            }
            Simulation::restore_on(&scene, &mine, Arc::new(c.clone())).map(|_| ())
        });
        assert!(got.iter().all(Result::is_err), "{got:?}");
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
        let text = include_str!("../../../inputs/verify/tension_strip.toml");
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
