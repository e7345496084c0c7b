//! Slice renders: pixels carry the colormap's colour of the voxel under them,
//! agents and footprints are drawn where they should be, frames, bad input.

use crate::viz_common;

use covsim::output::reader::{read_summary, read_trajectory, GridSummary};
use covsim::viz::colormap::{scaled, viridis};
use covsim::viz::draw::OVERLAY_PALETTE;
use covsim::viz::slice::{extract_slice, layout, render_slice, Axis, SliceAgent, SliceStyle};
use covsim::viz::{render_files, RenderOptions};
use covsim::viz::{write_npy, write_snapshot};
use viz_common::*;

fn grid() -> GridSummary {
    GridSummary {
        min: MIN,
        voxel: VOXEL,
        shape: SHAPE,
    }
}

fn args(dir: &std::path::Path, axis: Axis, at: f64) -> RenderOptions {
    RenderOptions {
        axis: Some(axis),
        at: Some(at),
        ..RenderOptions::new(dir)
    }
}

fn px(img: &image::RgbaImage, p: (u32, u32)) -> [u8; 3] {
    let c = img.get_pixel(p.0, p.1).0;
    [c[0], c[1], c[2]]
}

#[test]
fn nearest_voxel_layer() {
    let f = field();
    let s = extract_slice(&f, &grid(), Axis::Z, 10.9).unwrap();
    assert_eq!((s.index, s.coord, s.nu, s.nv), (5, 11.0, 20, 20));
    let s = extract_slice(&f, &grid(), Axis::Z, 20.0).unwrap();
    assert_eq!(s.index, 9, "the top face belongs to the last layer");
    let s = extract_slice(&f, &grid(), Axis::X, 7.0).unwrap();
    assert_eq!((s.index, s.nu, s.nv, s.min_uv), (3, 20, 10, [0.0, 0.0]));
    // Values: x-slice at i = 3 shows (j, k) with j fastest.
    let [_, ny, nx] = SHAPE;
    assert_eq!(s.at(7, 4), f[(4 * ny + 7) * nx + 3]);
    let e = extract_slice(&f, &grid(), Axis::Y, 40.5).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("--at"), "{e}");
}

#[test]
fn pixel_at_known_voxel_has_the_colormap_colour() {
    let f = field();
    let slice = extract_slice(&f, &grid(), Axis::Z, 10.9).unwrap();
    let opts = SliceStyle {
        vmax: 2.0 * TARGET,
        target: TARGET,
        time: Some(100.0),
        ..Default::default()
    };
    let out = render_slice(&slice, &[], &opts).unwrap();
    assert_eq!(out.image.dimensions(), (1200, 800));
    let lay = out.layout;
    // Block of Q = 0.25 at x, y ∈ [4, 10): its centre (7, 7).
    let p = lay.pixel_of(7.0, 7.0).unwrap();
    assert_eq!(px(&out.image, p), scaled(0.25, 1.0));
    assert_eq!(px(&out.image, p), viridis(0.25));
    // Q = 0.75 block at x ∈ [28, 34), y ∈ [4, 10).
    let p = lay.pixel_of(31.0, 7.0).unwrap();
    assert_eq!(px(&out.image, p), viridis(0.75));
    // Every pixel of the plot shows the voxel under its centre.
    let [x0, y0, w, h] = lay.plot;
    for py in (y0 + 2..y0 + h - 2).step_by(7) {
        for pxl in (x0 + 2..x0 + w - 2).step_by(7) {
            let (u, v) = lay.world_of(pxl, py);
            let (i, j) = ((u / VOXEL) as usize, (v / VOXEL) as usize);
            let q = slice.at(i, j) as f64;
            assert_eq!(
                px(&out.image, (pxl, py)),
                viridis(q),
                "pixel ({pxl}, {py}) at ({u}, {v})"
            );
        }
    }
    // Equal scale on both axes.
    let su = (lay.u_range.1 - lay.u_range.0) / w as f64;
    let sv = (lay.v_range.1 - lay.v_range.0) / h as f64;
    assert!((su - sv).abs() / su < 0.01, "{su} vs {sv}");
    // The colour bar: top is vmax, bottom 0; C* mid-way.
    let [bx, by, bw, bh] = lay.colorbar;
    assert_eq!(px(&out.image, (bx + bw / 2, by + 1)), viridis(1.0));
    assert_eq!(px(&out.image, (bx + bw / 2, by + bh - 1)), viridis(0.0));
    let row = bh / 4;
    let q = 1.0 - (row as f64 + 0.5) / bh as f64;
    assert_eq!(
        px(&out.image, (bx + 3, by + row)),
        viridis(q),
        "upper quarter of the bar"
    );
    assert!(distinct_colors(&out.image) > 100);
}

#[test]
fn agents_and_footprints() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let summary = read_summary(dir.path()).unwrap();
    let traj = read_trajectory(dir.path()).unwrap();
    let agents = covsim::viz::frames::agents_at(&summary, &traj, None).unwrap();
    assert_eq!(agents.len(), 3);
    assert_eq!(agents[0].p, [28.0, 20.0, 10.0]);
    let f = field();
    let opts = SliceStyle {
        vmax: 1.0,
        target: TARGET,
        ..Default::default()
    };
    // Plane z = 3 m: only agent 2 (z = 6) is within R = 6.
    let s3 = extract_slice(&f, &grid(), Axis::Z, 3.0).unwrap();
    assert_eq!(
        render_slice(&s3, &agents, &opts).unwrap().drawn_agents,
        vec![2]
    );
    // Plane z = 11 m: all three.
    let s = extract_slice(&f, &grid(), Axis::Z, 10.9).unwrap();
    let out = render_slice(&s, &agents, &opts).unwrap();
    assert_eq!(out.drawn_agents, vec![1, 2, 3]);
    let tmp = tempfile::tempdir().unwrap();
    let kept = tmp.path().join("agents.png");
    out.image.save(&kept).unwrap();
    keep(&kept, "render_agents.png");
    let lay = out.layout;
    let red = [
        OVERLAY_PALETTE[0].0,
        OVERLAY_PALETTE[0].1,
        OVERLAY_PALETTE[0].2,
    ];
    // Agent 1 at (28, 20, 10) looks along +x with α = 90°: in the plane z = 11
    // its footprint is {(x−28)² + (y−20)² < 35, x > 28}. Its arc at 45°:
    let r = 35f64.sqrt();
    let arc = (28.0 + r * 0.5f64.sqrt(), 20.0 + r * 0.5f64.sqrt());
    let (cx, cy) = lay.pixel_of(arc.0, arc.1).unwrap();
    let mut found = false;
    for dy in -3i32..=3 {
        for dx in -3i32..=3 {
            if px(
                &out.image,
                ((cx as i32 + dx) as u32, (cy as i32 + dy) as u32),
            ) == red
            {
                found = true;
            }
        }
    }
    assert!(found, "agent 1's outline near {arc:?}");
    // Well inside the footprint the field shows through (no fill).
    let p = lay.pixel_of(31.0, 23.0).unwrap();
    assert_eq!(px(&out.image, p), viridis(s.at(15, 11) as f64));
    // Behind the camera (x < 28) there is no outline at the same radius.
    let (bx, by) = lay
        .pixel_of(28.0 - r * 0.5f64.sqrt(), 20.0 + r * 0.5f64.sqrt())
        .unwrap();
    for dy in -3i32..=3 {
        for dx in -3i32..=3 {
            assert_ne!(
                px(
                    &out.image,
                    ((bx as i32 + dx) as u32, (by as i32 + dy) as u32)
                ),
                red
            );
        }
    }
    // The marker sits on the agent.
    let m = lay.pixel_of(28.0, 20.0).unwrap();
    assert_eq!(px(&out.image, (m.0 - 3, m.1 + 3)), red);
}

#[test]
fn render_command_writes_the_png() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let files = render_files(&args(dir.path(), Axis::Z, 10.9)).unwrap();
    assert_eq!(files, vec![dir.path().join("slice_z_10.9.png")]);
    let img = load_png(&files[0]);
    assert_eq!(img.dimensions(), (1200, 800));
    assert!(distinct_colors(&img) > 100);
    // Same layout as the pure function: the block's centre has its colour.
    let s = extract_slice(&field(), &grid(), Axis::Z, 10.9).unwrap();
    let lay = layout(&s, 1200, 800);
    assert_eq!(
        px(&img, lay.pixel_of(7.0, 7.0).unwrap()),
        viridis(0.25 / (2.0 * TARGET))
    );

    // A side slice with an explicit size and vmax.
    let mut a = args(dir.path(), Axis::Y, 7.0);
    a.size = "800x500".into();
    a.vmax = Some(0.5);
    a.out = Some(dir.path().join("side.png"));
    let files = render_files(&a).unwrap();
    let img = load_png(&files[0]);
    keep(&files[0], "render_side.png");
    assert_eq!(img.dimensions(), (800, 500));
    let s = extract_slice(&field(), &grid(), Axis::Y, 7.0).unwrap();
    let lay = layout(&s, 800, 500);
    // y-slice through the block: Q = 0.25 → 0.25 / 0.5 on the scale.
    assert_eq!(px(&img, lay.pixel_of(7.0, 11.0).unwrap()), viridis(0.5));
}

#[test]
fn frames_from_snapshots() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let f = field();
    for (k, t) in [0.0, 50.0, 100.0].iter().enumerate() {
        let g: Vec<f32> = f.iter().map(|v| v * k as f32 / 2.0).collect();
        write_snapshot(dir.path(), *t, &g, SHAPE).unwrap();
    }
    assert!(dir.path().join("snapshots/field_t00000050.0.npy").is_file());
    let mut a = args(dir.path(), Axis::Z, 10.0);
    a.frames = true;
    let files = render_files(&a).unwrap();
    assert_eq!(files.len(), 3);
    for (k, p) in files.iter().enumerate() {
        assert_eq!(p, &dir.path().join(format!("frames/frame_{k:04}.png")));
    }
    let s = extract_slice(&f, &grid(), Axis::Z, 10.0).unwrap();
    let lay = layout(&s, 1200, 800);
    let p = lay.pixel_of(7.0, 7.0).unwrap();
    // Frame k shows the block at 0.25 · k/2 on a 0 … 1 scale.
    for (k, file) in files.iter().enumerate() {
        let img = load_png(file);
        assert_eq!(px(&img, p), viridis(0.25 * k as f64 / 2.0), "frame {k}");
    }
}

#[test]
fn bad_run_directories_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    // Missing directory.
    let e = render_files(&args(&dir.path().join("nope"), Axis::Z, 5.0)).unwrap_err();
    assert!(e.is_input(), "{e}");
    // Missing field.npy.
    write_run(dir.path());
    std::fs::remove_file(dir.path().join("field.npy")).unwrap();
    let e = render_files(&args(dir.path(), Axis::Z, 5.0)).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("field.npy"), "{e}");
    // field.npy of the wrong shape.
    write_npy(&dir.path().join("field.npy"), &[0.0; 24], [2, 3, 4]).unwrap();
    let e = render_files(&args(dir.path(), Axis::Z, 5.0)).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("shape"), "{e}");
    // Not an npy at all.
    std::fs::write(dir.path().join("field.npy"), b"hello").unwrap();
    let e = render_files(&args(dir.path(), Axis::Z, 5.0)).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("field.npy"), "{e}");
    // summary.json without the grid.
    write_run(dir.path());
    let s = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&s).unwrap();
    v.as_object_mut().unwrap().remove("grid");
    std::fs::write(dir.path().join("summary.json"), v.to_string()).unwrap();
    let e = render_files(&args(dir.path(), Axis::Z, 5.0)).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("grid"), "{e}");
    // --frames without snapshots.
    write_run(dir.path());
    let mut a = args(dir.path(), Axis::Z, 5.0);
    a.frames = true;
    let e = render_files(&a).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("snapshots"), "{e}");
    // --at outside, bad --size.
    let e = render_files(&args(dir.path(), Axis::Z, -1.0)).unwrap_err();
    assert!(e.is_input(), "{e}");
    let mut a = args(dir.path(), Axis::Z, 5.0);
    a.size = "big".into();
    assert!(render_files(&a).unwrap_err().is_input());
}

#[test]
fn render_is_deterministic() {
    let f = field();
    let s = extract_slice(&f, &grid(), Axis::X, 20.0).unwrap();
    let ag = SliceAgent {
        number: 1,
        p: [19.0, 20.0, 10.0],
        theta: 0.3,
        psi: 0.0,
        range: RANGE,
        half_angle: 1.0,
        body_radius: BODY,
        mode: None,
    };
    let o = SliceStyle::default();
    let a = render_slice(&s, std::slice::from_ref(&ag), &o).unwrap();
    let b = render_slice(&s, &[ag], &o).unwrap();
    assert_eq!(a.image, b.image);
    assert_eq!(a.drawn_agents, vec![1]);
}
