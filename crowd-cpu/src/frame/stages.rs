//! The stages of a CPU frame, each a free function over reusable buffers: cull, generate, skin.
//! Each instance's work is written into its own range of the frame buffers (see [`super::split`]).
//! Selection and allocation are crowd-core's ([`crowd_core::policy`], [`crowd_core::plan`]).

use super::split::for_each_group;
use crate::skin::{pose_palette, skin_range, DqsTable, PaletteScratch, Placement, SkinMethod};
#[cfg(doc)]
use crowd_core::cull::cull_instance;
use crowd_core::cull::{CullLanes, Frustum, LANES};
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord, PlannedInstance};
use crowd_core::lod::walk;
use crowd_core::policy::Candidate;
use crowd_core::pool::CharacterPool;
use crowd_core::scene::instance::{clip_time, origin_relative};
use crowd_core::shading::VERTEX_FLAT;
use glam::{Quat, Vec3};
use rayon::prelude::*;
use std::cell::RefCell;

/// Instances per chunk of the cull pass.
pub const CULL_CHUNK: usize = 4096;
/// Planned instances per leaf of the generate and skin passes.
pub const LEAF: usize = 16;

/// Marks a chunk that holds an instance naming a character or clip that does not exist.
const BAD_CHUNK: u32 = u32::MAX;

/// The clip bounds of `inst`, or `None` when it names a character or clip the pool lacks.
#[inline]
pub fn clip_bounds(pool: &CharacterPool, inst: &InstanceRecord) -> Option<[f32; 4]> {
    clip_index(pool, inst).map(|k| pool.clips[k].bounds)
}

/// The index in `pool.clips` of `inst`'s clip, or `None` when it names a character or clip the
/// pool lacks.
#[inline]
pub fn clip_index(pool: &CharacterPool, inst: &InstanceRecord) -> Option<usize> {
    let rec = pool.characters.get(inst.character as usize)?;
    if inst.clip >= rec.clip_count {
        return None;
    }
    let k = rec.clip_offset.checked_add(inst.clip)? as usize;
    (k < pool.clips.len()).then_some(k)
}

/// The cull stage's buffers kept from frame to frame: the candidate blocks and the headings'
/// `(sin, cos)`.
#[derive(Clone, Debug, Default)]
pub struct CullScratch {
    /// One block of [`CULL_CHUNK`] candidates per chunk (sized to the instance count).
    blocks: Vec<Candidate>,
    /// Per instance, the last heading seen (its bits) and its `sin_cos`.
    headings: Vec<Heading>,
}

/// A heading's bits and their `f32::sin_cos`: `sin_cos` is a pure function of the bits, so a
/// matching entry gives exactly what computing it again would. Instances keep their heading from
/// frame to frame (they walk straight on), and `sin_cos` was a third of the cull pass.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Heading {
    bits: u32,
    sin: f32,
    cos: f32,
}

impl Heading {
    #[inline(always)]
    fn of(h: f32) -> Heading {
        let (sin, cos) = h.sin_cos();
        Heading {
            bits: h.to_bits(),
            sin,
            cos,
        }
    }

    /// `h.sin_cos()`, from this entry when it holds `h`'s bits (else computed and stored).
    #[inline(always)]
    fn sin_cos(&mut self, h: f32) -> (f32, f32) {
        if self.bits != h.to_bits() {
            *self = Heading::of(h);
        }
        (self.sin, self.cos)
    }
}

impl CullScratch {
    /// Instances whose heading's `(sin, cos)` is held (the instance count of the last frame).
    pub fn headings(&self) -> usize {
        self.headings.len()
    }

    /// Forgets the headings (as if every instance had turned), so that the next [`cull`]
    /// computes every `sin_cos`: for measuring a frame whose instances all changed.
    pub fn forget_headings(&mut self) {
        // Keyed by a NaN's bits, not 0.0's: scenes often face every instance to heading 0 (grid
        // and column layouts), which would still hit, and scene files refuse non-finite headings.
        // The entry stays true to its key whichever heading it meets.
        self.headings.fill(Heading::of(f32::from_bits(u32::MAX)));
    }
}

/// Culls every instance: fills `margins` (one per instance; NaN for an invalid instance) and
/// `candidates` (the kept ones, in instance order). Each chunk of [`CULL_CHUNK`] instances writes
/// its candidates into its own block of `scratch` (sized to the instance count), and the blocks are
/// then packed together at their prefix-summed offsets. Returns the first invalid instance, if any.
///
/// Each instance's heading `sin_cos` is taken from `scratch` when the heading has not changed since
/// the last frame (the same bits in, the same bits out), and computed otherwise.
///
/// The instances of a chunk go [`LANES`] at a time through [`Frustum::cull_lanes`] (the arithmetic
/// of [`cull_instance`] bit for bit, on SIMD registers), and the kept ones are appended without a
/// branch (every lane's candidate is written, the write position moves only for a kept one).
#[allow(clippy::too_many_arguments)]
pub fn cull(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    frustum: &Frustum,
    eye: Vec3,
    time: f32,
    margins: &mut Vec<f32>,
    counts: &mut Vec<u32>,
    scratch: &mut CullScratch,
    candidates: &mut Vec<Candidate>,
) -> Option<usize> {
    margins.resize(instances.len(), 0.0);
    let blocks = &mut scratch.blocks;
    blocks.resize(instances.len(), Candidate::default());
    scratch.headings.resize(instances.len(), Heading::of(0.0));
    let chunks = instances.len().div_ceil(CULL_CHUNK);
    counts.resize(chunks + 1, 0);
    margins
        .par_chunks_mut(CULL_CHUNK)
        .zip(instances.par_chunks(CULL_CHUNK))
        .zip(blocks.par_chunks_mut(CULL_CHUNK))
        .zip(scratch.headings.par_chunks_mut(CULL_CHUNK))
        .zip(counts[..chunks].par_iter_mut())
        .enumerate()
        .for_each(|(k, ((((m, inst), out), hs), count))| {
            let first = k * CULL_CHUNK;
            *count = cull_chunk(pool, frustum, eye, time, first, inst, hs, m, out);
        });
    if let Some(c) = counts[..chunks].iter().position(|&c| c == BAD_CHUNK) {
        let first = c * CULL_CHUNK;
        let end = (first + CULL_CHUNK).min(instances.len());
        return (first..end).find(|&i| clip_bounds(pool, &instances[i]).is_none());
    }
    pack_blocks(counts, blocks, candidates);
    None
}

/// The packing step of [`cull`] (shared with the bench's per-instance peer): block `k` of `blocks`
/// ([`CULL_CHUNK`] candidates each) holds `counts[k]` kept candidates at its front, for every
/// chunk `k` but the last slot of `counts`; they are copied back to back into `candidates`
/// (resized), in chunk order. `counts` becomes its exclusive prefix sums in place (the last slot,
/// the total).
pub fn pack_blocks(counts: &mut [u32], blocks: &[Candidate], candidates: &mut Vec<Candidate>) {
    let chunks = counts.len().saturating_sub(1);
    if let Some(last) = counts.last_mut() {
        *last = 0;
    }
    let mut sum = 0u32;
    for c in counts.iter_mut() {
        let n = *c;
        *c = sum;
        sum += n;
    }
    candidates.resize(sum as usize, Candidate::default());
    let starts = &counts[..];
    for_each_group(
        candidates,
        0..chunks,
        4,
        &|g| starts[g] as usize,
        &|g, out| {
            let first = g * CULL_CHUNK;
            out.copy_from_slice(&blocks[first..first + out.len()]);
        },
    );
}

/// One chunk of [`cull`]: instances `inst` (the first being instance `first`, with their heading
/// entries `hs`) into their margins `m` and their candidates at the front of `out`; returns how
/// many were kept, or [`BAD_CHUNK`].
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn cull_chunk(
    pool: &CharacterPool,
    frustum: &Frustum,
    eye: Vec3,
    time: f32,
    first: usize,
    inst: &[InstanceRecord],
    hs: &mut [Heading],
    m: &mut [f32],
    out: &mut [Candidate],
) -> u32 {
    let mut kept = 0usize;
    let mut bad = false;
    let mut lanes = CullLanes::default();
    let mut valid = [false; LANES];
    for (b, batch) in inst.chunks(LANES).enumerate() {
        for (j, i) in batch.iter().enumerate() {
            let bounds = clip_bounds(pool, i);
            valid[j] = bounds.is_some();
            // An invalid lane computes on zeros; its result is replaced below.
            let sc = hs[b * LANES + j].sin_cos(i.heading);
            lanes.set(j, i, bounds.unwrap_or_default(), sc);
        }
        let r = frustum.cull_lanes(&lanes, eye, time);
        let base = b * LANES;
        for (j, i) in batch.iter().enumerate() {
            let margin = if valid[j] { r.margin[j] } else { f32::NAN };
            bad |= !valid[j];
            m[base + j] = margin;
            // `kept <= base + j < out.len()`: the slot exists whether or not this one is kept.
            out[kept] = Candidate {
                id: (first + base + j) as u32,
                character: i.character,
                distance: r.distance[j],
                radius: r.radius[j],
                scale: i.scale,
            };
            kept += Frustum::keeps(margin) as usize;
        }
    }
    if bad {
        BAD_CHUNK
    } else {
        kept as u32
    }
}

/// The instance-local index lists of the (character, level) pairs the frames use, each extracted
/// once and shared by every instance at that level (most of a crowd shares a few levels per
/// character) and kept from call to call: a crowd's levels change little from one frame to the
/// next, and the two phases of an occlusion frame use the same ones (the walks of the lists were
/// most of the generate stage: 170k indices walked for phase 1 of the default frame, 26k to
/// 87k for the rest). Lists belong to one pool: a call with another pool (other records, or
/// other collapse and triangle arrays) starts afresh, and past [`LEVEL_CACHE_CAP`] indices the
/// cache is emptied before the frame's lists are made.
#[derive(Clone, Debug, Default)]
pub struct LevelCache {
    /// Per character, per level: where its list starts in `local`, or `NONE`.
    start: Vec<Vec<u32>>,
    /// The (character, level) pairs with a list, in the order of their lists.
    keys: Vec<(u32, PlannedInstance)>,
    /// The lists, back to back: triangles `0..t` of the level, each index walked below `n`.
    local: Vec<u32>,
    /// The pool the lists were made from: its records and its collapse and triangle arrays'
    /// addresses and lengths.
    pool: Option<PoolIdentity>,
    /// Lists made by the last call.
    made: usize,
}

/// What tells one pool's lists from another's, without reading the pool's arrays.
#[derive(Clone, Debug, PartialEq)]
struct PoolIdentity {
    records: Vec<crowd_core::pool::CharacterRecord>,
    collapse: (usize, usize),
    triangles: (usize, usize),
}

impl PoolIdentity {
    fn of(pool: &CharacterPool) -> Self {
        PoolIdentity {
            records: pool.characters.clone(),
            collapse: Self::array(&pool.collapse),
            triangles: Self::array(&pool.triangles),
        }
    }

    /// Whether `pool` is the one this was taken of (without cloning its records, as `of` does:
    /// this runs every call).
    fn matches(&self, pool: &CharacterPool) -> bool {
        self.records == pool.characters
            && self.collapse == Self::array(&pool.collapse)
            && self.triangles == Self::array(&pool.triangles)
    }

    fn array<T>(a: &[T]) -> (usize, usize) {
        (a.as_ptr() as usize, a.len())
    }
}

/// The most indices a [`LevelCache`] keeps (16 MiB): one default frame's lists were 196k to 250k
/// indices (its two phases, session 6, before the cache), and a cache that has grown past it is
/// emptied and refilled with one frame's.
pub const LEVEL_CACHE_CAP: usize = 4 << 20;

const NONE: u32 = u32::MAX;

impl LevelCache {
    /// Distinct (character, level) pairs the cache holds lists for.
    pub fn levels(&self) -> usize {
        self.keys.len()
    }

    /// Lists the last call had to make (the rest it found made).
    pub fn made(&self) -> usize {
        self.made
    }

    /// Forgets every list.
    pub fn clear(&mut self) {
        for (c, e) in self.keys.drain(..) {
            self.start[c as usize][e.n as usize] = NONE;
        }
        self.local.clear();
    }

    /// Makes sure the cache holds the lists of `pool` only, sized for its characters.
    fn for_pool(&mut self, pool: &CharacterPool) {
        if !self.pool.as_ref().is_some_and(|p| p.matches(pool)) {
            self.keys.clear();
            self.local.clear();
            self.start = pool
                .characters
                .iter()
                .map(|r| vec![NONE; r.vertex_count as usize + 1])
                .collect();
            self.pool = Some(PoolIdentity::of(pool));
        }
        if self.local.len() > LEVEL_CACHE_CAP {
            self.clear();
        }
    }
}

/// Writes every planned instance's triangles at its level into `indices` (resized): triangles
/// `0..t` of its character, each index walked through the collapse map below `n` ([`walk`]), plus
/// the instance's `vertex_offset`. The walks are done once per (character, level) in `cache`, then
/// copied with the offset added.
pub fn generate(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    plan: &FramePlan,
    cache: &mut LevelCache,
    indices: &mut Vec<u32>,
) {
    indices.resize(3 * plan.triangles as usize, 0);
    generate_entries(pool, instances, &plan.instances, cache, indices);
}

/// [`generate`] for plan `entries` only (consecutive in the index buffer), into `out`, which
/// starts at the first entry's `index_offset` and ends after the last one's indices: the
/// two-phase frame writes phase 2's after phase 1's were drawn, without writing phase 1's again.
pub fn generate_entries(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    entries: &[PlannedInstance],
    cache: &mut LevelCache,
    out: &mut [u32],
) {
    cache.for_pool(pool);
    // The lists this call needs and the cache lacks, appended.
    let (first_key, first_index) = (cache.keys.len(), cache.local.len());
    let mut len = first_index;
    for e in entries {
        let c = instances[e.id as usize].character;
        let slot = &mut cache.start[c as usize][e.n as usize];
        if *slot == NONE {
            *slot = len as u32;
            cache.keys.push((
                c,
                PlannedInstance {
                    index_offset: len as u32,
                    vertex_offset: 0,
                    ..*e
                },
            ));
            len += 3 * e.t as usize;
        }
    }
    cache.made = cache.keys.len() - first_key;
    cache.local.resize(len, 0);
    let keys = &cache.keys[..];
    let kstart = |g: usize| keys.get(g).map_or(len, |k| k.1.index_offset as usize) - first_index;
    for_each_group(
        &mut cache.local[first_index..],
        first_key..keys.len(),
        1,
        &kstart,
        &|g, out| {
            let (c, e) = &keys[g];
            write_indices(pool, *c as usize, e, out);
        },
    );

    let p = entries;
    let base = p.first().map_or(0, |e| e.index_offset as usize);
    let end = base + out.len();
    let start = |g: usize| p.get(g).map_or(end, |e| e.index_offset as usize) - base;
    let (table, local) = (&cache.start, &cache.local);
    for_each_group(out, 0..p.len(), LEAF, &start, &|g, out| {
        let e = &p[g];
        let c = instances[e.id as usize].character as usize;
        let from = table[c][e.n as usize] as usize;
        let n = out.len();
        for (o, &l) in out.iter_mut().zip(&local[from..from + n]) {
            *o = l + e.vertex_offset;
        }
    });
}

/// One instance's indices: triangles `0..t` of character `c`, each index walked below `n`, plus the
/// vertex offset.
#[inline]
pub fn write_indices(pool: &CharacterPool, c: usize, e: &PlannedInstance, out: &mut [u32]) {
    let tris = &pool.triangles_of(c)[..e.t as usize];
    let collapse = pool.collapse_of(c);
    for (o, tri) in out.chunks_exact_mut(3).zip(tris) {
        for k in 0..3 {
            o[k] = walk(collapse, tri[k], e.n) + e.vertex_offset;
        }
    }
}

thread_local! {
    static SCRATCH: RefCell<PaletteScratch> = RefCell::new(PaletteScratch::default());
}

/// Skins every planned instance's first `n` vertices into `vertices` (resized): camera-relative
/// positions, world normals, UVs, the plan slot, the material and the flat flag. The per-vertex loop
/// is [`crate::skin`]'s; `dqs` is needed for [`SkinMethod::DualQuat`].
#[allow(clippy::too_many_arguments)]
pub fn skin(
    pool: &CharacterPool,
    dqs: Option<&DqsTable>,
    method: SkinMethod,
    instances: &[InstanceRecord],
    plan: &FramePlan,
    eye: Vec3,
    time: f32,
    vertices: &mut Vec<FrameVertex>,
) {
    vertices.resize(plan.vertices as usize, FrameVertex::default());
    let entries = &plan.instances[..];
    skin_entries(
        pool,
        dqs,
        method,
        instances,
        entries,
        0,
        (eye, time),
        vertices,
    );
}

/// Skins plan `entries` (slots `first_slot..`, consecutive in the vertex buffer) into `out`, which
/// starts at the first entry's `vertex_offset` and ends after the last one's vertices.
#[allow(clippy::too_many_arguments)]
pub fn skin_entries(
    pool: &CharacterPool,
    dqs: Option<&DqsTable>,
    method: SkinMethod,
    instances: &[InstanceRecord],
    entries: &[PlannedInstance],
    first_slot: usize,
    (eye, time): (Vec3, f32),
    out: &mut [FrameVertex],
) {
    let base = entries.first().map_or(0, |e| e.vertex_offset as usize);
    let end = base + out.len();
    let start = |g: usize| entries.get(g).map_or(end, |e| e.vertex_offset as usize);
    for_each_group(out, 0..entries.len(), LEAF, &start, &|g, out| {
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let e = &entries[g];
            skin_instance(
                pool,
                dqs,
                method,
                &instances[e.id as usize],
                e,
                (first_slot + g) as u32,
                eye,
                time,
                &mut s,
                out,
            );
        })
    });
}

/// The instance's placement at scene time `time`: rotation about +Y by its heading, its scale, and
/// the camera-relative origin of [`origin_relative`] (the same arithmetic as culling).
#[inline]
pub fn placement(inst: &InstanceRecord, eye: Vec3, time: f32) -> Placement {
    Placement {
        rotation: Quat::from_rotation_y(inst.heading),
        scale: inst.scale,
        translation: origin_relative(inst, eye, time),
    }
}

/// Skins one instance's first `e.n` vertices into `out`: its palette at [`clip_time`]
/// ([`pose_palette`]: two baked frames blended, composed with [`placement`]), then the per-vertex
/// loop; flat-shaded characters get [`VERTEX_FLAT`].
#[allow(clippy::too_many_arguments)]
pub fn skin_instance(
    pool: &CharacterPool,
    dqs: Option<&DqsTable>,
    method: SkinMethod,
    inst: &InstanceRecord,
    e: &PlannedInstance,
    slot: u32,
    eye: Vec3,
    time: f32,
    scratch: &mut PaletteScratch,
    out: &mut [FrameVertex],
) {
    let c = inst.character as usize;
    let rec = &pool.characters[c];
    let clip = &pool.clips[(rec.clip_offset + inst.clip) as usize];
    let method = if dqs.is_some() {
        method
    } else {
        SkinMethod::Linear
    };
    pose_palette(
        pool,
        dqs,
        clip,
        clip_time(inst, time),
        &placement(inst, eye, time),
        method,
        scratch,
    );
    let verts = &pool.vertices_of(c)[..e.n as usize];
    skin_range(verts, out, scratch.palette(method), slot);
    if rec.flags & 1 != 0 {
        for v in out.iter_mut() {
            v.set_flags(VERTEX_FLAT);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crowd_core::cull::cull_instance;
    use crowd_core::pool::{CharacterRecord, ClipRecord};
    use crowd_core::scene::Camera;

    fn pool() -> CharacterPool {
        let mut pool = CharacterPool::default();
        pool.characters.push(CharacterRecord {
            clip_count: 2,
            ..Default::default()
        });
        for b in [[0.0, 0.9, 0.1, 1.0], [0.2, 0.4, -0.3, 0.6]] {
            pool.clips.push(ClipRecord {
                bounds: b,
                ..Default::default()
            });
        }
        pool
    }

    /// A spread of instances around the default camera, some degenerate.
    fn instances(n: usize, turn: f32) -> Vec<InstanceRecord> {
        let odd = [0.0, -0.0, f32::NAN, f32::INFINITY, 1e-40, 1e30];
        (0..n)
            .map(|k| {
                let f = k as f32;
                let mut i = InstanceRecord {
                    position: [(f * 0.37).sin() * 60.0, 0.0, (f * 0.11).cos() * 90.0],
                    heading: f * 0.7 + turn,
                    scale: 0.5 + (k % 5) as f32 * 0.3,
                    clip: (k % 2) as u32,
                    walk_speed: (k % 3) as f32,
                    ..Default::default()
                };
                if k % 97 == 0 {
                    i.heading = odd[k % odd.len()];
                    i.scale = odd[(k / 7) % odd.len()];
                }
                i
            })
            .collect()
    }

    /// `cull` against `cull_instance` one instance at a time: margins bit for bit, the kept ones
    /// in order with their spheres.
    fn check(pool: &CharacterPool, inst: &[InstanceRecord], scratch: &mut CullScratch) {
        let cam = Camera::default();
        let f = Frustum::from_view_proj(&cam.view_proj_relative());
        let (mut margins, mut counts, mut cands) = (Vec::new(), Vec::new(), Vec::new());
        let bad = cull(
            pool,
            inst,
            &f,
            cam.position,
            1.5,
            &mut margins,
            &mut counts,
            scratch,
            &mut cands,
        );
        assert_eq!(bad, None);
        let mut want = Vec::new();
        for (k, i) in inst.iter().enumerate() {
            let b = clip_bounds(pool, i).unwrap();
            let (s, m) = cull_instance(&f, i, b, cam.position, 1.5);
            assert_eq!(margins[k].to_bits(), m.to_bits(), "margin of instance {k}");
            if Frustum::keeps(m) {
                want.push((k as u32, s.center.length(), s.radius, i.scale));
            }
        }
        assert_eq!(cands.len(), want.len());
        for (c, w) in cands.iter().zip(&want) {
            assert_eq!(c.id, w.0);
            // NaN as NaN: Rust leaves a NaN's bits unspecified (see crowd_core::cull's tests).
            let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
            assert!(same(c.distance, w.1) && same(c.radius, w.2) && same(c.scale, w.3));
        }
    }

    #[test]
    fn cull_agrees_with_cull_instance_frame_after_frame() {
        let pool = pool();
        let mut scratch = CullScratch::default();
        let a = instances(3 * CULL_CHUNK + 13, 0.0);
        check(&pool, &a, &mut scratch);
        // The same headings again (from the cache), then every heading turned, then fewer
        // instances, then more.
        check(&pool, &a, &mut scratch);
        let b = instances(3 * CULL_CHUNK + 13, 0.25);
        check(&pool, &b, &mut scratch);
        check(&pool, &b[..CULL_CHUNK + 5], &mut scratch);
        check(&pool, &instances(4 * CULL_CHUNK, 0.5), &mut scratch);
        scratch.forget_headings();
        check(&pool, &a, &mut scratch);
        assert_eq!(scratch.headings(), a.len());
    }

    #[test]
    fn an_instance_naming_a_missing_clip_is_reported() {
        let pool = pool();
        let mut inst = instances(CULL_CHUNK + 40, 0.0);
        inst[CULL_CHUNK + 7].clip = 2;
        let cam = Camera::default();
        let f = Frustum::from_view_proj(&cam.view_proj_relative());
        let (mut margins, mut counts, mut cands) = (Vec::new(), Vec::new(), Vec::new());
        let bad = cull(
            &pool,
            &inst,
            &f,
            cam.position,
            1.0,
            &mut margins,
            &mut counts,
            &mut CullScratch::default(),
            &mut cands,
        );
        assert_eq!(bad, Some(CULL_CHUNK + 7));
        assert!(margins[CULL_CHUNK + 7].is_nan());
    }
}
