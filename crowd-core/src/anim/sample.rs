//! Clip sampling as glTF 2.0 defines it (section "Animations").
//!
//! - `STEP` holds the value of the key at or before the time.
//! - `LINEAR` interpolates translation and scale linearly and rotation by spherical linear
//!   interpolation of unit quaternions **along the shortest path** (the second key is negated when the
//!   two keys lie in opposite hemispheres), falling back to a normalized lerp when they are nearly
//!   equal. Not nlerp: slerp keeps constant angular speed, as the spec says.
//! - `CUBICSPLINE` is the spec's Hermite spline: each key stores in-tangent, value, out-tangent, and
//!   tangents are scaled by the key interval; rotations are normalized afterwards.
//! - Playback time: a looping clip repeats with period `duration` (the largest key time of any
//!   channel, DESIGN.md); a clip that does not loop is clamped to `[0, duration]`. Before a channel's
//!   first key its first value is held; after its last key the last value is held.
//! - A joint without a channel keeps its rest transform, part by part (a joint with only a rotation
//!   channel keeps its rest translation and scale).
//!
//! Malformed channels (joint out of range, value count not matching the keys, no keys) are skipped,
//! never a panic; [`crate::validate::validate`] reports them as errors.

use crate::clip::{Channel, ChannelTarget, Clip, Interpolation};
use crate::skeleton::{Skeleton, Transform};
use glam::{Quat, Vec4};

/// The time within the clip that playback time `time` shows: wrapped with period `duration` for a
/// looping clip, clamped to `[0, duration]` otherwise. Non-finite times give 0.
pub fn clip_time(clip: &Clip, time: f32) -> f32 {
    let d = clip.duration;
    if !time.is_finite() || d <= 0.0 || !d.is_finite() {
        return 0.0;
    }
    if clip.looping {
        // `rem_euclid` can return `d` itself for tiny negative times; clamp keeps it in range.
        time.rem_euclid(d).clamp(0.0, d)
    } else {
        time.clamp(0.0, d)
    }
}

/// The local transform of every joint of `skeleton` at playback time `time` of `clip`.
pub fn sample_local(skeleton: &Skeleton, clip: &Clip, time: f32) -> Vec<Transform> {
    let mut out = Vec::with_capacity(skeleton.joint_count());
    sample_local_into(skeleton, clip, time, &mut out);
    out
}

/// As [`sample_local`], into `out` (resized to the joint count; no allocation once it has grown).
pub fn sample_local_into(skeleton: &Skeleton, clip: &Clip, time: f32, out: &mut Vec<Transform>) {
    sample_at_clip_time_into(skeleton, clip, clip_time(clip, time), out);
}

/// As [`sample_local_into`] at clip time `t` taken as it is (no wrapping; keys clamp), so that a bake
/// can sample the very end of a looping clip, which playback time `duration` wraps back to 0.
pub fn sample_at_clip_time_into(
    skeleton: &Skeleton,
    clip: &Clip,
    t: f32,
    out: &mut Vec<Transform>,
) {
    out.clear();
    out.extend_from_slice(&skeleton.rest);
    out.resize(skeleton.joint_count(), Transform::IDENTITY);
    let t = if t.is_finite() { t } else { 0.0 };
    for ch in &clip.channels {
        let Some(local) = out.get_mut(ch.joint as usize) else {
            continue;
        };
        let Some(v) = sample_channel(ch, t) else {
            continue;
        };
        match ch.target {
            ChannelTarget::Translation => local.translation = v.truncate(),
            ChannelTarget::Scale => local.scale = v.truncate(),
            ChannelTarget::Rotation => local.rotation = Quat::from_vec4(v),
        }
    }
}

/// The value of one channel at clip time `t` (already wrapped or clamped), `xyz` or `xyzw`; a rotation
/// comes back normalized. `None` when the channel is malformed or its value is not finite.
pub fn sample_channel(ch: &Channel, t: f32) -> Option<Vec4> {
    let n = ch.times.len();
    let per_key = match ch.interpolation {
        Interpolation::CubicSpline => 3,
        _ => 1,
    };
    if n == 0 || ch.values.len() != n * per_key {
        return None;
    }
    let value = |k: usize| Vec4::from_array(ch.values[k * per_key + per_key / 2]);
    let rotation = ch.target == ChannelTarget::Rotation;
    // Index of the first key strictly after t: keys 0..i are at or before t.
    let i = ch.times.partition_point(|&k| k <= t);
    let v = if i == 0 {
        value(0)
    } else if i == n {
        value(n - 1)
    } else {
        let k = i - 1;
        let (t0, t1) = (ch.times[k], ch.times[i]);
        let dt = t1 - t0;
        let s = if dt > 0.0 {
            ((t - t0) / dt).clamp(0.0, 1.0)
        } else {
            0.0
        };
        match ch.interpolation {
            Interpolation::Step => value(k),
            Interpolation::Linear if rotation => slerp(value(k), value(i), s),
            Interpolation::Linear => value(k).lerp(value(i), s),
            Interpolation::CubicSpline => {
                // glTF 2.0 Appendix C: p(s) = (2s^3 - 3s^2 + 1) v_k + (s^3 - 2s^2 + s) dt b_k
                //                            + (-2s^3 + 3s^2) v_k+1 + (s^3 - s^2) dt a_k+1,
                // b_k the out-tangent of key k, a_k+1 the in-tangent of key k+1.
                let out_tangent = Vec4::from_array(ch.values[3 * k + 2]);
                let in_tangent = Vec4::from_array(ch.values[3 * i]);
                let (s2, s3) = (s * s, s * s * s);
                value(k) * (2.0 * s3 - 3.0 * s2 + 1.0)
                    + out_tangent * (dt * (s3 - 2.0 * s2 + s))
                    + value(i) * (-2.0 * s3 + 3.0 * s2)
                    + in_tangent * (dt * (s3 - s2))
            }
        }
    };
    let v = if rotation { normalize_quat(v)? } else { v };
    v.is_finite().then_some(v)
}

/// Unit quaternion `q` (xyzw), `None` for a zero or non-finite one.
fn normalize_quat(q: Vec4) -> Option<Vec4> {
    let len = q.length();
    (len > 1e-12 && len.is_finite()).then(|| q / len)
}

/// Spherical linear interpolation of quaternions (xyzw) along the shortest path; the inputs need not
/// be exactly unit (glTF files store them rounded), the result is normalized by the caller.
pub fn slerp(a: Vec4, b: Vec4, s: f32) -> Vec4 {
    let (Some(a), Some(b)) = (normalize_quat(a), normalize_quat(b)) else {
        return a.lerp(b, s);
    };
    // In f64, with the angle from atan2(|a - b|, |a + b|) (exact for small angles, where acos of a
    // dot product near 1 loses half the digits).
    let (a, mut b) = (a.as_dvec4(), b.as_dvec4());
    if a.dot(b) < 0.0 {
        // q and -q are the same rotation: go the short way round.
        b = -b;
    }
    let s = s as f64;
    let half = (a - b).length().atan2((a + b).length()); // theta / 2
    let theta = 2.0 * half;
    let sin_theta = theta.sin();
    let r = if sin_theta < 1e-9 {
        a.lerp(b, s)
    } else {
        a * (((1.0 - s) * theta).sin() / sin_theta) + b * ((s * theta).sin() / sin_theta)
    };
    r.as_vec4()
}
