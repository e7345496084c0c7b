// subdomain_sums.wgsl: twin of `subdomain_sums` in src/field/cpu.rs for the
// subdomains that meet an augmentation ball: with Q'_i = Q + C* inside the balls
// (eq. 24-26), per listed subdomain
//   under_q = sum of Q'_i over the voxels with Q'_i < C*, under = their count,
// so that sum min(C*, Q'_i) = under_q + (side^3 - under) C* and the subdomain is
// full (C^_j = inf, eq. 29) when under = 0. The other subdomains are answered
// from the host's per-subdomain sums. One workgroup per listed subdomain, or
// one invocation with params.serial. Among obstacles (the occluded variant;
// subdomain_sums_reference in src/field/reference.rs) a voxel that is not
// active is skipped as a ball's are: it adds C* and is never under.

@group(0) @binding(0) var<uniform> params: ListParams;
@group(0) @binding(1) var<storage, read> list: array<u32>;
@group(0) @binding(2) var<storage, read> balls: array<BallRec>;
@group(0) @binding(3) var<storage, read_write> stats: array<SubStat>;

var<workgroup> red_q: array<f32, WG>;
var<workgroup> red_n: array<u32, WG>;

// The subdomain of list entry t (of a group: split_subdomain).
fn subdomain_of(t: u32) -> u32 {
    if (params.use_list != 0u) {
        return list[t];
    }
    return t;
}

// Whether the centre of voxel g lies in an augmentation ball.
fn in_any_ball(g: vec3<u32>) -> bool {
    for (var b = 0u; b < params.n_balls; b++) {
        if (in_ball(balls[b], g)) {
            return true;
        }
    }
    return false;
}

// Subdomain j's sums by one invocation (params.serial): each x-row summed,
// the rows of a plane, then the planes (as error_serial in error_full.wgsl).
fn sums_serial(J: u32) -> SubStat {
    let mj = split_subdomain(J);
    let o = sub_origin(mj.y);
    let mb = member_base(mj.x);
    let s = grid.side;
    var uq = 0.0;
    var un = 0u;
    for (var z = 0u; z < s; z++) {
        var pq = 0.0;
        for (var y = 0u; y < s; y++) {
            var rq = 0.0;
            for (var x = 0u; x < s; x++) {
                let g = o + vec3<u32>(x, y, z);
                if (in_any_ball(g)) {
                    continue;
                }
//#if occluded
                if (!active_at(voxel_index(g))) {
                    continue;
                }
//#endif
                let q = q_load(mb + voxel_index(g));
                if (is_under(q)) {
                    rq += q;
                    un += 1u;
                }
            }
            pq += rq;
        }
        uq += pq;
    }
    return SubStat(0.0, uq, un, 0u);
}

@compute @workgroup_size(256)
fn subdomain_sums(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    if (params.serial != 0u) {
        let ts = (wid.y * params.x_groups + wid.x) * WG + lid;
        if (ts < params.n_list) {
            stats[ts] = sums_serial(subdomain_of(ts));
        }
        return;
    }
    let t = wid.y * params.x_groups + wid.x;
    let live = t < params.n_list;
    var uq = 0.0;
    var un = 0u;
    if (live) {
        let mj = split_subdomain(subdomain_of(t));
        let o = sub_origin(mj.y);
        let mb = member_base(mj.x);
        let nv = grid.side * grid.side * grid.side;
        var walk = box_walk(sub_extent(), lid, WG);
        for (var v = lid; v < nv; v += WG) {
            let g = o + walk.at;
            box_walk_next(&walk);
            if (in_any_ball(g)) {
                continue;
            }
//#if occluded
            if (!active_at(voxel_index(g))) {
                continue;
            }
//#endif
            let q = q_load(mb + voxel_index(g));
            if (is_under(q)) {
                uq += q;
                un += 1u;
            }
        }
    }
    red_q[lid] = uq;
    red_n[lid] = un;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red_q[lid] += red_q[lid + s];
            red_n[lid] += red_n[lid + s];
        }
        workgroupBarrier();
    }
    if (lid == 0u && live) {
        stats[t] = SubStat(0.0, red_q[0], red_n[0], 0u);
    }
}
