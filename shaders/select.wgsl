// Step 3 of the frame: a vertex count n for every visible instance (crowd_core::policy). Every
// per-candidate formula mirrors its Rust twin operation by operation (crowd_core::policy::levels,
// fixed, screen, paper). Agreement with the CPU on the global parts comes from doing them exactly as
// the CPU does, in integers:
// - every level sum is a 64-bit integer sum (scan.wgsl mode 1), exact in any order;
// - the budget searches (fixed's ratio, screen's threshold, paper's lambda) bisect over the bit
//   patterns of non-negative f32s (crowd_core::policy::{smallest,largest}_fitting): one round per
//   halving, 33 rounds at most, each round a level sum; no tolerance, so the same sums give the same
//   parameter bit for bit;
// - the paper policy's remainder pass runs in instance order in one thread, as on the CPU.
// What can still differ is a single candidate's float maths (pow, division and sqrt are not
// correctly rounded on every GPU): a near tie, which cross-validation measures and exempts.
//
// Entry points, in frame order: select_prepare; (a level sum; search_begin; rounds of search_probe,
// search_eval and a level sum, search_update); select_final; (paper: a level sum, paper_remainder);
// select_emit.

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read> candidates: array<Candidate>;
@group(0) @binding(2) var<storage, read> chars: array<CharSelect>;
@group(0) @binding(3) var<storage, read> lod: array<LodEntry>;
// x: the candidate's level (a u64 with y = 0 for the level sums); select_emit turns it into the plan
// scan's (n > 0, n, 3 t, 0)
@group(0) @binding(4) var<storage, read_write> elements: array<vec4<u32>>;
// paper policy: each candidate's share weight q
@group(0) @binding(5) var<storage, read_write> weights: array<f32>;
@group(0) @binding(6) var<storage, read_write> state: array<u32>;
// written only by search_probe
@group(1) @binding(0) var<storage, read_write> args: array<u32>;

const POLICY_FULL: u32 = 0u;
const POLICY_FIXED: u32 = 1u;
const POLICY_SCREEN: u32 = 2u;
const POLICY_PAPER: u32 = 3u;
const NO_BUDGET: u32 = 0xffffffffu;
const INF_BITS: u32 = 0x7f800000u;
const PI: f32 = 3.14159274;

fn candidate_count() -> u32 {
    return min(state[T_VISIBLE], min(arrayLength(&candidates), arrayLength(&elements)));
}

fn char_of(c: Candidate) -> CharSelect {
    return chars[min(c.character, arrayLength(&chars) - 1u)];
}

fn entry(ch: CharSelect, k: u32) -> LodEntry {
    return lod[min(ch.lod_offset + min(k, ch.vertex_count), arrayLength(&lod) - 1u)];
}

// ---- crowd_core::policy::levels ----

// level_up[k] for the first k in 0..=V with error[k] <= e (V for none, or a NaN e).
fn level_for_error(ch: CharSelect, e: f32) -> u32 {
    var lo = 0u;
    var hi = ch.vertex_count + 1u; // partition point in [lo, hi]
    while lo < hi {
        let mid = lo + (hi - lo) / 2u;
        if !(entry(ch, mid).error <= e) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return entry(ch, min(lo, ch.vertex_count)).level_up;
}

// level_up[k] for the first k with tri_count[k] >= t.
fn level_for_triangles(ch: CharSelect, t: u32) -> u32 {
    var lo = 0u;
    var hi = ch.vertex_count + 1u;
    while lo < hi {
        let mid = lo + (hi - lo) / 2u;
        if entry(ch, mid).tri_count < t {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return entry(ch, min(lo, ch.vertex_count)).level_up;
}

// The largest offered level at most n (level_up[0] when none is).
fn offered_at_most(ch: CharSelect, n: u32) -> u32 {
    var lo = 0u;
    var hi = ch.vertex_count + 1u;
    while lo < hi {
        let mid = lo + (hi - lo) / 2u;
        if entry(ch, mid).level_up <= n {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    if lo == 0u {
        return entry(ch, 0u).level_up;
    }
    return entry(ch, lo - 1u).level_up;
}

// ---- crowd_core::policy::fixed::level ----
fn fixed_level(c: Candidate, ratio: f32) -> u32 {
    let ch = char_of(c);
    let t = ceil(ratio * f32(ch.triangle_count));
    var tris = ch.triangle_count;
    if !(t >= f32(ch.triangle_count)) {
        // `t.max(0.0) as u32`: NaN and negatives give 0
        let z = rmax(t, 0.0);
        tris = select(0u, u32(z), z > 0.0);
    }
    return max(level_for_triangles(ch, tris), ch.min_level);
}

// ---- crowd_core::policy::screen::level ----
fn screen_level(c: Candidate, pixels: f32) -> u32 {
    let ch = char_of(c);
    let near_distance = rmax(c.distance - c.radius, frame.near);
    let e = (pixels * near_distance) / (frame.projection_scale * c.scale);
    return max(level_for_error(ch, e), ch.min_level);
}

// ---- crowd_core::policy::paper::{weight, share} ----
fn paper_weight(c: Candidate) -> f32 {
    let ch = char_of(c);
    let d = rmax(rmax(c.distance, c.radius), frame.near);
    let r_px = c.radius * frame.projection_scale / d;
    let area = PI * r_px * r_px;
    // param_b is 1 / alpha, divided on the CPU as paper::weight does
    return pow(area / d, frame.param_b) * ch.tri_factor;
}

fn share(lambda: f32, q: f32, lo: u32, hi: u32) -> u32 {
    let s = lambda * q;
    if !(s >= f32(lo)) {
        return lo;
    }
    if s >= f32(hi) {
        return hi;
    }
    return clamp(u32(s), lo, hi);
}

// The level of candidate k with the policy's parameter at `p` (the `total_at` of each policy).
fn level_at(k: u32, p: f32) -> u32 {
    let c = candidates[k];
    switch frame.policy {
        case POLICY_SCREEN: {
            return screen_level(c, p);
        }
        case POLICY_PAPER: {
            let ch = char_of(c);
            return share(p, weights[min(k, arrayLength(&weights) - 1u)], ch.min_level, ch.vertex_count);
        }
        default: {
            return fixed_level(c, p);
        }
    }
}

// The level of the policy's own fill at its own parameter (fixed's `fill`: `full` draws whole).
fn level_own(k: u32) -> u32 {
    if frame.policy == POLICY_FULL {
        return char_of(candidates[k]).vertex_count;
    }
    return level_at(k, frame.param_a);
}

// The budget the search fits: --budget, or for the paper policy min(N, --budget) (set by the CPU).
fn budget() -> u32 {
    return frame.budget;
}

fn sum_exceeds(b: u32) -> bool {
    return state[T_SUM + 1u] != 0u || state[T_SUM] > b;
}

@compute @workgroup_size(256)
fn select_prepare(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let k = linear_id(wg, t);
    if k >= candidate_count() {
        return;
    }
    if frame.policy == POLICY_PAPER {
        if k < arrayLength(&weights) {
            weights[k] = paper_weight(candidates[k]);
        }
        elements[k] = vec4<u32>(0u);
        return;
    }
    elements[k] = vec4<u32>(level_own(k), 0u, 0u, 0u);
}

// After the level sum of select_prepare: whether a budget search is needed, and its interval.
@compute @workgroup_size(1)
fn search_begin() {
    state[B_PHASE] = 0u;
    state[B_COUNT] = 0u;
    let b = budget();
    switch frame.policy {
        case POLICY_PAPER: {
            // lambda = largest_fitting(0, inf, ...): always searched
            state[B_LO] = 0u;
            state[B_HI] = INF_BITS;
            state[B_PHASE] = 1u;
        }
        case POLICY_SCREEN: {
            // smallest_fitting(pixels, inf, ...); fits(pixels) is known false here
            if b != NO_BUDGET && sum_exceeds(b) {
                state[B_LO] = bitcast<u32>(frame.param_a);
                state[B_HI] = INF_BITS;
                state[B_PHASE] = 2u;
            }
        }
        default: {
            // largest_fitting(0, ratio, ...), which first tests the ratio itself
            if b != NO_BUDGET && sum_exceeds(b) {
                state[B_LO] = 0u;
                state[B_HI] = bitcast<u32>(frame.param_a);
                state[B_PHASE] = 1u;
            }
        }
    }
}

// Picks this round's probe (or finishes the search) and sizes the round's dispatches.
@compute @workgroup_size(1)
fn search_probe() {
    let phase = state[B_PHASE];
    var count = 0u;
    if phase == 1u {
        state[B_PROBE] = state[B_HI];
        count = state[T_VISIBLE];
    } else if phase == 2u {
        let lo = state[B_LO];
        let hi = state[B_HI];
        if hi - lo > 1u {
            state[B_PROBE] = lo + (hi - lo) / 2u;
            count = state[T_VISIBLE];
        } else {
            state[B_PHASE] = 3u;
            if frame.policy == POLICY_SCREEN {
                state[B_RESULT] = hi;
            } else {
                state[B_RESULT] = lo;
            }
        }
    }
    state[B_COUNT] = count;
    let g = grid_for(count);
    args[A_EVAL] = g.x;
    args[A_EVAL + 1u] = g.y;
    args[A_EVAL + 2u] = g.z;
}

@compute @workgroup_size(256)
fn search_eval(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let k = linear_id(wg, t);
    if k >= min(state[B_COUNT], candidate_count()) {
        return;
    }
    elements[k] = vec4<u32>(level_at(k, bitcast<f32>(state[B_PROBE])), 0u, 0u, 0u);
}

// After the round's level sum: fits(probe) moves one end of the interval.
@compute @workgroup_size(1)
fn search_update() {
    if state[B_COUNT] == 0u {
        return;
    }
    let probe = state[B_PROBE];
    let b = budget();
    var special = false;
    switch frame.policy {
        case POLICY_SCREEN: {
            special = probe == INF_BITS;
        }
        case POLICY_PAPER: {
            special = probe == 0u;
        }
        default: {
            special = probe == 0u;
        }
    }
    let fits = special || !sum_exceeds(b);
    if state[B_PHASE] == 1u {
        if fits {
            state[B_RESULT] = probe;
            state[B_PHASE] = 3u;
        } else {
            state[B_PHASE] = 2u;
        }
        return;
    }
    if frame.policy == POLICY_SCREEN {
        if fits {
            state[B_HI] = probe;
        } else {
            state[B_LO] = probe;
        }
    } else {
        if fits {
            state[B_LO] = probe;
        } else {
            state[B_HI] = probe;
        }
    }
}

// The search's outcome: (searched, f32 bits of the parameter).
fn search_result() -> vec2<u32> {
    let phase = state[B_PHASE];
    if phase == 3u {
        return vec2<u32>(1u, state[B_RESULT]);
    }
    if phase == 2u {
        // not reached with enough rounds (crowd_gpu::select::SEARCH_ROUNDS); the interval's fitting end
        return vec2<u32>(1u, select(state[B_LO], state[B_HI], frame.policy == POLICY_SCREEN));
    }
    return vec2<u32>(0u, 0u);
}

@compute @workgroup_size(256)
fn select_final(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let k = linear_id(wg, t);
    if k >= candidate_count() {
        return;
    }
    let found = search_result();
    let p = bitcast<f32>(found.y);
    let c = candidates[k];
    let ch = char_of(c);
    var n = 0u;
    switch frame.policy {
        case POLICY_PAPER: {
            // paper step 3: the share rounded down to an offered level, never below min_level
            let s = share(p, weights[min(k, arrayLength(&weights) - 1u)], ch.min_level, ch.vertex_count);
            n = max(offered_at_most(ch, s), ch.min_level);
        }
        case POLICY_SCREEN: {
            n = select(level_own(k), screen_level(c, p), found.x != 0u);
        }
        default: {
            if found.x == 0u {
                n = level_own(k);
            } else if frame.policy == POLICY_FULL && p >= 1.0 {
                n = ch.vertex_count;
            } else {
                n = fixed_level(c, p);
            }
        }
    }
    elements[k] = vec4<u32>(n, 0u, 0u, 0u);
}

// Paper step 4, after the level sum of select_final: the remainder N - sum n handed out in instance
// order, each candidate in turn going up to its next offered level when the step fits, in passes until
// a pass raises none. Sequential as on the CPU (one thread; its cost grows with the visible count).
@compute @workgroup_size(1)
fn paper_remainder() {
    if frame.policy != POLICY_PAPER {
        return;
    }
    let b = budget();
    if state[T_SUM + 1u] != 0u || state[T_SUM] >= b {
        return;
    }
    var left = b - state[T_SUM];
    let count = candidate_count();
    // each raising pass spends at least one vertex of `left`, so this bound is never reached
    for (var round = 0u; round <= b; round++) {
        var raised = false;
        for (var k = 0u; k < count; k++) {
            let o = elements[k].x;
            let ch = char_of(candidates[k]);
            if o + 1u <= ch.vertex_count {
                let next = entry(ch, o + 1u).level_up;
                let step = next - o;
                if step <= left {
                    elements[k].x = next;
                    left -= step;
                    raised = true;
                }
            }
        }
        if !raised || left == 0u {
            break;
        }
    }
}

// The plan scan's input: (n > 0, n, 3 tri_count[n], 0) (crowd_core::plan::allocate).
@compute @workgroup_size(256)
fn select_emit(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let k = linear_id(wg, t);
    if k >= candidate_count() {
        return;
    }
    let n = elements[k].x;
    let tris = entry(char_of(candidates[k]), n).tri_count;
    elements[k] = vec4<u32>(select(0u, 1u, n > 0u), n, 3u * tris, 0u);
}
