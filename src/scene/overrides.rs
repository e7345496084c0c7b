//! Dotted-key overrides of a scene: `planner.u_max = 1.5`,
//! `agent_defaults.gamma = [1e-4, 0, 0, 0, 0]`, `agents.1.gamma = …`.
//!
//! An override edits the scene's TOML document (as written, before
//! defaults) and the result is validated again as a whole, so an override
//! obeys every rule a scene file does. The sweep files of `covsim sweep`
//! and the Python bindings' `scene.with_overrides({...})` both go through
//! [`apply`].
//!
//! Key grammar: segments separated by dots. A number selects an element of
//! an array and counts from 1, as the paper's agents and `γ1..γ5` do:
//! `agents.2.position` is the second `[[agents]]` entry's position,
//! `agents.2.position.3` its `z`. Tables that the document leaves out
//! (`[planner]` in a scene that takes every planner default) are created.
//!
//! Errors are [`Error::Input`] naming the scene file and the override's key:
//! a key the schema does not have, an agent or element that does not
//! exist, or a value that fails validation.

use std::path::Path;

/// The values overrides take (TOML's), re-exported for callers.
pub use toml::Value;

use super::Scene;
use crate::error::Error;

/// `scene` with every `(dotted key, value)` of `overrides` set, validated
/// again; the result keeps `scene`'s source (so `coverage.initial` still
/// resolves against its folder).
pub fn apply<K: AsRef<str>>(scene: &Scene, overrides: &[(K, toml::Value)]) -> Result<Scene, Error> {
    let file = scene.source.as_path();
    let mut doc = scene.document().clone();
    for (key, value) in overrides {
        let key = key.as_ref();
        set(&mut doc, key, value.clone()).map_err(|m| Error::input(file, key, m))?;
    }
    let text = toml::to_string(&doc).map_err(|e| Error::input(file, "-", e.to_string()))?;
    Scene::parse(&text, file).map_err(|e| blame(e, file, overrides))
}

/// Set `key` (dotted, numbers from 1) to `value` in `doc`. The message of an
/// error says what is wrong with the key.
pub fn set(doc: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let segs: Vec<&str> = key.split('.').collect();
    if segs.iter().any(|s| s.trim().is_empty()) {
        return Err("is not a dotted key (empty segment)".into());
    }
    if segs[0].parse::<usize>().is_ok() {
        return Err("a key starts with a name, not a number".into());
    }
    let mut slot = Slot::Table(doc);
    let mut path = String::new();
    for (i, seg) in segs.iter().enumerate() {
        let last = i + 1 == segs.len();
        let here = if path.is_empty() {
            seg.to_string()
        } else {
            format!("{path}.{seg}")
        };
        slot = match slot {
            Slot::Table(t) => {
                if seg.parse::<usize>().is_ok() {
                    return Err(format!(
                        "`{path}` is a table, not a list: `{seg}` selects nothing"
                    ));
                }
                if last {
                    t.insert(seg.to_string(), value);
                    return Ok(());
                }
                let next = t
                    .entry(seg.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                into_slot(next, &here, segs[i + 1])?
            }
            Slot::Array(a) => {
                let n: usize = seg.parse().map_err(|_| {
                    format!("`{path}` is a list: select an element by number, from 1")
                })?;
                if n == 0 || n > a.len() {
                    return Err(format!(
                        "`{path}` has {} element(s), numbered from 1; there is no {n}",
                        a.len()
                    ));
                }
                if last {
                    a[n - 1] = value;
                    return Ok(());
                }
                into_slot(&mut a[n - 1], &here, segs[i + 1])?
            }
        };
        path = here;
    }
    unreachable!("the loop returns at the last segment")
}

/// Where the walk of a key stands.
enum Slot<'a> {
    Table(&'a mut toml::Table),
    Array(&'a mut Vec<toml::Value>),
}

fn into_slot<'a>(v: &'a mut toml::Value, here: &str, next: &str) -> Result<Slot<'a>, String> {
    match v {
        toml::Value::Table(t) => Ok(Slot::Table(t)),
        toml::Value::Array(a) => Ok(Slot::Array(a)),
        other => Err(format!(
            "`{here}` is a {}, which has no `{next}`",
            other.type_str()
        )),
    }
}

/// The dotted spelling of a validation key: `agents[0].gamma[1]` →
/// `agents.1.gamma.2`.
pub fn dotted(key: &str) -> String {
    let mut out = String::with_capacity(key.len() + 4);
    let mut rest = key;
    while let Some(open) = rest.find('[') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find(']') else {
            break;
        };
        let inner = &rest[open + 1..open + close];
        match inner.parse::<usize>() {
            Ok(i) => out.push_str(&format!(".{}", i + 1)),
            Err(_) => out.push_str(&rest[open..=open + close]),
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    out
}

/// Whether dotted keys `a` and `b` name the same value or one holds the other.
fn related(a: &str, b: &str) -> bool {
    a == b || a.starts_with(&format!("{b}.")) || b.starts_with(&format!("{a}."))
}

/// A validation error of the overridden scene, blamed on the override whose
/// key it names, else on the scene with the overrides listed.
fn blame<K: AsRef<str>>(e: Error, file: &Path, overrides: &[(K, toml::Value)]) -> Error {
    let Error::Input { key, msg, .. } = &e else {
        return e;
    };
    // Line numbers point into generated text, not into the user's file.
    let msg = strip_line(msg);
    let k = dotted(key);
    if let Some((ok, ov)) = overrides.iter().find(|(o, _)| related(o.as_ref(), &k)) {
        let shown = if k == ok.as_ref() {
            String::new()
        } else {
            format!(" ({k})")
        };
        return Error::input(
            file,
            ok.as_ref(),
            format!("{msg}{shown} (set to {})", inline(ov)),
        );
    }
    let list: Vec<&str> = overrides.iter().map(|(o, _)| o.as_ref()).collect();
    Error::input(
        file,
        k,
        format!("{msg} (with overrides of {})", list.join(", ")),
    )
}

fn strip_line(msg: &str) -> String {
    match msg.rfind(" (line ") {
        Some(i) if msg.ends_with(')') => msg[..i].to_string(),
        _ => msg.to_string(),
    }
}

/// A TOML value on one line (`[0.0001, 0.0]`, `"midpoint"`, `2.0`).
pub fn inline(v: &toml::Value) -> String {
    match v {
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(inline).collect();
            format!("[{}]", items.join(", "))
        }
        toml::Value::Table(t) => {
            let items: Vec<String> = t
                .iter()
                .map(|(k, v)| format!("{k} = {}", inline(v)))
                .collect();
            format!("{{ {} }}", items.join(", "))
        }
        // A scalar's Display is its TOML spelling.
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"
[domain]
min = [0.0, 0.0, 0.0]
max = [40.0, 40.0, 20.0]
[planner]
subdomain = 5.0
[agent_defaults]
range = 6.0
body_radius = 1.0
[[agents]]
position = [12.0, 20.0, 10.0]
[[agents]]
position = [28.0, 20.0, 10.0]
"#;

    fn two() -> Scene {
        Scene::parse(TWO, Path::new("two.toml")).unwrap()
    }

    fn f(x: f64) -> toml::Value {
        toml::Value::Float(x)
    }

    fn arr(xs: &[f64]) -> toml::Value {
        toml::Value::Array(xs.iter().map(|&x| f(x)).collect())
    }

    #[test]
    fn dotted_spelling_counts_from_one() {
        assert_eq!(dotted("agents[0].gamma[1]"), "agents.1.gamma.2");
        assert_eq!(dotted("planner.u_max"), "planner.u_max");
        assert_eq!(
            dotted("planner.orientation_grid[1]"),
            "planner.orientation_grid.2"
        );
    }

    #[test]
    fn overrides_set_tables_agents_and_elements() {
        let s = two()
            .with_overrides(&[
                ("planner.u_max", f(1.5)),
                ("time.t_max", f(12.0)),
                ("agents.2.gamma", arr(&[1e-4, 0.0, 0.0, 0.0, 0.0])),
                ("agents.1.position.3", f(11.0)),
                ("agent_defaults.lambda0", f(0.25)),
            ])
            .unwrap();
        assert_eq!(s.planner.u_max, 1.5);
        assert_eq!(s.time.t_max, 12.0);
        assert_eq!(s.agents[1].gamma, [1e-4, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.agents[0].gamma, [0.0; 5]);
        assert_eq!(s.agents[0].position, [12.0, 20.0, 11.0]);
        assert_eq!(s.agents[0].lambda0, 0.25);
        assert_eq!(s.agents[1].lambda0, 0.25);
        // The rest is untouched, and the text round-trips.
        assert_eq!(s.agents[1].position, [28.0, 20.0, 10.0]);
        assert_eq!(
            Scene::parse(&s.to_toml(), Path::new("two.toml")).unwrap(),
            s
        );
        // Integers are numbers too.
        let i = two()
            .with_overrides(&[("planner.u_max", toml::Value::Integer(3))])
            .unwrap();
        assert_eq!(i.planner.u_max, 3.0);
    }

    #[test]
    fn a_key_that_does_not_exist_is_named() {
        let e = two()
            .with_overrides(&[("planner.umax", f(1.0))])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("two.toml: planner.umax: "), "{e}");
        assert!(e.contains("unknown field `umax`"), "{e}");
        let e = two()
            .with_overrides(&[("agents.3.gamma", arr(&[0.0; 5]))])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "two.toml: agents.3.gamma: `agents` has 2 element(s), numbered from 1; there is no 3"
        );
        let e = two()
            .with_overrides(&[("agents.0.gamma", arr(&[0.0; 5]))])
            .unwrap_err()
            .to_string();
        assert!(e.contains("there is no 0"), "{e}");
        let e = two()
            .with_overrides(&[("planner.subdomain.x", f(1.0))])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "two.toml: planner.subdomain.x: `planner.subdomain` is a float, which has no `x`"
        );
        let e = two()
            .with_overrides(&[("agents.1.nope", f(1.0))])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("two.toml: agents.1.nope: "), "{e}");
    }

    #[test]
    fn an_invalid_value_is_named_with_its_key() {
        let e = two()
            .with_overrides(&[("agents.2.gamma", arr(&[1.0, 2.0]))])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "two.toml: agents.2.gamma: expected 5 numbers, got 2 (set to [1.0, 2.0])"
        );
        let e = two()
            .with_overrides(&[("planner.u_max", toml::Value::String("fast".into()))])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("two.toml: planner.u_max: invalid type"),
            "{e}"
        );
        assert!(e.ends_with("(set to \"fast\")"), "{e}");
        assert!(!e.contains("line"), "{e}");
        // An element's error names the element.
        let e = two()
            .with_overrides(&[("agents.1.gamma", arr(&[0.0, -1.0, 0.0, 0.0, 0.0]))])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("two.toml: agents.1.gamma: "), "{e}");
        assert!(e.contains("(agents.1.gamma.2) (set to [0.0, -1.0"), "{e}");
        // A consequence elsewhere lists the overrides.
        let e = two()
            .with_overrides(&[("agents.1.position", arr(&[27.0, 20.0, 10.0]))])
            .unwrap_err()
            .to_string();
        assert!(e.contains("overlaps agent 1"), "{e}");
        assert!(e.contains("agents.1.position"), "{e}");
    }
}
