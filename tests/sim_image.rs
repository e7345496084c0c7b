//! A simulation's image (`sim::checkpoint::image`, Python's pickle) goes on
//! bit for bit where the original stands, decided (with an overridden
//! command) or not, and refuses bytes that are not an image.

use std::path::Path;

use covsim::field::{open_backend, BackendKind};
use covsim::model::kinematics::Command;
use covsim::scene::Scene;
use covsim::sim::checkpoint::image::SimImage;
use covsim::sim::simulation::Simulation;

fn quick() -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/quick.toml")).unwrap()
}

fn open(sc: &Scene) -> Simulation<'static> {
    let f = open_backend(
        BackendKind::Cpu,
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        None,
    )
    .unwrap();
    Simulation::new(sc.clone(), f).unwrap()
}

fn copy(sim: &mut Simulation<'static>) -> Simulation<'static> {
    let name = Path::new("<test>");
    let img = SimImage::from_bytes(
        &sim.image("quick".into(), 1.0, 0.0).unwrap().to_bytes(),
        name,
    )
    .unwrap();
    let sc = sim.scene().clone();
    let f = open_backend(
        BackendKind::Cpu,
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        Some(img.checkpoint.field.clone()),
    )
    .unwrap();
    Simulation::restore(sc, f, &img, name).unwrap()
}

fn same(a: &mut Simulation, b: &mut Simulation) {
    let (x, y) = (a.state(), b.state());
    // Every field but the generator's buffer, which its position stands for.
    assert_eq!(format!("{:?}", x.agents), format!("{:?}", y.agents));
    assert_eq!(format!("{:?}", x.monitors), format!("{:?}", y.monitors));
    assert_eq!(format!("{:?}", x.milestones), format!("{:?}", y.milestones));
    assert_eq!(
        (x.t, x.steps, x.e0.to_bits(), x.error.to_bits()),
        (y.t, y.steps, y.e0.to_bits(), y.error.to_bits())
    );
    assert_eq!(x.rng.get_word_pos(), y.rng.get_word_pos());
    assert_eq!(x.rng.get_seed(), y.rng.get_seed());
    assert_eq!(a.stop_reason(), b.stop_reason());
    let (qa, qb) = (a.read_field().unwrap(), b.read_field().unwrap());
    assert!(qa.iter().zip(&qb).all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn a_restored_image_steps_on_bit_for_bit() {
    let sc = quick();
    let mut a = open(&sc);
    for _ in 0..150 {
        a.step().unwrap();
    }
    // Between two steps (not decided).
    let mut b = copy(&mut a);
    same(&mut a, &mut b);
    // Decided, with an external command that a fresh decision would not give.
    a.decide().unwrap();
    let cmd = Command {
        lin: [1.5, -0.25, 0.5],
        rates: [0.0, 0.1, -0.2],
    };
    a.override_command(1, cmd).unwrap();
    let mut c = copy(&mut a);
    same(&mut a, &mut c);
    a.advance().unwrap();
    c.advance().unwrap();
    // The deposit of the decided instant adds the same bits.
    same(&mut a, &mut c);
    for _ in 0..200 {
        a.step().unwrap();
        c.step().unwrap();
    }
    same(&mut a, &mut c);
    assert!(a.error_norm() < 1.0);
}

#[test]
fn bytes_that_are_not_an_image_are_input_errors() {
    let name = Path::new("<test>");
    for bad in [
        &b""[..],
        b"COVSIMIM\x05\0\0\0\0\0\0\0abc",
        b"COVSIMCK0123456789abcdef",
    ] {
        let e = SimImage::from_bytes(bad, name).unwrap_err();
        assert!(matches!(e, covsim::Error::Input { .. }), "{e}");
    }
    let sc = quick();
    let mut a = open(&sc);
    a.decide().unwrap();
    let mut bytes = a.image("q".into(), 1.0, 0.0).unwrap().to_bytes();
    bytes.push(0);
    assert!(SimImage::from_bytes(&bytes, name).is_err());
    bytes.truncate(bytes.len() - 3);
    assert!(SimImage::from_bytes(&bytes, name).is_err());
}
