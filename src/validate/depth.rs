//! The depth tolerance of one image pixel: DESIGN.md's 1e-5 plus the position tolerance carried
//! through the projection.
//!
//! Why: the depth buffer holds `d(z) = f / (f - n) * (1 - n / z)` (view distance `z`, near `n`,
//! far `f`), whose slope `d'(z) = f n / ((f - n) z^2)` grows as `1 / z^2` next to the near plane:
//! at `z = 0.1` m with `n = 0.05` it is 5 per metre, so two backends whose vertices agree within the
//! position tolerance (`1e-5` of a 1.8 m character: 18 um) may differ by 9e-5 in depth there. A
//! flat 1e-5 then raises false alarms on exactly the pixels nearest the camera, while it is loose
//! far away. So a pixel's depth passes when
//!
//! `|d_a - d_b| <= depth + d'(z) * (position * h + ulps * eps * r)`
//!
//! with `z` the nearer of the two view distances (where the slope is largest), `h` the height of
//! the instance owning the pixel (the larger of the two sides' owners), `r` the distance from the
//! eye of the pixel's surface point (the size of the coordinates, for the `ulps` roundings that the
//! position tolerance also allows) and `depth`, `position`, `ulps` the [`super::Tolerances`].
//!
//! This is the first-order bound for a surface facing the camera: a surface seen at a grazing
//! angle `theta` moves along the ray by up to `1 / cos(theta)` times its vertices' displacement.
//! Those pixels (silhouettes, surfaces edge-on) are what the image's pixel allowance
//! (`pixel_fraction`) is for; the bound is not widened for them, so a wrong depth on a surface
//! facing the camera is still caught (tests/agreement.rs plants one).

use crowd_core::scene::Camera;

/// Per-pixel depth tolerance of one comparison.
#[derive(Clone, Debug)]
pub struct DepthSlack {
    near: f64,
    far: f64,
    /// `tan(fov_x / 2)` and `tan(fov_y / 2)`.
    tan: [f64; 2],
    size: [u32; 2],
    /// Absolute depth tolerance.
    depth: f64,
    /// Position tolerance, fraction of the instance height.
    position: f64,
    /// Position tolerance, `f32` roundings of the coordinates' size.
    ulps: f64,
    /// Instance height (character height times |scale|) of each plan slot, sides a and b.
    heights: [Vec<f32>; 2],
    /// Largest screen motion (pixels) the position tolerance allows any vertex of each plan slot
    /// ([`vertex_reach`]), sides a and b; empty: none known.
    reach: [Vec<f32>; 2],
}

/// One rounding of a snapped screen coordinate: both rasterizers snap vertices to 1/256 pixel, so
/// two positions however close may land one step apart.
pub const SNAP_PX: f64 = 1.0 / 256.0;

/// The largest screen motion, in pixels, that the position tolerance allows any of `vertices`
/// (camera-relative positions of one instance of height `height`): `moved * P * |p| / z^2` per
/// vertex (`P = height_px / (2 tan(fov_y / 2))`, `z` its view distance, at least the near plane's:
/// a vertex behind it is clipped onto it, its obliquity capped at the image corner's).
pub fn vertex_reach(
    camera: &Camera,
    position: f32,
    ulps: f32,
    height: f32,
    vertices: &[crowd_core::frame::FrameVertex],
) -> f32 {
    let fwd = camera.forward().as_dvec3();
    let ty = (camera.fov_y as f64 * 0.5).tan();
    let tx = ty * camera.aspect() as f64;
    let corner = (1.0 + tx * tx + ty * ty).sqrt();
    let scale = camera.height.max(1) as f64 / (2.0 * ty);
    let near = camera.near as f64;
    let mut reach = 0f64;
    for v in vertices {
        let p = glam::Vec3::from(v.position);
        let size = p.abs().max_element() as f64;
        let moved = position as f64 * height as f64 + ulps as f64 * f32::EPSILON as f64 * size;
        let p = p.as_dvec3();
        let z = p.dot(fwd).max(near);
        let oblique = (p.length() / z).min(corner);
        let r = moved * scale * oblique / z;
        if r.is_finite() {
            reach = reach.max(r);
        }
    }
    reach as f32
}

impl DepthSlack {
    /// The slack for images of `camera`, with the given tolerances and the heights of each side's
    /// plan slots (`heights[0]` for side a, `heights[1]` for side b).
    pub fn new(
        camera: &Camera,
        depth: f32,
        position: f32,
        ulps: f32,
        heights: [Vec<f32>; 2],
        reach: [Vec<f32>; 2],
    ) -> Self {
        let ty = (camera.fov_y as f64 * 0.5).tan();
        DepthSlack {
            near: camera.near as f64,
            far: camera.far as f64,
            tan: [ty * camera.aspect() as f64, ty],
            size: [camera.width.max(1), camera.height.max(1)],
            depth: depth as f64,
            position: position as f64,
            ulps: ulps as f64 * f32::EPSILON as f64,
            heights,
            reach,
        }
    }

    /// The view distance (along the axis) of depth-buffer value `d`: the inverse of `d(z)`.
    pub fn view_distance(&self, d: f32) -> f64 {
        let (n, f) = (self.near, self.far);
        let d = (d as f64).clamp(0.0, 1.0);
        n / (1.0 - d * (f - n) / f)
    }

    /// The slope `d'(z)` of the depth buffer at view distance `z`.
    pub fn slope(&self, z: f64) -> f64 {
        let (n, f) = (self.near, self.far);
        f * n / ((f - n) * z * z)
    }

    /// The view distance `z` of the nearer of the two depths at pixel `px`, and how far (metres)
    /// the position tolerance lets a surface point there move: `position * h + ulps * eps * r`.
    fn motion(&self, px: usize, da: f32, db: f32, slots: [Option<u32>; 2]) -> (f64, f64) {
        let h = (0..2)
            .filter_map(|s| slots[s].and_then(|slot| self.heights[s].get(slot as usize).copied()))
            .fold(0f32, f32::max) as f64;
        let z = self.view_distance(da.min(db));
        let r = z * self.ray_length(px);
        (z, self.position * h + self.ulps * r)
    }

    /// `|(x_ndc tan_x, y_ndc tan_y, 1)|` at the centre of pixel `px`: the eye distance of a point
    /// on its ray over its view distance.
    fn ray_length(&self, px: usize) -> f64 {
        let (w, hgt) = (self.size[0] as usize, self.size[1] as f64);
        let nx = ((px % w) as f64 + 0.5) / w as f64 * 2.0 - 1.0;
        let ny = 1.0 - ((px / w) as f64 + 0.5) / hgt * 2.0;
        (1.0 + (nx * self.tan[0]).powi(2) + (ny * self.tan[1]).powi(2)).sqrt()
    }

    /// The largest depth difference allowed at pixel `px` (row-major) whose depths are `da`, `db`,
    /// whose owners are plan slots `slots` (`None`: ground or background on that side) and where
    /// the depth changes by up to `gradient` from one pixel to the next on the same surface: the
    /// flat tolerance, the motion along the view axis through the slope `d'(z)`, and the gradient
    /// times the owners' vertices' screen motion plus one snapping step ([`SNAP_PX`]): a vertex
    /// moved by `e` pixels changes the depth inside its triangles by up to `gradient * e`.
    pub fn allowed(
        &self,
        px: usize,
        da: f32,
        db: f32,
        slots: [Option<u32>; 2],
        gradient: f32,
    ) -> f32 {
        let (z, moved) = self.motion(px, da, db, slots);
        let reach = self.slot_reach(slots) as f64;
        (self.depth + self.slope(z) * moved + gradient as f64 * (SNAP_PX + reach)) as f32
    }

    /// The larger of the owners' vertex reach (pixels), 0 where none is known.
    pub fn slot_reach(&self, slots: [Option<u32>; 2]) -> f32 {
        (0..2)
            .filter_map(|s| slots[s].and_then(|slot| self.reach[s].get(slot as usize).copied()))
            .fold(0f32, f32::max)
    }

    /// The depth buffer's resolution at pixel `px`, in metres along the view axis: one `f32`
    /// rounding of the depth there over the slope `d'(z)`, as a fraction of the owners' height.
    /// Far from the camera (hundreds of metres with a near plane of centimetres) it reaches the
    /// distances between the parts of a character, or between its feet and the ground: which of two
    /// such surfaces wins the depth test is decided by rounding (z-fighting), not by the positions.
    pub fn resolution(&self, da: f32, db: f32, slots: [Option<u32>; 2]) -> f32 {
        let h = (0..2)
            .filter_map(|s| slots[s].and_then(|slot| self.heights[s].get(slot as usize).copied()))
            .fold(0f32, f32::max) as f64;
        let d = da.min(db);
        let ulp = (f32::from_bits(d.to_bits() + 1) - d) as f64;
        let z = self.view_distance(d);
        if h > 0.0 {
            (ulp / self.slope(z) / h) as f32
        } else {
            0.0
        }
    }

    /// How far, in pixels, the position tolerance lets the surface at pixel `px` move on screen:
    /// the motion over the view distance, times the pixels per unit at distance one
    /// (`height / (2 tan(fov_y / 2))`) and the ray's obliquity. Where it reaches half a pixel, which
    /// surface covers the pixel centre is not decided by positions within the tolerance.
    pub fn reach_px(&self, px: usize, da: f32, db: f32, slots: [Option<u32>; 2]) -> f32 {
        let (z, moved) = self.motion(px, da, db, slots);
        let scale = self.size[1] as f64 / (2.0 * self.tan[1]);
        (moved * scale / z * self.ray_length(px)) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slack(h: f32) -> DepthSlack {
        let cam = Camera {
            near: 0.05,
            far: 500.0,
            width: 64,
            height: 64,
            ..Camera::default()
        };
        DepthSlack::new(
            &cam,
            1e-5,
            1e-5,
            0.0,
            [vec![h], vec![h]],
            [vec![0.01], vec![0.01]],
        )
    }

    fn depth_of(s: &DepthSlack, z: f64) -> f32 {
        (s.far / (s.far - s.near) * (1.0 - s.near / z)) as f32
    }

    #[test]
    fn view_distance_inverts_the_projection() {
        let s = slack(1.8);
        for z in [0.06, 0.3, 2.0, 40.0, 400.0] {
            let back = s.view_distance(depth_of(&s, z));
            // the f32 depth's own rounding, carried back through the slope
            let rounding = f32::EPSILON as f64 / s.slope(z);
            assert!((back - z).abs() <= 1e-6 * z + rounding, "{z} -> {back}");
        }
    }

    #[test]
    fn far_pixels_keep_the_flat_tolerance_and_near_ones_widen_as_one_over_z_squared() {
        let s = slack(1.8);
        let centre = 32 * 64 + 32;
        let at = |z: f64| {
            let d = depth_of(&s, z);
            s.allowed(centre, d, d, [Some(0), None], 0.0)
        };
        // 20 m: 1e-5 plus 0.05/400 * 1.8e-5, i.e. the flat tolerance within 1%.
        assert!((at(20.0) - 1e-5).abs() < 1e-7, "{}", at(20.0));
        // 0.1 m: 1e-5 + 5 * 1.8e-5 = 1e-4.
        let near = at(0.1);
        assert!((near - 1.0e-4).abs() < 2e-6, "{near}");
        // no owner on either side: the flat tolerance only.
        let d = depth_of(&s, 0.1);
        assert!((s.allowed(centre, d, d, [None, None], 0.0) - 1e-5).abs() < 1e-9);
        // a surface whose depth changes by 0.01 a pixel: the owners' reach (0.01 px) plus one
        // snapping step (1/256 px) of it on top
        let g = s.allowed(centre, d, d, [Some(0), None], 0.01) - near;
        assert!((g - 0.01 * (0.01 + 1.0 / 256.0)).abs() < 1e-7, "{g}");
    }
}
