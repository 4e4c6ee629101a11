//! The command line and the output files: exit statuses 0/2/3,
//! messages that name the file and key, the output files and their headers,
//! and that a failed run still writes its summary and last good state.

mod common;

use common::{assert_ok, first_line, inputs, spall, summary, tmp};
use std::process::Command;

#[test]
fn a_run_writes_every_file_with_the_contract_columns() {
    let out = tmp("run");
    let o = spall(&[
        "run",
        &inputs("paper/impact_2d.toml"),
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "mesh.cells=[6,18]",
        "--set",
        "time.t_end=3.0",
        "--set",
        "amr.max_levels=1",
        "--threads",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        first_line(&out.join("history.csv")),
        "cycle,t,dt,kinetic,internal,total,boundary_work,max_eps_p,max_damage,failed_cells,cells,patches,\
tip.x,tip.y,tip.u,tip.v,foot.x,foot.y,foot.u,foot.v,centre.p,centre.rho,centre.eps_p,centre.damage"
    );
    assert_eq!(
        first_line(&out.join("cells.csv")),
        "level,i,j,x,y,volume,mass,rho,p,e,eps_p,damage,failed"
    );
    assert_eq!(first_line(&out.join("nodes.csv")), "i,j,x,y,u,v");
    let cells = std::fs::read_to_string(out.join("cells.csv")).expect("cells");
    assert_eq!(cells.lines().count(), 1 + 6 * 18);
    let nodes = std::fs::read_to_string(out.join("nodes.csv")).expect("nodes");
    assert_eq!(nodes.lines().count(), 1 + 7 * 19);
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["error"], serde_json::Value::Null);
    assert_eq!(s["geometry"], "planar");
    assert_eq!(s["t_final"], 3.0);
    assert_eq!(s["threads"], 1);
    assert_eq!(s["ranks"], 1);
    assert_eq!(s["cells"]["final"], 108);
    assert_eq!(s["cells"]["per_level"][0], 108);
    assert!(s["energy"]["relative_error"].as_f64().expect("number") < 1e-12);
    assert_eq!(s["mass"]["relative_error"], 0.0);
    assert!(s["max"]["eps_p"].as_f64().expect("number") > 0.0);
    let zc = s["zone_cycles"].as_u64().expect("n");
    assert_eq!(zc, 108 * s["cycles"].as_u64().expect("n"));
    for k in ["lagrange_s", "remap_s", "regrid_s", "interlevel_s", "io_s"] {
        assert!(s["timers"][k].is_number(), "timers.{k}");
    }
    for k in ["failed_cells", "first_failure_time", "fragments"] {
        assert!(s["failure"].get(k).is_some(), "failure.{k}");
    }
    // The end-of-run plots of the history.
    for name in ["energy", "dt", "eps_p", "cells"] {
        let png = std::fs::read(out.join(format!("history_{name}.png"))).expect("plot written");
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 20_000,
            "history_{name}.png"
        );
    }
}

#[test]
fn a_3d_run_writes_the_files_with_their_third_columns() {
    let out = tmp("run3d");
    let o = spall(&[
        "run",
        "noh_3d",
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "mesh.cells=[4,5,6]",
        "--set",
        "time.t_end=0.1",
        "--threads",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        first_line(&out.join("history.csv")),
        "cycle,t,dt,kinetic,internal,total,boundary_work,max_eps_p,max_damage,failed_cells,cells,patches,\
centre.p,centre.rho,centre.eps_p,centre.damage,corner.x,corner.y,corner.z,corner.u,corner.v,corner.w"
    );
    assert_eq!(
        first_line(&out.join("cells.csv")),
        "level,i,j,k,x,y,z,volume,mass,rho,p,e,eps_p,damage,failed"
    );
    assert_eq!(first_line(&out.join("nodes.csv")), "i,j,k,x,y,z,u,v,w");
    let rows = |name: &str| -> Vec<Vec<f64>> {
        std::fs::read_to_string(out.join(name))
            .expect("table")
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
            .collect()
    };
    let cells = rows("cells.csv");
    assert_eq!(cells.len(), 4 * 5 * 6);
    // The cells tile the unit cube's octant mesh: volumes add to its volume
    // (the mesh moves, the cube's faces x, y, z = 0 are walls), masses to
    // its mass.
    let mass: f64 = cells.iter().map(|r| r[8]).sum();
    assert!((mass - 1.0).abs() < 1e-12, "mass {mass}");
    // x fastest: the second row is cell (1, 0, 0); the last (3, 4, 5).
    assert_eq!(cells[1][1..4], [1.0, 0.0, 0.0]);
    assert_eq!(cells[119][1..4], [3.0, 4.0, 5.0]);
    let nodes = rows("nodes.csv");
    assert_eq!(nodes.len(), 5 * 6 * 7);
    // The far corner node still moves inwards near its initial radial
    // velocity −(1, 1, 1)/√3 (measured within 0.8%: the viscosity of the
    // converging flow, on cells of unequal sides, slows it a little).
    let corner = nodes.last().expect("a node");
    assert_eq!(corner[0..3], [4.0, 5.0, 6.0]);
    for d in 6..9 {
        let want = -1.0 / 3f64.sqrt();
        assert!((corner[d] / want - 1.0).abs() < 0.01, "{corner:?}");
    }
    let s = summary(&out);
    assert_eq!(s["status"], "completed");
    assert_eq!(s["geometry"], "3d");
    assert_eq!(s["t_final"], 0.1);
    assert_eq!(s["threads"], 2);
    assert_eq!(s["cells"]["final"], 120);
    assert_eq!(s["patches"]["per_level"][0], 1);
    assert_eq!(
        s["zone_cycles"].as_u64().expect("n"),
        120 * s["cycles"].as_u64().expect("n")
    );
    assert!(s["energy"]["relative_error"].as_f64().expect("number") < 1e-12);
    assert_eq!(s["mass"]["relative_error"], 0.0);
    assert!(s["max"]["density"].as_f64().expect("number") > 1.0);
    assert_eq!(s["failure"]["fragments"], 1);

    // Field dumps: at t = 0, every 0.04 us and at the end, in one XDMF
    // series of hexahedra.
    let out3 = tmp("run3d-fields");
    let o = spall(&[
        "run",
        "noh_3d",
        "--headless",
        "--out",
        out3.to_str().unwrap_or(""),
        "--set",
        "mesh.cells=[4,5,6]",
        "--set",
        "time.t_end=0.1",
        "--set",
        "output.fields_every=0.04",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let xdmf = std::fs::read_to_string(out3.join("fields.xdmf")).expect("fields.xdmf");
    assert_eq!(
        xdmf.matches("TopologyType=\"Hexahedron\"").count(),
        4,
        "{xdmf}"
    );
    for n in 0..4 {
        let f = out3.join(format!("fields_{n}.h5"));
        let o = spall(&["inspect", f.to_str().unwrap_or("")]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains("3D field dump") && text.contains("hexahedra: 120 (210 nodes)"),
            "{text}"
        );
    }

    // What 3D runs do not take yet exits 2 before anything runs, saying why.
    let out2 = tmp("run3d-refused");
    for extra in [
        &["--set", "amr.max_levels=3"][..],
        &["--web", "127.0.0.1:0"][..],
        &["--paused"][..],
    ] {
        let mut a = vec![
            "run",
            "noh_3d",
            "--headless",
            "--out",
            out2.to_str().unwrap_or(""),
        ];
        a.extend_from_slice(extra);
        let o = spall(&a);
        assert_eq!(o.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("3D") || err.contains("3d"), "{extra:?}: {err}");
        assert!(!out2.join("summary.json").exists(), "{extra:?}");
    }
    // A Rerun recording of the block's surface, every 0.025 us.
    let out4 = tmp("run3d-rerun");
    let o = spall(&[
        "run",
        "noh_3d",
        "--headless",
        "--out",
        out4.to_str().unwrap_or(""),
        "--set",
        "mesh.cells=[4,5,6]",
        "--set",
        "time.t_end=0.1",
        "--set",
        "output.rerun_every=0.025",
        "--rerun",
        "run.rrd",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rrd = out4.join("run.rrd");
    let o = spall(&["inspect", rrd.to_str().unwrap_or("")]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // t = 0, 0.025, 0.05, 0.075 (on the steps past them) and the end.
    assert!(text.contains("frames: 5;"), "{text}");
    assert!(
        text.contains("fields: damage, density, eps_p, pressure"),
        "{text}"
    );
    let o = spall(&["check", "sod_3d"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_3d_run_restarts_from_its_checkpoint_bit_identically() {
    let (whole, rest) = (tmp("run3d-whole"), tmp("run3d-rest"));
    let args = |out: &std::path::Path, cells: &str| -> Vec<String> {
        let out = out.to_str().unwrap_or("").to_string();
        let mut a: Vec<String> = ["run", "noh_3d", "--headless", "--out"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.push(out);
        for set in [
            format!("mesh.cells={cells}"),
            "output.history_every=1".into(),
            "output.checkpoint_every=0.1".into(),
            "time.t_end=0.25".into(),
        ] {
            a.push("--set".into());
            a.push(set);
        }
        a
    };
    let run = |a: &[String]| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        spall(&a)
    };
    let o = run(&args(&whole, "[4,5,6]"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Checkpoints at the first steps past 0.1 and 0.2.
    let mut cps: Vec<std::path::PathBuf> = std::fs::read_dir(&whole)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("checkpoint_"))
        })
        .collect();
    cps.sort();
    assert_eq!(cps.len(), 2, "{cps:?}");
    let cp = cps[0].to_string_lossy().into_owned();
    let o = spall(&["inspect", &cp]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("3D checkpoint") && text.contains("4 x 5 x 6"),
        "{text}"
    );
    // The run continued from the first one ends in the same bits.
    let mut a = args(&rest, "[4,5,6]");
    a.extend(["--restart".into(), cp.clone()]);
    let o = run(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |d: &std::path::Path, f: &str| std::fs::read_to_string(d.join(f)).expect(f);
    for f in ["cells.csv", "nodes.csv"] {
        assert!(
            read(&whole, f) == read(&rest, f),
            "{f} differs after the restart"
        );
    }
    // The restarted history's rows are the whole run's from the checkpoint on.
    let (hw, hr) = (read(&whole, "history.csv"), read(&rest, "history.csv"));
    let tail: Vec<&str> = hr.lines().skip(1).collect();
    assert!(tail.len() > 1);
    assert!(
        hw.ends_with(&(tail.join("\n") + "\n")),
        "the histories part"
    );
    let s = summary(&rest);
    assert_eq!(s["zone_cycles"], summary(&whole)["zone_cycles"]);
    // Another scene's checkpoint is refused before anything runs.
    let bad = tmp("run3d-bad");
    let mut a = args(&bad, "[4,5,7]");
    a.extend(["--restart".into(), cp]);
    let o = run(&a);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[mesh]"), "{err}");
    assert!(!bad.join("summary.json").exists());
}

#[test]
fn a_failed_3d_run_exits_3_and_keeps_the_last_good_state() {
    let out = tmp("run3d-failed");
    let o = spall(&[
        "run",
        "sod_3d",
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "time.dt_min=3e-4",
    ]);
    assert_eq!(o.status.code(), Some(3));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("time step collapsed") && err.contains("sod_3d") && err.contains("cell ("),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert!(s["error"].as_str().expect("text").contains("collapsed"));
    assert_eq!(s["cycles"], 0);
    // The last good state is the initial one, in full.
    let cells = std::fs::read_to_string(out.join("cells.csv")).expect("cells");
    assert_eq!(cells.lines().count(), 1 + 200);
    assert!(out.join("nodes.csv").exists() && out.join("history.csv").exists());
}

#[test]
fn an_amr_run_writes_one_row_per_leaf_cell() {
    let out = tmp("amr");
    let o = spall(&[
        "run",
        &inputs("paper/impact_2d.toml"),
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "time.t_end=8.0",
        "--threads",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    let per: Vec<u64> = s["cells"]["per_level"]
        .as_array()
        .expect("per_level")
        .iter()
        .map(|v| v.as_u64().expect("count"))
        .collect();
    assert_eq!(per.len(), 3, "three levels after regrids: {per:?}");
    assert!(per[1] > 0 && per[2] > 0, "{per:?}");
    // Every fine cell covers 1/9 of a coarse cell (ratio 3), so the leaves
    // are all cells minus the covered ninths.
    let leaves = per[0] + per[1] + per[2] - (per[1] + per[2]) / 9;
    let cells = std::fs::read_to_string(out.join("cells.csv")).expect("cells");
    let rows: Vec<Vec<f64>> = cells
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(rows.len() as u64, leaves);
    // Leaves on more than one level, the finest among them.
    let on = |level: f64| rows.iter().any(|r| r[0] == level);
    assert!(on(2.0) && (on(0.0) || on(1.0)), "leaf levels");
    // The leaves tile the bar: their masses add up to the bar's mass.
    let mass: f64 = rows.iter().map(|r| r[6]).sum();
    let m0 = 0.764 * 2.347 * 2.74;
    assert!((mass - m0).abs() < 1e-12 * m0, "leaf mass {mass} vs {m0}");
    // nodes.csv stays the level-0 mesh.
    let nodes = std::fs::read_to_string(out.join("nodes.csv")).expect("nodes");
    assert_eq!(nodes.lines().count(), 1 + 5 * 13);
    assert!(s["timers"]["regrid_s"].as_f64().expect("number") > 0.0);
    assert!(s["energy"]["relative_error"].as_f64().expect("number") < 1e-2);
}

#[test]
fn bundled_scenes_run_by_name_and_are_listed() {
    let o = spall(&["scenes"]);
    assert!(o.status.success());
    let list = String::from_utf8_lossy(&o.stdout);
    for s in [
        "paper/impact_2d.toml",
        "paper/impact_3d.toml",
        "paper/impact_rz.toml",
        "paper/vibrating_plate_2d.toml",
        "paper/vibrating_plate_3d.toml",
        "paper/vibrating_plate_static_amr.toml",
        "verify/sod.toml",
        "verify/sod_3d.toml",
        "verify/noh.toml",
        "verify/noh_3d.toml",
        "verify/sedov.toml",
        "verify/sedov_3d.toml",
        "verify/piston.toml",
    ] {
        assert!(list.contains(s), "{s} missing from `spall scenes`");
    }
    let out = tmp("bundled");
    let o = spall(&[
        "run",
        "sod",
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "mesh.cells=[20,1]",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(summary(&out)["status"], "completed");
}

#[test]
fn invalid_scenes_exit_2_and_name_the_key() {
    let o = spall(&["check", &inputs("verify/sod.toml"), "--set", "time.cfl=3"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("time.cfl") && err.contains("sod.toml"),
        "{err}"
    );

    let out = tmp("invalid");
    let o = spall(&[
        "run",
        &inputs("verify/sod.toml"),
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "material.0.eos.gama=1.4",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("gama") && err.contains("did you mean `gamma`"),
        "{err}"
    );
    assert!(
        !out.join("summary.json").exists(),
        "nothing may run for an invalid scene"
    );

    let o = spall(&["run", "no/such/scene.toml", "--headless"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no/such/scene.toml"));

    let o = spall(&["run", &inputs("verify/sod.toml"), "--threads", "0"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn check_prints_the_resolved_scene() {
    let o = spall(&[
        "check",
        &inputs("paper/impact_2d.toml"),
        "--set",
        "mesh.cells=[8,24]",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("cells = [8, 24]"), "{text}");
    // "-250 m/s" resolved to internal units.
    assert!(text.contains("-0.025"), "{text}");
}

#[test]
fn a_numerical_failure_exits_3_and_keeps_the_last_good_state() {
    let out = tmp("fail");
    // A floor above the first step (2.1e-4 us, a tenth of the stable step
    // of the 0.005 cm cells) and below the validation's bound for it
    // (4.2e-4 us, from the longest cell side, 0.01 cm): the scene is valid
    // and the run stops at its first step, naming the cell.
    let o = spall(&[
        "run",
        &inputs("verify/sod.toml"),
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--set",
        "time.dt_min=3e-4",
    ]);
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("time step collapsed") && err.contains("cell ("),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert!(s["error"].as_str().expect("message").contains("level 0"));
    assert!(out.join("cells.csv").exists() && out.join("nodes.csv").exists());
    assert!(out.join("history.csv").exists());
}

#[test]
fn a_tangling_lagrangian_impact_exits_3_and_runs_with_relaxation() {
    // verify/impact_ale at 8x24: pure Lagrange stops (exit 3) with the place;
    // the same scene with its relaxation completes (exit 0).
    let lag = tmp("tangle_lagrange");
    let ale = tmp("tangle_ale");
    let args = |out: &std::path::Path, ale: bool| {
        vec![
            "run".to_string(),
            "verify/impact_ale".to_string(),
            "--headless".to_string(),
            "--out".to_string(),
            out.to_str().unwrap_or("").to_string(),
            "--set".to_string(),
            "mesh.cells=[8,24]".to_string(),
            "--set".to_string(),
            format!("ale.enabled={ale}"),
        ]
    };
    let a = args(&lag, false);
    let o = spall(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("level 0, patch 0, cell (") && err.contains("at t = "),
        "{err}"
    );
    assert_eq!(summary(&lag)["status"], "failed");
    let a = args(&ale, true);
    let o = spall(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_ok(&o);
    let s = summary(&ale);
    assert_eq!(s["status"], "completed");
    assert!(s["timers"]["remap_s"].as_f64().unwrap_or(0.0) > 0.0, "{s}");
}

#[test]
fn a_bad_web_address_exits_2_before_running() {
    let out = tmp("badweb");
    let o = spall(&[
        "run",
        &inputs("verify/sod.toml"),
        "--headless",
        "--out",
        out.to_str().unwrap_or(""),
        "--web",
        "no-such-host.invalid:x",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--web no-such-host.invalid:x"), "{err}");
    assert!(!out.join("summary.json").exists(), "nothing is run");
}

#[test]
fn ctrl_c_stops_a_headless_run_cleanly_and_writes_the_summary() {
    use std::io::{BufRead, BufReader};
    let out = tmp("sigint");
    let mut child = Command::new(env!("CARGO_BIN_EXE_spall"))
        .args([
            "run",
            &inputs("paper/impact_2d.toml"),
            "--headless",
            "--threads",
            "1",
            "--web",
            "127.0.0.1:0",
            "--set",
            "time.t_end=100000.0",
            "--out",
            out.to_str().unwrap_or(""),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spall starts");
    let err = child.stderr.take().expect("stderr");
    let mut lines = BufReader::new(err).lines().map_while(Result::ok);
    // The server is up once this line is printed; the run is then stepping.
    assert!(lines.any(|l| l.starts_with("web: serving")));
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());
    let rest: Vec<String> = lines.collect();
    let status = child.wait().expect("spall exits");
    assert_eq!(status.code(), Some(130), "{rest:?}");
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    assert!(
        s["error"]
            .as_str()
            .unwrap_or("")
            .contains("interrupted by the user"),
        "{s}"
    );
    assert!(s["cycles"].as_u64().unwrap_or(0) > 0);
    assert!(out.join("cells.csv").exists() && out.join("nodes.csv").exists());
    let history = std::fs::read_to_string(out.join("history.csv")).expect("history");
    assert!(history.lines().count() > 2);
}

#[test]
fn bench_measures_the_2d_and_3d_steps_without_allocation() {
    let o = spall(&[
        "bench",
        "--cells",
        "2000",
        "--cycles",
        "3",
        "--repeat",
        "1",
        "--threads",
        "1,2",
        "--skip-amr",
        "--skip-workbench",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    for case in ["3D gas: hex block", "3D elastic-plastic: hex block"] {
        let rows: Vec<&str> = text.lines().filter(|l| l.starts_with(case)).collect();
        assert_eq!(rows.len(), 2, "{case} on 1 and 2 threads:\n{text}");
        for r in rows {
            // cells (a 13³ block), and no allocation in the step loop.
            let cols: Vec<&str> = r[36..].split_whitespace().collect();
            assert_eq!(cols[0], "2197", "{r}");
            assert_eq!(cols.last(), Some(&"0.0"), "allocations per step: {r}");
        }
    }
    // Two levels: a 9³ base and its middle 3³ cells refined by 3 (9³ fine
    // cells, three steps each per base step), no allocation either.
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("3D gas, 2 levels"))
        .collect();
    assert_eq!(rows.len(), 2, "3D AMR on 1 and 2 threads:\n{text}");
    for r in rows {
        let cols: Vec<&str> = r[36..].split_whitespace().collect();
        assert_eq!(cols[0], "2916", "{r}");
        assert_eq!(cols.last(), Some(&"0.0"), "allocations per step: {r}");
    }
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("in the interlevel operations"), "{stderr}");
}

/// What `spall check` with `args` prints on stderr, once it has passed.
fn checked(args: &[&str]) -> String {
    let o = spall(&[&["check"], args].concat());
    assert_ok(&o);
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn check_prints_the_physics_and_names_settings_without_effect() {
    let plate = inputs("paper/tensile_plate.toml");
    let err = checked(&[&plate]);
    assert!(err.contains("physics: planar geometry"), "{err}");
    assert!(
        err.contains("power-law hardening, Johnson-Cook damage and failure"),
        "{err}"
    );
    assert!(
        err.contains("AMR: 2 levels") || err.contains("AMR: 3 levels"),
        "{err}"
    );
    assert!(err.contains("about 370 bytes per cell"), "{err}");
    assert!(err.contains("about 300 with memory.lean = true"), "{err}");
    assert!(!err.contains("note:"), "{err}");
    // Lean: the smaller estimate, and what it does.
    let err = checked(&[&plate, "--set", "memory.lean=true"]);
    assert!(
        err.contains("about 300 bytes per cell") && err.contains("lean: the corrector recomputes"),
        "{err}"
    );
    // A uniform run of an AMR scene, and ALE switched off: valid, with notes.
    let err = checked(&[
        &inputs("verify/impact_ale.toml"),
        "--set",
        "ale.enabled=false",
    ]);
    assert!(
        err.contains("note: ") && err.contains("have no effect: ale.enabled is false"),
        "{err}"
    );
    assert!(err.contains("Lagrangian (no ALE)"), "{err}");
    let err = checked(&[
        &inputs("paper/impact_2d.toml"),
        "--set",
        "amr.indicator=[{field='damage', threshold=0.1}]",
    ]);
    assert!(
        err.contains(
            "`amr.indicator[0].field` watches damage, and no material has a failure model"
        ),
        "{err}"
    );
}
