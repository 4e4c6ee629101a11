//! The web API of CONTRACT §5 with a real HTTP client against `spall run --web`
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

fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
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
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install chromium (.ci/run)"
        );
        eprintln!("skipped: chromium is not installed (apt-get install chromium)");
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
            &format!("{}/", srv.url),
        ])
        .stderr(Stdio::null())
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&dom.stdout).into_owned();
    assert!(dom.contains("spall"), "no page:\n{dom}");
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
    assert!(dom.contains("level 2"), "patch map legend missing:\n{dom}");
    let a = agent();
    ok(&a, &srv.url, r#"{"cmd":"quit"}"#);
    let (code, _) = srv.wait();
    assert_eq!(code, Some(130));
}
