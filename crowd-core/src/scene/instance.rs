//! Per-instance maths that both backends run, written out operation by operation so that a shader can
//! mirror it exactly: where an instance stands at scene time `t`, its model matrix relative to the
//! camera, its clip time and its bounding sphere.
//!
//! Every function takes the eye position and works camera-relative: the instance's stored position
//! minus the eye is taken first (one subtraction, exact for nearby values), then the walk offset is
//! added, so that crowds far from the world origin keep their precision.

use crate::frame::InstanceRecord;
use crate::math::Sphere;
use glam::{Mat4, Vec3, Vec4};

/// `(sin h, cos h)` of the instance's heading.
#[inline]
pub fn heading_sin_cos(inst: &InstanceRecord) -> (f32, f32) {
    inst.heading.sin_cos()
}

/// Unit walking direction of a heading: `(sin h, 0, cos h)` (heading 0 faces +Z).
#[inline]
pub fn heading_forward(heading: f32) -> Vec3 {
    let (s, c) = heading.sin_cos();
    Vec3::new(s, 0.0, c)
}

/// Rotates `v` about +Y by the angle whose sine and cosine are `s`, `c`:
/// `(c x + s z, y, -s x + c z)`.
#[inline]
pub fn rotate_y(v: Vec3, s: f32, c: f32) -> Vec3 {
    Vec3::new(c * v.x + s * v.z, v.y, -s * v.x + c * v.z)
}

/// The instance's origin at scene time `t`, minus `eye`:
/// `(position - eye) + forward * (walk_speed * t)`, in that order of operations.
#[inline]
pub fn origin_relative(inst: &InstanceRecord, eye: Vec3, t: f32) -> Vec3 {
    let (s, c) = heading_sin_cos(inst);
    origin_relative_sc(inst, eye, t, s, c)
}

/// [`origin_relative`] with the heading's sine and cosine already known.
#[inline]
pub fn origin_relative_sc(inst: &InstanceRecord, eye: Vec3, t: f32, s: f32, c: f32) -> Vec3 {
    let walked = inst.walk_speed * t;
    (Vec3::from(inst.position) - eye) + Vec3::new(s, 0.0, c) * walked
}

/// The model matrix relative to the eye: `translate(origin_relative) * rotate_y(heading) * scale`.
/// It takes model-space points to camera-relative world points.
pub fn model_relative(inst: &InstanceRecord, eye: Vec3, t: f32) -> Mat4 {
    let (s, c) = heading_sin_cos(inst);
    let k = inst.scale;
    let o = origin_relative(inst, eye, t);
    Mat4::from_cols(
        Vec4::new(c * k, 0.0, -s * k, 0.0),
        Vec4::new(0.0, k, 0.0, 0.0),
        Vec4::new(s * k, 0.0, c * k, 0.0),
        o.extend(1.0),
    )
}

/// The instance's clip time at scene time `t`: `time_offset + speed * t` (seconds into its clip,
/// before looping or clamping, which the animation sampler does).
#[inline]
pub fn clip_time(inst: &InstanceRecord, t: f32) -> f32 {
    inst.time_offset + inst.speed * t
}

/// The instance's bounding sphere at scene time `t`, camera-relative: the clip's model-space sphere
/// `bounds` (centre xyz, radius) scaled, turned and placed: centre
/// `origin_relative + rotate_y(scale * centre)`, radius `scale * radius`.
#[inline]
pub fn sphere_relative(inst: &InstanceRecord, bounds: [f32; 4], eye: Vec3, t: f32) -> Sphere {
    let (s, c) = heading_sin_cos(inst);
    sphere_relative_sc(inst, bounds, eye, t, s, c)
}

/// [`sphere_relative`] with the heading's `(sin, cos)` already known ([`heading_sin_cos`]).
#[inline]
pub fn sphere_relative_sc(
    inst: &InstanceRecord,
    bounds: [f32; 4],
    eye: Vec3,
    t: f32,
    s: f32,
    c: f32,
) -> Sphere {
    let k = inst.scale;
    let local = Vec3::new(bounds[0] * k, bounds[1] * k, bounds[2] * k);
    Sphere {
        center: origin_relative_sc(inst, eye, t, s, c) + rotate_y(local, s, c),
        radius: bounds[3] * k,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inst() -> InstanceRecord {
        InstanceRecord {
            position: [10.0, 0.5, -3.0],
            heading: 0.7,
            scale: 1.3,
            walk_speed: 1.5,
            speed: 1.0,
            ..Default::default()
        }
    }

    #[test]
    fn model_matrix_agrees_with_glam_composition() {
        let i = inst();
        let eye = Vec3::new(1.0, 2.0, 3.0);
        let m = model_relative(&i, eye, 2.0);
        let o = origin_relative(&i, eye, 2.0);
        let g = Mat4::from_translation(o)
            * Mat4::from_rotation_y(i.heading)
            * Mat4::from_scale(Vec3::splat(i.scale));
        assert!(m.abs_diff_eq(g, 1e-5), "{m} vs {g}");
    }

    #[test]
    fn walking_moves_along_the_heading() {
        let i = inst();
        let a = origin_relative(&i, Vec3::ZERO, 0.0);
        let b = origin_relative(&i, Vec3::ZERO, 2.0);
        let d = (b - a) / 3.0;
        assert!(d.abs_diff_eq(heading_forward(i.heading), 1e-5));
    }

    #[test]
    fn sphere_follows_the_model_matrix() {
        let i = inst();
        let eye = Vec3::new(-4.0, 1.0, 2.0);
        let b = [0.1, 0.9, 0.2, 1.1];
        let s = sphere_relative(&i, b, eye, 1.0);
        let c = model_relative(&i, eye, 1.0).transform_point3(Vec3::new(b[0], b[1], b[2]));
        assert!(s.center.abs_diff_eq(c, 1e-5));
        assert!((s.radius - 1.1 * 1.3).abs() < 1e-6);
    }
}
