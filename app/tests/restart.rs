//! Checkpoints and restart through the command line:
//! `--restart` ends bit-identical to an uninterrupted run, with and without
//! AMR, on the same and on a different thread count; corrupt, truncated,
//! foreign and mismatched checkpoints exit 2 with the reason; field dumps come with an XDMF series; `spall inspect` summarises.

mod common;

use common::{assert_ok, checkpoints, run_impact as run, spall, summary, tmp};
use std::path::Path;

fn same_file(a: &Path, b: &Path) {
    let (x, y) = (
        std::fs::read(a).expect("first"),
        std::fs::read(b).expect("second"),
    );
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

/// Run the impact with `set` and checkpoints every 10 µs on one thread, then
/// continue from its first checkpoint on `threads` threads in a fresh folder:
/// `cells.csv`, `nodes.csv` and the history's rows from the checkpoint's
/// cycle on are byte for byte the uninterrupted run's.
fn check_restart(name: &str, set: &[&str], threads: &str) {
    let whole = tmp(&format!("{name}-whole"));
    let mut args: Vec<&str> = vec!["--set", "output.checkpoint_every=10.0"];
    for s in set {
        args.extend(["--set", s]);
    }
    let o = run(&whole, &args);
    assert_ok(&o);
    let cps = checkpoints(&whole);
    assert!(cps.len() >= 3, "{cps:?}");
    // Continue from the first checkpoint (t = 10 us) in a fresh directory.
    let resumed = tmp(&format!("{name}-resumed"));
    let cp = cps[0].to_string_lossy().into_owned();
    let mut args2: Vec<&str> = vec!["--restart", &cp];
    for s in set {
        args2.extend(["--set", s]);
    }
    let mut resume = common::impact_args(&resumed, &args2);
    let at = resume
        .iter()
        .position(|a| a == "--threads")
        .expect("--threads")
        + 1;
    resume[at] = threads.to_string();
    let o = spall(&resume.iter().map(String::as_str).collect::<Vec<_>>());
    assert_ok(&o);
    same_file(&whole.join("cells.csv"), &resumed.join("cells.csv"));
    same_file(&whole.join("nodes.csv"), &resumed.join("nodes.csv"));
    let s = summary(&resumed);
    assert_eq!(s["status"], "completed");
    let w = summary(&whole);
    assert_eq!(s["cycles"], w["cycles"]);
    assert_eq!(s["zone_cycles"], w["zone_cycles"]);
    assert_eq!(s["energy"], w["energy"]);
    assert_eq!(s["coarsening"], w["coarsening"]);
    // It really continued: a run from t = 0 would end identical too, but its
    // history would start at cycle 0, not at the checkpoint's cycle.
    let cycle: u64 = cps[0]
        .file_stem()
        .and_then(|n| n.to_str()?.strip_prefix("checkpoint_")?.parse().ok())
        .expect("checkpoint cycle");
    let history = std::fs::read_to_string(resumed.join("history.csv")).expect("history");
    let first = history.lines().nth(1).expect("a history row");
    assert!(
        first.starts_with(&format!("{cycle},")),
        "the resumed history starts at {first:.40}, not at cycle {cycle}"
    );
    assert!(cycle > 0);
    // Its rows are the uninterrupted run's from that cycle on, byte for byte.
    let full = std::fs::read_to_string(whole.join("history.csv")).expect("history");
    let from = full
        .lines()
        .position(|l| l.starts_with(&format!("{cycle},")))
        .expect("the checkpoint's cycle in the whole history");
    let (a, b): (Vec<&str>, Vec<&str>) = (
        full.lines().skip(from).collect(),
        history.lines().skip(1).collect(),
    );
    assert_eq!(
        full.lines().next(),
        history.lines().next(),
        "history header"
    );
    assert_eq!(a.len(), b.len(), "history rows after the checkpoint");
    if let Some(k) = (0..a.len()).find(|&k| a[k] != b[k]) {
        panic!(
            "history row {k} after the checkpoint differs:\n{}\n{}",
            a[k], b[k]
        );
    }
}

#[test]
fn a_restarted_amr_run_ends_bit_identical() {
    check_restart("amr", &[], "1");
}

#[test]
fn a_restarted_amr_run_with_the_coarsening_remap_ends_bit_identical() {
    // The remap alternates its sweep order with the cycle and the fine
    // levels go on from the remapped state (three ghost layers).
    check_restart("amr-remap", &["amr.coarsen=\"remap\""], "2");
}

#[test]
fn a_restarted_amr_run_with_ale_relaxation_ends_bit_identical() {
    // Relaxation on the hierarchy every 5 cycles: the remap parity and the
    // ALE tallies come back from the checkpoint.
    check_restart("amr-ale", &["ale.enabled=true", "ale.every=5"], "2");
}

#[test]
fn a_restarted_single_level_run_ends_bit_identical() {
    check_restart("uniform", &["amr.max_levels=1", "mesh.cells=[8,24]"], "2");
}

#[test]
fn bad_checkpoints_exit_2_with_the_reason() {
    let d = tmp("bad");
    let o = run(
        &d,
        &[
            "--set",
            "output.checkpoint_every=10.0",
            "--set",
            "time.t_end=10.0",
        ],
    );
    assert_eq!(o.status.code(), Some(0));
    let good = checkpoints(&d).pop().expect("a checkpoint");
    let bytes = std::fs::read(&good).expect("read");
    let cut = d.join("truncated.h5");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let junk = d.join("junk.h5");
    std::fs::write(&junk, b"\x89HDF\r\n\x1a\n but then nothing").expect("write");
    let dump = d.join("fields.h5");
    let dumps = tmp("dump");
    let o = run(
        &dumps,
        &[
            "--set",
            "output.fields_every=5.0",
            "--set",
            "time.t_end=5.0",
        ],
    );
    assert_eq!(o.status.code(), Some(0));
    std::fs::copy(dumps.join("fields_0.h5"), &dump).expect("copy");
    for (file, why) in [
        (cut.clone(), "cut short"),
        (junk.clone(), "not a file spall wrote"),
        (dump.clone(), "not a checkpoint"),
        (d.join("missing.h5"), "no such file"),
    ] {
        let out = tmp("bad-out");
        let f = file.to_string_lossy().into_owned();
        let o = run(&out, &["--restart", &f]);
        assert_eq!(o.status.code(), Some(2), "{f}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&format!("--restart {f}")), "{err}");
        assert!(err.contains(why), "{f}: {err}");
        assert!(!out.join("summary.json").exists(), "nothing runs");
    }
    // A checkpoint of another scene.
    let f = good.to_string_lossy().into_owned();
    let o = run(
        &tmp("other"),
        &["--restart", &f, "--set", "material.0.strength.a=0.005"],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("different scene") && err.contains("[material]"),
        "{err}"
    );
    // A longer end time is a continuation, not a different scene.
    let o = run(
        &tmp("longer"),
        &["--restart", &f, "--set", "time.t_end=12.0"],
    );
    assert_ok(&o);
}

#[test]
fn field_dumps_come_with_an_xdmf_series_and_inspect_summarises_files() {
    let d = tmp("fields");
    let o = run(
        &d,
        &[
            "--set",
            "output.fields_every=10.0",
            "--set",
            "output.checkpoint_every=15.0",
        ],
    );
    assert_eq!(o.status.code(), Some(0));
    for k in 0..4 {
        assert!(d.join(format!("fields_{k}.h5")).exists(), "fields_{k}.h5");
    }
    assert!(!d.join("fields_4.h5").exists(), "t = 0, 10, 20, 30 only");
    let xdmf = std::fs::read_to_string(d.join("fields.xdmf")).expect("xdmf");
    assert_eq!(xdmf.matches("GridType=\"Uniform\"").count(), 4);
    assert!(xdmf.contains("fields_3.h5:/xy"));
    let cp = checkpoints(&d);
    assert_eq!(cp.len(), 2, "t = 15 and 30: {cp:?}");
    let o = spall(&["inspect", &cp[0].to_string_lossy()]);
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8_lossy(&o.stdout);
    for want in [
        "spall checkpoint",
        "levels: 3",
        "level 2:",
        "cell_density",
        "steering: regridding on",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
    let o = spall(&["inspect", &d.join("fields_2.h5").to_string_lossy()]);
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("field dump") && text.contains("t = 2.0"),
        "{text}"
    );
    let o = spall(&["inspect", &d.join("summary.json").to_string_lossy()]);
    assert_eq!(o.status.code(), Some(2));
}
