//! Every kernel source (sensing.wgsl and common.wgsl prepended, field bindings
//! generated for 1, 3 and 8 chunks) parses and validates with naga; the WGSL
//! records have the sizes and member offsets of their `#[repr(C)]` twins in
//! `src/field/gpu/layout.rs`. The render shaders (`render3d.wgsl`,
//! `slice.wgsl`) likewise, against `src/viz/render3d/gpu.rs` and
//! `src/viz/gpu_slice.rs`. No GPU needed.

use std::mem::size_of;

use covsim::field::gpu::layout::{
    AgentRec, BallRec, CandRec, GridUniform, ItemParams, ListParams, OrientParams, SensorRec,
    SubStat,
};
use covsim::field::gpu::source::{kernel_source, Kernel};

fn validate(src: &str, what: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{what}: parse error:\n{}", e.emit_to_string(src)));
    let mut v = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    );
    v.validate(&module)
        .unwrap_or_else(|e| panic!("{what}: validation error:\n{}", e.emit_to_string(src)));
    module
}

#[test]
fn every_kernel_parses_and_validates() {
    for k in Kernel::ALL {
        for (chunks, len) in [(1usize, 1_000_000u32), (3, 4096), (8, 1 << 24)] {
            let src = kernel_source(k, chunks, len);
            let what = format!("{} with {chunks} chunks", k.entry());
            let m = validate(&src, &what);
            let ep = m
                .entry_points
                .iter()
                .find(|e| e.name == k.entry())
                .unwrap_or_else(|| panic!("{what}: no entry point {}", k.entry()));
            assert_eq!(ep.stage, naga::ShaderStage::Compute);
            assert_eq!(ep.workgroup_size, [256, 1, 1], "{what}");
            // Exactly the generated field bindings in group 1.
            let field_bindings = m
                .global_variables
                .iter()
                .filter(|(_, g)| {
                    g.binding
                        .as_ref()
                        .is_some_and(|b| b.group == 1 && b.binding > 0)
                })
                .count();
            assert_eq!(field_bindings, chunks, "{what}");
        }
    }
}

#[test]
fn sensing_mirrors_the_rust_module() {
    // Same functions as src/model/sensing.rs (snake_case names), plus the
    // polar-angle helper.
    let m = validate(
        &format!(
            "{}\n{}",
            covsim::field::gpu::source::SENSING_WGSL,
            covsim::field::gpu::source::COMMON_WGSL
        ),
        "sensing + common",
    );
    let names: Vec<&str> = m
        .functions
        .iter()
        .filter_map(|(_, f)| f.name.as_deref())
        .collect();
    for f in [
        "sector_combine",
        "sensing",
        "sensing_grad",
        "penalty",
        "penalty_prime",
        "penalty_second",
    ] {
        assert!(names.contains(&f), "missing WGSL function {f}: {names:?}");
    }
}

#[test]
fn local_terms_mirrors_the_quadrature_module() {
    // The by-parts voxel formula under the names of src/model/quadrature.rs.
    let m = validate(&kernel_source(Kernel::LocalTerms, 1, 1), "local_terms");
    let names: Vec<&str> = m
        .functions
        .iter()
        .filter_map(|(_, f)| f.name.as_deref())
        .collect();
    for f in [
        "central_gradient",
        "by_parts_terms",
        "in_grid_i",
        "offset_to_i",
    ] {
        assert!(names.contains(&f), "missing WGSL function {f}: {names:?}");
    }
    let body = Kernel::LocalTerms.body();
    assert!(body.contains("eq. 15-21 by parts") && body.contains("src/model/quadrature.rs"));
}

/// Size and member offsets of the WGSL struct `name` in `m`.
fn wgsl_layout(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).expect("layout");
    for (h, ty) in m.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                assert_eq!(*span, layouter[h].size, "{name}");
                return (
                    *span,
                    members
                        .iter()
                        .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset))
                        .collect(),
                );
            }
        }
    }
    panic!("no struct {name}");
}

/// A WGSL struct to check: module, name, Rust size, (field, Rust offset).
type Case<'a> = (&'a naga::Module, &'a str, usize, &'a [(&'a str, usize)]);

#[test]
fn records_match_their_rust_twins() {
    let lt = validate(&kernel_source(Kernel::LocalTerms, 1, 1), "local_terms");
    let or = validate(
        &kernel_source(Kernel::OrientationScores, 1, 1),
        "orientation_scores",
    );
    let dep = validate(&kernel_source(Kernel::Deposit, 1, 1), "deposit");
    let cases: [Case; 10] = [
        (
            &lt,
            "Grid",
            size_of::<GridUniform>(),
            &[
                ("n", 0),
                ("side", 12),
                ("m", 16),
                ("h", 32),
                ("c_hi", 36),
                ("c_lo", 40),
                ("c_up", 44),
            ],
        ),
        (
            &lt,
            "Sensor",
            size_of::<SensorRec>(),
            &[
                ("axis", 0),
                ("range", 12),
                ("axis_dtheta", 16),
                ("half_angle", 28),
                ("axis_dpsi", 32),
                ("cos_half", 44),
                ("range_sq_hi", 48),
                ("range_sq_lo", 52),
                ("pitch", 56),
            ],
        ),
        (
            &lt,
            "AgentRec",
            size_of::<AgentRec>(),
            &[
                ("sensor", 0),
                ("anchor", 64),
                ("ball_start", 76),
                ("frac", 80),
                ("ball_count", 92),
                ("b0", 96),
                ("bn", 112),
            ],
        ),
        (
            &lt,
            "BallRec",
            size_of::<BallRec>(),
            &[("anchor", 0), ("r2_hi", 12), ("frac", 16), ("r2_lo", 28)],
        ),
        (
            &lt,
            "SubStat",
            size_of::<SubStat>(),
            &[("e", 0), ("under_q", 4), ("under", 8)],
        ),
        (
            &lt,
            "ItemParams",
            size_of::<ItemParams>(),
            &[
                ("n_items", 0),
                ("wg_per_item", 4),
                ("dt", 8),
                ("quadrature", 12),
            ],
        ),
        (
            &dep,
            "ItemParams",
            size_of::<ItemParams>(),
            &[
                ("n_items", 0),
                ("wg_per_item", 4),
                ("dt", 8),
                ("quadrature", 12),
            ],
        ),
        (
            &validate(&kernel_source(Kernel::ErrorFull, 1, 1), "error_full"),
            "ListParams",
            size_of::<ListParams>(),
            &[
                ("n_list", 0),
                ("use_list", 4),
                ("x_groups", 8),
                ("n_balls", 12),
            ],
        ),
        (
            &or,
            "OrientParams",
            size_of::<OrientParams>(),
            &[
                ("agent", 0),
                ("n_cand", 128),
                ("wg_per_cand", 132),
                ("y_groups", 136),
                ("n_balls", 140),
            ],
        ),
        (&or, "CandRec", size_of::<CandRec>(), &[("axis", 0)]),
    ];
    for (m, name, rust_size, offsets) in cases {
        let (size, members) = wgsl_layout(m, name);
        assert_eq!(size as usize, rust_size, "size of {name}");
        for &(field, off) in offsets {
            let got = members
                .iter()
                .find(|(n, _)| n == field)
                .unwrap_or_else(|| panic!("{name} has no member {field}"));
            assert_eq!(got.1 as usize, off, "offset of {name}.{field}");
        }
    }
    // The Rust side's own offsets (the same table).
    assert_eq!(std::mem::offset_of!(SensorRec, pitch), 56);
    assert_eq!(std::mem::offset_of!(ItemParams, quadrature), 12);
    assert_eq!(std::mem::offset_of!(AgentRec, frac), 80);
    assert_eq!(std::mem::offset_of!(OrientParams, n_balls), 140);
    assert_eq!(std::mem::offset_of!(GridUniform, c_up), 44);
}

#[test]
fn render_shaders_validate_and_match_their_records() {
    use covsim::viz::gpu_slice::{SliceParams, SLICE_WGSL};
    use covsim::viz::render3d::gpu::{SphereRec, ViewUniform, RENDER3D_WGSL};
    use std::mem::offset_of;
    let r3 = validate(RENDER3D_WGSL, "render3d.wgsl");
    let sl = validate(SLICE_WGSL, "slice.wgsl");
    for (m, entry) in [(&r3, "render3d"), (&sl, "slice")] {
        let ep = m
            .entry_points
            .iter()
            .find(|e| e.name == entry)
            .unwrap_or_else(|| panic!("no entry point {entry}"));
        assert_eq!(ep.stage, naga::ShaderStage::Compute);
        assert_eq!(ep.workgroup_size, [8, 8, 1], "{entry}");
    }
    let view: Vec<(&str, usize)> = vec![
        ("eye", offset_of!(ViewUniform, eye)),
        ("f", offset_of!(ViewUniform, f)),
        ("right", offset_of!(ViewUniform, right)),
        ("cx", offset_of!(ViewUniform, cx)),
        ("up", offset_of!(ViewUniform, up)),
        ("cy", offset_of!(ViewUniform, cy)),
        ("fwd", offset_of!(ViewUniform, fwd)),
        ("density", offset_of!(ViewUniform, density)),
        ("box_min", offset_of!(ViewUniform, box_min)),
        ("surface_alpha", offset_of!(ViewUniform, surface_alpha)),
        ("voxel", offset_of!(ViewUniform, voxel)),
        ("n_spheres", offset_of!(ViewUniform, n_spheres)),
        ("n", offset_of!(ViewUniform, n)),
        ("width", offset_of!(ViewUniform, width)),
        ("bricks", offset_of!(ViewUniform, bricks)),
        ("height", offset_of!(ViewUniform, height)),
        ("light", offset_of!(ViewUniform, light)),
        ("vmax_frac", offset_of!(ViewUniform, vmax_frac)),
        ("background", offset_of!(ViewUniform, background)),
    ];
    let sphere: Vec<(&str, usize)> = vec![
        ("centre", offset_of!(SphereRec, centre)),
        ("radius", offset_of!(SphereRec, radius)),
        ("colour", offset_of!(SphereRec, colour)),
    ];
    let params: Vec<(&str, usize)> = vec![
        ("pw", offset_of!(SliceParams, pw)),
        ("ph", offset_of!(SliceParams, ph)),
        ("nu", offset_of!(SliceParams, nu)),
        ("vmax", offset_of!(SliceParams, vmax)),
    ];
    let cases: [Case; 3] = [
        (&r3, "View", size_of::<ViewUniform>(), &view),
        (&r3, "Sphere", size_of::<SphereRec>(), &sphere),
        (&sl, "SliceParams", size_of::<SliceParams>(), &params),
    ];
    for (m, name, rust_size, offsets) in cases {
        let (size, members) = wgsl_layout(m, name);
        assert_eq!(size as usize, rust_size, "size of {name}");
        assert_eq!(members.len(), offsets.len(), "members of {name}");
        for &(field, off) in offsets {
            let got = members
                .iter()
                .find(|(n, _)| n == field)
                .unwrap_or_else(|| panic!("{name} has no member {field}"));
            assert_eq!(got.1 as usize, off, "offset of {name}.{field}");
        }
    }
    // The sizes the shaders see, written out.
    assert_eq!(size_of::<ViewUniform>(), 160);
    assert_eq!(size_of::<SphereRec>(), 32);
    assert_eq!(size_of::<SliceParams>(), 16);
    assert_eq!(covsim::viz::render3d::volume::BRICK, 8);
    assert!(RENDER3D_WGSL.contains("const BRICK: u32 = 8u;"));
}
