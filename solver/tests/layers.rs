//! The solver's modules form layers that import only downwards, with no
//! circles (docs/architecture.md has the picture):
//!
//! ```text
//! error                      (any layer may name the crate's error type)
//! exact → boxes → mesh → bc → material → kernels → comm → distribution → amr
//!       → diagnostics → checkpoint → simulation → scene → lib.rs
//! ```
//!
//! This test reads the crate's sources, resolves every `crate::` and
//! `super::` path outside test modules to the module it names, and fails on
//! an import that goes up a layer or a cycle among modules (a module's use of
//! its own submodules is not an edge: they are its parts).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, bottom first.
const LAYERS: [&str; 14] = [
    "exact",
    "boxes",
    "mesh",
    "bc",
    "material",
    "kernels",
    "comm",
    "distribution",
    "amr",
    "diagnostics",
    "checkpoint",
    "simulation",
    "scene",
    "",
];

/// Layers every module may use.
const SHARED: [&str; 1] = ["error"];

type Module = Vec<String>;

/// Module path of a source file relative to `src` (`a/b.rs` and `a/b/mod.rs`
/// are `a::b`; `lib.rs` is the root).
fn module_of(rel: &Path) -> Module {
    let mut parts: Module = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib")) {
        parts.pop();
    }
    parts
}

/// The source without comments, string and char literals, and items under
/// `#[cfg(test)]`.
fn strip(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let mut depth = 0;
                while i < b.len() {
                    if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                        depth += 1;
                        i += 2;
                    } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        i += 1;
                    }
                }
            }
            b'r' if b.get(i + 1) == Some(&b'#') || b.get(i + 1) == Some(&b'"') => {
                // Raw string r"..." or r#"..."#.
                let mut j = i + 1;
                let mut hashes = 0;
                while b.get(j) == Some(&b'#') {
                    hashes += 1;
                    j += 1;
                }
                if b.get(j) != Some(&b'"') || (i > 0 && is_ident(b[i - 1])) {
                    out.push('r');
                    i += 1;
                    continue;
                }
                j += 1;
                loop {
                    if j >= b.len() {
                        break;
                    }
                    if b[j] == b'"' && (0..hashes).all(|k| b.get(j + 1 + k) == Some(&b'#')) {
                        j += 1 + hashes;
                        break;
                    }
                    j += 1;
                }
                out.push_str("\"\"");
                i = j;
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    i += if b[i] == b'\\' { 2 } else { 1 };
                }
                i += 1;
                out.push_str("\"\"");
            }
            b'\'' if b.get(i + 2) == Some(&b'\'') || b.get(i + 1) == Some(&b'\\') => {
                // A char literal (not a lifetime).
                i += 1;
                while i < b.len() && b[i] != b'\'' {
                    i += if b[i] == b'\\' { 2 } else { 1 };
                }
                i += 1;
                out.push_str("' '");
            }
            c => {
                out.push(c as char);
                i += 1;
            }
        }
    }
    drop_test_items(&out)
}

fn is_ident(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// `s` without the items that follow `#[cfg(test)]` (a `mod … { … }`, a
/// `use …;`, any item up to its closing brace or semicolon).
fn drop_test_items(s: &str) -> String {
    let mut out = String::new();
    let mut rest = s;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = &rest[at..];
        let brace = after.find('{');
        let semi = after.find(';');
        let end = match (brace, semi) {
            (_, Some(sc)) if brace.is_none_or(|b| sc < b) => sc + 1,
            (Some(open), _) => {
                let mut depth = 0;
                let mut end = after.len();
                for (k, c) in after[open..].char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = open + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                end
            }
            _ => after.len(),
        };
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Expand a use tree (`a::{b, c::{d, e}}`) into its paths.
fn expand(tree: &str) -> Vec<String> {
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(open) = tree.find('{') else {
        return vec![tree];
    };
    let (prefix, body) = (&tree[..open], &tree[open + 1..tree.len() - 1]);
    let mut out = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (k, c) in body.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                out.extend(
                    expand(&body[start..k])
                        .into_iter()
                        .map(|p| format!("{prefix}{p}")),
                );
                start = k + 1;
            }
            _ => {}
        }
    }
    if start < body.len() {
        out.extend(
            expand(&body[start..])
                .into_iter()
                .map(|p| format!("{prefix}{p}")),
        );
    }
    out
}

/// Every `crate::`/`super::` path the stripped source names: the expanded
/// `use` trees and the paths written inline.
fn paths(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = src;
    // `use` statements (with groups).
    while let Some(at) = find_word(rest, "use") {
        let tail = &rest[at + 3..];
        let Some(end) = tail.find(';') else { break };
        out.extend(expand(&tail[..end]));
        rest = &tail[end..];
    }
    // Inline paths.
    let b = src.as_bytes();
    for start in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(k) = src[from..].find(start) {
            let at = from + k;
            from = at + start.len();
            if at > 0 && (is_ident(b[at - 1]) || b[at - 1] == b':') {
                continue;
            }
            let len = src[at..]
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(src.len() - at);
            // `crate::{…}` is a use group, expanded above.
            if len > start.len() {
                out.push(src[at..at + len].to_string());
            }
        }
    }
    out
}

/// Where the whole word `w` first occurs in `s`.
fn find_word(s: &str, w: &str) -> Option<usize> {
    let b = s.as_bytes();
    let mut from = 0;
    while let Some(k) = s[from..].find(w) {
        let at = from + k;
        let before = at == 0 || !is_ident(b[at - 1]);
        let after = b.get(at + w.len()).is_none_or(|&c| !is_ident(c));
        if before && after {
            return Some(at);
        }
        from = at + w.len();
    }
    None
}

/// The module a path names, from module `from` (the longest prefix that is a
/// module of the crate).
fn resolve(path: &str, from: &Module, modules: &BTreeSet<Module>) -> Option<Module> {
    let mut segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let mut base: Module = match segs.first() {
        Some(&"crate") => {
            segs.remove(0);
            Vec::new()
        }
        Some(&"super") => {
            let mut m = from.clone();
            while segs.first() == Some(&"super") {
                segs.remove(0);
                m.pop();
            }
            m
        }
        _ => return None,
    };
    let start = base.len();
    base.extend(segs.iter().map(|s| s.to_string()));
    (start..=base.len())
        .rev()
        .map(|k| base[..k].to_vec())
        .find(|m| modules.contains(m))
}

/// The module graph of the sources `files` (module, stripped source). A
/// path to a name the crate root re-exports (`crate::Simulation`) is an
/// edge to the module it comes from.
fn graph(files: &[(Module, String)]) -> BTreeMap<Module, BTreeSet<Module>> {
    let modules: BTreeSet<Module> = files.iter().map(|(m, _)| m.clone()).collect();
    let root: Module = Vec::new();
    let mut reexports: BTreeMap<String, Module> = BTreeMap::new();
    if let Some((_, src)) = files.iter().find(|(m, _)| m.is_empty()) {
        let mut rest = src.as_str();
        while let Some(at) = rest.find("pub use ") {
            let tail = &rest[at + 8..];
            let Some(end) = tail.find(';') else { break };
            for p in expand(&tail[..end]) {
                let name = p.rsplit("::").next().unwrap_or("").to_string();
                if let Some(m) = resolve(&format!("crate::{p}"), &root, &modules) {
                    reexports.insert(name, m);
                }
            }
            rest = &tail[end..];
        }
    }
    let mut g: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for (m, src) in files {
        let e = g.entry(m.clone()).or_default();
        for p in paths(src) {
            let Some(mut t) = resolve(&p, m, &modules) else {
                continue;
            };
            if t.is_empty() {
                // A name of the root: where it is re-exported from.
                let name = p
                    .trim_start_matches("crate::")
                    .split("::")
                    .next()
                    .unwrap_or("");
                if let Some(r) = reexports.get(name) {
                    t = r.clone();
                }
            }
            if &t != m && !t.starts_with(m) {
                e.insert(t);
            }
        }
    }
    g
}

fn layer(m: &Module) -> Option<usize> {
    let top = m.first().map_or("", String::as_str);
    LAYERS.iter().position(|l| *l == top)
}

/// Imports that go up a layer: (from, to).
fn upward(g: &BTreeMap<Module, BTreeSet<Module>>) -> Vec<(String, String)> {
    let mut bad = Vec::new();
    for (a, targets) in g {
        for b in targets {
            let shared = b.first().is_some_and(|t| SHARED.contains(&t.as_str()));
            if shared {
                continue;
            }
            match (layer(a), layer(b)) {
                (Some(la), Some(lb)) if lb <= la => {}
                _ => bad.push((a.join("::"), b.join("::"))),
            }
        }
    }
    bad
}

/// The strongly connected components of more than one module.
fn cycles(g: &BTreeMap<Module, BTreeSet<Module>>) -> Vec<Vec<String>> {
    struct Tarjan<'a> {
        g: &'a BTreeMap<Module, BTreeSet<Module>>,
        index: BTreeMap<&'a Module, usize>,
        low: BTreeMap<&'a Module, usize>,
        stack: Vec<&'a Module>,
        on: BTreeSet<&'a Module>,
        out: Vec<Vec<String>>,
    }
    impl<'a> Tarjan<'a> {
        fn visit(&mut self, v: &'a Module) {
            let k = self.index.len();
            self.index.insert(v, k);
            self.low.insert(v, k);
            self.stack.push(v);
            self.on.insert(v);
            for w in self.g.get(v).into_iter().flatten() {
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let lw = self.low[w];
                    let lv = self.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(lw);
                } else if self.on.contains(w) {
                    let iw = self.index[w];
                    let lv = self.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(iw);
                }
            }
            if self.low[v] == self.index[v] {
                let mut comp = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on.remove(w);
                    comp.push(w.join("::"));
                    if w == v {
                        break;
                    }
                }
                if comp.len() > 1 {
                    comp.sort();
                    self.out.push(comp);
                }
            }
        }
    }
    let mut t = Tarjan {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            t.visit(v);
        }
    }
    t.out
}

fn sources(dir: &Path, root: &Path, out: &mut Vec<(Module, String)>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("source folder")
        .map(|e| e.expect("entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            sources(&p, root, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&p).expect("source file");
            let rel = p.strip_prefix(root).expect("under src");
            out.push((module_of(rel), strip(&text)));
        }
    }
}

#[test]
fn the_solver_imports_only_downwards_and_has_no_cycles() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&root, &root, &mut files);
    assert!(files.len() > 40, "found {} source files", files.len());
    let g = graph(&files);
    // The kernels see one patch: nothing of levels, hierarchies or processes.
    let kernels = ["kernels"];
    for (m, targets) in &g {
        if kernels.contains(&m.first().map_or("", String::as_str)) {
            for t in targets {
                let top = t.first().map_or("", String::as_str);
                assert!(
                    ["boxes", "mesh", "bc", "material", "kernels", "error"].contains(&top),
                    "kernel module {} imports {}",
                    m.join("::"),
                    t.join("::")
                );
            }
        }
    }
    let up = upward(&g);
    assert!(up.is_empty(), "imports up a layer (from, to): {up:#?}");
    let c = cycles(&g);
    assert!(c.is_empty(), "module cycles: {c:#?}");
}

/// The checker itself: it sees grouped and inline paths, ignores comments,
/// strings and test modules, and flags an upward import and a cycle.
#[test]
fn the_checker_finds_upward_imports_and_cycles() {
    let file = |m: &str, src: &str| {
        let module: Module = m
            .split("::")
            .filter(|s| !s.is_empty())
            .map(String::from)
            .collect();
        (module, strip(src))
    };
    let files = vec![
        file("", "pub mod amr; pub mod kernels; pub mod mesh;"),
        file("mesh", "pub struct Patch;"),
        file(
            "kernels",
            "use crate::{mesh::Patch, error::E};\n// use crate::amr::Level;\n\
             const S: &str = \"crate::amr\";\nfn f() { let _ = crate::amr::step(); }\n\
             #[cfg(test)]\nmod tests { use crate::simulation::Simulation; }",
        ),
        file("amr", "use super::kernels::f; pub fn step() {}"),
        file("error", "pub struct E;"),
    ];
    let g = graph(&files);
    let k: Module = vec!["kernels".into()];
    let amr: Module = vec!["amr".into()];
    assert!(g[&k].contains(&vec!["mesh".to_string()]));
    assert!(g[&k].contains(&amr), "the inline path is an edge");
    assert!(!g[&k].contains(&vec!["simulation".to_string()]));
    assert_eq!(upward(&g), vec![("kernels".into(), "amr".into())]);
    assert_eq!(cycles(&g), vec![vec!["amr".to_string(), "kernels".into()]]);
    // Without the inline call, nothing is wrong.
    let mut clean = files.clone();
    clean[2] = file("kernels", "use crate::{mesh::Patch, error::E};");
    let g = graph(&clean);
    assert!(upward(&g).is_empty() && cycles(&g).is_empty());
}
