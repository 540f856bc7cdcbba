//! An independent recomputation of a frame, one instance at a time, written from DESIGN.md and the
//! crowd-core contracts rather than from either backend: its own plane loop, prefix sums, collapse
//! walk, matrix blend and normal transform. Both backends are checked against the same data; a bug
//! planted in either shows up as a disagreement with this (and with the other backend).
//!
//! Shared on purpose (they are the contract both backends mirror): the frustum planes
//! ([`Frustum::from_view_proj`]), the per-instance maths of `crowd_core::scene::instance`, the LOD
//! policies (`crowd_core::policy`, run sequentially here) and the DQS decomposition.

use super::backend::{Backend, FrameImage, FrameOutput, FrameRequest};
use super::ValidateError;
use crowd_core::anim::dq::{decompose, DualQuat};
use crowd_core::anim::{dqs_vertex, frame_blend, DqsJoint, SkinMethod};
use crowd_core::cull::Frustum;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord, PlannedInstance};
use crowd_core::policy::{Candidate, SelectInput, Sequential, View};
use crowd_core::pool::{CharacterPool, ClipRecord};
use crowd_core::scene::instance::{clip_time, model_relative, origin_relative, sphere_relative};
use crowd_core::shading::VERTEX_FLAT;
use glam::{DMat3, DMat4, Mat3, Quat, Vec3};

/// The clip record of an instance, or `None` when it names a character or clip the pool lacks.
pub fn clip_of<'p>(pool: &'p CharacterPool, inst: &InstanceRecord) -> Option<&'p ClipRecord> {
    let rec = pool.characters.get(inst.character as usize)?;
    if inst.clip >= rec.clip_count {
        return None;
    }
    pool.clips.get((rec.clip_offset + inst.clip) as usize)
}

/// The cull margin of one instance: `min_k (n_k . c + d_k + r)` (positive: kept), written out plane
/// by plane. `None` for an instance naming a missing character or clip.
pub fn margin(
    pool: &CharacterPool,
    frustum: &Frustum,
    inst: &InstanceRecord,
    eye: Vec3,
    time: f32,
) -> Option<f32> {
    let clip = clip_of(pool, inst)?;
    let s = sphere_relative(inst, clip.bounds, eye, time);
    let mut m = f32::INFINITY;
    for p in &frustum.planes {
        m = m.min(p.x * s.center.x + p.y * s.center.y + p.z * s.center.z + p.w + s.radius);
    }
    Some(m)
}

/// The visible instances as the policies see them, in instance order (a NaN margin is culled).
pub fn candidates(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    camera: &crowd_core::scene::Camera,
    time: f32,
) -> Result<Vec<Candidate>, ValidateError> {
    let frustum = Frustum::from_view_proj(&camera.view_proj_relative());
    let eye = camera.position;
    let mut out = Vec::new();
    for (id, inst) in instances.iter().enumerate() {
        let m = margin(pool, &frustum, inst, eye, time).ok_or_else(|| {
            ValidateError::Input(format!(
                "instance {id}: character {} clip {} is not in the pool",
                inst.character, inst.clip
            ))
        })?;
        if m > 0.0 {
            let clip = clip_of(pool, inst).expect("checked by margin");
            let s = sphere_relative(inst, clip.bounds, eye, time);
            out.push(Candidate {
                id: id as u32,
                character: inst.character,
                distance: s.center.length(),
                radius: s.radius,
                scale: inst.scale,
            });
        }
    }
    Ok(out)
}

/// The policy's levels for `cands`, run sequentially.
pub fn levels(pool: &CharacterPool, request: &FrameRequest<'_>, cands: &[Candidate]) -> Vec<u32> {
    let view = View {
        projection_scale: request.camera.projection_scale(),
        near: request.camera.near,
    };
    let input = SelectInput::new(pool, view, cands);
    let mut out = vec![0; cands.len()];
    request
        .policy
        .build(request.budget)
        .select(&input, &Sequential, &mut out);
    out
}

/// Follows the collapse map until the index is below `n` (at most `collapse.len()` steps, so a
/// broken map cannot hang the reference).
pub fn walk(collapse: &[u32], mut i: u32, n: u32) -> u32 {
    let mut steps = 0;
    while i >= n && steps <= collapse.len() {
        i = collapse.get(i as usize).copied().unwrap_or(0);
        steps += 1;
    }
    i
}

/// The LBS palette of an instance: `model * ((1 - w) A + w B)` per joint, in `f64` (the
/// camera-relative translation may be large against a joint's).
pub fn lbs_palette(
    pool: &CharacterPool,
    inst: &InstanceRecord,
    eye: Vec3,
    time: f32,
) -> Vec<DMat4> {
    let Some(clip) = clip_of(pool, inst) else {
        return Vec::new();
    };
    let (f0, f1, w) = blend_of(clip, inst, time);
    let w = w as f64;
    let model = model_relative(inst, eye, time).as_dmat4();
    let a = pool.palette_frame(clip, f0);
    let b = pool.palette_frame(clip, f1);
    a.iter()
        .zip(b)
        .map(|(a, b)| {
            let (a, b) = (a.to_mat4().as_dmat4(), b.to_mat4().as_dmat4());
            let mut m = DMat4::ZERO;
            for k in 0..4 {
                *m.col_mut(k) = a.col(k) * (1.0 - w) + b.col(k) * w;
            }
            model * m
        })
        .collect()
}

fn blend_of(clip: &ClipRecord, inst: &InstanceRecord, time: f32) -> (u32, u32, f32) {
    frame_blend(
        clip.rate_hz,
        clip.frame_count,
        clip.duration,
        clip.flags & 1 != 0,
        clip_time(inst, time),
    )
}

/// The DQS palette of an instance in model space: each joint's two frames decomposed and blended as
/// dual quaternions (stretches linearly). The placement is applied after skinning
/// ([`place`]), so that the large camera-relative translation never passes through a dual
/// quaternion (whose translation decodes with a cancellation).
pub fn dqs_palette(pool: &CharacterPool, inst: &InstanceRecord, time: f32) -> Vec<DqsJoint> {
    let Some(clip) = clip_of(pool, inst) else {
        return Vec::new();
    };
    let (f0, f1, w) = blend_of(clip, inst, time);
    let a = pool.palette_frame(clip, f0);
    let b = pool.palette_frame(clip, f1);
    a.iter()
        .zip(b)
        .map(|(a, b)| {
            let (ja, jb) = (decompose(&a.to_mat4()), decompose(&b.to_mat4()));
            let dq = DualQuat::blend(ja.dq.real, [(ja.dq, 1.0 - w), (jb.dq, w)]).normalized();
            let rigid = ja.rigid && jb.rigid;
            DqsJoint {
                dq,
                stretch: if rigid {
                    Mat3::IDENTITY
                } else {
                    ja.stretch * (1.0 - w) + jb.stretch * w
                },
                rigid,
            }
        })
        .collect()
}

/// A model-space point and normal placed camera-relative: `Rp (s p) + o` and `Rp n`.
pub fn place(inst: &InstanceRecord, eye: Vec3, time: f32, p: Vec3, n: Vec3) -> (Vec3, Vec3) {
    let rp = Quat::from_rotation_y(inst.heading);
    let o = origin_relative(inst, eye, time);
    let n = rp * n;
    let n = if inst.scale < 0.0 { -n } else { n };
    (rp * (p * inst.scale) + o, n.normalize_or(n))
}

/// LBS of one vertex, in `f64`: the weighted matrix sum, the point through it, the normal through
/// its inverse transpose, normalized (the normal as given when the matrix is singular).
pub fn lbs(pal: &[DMat4], joints: [u32; 4], weights: [f32; 4], p: Vec3, n: Vec3) -> (Vec3, Vec3) {
    let mut m = DMat4::ZERO;
    for k in 0..4 {
        if weights[k] == 0.0 {
            continue;
        }
        if let Some(j) = pal.get(joints[k] as usize) {
            for c in 0..4 {
                *m.col_mut(c) += j.col(c) * weights[k] as f64;
            }
        }
    }
    let q = m.transform_point3(p.as_dvec3());
    let a = DMat3::from_mat4(m);
    let det = a.determinant();
    let normal = if det.abs() > 0.0 && det.is_finite() {
        (a.inverse().transpose() * n.as_dvec3()).normalize_or(n.as_dvec3())
    } else {
        n.as_dvec3()
    };
    (q.as_vec3(), normal.as_vec3())
}

/// The reference backend: the pool and nothing cached.
#[derive(Debug)]
pub struct Reference {
    pool: CharacterPool,
}

impl Reference {
    /// A reference over `pool`.
    pub fn new(pool: CharacterPool) -> Self {
        Reference { pool }
    }
}

impl Backend for Reference {
    fn name(&self) -> String {
        "reference (sequential recomputation)".into()
    }

    fn frame(&mut self, request: &FrameRequest<'_>) -> Result<FrameOutput, ValidateError> {
        let pool = &self.pool;
        let cam = request.camera;
        if let Some(p) = cam.problem() {
            return Err(ValidateError::Input(format!("camera: {p}")));
        }
        let eye = cam.position;
        let cands = candidates(pool, request.instances, &cam, request.time)?;
        let lv = levels(pool, request, &cands);
        let mut plan = FramePlan {
            culled: (request.instances.len() - cands.len()) as u32,
            ..FramePlan::default()
        };
        for (c, &n) in cands.iter().zip(&lv) {
            if n == 0 {
                plan.culled += 1;
                continue;
            }
            let (tri_count, _, _) = pool.lod_tables_of(c.character as usize);
            let t = tri_count[(n as usize).min(tri_count.len() - 1)];
            plan.instances.push(PlannedInstance {
                id: c.id,
                n,
                t,
                vertex_offset: plan.vertices as u32,
                index_offset: (3 * plan.triangles) as u32,
            });
            plan.vertices += n as u64;
            plan.triangles += t as u64;
        }
        let mut indices = Vec::with_capacity(3 * plan.triangles as usize);
        let mut vertices = Vec::with_capacity(plan.vertices as usize);
        for (slot, e) in plan.instances.iter().enumerate() {
            let inst = &request.instances[e.id as usize];
            let ch = inst.character as usize;
            let collapse = pool.collapse_of(ch);
            for tri in &pool.triangles_of(ch)[..e.t as usize] {
                for &i in tri {
                    indices.push(walk(collapse, i, e.n) + e.vertex_offset);
                }
            }
            let verts = &pool.vertices_of(ch)[..e.n as usize];
            let (lin, dq) = match request.method {
                SkinMethod::Linear => (lbs_palette(pool, inst, eye, request.time), Vec::new()),
                SkinMethod::DualQuat => (Vec::new(), dqs_palette(pool, inst, request.time)),
            };
            for v in verts {
                let joints = [v.joint(0), v.joint(1), v.joint(2), v.joint(3)];
                let (p, n) = (Vec3::from(v.position), Vec3::from(v.normal));
                let (p, n) = match request.method {
                    SkinMethod::Linear => lbs(&lin, joints, v.weights, p, n),
                    SkinMethod::DualQuat => {
                        let (p, n) = dqs_vertex(&dq, joints, v.weights, p, n);
                        place(inst, eye, request.time, p, n)
                    }
                };
                vertices.push(FrameVertex {
                    position: p.to_array(),
                    slot: slot as u32,
                    normal: n.to_array(),
                    material: v.material,
                    uv: v.uv,
                    _pad: [if v.flags & 1 != 0 { VERTEX_FLAT } else { 0 }, 0],
                });
            }
        }
        let image = if request.image {
            Some(super::cpu::rasterize(
                pool,
                request.instances,
                &plan,
                &vertices,
                &indices,
                &cam,
            )?)
        } else {
            None
        };
        Ok(FrameOutput {
            backend: self.name(),
            plan,
            vertices,
            indices,
            image,
            ..FrameOutput::default()
        })
    }
}

/// An image's pixels from a target.
pub fn image_of(t: &crowd_cpu::raster::RenderTarget) -> FrameImage {
    FrameImage {
        width: t.width(),
        height: t.height(),
        color: t.color().to_vec(),
        depth: t.depth().to_vec(),
        ids: t.ids().to_vec(),
    }
}
