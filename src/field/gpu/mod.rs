//! The GPU backend: WGSL compute kernels (`shaders/`) own the voxel field and
//! every reduction, through wgpu on Vulkan, Metal, DX12 or GL, hardware or
//! software (llvmpipe).
//!
//! Each kernel is the twin of the CPU function of the same name in
//! [`crate::field::cpu`]: `local_terms`, `deposit`, `error_full`,
//! `subdomain_sums`, `orientation_scores`. The field is f32; every sum is
//! reduced per workgroup in f32 and the partials are summed on the host in f64.
//!
//! - [`GpuContext`] ([`context`]): the device, queue, limits, error sink and
//!   compiled kernels, created once and shared by any number of fields; its
//!   [`Recording`] puts the work of several fields into one submission with
//!   one read-back.
//! - [`GpuField`] ([`field`]): one field's buffers and host-side sums, with
//!   each query split into `encode_*` and `collect_*`; [`backend`] implements
//!   [`CoverageField`](crate::field::CoverageField) as a recording of one field.
//! - [`batch`]: many simulations, run as coroutines of one driver thread
//!   per core, served by one thread that puts all their queries of a round
//!   into one submission.
//! - [`passes`]: a field's per-kernel buffers; `bindings.rs`: what each
//!   kernel binds; [`dispatch`]: workgroup counts and spreads;
//!   [`chunks`]: how a large grid is split into bindings; [`layout`]: the
//!   records shared with WGSL; [`source`]: the kernel sources.
//!
//! Per step the simulation calls `local_terms` then `deposit`: the deposit is
//! recorded and encoded at the front of the next query, so a step costs one
//! submission and one small read-back (the per-agent partials and the sums of
//! the subdomains the deposit touched). `E` is kept per subdomain on the host:
//! each step re-sums every subdomain the deposit touched from the field (no
//! incremental drift), and the subdomains are added in a fixed pairwise tree,
//! so `E/E0` stays meaningful to 1e-10 and below and is a function of `Q`
//! alone (a run resumed from a saved field continues with the same `E`, bit
//! for bit, on the same device). Buffers are persistent and only grow;
//! pipelines are built once per context and chunk plan.
//!
//! Grids larger than the adapter's `max_storage_buffer_binding_size` are split
//! into chunk buffers of whole z-slabs bound side by side (see [`source`]); a
//! grid that needs more bindings than the adapter has, or more memory than it
//! can allocate, is refused up front with the numbers.

mod adapter;
pub mod backend;
pub mod batch;
mod bindings;
pub mod chunks;
pub mod context;
pub mod dispatch;
pub mod field;
mod group;
mod host;
pub mod layout;
pub mod passes;
pub mod source;
mod store;
mod sum_tree;

pub use adapter::{list_adapters, probe, AdapterDesc, AdapterSelector};
pub use chunks::ChunkPlan;
pub use context::{Finished, GpuContext, Mapped, Readback, Recording};
pub use dispatch::WorkgroupSpread;
pub use field::{
    GpuField, LocalTermsTicket, OrientationScoresTicket, SubdomainSumsTicket, VisibilityTable,
    VoronoiMomentsTicket,
};

use crate::error::Error;
use crate::model::grid::Grid;

/// Invocations per workgroup (`WG` in shaders/common.wgsl).
const WG: u64 = 256;

/// Tuning knobs of [`GpuField::with_options`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// Cap on the bytes of one field binding, below the adapter's
    /// `max_storage_buffer_binding_size` (tests force the chunked path with it).
    pub max_binding_bytes: Option<u64>,
    /// Workgroups per agent and per candidate orientation; `None`: by the
    /// adapter's kind ([`WorkgroupSpread::for_adapter`]). Tests run both.
    pub spread: Option<WorkgroupSpread>,
}

impl GpuField {
    /// A GPU field on `grid` with target `C*`, subdomains of `subdomain_side`
    /// voxels (must divide every count), and an optional initial `Q`
    /// (`(nz, ny, nx)`, C order; zero when `None`), on a context of its own
    /// on the adapter `selector` picks (see [`AdapterSelector`]). Use
    /// [`GpuField::on`] to share a context.
    pub fn new(
        grid: Grid,
        target: f64,
        subdomain_side: usize,
        initial: Option<Vec<f32>>,
        selector: &AdapterSelector,
    ) -> Result<GpuField, Error> {
        GpuField::with_options(
            grid,
            target,
            subdomain_side,
            initial,
            selector,
            &GpuOptions::default(),
        )
    }

    /// [`GpuField::new`] with tuning knobs.
    pub fn with_options(
        grid: Grid,
        target: f64,
        subdomain_side: usize,
        initial: Option<Vec<f32>>,
        selector: &AdapterSelector,
        options: &GpuOptions,
    ) -> Result<GpuField, Error> {
        let ctx = GpuContext::new(selector)?;
        GpuField::on(ctx, grid, target, subdomain_side, initial, options)
    }

    /// The adapter this field runs on.
    pub fn adapter(&self) -> &AdapterDesc {
        self.context().adapter()
    }
}

/// For tests: the selector of any adapter (software included) when wgpu sees
/// one. Without one it prints why the test skips and returns `None`, unless
/// `COVSIM_REQUIRE_GPU=1`, when it panics (CI runs the GPU tests on lavapipe
/// and must not skip them silently).
pub fn test_adapter_or_skip() -> Option<AdapterSelector> {
    let sel = AdapterSelector::any();
    match probe(&sel) {
        Ok(d) => {
            eprintln!("GPU tests run on {d}");
            Some(sel)
        }
        Err(e) => {
            if std::env::var("COVSIM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("COVSIM_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            eprintln!("skipping GPU test (set COVSIM_REQUIRE_GPU=1 to fail instead): {e}");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_and_context_are_send() {
        fn send<T: Send>() {}
        fn sync<T: Send + Sync>() {}
        send::<GpuField>();
        sync::<GpuContext>();
    }
}
