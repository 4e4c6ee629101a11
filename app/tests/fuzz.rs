//! A seeded, bounded fuzz pass over everything a user hands spall: mutated
//! bundled scenes and `--set` values (in process, thousands of cases: no
//! panic, and a scene that loads builds and steps to finite energies),
//! the same through the binary (exit 0, 2 or 3, never a signal, never a
//! hang, bounded memory, finite outputs on exit 0), damaged checkpoints
//! (truncations, flipped bits, and well-sealed files with wrong indices and
//! values: exit 2 naming the file), and malformed HTTP requests to a paused
//! run (JSON errors; the run still obeys `quit`).
//!
//! `SPALL_FUZZ_SCALE=N` multiplies the number of cases (the longer pass:
//! `SPALL_FUZZ_SCALE=20 cargo test --release -p spall --test fuzz`);
//! `SPALL_FUZZ_SEED` changes the seed. A failure prints the case, which
//! then becomes a named test in `tests/tests/bad_scenes.rs` or here.

mod common;

use common::{inputs, tmp};
use spall_solver::scene::preflight::preflight;
use spall_solver::{HexSimulation, Simulation};
use std::io::{Read, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// splitmix64: a small seeded generator (no dependency).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

fn scale() -> usize {
    std::env::var("SPALL_FUZZ_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

fn seed() -> u64 {
    std::env::var("SPALL_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20261224)
}

/// The bundled scenes' texts.
fn scenes() -> Vec<(String, String)> {
    let mut out = Vec::new();
    for dir in ["verify", "paper"] {
        let d = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../inputs")
            .join(dir);
        let mut names: Vec<_> = std::fs::read_dir(&d)
            .expect("inputs")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        names.sort();
        for p in names {
            let text = std::fs::read_to_string(&p).expect("scene");
            out.push((p.to_string_lossy().into_owned(), text));
        }
    }
    out
}

/// Extreme and odd values a mutation puts in place of a value.
const VALUES: &[&str] = &[
    "0",
    "-1",
    "1",
    "0.0",
    "-0.0",
    "1e-300",
    "-1e-300",
    "1e300",
    "-1e300",
    "9223372036854775807",
    "-9223372036854775808",
    "nan",
    "inf",
    "-inf",
    "2",
    "11",
    "1000000000",
    "true",
    "\"\"",
    "\"3 furlongs\"",
    "\"1 m/s\"",
    "\"-5 K\"",
    "\"250 m/s\"",
    "\"nan GPa\"",
    "[]",
    "[0.0]",
    "[1e300, 1e300]",
    "[-1e300, 1e300, 0.0]",
    "[[0.0, 0.0]]",
    "[[0.0, 1.0], [0.0, 2.0]]",
    "{}",
    "{ kind = \"bogus\" }",
    "{ box = { lo = [1e9, 1e9], hi = [2e9, 2e9] } }",
    "{ box = { lo = [1e9, 1e9, 1e9], hi = [2e9, 2e9, 2e9] } }",
    "{ point = [-1e9, -1e9] }",
];

/// Every path to a value in `v` (tables by key, arrays by index).
fn paths(v: &toml::Value, at: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                at.push(k.clone());
                out.push(at.clone());
                paths(x, at, out);
                at.pop();
            }
        }
        toml::Value::Array(a) => {
            for (k, x) in a.iter().enumerate() {
                at.push(k.to_string());
                out.push(at.clone());
                paths(x, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

fn get_mut<'a>(v: &'a mut toml::Value, path: &[String]) -> Option<&'a mut toml::Value> {
    let mut cur = v;
    for s in path {
        cur = match cur {
            toml::Value::Table(t) => t.get_mut(s)?,
            toml::Value::Array(a) => a.get_mut(s.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(cur)
}

fn parse_value(s: &str) -> Option<toml::Value> {
    let t: toml::Table = toml::from_str(&format!("v = {s}")).ok()?;
    t.get("v").cloned()
}

/// One mutation of `scene`: a value replaced, a key deleted, an array
/// entry duplicated or a table grown a key; described for the report.
fn mutate(rng: &mut Rng, text: &str) -> (String, String) {
    let mut v: toml::Value = toml::from_str::<toml::Table>(text)
        .map(toml::Value::Table)
        .expect("bundled scenes parse");
    let mut all = Vec::new();
    paths(&v, &mut Vec::new(), &mut all);
    let n = 1 + rng.below(3);
    let mut what = Vec::new();
    for _ in 0..n {
        let path = rng.pick(&all).clone();
        let (parent, last) = path.split_at(path.len() - 1);
        let Some(p) = get_mut(&mut v, parent) else {
            continue;
        };
        match rng.below(10) {
            // Plausible but unusual: a number scaled by 10^k, k in -4..=4 (or
            // its sign flipped), so that many mutated scenes still run.
            k @ 6..=9 => {
                if let Some(x) = get_mut(p, last) {
                    let f = if k == 9 {
                        -1.0
                    } else {
                        10f64.powi(rng.below(9) as i32 - 4)
                    };
                    let scaled = match x {
                        toml::Value::Float(v) => Some(toml::Value::Float(*v * f)),
                        toml::Value::Integer(v) => {
                            Some(toml::Value::Integer(((*v as f64) * f).round() as i64))
                        }
                        _ => None,
                    };
                    if let Some(v) = scaled {
                        *x = v;
                        what.push(format!("{} x {f}", path.join(".")));
                    }
                }
            }
            0 => {
                match p {
                    toml::Value::Table(t) => {
                        t.remove(&last[0]);
                    }
                    toml::Value::Array(a) => {
                        if let Ok(i) = last[0].parse::<usize>()
                            && i < a.len()
                        {
                            a.remove(i);
                        }
                    }
                    _ => {}
                }
                what.push(format!("delete {}", path.join(".")));
            }
            1 => {
                if let toml::Value::Array(a) = p
                    && let Ok(i) = last[0].parse::<usize>()
                    && i < a.len()
                {
                    let x = a[i].clone();
                    a.push(x);
                    what.push(format!("duplicate {}", path.join(".")));
                }
            }
            2 => {
                if let Some(toml::Value::Table(t)) = get_mut(p, last) {
                    t.insert("bogus_key".into(), toml::Value::Integer(1));
                    what.push(format!("add {}.bogus_key", path.join(".")));
                }
            }
            _ => {
                let s = *rng.pick(VALUES);
                if let (Some(x), Some(val)) = (get_mut(p, last), parse_value(s)) {
                    *x = val;
                    what.push(format!("{} = {s}", path.join(".")));
                }
            }
        }
    }
    let out = match &v {
        toml::Value::Table(t) => toml::to_string(t).unwrap_or_default(),
        _ => String::new(),
    };
    (out, what.join("; "))
}

/// A random `--set` override: real keys of the scene, made-up keys, empty
/// segments, deep paths and huge values.
fn override_of(rng: &mut Rng, text: &str) -> String {
    let v: toml::Value = toml::from_str::<toml::Table>(text)
        .map(toml::Value::Table)
        .expect("parses");
    let mut all = Vec::new();
    paths(&v, &mut Vec::new(), &mut all);
    let key = match rng.below(8) {
        0 => "time..t_end".to_string(),
        1 => format!("time.{}", vec!["x"; 50 + rng.below(20000)].join(".")),
        2 => "[]".to_string(),
        3 => format!("{}.", rng.pick(&all).join(".")),
        _ => rng.pick(&all).join("."),
    };
    let value = match rng.below(6) {
        0 => "x".repeat(rng.below(200_000)),
        1 => format!(
            "{}{}",
            "[".repeat(rng.below(5000)),
            "]".repeat(rng.below(5000))
        ),
        _ => rng.pick(VALUES).to_string(),
    };
    format!("{key}={value}")
}

/// Load, preflight, build and step a few cycles, in process; a panic is the
/// failure this reports (errors are fine).
fn exercise(text: &str, overrides: &[String]) -> Result<(), String> {
    let r = std::panic::catch_unwind(|| {
        let Ok(scene) = spall_solver::scene::load(text, overrides) else {
            return Ok(());
        };
        let Ok(pre) = preflight(&scene) else {
            return Ok(());
        };
        // Skip runs too big for a unit of a fuzz pass: refinement could
        // reach cells × Σ r^(2l) cells.
        let r2 = f64::from(scene.amr.ratio).powi(2);
        let worst = (pre.cells + pre.static_cells) as f64
            * (0..scene.amr.max_levels)
                .map(|l| r2.powi(l as i32))
                .sum::<f64>();
        if worst > 2e5 {
            return Ok(());
        }
        let finite = |e: spall_solver::diagnostics::Energies| {
            if e.total().is_finite() {
                Ok(())
            } else {
                Err(format!("energies not finite: {e:?}"))
            }
        };
        // Up to three steps of either kind of run; its energies.
        macro_rules! three_steps {
            ($built:expr) => {{
                let Ok(mut sim) = $built else {
                    return Ok(());
                };
                for _ in 0..3 {
                    if sim.finished() || sim.step().is_err() {
                        break;
                    }
                }
                sim.energies()
            }};
        }
        finite(
            if scene.scene.geometry == spall_solver::kernels::Geometry::ThreeD {
                three_steps!(HexSimulation::from_scene(&scene))
            } else {
                three_steps!(Simulation::from_scene(&scene))
            },
        )
    });
    match r {
        Ok(x) => x,
        Err(p) => Err(p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "panic".into())),
    }
}

#[test]
fn mutated_scenes_and_overrides_never_panic_in_process() {
    let scenes = scenes();
    let mut rng = Rng(seed());
    let cases = 2500 * scale();
    let mut failures = Vec::new();
    let start = Instant::now();
    for case in 0..cases {
        let (name, text) = rng.pick(&scenes).clone();
        let (text2, what, sets) = if rng.below(3) == 0 {
            let o = override_of(&mut rng, &text);
            (text.clone(), "override".to_string(), vec![o])
        } else {
            let (t, w) = mutate(&mut rng, &text);
            (t, w, vec![])
        };
        if let Err(e) = exercise(&text2, &sets) {
            let shown: Vec<String> = sets
                .iter()
                .map(|s| spall_solver::error::clip(s, 120))
                .collect();
            failures.push(format!("case {case}: {name}: {what} {shown:?}: {e}"));
        }
    }
    eprintln!(
        "fuzz: {cases} scene cases in {:.1} s, {} failures",
        start.elapsed().as_secs_f64(),
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Run the binary with a time and memory bound; its exit code, or a
/// description of how it did not exit normally.
fn bounded(args: &[String]) -> Result<(i32, String), String> {
    // Address space bounded to 8 GB: a run that tries to take the machine
    // is stopped by the kernel (and reported below as a signal).
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg("ulimit -v 8000000; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_spall"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(|e| e.to_string())?;
    let mut err = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let until = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(st) = child.try_wait().map_err(|e| e.to_string())? {
            break st;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            return Err("hung (killed after 120 s)".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let stderr = reader.join().unwrap_or_default();
    match (status.code(), status.signal()) {
        (Some(c), _) => Ok((c, stderr)),
        (None, Some(s)) => Err(format!("killed by signal {s}: {}", tail(&stderr))),
        _ => Err("no exit status".into()),
    }
}

fn tail(s: &str) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(6)..].join("\n")
}

/// Whether every number in the CSV files and the summary of `out` is finite.
fn outputs_finite(out: &Path) -> Result<(), String> {
    for f in ["cells.csv", "history.csv"] {
        let text = std::fs::read_to_string(out.join(f)).map_err(|e| format!("{f}: {e}"))?;
        for (n, line) in text.lines().enumerate().skip(1) {
            if line.split(',').any(|x| {
                let x = x.trim().to_ascii_lowercase();
                x.contains("nan") || x.contains("inf")
            }) {
                return Err(format!("{f} line {}: {line}", n + 1));
            }
        }
    }
    let s = std::fs::read_to_string(out.join("summary.json")).map_err(|e| e.to_string())?;
    let v: serde_json::Value = serde_json::from_str(&s).map_err(|e| e.to_string())?;
    if v["energy"]["relative_error"]
        .as_f64()
        .is_none_or(|e| !e.is_finite())
    {
        return Err(format!(
            "summary energy error not a number: {}",
            v["energy"]
        ));
    }
    Ok(())
}

#[test]
fn mutated_runs_of_the_binary_exit_cleanly() {
    let scenes = scenes();
    let mut rng = Rng(seed() ^ 0x5eed);
    let dir = tmp("runs");
    std::fs::create_dir_all(&dir).expect("dir");
    let cases = 30 * scale();
    let mut failures = Vec::new();
    let mut codes = [0usize; 4];
    for case in 0..cases {
        let (name, text) = rng.pick(&scenes).clone();
        let scene = dir.join(format!("case{case}.toml"));
        let (mutated, what) = mutate(&mut rng, &text);
        let mut sets = vec![];
        if rng.below(2) == 0 {
            // One argument holds at most 128 KiB on Linux.
            let o = override_of(&mut rng, &text);
            if o.len() < 100_000 {
                sets.push(o);
            }
        }
        std::fs::write(&scene, &mutated).expect("write");
        let out = dir.join(format!("out{case}"));
        let mut args: Vec<String> = [
            "run",
            &scene.to_string_lossy(),
            "--headless",
            "--threads",
            "1",
            "--out",
            &out.to_string_lossy(),
            "--set",
            "time.max_cycles=5",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for s in &sets {
            args.push("--set".into());
            args.push(s.clone());
        }
        let shown = || {
            let s: Vec<String> = sets
                .iter()
                .map(|s| spall_solver::error::clip(s, 80))
                .collect();
            format!("case {case} ({name}: {what} {s:?})")
        };
        match bounded(&args) {
            Ok((0, _)) => {
                codes[0] += 1;
                if let Err(e) = outputs_finite(&out) {
                    failures.push(format!("{}: exit 0 with {e}", shown()));
                }
            }
            Ok((2, _)) => codes[2] += 1,
            Ok((3, _)) => codes[3] += 1,
            Ok((c, err)) => failures.push(format!("{}: exit {c}: {}", shown(), tail(&err))),
            Err(e) => failures.push(format!("{}: {e}", shown())),
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    eprintln!(
        "fuzz: {cases} runs: exit 0 {}, 2 {}, 3 {}; {} failures",
        codes[0],
        codes[2],
        codes[3],
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A short impact run with a checkpoint: the file damaged below.
fn checkpoint(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("base");
    let args: Vec<String> = common::impact_args(
        &out,
        &[
            "--set",
            "time.t_end=6.0",
            "--set",
            "output.checkpoint_every=5.0",
        ],
    );
    let (code, err) = bounded(&args).expect("runs");
    assert_eq!(code, 0, "{err}");
    let mut cps: Vec<_> = std::fs::read_dir(&out)
        .expect("out")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.to_string_lossy().contains("checkpoint_") && p.extension().is_some_and(|e| e == "h5")
        })
        .collect();
    cps.sort();
    cps.first().expect("a checkpoint").clone()
}

fn restart_args(dir: &Path, cp: &Path) -> Vec<String> {
    let out = dir.join("restarted");
    common::impact_args(
        &out,
        &[
            "--restart",
            &cp.to_string_lossy(),
            "--set",
            "time.max_cycles=200",
        ],
    )
}

#[test]
fn damaged_checkpoints_are_refused_naming_the_file() {
    let dir = tmp("checkpoints");
    std::fs::create_dir_all(&dir).expect("dir");
    let cp = checkpoint(&dir);
    let good = std::fs::read(&cp).expect("read");
    let mut rng = Rng(seed() ^ 0xc0de);
    let bad = dir.join("damaged.h5");
    let mut failures = Vec::new();
    let cases = 40 * scale();
    for case in 0..cases {
        let mut b = good.clone();
        let what = match rng.below(4) {
            0 => {
                let n = rng.below(b.len());
                b.truncate(n);
                format!("truncated to {n} bytes")
            }
            1 => {
                let i = rng.below(4096.min(b.len()));
                b[i] ^= 1 << rng.below(8);
                format!("bit flipped in byte {i}")
            }
            2 => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
                format!("bit flipped in byte {i}")
            }
            _ => {
                let i = rng.below(b.len().saturating_sub(64));
                for x in &mut b[i..i + 64] {
                    *x = 0xff;
                }
                format!("64 bytes at {i} overwritten")
            }
        };
        std::fs::write(&bad, &b).expect("write");
        // Either the inspection or the restart: both must exit 2 naming it.
        let args: Vec<String> = if case % 2 == 0 {
            vec!["inspect".into(), bad.to_string_lossy().into_owned()]
        } else {
            restart_args(&dir, &bad)
        };
        match bounded(&args) {
            Ok((2, err)) if err.contains("damaged.h5") => {}
            Ok((c, err)) => {
                failures.push(format!("case {case} ({what}): exit {c}: {}", tail(&err)))
            }
            Err(e) => failures.push(format!("case {case} ({what}): {e}")),
        }
    }
    eprintln!(
        "fuzz: {cases} damaged checkpoints, {} failures",
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Set every value of a patch array (ghost layers included, so interior
/// cells and nodes are hit whatever the layout).
fn mid(v: &mut [f64], x: f64) {
    v.iter_mut().for_each(|y| *y = x);
}

#[test]
fn sealed_checkpoints_with_wrong_values_are_refused_before_a_step() {
    let dir = tmp("edited");
    std::fs::create_dir_all(&dir).expect("dir");
    let cp = checkpoint(&dir);
    let base = spall_viz::h5::read_checkpoint(&cp).expect("reads");
    type Edit = (
        &'static str,
        fn(&mut spall_solver::checkpoint::RunState),
        &'static str,
    );
    let edits: &[Edit] = &[
        (
            "material index out of range",
            |s| s.levels[0].patches[0].material[5] = 99,
            "material",
        ),
        (
            "NaN density",
            |s| mid(&mut s.levels[0].patches[0].cell[2], f64::NAN),
            "density",
        ),
        (
            "negative volume",
            |s| mid(&mut s.levels[0].patches[0].cell[1], -1.0),
            "volume",
        ),
        (
            "infinite x",
            |s| mid(&mut s.levels[0].patches[0].node[0], f64::INFINITY),
            "x",
        ),
        (
            "negative damage",
            |s| {
                if let Some(d) = s.levels[0].patches[0].strength.get_mut(5) {
                    mid(d, -7.0);
                }
            },
            "damage",
        ),
        (
            "short array",
            |s| {
                s.levels[0].patches[0].cell[3].pop();
            },
            "energy",
        ),
        (
            "fine box outside the mesh",
            |s| {
                if s.levels.len() > 1 {
                    let b = &mut s.levels[1].boxes[0];
                    b.hi[0] += 3000;
                }
            },
            "level 1",
        ),
        (
            "overlapping fine boxes",
            |s| {
                if s.levels.len() > 1 {
                    let b = s.levels[1].boxes[0];
                    s.levels[1].boxes.push(b);
                    let p = s.levels[1].patches[0].clone();
                    s.levels[1].patches.push(p);
                }
            },
            "level 1",
        ),
        (
            "zero threshold",
            |s| {
                if let Some(i) = s.indicators.first_mut() {
                    i.threshold = 0.0;
                }
            },
            "threshold",
        ),
        ("NaN time", |s| s.t = f64::NAN, "t = NaN"),
    ];
    let mut failures = Vec::new();
    for (k, (what, edit, says)) in edits.iter().enumerate() {
        let mut state = base.state.clone();
        edit(&mut state);
        let f = dir.join(format!("edited{k}.h5"));
        spall_viz::h5::write_checkpoint(&f, &state, &base.scene).expect("writes");
        match bounded(&restart_args(&dir, &f)) {
            Ok((2, err)) if err.contains(&format!("edited{k}.h5")) && err.contains(says) => {}
            Ok((c, err)) => failures.push(format!("{what}: exit {c}: {}", tail(&err))),
            Err(e) => failures.push(format!("{what}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Send raw bytes to the server and read the whole answer.
fn raw(url: &str, bytes: &[u8]) -> String {
    let addr = url.trim_start_matches("http://");
    let mut s = std::net::TcpStream::connect(addr).expect("connects");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let _ = s.write_all(bytes);
    // A well-formed request asks the server to close; anything else is
    // ended by closing our half (hyper drops a request whose client has
    // half-closed, so the well-formed ones keep it open).
    if !String::from_utf8_lossy(bytes).contains("Connection: close") {
        let _ = s.shutdown(std::net::Shutdown::Write);
    }
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

#[test]
fn malformed_http_requests_get_json_errors_and_the_run_still_obeys() {
    let out = tmp("http");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_spall"));
    cmd.args(common::impact_args(
        &out,
        &["--paused", "--web", "127.0.0.1:0"],
    ));
    let server = common::http::Server::spawn(cmd);
    let url = server.url.clone();
    let mut rng = Rng(seed() ^ 0x4774);
    let big = "a".repeat(100_000);
    let fixed: Vec<Vec<u8>> = vec![
        b"GET /nope HTTP/1.1\r\nHost: x\r\n\r\n".to_vec(),
        b"DELETE /api/status HTTP/1.1\r\nHost: x\r\n\r\n".to_vec(),
        b"PUT /api/command HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\n\r\n{}".to_vec(),
        format!(
            "POST /api/command HTTP/1.1\r\nHost: x\r\nContent-Length: {}\r\n\r\n{big}",
            big.len()
        )
        .into_bytes(),
        format!(
            "POST /api/command HTTP/1.1\r\nHost: x\r\nContent-Length: {}\r\n\r\n{{\"cmd\":\"{big}\"}}",
            big.len() + 10
        )
        .into_bytes(),
        b"POST /api/command HTTP/1.1\r\nHost: x\r\nContent-Length: 9\r\n\r\n{\"cmd\":1}".to_vec(),
        b"POST /api/command HTTP/1.1\r\nHost: x\r\nContent-Length: 60\r\n\r\n{\"cmd\":\"set_threshold\",\"index\":99999999999,\"value\":\"x\"}".to_vec(),
    ];
    // Held at cycle 0 before anything is sent.
    common::http::wait_status(&common::http::agent(), &url, |s| s["status"] == "paused");
    let mut failures = Vec::new();
    for (k, req) in fixed.iter().enumerate() {
        // A server that answers before reading a body closes with bytes
        // unread, and the reset may overtake its answer: ask up to 3 times.
        let mut answer = String::new();
        for _ in 0..3 {
            answer = raw(&url, req);
            if !answer.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let body = answer.split("\r\n\r\n").nth(1).unwrap_or("");
        let json: Result<serde_json::Value, _> = serde_json::from_str(body);
        match json {
            Ok(v)
                if v.get("error")
                    .is_some_and(|e| e.as_str().is_some_and(|s| s.len() < 400)) => {}
            _ => failures.push(format!(
                "request {k}: {}",
                spall_solver::error::clip(&answer, 300)
            )),
        }
    }
    // Garbage: the server answers or closes, and keeps serving.
    for _ in 0..20 * scale() {
        let n = rng.below(3000);
        let junk: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
        let _ = raw(&url, &junk);
    }
    // (A connection the server reset while junk was unread may end a read
    // early: ask up to three times.)
    let mut status = String::new();
    for _ in 0..3 {
        status = raw(
            &url,
            b"GET /api/status HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
        );
        if status.starts_with("HTTP/1.1 200") {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if !status.contains("\"status\":\"paused\"") {
        failures.push(format!("status after the garbage: {status}"));
    }
    let quit = b"POST /api/command HTTP/1.1\r\nHost: x\r\nContent-Length: 14\r\nConnection: close\r\n\r\n{\"cmd\":\"quit\"}";
    let answer = raw(&url, quit);
    let (code, lines) = server.wait();
    // The server finishes its answers before the process ends.
    if !answer.contains("\"ok\":true") {
        failures.push(format!("quit: {answer}"));
    }
    assert!(
        matches!(code, Some(0) | Some(130)),
        "exit {code:?}: {lines:?}"
    );
    assert!(failures.is_empty(), "{}\n{lines:?}", failures.join("\n"));
}

#[test]
fn inputs_that_are_not_scenes_are_refused() {
    let dir = tmp("streams");
    std::fs::create_dir_all(&dir).expect("dir");
    let huge = dir.join("huge.toml");
    let mut f = std::fs::File::create(&huge).expect("create");
    let line = "# padding padding padding padding padding padding padding padding\n";
    for _ in 0..(5 << 20) / line.len() {
        f.write_all(line.as_bytes()).expect("write");
    }
    drop(f);
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xffu8, 0xfe, 0x00, 0x41]).expect("write");
    for (file, says) in [
        ("/dev/zero".to_string(), "larger than"),
        (huge.to_string_lossy().into_owned(), "larger than"),
        (binary.to_string_lossy().into_owned(), "UTF-8"),
        (dir.to_string_lossy().into_owned(), "directory"),
    ] {
        let (code, err) = bounded(&["check".into(), file.clone()]).expect("exits");
        assert_eq!(code, 2, "{file}: {err}");
        assert!(err.contains(says), "{file}: {err}");
    }
    let (code, err) = bounded(&[
        "run".into(),
        inputs("verify/sod.toml"),
        "--headless".into(),
        "--threads".into(),
        "100000".into(),
    ])
    .expect("exits");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--threads"), "{err}");
}

#[test]
fn a_restart_at_or_after_its_end_time_is_refused() {
    let dir = tmp("late");
    std::fs::create_dir_all(&dir).expect("dir");
    let cp = checkpoint(&dir);
    let out = dir.join("again");
    let args = common::impact_args(
        &out,
        &[
            "--restart",
            &cp.to_string_lossy(),
            "--set",
            "time.t_end=1.0",
        ],
    );
    let (code, err) = bounded(&args).expect("exits");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nothing is left to run"), "{err}");
}

#[test]
fn a_long_value_in_a_scene_file_is_not_printed_back() {
    let dir = tmp("long");
    std::fs::create_dir_all(&dir).expect("dir");
    let sod = std::fs::read_to_string(inputs("verify/sod.toml")).expect("sod");
    for (k, value) in [
        format!("\"{} us\"", "x".repeat(100_000)),
        format!("[{}]", "1,".repeat(50_000)),
    ]
    .iter()
    .enumerate()
    {
        let text = sod.replacen("t_end = 0.25", &format!("t_end = {value}"), 1);
        assert_ne!(text, sod);
        let f = dir.join(format!("long{k}.toml"));
        std::fs::write(&f, text).expect("write");
        let (code, err) =
            bounded(&["check".into(), f.to_string_lossy().into_owned()]).expect("exits");
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("time.t_end"), "{err}");
        assert!(err.len() < 2000, "{} bytes of message", err.len());
    }
}

#[test]
fn sealed_3d_checkpoints_with_wrong_values_are_refused_before_a_step() {
    let dir = tmp("edited3");
    std::fs::create_dir_all(&dir).expect("dir");
    let out = dir.join("base");
    let run3 = |out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "run",
            &inputs("paper/impact_3d.toml"),
            "--headless",
            "--threads",
            "1",
            "--out",
            &out.to_string_lossy(),
            "--set",
            "time.t_end=3.0",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let (code, err) =
        bounded(&run3(&out, &["--set", "output.checkpoint_every=2.0"])).expect("runs");
    assert_eq!(code, 0, "{err}");
    let cp = std::fs::read_dir(&out)
        .expect("out")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.to_string_lossy().contains("checkpoint_"))
        .expect("a checkpoint");
    let base = spall_viz::h5::hex::read_checkpoint3(&cp).expect("reads");
    type Edit = (
        &'static str,
        fn(&mut spall_solver::checkpoint::HexState),
        &'static str,
    );
    let edits: &[Edit] = &[
        ("NaN density", |s| mid(&mut s.cell[2], f64::NAN), "density"),
        ("zero volume", |s| mid(&mut s.cell[1], 0.0), "volume"),
        (
            "infinite velocity",
            |s| mid(&mut s.node[4], f64::INFINITY),
            "v",
        ),
        ("negative eps_p", |s| mid(&mut s.stress[5], -1.0), "eps_p"),
        (
            "short array",
            |s| {
                s.cell[3].pop();
            },
            "energy",
        ),
        ("negative time", |s| s.t = -1.0, "t = -1"),
    ];
    let mut failures = Vec::new();
    for (k, (what, edit, says)) in edits.iter().enumerate() {
        let mut state = base.state.clone();
        edit(&mut state);
        let f = dir.join(format!("edited{k}.h5"));
        spall_viz::h5::hex::write_checkpoint3(&f, &state, &base.scene).expect("writes");
        let again = dir.join(format!("again{k}"));
        let args = run3(&again, &["--restart", &f.to_string_lossy()]);
        match bounded(&args) {
            Ok((2, err)) if err.contains(&format!("edited{k}.h5")) && err.contains(says) => {}
            Ok((c, err)) => failures.push(format!("{what}: exit {c}: {}", tail(&err))),
            Err(e) => failures.push(format!("{what}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
