// voronoi_moments.wgsl: twin of `voronoi_moments` in src/field/cpu/voronoi.rs,
// Lloyd's voxel assignment (docs/model.md 14.4). One item is a listed subdomain
// and one of its candidate sites (src/field/voronoi.rs: plan); each voxel of the
// subdomain with need phi = C* - Q > 0 goes to its nearest candidate (ties to
// the lower site index), and the item sums, over the voxels that went to its
// site, relative to the subdomain's centre o (without h^3):
//   mass = sum phi, first = sum phi (x - o),
//   the same within rho of the site (near_*), view = sum phi r/|r| within the
//   site's range (r = x - p), and the voxel nearest to the site (d^2, index;
//   the lower index on ties).
// One workgroup per item, reduced in shared memory, or one invocation per item
// with params.serial (CPU adapters: WorkgroupSpread).

// One Lloyd site: its position as anchor + frac (as BallRec), rho^2 and R^2.
// Keep in sync with SiteRec in src/field/gpu/layout.rs.
struct SiteRec {
    anchor: vec3<i32>,
    near2: f32,
    frac: vec3<f32>,
    view2: f32,
}

// One item: a listed subdomain J (of a group: split_subdomain), the site it
// sums for, and its subdomain's candidates list[cand_start ..][.. cand_count].
// Keep in sync with VoronoiItem in src/field/gpu/layout.rs. The items and the
// candidate lists share one buffer (list: the items' four words each, then
// the candidates; the host offsets cand_start past the items), so that the
// kernel binds no more storage buffers than the others (Variant::storage_buffers).
struct VoronoiItem {
    sub: u32,
    site: u32,
    cand_start: u32,
    cand_count: u32,
}

// Keep in sync with VoronoiParams in src/field/gpu/layout.rs.
struct VoronoiParams {
    n_items: u32,
    // Workgroups along x of the dispatch (t = y * x_groups + x).
    x_groups: u32,
    // 1: one invocation per item, t = (y * x_groups + x) * WG + lid.
    serial: u32,
    _pad0: u32,
}

// One item's sums. Keep in sync with MomentRec in src/field/gpu/layout.rs.
struct MomentRec {
    mass: f32,
    fx: f32,
    fy: f32,
    fz: f32,
    near_mass: f32,
    nx: f32,
    ny: f32,
    nz: f32,
    vx: f32,
    vy: f32,
    vz: f32,
    // Squared distance of the nearest voxel with need (a huge value: none).
    nearest_d2: f32,
    // Its linear index (0xffffffff: none).
    nearest: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: VoronoiParams;
@group(0) @binding(1) var<storage, read> list: array<u32>;
@group(0) @binding(2) var<storage, read> sites: array<SiteRec>;
@group(0) @binding(3) var<storage, read_write> moments: array<MomentRec>;

// Item t of the list.
fn item_at(t: u32) -> VoronoiItem {
    let b = 4u * t;
    return VoronoiItem(list[b], list[b + 1u], list[b + 2u], list[b + 3u]);
}

const NONE_D2: f32 = 3.0e38;
const NONE_IDX: u32 = 0xffffffffu;

// Squared distance from site s to the centre of voxel g.
fn site_d2(s: SiteRec, g: vec3<u32>) -> f32 {
    let r = offset_to(s.anchor, s.frac, g).r;
    return dot(r, r);
}

// Whether (d2, idx) comes before (bd, bi): nearer, or as near with a lower index.
fn nearer(d2: f32, idx: u32, bd: f32, bi: u32) -> bool {
    return d2 < bd || (d2 == bd && idx < bi);
}

fn empty_moment() -> MomentRec {
    return MomentRec(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, NONE_D2, NONE_IDX, 0u, 0u, 0u);
}

// Add voxel g (of field base mb, subdomain origin o) to item it's sums m.
fn add_voxel(m: ptr<function, MomentRec>, it: VoronoiItem, mb: u32, o: vec3<u32>, g: vec3<u32>) {
    let idx = voxel_index(g);
    let q = q_load(mb + idx);
//#if occluded
    if (!active_at(idx) || !is_under(q)) {
//#else
    if (!is_under(q)) {
//#endif
        return;
    }
    let phi = deficit(q);
    if (it.cand_count > 1u) {
        var best = it.site;
        var bd = NONE_D2;
        for (var c = 0u; c < it.cand_count; c++) {
            let k = list[it.cand_start + c];
            let d = site_d2(sites[k], g);
            if (d < bd) {
                bd = d;
                best = k;
            }
        }
        if (best != it.site) {
            return;
        }
    }
    let s = sites[it.site];
    let half = f32(grid.side - 1u) * 0.5;
    let x = (vec3<f32>(g - o) - vec3<f32>(half)) * grid.h;
    let r = offset_to(s.anchor, s.frac, g).r;
    let dd = dot(r, r);
    if (nearer(dd, idx, (*m).nearest_d2, (*m).nearest)) {
        (*m).nearest_d2 = dd;
        (*m).nearest = idx;
    }
    (*m).mass += phi;
    (*m).fx += phi * x.x;
    (*m).fy += phi * x.y;
    (*m).fz += phi * x.z;
    if (dd <= s.near2) {
        (*m).near_mass += phi;
        (*m).nx += phi * x.x;
        (*m).ny += phi * x.y;
        (*m).nz += phi * x.z;
    }
    if (dd <= s.view2 && dd > 0.0) {
        let w = phi / sqrt(dd);
        (*m).vx += w * r.x;
        (*m).vy += w * r.y;
        (*m).vz += w * r.z;
    }
}

// Item t's sums by one invocation: its subdomain row by row.
fn item_serial(t: u32) -> MomentRec {
    let it = item_at(t);
    let mj = split_subdomain(it.sub);
    let o = sub_origin(mj.y);
    let mb = member_base(mj.x);
    let s = grid.side;
    var m = empty_moment();
    for (var z = 0u; z < s; z++) {
        for (var y = 0u; y < s; y++) {
            for (var x = 0u; x < s; x++) {
                add_voxel(&m, it, mb, o, o + vec3<u32>(x, y, z));
            }
        }
    }
    return m;
}

var<workgroup> red: array<array<f32, 12>, WG>;
var<workgroup> red_i: array<u32, WG>;

@compute @workgroup_size(256)
fn voronoi_moments(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    if (params.serial != 0u) {
        let ts = (wid.y * params.x_groups + wid.x) * WG + lid;
        if (ts < params.n_items) {
            moments[ts] = item_serial(ts);
        }
        return;
    }
    let t = wid.y * params.x_groups + wid.x;
    let live = t < params.n_items;
    var m = empty_moment();
    if (live) {
        let it = item_at(t);
        let mj = split_subdomain(it.sub);
        let o = sub_origin(mj.y);
        let mb = member_base(mj.x);
        let nv = grid.side * grid.side * grid.side;
        var walk = box_walk(sub_extent(), lid, WG);
        for (var v = lid; v < nv; v += WG) {
            let g = o + walk.at;
            box_walk_next(&walk);
            add_voxel(&m, it, mb, o, g);
        }
    }
    red[lid] = array<f32, 12>(m.mass, m.fx, m.fy, m.fz, m.near_mass, m.nx, m.ny, m.nz, m.vx, m.vy, m.vz, m.nearest_d2);
    red_i[lid] = m.nearest;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s >> 1u) {
        if (lid < s) {
            for (var k = 0u; k < 11u; k++) {
                red[lid][k] += red[lid + s][k];
            }
            if (nearer(red[lid + s][11], red_i[lid + s], red[lid][11], red_i[lid])) {
                red[lid][11] = red[lid + s][11];
                red_i[lid] = red_i[lid + s];
            }
        }
        workgroupBarrier();
    }
    if (lid == 0u && live) {
        let a = red[0];
        moments[t] = MomentRec(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], red_i[0], 0u, 0u, 0u);
    }
}
