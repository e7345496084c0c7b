//! GPU slices against CPU slices: the same picture within 2/255 per channel
//! on the field area (the CPU draws the rest over both, so it is identical),
//! for several planes, sizes, scales and a field whose values sit on the
//! colour table's boundaries. Skips (saying why) without an adapter.

use crate::viz_common;

use covsim::field::gpu::test_adapter_or_skip;
use covsim::output::reader::{read_summary, read_trajectory, GridSummary};
use covsim::viz::frames::agents_at;
use covsim::viz::gpu_slice::GpuSlicer;
use covsim::viz::slice::{extract_slice, render_slice, Axis, SliceStyle};
use viz_common::*;

fn grid() -> GridSummary {
    GridSummary {
        min: MIN,
        voxel: VOXEL,
        shape: SHAPE,
    }
}

/// Largest channel difference on the plot area and outside it, and how many
/// plot pixels differ at all.
fn compare(a: &image::RgbaImage, b: &image::RgbaImage, plot: [u32; 4]) -> (u8, u8, usize) {
    let [x0, y0, w, h] = plot;
    let (mut inside, mut outside, mut n) = (0u8, 0u8, 0usize);
    for (x, y, p) in a.enumerate_pixels() {
        let q = b.get_pixel(x, y);
        let d = (0..4).map(|c| p.0[c].abs_diff(q.0[c])).max().unwrap();
        if x >= x0 && x < x0 + w && y >= y0 && y < y0 + h {
            inside = inside.max(d);
            n += (d > 0) as usize;
        } else {
            outside = outside.max(d);
        }
    }
    (inside, outside, n)
}

#[test]
fn gpu_and_cpu_slices_agree_within_2_of_255() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let mut gpu = GpuSlicer::new(covsim::viz::gpu::open(&sel).unwrap()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    write_run(tmp.path());
    let summary = read_summary(tmp.path()).unwrap();
    let traj = read_trajectory(tmp.path()).unwrap();
    let agents = agents_at(&summary, &traj, None).unwrap();
    // The synthetic field, and one whose values are k/256 · vmax exactly
    // (every table boundary), where f32 and f64 may round apart.
    let smooth = field();
    let edges: Vec<f32> = (0..smooth.len())
        .map(|i| (i % 300) as f32 / 256.0)
        .collect();
    let mut worst = 0u8;
    let mut differing = 0usize;
    let mut total = 0usize;
    for (f, name) in [(&smooth, "synthetic"), (&edges, "table boundaries")] {
        for (axis, at) in [(Axis::Z, 10.9), (Axis::X, 7.0), (Axis::Y, 33.0)] {
            for (w, h, vmax) in [(1200, 800, 1.0), (777, 555, 0.7), (400, 300, 1.3)] {
                let slice = extract_slice(f, &grid(), axis, at).unwrap();
                let opts = SliceStyle {
                    width: w,
                    height: h,
                    vmax,
                    target: TARGET,
                    time: Some(100.0),
                };
                let cpu = render_slice(&slice, &agents, &opts).unwrap();
                let g = gpu.render(&slice, &agents, &opts).unwrap();
                assert_eq!(g.layout, cpu.layout);
                let (inside, outside, n) = compare(&cpu.image, &g.image, cpu.layout.plot);
                let what = format!("{name}, {axis:?} = {at}, {w}x{h}, vmax {vmax}");
                assert!(inside <= 2, "{what}: field area differs by {inside}/255");
                assert_eq!(
                    outside, 0,
                    "{what}: the CPU's drawing differs outside the field"
                );
                worst = worst.max(inside);
                differing += n;
                total += (cpu.layout.plot[2] * cpu.layout.plot[3]) as usize;
            }
        }
    }
    eprintln!("GPU vs CPU slices: largest difference {worst}/255; {differing} of {total} field pixels differ");
}

#[test]
fn the_gpu_field_area_is_the_cpu_colour_of_each_voxel() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let mut gpu = GpuSlicer::new(covsim::viz::gpu::open(&sel).unwrap()).unwrap();
    let f = field();
    let slice = extract_slice(&f, &grid(), Axis::Z, 10.9).unwrap();
    let lay = covsim::viz::slice::layout(&slice, 1200, 800);
    let px = gpu.field_area(&slice, &lay, 1.0).unwrap();
    let [x0, y0, w, _] = lay.plot;
    // The block of Q = 0.25 at x, y ∈ [4, 10): viridis(0.25) exactly.
    let (x, y) = lay.pixel_of(7.0, 7.0).unwrap();
    let i = 3 * ((y - y0) * w + (x - x0)) as usize;
    assert_eq!(px[i..i + 3], covsim::viz::colormap::viridis(0.25));
}
