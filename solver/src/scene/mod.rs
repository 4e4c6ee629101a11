//! Scene files: reading the TOML, applying `--set` overrides,
//! typed deserialisation, validation, and building a [`crate::Simulation`].
//!
//! Every problem is reported as [`SolverError::Scene`] naming the dotted key, the
//! reason, and the byte span in the text when the key appears there. Unknown keys
//! and unknown variants get the nearest valid name suggested.

pub mod build;
pub mod build_hex;
pub mod initial;
pub mod preflight;
pub mod quantity;
pub mod schema;
pub mod study;
pub mod units;
pub mod validate;

pub use schema::*;

use crate::error::{SceneIssue, SolverError};
use toml::Value;

/// Read a scene from its text, apply `overrides` (`KEY=VALUE`, VALUE in TOML
/// syntax), and validate it.
pub fn load(text: &str, overrides: &[String]) -> Result<Scene, SolverError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| {
        SolverError::Scene(SceneIssue {
            key: String::new(),
            reason: format!("not valid TOML: {}", e.message()),
            span: e.span().map(|r| (r.start, r.end)),
            from_override: None,
        })
    })?;
    let mut paths = Vec::new();
    for o in overrides {
        let path = apply_override(&mut table, o)?;
        paths.push((path, o.clone()));
    }
    let scene: Scene = serde_path_to_error::deserialize(Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let message = first_line(&e.inner().to_string());
        let (key, reason) = explain(&path, &message);
        locate(text, &paths, key, reason)
    })?;
    validate::validate(&scene).map_err(|e| match e {
        SolverError::Scene(i) => locate(text, &paths, i.key, i.reason),
        other => other,
    })?;
    Ok(scene)
}

/// `e` (an error about the scene loaded from `text` with `overrides`, found
/// after [`load`], e.g. by [`preflight::preflight`]) with its place: the
/// override its key came from, or the key's span in the text.
pub fn attribute(text: &str, overrides: &[String], e: SolverError) -> SolverError {
    match e {
        SolverError::Scene(i) if i.span.is_none() && i.from_override.is_none() => {
            let paths: Vec<(Vec<String>, String)> = overrides
                .iter()
                .map(|o| {
                    let key = o.split_once('=').map_or(o.as_str(), |x| x.0).trim();
                    (split_key(key), o.clone())
                })
                .collect();
            locate(text, &paths, i.key, i.reason)
        }
        other => other,
    }
}

/// Serialise a resolved scene back to TOML (all numbers in internal units).
pub fn to_toml(scene: &Scene) -> String {
    toml::to_string(scene).unwrap_or_else(|e| format!("# could not print the scene: {e}\n"))
}

fn first_line(s: &str) -> String {
    s.lines()
        .filter(|l| !l.trim_start().starts_with("in `"))
        .collect::<Vec<_>>()
        .join(" ")
        .trim()
        .to_string()
}

/// Turn serde's message into (key, reason), naming unknown or missing keys
/// themselves and suggesting the nearest valid name.
fn explain(path: &str, message: &str) -> (String, String) {
    let base = if path == "." {
        String::new()
    } else {
        path.to_string()
    };
    let join = |k: &str| {
        if base.is_empty() {
            k.to_string()
        } else {
            format!("{base}.{k}")
        }
    };
    if let Some(rest) = message.strip_prefix("unknown field `") {
        let name = rest.split('`').next().unwrap_or("");
        let candidates = backticked(rest.split_once("expected").map_or("", |x| x.1));
        let hint = nearest(name, &candidates)
            .map(|s| format!("; did you mean `{s}`?"))
            .unwrap_or_else(|| format!("; valid keys here: {}", candidates.join(", ")));
        let key = if base.ends_with(name) {
            base.clone()
        } else {
            join(name)
        };
        return (key, format!("unknown key `{name}`{hint}"));
    }
    if let Some(rest) = message.strip_prefix("unknown variant `") {
        let name = rest.split('`').next().unwrap_or("");
        let candidates = backticked(rest.split_once("expected").map_or("", |x| x.1));
        let hint = nearest(name, &candidates)
            .map(|s| format!("; did you mean \"{s}\"?"))
            .unwrap_or_else(|| format!("; expected one of {}", candidates.join(", ")));
        return (base, format!("unknown value \"{name}\"{hint}"));
    }
    if let Some(rest) = message.strip_prefix("missing field `") {
        let name = rest.split('`').next().unwrap_or("");
        return (join(name), format!("required key `{name}` is missing"));
    }
    (base, message.to_string())
}

fn backticked(s: &str) -> Vec<String> {
    s.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The candidate closest to `name` by edit distance, if it is close enough to be
/// a likely typo.
pub fn nearest(name: &str, candidates: &[String]) -> Option<String> {
    let mut best: Option<(usize, &String)> = None;
    for c in candidates {
        let d = edit_distance(name, c);
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    let (d, c) = best?;
    (d <= 2.max(name.len() / 3)).then(|| c.clone())
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// Attach the span of `key` in `text`, or the override it came from.
fn locate(
    text: &str,
    overrides: &[(Vec<String>, String)],
    key: String,
    reason: String,
) -> SolverError {
    let segs = split_key(&key);
    let from_override = overrides
        .iter()
        .rev()
        .find(|(p, _)| !p.is_empty() && (segs.starts_with(p) || p.starts_with(&segs)))
        .map(|(_, o)| o.clone());
    let span = if from_override.is_some() {
        None
    } else {
        find_span(text, &segs)
    };
    SolverError::Scene(SceneIssue {
        key,
        reason,
        span,
        from_override,
    })
}

/// `material[0].eos.k` written as `material.0.eos.k`.
fn flat_key(key: &str) -> String {
    key.replace('[', ".").replace(']', "")
}

/// Split `material[0].eos.k` or `material.0.eos.k` into segments.
fn split_key(key: &str) -> Vec<String> {
    flat_key(key)
        .split('.')
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect()
}

/// Byte span of the value at `segs` in `text` (or of the deepest enclosing key
/// that exists, for a missing child).
pub fn find_span(text: &str, segs: &[String]) -> Option<(usize, usize)> {
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut best = None;
    walk(doc.as_item(), segs, &mut best);
    best
}

fn walk(item: &toml_edit::Item, segs: &[String], best: &mut Option<(usize, usize)>) {
    use toml_edit::{Item, Value as V};
    let Some((seg, rest)) = segs.split_first() else {
        return;
    };
    let mut note = |s: Option<std::ops::Range<usize>>| {
        if let Some(r) = s {
            *best = Some((r.start, r.end));
        }
    };
    if let Ok(idx) = seg.parse::<usize>() {
        match item {
            Item::ArrayOfTables(a) => {
                if let Some(t) = a.get(idx) {
                    note(t.span());
                    walk(&Item::Table(t.clone()), rest, best);
                }
            }
            Item::Value(V::Array(a)) => {
                if let Some(v) = a.get(idx) {
                    note(v.span());
                    walk(&Item::Value(v.clone()), rest, best);
                }
            }
            _ => {}
        }
        return;
    }
    let Some(tl) = item.as_table_like() else {
        return;
    };
    let Some((k, v)) = tl.get_key_value(seg) else {
        return;
    };
    note(v.span().or(k.span()));
    walk(v, rest, best);
}

/// The longest `--set` key accepted (the deepest scene key is a few
/// segments; a key tens of thousands of segments deep would nest tables as
/// deep and exhaust the stack when they are read or dropped).
pub const OVERRIDE_KEY_MAX: usize = 256;

/// The segments of a `--set` key (`material.0.eos.k` or `material[0].eos.k`),
/// refusing empty ones (`time..t_end`, a trailing dot) and brackets that do
/// not hold an index.
fn override_segments(key: &str) -> Result<Vec<String>, String> {
    if key.is_empty() {
        return Err("empty key".into());
    }
    if key.matches('[').count() != key.matches(']').count() {
        return Err(format!("unbalanced brackets in `{key}`"));
    }
    let flat = flat_key(key);
    let segs: Vec<String> = flat.split('.').map(str::to_string).collect();
    if let Some(k) = segs.iter().position(|s| s.trim().is_empty()) {
        return Err(format!(
            "segment {} of `{key}` is empty (two dots, or a dot at an end); write e.g. time.t_end",
            k + 1
        ));
    }
    if segs.iter().any(|s| s.trim() != s) {
        return Err(format!("`{key}` has spaces inside a segment"));
    }
    Ok(segs)
}

/// Apply `KEY=VALUE` to the table, creating missing tables. Returns the path.
fn apply_override(table: &mut toml::Table, o: &str) -> Result<Vec<String>, SolverError> {
    let bad = |reason: String| {
        SolverError::Scene(SceneIssue {
            key: crate::error::clip(o.split('=').next().unwrap_or("").trim(), 80),
            reason,
            span: None,
            from_override: Some(o.to_string()),
        })
    };
    let Some((key, value)) = o.split_once('=') else {
        return Err(bad("expected KEY=VALUE".into()));
    };
    let key = key.trim();
    if key.len() > OVERRIDE_KEY_MAX {
        return Err(bad(format!(
            "a key is at most {OVERRIDE_KEY_MAX} characters (this one has {}); no scene key is nested that deep",
            key.len()
        )));
    }
    let segs = override_segments(key).map_err(bad)?;
    let value = parse_value(value.trim()).map_err(bad)?;
    let mut cur: &mut Value = table
        .entry(segs[0].clone())
        .or_insert_with(|| Value::Table(toml::Table::new()));
    if segs.len() == 1 {
        *cur = value;
        return Ok(segs);
    }
    for (k, seg) in segs.iter().enumerate().skip(1) {
        let last = k == segs.len() - 1;
        let prefix = segs[..k].join(".");
        cur = match cur {
            Value::Table(t) => {
                if last {
                    t.insert(seg.clone(), value);
                    return Ok(segs);
                }
                t.entry(seg.clone())
                    .or_insert_with(|| Value::Table(toml::Table::new()))
            }
            Value::Array(a) => {
                let idx: usize = seg.parse().map_err(|_| {
                    bad(format!(
                        "`{prefix}` is an array: index it with a number, e.g. {prefix}.0"
                    ))
                })?;
                let len = a.len();
                if idx > len {
                    return Err(bad(format!(
                        "`{prefix}` has {len} entries, so the index {idx} is out of range"
                    )));
                }
                if idx == len {
                    a.push(Value::Table(toml::Table::new()));
                }
                if last {
                    a[idx] = value;
                    return Ok(segs);
                }
                &mut a[idx]
            }
            _ => return Err(bad(format!("`{prefix}` is a value, not a table"))),
        };
    }
    Ok(segs)
}

/// Parse an override value as TOML; a bare word is taken as a string.
fn parse_value(v: &str) -> Result<Value, String> {
    let doc = format!("v = {v}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").ok_or_else(|| "empty value".to_string()),
        Err(e) => {
            if !v.is_empty()
                && v.chars()
                    .all(|c| c.is_alphanumeric() || "_-+./ ".contains(c))
            {
                Ok(Value::String(v.to_string()))
            } else {
                Err(format!("value is not valid TOML: {}", e.message()))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"
[time]
t_end = 1.0
[[material]]
name = "gas"
rho0 = 1.0
eos = { kind = "ideal_gas", gamma = 1.4 }
[mesh]
kind = "box"
lo = [0.0, 0.0]
hi = [1.0, 0.1]
cells = [10, 1]
[[region]]
material = "gas"
energy = 2.5
"#;

    fn issue(r: Result<Scene, SolverError>) -> SceneIssue {
        match r {
            Err(SolverError::Scene(i)) => i,
            Err(e) => panic!("not a scene error: {e}"),
            Ok(_) => panic!("accepted"),
        }
    }

    #[test]
    fn minimal_scene_loads() {
        let s = load(MIN, &[]).expect("valid");
        assert_eq!(s.time.cfl, 0.5);
        assert_eq!(s.material[0].name, "gas");
    }

    #[test]
    fn unknown_key_suggests_nearest_and_has_span() {
        let text = MIN.replace("t_end = 1.0", "t_end = 1.0\ncfll = 0.3");
        let i = issue(load(&text, &[]));
        assert_eq!(i.key, "time.cfll");
        assert!(i.reason.contains("did you mean `cfl`"), "{}", i.reason);
        let (a, b) = i.span.expect("span");
        assert!(text[a..b].contains("0.3") || text[a..b].contains("cfll"));
    }

    #[test]
    fn overrides_set_create_and_index() {
        let s = load(
            MIN,
            &[
                "mesh.cells=[20, 2]".into(),
                "amr.max_levels=1".into(),
                "material.0.rho0=2.0".into(),
                "scene.geometry=planar".into(),
            ],
        )
        .expect("valid");
        match s.mesh {
            MeshSpec::Box { cells, .. } => assert_eq!(cells, vec![20, 2]),
            _ => panic!(),
        }
        assert_eq!(s.material[0].rho0.get(), 2.0);
        let i = issue(load(MIN, &["time.cfll=0.2".into()]));
        assert_eq!(i.key, "time.cfll");
        assert_eq!(i.from_override.as_deref(), Some("time.cfll=0.2"));
        let i = issue(load(MIN, &["material.3.rho0=2".into()]));
        assert!(i.reason.contains("out of range"), "{}", i.reason);
    }

    #[test]
    fn unknown_variant_suggests() {
        let text = MIN.replace("ideal_gas", "ideal_gass");
        let i = issue(load(&text, &[]));
        assert!(
            i.reason.contains("did you mean \"ideal_gas\""),
            "{}",
            i.reason
        );
        assert!(i.key.starts_with("material[0]"), "{}", i.key);
    }

    #[test]
    fn missing_required_key_is_named() {
        let text = MIN.replace("t_end = 1.0", "cfl = 0.4");
        let i = issue(load(&text, &[]));
        assert_eq!(i.key, "time.t_end");
    }

    #[test]
    fn span_of_nested_array_of_tables_key() {
        let text = MIN.replace("rho0 = 1.0", "rho0 = \"3 m/s\"");
        let i = issue(load(&text, &[]));
        assert!(i.key.contains("rho0"), "{}", i.key);
        let (a, b) = i.span.expect("span");
        assert_eq!(&text[a..b], "\"3 m/s\"");
    }
}
