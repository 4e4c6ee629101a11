//! Helpers shared by the command-line tests: run the binary, find the bundled
//! inputs, make a fresh output directory, read the files a run leaves.

// Each test crate uses its own subset.
#![allow(dead_code)]

pub mod http;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run `spall` with `args` to completion.
pub fn spall(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(args)
        .output()
        .expect("spall runs")
}

/// The path of a bundled scene, e.g. `inputs("paper/impact_2d.toml")`.
pub fn inputs(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../inputs")
        .join(rel)
        .to_string_lossy()
        .into_owned()
}

/// A fresh (removed) temporary directory for this test crate and process.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "spall-{}-{}-{name}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The arguments of a headless one-thread run of paper/impact_2d.toml into `out`.
pub fn impact_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "run".to_string(),
        inputs("paper/impact_2d.toml"),
        "--headless".into(),
        "--threads".into(),
        "1".into(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Run paper/impact_2d.toml headless on one thread into `out`.
pub fn run_impact(out: &Path, extra: &[&str]) -> Output {
    let args = impact_args(out, extra);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    spall(&refs)
}

/// Assert a successful exit, showing stderr otherwise.
pub fn assert_ok(o: &Output) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The first line of a file.
pub fn first_line(p: &Path) -> String {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .next()
        .unwrap_or("")
        .to_string()
}

/// `summary.json` of an output directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("valid JSON")
}

/// The `checkpoint_<cycle>.h5` files of an output directory, by cycle (not
/// the part files of a distributed checkpoint).
pub fn checkpoints(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .expect("out dir")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter_map(|p| {
            let n = p.file_name()?.to_str()?;
            let c = n
                .strip_prefix("checkpoint_")?
                .strip_suffix(".h5")?
                .parse()
                .ok()?;
            Some((c, p))
        })
        .collect();
    v.sort();
    v.into_iter().map(|(_, p)| p).collect()
}
