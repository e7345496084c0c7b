//! Kernel sources: `shaders/sensing.wgsl` and `shaders/common.wgsl` prepended to
//! every kernel, with the field bindings generated for the chunk count.
//!
//! Each kernel comes in two [`Variant`]s: the open box's, and that of a field
//! with obstacles (docs/model.md §12), which also binds the solid and active
//! masks and prepends `shaders/visibility.wgsl` (the DDA). A kernel file marks
//! the lines of one variant only with `//#if occluded`, `//#else` and
//! `//#endif` on lines of their own (not nested); [`variant_text`] keeps
//! those of the variant asked for. The open variant is thus exactly the
//! kernel without the obstacles' lines, so a field without obstacles runs
//! the kernels it ran before they existed (the same bits, the same speed).
//!
//! The field `Q` lives in `K` storage buffers ("chunks") of a whole number of
//! z-slabs each, bound at `@group(1) @binding(1..=K)`, so that a grid larger
//! than the adapter's `max_storage_buffer_binding_size` still fits. Kernels
//! read and write it only through the generated `q_load(i)` / `q_store(i, v)`
//! (global voxel index `i`).

/// `S` and its derivatives (eq. 3–5), mirrored from `src/model/sensing.rs`.
pub const SENSING_WGSL: &str = include_str!("../../../shaders/sensing.wgsl");
/// Grid uniform, records, coverage penalty and voxel helpers.
pub const COMMON_WGSL: &str = include_str!("../../../shaders/common.wgsl");
/// `V` by the exact integer DDA and the masks' accessors (the occluded variant).
pub const VISIBILITY_WGSL: &str = include_str!("../../../shaders/visibility.wgsl");

/// Which kernels a field runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Variant {
    /// The open box: no obstacles, no region of interest.
    Open,
    /// A field with a `Clutter` (obstacles and/or a region of interest):
    /// `V` and the active mask in every kernel (docs/model.md §12).
    Occluded,
}

impl Variant {
    /// The variant of a field with (`true`) or without a clutter.
    pub fn of(occluded: bool) -> Variant {
        if occluded {
            Variant::Occluded
        } else {
            Variant::Open
        }
    }

    /// Storage buffers the kernels of this variant bind besides the field
    /// chunks, at most: `local_terms`' records, balls and partials, and in
    /// the occluded variant its table of `V` and the two masks.
    pub fn storage_buffers(self) -> u32 {
        match self {
            Variant::Open => 3,
            Variant::Occluded => 6,
        }
    }

    /// Bindings of the field's bind group besides its uniform and chunks:
    /// the solid and active masks of the occluded variant.
    pub fn mask_bindings(self) -> u32 {
        match self {
            Variant::Open => 0,
            Variant::Occluded => 2,
        }
    }
}

/// The lines of `src` for `variant`: those between `//#if occluded` and
/// `//#else` (or `//#endif`) only in the occluded variant, those between
/// `//#else` and `//#endif` only in the open one, every other line in both.
pub fn variant_text(src: &str, variant: Variant) -> String {
    #[derive(PartialEq)]
    enum At {
        Both,
        Occluded,
        Open,
    }
    let mut at = At::Both;
    let mut out = String::with_capacity(src.len());
    for line in src.split_inclusive('\n') {
        match line.trim() {
            "//#if occluded" => {
                assert!(at == At::Both, "nested //#if occluded");
                at = At::Occluded;
            }
            "//#else" => {
                assert!(at == At::Occluded, "//#else outside //#if occluded");
                at = At::Open;
            }
            "//#endif" => {
                assert!(at != At::Both, "//#endif outside //#if occluded");
                at = At::Both;
            }
            _ => {
                let keep = match at {
                    At::Both => true,
                    At::Occluded => variant == Variant::Occluded,
                    At::Open => variant == Variant::Open,
                };
                if keep {
                    out.push_str(line);
                }
            }
        }
    }
    assert!(at == At::Both, "//#if occluded without //#endif");
    out
}

/// The compute kernels, twins of the CPU functions of the same names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Per-agent reductions of eq. 12, 15–21 with augmentation, under either
    /// quadrature (`model::quadrature`; midpoint or by parts with the ghost layer).
    LocalTerms,
    /// `Q ← Q + dt Σ S` (eq. 6).
    Deposit,
    /// Per-subdomain error and coverage sums (eq. 8, 29), without balls.
    ErrorFull,
    /// Per-subdomain coverage sums with augmentation balls (eq. 29).
    SubdomainSums,
    /// Eq. 32's objective for a batch of candidate orientations.
    OrientationScores,
    /// Lloyd's voxel assignment and the moments of each cell (docs/model.md §14.4).
    VoronoiMoments,
}

impl Kernel {
    /// Every kernel.
    pub const ALL: [Kernel; 6] = [
        Kernel::LocalTerms,
        Kernel::Deposit,
        Kernel::ErrorFull,
        Kernel::SubdomainSums,
        Kernel::OrientationScores,
        Kernel::VoronoiMoments,
    ];

    /// Its position in [`Kernel::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The entry point (the name of the CPU twin).
    pub fn entry(self) -> &'static str {
        match self {
            Kernel::LocalTerms => "local_terms",
            Kernel::Deposit => "deposit",
            Kernel::ErrorFull => "error_full",
            Kernel::SubdomainSums => "subdomain_sums",
            Kernel::OrientationScores => "orientation_scores",
            Kernel::VoronoiMoments => "voronoi_moments",
        }
    }

    /// The entry point of the occluded variant that fills the kernel's
    /// table of `V` (in the same module, with the same bindings), if any.
    pub fn sight_entry(self) -> Option<&'static str> {
        match self {
            Kernel::LocalTerms => Some("local_terms_visibility"),
            Kernel::OrientationScores => Some("orientation_scores_visibility"),
            _ => None,
        }
    }

    /// The kernel's own source file in `shaders/`, both variants.
    pub fn body(self) -> &'static str {
        match self {
            Kernel::LocalTerms => include_str!("../../../shaders/local_terms.wgsl"),
            Kernel::Deposit => include_str!("../../../shaders/deposit.wgsl"),
            Kernel::ErrorFull => include_str!("../../../shaders/error_full.wgsl"),
            Kernel::SubdomainSums => include_str!("../../../shaders/subdomain_sums.wgsl"),
            Kernel::OrientationScores => include_str!("../../../shaders/orientation_scores.wgsl"),
            Kernel::VoronoiMoments => include_str!("../../../shaders/voronoi_moments.wgsl"),
        }
    }
}

/// The field bindings and accessors for `chunks` buffers of `chunk_len` voxels
/// each (the last may be shorter).
pub fn field_bindings(chunks: usize, chunk_len: u32) -> String {
    use std::fmt::Write;
    assert!(chunks >= 1, "the field needs at least one chunk");
    let mut s =
        String::from("// Generated by src/field/gpu/source.rs: the field Q in chunk buffers.\n");
    for c in 0..chunks {
        let _ = writeln!(
            s,
            "@group(1) @binding({}) var<storage, read_write> q_chunk{c}: array<f32>;",
            c + 1
        );
    }
    if chunks == 1 {
        s.push_str(
            "fn q_load(i: u32) -> f32 {\n    return q_chunk0[i];\n}\n\
             fn q_store(i: u32, v: f32) {\n    q_chunk0[i] = v;\n}\n",
        );
        return s;
    }
    let _ = writeln!(s, "const CHUNK_LEN: u32 = {chunk_len}u;");
    s.push_str(
        "fn q_load(i: u32) -> f32 {\n    let c = i / CHUNK_LEN;\n    let j = i - c * CHUNK_LEN;\n    var v = 0.0;\n    switch c {\n",
    );
    for c in 1..chunks {
        let _ = writeln!(s, "        case {c}u: {{ v = q_chunk{c}[j]; }}");
    }
    s.push_str("        default: { v = q_chunk0[j]; }\n    }\n    return v;\n}\n");
    s.push_str(
        "fn q_store(i: u32, v: f32) {\n    let c = i / CHUNK_LEN;\n    let j = i - c * CHUNK_LEN;\n    switch c {\n",
    );
    for c in 1..chunks {
        let _ = writeln!(s, "        case {c}u: {{ q_chunk{c}[j] = v; }}");
    }
    s.push_str("        default: { q_chunk0[j] = v; }\n    }\n}\n");
    s
}

/// The bindings of the solid and active masks (`VoxelMask::words_u32`) of
/// a field with obstacles, after its `chunks` chunk bindings in group 1.
pub fn mask_bindings(chunks: usize) -> String {
    format!(
        "// Generated by src/field/gpu/source.rs: the solid and active masks.\n\
         @group(1) @binding({}) var<storage, read> solid_bits: array<u32>;\n\
         @group(1) @binding({}) var<storage, read> active_bits: array<u32>;\n",
        chunks + 1,
        chunks + 2
    )
}

/// The full WGSL source of `kernel` for a field in `chunks` buffers of
/// `chunk_len` voxels: sensing.wgsl, common.wgsl, the field bindings, the
/// kernel (the open variant).
pub fn kernel_source(kernel: Kernel, chunks: usize, chunk_len: u32) -> String {
    variant_source(kernel, chunks, chunk_len, Variant::Open)
}

/// [`kernel_source`] of `variant`: the occluded one adds the masks'
/// bindings and visibility.wgsl after the field bindings.
pub fn variant_source(kernel: Kernel, chunks: usize, chunk_len: u32, variant: Variant) -> String {
    let body = variant_text(kernel.body(), variant);
    match variant {
        Variant::Open => format!(
            "{SENSING_WGSL}\n{COMMON_WGSL}\n{}\n{body}",
            field_bindings(chunks, chunk_len),
        ),
        Variant::Occluded => format!(
            "{SENSING_WGSL}\n{COMMON_WGSL}\n{}\n{}\n{VISIBILITY_WGSL}\n{body}",
            field_bindings(chunks, chunk_len),
            mask_bindings(chunks),
        ),
    }
}
