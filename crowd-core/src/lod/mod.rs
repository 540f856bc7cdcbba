//! Continuous LOD: the collapse map of a character and the runtime that extracts any level as a prefix
//! (PAPER.md "Continuous LOD"; METHODS.md "Progressive meshes and the collapse map").
//!
//! The builder ([`build`]) works on the welded mesh ([`topology`]): one point per seam group, so
//! copies of a point (UV or normal seams, a triangle soup's corners) move in one step, each onto the
//! copy of the target that shares its triangle (or the one with its material and the nearest UV),
//! and no crack opens. [`builder`] orders the collapses with a heap (or, as a research option,
//! meshoptimizer's passes: [`LodOptions::schedule`]) and the rules of issue 3 (flip,
//! border sliding, link condition, materials, skin weights, never stopping while a legal collapse
//! remains); [`cost`] has the costs; [`bound`] replays the order to track the stored error;
//! [`assemble`] renumbers everything into a [`LodMesh`]; [`measure`] is the independent Hausdorff
//! measurement; [`cache`] stores the result on disk.
//!
//! Flat-shaded soups (Fox.glb): every vertex of a soup belongs to one triangle, and after collapses a
//! surviving triangle may hold vertices that came from other triangles, whose stored normals are
//! those other triangles' normals. The flat look does not come from those normals: a flat-shaded
//! character (`SourceMesh::flat_shaded`, flag bit 0 of `PoolVertex`) is shaded with each triangle's
//! own geometric normal at every level on both backends (DESIGN.md "Conventions"), so what the
//! builder must keep is the geometry: the soup is simplified as the one closed surface the seam table
//! makes of it, and no hole opens (tested on a soup sphere: every welded edge keeps two faces at every
//! level). UVs stay per triangle-corner: a moved corner takes the target copy with the nearest UV.

pub mod assemble;
pub mod bound;
pub mod builder;
pub mod cache;
pub mod cost;
pub mod extract;
pub mod geom;
pub mod measure;
pub mod options;
pub mod topology;

pub use options::{CostKind, LodOptions, LodReport, PassOptions, Schedule, StopReasons};

use crate::character::Character;
use crate::error::{CoreError, Result};
use crate::mesh::SourceMesh;
use glam::Vec3;
use std::time::Instant;

/// Builds the progressive mesh of `mesh` (see [`build_with_report`]).
pub fn build(mesh: &SourceMesh, options: &LodOptions) -> Result<LodMesh> {
    build_with_report(mesh, options, "mesh").map(|(lod, _)| lod)
}

/// Builds the progressive mesh of a character. Without poses in `options`, the poses are sampled from
/// the character's clips ([`character_poses`]): the stored bound then holds in them too, and the
/// `pose` cost orders by them.
pub fn build_for_character(character: &Character, options: &LodOptions) -> Result<LodMesh> {
    build_for_character_with_report(character, options).map(|(lod, _)| lod)
}

/// As [`build_for_character`], with the [`LodReport`].
pub fn build_for_character_with_report(
    character: &Character,
    options: &LodOptions,
) -> Result<(LodMesh, LodReport)> {
    if options.poses.is_empty() && !character.clips.is_empty() {
        let mut o = options.clone();
        o.poses = character_poses(character);
        return build_with_report(&character.mesh, &o, &character.name);
    }
    build_with_report(&character.mesh, options, &character.name)
}

/// Skinned poses of a character for the `pose` cost and the bound, one position per vertex each:
/// every 10th baked frame of every clip (issue 3, "Accuracy"). Empty for a character without clips.
pub fn character_poses(character: &Character) -> Vec<Vec<Vec3>> {
    let bake = crate::anim::bake::BakeOptions::default();
    let mut poses = Vec::new();
    let mut matrices = Vec::new();
    for clip in &character.clips {
        let rate = bake.initial_rate(clip).max(1.0);
        let frames = (clip.duration * rate).floor() as u32 + 1;
        for frame in (0..frames).step_by(10) {
            let time = frame as f32 / rate;
            crate::anim::pose::skinning_matrices(&character.skeleton, clip, time, &mut matrices);
            let mut out = Vec::new();
            crate::anim::skin::skin_positions_lbs(&character.mesh, &matrices, &mut out);
            if out.len() == character.mesh.vertex_count() && out.iter().all(|p| p.is_finite()) {
                poses.push(out);
            }
        }
    }
    poses
}

/// Builds the progressive mesh of `mesh`, and says what it did. `context` names the mesh in errors.
pub fn build_with_report(
    mesh: &SourceMesh,
    options: &LodOptions,
    context: &str,
) -> Result<(LodMesh, LodReport)> {
    let t0 = Instant::now();
    let w = topology::Welded::new(mesh, context)?;
    let group_poses = poses_per_group(&w, options, context)?;
    let cost: Box<dyn cost::CollapseCost> = match options.cost {
        CostKind::Quadric => Box::new(cost::QuadricCost::new(&w)),
        CostKind::Melax => Box::new(cost::MelaxCost),
        CostKind::Pose => Box::new(cost::PoseCost::new(&w, &group_poses)),
    };
    let order = builder::order(mesh, &w, cost, options);
    let t1 = Instant::now();
    let pairs: Vec<(u32, u32)> = order.steps.iter().map(|s| (s.group, s.onto)).collect();
    let mut bounds = bound::track(&w, &w.positions, &pairs);
    for pose in &group_poses {
        for (b, p) in bounds.iter_mut().zip(bound::track(&w, pose, &pairs)) {
            *b = b.max(p);
        }
    }
    // The tracked maximum is taken at samples; allow for what lies between them and for rounding.
    let extent = mesh
        .positions
        .iter()
        .fold(0.0f32, |m, p| m.max(p.abs().max_element()));
    for b in bounds.iter_mut() {
        *b = *b * (1.0 + bound::SAMPLING_ALLOWANCE) + bound::ROUNDING_ULPS * f32::EPSILON * extent;
    }
    let t2 = Instant::now();
    let lod = assemble::assemble(mesh, &w, &order, &bounds);
    let coarsest = lod.level_at_least(0);
    let report = LodReport {
        dropped_triangles: w.dropped_triangles,
        unused_vertices: w.unused.len(),
        steps: order.steps.len(),
        weight_limit_broken: order.weight_limit_broken,
        seam_breaks: order.seam_breaks,
        coarsest: (coarsest, lod.tri_count[coarsest as usize]),
        stop: order.stop.clone(),
        order_ms: (t1 - t0).as_secs_f64() * 1e3,
        bound_ms: (t2 - t1).as_secs_f64() * 1e3,
    };
    Ok((lod, report))
}

/// The poses of `options`, one position per welded point.
fn poses_per_group(
    w: &topology::Welded,
    options: &LodOptions,
    context: &str,
) -> Result<Vec<Vec<Vec3>>> {
    let v = w.group_of.len();
    options
        .poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            if pose.len() != v {
                return Err(CoreError::invalid(
                    context,
                    format!("pose {i} has {} positions for {v} vertices", pose.len()),
                ));
            }
            if pose.iter().any(|p| !p.is_finite()) {
                return Err(CoreError::invalid(
                    context,
                    format!("pose {i} has a non-finite position"),
                ));
            }
            Ok((0..w.group_count() as u32)
                .map(|g| pose[w.members.row(g)[0] as usize])
                .collect())
        })
        .collect()
}

/// A character's progressive mesh. Vertices are renumbered in reverse order of removal, so every level
/// n is the first n vertices, and triangles are sorted so that every level is a prefix of `triangles`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LodMesh {
    /// For each new vertex index, the vertex of the [`SourceMesh`] it is.
    pub vertex_order: Vec<u32>,
    /// `collapse[i] < i` for i > 0 (and `collapse[0] == 0`): where vertex i goes when it is removed.
    pub collapse: Vec<u32>,
    /// Triangles in new vertex numbering at full detail, those removed first last.
    pub triangles: Vec<[u32; 3]>,
    /// `tri_count[n]` for `n` in `0..=V`: how many leading triangles survive with n vertices.
    pub tri_count: Vec<u32>,
    /// `error[n]` for `n` in `0..=V`: an upper bound, in model units, of the distance between the full
    /// mesh and the mesh at level `level_at_least(n)`; non-increasing in n, 0 at V.
    pub error: Vec<f32>,
    /// `level_up[n]` for `n` in `0..=V`: the smallest offered level >= n (a level that splits no seam
    /// group). `level_up[V] == V`.
    pub level_up: Vec<u32>,
    /// CPU-side snapshots that make [`LodMesh::extract`] fast, built from the tables above on the
    /// first extraction (not stored in the cache or the pool). Call
    /// [`LodMesh::reset_extract_index`] after changing the tables of a mesh already extracted from.
    pub extract_index: extract::LazyExtractIndex,
}

impl LodMesh {
    /// The trivial progressive mesh: the full mesh is the only level offered.
    pub fn full_only(mesh: &SourceMesh) -> LodMesh {
        let v = mesh.vertex_count();
        let t = mesh.triangle_count() as u32;
        LodMesh {
            vertex_order: (0..v as u32).collect(),
            collapse: (0..v as u32).map(|i| i.saturating_sub(1)).collect(),
            triangles: mesh.triangles.clone(),
            tri_count: (0..=v).map(|n| if n == v { t } else { 0 }).collect(),
            error: (0..=v)
                .map(|n| if n == v { 0.0 } else { f32::INFINITY })
                .collect(),
            level_up: vec![v as u32; v + 1],
            extract_index: Default::default(),
        }
    }

    /// Number of vertices at full detail.
    pub fn vertex_count(&self) -> u32 {
        self.vertex_order.len() as u32
    }

    /// The nearest offered level at or above `n` (clamped to the full mesh).
    pub fn level_at_least(&self, n: u32) -> u32 {
        self.level_up[(n as usize).min(self.level_up.len() - 1)]
    }

    /// The offered levels, ascending.
    pub fn offered_levels(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self.level_up.clone();
        v.dedup();
        v
    }

    /// The smallest offered level whose bound is at most `e` (the full mesh when none coarser is).
    pub fn level_for_error(&self, e: f32) -> u32 {
        // error is non-increasing in n: binary search for the first n with error[n] <= e.
        let first = self.error.partition_point(|&x| x > e) as u32;
        self.level_at_least(first)
    }

    /// Checks the invariants of the tables in O(V + T): sizes, `collapse[i] < i`, indices in range,
    /// `level_up` a closure onto offered levels, `tri_count` non-decreasing and `error` non-increasing
    /// in n, 0 at V. The error says which one breaks.
    pub fn check_tables(&self) -> Result<(), String> {
        let v = self.vertex_order.len();
        if self.collapse.len() != v
            || self.tri_count.len() != v + 1
            || self.error.len() != v + 1
            || self.level_up.len() != v + 1
        {
            return Err("table sizes do not match the vertex count".into());
        }
        let mut seen = vec![false; v];
        for &o in &self.vertex_order {
            if o as usize >= v || std::mem::replace(&mut seen[o as usize], true) {
                return Err("vertex_order is not a permutation".into());
            }
        }
        for (i, &c) in self.collapse.iter().enumerate() {
            if i > 0 && c as usize >= i || i == 0 && c != 0 {
                return Err(format!("collapse[{i}] = {c} is not below {i}"));
            }
        }
        if let Some(t) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= v))
        {
            return Err(format!("triangle {t} has an index out of range"));
        }
        if self.level_up[v] as usize != v {
            return Err("level_up[V] is not V".into());
        }
        if self.error[v] != 0.0 {
            return Err("error[V] is not 0".into());
        }
        for n in 0..=v {
            let l = self.level_up[n] as usize;
            if l < n || l > v || self.level_up[l] as usize != l {
                return Err(format!(
                    "level_up[{n}] = {l} is not an offered level at or above {n}"
                ));
            }
            if self.tri_count[n] as usize > self.triangles.len() {
                return Err(format!("tri_count[{n}] exceeds the triangles"));
            }
            if self.error[n].is_nan() || self.error[n] < 0.0 {
                return Err(format!("error[{n}] is negative or NaN"));
            }
            if n > 0 {
                if self.level_up[n - 1] > self.level_up[n] {
                    return Err(format!("level_up decreases at {n}"));
                }
                if self.tri_count[n - 1] > self.tri_count[n] {
                    return Err(format!("tri_count decreases at {n}"));
                }
                if self.error[n - 1] < self.error[n] {
                    return Err(format!("error increases at {n}"));
                }
            }
        }
        Ok(())
    }

    /// Extracts level `n` (an offered level) and checks it: `tri_count[n]` triangles, every index
    /// below n, none degenerate. Returns the triangles.
    pub fn check_level(&self, n: u32) -> Result<Vec<[u32; 3]>, String> {
        let mut out = Vec::new();
        let used = self.extract(n, &mut out);
        if used != n {
            return Err(format!("level {n} is not offered"));
        }
        if out.len() != self.tri_count[n as usize] as usize {
            return Err(format!(
                "level {n}: {} triangles, tri_count says {}",
                out.len(),
                self.tri_count[n as usize]
            ));
        }
        for (k, t) in out.iter().enumerate() {
            if t.iter().any(|&i| i >= n) {
                return Err(format!(
                    "level {n}: triangle {k} = {t:?} has an index >= {n}"
                ));
            }
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(format!("level {n}: triangle {k} = {t:?} is degenerate"));
            }
        }
        Ok(out)
    }

    /// Writes the triangles of level `level_at_least(n)` into `out` (cleared first), every index below
    /// that level; returns the level used. The result is that of [`LodMesh::extract_walk`] (the loop
    /// the GPU runs one triangle a thread), bit for bit, from the snapshots of [`extract`] (built on
    /// the first call).
    pub fn extract(&self, n: u32, out: &mut Vec<[u32; 3]>) -> u32 {
        self.extract_index.get(self).extract(self, n, out)
    }

    /// Forgets the snapshots of [`LodMesh::extract`] (needed after the tables change).
    pub fn reset_extract_index(&mut self) {
        self.extract_index = Default::default();
    }

    /// [`LodMesh::extract`] by the plain loop: every corner of the level's triangles walked down the
    /// collapse map (what the GPU's generate.wgsl does, one triangle a thread).
    pub fn extract_walk(&self, n: u32, out: &mut Vec<[u32; 3]>) -> u32 {
        let n = self.level_at_least(n);
        out.clear();
        let t = self.tri_count[n as usize] as usize;
        let collapse = &self.collapse[..];
        // Most triangles of a level keep all three vertices: test that once, walk only otherwise.
        out.extend(self.triangles[..t].iter().map(|tri| {
            if tri[0].max(tri[1]).max(tri[2]) < n {
                *tri
            } else {
                tri.map(|i| walk(collapse, i, n))
            }
        }));
        n
    }
}

/// Follows the collapse map from `i` until the index is below `n`.
#[inline]
pub fn walk(collapse: &[u32], mut i: u32, n: u32) -> u32 {
    while i >= n {
        i = collapse[i as usize];
    }
    i
}
