//! The palette table: each clip baked into skinning matrices at a fixed rate, the bake's measured
//! error, and the clip's animated bounds.
//!
//! **Frames.** A clip of duration `d` baked at a requested rate `r` gets
//! `frame_count = ceil(d * r) + 1` frames, evenly spaced so that frame 0 is at time 0 and the last is
//! exactly at `d`; the stored `rate_hz = (frame_count - 1) / d` is therefore at least `r`. A clip of
//! zero duration (or the synthetic rest clip) has one frame.
//!
//! **Rate.** By default the key rate of the densest channel, times the smallest whole number that
//! reaches 30 Hz ([`BakeOptions::min_rate_hz`]; 24 Hz keys give 48 Hz) so that evenly spaced keys
//! land on frames; [`BakeOptions::rate_overrides`] fixes it per clip name.
//!
//! **Error and the rule.** An instance's pose is two neighbouring frames blended linearly, matrix by
//! matrix ([`frame_blend`] gives the frames and the weight). That error is measured, not estimated:
//! at `samples_per_interval` evenly spaced times inside every frame interval, the mesh is skinned
//! (LBS) from the blended matrices and from exactly sampled ones, and `max_error` is the largest
//! vertex distance. The bound is `max_error_fraction` (0.5%) of the character's height. When the
//! measured error exceeds it, the rate is doubled and the clip baked again, up to
//! [`BakeOptions::max_rate_hz`] (240 Hz); a clip still over the bound there (a STEP channel, a
//! discontinuity) keeps the 240 Hz bake, and its error is reported as measured (`bake_max_error` in
//! `crowd inspect --json`, `ClipRecord::bake_error` in the pool) for the caller to judge: `crowd pose`
//! samples exactly. A rate override is never raised.
//!
//! **Bounds.** The sphere holds the LBS and DQS skinned mesh at every baked frame and at every
//! measurement time (exact and bake-blended). Between frames LBS with blended matrices is a convex
//! combination of the two frames' positions, so it stays inside; the radius is padded by the measured
//! error (plus 1e-4 of the radius for rounding) to cover exact sampling between measurement times.
//!
//! **Clip-less characters** (OBJ, static meshes): [`bake_all`] bakes the synthetic [`rest_clip`] (one
//! frame, the rest pose), and the pool gives such a character that one clip, named `rest`, so every
//! instance can use clip 0.

use super::dq::{dqs_palette, DqsJoint};
use super::pose::Poser;
use super::skin::{blend_matrices, dqs_vertex};
use super::BakedClip;
use crate::character::Character;
use crate::clip::Clip;
use crate::math::Sphere;
use glam::{Mat4, Vec3};

/// Name of the synthetic clip of a character that has none.
pub const REST_CLIP_NAME: &str = "rest";

/// How clips are baked.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeOptions {
    /// Lowest bake rate (frames per second); the default rate is `max(key rate, this)`.
    pub min_rate_hz: f32,
    /// Highest rate the adaptive rule raises a clip to.
    pub max_rate_hz: f32,
    /// Fixed rates for clips by name (not raised by the error rule).
    pub rate_overrides: Vec<(String, f32)>,
    /// The error bound, as a fraction of the character's height.
    pub max_error_fraction: f32,
    /// Measurement times inside each frame interval.
    pub samples_per_interval: u32,
    /// Most frames one clip may have (the rate is lowered for longer clips).
    pub max_frames: u32,
}

impl Default for BakeOptions {
    fn default() -> Self {
        BakeOptions {
            min_rate_hz: 30.0,
            max_rate_hz: 240.0,
            rate_overrides: Vec::new(),
            max_error_fraction: 0.005,
            samples_per_interval: 3,
            max_frames: 8192,
        }
    }
}

impl BakeOptions {
    /// The error bound for `character`, in model units.
    pub fn error_bound(&self, character: &Character) -> f32 {
        self.max_error_fraction * character.height()
    }

    /// The fixed rate asked for `clip`, if any.
    pub fn override_for(&self, clip: &Clip) -> Option<f32> {
        self.rate_overrides
            .iter()
            .find(|(n, r)| *n == clip.name && r.is_finite() && *r > 0.0)
            .map(|(_, r)| *r)
    }

    /// The first rate tried for `clip`: its override, else the key rate of its densest channel
    /// times the smallest whole number that reaches `min_rate_hz` (24 Hz keys bake at 48 Hz, not
    /// 30), so that evenly spaced keys fall on baked frames and a key's kink is never blended
    /// across; `min_rate_hz` for a clip without key spacing.
    pub fn initial_rate(&self, clip: &Clip) -> f32 {
        self.override_for(clip).unwrap_or_else(|| {
            let key = clip.key_rate_hz();
            let min = self.min_rate_hz.max(1.0);
            if key.is_finite() && key > 0.0 {
                key * (min / key).ceil().max(1.0)
            } else {
                min
            }
        })
    }
}

/// The synthetic clip of a character without clips: no channels, zero duration, the rest pose.
pub fn rest_clip() -> Clip {
    Clip {
        name: REST_CLIP_NAME.into(),
        duration: 0.0,
        channels: Vec::new(),
        looping: true,
    }
}

/// Instance pose -> two baked frames and the blend weight of the second: the one formula both
/// backends use (the WGSL copies it line by line).
///
/// ```text
/// if frame_count < 2 or !(duration > 0): return (0, 0, 0)
/// t  = looping ? time - duration * floor(time / duration) : time
/// x  = clamp(t * rate_hz, 0, frame_count - 1)
/// f0 = min(floor(x), frame_count - 2)
/// return (f0, f0 + 1, x - f0)
/// ```
/// Non-finite `time` is taken as 0. The weight is in `[0, 1]`; the pose is
/// `(1 - w) * frame[f0] + w * frame[f0 + 1]`, matrix by matrix.
pub fn frame_blend(
    rate_hz: f32,
    frame_count: u32,
    duration: f32,
    looping: bool,
    time: f32,
) -> (u32, u32, f32) {
    if frame_count < 2 || duration <= 0.0 || !duration.is_finite() || !rate_hz.is_finite() {
        return (0, 0, 0.0);
    }
    let time = if time.is_finite() { time } else { 0.0 };
    let t = if looping {
        time - duration * (time / duration).floor()
    } else {
        time
    };
    let x = (t * rate_hz).clamp(0.0, (frame_count - 1) as f32);
    let f0 = (x.floor() as u32).min(frame_count - 2);
    (f0, f0 + 1, x - f0 as f32)
}

/// `(1 - w) * a + w * b`, matrix by matrix, into `out`.
pub fn lerp_palettes(a: &[Mat4], b: &[Mat4], w: f32, out: &mut Vec<Mat4>) {
    out.clear();
    out.extend(a.iter().zip(b).map(|(a, b)| *a * (1.0 - w) + *b * w));
}

impl BakedClip {
    /// The matrices of frame `f` (clamped to the last frame; empty for an empty bake).
    pub fn frame(&self, f: u32) -> &[Mat4] {
        let j = self.joint_count as usize;
        let f = f.min(self.frame_count.saturating_sub(1)) as usize;
        self.matrices.get(f * j..(f + 1) * j).unwrap_or(&[])
    }

    /// The blended skinning matrices at playback time `time` ([`frame_blend`]), into `out`.
    pub fn palette_at(&self, duration: f32, looping: bool, time: f32, out: &mut Vec<Mat4>) {
        let (f0, f1, w) = frame_blend(self.rate_hz, self.frame_count, duration, looping, time);
        lerp_palettes(self.frame(f0), self.frame(f1), w, out);
    }
}

/// Bakes clip `clip_index` of `character` with the adaptive rule (see the module docs). An index
/// beyond the clips bakes the rest pose.
pub fn bake_clip(character: &Character, clip_index: usize, options: &BakeOptions) -> BakedClip {
    let rest = rest_clip();
    let clip = character.clips.get(clip_index).unwrap_or(&rest);
    bake_clip_adaptive(character, clip, options)
}

/// One bake per clip in the character's clip order; for a character without clips, one bake of
/// [`rest_clip`] (the pool names it `rest`).
pub fn bake_all(character: &Character, options: &BakeOptions) -> Vec<BakedClip> {
    if character.clips.is_empty() {
        return vec![bake_clip_adaptive(character, &rest_clip(), options)];
    }
    character
        .clips
        .iter()
        .map(|c| bake_clip_adaptive(character, c, options))
        .collect()
}

/// Bakes `clip` (which need not belong to `character`'s list) with the adaptive rule.
pub fn bake_clip_adaptive(character: &Character, clip: &Clip, options: &BakeOptions) -> BakedClip {
    let bound = options.error_bound(character);
    let fixed = options.override_for(clip).is_some();
    let max_rate = options.max_rate_hz.max(options.min_rate_hz);
    let mut rate = options.initial_rate(clip);
    let mut poser = Poser::new(&character.skeleton);
    loop {
        let (frames, matrices, effective) = bake_frames(&mut poser, clip, rate, options.max_frames);
        let error = measure_error(
            &mut poser,
            character,
            clip,
            &matrices,
            frames,
            options.samples_per_interval,
        );
        if fixed || error <= bound || rate >= max_rate || frames >= options.max_frames {
            let bounds = animated_bounds(
                &mut poser,
                character,
                clip,
                &matrices,
                frames,
                options.samples_per_interval,
                error,
            );
            return BakedClip {
                rate_hz: effective,
                frame_count: frames,
                joint_count: character.skeleton.joint_count() as u32,
                matrices,
                max_error: error,
                bounds: bounds.sphere,
                bounds_box: bounds.clip_box,
                interval_boxes: bounds.interval_boxes,
            };
        }
        rate = (rate * 2.0).min(max_rate);
    }
}

/// Bakes `clip` at exactly the requested rate (no error rule): frames, matrices, effective rate.
pub fn bake_at_rate(character: &Character, clip: &Clip, rate_hz: f32) -> BakedClip {
    let options = BakeOptions {
        rate_overrides: vec![(clip.name.clone(), rate_hz)],
        ..BakeOptions::default()
    };
    bake_clip_adaptive(character, clip, &options)
}

/// The clip time of frame `k` of `frames` spanning `[0, duration]`.
fn frame_time(k: u32, frames: u32, duration: f32) -> f32 {
    if frames < 2 {
        return 0.0;
    }
    (k as f64 * duration as f64 / (frames - 1) as f64) as f32
}

fn bake_frames(
    poser: &mut Poser<'_>,
    clip: &Clip,
    rate: f32,
    max_frames: u32,
) -> (u32, Vec<Mat4>, f32) {
    let d = clip.duration;
    let frames = if d > 0.0 && d.is_finite() {
        let n = (d as f64 * rate as f64 - 1e-3).ceil().max(1.0) + 1.0;
        n.min(max_frames.max(2) as f64) as u32
    } else {
        1
    };
    let effective = if frames > 1 {
        ((frames - 1) as f64 / d as f64) as f32
    } else {
        rate
    };
    let joints = poser.skeleton().joint_count();
    let mut matrices = Vec::with_capacity(frames as usize * joints);
    let mut scratch = Vec::with_capacity(joints);
    for k in 0..frames {
        poser.skinning_at_clip_time(Some(clip), frame_time(k, frames, d), &mut scratch);
        matrices.extend_from_slice(&scratch);
    }
    (frames, matrices, effective)
}

/// Calls `f(interval, s, clip_time)` for every measurement time.
fn for_each_sample(frames: u32, duration: f32, samples: u32, mut f: impl FnMut(u32, f32, f32)) {
    for k in 0..frames.saturating_sub(1) {
        let (t0, t1) = (
            frame_time(k, frames, duration),
            frame_time(k + 1, frames, duration),
        );
        for j in 1..=samples {
            let s = j as f32 / (samples + 1) as f32;
            f(k, s, t0 + (t1 - t0) * s);
        }
    }
}

fn lbs_positions(character: &Character, matrices: &[Mat4], out: &mut Vec<Vec3>) {
    super::skin::skin_positions_lbs(&character.mesh, matrices, out);
}

fn measure_error(
    poser: &mut Poser<'_>,
    character: &Character,
    clip: &Clip,
    matrices: &[Mat4],
    frames: u32,
    samples: u32,
) -> f32 {
    let j = character.skeleton.joint_count();
    let (mut exact, mut blended) = (Vec::new(), Vec::new());
    let (mut pe, mut pb) = (Vec::new(), Vec::new());
    let mut worst = 0.0f32;
    for_each_sample(frames, clip.duration, samples, |k, s, t| {
        let k = k as usize;
        poser.skinning_at_clip_time(Some(clip), t, &mut exact);
        lerp_palettes(
            &matrices[k * j..(k + 1) * j],
            &matrices[(k + 1) * j..(k + 2) * j],
            s,
            &mut blended,
        );
        lbs_positions(character, &exact, &mut pe);
        lbs_positions(character, &blended, &mut pb);
        for (a, b) in pe.iter().zip(&pb) {
            worst = worst.max(a.distance(*b));
        }
    });
    worst
}

fn dqs_positions(character: &Character, palette: &[DqsJoint], out: &mut Vec<Vec3>) {
    let m = &character.mesh;
    out.clear();
    let n = m.positions.len().min(m.joints.len()).min(m.weights.len());
    out.extend((0..n).map(|v| {
        dqs_vertex(
            palette,
            m.joints[v].map(u32::from),
            m.weights[v],
            m.positions[v],
            Vec3::Y,
        )
        .0
    }));
}

/// Which moment of a clip a posed mesh of [`for_each_posed_mesh`] is at.
#[derive(Clone, Copy)]
enum Moment {
    /// Baked frame `k`.
    Frame(usize),
    /// A measurement time between baked frames `k` and `k + 1` (exact or bake-blended).
    Between(usize),
}

/// Calls `f` with the LBS and DQS positions of every baked frame, then (when `samples_too`) of every
/// measurement time, exact and bake-blended, each with its moment.
#[allow(clippy::too_many_arguments)]
fn for_each_posed_mesh(
    poser: &mut Poser<'_>,
    character: &Character,
    clip: &Clip,
    matrices: &[Mat4],
    frames: u32,
    samples: u32,
    samples_too: bool,
    mut f: impl FnMut(Moment, &[Vec3]),
) {
    let j = character.skeleton.joint_count();
    let (mut pos, mut dqs, mut pal) = (Vec::new(), Vec::new(), Vec::new());
    let mut visit = |at: Moment, m: &[Mat4], f: &mut dyn FnMut(Moment, &[Vec3])| {
        lbs_positions(character, m, &mut pos);
        f(at, &pos);
        dqs_palette(m, &mut dqs);
        dqs_positions(character, &dqs, &mut pos);
        f(at, &pos);
    };
    for k in 0..frames as usize {
        visit(Moment::Frame(k), &matrices[k * j..(k + 1) * j], &mut f);
    }
    if samples_too {
        for_each_sample(frames, clip.duration, samples, |k, s, t| {
            let k = k as usize;
            poser.skinning_at_clip_time(Some(clip), t, &mut pal);
            visit(Moment::Between(k), &pal, &mut f);
            lerp_palettes(
                &matrices[k * j..(k + 1) * j],
                &matrices[(k + 1) * j..(k + 2) * j],
                s,
                &mut pal,
            );
            visit(Moment::Between(k), &pal, &mut f);
        });
    }
}

/// A clip's animated bounds (see [`BakedClip`]'s fields): the sphere, the clip's box and one box
/// per interval between baked frames.
struct AnimatedBounds {
    sphere: Sphere,
    clip_box: [Vec3; 2],
    interval_boxes: Vec<[Vec3; 2]>,
}

fn animated_bounds(
    poser: &mut Poser<'_>,
    character: &Character,
    clip: &Clip,
    matrices: &[Mat4],
    frames: u32,
    samples: u32,
    error: f32,
) -> AnimatedBounds {
    let intervals = (frames as usize).saturating_sub(1).max(1);
    let empty = AnimatedBounds {
        sphere: Sphere::default(),
        clip_box: [Vec3::ZERO; 2],
        interval_boxes: vec![[Vec3::ZERO; 2]; intervals],
    };
    if character.mesh.positions.is_empty() {
        return empty;
    }
    // Centre: middle of the box around every baked frame; radius: farthest vertex of any frame or
    // measurement time from it.
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for_each_posed_mesh(
        poser,
        character,
        clip,
        matrices,
        frames,
        samples,
        false,
        |_, ps| {
            for p in ps.iter().filter(|p| p.is_finite()) {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        },
    );
    if lo.x > hi.x {
        return empty;
    }
    let center = (lo + hi) * 0.5;
    let mut radius = 0.0f32;
    // Each interval's box over its two frames and the times between them (the pose shown between
    // frames k and k + 1 blends those two: `frame_blend`); the clip's box is their union.
    let mut boxes = vec![[Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)]; intervals];
    for_each_posed_mesh(
        poser,
        character,
        clip,
        matrices,
        frames,
        samples,
        true,
        |at, ps| {
            let (first, last) = match at {
                Moment::Frame(k) => (k.saturating_sub(1), k.min(intervals - 1)),
                Moment::Between(k) => (k, k),
            };
            for p in ps.iter().filter(|p| p.is_finite()) {
                radius = radius.max(p.distance(center));
                for b in &mut boxes[first..=last] {
                    b[0] = b[0].min(*p);
                    b[1] = b[1].max(*p);
                }
            }
        },
    );
    let (blo, bhi) = boxes
        .iter()
        .fold((lo, hi), |(l, h), b| (l.min(b[0]), h.max(b[1])));
    let pad = if error.is_finite() { error } else { 0.0 };
    // One padding for every box, so that each interval's box lies within the clip's.
    let box_pad = Vec3::splat(pad + (bhi - blo).max_element() * 1e-4);
    let pad_box = |[lo, hi]: [Vec3; 2]| [lo - box_pad, hi + box_pad];
    AnimatedBounds {
        sphere: Sphere {
            center,
            radius: radius + pad + radius * 1e-4,
        },
        clip_box: pad_box([blo, bhi]),
        interval_boxes: boxes.into_iter().map(pad_box).collect(),
    }
}

/// Skinning matrices of a bake blended at `time` and applied to one vertex with LBS (for tests).
pub fn baked_lbs_vertex(
    baked: &BakedClip,
    clip: &Clip,
    time: f32,
    joints: [u32; 4],
    weights: [f32; 4],
    p: Vec3,
) -> Vec3 {
    let mut pal = Vec::new();
    baked.palette_at(clip.duration, clip.looping, time, &mut pal);
    blend_matrices(&pal, joints, weights).transform_point3(p)
}
