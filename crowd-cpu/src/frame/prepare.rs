//! From a scene's characters to a [`CharacterPool`]: each character's progressive mesh and clip bakes,
//! built in parallel (one task per character: a scene has few characters and many instances).

use crowd_core::anim::cache::bake_clip_cached;
use crowd_core::anim::{bake_all, BakeOptions, BakedClip};
use crowd_core::lod::cache::{build_character_cached, CacheOutcome};
use crowd_core::lod::{CostKind, LodMesh, LodOptions};
use crowd_core::pool::{CharacterPool, PoolEntry};
use crowd_core::{Character, CoreError};
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// How characters are prepared.
#[derive(Clone, Debug, PartialEq)]
pub struct PrepareOptions {
    /// Options of the LOD builder. The default cost is [`CostKind::Pose`]: crowds are animated, and
    /// a mesh simplified in its bind pose alone folds badly in motion, so its pose-sampled error
    /// bound (the one the screen policy reads) is several times larger (the default adult's bound at
    /// 800 vertices: 0.11 m with the quadric cost, 0.019 m with the pose cost).
    pub lod: LodOptions,
    /// Options of the clip bake.
    pub bake: BakeOptions,
    /// Skip the LOD builder: every character offers its full mesh only (for tests of the frame
    /// machinery that do not need levels).
    pub full_only: bool,
    /// Don't read or write the on-disk LOD and bake caches ([`crowd_core::lod::cache`],
    /// [`crowd_core::anim::cache`]).
    pub no_cache: bool,
    /// The cache folder (default: [`crowd_core::lod::cache::cache_dir`]).
    pub cache_dir: Option<PathBuf>,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            lod: LodOptions {
                cost: CostKind::Pose,
                ..LodOptions::default()
            },
            bake: BakeOptions::default(),
            full_only: false,
            no_cache: false,
            cache_dir: None,
        }
    }
}

/// What preparing did: milliseconds (wall clock, all characters in parallel), cache use, warnings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrepareTimings {
    /// Characters whose progressive mesh came from the cache.
    pub cache_hits: usize,
    /// Clips whose bake came from the cache.
    pub bake_cache_hits: usize,
    /// Problems that did not stop the preparation (an unusable cache file, say).
    pub warnings: Vec<String>,
    /// Building (or loading) the progressive meshes.
    pub lod_ms: f64,
    /// Baking the clips.
    pub bake_ms: f64,
    /// Packing the pool.
    pub pool_ms: f64,
}

/// Builds the pool of `characters` (in their order).
pub fn prepare_pool(
    characters: &[Character],
    options: &PrepareOptions,
) -> Result<(CharacterPool, PrepareTimings), CoreError> {
    let t = Instant::now();
    let built: Vec<(LodMesh, CacheOutcome)> = characters
        .par_iter()
        .map(|c| {
            if options.full_only {
                Ok((LodMesh::full_only(&c.mesh), CacheOutcome::NoCache))
            } else if options.no_cache {
                crowd_core::lod::build_for_character(c, &options.lod)
                    .map(|l| (l, CacheOutcome::NoCache))
            } else {
                build_character_cached(c, &options.lod, options.cache_dir.as_deref())
                    .map(|(l, _, o)| (l, o))
            }
        })
        .collect::<Result<_, _>>()?;
    let mut cache_hits = 0;
    let mut warnings = Vec::new();
    let mut lods = Vec::with_capacity(built.len());
    for (lod, outcome) in built {
        match outcome {
            CacheOutcome::Hit(_) => cache_hits += 1,
            CacheOutcome::Warned(w) => warnings.push(w),
            _ => {}
        }
        lods.push(lod);
    }
    let lod_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    // One task per clip (a scene has a few characters with several clips each: per-character
    // tasks leave a core idle while the biggest character bakes).
    let jobs: Vec<(usize, usize)> = characters
        .iter()
        .enumerate()
        .flat_map(|(c, ch)| (0..ch.clips.len().max(1)).map(move |k| (c, k)))
        .collect();
    let baked: Vec<(Vec<BakedClip>, CacheOutcome)> = jobs
        .par_iter()
        .map(|&(c, k)| {
            let ch = &characters[c];
            if ch.clips.is_empty() {
                // The rest pose: nothing worth caching.
                (bake_all(ch, &options.bake), CacheOutcome::NoCache)
            } else if options.no_cache {
                let b = crowd_core::anim::bake_clip(ch, k, &options.bake);
                (vec![b], CacheOutcome::NoCache)
            } else {
                let (b, o) = bake_clip_cached(ch, k, &options.bake, options.cache_dir.as_deref());
                (vec![b], o)
            }
        })
        .collect();
    let mut bakes: Vec<Vec<BakedClip>> = vec![Vec::new(); characters.len()];
    let mut bake_cache_hits = 0;
    for (&(c, _), (b, outcome)) in jobs.iter().zip(baked) {
        match outcome {
            CacheOutcome::Hit(_) => bake_cache_hits += 1,
            CacheOutcome::Warned(w) => warnings.push(w),
            _ => {}
        }
        bakes[c].extend(b);
    }
    let bake_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let entries: Vec<PoolEntry<'_>> = characters
        .iter()
        .zip(&lods)
        .zip(&bakes)
        .map(|((character, lod), baked)| PoolEntry {
            character,
            lod,
            baked,
        })
        .collect();
    let pool = CharacterPool::build(&entries)?;
    let pool_ms = t.elapsed().as_secs_f64() * 1e3;
    Ok((
        pool,
        PrepareTimings {
            cache_hits,
            bake_cache_hits,
            warnings,
            lod_ms,
            bake_ms,
            pool_ms,
        },
    ))
}
