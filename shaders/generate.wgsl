// Step 5a of the frame: one thread per triangle of the frame. The triangle finds its plan entry by
// binary search over the index offsets, takes triangle `local` of its character's LOD-ordered list,
// maps each index below the level n by following the collapse map (crowd_core::lod::walk) and offsets
// it into the frame vertex buffer.

@group(0) @binding(0) var<storage, read> plan: array<PlannedInstance>;
@group(0) @binding(1) var<storage, read> instances: array<InstanceRecord>;
@group(0) @binding(2) var<storage, read> characters: array<CharacterRecord>;
// the pool's triangles, three u32 each, character-local
@group(0) @binding(3) var<storage, read> triangles: array<u32>;
@group(0) @binding(4) var<storage, read> collapse: array<u32>;
@group(0) @binding(5) var<storage, read> state: array<u32>;
// this dispatch's chunk of the frame index buffer: triangles chunk.base .. chunk.base + chunk.len
@group(1) @binding(0) var<uniform> chunk: ChunkParams;
@group(1) @binding(1) var<storage, read_write> indices: array<u32>;

// The last plan entry whose index offset is at most `index` (entries with t = 0 never own an index).
fn find_slot(index: u32, count: u32) -> u32 {
    var lo = 0u;
    var hi = count; // answer in [lo, hi)
    while hi - lo > 1u {
        let mid = (lo + hi) / 2u;
        if plan[mid].index_offset <= index {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// crowd_core::lod::walk, with a bound on the steps (collapse[i] < i, so at most i steps; bad data
// cannot hang the GPU or read out of bounds).
fn walk(base: u32, start: u32, n: u32, count: u32) -> u32 {
    var i = start;
    var steps = 0u;
    while i >= n && steps <= count {
        let j = base + i;
        if j >= arrayLength(&collapse) {
            return 0u;
        }
        i = collapse[j];
        steps++;
    }
    return min(i, max(n, 1u) - 1u);
}

@compute @workgroup_size(256)
fn generate(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let local_id = linear_id(wg, t);
    let g = chunk.base + local_id;
    let planned = min(state[S_DRAWN_PLANNED], arrayLength(&plan));
    if local_id >= chunk.len || 3u * local_id + 2u >= arrayLength(&indices)
        || 3u * g + 2u >= state[S_DRAWN_INDICES] || planned == 0u {
        return;
    }
    let p = plan[find_slot(3u * g, planned)];
    let local = g - p.index_offset / 3u;
    let ch = characters[min(instances[p.id].character, arrayLength(&characters) - 1u)];
    let first = 3u * (ch.triangle_offset + min(local, max(ch.triangle_count, 1u) - 1u));
    for (var k = 0u; k < 3u; k++) {
        var i = 0u;
        if first + k < arrayLength(&triangles) {
            i = triangles[first + k];
        }
        indices[3u * local_id + k] = p.vertex_offset + walk(ch.vertex_offset, i, p.n, ch.vertex_count);
    }
}
