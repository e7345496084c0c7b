//! Lloyd's voxel assignment (docs/model.md §14.4): the field backends'
//! `voronoi_moments` against the plain definition
//! (`field::voronoi::voronoi_moments_reference`: every voxel, every site,
//! f64) on small grids, and the whole-cell and limited-range centroids.

use covsim::field::voronoi::voronoi_moments_reference;
use covsim::field::{CoverageField, Grid};
use covsim::model::lloyd::{CellMoments, Site};

/// A 20 × 16 × 12 grid of 1 m voxels in 4-voxel subdomains with a
/// deterministic field: some voxels covered, the rest with need.
fn field() -> (Grid, Vec<f32>) {
    let g = Grid {
        min: [-3.0, 2.0, 0.5],
        h: 1.0,
        n: [20, 16, 12],
    };
    let q = (0..g.len())
        .map(|i| {
            let x = (i as f32 * 0.618_034).fract();
            if x < 0.3 {
                0.6 // covered
            } else {
                x * 0.5
            }
        })
        .collect();
    (g, q)
}

fn sites() -> Vec<Site> {
    vec![
        Site {
            p: [2.3, 5.1, 3.7],
            near: 6.0,
            view: 4.0,
        },
        Site {
            p: [12.7, 14.2, 8.9],
            near: 5.0,
            view: 3.5,
        },
        Site {
            p: [14.1, 4.4, 2.2],
            near: 30.0,
            view: 6.0,
        },
        Site {
            p: [-1.0, 16.0, 11.0],
            near: 4.0,
            view: 4.0,
        },
    ]
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

fn assert_moments(got: &[CellMoments], want: &[CellMoments], whole: bool, tol: f64, what: &str) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let pairs: Vec<(f64, f64, &str)> = [
            (g.near_mass, w.near_mass, "near_mass"),
            (g.near_first[0], w.near_first[0], "near_first.x"),
            (g.near_first[1], w.near_first[1], "near_first.y"),
            (g.near_first[2], w.near_first[2], "near_first.z"),
            (g.view[0], w.view[0], "view.x"),
            (g.view[1], w.view[1], "view.y"),
            (g.view[2], w.view[2], "view.z"),
        ]
        .into_iter()
        .chain(
            [
                (g.mass, w.mass, "mass"),
                (g.first[0], w.first[0], "first.x"),
                (g.first[1], w.first[1], "first.y"),
                (g.first[2], w.first[2], "first.z"),
            ]
            .into_iter()
            .filter(|_| whole),
        )
        .collect();
        for (a, b, name) in pairs {
            assert!(close(a, b, tol), "{what}: site {i} {name}: {a} vs {b}");
        }
        if whole {
            assert_eq!(g.nearest, w.nearest, "{what}: site {i} nearest need");
        } else {
            assert_eq!(g.mass, 0.0, "{what}: limited queries report no cell mass");
            // Within reach: the cell's nearest if that lies within it, else none.
            let s = &sites()[i];
            let within = w.nearest.filter(|x| {
                (0..3).map(|a| (x[a] - s.p[a]).powi(2)).sum::<f64>() <= s.reach().powi(2)
            });
            assert_eq!(
                g.nearest, within,
                "{what}: site {i} nearest need within reach"
            );
        }
    }
}

#[test]
fn cpu_moments_and_centroids_match_the_plain_definition() {
    let (g, q) = field();
    let s = sites();
    let want = voronoi_moments_reference(&g, &q, 0.5, &s);
    assert!(want.iter().all(|m| m.mass > 0.0 && m.near_mass > 0.0));
    let mut f = covsim::field::cpu::CpuField::new(g.clone(), 0.5, 4, Some(q.clone())).unwrap();
    for whole in [true, false] {
        let got = f.voronoi_moments(&s, whole).unwrap();
        assert_moments(&got, &want, whole, 1e-12, "cpu");
    }
    // The centroids, by hand for site 2 (whose 30 m radius holds its whole cell).
    let m = f.voronoi_moments(&s, true).unwrap();
    let c = m[2].centroid().unwrap();
    let n = m[2].near_centroid().unwrap();
    for a in 0..3 {
        assert!(close(c[a], n[a], 1e-12));
        assert!(close(c[a], want[2].first[a] / want[2].mass, 1e-12));
    }
    // The masses add up to the field's whole need.
    let need: f64 = q.iter().map(|&v| (0.5 - v as f64).max(0.0)).sum();
    let total: f64 = m.iter().map(|x| x.mass).sum();
    assert!(close(total, need, 1e-12), "{total} vs {need}");
}

#[test]
fn covered_subdomains_are_skipped_and_an_empty_field_gives_nothing() {
    let (g, mut q) = field();
    // Cover the first half of the grid along z: the need lies above.
    let half = g.n[0] * g.n[1] * 6;
    for v in &mut q[..half] {
        *v = 1.0;
    }
    let s = sites();
    let want = voronoi_moments_reference(&g, &q, 0.5, &s);
    let mut f = covsim::field::cpu::CpuField::new(g.clone(), 0.5, 4, Some(q.clone())).unwrap();
    assert_moments(
        &f.voronoi_moments(&s, true).unwrap(),
        &want,
        true,
        1e-12,
        "half",
    );
    let mut full = covsim::field::cpu::CpuField::new(g, 0.5, 4, Some(vec![1.0; half * 2])).unwrap();
    let m = full.voronoi_moments(&s, true).unwrap();
    assert!(m.iter().all(|x| *x == CellMoments::default()));
}

#[test]
fn among_obstacles_only_active_voxels_are_assigned() {
    // A solid block through the middle and a region that leaves out the top
    // layers: solid and inactive voxels carry no need (docs/model.md §14.4),
    // so the moments are the plain definition's on a field where they are
    // covered.
    use covsim::model::clutter::Clutter;
    use covsim::model::voxel_mask::VoxelMask;
    let (g, q) = field();
    let solid = VoxelMask::from_fn(g.n, |i, j, k| {
        (6..12).contains(&i) && (4..12).contains(&j) && k < 9
    });
    let mut active = solid.complement();
    active.and_not(&VoxelMask::from_fn(g.n, |_, _, k| k >= 10));
    let c = std::sync::Arc::new(Clutter::new(solid.clone(), active.clone()).unwrap());
    let masked: Vec<f32> = (0..g.len())
        .map(|i| if active.get(i) { q[i] } else { 1.0 })
        .collect();
    let s = sites();
    let want = voronoi_moments_reference(&g, &masked, 0.5, &s);
    let open = voronoi_moments_reference(&g, &q, 0.5, &s);
    assert!(
        want.iter().zip(&open).all(|(a, b)| a.mass < b.mass),
        "the clutter removes need from every cell"
    );
    let mut f = covsim::field::cpu::CpuField::new(g.clone(), 0.5, 4, Some(q)).unwrap();
    f.set_clutter(Some(c)).unwrap();
    for whole in [true, false] {
        let got = f.voronoi_moments(&s, whole).unwrap();
        assert_moments(&got, &want, whole, 1e-12, "clutter");
        for m in &got {
            if let Some(x) = m.nearest {
                let v = |a: usize| ((x[a] - g.min[a]) / g.h).floor() as usize;
                assert!(
                    active.get(g.index(v(0), v(1), v(2))),
                    "nearest need {x:?} inactive"
                );
            }
        }
    }
}
