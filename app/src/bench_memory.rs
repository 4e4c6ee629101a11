//! `spall bench`'s memory study: the peak resident memory per cell of the
//! four kinds of 2D scene the targets name (gas Lagrange, gas with the
//! Eulerian remap, elastic–plastic, elastic–plastic with Johnson–Cook
//! damage) at about `--memory-cells` cells on one level.
//!
//! Each case is a whole `spall run --headless --threads 1` child process of
//! a few cycles, run as `spall study` runs its variants (its log in
//! `run.log`), outputs included (so the end-of-run tables' writer counts
//! too), and its figure is the `peak_rss_mb` (`VmHWM`) its `summary.json`
//! reports: a fresh process per case, so no case inherits another's peak.
//! The same case on a 16 × 16 mesh gives the process's fixed part (code,
//! thread stacks, tables); the marginal figure is the difference over the
//! difference in cells, what a further cell costs. Each case runs twice:
//! as the scene is, and lean (`memory.lean = true`: the corrector
//! recomputes the step's viscous and hourglass forces instead of keeping
//! them; the same results bit for bit).

use crate::study::exec::{Job, run_one};
use crate::study::measure::RunOutput;
use std::path::Path;

/// One case: its name, bundled scene, aspect ratio ny/nx, overrides, and
/// the target (bytes per cell of peak resident memory at 10⁶ cells).
struct MemCase {
    name: &'static str,
    scene: &'static str,
    aspect: f64,
    set: &'static [&'static str],
    target: f64,
}

const JOHNSON_COOK: &str =
    "material.0.failure={kind='johnson_cook', d1=0.13, d2=0.13, d3=-1.5, d4=0.011, d5=0.0}";

const CASES: &[MemCase] = &[
    MemCase {
        name: "gas Lagrange (Noh)",
        scene: "verify/noh.toml",
        aspect: 1.0,
        set: &[
            "mesh.hi=[1.0,1.0]",
            "region=[{material='gas', radial_velocity=-1.0, energy=0.0}]",
            "boundary=[{side='x-', kind='wall'}, {side='y-', kind='wall'}]",
        ],
        target: 250.0,
    },
    MemCase {
        name: "gas + Eulerian remap (Noh)",
        scene: "verify/noh.toml",
        aspect: 1.0,
        set: &[
            "mesh.hi=[1.0,1.0]",
            "region=[{material='gas', radial_velocity=-1.0, energy=0.0}]",
            "boundary=[{side='x-', kind='wall'}, {side='y-', kind='wall'}, {side='x+', kind='wall'}, {side='y+', kind='wall'}]",
            "ale.enabled=true",
            "ale.mode='eulerian'",
        ],
        target: 350.0,
    },
    MemCase {
        name: "elastic-plastic (impact)",
        scene: "paper/impact_2d.toml",
        aspect: 3.0,
        set: &["amr.max_levels=1"],
        target: 400.0,
    },
    MemCase {
        name: "elastic-plastic + JC damage",
        scene: "paper/impact_2d.toml",
        aspect: 3.0,
        set: &["amr.max_levels=1", JOHNSON_COOK],
        target: 450.0,
    },
];

/// Cells and peak resident memory (MB) of one run of `case` on about
/// `cells` cells, lean or not, in the folder `out` (as a study runs its
/// variants).
fn one(case: &MemCase, cells: usize, lean: bool, out: &Path) -> Result<(f64, f64), String> {
    let exe = std::env::current_exe().map_err(|e| format!("where is spall: {e}"))?;
    let nx = ((cells as f64 / case.aspect).sqrt().round() as i64).max(2);
    let ny = ((nx as f64 * case.aspect).round() as i64).max(2);
    let mut sets: Vec<String> = case.set.iter().map(|s| s.to_string()).collect();
    sets.extend([
        format!("mesh.cells=[{nx},{ny}]"),
        "time.t_end=1e6".into(),
        "time.max_cycles=3".into(),
        format!("memory.lean={lean}"),
    ]);
    let job = Job {
        label: case.name.into(),
        dir: out.to_path_buf(),
        sets,
        weight: 1.0,
    };
    let ended = run_one(&exe, case.scene, Some(1), &job);
    if let Some(p) = ended.problem {
        return Err(format!("{}: {p}", case.name));
    }
    let run = RunOutput::read(out, false)?;
    let rss = run
        .figure(&["peak_rss_mb"])
        .ok_or_else(|| format!("{}: no peak_rss_mb (is /proc readable?)", case.name))?;
    let n = run
        .figure(&["cells", "max"])
        .ok_or_else(|| format!("{}: no cells.max in its summary", case.name))?;
    Ok((n, rss))
}

/// Run the memory study at about `cells` cells per case (scratch files in
/// `scratch`) and print its table.
pub fn memory_study(cells: usize, scratch: &Path) -> Result<(), String> {
    println!();
    println!(
        "Memory: peak resident memory per cell, 2D, one level, about {cells} cells, 1 thread, \
         3 cycles and the end-of-run outputs"
    );
    println!(
        "{:34} {:>9} {:>9} {:>9} {:>10} {:>8}",
        "case", "cells", "peak_MB", "B/cell", "marginal", "target"
    );
    for (k, case) in CASES.iter().enumerate() {
        for lean in [false, true] {
            let tag = if lean { "_lean" } else { "" };
            let (n0, r0) = one(case, 256, lean, &scratch.join(format!("m{k}{tag}_small")))?;
            let (n, r) = one(case, cells, lean, &scratch.join(format!("m{k}{tag}")))?;
            let mb = 1024.0 * 1024.0;
            let per = r * mb / n;
            let marginal = (r - r0) * mb / (n - n0).max(1.0);
            let name = format!("{}{}", case.name, if lean { ", lean" } else { "" });
            println!(
                "{:34} {:>9} {:>9.1} {:>9.0} {:>10.0} {:>8.0}{}",
                name,
                n,
                r,
                per,
                marginal,
                case.target,
                if per <= case.target { "" } else { "  (above)" }
            );
        }
    }
    Ok(())
}
