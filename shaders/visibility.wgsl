// visibility.wgsl: line of sight among obstacles (docs/model.md 12), the
// WGSL twin of src/model/visibility.rs. Prepended, after common.wgsl and the
// generated bindings of the solid and active masks (solid_bits, active_bits:
// VoxelMask::words_u32, bit idx % 32 of word idx / 32 of the grid's (nz, ny,
// nx) order), to the kernels of a field with obstacles only: a field
// without them runs kernels without any of this (src/field/gpu/source.rs).

// Fraction bits of the fixed-point camera position (FRAC_BITS) and one voxel
// in those units.
const FRAC_BITS: u32 = 8u;
const FIX_ONE: u32 = 256u;

// A camera position whose table says nothing: V = A = 1 on every voxel its
// kernels read (the host found every voxel within reach free and active:
// Occluder::open_around in src/field/occlusion.rs), in AgentRec::vis_at.
const SIGHT_OPEN: u32 = 0xffffffffu;
// A record without a table of V: the kernel runs the DDA where it needs V.
const SIGHT_NO_TABLE: u32 = 0xfffffffeu;

// Whether voxel idx (of one field: a group's members share its masks) is solid.
fn solid_at(idx: u32) -> bool {
    return ((solid_bits[idx >> 5u] >> (idx & 31u)) & 1u) != 0u;
}

// Whether voxel idx carries error (the region's coverable voxels).
fn active_at(idx: u32) -> bool {
    return ((active_bits[idx >> 5u] >> (idx & 31u)) & 1u) != 0u;
}

// Whether the signed voxel u lies in agent ag's sight region, the integer
// ball |u - anchor|^2 <= sight_r2 (voxels) that holds every voxel its
// kernels read V at (ceil(R/h) + 2 voxels about the apex's voxel): tables of
// V are filled there, and read back only there, by the same integer test.
fn in_sight_region(ag: AgentRec, u: vec3<i32>) -> bool {
    let d = u - ag.anchor;
    return u32(dot(d, d)) <= ag.sight_r2;
}

// V: whether the centre of voxel t is seen from the camera at the fixed-point
// grid position apex (model::visibility::fixed_point, handed by the host in
// AgentRec::apex), through the solid voxels: visible_fixed and traverse in
// src/model/visibility.rs, in u32. The exact integer Amanatides-Woo DDA walks
// the voxels whose interiors the segment crosses, from the apex's voxel to t,
// and stops at the first solid one (so a solid t is never seen); the next
// crossing is the axis with the least m_a / |d_a|, compared by
// cross-multiplying, and axes that tie step together (an edge or corner of
// the lattice: the voxels beside it are not crossed). The host keeps every
// |d_a| <= 65,535 (FieldHost::check_rays), so the products m_b |d_a| stay
// below 2^32 and equal those of the i64 reference: V agrees bit for bit.
// Each step is one loop iteration (no loop over the axes), at most
// |t - v|_1 + 1 per call: the loop budget (passes.rs, LOOP_BUDGET).
fn visible_fixed(apex: vec3<u32>, t: vec3<u32>) -> bool {
    // The centre of t in fixed units, |d_a|, and the direction of each axis.
    let c = (2u * t + vec3<u32>(1u)) * (FIX_ONE / 2u);
    let up = c >= apex;
    let ad = select(apex - c, c - apex, up);
    // The voxel the segment leaves the apex through: an apex on a lattice
    // plane, moving down that axis, starts below the plane.
    let start = select(apex - vec3<u32>(1u), apex, up);
    var v = min(start >> vec3<u32>(FRAC_BITS), grid.n - vec3<u32>(1u));
    // m_a: the distance (fixed units, along a) from the apex to the next
    // boundary the segment crosses along a.
    var m = select(apex - v * FIX_ONE, (v + vec3<u32>(1u)) * FIX_ONE - apex, up);
    let moves = ad != vec3<u32>(0u);
    loop {
        if (solid_at(voxel_index(v))) {
            return false;
        }
        let live = moves & (v != t);
        if (!any(live)) {
            return true;
        }
        // The first crossing: axis b with the least m_b / |d_b| among the
        // live ones, the lowest axis at a tie (traverse's `first`).
        var b = 0u;
        var mb = m.x;
        var db = ad.x;
        if (!live.x || (live.y && m.y * db < mb * ad.y)) {
            b = 1u;
            mb = m.y;
            db = ad.y;
        }
        if (!live.x && !live.y || (live.z && m.z * db < mb * ad.z)) {
            b = 2u;
            mb = m.z;
            db = ad.z;
        }
        // Every live axis whose crossing comes at the same parameter steps.
        let hit = live & (m * db == vec3<u32>(mb) * ad);
        v = select(v, select(v - vec3<u32>(1u), v + vec3<u32>(1u), up), hit);
        m = select(m, m + vec3<u32>(FIX_ONE), hit);
    }
    return true;
}
