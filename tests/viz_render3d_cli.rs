//! The render commands as a user runs them, without needing a GPU: with no
//! adapter `--view 3d` says so in one line with the lavapipe hint and exits 1
//! while slices still render on the CPU; bad cameras and containers are exit
//! 2; `.mp4` without ffmpeg is one line and exit 1; a slice GIF has one frame
//! per snapshot.

use crate::viz_common;

use std::process::Command;
use viz_common::*;

fn covsim() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_covsim"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn run_dir() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    write_run(tmp.path());
    for t in [5.0, 15.0, 10.0] {
        covsim::viz::write_snapshot(tmp.path(), t, &field(), SHAPE).unwrap();
    }
    tmp
}

#[test]
fn without_an_adapter_3d_exits_1_with_the_lavapipe_hint_and_slices_still_render() {
    let dir = run_dir();
    let out = covsim()
        .args(["render"])
        .arg(dir.path())
        .args(["--view", "3d"])
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("no adapter") && err.contains("apt-get install mesa-vulkan-drivers"),
        "{err}"
    );
    let out = covsim()
        .args(["render"])
        .arg(dir.path())
        .args(["--axis", "z", "--at", "5"])
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("slice_z_5.png").is_file());
}

#[test]
fn bad_arguments_are_exit_2() {
    let dir = run_dir();
    for args in [
        vec!["--view", "3d", "--camera", "1,2,3,4"],
        vec!["--view", "3d", "--camera", "0,120"],
        vec!["--view", "3d", "--size", "500x300"],
        vec!["--axis", "z"],
        vec!["--view", "3d", "--at-time", "nan"],
    ] {
        let out = covsim()
            .arg("render")
            .arg(dir.path())
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
    let out = covsim()
        .arg("animate")
        .arg(dir.path())
        .args(["--out", "a.avi", "--axis", "z", "--at", "5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn mp4_without_ffmpeg_is_one_line_and_exit_1() {
    let dir = run_dir();
    let empty = tempfile::tempdir().unwrap();
    let out = covsim()
        .arg("animate")
        .arg(dir.path())
        .args(["--axis", "z", "--at", "5", "--out"])
        .arg(dir.path().join("a.mp4"))
        .env("PATH", empty.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("ffmpeg not found") && err.contains(".gif"),
        "{err}"
    );
    assert!(!dir.path().join("a.mp4").exists());
}

#[test]
fn a_slice_gif_has_one_frame_per_snapshot() {
    let dir = run_dir();
    let gif = dir.path().join("slices.gif");
    let out = covsim()
        .arg("animate")
        .arg(dir.path())
        .args(["--axis", "z", "--at", "5", "--size", "600x400", "--out"])
        .arg(&gif)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    use image::AnimationDecoder;
    let dec = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&gif).unwrap(),
    ))
    .unwrap();
    let frames: Vec<image::Frame> = dec.into_frames().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[0].buffer().dimensions(), (600, 400));
    // 8 frames per second by default: 12.5 cs, written as 13 cs.
    let (n, d) = frames[0].delay().numer_denom_ms();
    assert_eq!(n / d, 130);
}
