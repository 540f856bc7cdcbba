//! Unit dual quaternions for dual-quaternion skinning (Kavan, Collins, Zara, O'Sullivan, "Geometric
//! Skinning with Approximate Dual Quaternion Blending", ACM TOG 2008).
//!
//! A dual quaternion holds only a rotation and a translation. A glTF joint may also scale, even
//! non-uniformly, and down a hierarchy scale and rotation compose into shear. This module follows
//! Kavan's two-phase answer (section 5 of the paper): each skinning matrix `M = [A | t]` is split by
//! the polar decomposition `A = R S` into a rotation `R` and a symmetric stretch `S` (scale and shear,
//! applied first, in bind space). Skinning then blends the stretches linearly (LBS of the `S_i`),
//! and applies the dual-quaternion blend of the rigid parts `(R_i, t_i)` to the stretched vertex:
//! `v' = DQB(R_i, t_i) (sum w_i S_i v)`. With no scale anywhere this is plain DQS; with scale and
//! translation only it equals LBS (scale blends linearly, as it does in LBS); the rotation, where the
//! candy-wrapper collapse comes from, is always blended as dual quaternions.
//!
//! A mirroring matrix (negative determinant) cannot be a rotation: the decomposition then takes
//! `R = polar(-A)` and `S = R^T A` (negative definite), which keeps `R S = A` exactly.

use glam::{DMat3, Mat3, Mat4, Quat, Vec3, Vec4};

/// A dual quaternion `real + eps * dual`; unit when `|real| = 1` and `real . dual = 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualQuat {
    /// Rotation part (xyzw).
    pub real: Vec4,
    /// Translation part: `0.5 * (t, 0) * real` (xyzw).
    pub dual: Vec4,
}

impl Default for DualQuat {
    fn default() -> Self {
        DualQuat::IDENTITY
    }
}

fn qmul(a: Vec4, b: Vec4) -> Vec4 {
    Vec4::from(Quat::from_vec4(a) * Quat::from_vec4(b))
}

impl DualQuat {
    /// No rotation, no translation.
    pub const IDENTITY: DualQuat = DualQuat {
        real: Vec4::new(0.0, 0.0, 0.0, 1.0),
        dual: Vec4::ZERO,
    };

    /// The rigid transform "rotate by `rotation`, then translate by `translation`".
    pub fn from_rotation_translation(rotation: Quat, translation: Vec3) -> Self {
        let real = Vec4::from(rotation.normalize());
        let dual = qmul(translation.extend(0.0), real) * 0.5;
        DualQuat { real, dual }
    }

    /// The rigid transform of a matrix whose upper 3x3 is a rotation (use [`decompose`] for any
    /// other matrix).
    pub fn from_rigid(m: &Mat4) -> Self {
        let r = Quat::from_mat4(m);
        DualQuat::from_rotation_translation(r, m.w_axis.truncate())
    }

    /// The translation of a unit dual quaternion.
    pub fn translation(&self) -> Vec3 {
        let conj = self.real * Vec4::new(-1.0, -1.0, -1.0, 1.0);
        (qmul(self.dual, conj) * 2.0).truncate()
    }

    /// The rotation of a unit dual quaternion.
    pub fn rotation(&self) -> Quat {
        Quat::from_vec4(self.real)
    }

    /// Weighted sum with antipodality: each term is flipped into the hemisphere of `pivot` (q and -q
    /// are the same rotation; blending them unflipped would cancel). Not normalized: see
    /// [`DualQuat::normalized`] or transform with [`DualQuat::transform_point`], which normalizes.
    pub fn blend(pivot: Vec4, terms: impl IntoIterator<Item = (DualQuat, f32)>) -> DualQuat {
        let mut sum = DualQuat {
            real: Vec4::ZERO,
            dual: Vec4::ZERO,
        };
        for (q, w) in terms {
            let w = if q.real.dot(pivot) < 0.0 { -w } else { w };
            sum.real += q.real * w;
            sum.dual += q.dual * w;
        }
        sum
    }

    /// Divided by the length of its real part, with the dual part made orthogonal to it, so that it
    /// is a unit dual quaternion; the identity when the real part vanishes.
    pub fn normalized(&self) -> DualQuat {
        let len = self.real.length();
        if len <= 1e-20 || !len.is_finite() {
            return DualQuat::IDENTITY;
        }
        let real = self.real / len;
        let dual = self.dual / len;
        DualQuat {
            real,
            dual: dual - real * real.dot(dual),
        }
    }

    /// Transforms a point by a (possibly blended, not normalized) dual quaternion: Kavan's formula,
    /// which normalizes on the way.
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        let q = self.normalized();
        let (r, rw) = (q.real.truncate(), q.real.w);
        let (d, dw) = (q.dual.truncate(), q.dual.w);
        let rotated = p + 2.0 * r.cross(r.cross(p) + rw * p);
        rotated + 2.0 * (rw * d - dw * r + r.cross(d))
    }

    /// Rotates a vector (a normal) by the rotation part only.
    pub fn transform_vector(&self, v: Vec3) -> Vec3 {
        let q = self.normalized();
        let (r, rw) = (q.real.truncate(), q.real.w);
        v + 2.0 * r.cross(r.cross(v) + rw * v)
    }
}

/// One joint of a dual-quaternion skinning palette: the rigid part and the stretch applied before it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DqsJoint {
    /// Rotation and translation of the skinning matrix.
    pub dq: DualQuat,
    /// Symmetric stretch `S` of `A = R S` (identity for a rigid joint).
    pub stretch: Mat3,
    /// True when `stretch` is the identity (within 1e-6), so skinning may skip it.
    pub rigid: bool,
}

impl Default for DqsJoint {
    fn default() -> Self {
        DqsJoint {
            dq: DualQuat::IDENTITY,
            stretch: Mat3::IDENTITY,
            rigid: true,
        }
    }
}

/// Rotation and stretch of a 3x3 matrix, `a = r * s`, with `r` a proper rotation: exact shortcut when
/// the columns are orthogonal and of equal length (rigid times uniform scale, the common case), else
/// Higham's iteration `R <- (R + R^-T) / 2` in `f64`. A singular matrix gives `r = I, s = a`.
pub fn polar(a: &Mat3) -> (Mat3, Mat3) {
    let a64 = a.as_dmat3();
    let det = a64.determinant();
    if det.abs() <= 1e-30 || !det.is_finite() {
        return (Mat3::IDENTITY, *a);
    }
    let sign = det.signum();
    let start = a64 * sign;
    let ata = start.transpose() * start;
    let s2 = (ata.x_axis.x + ata.y_axis.y + ata.z_axis.z) / 3.0;
    let off = (ata - DMat3::IDENTITY * s2).to_cols_array();
    let r = if off.iter().all(|x| x.abs() <= 1e-7 * s2) {
        start * (1.0 / s2.sqrt())
    } else {
        let mut r = start;
        for _ in 0..30 {
            let next = (r + r.inverse().transpose()) * 0.5;
            let delta = (next - r)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()));
            r = next;
            if delta < 1e-12 {
                break;
            }
        }
        r
    };
    let s = r.transpose() * a64;
    (r.as_mat3(), s.as_mat3())
}

/// Splits a skinning matrix into its dual-quaternion joint (see the module docs).
pub fn decompose(m: &Mat4) -> DqsJoint {
    let a = Mat3::from_mat4(*m);
    let (r, s) = polar(&a);
    let rot = Quat::from_mat3(&r);
    let rigid = (s - Mat3::IDENTITY)
        .to_cols_array()
        .iter()
        .all(|x| x.abs() <= 1e-6);
    DqsJoint {
        dq: DualQuat::from_rotation_translation(rot, m.w_axis.truncate()),
        stretch: if rigid { Mat3::IDENTITY } else { s },
        rigid,
    }
}

/// The dual-quaternion palette of a list of skinning matrices, into `out`.
pub fn dqs_palette(matrices: &[Mat4], out: &mut Vec<DqsJoint>) {
    out.clear();
    out.extend(matrices.iter().map(decompose));
}
