// error_full.wgsl: twin of `error_full` in src/field/cpu.rs, per subdomain:
//   e = sum penalty(C* - Q) (eq. 8, times h^3 on the host),
//   under_q = sum of Q over the voxels with Q < C*, under = their count
// (so that sum min(C*, Q) = under_q + (side^3 - under) C*, eq. 29).
// Run over the subdomains a deposit touched (the incremental E of each step:
// every touched subdomain is summed afresh, so E carries no drift) or over all
// of them (the full recomputation). One workgroup per listed subdomain, or one
// invocation with params.serial; the host sums the subdomains in f64.
// Among obstacles (the occluded variant; error_reference and
// subdomain_sums_reference in src/field/reference.rs) only the active voxels
// count: a voxel that is not active adds nothing to e and is never under,
// so it adds C* to the coverage and never keeps its subdomain from being full.

@group(0) @binding(0) var<uniform> params: ListParams;
@group(0) @binding(1) var<storage, read> list: array<u32>;
@group(0) @binding(2) var<storage, read_write> stats: array<SubStat>;

var<workgroup> red_e: array<f32, WG>;
var<workgroup> red_q: array<f32, WG>;
var<workgroup> red_n: array<u32, WG>;

// The subdomain of list entry t (of a group: split_subdomain).
fn subdomain_of(t: u32) -> u32 {
    if (params.use_list != 0u) {
        return list[t];
    }
    return t;
}

// Subdomain j's sums by one invocation (params.serial): each x-row summed,
// the rows of a plane, then the planes, which bounds the f32 rounding by
// about 3 side additions instead of side^3.
fn error_serial(J: u32) -> SubStat {
    let mj = split_subdomain(J);
    let o = sub_origin(mj.y);
    let mb = member_base(mj.x);
    let s = grid.side;
    var e = 0.0;
    var uq = 0.0;
    var un = 0u;
    for (var z = 0u; z < s; z++) {
        var pe = 0.0;
        var pq = 0.0;
        for (var y = 0u; y < s; y++) {
//#if occluded
            let row = voxel_index(o + vec3<u32>(0u, y, z));
            let base = mb + row;
//#else
            let base = mb + voxel_index(o + vec3<u32>(0u, y, z));
//#endif
            var re = 0.0;
            var rq = 0.0;
            for (var x = 0u; x < s; x++) {
                let q = q_load(base + x);
//#if occluded
                if (active_at(row + x) && is_under(q)) {
//#else
                if (is_under(q)) {
//#endif
                    re += penalty(deficit(q));
                    rq += q;
                    un += 1u;
                }
            }
            pe += re;
            pq += rq;
        }
        e += pe;
        uq += pq;
    }
    return SubStat(e, uq, un, 0u);
}

@compute @workgroup_size(256)
fn error_full(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    if (params.serial != 0u) {
        let ts = (wid.y * params.x_groups + wid.x) * WG + lid;
        if (ts < params.n_list) {
            stats[ts] = error_serial(subdomain_of(ts));
        }
        return;
    }
    let t = wid.y * params.x_groups + wid.x;
    let live = t < params.n_list;
    var e = 0.0;
    var uq = 0.0;
    var un = 0u;
    if (live) {
        let mj = split_subdomain(subdomain_of(t));
        let o = sub_origin(mj.y);
        let mb = member_base(mj.x);
        let nv = grid.side * grid.side * grid.side;
        var walk = box_walk(sub_extent(), lid, WG);
        for (var v = lid; v < nv; v += WG) {
//#if occluded
            let idx = voxel_index(o + walk.at);
            let q = q_load(mb + idx);
            box_walk_next(&walk);
            if (active_at(idx) && is_under(q)) {
//#else
            let q = q_load(mb + voxel_index(o + walk.at));
            box_walk_next(&walk);
            if (is_under(q)) {
//#endif
                e += penalty(deficit(q));
                uq += q;
                un += 1u;
            }
        }
    }
    red_e[lid] = e;
    red_q[lid] = uq;
    red_n[lid] = un;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            red_e[lid] += red_e[lid + s];
            red_q[lid] += red_q[lid + s];
            red_n[lid] += red_n[lid + s];
        }
        workgroupBarrier();
    }
    if (lid == 0u && live) {
        stats[t] = SubStat(red_e[0], red_q[0], red_n[0], 0u);
    }
}
