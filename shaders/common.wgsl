// common.wgsl: grid, records and the coverage penalty shared by every kernel.
// Prepended after sensing.wgsl and before the generated field bindings
// (q_load / q_store, src/field/gpu/source.rs) and the kernel itself.

// Invocations per workgroup of every kernel.
const WG: u32 = 256u;

// The voxel grid and target (docs/model.md 8). Layout (nz, ny, nx), x fastest.
// Keep in sync with GridUniform in src/field/gpu/layout.rs.
struct Grid {
    // Voxel counts (nx, ny, nz).
    n: vec3<u32>,
    // Voxels along a subdomain edge.
    side: u32,
    // Subdomain counts (msx, msy, msz).
    m: vec3<u32>,
    _pad0: u32,
    // Voxel edge h, m.
    h: f32,
    // C* = c_hi + c_lo (f32 pair of the f64 target).
    c_hi: f32,
    c_lo: f32,
    // Smallest f32 >= C*: for an f32 q, q < c_up <=> q < C* (exactly, as in f64).
    c_up: f32,
}

// One agent: its sensor, its apex as an integer voxel anchor plus a small
// fractional offset (p = min + (anchor + 1/2) h + frac), its augmentation
// balls and the voxel box [b0, b0 + bn) of its sensing ball (for the by-parts
// local_terms, the box with the ghost layer, voxel v of it being voxel v - 1 of
// the grid: ghost_box in src/field/gpu/layout.rs), the member whose field it
// sees (member_base) and the workgroups its box is spread over (local_terms,
// deposit: those of a dispatch beyond them exit at once). Among obstacles
// (visibility.wgsl; unused by the open box's kernels): the camera as the
// fixed-point grid position V is seen from (model::visibility::fixed_point),
// where its table of V starts in its kernel's table buffer (or SIGHT_OPEN,
// SIGHT_NO_TABLE), and the squared radius, in voxels, of its sight region
// about the anchor (in_sight_region).
// Keep in sync with AgentRec in src/field/gpu/layout.rs.
struct AgentRec {
    sensor: Sensor,
    anchor: vec3<i32>,
    ball_start: u32,
    frac: vec3<f32>,
    ball_count: u32,
    b0: vec3<u32>,
    member: u32,
    bn: vec3<u32>,
    wg: u32,
    apex: vec3<u32>,
    vis_at: u32,
    sight_r2: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// A closed augmentation ball (eq. 24-26), centre as anchor + frac like AgentRec.
// Keep in sync with BallRec in src/field/gpu/layout.rs.
struct BallRec {
    anchor: vec3<i32>,
    // Radius squared = r2_hi + r2_lo, m^2.
    r2_hi: f32,
    frac: vec3<f32>,
    r2_lo: f32,
}

// Parameters of the kernels over items (local_terms: agents; deposit: agents).
// Keep in sync with ItemParams in src/field/gpu/layout.rs.
struct ItemParams {
    n_items: u32,
    wg_per_item: u32,
    // Time step (deposit only).
    dt: f32,
    // Quadrature::code() of the gradient terms (local_terms only).
    quadrature: u32,
    // Workgroups per agent of local_terms_visibility (among obstacles).
    vis_wg: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Parameters of the kernels over subdomains (error_full, subdomain_sums).
// Keep in sync with ListParams in src/field/gpu/layout.rs.
struct ListParams {
    n_list: u32,
    // 0: the t-th workgroup takes subdomain t; 1: subdomain list[t].
    use_list: u32,
    // Workgroups along x of the dispatch (t = y * x_groups + x).
    x_groups: u32,
    // Augmentation balls (subdomain_sums only).
    n_balls: u32,
    // 0: one workgroup per listed subdomain, reduced in shared memory;
    // 1: one invocation per listed subdomain, t = (y * x_groups + x) * WG + lid,
    // summed alone row by row with no barrier (CPU adapters, where a
    // workgroup's barriers cost more than its voxels: WorkgroupSpread).
    serial: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Per-subdomain sums: error, sum of Q over the voxels with Q < C*, their count.
// Keep in sync with SubStat in src/field/gpu/layout.rs.
struct SubStat {
    e: f32,
    under_q: f32,
    under: u32,
    _pad0: u32,
}

@group(1) @binding(0) var<uniform> grid: Grid;

// penalty(w) = max(0, w)^3 (eq. 7).
fn penalty(w: f32) -> f32 {
    let m = max(w, 0.0);
    return m * m * m;
}

// h'(w) = 3 max(0, w)^2.
fn penalty_prime(w: f32) -> f32 {
    let m = max(w, 0.0);
    return 3.0 * m * m;
}

// h''(w) = 6 max(0, w).
fn penalty_second(w: f32) -> f32 {
    return 6.0 * max(w, 0.0);
}

// Whether an f32 field value lies below C* (exactly as the f64 comparison).
fn is_under(q: f32) -> bool {
    return q < grid.c_up;
}

// w = C* - Q with the f64 target carried as c_hi + c_lo.
fn deficit(q: f32) -> f32 {
    return (grid.c_hi - q) + grid.c_lo;
}

// Linear index of voxel g.
fn voxel_index(g: vec3<u32>) -> u32 {
    return (g.z * grid.n.y + g.y) * grid.n.x + g.x;
}

// The members of a group (src/field/gpu/group.rs) keep their fields one
// after another in the same buffers, each of n.x n.y n.z voxels and
// m.x m.y m.z subdomains; a field alone is member 0. The index of member
// m's first voxel (the host keeps every index of a group below 2^32).
fn member_base(m: u32) -> u32 {
    return m * (grid.n.x * grid.n.y * grid.n.z);
}

// A listed subdomain J of a group: subdomain J mod (m.x m.y m.z) of member
// J / (m.x m.y m.z), as (member, subdomain).
fn split_subdomain(J: u32) -> vec2<u32> {
    let per = grid.m.x * grid.m.y * grid.m.z;
    let mm = J / per;
    return vec2<u32>(mm, J - mm * per);
}

// Offset of the centre of voxel g from the point min + (anchor + 1/2) h + frac.
fn offset_to(anchor: vec3<i32>, frac: vec3<f32>, g: vec3<u32>) -> Offset {
    let l = vec3<f32>(vec3<i32>(g) - anchor) * grid.h;
    return Offset(l - frac, dot(l, l), dot(frac, 2.0 * l - frac));
}

// The coordinates of the v-th voxel of a box of extent bn, x fastest.
fn box_coords(bn: vec3<u32>, v: u32) -> vec3<u32> {
    let t = v / bn.x;
    return vec3<u32>(v - t * bn.x, t % bn.y, t / bn.y);
}

// A walk through a box of extent bn from its v-th voxel in steps of `stride`
// voxels: it visits box_coords(bn, v), box_coords(bn, v + stride), ... in that
// order. It keeps the coordinates of the voxel and of the stride, so a step
// costs two carries instead of box_coords' three integer divisions, which CPU
// adapters (lavapipe) run lane by lane.
struct BoxWalk {
    at: vec3<u32>,
    step: vec3<u32>,
    n: vec3<u32>,
}

fn box_walk(bn: vec3<u32>, v: u32, stride: u32) -> BoxWalk {
    return BoxWalk(box_coords(bn, v), box_coords(bn, stride), bn);
}

// Advance to the voxel `stride` further on (x + step.x < 2 n.x and
// y + step.y + 1 < 2 n.y, so one carry each suffices).
fn box_walk_next(w: ptr<function, BoxWalk>) {
    var x = (*w).at.x + (*w).step.x;
    var y = (*w).at.y + (*w).step.y;
    var z = (*w).at.z + (*w).step.z;
    if (x >= (*w).n.x) {
        x -= (*w).n.x;
        y += 1u;
    }
    if (y >= (*w).n.y) {
        y -= (*w).n.y;
        z += 1u;
    }
    (*w).at = vec3<u32>(x, y, z);
}

// Whether voxel g lies in the box [b0, b0 + bn).
fn in_box(b0: vec3<u32>, bn: vec3<u32>, g: vec3<u32>) -> bool {
    return all(g >= b0) && all(g < b0 + bn);
}

// Whether the centre of voxel g lies in the closed ball b.
fn in_ball(b: BallRec, g: vec3<u32>) -> bool {
    return margin(b.r2_hi, b.r2_lo, offset_to(b.anchor, b.frac, g)) >= 0.0;
}

// Signed voxel coordinates (the by-parts quadrature visits the ghost layer
// just outside the grid, coordinates -1 and n along an axis).

// Whether the signed voxel g lies in the grid.
fn in_grid_i(g: vec3<i32>) -> bool {
    return all(g >= vec3<i32>(0)) && all(vec3<u32>(g) < grid.n);
}

// offset_to for a signed voxel g (possibly outside the grid).
fn offset_to_i(anchor: vec3<i32>, frac: vec3<f32>, g: vec3<i32>) -> Offset {
    let l = vec3<f32>(g - anchor) * grid.h;
    return Offset(l - frac, dot(l, l), dot(frac, 2.0 * l - frac));
}

// Origin voxel of subdomain j (j = (sz msy + sy) msx + sx).
fn sub_origin(j: u32) -> vec3<u32> {
    let sx = j % grid.m.x;
    let sy = (j / grid.m.x) % grid.m.y;
    let sz = j / (grid.m.x * grid.m.y);
    return vec3<u32>(sx, sy, sz) * grid.side;
}

// The extent of a subdomain in voxels (side^3; x fastest, as box_coords).
fn sub_extent() -> vec3<u32> {
    return vec3<u32>(grid.side);
}
