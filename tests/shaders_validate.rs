//! Every kernel source (sensing.wgsl and common.wgsl prepended, field bindings
//! generated for 1, 3 and 8 chunks), in both variants (the open box's, and
//! the occluded one with the masks' bindings, visibility.wgsl and the tables
//! of `V`), parses and validates with naga; the WGSL records have the sizes
//! and member offsets of their `#[repr(C)]` twins in
//! `src/field/gpu/layout.rs`, in both variants. The render shaders (`render3d.wgsl`,
//! `slice.wgsl`) likewise, against `src/viz/render3d/gpu.rs` and
//! `src/viz/gpu_slice.rs`. No GPU needed.

use std::mem::size_of;

use covsim::field::gpu::layout::{
    AgentRec, BallRec, CandRec, GridUniform, ItemParams, ListParams, MomentRec, OrientParams,
    SensorRec, SiteRec, SubStat, VoronoiItem, VoronoiParams,
};
use covsim::field::gpu::source::{kernel_source, variant_source, variant_text, Kernel, Variant};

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

const VARIANTS: [Variant; 2] = [Variant::Open, Variant::Occluded];

#[test]
fn every_kernel_parses_and_validates() {
    for k in Kernel::ALL {
        for variant in VARIANTS {
            for (chunks, len) in [(1usize, 1_000_000u32), (3, 4096), (8, 1 << 24)] {
                let src = variant_source(k, chunks, len, variant);
                let what = format!("{} ({variant:?}) with {chunks} chunks", k.entry());
                let m = validate(&src, &what);
                let entries: Vec<&str> = std::iter::once(k.entry())
                    .chain(k.sight_entry().filter(|_| variant == Variant::Occluded))
                    .collect();
                for entry in &entries {
                    let ep = m
                        .entry_points
                        .iter()
                        .find(|e| e.name == *entry)
                        .unwrap_or_else(|| panic!("{what}: no entry point {entry}"));
                    assert_eq!(ep.stage, naga::ShaderStage::Compute);
                    assert_eq!(ep.workgroup_size, [256, 1, 1], "{what}");
                }
                assert_eq!(m.entry_points.len(), entries.len(), "{what}");
                // Exactly the generated field bindings in group 1, and the
                // two masks in the occluded variant.
                let field_bindings = m
                    .global_variables
                    .iter()
                    .filter(|(_, g)| {
                        g.binding
                            .as_ref()
                            .is_some_and(|b| b.group == 1 && b.binding > 0)
                    })
                    .count();
                let masks = variant.mask_bindings() as usize;
                assert_eq!(field_bindings, chunks + masks, "{what}");
                // The table of V at binding 4 of group 0 where there is one.
                let vis = m.global_variables.iter().any(|(_, g)| {
                    g.binding
                        .as_ref()
                        .is_some_and(|b| b.group == 0 && b.binding == 4)
                });
                assert_eq!(vis, entries.len() == 2, "{what}");
                // Storage buffers per stage: at most the variant's count
                // besides the chunks (the store's limit check counts on it).
                let storage = m
                    .global_variables
                    .iter()
                    .filter(|(_, g)| matches!(g.space, naga::AddressSpace::Storage { .. }))
                    .count();
                assert!(
                    storage <= chunks + variant.storage_buffers() as usize,
                    "{what}: {storage} storage buffers"
                );
            }
        }
    }
}

#[test]
fn the_open_variant_holds_none_of_the_obstacles_lines() {
    // A field without obstacles runs the kernels it ran before they existed:
    // no mask, no table, no DDA in its source (the records of common.wgsl
    // carry the fields, unread), and the directives gone.
    // Code without the comments (which may speak of obstacles).
    let code = |src: &str| -> String {
        src.lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .collect::<Vec<_>>()
            .join("\n")
    };
    for k in Kernel::ALL {
        let whole = kernel_source(k, 1, 1);
        assert!(!code(&whole).contains("visible_fixed") && !whole.contains("//#"));
        let open = code(&variant_text(k.body(), Variant::Open));
        for word in [
            "solid_bits",
            "active_bits",
            "visible_fixed",
            "vis_at",
            "SIGHT_",
            "vis[",
        ] {
            assert!(!open.contains(word), "{}: {word}", k.entry());
        }
        let occ = variant_source(k, 1, 1, Variant::Occluded);
        assert!(occ.contains("fn visible_fixed") && !occ.contains("//#"));
        // Every line of the open variant is in the file as written.
        let body = k.body();
        let text = variant_text(body, Variant::Open);
        let mut rest = body.lines();
        for line in text.lines() {
            assert!(
                rest.any(|l| l == line),
                "{}: the open variant reorders {line:?}",
                k.entry()
            );
        }
    }
    let s = "a\n//#if occluded\nb\n//#else\nc\n//#endif\nd\n";
    assert_eq!(variant_text(s, Variant::Open), "a\nc\nd\n");
    assert_eq!(variant_text(s, Variant::Occluded), "a\nb\nd\n");
}

#[test]
fn the_dda_mirrors_the_rust_module() {
    // visible_fixed (traverse and visible_fixed of src/model/visibility.rs),
    // its fixed-point unit and the sight region, in every occluded kernel.
    let m = validate(
        &variant_source(Kernel::Deposit, 1, 1, Variant::Occluded),
        "deposit (occluded)",
    );
    let names: Vec<&str> = m
        .functions
        .iter()
        .filter_map(|(_, f)| f.name.as_deref())
        .collect();
    for f in ["visible_fixed", "solid_at", "active_at", "in_sight_region"] {
        assert!(names.contains(&f), "missing WGSL function {f}: {names:?}");
    }
    let vis = covsim::field::gpu::source::VISIBILITY_WGSL;
    assert!(vis.contains(&format!(
        "const FRAC_BITS: u32 = {}u;",
        covsim::model::visibility::FRAC_BITS
    )));
    assert!(vis.contains("src/model/visibility.rs"));
    use covsim::field::gpu::layout::{SIGHT_NO_TABLE, SIGHT_OPEN};
    assert!(vis.contains(&format!("const SIGHT_OPEN: u32 = 0x{SIGHT_OPEN:08x}u;")));
    assert!(vis.contains(&format!(
        "const SIGHT_NO_TABLE: u32 = 0x{SIGHT_NO_TABLE:08x}u;"
    )));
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
    for variant in VARIANTS {
        records_match_in(variant);
    }
}

fn records_match_in(variant: Variant) {
    let lt = validate(
        &variant_source(Kernel::LocalTerms, 1, 1, variant),
        "local_terms",
    );
    let or = validate(
        &variant_source(Kernel::OrientationScores, 1, 1, variant),
        "orientation_scores",
    );
    let dep = validate(&variant_source(Kernel::Deposit, 1, 1, variant), "deposit");
    let vor = validate(
        &variant_source(Kernel::VoronoiMoments, 1, 1, variant),
        "voronoi_moments",
    );
    let cases: [Case; 14] = [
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
                ("wg", 124),
                ("apex", 128),
                ("vis_at", 140),
                ("sight_r2", 144),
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
                ("vis_wg", 16),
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
                ("vis_wg", 16),
            ],
        ),
        (
            &validate(
                &variant_source(Kernel::ErrorFull, 1, 1, variant),
                "error_full",
            ),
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
                ("n_cand", 160),
                ("wg_per_cand", 164),
                ("y_groups", 168),
                ("n_balls", 172),
                ("vis_wg", 176),
            ],
        ),
        (&or, "CandRec", size_of::<CandRec>(), &[("axis", 0)]),
        (
            &vor,
            "SiteRec",
            size_of::<SiteRec>(),
            &[("anchor", 0), ("near2", 12), ("frac", 16), ("view2", 28)],
        ),
        (
            &vor,
            "VoronoiItem",
            size_of::<VoronoiItem>(),
            &[
                ("sub", 0),
                ("site", 4),
                ("cand_start", 8),
                ("cand_count", 12),
            ],
        ),
        (
            &vor,
            "VoronoiParams",
            size_of::<VoronoiParams>(),
            &[("n_items", 0), ("x_groups", 4), ("serial", 8)],
        ),
        (
            &vor,
            "MomentRec",
            size_of::<MomentRec>(),
            &[
                ("mass", 0),
                ("fx", 4),
                ("near_mass", 16),
                ("nx", 20),
                ("vx", 32),
                ("vz", 40),
                ("nearest_d2", 44),
                ("nearest", 48),
            ],
        ),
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
    assert_eq!(std::mem::offset_of!(OrientParams, n_balls), 172);
    assert_eq!(std::mem::offset_of!(AgentRec, vis_at), 140);
    assert_eq!(std::mem::offset_of!(GridUniform, c_up), 44);
    assert_eq!(std::mem::offset_of!(MomentRec, nearest), 48);
    assert_eq!(std::mem::offset_of!(SiteRec, view2), 28);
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
