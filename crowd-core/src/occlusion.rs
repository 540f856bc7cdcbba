//! Occlusion culling of whole instances against a depth pyramid (hierarchical Z), the maths both
//! backends share.
//!
//! In a crowd seen from eye height most instances in the frustum are hidden behind the nearest few
//! rows (in the default scene, 14,800 of 15,400 have no visible pixel). A frame therefore draws a
//! first set of instances (crowd-cpu: those the last frame saw; on a first frame those whose
//! bounding sphere projects to at least [`OcclusionSettings::occluder_min_radius_px`] pixels), at
//! the levels the policy chose for them, reduces that depth into a max pyramid ([`DepthPyramid`])
//! and drops every other instance whose bounding sphere lies behind the pyramid over the sphere's
//! whole screen footprint ([`sphere_footprint`], [`occlusion_margin`]).
//!
//! The test is exact for the image, not a heuristic: the sphere holds the skinned mesh in every
//! baked frame (`anim::bake`'s animated bounds, padded by the bake error), the footprint holds every
//! pixel whose centre the sphere's projection can cover (its exact tangent-line bounds, widened by
//! a sixteenth of a pixel), and its depth is that of the sphere's nearest point, pulled slightly
//! nearer. An instance dropped here would have failed the `Less` depth test at every pixel it
//! covers against the first set alone, which the frame draws anyway, so the image, the depth and
//! the covered pixels are the same with and without occlusion culling (crowd-cpu's tests check
//! exactly that).
//!
//! Levels are chosen before occlusion, over every instance in the frustum, so that a budgeted
//! policy's levels do not depend on the occluders; occlusion only removes instances.

use glam::{Mat4, Vec3};

/// [`OcclusionSettings::test_span`] by default: no limit, so a test refines down to the pixels
/// where it has to ([`DepthPyramid::occlusion_max`]). On the default frame (1280x720, 14,813
/// instances tested, `crowd render --json --occlusion-span S`, session 6) spans of 2, 8, 16, 32
/// and no limit find 6,389, 11,688, 12,644, 12,873 and 12,899 of them hidden, leaving 1,223,216,
/// 689,477, 585,389, 552,378 and 545,871 vertices to skin. A flat read of every texel
/// ([`DepthPyramid::max_over_span`]) costs more the wider the span (at 32, 3.2 times the
/// refinement's time); the refinement costs about the same at any span (1.2 times the flat read
/// at 8, six alternating runs each under load 3).
pub const DEFAULT_TEST_SPAN: u32 = u32::MAX;

/// How occlusion culling chooses its occluders and tests the others.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcclusionSettings {
    /// On a frame with no last frame to go by (the first, or a new crowd), instances whose bounding
    /// sphere's projected radius is at least this many pixels are drawn first and occlude the
    /// others (which are tested). Smaller: more drawn first, more of the rest removed.
    pub occluder_min_radius_px: f32,
    /// The most pyramid texels a tested instance's footprint may span each way at the finest
    /// level its test reaches ([`DepthPyramid::occlusion_max`]): larger finds more instances
    /// hidden (a coarse texel holds the farthest depth of a wider square, gaps between occluders
    /// included); `u32::MAX` (the default) refines to the pixels. At least 2.
    pub test_span: u32,
    /// Which animated box an instance's second test uses, after its clip's sphere.
    pub boxes: OcclusionBoxes,
}

/// The animated box an occlusion test reads (both hold every pose the instance can show at that
/// moment, so the image is the same with either).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OcclusionBoxes {
    /// The box of the interval between the two baked frames the instance's pose blends
    /// (`BakedClip::interval_boxes`): a walker's limbs at this moment, not swept over a stride.
    #[default]
    Interval,
    /// The box of the whole clip (`BakedClip::bounds_box`), as before session 7: kept to compare.
    Clip,
}

impl Default for OcclusionSettings {
    fn default() -> Self {
        OcclusionSettings {
            occluder_min_radius_px: 24.0,
            test_span: DEFAULT_TEST_SPAN,
            boxes: OcclusionBoxes::default(),
        }
    }
}

impl OcclusionSettings {
    /// Whether an instance whose sphere of `radius` has its centre `distance` from the eye is an
    /// occluder; `projection_scale` is `Camera::projection_scale`, `near` the near plane.
    #[inline]
    pub fn is_occluder(
        &self,
        radius: f32,
        distance: f32,
        projection_scale: f32,
        near: f32,
    ) -> bool {
        radius * projection_scale >= self.occluder_min_radius_px * distance.max(near)
    }
}

/// Levels above the finest that [`DepthPyramid::occlusion_max`] scans flat instead of opening.
const FLAT_LEVELS: u32 = 2;

/// A texel of a [`DepthPyramid`]: level `k`, column `tx`, row `ty`.
#[derive(Clone, Copy, Debug, Default)]
struct Texel {
    k: u32,
    tx: u32,
    ty: u32,
}

/// An inclusive rectangle of pixels, `x0 <= x1`, `y0 <= y1`, rows counted from the top.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// Last column.
    pub x1: u32,
    /// Last row.
    pub y1: u32,
}

/// Where a bounding sphere can appear on screen and how near it can come.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereFootprint {
    /// Every pixel whose centre the sphere's projection may cover (clamped to the image).
    pub rect: PixelRect,
    /// Depth-buffer value (wgpu's 0 at near to 1 at far) of the sphere's nearest point, made
    /// slightly nearer so that no rasterized fragment of what it holds is nearer.
    pub depth: f32,
}

impl SphereFootprint {
    /// The footprint of a sphere whose projection holds no pixel centre of the image: anything
    /// hides it (its depth is infinite), so it is dropped even without occluders.
    pub const EMPTY: SphereFootprint = SphereFootprint {
        rect: PixelRect {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
        },
        depth: f32::INFINITY,
    };
}

/// The camera's quantities that a footprint needs, computed once per frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootprintView {
    /// Camera-relative position to view space (rotation only): `Camera::view_relative`.
    pub view: Mat4,
    /// `1 / tan(fov_y / 2) / aspect`: view-space `x / depth` to NDC x.
    pub x_scale: f32,
    /// `1 / tan(fov_y / 2)`: view-space `y / depth` to NDC y.
    pub y_scale: f32,
    /// Near plane distance.
    pub near: f32,
    /// Far plane distance.
    pub far: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl FootprintView {
    /// The view of `camera`.
    pub fn new(camera: &crate::scene::Camera) -> Self {
        let f = 1.0 / (camera.fov_y * 0.5).tan();
        FootprintView {
            view: camera.view_relative(),
            x_scale: f / camera.aspect(),
            y_scale: f,
            near: camera.near,
            far: camera.far,
            width: camera.width,
            height: camera.height,
        }
    }
}

/// Relative growth of the sphere before projecting it: covers f32 rounding of the centre's
/// transform and of the tangent formula (the placement itself is exact to ~1e-7 relative).
const RADIUS_PAD_REL: f32 = 1e-4;
/// Absolute growth of the sphere, metres: the same for spheres near the eye.
const RADIUS_PAD_ABS: f32 = 1e-4;
/// Pixels the tangent bounds are widened by before finding the pixel centres inside them: far more
/// than sub-pixel vertex snapping (1/256 pixel) and the rounding of the bounds (~1e-3 pixel), and a
/// sixteenth of a pixel, so that tiny distant instances between pixel centres cover none.
const CENTRE_PAD_PX: f32 = 1.0 / 16.0;
/// Depth-buffer units the footprint's depth is pulled nearer: 16 f32 steps at 1.0, more than the
/// rounding of a rasterized fragment's depth or of this formula.
const DEPTH_PAD: f32 = 1e-6;

/// The footprint of the camera-relative sphere (`center`, `radius`), or `None` when it cannot be
/// tested: it reaches the near plane (or behind the eye) or is not finite. Such an instance is
/// kept. A sphere whose projection holds no pixel centre of the image (between two centres, or off
/// the image) gets [`SphereFootprint::EMPTY`].
///
/// Bounds: in view space (depth `z` along the view axis, `c` the centre's x or y), the two tangent
/// lines from the eye touch the sphere at slopes `(c z -+ r sqrt(c^2 + z^2 - r^2)) / (z^2 - r^2)`,
/// valid because `z - r > near > 0`.
#[inline]
pub fn sphere_footprint(v: &FootprintView, center: Vec3, radius: f32) -> Option<SphereFootprint> {
    let mut out = [None];
    sphere_footprints(
        v,
        [&[center.x], &[center.y], &[center.z]],
        &[radius],
        &mut out,
    );
    out[0]
}

/// [`sphere_footprint`] of `N` spheres at once (camera-relative centres `cx`, `cy`, `cz`, radii
/// `radius`), into `out`: each step a plain loop over the lanes that the compiler vectorizes, the
/// same operations in the same order as one sphere at a time, so the same answers bit for bit
/// (tested), for a fraction of the instructions (the occlusion stage runs this for every tested
/// instance).
pub fn sphere_footprints<const N: usize>(
    v: &FootprintView,
    [cx, cy, cz]: [&[f32; N]; 3],
    radius: &[f32; N],
    out: &mut [Option<SphereFootprint>; N],
) {
    // `Mat4::transform_vector3`: x_axis * x, then y_axis * y added to it, then z_axis * z.
    let (xa, ya, za) = (v.view.x_axis, v.view.y_axis, v.view.z_axis);
    let (mut x, mut y, mut z, mut r) = ([0.0f32; N], [0.0f32; N], [0.0f32; N], [0.0f32; N]);
    for k in 0..N {
        x[k] = za.x * cz[k] + (ya.x * cy[k] + xa.x * cx[k]);
        y[k] = za.y * cz[k] + (ya.y * cy[k] + xa.y * cx[k]);
        z[k] = -(za.z * cz[k] + (ya.z * cy[k] + xa.z * cx[k]));
        r[k] = radius[k] * (1.0 + RADIUS_PAD_REL) + RADIUS_PAD_ABS;
    }
    let (w, h) = (v.width as f32, v.height as f32);
    let (xs, ys) = (0.5 * v.x_scale, 0.5 * v.y_scale);
    let (mut b, mut nearest) = ([[0.0f32; 4]; N], [0.0f32; N]);
    for k in 0..N {
        nearest[k] = z[k] - r[k];
        let denom = z[k] * z[k] - r[k] * r[k];
        let tx = (x[k] * x[k] + denom).max(0.0).sqrt();
        let ty = (y[k] * y[k] + denom).max(0.0).sqrt();
        let (u0, u1) = (
            (x[k] * z[k] - r[k] * tx) / denom,
            (x[k] * z[k] + r[k] * tx) / denom,
        );
        let (s0, s1) = (
            (y[k] * z[k] - r[k] * ty) / denom,
            (y[k] * z[k] + r[k] * ty) / denom,
        );
        b[k] = [
            (0.5 + xs * u0) * w,
            (0.5 + xs * u1) * w,
            (0.5 - ys * s1) * h,
            (0.5 - ys * s0) * h,
        ];
    }
    let mut edges = [[0.0f32; 4]; N];
    let mut depth = [0.0f32; N];
    for k in 0..N {
        edges[k] = centre_edges(v, b[k]);
        depth[k] = footprint_depth(v, nearest[k]);
    }
    for k in 0..N {
        // NaN fails every comparison: `is_finite` first, then the near plane.
        let testable = x[k].is_finite()
            && y[k].is_finite()
            && z[k].is_finite()
            && r[k].is_finite()
            && nearest[k] > v.near
            && !b[k].iter().any(|e| e.is_nan());
        out[k] = testable.then(|| footprint_of_edges(edges[k], depth[k]));
    }
}

/// The model-space box `lo..hi` grown by the sphere's paddings, in model units (`scale` turns
/// them from world units): rounding of the placement and the projection.
#[inline]
fn padded_box(lo: Vec3, hi: Vec3, scale: f32) -> (Vec3, Vec3) {
    let pad = Vec3::splat((hi - lo).max_element() * RADIUS_PAD_REL + RADIUS_PAD_ABS / scale);
    (lo - pad, hi + pad)
}

/// The footprint of projected bounds `(x_lo, x_hi, y_lo, y_hi)` (pixels, rows down) whose nearest
/// point is `nearest` from the eye: [`SphereFootprint::EMPTY`] when they hold no pixel centre.
#[inline]
fn bounds_footprint(
    v: &FootprintView,
    (x_lo, x_hi, y_lo, y_hi): (f32, f32, f32, f32),
    nearest: f32,
) -> SphereFootprint {
    footprint_of_edges(
        centre_edges(v, [x_lo, x_hi, y_lo, y_hi]),
        footprint_depth(v, nearest),
    )
}

/// The first and last pixel columns and rows `[x0, x1, y0, y1]` whose centre `i + 0.5` lies
/// within the bounds `[x_lo, x_hi, y_lo, y_hi]` (pixels, rows down) widened by
/// [`CENTRE_PAD_PX`], clamped to the image (`x0 > x1` or `y0 > y1`: none).
#[inline]
fn centre_edges(v: &FootprintView, [x_lo, x_hi, y_lo, y_hi]: [f32; 4]) -> [f32; 4] {
    let (w, h) = (v.width as f32, v.height as f32);
    [
        ceil(x_lo - 0.5 - CENTRE_PAD_PX).max(0.0),
        floor(x_hi - 0.5 + CENTRE_PAD_PX).min(w - 1.0),
        ceil(y_lo - 0.5 - CENTRE_PAD_PX).max(0.0),
        floor(y_hi - 0.5 + CENTRE_PAD_PX).min(h - 1.0),
    ]
}

/// The footprint of [`centre_edges`]' pixels at `depth`, [`SphereFootprint::EMPTY`] when there
/// are none.
#[inline]
fn footprint_of_edges([x0, x1, y0, y1]: [f32; 4], depth: f32) -> SphereFootprint {
    if x0 <= x1 && y0 <= y1 {
        SphereFootprint {
            rect: PixelRect {
                x0: x0 as u32,
                y0: y0 as u32,
                x1: x1 as u32,
                y1: y1 as u32,
            },
            depth,
        }
    } else {
        SphereFootprint::EMPTY
    }
}

/// `x.floor()` without the libm call it is on the x86-64 baseline (SSE2 has no rounding
/// instruction; four of these per footprint were 2% of a million-instance frame's samples) and
/// without a branch (it runs in the footprints' lanes): the same value for every `x` (a zero's
/// sign aside), by truncation where `x` has a fraction.
#[inline]
fn floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    let f = if t > x { t - 1.0 } else { t };
    // From 2^23 on (and for infinities and NaN) every f32 is its own floor.
    if x.is_nan() || x.abs() >= 8_388_608.0 {
        x
    } else {
        f
    }
}

/// `x.ceil()` as [`floor`] does it.
#[inline]
fn ceil(x: f32) -> f32 {
    let t = x as i32 as f32;
    let c = if t < x { t + 1.0 } else { t };
    if x.is_nan() || x.abs() >= 8_388_608.0 {
        x
    } else {
        c
    }
}

/// The depth-buffer value of view distance `d` (wgpu's `far (d - near) / ((far - near) d)`,
/// increasing in d), pulled nearer by [`DEPTH_PAD`].
#[inline]
fn footprint_depth(v: &FootprintView, d: f32) -> f32 {
    let depth = v.far * (d - v.near) / ((v.far - v.near) * d);
    (depth - DEPTH_PAD).max(0.0)
}

/// The footprint of an instance's animated box (`crowd_core::anim::BakedClip::bounds_box`): the
/// model-space box `lo..hi` scaled by `scale`, turned about +Y by `(sin, cos)` of its heading and
/// moved to the camera-relative `origin`, as the instance's placement does; `None` when a corner
/// reaches the near plane or is not finite (the instance is kept). The box is convex, so its
/// projection lies within its corners' projections, and view depth, linear over it, is least at
/// a corner. Narrower than the sphere for a standing character (a person's arms and legs swing
/// over far less than the sphere's diameter), so more of it hides behind the people in front.
#[inline]
pub fn box_footprint(
    v: &FootprintView,
    origin: Vec3,
    (sin, cos): (f32, f32),
    scale: f32,
    lo: Vec3,
    hi: Vec3,
) -> Option<SphereFootprint> {
    let (lo, hi) = padded_box(lo, hi, scale);
    // The eight corners as lanes (x from bit 0 of the corner's number, y bit 1, z bit 2), each
    // step a plain loop over them that the compiler vectorizes: the same products and sums, in
    // the same order, as placing and projecting one corner at a time
    // ([`box_footprint_by_corner`], the tests' peer), so the same bits, at a quarter of the
    // instructions (this runs for most instances the occlusion stage tests).
    let pick = |k: usize, bit: usize, a: f32, b: f32| if k & bit == 0 { a } else { b };
    let mut px = [0.0f32; 8];
    let mut py = [0.0f32; 8];
    let mut pz = [0.0f32; 8];
    for k in 0..8 {
        let (mx, my, mz) = (
            pick(k, 1, lo.x, hi.x) * scale,
            pick(k, 2, lo.y, hi.y) * scale,
            pick(k, 4, lo.z, hi.z) * scale,
        );
        px[k] = origin.x + (cos * mx + sin * mz);
        py[k] = origin.y + my;
        pz[k] = origin.z + (-sin * mx + cos * mz);
    }
    // `Mat4::transform_vector3`: x_axis * x, then y_axis * y added to it, then z_axis * z.
    let (xa, ya, za) = (v.view.x_axis, v.view.y_axis, v.view.z_axis);
    let mut cx = [0.0f32; 8];
    let mut cy = [0.0f32; 8];
    let mut z = [0.0f32; 8];
    for k in 0..8 {
        cx[k] = za.x * pz[k] + (ya.x * py[k] + xa.x * px[k]);
        cy[k] = za.y * pz[k] + (ya.y * py[k] + xa.y * px[k]);
        z[k] = -(za.z * pz[k] + (ya.z * py[k] + xa.z * px[k]));
    }
    // NaN fails the comparison: not finite means not testable.
    let testable = (0..8).all(|k| {
        !z[k].is_nan()
            && z[k] > v.near
            && cx[k].is_finite()
            && cy[k].is_finite()
            && z[k].is_finite()
    });
    if !testable {
        return None;
    }
    let (w, h) = (v.width as f32, v.height as f32);
    let (xs, ys) = (0.5 * v.x_scale, 0.5 * v.y_scale);
    let mut x = [0.0f32; 8];
    let mut y = [0.0f32; 8];
    for k in 0..8 {
        x[k] = (0.5 + xs * cx[k] / z[k]) * w;
        y[k] = (0.5 - ys * cy[k] / z[k]) * h;
    }
    let (mut x_lo, mut x_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let (mut y_lo, mut y_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let mut nearest = f32::INFINITY;
    for k in 0..8 {
        (x_lo, x_hi) = (x_lo.min(x[k]), x_hi.max(x[k]));
        (y_lo, y_hi) = (y_lo.min(y[k]), y_hi.max(y[k]));
        nearest = nearest.min(z[k]);
    }
    Some(bounds_footprint(v, (x_lo, x_hi, y_lo, y_hi), nearest))
}

/// [`box_footprint`] one corner at a time through glam: the plain form of the same arithmetic,
/// kept as the peer the tests hold the lane-wise one to, bit for bit.
#[cfg(test)]
fn box_footprint_by_corner(
    v: &FootprintView,
    origin: Vec3,
    (sin, cos): (f32, f32),
    scale: f32,
    lo: Vec3,
    hi: Vec3,
) -> Option<SphereFootprint> {
    let (lo, hi) = padded_box(lo, hi, scale);
    let (mut x_lo, mut x_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let (mut y_lo, mut y_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let mut nearest = f32::INFINITY;
    for k in 0..8 {
        let m = Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        ) * scale;
        let p = origin + Vec3::new(cos * m.x + sin * m.z, m.y, -sin * m.x + cos * m.z);
        let c = v.view.transform_vector3(p);
        let z = -c.z;
        // NaN fails the comparison: not finite means not testable.
        if z.is_nan() || z <= v.near || !c.is_finite() {
            return None;
        }
        let x = (0.5 + 0.5 * v.x_scale * c.x / z) * v.width as f32;
        let y = (0.5 - 0.5 * v.y_scale * c.y / z) * v.height as f32;
        (x_lo, x_hi) = (x_lo.min(x), x_hi.max(x));
        (y_lo, y_hi) = (y_lo.min(y), y_hi.max(y));
        nearest = nearest.min(z);
    }
    Some(bounds_footprint(v, (x_lo, x_hi, y_lo, y_hi), nearest))
}

/// [`sphere_footprint`] through glam, one sphere: the plain form of the lanes' arithmetic, kept
/// as the peer the tests hold them to, bit for bit.
#[cfg(test)]
fn sphere_footprint_by_glam(
    v: &FootprintView,
    center: Vec3,
    radius: f32,
) -> Option<SphereFootprint> {
    let c = v.view.transform_vector3(center);
    let z = -c.z;
    let r = radius * (1.0 + RADIUS_PAD_REL) + RADIUS_PAD_ABS;
    let nearest = z - r;
    // NaN fails every comparison: `is_finite` first, then the near plane.
    if !c.is_finite() || !r.is_finite() || nearest <= v.near {
        return None;
    }
    let denom = z * z - r * r;
    let slopes = |c: f32| {
        let t = (c * c + denom).max(0.0).sqrt();
        ((c * z - r * t) / denom, (c * z + r * t) / denom)
    };
    let (w, h) = (v.width as f32, v.height as f32);
    let (u0, u1) = slopes(c.x);
    let (s0, s1) = slopes(c.y);
    // NDC x right, NDC y up; pixel rows grow downwards.
    let x_lo = (0.5 + 0.5 * v.x_scale * u0) * w;
    let x_hi = (0.5 + 0.5 * v.x_scale * u1) * w;
    let y_lo = (0.5 - 0.5 * v.y_scale * s1) * h;
    let y_hi = (0.5 - 0.5 * v.y_scale * s0) * h;
    if [x_lo, x_hi, y_lo, y_hi].iter().any(|b| b.is_nan()) {
        return None;
    }
    Some(bounds_footprint(v, (x_lo, x_hi, y_lo, y_hi), nearest))
}

/// How far behind the occluders a footprint lies: its depth minus the farthest occluder depth over
/// its rectangle at up to `span` x `span` texels, as [`DepthPyramid::occlusion_max`] finds it. The
/// instance is occluded when this is `> 0`, exactly when the flat read of
/// [`DepthPyramid::max_over_span`] says so; a positive margin is at most that read's, a margin
/// `<= 0` says only that the footprint is not hidden (cross-validation uses the margin to find
/// near ties).
#[inline]
pub fn occlusion_margin(pyramid: &DepthPyramid, footprint: &SphereFootprint, span: u32) -> f32 {
    footprint.depth - pyramid.occlusion_max(footprint.rect, footprint.depth, span)
}

/// One level of a [`DepthPyramid`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PyramidLevel {
    /// Texels per row: `ceil(width / 2^level)`.
    pub width: u32,
    /// Rows: `ceil(height / 2^level)`.
    pub height: u32,
    /// Row-major texels; texel `(x, y)` is the largest depth of pixels
    /// `[x 2^level, (x + 1) 2^level) x [y 2^level, (y + 1) 2^level)` of the image.
    pub texels: Vec<f32>,
}

/// A max-depth pyramid over a depth image: level 0 is the image, each next level halves the size
/// (rounding up) and keeps the largest of the up to four texels below.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DepthPyramid {
    /// Level 0 first, down to 1x1.
    pub levels: Vec<PyramidLevel>,
}

impl DepthPyramid {
    /// An empty pyramid (build it with [`Self::rebuild`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// Rebuilds the pyramid over the `width` x `height` depth image `depth` (row-major), reusing
    /// its buffers. Returns `false`, leaving it empty, when the sizes disagree.
    pub fn rebuild(&mut self, width: u32, height: u32, depth: &[f32]) -> bool {
        self.rebuild_with(width, height, depth.len(), |texels| {
            texels.extend_from_slice(depth)
        })
    }

    /// Sizes the levels for a `width` x `height` image, reusing their buffers (the texels hold
    /// stale values: fill level 0, then [`Self::reduce_from`]`(0)`, or fill level 0 and 1 and
    /// reduce from 1, as a caller with threads does). `false`, leaving it empty, for a zero size.
    pub fn resize(&mut self, width: u32, height: u32) -> bool {
        if width == 0 || height == 0 {
            self.levels.clear();
            return false;
        }
        let count = 1 + width.max(height).next_power_of_two().trailing_zeros() as usize;
        self.levels.resize_with(count, PyramidLevel::default);
        let (mut w, mut h) = (width, height);
        for level in &mut self.levels {
            level.width = w;
            level.height = h;
            level.texels.resize(w as usize * h as usize, 1.0);
            (w, h) = (w.div_ceil(2), h.div_ceil(2));
        }
        true
    }

    /// Rebuilds every level after level `k` from the one below it.
    pub fn reduce_from(&mut self, k: usize) {
        for j in k + 1..self.levels.len() {
            let (below, rest) = self.levels.split_at_mut(j);
            let (src, out) = (&below[j - 1], &mut rest[0]);
            for (y, row) in out.texels.chunks_exact_mut(out.width as usize).enumerate() {
                reduce_row(src, y, row);
            }
        }
    }

    /// Sizes the levels for a `width` x `height` image of `len` pixels, lets `fill` push level 0's
    /// texels, and reduces the rest.
    fn rebuild_with(
        &mut self,
        width: u32,
        height: u32,
        len: usize,
        fill: impl FnOnce(&mut Vec<f32>),
    ) -> bool {
        if len != width as usize * height as usize || !self.resize(width, height) {
            self.levels.clear();
            return false;
        }
        let first = &mut self.levels[0];
        first.texels.clear();
        fill(&mut first.texels);
        self.reduce_from(0);
        true
    }

    /// The largest depth of the pixels in `rect` or of their neighbours: the texels of the finest
    /// level at which `rect` spans at most 2 x 2 of them. 1.0 (the far plane) for an empty pyramid.
    /// What the triangle culler asks once per triangle; [`Self::max_over_span`] reads more texels
    /// for a tighter answer.
    pub fn max_over(&self, rect: PixelRect) -> f32 {
        self.max_over_span(rect, 2)
    }

    /// [`Self::max_over`] at the finest level at which `rect` spans at most `span` x `span`
    /// texels (`span` at least 2): never less than the true max of its pixels, and nearer to it
    /// the more texels it may read, since a coarse texel holds the farthest of a wider square.
    pub fn max_over_span(&self, rect: PixelRect, span: u32) -> f32 {
        let Some((k, t)) = self.test_texels(rect, span) else {
            return 1.0;
        };
        let level = &self.levels[k as usize];
        let mut m = 0.0f32;
        for ty in t.y0..=t.y1 {
            let row = &level.texels[(ty * level.width) as usize..][..level.width as usize];
            for &d in &row[t.x0 as usize..=t.x1 as usize] {
                m = m.max(d);
            }
        }
        m
    }

    /// `rect` clamped to level 0, as `(x0, y0, x1, y1)`; `None` for an empty pyramid.
    #[inline]
    fn clamped(&self, rect: PixelRect) -> Option<(u32, u32, u32, u32)> {
        let first = self.levels.first()?;
        let x1 = rect.x1.min(first.width - 1);
        let y1 = rect.y1.min(first.height - 1);
        Some((rect.x0.min(x1), rect.y0.min(y1), x1, y1))
    }

    /// Whether `rect` is hidden behind `depth` at the resolution [`Self::max_over_span`] reads
    /// with `span`, found by refining from the coarse level down (hierarchical Z): a texel nearer
    /// than `depth` settles its whole square, only a texel at or past it is looked at in its four
    /// children, and the first one still at or past `depth` at the finest level ends the search.
    /// Returns `m` with `depth > m` exactly when `depth > self.max_over_span(rect, span)`: when
    /// hidden, the largest texel of the squares that settled it (at least the max that
    /// `max_over_span` reads, so `depth - m` is a lower bound of that margin); when not, the texel
    /// that showed it (at least `depth`). A hidden footprint costs a few coarse reads where the
    /// flat read took `span * span` texels, and a visible one stops at its first far texel.
    pub fn occlusion_max(&self, rect: PixelRect, depth: f32, span: u32) -> f32 {
        let Some((x0, y0, x1, y1)) = self.clamped(rect) else {
            return 1.0;
        };
        let top = self.level_for(x0, y0, x1, y1, 2);
        let finest = self.level_for(x0, y0, x1, y1, span);
        let bounds = (x0, y0, x1, y1);
        let mut settled = 0.0f32;
        // Depth first, on a stack in place of recursion (at most 4 texels at the top and 3
        // siblings waiting per level below it).
        let mut stack = [Texel::default(); 64];
        let mut len = 0;
        for ty in (y0 >> top)..=(y1 >> top) {
            for tx in (x0 >> top)..=(x1 >> top) {
                stack[len] = Texel { k: top, tx, ty };
                len += 1;
            }
        }
        while len > 0 {
            len -= 1;
            let at = stack[len];
            let level = &self.levels[at.k as usize];
            let d = level.texels[(at.ty * level.width + at.tx) as usize];
            if d < depth {
                settled = settled.max(d);
                continue;
            }
            if at.k <= finest {
                return d;
            }
            if at.k <= finest + FLAT_LEVELS {
                if let Some(far) = self.scan_under(at, bounds, depth, finest, &mut settled) {
                    return far;
                }
                continue;
            }
            // The children within the rectangle's texels at the next finer level.
            let k = at.k - 1;
            let (cx0, cx1) = ((2 * at.tx).max(x0 >> k), (2 * at.tx + 1).min(x1 >> k));
            let (cy0, cy1) = ((2 * at.ty).max(y0 >> k), (2 * at.ty + 1).min(y1 >> k));
            for ty in cy0..=cy1 {
                for tx in cx0..=cx1 {
                    stack[len] = Texel { k, tx, ty };
                    len += 1;
                }
            }
        }
        settled
    }

    /// The level [`Self::occlusion_max`] and [`Self::max_over_span`] decide at for `rect` and
    /// `span`, and `rect`'s texels there (`x0..=x1` x `y0..=y1`, within the level): what a flat
    /// read of that level must cover to decide as they do. `None` for an empty pyramid.
    #[inline]
    pub fn test_texels(&self, rect: PixelRect, span: u32) -> Option<(u32, PixelRect)> {
        let (x0, y0, x1, y1) = self.clamped(rect)?;
        let k = self.level_for(x0, y0, x1, y1, span);
        Some((
            k,
            PixelRect {
                x0: x0 >> k,
                y0: y0 >> k,
                x1: x1 >> k,
                y1: y1 >> k,
            },
        ))
    }

    /// The finest level at which `x0..=x1` x `y0..=y1` spans at most `span` texels each way
    /// (`span` at least 2), capped at the coarsest level. Spans only shrink with the level; at
    /// level floor(log2(extent / (span - 1))) they are at most `span` plus one texel wide, so the
    /// answer is that or the next level (computed, not searched: this runs once per tested
    /// triangle).
    #[inline]
    fn level_for(&self, x0: u32, y0: u32, x1: u32, y1: u32, span: u32) -> u32 {
        let span = span.max(2);
        let extent = (x1 - x0).max(y1 - y0);
        let spans = |k: u32| (x1 >> k) - (x0 >> k) >= span || (y1 >> k) - (y0 >> k) >= span;
        let mut k = (extent / (span - 1)).checked_ilog2().unwrap_or(0);
        while spans(k) {
            k += 1;
        }
        k.min(self.levels.len() as u32 - 1)
    }

    /// The texels at level `finest` under `at` (a texel at most [`FLAT_LEVELS`] above it) within
    /// the rectangle, in one scan of their rows: `Some(texel)` for the first at or past `depth`,
    /// else `None` with their max folded into `settled`. Near the finest level this costs less
    /// than opening texels level by level (most opened texels straddle the rectangle's edge, where
    /// every level opens again: 105.1 M against 118.0 M instructions over a bench run).
    fn scan_under(
        &self,
        at: Texel,
        (x0, y0, x1, y1): (u32, u32, u32, u32),
        depth: f32,
        finest: u32,
        settled: &mut f32,
    ) -> Option<f32> {
        let (f, up) = (finest, at.k - finest);
        let (fx0, fx1) = (
            (at.tx << up).max(x0 >> f),
            (((at.tx + 1) << up) - 1).min(x1 >> f),
        );
        let (fy0, fy1) = (
            (at.ty << up).max(y0 >> f),
            (((at.ty + 1) << up) - 1).min(y1 >> f),
        );
        let level = &self.levels[f as usize];
        for ty in fy0..=fy1 {
            let row = &level.texels[(ty * level.width) as usize..][..level.width as usize];
            for &d in &row[fx0 as usize..=fx1 as usize] {
                if d >= depth {
                    return Some(d);
                }
                *settled = settled.max(d);
            }
        }
        None
    }
}

/// Row `y` of the 2 x 2 max reduction of `src` into `out` (`ceil(src.width / 2)` texels): each
/// texel the largest of the up to four below it.
pub fn reduce_row(src: &PyramidLevel, y: usize, out: &mut [f32]) {
    let (sw, sh) = (src.width as usize, src.height as usize);
    let r0 = &src.texels[2 * y * sw..][..sw];
    let r1 = &src.texels[(2 * y + 1).min(sh - 1) * sw..][..sw];
    reduce_rows(r0, r1, out);
}

/// The 2 x 2 max reduction of two rows of equal width (the same row twice for an odd level's
/// last) into `out` (`ceil(width / 2)` texels): each texel the largest of the up to four above
/// it, as `r0[a].max(r0[b]).max(r1[a]).max(r1[b])`. Pairs first, in a loop without index
/// clamps so that it vectorizes; an odd width's last texel on its own.
pub fn reduce_rows(r0: &[f32], r1: &[f32], out: &mut [f32]) {
    let pairs = r0.len() / 2;
    let (body, tail) = out.split_at_mut(pairs.min(out.len()));
    for ((o, a), b) in body
        .iter_mut()
        .zip(r0.chunks_exact(2))
        .zip(r1.chunks_exact(2))
    {
        *o = a[0].max(a[1]).max(b[0]).max(b[1]);
    }
    if let (Some(o), Some(&a), Some(&b)) = (tail.first_mut(), r0.last(), r1.last()) {
        if r0.len() % 2 == 1 {
            *o = a.max(a).max(b).max(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Camera;

    fn camera() -> Camera {
        Camera {
            position: Vec3::new(0.0, 1.7, 0.0),
            target: Vec3::new(0.0, 1.7, -10.0),
            width: 320,
            height: 180,
            ..Camera::default()
        }
    }

    #[test]
    fn pyramid_levels_hold_the_max_of_their_pixels() {
        let (w, h) = (13u32, 7u32);
        let depth: Vec<f32> = (0..w * h)
            .map(|i| ((i * 37) % 101) as f32 / 101.0)
            .collect();
        let mut p = DepthPyramid::new();
        assert!(p.rebuild(w, h, &depth));
        assert_eq!(p.levels.last().unwrap().texels.len(), 1);
        for (k, level) in p.levels.iter().enumerate() {
            for ty in 0..level.height {
                for tx in 0..level.width {
                    let mut m = 0.0f32;
                    for y in (ty << k)..((ty + 1) << k).min(h) {
                        for x in (tx << k)..((tx + 1) << k).min(w) {
                            m = m.max(depth[(y * w + x) as usize]);
                        }
                    }
                    assert_eq!(
                        level.texels[(ty * level.width + tx) as usize],
                        m,
                        "{k} {tx} {ty}"
                    );
                }
            }
        }
        // max_over never reports less than the true max of the rectangle.
        for (x0, y0, x1, y1) in [(0, 0, 12, 6), (3, 2, 5, 2), (7, 1, 12, 5), (4, 4, 4, 4)] {
            let mut m = 0.0f32;
            for y in y0..=y1 {
                for x in x0..=x1 {
                    m = m.max(depth[(y * w + x) as usize]);
                }
            }
            assert!(p.max_over(PixelRect { x0, y0, x1, y1 }) >= m);
        }
        // Every rectangle: max_over reads the finest level at which it spans at most 2 x 2
        // texels (found here by searching up from level 0), and so is at least its true max.
        let mut big = DepthPyramid::new();
        let (bw, bh) = (70u32, 37u32);
        let bdepth: Vec<f32> = (0..bw * bh).map(|i| ((i * 53) % 97) as f32).collect();
        assert!(big.rebuild(bw, bh, &bdepth));
        // And with a wider span, the finest level at which it spans at most that many: never
        // above the narrower span's answer, never below the pixels' own max.
        for (x0, x1) in (0..bw).flat_map(|a| (a..bw).map(move |b| (a, b))) {
            for (y0, y1) in [(0, 0), (3, 4), (5, 9), (0, 36), (17, 33), (30, 36)] {
                let rect = PixelRect { x0, y0, x1, y1 };
                let mut truth = 0.0f32;
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        truth = truth.max(bdepth[(y * bw + x) as usize]);
                    }
                }
                let mut last = f32::INFINITY;
                for span in [2u32, 3, 5, 8, 64] {
                    let mut k = 0;
                    while (x1 >> k) - (x0 >> k) >= span || (y1 >> k) - (y0 >> k) >= span {
                        k += 1;
                    }
                    let level = &big.levels[k];
                    let mut want = 0.0f32;
                    for ty in y0 >> k..=y1 >> k {
                        for tx in x0 >> k..=x1 >> k {
                            want = want.max(level.texels[(ty * level.width + tx) as usize]);
                        }
                    }
                    let got = big.max_over_span(rect, span);
                    assert_eq!(got, want, "{rect:?} span {span} at level {k}");
                    if span == 2 {
                        assert_eq!(big.max_over(rect), want, "{rect:?} at level {k}");
                    }
                    assert!(truth <= got && got <= last, "{rect:?} span {span}");
                    last = got;
                }
            }
        }
        // Sized, level 0 and 1 filled by hand (row by row), reduced from 1: the same pyramid.
        let mut q = DepthPyramid::new();
        assert!(q.resize(w, h));
        q.levels[0].texels.copy_from_slice(&depth);
        let (a, b) = q.levels.split_at_mut(1);
        for (y, row) in b[0]
            .texels
            .chunks_exact_mut(b[0].width as usize)
            .enumerate()
        {
            reduce_row(&a[0], y, row);
        }
        q.reduce_from(1);
        assert_eq!(q, p);
        assert!(!p.rebuild(w, h, &depth[1..]));
        assert_eq!(
            p.max_over(PixelRect {
                x0: 0,
                y0: 0,
                x1: 1,
                y1: 1
            }),
            1.0
        );
    }

    /// Asserts that every pixel whose centre's ray (its camera-relative unit direction) `hits` the
    /// shape lies in `f`'s rectangle; returns how many pixels it hit.
    fn pixels_hit_lie_in(
        cam: &Camera,
        v: &FootprintView,
        f: &SphereFootprint,
        hits: impl Fn(Vec3) -> bool,
    ) -> u32 {
        let inv = v.view.inverse();
        let mut hit = 0;
        for py in 0..cam.height {
            for px in 0..cam.width {
                let x = ((px as f32 + 0.5) / cam.width as f32) * 2.0 - 1.0;
                let y = 1.0 - ((py as f32 + 0.5) / cam.height as f32) * 2.0;
                let dir = inv
                    .transform_vector3(Vec3::new(x / v.x_scale, y / v.y_scale, -1.0))
                    .normalize();
                if !hits(dir) {
                    continue;
                }
                hit += 1;
                assert!(
                    (f.rect.x0..=f.rect.x1).contains(&px) && (f.rect.y0..=f.rect.y1).contains(&py),
                    "{px},{py} outside {:?}",
                    f.rect
                );
            }
        }
        hit
    }

    #[test]
    fn footprint_holds_every_projected_point_of_the_sphere() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        let m = cam.view_proj_relative();
        for (center, r) in [
            (Vec3::new(0.0, 0.0, -10.0), 1.0),
            (Vec3::new(3.0, -1.0, -6.0), 0.8),
            (Vec3::new(-20.0, 4.0, -40.0), 2.0),
            (Vec3::new(0.5, 0.2, -2.5), 1.2),
        ] {
            let f = sphere_footprint(&v, center, r).expect("testable");
            let mut seen = 0;
            for i in 0..2000 {
                // Points on the sphere (a golden-angle spiral).
                let k = i as f32 + 0.5;
                let zc = 1.0 - 2.0 * k / 2000.0;
                let a = k * 2.399_963;
                let s = (1.0 - zc * zc).sqrt();
                let p = center + r * Vec3::new(s * a.cos(), s * a.sin(), zc);
                let c = m * p.extend(1.0);
                let (x, y, d) = (c.x / c.w, c.y / c.w, c.z / c.w);
                let px = (x * 0.5 + 0.5) * cam.width as f32;
                let py = (0.5 - 0.5 * y) * cam.height as f32;
                assert!(d >= f.depth, "depth {d} nearer than {}", f.depth);
                let inside =
                    (0.0..cam.width as f32).contains(&px) && (0.0..cam.height as f32).contains(&py);
                seen += u32::from(inside);
            }
            assert!(seen > 0);
            // Every pixel whose centre's ray meets the sphere is in the rectangle.
            let hits = pixels_hit_lie_in(&cam, &v, &f, |dir| {
                let along = center.dot(dir);
                along > 0.0 && (center - dir * along).length() <= r
            });
            assert!(hits > 0);
        }
    }

    /// The refined test decides as the flat read at the same span, on random pyramids,
    /// rectangles, depths and spans, and its answer is bounded as its doc says.
    #[test]
    fn occlusion_max_decides_as_the_flat_read() {
        let mut rng = crate::scene::rng::SplitMix64::new(21);
        for (w, h) in [(97u32, 61u32), (128, 128), (5, 300), (1, 1)] {
            // Depths in blobs (occluders) over a far background, as a frame has them.
            let depth: Vec<f32> = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f32, (i / w) as f32);
                    let blob = ((x * 0.21).sin() * (y * 0.17).cos() > 0.2) as u32 as f32;
                    1.0 - blob * (0.3 + 0.1 * ((x * 0.05 + y * 0.03).sin()))
                })
                .collect();
            let mut p = DepthPyramid::new();
            assert!(p.rebuild(w, h, &depth));
            let (mut hidden, mut shown) = (0, 0);
            for _ in 0..20_000 {
                let (xa, xb) = (rng.below(w as usize) as u32, rng.below(w as usize) as u32);
                let (ya, yb) = (rng.below(h as usize) as u32, rng.below(h as usize) as u32);
                let rect = PixelRect {
                    x0: xa.min(xb),
                    x1: xa.max(xb),
                    y0: ya.min(yb),
                    y1: ya.max(yb),
                };
                let d = 0.6 + 0.45 * rng.next_f32();
                let span = [2u32, 3, 4, 8, 16, 4096, u32::MAX][rng.below(7)];
                let flat = p.max_over_span(rect, span);
                let m = p.occlusion_max(rect, d, span);
                assert_eq!(d > m, d > flat, "{rect:?} depth {d} span {span}");
                if d > flat {
                    assert!(m >= flat && m <= p.max_over(rect), "{rect:?} {m} {flat}");
                    hidden += 1;
                } else {
                    assert!(m >= d);
                    shown += 1;
                }
            }
            if w > 1 {
                assert!(hidden > 1000 && shown > 1000, "{w}x{h}: {hidden} {shown}");
            }
        }
        assert_eq!(
            DepthPyramid::new().occlusion_max(
                PixelRect {
                    x0: 0,
                    y0: 0,
                    x1: 3,
                    y1: 3
                },
                0.5,
                8
            ),
            1.0
        );
    }

    #[test]
    fn floor_and_ceil_without_libm_give_std_values() {
        let mut rng = crate::scene::rng::SplitMix64::new(3);
        let special = [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1.5,
            -1.5,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            -8_388_608.0,
            1e30,
            -1e30,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-45,
            -1e-45,
            0.999_999_94,
            -0.999_999_94,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        let random = (0..200_000).map(|i| {
            let scale = [1.0f32, 100.0, 1e4, 1e7, 1e9][i % 5];
            (rng.next_f32() - 0.5) * 2.0 * scale
        });
        for x in special.into_iter().chain(random) {
            assert_eq!(floor(x), x.floor(), "floor {x}");
            assert_eq!(ceil(x), x.ceil(), "ceil {x}");
        }
        assert!(floor(f32::NAN).is_nan() && ceil(f32::NAN).is_nan());
    }

    /// Eight spheres at a time give what the glam form gives one at a time, bit for bit: in
    /// front, behind, through the near plane, off the image, between two pixel centres, huge and
    /// not finite.
    #[test]
    fn sphere_footprints_in_lanes_give_the_bits_of_one_at_a_time() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        let mut rng = crate::scene::rng::SplitMix64::new(12);
        let mut r = |a: f32, b: f32| a + (b - a) * rng.next_f32();
        let special = [f32::NAN, f32::INFINITY, -f32::INFINITY, 1e30, -1e30, 0.0];
        let (mut kinds, mut k) = ([0u32; 3], 0usize);
        for _ in 0..5_000 {
            let mut c = [[0.0f32; 8]; 3];
            let mut radius = [0.0f32; 8];
            for lane in 0..8 {
                let far = [1.0f32, 10.0, 1e3, 1e6][k % 4];
                for (axis, c) in c.iter_mut().enumerate() {
                    c[lane] = r(-far, far) + if axis == 2 { r(-far, 0.0) } else { 0.0 };
                }
                radius[lane] = r(0.0, 3.0) * [1.0f32, 0.01, 10.0][k % 3];
                k += 1;
                if k % 97 == 0 {
                    c[k % 3][lane] = special[k % special.len()];
                }
                if k % 89 == 0 {
                    radius[lane] = special[k % special.len()];
                }
            }
            let mut out = [None; 8];
            sphere_footprints(&v, [&c[0], &c[1], &c[2]], &radius, &mut out);
            for lane in 0..8 {
                let centre = Vec3::new(c[0][lane], c[1][lane], c[2][lane]);
                let one = sphere_footprint_by_glam(&v, centre, radius[lane]);
                match (out[lane], one) {
                    (Some(a), Some(b)) => {
                        assert_eq!(a.rect, b.rect, "{centre} {}", radius[lane]);
                        assert_eq!(a.depth.to_bits(), b.depth.to_bits());
                        kinds[usize::from(a == SphereFootprint::EMPTY)] += 1;
                    }
                    (None, None) => kinds[2] += 1,
                    (a, b) => panic!("{a:?} against {b:?} at {centre} {}", radius[lane]),
                }
            }
        }
        // Footprints with pixels, empty ones and untestable spheres were all exercised.
        assert!(kinds.iter().all(|&n| n > 200), "{kinds:?}");
    }

    #[test]
    fn box_footprint_lane_wise_gives_the_bits_of_one_corner_at_a_time() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        let mut rng = crate::scene::rng::SplitMix64::new(11);
        let mut r = |a: f32, b: f32| a + (b - a) * rng.next_f32();
        let (mut some, mut none) = (0, 0);
        for _ in 0..20_000 {
            let origin = Vec3::new(r(-40.0, 40.0), r(-3.0, 1.0), r(-80.0, 2.0));
            let (sin, cos) = r(-7.0, 7.0).sin_cos();
            let scale = r(0.2, 3.0);
            let lo = Vec3::new(r(-1.0, 0.0), r(-0.5, 0.5), r(-1.0, 0.0));
            let hi = lo + Vec3::new(r(0.0, 2.0), r(0.0, 2.5), r(0.0, 2.0));
            let a = box_footprint(&v, origin, (sin, cos), scale, lo, hi);
            let b = box_footprint_by_corner(&v, origin, (sin, cos), scale, lo, hi);
            match (a, b) {
                (Some(a), Some(b)) => {
                    assert_eq!(a.rect, b.rect);
                    assert_eq!(a.depth.to_bits(), b.depth.to_bits());
                    some += 1;
                }
                (None, None) => none += 1,
                (a, b) => panic!("{a:?} against {b:?} at {origin} {scale} {lo} {hi}"),
            }
        }
        // Both kinds of answer were exercised.
        assert!(some > 1000 && none > 100, "{some} {none}");
    }

    #[test]
    fn box_footprint_holds_every_pixel_centre_and_point_of_the_placed_box() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        let m = cam.view_proj_relative();

        let (lo, hi) = (Vec3::new(-0.3, 0.0, -0.2), Vec3::new(0.35, 1.8, 0.25));
        for (origin, heading, scale) in [
            (Vec3::new(0.0, -1.7, -10.0), 0.0f32, 1.0f32),
            (Vec3::new(3.0, -1.7, -6.0), 0.8, 1.2),
            (Vec3::new(-20.0, -1.0, -40.0), 2.5, 0.7),
            (Vec3::new(0.5, -1.5, -2.5), -1.1, 1.0),
        ] {
            let (sin, cos) = heading.sin_cos();
            let f = box_footprint(&v, origin, (sin, cos), scale, lo, hi).expect("testable");
            let place = |p: Vec3| {
                let q = p * scale;
                origin + Vec3::new(cos * q.x + sin * q.z, q.y, -sin * q.x + cos * q.z)
            };
            // Points of the box (a grid through it): none nearer than the footprint's depth.
            for i in 0..=10 {
                for j in 0..=10 {
                    for k in 0..=10 {
                        let t = Vec3::new(i as f32, j as f32, k as f32) / 10.0;
                        let c = m * place(lo + (hi - lo) * t).extend(1.0);
                        assert!(c.z / c.w >= f.depth);
                    }
                }
            }
            // Every pixel whose centre's ray meets the placed box is in the rectangle.
            // Every pixel whose centre's ray meets the placed box (in the box's own frame: the
            // placement undone, then the slab test) is in the rectangle.
            let unplace = |p: Vec3| {
                let q = Vec3::new(cos * p.x - sin * p.z, p.y, sin * p.x + cos * p.z);
                q / scale
            };
            let hits = pixels_hit_lie_in(&cam, &v, &f, |dir| {
                let (o, d) = (unplace(-origin), unplace(dir));
                let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
                for a in 0..3 {
                    let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
                t0 <= t1
            });
            assert!(hits > 0);
            // Narrower than the sphere around the same box.
            let centre = place((lo + hi) * 0.5);
            let s = sphere_footprint(&v, centre, 0.5 * (hi - lo).length() * scale).unwrap();
            assert!(f.rect.x1 - f.rect.x0 <= s.rect.x1 - s.rect.x0);
        }
        // A corner behind the near plane: not testable.
        let near = box_footprint(&v, Vec3::new(0.0, -1.0, -0.2), (0.0, 1.0), 1.0, lo, hi);
        assert!(near.is_none());
    }

    #[test]
    fn a_sphere_between_pixel_centres_or_off_the_image_covers_nothing() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        // Wholly left of the image.
        let f = sphere_footprint(&v, Vec3::new(-50.0, 0.0, -5.0), 1.0);
        assert_eq!(f, Some(SphereFootprint::EMPTY));
        // Far and tiny, centred on a pixel corner: no centre within a quarter pixel of it.
        let k = cam.projection_scale();
        let z = 100.0;
        let f = sphere_footprint(&v, Vec3::new(0.0, 0.0, -z), 0.1 * z / k).unwrap();
        assert_eq!(f, SphereFootprint::EMPTY);
        // The same sphere centred on a pixel centre covers it.
        let half_px = 0.5 * z / k;
        let f = sphere_footprint(&v, Vec3::new(half_px, half_px, -z), 0.1 * z / k).unwrap();
        assert_ne!(f, SphereFootprint::EMPTY);
        assert_eq!(
            (f.rect.x0, f.rect.x1, f.rect.y0, f.rect.y1),
            (160, 160, 89, 89)
        );
        // Hidden by anything, even an empty pyramid.
        assert!(occlusion_margin(&DepthPyramid::new(), &SphereFootprint::EMPTY, 2) > 0.0);
    }

    #[test]
    fn spheres_at_the_near_plane_or_behind_are_not_tested() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        assert!(sphere_footprint(&v, Vec3::new(0.0, 0.0, -0.5), 1.0).is_none());
        assert!(sphere_footprint(&v, Vec3::new(0.0, 0.0, 5.0), 1.0).is_none());
        assert!(sphere_footprint(&v, Vec3::new(f32::NAN, 0.0, -5.0), 1.0).is_none());
    }

    #[test]
    fn occluded_only_behind_the_occluders_everywhere() {
        let cam = camera();
        let v = FootprintView::new(&cam);
        let (w, h) = (cam.width, cam.height);
        // An occluder covering the left half at depth 0.5.
        let depth: Vec<f32> = (0..w * h)
            .map(|i| if i % w < w / 2 { 0.5 } else { 1.0 })
            .collect();
        let mut p = DepthPyramid::new();
        p.rebuild(w, h, &depth);
        let far_left = sphere_footprint(&v, Vec3::new(-30.0, 0.0, -60.0), 1.0).unwrap();
        assert!(far_left.depth > 0.5);
        for span in [2, 4, 8, 16] {
            assert!(occlusion_margin(&p, &far_left, span) > 0.0);
        }
        let far_right = sphere_footprint(&v, Vec3::new(30.0, 0.0, -60.0), 1.0).unwrap();
        for span in [2, 4, 8, 16] {
            assert!(occlusion_margin(&p, &far_right, span) < 0.0);
        }
        let settings = OcclusionSettings::default();
        let k = cam.projection_scale();
        assert!(settings.is_occluder(1.0, 2.0, k, cam.near));
        assert!(!settings.is_occluder(1.0, 200.0, k, cam.near));
    }
}
