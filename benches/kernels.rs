//! Criterion benches of every field kernel on every available backend, with
//! throughput in voxels: `cargo bench --bench kernels`. The local terms run
//! under each quadrature.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use covsim::field::{open_backend, AgentView, BackendKind, Ball, CoverageField, Grid};
use covsim::model::planner::orientation_candidates;
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;

fn sensors() -> Vec<Sensor> {
    (0..3)
        .map(|i| Sensor {
            p: [80.0 + 20.0 * i as f64, 100.3, 50.2],
            theta: 0.2 * i as f64,
            psi: 0.5 - 0.4 * i as f64,
            range: 10.0,
            half_angle: std::f64::consts::FRAC_PI_2,
        })
        .collect()
}

fn backends(grid: &Grid) -> Vec<(&'static str, Box<dyn CoverageField>)> {
    let mut v = Vec::new();
    // A half-covered field, so every branch of the kernels runs.
    let init: Vec<f32> = (0..grid.len())
        .map(|i| {
            if i % 3 == 0 {
                0.6
            } else {
                0.1 * (i % 5) as f32
            }
        })
        .collect();
    for (name, kind) in [("cpu", BackendKind::Cpu), ("gpu", BackendKind::Gpu)] {
        match open_backend(kind, grid.clone(), 0.5, 10, Some(init.clone())) {
            Ok(f) => v.push((name, f)),
            Err(e) => eprintln!("kernels bench: no {name} backend: {e}"),
        }
    }
    v
}

fn kernels(c: &mut Criterion) {
    let grid = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [200, 200, 100],
    };
    let s = sensors();
    let views: Vec<AgentView> = s
        .iter()
        .map(|x| AgentView {
            sensor: *x,
            balls: vec![Ball {
                centre: [x.p[0] + 12.0, x.p[1], x.p[2]],
                radius: 17.0,
            }],
        })
        .collect();
    let footprint_voxels = 3 * 2100; // hemispheres of R = 10 at h = 1
    let cands = orientation_candidates(19, 36, 89f64.to_radians());
    for (name, mut f) in backends(&grid) {
        let mut g = c.benchmark_group(format!("kernels/{name}"));
        g.sample_size(20);
        g.throughput(Throughput::Elements(footprint_voxels));
        for quad in Quadrature::ALL {
            f.set_quadrature(quad);
            g.bench_function(
                BenchmarkId::new(format!("local_terms+deposit/{quad}"), "3 agents R10"),
                |b| {
                    b.iter(|| {
                        f.local_terms(&views).unwrap();
                        f.deposit(&s, 1e-6).unwrap();
                    })
                },
            );
        }
        g.throughput(Throughput::Elements(grid.len() as u64));
        g.bench_function(BenchmarkId::new("subdomain_sums", "4M voxels"), |b| {
            b.iter(|| f.subdomain_sums(&views[0].balls).unwrap())
        });
        g.bench_function(BenchmarkId::new("error_full", "4M voxels"), |b| {
            b.iter(|| f.recompute_error().unwrap())
        });
        g.throughput(Throughput::Elements((cands.len() * 4189) as u64));
        g.bench_function(
            BenchmarkId::new("orientation_scores", "684 candidates"),
            |b| b.iter(|| f.orientation_scores(&s[0], &[], &cands).unwrap()),
        );
        g.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
