//! Allocation (DESIGN.md "One frame", step 4): exclusive prefix sums, in instance order, of each
//! visible instance's vertex count `n_i` and index count `3 * tri_count[n_i]`, giving its range in the
//! frame's one vertex buffer and one index buffer. Integer sums in a fixed order: deterministic.

use crate::error::{CoreError, Result};
use crate::frame::{FramePlan, PlannedInstance};
use crate::policy::{Candidate, SelectInput};

/// Fills `plan` (its buffers reused) from the candidates of `input` and their chosen `levels`.
/// Candidates given no vertices are left out and counted as culled, with the `instance_count -
/// candidates` the frustum culled. Fails, leaving the plan empty, when the frame's vertices or
/// indices exceed `max_vertices` or `u32` offsets.
pub fn allocate(
    input: &SelectInput<'_>,
    levels: &[u32],
    instance_count: usize,
    max_vertices: u64,
    plan: &mut FramePlan,
) -> Result<()> {
    plan.instances.clear();
    plan.vertices = 0;
    plan.triangles = 0;
    plan.culled = instance_count.saturating_sub(input.candidates.len()) as u32;
    let (v, t) = lay_out(input, input.candidates, levels, (0, 0), |e| {
        plan.instances.push(e)
    });
    // Candidates given level 0.
    plan.culled += (levels.len().min(input.candidates.len()) - plan.instances.len()) as u32;
    if let Err(e) = check_limits(v, t, max_vertices) {
        plan.instances.clear();
        return Err(e);
    }
    plan.vertices = v;
    plan.triangles = t;
    Ok(())
}

/// Triangles of level `n` of candidate `c`'s character (`n` clamped to its table).
#[inline]
pub fn level_triangles(input: &SelectInput<'_>, c: &Candidate, n: u32) -> u32 {
    let lod = input.lod(c);
    lod.tri_count[(n as usize).min(lod.tri_count.len() - 1)]
}

/// Gives `put` the plan entry of every candidate of `candidates` with a level above 0 in
/// `levels`, in their order, with offsets from `(vertices, triangles)` on (indices are three per
/// triangle); returns the sums after the last. The offsets are cut to `u32`: check the totals
/// ([`check_limits`]) before trusting them. [`allocate`] is one run of it over a frame; a backend
/// that allocates in chunks runs it once per chunk from the chunk's exclusive sums.
pub fn lay_out(
    input: &SelectInput<'_>,
    candidates: &[Candidate],
    levels: &[u32],
    (mut v, mut t): (u64, u64),
    mut put: impl FnMut(PlannedInstance),
) -> (u64, u64) {
    for (c, &n) in candidates.iter().zip(levels) {
        if n == 0 {
            continue;
        }
        let tris = level_triangles(input, c, n);
        put(PlannedInstance {
            id: c.id,
            n,
            t: tris,
            vertex_offset: v as u32,
            index_offset: (3 * t) as u32,
        });
        v += n as u64;
        t += tris as u64;
    }
    (v, t)
}

/// The limits of a frame of `vertices` vertices and `triangles` triangles: an error (suggesting a
/// budget) past `max_vertices` or `u32::MAX` vertices, or past `u32::MAX` indices. Shared by
/// [`allocate`] and any backend that allocates in its own pass, so that both refuse the same
/// frames with the same words.
pub fn check_limits(vertices: u64, triangles: u64, max_vertices: u64) -> Result<()> {
    let limit = max_vertices.min(u32::MAX as u64);
    let indices = triangles.saturating_mul(3);
    if vertices <= limit && indices <= u32::MAX as u64 {
        return Ok(());
    }
    let (what, limit) = if vertices > limit {
        (format!("{vertices} frame vertices"), limit)
    } else {
        (format!("{indices} frame indices"), u32::MAX as u64)
    };
    Err(CoreError::Limit {
        context: "frame plan".into(),
        what: format!("{what} (lower the detail or set a --budget)"),
        limit,
    })
}
