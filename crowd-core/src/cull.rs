//! Frustum culling (DESIGN.md "One frame", step 2): the six planes of the view frustum taken from the
//! view-projection matrix, and each instance's animated bounding sphere against them.
//!
//! The planes are computed once per frame on the CPU (`Frustum::from_view_proj`) and the GPU backend
//! uploads these same numbers, so both sides test against bit-identical planes. The test itself is six
//! dot products; its result is a signed margin (how far, in world units, the sphere reaches into the
//! frustum past its tightest plane) so that cross-validation can tell a near tie from a disagreement.

use crate::frame::InstanceRecord;
use crate::math::Sphere;
use crate::scene::instance::sphere_relative;
use glam::{Mat4, Vec3, Vec4};

/// The planes' order in [`Frustum::planes`].
pub const PLANE_NAMES: [&str; 6] = ["left", "right", "bottom", "top", "near", "far"];

/// Six inward-facing planes `(n, d)` with unit `n`: a point p is inside when `n . p + d >= 0` for all.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frustum {
    /// `xyz` the unit inward normal, `w` the offset; order as [`PLANE_NAMES`].
    pub planes: [Vec4; 6],
}

impl Frustum {
    /// The planes of the clip volume of wgpu (`-w <= x, y <= w`, `0 <= z <= w`) pulled back through
    /// `view_proj` (Gribb and Hartmann's method): left `r3 + r0`, right `r3 - r0`, bottom `r3 + r1`,
    /// top `r3 - r1`, near `r2`, far `r3 - r2`, where `rk` is row k; each divided by the length of its
    /// `xyz`. For camera-relative culling pass `Camera::view_proj_relative()`.
    pub fn from_view_proj(view_proj: &Mat4) -> Frustum {
        let r0 = view_proj.row(0);
        let r1 = view_proj.row(1);
        let r2 = view_proj.row(2);
        let r3 = view_proj.row(3);
        let raw = [r3 + r0, r3 - r0, r3 + r1, r3 - r1, r2, r3 - r2];
        Frustum {
            planes: raw.map(|p| {
                let len = p.truncate().length();
                if len > 0.0 {
                    p / len
                } else {
                    p
                }
            }),
        }
    }

    /// Signed distance of `p` to plane `k` (positive inside).
    #[inline]
    pub fn distance(&self, k: usize, p: Vec3) -> f32 {
        let q = self.planes[k];
        q.x * p.x + q.y * p.y + q.z * p.z + q.w
    }

    /// The sphere's margin: `min over planes of (n . c + d + r)`, computed plane by plane in
    /// [`PLANE_NAMES`] order. Positive when part of the sphere lies inside every plane's half-space,
    /// zero when it only touches a plane, negative when it is wholly outside one.
    #[inline]
    pub fn sphere_margin(&self, center: Vec3, radius: f32) -> f32 {
        let mut m = f32::INFINITY;
        for k in 0..6 {
            m = m.min(self.distance(k, center) + radius);
        }
        m
    }

    /// Whether a sphere with this margin is kept: `margin > 0` (a sphere that only touches a plane
    /// from outside is culled). A NaN margin (non-finite instance data) is culled too.
    #[inline]
    pub fn keeps(margin: f32) -> bool {
        margin > 0.0
    }
}

/// An instance's cull test at scene time `t`: its camera-relative sphere (clip bounds scaled and
/// placed, see [`sphere_relative`]) and its margin against `frustum`.
#[inline]
pub fn cull_instance(
    frustum: &Frustum,
    inst: &InstanceRecord,
    clip_bounds: [f32; 4],
    eye: Vec3,
    t: f32,
) -> (Sphere, f32) {
    let s = sphere_relative(inst, clip_bounds, eye, t);
    (s, frustum.sphere_margin(s.center, s.radius))
}
