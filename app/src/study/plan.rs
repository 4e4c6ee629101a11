//! What a study runs: the varied keys and their values (`--vary`), every
//! combination of them as a variant with its `--set` overrides, and the
//! reference run's overrides.

use std::fmt::Write as _;

/// One `--vary KEY=[V1, V2, ...]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Vary {
    /// The dotted scene key.
    pub key: String,
    /// Each value as TOML text, as `--set KEY=VALUE` takes it.
    pub values: Vec<String>,
}

/// Parse `--vary KEY=[V1, V2, ...]`: the values a non-empty TOML array.
pub fn parse_vary(arg: &str) -> Result<Vary, String> {
    let Some((key, values)) = arg.split_once('=') else {
        return Err(format!(
            "--vary {arg}: expected KEY=[V1, V2, ...], e.g. --vary 'amr.max_levels=[1, 2, 3]'"
        ));
    };
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("--vary {arg}: the key is empty"));
    }
    let doc: toml::Table = toml::from_str(&format!("v = {values}")).map_err(|e| {
        format!(
            "--vary {key}: the values are not a TOML array ({}); write them as [V1, V2, ...]",
            e.message().trim()
        )
    })?;
    let Some(toml::Value::Array(items)) = doc.get("v") else {
        return Err(format!(
            "--vary {key}: the values must be a TOML array, e.g. {key}=[{}]",
            values.trim()
        ));
    };
    if items.is_empty() {
        return Err(format!("--vary {key}: the array of values is empty"));
    }
    let values: Vec<String> = items.iter().map(value_text).collect();
    for (k, v) in values.iter().enumerate() {
        if values[..k].contains(v) {
            return Err(format!("--vary {key}: the value {v} is listed twice"));
        }
    }
    Ok(Vary {
        key: key.to_string(),
        values,
    })
}

/// A TOML value as the text of one `--set` value (inline tables and arrays
/// on one line).
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(value_text).collect();
            format!("[{}]", items.join(", "))
        }
        toml::Value::Table(t) => {
            let mut s = String::from("{");
            for (k, (key, val)) in t.iter().enumerate() {
                let sep = if k == 0 { " " } else { ", " };
                let key = if key
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                {
                    key.clone()
                } else {
                    toml::Value::String(key.clone()).to_string()
                };
                let _ = write!(s, "{sep}{key} = {}", value_text(val));
            }
            s.push_str(if t.is_empty() { "}" } else { " }" });
            s
        }
        other => other.to_string(),
    }
}

/// One combination of the varied values.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    /// `v01`, `v02`, ... (also its output folder).
    pub name: String,
    /// The value of each varied key, in the order of the `--vary` options.
    pub values: Vec<String>,
    /// Every override of the run: the study's `--set` ones, then
    /// `KEY=VALUE` for each varied key.
    pub sets: Vec<String>,
}

/// Every combination of `varies` (the first `--vary` slowest), each with
/// the fixed overrides `fixed` before its own.
pub fn variants(varies: &[Vary], fixed: &[String]) -> Vec<Variant> {
    let total: usize = varies.iter().map(|v| v.values.len()).product();
    let width = total.to_string().len().max(2);
    (0..total)
        .map(|n| {
            // Mixed-radix digits of n, the last key fastest.
            let mut rest = n;
            let mut pick = vec![0; varies.len()];
            for (d, v) in varies.iter().enumerate().rev() {
                pick[d] = rest % v.values.len();
                rest /= v.values.len();
            }
            let values: Vec<String> = varies
                .iter()
                .zip(&pick)
                .map(|(v, &k)| v.values[k].clone())
                .collect();
            let mut sets = fixed.to_vec();
            sets.extend(
                varies
                    .iter()
                    .zip(&values)
                    .map(|(v, val)| format!("{}={val}", v.key)),
            );
            Variant {
                name: format!("v{:0width$}", n + 1),
                values,
                sets,
            }
        })
        .collect()
}

/// The key of a `KEY=VALUE` override.
pub fn set_key(set: &str) -> &str {
    set.split_once('=').map_or(set, |x| x.0).trim()
}

/// Refuse a key varied twice, or varied and also fixed by `--set`.
pub fn check_keys(varies: &[Vary], fixed: &[String]) -> Result<(), String> {
    for (k, v) in varies.iter().enumerate() {
        if varies[..k].iter().any(|w| w.key == v.key) {
            return Err(format!("--vary {}: the key is varied twice", v.key));
        }
        if fixed.iter().any(|s| set_key(s) == v.key) {
            return Err(format!(
                "--vary {}: the key is also fixed by --set; give it one or the other",
                v.key
            ));
        }
    }
    Ok(())
}

/// The finest resolution of a scene: its level-0 cells times
/// `ratio^(max_levels − 1)` in each direction.
pub fn finest_cells(scene: &spall_solver::Scene) -> Vec<u64> {
    let levels = scene.amr.max_levels.max(1);
    let f = (scene.amr.ratio.max(1) as u64).pow(levels - 1);
    let (spall_solver::scene::MeshSpec::Box { cells, .. }
    | spall_solver::scene::MeshSpec::Annulus { cells, .. }) = &scene.mesh;
    cells.iter().map(|&c| c.max(0) as u64 * f).collect()
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// The cells of the uniform reference, per direction: the least common
/// multiple of the variants' finest resolutions when it is at most twice
/// the largest (so every variant's mesh coincides with the reference's),
/// else the largest.
pub fn reference_cells(finest: &[Vec<u64>]) -> Vec<u64> {
    let dims = finest.iter().map(Vec::len).max().unwrap_or(0);
    (0..dims)
        .map(|d| {
            let col: Vec<u64> = finest.iter().filter_map(|f| f.get(d).copied()).collect();
            let most = col.iter().copied().max().unwrap_or(1).max(1);
            let lcm = col
                .iter()
                .try_fold(1u64, |l, &c| {
                    let c = c.max(1);
                    let m = l / gcd(l, c) * c;
                    (m <= 2 * most).then_some(m)
                })
                .unwrap_or(most);
            lcm.max(most)
        })
        .collect()
}

/// The uniform reference's overrides: the study's `--set` ones, one level,
/// and `cells` on it.
pub fn uniform_sets(fixed: &[String], cells: &[u64]) -> Vec<String> {
    let mut sets = fixed.to_vec();
    let cells: Vec<String> = cells.iter().map(u64::to_string).collect();
    sets.push("amr.max_levels=1".into());
    sets.push(format!("mesh.cells=[{}]", cells.join(", ")));
    sets
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vary_values_round_trip_as_set_values() {
        let v = parse_vary("mesh.cells=[[50,1],[100, 1]]").expect("vary");
        assert_eq!(v.key, "mesh.cells");
        assert_eq!(v.values, ["[50, 1]", "[100, 1]"]);
        let v = parse_vary("amr.indicator=[[{field='eps_p', threshold=0.1}]]").expect("tables");
        assert_eq!(v.values, [r#"[{ field = "eps_p", threshold = 0.1 }]"#]);
        let v = parse_vary("time.cfl = [0.25, 0.5]").expect("spaces");
        assert_eq!((v.key.as_str(), v.values.len()), ("time.cfl", 2));
        for bad in [
            "mesh.cells",
            "=[1]",
            "time.cfl=[]",
            "time.cfl=0.5",
            "time.cfl=[0.5, 0.5]",
            "time.cfl=[0.5",
        ] {
            assert!(parse_vary(bad).is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn variants_are_every_combination_last_key_fastest() {
        let a = parse_vary("a=[1, 2]").expect("a");
        let b = parse_vary("b=['x', 'y', 'z']").expect("b");
        let vs = variants(&[a, b], &["c=3".into()]);
        assert_eq!(vs.len(), 6);
        assert_eq!(vs[0].name, "v01");
        assert_eq!(vs[1].sets, ["c=3", "a=1", "b=\"y\""]);
        assert_eq!(vs[3].values, ["2", "\"x\""]);
        assert_eq!(vs[5].name, "v06");
        assert!(check_keys(&[parse_vary("a=[1]").expect("a")], &["a=2".into()]).is_err());
        let twice = [
            parse_vary("a=[1]").expect("a"),
            parse_vary("a=[2]").expect("a"),
        ];
        assert!(check_keys(&twice, &[]).is_err());
    }

    #[test]
    fn the_reference_is_as_fine_as_every_variant() {
        assert_eq!(
            reference_cells(&[vec![50, 1], vec![100, 1], vec![200, 1]]),
            [200, 1]
        );
        // 36 and 48: their lcm 144 is more than twice 48, so the largest.
        assert_eq!(reference_cells(&[vec![36], vec![48]]), [48]);
        assert_eq!(reference_cells(&[vec![36], vec![24]]), [72]);
        assert_eq!(
            uniform_sets(&["x=1".into()], &[36, 108]),
            ["x=1", "amr.max_levels=1", "mesh.cells=[36, 108]"]
        );
    }
}
