//! covsim's integration tests, one binary (`autotests = false` in
//! Cargo.toml): every file of `tests/` is a module here, so the suite links
//! the library and wgpu once instead of once per file. Run one file's tests
//! with `cargo test --release --test all FILE::` (for example
//! `cargo test --release --test all end_to_end::`). A new test file must be
//! listed below: `every_test_file_is_a_module` fails otherwise.

// Helpers shared by several test files.
mod common;
mod continuum;
mod trust_util;
mod viz_common;
mod vti_reader;

mod architecture;
mod baselines_obstacles;
mod calibration_levels;
mod controllers;
mod deposit;
mod end_to_end;
mod ensemble;
mod fault_corpus;
mod fault_signals;
mod gpu_batch;
mod gpu_context;
mod gpu_end_to_end;
mod gpu_loop_budget;
mod gpu_occlusion;
mod gpu_occlusion_batch;
mod gpu_parity;
mod gpu_timing;
mod hostile_bytes;
mod hostile_obstacles;
mod hostile_scenes;
mod hover;
mod lawnmower;
mod layers;
mod lloyd;
mod local_terms;
mod mode_trace;
mod navigation;
mod obstacles;
mod occlusion;
mod occlusion_convergence;
mod quadrature;
mod run_lock;
mod scene_overrides;
mod sensing_derivatives;
mod shaders_validate;
mod sim_image;
mod simulation;
mod slurm;
mod sweep;
mod sweep_design;
mod sweep_gpu;
mod trust_determinism;
mod trust_device;
mod trust_numeric;
mod trust_resume;
mod viz_cli;
mod viz_gpu_slice;
mod viz_obstacles;
mod viz_plots;
mod viz_render;
mod viz_render3d;
mod viz_render3d_cli;
mod viz_vti;

/// Every `tests/*.rs` is a module of this binary, so no test file is
/// silently left out of the suite (cargo builds only what is listed).
#[test]
fn every_test_file_is_a_module() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests");
    let me = std::fs::read_to_string(dir.join("all.rs")).unwrap();
    let mut missing = Vec::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let Some(stem) = p.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        let listed = me.contains(&format!("\nmod {stem};\n"));
        if p.extension().is_some_and(|x| x == "rs") && stem != "all" && !listed {
            missing.push(stem.to_string());
        }
    }
    assert!(
        missing.is_empty(),
        "tests/all.rs does not list: {missing:?}"
    );
}
