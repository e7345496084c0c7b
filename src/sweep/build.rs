//! From the `[[vary]]` entries to the configurations' values, for each
//! `combine` ([`super::design`] says what the designs are). Every error
//! names the sweep file and the entry's key.

use std::path::Path;

use super::design::{latin_hypercube, plain, Axis, Factor, Level};
use crate::error::Error;
use crate::scene::Scene;
use serde::Deserialize;

/// One configuration's values.
#[derive(Clone, Debug)]
pub(super) struct Pick {
    /// The override of each key (`None`: left at the base scene's).
    pub set: Vec<Option<toml::Value>>,
    /// The value shown for each key (members.csv, tables).
    pub show: Vec<toml::Value>,
    /// The element of `vary[k].values` it came from, if any.
    pub at: Vec<Option<usize>>,
}

/// What a design makes.
#[derive(Clone, Debug, Default)]
pub(super) struct Made {
    pub picks: Vec<Pick>,
    /// Names the design gives its configurations (`oat`), or none.
    pub names: Vec<String>,
    pub factors: Vec<Factor>,
    pub axes: Vec<Axis>,
    pub lhs: Option<(usize, u64)>,
}

fn err(file: &Path, key: &str, msg: impl Into<String>) -> Error {
    Error::input(file, key, msg.into())
}

/// Refuse the keys of another design on entry `i`.
fn only(file: &Path, i: usize, v: &VaryKeys, combine: &str, allowed: &[&str]) -> Result<(), Error> {
    let given = [
        ("factor", v.factor.is_some()),
        ("labels", v.labels.is_some()),
        ("range", v.range.is_some()),
        ("log", v.log.is_some()),
        ("values", v.values.is_some()),
    ];
    for (k, present) in given {
        if present && !allowed.contains(&k) {
            return Err(err(
                file,
                &format!("vary[{i}].{k}"),
                format!("is not a key of combine = \"{combine}\""),
            ));
        }
    }
    Ok(())
}

fn values_of(file: &Path, i: usize, v: &VaryKeys) -> Result<Vec<toml::Value>, Error> {
    let values = v.values.clone().unwrap_or_default();
    if values.is_empty() {
        return Err(err(
            file,
            &format!("vary[{i}].values"),
            "needs at least one value",
        ));
    }
    Ok(values)
}

/// `grid` and `zip`.
pub(super) fn lists(
    vary: &[VaryKeys],
    keys: &[String],
    combine: Combine,
    file: &Path,
) -> Result<Made, Error> {
    let name = if combine == Combine::Grid {
        "grid"
    } else {
        "zip"
    };
    let mut lists = Vec::new();
    for (i, v) in vary.iter().enumerate() {
        only(file, i, v, name, &["values"])?;
        lists.push(values_of(file, i, v)?);
    }
    let picks = combinations(&lists, combine)
        .map_err(|(i, msg)| err(file, &format!("vary[{i}].values"), msg))?;
    Ok(Made {
        picks: picks
            .into_iter()
            .map(|p| Pick {
                set: p
                    .iter()
                    .enumerate()
                    .map(|(k, &j)| Some(lists[k][j].clone()))
                    .collect(),
                show: p
                    .iter()
                    .enumerate()
                    .map(|(k, &j)| lists[k][j].clone())
                    .collect(),
                at: p.iter().map(|&j| Some(j)).collect(),
            })
            .collect(),
        ..Made::default()
    })
    .inspect(|m| {
        debug_assert_eq!(m.picks.first().map_or(0, |p| p.set.len()), keys.len());
    })
}

/// `oat`: configuration 0 the base, then each factor's other levels.
pub(super) fn oat(
    vary: &[VaryKeys],
    keys: &[String],
    base: &Scene,
    file: &Path,
) -> Result<Made, Error> {
    // Factors in order of first appearance, their entries in file order.
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    let mut lists = Vec::new();
    for (i, v) in vary.iter().enumerate() {
        only(file, i, v, "oat", &["values", "factor", "labels"])?;
        lists.push(values_of(file, i, v)?);
        let name = v.factor.clone().unwrap_or_else(|| keys[i].clone());
        if name.trim().is_empty() || name.chars().any(|c| c.is_control() || c == '"') {
            return Err(err(
                file,
                &format!("vary[{i}].factor"),
                format!("{name:?} is empty or holds a control character or a quote"),
            ));
        }
        match groups.iter_mut().find(|(n, _)| *n == name) {
            Some((_, g)) => g.push(i),
            None => groups.push((name, vec![i])),
        }
    }
    let n_keys = keys.len();
    // Centres: the level of each factor whose scene is the base scene.
    let mut centers: Vec<Option<usize>> = Vec::new();
    let mut labels: Vec<Vec<String>> = Vec::new();
    for (name, g) in &groups {
        let len = lists[g[0]].len();
        if let Some(&i) = g.iter().find(|&&i| lists[i].len() != len) {
            return Err(err(file, &format!("vary[{i}].values"), format!(
                "has {} values, vary[{}].values of factor {name:?} has {len}: a factor's keys move together, level by level",
                lists[i].len(), g[0])));
        }
        let mut ls: Option<Vec<String>> = None;
        for &i in g {
            if let Some(l) = &vary[i].labels {
                if l.len() != len {
                    return Err(err(
                        file,
                        &format!("vary[{i}].labels"),
                        format!("has {} labels for {len} values", l.len()),
                    ));
                }
                if let Some(k) = l.iter().position(|s| {
                    s.trim().is_empty() || s.chars().any(|c| c.is_control() || c == '"')
                }) {
                    return Err(err(
                        file,
                        &format!("vary[{i}].labels[{k}]"),
                        "is empty or holds a control character or a quote",
                    ));
                }
                ls.get_or_insert_with(|| l.clone());
            }
        }
        let ls = ls.unwrap_or_else(|| {
            (0..len)
                .map(|j| {
                    g.iter()
                        .map(|&i| plain(&lists[i][j]))
                        .collect::<Vec<_>>()
                        .join("; ")
                })
                .collect()
        });
        let mut center = None;
        #[allow(clippy::needless_range_loop)] // j indexes every list of the factor
        for j in 0..len {
            let ov: Vec<(String, toml::Value)> = g
                .iter()
                .map(|&i| (keys[i].clone(), lists[i][j].clone()))
                .collect();
            let s = base.with_overrides(&ov).map_err(|e| {
                let i = match &e {
                    Error::Input { key, .. } => {
                        g.iter().copied().find(|&i| keys[i] == *key).unwrap_or(g[0])
                    }
                    _ => g[0],
                };
                err(file, &format!("vary[{i}].values[{j}]"), e.to_string())
            })?;
            if s == *base {
                if let Some(c) = center {
                    return Err(err(
                        file,
                        &format!("vary[{}].values[{j}]", g[0]),
                        format!(
                        "gives the base scene, as values[{c}] does: a factor's levels must differ"),
                    ));
                }
                center = Some(j);
            }
        }
        centers.push(center);
        labels.push(ls);
    }
    let mut base_pick = Pick {
        set: vec![None; n_keys],
        show: vec![toml::Value::String("base".into()); n_keys],
        at: vec![None; n_keys],
    };
    for ((_, g), c) in groups.iter().zip(&centers) {
        if let Some(j) = *c {
            for &i in g {
                base_pick.show[i] = lists[i][j].clone();
                base_pick.at[i] = Some(j);
            }
        }
    }
    let mut picks = vec![base_pick.clone()];
    let mut names = vec!["base".to_string()];
    let mut factors = Vec::new();
    for (f, ((name, g), c)) in groups.iter().zip(&centers).enumerate() {
        let mut levels = Vec::new();
        if c.is_none() {
            levels.push(Level {
                label: "base".into(),
                config: 0,
                center: true,
            });
        }
        for j in 0..lists[g[0]].len() {
            if Some(j) == *c {
                levels.push(Level {
                    label: labels[f][j].clone(),
                    config: 0,
                    center: true,
                });
                continue;
            }
            let mut p = base_pick.clone();
            for &i in g {
                p.set[i] = Some(lists[i][j].clone());
                p.show[i] = lists[i][j].clone();
                p.at[i] = Some(j);
            }
            levels.push(Level {
                label: labels[f][j].clone(),
                config: picks.len(),
                center: false,
            });
            names.push(format!("{name} = {}", labels[f][j]));
            picks.push(p);
        }
        factors.push(Factor {
            name: name.clone(),
            keys: g.clone(),
            levels,
        });
    }
    Ok(Made {
        picks,
        names,
        factors,
        ..Made::default()
    })
}

/// `lhs`: `samples` settings of a Latin hypercube over the entries' axes.
pub(super) fn lhs(
    vary: &[VaryKeys],
    keys: &[String],
    samples: Option<i64>,
    seed: Option<i64>,
    file: &Path,
) -> Result<Made, Error> {
    let samples = samples.ok_or_else(|| {
        err(
            file,
            "lhs.samples",
            "is required with combine = \"lhs\" (the number of settings)",
        )
    })?;
    if samples < 1 || samples as usize > MAX_MEMBERS {
        return Err(err(
            file,
            "lhs.samples",
            format!("must be 1 to {MAX_MEMBERS}, got {samples}"),
        ));
    }
    let seed = seed.unwrap_or(1);
    if seed < 0 {
        return Err(err(
            file,
            "lhs.seed",
            format!("must not be negative, got {seed}"),
        ));
    }
    let mut axes = Vec::new();
    for (i, v) in vary.iter().enumerate() {
        only(file, i, v, "lhs", &["values", "range", "log"])?;
        let axis = match (&v.range, &v.values) {
            (Some(r), None) => {
                let log = v.log.unwrap_or(false);
                match r.as_slice() {
                    [lo, hi]
                        if lo.is_finite() && hi.is_finite() && lo < hi && (!log || *lo > 0.0) =>
                    {
                        Axis::Range {
                            lo: *lo,
                            hi: *hi,
                            log,
                        }
                    }
                    _ => {
                        return Err(err(
                            file,
                            &format!("vary[{i}].range"),
                            format!(
                                "expected [lo, hi] with lo < hi, finite{}, got {r:?}",
                                if log { " and lo > 0 (log = true)" } else { "" }
                            ),
                        ))
                    }
                }
            }
            (None, Some(_)) if v.log.is_some() => {
                return Err(err(
                    file,
                    &format!("vary[{i}].log"),
                    "is for a range, not a list of values",
                ))
            }
            (None, Some(_)) => Axis::Values(values_of(file, i, v)?),
            _ => {
                return Err(err(
                    file,
                    &format!("vary[{i}]"),
                    format!(
                        "`{}`: give a range = [lo, hi] or a list of values, one of them",
                        keys[i]
                    ),
                ))
            }
        };
        axes.push(axis);
    }
    let pts = latin_hypercube(samples as usize, axes.len(), seed as u64);
    let picks = pts
        .iter()
        .map(|x| {
            let vals: Vec<toml::Value> = axes.iter().zip(x).map(|(a, &u)| a.at(u)).collect();
            Pick {
                set: vals.iter().cloned().map(Some).collect(),
                show: vals,
                at: axes
                    .iter()
                    .zip(x)
                    .map(|(a, &u)| match a {
                        Axis::Values(v) => Some(((u * v.len() as f64) as usize).min(v.len() - 1)),
                        Axis::Range { .. } => None,
                    })
                    .collect(),
            }
        })
        .collect();
    Ok(Made {
        picks,
        axes,
        lhs: Some((samples as usize, seed as u64)),
        ..Made::default()
    })
}

/// How the `[[vary]]` lists combine into configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// Every combination (the first list slowest).
    Grid,
    /// Element `i` of every list together.
    Zip,
    /// One factor at a time around the base scene ([`super::design`]).
    Oat,
    /// A Latin hypercube of `[lhs] samples` settings ([`super::design`]).
    Lhs,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct VaryKeys {
    pub(super) key: Option<String>,
    pub(super) values: Option<Vec<toml::Value>>,
    pub(super) factor: Option<String>,
    pub(super) labels: Option<Vec<String>>,
    pub(super) range: Option<Vec<f64>>,
    pub(super) log: Option<bool>,
}

/// At most this many members (a typo such as `replicates = 100000` is an
/// error, not a full disk).
pub const MAX_MEMBERS: usize = 100_000;

/// The index into each list of every configuration, in order. An error
/// names the list whose length does not fit (`zip`).
pub(super) fn combinations(
    lists: &[Vec<toml::Value>],
    combine: Combine,
) -> Result<Vec<Vec<usize>>, (usize, String)> {
    match combine {
        Combine::Grid => {
            let mut out: Vec<Vec<usize>> = vec![vec![]];
            for (i, l) in lists.iter().enumerate() {
                if out.len().saturating_mul(l.len()) > MAX_MEMBERS {
                    return Err((
                        i,
                        format!("the grid has more than {MAX_MEMBERS} configurations"),
                    ));
                }
                out = out
                    .into_iter()
                    .flat_map(|p| {
                        (0..l.len()).map(move |j| {
                            let mut q = p.clone();
                            q.push(j);
                            q
                        })
                    })
                    .collect();
            }
            Ok(out)
        }
        Combine::Zip | Combine::Oat | Combine::Lhs => {
            let n = lists.first().map_or(1, Vec::len);
            if let Some(i) = lists.iter().position(|l| l.len() != n) {
                return Err((
                    i,
                    format!(
                        "has {} values, vary[0].values has {n}: combine = \"zip\" needs lists of one length",
                        lists[i].len()
                    ),
                ));
            }
            Ok((0..n).map(|j| vec![j; lists.len()]).collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(n: usize) -> Vec<toml::Value> {
        (0..n).map(|i| toml::Value::Integer(i as i64)).collect()
    }

    #[test]
    fn grid_and_zip_enumerate_in_order() {
        let g = combinations(&[v(2), v(3)], Combine::Grid).unwrap();
        assert_eq!(
            g,
            vec![
                vec![0, 0],
                vec![0, 1],
                vec![0, 2],
                vec![1, 0],
                vec![1, 1],
                vec![1, 2]
            ]
        );
        let z = combinations(&[v(3), v(3)], Combine::Zip).unwrap();
        assert_eq!(z, vec![vec![0, 0], vec![1, 1], vec![2, 2]]);
        assert_eq!(
            combinations(&[], Combine::Grid).unwrap(),
            vec![Vec::<usize>::new()]
        );
        assert_eq!(
            combinations(&[], Combine::Zip).unwrap(),
            vec![Vec::<usize>::new()]
        );
        let e = combinations(&[v(3), v(2)], Combine::Zip).unwrap_err();
        assert_eq!(e.0, 1);
    }
}
