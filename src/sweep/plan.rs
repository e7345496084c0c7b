//! `DIR/plan.json`: what a sweep directory holds, so that a rerun, another
//! shard or `collect` knows it is the same sweep.
//!
//! Format 2 holds, besides the sweep file's keys, values, replicates and
//! perturbation (format 1): a content hash of every member's resolved scene
//! and the files it references ([`crate::scene::Scene::content_hash`]), the
//! digest of each referenced file, the base scene as TOML, and the run
//! options that shape the members' outputs (`--record-every`,
//! `--checkpoint-every`). A rerun whose plan differs runs nothing and exits
//! 2 naming the first difference ([`Plan::difference`]): a run option, a
//! referenced file that changed, a key of the base scene, a key of the
//! sweep file, or, failing all of these, the first member whose scene
//! differs. A format-1 plan (written before format 2) is taken when its
//! keys agree, and rewritten as format 2.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Combine, Config, MemberTask, Perturb, Sweep};
use crate::digest::FileDigests;
use crate::error::Error;

/// The format this build writes.
pub const FORMAT: u32 = 2;

/// The run options of every member that shape its outputs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanOptions {
    /// `--record-every`, s.
    pub record_every: f64,
    /// `--checkpoint-every`, s.
    pub checkpoint_every: f64,
}

/// A file some member references, and its digest when the plan was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanFile {
    /// The scene key that names it (`coverage.initial`).
    pub key: String,
    /// Its path, as the members' scenes name it.
    pub path: String,
    /// SHA-256 of its bytes, hex.
    pub sha256: String,
}

/// `DIR/plan.json`, written by every shard (the same text) and read by
/// `collect`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Format version ([`FORMAT`]; 1 before the content hashes).
    pub format: u32,
    /// The base scene, as the sweep file names it.
    pub base: String,
    /// Members per configuration.
    pub replicates: usize,
    /// How the lists combined.
    pub combine: Combine,
    /// The perturbation.
    pub perturb: Perturb,
    /// Varied keys.
    pub keys: Vec<String>,
    /// Configuration names (`names = [...]`), or none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub names: Vec<String>,
    /// Per configuration, the value of each key (inline TOML).
    pub configs: Vec<Vec<String>>,
    /// Member names, in order.
    pub members: Vec<String>,
    /// The most agents of any configuration.
    pub agents: usize,
    /// The run options that shape the outputs (format 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<PlanOptions>,
    /// The content hash of each member's scene, in member order (format 2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenes: Vec<String>,
    /// Every file the members reference (format 2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<PlanFile>,
    /// The base scene with the sweep's `[time]`, as TOML (format 2): what a
    /// changed base scene is compared with, key by key.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub base_scene: String,
    /// The factors of a one-at-a-time design (`combine = "oat"`): which
    /// configuration runs each level.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub factors: Vec<super::design::Factor>,
}

impl Sweep {
    /// The format-1 part of this sweep's plan (no hashes, no options).
    pub fn plan(&self) -> Plan {
        Plan {
            format: 1,
            base: self.base.display().to_string(),
            replicates: self.replicates,
            combine: self.combine,
            perturb: self.perturb,
            keys: self.keys.clone(),
            names: self.names.clone(),
            configs: self.configs.iter().map(Config::labels).collect(),
            members: self.members().into_iter().map(|m| m.name).collect(),
            agents: self
                .configs
                .iter()
                .map(|c| c.scene.agents.len())
                .max()
                .unwrap_or(0),
            options: None,
            scenes: Vec::new(),
            files: Vec::new(),
            base_scene: String::new(),
            factors: self.factors.clone(),
        }
    }

    /// This sweep's plan (format 2) for `tasks`, every member in order,
    /// run with `options`.
    pub fn full_plan(&self, tasks: &[MemberTask], options: PlanOptions) -> Result<Plan, Error> {
        let mut digests = FileDigests::new();
        let mut scenes = Vec::with_capacity(tasks.len());
        let mut files: Vec<PlanFile> = Vec::new();
        for t in tasks {
            scenes.push(t.scene.content_hash(&mut digests)?);
            for (key, path) in t.scene.referenced_files() {
                let path = path.display().to_string();
                if !files.iter().any(|f| f.path == path && f.key == key) {
                    let sha256 = digests
                        .get(Path::new(&path))
                        .map_err(|e| Error::io(&path, e))?;
                    files.push(PlanFile { key, path, sha256 });
                }
            }
        }
        let base_scene = self.base_scene.to_toml();
        Ok(Plan {
            format: FORMAT,
            options: Some(options),
            scenes,
            files,
            base_scene,
            ..self.plan()
        })
    }
}

impl Plan {
    /// The file in a sweep directory.
    pub const FILE_NAME: &'static str = "plan.json";

    /// Read `dir/plan.json`.
    pub fn read(dir: &Path) -> Result<Plan, Error> {
        let p = dir.join(Plan::FILE_NAME);
        let text = std::fs::read_to_string(&p).map_err(|e| {
            Error::input(
                &p,
                "-",
                format!("{e} (is {} a sweep directory?)", dir.display()),
            )
        })?;
        serde_json::from_str(&text).map_err(|e| Error::input(&p, "-", e.to_string()))
    }

    /// Write `dir/plan.json`, or check that the one there is this plan.
    /// Shards starting at once race to create it: the file is created
    /// whole or not at all (a hard link of a complete temporary file), and
    /// the losers check the winner's. A plan there that differs is an
    /// input error naming the first difference ([`Plan::difference`]); a
    /// format-1 plan that agrees is rewritten in this format.
    pub fn write_or_check(&self, dir: &Path, sweep: &Sweep) -> Result<(), Error> {
        let p = dir.join(Plan::FILE_NAME);
        let text = serde_json::to_string_pretty(self)?;
        if !p.exists() {
            let tmp = dir.join(format!(".plan.json.{}.tmp", std::process::id()));
            std::fs::write(&tmp, &text).map_err(|e| Error::io(&tmp, e))?;
            let linked = std::fs::hard_link(&tmp, &p);
            let _ = std::fs::remove_file(&tmp);
            match linked {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(Error::io(&p, e)),
            }
        }
        let old = Plan::read(dir)?;
        if let Some(e) = self.difference(&old, dir, sweep) {
            return Err(e);
        }
        if old.format < FORMAT {
            crate::atomic::write_atomic(&p, |w| std::io::Write::write_all(w, text.as_bytes()))?;
        }
        Ok(())
    }

    /// The first way in which this plan (of this command) differs from
    /// `old` (the one in `dir`), as the input error to report; `None` when
    /// they describe the same members.
    pub fn difference(&self, old: &Plan, dir: &Path, sweep: &Sweep) -> Option<Error> {
        let tail = format!(
            "this command would mix two sweeps in {}: undo the change, or use another --out",
            dir.display()
        );
        let plan_path = dir.join(Plan::FILE_NAME);
        // The run options.
        if let (Some(a), Some(b)) = (&old.options, &self.options) {
            for (flag, x, y) in [
                ("--record-every", a.record_every, b.record_every),
                ("--checkpoint-every", a.checkpoint_every, b.checkpoint_every),
            ] {
                if x != y {
                    return Some(Error::Argument {
                        arg: flag.into(),
                        msg: format!(
                            "{y} s, but the members in {} were run with {flag} {x} s; {tail}",
                            dir.display()
                        ),
                    });
                }
            }
        }
        // A referenced file that changed.
        for f in &old.files {
            let now = self.files.iter().find(|g| g.path == f.path);
            let changed = match now {
                Some(g) => g.sha256 != f.sha256,
                None => !self.files.is_empty() || Path::new(&f.path).exists(),
            };
            if changed {
                return Some(Error::input(
                    PathBuf::from(&f.path),
                    &f.key,
                    format!("changed since this sweep started (its SHA-256 is not the one plan.json recorded); {tail}"),
                ));
            }
        }
        // A key of the base scene.
        if !old.base_scene.is_empty() && old.base_scene != self.base_scene {
            if let Some((key, was, now)) = first_key_difference(&old.base_scene, &self.base_scene) {
                let base = sweep
                    .file
                    .parent()
                    .unwrap_or_else(|| Path::new("."))
                    .join(&sweep.base);
                return Some(Error::input(
                    base,
                    key,
                    format!(
                        "{now}, but the sweep in {} started with {was}; {tail}",
                        dir.display()
                    ),
                ));
            }
        }
        // A key of the sweep file.
        let sweep_keys: [(&str, String, String); 7] = [
            ("base", old.base.clone(), self.base.clone()),
            (
                "replicates",
                old.replicates.to_string(),
                self.replicates.to_string(),
            ),
            (
                "combine",
                format!("{:?}", old.combine),
                format!("{:?}", self.combine),
            ),
            (
                "perturb",
                format!("{:?}", old.perturb),
                format!("{:?}", self.perturb),
            ),
            (
                "vary",
                format!("{:?}", old.keys),
                format!("{:?}", self.keys),
            ),
            (
                "vary",
                format!("{:?}", old.configs),
                format!("{:?}", self.configs),
            ),
            (
                "names",
                format!("{:?}", old.names),
                format!("{:?}", self.names),
            ),
        ];
        for (key, was, now) in sweep_keys {
            if was != now {
                return Some(Error::input(
                    &sweep.file,
                    key,
                    format!(
                        "{now}, but the sweep in {} was made with {was}; {tail}",
                        dir.display()
                    ),
                ));
            }
        }
        if old.members != self.members || old.agents != self.agents {
            return Some(Error::input(
                &plan_path,
                "members",
                format!("this sweep has other members than the one that wrote it; {tail}"),
            ));
        }
        // Any other difference of a member's scene.
        if !old.scenes.is_empty() {
            if let Some(k) =
                (0..old.scenes.len()).find(|&k| old.scenes.get(k) != self.scenes.get(k))
            {
                return Some(Error::input(
                    &plan_path,
                    "scenes",
                    format!(
                        "member {}'s scene is not the one this sweep started with; {tail}",
                        old.members.get(k).map_or("?", String::as_str)
                    ),
                ));
            }
        }
        None
    }
}

/// The first dotted key whose value differs between two TOML texts, with
/// the old and the new value (`absent` where one has none). Agents count
/// from 1 (`agents.2.range`), as in override keys.
pub fn first_key_difference(old: &str, new: &str) -> Option<(String, String, String)> {
    let (a, b) = (flatten_text(old), flatten_text(new));
    let get = |v: &[(String, String)], k: &str| {
        v.iter()
            .find(|(x, _)| x == k)
            .map_or("absent".to_string(), |(_, y)| y.clone())
    };
    for (k, _) in a.iter().chain(&b) {
        let (x, y) = (get(&a, k), get(&b, k));
        if x != y {
            return Some((k.clone(), x, y));
        }
    }
    None
}

fn flatten_text(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    if let Ok(t) = text.parse::<toml::Table>() {
        flatten("", &toml::Value::Table(t), &mut out);
    }
    out
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    let join = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                flatten(&join(k), x, out);
            }
        }
        toml::Value::Array(a) if !a.is_empty() && a.iter().all(toml::Value::is_table) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&join(&(i + 1).to_string()), x, out);
            }
        }
        other => out.push((prefix.to_string(), crate::scene::overrides::inline(other))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_changed_key_is_named_with_agents_from_1() {
        let a = "[time]\ndt = 0.1\n[agent_defaults]\nrange = 6.0\n[[agents]]\nposition = [1, 2, 3]\n[[agents]]\nposition = [4, 5, 6]\n";
        let b = a.replace("range = 6.0", "range = 6.5");
        assert_eq!(
            first_key_difference(a, &b),
            Some(("agent_defaults.range".into(), "6.0".into(), "6.5".into()))
        );
        let c = a.replace("[4, 5, 6]", "[4, 5, 7]");
        assert_eq!(first_key_difference(a, &c).unwrap().0, "agents.2.position");
        let d = a.replace("dt = 0.1\n", "");
        assert_eq!(
            first_key_difference(a, &d),
            Some(("time.dt".into(), "0.1".into(), "absent".into()))
        );
        assert_eq!(first_key_difference(a, a), None);
    }
}
