//! Perturbed starts of a sweep's replicates.
//!
//! Replicate 0 of every configuration is the scene as written. Replicate
//! `r ≥ 1` of configuration `c` moves every agent's start position by a
//! normal draw of standard deviation `position_sigma` per axis and its yaw Ψ
//! by one of `yaw_sigma_deg` (wrapped into [−180°, 180°]), from a ChaCha8
//! generator keyed by `(seed, c, r)` alone (by `(seed, r)` with
//! `common = true`: common random numbers, the same draw for replicate `r`
//! of every configuration): any shard, in any order, regenerates the same
//! member. Agents are placed in file order; a draw
//! that leaves `D` or comes within `r_i + r_j` of an agent already placed
//! (the scene's own start rules) is drawn again, up to [`MAX_TRIES`] times.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::file::Perturb;
use crate::model::kinematics::distance as dist;
use crate::scene::Scene;

/// Draws per agent before a perturbation gives up.
pub const MAX_TRIES: usize = 1000;

/// The generator of member `(config, replicate)` under `seed`.
pub fn member_rng(seed: u64, config: usize, replicate: usize) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(config as u64).to_le_bytes());
    key[16..24].copy_from_slice(&(replicate as u64).to_le_bytes());
    key[24..].copy_from_slice(b"covsim-p");
    ChaCha8Rng::from_seed(key)
}

/// A standard normal draw (Box–Muller, one value per pair of uniforms).
pub fn normal(rng: &mut impl Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `a` in degrees wrapped into [−180, 180].
pub fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 && a > 0.0 {
        180.0
    } else {
        w
    }
}

/// No start inside `D` and out of collision was found for an agent.
#[derive(Clone, Debug, PartialEq)]
pub struct PerturbError {
    /// 1-based agent number.
    pub agent: usize,
}

/// The scene overrides of member `(config, replicate)` of `scene`: every
/// agent's `position` and `attitude_deg` (`agents.N.…`); none for
/// replicate 0 or a zero perturbation.
pub fn overrides(
    scene: &Scene,
    p: &Perturb,
    config: usize,
    replicate: usize,
) -> Result<Vec<(String, toml::Value)>, PerturbError> {
    if replicate == 0 || (p.position_sigma == 0.0 && p.yaw_sigma_deg == 0.0) {
        return Ok(Vec::new());
    }
    let key = if p.common { 0 } else { config };
    let mut rng = member_rng(p.seed, key, replicate);
    let d = &scene.domain;
    let mut placed: Vec<([f64; 3], f64)> = Vec::with_capacity(scene.agents.len());
    let mut out = Vec::new();
    let entries = scene.document().get("agents").and_then(|a| a.as_array());
    for (i, a) in scene.agents.iter().enumerate() {
        let mut pos = a.position;
        if p.position_sigma > 0.0 {
            let mut found = None;
            for _ in 0..MAX_TRIES {
                let q: [f64; 3] =
                    std::array::from_fn(|k| a.position[k] + p.position_sigma * normal(&mut rng));
                let inside = (0..3).all(|k| q[k] >= d.min[k] && q[k] <= d.max[k]);
                let clear = placed.iter().all(|(o, r)| dist(q, *o) > a.body_radius + r);
                if inside && clear {
                    found = Some(q);
                    break;
                }
            }
            pos = found.ok_or(PerturbError { agent: i + 1 })?;
        }
        placed.push((pos, a.body_radius));
        // Roll and pitch as written; yaw moved.
        let written = entries
            .and_then(|e| e.get(i))
            .and_then(|t| t.get("attitude_deg"))
            .and_then(|v| v.as_array())
            .filter(|v| v.len() == 3);
        let number = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|n| n as f64));
        let mut att: Vec<toml::Value> = match written {
            Some(w) => w.clone(),
            None => vec![toml::Value::Float(0.0); 3],
        };
        let yaw = number(&att[2]).unwrap_or(a.attitude[2].to_degrees());
        att[2] = toml::Value::Float(wrap_deg(yaw + p.yaw_sigma_deg * normal(&mut rng)));
        out.push((
            format!("agents.{}.position", i + 1),
            toml::Value::Array(pos.iter().map(|&x| toml::Value::Float(x)).collect()),
        ));
        out.push((
            format!("agents.{}.attitude_deg", i + 1),
            toml::Value::Array(att),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const CROWD: &str = r#"
[domain]
min = [0.0, 0.0, 0.0]
max = [40.0, 40.0, 20.0]
[planner]
subdomain = 5.0
[agent_defaults]
range = 6.0
body_radius = 1.0
[[agents]]
position = [1.0, 20.0, 10.0]
attitude_deg = [0.0, 5.0, 170.0]
[[agents]]
position = [3.5, 20.0, 10.0]
"#;

    fn crowd() -> Scene {
        Scene::parse(CROWD, Path::new("crowd.toml")).unwrap()
    }

    fn p(sigma: f64, yaw: f64) -> Perturb {
        Perturb {
            position_sigma: sigma,
            yaw_sigma_deg: yaw,
            seed: 7,
            common: false,
        }
    }

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut r = member_rng(1, 0, 1);
        let xs: Vec<f64> = (0..20000).map(|_| normal(&mut r)).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        assert!(m.abs() < 0.03, "mean {m}");
        assert!((v - 1.0).abs() < 0.04, "variance {v}");
    }

    #[test]
    fn wrapping_keeps_yaw_in_range() {
        assert_eq!(wrap_deg(190.0), -170.0);
        assert_eq!(wrap_deg(-190.0), 170.0);
        assert_eq!(wrap_deg(180.0), 180.0);
        assert_eq!(wrap_deg(-180.0), -180.0);
        assert_eq!(wrap_deg(45.0), 45.0);
    }

    #[test]
    fn replicate_zero_is_unperturbed_and_others_are_keyed() {
        let s = crowd();
        assert!(overrides(&s, &p(1.0, 10.0), 3, 0).unwrap().is_empty());
        assert!(overrides(&s, &p(0.0, 0.0), 3, 5).unwrap().is_empty());
        let a = overrides(&s, &p(1.0, 10.0), 0, 1).unwrap();
        assert_eq!(a, overrides(&s, &p(1.0, 10.0), 0, 1).unwrap());
        assert_ne!(a, overrides(&s, &p(1.0, 10.0), 0, 2).unwrap());
        assert_ne!(a, overrides(&s, &p(1.0, 10.0), 1, 1).unwrap());
        let mut other = p(1.0, 10.0);
        other.seed = 8;
        assert_ne!(a, overrides(&s, &other, 0, 1).unwrap());
        // Common random numbers: one draw per replicate, whatever the configuration.
        let mut crn = p(1.0, 10.0);
        crn.common = true;
        assert_eq!(overrides(&s, &crn, 3, 1).unwrap(), a);
        assert_eq!(
            overrides(&s, &crn, 0, 2).unwrap(),
            overrides(&s, &crn, 5, 2).unwrap()
        );
        // Roll and pitch as written; only yaw moves; keys of both agents.
        assert_eq!(a[0].0, "agents.1.position");
        assert_eq!(a[1].0, "agents.1.attitude_deg");
        let att = a[1].1.as_array().unwrap();
        assert_eq!(att[0].as_float(), Some(0.0));
        assert_eq!(att[1].as_float(), Some(5.0));
        assert_ne!(att[2].as_float(), Some(170.0));
        assert_eq!(a[3].0, "agents.2.attitude_deg");
    }

    #[test]
    fn perturbed_starts_stay_inside_and_apart() {
        // Agent 1 sits 1 m from the wall and 2.5 m from agent 2 (r_i + r_j = 2).
        let s = crowd();
        for r in 1..200 {
            let ov = overrides(&s, &p(1.5, 30.0), 0, r).unwrap();
            let m = s
                .with_overrides(&ov)
                .expect("every accepted draw validates");
            for a in &m.agents {
                assert!(
                    (0..3).all(|k| a.position[k] >= 0.0 && a.position[k] <= [40.0, 40.0, 20.0][k])
                );
                assert!(a.attitude[2].abs() <= std::f64::consts::PI);
            }
            assert!(dist(m.agents[0].position, m.agents[1].position) > 2.0);
        }
    }

    #[test]
    fn an_impossible_perturbation_names_the_agent() {
        // With σ = 1e6 m no draw stays inside D: agent 1 is the first to fail.
        let s = crowd();
        assert_eq!(
            overrides(&s, &p(1e6, 0.0), 0, 1).unwrap_err(),
            PerturbError { agent: 1 }
        );
    }
}
