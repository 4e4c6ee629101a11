//! Distributed runs under `mpirun` (OpenMPI): 1, 2 and 3 ranks give the
//! serial run's history.csv, cells.csv and nodes.csv byte for byte on the
//! scenes that exercise each distributed path (ghost exchange, coarse-fine
//! transfers, regrid, the ALE remap on a hierarchy, failure and fragments);
//! a checkpoint every rank of a 2-rank run writes its part of continues on
//! 3 ranks and on one process bit-identically; field dumps written by every
//! rank hold the serial dump's cells; a
//! numerical failure in a patch of rank 1 stops every rank with exit
//! 3 and the place; a bad scene exits 2 on every rank without a hang; the
//! web API steers a 2-rank run as it steers one process; rank 0's Rerun
//! recording holds every rank's patches; a rank killed mid-run ends the job
//! within seconds; Ctrl-C stops every rank with the files written; ranks and
//! threads combine; `spall bench --ranks 1,2` runs and reports; a 3D scene
//! cut into blocks gives the serial files on 1, 2 and 3 ranks, and its
//! checkpoint from 2 ranks continues on 3 and on one process.
//!
//! Every case splits its levels into several patches (`mesh.max_patch`,
//! `amr.max_patch`), so every rank owns some. Each `mpirun` is bounded by
//! `timeout`, so a rank left waiting fails the test instead of hanging it.

#![cfg(feature = "mpi")]

mod common;

use common::http::{Server, agent, get, ok, status, wait_status};
use common::{assert_ok, checkpoints, inputs, spall, summary, tmp};
use std::path::Path;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// `timeout 300 PROGRAM ARGS` with the environment `mpirun` needs here:
/// allowed as root, and each launch its own session folder (mpiruns started
/// at the same time, as the tests run in parallel, race to create a shared
/// one).
fn bounded_with_mpi_env(program: &str, args: &[&str]) -> Command {
    static LAUNCH: AtomicUsize = AtomicUsize::new(0);
    let session = tmp(&format!(
        "ompi-session-{}",
        LAUNCH.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&session).expect("a session folder");
    let mut cmd = Command::new("timeout");
    cmd.arg("300")
        .arg(program)
        .args(args)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_orte_tmpdir_base", &session);
    cmd
}

/// `timeout 300 mpirun -n N --oversubscribe PROGRAM ARGS`, as root if need be.
fn mpirun_program(n: usize, program: &str, args: &[String]) -> Command {
    let n = n.to_string();
    let mut cmd = bounded_with_mpi_env("mpirun", &["-n", &n, "--oversubscribe", program]);
    cmd.args(args);
    cmd
}

/// `spall ARGS` on `n` ranks.
fn mpirun(n: usize, args: &[String]) -> Command {
    mpirun_program(n, env!("CARGO_BIN_EXE_spall"), args)
}

fn output(mut cmd: Command) -> Output {
    cmd.output().expect("mpirun runs (OpenMPI's openmpi-bin)")
}

/// `spall run SCENE --headless --threads 1 --out OUT ARGS...`.
fn run_args(scene: &str, out: &Path, set: &[&str]) -> Vec<String> {
    let mut a = vec![
        "run".to_string(),
        scene.to_string(),
        "--headless".into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
    ];
    for s in set {
        a.extend(["--set".to_string(), s.to_string()]);
    }
    a
}

fn refs(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

fn same(a: &Path, b: &Path, what: &str) {
    for f in ["history.csv", "cells.csv", "nodes.csv"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap_or_else(|e| panic!("{what}: {f} of one process: {e}")),
            std::fs::read(b.join(f)).unwrap_or_else(|e| panic!("{what}: {f} of the ranks: {e}")),
        );
        assert!(x == y, "{what}: {f} differs from the serial run's");
    }
}

/// The serial run of a case, then 1, 2 and 3 ranks: the same three files.
/// The serial run's summary.
fn check_over_ranks(name: &str, scene: &str, set: &[&str]) -> serde_json::Value {
    let serial = tmp(&format!("{name}-serial"));
    let o = spall(&refs(&run_args(scene, &serial, set)));
    assert_ok(&o);
    let s = summary(&serial);
    assert_eq!(s["ranks"], 1);
    let patches: u64 = s["patches"]["per_level"]
        .as_array()
        .expect("patches per level")
        .iter()
        .filter_map(|p| p.as_u64())
        .min()
        .expect("a level");
    assert!(patches >= 3, "{name}: a level of {patches} patches");
    for n in 1..=3 {
        let out = tmp(&format!("{name}-{n}"));
        let o = output(mpirun(n, &run_args(scene, &out, set)));
        assert_ok(&o);
        let err = String::from_utf8_lossy(&o.stderr);
        // Rank 0 alone reports.
        assert_eq!(err.matches("completed at t =").count(), 1, "{err}");
        same(&serial, &out, &format!("{name} on {n} ranks"));
        let r = summary(&out);
        assert_eq!(r["ranks"], n as u64);
        assert_eq!(r["status"], "completed");
        assert_eq!(r["failure"], s["failure"], "{name} on {n} ranks");
        // The cell updates count every rank's patches, the left-out cells
        // under finer levels as their owners marked them.
        assert_eq!(r["zone_cycles"], s["zone_cycles"], "{name} on {n} ranks");
    }
    s
}

#[test]
fn sod_is_the_same_on_1_2_and_3_ranks() {
    check_over_ranks("sod", &inputs("verify/sod.toml"), &["mesh.max_patch=25"]);
}

#[test]
fn the_three_level_impact_regridded_every_step_is_the_same_on_1_2_and_3_ranks() {
    check_over_ranks(
        "impact",
        &inputs("paper/impact_2d.toml"),
        &[
            "mesh.max_patch=4",
            "amr.max_patch=8",
            "amr.regrid_interval=1",
            "time.t_end=6.0",
        ],
    );
}

#[test]
fn the_expanding_ring_fails_and_fragments_alike_on_1_2_and_3_ranks() {
    let s = check_over_ranks(
        "ring",
        &inputs("paper/expanding_ring.toml"),
        &["mesh.max_patch=60"],
    );
    // It did fail and break up (else the comparison proves less): the 20
    // fragments of seed 1 (tests/tests/verify_ring.rs), on every rank count.
    assert_eq!(s["failure"]["fragments"].as_u64(), Some(20), "{s}");
    assert!(
        s["failure"]["failed_cells"].as_u64().unwrap_or(0) > 0,
        "{s}"
    );
}

#[test]
fn the_relaxed_impact_on_two_levels_is_the_same_on_1_2_and_3_ranks() {
    check_over_ranks(
        "ale",
        &inputs("verify/impact_ale.toml"),
        &[
            "mesh.max_patch=8",
            "amr.max_patch=12",
            "amr.max_levels=2",
            "amr.indicator=[{field='eps_p', threshold=0.05}]",
            "time.t_end=5.0",
        ],
    );
}

#[test]
fn eulerian_sedov_is_the_same_on_1_2_and_3_ranks() {
    check_over_ranks(
        "sedov",
        &inputs("verify/sedov.toml"),
        &[
            "ale.enabled=true",
            "ale.mode='eulerian'",
            "mesh.max_patch=20",
            "time.max_cycles=100",
        ],
    );
}

/// `spall bench --ranks 1,2` runs each case on one process and under
/// `mpirun` on 2 ranks and reports, per rank count, the figures it promises
/// (on meshes small enough for a test: the figures are not checked, the
/// runs and their table are).
#[test]
fn the_3d_impact_in_blocks_is_the_same_on_1_2_and_3_ranks() {
    // 6 x 60 x 6 cells in blocks of at most 4 a side: 60 blocks, two
    // materials, strength.
    let s = check_over_ranks(
        "impact3d",
        &inputs("paper/impact_3d.toml"),
        &["mesh.max_patch=4", "time.max_cycles=30"],
    );
    assert_eq!(s["geometry"], "3d");
}

#[test]
fn a_3d_amr_scene_over_ranks_is_refused_by_key() {
    // 3D AMR runs on one process in this build: on 2 ranks the scene is
    // refused (exit 2) naming the key, on every rank alike.
    let out = tmp("plate3d-2");
    let scene = inputs("paper/vibrating_plate_3d.toml");
    let o = output(mpirun(2, &run_args(&scene, &out, &["time.max_cycles=2"])));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("amr.max_levels") && err.contains("one process"),
        "{err}"
    );
}

#[test]
fn a_3d_checkpoint_of_a_2_rank_run_continues_on_3_ranks_and_one_process_bit_identically() {
    let set = [
        "mesh.max_patch=4",
        "time.t_end=0.5",
        "output.checkpoint_every=0.2",
    ];
    let scene = inputs("paper/impact_3d.toml");
    let serial = tmp("restart3d-serial");
    assert_ok(&spall(&refs(&run_args(&scene, &serial, &set))));
    let two = tmp("restart3d-2");
    assert_ok(&output(mpirun(2, &run_args(&scene, &two, &set))));
    same(&serial, &two, "the 3D run on 2 ranks");
    let cps = checkpoints(&two);
    assert!(!cps.is_empty(), "{cps:?}");
    for n in [3, 1] {
        // The sums continue to round-off (the faces' work so far goes to
        // the first block), so the cells and nodes are compared.
        let (_, s, r) = continued("restart3d", &scene, &set, &cps[0], n, &serial);
        assert_eq!(r["cycles"], s["cycles"]);
    }
}

#[test]
fn bench_ranks_runs_each_case_on_every_rank_count_and_prints_its_figures() {
    let args = ["bench", "--ranks", "1,2", "--repeat", "2"];
    let o = bounded_with_mpi_env(env!("CARGO_BIN_EXE_spall"), &args)
        .args(["--set", "mesh.cells=[8,24]", "--set", "time.max_cycles=6"])
        .output()
        .expect("spall bench runs");
    assert_ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("elastic-plastic impact") && text.contains("3-level impact"),
        "{text}"
    );
    let header = "ranks   wall_s   step_s  grind_ns   step_ns  speedup";
    assert_eq!(text.matches(header).count(), 2, "{text}");
    // Per case a row for 1 rank and one for 2: the 2-rank row has message
    // and byte counts and an imbalance per level.
    let rows: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|w| w.first().is_some_and(|x| *x == "1" || *x == "2"))
        .collect();
    assert_eq!(rows.len(), 4, "{text}");
    for w in &rows {
        let speedup: f64 = w[5].parse().expect("a speedup");
        assert!(speedup > 0.0 && speedup.is_finite(), "{w:?}");
        if w[0] == "1" {
            assert_eq!(speedup, 1.0, "{w:?}");
            assert_eq!(w[8], "0", "one rank sends no message: {w:?}");
        } else {
            let messages: f64 = w[8].parse().expect("messages per step");
            assert!(messages > 0.0, "{w:?}");
            assert!(
                w[11..]
                    .iter()
                    .all(|x| x.parse::<f64>().is_ok_and(|v| v >= 1.0)),
                "{w:?}"
            );
        }
    }
}

/// One field dump's cells as sortable rows of bits: level, corners and
/// every column.
fn dump_rows(fields: &[spall_viz::h5::Fields]) -> Vec<Vec<u64>> {
    let mut rows: Vec<Vec<u64>> = fields
        .iter()
        .flat_map(|f| {
            (0..f.corners.len()).map(move |k| {
                let mut row: Vec<u64> = f.columns.iter().map(|c| c[k].to_bits()).collect();
                row.extend(f.corners[k].iter().flatten().map(|x| x.to_bits()));
                row
            })
        })
        .collect();
    rows.sort();
    rows
}

#[test]
fn field_dumps_are_written_by_every_rank_and_hold_the_serial_dumps_cells() {
    use spall_viz::h5::{fields_part_name, read_fields};
    let scene = inputs("paper/impact_2d.toml");
    let set = [
        "mesh.max_patch=4",
        "amr.max_patch=8",
        "time.t_end=6.0",
        "output.fields_every=2.0",
    ];
    let serial = tmp("dumps-serial");
    assert_ok(&spall(&refs(&run_args(&scene, &serial, &set))));
    let out = tmp("dumps-3");
    assert_ok(&output(mpirun(3, &run_args(&scene, &out, &set))));
    same(&serial, &out, "dumps on 3 ranks");
    let xdmf = std::fs::read_to_string(out.join("fields.xdmf")).expect("fields.xdmf");
    for k in 0..4 {
        let whole = read_fields(&serial.join(fields_part_name(k, 0))).expect("serial dump");
        assert_eq!(whole.part, (0, 1));
        let parts: Vec<_> = (0..3)
            .map(|r| read_fields(&out.join(fields_part_name(k, r))).expect("a part"))
            .collect();
        for (r, p) in parts.iter().enumerate() {
            assert_eq!((p.part, p.t, p.cycle), ((r, 3), whole.t, whole.cycle));
            // The XDMF names this part with its count of cells: the
            // topology right before its quads' file is this part's.
            let name = format!(">{}:/quads<", fields_part_name(k, r));
            let at = xdmf
                .find(&name)
                .unwrap_or_else(|| panic!("{name} in the XDMF"));
            let key = "NumberOfElements=\"";
            let count = xdmf[..at]
                .rfind(key)
                .map(|c| &xdmf[c + key.len()..at])
                .and_then(|t| t.split('"').next()?.parse::<usize>().ok());
            assert_eq!(count, Some(p.corners.len()), "{name}");
        }
        assert!(
            parts.iter().all(|p| !p.corners.is_empty()),
            "dump {k}: a rank owns no leaf"
        );
        assert!(
            dump_rows(&parts) == dump_rows(&[whole]),
            "dump {k}: the parts' cells differ"
        );
    }
    assert!(!out.join(fields_part_name(4, 0)).exists());
    assert_eq!(xdmf.matches("CollectionType=\"Spatial\"").count(), 4);
}

#[test]
fn a_checkpoint_written_in_parallel_on_2_ranks_continues_on_1_and_3_bit_identically() {
    let set = [
        "mesh.max_patch=4",
        "amr.max_patch=8",
        "time.t_end=12.0",
        "output.checkpoint_every=5.0",
    ];
    let scene = inputs("paper/impact_2d.toml");
    let serial = tmp("restart-serial");
    assert_ok(&spall(&refs(&run_args(&scene, &serial, &set))));
    let two = tmp("restart-2");
    assert_ok(&output(mpirun(2, &run_args(&scene, &two, &set))));
    same(&serial, &two, "the run on 2 ranks");
    let cps = checkpoints(&two);
    assert!(cps.len() >= 2, "{cps:?}");
    // Each rank wrote its patches: rank 1 to a part file beside each one.
    for cp in &cps {
        let stem = cp.file_stem().and_then(|s| s.to_str()).expect("a name");
        assert!(two.join(format!("{stem}.part1.h5")).exists(), "{stem}");
        assert!(!two.join(format!("{stem}.part2.h5")).exists(), "{stem}");
    }
    let o = spall(&["inspect", cps[0].to_str().expect("a path")]);
    assert_ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("written by 2 ranks"), "{text}");
    let cycle = cps[0]
        .file_stem()
        .and_then(|n| n.to_str()?.strip_prefix("checkpoint_"))
        .expect("a checkpoint cycle")
        .to_string();
    assert_ne!(cycle, "0");
    // Continued on 3 ranks (each reading the patches it will own, from
    // whichever file holds them) and on one process: the serial run's end.
    for n in [3, 1] {
        let (out, s, r) = continued("restart", &scene, &set, &cps[0], n, &serial);
        assert_eq!((&r["cycles"], &r["energy"]), (&s["cycles"], &s["energy"]));
        // It continued from the checkpoint: its history starts at that cycle,
        // and its rows are the serial run's from there on, byte for byte.
        let history = std::fs::read_to_string(out.join("history.csv")).expect("history");
        let first = history.lines().nth(1).expect("a row");
        assert!(first.starts_with(&format!("{cycle},")), "{first:.40}");
        let full = std::fs::read_to_string(serial.join("history.csv")).expect("history");
        let from = full
            .lines()
            .position(|l| l.starts_with(&format!("{cycle},")))
            .expect("the checkpoint's cycle in the serial history");
        assert!(
            full.lines().skip(from).eq(history.lines().skip(1)),
            "the history on {n} ranks after the checkpoint differs"
        );
    }
    // Without its part the checkpoint is refused, naming the missing file.
    std::fs::remove_file(two.join(format!("checkpoint_{cycle}.part1.h5"))).expect("remove");
    let out = tmp("restart-no-part");
    let mut args = run_args(&scene, &out, &set);
    args.extend(["--restart".into(), cps[0].to_string_lossy().into_owned()]);
    let o = spall(&refs(&args));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("part1.h5"), "{err}");
}

/// `scene` with `set` continued from checkpoint `cp` on `n` ranks (one
/// process for 1): it ends on the cells and nodes of the `serial` run and
/// reports `n` ranks. Its output folder, the serial run's summary and its.
fn continued(
    name: &str,
    scene: &str,
    set: &[&str],
    cp: &Path,
    n: usize,
    serial: &Path,
) -> (std::path::PathBuf, serde_json::Value, serde_json::Value) {
    let out = tmp(&format!("{name}-on-{n}"));
    let mut args = run_args(scene, &out, set);
    args.extend(["--restart".into(), cp.to_string_lossy().into_owned()]);
    let o = if n == 1 {
        spall(&refs(&args))
    } else {
        output(mpirun(n, &args))
    };
    assert_ok(&o);
    for f in ["cells.csv", "nodes.csv"] {
        assert!(
            std::fs::read(serial.join(f)).ok() == std::fs::read(out.join(f)).ok(),
            "{name}: the restart on {n} ranks ends elsewhere ({f})"
        );
    }
    let (s, r) = (summary(serial), summary(&out));
    assert_eq!(r["ranks"], n as u64);
    (out, s, r)
}

/// `spall ARGS` on `n` ranks, each rank's exit status recorded in `dir`:
/// the statuses by rank (−1 for a rank that recorded none), and mpirun's
/// output.
fn codes_per_rank(n: usize, args: &[String], dir: &Path) -> (Vec<i32>, Output) {
    std::fs::create_dir_all(dir).expect("codes dir");
    let mut all = vec![
        "-c".to_string(),
        format!(
            "\"$0\" \"$@\"; c=$?; echo $c > '{}'/$OMPI_COMM_WORLD_RANK; exit $c",
            dir.display()
        ),
        env!("CARGO_BIN_EXE_spall").to_string(),
    ];
    all.extend(args.iter().cloned());
    let mut cmd = mpirun_program(n, "sh", &all);
    // Let every rank end by itself (by default the first failure status
    // makes mpirun stop the others, before they record theirs).
    cmd.env("OMPI_MCA_orte_abort_on_non_zero_status", "0");
    let o = output(cmd);
    let codes = (0..n)
        .map(|r| {
            std::fs::read_to_string(dir.join(r.to_string()))
                .ok()
                .and_then(|t| t.trim().parse().ok())
                .unwrap_or(-1)
        })
        .collect();
    (codes, o)
}

#[test]
fn a_failure_in_another_ranks_patch_stops_every_rank_with_exit_3_and_the_place() {
    // Sod turned around (the dense, hot gas on the right) with a time-step
    // floor above its stable step: the step collapses in the right-hand
    // half; its first hot cell is in patch 4 of 8, which the greedy map
    // (equal patches dealt in turn) gives to rank 1 of 3.
    let out = tmp("fault");
    let set = [
        "mesh.max_patch=25",
        "region[0].density=0.125",
        "region[0].pressure=0.1",
        "region[1].density=1.0",
        "region[1].pressure=1.0",
        "time.dt_min=3e-4",
    ];
    let serial = tmp("fault-serial");
    let o = spall(&refs(&run_args(&inputs("verify/sod.toml"), &serial, &set)));
    assert_eq!(o.status.code(), Some(3));
    let want = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(want.contains("limited by level 0, patch 4,"), "{want}");
    let (codes, o) = codes_per_rank(
        3,
        &run_args(&inputs("verify/sod.toml"), &out, &set),
        &tmp("fault-codes"),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(codes, vec![3, 3, 3], "{err}");
    // Rank 0 names the place, once, as the serial run does.
    let place = |t: &str| {
        t.lines()
            .find(|l| l.contains("time step collapsed"))
            .map(str::to_string)
    };
    assert_eq!(place(&err), place(&want), "{err}");
    assert_eq!(err.matches("time step collapsed").count(), 1, "{err}");
    let s = summary(&out);
    assert_eq!(
        (s["status"].as_str(), s["ranks"].as_u64()),
        (Some("failed"), Some(3))
    );
    assert!(out.join("cells.csv").exists() && out.join("history.csv").exists());
}

#[test]
fn a_bad_scene_exits_2_on_every_rank_reported_once() {
    for (what, needle, extra) in [
        (
            "a bad value",
            "time.cfl",
            vec!["--set".to_string(), "time.cfl=-1".to_string()],
        ),
        (
            "a missing restart file",
            "--restart",
            vec![
                "--restart".to_string(),
                "/nonexistent/checkpoint_1.h5".to_string(),
            ],
        ),
    ] {
        let out = tmp("bad");
        let mut args = run_args(&inputs("verify/sod.toml"), &out, &[]);
        args.extend(extra);
        let serial = spall(&refs(&args));
        assert_eq!(serial.status.code(), Some(2), "{what}");
        let want = String::from_utf8_lossy(&serial.stderr).into_owned();
        assert!(want.contains(needle), "{what}: {want}");
        let (codes, o) = codes_per_rank(2, &args, &tmp("bad-codes"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(codes, vec![2, 2], "{what}: {err}");
        // Rank 0's report, once (mpirun adds its own lines after it).
        assert_eq!(err.matches(want.as_str()).count(), 1, "{what}: {err}");
    }
}

#[test]
fn the_web_api_steers_a_two_rank_run_as_it_steers_one_process() {
    // Held at the start; two steps, a threshold, a regrid, then to the end:
    // the same commands between the same steps give the same run.
    let set = ["mesh.max_patch=4", "amr.max_patch=8", "time.t_end=4.0"];
    let steer = |srv: &Server| {
        let (a, url) = (agent(), srv.url.clone());
        wait_status(&a, &url, |s| s["status"] == "paused");
        ok(&a, &url, r#"{"cmd":"step"}"#);
        ok(&a, &url, r#"{"cmd":"step"}"#);
        wait_status(&a, &url, |s| s["cycle"] == 2);
        ok(
            &a,
            &url,
            r#"{"cmd":"set_threshold","index":0,"value":0.02}"#,
        );
        ok(&a, &url, r#"{"cmd":"regrid"}"#);
        let s = status(&a, &url);
        assert_eq!(s["indicators"][0]["threshold"], 0.02);
        assert_eq!(s["cycle"], 2);
        // Every rank's patches, each with its owner.
        let (code, p) = get(&a, &format!("{url}/api/patches"));
        assert_eq!(code, 200);
        let mut owners: Vec<u64> = p
            .as_array()
            .expect("boxes")
            .iter()
            .map(|b| b["rank"].as_u64().expect("an owner"))
            .collect();
        assert_eq!(owners.len() as u64, s["patches"].as_u64().expect("patches"));
        owners.sort_unstable();
        owners.dedup();
        let ranks = s["ranks"].as_u64().expect("ranks");
        assert_eq!(owners, (0..ranks).collect::<Vec<_>>());
        let cells = s["cells"].clone();
        ok(&a, &url, r#"{"cmd":"resume"}"#);
        // The final state is served until quit.
        wait_status(&a, &url, |s| s["status"] == "completed");
        ok(&a, &url, r#"{"cmd":"quit"}"#);
        cells
    };
    let scene = inputs("paper/impact_2d.toml");
    let (serial, two) = (tmp("web-serial"), tmp("web-2"));
    let mut args = run_args(&scene, &serial, &set);
    args.extend(["--paused".into(), "--web".into(), "127.0.0.1:0".into()]);
    let mut one = Command::new(env!("CARGO_BIN_EXE_spall"));
    one.args(&args);
    let srv = Server::spawn(one);
    let cells_one = steer(&srv);
    let (code, _) = srv.wait();
    assert_eq!(code, Some(0));

    let mut args = run_args(&scene, &two, &set);
    args.extend(["--paused".into(), "--web".into(), "127.0.0.1:0".into()]);
    let srv = Server::spawn(mpirun(2, &args));
    let cells_two = steer(&srv);
    let (code, lines) = srv.wait();
    assert_eq!(code, Some(0), "{lines:?}");
    assert_eq!(cells_one, cells_two);
    same(&serial, &two, "the steered run on 2 ranks");
}

#[test]
fn a_rerun_recording_of_a_two_rank_run_holds_every_ranks_patches() {
    // Rank 0 records what every rank gathers to it: the same frames,
    // levels, fields and entities as the recording of one process.
    let set = ["mesh.max_patch=4", "time.t_end=5.0"];
    let scene = inputs("paper/impact_2d.toml");
    let (serial, two) = (tmp("rrd-serial"), tmp("rrd-2"));
    let mut a = run_args(&scene, &serial, &set);
    a.extend(["--rerun".into(), "run.rrd".into()]);
    assert_ok(&spall(&refs(&a)));
    let mut b = run_args(&scene, &two, &set);
    b.extend(["--rerun".into(), "run.rrd".into()]);
    assert_ok(&output(mpirun(2, &b)));
    let inspect = |d: &Path| {
        let o = spall(&["inspect", d.join("run.rrd").to_str().expect("a path")]);
        assert_ok(&o);
        // Without the first line (the file's path).
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .skip(1)
            .collect::<Vec<_>>()
            .join("\n")
    };
    let (x, y) = (inspect(&serial), inspect(&two));
    assert!(
        x.contains("levels recorded: 3") && x.contains("/mesh/level_2"),
        "{x}"
    );
    assert_eq!(x, y);
}

/// The processes whose parent is `pid`.
fn children(pid: u32) -> Vec<u32> {
    let o = Command::new("pgrep")
        .args(["-P", &pid.to_string()])
        .output()
        .expect("pgrep runs");
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect()
}

/// A long 2-rank run of the impact into `out`, once it is stepping (its
/// history has rows): the job (`timeout`) and the pid of its `mpirun`.
fn stepping_job(out: &Path) -> (std::process::Child, u32) {
    let args = run_args(
        &inputs("paper/impact_2d.toml"),
        out,
        &["mesh.max_patch=4", "time.t_end=500.0"],
    );
    let job = mpirun(2, &args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("mpirun starts");
    let started = std::time::Instant::now();
    while std::fs::read_to_string(out.join("history.csv")).map_or(0, |h| h.lines().count()) < 3 {
        assert!(started.elapsed().as_secs() < 120, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // timeout -> mpirun -> the ranks.
    let mpirun_pid = *children(job.id()).first().expect("mpirun");
    (job, mpirun_pid)
}

/// Wait for `job` to end, `secs` seconds at most ("after `what`").
fn ends_within(job: &mut std::process::Child, secs: u64, what: &str) -> std::process::ExitStatus {
    let at = std::time::Instant::now();
    loop {
        if let Some(s) = job.try_wait().expect("wait") {
            return s;
        }
        assert!(
            at.elapsed().as_secs() < secs,
            "the job still runs {secs} s after {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// `kill -SIGNAL pid`.
fn signal(name: &str, pid: u32) {
    let sent = Command::new("kill")
        .args([&format!("-{name}"), &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(sent.success());
}

#[test]
fn a_rank_killed_mid_run_ends_the_job_within_seconds() {
    let (mut job, mpirun_pid) = stepping_job(&tmp("killed"));
    let ranks = children(mpirun_pid);
    assert_eq!(ranks.len(), 2, "{ranks:?}");
    // Kill the last rank outright.
    signal("KILL", ranks[1]);
    let status = ends_within(&mut job, 30, "a rank died");
    assert!(!status.success(), "{status:?}");
    // And no rank is left behind.
    assert!(children(mpirun_pid).is_empty());
}

#[test]
fn ranks_and_threads_combine_to_the_same_files() {
    // Two ranks of two worker threads each (rayon inside a rank).
    let set = [
        "mesh.max_patch=4",
        "amr.max_patch=8",
        "amr.regrid_interval=1",
        "time.t_end=4.0",
    ];
    let scene = inputs("paper/impact_2d.toml");
    let (serial, both) = (tmp("threads-serial"), tmp("threads-2x2"));
    assert_ok(&spall(&refs(&run_args(&scene, &serial, &set))));
    let mut args = run_args(&scene, &both, &set);
    let at = args
        .iter()
        .position(|a| a == "--threads")
        .expect("--threads")
        + 1;
    args[at] = "2".into();
    assert_ok(&output(mpirun(2, &args)));
    same(&serial, &both, "2 ranks of 2 threads");
    let s = summary(&both);
    assert_eq!(
        (s["ranks"].as_u64(), s["threads"].as_u64()),
        (Some(2), Some(2))
    );
}

#[test]
fn ctrl_c_stops_every_rank_with_the_outputs_written() {
    let out = tmp("interrupted");
    let (mut job, mpirun_pid) = stepping_job(&out);
    // Ctrl-C to mpirun, which passes it to the ranks; rank 0 tells them all
    // to stop between the same two steps.
    signal("INT", mpirun_pid);
    ends_within(&mut job, 60, "Ctrl-C");
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert_eq!(s["ranks"], 2);
    let why = s["error"].as_str().unwrap_or("");
    assert!(why.contains("interrupted by the user"), "{s}");
    for f in ["cells.csv", "nodes.csv", "history.csv"] {
        let text = std::fs::read_to_string(out.join(f)).unwrap_or_default();
        assert!(text.lines().count() > 1, "{f} is empty");
    }
    // The history ends at the cycle it stopped at.
    let history = std::fs::read_to_string(out.join("history.csv")).expect("history");
    let last = history.lines().last().expect("a row");
    let cycle = s["cycles"].as_u64().expect("cycles");
    assert!(
        last.starts_with(&format!("{cycle},")),
        "{last:.40} / {cycle}"
    );
}
