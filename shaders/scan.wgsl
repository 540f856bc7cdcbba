// Portable reduce-then-scan (no single-pass look-back: WebGPU gives no forward-progress guarantee
// between workgroups). Elements are vec4<u32>: four u32 lanes summed independently (mode 0), or two
// u64 lanes (x, y) and (z, w) as (lo, hi) pairs with carry (mode 1), which the paper policy uses to sum
// its fixed-point weights exactly in any order.
//
// Level 0 is `data` (n0 = state[count_word] elements); level l > 0 lives in `scratch` at
// offsets[l] and has ceil(n_{l-1} / SCAN_BLOCK) elements (one per block of the level below). A scan
// runs scan_args, then reduce for l = 0 .. top-1, scan_top on the top level (one workgroup), then
// scan_down for l = top-1 .. 0. Each dispatch is indirect with the arguments scan_args wrote. The
// result is the exclusive prefix sum in place, and the total at state[total_word .. total_word + 4].
// A total-only use runs total_top instead of scan_top and stops there (level 0 is left as it was).

struct ScanParams {
    level: u32,
    levels: u32,
    count_word: u32,
    total_word: u32,
    args_word: u32,
    mode: u32,
    _pad0: u32,
    _pad1: u32,
    offsets: vec4<u32>,
}

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> data: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> scratch: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read_write> state: array<u32>;
// written only by scan_args (the other entry points are dispatched from it)
@group(1) @binding(0) var<storage, read_write> args: array<u32>;

var<workgroup> shared_sums: array<vec4<u32>, 256>;

fn combine(a: vec4<u32>, b: vec4<u32>) -> vec4<u32> {
    if params.mode == 0u {
        return a + b;
    }
    if params.mode == 2u {
        // saturating: min(a + b, u32::MAX), still associative for non-negative lanes
        let s = a + b;
        return select(s, vec4<u32>(0xffffffffu), s < a);
    }
    let lo = a.xz + b.xz;
    let carry = select(vec2<u32>(0u), vec2<u32>(1u), lo < a.xz);
    let hi = a.yw + b.yw + carry;
    return vec4<u32>(lo.x, hi.x, lo.y, hi.y);
}

// Element count of level `l`.
fn level_count(l: u32) -> u32 {
    var n = min(state[params.count_word], arrayLength(&data));
    for (var k = 0u; k < l; k++) {
        n = (n + SCAN_BLOCK - 1u) / SCAN_BLOCK;
    }
    return n;
}

fn load(l: u32, i: u32) -> vec4<u32> {
    if i >= level_count(l) {
        return vec4<u32>(0u);
    }
    if l == 0u {
        return data[i];
    }
    let j = params.offsets[l] + i;
    if j >= arrayLength(&scratch) {
        return vec4<u32>(0u);
    }
    return scratch[j];
}

fn store(l: u32, i: u32, v: vec4<u32>) {
    if i >= level_count(l) {
        return;
    }
    if l == 0u {
        data[i] = v;
        return;
    }
    let j = params.offsets[l] + i;
    if j < arrayLength(&scratch) {
        scratch[j] = v;
    }
}

@compute @workgroup_size(1)
fn scan_args() {
    var n = min(state[params.count_word], arrayLength(&data));
    for (var l = 0u; l < params.levels; l++) {
        var groups = (n + SCAN_BLOCK - 1u) / SCAN_BLOCK;
        if l + 1u == params.levels {
            groups = 1u; // the top scan always runs, so that the total is written
        }
        let w = params.args_word + 4u * l;
        args[w] = groups;
        args[w + 1u] = 1u;
        args[w + 2u] = 1u;
        n = (n + SCAN_BLOCK - 1u) / SCAN_BLOCK;
    }
}

// Exclusive scan of this workgroup's block of level `l`, in place; returns the block's total (to
// every thread). `base` is added to every result.
fn scan_block(l: u32, block: u32, t: u32, base: vec4<u32>) -> vec4<u32> {
    let first = block * SCAN_BLOCK + 4u * t;
    let e0 = load(l, first);
    let e1 = load(l, first + 1u);
    let e2 = load(l, first + 2u);
    let e3 = load(l, first + 3u);
    let s01 = combine(e0, e1);
    let s012 = combine(s01, e2);
    let mine = combine(s012, e3);
    shared_sums[t] = mine;
    // Hillis-Steele inclusive scan of the 256 thread totals
    for (var off = 1u; off < WORKGROUP; off = off * 2u) {
        workgroupBarrier();
        var v = shared_sums[t];
        if t >= off {
            v = combine(shared_sums[t - off], v);
        }
        workgroupBarrier();
        shared_sums[t] = v;
    }
    workgroupBarrier();
    var before = base;
    if t > 0u {
        before = combine(base, shared_sums[t - 1u]);
    }
    store(l, first, before);
    store(l, first + 1u, combine(before, e0));
    store(l, first + 2u, combine(before, s01));
    store(l, first + 3u, combine(before, s012));
    return shared_sums[WORKGROUP - 1u];
}

@compute @workgroup_size(256)
fn reduce(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let l = params.level;
    let first = wg.x * SCAN_BLOCK + 4u * t;
    let mine = combine(combine(load(l, first), load(l, first + 1u)),
                       combine(load(l, first + 2u), load(l, first + 3u)));
    shared_sums[t] = mine;
    // tree reduction; the order is fixed, and both modes are exact, so any order would do
    for (var off = WORKGROUP / 2u; off > 0u; off = off / 2u) {
        workgroupBarrier();
        if t < off {
            shared_sums[t] = combine(shared_sums[t], shared_sums[t + off]);
        }
    }
    workgroupBarrier();
    if t == 0u {
        store(l + 1u, wg.x, shared_sums[0]);
    }
}

@compute @workgroup_size(256)
fn scan_top(@builtin(local_invocation_index) t: u32) {
    let total = scan_block(params.level, 0u, t, vec4<u32>(0u));
    if t == 0u {
        let w = params.total_word;
        if w + 3u < arrayLength(&state) {
            state[w] = total.x;
            state[w + 1u] = total.y;
            state[w + 2u] = total.z;
            state[w + 3u] = total.w;
        }
    }
}

// The top level's total only (a total-only scan must leave level 0 as it was, and with one level the
// top level is level 0).
@compute @workgroup_size(256)
fn total_top(@builtin(local_invocation_index) t: u32) {
    let l = params.level;
    let first = 4u * t;
    shared_sums[t] = combine(combine(load(l, first), load(l, first + 1u)),
                             combine(load(l, first + 2u), load(l, first + 3u)));
    for (var off = WORKGROUP / 2u; off > 0u; off = off / 2u) {
        workgroupBarrier();
        if t < off {
            shared_sums[t] = combine(shared_sums[t], shared_sums[t + off]);
        }
    }
    workgroupBarrier();
    if t == 0u {
        let w = params.total_word;
        if w + 3u < arrayLength(&state) {
            let total = shared_sums[0];
            state[w] = total.x;
            state[w + 1u] = total.y;
            state[w + 2u] = total.z;
            state[w + 3u] = total.w;
        }
    }
}

@compute @workgroup_size(256)
fn scan_down(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let l = params.level;
    let base = load(l + 1u, wg.x);
    scan_block(l, wg.x, t, base);
}
