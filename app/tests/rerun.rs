//! The Rerun flags of `spall run`: `--rerun FILE.rrd` records (and `spall
//! inspect` reads it back), `--rerun-serve` serves the Rerun web viewer and its
//! gRPC source from the process on 127.0.0.1 and keeps them up after the run
//! until Ctrl-C.

mod common;

use common::{assert_ok, impact_args, spall, tmp};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

/// Two distinct free ports (both held while they are chosen).
fn free_ports() -> (u16, u16) {
    let a = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    let b = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    let port = |l: &std::net::TcpListener| l.local_addr().map(|a| a.port()).expect("port");
    (port(&a), port(&b))
}

#[test]
fn rerun_records_a_file_that_inspect_reads() {
    let out = tmp("file");
    let o = common::run_impact(
        &out,
        &[
            "--rerun",
            "run.rrd",
            "--set",
            "time.t_end=10.0",
            "--set",
            "output.rerun_every=1.0",
        ],
    );
    assert_ok(&o);
    let rrd = out.join("run.rrd");
    assert!(
        rrd.exists(),
        "a bare file name goes into the output directory"
    );
    let o = spall(&["inspect", rrd.to_str().unwrap_or("")]);
    assert_ok(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    // Frames at t = 0, 1, ..., 10 us: 11, on 3 levels; the four fields, the
    // indicator's value and the cells a regrid would tag.
    assert!(text.contains("frames: 11; levels recorded: 3"), "{text}");
    assert!(
        text.contains("fields: damage, density, eps_p, indicator_0, pressure, tagged"),
        "{text}"
    );
    assert!(
        text.contains("sim_time 0.000000e0 .. 1.000000e1 us"),
        "{text}"
    );
    // Not a recording: exit 2 with the reason.
    let junk = out.join("junk.rrd");
    std::fs::write(&junk, b"definitely not rerun").expect("write");
    let o = spall(&["inspect", junk.to_str().unwrap_or("")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("junk.rrd"));
}

#[test]
fn rerun_serve_serves_the_web_viewer_and_its_source() {
    let out = tmp("serve");
    let (web, grpc) = free_ports();
    let (web_s, grpc_s) = (web.to_string(), grpc.to_string());
    let mut child = Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(impact_args(
            &out,
            &[
                "--rerun-serve",
                "--rerun-web-port",
                &web_s,
                "--rerun-grpc-port",
                &grpc_s,
                "--set",
                "time.t_end=5.0",
            ],
        ))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spall starts");
    let err = child.stderr.take().expect("stderr");
    let mut lines = BufReader::new(err).lines().map_while(Result::ok);
    let url = lines
        .by_ref()
        .find_map(|l| {
            l.strip_prefix("rerun: serving the web viewer on ")
                .map(str::to_string)
        })
        .expect("the viewer's address");
    assert!(url.starts_with(&format!("http://127.0.0.1:{web}")), "{url}");
    assert!(url.contains(&format!("127.0.0.1%3A{grpc}")), "{url}");
    // The run ends; the viewer stays up.
    assert!(lines.any(|l| l.contains("the web viewer stays up")));
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .timeout_global(Some(Duration::from_secs(60)))
        .build()
        .into();
    let mut r = agent.get(&url).call().expect("GET the viewer");
    assert_eq!(r.status().as_u16(), 200);
    let html = r.body_mut().read_to_string().expect("html");
    assert!(html.contains("re_viewer_bg.wasm"), "{html:.300}");
    let mut r = agent
        .get(&format!("http://127.0.0.1:{web}/re_viewer_bg.wasm"))
        .call()
        .expect("GET the wasm");
    assert_eq!(r.status().as_u16(), 200);
    let wasm = r
        .body_mut()
        .with_config()
        .limit(200_000_000)
        .read_to_vec()
        .expect("wasm");
    assert!(
        wasm.starts_with(b"\0asm") && wasm.len() > 1_000_000,
        "{}",
        wasm.len()
    );
    assert!(
        std::net::TcpStream::connect(("127.0.0.1", grpc)).is_ok(),
        "the gRPC source listens"
    );
    // Ctrl-C ends it; the run had completed.
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(kill.success());
    let status = child.wait().expect("exit");
    assert_eq!(status.code(), Some(0));
    assert!(out.join("summary.json").exists());
}
