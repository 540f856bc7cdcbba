//! Per-vertex skinning of positions and normals with up to four influences: linear blend skinning
//! (LBS) and dual-quaternion skinning (DQS). These are the reference functions; crowd-cpu has the
//! fast loop and tests hold it to these.
//!
//! Normals: LBS transforms the normal by the inverse transpose of the blended 3x3 `A = sum w_i A_i`,
//! computed as its cofactor matrix (`det(A) A^-T`, the cross products of A's columns, times the sign
//! of the determinant), so that normals stay perpendicular to the surface under non-uniform scale
//! and no division can blow up; the result is normalized. DQS applies the cofactor of the blended
//! stretch (see [`super::dq`]), then the blended rotation. A normal that degenerates to zero keeps
//! its input direction.
//!
//! An influence whose joint is out of the palette is dropped (never a panic); weights are used as
//! stored (they sum to 1 after import).

use super::dq::{DqsJoint, DualQuat};
use crate::mesh::{SourceMesh, MAX_INFLUENCES};
use glam::{Mat3, Mat4, Vec3, Vec4};

/// Which skinning method to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SkinMethod {
    /// Linear blend skinning: blend the matrices, transform once.
    #[default]
    Linear,
    /// Dual-quaternion skinning: keeps volume under twist (no candy wrapper).
    DualQuat,
}

/// The normal transform of a 3x3 matrix given by its columns: `sign(det) * cofactor(A) * n`.
pub fn cofactor_normal(c0: Vec3, c1: Vec3, c2: Vec3, n: Vec3) -> Vec3 {
    let (k0, k1, k2) = (c1.cross(c2), c2.cross(c0), c0.cross(c1));
    let det = c0.dot(k0);
    let m = k0 * n.x + k1 * n.y + k2 * n.z;
    if det < 0.0 {
        -m
    } else {
        m
    }
}

/// The weighted sum of the influencing matrices (zero weights and out-of-range joints skipped).
pub fn blend_matrices(
    matrices: &[Mat4],
    joints: [u32; MAX_INFLUENCES],
    weights: [f32; MAX_INFLUENCES],
) -> Mat4 {
    let mut cols = [Vec4::ZERO; 4];
    for k in 0..MAX_INFLUENCES {
        let w = weights[k];
        if w == 0.0 {
            continue;
        }
        if let Some(m) = matrices.get(joints[k] as usize) {
            cols[0] += m.x_axis * w;
            cols[1] += m.y_axis * w;
            cols[2] += m.z_axis * w;
            cols[3] += m.w_axis * w;
        }
    }
    Mat4::from_cols(cols[0], cols[1], cols[2], cols[3])
}

/// Linear blend skinning of one vertex: `(sum w_i M_i) p` and the normal by the blended matrix's
/// inverse transpose, normalized.
pub fn lbs_vertex(
    matrices: &[Mat4],
    joints: [u32; MAX_INFLUENCES],
    weights: [f32; MAX_INFLUENCES],
    position: Vec3,
    normal: Vec3,
) -> (Vec3, Vec3) {
    let m = blend_matrices(matrices, joints, weights);
    let p = m.transform_point3(position);
    let (c0, c1, c2) = (
        m.x_axis.truncate(),
        m.y_axis.truncate(),
        m.z_axis.truncate(),
    );
    let n = cofactor_normal(c0, c1, c2, normal).normalize_or(normal);
    (p, n)
}

/// Dual-quaternion skinning of one vertex (Kavan 2008; stretch handled in a first, linear phase:
/// see [`super::dq`]). The pivot of antipodality is the first influence with a weight.
pub fn dqs_vertex(
    palette: &[DqsJoint],
    joints: [u32; MAX_INFLUENCES],
    weights: [f32; MAX_INFLUENCES],
    position: Vec3,
    normal: Vec3,
) -> (Vec3, Vec3) {
    let used = || {
        (0..MAX_INFLUENCES).filter_map(move |k| {
            let w = weights[k];
            (w != 0.0)
                .then(|| palette.get(joints[k] as usize))
                .flatten()
                .map(|j| (j, w))
        })
    };
    let Some((first, _)) = used().next() else {
        return (position, normal);
    };
    let (p, n) = if used().all(|(j, _)| j.rigid) {
        (position, normal)
    } else {
        let mut s = Mat3::ZERO;
        for (j, w) in used() {
            s += j.stretch * w;
        }
        (
            s * position,
            cofactor_normal(s.x_axis, s.y_axis, s.z_axis, normal),
        )
    };
    let dq = DualQuat::blend(first.dq.real, used().map(|(j, w)| (j.dq, w)));
    let p = dq.transform_point(p);
    let n = dq.transform_vector(n).normalize_or(normal);
    (p, n)
}

/// Skins a whole mesh with `matrices` (one per joint) into `positions` and `normals` (resized).
pub fn skin_mesh(
    mesh: &SourceMesh,
    matrices: &[Mat4],
    method: SkinMethod,
    positions: &mut Vec<Vec3>,
    normals: &mut Vec<Vec3>,
) {
    positions.clear();
    normals.clear();
    let n = mesh
        .positions
        .len()
        .min(mesh.normals.len())
        .min(mesh.joints.len())
        .min(mesh.weights.len());
    let mut dqs = Vec::new();
    if method == SkinMethod::DualQuat {
        super::dq::dqs_palette(matrices, &mut dqs);
    }
    for v in 0..n {
        let j = mesh.joints[v].map(u32::from);
        let w = mesh.weights[v];
        let (p, nrm) = match method {
            SkinMethod::Linear => lbs_vertex(matrices, j, w, mesh.positions[v], mesh.normals[v]),
            SkinMethod::DualQuat => dqs_vertex(&dqs, j, w, mesh.positions[v], mesh.normals[v]),
        };
        positions.push(p);
        normals.push(nrm);
    }
}

/// Skins only the positions of a mesh with LBS (for bounds and error measurement).
pub fn skin_positions_lbs(mesh: &SourceMesh, matrices: &[Mat4], out: &mut Vec<Vec3>) {
    out.clear();
    let n = mesh
        .positions
        .len()
        .min(mesh.joints.len())
        .min(mesh.weights.len());
    out.extend((0..n).map(|v| {
        blend_matrices(matrices, mesh.joints[v].map(u32::from), mesh.weights[v])
            .transform_point3(mesh.positions[v])
    }));
}
