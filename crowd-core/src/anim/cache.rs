//! On-disk cache of clip bakes, beside the LOD cache (`disk_cache::cache_dir`): the adaptive bake
//! measures its error against exact sampling and skins the mesh at every frame for the animated
//! bounds, which made it most of a warm start (about 2 s of `crowd render`'s 2.2 s for the default
//! scene).
//!
//! A file per (character, clip), named by a 128-bit content key of everything the bake reads: the
//! skeleton and the clip (their `Debug` form, which lists every field and the shortest
//! representation that round-trips each float), the mesh's positions, joints and weights (the error
//! and the bounds are measured on it), the options and [`BAKE_VERSION`]. Format (little-endian):
//! magic `CRWDBAKE`, format version, the key, rate (f32), frame and joint counts (u32), max error
//! (f32), bounds (4 x f32), the bounding box (6 x f32), the matrices (16 f32 each, column-major),
//! the interval boxes (6 x f32 each, `max(frames - 1, 1)` of them), and a 64-bit checksum of all before it. A file that is unreadable, truncated, of another version or key, or whose numbers are
//! not finite is rebaked with a warning; never a panic.

use super::bake::{bake_clip, BakeOptions};
use super::BakedClip;
use crate::character::Character;
use crate::disk_cache::{cache_dir, load_or_build, CacheOutcome, Fnv};
use crate::math::Sphere;
use glam::{Mat4, Vec3};
use std::hash::{Hash, Hasher};
use std::path::Path;

/// Version of the bake's output: bump it whenever the same input would bake to other numbers.
pub const BAKE_VERSION: u32 = 2;
/// 3: the interval boxes after the matrices.
const FORMAT_VERSION: u32 = 3;
const MAGIC: &[u8; 8] = b"CRWDBAKE";

/// The content key of baking clip `clip_index` of `character` with `options`. (The standard
/// library's hasher may change between Rust releases: that only costs one rebake.)
pub fn key(character: &Character, clip_index: usize, options: &BakeOptions) -> [u64; 2] {
    let clip = character.clips.get(clip_index);
    let text = format!("{:?}|{:?}|{:?}", character.skeleton, clip, options);
    let m = &character.mesh;
    [0x5eed_0001u64, 0x5eed_0002].map(|salt| {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        (salt, BAKE_VERSION, clip_index, &text).hash(&mut h);
        m.positions
            .iter()
            .flat_map(|p| p.to_array())
            .chain(m.weights.iter().flatten().copied())
            .for_each(|x| h.write_u32(x.to_bits()));
        m.joints.iter().for_each(|j| j.hash(&mut h));
        h.finish()
    })
}

/// Bakes clip `clip_index` of `character` (as [`bake_clip`]) or loads it from the cache in `dir`
/// (or `disk_cache::cache_dir` when `None`).
pub fn bake_clip_cached(
    character: &Character,
    clip_index: usize,
    options: &BakeOptions,
    dir: Option<&Path>,
) -> (BakedClip, CacheOutcome) {
    let Some(dir) = dir.map(Path::to_path_buf).or_else(cache_dir) else {
        return (
            bake_clip(character, clip_index, options),
            CacheOutcome::NoCache,
        );
    };
    let k = key(character, clip_index, options);
    let path = dir.join(format!("{:016x}{:016x}.bake", k[0], k[1]));
    let joints = character.skeleton.joint_count();
    let loaded = load_or_build(
        &path,
        "bake",
        &character.name,
        |b| decode(b, k, joints),
        || Ok((bake_clip(character, clip_index, options), ())),
        |baked| encode(baked, k),
    );
    match loaded {
        Ok((baked, _, outcome)) => (baked, outcome),
        // `build` cannot fail; kept total rather than unwrapped.
        Err(e) => (
            bake_clip(character, clip_index, options),
            CacheOutcome::Warned(e.to_string()),
        ),
    }
}

/// The file bytes of `baked` under key `k`.
pub fn encode(baked: &BakedClip, k: [u64; 2]) -> Vec<u8> {
    let mut b = Vec::with_capacity(64 + baked.matrices.len() * 64);
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    b.extend_from_slice(&k[0].to_le_bytes());
    b.extend_from_slice(&k[1].to_le_bytes());
    let s = &baked.bounds;
    let head = [
        baked.rate_hz.to_bits(),
        baked.frame_count,
        baked.joint_count,
        baked.max_error.to_bits(),
        s.center.x.to_bits(),
        s.center.y.to_bits(),
        s.center.z.to_bits(),
        s.radius.to_bits(),
        baked.bounds_box[0].x.to_bits(),
        baked.bounds_box[0].y.to_bits(),
        baked.bounds_box[0].z.to_bits(),
        baked.bounds_box[1].x.to_bits(),
        baked.bounds_box[1].y.to_bits(),
        baked.bounds_box[1].z.to_bits(),
    ];
    let floats = baked.matrices.iter().flat_map(|m| m.to_cols_array());
    let boxes = baked
        .interval_boxes
        .iter()
        .flat_map(|[lo, hi]| [lo.to_array(), hi.to_array()])
        .flatten();
    for x in head
        .into_iter()
        .chain(floats.chain(boxes).map(f32::to_bits))
    {
        b.extend_from_slice(&x.to_le_bytes());
    }
    b.extend_from_slice(&Fnv::of(&b).to_le_bytes());
    b
}

/// Reads a file's bytes back for a skeleton of `joints` joints, checking everything; the error says
/// what is wrong.
pub fn decode(b: &[u8], k: [u64; 2], joints: usize) -> Result<BakedClip, String> {
    const HEAD: usize = 8 + 4 + 16 + 14 * 4;
    if b.len() < HEAD + 8 || &b[..8] != MAGIC {
        return Err("not a bake cache file".into());
    }
    let (body, sum) = b.split_at(b.len() - 8);
    if Fnv::of(body).to_le_bytes() != sum {
        return Err("checksum mismatch".into());
    }
    let word = |i: usize| u32::from_le_bytes([body[i], body[i + 1], body[i + 2], body[i + 3]]);
    if word(8) != FORMAT_VERSION {
        return Err(format!("format version {}", word(8)));
    }
    let got = [
        word(12) as u64 | (word(16) as u64) << 32,
        word(20) as u64 | (word(24) as u64) << 32,
    ];
    if got != k {
        return Err("key mismatch".into());
    }
    let f = |i: usize| f32::from_bits(word(28 + 4 * i));
    let (frames, joint_count) = (word(32), word(36));
    if joint_count as usize != joints {
        return Err(format!("{joint_count} joints, the skeleton has {joints}"));
    }
    let matrices = frames as usize * joints;
    let intervals = (frames as usize).saturating_sub(1).max(1);
    if body.len() != HEAD + matrices * 64 + intervals * 24 {
        return Err("wrong size".into());
    }
    let (body_matrices, body_boxes) = body[HEAD..].split_at(matrices * 64);
    let read = |c: &[u8]| {
        let mut a = [0f32; 6];
        for (x, w) in a.iter_mut().zip(c.chunks_exact(4)) {
            *x = f32::from_le_bytes([w[0], w[1], w[2], w[3]]);
        }
        [Vec3::new(a[0], a[1], a[2]), Vec3::new(a[3], a[4], a[5])]
    };
    let interval_boxes: Vec<[Vec3; 2]> = body_boxes.chunks_exact(24).map(read).collect();
    let m: Vec<Mat4> = body_matrices
        .chunks_exact(64)
        .map(|c| {
            let mut a = [0f32; 16];
            for (x, w) in a.iter_mut().zip(c.chunks_exact(4)) {
                *x = f32::from_le_bytes([w[0], w[1], w[2], w[3]]);
            }
            Mat4::from_cols_array(&a)
        })
        .collect();
    let (rate, error) = (f(0), f(3));
    let bounds = Sphere {
        center: Vec3::new(f(4), f(5), f(6)),
        radius: f(7),
    };
    let bounds_box = [Vec3::new(f(8), f(9), f(10)), Vec3::new(f(11), f(12), f(13))];
    let finite = rate.is_finite()
        && bounds_box.iter().all(|c| c.is_finite())
        && interval_boxes.iter().flatten().all(|c| c.is_finite())
        && bounds.center.is_finite()
        && bounds.radius.is_finite()
        && m.iter().all(|m| m.is_finite());
    if !finite {
        return Err("numbers that are not finite".into());
    }
    Ok(BakedClip {
        rate_hz: rate,
        frame_count: frames,
        joint_count,
        matrices: m,
        max_error: error,
        bounds,
        bounds_box,
        interval_boxes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::{generate, ProceduralKind};

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("crowd-bake-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_cached_bake_is_the_bake_and_a_broken_file_is_rebaked() {
        let c = generate(ProceduralKind::Quadruped, 400).unwrap();
        let options = BakeOptions::default();
        let dir = temp_dir("roundtrip");
        let (a, o) = bake_clip_cached(&c, 0, &options, Some(&dir));
        assert!(matches!(o, CacheOutcome::Built(_)), "{o:?}");
        let (b, o) = bake_clip_cached(&c, 0, &options, Some(&dir));
        let CacheOutcome::Hit(path) = o else {
            panic!("{o:?}")
        };
        assert_eq!(a, b);
        assert_eq!(a, bake_clip(&c, 0, &options));
        // Another clip, other options: other keys.
        assert_ne!(key(&c, 0, &options), key(&c, 1, &options));
        let other = BakeOptions {
            min_rate_hz: 31.0,
            ..BakeOptions::default()
        };
        assert_ne!(key(&c, 0, &options), key(&c, 0, &other));
        // Every kind of damage is rebaked with a warning, never trusted.
        let bytes = std::fs::read(&path).unwrap();
        for damage in [
            bytes[..bytes.len() / 2].to_vec(),
            {
                let mut d = bytes.clone();
                d[100] ^= 1;
                d
            },
            Vec::new(),
        ] {
            std::fs::write(&path, &damage).unwrap();
            let (c2, o) = bake_clip_cached(&c, 0, &options, Some(&dir));
            assert!(matches!(o, CacheOutcome::Warned(_)), "{o:?}");
            assert_eq!(c2, a);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
