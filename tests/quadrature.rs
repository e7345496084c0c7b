mod continuum;
use continuum::*;
use covsim::field::reference::local_terms_reference;
use covsim::field::{AgentView, Grid};
use covsim::model::control::local_command;
use covsim::model::coverage::{local_terms, LocalIntegrals};
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;

const GAINS: [f64; 5] = [0.07, 0.07, 0.07, 0.015, 0.015];
fn cmd(li: &LocalIntegrals, s: &Sensor) -> [f64; 5] {
    let c = local_command(&local_terms(li, [0.0, s.theta, s.psi]), &GAINS);
    [c.lin[0], c.lin[1], c.lin[2], c.rates[1], c.rates[2]]
}
fn prior(x: [f64; 3]) -> f64 {
    0.2 + 0.1 * (0.15 * x[0] + 0.3).sin() * (0.11 * x[1]).cos() + 0.05 * (0.2 * x[2] + 0.1 * x[0]).cos()
}
fn grid(h: f64) -> Grid {
    Grid { min: [0.0; 3], h, n: [(40.0 / h) as usize, (40.0 / h) as usize, (30.0 / h) as usize] }
}
#[test]
fn explore() {
    let sensors = [
        Sensor { p: [20.3, 19.7, 15.2], theta: 0.2, psi: 0.7, range: 10.0, half_angle: std::f64::consts::FRAC_PI_2 },
        Sensor { p: [4.3, 20.1, 15.4], theta: 0.0, psi: std::f64::consts::PI, range: 10.0, half_angle: std::f64::consts::FRAC_PI_2 },
    ];
    for s in &sensors {
        let g0 = grid(1.0);
        let cuts: Vec<f64> = if s.p[0] < 10.0 { vec![(4.3f64/10.0).acos()] } else { vec![] };
        let r1 = continuum_terms(&g0, s, 0.5, &prior, &cuts, [8, 16, 64]);
        let r2 = continuum_terms(&g0, s, 0.5, &prior, &cuts, [12, 20, 128]);
        let (c1, c2) = (cmd(&r1, s), cmd(&r2, s));
        println!("ref {:?}\nref2 {:?}", c1, c2);
        let n = |c: [f64;5]| c.iter().map(|v| v*v).sum::<f64>().sqrt();
        for h in [1.0, 0.5, 0.25] {
            let g = grid(h);
            let q = sample(&g, &prior);
            let v = AgentView { sensor: *s, balls: vec![] };
            for quad in [Quadrature::ByParts, Quadrature::Midpoint] {
                let li = local_terms_reference(&g, &q, 0.5, &v, quad);
                let c = cmd(&li, s);
                let e = n([0,1,2,3,4].map(|k| c[k]-c2[k])) / n(c2);
                println!("h {h} {quad}: {:?} rel err {e:.4}", c);
            }
        }
    }
}
#[test]
fn explore_ref() {
    let s = Sensor { p: [4.3, 20.1, 15.4], theta: 0.0, psi: std::f64::consts::PI, range: 10.0, half_angle: std::f64::consts::FRAC_PI_2 };
    let g0 = grid(1.0);
    for n in [[8,16,48],[8,16,96],[12,20,96],[16,24,128]] {
        let r = continuum_terms(&g0, &s, 0.5, &prior, &[(4.3f64/10.0).acos()], n);
        println!("{n:?} {:?}", r);
    }
}
#[test]
fn explore_gl() {
    for n in [20, 40, 80, 160] {
        let g = gauss_legendre(n);
        let w: f64 = g.iter().map(|p| p.1).sum();
        let x6: f64 = g.iter().map(|p| p.1 * p.0.powi(6)).sum();
        let c: f64 = g.iter().map(|p| p.1 * (3.0*p.0).cos()).sum();
        println!("{n} {w} {} {} {}", x6 - 2.0/7.0, c - 2.0*(3.0f64).sin()/3.0, g.iter().filter(|p| p.0.abs() > 1.0).count());
    }
}
