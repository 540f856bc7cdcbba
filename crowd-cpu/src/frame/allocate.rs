//! The allocate stage on every thread: [`crowd_core::plan::allocate`]'s plan, made in two
//! parallel passes over chunks of candidates.
//!
//! 1. Each chunk sums its kept instances, vertices and triangles.
//! 2. An exclusive scan of those sums (one per chunk, on the calling thread) gives each chunk its
//!    first plan slot and offsets; the frame's limits are checked on the totals before anything
//!    is written.
//! 3. Each chunk writes its entries into its own range of the plan.
//!
//! All sums are integers, so the plan is the sequential one bit for bit, whatever the thread split
//! (tests compare them). The fused pass ([`super::fused`]) allocates inside its own pass; this is
//! the stage for the frames that select apart (`paper`, a frame over its budget).

use super::split::for_each_group;
use crowd_core::frame::{FramePlan, PlannedInstance};
use crowd_core::plan::{check_limits, lay_out, level_triangles};
use crowd_core::policy::SelectInput;
use rayon::prelude::*;

/// Candidates per chunk: large enough that the per-chunk sums are few (a million candidates make
/// 62), small enough that both threads get several.
const CHUNK: usize = 1 << 14;

/// Per chunk of candidates: instances kept (`n > 0`), their vertices and their triangles.
#[derive(Clone, Copy, Debug, Default)]
struct ChunkSums {
    kept: usize,
    vertices: u64,
    triangles: u64,
}

/// The chunk sums, kept from frame to frame.
#[derive(Clone, Debug, Default)]
pub struct AllocateScratch {
    sums: Vec<ChunkSums>,
    /// Exclusive scan of `sums`, plus the totals at the end.
    starts: Vec<ChunkSums>,
}

/// Threads from which [`allocate`] runs [`allocate_parallel`]. It reads and writes everything
/// twice (sums, then entries) and is bound by memory, so with two threads it loses to the
/// sequential loop at every size measured (session 5, `frame` bench rows `allocate` and
/// `allocate-parallel`, wall: 0.080 against 0.130 ms at 20,000 instances, 0.58 against 0.83 at
/// 100,000, 4.5 against 5.6 at 1,000,000, on this project's 2-core machine); more threads are
/// left to it, untimed (`allocate-parallel` times it on another machine).
pub const PARALLEL_FROM_THREADS: usize = 4;

/// The frame's allocate stage: [`crowd_core::plan::allocate`] on fewer than
/// [`PARALLEL_FROM_THREADS`] threads, else [`allocate_parallel`]. The same plan and the same
/// errors either way.
pub fn allocate(
    input: &SelectInput<'_>,
    levels: &[u32],
    instance_count: usize,
    max_vertices: u64,
    plan: &mut FramePlan,
    scratch: &mut AllocateScratch,
) -> crowd_core::error::Result<()> {
    if rayon::current_num_threads() < PARALLEL_FROM_THREADS {
        return crowd_core::plan::allocate(input, levels, instance_count, max_vertices, plan);
    }
    allocate_parallel(input, levels, instance_count, max_vertices, plan, scratch)
}

/// [`crowd_core::plan::allocate`] on the rayon pool: the same plan, the same errors.
pub fn allocate_parallel(
    input: &SelectInput<'_>,
    levels: &[u32],
    instance_count: usize,
    max_vertices: u64,
    plan: &mut FramePlan,
    scratch: &mut AllocateScratch,
) -> crowd_core::error::Result<()> {
    let count = input.candidates.len().min(levels.len());
    let (candidates, levels) = (&input.candidates[..count], &levels[..count]);
    plan.instances.clear();
    plan.vertices = 0;
    plan.triangles = 0;
    plan.culled = instance_count.saturating_sub(input.candidates.len()) as u32;

    scratch.sums.clear();
    candidates
        .par_chunks(CHUNK)
        .zip(levels.par_chunks(CHUNK))
        .map(|(cs, ls)| {
            let mut s = ChunkSums::default();
            for (c, &n) in cs.iter().zip(ls) {
                if n != 0 {
                    s.kept += 1;
                    s.vertices += n as u64;
                    s.triangles += level_triangles(input, c, n) as u64;
                }
            }
            s
        })
        .collect_into_vec(&mut scratch.sums);

    scratch.starts.clear();
    let mut at = ChunkSums::default();
    for s in &scratch.sums {
        scratch.starts.push(at);
        at.kept += s.kept;
        at.vertices += s.vertices;
        at.triangles += s.triangles;
    }
    scratch.starts.push(at);
    plan.culled += (count - at.kept) as u32;
    check_limits(at.vertices, at.triangles, max_vertices)?;

    plan.instances.resize(at.kept, PlannedInstance::default());
    let starts = &scratch.starts;
    let chunks = scratch.sums.len();
    for_each_group(
        &mut plan.instances,
        0..chunks,
        1,
        &|g| starts[g].kept,
        &|g, out| {
            let range = g * CHUNK..((g + 1) * CHUNK).min(count);
            let mut slots = out.iter_mut();
            let from = (starts[g].vertices, starts[g].triangles);
            // The totals were checked: every offset fits.
            lay_out(
                input,
                &candidates[range.clone()],
                &levels[range],
                from,
                |e| {
                    if let Some(slot) = slots.next() {
                        *slot = e;
                    }
                },
            );
        },
    );
    plan.vertices = at.vertices;
    plan.triangles = at.triangles;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crowd_core::policy::{Candidate, View};
    use crowd_core::pool::{CharacterPool, CharacterRecord};

    /// Two characters with small triangle tables (level `n` has `tri_count[n]` triangles).
    fn pool() -> CharacterPool {
        let mut pool = CharacterPool::default();
        for tri in [&[0u32, 0, 1, 2, 2, 3, 5][..], &[1, 1, 2, 4]] {
            pool.characters.push(CharacterRecord {
                vertex_count: tri.len() as u32 - 1,
                triangle_count: *tri.last().unwrap(),
                lod_offset: pool.tri_count.len() as u32,
                ..Default::default()
            });
            pool.tri_count.extend_from_slice(tri);
            pool.lod_error
                .extend(tri.iter().rev().map(|&t| t as f32 * 0.01));
            pool.level_up.extend(0..tri.len() as u32);
        }
        pool
    }

    #[test]
    fn the_parallel_plan_is_the_sequential_one_and_fails_the_same_way() {
        let pool = pool();
        let mut scratch = AllocateScratch::default();
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        // Several chunks and a partial last one; none, one, and levels shorter than candidates.
        for (count, levels_len, max_vertices) in [
            (0, 0, u64::MAX),
            (1, 1, u64::MAX),
            (3 * CHUNK + 17, 3 * CHUNK + 17, u64::MAX),
            (2 * CHUNK + 5, CHUNK + 3, u64::MAX),
            (CHUNK + 1, CHUNK + 1, 1_000),
        ] {
            let candidates: Vec<Candidate> = (0..count)
                .map(|k| Candidate {
                    id: (3 * k + 1) as u32,
                    character: (next() % 2) as u32,
                    distance: 10.0,
                    radius: 1.0,
                    scale: 1.0,
                })
                .collect();
            let levels: Vec<u32> = candidates[..levels_len]
                .iter()
                .map(|c| {
                    (next() % (pool.characters[c.character as usize].vertex_count as u64 + 2))
                        as u32
                })
                .collect();
            let view = View {
                projection_scale: 600.0,
                near: 0.1,
            };
            let input = SelectInput::new(&pool, view, &candidates);
            let instances = 4 * count + 9;
            let (mut want, mut got) = (FramePlan::default(), FramePlan::default());
            got.instances.push(PlannedInstance::default()); // stale: must be cleared
            let w = crowd_core::plan::allocate(&input, &levels, instances, max_vertices, &mut want);
            let g = allocate_parallel(
                &input,
                &levels,
                instances,
                max_vertices,
                &mut got,
                &mut scratch,
            );
            let g_ok = g.is_ok();
            assert_eq!(
                w.map_err(|e| e.to_string()),
                g.map_err(|e| e.to_string()),
                "{count} candidates"
            );
            assert_eq!(want, got, "{count} candidates");
            // Both share `plan::lay_out`, so check the plan on its own terms too: the kept
            // candidates in order, each with its level's triangles, at the prefix sums.
            if g_ok {
                let kept: Vec<(&Candidate, u32)> = candidates
                    .iter()
                    .zip(&levels)
                    .filter(|(_, &n)| n > 0)
                    .map(|(c, &n)| (c, n))
                    .collect();
                assert_eq!(got.instances.len(), kept.len());
                let (mut v, mut t) = (0u64, 0u64);
                for (e, (c, n)) in got.instances.iter().zip(kept) {
                    let lod = input.lod(c);
                    let tris = lod.tri_count[(n as usize).min(lod.tri_count.len() - 1)];
                    assert_eq!((e.id, e.n, e.t), (c.id, n, tris));
                    assert_eq!((e.vertex_offset as u64, e.index_offset as u64), (v, 3 * t));
                    v += n as u64;
                    t += tris as u64;
                }
                assert_eq!((got.vertices, got.triangles), (v, t));
                // Culled: the frustum's, and the candidates given level 0.
                let level_zero = levels_len - got.instances.len();
                assert_eq!(got.culled as usize, instances - count + level_zero);
            }
        }
    }
}
