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
}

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
    let app = router(AppState { handle, watch });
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
            "no such page or endpoint: {}; the API is GET /api/status, GET /api/patches, POST /api/command",
            spall_solver::error::clip(uri.path(), 100)
        ) }),
    )
}

async fn not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> Response {
    json_response(
        StatusCode::METHOD_NOT_ALLOWED,
        json!({ "error": format!(
            "{method} is not allowed on {}: GET /api/status and /api/patches, POST /api/command",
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
    if st.watch.borrow().status.ended() {
        return bad("the run has ended; it takes no more commands");
    }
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
    fn bind_defaults_to_loopback() {
        for a in ["0", ":0", "127.0.0.1:0"] {
            let l = bind(a).expect("bind");
            assert!(l.local_addr().expect("addr").ip().is_loopback(), "{a}");
        }
        assert!(bind("not an address").is_err());
    }
}
