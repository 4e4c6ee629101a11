//! Driving `spall run --web` over HTTP: the process, its address, and
//! requests to the JSON API.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A `spall run --web 127.0.0.1:0` process and its URL.
pub struct Server {
    child: Child,
    /// The workbench's address (no trailing slash).
    pub url: String,
    stderr: mpsc::Receiver<String>,
}

impl Server {
    /// Start `cmd` (a `spall run ... --web 127.0.0.1:0`, directly or under
    /// `mpirun`) and wait for the address it prints.
    pub fn spawn(mut cmd: Command) -> Server {
        cmd.stdout(Stdio::null()).stderr(Stdio::piped());
        let mut child = cmd.spawn().expect("spall starts");
        let err = child.stderr.take().expect("stderr");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let until = Instant::now() + Duration::from_secs(60);
        let url = loop {
            let line = rx
                .recv_timeout(until.saturating_duration_since(Instant::now()))
                .expect("spall prints the web address");
            if let Some(u) = line.strip_prefix("web: serving the workbench on ") {
                break u.trim_end_matches('/').to_string();
            }
        };
        assert!(url.starts_with("http://127.0.0.1:"), "{url}");
        Server {
            child,
            url,
            stderr: rx,
        }
    }

    /// Wait (up to a minute) for the process to exit: its code and the
    /// stderr lines not yet read.
    pub fn wait(mut self) -> (Option<i32>, Vec<String>) {
        let until = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(st) = self.child.try_wait().expect("wait") {
                let lines: Vec<String> = self.stderr.try_iter().collect();
                return (st.code(), lines);
            }
            assert!(Instant::now() < until, "spall did not exit after quit");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An HTTP client that returns 4xx answers instead of failing on them.
pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(70)))
        .build()
        .into()
}

/// GET `url`: the status code and the JSON body.
pub fn get(a: &ureq::Agent, url: &str) -> (u16, Value) {
    let mut r = a.get(url).call().expect("GET");
    let code = r.status().as_u16();
    (code, r.body_mut().read_json().expect("JSON body"))
}

/// POST a command (JSON `body`) to `url`/api/command: the status code and the JSON answer.
pub fn post(a: &ureq::Agent, url: &str, body: &str) -> (u16, Value) {
    let mut r = a
        .post(&format!("{url}/api/command"))
        .header("Content-Type", "application/json")
        .send(body)
        .expect("POST");
    let code = r.status().as_u16();
    (code, r.body_mut().read_json().expect("JSON body"))
}

/// GET /api/status (must answer 200).
pub fn status(a: &ureq::Agent, url: &str) -> Value {
    let (code, v) = get(a, &format!("{url}/api/status"));
    assert_eq!(code, 200);
    v
}

/// POST a command that must be accepted; its answer.
pub fn ok(a: &ureq::Agent, url: &str, body: &str) -> Value {
    let (code, v) = post(a, url, body);
    assert_eq!(code, 200, "{body} -> {v}");
    assert_eq!(v["ok"], true, "{body} -> {v}");
    v
}

/// POST a command that must be refused (400) with a reason containing `why`.
pub fn refused(a: &ureq::Agent, url: &str, body: &str, why: &str) {
    let (code, v) = post(a, url, body);
    assert_eq!(code, 400, "{body} -> {v}");
    let e = v["error"]
        .as_str()
        .unwrap_or_else(|| panic!("no error in {v}"));
    assert!(e.contains(why), "{body}: {e:?} lacks {why:?}");
}

/// Poll /api/status until `f` holds (a minute at most); that status.
pub fn wait_status(a: &ureq::Agent, url: &str, f: impl Fn(&Value) -> bool) -> Value {
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let s = status(a, url);
        if f(&s) {
            return s;
        }
        assert!(Instant::now() < until, "timed out; last status {s}");
        std::thread::sleep(Duration::from_millis(20));
    }
}
