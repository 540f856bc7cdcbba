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

    /// The largest depth difference allowed at pixel `px` (row-major) whose depths are `da`, `db`
    /// and whose owners are plan slots `slots` (`None`: ground or background on that side).
    pub fn allowed(&self, px: usize, da: f32, db: f32, slots: [Option<u32>; 2]) -> f32 {
        let h = (0..2)
            .filter_map(|s| slots[s].and_then(|slot| self.heights[s].get(slot as usize).copied()))
            .fold(0f32, f32::max) as f64;
        let z = self.view_distance(da.min(db));
        // The pixel centre's ray: r = z * |(x_ndc tan_x, y_ndc tan_y, 1)|.
        let (w, hgt) = (self.size[0] as usize, self.size[1] as f64);
        let nx = ((px % w) as f64 + 0.5) / w as f64 * 2.0 - 1.0;
        let ny = 1.0 - ((px / w) as f64 + 0.5) / hgt * 2.0;
        let r = z * (1.0 + (nx * self.tan[0]).powi(2) + (ny * self.tan[1]).powi(2)).sqrt();
        let moved = self.position * h + self.ulps * r;
        (self.depth + self.slope(z) * moved) as f32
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
        DepthSlack::new(&cam, 1e-5, 1e-5, 0.0, [vec![h], vec![h]])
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
            s.allowed(centre, d, d, [Some(0), None])
        };
        // 20 m: 1e-5 plus 0.05/400 * 1.8e-5, i.e. the flat tolerance within 1%.
        assert!((at(20.0) - 1e-5).abs() < 1e-7, "{}", at(20.0));
        // 0.1 m: 1e-5 + 5 * 1.8e-5 = 1e-4.
        let near = at(0.1);
        assert!((near - 1.0e-4).abs() < 2e-6, "{near}");
        // no owner on either side: the flat tolerance only.
        let d = depth_of(&s, 0.1);
        assert!((s.allowed(centre, d, d, [None, None]) - 1e-5).abs() < 1e-9);
    }
}
