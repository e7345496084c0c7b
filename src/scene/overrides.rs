//! Dotted-key overrides of a scene (`planner.u_max = 1.0`,
//! `agents.1.gamma = [...]`, `agent_defaults.range = 8.0`), applied to the
//! scene *as written* and validated again.
//!
//! Overrides edit the TOML document, not the resolved [`Scene`], for two
//! reasons: a resolved scene holds radians where the file holds degrees (a
//! round trip through degrees may move an angle by an ulp, and then a run is
//! no longer the run of the file), and `agent_defaults.*` only means
//! something before the defaults are merged into each agent. A
//! [`SceneDoc`] keeps the document; [`SceneDoc::scene`] validates it as a
//! scene file would be, so every error names the file and the key exactly as
//! `covsim check` does.
//!
//! A key is a dotted path of table keys and array indices: `agents.1.gamma`
//! is the `gamma` of the second `[[agents]]` entry (`agents[1].gamma` in
//! error messages; indices count from 0, as those messages do). Tables on the
//! way are created (`time.t_max` works on a file without `[time]`); array
//! indices must exist. Setting a key to `None` removes it (the default, or
//! `agent_defaults`, applies again).

use std::path::{Path, PathBuf};

use super::{parse_scene, Scene};
use crate::error::Error;

/// Split a dotted key into its segments, each non-empty and without
/// blanks. A segment meeting an array is an index from 0; one meeting a
/// table is a key (which the scene schema may then refuse).
pub fn split_key(key: &str) -> Result<Vec<String>, String> {
    if key.trim().is_empty() {
        return Err("empty key".into());
    }
    let parts: Vec<String> = key.split('.').map(str::to_string).collect();
    if let Some(p) = parts
        .iter()
        .find(|p| p.is_empty() || p.trim() != p.as_str())
    {
        return Err(format!(
            "segment {p:?} of the dotted key is empty or has blanks"
        ));
    }
    Ok(parts)
}

/// A scene as written: its TOML document and the file (or label) it came
/// from, which errors name and against which `coverage.initial` is resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneDoc {
    doc: toml::Table,
    origin: PathBuf,
    /// The text the document was read from, while no override changed it
    /// (validated as is, so that line numbers refer to the file).
    text: Option<String>,
}

impl SceneDoc {
    /// Read a scene file's document (TOML syntax only; see [`SceneDoc::scene`]).
    pub fn load(path: &Path) -> Result<SceneDoc, Error> {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::input(path, "-", e.to_string()))?;
        SceneDoc::parse(&text, path)
    }

    /// The document of scene text from `origin` (TOML syntax only).
    pub fn parse(text: &str, origin: &Path) -> Result<SceneDoc, Error> {
        let doc: toml::Table = match text.parse() {
            Ok(d) => d,
            // The scene parser words syntax errors as `covsim check` does.
            Err(_) => {
                return Err(parse_scene(text, origin)
                    .err()
                    .unwrap_or_else(|| Error::input(origin, "-", "invalid TOML")))
            }
        };
        Ok(SceneDoc {
            doc,
            origin: origin.to_path_buf(),
            text: Some(text.to_string()),
        })
    }

    /// The file or label errors name.
    pub fn origin(&self) -> &Path {
        &self.origin
    }

    /// The document.
    pub fn document(&self) -> &toml::Table {
        &self.doc
    }

    /// The value at a dotted key, if the document sets it.
    pub fn get(&self, key: &str) -> Option<&toml::Value> {
        let parts = split_key(key).ok()?;
        let mut cur: Option<&toml::Value> = None;
        for (n, p) in parts.iter().enumerate() {
            let next = match (n, cur) {
                (0, _) => self.doc.get(p),
                (_, Some(toml::Value::Table(t))) => t.get(p),
                (_, Some(toml::Value::Array(a))) => p.parse::<usize>().ok().and_then(|i| a.get(i)),
                _ => None,
            };
            cur = Some(next?);
        }
        cur
    }

    /// Set (`Some`) or remove (`None`) the value at a dotted key. Errors
    /// ([`Error::Input`] naming `key`) for a path through a value that is
    /// neither a table nor an array, or an index past an array's end. The
    /// value itself is checked by [`SceneDoc::scene`].
    pub fn set(&mut self, key: &str, value: Option<toml::Value>) -> Result<(), Error> {
        let parts = split_key(key).map_err(|m| Error::input(&self.origin, key, m))?;
        set_in_table(&mut self.doc, &parts, value, "")
            .map_err(|m| Error::input(&self.origin, key, m))?;
        self.text = None;
        Ok(())
    }

    /// A copy with `overrides` applied in order, validated.
    pub fn with_overrides(
        &self,
        overrides: &[(String, Option<toml::Value>)],
    ) -> Result<(SceneDoc, Scene), Error> {
        let mut d = self.clone();
        for (k, v) in overrides {
            d.set(k, v.clone())?;
        }
        let s = d.scene()?;
        Ok((d, s))
    }

    /// Validate the document as a scene file.
    pub fn scene(&self) -> Result<Scene, Error> {
        parse_scene(&self.to_toml(), &self.origin)
    }

    /// The document as TOML text: the original text while no override
    /// changed it, else the document written out (comments are lost; every
    /// number keeps its exact value).
    pub fn to_toml(&self) -> String {
        match &self.text {
            Some(t) => t.clone(),
            None => toml::to_string(&self.doc).unwrap_or_default(),
        }
    }
}

fn join(walked: &str, seg: &str) -> String {
    if walked.is_empty() {
        seg.to_string()
    } else {
        format!("{walked}.{seg}")
    }
}

/// Set or remove `path` (non-empty) below table `t`, reached by `walked`.
fn set_in_table(
    t: &mut toml::Table,
    path: &[String],
    value: Option<toml::Value>,
    walked: &str,
) -> Result<(), String> {
    let (seg, rest) = path.split_first().expect("a non-empty path");
    if rest.is_empty() {
        match value {
            Some(v) => t.insert(seg.clone(), v),
            None => t.remove(seg),
        };
        return Ok(());
    }
    let here = join(walked, seg);
    if value.is_none() && !t.contains_key(seg) {
        return Ok(()); // nothing to remove
    }
    let entry = t
        .entry(seg.clone())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    set_in_value(entry, rest, value, &here)
}

/// Set or remove `path` (non-empty) below `v`, reached by `walked`.
fn set_in_value(
    v: &mut toml::Value,
    path: &[String],
    value: Option<toml::Value>,
    walked: &str,
) -> Result<(), String> {
    match v {
        toml::Value::Table(t) => set_in_table(t, path, value, walked),
        toml::Value::Array(a) => {
            let (seg, rest) = path.split_first().expect("a non-empty path");
            let i = index_of(seg, a.len(), walked)?;
            if rest.is_empty() {
                return match value {
                    Some(x) => {
                        a[i] = x;
                        Ok(())
                    }
                    None => Err(format!(
                        "{walked} is an array: its entries can be replaced, not removed"
                    )),
                };
            }
            set_in_value(&mut a[i], rest, value, &join(walked, seg))
        }
        other => {
            let ty = other.type_str();
            let a = if ty.starts_with(['a', 'e', 'i', 'o', 'u']) {
                "an"
            } else {
                "a"
            };
            Err(format!("{walked} is {a} {ty}, not a table or an array"))
        }
    }
}

fn index_of(seg: &str, len: usize, walked: &str) -> Result<usize, String> {
    let i: usize = seg
        .parse()
        .map_err(|_| format!("{walked} is an array: expected an index from 0, got {seg:?}"))?;
    if i >= len {
        return Err(format!(
            "{walked} has {len} entries (indices 0 to {}), no index {i}",
            len.saturating_sub(1)
        ));
    }
    Ok(i)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = r#"
# a comment
seed = 3
[domain]
min = [0.0, 0.0, 0.0]
max = [40.0, 20.0, 20.0]
[planner]
subdomain = 5.0
[agent_defaults]
range = 6.0
body_radius = 1.0
[[agents]]
position = [10.0, 10.0, 10.0]
attitude_deg = [0.0, 0.0, 37.0]
[[agents]]
position = [30.0, 10.0, 10.0]
range = 7.0
"#;

    fn doc() -> SceneDoc {
        SceneDoc::parse(SCENE, Path::new("s.toml")).unwrap()
    }

    fn json(s: &Scene) -> serde_json::Value {
        serde_json::to_value(s).unwrap()
    }

    #[test]
    fn no_override_is_the_file_itself() {
        let d = doc();
        assert_eq!(d.to_toml(), SCENE);
        assert_eq!(
            d.scene().unwrap(),
            parse_scene(SCENE, Path::new("s.toml")).unwrap()
        );
        let (d2, s2) = d.with_overrides(&[]).unwrap();
        assert_eq!(d2, d);
        assert_eq!(s2, d.scene().unwrap());
    }

    #[test]
    fn overrides_change_exactly_the_keys_named() {
        let d = doc();
        let base = json(&d.scene().unwrap());
        let (d2, s) = d
            .with_overrides(&[
                ("planner.u_max".into(), Some(toml::Value::Float(1.25))),
                (
                    "agents.1.gamma".into(),
                    Some(toml::Value::Array(
                        [1e-4, 0.0, 0.0, 0.0, 0.0].map(toml::Value::Float).to_vec(),
                    )),
                ),
                ("time.t_max".into(), Some(toml::Value::Integer(50))),
            ])
            .unwrap();
        let mut want = base.clone();
        want["planner"]["u_max"] = 1.25.into();
        want["agents"][1]["gamma"] = serde_json::json!([1e-4, 0.0, 0.0, 0.0, 0.0]);
        want["time"]["t_max"] = 50.0.into();
        assert_eq!(json(&s), want);
        // The angle is the file's, bit for bit (no round trip through radians).
        assert_eq!(s.agents[0].attitude[2], 37f64.to_radians());
        // The written document reads back as the same scene.
        let again = SceneDoc::parse(&d2.to_toml(), Path::new("s.toml")).unwrap();
        assert_eq!(again.scene().unwrap(), s);
        assert_eq!(d2.get("planner.u_max"), Some(&toml::Value::Float(1.25)));
        // A top-level key added after the tables is still written before them.
        let d = SceneDoc::parse(&SCENE.replace("seed = 3\n", ""), Path::new("s.toml")).unwrap();
        let (d3, s3) = d
            .with_overrides(&[("seed".into(), Some(toml::Value::Integer(9)))])
            .unwrap();
        assert_eq!(s3.seed, 9);
        assert_eq!(
            SceneDoc::parse(&d3.to_toml(), Path::new("s.toml"))
                .unwrap()
                .scene()
                .unwrap(),
            s3
        );
    }

    #[test]
    fn agent_defaults_reach_the_agents_that_do_not_set_the_key() {
        let (_, s) = doc()
            .with_overrides(&[("agent_defaults.range".into(), Some(toml::Value::Float(8.0)))])
            .unwrap();
        assert_eq!(s.agents[0].range, 8.0);
        assert_eq!(s.agents[1].range, 7.0); // its own value wins
                                            // Removing the agent's own key lets the default apply.
        let (_, s) = doc()
            .with_overrides(&[
                ("agent_defaults.range".into(), Some(toml::Value::Float(8.0))),
                ("agents.1.range".into(), None),
            ])
            .unwrap();
        assert_eq!(s.agents[1].range, 8.0);
    }

    #[test]
    fn errors_name_the_key() {
        let d = doc();
        let msg = |k: &str, v: toml::Value| {
            d.with_overrides(&[(k.into(), Some(v))])
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            msg("planner.u_max", toml::Value::Float(-1.0)),
            "s.toml: planner.u_max: must be positive, got -1"
        );
        assert!(msg("planner.u_maxx", toml::Value::Float(1.0))
            .starts_with("s.toml: planner.u_maxx: unknown field `u_maxx`"));
        assert_eq!(
            msg("agents.5.range", toml::Value::Float(1.0)),
            "s.toml: agents.5.range: agents has 2 entries (indices 0 to 1), no index 5"
        );
        assert_eq!(
            msg("seed.x", toml::Value::Float(1.0)),
            "s.toml: seed.x: seed is an integer, not a table or an array"
        );
        assert!(msg("agents.1.gamma", toml::Value::Array(vec![]))
            .starts_with("s.toml: agents[1].gamma: expected 5 numbers, got 0"));
        assert!(msg("a..b", toml::Value::Float(1.0)).starts_with("s.toml: a..b: segment"));
    }
}
