//! The web API (docs/workbench.md) with a real HTTP client against `spall run --web`
//! on 127.0.0.1 (every endpoint, every command, the 400s), and the live page in
//! headless Chromium showing a status that updates.

mod common;

use common::http::{Server, agent, get, ok, refused, status, wait_status};
use common::{impact_args, summary, tmp};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// `spall run --headless --web 127.0.0.1:0` on the impact, and its URL.
fn start(out: &Path, extra: &[&str]) -> Server {
    let mut args = vec!["--web", "127.0.0.1:0"];
    args.extend_from_slice(extra);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_spall"));
    cmd.args(impact_args(out, &args));
    Server::spawn(cmd)
}

#[test]
fn every_endpoint_and_command_over_http() {
    let out = tmp("api");
    let srv = start(&out, &["--paused"]);
    let (a, url) = (agent(), srv.url.clone());

    // GET /api/status: every contract field, held at cycle 0.
    let s = wait_status(&a, &url, |s| s["status"] == "paused");
    for key in [
        "t",
        "cycle",
        "dt",
        "paused",
        "advection",
        "amr",
        "indicators",
        "cells",
        "patches",
        "levels",
        "energy_error",
        "grind_ns",
        "status",
    ] {
        assert!(s.get(key).is_some(), "status lacks {key}: {s}");
    }
    assert_eq!(s["cycle"], 0);
    assert_eq!(s["paused"], true);
    assert_eq!(s["amr"], true);
    assert_eq!(s["advection"], false);
    assert_eq!(s["levels"], 3);
    assert_eq!(s["indicators"][0]["field"], "internal_energy");
    assert_eq!(s["indicators"][0]["threshold"], 0.045);
    // The impact has no failure model: no failed cells, no fragment count.
    assert!(
        s["failed_cells"].is_null() && s["fragments"].is_null(),
        "{s}"
    );

    // GET /api/patches: index boxes per level, the base covering 4x12.
    let (code, p) = get(&a, &format!("{url}/api/patches"));
    assert_eq!(code, 200);
    let boxes = p.as_array().expect("an array");
    assert!(boxes.iter().any(|b| b["level"] == 0
        && b["lo"] == serde_json::json!([0, 0])
        && b["hi"] == serde_json::json!([3, 11])));
    assert!(boxes.iter().any(|b| b["level"] == 2), "{p}");
    let n: u64 = s["patches"].as_u64().expect("patches");
    assert_eq!(boxes.len() as u64, n);

    // GET /: the live page, which uses only this API.
    let mut r = a.get(&format!("{url}/")).call().expect("GET /");
    assert_eq!(r.status().as_u16(), 200);
    let html = r.body_mut().read_to_string().expect("html");
    for needle in [
        "/api/status",
        "/api/patches",
        "/api/command",
        "<canvas id=\"map\"",
    ] {
        assert!(html.contains(needle), "page lacks {needle}");
    }

    // step: exactly one cycle.
    ok(&a, &url, r#"{"cmd":"step"}"#);
    let s = wait_status(&a, &url, |s| s["cycle"] == 1);
    assert_eq!(s["status"], "paused");
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(status(&a, &url)["cycle"], 1, "a paused run holds its cycle");

    // set_threshold, set_field reach the solver's indicators.
    ok(
        &a,
        &url,
        r#"{"cmd":"set_threshold","index":0,"value":0.05}"#,
    );
    let s = status(&a, &url);
    assert_eq!(s["indicators"][0]["threshold"], 0.05);
    ok(&a, &url, r#"{"cmd":"set_field","index":0,"field":"eps_p"}"#);
    assert_eq!(status(&a, &url)["indicators"][0]["field"], "eps_p");
    ok(
        &a,
        &url,
        r#"{"cmd":"set_field","index":0,"field":"internal_energy"}"#,
    );

    // set_amr off/on and regrid.
    ok(&a, &url, r#"{"cmd":"set_amr","on":false}"#);
    assert_eq!(status(&a, &url)["amr"], false);
    ok(&a, &url, r#"{"cmd":"set_amr","on":true}"#);
    assert_eq!(status(&a, &url)["amr"], true);
    let v = ok(&a, &url, r#"{"cmd":"regrid"}"#);
    assert!(
        v["message"].as_str().unwrap_or("").contains("regridded"),
        "{v}"
    );

    // Commands this run cannot honour, and bad requests: 400 with a reason.
    refused(&a, &url, r#"{"cmd":"set_advection","on":true}"#, "no ALE");
    let v = ok(&a, &url, r#"{"cmd":"checkpoint"}"#);
    assert!(out.join("checkpoint_1.h5").exists(), "{v}");
    assert!(
        v["message"]
            .as_str()
            .unwrap_or("")
            .contains("checkpoint_1.h5"),
        "{v}"
    );
    refused(&a, &url, "{not json", "invalid JSON");
    refused(&a, &url, r#"["pause"]"#, "JSON object");
    refused(&a, &url, r#"{"command":"pause"}"#, "missing \"cmd\"");
    refused(&a, &url, r#"{"cmd":"explode"}"#, "unknown command");
    refused(&a, &url, r#"{"cmd":"set_threshold","index":0}"#, "value");
    refused(
        &a,
        &url,
        r#"{"cmd":"set_threshold","index":7,"value":1.0}"#,
        "no AMR indicator 7",
    );
    refused(
        &a,
        &url,
        r#"{"cmd":"set_threshold","index":0,"value":-2}"#,
        "positive",
    );
    refused(&a, &url, r#"{"cmd":"set_amr"}"#, "true or false");
    refused(
        &a,
        &url,
        r#"{"cmd":"set_field","index":0,"field":"colour"}"#,
        "unknown indicator field",
    );
    assert_eq!(
        status(&a, &url)["cycle"],
        1,
        "refused commands change nothing"
    );

    // GET /api/mesh: the field view as columns, one value per cell.
    for q in [
        "",
        "?field=eps_p",
        "?field=density",
        "?field=indicator&index=0",
    ] {
        let (code, m) = get(&a, &format!("{url}/api/mesh{q}"));
        assert_eq!(code, 200, "{q}: {m}");
        let n = m["n"].as_u64().expect("n") as usize;
        assert!(n >= 48, "{q}: {n} cells");
        assert_eq!(m["xy"].as_array().map(Vec::len), Some(8 * n), "{q}");
        assert_eq!(m["value"].as_array().map(Vec::len), Some(n), "{q}");
        assert_eq!(m["level"].as_array().map(Vec::len), Some(n), "{q}");
        assert_eq!(m["tagged"].as_array().map(Vec::len), Some(n), "{q}");
        assert!(!m["outlines"].as_array().expect("outlines").is_empty());
        assert_eq!(m["cycle"], 1);
    }
    let (_, m) = get(&a, &format!("{url}/api/mesh?field=density"));
    assert_eq!(m["field"], "density");
    let rho: Vec<f64> = m["value"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_f64())
        .collect();
    // Aluminium (2.74 g/cm3) one step after impact: the cells at the wall
    // compressed by the shock, every cell within 2%.
    assert!(rho.iter().all(|r| (r / 2.74 - 1.0).abs() < 0.02), "{rho:?}");
    assert!(rho.iter().any(|r| *r > 2.77), "no shocked cell: {rho:?}");
    let (_, m) = get(&a, &format!("{url}/api/mesh?field=indicator&index=0"));
    assert_eq!(
        m["threshold"].as_f64(),
        status(&a, &url)["indicators"][0]["threshold"].as_f64()
    );
    for (q, why) in [
        ("?field=colour", "unknown field"),
        ("?field=indicator&index=7", "no indicator 7"),
        ("?field=indicator&index=-1", "non-negative integer"),
    ] {
        let (code, e) = get(&a, &format!("{url}/api/mesh{q}"));
        assert_eq!(code, 400, "{q}");
        assert!(e["error"].as_str().unwrap_or("").contains(why), "{q}: {e}");
    }
    // GET /api/history: the recent points as columns of equal length.
    let (code, h) = get(&a, &format!("{url}/api/history"));
    assert_eq!(code, 200);
    let len = h["t"].as_array().map(Vec::len).unwrap_or(0);
    assert!(len >= 2, "{h}");
    for col in [
        "cycle",
        "dt",
        "energy",
        "energy_error",
        "max_eps_p",
        "cells_per_level",
    ] {
        assert_eq!(h[col].as_array().map(Vec::len), Some(len), "{col}");
    }
    assert_eq!(h["cells_per_level"][0].as_array().map(Vec::len), Some(3));

    // resume, then pause holds the count.
    ok(&a, &url, r#"{"cmd":"resume"}"#);
    let s = wait_status(&a, &url, |s| {
        s["status"] == "running" && s["cycle"].as_u64() > Some(5)
    });
    assert_eq!(s["paused"], false);
    ok(&a, &url, r#"{"cmd":"pause"}"#);
    let held = wait_status(&a, &url, |s| s["status"] == "paused")["cycle"].clone();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(status(&a, &url)["cycle"], held);

    // quit: the process writes its outputs and exits; the summary says why.
    ok(&a, &url, r#"{"cmd":"quit"}"#);
    let (code, lines) = srv.wait();
    assert_eq!(
        code,
        Some(130),
        "a stopped run is not a completed one: {lines:?}"
    );
    let summary = summary(&out);
    assert_eq!(summary["status"], "failed");
    assert!(
        summary["error"]
            .as_str()
            .unwrap_or("")
            .contains("stopped by the user")
    );
    assert_eq!(summary["cycles"], held);
    assert!(out.join("cells.csv").exists() && out.join("history.csv").exists());
}

/// Debian's Chromium, or `None` (the test is skipped, except in CI, which
/// must install it).
fn chromium() -> Option<PathBuf> {
    let found = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists());
    if found.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install chromium (.ci/run)"
        );
        eprintln!("skipped: chromium is not installed (apt-get install chromium)");
    }
    found
}

/// The cycle shown by the page, and the cycle it showed first (`data-first`).
fn page_cycles(dom: &str) -> (u64, u64, u64) {
    let cell = dom
        .split("id=\"cycle\"")
        .nth(1)
        .unwrap_or_else(|| panic!("no cycle cell in\n{dom}"));
    let first = cell
        .split("data-first=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no data-first in {cell:.200}"));
    let now = cell
        .split('>')
        .nth(1)
        .and_then(|s| s.split('<').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no cycle in {cell:.200}"));
    let updates = dom
        .split("id=\"updates\">")
        .nth(1)
        .and_then(|s| s.split('<').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (first, now, updates)
}

#[test]
fn the_live_page_shows_a_status_that_updates_in_headless_chromium() {
    let Some(browser) = chromium() else {
        return;
    };
    let out = tmp("page");
    // A run long enough to watch: the impact on a finer base, to 1 ms.
    let srv = start(
        &out,
        &["--set", "mesh.cells=[8,24]", "--set", "time.t_end=1000.0"],
    );
    let profile = tmp("chromium-profile");
    let dom = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            &format!("--user-data-dir={}", profile.display()),
            "--virtual-time-budget=4000",
            "--dump-dom",
            // Move indicator 0's threshold slider to 0.03 and release it.
            &format!("{}/#slider=0:0.03", srv.url),
        ])
        .stderr(Stdio::null())
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&dom.stdout).into_owned();
    assert!(dom.contains("spall"), "no page:\n{dom}");
    // The slider's threshold reached the solver (a slider step is 1/100 of
    // a decade, 2.3%).
    let a = agent();
    let thr = status(&a, &srv.url)["indicators"][0]["threshold"]
        .as_f64()
        .unwrap_or(0.0);
    assert!(
        (thr / 0.03 - 1.0).abs() < 0.025,
        "threshold {thr} after the slider"
    );
    // The plots hold the history from the first poll.
    for id in ["energy", "dtplot", "epsplot", "cellsplot"] {
        let points: u64 = dom
            .split(&format!("id=\"{id}\""))
            .nth(1)
            .and_then(|c| c.split("data-points=\"").nth(1))
            .and_then(|c| c.split('"').next())
            .and_then(|c| c.parse().ok())
            .unwrap_or(0);
        assert!(points >= 3, "plot {id} holds {points} points");
    }
    let (first, now, updates) = page_cycles(&dom);
    assert!(updates >= 3, "the page polled {updates} times:\n{dom}");
    assert!(
        now > first,
        "the status did not update: cycle {first} -> {now}"
    );
    assert!(
        dom.split("id=\"status\"").nth(1).is_some_and(|c| c
            .split("</td>")
            .next()
            .is_some_and(|c| c.ends_with(">running"))),
        "status is not running:\n{dom}"
    );
    assert!(dom.contains("Aluminium bar"), "title missing");
    assert!(dom.contains("level 2"), "field view legend missing:\n{dom}");
    ok(&a, &srv.url, r#"{"cmd":"quit"}"#);
    let (code, _) = srv.wait();
    assert_eq!(code, Some(130));
}

/// Colour of level 0's cells in the page's field view.
const LEVEL0: [u8; 3] = [0x46, 0x50, 0x6e];

fn near(p: &[u8], c: [u8; 3], tol: i32) -> bool {
    (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() <= tol)
}

#[test]
fn the_expanding_ring_is_drawn_as_a_ring_in_headless_chromium() {
    let Some(browser) = chromium() else {
        return;
    };
    let out = tmp("ring-page");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_spall"));
    cmd.args([
        "run",
        &common::inputs("paper/expanding_ring.toml"),
        "--headless",
        "--paused",
        "--threads",
        "1",
        "--web",
        "127.0.0.1:0",
        "--out",
        out.to_str().unwrap_or(""),
    ]);
    let srv = Server::spawn(cmd);
    let shot = out.join("ring.png");
    let profile = tmp("chromium-ring");
    let o = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            &format!("--user-data-dir={}", profile.display()),
            "--window-size=900,480",
            "--virtual-time-budget=4000",
            &format!("--screenshot={}", shot.display()),
            &format!("{}/#only-map", srv.url),
        ])
        .stderr(Stdio::null())
        .output()
        .expect("chromium runs");
    assert!(o.status.success(), "chromium failed");
    let a = agent();
    ok(&a, &srv.url, r#"{"cmd":"quit"}"#);
    let _ = srv.wait();

    let file = std::fs::File::open(&shot).expect("the screenshot");
    let mut png = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("a PNG");
    let mut buf = vec![0; png.output_buffer_size().expect("size")];
    let info = png.next_frame(&mut buf).expect("a frame");
    let (w, h) = (info.width as usize, info.height as usize);
    let ch = info.color_type.samples();
    let px = |x: usize, y: usize| &buf[(y * w + x) * ch..(y * w + x) * ch + 3];
    // The ring's pixels (level 0's colour) and their bounding box.
    let (mut x0, mut x1, mut y0, mut y1, mut n) = (w, 0, h, 0, 0usize);
    for y in 0..h {
        for x in 0..w {
            if near(px(x, y), LEVEL0, 12) {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                n += 1;
            }
        }
    }
    assert!(n > 500, "{n} ring pixels");
    let (cx, cy) = ((x0 + x1) as f64 / 2.0, (y0 + y1) as f64 / 2.0);
    let (rx, ry) = ((x1 - x0) as f64 / 2.0, (y1 - y0) as f64 / 2.0);
    // Round, not a strip: as tall as wide, and most of the window's height.
    assert!((rx / ry - 1.0).abs() < 0.03, "{rx} x {ry}");
    assert!(ry > 0.4 * h as f64, "radius {ry} of {h}");
    // On the annulus at every angle (within the ring's own width), off it
    // inside and at the centre.
    let width = 0.03 * ry;
    for k in 0..16 {
        let a = std::f64::consts::TAU * k as f64 / 16.0;
        let hit = (0..=(2.0 * width) as usize + 2).any(|d| {
            let r = ry - d as f64;
            let (x, y) = (cx + r * a.cos(), cy - r * a.sin());
            near(px(x.round() as usize, y.round() as usize), LEVEL0, 24)
        });
        assert!(hit, "no ring at angle {a:.2}");
        for f in [0.0, 0.5, 0.8] {
            let (x, y) = (cx + f * ry * a.cos(), cy - f * ry * a.sin());
            let p = px(x.round() as usize, y.round() as usize);
            assert!(
                !near(p, LEVEL0, 40),
                "ring colour inside at {f} x radius, angle {a:.2}: {p:?}"
            );
        }
    }
}

#[test]
fn the_final_state_is_served_until_quit() {
    let out = tmp("held");
    let srv = start(&out, &["--set", "time.t_end=2.0"]);
    let (a, url) = (agent(), srv.url.clone());
    let s = wait_status(&a, &url, |s| s["status"] == "completed");
    // The outputs are written before the final state is held.
    assert_eq!(summary(&out)["status"], "completed");
    let (code, m) = get(&a, &format!("{url}/api/mesh?field=eps_p"));
    assert_eq!((code, m["cycle"].clone()), (200, s["cycle"].clone()));
    refused(&a, &url, r#"{"cmd":"step"}"#, "the run has ended");
    refused(&a, &url, r#"{"cmd":"resume"}"#, "the run has ended");
    let c = ok(&a, &url, r#"{"cmd":"checkpoint"}"#);
    assert!(
        c["message"]
            .as_str()
            .unwrap_or("")
            .contains("checkpoint written"),
        "{c}"
    );
    ok(
        &a,
        &url,
        r#"{"cmd":"set_threshold","index":0,"value":0.03}"#,
    );
    ok(&a, &url, r#"{"cmd":"regrid"}"#);
    assert_eq!(
        status(&a, &url)["cycle"],
        s["cycle"],
        "nothing steps after the end"
    );
    ok(&a, &url, r#"{"cmd":"quit"}"#);
    let (code, lines) = srv.wait();
    assert_eq!(
        code,
        Some(0),
        "a completed run exits 0 after quit: {lines:?}"
    );
    assert!(common::checkpoints(&out).len() == 1);
}
