//! The 3-D view on a real adapter (lavapipe in CI): pixels where an uncovered
//! block projects are tinted and those of a covered one are not, an agent's
//! sphere appears where its centre projects, frames and GIF frames come in
//! time order, a 256 MB field renders downsampled. Each test says why it
//! skips without an adapter (and fails under `COVSIM_REQUIRE_GPU=1`).

use crate::viz_common;

use covsim::field::gpu::test_adapter_or_skip;
use covsim::viz::render3d::camera::Camera;
use covsim::viz::render3d::gpu::{Rays, Renderer3d, Sphere, VolumeStyle, BACKGROUND};
use covsim::viz::render3d::volume::prepare;
use covsim::viz::render3d::{camera_for, CameraSpec};
use covsim::viz::{animate, render_files, AnimateOptions, RenderOptions, View};
use viz_common::*;

fn renderer() -> Option<Renderer3d> {
    let sel = test_adapter_or_skip()?;
    Some(Renderer3d::new(covsim::viz::gpu::open(&sel).unwrap()).unwrap())
}

/// How far a pixel is from the background (largest channel difference).
fn tint(img: &image::RgbaImage, (x, y, _): (f64, f64, f64)) -> u8 {
    let p = img.get_pixel(x as u32, y as u32).0;
    (0..3).map(|c| p[c].abs_diff(BACKGROUND[c])).max().unwrap()
}

/// A 20 × 20 × 10 field of 2 m voxels, covered (Q = 1 > C* = 0.5) except
/// the voxel boxes in `holes` (`[lo, hi)` per axis, x y z), where Q = 0.
fn field_with(holes: &[([usize; 3], [usize; 3])]) -> Vec<f32> {
    let [nz, ny, nx] = SHAPE;
    let mut f = vec![1.0f32; nz * ny * nx];
    for (lo, hi) in holes {
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    f[(k * ny + j) * nx + i] = 0.0;
                }
            }
        }
    }
    f
}

const SIZE: (u32, u32) = (900, 700);

fn camera() -> Camera {
    let hi = [40.0, 40.0, 20.0];
    camera_for(&CameraSpec::default(), MIN, hi, SIZE).unwrap()
}

#[test]
fn an_uncovered_block_tints_its_pixels_and_a_covered_one_does_not() {
    let Some(mut r) = renderer() else { return };
    // Uncovered: voxels 2..5 × 2..5 × 3..6 (x, y ∈ [4, 10) m, z ∈ [6, 12) m).
    let f = field_with(&[([2, 2, 3], [5, 5, 6])]);
    let vol = prepare(&f, SHAPE, MIN, VOXEL, TARGET, 1 << 20).unwrap();
    assert_eq!(vol.factor, 1);
    let cam = camera();
    let style = VolumeStyle::for_extent([40.0, 40.0, 20.0]);
    let img = r.render(&vol, &cam, &[], &style, SIZE, Rays::Full).unwrap();
    let hole = cam.project([7.0, 7.0, 9.0]).unwrap();
    // The same block of voxels, covered, on the far side: x, y ∈ [30, 36) m.
    let covered = cam.project([33.0, 33.0, 9.0]).unwrap();
    assert!((hole.0 - covered.0).hypot(hole.1 - covered.1) > 100.0);
    assert!(
        tint(&img, hole) > 60,
        "uncovered block not tinted: {:?}",
        img.get_pixel(hole.0 as u32, hole.1 as u32)
    );
    assert_eq!(tint(&img, covered), 0, "covered block tinted");
    // All the pixels the uncovered block's centre region projects to are
    // tinted; the rest of the picture (covered everywhere) is background.
    let mut tinted = 0;
    for p in img.pixels() {
        if p.0[..3] != BACKGROUND {
            tinted += 1;
        }
    }
    let corners: Vec<(f64, f64, f64)> =
        covsim::viz::render3d::camera::box_corners([4.0, 4.0, 6.0], [10.0, 10.0, 12.0])
            .iter()
            .map(|&c| cam.project(c).unwrap())
            .collect();
    let (x0, x1) = corners
        .iter()
        .fold((f64::MAX, f64::MIN), |a, c| (a.0.min(c.0), a.1.max(c.0)));
    let (y0, y1) = corners
        .iter()
        .fold((f64::MAX, f64::MIN), |a, c| (a.0.min(c.1), a.1.max(c.1)));
    let bbox = (x1 - x0) * (y1 - y0);
    assert!(
        tinted > 0 && (tinted as f64) <= bbox + 2.0 * (x1 - x0 + y1 - y0),
        "{tinted} tinted px, the block's box {bbox:.0}"
    );
    for (x, y) in [
        (x0 - 3.0, y0 - 3.0),
        (x1 + 3.0, y1 + 3.0),
        (x0 - 3.0, y1 + 3.0),
    ] {
        assert_eq!(
            tint(&img, (x, y, 0.0)),
            0,
            "outside the block at ({x}, {y})"
        );
    }
}

#[test]
fn a_sphere_appears_where_its_centre_projects() {
    let Some(mut r) = renderer() else { return };
    let vol = prepare(&field_with(&[]), SHAPE, MIN, VOXEL, TARGET, 1 << 20).unwrap();
    let cam = camera();
    let style = VolumeStyle::for_extent([40.0, 40.0, 20.0]);
    let p = [12.0, 25.0, 8.0];
    let red = [228, 26, 28];
    let sphere = Sphere {
        centre: p,
        radius: 1.5,
        colour: red,
    };
    let img = r
        .render(&vol, &cam, &[sphere], &style, SIZE, Rays::Full)
        .unwrap();
    let c = cam.project(p).unwrap();
    let px = img.get_pixel(c.0 as u32, c.1 as u32).0;
    assert!(
        px[0] > 120 && px[0] as u32 > 3 * px[1] as u32 && px[0] as u32 > 3 * px[2] as u32,
        "{px:?}"
    );
    // Its image is a disc of radius about f r / depth.
    let rad = cam.f * 1.5 / c.2;
    let inside = img.get_pixel((c.0 + 0.5 * rad) as u32, c.1 as u32).0;
    assert!(inside[0] as u32 > 2 * inside[1] as u32, "{inside:?}");
    for (dx, dy) in [(1.4 * rad + 2.0, 0.0), (0.0, -1.4 * rad - 2.0)] {
        assert_eq!(tint(&img, (c.0 + dx, c.1 + dy, 0.0)), 0);
    }
    let n_red = img
        .pixels()
        .filter(|q| q.0[0] as u32 > 2 * q.0[1] as u32 + 20)
        .count() as f64;
    let disc = std::f64::consts::PI * rad * rad;
    assert!(
        n_red > 0.6 * disc && n_red < 1.3 * disc,
        "{n_red} red px, disc {disc:.0}"
    );
}

/// A run directory with snapshots at 10, 20, 30 s whose uncovered block
/// shrinks with time (written out of order); the agents are moved 1 km
/// away along x so that only the field is in the picture.
fn run_with_snapshots(dir: &std::path::Path) {
    write_run(dir);
    let tr = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let moved: Vec<String> = tr
        .lines()
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                return l.to_string();
            }
            let mut cols: Vec<String> = l.split(',').map(String::from).collect();
            cols[3] = (cols[3].parse::<f64>().unwrap() + 1000.0).to_string();
            cols.join(",")
        })
        .collect();
    std::fs::write(dir.join("trajectory.csv"), moved.join("\n") + "\n").unwrap();
    for (t, side) in [(30.0, 2usize), (10.0, 6), (20.0, 4)] {
        let f = field_with(&[([4, 4, 2], [4 + side, 4 + side, 2 + side])]);
        covsim::viz::write_snapshot(dir, t, &f, SHAPE).unwrap();
    }
}

fn tinted_count(img: &image::RgbaImage, cam: &Camera) -> usize {
    // Only inside the domain's image, away from the overlay's lines.
    let lo = cam.project([8.0, 8.0, 4.0]).unwrap();
    let hi = cam.project([24.0, 24.0, 16.0]).unwrap();
    let (x0, x1) = (lo.0.min(hi.0) as u32, lo.0.max(hi.0) as u32);
    let (y0, y1) = (lo.1.min(hi.1) as u32 - 40, lo.1.max(hi.1) as u32 + 40);
    let mut n = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y).0;
            // Fog is bluish/purple: blue well above green.
            if p[2] as i32 > p[1] as i32 + 25 {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn frames_and_gif_frames_are_in_time_order() {
    if test_adapter_or_skip().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    run_with_snapshots(&dir);
    let mut args = RenderOptions::new(&dir);
    args.view = View::ThreeD;
    args.frames = true;
    args.size = "900x700".into();
    let files = render_files(&args).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.strip_prefix(&dir).unwrap().display().to_string())
        .collect();
    assert_eq!(
        names,
        [
            "frames3d/frame_0000.png",
            "frames3d/frame_0001.png",
            "frames3d/frame_0002.png"
        ]
    );
    let cam = camera_for(&CameraSpec::default(), MIN, [40.0, 40.0, 20.0], SIZE).unwrap();
    let counts: Vec<usize> = files
        .iter()
        .map(|f| tinted_count(&load_png(f), &cam))
        .collect();
    assert!(
        counts[0] > counts[1] && counts[1] > counts[2] && counts[2] > 0,
        "{counts:?}"
    );
    keep(&files[0], "r3d-frame0.png");

    let gif = dir.join("anim.gif");
    animate(&AnimateOptions {
        run_dir: dir.clone(),
        out: gif.clone(),
        view: View::ThreeD,
        axis: None,
        at: None,
        camera: None,
        vmax: None,
        size: "900x700".into(),
        fps: 5.0,
        gpu: false,
        trail: 300.0,
        rays: Rays::Full,
    })
    .unwrap();
    use image::AnimationDecoder;
    let dec = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&gif).unwrap(),
    ))
    .unwrap();
    let frames: Vec<image::Frame> = dec.into_frames().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 3);
    let gif_counts: Vec<usize> = frames
        .iter()
        .map(|f| tinted_count(f.buffer(), &cam))
        .collect();
    assert!(
        gif_counts[0] > gif_counts[1] && gif_counts[1] > gif_counts[2],
        "{gif_counts:?}"
    );
    let (num, den) = frames[0].delay().numer_denom_ms();
    assert_eq!(num / den, 200, "5 frames per second");
}

#[test]
fn at_time_takes_the_nearest_snapshot_and_the_camera_is_checked() {
    if test_adapter_or_skip().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    run_with_snapshots(&dir);
    let mut args = RenderOptions::new(&dir);
    args.view = View::ThreeD;
    args.size = "900x700".into();
    args.at_time = Some(24.0);
    let files = render_files(&args).unwrap();
    assert_eq!(files, [dir.join("view3d_t20.png")]);
    args.at_time = None;
    args.camera = Some("30,95".into());
    let e = render_files(&args).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("elevation"), "{e}");
    args.camera = Some("30,20,150".into());
    assert_eq!(render_files(&args).unwrap(), [dir.join("view3d.png")]);
}

#[test]
fn a_256_mb_field_renders_downsampled() {
    let Some(mut r) = renderer() else { return };
    // 400³ voxels of 0.5 m (256 MB of f32), covered but one 4 m cube.
    let n = 400usize;
    let mut f = vec![1.0f32; n * n * n];
    for k in 100..108 {
        for j in 100..108 {
            for i in 100..108 {
                f[(k * n + j) * n + i] = 0.0;
            }
        }
    }
    let budget = r.voxel_budget(covsim::viz::frames::MAX_RENDER_VOXELS);
    let vol = prepare(&f, [n, n, n], [0.0; 3], 0.5, 0.5, budget).unwrap();
    drop(f);
    assert!(vol.factor >= 2, "factor {}", vol.factor);
    assert!(vol.levels.len() <= budget);
    let lim = r.context().limits().max_storage_buffer_binding_size;
    assert!((vol.packed_levels().len() * 4) as u64 <= lim / 4);
    let size = (800, 600);
    let cam = camera_for(&CameraSpec::default(), [0.0; 3], [200.0; 3], size).unwrap();
    let style = VolumeStyle::for_extent([200.0; 3]);
    let img = r.render(&vol, &cam, &[], &style, size, Rays::Half).unwrap();
    let c = cam.project([52.0, 52.0, 52.0]).unwrap();
    assert!(
        tint(&img, c) > 40,
        "{:?}",
        img.get_pixel(c.0 as u32, c.1 as u32)
    );
    assert_eq!(tint(&img, cam.project([150.0, 150.0, 150.0]).unwrap()), 0);
}
