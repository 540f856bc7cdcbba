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

/// Instances culled together by [`Frustum::cull_lanes`].
pub const LANES: usize = 8;

/// The inputs of [`LANES`] cull tests, one array per quantity (lane `j` is one instance), so
/// that the arithmetic runs on SIMD registers. Each lane holds what [`cull_instance`] reads.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CullLanes {
    /// `InstanceRecord::position`, x.
    pub px: [f32; LANES],
    /// `InstanceRecord::position`, y.
    pub py: [f32; LANES],
    /// `InstanceRecord::position`, z.
    pub pz: [f32; LANES],
    /// `sin` of the heading, as `heading.sin_cos().0`.
    pub sin: [f32; LANES],
    /// `cos` of the heading, as `heading.sin_cos().1`.
    pub cos: [f32; LANES],
    /// `InstanceRecord::walk_speed`.
    pub walk: [f32; LANES],
    /// `InstanceRecord::scale`.
    pub scale: [f32; LANES],
    /// The clip's model-space sphere: centre x.
    pub bx: [f32; LANES],
    /// Centre y.
    pub by: [f32; LANES],
    /// Centre z.
    pub bz: [f32; LANES],
    /// Radius.
    pub br: [f32; LANES],
}

impl CullLanes {
    /// Sets lane `j` from an instance, its clip bounds and the heading's `(sin, cos)`.
    #[inline(always)]
    pub fn set(&mut self, j: usize, inst: &InstanceRecord, bounds: [f32; 4], sin_cos: (f32, f32)) {
        self.px[j] = inst.position[0];
        self.py[j] = inst.position[1];
        self.pz[j] = inst.position[2];
        self.sin[j] = sin_cos.0;
        self.cos[j] = sin_cos.1;
        self.walk[j] = inst.walk_speed;
        self.scale[j] = inst.scale;
        self.bx[j] = bounds[0];
        self.by[j] = bounds[1];
        self.bz[j] = bounds[2];
        self.br[j] = bounds[3];
    }
}

/// What [`Frustum::cull_lanes`] finds per lane: the margin and the camera-relative sphere as the
/// candidates want it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CullResult {
    /// [`Frustum::sphere_margin`] of the lane's sphere.
    pub margin: [f32; LANES],
    /// `length(centre)`.
    pub distance: [f32; LANES],
    /// The sphere's radius.
    pub radius: [f32; LANES],
}

impl Frustum {
    /// [`cull_instance`] for [`LANES`] instances at once, bit for bit: every lane goes through the
    /// same operations in the same order as [`sphere_relative`] and [`Frustum::sphere_margin`]
    /// (IEEE operations round the same in a SIMD lane as alone), only laid out so that the
    /// compiler can run the lanes side by side. `distance` is `centre.length()`.
    #[inline(always)]
    pub fn cull_lanes(&self, l: &CullLanes, eye: Vec3, t: f32) -> CullResult {
        let mut cx = [0.0f32; LANES];
        let mut cy = [0.0f32; LANES];
        let mut cz = [0.0f32; LANES];
        let mut out = CullResult::default();
        for j in 0..LANES {
            let (s, c, k) = (l.sin[j], l.cos[j], l.scale[j]);
            // origin_relative_sc: (position - eye) + (s, 0, c) * (walk_speed * t).
            let walked = l.walk[j] * t;
            let ox = (l.px[j] - eye.x) + s * walked;
            let oy = (l.py[j] - eye.y) + 0.0 * walked;
            let oz = (l.pz[j] - eye.z) + c * walked;
            // rotate_y(bounds * k, s, c).
            let (lx, ly, lz) = (l.bx[j] * k, l.by[j] * k, l.bz[j] * k);
            cx[j] = ox + (c * lx + s * lz);
            cy[j] = oy + ly;
            cz[j] = oz + (-s * lx + c * lz);
            out.radius[j] = l.br[j] * k;
        }
        for j in 0..LANES {
            let mut m = f32::INFINITY;
            for q in &self.planes {
                m = m.min(q.x * cx[j] + q.y * cy[j] + q.z * cz[j] + q.w + out.radius[j]);
            }
            out.margin[j] = m;
            out.distance[j] = (cx[j] * cx[j] + cy[j] * cy[j] + cz[j] * cz[j]).sqrt();
        }
        out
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn frustum() -> Frustum {
        let cam = crate::scene::Camera::default();
        Frustum::from_view_proj(&cam.view_proj_relative())
    }

    /// The same bits, or both NaN: Rust leaves a NaN's sign and payload unspecified (x86 passes on
    /// the first operand's NaN, and scalar and SIMD code may order a commutative operation's
    /// operands differently), and no decision depends on them: a NaN distance or radius gives the
    /// same `max` and comparisons whatever its bits.
    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Lanes against `cull_instance`, bit for bit (margins, distances, radii; NaN as NaN).
    fn check(
        f: &Frustum,
        insts: &[InstanceRecord; LANES],
        bounds: &[[f32; 4]; LANES],
        eye: Vec3,
        t: f32,
    ) {
        let mut lanes = CullLanes::default();
        for j in 0..LANES {
            lanes.set(j, &insts[j], bounds[j], insts[j].heading.sin_cos());
        }
        let got = f.cull_lanes(&lanes, eye, t);
        for j in 0..LANES {
            let (s, m) = cull_instance(f, &insts[j], bounds[j], eye, t);
            // Margins are never NaN (min skips NaN, from +inf): exactly the bits.
            assert_eq!(got.margin[j].to_bits(), m.to_bits(), "margin of lane {j}");
            assert!(same(got.radius[j], s.radius), "radius of lane {j}");
            let d = s.center.length();
            assert!(
                same(got.distance[j], d),
                "distance of lane {j}: {} {d}",
                got.distance[j]
            );
        }
    }

    #[test]
    fn lanes_agree_on_awkward_values() {
        let f = frustum();
        let odd = [
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            -f32::INFINITY,
            1e-40,
            -3.5,
            1e30,
        ];
        for (a, &x) in odd.iter().enumerate() {
            let insts: [InstanceRecord; LANES] = std::array::from_fn(|j| InstanceRecord {
                position: [x, odd[j], -x],
                heading: odd[(j + a) % LANES],
                scale: odd[(j + 2 * a) % LANES],
                walk_speed: odd[(3 * j + a) % LANES],
                ..Default::default()
            });
            let bounds: [[f32; 4]; LANES] =
                std::array::from_fn(|j| [odd[j], x, 0.5, odd[(j + 1) % LANES]]);
            for t in [0.0, -0.0, 1.0, f32::NAN] {
                check(&f, &insts, &bounds, Vec3::new(x, 1.7, 0.0), t);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        #[test]
        fn lanes_agree_with_cull_instance(
            v in proptest::collection::vec(-200.0f32..200.0, LANES * 10),
            eye in proptest::array::uniform3(-50.0f32..50.0),
            t in 0.0f32..20.0,
        ) {
            let f = frustum();
            let insts: [InstanceRecord; LANES] = std::array::from_fn(|j| {
                let w = &v[j * 10..];
                InstanceRecord {
                    position: [w[0], w[1] * 0.01, w[2]],
                    heading: w[3] * 0.1,
                    scale: (w[4] * 0.01).abs(),
                    walk_speed: w[5] * 0.02,
                    ..Default::default()
                }
            });
            let bounds: [[f32; 4]; LANES] = std::array::from_fn(|j| {
                let w = &v[j * 10 + 6..];
                [w[0] * 0.01, w[1] * 0.01, w[2] * 0.01, (w[3] * 0.01).abs()]
            });
            check(&f, &insts, &bounds, Vec3::from(eye), t);
        }
    }
}
