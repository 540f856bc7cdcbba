//! CPU skinning of a frame's vertex ranges: linear blend (LBS) and dual-quaternion (DQS) skinning of
//! positions and normals, four influences, from the pool's [`PoolVertex`] into the frame's
//! [`FrameVertex`] (or into plain position/normal arrays), with rayon over the ranges.
//!
//! The maths is crowd-core's ([`crowd_core::anim::skin`], the scalar reference the tests hold this
//! to); this module is the fast path: per-instance palettes prepared once (two baked frames blended,
//! composed with the instance's placement relative to the camera, in the layout the kernel wants),
//! then a tight per-vertex loop on glam's SIMD types (`Vec3A`, `Vec4`, `Affine3A`, `Mat3A`). On
//! x86-64 the loop is also compiled for AVX2+FMA and picked at run time when the CPU has them, so one
//! binary runs on any x86-64.
//!
//! Precision: positions come out relative to the camera (DESIGN.md). [`Placement`] is built in
//! `f64` from world position minus camera position, so an instance 1,000 m from the origin seen from
//! nearby keeps the precision of its distance to the camera, not of its distance to the origin.
//!
//! Robustness: a joint index past the palette is clamped to its last joint (the pool's vertices are
//! validated, so this only matters for bad data: no panic, possibly a wrong vertex); an empty palette
//! copies the source vertex.

use crowd_core::anim::dq::{DqsJoint, DualQuat};
use crowd_core::anim::frame_blend;
use crowd_core::frame::FrameVertex;
use crowd_core::pool::{CharacterPool, ClipRecord, PaletteMatrix, PoolVertex};
use glam::{Affine3A, DAffine3, DQuat, DVec3, Mat3A, Quat, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

pub use crowd_core::anim::SkinMethod;

/// Vertices per rayon task: large enough to amortize scheduling, small enough to balance two cores.
pub const CHUNK: usize = 2048;

/// Where an instance's model space goes: rotation, uniform scale, then translation (camera-relative
/// world). DQS needs exactly this form (a similarity), which is what instances have.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Rotation of the model.
    pub rotation: Quat,
    /// Uniform scale.
    pub scale: f32,
    /// Translation, camera-relative.
    pub translation: Vec3,
}

impl Default for Placement {
    fn default() -> Self {
        Placement::IDENTITY
    }
}

impl Placement {
    /// Model space is camera-relative world space.
    pub const IDENTITY: Placement = Placement {
        rotation: Quat::IDENTITY,
        scale: 1.0,
        translation: Vec3::ZERO,
    };

    /// An instance at world `position` turned `heading` radians about +Y (0 faces +Z) and scaled,
    /// seen from a camera at `camera`: the subtraction is done in `f64`, before rounding to `f32`.
    pub fn new(position: DVec3, heading: f32, scale: f32, camera: DVec3) -> Placement {
        Placement {
            rotation: Quat::from_rotation_y(heading),
            scale,
            translation: (position - camera).as_vec3(),
        }
    }

    /// As an affine transform.
    pub fn affine(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(
            Vec3::splat(self.scale),
            self.rotation,
            self.translation,
        )
    }

    /// As an `f64` affine transform.
    pub fn daffine(&self) -> DAffine3 {
        let q = self.rotation;
        DAffine3::from_scale_rotation_translation(
            DVec3::splat(self.scale as f64),
            DQuat::from_xyzw(q.x as f64, q.y as f64, q.z as f64, q.w as f64),
            self.translation.as_dvec3(),
        )
    }
}

/// One joint of a DQS palette in the kernel's layout: unit dual quaternion and the stretch applied
/// before it (see [`crowd_core::anim::dq`]). `repr(C)`: the AVX2 kernel loads `real` and `dual` as
/// one 8-float vector.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DqJoint {
    /// Rotation (xyzw).
    pub real: Vec4,
    /// Translation part (xyzw).
    pub dual: Vec4,
    /// Stretch (scale and shear), applied first.
    pub stretch: Mat3A,
}

impl Default for DqJoint {
    fn default() -> Self {
        DqJoint {
            real: Vec4::W,
            dual: Vec4::ZERO,
            stretch: Mat3A::IDENTITY,
        }
    }
}

/// A palette for one instance (or any vertex range).
#[derive(Clone, Copy, Debug)]
pub enum Palette<'a> {
    /// LBS: one affine matrix per joint.
    Linear(&'a [Affine3A]),
    /// DQS: one dual quaternion and stretch per joint.
    DualQuat {
        /// The joints.
        joints: &'a [DqJoint],
        /// `Some(s)` when every joint's stretch is `s * I` (no scale but the instance's): the kernel
        /// then scales the vertex once and skips the stretch blend.
        uniform_scale: Option<f32>,
    },
}

/// One range of source vertices to skin with one palette into the output at `out_offset`.
#[derive(Clone, Copy, Debug)]
pub struct SkinJob<'a> {
    /// Source vertices (an instance's first `n` vertices of its character).
    pub vertices: &'a [PoolVertex],
    /// Its palette.
    pub palette: Palette<'a>,
    /// First output vertex.
    pub out_offset: usize,
    /// Written into [`FrameVertex::slot`].
    pub slot: u32,
}

/// What went wrong when handing jobs to the skinning loop.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SkinError {
    /// A job writes past the end of the output.
    #[error("skin job {job} writes vertices {start}..{end} of an output of {len}")]
    OutOfRange {
        /// The job.
        job: usize,
        /// First vertex written.
        start: usize,
        /// One past the last.
        end: usize,
        /// Output length.
        len: usize,
    },
    /// Jobs are not in increasing, non-overlapping output order.
    #[error("skin job {job} overlaps or precedes the job before it")]
    Overlap {
        /// The job.
        job: usize,
    },
}

// ---------------------------------------------------------------------------------------------
// Palettes

fn palette_affine(m: &PaletteMatrix) -> Affine3A {
    let [r0, r1, r2] = m.rows;
    Affine3A::from_cols_array(&[
        r0[0], r1[0], r2[0], r0[1], r1[1], r2[1], r0[2], r1[2], r2[2], r0[3], r1[3], r2[3],
    ])
}

/// The LBS palette of an instance: `placement * ((1 - w) * a + w * b)` joint by joint, into `out`.
/// The product with the placement is formed in `f64` (the camera-relative translation may be large
/// against the joint's). On x86-64 with AVX2 (detected at run time) four `f64` lanes at a time,
/// with the same operations in the same order as [`blend_linear_palette_portable`]: the same bits.
pub fn blend_linear_palette(
    a: &[PaletteMatrix],
    b: &[PaletteMatrix],
    w: f32,
    placement: &Placement,
    out: &mut Vec<Affine3A>,
) {
    #[cfg(target_arch = "x86_64")]
    if palette_avx2::available() {
        let p = placement.daffine();
        let p = (p != DAffine3::IDENTITY).then_some(&p);
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { palette_avx2::blend_linear_palette(a, b, w, p, out) };
        return;
    }
    blend_linear_palette_portable(a, b, w, placement, out)
}

/// [`blend_linear_palette`] on glam's scalar `f64` types, on any CPU: the reference the AVX2 path
/// gives the same bits as (tests), and its benchmark peer.
pub fn blend_linear_palette_portable(
    a: &[PaletteMatrix],
    b: &[PaletteMatrix],
    w: f32,
    placement: &Placement,
    out: &mut Vec<Affine3A>,
) {
    out.clear();
    let p = placement.daffine();
    let identity = p == DAffine3::IDENTITY;
    out.extend(a.iter().zip(b).map(|(a, b)| {
        let (a, b) = (palette_affine(a), palette_affine(b));
        let m = Affine3A {
            matrix3: a.matrix3 * (1.0 - w) + b.matrix3 * w,
            translation: a.translation * (1.0 - w) + b.translation * w,
        };
        if identity {
            m
        } else {
            let d = DAffine3 {
                matrix3: m.matrix3.as_dmat3(),
                translation: Vec3::from(m.translation).as_dvec3(),
            };
            let r = p * d;
            Affine3A {
                matrix3: r.matrix3.as_mat3().into(),
                translation: r.translation.as_vec3().into(),
            }
        }
    }));
}

/// Decomposed palette matrices for DQS: one [`DqsJoint`] per entry of [`CharacterPool::palettes`],
/// made once per pool (polar decomposition is too slow to do per instance per frame).
#[derive(Clone, Debug, Default)]
pub struct DqsTable {
    /// Parallel to the pool's palettes.
    pub joints: Vec<DqsJoint>,
}

impl DqsTable {
    /// Decomposes every palette matrix of `pool`, in parallel.
    pub fn new(pool: &CharacterPool) -> Self {
        DqsTable {
            joints: pool
                .palettes
                .par_iter()
                .map(|m| crowd_core::anim::dq::decompose(&m.to_mat4()))
                .collect(),
        }
    }

    /// The joints of frame `frame` of `clip` (clamped to its last frame).
    pub fn frame(&self, clip: &ClipRecord, frame: u32) -> &[DqsJoint] {
        let start = (clip.palette_offset
            + frame.min(clip.frame_count.saturating_sub(1)) * clip.joint_count)
            as usize;
        self.joints
            .get(start..start + clip.joint_count as usize)
            .unwrap_or(&[])
    }
}

/// The DQS palette of an instance: the two frames blended as dual quaternions (antipodality,
/// normalized; stretches linearly), composed with the placement, into `out`. Returns the uniform
/// scale when every stretch is the same multiple of the identity (the kernel's fast path).
pub fn blend_dq_palette(
    a: &[DqsJoint],
    b: &[DqsJoint],
    w: f32,
    placement: &Placement,
    out: &mut Vec<DqJoint>,
) -> Option<f32> {
    out.clear();
    let place = DualQuat::from_rotation_translation(placement.rotation, placement.translation);
    let s = placement.scale;
    let (mut all_uniform, mut common) = (true, None::<f32>);
    out.extend(a.iter().zip(b).map(|(ja, jb)| {
        let q = DualQuat::blend(ja.dq.real, [(ja.dq, 1.0 - w), (jb.dq, w)]).normalized();
        // placement * (R, t) with the placement's scale folded into the stretch and the translation:
        // P (R S v + t) = Rp R (s S v) + (s Rp t + Tp).
        let r = placement.rotation * q.rotation();
        let t = placement.rotation * (q.translation() * s) + place.translation();
        let dq = DualQuat::from_rotation_translation(r, t);
        let stretch = if ja.rigid && jb.rigid {
            glam::Mat3::IDENTITY
        } else {
            ja.stretch * (1.0 - w) + jb.stretch * w
        } * s;
        // The fast path needs every stretch to be the same multiple of the identity.
        let k = stretch.x_axis.x;
        let tol = 1e-6 * k.abs().max(1e-30);
        all_uniform &= (stretch - glam::Mat3::IDENTITY * k)
            .to_cols_array()
            .iter()
            .all(|x| x.abs() <= tol);
        common = common.or(Some(k));
        all_uniform &= common.is_some_and(|c| (c - k).abs() <= tol);
        DqJoint {
            real: dq.real,
            dual: dq.dual,
            stretch: Mat3A::from(stretch),
        }
    }));
    if all_uniform {
        common.or(Some(s))
    } else {
        None
    }
}

/// Reusable per-instance palette storage for [`pose_palette`].
#[derive(Clone, Debug, Default)]
pub struct PaletteScratch {
    /// LBS palette.
    pub linear: Vec<Affine3A>,
    /// DQS palette.
    pub dq: Vec<DqJoint>,
    /// Uniform scale of the DQS palette (see [`Palette::DualQuat`]).
    pub uniform_scale: Option<f32>,
}

impl PaletteScratch {
    /// The palette last prepared for `method`.
    pub fn palette(&self, method: SkinMethod) -> Palette<'_> {
        match method {
            SkinMethod::Linear => Palette::Linear(&self.linear),
            SkinMethod::DualQuat => Palette::DualQuat {
                joints: &self.dq,
                uniform_scale: self.uniform_scale,
            },
        }
    }
}

/// Prepares the palette of an instance playing `clip` at clip playback `time`: [`frame_blend`]
/// picks the two frames, then [`blend_linear_palette`] or [`blend_dq_palette`] (DQS needs `dqs`,
/// the pool's [`DqsTable`]).
pub fn pose_palette(
    pool: &CharacterPool,
    dqs: Option<&DqsTable>,
    clip: &ClipRecord,
    time: f32,
    placement: &Placement,
    method: SkinMethod,
    scratch: &mut PaletteScratch,
) {
    let looping = clip.flags & 1 != 0;
    let (f0, f1, w) = frame_blend(clip.rate_hz, clip.frame_count, clip.duration, looping, time);
    match (method, dqs) {
        (SkinMethod::DualQuat, Some(t)) => {
            scratch.uniform_scale = blend_dq_palette(
                t.frame(clip, f0),
                t.frame(clip, f1),
                w,
                placement,
                &mut scratch.dq,
            );
        }
        _ => blend_linear_palette(
            pool.palette_frame(clip, f0),
            pool.palette_frame(clip, f1),
            w,
            placement,
            &mut scratch.linear,
        ),
    }
}

// ---------------------------------------------------------------------------------------------
// The per-vertex kernels (inlined into every loop below)

#[inline(always)]
fn joints_of(v: &PoolVertex) -> [usize; 4] {
    let [a, b] = v.joints;
    [
        (a & 0xffff) as usize,
        (a >> 16) as usize,
        (b & 0xffff) as usize,
        (b >> 16) as usize,
    ]
}

#[inline(always)]
fn cofactor(c0: Vec3A, c1: Vec3A, c2: Vec3A, n: Vec3A) -> Vec3A {
    let (k0, k1, k2) = (c1.cross(c2), c2.cross(c0), c0.cross(c1));
    let m = k0 * n.x + k1 * n.y + k2 * n.z;
    if c0.dot(k0) < 0.0 {
        -m
    } else {
        m
    }
}

#[inline(always)]
fn normalize_or(v: Vec3A, fallback: Vec3A) -> Vec3A {
    let l2 = v.length_squared();
    if l2 > 1e-30 && l2.is_finite() {
        v * (1.0 / l2.sqrt())
    } else {
        fallback
    }
}

#[inline(always)]
fn lbs_kernel(pal: &[Affine3A], v: &PoolVertex) -> (Vec3A, Vec3A) {
    let p = Vec3A::from(v.position);
    let n = Vec3A::from(v.normal);
    let Some(last) = pal.len().checked_sub(1) else {
        return (p, n);
    };
    let j = joints_of(v);
    let w = v.weights;
    let m0 = &pal[j[0].min(last)];
    let m1 = &pal[j[1].min(last)];
    let m2 = &pal[j[2].min(last)];
    let m3 = &pal[j[3].min(last)];
    let c0 = m0.matrix3.x_axis * w[0]
        + m1.matrix3.x_axis * w[1]
        + m2.matrix3.x_axis * w[2]
        + m3.matrix3.x_axis * w[3];
    let c1 = m0.matrix3.y_axis * w[0]
        + m1.matrix3.y_axis * w[1]
        + m2.matrix3.y_axis * w[2]
        + m3.matrix3.y_axis * w[3];
    let c2 = m0.matrix3.z_axis * w[0]
        + m1.matrix3.z_axis * w[1]
        + m2.matrix3.z_axis * w[2]
        + m3.matrix3.z_axis * w[3];
    let t = m0.translation * w[0]
        + m1.translation * w[1]
        + m2.translation * w[2]
        + m3.translation * w[3];
    let out_p = c0 * p.x + c1 * p.y + c2 * p.z + t;
    let out_n = normalize_or(cofactor(c0, c1, c2, n), n);
    (out_p, out_n)
}

#[inline(always)]
fn qrotate(r: Vec3A, rw: f32, v: Vec3A) -> Vec3A {
    v + 2.0 * r.cross(r.cross(v) + rw * v)
}

#[inline(always)]
fn dqs_kernel(pal: &[DqJoint], uniform: Option<f32>, v: &PoolVertex) -> (Vec3A, Vec3A) {
    let p = Vec3A::from(v.position);
    let n = Vec3A::from(v.normal);
    let Some(last) = pal.len().checked_sub(1) else {
        return (p, n);
    };
    let j = joints_of(v);
    let w = v.weights;
    let q0 = &pal[j[0].min(last)];
    let q1 = &pal[j[1].min(last)];
    let q2 = &pal[j[2].min(last)];
    let q3 = &pal[j[3].min(last)];
    // Antipodality: flip each influence into the hemisphere of the first.
    let sign = |q: &DqJoint, w: f32| if q0.real.dot(q.real) < 0.0 { -w } else { w };
    let (w1, w2, w3) = (sign(q1, w[1]), sign(q2, w[2]), sign(q3, w[3]));
    let real = q0.real * w[0] + q1.real * w1 + q2.real * w2 + q3.real * w3;
    let dual = q0.dual * w[0] + q1.dual * w1 + q2.dual * w2 + q3.dual * w3;
    let (ps, ns) = match uniform {
        Some(s) => (p * s, n),
        None => {
            let c0 = q0.stretch.x_axis * w[0]
                + q1.stretch.x_axis * w[1]
                + q2.stretch.x_axis * w[2]
                + q3.stretch.x_axis * w[3];
            let c1 = q0.stretch.y_axis * w[0]
                + q1.stretch.y_axis * w[1]
                + q2.stretch.y_axis * w[2]
                + q3.stretch.y_axis * w[3];
            let c2 = q0.stretch.z_axis * w[0]
                + q1.stretch.z_axis * w[1]
                + q2.stretch.z_axis * w[2]
                + q3.stretch.z_axis * w[3];
            (c0 * p.x + c1 * p.y + c2 * p.z, cofactor(c0, c1, c2, n))
        }
    };
    let len2 = real.length_squared();
    if len2 <= 1e-30 || !len2.is_finite() {
        return (ps, normalize_or(ns, n));
    }
    let inv = 1.0 / len2.sqrt();
    let (real, dual) = (real * inv, dual * inv);
    let r = Vec3A::from(real.truncate());
    let d = Vec3A::from(dual.truncate());
    let (rw, dw) = (real.w, dual.w);
    let out_p = qrotate(r, rw, ps) + 2.0 * (rw * d - dw * r + r.cross(d));
    let out_n = normalize_or(qrotate(r, rw, ns), n);
    (out_p, out_n)
}

#[inline(always)]
fn write_frame_vertex(out: &mut FrameVertex, v: &PoolVertex, p: Vec3A, n: Vec3A, slot: u32) {
    *out = FrameVertex {
        position: p.to_array(),
        slot,
        normal: n.to_array(),
        material: v.material,
        uv: v.uv,
        _pad: [0; 2],
    };
}

/// Skins `src` into `dst` (same length) with one palette.
#[inline(always)]
fn skin_chunk_frame(src: &[PoolVertex], dst: &mut [FrameVertex], palette: Palette<'_>, slot: u32) {
    match palette {
        Palette::Linear(pal) => {
            for (v, o) in src.iter().zip(dst.iter_mut()) {
                let (p, n) = lbs_kernel(pal, v);
                write_frame_vertex(o, v, p, n, slot);
            }
        }
        Palette::DualQuat {
            joints,
            uniform_scale,
        } => {
            for (v, o) in src.iter().zip(dst.iter_mut()) {
                let (p, n) = dqs_kernel(joints, uniform_scale, v);
                write_frame_vertex(o, v, p, n, slot);
            }
        }
    }
}

#[inline(always)]
fn skin_chunk_soa(
    src: &[PoolVertex],
    pos: &mut [[f32; 3]],
    nrm: &mut [[f32; 3]],
    palette: Palette<'_>,
) {
    match palette {
        Palette::Linear(pal) => {
            for ((v, po), no) in src.iter().zip(pos.iter_mut()).zip(nrm.iter_mut()) {
                let (p, n) = lbs_kernel(pal, v);
                *po = p.to_array();
                *no = n.to_array();
            }
        }
        Palette::DualQuat {
            joints,
            uniform_scale,
        } => {
            for ((v, po), no) in src.iter().zip(pos.iter_mut()).zip(nrm.iter_mut()) {
                let (p, n) = dqs_kernel(joints, uniform_scale, v);
                *po = p.to_array();
                *no = n.to_array();
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod palette_avx2;

// Compiled only by Rust 1.89 or later (`crowd_avx512`, see `build.rs`), whatever the MSRV says.
#[cfg(all(target_arch = "x86_64", crowd_avx512))]
#[clippy::msrv = "1.89"]
mod avx512;
#[cfg(all(target_arch = "x86_64", crowd_avx512))]
#[clippy::msrv = "1.89"]
mod avx512_table;

// The portable kernels compiled again for AVX2+FMA (VEX encoding, FMA contraction where LLVM finds
// it): the tails of the 8-wide kernels and the paths they do not cover.
#[cfg(target_arch = "x86_64")]
mod wide {
    use super::*;

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn frame(
        src: &[PoolVertex],
        dst: &mut [FrameVertex],
        palette: Palette<'_>,
        slot: u32,
    ) {
        skin_chunk_frame(src, dst, palette, slot)
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn soa(
        src: &[PoolVertex],
        pos: &mut [[f32; 3]],
        nrm: &mut [[f32; 3]],
        palette: Palette<'_>,
    ) {
        skin_chunk_soa(src, pos, nrm, palette)
    }
}

/// Which build of the per-vertex loop runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// glam's SIMD types at the baseline of the target (SSE2 on x86-64): runs anywhere.
    Portable,
    /// Eight vertices at a time in AVX2+FMA registers (x86-64 CPUs since 2013), chosen at run time.
    Avx2,
    /// Sixteen vertices at a time in AVX-512F registers, chosen at run time; compiled only by
    /// Rust 1.89 or later (elsewhere never available). LBS and rigid-joint DQS with palettes of
    /// up to 64 joints: the palette as per-component tables, looked up by permutes; larger LBS
    /// palettes as [`Kernel::Avx512Gather`], larger DQS palettes and stretched DQS joints as
    /// [`Kernel::Avx2`].
    Avx512,
    /// The AVX-512F LBS kernel that reads each vertex's joint matrices by address (any palette
    /// size; what [`Kernel::Avx512`] uses past 64 joints), DQS as [`Kernel::Avx2`]. Kept
    /// selectable so that tests and benchmarks reach it with small palettes too.
    Avx512Gather,
}

impl Kernel {
    /// Every kernel, portable first.
    pub const ALL: [Kernel; 4] = [
        Kernel::Portable,
        Kernel::Avx2,
        Kernel::Avx512,
        Kernel::Avx512Gather,
    ];

    /// Whether this CPU (and this build) can run it.
    pub fn available(self) -> bool {
        match self {
            Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => avx2::available(),
            #[cfg(all(target_arch = "x86_64", crowd_avx512))]
            Kernel::Avx512 | Kernel::Avx512Gather => avx512::available(),
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Avx2 => false,
            #[cfg(not(all(target_arch = "x86_64", crowd_avx512)))]
            Kernel::Avx512 | Kernel::Avx512Gather => false,
        }
    }

    /// The fastest kernel this CPU runs (what [`skin_range`] and [`skin_frame`] use).
    pub fn best() -> Kernel {
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .find(|k| k.available())
            .unwrap_or(Kernel::Portable)
    }
}

/// Skins one range on the calling thread, into frame vertices (`dst.len()` vertices of `src`).
pub fn skin_range(src: &[PoolVertex], dst: &mut [FrameVertex], palette: Palette<'_>, slot: u32) {
    skin_range_with(Kernel::best(), src, dst, palette, slot)
}

/// As [`skin_range`] with a chosen kernel (one the CPU lacks falls back to [`Kernel::Portable`]);
/// for tests and benchmarks that compare them.
pub fn skin_range_with(
    kernel: Kernel,
    src: &[PoolVertex],
    dst: &mut [FrameVertex],
    palette: Palette<'_>,
    slot: u32,
) {
    skin_range_stores(kernel, Stores::Cached, src, dst, palette, slot)
}

/// How the kernels write the frame vertices.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Stores {
    /// Ordinary stores: the output stays in cache for the next stage. Right while the frame's
    /// vertices fit in the caches.
    #[default]
    Cached,
    /// Non-temporal (streaming) stores, where the kernel has them (AVX2, AVX-512: not the portable
    /// one, nor the AVX2 build of it that serves tails and stretched DQS) and the output is 16-byte
    /// aligned, else ordinary ones: the output goes to memory without being read first (an
    /// ordinary store reads each line before writing it), a third less memory traffic for a frame
    /// far larger than the caches, whose vertices would be evicted before use anyway.
    Streaming,
}

/// Output size from which [`skin_frame`] uses [`Stores::Streaming`]: 16 MiB of frame vertices
/// (about 350k), well past the per-core L2 and a fair share of a shared L3.
pub const STREAM_MIN_BYTES: usize = 16 << 20;

/// As [`skin_range_with`], with a choice of [`Stores`]. The results are the same bits either way.
pub fn skin_range_stores(
    kernel: Kernel,
    stores: Stores,
    src: &[PoolVertex],
    dst: &mut [FrameVertex],
    palette: Palette<'_>,
    slot: u32,
) {
    let n = src.len().min(dst.len());
    let (src, dst) = (&src[..n], &mut dst[..n]);
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable && kernel.available() {
        let stream = stores == Stores::Streaming && (dst.as_ptr() as usize) % 16 == 0;
        // `kernel::<STREAM>(args)` with `STREAM` from `stream`: the const generic needs a literal.
        macro_rules! with_stores {
            ($($f:ident)::+ ($($arg:expr),*)) => {
                if stream {
                    $($f)::+::<true>($($arg),*)
                } else {
                    $($f)::+::<false>($($arg),*)
                }
            };
        }
        // The AVX-512 kernels take every vertex (the last `n % 16` as one padded block); the
        // palettes they do not take go to the AVX2 ones, eight at a time, and the portable loop.
        #[cfg(crowd_avx512)]
        if matches!(kernel, Kernel::Avx512 | Kernel::Avx512Gather) {
            let n16 = n & !15;
            let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
            let table = |len: usize| {
                kernel == Kernel::Avx512 && (1..=avx512_table::MAX_JOINTS).contains(&len)
            };
            // SAFETY: the CPU has AVX-512F, AVX2 and FMA (`kernel.available()`); `src` and `dst`
            // hold `n >= n16` vertices, and the padded tails copy only the `n - n16` past them;
            // the table kernels get 1 to MAX_JOINTS joints, the gather kernel a non-empty palette
            // and its last index, and every kernel clamps each joint index to the last; streaming
            // only where `dst` is 16-byte aligned.
            unsafe {
                match palette {
                    Palette::Linear(pal) if table(pal.len()) => {
                        with_stores!(avx512_table::lbs(pal, s, d, n, slot));
                        return;
                    }
                    Palette::Linear(pal) if !pal.is_empty() => {
                        let last = (pal.len() - 1).min(u32::MAX as usize) as u32;
                        with_stores!(avx512::lbs(pal.as_ptr(), last, s, d, n16, slot));
                        // The tail as one padded block too, so that both AVX-512 LBS kernels give
                        // every vertex the same bits.
                        avx512::padded_tail(s, d, n16, n, |s, d| {
                            avx512::lbs::<false>(pal.as_ptr(), last, s, d, 16, slot)
                        });
                        return;
                    }
                    Palette::DualQuat {
                        joints,
                        uniform_scale: Some(scale),
                    } if table(joints.len()) => {
                        with_stores!(avx512_table::dqs_uniform(joints, scale, s, d, n, slot));
                        return;
                    }
                    _ => {}
                }
            }
        }
        let n = src.len();
        let n8 = n & !7;
        // SAFETY: the CPU has AVX2 and FMA (checked above); `src` and `dst` hold `n >= n8` vertices;
        // the palettes are non-empty and `last` is their last index, and the kernels clamp every
        // joint index to it; streaming stores only where `dst` is 16-byte aligned (just checked).
        unsafe {
            let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
            match palette {
                Palette::Linear(pal) if !pal.is_empty() => {
                    let last = (pal.len() - 1).min(u32::MAX as usize) as u32;
                    with_stores!(avx2::lbs(pal.as_ptr(), last, s, d, n8, slot));
                }
                Palette::DualQuat {
                    joints,
                    uniform_scale: Some(scale),
                } if !joints.is_empty() => {
                    let last = (joints.len() - 1).min(u32::MAX as usize) as u32;
                    let j = joints.as_ptr();
                    with_stores!(avx2::dqs_uniform(j, last, scale, s, d, n8, slot));
                }
                _ => {
                    wide::frame(src, dst, palette, slot);
                    return;
                }
            }
            wide::frame(&src[n8..], &mut dst[n8..], palette, slot);
        }
        return;
    }
    let _ = (kernel, stores);
    skin_chunk_frame(src, dst, palette, slot)
}

/// Skins one range on the calling thread into position and normal arrays.
pub fn skin_range_soa(
    src: &[PoolVertex],
    positions: &mut [[f32; 3]],
    normals: &mut [[f32; 3]],
    palette: Palette<'_>,
) {
    let n = src.len().min(positions.len()).min(normals.len());
    let (src, pos, nrm) = (&src[..n], &mut positions[..n], &mut normals[..n]);
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { wide::soa(src, pos, nrm, palette) };
        return;
    }
    skin_chunk_soa(src, pos, nrm, palette)
}

/// Splits `out` into one mutable slice per job (jobs in increasing, non-overlapping order).
fn split_outputs<'o, T>(
    jobs: &[SkinJob<'_>],
    mut out: &'o mut [T],
) -> Result<Vec<&'o mut [T]>, SkinError> {
    let len = out.len();
    let mut base = 0usize;
    let mut parts = Vec::with_capacity(jobs.len());
    for (k, job) in jobs.iter().enumerate() {
        let (start, end) = (
            job.out_offset,
            job.out_offset.saturating_add(job.vertices.len()),
        );
        if start < base {
            return Err(SkinError::Overlap { job: k });
        }
        if end > len {
            return Err(SkinError::OutOfRange {
                job: k,
                start,
                end,
                len,
            });
        }
        let rest = std::mem::take(&mut out);
        let (_, tail) = rest.split_at_mut(start - base);
        let (mine, tail) = tail.split_at_mut(end - start);
        parts.push(mine);
        out = tail;
        base = end;
    }
    Ok(parts)
}

/// Skins every job into the frame vertex buffer `out`, in parallel (rayon, chunks of [`CHUNK`]
/// vertices). Jobs must be in increasing, non-overlapping output order (instance order, as the
/// frame plan lays them out); vertices of `out` that no job covers are left as they are. Frames of
/// [`STREAM_MIN_BYTES`] or more are written with [`Stores::Streaming`].
pub fn skin_frame(jobs: &[SkinJob<'_>], out: &mut [FrameVertex]) -> Result<(), SkinError> {
    let total: usize = jobs.iter().map(|j| j.vertices.len()).sum();
    let stores = if total.saturating_mul(std::mem::size_of::<FrameVertex>()) >= STREAM_MIN_BYTES {
        Stores::Streaming
    } else {
        Stores::Cached
    };
    skin_frame_stores(jobs, out, stores)
}

/// As [`skin_frame`], with a choice of [`Stores`].
pub fn skin_frame_stores(
    jobs: &[SkinJob<'_>],
    out: &mut [FrameVertex],
    stores: Stores,
) -> Result<(), SkinError> {
    let parts = split_outputs(jobs, out)?;
    let kernel = Kernel::best();
    jobs.par_iter().zip(parts).for_each(|(job, dst)| {
        if job.vertices.len() <= CHUNK {
            skin_range_stores(kernel, stores, job.vertices, dst, job.palette, job.slot);
        } else {
            job.vertices
                .par_chunks(CHUNK)
                .zip(dst.par_chunks_mut(CHUNK))
                .for_each(|(s, d)| skin_range_stores(kernel, stores, s, d, job.palette, job.slot));
        }
    });
    Ok(())
}

/// As [`skin_frame`], into position and normal arrays.
pub fn skin_frame_soa(
    jobs: &[SkinJob<'_>],
    positions: &mut [[f32; 3]],
    normals: &mut [[f32; 3]],
) -> Result<(), SkinError> {
    let pos = split_outputs(jobs, positions)?;
    let nrm = split_outputs(jobs, normals)?;
    jobs.par_iter().zip(pos).zip(nrm).for_each(|((job, p), n)| {
        job.vertices
            .par_chunks(CHUNK)
            .zip(p.par_chunks_mut(CHUNK))
            .zip(n.par_chunks_mut(CHUNK))
            .for_each(|((s, p), n)| skin_range_soa(s, p, n, job.palette));
    });
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Scalar reference (crowd-core's per-vertex functions), for tests

/// The same job skinned by crowd-core's reference functions ([`crowd_core::anim::lbs_vertex`],
/// [`crowd_core::anim::dqs_vertex`]) one vertex at a time: positions and normals.
pub fn skin_reference(job: &SkinJob<'_>) -> Vec<(Vec3, Vec3)> {
    match job.palette {
        Palette::Linear(pal) => {
            let m: Vec<glam::Mat4> = pal.iter().map(|a| glam::Mat4::from(*a)).collect();
            job.vertices
                .iter()
                .map(|v| {
                    crowd_core::anim::lbs_vertex(
                        &m,
                        ref_joints(v, m.len()),
                        v.weights,
                        Vec3::from(v.position),
                        Vec3::from(v.normal),
                    )
                })
                .collect()
        }
        Palette::DualQuat { joints, .. } => {
            let dq: Vec<DqsJoint> = joints
                .iter()
                .map(|j| {
                    let stretch = glam::Mat3::from(j.stretch);
                    DqsJoint {
                        dq: DualQuat {
                            real: j.real,
                            dual: j.dual,
                        },
                        stretch,
                        rigid: stretch == glam::Mat3::IDENTITY,
                    }
                })
                .collect();
            job.vertices
                .iter()
                .map(|v| {
                    crowd_core::anim::dqs_vertex(
                        &dq,
                        ref_joints(v, dq.len()),
                        v.weights,
                        Vec3::from(v.position),
                        Vec3::from(v.normal),
                    )
                })
                .collect()
        }
    }
}

fn ref_joints(v: &PoolVertex, len: usize) -> [u32; 4] {
    let last = len.saturating_sub(1) as u32;
    [0, 1, 2, 3].map(|k| v.joint(k).min(last))
}
