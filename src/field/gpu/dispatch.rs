//! How a kernel's work is spread over workgroups: the loop budget of one
//! invocation (lavapipe), the workgroups per item, the spread per adapter
//! kind and the 2-D dispatch of a count of workgroups.

use super::WG;

/// Loop iterations one invocation may make, all its loops together.
/// lavapipe (gallivm) ends every loop of an invocation once their iterations
/// together reach 65,535 (`LP_MAX_TGSI_LOOP_ITERATIONS`, shared by all
/// loops), silently: a sum over more voxels than that comes back short. The
/// kernels stay under half of it.
pub(crate) const LOOP_BUDGET: u64 = 32_768;

/// Workgroups per item for a box of `nb` voxels: one per `WG` voxels, at
/// most `cap`, but at least enough that each invocation's voxel loop, with
/// at most `inner` iterations of inner loops per voxel, stays within
/// [`LOOP_BUDGET`].
pub(crate) fn wg_for(nb: u64, cap: u64, inner: u64) -> u32 {
    let per_invocation = (LOOP_BUDGET / (1 + inner)).max(1);
    nb.div_ceil(WG)
        .clamp(1, cap)
        .max(nb.div_ceil(WG * per_invocation)) as u32
}

/// Workgroups per item of a table fill (`local_terms_visibility`,
/// `orientation_scores_visibility`) of `words` words, each of 32 voxels with
/// one DDA of at most `dda` steps: within [`LOOP_BUDGET`].
pub(crate) fn vis_wg_for(words: u64, cap: u64, dda: u64) -> u32 {
    wg_for(words, cap, 32 * (2 + dda))
}

/// Whether one invocation may sum a whole subdomain of `voxels` voxels with
/// `inner` inner-loop iterations per voxel within [`LOOP_BUDGET`].
pub(crate) fn serial_fits(voxels: u64, inner: u64) -> bool {
    voxels * (2 + inner) <= LOOP_BUDGET
}

/// How many workgroups one item may be spread over: an agent's box in
/// `local_terms` and `deposit`, a candidate orientation in
/// `orientation_scores`, a subdomain in `error_full` and `subdomain_sums`.
/// Each workgroup ends in a shared-memory reduction.
///
/// A hardware GPU wants many workgroups (one per voxel stripe of 256) to
/// fill its cores. A CPU adapter (lavapipe) runs workgroups one after
/// another on a few threads, and there a workgroup's barriers cost more than
/// its voxels: on lavapipe (2 vCPU, `benches/kernels.rs`) the orientation
/// search of 684 candidates took 313 ms with the hardware caps and 72 ms
/// with one workgroup per candidate, and the full `E` of the 40 × 40 × 20
/// quick grid (256 subdomains) 10.6 ms with a workgroup per subdomain and
/// 0.56 ms with an invocation per subdomain. The spread changes only the
/// order in which a kernel's f32 partials are summed; [`LOOP_BUDGET`] bounds
/// what one invocation may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorkgroupSpread {
    /// Most workgroups per agent (`local_terms`, `deposit`).
    pub per_agent: u64,
    /// Most workgroups per candidate orientation (`orientation_scores`).
    pub per_candidate: u64,
    /// `error_full` and `subdomain_sums` with one invocation per subdomain
    /// and no barrier, instead of one workgroup per subdomain, where the
    /// subdomain is small enough ([`LOOP_BUDGET`]).
    pub serial_subdomains: bool,
}

impl WorkgroupSpread {
    /// What a hardware GPU gets.
    pub const HARDWARE: WorkgroupSpread = WorkgroupSpread {
        per_agent: 256,
        per_candidate: 64,
        serial_subdomains: false,
    };
    /// What a CPU adapter (lavapipe) gets.
    pub const CPU_ADAPTER: WorkgroupSpread = WorkgroupSpread {
        per_agent: 4,
        per_candidate: 1,
        serial_subdomains: true,
    };

    /// The spread for a hardware GPU (`hardware`) or a CPU adapter.
    pub fn for_adapter(hardware: bool) -> WorkgroupSpread {
        if hardware {
            WorkgroupSpread::HARDWARE
        } else {
            WorkgroupSpread::CPU_ADAPTER
        }
    }
}

/// A 2-D dispatch of `n` workgroups with at most `max_dim` along x.
pub(crate) fn dims_for(n: usize, max_dim: u32) -> (u32, u32) {
    let x = (n as u64).clamp(1, max_dim as u64);
    (x as u32, (n as u64).div_ceil(x).max(1) as u32)
}
