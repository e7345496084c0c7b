//! What each kernel binds in group 0 ([`KernelSpec`], kept in sync with
//! the `@group(0)` declarations of its shader) and the layout entries the
//! context builds its bind group layouts from.

use super::layout::{ItemParams, ListParams, OrientParams, VoronoiParams};
use super::source::{Kernel, Variant};

/// What a kernel binds in group 0 besides its parameters (binding 0).
pub(crate) struct KernelSpec {
    /// Size of the uniform parameter struct.
    pub params_size: usize,
    /// Label and read-only flag of storage bindings 1, 2, ….
    pub bufs: &'static [(&'static str, bool)],
}

impl KernelSpec {
    /// The bindings of `kernel` in `variant` (keep in sync with the
    /// `@group(0)` declarations of its shader).
    pub fn of(kernel: Kernel, variant: Variant) -> KernelSpec {
        let item = std::mem::size_of::<ItemParams>();
        let list = std::mem::size_of::<ListParams>();
        let occluded = variant == Variant::Occluded;
        match kernel {
            Kernel::LocalTerms if occluded => KernelSpec {
                params_size: item,
                bufs: &[
                    ("local_terms agents", true),
                    ("local_terms balls", true),
                    ("local_terms partials", false),
                    ("local_terms visibility", false),
                ],
            },
            Kernel::OrientationScores if occluded => KernelSpec {
                params_size: std::mem::size_of::<OrientParams>(),
                bufs: &[
                    ("orientation_scores candidates", true),
                    ("orientation_scores balls", true),
                    ("orientation_scores partials", false),
                    ("orientation_scores visibility", false),
                ],
            },
            Kernel::LocalTerms => KernelSpec {
                params_size: item,
                bufs: &[
                    ("local_terms agents", true),
                    ("local_terms balls", true),
                    ("local_terms partials", false),
                ],
            },
            Kernel::Deposit => KernelSpec {
                params_size: item,
                bufs: &[("deposit agents", true)],
            },
            Kernel::ErrorFull => KernelSpec {
                params_size: list,
                bufs: &[("error_full list", true), ("error_full stats", false)],
            },
            Kernel::SubdomainSums => KernelSpec {
                params_size: list,
                bufs: &[
                    ("subdomain_sums list", true),
                    ("subdomain_sums balls", true),
                    ("subdomain_sums stats", false),
                ],
            },
            Kernel::OrientationScores => KernelSpec {
                params_size: std::mem::size_of::<OrientParams>(),
                bufs: &[
                    ("orientation_scores candidates", true),
                    ("orientation_scores balls", true),
                    ("orientation_scores partials", false),
                ],
            },
            Kernel::VoronoiMoments => KernelSpec {
                params_size: std::mem::size_of::<VoronoiParams>(),
                bufs: &[
                    ("voronoi_moments items and candidates", true),
                    ("voronoi_moments sites", true),
                    ("voronoi_moments moments", false),
                ],
            },
        }
    }
}

pub(crate) fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

pub(crate) fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}
