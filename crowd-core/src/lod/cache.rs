//! On-disk cache of built progressive meshes, so that a big scene is not rebuilt at every run.
//!
//! A file per mesh, named by a content hash of the mesh, the options and [`BUILDER_VERSION`]. Format
//! (little-endian): magic `CRWDLOD\n`, format version (u32), the 128-bit key, V and T (u32), then
//! `vertex_order`, `collapse` (V each), `triangles` (3T), `tri_count`, `error` (f32), `level_up`
//! (V + 1 each), and a 64-bit checksum of everything before it. A file that is unreadable, truncated,
//! of another version, of another key, or whose tables break an invariant is rebuilt, with a warning;
//! never a panic.

use super::{build_with_report, LodMesh, LodOptions, LodReport};
use crate::error::Result;
use crate::mesh::SourceMesh;
use std::path::Path;

/// Version of the file layout.
pub const FORMAT_VERSION: u32 = 1;
/// Version of the builder's output: bump it when the same input would give other tables. (4 was
/// session 4's seam cost, reverted; 5 rejects collapses that make coincident faces.)
pub const BUILDER_VERSION: u32 = 5;
const MAGIC: &[u8; 8] = b"CRWDLOD\n";

pub use crate::disk_cache::{cache_dir, CacheOutcome};
use crate::disk_cache::{load_or_build, Fnv};

/// The content key of building `mesh` with `options`.
pub fn key(mesh: &SourceMesh, options: &LodOptions) -> [u64; 2] {
    let mut out = [0u64; 2];
    for (k, basis) in [0xcbf2_9ce4_8422_2325u64, 0x84222325_cbf29ce4]
        .iter()
        .enumerate()
    {
        let mut h = Fnv(*basis);
        h.u32s([BUILDER_VERSION, mesh.vertex_count() as u32]);
        h.u32s(
            mesh.positions
                .iter()
                .flat_map(|p| p.to_array().map(f32::to_bits)),
        );
        h.u32s(
            mesh.normals
                .iter()
                .flat_map(|p| p.to_array().map(f32::to_bits)),
        );
        h.u32s(mesh.uvs.iter().flat_map(|p| p.to_array().map(f32::to_bits)));
        h.u32s(mesh.joints.iter().flat_map(|j| j.map(u32::from)));
        h.u32s(mesh.weights.iter().flat_map(|w| w.map(f32::to_bits)));
        h.u32s(mesh.triangles.iter().flatten().copied());
        h.u32s(mesh.vertex_materials.iter().copied());
        h.u32s(mesh.seams.group_of.iter().copied());
        h.u32s([u32::from(mesh.flat_shaded)]);
        h.bytes(options.cost.name().as_bytes());
        h.u32s([
            options.weight_threshold.to_bits(),
            u32::from(options.keep_seams),
            options.poses.len() as u32,
        ]);
        h.u32s(
            options
                .poses
                .iter()
                .flatten()
                .flat_map(|p| p.to_array().map(f32::to_bits)),
        );
        // The schedule only when it is not the default, so that the greedy order's keys (and
        // the files cached under them) are those of the builder before the option.
        if let super::options::Schedule::Passes(p) = options.schedule {
            h.bytes(options.schedule.name().as_bytes());
            h.u32s([
                p.keep.to_bits(),
                u32::from(p.coarse_sort),
                p.goal_factor.to_bits(),
                p.aim,
            ]);
        }
        out[k] = h.0;
    }
    out
}

/// Builds `mesh` or loads it from the cache in `dir` (or [`cache_dir`] when `None`). The report is
/// `None` on a cache hit.
pub fn build_cached(
    mesh: &SourceMesh,
    options: &LodOptions,
    context: &str,
    dir: Option<&Path>,
) -> Result<(LodMesh, Option<LodReport>, CacheOutcome)> {
    let Some(dir) = dir.map(Path::to_path_buf).or_else(cache_dir) else {
        let (lod, report) = build_with_report(mesh, options, context)?;
        return Ok((lod, Some(report), CacheOutcome::NoCache));
    };
    let k = key(mesh, options);
    let path = dir.join(format!("{:016x}{:016x}.lod", k[0], k[1]));
    load_or_build(
        &path,
        "LOD",
        context,
        |b| decode(b, k, mesh.vertex_count()),
        || build_with_report(mesh, options, context),
        |lod| encode(lod, k),
    )
}

/// As [`build_cached`] for a character: without poses in `options`, its clips' poses are sampled
/// first ([`super::character_poses`]), as [`super::build_for_character`] does, so that the stored
/// bound holds on the moving character too.
pub fn build_character_cached(
    character: &crate::character::Character,
    options: &LodOptions,
    dir: Option<&Path>,
) -> Result<(LodMesh, Option<LodReport>, CacheOutcome)> {
    if options.poses.is_empty() && !character.clips.is_empty() {
        let mut o = options.clone();
        o.poses = super::character_poses(character);
        return build_cached(&character.mesh, &o, &character.name, dir);
    }
    build_cached(&character.mesh, options, &character.name, dir)
}

/// The file bytes of `lod` under key `k`.
pub fn encode(lod: &LodMesh, k: [u64; 2]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    b.extend_from_slice(&k[0].to_le_bytes());
    b.extend_from_slice(&k[1].to_le_bytes());
    let put = |b: &mut Vec<u8>, xs: &mut dyn Iterator<Item = u32>| {
        for x in xs {
            b.extend_from_slice(&x.to_le_bytes());
        }
    };
    put(
        &mut b,
        &mut [lod.vertex_count(), lod.triangles.len() as u32].into_iter(),
    );
    put(&mut b, &mut lod.vertex_order.iter().copied());
    put(&mut b, &mut lod.collapse.iter().copied());
    put(&mut b, &mut lod.triangles.iter().flatten().copied());
    put(&mut b, &mut lod.tri_count.iter().copied());
    put(&mut b, &mut lod.error.iter().map(|e| e.to_bits()));
    put(&mut b, &mut lod.level_up.iter().copied());
    b.extend_from_slice(&Fnv::of(&b).to_le_bytes());
    b
}

/// Reads a file's bytes back, checking everything; the error says what is wrong.
pub fn decode(b: &[u8], k: [u64; 2], vertices: usize) -> Result<LodMesh, String> {
    if b.len() < 8 + 4 + 16 + 8 + 8 || &b[..8] != MAGIC {
        return Err("not a crowd LOD cache file".into());
    }
    let (body, sum) = b.split_at(b.len() - 8);
    if Fnv::of(body).to_le_bytes() != sum {
        return Err("checksum mismatch (truncated or corrupt)".into());
    }
    let mut at = 8;
    let u32_at = |at: &mut usize| -> Result<u32, String> {
        let x = body
            .get(*at..*at + 4)
            .ok_or_else(|| "truncated".to_string())?;
        *at += 4;
        Ok(u32::from_le_bytes([x[0], x[1], x[2], x[3]]))
    };
    let version = u32_at(&mut at)?;
    if version != FORMAT_VERSION {
        return Err(format!(
            "format version {version}, expected {FORMAT_VERSION}"
        ));
    }
    let lo = [
        u32_at(&mut at)?,
        u32_at(&mut at)?,
        u32_at(&mut at)?,
        u32_at(&mut at)?,
    ];
    let got = [
        lo[0] as u64 | (lo[1] as u64) << 32,
        lo[2] as u64 | (lo[3] as u64) << 32,
    ];
    if got != k {
        return Err("key mismatch".into());
    }
    let v = u32_at(&mut at)? as usize;
    let t = u32_at(&mut at)? as usize;
    if v != vertices {
        return Err(format!("{v} vertices, the mesh has {vertices}"));
    }
    let need = 4 * (v * 2 + t * 3 + (v + 1) * 3);
    if body.len() - at != need {
        return Err("wrong size".into());
    }
    let mut read =
        |n: usize| -> Result<Vec<u32>, String> { (0..n).map(|_| u32_at(&mut at)).collect() };
    let vertex_order = read(v)?;
    let collapse = read(v)?;
    let flat = read(3 * t)?;
    let tri_count = read(v + 1)?;
    let error = read(v + 1)?.into_iter().map(f32::from_bits).collect();
    let level_up = read(v + 1)?;
    let lod = LodMesh {
        vertex_order,
        collapse,
        triangles: flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        tri_count,
        error,
        level_up,
        extract_index: Default::default(),
    };
    lod.check_tables()?;
    Ok(lod)
}
