//! docs/scenes.md documents every key of the scene schema: this test reads
//! `src/scene/schema.rs`, collects every key a scene file can hold (the
//! fields of its structs and of its enums' variants, serde renames applied)
//! and every name a `kind` or another enumerated value can take (variant
//! names in snake case, or their serde renames), and fails on any that the
//! page does not mention.

use std::path::Path;

/// `MieGruneisen` → `mie_gruneisen`.
fn snake(name: &str) -> String {
    let mut out = String::new();
    for (k, ch) in name.chars().enumerate() {
        if ch.is_ascii_uppercase() {
            if k > 0 {
                out.push('_');
            }
            out.push(ch.to_ascii_lowercase());
        } else {
            out.push(ch);
        }
    }
    out
}

/// The `rename = "..."` of a serde attribute line, if any.
fn rename(attr: &str) -> Option<String> {
    let at = attr.find("rename = \"")?;
    let rest = &attr[at + "rename = \"".len()..];
    rest.split('"').next().map(str::to_string)
}

/// Every key and enumerated name of the schema, with the line it is on.
fn schema_names(src: &str) -> Vec<(String, usize)> {
    let mut names = Vec::new();
    let mut depth = 0i32;
    let mut in_type = false;
    let mut pending_rename: Option<String> = None;
    for (n, raw) in src.lines().enumerate() {
        let line = raw.trim();
        if depth == 0 {
            in_type = line.starts_with("pub struct ") || line.starts_with("pub enum ");
        }
        if line.starts_with("#[serde(") {
            pending_rename = rename(line).or(pending_rename);
        } else if in_type && depth >= 1 && !line.starts_with("//") && !line.is_empty() {
            let ident: String = line
                .trim_start_matches("pub ")
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            let after = line.trim_start_matches("pub ")[ident.len()..].trim_start();
            let is_field =
                ident.starts_with(|c: char| c.is_ascii_lowercase()) && after.starts_with(':');
            let is_variant = ident.starts_with(|c: char| c.is_ascii_uppercase())
                && (after.starts_with('{') || after.starts_with('(') || after.starts_with(','));
            if is_field || is_variant {
                let name = pending_rename.take().unwrap_or_else(|| {
                    if is_variant {
                        snake(&ident)
                    } else {
                        ident.clone()
                    }
                });
                names.push((name, n + 1));
            }
            if !line.starts_with("#[") {
                pending_rename = None;
            }
        }
        depth += line.matches('{').count() as i32 - line.matches('}').count() as i32;
    }
    names
}

#[test]
fn every_scene_key_is_documented() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(root.join("src/scene/schema.rs")).expect("schema.rs");
    let doc = std::fs::read_to_string(root.join("../docs/scenes.md")).expect("docs/scenes.md");
    let names = schema_names(&src);
    // The reader must see the schema, not an empty file: about 120 names.
    assert!(names.len() > 100, "only {} names read", names.len());
    for must in [
        "t_end",
        "where",
        "static",
        "mie_gruneisen",
        "x-",
        "eps_dot0",
        "look_ahead",
    ] {
        assert!(
            names.iter().any(|(n, _)| n == must),
            "the reader missed {must}: {names:?}"
        );
    }
    let missing: Vec<String> = names
        .iter()
        .filter(|(n, _)| {
            !(doc.contains(&format!("`{n}`"))
                || doc.contains(&format!("[{n}]"))
                || doc.contains(&format!(".{n}]")))
        })
        .map(|(n, line)| format!("{n} (schema.rs:{line})"))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/scenes.md does not document: {}",
        missing.join(", ")
    );
}

#[test]
fn the_reader_finds_fields_variants_and_renames() {
    let src = r#"
/// doc
#[derive(Deserialize)]
pub struct Spec {
    /// A.
    pub alpha: f64,
    #[serde(rename = "where")]
    pub region: Option<u32>,
}
impl Default for Spec {
    fn default() -> Self {
        Self { alpha: 1.0, region: None }
    }
}
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Kind {
    /// x.
    MieGruneisen {
        /// c.
        c0: f64,
    },
    #[serde(rename = "x-")]
    XLo,
    Point(Vec<f64>),
}
"#;
    let names: Vec<String> = schema_names(src).into_iter().map(|(n, _)| n).collect();
    assert_eq!(
        names,
        ["alpha", "where", "mie_gruneisen", "c0", "x-", "point"]
    );
}
