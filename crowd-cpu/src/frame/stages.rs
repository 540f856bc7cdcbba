//! The stages of a CPU frame, each a free function over reusable buffers: cull, generate, skin.
//! Each instance's work is written into its own range of the frame buffers (see [`super::split`]).
//! Selection and allocation are crowd-core's ([`crowd_core::policy`], [`crowd_core::plan`]).

use super::split::for_each_group;
use crate::skin::{pose_palette, skin_range, DqsTable, PaletteScratch, Placement, SkinMethod};
use crowd_core::cull::{cull_instance, Frustum};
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
    let rec = pool.characters.get(inst.character as usize)?;
    if inst.clip >= rec.clip_count {
        return None;
    }
    pool.clips
        .get((rec.clip_offset + inst.clip) as usize)
        .map(|c| c.bounds)
}

/// Culls every instance: fills `margins` (one per instance; NaN for an invalid instance) and
/// `candidates` (the kept ones, in instance order). Each chunk of [`CULL_CHUNK`] instances writes
/// its candidates into its own block of `scratch` (sized to the instance count), and the blocks are
/// then packed together at their prefix-summed offsets. Returns the first invalid instance, if any.
#[allow(clippy::too_many_arguments)]
pub fn cull(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    frustum: &Frustum,
    eye: Vec3,
    time: f32,
    margins: &mut Vec<f32>,
    counts: &mut Vec<u32>,
    scratch: &mut Vec<Candidate>,
    candidates: &mut Vec<Candidate>,
) -> Option<usize> {
    margins.resize(instances.len(), 0.0);
    scratch.resize(instances.len(), Candidate::default());
    let chunks = instances.len().div_ceil(CULL_CHUNK);
    counts.resize(chunks + 1, 0);
    margins
        .par_chunks_mut(CULL_CHUNK)
        .zip(instances.par_chunks(CULL_CHUNK))
        .zip(scratch.par_chunks_mut(CULL_CHUNK))
        .zip(counts[..chunks].par_iter_mut())
        .enumerate()
        .for_each(|(k, (((m, inst), out), count))| {
            let mut kept = 0usize;
            let mut bad = false;
            for (j, (m, i)) in m.iter_mut().zip(inst).enumerate() {
                let Some(b) = clip_bounds(pool, i) else {
                    bad = true;
                    *m = f32::NAN;
                    continue;
                };
                let (s, margin) = cull_instance(frustum, i, b, eye, time);
                *m = margin;
                if Frustum::keeps(margin) {
                    out[kept] = Candidate {
                        id: (k * CULL_CHUNK + j) as u32,
                        character: i.character,
                        distance: s.center.length(),
                        radius: s.radius,
                        scale: i.scale,
                    };
                    kept += 1;
                }
            }
            *count = if bad { BAD_CHUNK } else { kept as u32 };
        });
    if let Some(c) = counts[..chunks].iter().position(|&c| c == BAD_CHUNK) {
        let first = c * CULL_CHUNK;
        let end = (first + CULL_CHUNK).min(instances.len());
        return (first..end).find(|&i| clip_bounds(pool, &instances[i]).is_none());
    }
    // Exclusive prefix sums of the counts, in place (counts[chunks] becomes the total).
    counts[chunks] = 0;
    let mut sum = 0u32;
    for c in counts.iter_mut() {
        let n = *c;
        *c = sum;
        sum += n;
    }
    candidates.resize(sum as usize, Candidate::default());
    let starts = &counts[..];
    let scratch = &scratch[..];
    for_each_group(
        candidates,
        0..chunks,
        4,
        &|g| starts[g] as usize,
        &|g, out| {
            let first = g * CULL_CHUNK;
            out.copy_from_slice(&scratch[first..first + out.len()]);
        },
    );
    None
}

/// The instance-local index lists of the (character, level) pairs a frame uses, extracted once per
/// frame and shared by every instance at that level (most of a crowd shares a few levels per
/// character). Buffers are reused from frame to frame.
#[derive(Clone, Debug, Default)]
pub struct LevelCache {
    /// Per character, per level: where its list starts in `local`, or `NONE`.
    start: Vec<Vec<u32>>,
    /// The (character, level) pairs of the current frame, in the order of their lists.
    keys: Vec<(u32, PlannedInstance)>,
    /// The lists, back to back: triangles `0..t` of the level, each index walked below `n`.
    local: Vec<u32>,
}

const NONE: u32 = u32::MAX;

impl LevelCache {
    /// Distinct (character, level) pairs extracted for the last frame.
    pub fn levels(&self) -> usize {
        self.keys.len()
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
    // Forget last frame's levels; size the tables for this pool.
    for (c, e) in cache.keys.drain(..) {
        cache.start[c as usize][e.n as usize] = NONE;
    }
    if cache.start.len() != pool.characters.len() {
        cache.start = pool
            .characters
            .iter()
            .map(|r| vec![NONE; r.vertex_count as usize + 1])
            .collect();
    }
    let p = &plan.instances[..];
    let mut len = 0usize;
    for e in p {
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
    cache.local.resize(len, 0);
    let keys = &cache.keys[..];
    let kstart = |g: usize| keys.get(g).map_or(len, |k| k.1.index_offset as usize);
    for_each_group(&mut cache.local, 0..keys.len(), 1, &kstart, &|g, out| {
        let (c, e) = &keys[g];
        write_indices(pool, *c as usize, e, out);
    });

    let total = 3 * plan.triangles as usize;
    indices.resize(total, 0);
    let start = |g: usize| p.get(g).map_or(total, |e| e.index_offset as usize);
    let (table, local) = (&cache.start, &cache.local);
    for_each_group(indices, 0..p.len(), LEAF, &start, &|g, out| {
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
    let p = &plan.instances[..];
    let total = plan.vertices as usize;
    vertices.resize(total, FrameVertex::default());
    let start = |g: usize| p.get(g).map_or(total, |e| e.vertex_offset as usize);
    for_each_group(vertices, 0..p.len(), LEAF, &start, &|g, out| {
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let e = &p[g];
            skin_instance(
                pool,
                dqs,
                method,
                &instances[e.id as usize],
                e,
                g as u32,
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
