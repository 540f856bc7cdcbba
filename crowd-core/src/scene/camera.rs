//! The camera of a scene: a pinhole with a vertical field of view, looking from `position` at
//! `target`, Y up, projecting into wgpu's clip space (x, y in [-1, 1], z in [0, 1]).

use glam::{Mat4, Vec3, Vec4};

/// A perspective camera and the image it makes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position, world space.
    pub position: Vec3,
    /// The point looked at.
    pub target: Vec3,
    /// Vertical field of view, radians.
    pub fov_y: f32,
    /// Near plane distance (> 0).
    pub near: f32,
    /// Far plane distance (> near).
    pub far: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            position: Vec3::new(0.0, 1.7, -10.0),
            target: Vec3::new(0.0, 1.0, 0.0),
            fov_y: 60f32.to_radians(),
            near: 0.1,
            far: 1000.0,
            width: 1280,
            height: 720,
        }
    }
}

impl Camera {
    /// Why the camera cannot make an image, or `None` when it can.
    pub fn problem(&self) -> Option<String> {
        let finite = self.position.is_finite()
            && self.target.is_finite()
            && self.fov_y.is_finite()
            && self.near.is_finite()
            && self.far.is_finite();
        if !finite {
            return Some("camera has a non-finite value".into());
        }
        if (self.target - self.position).length_squared() <= f32::MIN_POSITIVE {
            return Some("camera position and target coincide".into());
        }
        if !(self.fov_y > 0.0 && self.fov_y < std::f32::consts::PI) {
            return Some(format!(
                "vertical field of view {} degrees is not in (0, 180)",
                self.fov_y.to_degrees()
            ));
        }
        if !(self.near > 0.0 && self.far > self.near) {
            return Some(format!(
                "near {} and far {} must satisfy 0 < near < far",
                self.near, self.far
            ));
        }
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Some(format!(
                "image size {}x{} is not in 1..=16384",
                self.width, self.height
            ));
        }
        None
    }

    /// Width over height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height.max(1) as f32
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        (self.target - self.position).normalize_or(Vec3::Z)
    }

    /// The up vector used for the view: +Y, or +Z when looking (almost) straight up or down.
    pub fn up(&self) -> Vec3 {
        if self.forward().cross(Vec3::Y).length_squared() < 1e-8 {
            Vec3::Z
        } else {
            Vec3::Y
        }
    }

    /// The view matrix with the camera at the origin: it rotates camera-relative positions (world
    /// minus `position`) into view space. Right-handed, looking down -Z: rows `s`, `u`, `-f` with
    /// `f` = [`Self::forward`], `s = normalize(f x up)`, `u = s x f`.
    pub fn view_relative(&self) -> Mat4 {
        let f = self.forward();
        let s = f.cross(self.up()).normalize();
        let u = s.cross(f);
        Mat4::from_cols(
            Vec4::new(s.x, u.x, -f.x, 0.0),
            Vec4::new(s.y, u.y, -f.y, 0.0),
            Vec4::new(s.z, u.z, -f.z, 0.0),
            Vec4::W,
        )
    }

    /// The right-handed perspective projection with wgpu depth (view z = -near maps to 0, -far to 1):
    /// `f = 1 / tan(fov_y / 2)`, columns `(f / aspect, 0, 0, 0)`, `(0, f, 0, 0)`,
    /// `(0, 0, far / (near - far), -1)`, `(0, 0, near * far / (near - far), 0)`.
    pub fn projection(&self) -> Mat4 {
        let f = 1.0 / (self.fov_y * 0.5).tan();
        let (n, z) = (self.near, self.far);
        let r = 1.0 / (n - z);
        Mat4::from_cols(
            Vec4::new(f / self.aspect(), 0.0, 0.0, 0.0),
            Vec4::new(0.0, f, 0.0, 0.0),
            Vec4::new(0.0, 0.0, z * r, -1.0),
            Vec4::new(0.0, 0.0, n * z * r, 0.0),
        )
    }

    /// `projection * view` with the camera at the origin: it takes camera-relative positions (world
    /// minus `position`) to clip space. Every stage works camera-relative, so that crowds far from the
    /// world origin keep their precision.
    pub fn view_proj_relative(&self) -> Mat4 {
        self.projection() * self.view_relative()
    }

    /// Pixels covered by one unit at distance one along the view axis: `height / (2 tan(fov_y / 2))`.
    /// An object-space length `e` at distance `d` projects to about `e * projection_scale() / d`.
    pub fn projection_scale(&self) -> f32 {
        self.height as f32 / (2.0 * (self.fov_y * 0.5).tan())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_projects_to_the_centre_and_depth_is_zero_to_one() {
        let c = Camera::default();
        let m = c.view_proj_relative();
        let t = m.project_point3(c.target - c.position);
        assert!(t.x.abs() < 1e-5 && t.y.abs() < 1e-5, "{t}");
        assert!(t.z > 0.0 && t.z < 1.0);
        let near = m.project_point3(c.forward() * c.near);
        let far = m.project_point3(c.forward() * c.far);
        assert!(near.z.abs() < 1e-5, "{near}");
        assert!((far.z - 1.0).abs() < 1e-5, "{far}");
    }

    #[test]
    fn looking_straight_down_is_fine() {
        let c = Camera {
            target: Vec3::new(0.0, 0.0, -10.0),
            position: Vec3::new(0.0, 50.0, -10.0),
            ..Camera::default()
        };
        assert!(c.problem().is_none());
        assert!(c.view_proj_relative().is_finite());
    }
}
