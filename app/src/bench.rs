//! `spall bench`: grind time (wall ns per cell update) of the Lagrange step on
//! a gas scene and on the elastic-plastic impact, on 1 and 2 threads, and the
//! heap allocations per step (the step loop should make none); the same for
//! the 3D hexahedral block (one block of `--cells` cells, gas and
//! elastic-plastic; not yet a scene). Each figure is
//! the fastest of `--repeat` runs: on a shared machine the slower runs measure
//! the neighbours. Then the paper's AMR efficiency study: the 3-level impact
//! against the uniform mesh of its finest resolution, wall time, cell updates,
//! AMR overhead and the accuracy of max eps_p and the final length. With
//! `--ranks`, the distributed study instead ([`crate::bench_ranks`]).

use crate::alloc_count;
use crate::scenes;
use spall_solver::Simulation;
use spall_solver::kernels::hex::extent::Extent3;
use spall_solver::kernels::hex::lagrange::{Block, Face, Params};
use spall_solver::material::strength::PowerLaw;
use spall_solver::material::{EosModel, IdealGas, Linear, StrengthModel};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `spall bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Approximate number of cells per scene.
    #[arg(long, default_value_t = 100_000)]
    pub cells: usize,
    /// Timed cycles per measurement (after 5 warm-up cycles).
    #[arg(long, default_value_t = 40)]
    pub cycles: u64,
    /// Repetitions of each measurement; the fastest is reported (the others
    /// measure the machine's noise, not the code).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Extra scene overrides applied to every case (repeatable), e.g.
    /// `--set mesh.max_patch=64`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Thread counts to measure, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1usize, 2])]
    pub threads: Vec<usize>,
    /// Skip the AMR efficiency study (the paper's 3-level impact against the
    /// uniform mesh of its finest resolution, run to the end on one thread).
    #[arg(long)]
    pub skip_amr: bool,
    /// Skip the workbench cost study (the same run bare and under the steering
    /// loop with a TUI and a web client drawing at 20 Hz).
    #[arg(long)]
    pub skip_workbench: bool,
    /// Rank counts of the distributed study, comma separated (e.g. `1,2`):
    /// each case a whole run on every count (more than one under
    /// `mpirun --oversubscribe`), reporting speedup, grind time, AMR
    /// overhead, messages, bytes and time in MPI per rank and load
    /// imbalance per level. With it, only the distributed study runs.
    #[arg(long, value_delimiter = ',')]
    pub ranks: Vec<usize>,
    /// Cells per case of the memory study (peak resident memory per cell of
    /// gas, gas + Eulerian remap, elastic-plastic and Johnson-Cook scenes,
    /// each a fresh `spall run` process).
    #[arg(long, default_value_t = 1_000_000)]
    pub memory_cells: usize,
    /// Skip the memory study.
    #[arg(long)]
    pub skip_memory: bool,
}

struct Case {
    name: &'static str,
    scene: &'static str,
    /// Aspect ratio ny/nx of the mesh.
    aspect: f64,
    extra: &'static [&'static str],
}

const CASES: &[Case] = &[
    Case {
        // Every cell converges towards the axis, so every patch does the same
        // work (a Sedov blast would leave most cells idle at first).
        name: "gas: cylindrical Noh (ideal gas)",
        scene: "verify/noh.toml",
        aspect: 1.0,
        extra: &[
            "mesh.hi=[1.0,1.0]",
            "region=[{material='gas', radial_velocity=-1.0, energy=0.0}]",
            "boundary=[{side='x-', kind='wall'}, {side='y-', kind='wall'}]",
        ],
    },
    Case {
        // The same flow on a mesh returned to its initial position and
        // remapped after every Lagrange step: Lagrange + remap per cell update.
        // Walls all round, so every boundary node slides and the whole mesh
        // is Eulerian (a free outer face would carry its nodes inwards).
        name: "gas + Eulerian remap every step: cylindrical Noh",
        scene: "verify/noh.toml",
        aspect: 1.0,
        extra: &[
            "mesh.hi=[1.0,1.0]",
            "region=[{material='gas', radial_velocity=-1.0, energy=0.0}]",
            "boundary=[{side='x-', kind='wall'}, {side='y-', kind='wall'}, {side='x+', kind='wall'}, {side='y+', kind='wall'}]",
            "ale.enabled=true",
            "ale.mode='eulerian'",
        ],
    },
    Case {
        name: "elastic-plastic: aluminium impact",
        scene: "paper/impact_2d.toml",
        aspect: 3.0,
        extra: &["amr.max_levels=1"],
    },
];

/// One measurement.
struct Measured {
    cells: usize,
    wall: f64,
    cycles: u64,
    allocs: u64,
}

fn measure(case: &Case, args: &BenchArgs, threads: usize) -> Result<Measured, String> {
    let (cells, cycles) = (args.cells, args.cycles);
    let nx = ((cells as f64 / case.aspect).sqrt().round() as i64).max(2);
    let ny = ((nx as f64 * case.aspect).round() as i64).max(2);
    let text = scenes::find(case.scene)
        .ok_or("bundled scene missing")?
        .text;
    let mut set = vec![
        format!("mesh.cells=[{nx},{ny}]"),
        "time.t_end=1e6".to_string(),
    ];
    set.extend(case.extra.iter().map(|s| s.to_string()));
    set.extend(args.set.iter().cloned());
    let pool = thread_pool(threads)?;
    pool.install(|| {
        let mut sim = Simulation::from_text(text, &set).map_err(|e| e.to_string())?;
        for _ in 0..5 {
            sim.step().map_err(|e| e.to_string())?;
        }
        let a0 = alloc_count::allocations();
        let t0 = Instant::now();
        for _ in 0..cycles {
            sim.step().map_err(|e| e.to_string())?;
        }
        let wall = t0.elapsed().as_secs_f64();
        let allocs = alloc_count::allocations() - a0;
        Ok(Measured {
            cells: (nx * ny) as usize,
            wall,
            cycles,
            allocs,
        })
    })
}

/// [`measure_3d`] of the Eulerian case: a level of the one block, every
/// step followed by the remap (as a scene with `[ale]` mode "eulerian").
fn measure_eulerian_3d(
    ext: Extent3,
    make: impl Fn(Extent3) -> Block + Sync,
    args: &BenchArgs,
) -> Result<Measured, String> {
    use spall_solver::amr::hex_level::HexLevel;
    let prm = Params::SCENE_DEFAULTS;
    let ale = spall_solver::amr::remap::AleParams::eulerian(1, true);
    let mut level = HexLevel::single(ext, [Face::Wall; 6], |_, e, _| make(e));
    level.prepare_ale();
    let mut dt = 0.1 * level.blocks[0].initial_dt(prm.cfl);
    let mut remaps = 0u64;
    time_3d(ext, args, || {
        let lim = level.step(dt, &prm).map_err(|f| format!("{f:?}"))?;
        level
            .remap(&ale, remaps % 2 == 1)
            .map_err(|f| format!("remap: {f:?}"))?;
        remaps += 1;
        dt = lim.dt.min(1.1 * dt);
        Ok(())
    })
}

/// The 3D cases: a block of gas with a hot corner in a box of walls, the
/// same gas remapped back to its initial mesh after every step (a level of
/// one block, `kernels::hex::remap`), and an aluminium block (power-law
/// hardening) whose corner is set moving: (name, solid, Eulerian).
const CASES_3D: &[(&str, bool, bool)] = &[
    ("3D gas: hex block, hot corner", false, false),
    ("3D gas + Eulerian remap every step", false, true),
    ("3D elastic-plastic: hex block", true, false),
];

/// One measurement of a 3D case: a cube of about `args.cells` cells, 5
/// warm-up steps, then `args.cycles` timed ones.
fn measure_3d(
    solid: bool,
    eulerian: bool,
    args: &BenchArgs,
    threads: usize,
) -> Result<Measured, String> {
    let n = ((args.cells as f64).cbrt().round() as usize).max(2);
    let ext = Extent3 {
        nx: n,
        ny: n,
        nz: n,
        ng: if eulerian {
            spall_solver::kernels::hex::remap::ALE_GHOSTS
        } else {
            2
        },
    };
    let prm = Params::SCENE_DEFAULTS;
    let (eos, strength) = if solid {
        (
            EosModel::Linear(Linear {
                k: 0.752,
                rho0: 2.7,
            }),
            StrengthModel::PowerLaw(PowerLaw {
                g: 0.248,
                a: 0.0046,
                b: 0.008,
                c: 0.1,
            }),
        )
    } else {
        (
            EosModel::IdealGas(IdealGas { gamma: 1.4 }),
            StrengthModel::Fluid,
        )
    };
    let pool = thread_pool(threads)?;
    let make = move |ext: Extent3| {
        Block::uniform_box(
            ext,
            [0.0; 3],
            [1.0; 3],
            [Face::Wall; 6],
            eos,
            strength,
            |x| {
                let hot = x.iter().all(|&c| c < 0.3);
                if solid {
                    let u = if hot { 0.02 } else { 0.0 };
                    (2.7, 0.0, [u, -u, 0.5 * u])
                } else {
                    (1.0, if hot { 2.5 } else { 0.25 }, [0.0; 3])
                }
            },
        )
    };
    if eulerian {
        return pool.install(|| measure_eulerian_3d(ext, make, args));
    }
    pool.install(|| {
        let mut b = make(ext);
        let mut dt = 0.1 * b.initial_dt(prm.cfl);
        time_3d(ext, args, || {
            let lim = b.step(dt, &prm).map_err(|f| format!("{f:?}"))?;
            dt = lim.dt.min(1.1 * dt);
            Ok(())
        })
    })
}

/// The 3D hierarchy case: the hot-corner gas on a base cube of N³ cells
/// with a static patch over its middle third at ratio 3, subcycled
/// (`amr::hex_hierarchy`), N³ + 3 N³ cell updates per base step for about
/// `args.cells`; `cells` of the result counts the updates of a base step.
/// Prints the share of the wall time in the interlevel operations (the
/// interface drive, reflux and eq. 21).
fn measure_amr_3d(args: &BenchArgs, threads: usize) -> Result<Measured, String> {
    use spall_solver::amr::hex_hierarchy::HexHierarchy;
    use spall_solver::amr::hex_level::HexLevel;
    use spall_solver::boxes::IBox;
    use spall_solver::comm::Serial;
    use spall_solver::kernels::hex::lagrange::{HexMaterial, Placement};
    use std::sync::Arc;
    let n = (((args.cells as f64) / 4.0).cbrt() / 3.0).round().max(1.0) as i64 * 3;
    let prm = Params::SCENE_DEFAULTS;
    let gas = HexMaterial::new(
        EosModel::IdealGas(IdealGas { gamma: 1.4 }),
        StrengthModel::Fluid,
    );
    let pool = thread_pool(threads)?;
    pool.install(|| {
        let level = |shape: i64, boxes: Vec<IBox<3>>| {
            let make = |place: Placement, ext: Extent3, f: [Face; 6]| {
                Block::materials_box_in(place, ext, [0.0; 3], [1.0; 3], f, vec![gas], |_, x| {
                    let hot = x.iter().all(|&c| c < 0.45);
                    (0, 1.0, if hot { 2.5 } else { 0.25 }, [0.0; 3])
                })
            };
            let cells = IBox::new([0; 3], [shape - 1; 3]);
            HexLevel::new(cells, boxes, [Face::Wall; 6], 2, Arc::new(Serial), make)
        };
        let coarse = level(n, vec![IBox::new([0; 3], [n - 1; 3])]);
        let third = n / 3;
        let patch = IBox::new([3 * third; 3], [6 * third - 1; 3]);
        let fine = level(3 * n, patch.chop([3 * 42; 3]));
        let mut h = HexHierarchy::new(vec![coarse, fine], 3, true).map_err(|e| e.to_string())?;
        let mut dt = 0.1 * h.initial_dt(prm.cfl);
        let updates = h.levels()[0].num_cells() + 3 * h.levels()[1].num_cells();
        // The interlevel time of the timed steps (after time_3d's 5
        // warm-up calls).
        let (mut interlevel, mut calls) = (0.0, 0u64);
        let ext = Extent3 {
            nx: updates as usize,
            ny: 1,
            nz: 1,
            ng: 0,
        };
        let m = time_3d(ext, args, || {
            let o = h.step(dt, &prm).map_err(|f| format!("{f:?}"))?;
            if calls >= 5 {
                interlevel += o.interlevel.as_secs_f64();
            }
            calls += 1;
            dt = o.stable.min(1.1 * dt);
            Ok(())
        })?;
        eprintln!(
            "note: 3D AMR on {threads} thread(s): {:.1}% of the wall time in the interlevel operations",
            100.0 * interlevel / m.wall
        );
        Ok(m)
    })
}

/// A pool of `threads` threads for one measurement.
fn thread_pool(threads: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())
}

/// Time a 3D case of `ext`: 5 warm-up calls of `step`, then `args.cycles`
/// timed ones, counting the allocations they make.
fn time_3d(
    ext: Extent3,
    args: &BenchArgs,
    mut step: impl FnMut() -> Result<(), String>,
) -> Result<Measured, String> {
    for _ in 0..5 {
        step()?;
    }
    let a0 = alloc_count::allocations();
    let t0 = Instant::now();
    for _ in 0..args.cycles {
        step()?;
    }
    let wall = t0.elapsed().as_secs_f64();
    Ok(Measured {
        cells: ext.interior_cells(),
        wall,
        cycles: args.cycles,
        allocs: alloc_count::allocations() - a0,
    })
}

/// One whole run of the AMR study.
struct Study {
    wall: f64,
    overhead: f64,
    zone_cycles: u64,
    eps_p: f64,
    tip: f64,
}

fn study_run(set: &[&str]) -> Result<Study, String> {
    let text = scenes::find("paper/impact_2d.toml")
        .ok_or("bundled scene missing")?
        .text;
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let pool = thread_pool(1)?;
    pool.install(|| {
        let t0 = Instant::now();
        let mut sim = Simulation::from_text(text, &set).map_err(|e| e.to_string())?;
        while !sim.finished() {
            sim.step().map_err(|e| e.to_string())?;
        }
        let wall = t0.elapsed().as_secs_f64();
        let t = sim.timers();
        let tip = sim
            .probe_columns()
            .iter()
            .position(|c| c == "tip.y")
            .map_or(f64::NAN, |k| sim.probe_values()[k]);
        Ok(Study {
            wall,
            overhead: (t.regrid + t.interlevel).as_secs_f64(),
            zone_cycles: sim.zone_cycles(),
            eps_p: sim.maxima().eps_p,
            tip,
        })
    })
}

/// The paper's efficiency study (§6): wall time, cell updates, AMR overhead
/// and accuracy of the 3-level run against the uniform 36x108 mesh.
fn amr_study(repeat: usize) -> Result<(), String> {
    // The two runs alternate (and swap order every repetition) so that a
    // drift in the machine's speed reaches both alike; the ratio of each
    // pair is reported beside the ratio of the fastest runs.
    let uniform = ["mesh.cells=[36,108]", "amr.max_levels=1"];
    let mut pairs: Vec<(Study, Study)> = Vec::new();
    for k in 0..repeat.max(1) {
        let (amr, uni) = if k % 2 == 0 {
            let a = study_run(&[])?;
            (a, study_run(&uniform)?)
        } else {
            let u = study_run(&uniform)?;
            (study_run(&[])?, u)
        };
        pairs.push((amr, uni));
    }
    let fastest = |pick: fn(&(Study, Study)) -> &Study| {
        pairs
            .iter()
            .map(pick)
            .min_by(|a, b| a.wall.total_cmp(&b.wall))
            .ok_or_else(|| "no measurement".to_string())
    };
    let amr = fastest(|p| &p.0)?;
    let uni = fastest(|p| &p.1)?;
    println!();
    println!("AMR efficiency study: paper/impact_2d.toml to 30 us, 1 thread");
    println!(
        "{:28} {:>8} {:>12} {:>10} {:>8} {:>8}",
        "run (fastest)", "wall_s", "zone_cycles", "overhead", "eps_p", "length"
    );
    for (name, s) in [("3 levels from 4x12", amr), ("uniform 36x108", uni)] {
        println!(
            "{:28} {:>8.3} {:>12} {:>9.1}% {:>8.4} {:>8.4}",
            name,
            s.wall,
            s.zone_cycles,
            100.0 * s.overhead / s.wall,
            s.eps_p,
            s.tip
        );
    }
    let mut ratios: Vec<f64> = pairs.iter().map(|(a, u)| a.wall / u.wall).collect();
    ratios.sort_by(f64::total_cmp);
    let n = ratios.len();
    let median = 0.5 * (ratios[(n - 1) / 2] + ratios[n / 2]);
    println!(
        "AMR / uniform: wall {:.3} (fastest runs; pairs {:.3} .. {:.3}, median {:.3}), \
         cell updates {:.3}; max eps_p {:+.2}%, length {:+.2}%",
        amr.wall / uni.wall,
        ratios[0],
        ratios[n - 1],
        median,
        amr.zone_cycles as f64 / uni.zone_cycles as f64,
        100.0 * (amr.eps_p / uni.eps_p - 1.0),
        100.0 * (amr.tip / uni.tip - 1.0)
    );
    Ok(())
}

/// One run of the workbench study: paper/impact_2d.toml to 30 us on one
/// thread, bare (`steer = false`) or under the steering loop (publishing a
/// field view with every snapshot) while another thread renders the TUI with
/// its εp field view into an off-screen terminal and serialises the web
/// status, patches, history and mesh at 20 Hz. Returns the wall time.
fn workbench_run(steer: bool) -> Result<f64, String> {
    use crate::steer::{self, LoopConfig, NoObserver, Steer};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let text = scenes::find("paper/impact_2d.toml")
        .ok_or("bundled scene missing")?
        .text;
    let pool = thread_pool(1)?;
    let mut sim = Simulation::from_text(text, &[]).map_err(|e| e.to_string())?;
    if !steer {
        return pool.install(|| {
            let t0 = Instant::now();
            while !sim.finished() {
                sim.step().map_err(|e| e.to_string())?;
            }
            Ok(t0.elapsed().as_secs_f64())
        });
    }
    let (handle, commands, snapshots, mut watch) = steer::channels("bench");
    let done = Arc::new(AtomicBool::new(false));
    let ui = {
        let done = done.clone();
        std::thread::spawn(move || {
            let backend = ratatui::backend::TestBackend::new(120, 40);
            let mut term = ratatui::Terminal::new(backend).unwrap_or_else(|e| match e {});
            let mut app = crate::tui::App::new(watch.borrow_and_update().clone());
            app.mode = crate::fieldmap::Mode::EpsP;
            let mut frames = 0usize;
            while !done.load(Ordering::SeqCst) {
                app.snap = watch.borrow_and_update().clone();
                if term.draw(|f| crate::tui::draw(f, &app)).is_ok() {
                    frames += 1;
                }
                let status = crate::web::status_json(&app.snap).to_string();
                let patches = serde_json::to_string(&app.snap.boxes).unwrap_or_default();
                let history = crate::web::history_json(&app.snap).to_string();
                let mesh = app.snap.view.as_ref().and_then(|v| {
                    crate::web::mesh_json(
                        &app.snap,
                        v,
                        spall_solver::diagnostics::view::Colouring::Field(
                            spall_solver::diagnostics::view::ViewField::EpsP,
                        ),
                    )
                    .ok()
                });
                std::hint::black_box((status, patches, history, mesh));
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            frames
        })
    };
    let stop = AtomicBool::new(false);
    let sim_ref = &mut sim;
    let stop_ref = &stop;
    let wall = pool.install(move || {
        let t0 = Instant::now();
        let cfg = LoopConfig {
            view_budget: Some(steer::VIEW_BUDGET),
            ..LoopConfig::default()
        };
        let mut s = Steer::new(sim_ref, cfg, snapshots);
        let end = s.run(&commands, stop_ref, &mut NoObserver);
        (t0.elapsed().as_secs_f64(), end)
    });
    done.store(true, Ordering::SeqCst);
    drop(handle);
    let frames = ui
        .join()
        .map_err(|_| "the UI thread panicked".to_string())?;
    match wall.1 {
        steer::LoopEnd::Completed if frames > 0 => Ok(wall.0),
        steer::LoopEnd::Completed => Err("the UI drew no frame".into()),
        other => Err(format!("the steered run ended with {other:?}")),
    }
}

/// The workbench's cost: the same run bare and steered (best of `repeat`).
fn workbench_study(repeat: usize) -> Result<(), String> {
    let best = |steer: bool| -> Result<f64, String> {
        let mut best = f64::INFINITY;
        for _ in 0..repeat.max(1) {
            best = best.min(workbench_run(steer)?);
        }
        Ok(best)
    };
    let bare = best(false)?;
    let steered = best(true)?;
    // What one field view costs on a large mesh (one level, one thread).
    let text = scenes::find("paper/impact_2d.toml")
        .ok_or("bundled scene missing")?
        .text;
    let big = [
        "mesh.cells=[120,360]".to_string(),
        "amr.max_levels=1".to_string(),
    ];
    let pool = thread_pool(1)?;
    let (cells, view_s) = pool.install(|| -> Result<(usize, f64), String> {
        let mut sim = Simulation::from_text(text, &big).map_err(|e| e.to_string())?;
        for _ in 0..5 {
            sim.step().map_err(|e| e.to_string())?;
        }
        let mut best = f64::INFINITY;
        let mut cells = 0;
        for _ in 0..repeat.max(1) {
            let t0 = Instant::now();
            let v = sim.field_view(crate::steer::VIEW_BUDGET);
            best = best.min(t0.elapsed().as_secs_f64());
            cells = v.map_or(0, |v| v.cells.len());
        }
        Ok((cells, best))
    })?;
    println!();
    println!(
        "Workbench cost: paper/impact_2d.toml to 30 us, 1 solver thread; TUI field view + web status, history and mesh at 20 Hz"
    );
    println!(
        "bare loop {bare:.3} s, steered {steered:.3} s: {:+.1}% (target <= 5%)",
        100.0 * (steered / bare - 1.0)
    );
    println!(
        "a field view of {cells} cells takes {:.2} ms; while a run steps the loop builds one at most every max(50 ms, {:.0} x that)",
        1e3 * view_s,
        1.0 / crate::steer::VIEW_SHARE
    );
    Ok(())
}

/// Run the benchmark and print the table.
pub fn bench(args: &BenchArgs) -> ExitCode {
    if !args.ranks.is_empty() {
        let scratch =
            std::env::temp_dir().join(format!("spall-bench-ranks-{}", std::process::id()));
        let r = crate::bench_ranks::ranks_study(&args.ranks, args.repeat, &args.set, &scratch);
        let _ = std::fs::remove_dir_all(&scratch);
        return match r {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: distributed study: {e}");
                ExitCode::from(3)
            }
        };
    }
    println!(
        "{:36} {:>8} {:>7} {:>6} {:>8} {:>10} {:>8} {:>12}",
        "case", "cells", "threads", "cycles", "wall_s", "grind_ns", "speedup", "allocs/step"
    );
    type Measure<'a> = Box<dyn Fn(usize) -> Result<Measured, String> + 'a>;
    let mut all: Vec<(&str, Measure)> = CASES
        .iter()
        .map(|case| {
            (
                case.name,
                Box::new(move |t| measure(case, args, t)) as Measure,
            )
        })
        .collect();
    for &(name, solid, eulerian) in CASES_3D {
        all.push((
            name,
            Box::new(move |t| measure_3d(solid, eulerian, args, t)),
        ));
    }
    all.push((
        "3D gas, 2 levels: static patch",
        Box::new(move |t| measure_amr_3d(args, t)),
    ));
    for (name, run) in &all {
        let mut base = None;
        for &t in &args.threads {
            let mut best: Option<Measured> = None;
            for _ in 0..args.repeat.max(1) {
                match run(t) {
                    Ok(m) => {
                        if best.as_ref().is_none_or(|b| m.wall < b.wall) {
                            best = Some(m);
                        }
                    }
                    Err(e) => {
                        eprintln!("error: {name}: {e}");
                        return ExitCode::from(3);
                    }
                }
            }
            match best.ok_or("no measurement".to_string()) {
                Ok(m) => {
                    let grind = m.wall * 1e9 / (m.cells as f64 * m.cycles as f64);
                    let speedup = base.map_or(1.0, |b: f64| b / grind);
                    if base.is_none() {
                        base = Some(grind);
                    }
                    println!(
                        "{:36} {:>8} {:>7} {:>6} {:>8.3} {:>10.1} {:>8.2} {:>12.1}",
                        name,
                        m.cells,
                        t,
                        m.cycles,
                        m.wall,
                        grind,
                        speedup,
                        m.allocs as f64 / m.cycles as f64
                    );
                }
                Err(e) => {
                    eprintln!("error: {name}: {e}");
                    return ExitCode::from(3);
                }
            }
        }
    }
    if !args.skip_amr
        && let Err(e) = amr_study(args.repeat)
    {
        eprintln!("error: AMR study: {e}");
        return ExitCode::from(3);
    }
    if !args.skip_workbench
        && let Err(e) = workbench_study(args.repeat)
    {
        eprintln!("error: workbench study: {e}");
        return ExitCode::from(3);
    }
    if !args.skip_memory {
        let scratch =
            std::env::temp_dir().join(format!("spall-bench-memory-{}", std::process::id()));
        let r = crate::bench_memory::memory_study(args.memory_cells, &scratch);
        let _ = std::fs::remove_dir_all(&scratch);
        if let Err(e) = r {
            eprintln!("error: memory study: {e}");
            return ExitCode::from(3);
        }
    }
    ExitCode::SUCCESS
}
