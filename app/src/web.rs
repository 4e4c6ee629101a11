//! The web server (axum): JSON status and patch boxes, the
//! command endpoint, and a live page at `/` that uses only this API. It runs on
//! its own thread with a single-threaded tokio runtime, so it takes no core
//! from the solver; it reads the solver's snapshots and sends the same
//! commands as the TUI.

use crate::steer::{Command, Handle, Snapshot};
use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::{Value, json};
use spall_solver::diagnostics::view::{Colouring, FieldView, ViewField};
use std::net::{SocketAddr, TcpListener, ToSocketAddrs};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// The live page (static; it polls the API).
const PAGE: &str = include_str!("web/index.html");

/// Bind `addr`: `PORT`, `:PORT`, `HOST:PORT`. Without a host the server binds
/// 127.0.0.1 (never all interfaces unless asked, e.g. `0.0.0.0:8080`).
pub fn bind(addr: &str) -> Result<TcpListener, String> {
    let a = addr.trim();
    let spec = if let Some(port) = a.strip_prefix(':') {
        format!("127.0.0.1:{port}")
    } else if a.parse::<u16>().is_ok() {
        format!("127.0.0.1:{a}")
    } else {
        a.to_string()
    };
    let addrs: Vec<SocketAddr> = spec
        .to_socket_addrs()
        .map_err(|e| format!("not an address (PORT, :PORT or HOST:PORT): {e}"))?
        .collect();
    let first = addrs
        .first()
        .ok_or_else(|| "the address resolves to nothing".to_string())?;
    TcpListener::bind(first).map_err(|e| format!("cannot listen on {first}: {e}"))
}

#[derive(Clone)]
struct AppState {
    handle: Handle,
    watch: watch::Receiver<Arc<Snapshot>>,
    /// The last `/api/mesh` answer: built again for a newer snapshot or
    /// another field at most every [`MESH_EVERY`].
    mesh: Arc<std::sync::Mutex<Option<MeshCache>>>,
}

/// A built `/api/mesh` answer and what it was built from.
struct MeshCache {
    serial: u64,
    which: MeshField,
    built: std::time::Instant,
    body: Bytes,
}

/// Least time between two `/api/mesh` answers built afresh (others get the
/// last one): drawing costs the solver nothing, but serialising tens of
/// thousands of cells should not run for every poll of every client.
pub const MESH_EVERY: Duration = Duration::from_millis(200);

/// A running web server: its URL, and how to stop it.
pub struct Served {
    /// The page's URL.
    pub url: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Served {
    /// Stop taking connections and let the requests in flight finish (the
    /// answer to `quit` reaches its client before the process ends), waiting
    /// at most `grace`.
    pub fn finish(mut self, grace: Duration) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let until = std::time::Instant::now() + grace;
            while !t.is_finished() && std::time::Instant::now() < until {
                std::thread::sleep(Duration::from_millis(5));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

/// Serve on `listener` from a thread of its own.
pub fn serve(
    listener: TcpListener,
    handle: Handle,
    watch: watch::Receiver<Arc<Snapshot>>,
) -> Result<Served, String> {
    listener
        .set_nonblocking(true)
        .map_err(|e| format!("cannot configure the socket: {e}"))?;
    let local = listener
        .local_addr()
        .map_err(|e| format!("cannot read the bound address: {e}"))?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the web runtime: {e}"))?;
    let app = router(AppState {
        handle,
        watch,
        mesh: Arc::default(),
    });
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let thread = std::thread::Builder::new()
        .name("spall-web".into())
        .spawn(move || {
            runtime.block_on(async move {
                match tokio::net::TcpListener::from_std(listener) {
                    Ok(l) => {
                        let stopped = async {
                            let _ = rx.await;
                        };
                        if let Err(e) = axum::serve(l, app).with_graceful_shutdown(stopped).await {
                            eprintln!("error: the web server stopped: {e}");
                        }
                    }
                    Err(e) => eprintln!("error: the web server cannot listen: {e}"),
                }
            });
        })
        .map_err(|e| format!("cannot start the web thread: {e}"))?;
    Ok(Served {
        url: format!("http://{local}/"),
        stop: Some(tx),
        thread: Some(thread),
    })
}

fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/api/status", get(status))
        .route("/api/patches", get(patches))
        .route("/api/mesh", get(mesh))
        .route("/api/history", get(history))
        .route("/api/command", post(command))
        .fallback(not_found)
        .method_not_allowed_fallback(not_allowed)
        .layer(axum::extract::DefaultBodyLimit::max(BODY_MAX))
        .with_state(state)
}

/// The largest command body taken (a command is tens of bytes).
pub const BODY_MAX: usize = 16 * 1024;

async fn not_found(uri: axum::http::Uri) -> Response {
    json_response(
        StatusCode::NOT_FOUND,
        json!({ "error": format!(
            "no such page or endpoint: {}; the API is GET /api/status, /api/patches, /api/mesh, /api/history, POST /api/command",
            spall_solver::error::clip(uri.path(), 100)
        ) }),
    )
}

async fn not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> Response {
    json_response(
        StatusCode::METHOD_NOT_ALLOWED,
        json!({ "error": format!(
            "{method} is not allowed on {}: GET /api/status, /api/patches, /api/mesh and /api/history, POST /api/command",
            spall_solver::error::clip(uri.path(), 100)
        ) }),
    )
}

async fn page() -> Html<&'static str> {
    Html(PAGE)
}

/// The status object of `GET /api/status` (plus a few extra fields).
pub fn status_json(s: &Snapshot) -> Value {
    json!({
        "t": s.t,
        "cycle": s.cycle,
        "dt": s.dt,
        "paused": s.paused,
        "advection": s.advection.unwrap_or(false),
        "amr": s.amr,
        "indicators": s.indicators,
        "cells": s.cells(),
        "patches": s.patches(),
        "levels": s.cells_per_level.len(),
        "energy_error": s.energy_error,
        "grind_ns": s.grind_ns,
        "status": s.status.name(),
        // Beyond the contract:
        "title": s.title,
        "t_end": s.t_end,
        "ale": s.advection.is_some(),
        "adaptive": s.adaptive,
        "energy": s.energy,
        "amr_overhead": s.amr_overhead,
        "failed_cells": s.failed_cells,
        "fragments": s.fragments,
        "cells_per_level": s.cells_per_level,
        "patches_per_level": s.patches_per_level,
        "base_cells": s.base_cells,
        "ratio": s.ratio,
        "ranks": s.ranks,
        "message": s.message,
        "error": s.error,
        "serial": s.serial,
    })
}

async fn status(State(st): State<AppState>) -> Response {
    let s = st.watch.borrow().clone();
    json_response(StatusCode::OK, status_json(&s))
}

async fn patches(State(st): State<AppState>) -> Response {
    let s = st.watch.borrow().clone();
    json_response(StatusCode::OK, json!(s.boxes))
}

/// What `/api/mesh` colours the cells by.
pub type MeshField = Colouring;

/// Parse the query of `/api/mesh`:
/// `field=levels|eps_p|damage|pressure|density|internal_energy|indicator`
/// and, for the indicator, `index=k` (default 0).
pub fn parse_mesh_field(field: Option<&str>, index: Option<&str>) -> Result<MeshField, String> {
    let names = "levels, eps_p, damage, pressure, density, internal_energy, indicator";
    match field.unwrap_or("levels") {
        "levels" => Ok(Colouring::Levels),
        "indicator" => index
            .map_or(Ok(0), |i| {
                i.parse::<usize>().map_err(|_| {
                    format!(
                        "index must be a non-negative integer, not {:?}",
                        spall_solver::error::clip(i, 40)
                    )
                })
            })
            .map(Colouring::Indicator),
        f => ViewField::from_name(f)
            .map(Colouring::Field)
            .ok_or_else(|| {
                format!(
                    "unknown field {:?}; one of {names}",
                    spall_solver::error::clip(f, 40)
                )
            }),
    }
}

/// Append `v` as JSON (shortest form that reads back as the same `f32`;
/// `null` when not finite).
fn push_f32(out: &mut String, v: f32) {
    use std::fmt::Write;
    if v.is_finite() {
        let _ = write!(out, "{v}");
    } else {
        out.push_str("null");
    }
}

fn push_list<T>(
    out: &mut String,
    items: impl IntoIterator<Item = T>,
    mut f: impl FnMut(&mut String, T),
) {
    out.push('[');
    for (k, x) in items.into_iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        f(out, x);
    }
    out.push(']');
}

/// The body of `GET /api/mesh`: the field view of a snapshot as compact
/// JSON (see the workbench docs): `n` cells with `level[n]`, `xy[8n]` (the
/// four corners counter-clockwise, x then y), `value[n]` of the chosen
/// field, `tagged[n]` (0/1), its `range`, the view's `bounds`, the `block`
/// size of a decimated view, the indicator's `threshold` on level 0, its
/// `level_factor` (level l tags above threshold × factor^l) and the
/// `thresholds` on each level the view draws, and the patch
/// `outlines` (`level`, `rank`, `xy`). `Err` names an indicator the scene
/// lacks.
pub fn mesh_json(s: &Snapshot, view: &FieldView, which: MeshField) -> Result<String, String> {
    use std::fmt::Write;
    let indicator = match which {
        Colouring::Indicator(k) => Some(s.indicators.get(k).ok_or_else(|| {
            format!(
                "the scene has {} AMR indicator(s); no indicator {k}",
                s.indicators.len()
            )
        })?),
        _ => None,
    };
    let threshold = indicator.map(|i| i.threshold);
    let level_factor = indicator.map_or(1.0, |i| i.level_factor);
    // The threshold on each level the view draws (what its tags compare).
    let levels = view
        .cells
        .iter()
        .map(|c| usize::from(c.level) + 1)
        .max()
        .unwrap_or(0);
    let thresholds: Option<Vec<f64>> =
        indicator.map(|i| (0..levels).map(|l| i.threshold_on(l)).collect());
    let (lo, hi) = view.colour_range(which);
    let n = view.cells.len();
    let mut out = String::with_capacity(64 * n + 256);
    let _ = write!(
        out,
        "{{\"serial\":{},\"t\":{},\"cycle\":{},\"status\":\"{}\",\"field\":\"{}\",\"index\":{},\"threshold\":{},\"level_factor\":{},\"thresholds\":{},\"block\":{},\"n\":{n},\"bounds\":",
        s.serial,
        serde_json::to_string(&s.t).unwrap_or_else(|_| "null".into()),
        s.cycle,
        s.status.name(),
        which.name(),
        match which {
            Colouring::Indicator(k) => k.to_string(),
            _ => "null".into(),
        },
        threshold.map_or("null".into(), |t| serde_json::to_string(&t)
            .unwrap_or_else(|_| "null".into())),
        serde_json::to_string(&level_factor).unwrap_or_else(|_| "1".into()),
        serde_json::to_string(&thresholds).unwrap_or_else(|_| "null".into()),
        view.block,
    );
    let [b0, b1] = view.bounds;
    push_list(&mut out, [b0[0], b0[1], b1[0], b1[1]], push_f32);
    out.push_str(",\"range\":");
    push_list(&mut out, [lo, hi], push_f32);
    out.push_str(",\"level\":");
    push_list(&mut out, view.cells.iter(), |o, c| {
        let _ = write!(o, "{}", c.level);
    });
    out.push_str(",\"xy\":");
    push_list(
        &mut out,
        view.cells
            .iter()
            .flat_map(|c| c.corners.into_iter().flatten()),
        push_f32,
    );
    out.push_str(",\"value\":");
    push_list(&mut out, 0..n, |o, c| push_f32(o, view.value(c, which)));
    out.push_str(",\"tagged\":");
    push_list(&mut out, view.cells.iter(), |o, c| {
        o.push(if c.tagged { '1' } else { '0' });
    });
    out.push_str(",\"outlines\":");
    push_list(&mut out, view.outlines.iter(), |o, l| {
        let _ = write!(o, "{{\"level\":{},\"rank\":{},\"xy\":", l.level, l.rank);
        push_list(o, l.points.iter().flatten().copied(), push_f32);
        o.push('}');
    });
    out.push('}');
    Ok(out)
}

/// The value of `key` in a URL query (`a=1&b=2`; values are plain names
/// and numbers, so no percent-decoding).
fn query_value<'a>(query: Option<&'a str>, key: &str) -> Option<&'a str> {
    query?
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == key)
        .map(|(_, v)| v)
}

async fn mesh(State(st): State<AppState>, uri: axum::http::Uri) -> Response {
    let which = match parse_mesh_field(
        query_value(uri.query(), "field"),
        query_value(uri.query(), "index"),
    ) {
        Ok(w) => w,
        Err(e) => return bad(e),
    };
    let s = st.watch.borrow().clone();
    let Some(view) = s.view.clone() else {
        return json_response(
            StatusCode::SERVICE_UNAVAILABLE,
            json!({ "error": "no field view yet (the run is starting)" }),
        );
    };
    let Ok(mut cache) = st.mesh.lock() else {
        return json_response(
            StatusCode::INTERNAL_SERVER_ERROR,
            json!({ "error": "the mesh cache is unusable after a failed request" }),
        );
    };
    let fresh = cache.as_ref().is_some_and(|c| {
        c.which == which && (c.serial == s.serial || c.built.elapsed() < MESH_EVERY)
    });
    if !fresh {
        let body = match mesh_json(&s, &view, which) {
            Ok(b) => b,
            Err(e) => return bad(e),
        };
        *cache = Some(MeshCache {
            serial: s.serial,
            which,
            built: std::time::Instant::now(),
            body: Bytes::from(body),
        });
    }
    // A shared buffer: every client of one answer reads the same bytes.
    let body = cache.as_ref().map(|c| c.body.clone()).unwrap_or_default();
    drop(cache);
    (
        StatusCode::OK,
        [
            (header::CACHE_CONTROL, "no-store"),
            (header::CONTENT_TYPE, "application/json"),
        ],
        body,
    )
        .into_response()
}

/// The body of `GET /api/history`: the snapshot's recent points (oldest
/// first) as columns.
pub fn history_json(s: &Snapshot) -> Value {
    let h = &s.history;
    json!({
        "cycle": h.iter().map(|p| p.cycle).collect::<Vec<_>>(),
        "t": h.iter().map(|p| p.t).collect::<Vec<_>>(),
        "dt": h.iter().map(|p| p.dt).collect::<Vec<_>>(),
        "energy": h.iter().map(|p| p.energy).collect::<Vec<_>>(),
        "energy_error": h.iter().map(|p| p.energy_error).collect::<Vec<_>>(),
        "max_eps_p": h.iter().map(|p| p.max_eps_p).collect::<Vec<_>>(),
        "cells_per_level": h.iter().map(|p| p.cells_per_level.clone()).collect::<Vec<_>>(),
    })
}

async fn history(State(st): State<AppState>) -> Response {
    let s = st.watch.borrow().clone();
    json_response(StatusCode::OK, history_json(&s))
}

fn json_response(code: StatusCode, v: Value) -> Response {
    (code, [(header::CACHE_CONTROL, "no-store")], axum::Json(v)).into_response()
}

fn bad(msg: impl Into<String>) -> Response {
    json_response(StatusCode::BAD_REQUEST, json!({ "error": msg.into() }))
}

/// Parse a command body of `POST /api/command` (plus `set_field`).
pub fn parse_command(body: &[u8]) -> Result<Command, String> {
    let v: Value = serde_json::from_slice(body).map_err(|e| format!("invalid JSON: {e}"))?;
    let obj = v
        .as_object()
        .ok_or_else(|| "the body must be a JSON object with a \"cmd\"".to_string())?;
    let cmd = obj
        .get("cmd")
        .and_then(Value::as_str)
        .ok_or_else(|| "missing \"cmd\" (a string)".to_string())?;
    let index = || -> Result<usize, String> {
        obj.get("index")
            .and_then(Value::as_u64)
            .map(|i| i as usize)
            .ok_or_else(|| format!("{cmd} needs \"index\": a non-negative integer"))
    };
    let on = || -> Result<bool, String> {
        obj.get("on")
            .and_then(Value::as_bool)
            .ok_or_else(|| format!("{cmd} needs \"on\": true or false"))
    };
    Ok(match cmd {
        "pause" => Command::Pause,
        "resume" => Command::Resume,
        "step" => Command::Step,
        "regrid" => Command::Regrid,
        "checkpoint" => Command::Checkpoint,
        "quit" => Command::Quit,
        "set_threshold" => {
            let index = index()?;
            let value = obj
                .get("value")
                .and_then(Value::as_f64)
                .ok_or_else(|| "set_threshold needs \"value\": a number".to_string())?;
            Command::SetThreshold { index, value }
        }
        "set_field" => {
            let index = index()?;
            let field = obj
                .get("field")
                .and_then(Value::as_str)
                .ok_or_else(|| "set_field needs \"field\": a field name".to_string())?;
            Command::SetField {
                index,
                field: field.to_string(),
            }
        }
        "set_advection" => Command::SetAdvection(on()?),
        "set_amr" => Command::SetAmr(on()?),
        other => {
            return Err(format!(
                "unknown command {:?}; one of pause, resume, step, regrid, checkpoint, quit, \
                 set_threshold, set_field, set_advection, set_amr",
                spall_solver::error::clip(other, 40)
            ));
        }
    })
}

async fn command(
    State(st): State<AppState>,
    body: Result<Bytes, axum::extract::rejection::BytesRejection>,
) -> Response {
    let body = match body {
        Ok(b) => b,
        Err(e) => {
            let code = e.status();
            let what = if code == StatusCode::PAYLOAD_TOO_LARGE {
                format!(
                    "the body is larger than {BODY_MAX} bytes; a command is a small JSON object"
                )
            } else {
                format!("cannot read the body: {e}")
            };
            return json_response(code, json!({ "error": what }));
        }
    };
    let cmd = match parse_command(&body) {
        Ok(c) => c,
        Err(e) => return bad(e),
    };
    // After the end of a run its final state is held until quit: the
    // solver still takes what acts on it (and says what it refuses).
    let Some(rx) = st.handle.request(cmd) else {
        return bad("the run has ended; it takes no more commands");
    };
    // A command waits for the step in progress; a minute covers any step.
    match tokio::time::timeout(Duration::from_secs(60), rx).await {
        Ok(Ok(Ok(message))) => {
            json_response(StatusCode::OK, json!({ "ok": true, "message": message }))
        }
        Ok(Ok(Err(reason))) => bad(reason),
        Ok(Err(_)) => bad("the run ended before it took the command"),
        Err(_) => json_response(
            StatusCode::SERVICE_UNAVAILABLE,
            json!({ "error": "the solver did not take the command within 60 s" }),
        ),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse_as_in_the_contract() {
        let p = |s: &str| parse_command(s.as_bytes());
        assert_eq!(p(r#"{"cmd":"pause"}"#), Ok(Command::Pause));
        assert_eq!(p(r#"{"cmd":"resume"}"#), Ok(Command::Resume));
        assert_eq!(p(r#"{"cmd":"step"}"#), Ok(Command::Step));
        assert_eq!(p(r#"{"cmd":"regrid"}"#), Ok(Command::Regrid));
        assert_eq!(p(r#"{"cmd":"checkpoint"}"#), Ok(Command::Checkpoint));
        assert_eq!(p(r#"{"cmd":"quit"}"#), Ok(Command::Quit));
        assert_eq!(
            p(r#"{"cmd":"set_threshold","index":1,"value":0.05}"#),
            Ok(Command::SetThreshold {
                index: 1,
                value: 0.05
            })
        );
        assert_eq!(
            p(r#"{"cmd":"set_advection","on":true}"#),
            Ok(Command::SetAdvection(true))
        );
        assert_eq!(
            p(r#"{"cmd":"set_amr","on":false}"#),
            Ok(Command::SetAmr(false))
        );
        assert_eq!(
            p(r#"{"cmd":"set_field","index":0,"field":"eps_p"}"#),
            Ok(Command::SetField {
                index: 0,
                field: "eps_p".into()
            })
        );
        assert!(p("{").unwrap_err().contains("invalid JSON"));
        assert!(p("[1]").unwrap_err().contains("object"));
        assert!(
            p(r#"{"cmd":"fly"}"#)
                .unwrap_err()
                .contains("unknown command")
        );
        assert!(
            p(r#"{"cmd":"set_threshold","index":0}"#)
                .unwrap_err()
                .contains("value")
        );
        assert!(
            p(r#"{"cmd":"set_threshold","index":-1,"value":1}"#)
                .unwrap_err()
                .contains("index")
        );
        assert!(
            p(r#"{"cmd":"set_amr","on":"yes"}"#)
                .unwrap_err()
                .contains("true or false")
        );
    }

    #[test]
    fn the_mesh_answer_holds_every_cell_as_columns() {
        use spall_solver::diagnostics::view::{Outline, ViewCell};
        let cell = |x0: f32, level: u8, eps: f32| ViewCell {
            level,
            patch: 0,
            index: [x0 as i64, 0],
            corners: [[x0, 0.0], [x0 + 1.0, 0.0], [x0 + 1.0, 0.1], [x0, 0.1]],
            fields: [2.7, 1e-3, 0.5, eps, 0.25],
            failed: false,
            tagged: level == 1,
        };
        let view = FieldView {
            block: 2,
            cells: vec![cell(0.0, 0, 0.1), cell(1.0, 1, 0.3)],
            indicator: vec![0.01, 0.2],
            indicators: 1,
            outlines: vec![Outline {
                level: 1,
                patch: 0,
                rank: 1,
                points: vec![[1.0, 0.0], [2.0, 0.0], [2.0, 0.1], [1.0, 0.1]],
            }],
            bounds: [[0.0, 0.0], [2.0, 0.1]],
        };
        let mut snap = Snapshot::starting("t");
        snap.indicators = vec![crate::steer::IndicatorView {
            field: "eps_p",
            threshold: 0.05,
            level_factor: 2.5,
        }];
        snap.serial = 9;
        let get =
            |w| -> Value { serde_json::from_str(&mesh_json(&snap, &view, w).unwrap()).unwrap() };
        let m = get(Colouring::Field(ViewField::EpsP));
        assert_eq!(m["n"], 2);
        assert_eq!(m["serial"], 9);
        assert_eq!(m["block"], 2);
        assert_eq!(m["field"], "eps_p");
        // Shortest forms of the 32-bit values: 0.1 reads back as 0.1.
        assert_eq!(m["value"], json!([0.1, 0.3]));
        assert_eq!(m["range"], json!([0.1, 0.3]));
        assert_eq!(m["xy"].as_array().unwrap().len(), 16);
        assert_eq!(m["xy"][5], json!(0.1));
        assert_eq!(m["level"], json!([0, 1]));
        assert_eq!(m["tagged"], json!([0, 1]));
        let nums = |v: &Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .filter_map(Value::as_f64)
                .collect()
        };
        assert_eq!(nums(&m["bounds"]), [0.0, 0.0, 2.0, 0.1]);
        assert_eq!(m["outlines"][0]["rank"], 1);
        assert_eq!(m["outlines"][0]["xy"].as_array().unwrap().len(), 8);
        let m = get(Colouring::Indicator(0));
        assert_eq!(
            (m["value"].clone(), m["threshold"].clone()),
            (json!([0.01, 0.2]), json!(0.05))
        );
        // Level l tags above threshold x level_factor^l: the page needs both.
        assert_eq!(m["level_factor"], json!(2.5));
        assert_eq!(get(Colouring::Levels)["level_factor"], json!(1.0));
        // And the threshold on each level drawn (levels 0 and 1 here).
        assert_eq!(m["thresholds"], json!([0.05, 0.05 * 2.5]));
        assert_eq!(get(Colouring::Levels)["thresholds"], Value::Null);
        assert_eq!(nums(&m["range"]), [0.0, 0.2]);
        let m = get(Colouring::Levels);
        assert_eq!(nums(&m["value"]), [0.0, 1.0]);
        // Damage on its own scale, failure at 1.
        assert_eq!(
            nums(&get(Colouring::Field(ViewField::Damage))["range"]),
            [0.0, 1.0]
        );
        assert!(
            mesh_json(&snap, &view, Colouring::Indicator(1))
                .unwrap_err()
                .contains("no indicator 1")
        );
        assert_eq!(parse_mesh_field(None, None), Ok(Colouring::Levels));
        assert_eq!(
            parse_mesh_field(Some("indicator"), Some("2")),
            Ok(Colouring::Indicator(2))
        );
        assert_eq!(
            parse_mesh_field(Some("damage"), None),
            Ok(Colouring::Field(ViewField::Damage))
        );
        assert!(
            parse_mesh_field(Some("x"), None)
                .unwrap_err()
                .contains("unknown field")
        );
        assert_eq!(query_value(Some("field=eps_p&index=3"), "index"), Some("3"));
        assert_eq!(query_value(None, "field"), None);
    }

    #[test]
    fn bind_defaults_to_loopback() {
        for a in ["0", ":0", "127.0.0.1:0"] {
            let l = bind(a).expect("bind");
            assert!(l.local_addr().expect("addr").ip().is_loopback(), "{a}");
        }
        assert!(bind("not an address").is_err());
    }
}
