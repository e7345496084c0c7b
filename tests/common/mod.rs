//! Shared test helpers: every field backend available here, so that tests are
//! written once and run on the CPU and (where an adapter exists) the GPU.
#![allow(dead_code)]

use covsim::field::{open_backend, BackendKind, CoverageField, Grid};

/// Whether `COVSIM_REQUIRE_GPU=1` forbids skipping GPU tests.
pub fn gpu_required() -> bool {
    std::env::var("COVSIM_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// The CPU backend and, when an adapter exists, the GPU backend, with names.
pub fn all_backends(
    grid: &Grid,
    target: f64,
    side: usize,
    initial: Option<Vec<f32>>,
) -> Vec<(String, Box<dyn CoverageField>)> {
    let mut out: Vec<(String, Box<dyn CoverageField>)> = vec![(
        "cpu".into(),
        open_backend(
            BackendKind::Cpu,
            grid.clone(),
            target,
            side,
            initial.clone(),
        )
        .expect("cpu backend"),
    )];
    match open_backend(BackendKind::Gpu, grid.clone(), target, side, initial) {
        Ok(f) => out.push(("gpu".into(), f)),
        Err(e) => {
            assert!(
                !gpu_required(),
                "COVSIM_REQUIRE_GPU=1 but no GPU backend: {e}"
            );
            eprintln!("skipping the GPU backend: {e}");
        }
    }
    out
}

/// Path of a shipped scene.
pub fn scene_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}
