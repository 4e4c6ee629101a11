//! `spall study`: the files and their columns, the exact-solution reference
//! (Sod's L1 errors as the solver computes them in process, and their
//! order), the uniform reference of an AMR study (errors recomputed from
//! the runs' own files), bad keys and values refused before anything runs,
//! and a variant that fails numerically kept as a row.

mod common;

use common::{inputs, spall, tmp};
use serde_json::Value;
use std::path::Path;
use std::process::Output;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn study(args: &[&str]) -> Output {
    let mut all = vec!["study"];
    all.extend_from_slice(args);
    spall(&all)
}

/// The rows of `study.csv` as (header, rows of fields), quoted fields
/// unquoted.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("study.csv");
    let split = |line: &str| {
        let mut out = Vec::new();
        let mut cur = String::new();
        let mut quoted = false;
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '"' if quoted && chars.peek() == Some(&'"') => {
                    cur.push('"');
                    chars.next();
                }
                '"' => quoted = !quoted,
                ',' if !quoted => out.push(std::mem::take(&mut cur)),
                _ => cur.push(c),
            }
        }
        out.push(cur);
        out
    };
    let mut lines = text.lines();
    let header = split(lines.next().expect("header"));
    let rows = lines.map(split).collect();
    (header, rows)
}

fn field(header: &[String], row: &[String], name: &str) -> f64 {
    let k = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    row[k]
        .parse()
        .unwrap_or_else(|_| panic!("{name} = {:?}", row[k]))
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("json")).expect("valid JSON")
}

/// The L1 density error of Sod at `n` cells computed in process, as the
/// verification tests do.
fn sod_l1_in_process(n: usize) -> f64 {
    let sim = spall_tests::run("verify/sod.toml", &[&format!("mesh.cells=[{n},1]")]);
    spall_tests::sod_l1_density(&sim)
}

#[test]
fn sod_against_the_exact_solution_gives_the_verification_l1_errors() {
    let out = tmp("sod");
    let o = study(&[
        &inputs("verify/sod.toml"),
        "--vary",
        "mesh.cells=[[100,1],[200,1],[400,1]]",
        "--threads",
        "1",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (header, rows) = read_csv(&out.join("study.csv"));
    assert_eq!(
        header.join(","),
        "variant,status,mesh.cells,wall_s,zone_cycles,peak_rss_mb,l1_rho,l1_rho_error,l1_p,l1_p_error,\
l1_e,l1_e_error,wall_s_median,repeats,amr_overhead,cycles,wall_ratio,zone_cycles_ratio"
    );
    assert_eq!(rows.len(), 3);
    let mut errs = Vec::new();
    for (row, n) in rows.iter().zip([100, 200, 400]) {
        assert_eq!(row[1], "completed");
        assert_eq!(row[2], format!("[{n}, 1]"));
        let l1 = field(&header, row, "l1_rho");
        let want = sod_l1_in_process(n);
        assert!(
            (l1 - want).abs() <= 1e-12 * want,
            "N = {n}: study {l1} against in process {want}"
        );
        let zc = field(&header, row, "zone_cycles");
        assert_eq!(zc, n as f64 * field(&header, row, "cycles"));
        assert!(field(&header, row, "peak_rss_mb") > 1.0);
        assert!(field(&header, row, "wall_s") > 0.0);
        // The error of an L1 metric is the norm over the exact field's.
        let e = field(&header, row, "l1_rho_error");
        assert!(e > 0.0 && e < 0.02, "{e}");
        errs.push(l1);
    }
    // First order through the shock and contact: measured 1.020 and 1.005.
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((0.99..1.04).contains(&order), "order {order}: {errs:?}");
    }
    let doc = json(&out.join("study.json"));
    assert_eq!(doc["reference"]["kind"], "exact");
    assert_eq!(doc["varied"][0], "mesh.cells");
    assert_eq!(doc["rows"].as_array().expect("rows").len(), 3);
    assert_eq!(doc["rows"][1]["values"]["mesh.cells"], "[200, 1]");
    for m in ["l1_rho", "l1_p", "l1_e"] {
        let png = std::fs::read(out.join(format!("study_pareto_{m}.png"))).expect("plot");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(png.len() > 20_000, "{m}: {} bytes", png.len());
    }
    for v in ["v01", "v02", "v03"] {
        assert!(out.join(v).join("cells.csv").is_file(), "{v}");
    }
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("v03") && table.contains("l1_rho"), "{table}");
}

#[test]
fn amr_variants_are_measured_against_the_uniform_finest_mesh() {
    let out = tmp("amr");
    let o = study(&[
        &inputs("paper/impact_2d.toml"),
        "--set",
        "time.t_end=6",
        "--vary",
        "amr.max_levels=[2, 3]",
        "--metric",
        "max(tip.v)",
        "--repeat",
        "2",
        "--threads",
        "1",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let doc = json(&out.join("study.json"));
    // The finest of 2 and 3 levels from 4 x 12 at ratio 3: 36 x 108.
    assert_eq!(
        doc["reference"]["sets"],
        serde_json::json!(["time.t_end=6", "amr.max_levels=1", "mesh.cells=[36, 108]"])
    );
    let reference = out.join("reference");
    let rs = json(&reference.join("summary.json"));
    assert_eq!(rs["cells"]["final"], 36 * 108);
    let last = |dir: &Path, col: &str| -> f64 {
        let text = std::fs::read_to_string(dir.join("history.csv")).expect("history");
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().expect("header").split(',').collect();
        let k = head.iter().position(|h| *h == col).expect("column");
        lines
            .last()
            .expect("row")
            .split(',')
            .nth(k)
            .expect("field")
            .parse()
            .expect("number")
    };
    let (header, rows) = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 2);
    for row in &rows {
        assert_eq!(row[1], "completed");
        let dir = out.join(&row[0]);
        let s = json(&dir.join("summary.json"));
        let (v, r) = (
            s["max"]["eps_p"].as_f64().expect("eps_p"),
            rs["max"]["eps_p"].as_f64().expect("eps_p"),
        );
        assert_eq!(field(&header, row, "max_eps_p"), v);
        assert_eq!(field(&header, row, "max_eps_p_error"), (v - r) / r);
        let (v, r) = (last(&dir, "tip.y"), last(&reference, "tip.y"));
        assert_eq!(field(&header, row, "tip.y_error"), (v - r) / r);
        // The meshes coincide (every cell a block of the reference's).
        assert!(field(&header, row, "l1_eps_p") > 0.0);
        assert!(field(&header, row, "l1_rho_error") > 0.0);
        assert!(field(&header, row, "max(tip.v)").is_finite());
        assert!(field(&header, row, "amr_overhead") > 0.0);
        let zc = s["zone_cycles"].as_f64().expect("zone cycles");
        let want = zc / rs["zone_cycles"].as_f64().expect("zone cycles");
        assert_eq!(field(&header, row, "zone_cycles_ratio"), want);
        assert!(field(&header, row, "wall_ratio") > 0.0);
        assert_eq!(field(&header, row, "repeats"), 2.0);
    }
    // The reference is repeated too, and its fastest run is the ratios' base.
    let runs = doc["reference"]["wall_s_runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2);
    assert!(reference.join("repeat_2").join("summary.json").is_file());
    // The finer hierarchy is nearer the uniform finest mesh.
    let e = |k: usize, m: &str| field(&header, &rows[k], m).abs();
    assert!(e(1, "l1_eps_p") < e(0, "l1_eps_p"));
    assert!(e(1, "l1_rho") < e(0, "l1_rho"));
}

#[test]
fn bad_keys_and_values_exit_2_before_anything_runs() {
    let scene = inputs("verify/sod.toml");
    let cases: [(&[&str], &[&str]); 7] = [
        (&["--vary", "mesh.cellz=[[10,1]]"], &["mesh.cellz"]),
        (&["--vary", "time.cfl=[0.5, 2.0]"], &["v02", "time.cfl"]),
        (&["--vary", "time.cfl=0.5"], &["TOML array"]),
        (&["--vary", "time.cfl=[]"], &["empty"]),
        (
            &["--vary", "time.cfl=[0.4]", "--set", "time.cfl=0.3"],
            &["also fixed"],
        ),
        (
            &["--vary", "time.cfl=[0.4]", "--metric", "max_speed"],
            &["max_speed", "unknown metric"],
        ),
        (
            &[
                "--vary",
                "time.cfl=[0.4]",
                "--reference",
                "/nonexistent/run",
            ],
            &["/nonexistent/run"],
        ),
    ];
    for (k, (args, says)) in cases.iter().enumerate() {
        let out = tmp(&format!("bad{k}"));
        let mut all = vec![scene.as_str(), "--out", out.to_str().expect("path")];
        all.extend_from_slice(args);
        let o = study(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        for s in *says {
            assert!(
                stderr(&o).contains(s),
                "{args:?} should say {s}: {}",
                stderr(&o)
            );
        }
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    // A scene without an exact solution.
    let out = tmp("noexact");
    let o = study(&[
        &inputs("paper/impact_2d.toml"),
        "--vary",
        "time.cfl=[0.4]",
        "--reference",
        "exact",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("[study.exact]"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn a_variant_that_fails_numerically_is_a_row_with_its_status() {
    let out = tmp("fails");
    // dt_min = 3e-4 is above Sod's first stable step at 200 cells (2.1e-4).
    let o = study(&[
        &inputs("verify/sod.toml"),
        "--vary",
        "time.dt_min=[1e-9, 3e-4]",
        "--jobs",
        "2",
        "--repeat",
        "2",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let (header, rows) = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0][1], "completed");
    assert_eq!(rows[1][1], "failed");
    assert_eq!(field(&header, &rows[0], "repeats"), 2.0);
    assert!(field(&header, &rows[0], "wall_s") <= field(&header, &rows[0], "wall_s_median"));
    assert!(field(&header, &rows[0], "l1_rho") > 0.0);
    let k = header.iter().position(|h| h == "l1_rho").expect("l1_rho");
    assert_eq!(rows[1][k], "", "a failed run has no metric");
    assert!(
        out.join("v01")
            .join("repeat_2")
            .join("summary.json")
            .is_file()
    );
    let doc = json(&out.join("study.json"));
    let why = doc["rows"][1]["error"].as_str().expect("error");
    assert!(why.contains("time step collapsed"), "{why}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("v02 failed: time step collapsed"));
}

#[test]
fn a_sweep_without_a_reference_reports_values_and_costs() {
    let out = tmp("none");
    let o = study(&[
        &inputs("verify/sod.toml"),
        "--vary",
        "time.cfl=[0.25, 0.5]",
        "--reference",
        "none",
        "--metric",
        "max_density",
        "--out",
        out.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (header, rows) = read_csv(&out.join("study.csv"));
    let k = header
        .iter()
        .position(|h| h == "max_density_error")
        .expect("column");
    for row in &rows {
        assert_eq!(row[1], "completed");
        assert_eq!(field(&header, row, "max_density"), 1.0);
        assert_eq!(row[k], "", "no reference, no error");
    }
    assert!(!out.join("reference").exists());
    assert!(!out.join("study_pareto_max_density.png").exists());
    assert_eq!(json(&out.join("study.json"))["reference"]["kind"], "none");
}
