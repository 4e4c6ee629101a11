//! `spall bench --ranks 1,2,...`: the distributed study. Each case runs
//! as a whole `spall run` on every rank count asked for (one rank as a plain
//! process, more under `mpirun -n N --oversubscribe`, `--threads 1` per
//! rank), the rank counts alternating and their order reversed every
//! repetition so that a drift in the machine's speed reaches all alike. The
//! figures come from each run's `summary.json`: wall time and step time per
//! cell update, the speedup over one rank (of the fastest runs, and the
//! range over the repetitions), the AMR overhead, and from its
//! `distribution` block the messages, bytes and time in MPI per rank and the
//! load imbalance per level. Every run of a case must take the same cycles
//! and write the same `cells.csv` as the first (the study checks it), so a
//! speedup is never bought with a different answer.

use std::path::{Path, PathBuf};
use std::process::Command;

/// One case of the study: a bundled scene and its overrides.
struct RankCase {
    name: &'static str,
    scene: &'static str,
    set: &'static [&'static str],
}

/// The two targets: the elastic–plastic impact on one level at
/// 250 000 cells (the Lagrange step), and the 3-level impact at a 4× finer
/// base, whose small patches are plentiful enough to spread.
const RANK_CASES: &[RankCase] = &[
    RankCase {
        name: "elastic-plastic impact, 289x866 one level, 60 cycles",
        scene: "paper/impact_2d.toml",
        set: &[
            "mesh.cells=[289,866]",
            "amr.max_levels=1",
            "time.max_cycles=60",
        ],
    },
    RankCase {
        name: "3-level impact, 16x48 base, 8-cell patches, to 10 us",
        scene: "paper/impact_2d.toml",
        set: &["mesh.cells=[16,48]", "mesh.max_patch=8", "time.t_end=10.0"],
    },
];

/// What one run reported.
struct RankRun {
    wall: f64,
    /// Lagrange + remap + regrid + interlevel (no setup, no output).
    step: f64,
    amr: f64,
    zone_cycles: f64,
    /// Per rank: (messages, bytes) per step and seconds in MPI.
    comm: Vec<(f64, f64, f64)>,
    imbalance: Vec<f64>,
}

/// What every run of a case must give alike: its cycles and `cells.csv`.
#[derive(PartialEq)]
struct Answer {
    cycles: u64,
    cells: Vec<u8>,
}

/// The command that runs `spall run` on `n` ranks.
fn launcher(n: usize, exe: &Path) -> Command {
    if n == 1 {
        return Command::new(exe);
    }
    let mut c = Command::new("mpirun");
    c.args(["-n", &n.to_string(), "--oversubscribe"]).arg(exe);
    c
}

fn one_run(
    case: &RankCase,
    n: usize,
    extra: &[String],
    out: &Path,
) -> Result<(RankRun, Answer), String> {
    let exe = std::env::current_exe().map_err(|e| format!("where is spall: {e}"))?;
    let _ = std::fs::remove_dir_all(out);
    let scene = crate::scenes::find(case.scene).ok_or("bundled scene missing")?;
    let mut cmd = launcher(n, &exe);
    cmd.args(["run", scene.path, "--headless", "--threads", "1", "--out"])
        .arg(out);
    for s in case
        .set
        .iter()
        .copied()
        .chain(extra.iter().map(String::as_str))
    {
        cmd.args(["--set", s]);
    }
    let o = cmd.output().map_err(|e| {
        if n > 1 {
            format!("cannot start mpirun ({e}): install OpenMPI (openmpi-bin)")
        } else {
            format!("cannot start {}: {e}", exe.display())
        }
    })?;
    if !o.status.success() {
        return Err(format!(
            "{n} rank(s) ended with {}: {}",
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    let read =
        |f: &str| std::fs::read(out.join(f)).map_err(|e| format!("{}: {e}", out.join(f).display()));
    let s: serde_json::Value =
        serde_json::from_slice(&read("summary.json")?).map_err(|e| format!("summary.json: {e}"))?;
    if s["ranks"].as_u64() != Some(n as u64) {
        return Err(format!(
            "asked for {n} ranks, the run reports {} (is spall built with MPI, and against this mpirun?)",
            s["ranks"]
        ));
    }
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let t = &s["timers"];
    let amr = f(&t["regrid_s"]) + f(&t["interlevel_s"]);
    let d = &s["distribution"];
    let comm = d["comm"].as_array().map_or_else(Vec::new, |ranks| {
        ranks
            .iter()
            .map(|r| {
                (
                    f(&r["messages_per_step"]),
                    f(&r["bytes_per_step"]),
                    f(&r["comm_s"]),
                )
            })
            .collect()
    });
    let imbalance = d["imbalance"]
        .as_array()
        .map_or_else(Vec::new, |v| v.iter().map(f).collect());
    let run = RankRun {
        wall: f(&s["wall_s"]),
        step: f(&t["lagrange_s"]) + f(&t["remap_s"]) + amr,
        amr,
        zone_cycles: f(&s["zone_cycles"]),
        comm,
        imbalance,
    };
    let answer = Answer {
        cycles: s["cycles"].as_u64().unwrap_or(0),
        cells: read("cells.csv")?,
    };
    Ok((run, answer))
}

/// The fastest run by wall time.
fn fastest(runs: &[RankRun]) -> Option<&RankRun> {
    runs.iter().min_by(|a, b| a.wall.total_cmp(&b.wall))
}

/// Run the distributed study on one rank (the base of the speedups) and
/// the other counts of `ranks`, `repeat` times each, with the extra
/// overrides `extra` on every case. Runs go to `scratch/<case>/<ranks>`.
pub fn ranks_study(
    ranks: &[usize],
    repeat: usize,
    extra: &[String],
    scratch: &Path,
) -> Result<(), String> {
    let mut counts = vec![1usize];
    for &n in ranks {
        if n > 1 && !counts.contains(&n) {
            counts.push(n);
        }
    }
    if counts.iter().any(|&n| n > 1) && !cfg!(feature = "mpi") {
        return Err(
            "this spall was built without MPI (--no-default-features): only --ranks 1".into(),
        );
    }
    println!(
        "Distributed study: every run a whole `spall run --threads 1` per rank, {} repetition(s), rank counts alternating",
        repeat.max(1)
    );
    for (c, case) in RANK_CASES.iter().enumerate() {
        let mut runs: Vec<Vec<RankRun>> = counts.iter().map(|_| Vec::new()).collect();
        // The first run's answer, which every other run must give.
        let mut answer: Option<Answer> = None;
        for k in 0..repeat.max(1) {
            let order: Vec<usize> = if k % 2 == 0 {
                (0..counts.len()).collect()
            } else {
                (0..counts.len()).rev().collect()
            };
            for i in order {
                let out: PathBuf = scratch
                    .join(format!("case{c}"))
                    .join(format!("p{}", counts[i]));
                let (r, got) = one_run(case, counts[i], extra, &out)
                    .map_err(|e| format!("{}: {e}", case.name))?;
                match &answer {
                    Some(a) if *a != got => {
                        return Err(format!(
                            "{}: the run on {} ranks ({} cycles) differs from the others' \
                             (cycles or cells.csv)",
                            case.name, counts[i], got.cycles
                        ));
                    }
                    Some(_) => {}
                    None => answer = Some(got),
                }
                runs[i].push(r);
            }
        }
        print_case(case, &counts, &runs)?;
    }
    Ok(())
}

fn print_case(case: &RankCase, counts: &[usize], runs: &[Vec<RankRun>]) -> Result<(), String> {
    let base = fastest(&runs[0]).ok_or("no one-rank run")?;
    println!();
    println!("{} ({})", case.name, case.scene);
    println!(
        "{:>5} {:>8} {:>8} {:>9} {:>9} {:>8} {:>16} {:>8} {:>11} {:>11} {:>7}  imbalance per level",
        "ranks",
        "wall_s",
        "step_s",
        "grind_ns",
        "step_ns",
        "speedup",
        "(runs)",
        "amr_%",
        "msgs/step",
        "kB/step",
        "mpi_%"
    );
    for (i, &n) in counts.iter().enumerate() {
        let best = fastest(&runs[i]).ok_or("no run")?;
        // Each repetition's ratio against the one-rank run of the same
        // repetition (the runs next to each other in time).
        let pairs: Vec<f64> = runs[0]
            .iter()
            .zip(&runs[i])
            .map(|(one, r)| one.wall / r.wall)
            .collect();
        let (lo, hi) = pairs
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        // The busiest rank's traffic and the most time any rank spent in MPI.
        let most = |k: fn(&(f64, f64, f64)) -> f64| best.comm.iter().map(k).fold(0.0f64, f64::max);
        let imbalance: Vec<String> = best.imbalance.iter().map(|x| format!("{x:.2}")).collect();
        println!(
            "{:>5} {:>8.3} {:>8.3} {:>9.1} {:>9.1} {:>8.2} {:>16} {:>7.1}% {:>11.0} {:>11.1} {:>6.1}%  {}",
            n,
            best.wall,
            best.step,
            best.wall * 1e9 / best.zone_cycles,
            best.step * 1e9 / best.zone_cycles,
            base.wall / best.wall,
            format!("{lo:.2}..{hi:.2}"),
            100.0 * best.amr / best.step,
            most(|c| c.0),
            most(|c| c.1) / 1e3,
            100.0 * most(|c| c.2) / best.wall,
            if n == 1 {
                "-".to_string()
            } else {
                imbalance.join(" ")
            }
        );
    }
    Ok(())
}
