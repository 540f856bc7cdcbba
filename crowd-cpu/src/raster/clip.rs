//! Clipping in homogeneous clip space, before the divide by w (METHODS.md "Rasterization rules").
//!
//! A GPU clips every triangle against `0 <= z <= w` (wgpu's depth range) and, at the sides, only
//! against a guard band far outside the viewport, so that the edges inside the viewport are the
//! triangle's own. We do the same: near and far planes exactly, and the sides at `|x|, |y| <= GUARD * w`
//! with a guard band wide enough that a clipped edge never lies within the viewport, but narrow enough
//! that snapped coordinates stay within the edge functions' integer range (see `setup.rs`).
//!
//! Clipping interpolates every attribute linearly in the clip-space parameter t, which is exact for
//! attributes that are linear on the triangle in world space (position, normal, UV): perspective does
//! not enter until the divide.

use glam::{Vec2, Vec3, Vec4};

/// A vertex of a polygon being clipped: clip-space position and the attributes the shading needs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ClipVertex {
    /// Clip-space position (wgpu: x, y in [-w, w], z in [0, w]).
    pub clip: Vec4,
    /// Camera-relative position.
    pub position: Vec3,
    /// Normal (not normalised after interpolation).
    pub normal: Vec3,
    /// Texture coordinates.
    pub uv: Vec2,
}

impl ClipVertex {
    fn lerp(&self, other: &ClipVertex, t: f32) -> ClipVertex {
        ClipVertex {
            clip: self.clip + (other.clip - self.clip) * t,
            position: self.position + (other.position - self.position) * t,
            normal: self.normal + (other.normal - self.normal) * t,
            uv: self.uv + (other.uv - self.uv) * t,
        }
    }
}

/// The largest polygon clipping a triangle by [`PLANES`] planes can make.
pub const MAX_POLYGON: usize = 3 + PLANES;

/// Number of clip planes: near, far, and the four guard-band sides.
pub const PLANES: usize = 6;

/// The outcode bits of all planes.
pub const ALL_PLANES: u32 = (1 << PLANES) - 1;

/// Signed distances of `c` to the six planes (inside when >= 0), for a guard band of `guard_x` and
/// `guard_y` (in units of w).
#[inline]
fn distances(c: Vec4, guard_x: f32, guard_y: f32) -> [f32; PLANES] {
    [
        c.z,
        c.w - c.z,
        guard_x * c.w + c.x,
        guard_x * c.w - c.x,
        guard_y * c.w + c.y,
        guard_y * c.w - c.y,
    ]
}

/// Bit `i` set when the point is outside plane `i`.
#[inline]
pub fn outcode(c: Vec4, guard_x: f32, guard_y: f32) -> u32 {
    let d = distances(c, guard_x, guard_y);
    let mut code = 0;
    for (i, d) in d.iter().enumerate() {
        // A NaN counts as outside: such a triangle is dropped, not drawn wild.
        if d.is_nan() || *d < 0.0 {
            code |= 1 << i;
        }
    }
    code
}

/// A convex polygon of at most [`MAX_POLYGON`] vertices, on the stack.
#[derive(Clone, Copy, Debug)]
pub struct Polygon {
    /// Vertices; the first `len` are valid.
    pub vertices: [ClipVertex; MAX_POLYGON],
    /// Number of vertices.
    pub len: usize,
}

/// Clips triangle `tri` against the planes whose bits are set in `planes` (Sutherland–Hodgman), keeping
/// the triangle's vertex order. Returns a polygon of 0 or 3..=9 vertices.
pub fn clip_triangle(tri: &[ClipVertex; 3], planes: u32, guard_x: f32, guard_y: f32) -> Polygon {
    let mut a = Polygon {
        vertices: [ClipVertex::default(); MAX_POLYGON],
        len: 3,
    };
    a.vertices[..3].copy_from_slice(tri);
    let mut b = a;
    for plane in 0..PLANES {
        if planes & (1 << plane) == 0 {
            continue;
        }
        let (src, dst) = (&a, &mut b);
        dst.len = 0;
        for i in 0..src.len {
            let p = &src.vertices[i];
            let q = &src.vertices[(i + 1) % src.len];
            let dp = distances(p.clip, guard_x, guard_y)[plane];
            let dq = distances(q.clip, guard_x, guard_y)[plane];
            if dp >= 0.0 {
                dst.vertices[dst.len] = *p;
                dst.len += 1;
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                // The crossing, computed from the inside vertex so that both triangles sharing this
                // edge get the same point.
                let v = if dp >= 0.0 {
                    p.lerp(q, dp / (dp - dq))
                } else {
                    q.lerp(p, dq / (dq - dp))
                };
                dst.vertices[dst.len] = v;
                dst.len += 1;
            }
            if dst.len + 1 >= MAX_POLYGON && i + 1 < src.len {
                // Cannot happen for a convex polygon (each plane adds at most one vertex); a guard
                // against NaN-driven sign flips, keeping the array in bounds.
                break;
            }
        }
        std::mem::swap(&mut a, &mut b);
        if a.len < 3 {
            a.len = 0;
            return a;
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f32, y: f32, z: f32, w: f32) -> ClipVertex {
        ClipVertex {
            clip: Vec4::new(x, y, z, w),
            position: Vec3::new(x, y, z),
            ..Default::default()
        }
    }

    #[test]
    fn a_triangle_crossing_the_near_plane_becomes_a_quad() {
        let t = [
            v(0.0, 0.0, -1.0, 1.0),
            v(1.0, 0.0, 1.0, 1.0),
            v(0.0, 1.0, 1.0, 1.0),
        ];
        let p = clip_triangle(&t, 1, 10.0, 10.0);
        assert_eq!(p.len, 4);
        for v in &p.vertices[..p.len] {
            assert!(v.clip.z >= -1e-6);
        }
    }

    #[test]
    fn a_triangle_behind_is_empty() {
        let t = [
            v(0.0, 0.0, -1.0, 1.0),
            v(1.0, 0.0, -1.0, 1.0),
            v(0.0, 1.0, -2.0, 1.0),
        ];
        assert_eq!(clip_triangle(&t, 1, 10.0, 10.0).len, 0);
        assert_eq!(outcode(t[0].clip, 10.0, 10.0) & 1, 1);
        assert_eq!(outcode(Vec4::splat(f32::NAN), 10.0, 10.0), 0b111111);
    }
}
