//! `Scene::with_overrides` on the shipped scenes (issue 12): the README's
//! example, and the paper's trial one as the control trial with two keys
//! overridden.

use std::path::{Path, PathBuf};

use covsim::scene::overrides::Value;
use covsim::scene::Scene;

fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

#[test]
fn the_readme_override_example_gives_trial_one() {
    // The README's snippet, as written there (but the path).
    fn example() -> Result<(Scene, String), covsim::Error> {
        let control = Scene::load(&scene("paper-control.toml"))?;
        let trial1 = control.with_overrides(&[
            ("agents.1.gamma", Value::Array(vec![Value::Float(1e-4); 5])), // agents count from 1
            ("time.stop_error", Value::Float(1e-3)),
        ])?;
        let text = trial1.to_toml(); // a scene file that parses back to `trial1`
        Ok((trial1, text))
    }
    let (mut t, text) = example().unwrap();
    let mut shipped = Scene::load(&scene("paper-trial1.toml")).unwrap();
    // The same scene as the shipped trial one, but for the file it came from.
    assert_eq!(t.source, scene("paper-control.toml"));
    t.source = PathBuf::new();
    shipped.source = PathBuf::new();
    assert_eq!(t, shipped);
    assert_eq!(t.agents[0].gamma, [1e-4; 5]);
    assert_eq!(t.agents[1].gamma, [0.0; 5]);
    let back = Scene::parse(&text, Path::new("")).unwrap();
    assert_eq!(back, t);
    assert_eq!(
        covsim::sim::checkpoint::scene_fingerprint(&back),
        covsim::sim::checkpoint::scene_fingerprint(&shipped)
    );
}

#[test]
fn override_errors_name_the_scene_and_the_key() {
    let control = Scene::load(&scene("paper-control.toml")).unwrap();
    let e = control
        .with_overrides(&[("agents.4.gamma", Value::Float(0.0))])
        .unwrap_err();
    assert!(e.is_input());
    assert_eq!(
        e.to_string(),
        format!(
            "{}: agents.4.gamma: `agents` has 3 element(s), numbered from 1; there is no 4",
            scene("paper-control.toml").display()
        )
    );
    let e = control
        .with_overrides(&[("planner.theta_max_deg", Value::Float(95.0))])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(": planner.theta_max_deg: must be in (0, 90) degrees, got 95 (set to 95.0)"),
        "{e}"
    );
}
