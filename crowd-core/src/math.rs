//! Small geometric types shared by culling, bounds and LOD.

use glam::Vec3;

/// A bounding sphere.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sphere {
    /// Centre.
    pub center: Vec3,
    /// Radius (0 for a point).
    pub radius: f32,
}

impl Sphere {
    /// A sphere around `points`: the centre of their bounds and the largest distance from it
    /// (Ritter-style refinement is not worth it for culling: a few percent of radius).
    pub fn around(points: impl Iterator<Item = Vec3> + Clone) -> Sphere {
        let (lo, hi) = points.clone().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(p), hi.max(p)),
        );
        if lo.x > hi.x {
            return Sphere::default();
        }
        let center = (lo + hi) * 0.5;
        let radius = points.map(|p| p.distance(center)).fold(0.0, f32::max);
        Sphere { center, radius }
    }

    /// Whether `p` lies inside, with a relative slack for rounding.
    pub fn contains(&self, p: Vec3, slack: f32) -> bool {
        p.distance(self.center) <= self.radius * (1.0 + slack) + slack
    }
}
