//! Frustum culling: spheres just outside each of the six planes are culled, just inside kept; no
//! sphere with a point inside the view volume is ever culled.

use crowd_core::cull::{cull_instance, Frustum, PLANE_NAMES};
use crowd_core::frame::InstanceRecord;
use crowd_core::scene::Camera;
use glam::{Mat4, Vec3, Vec4};
use proptest::prelude::*;

/// A point on each plane, inside the other five: the view axis point at mid depth projected onto
/// the plane (exact to rounding, unlike unprojecting NDC points through an inverse).
fn face_points(cam: &Camera, f: &Frustum) -> [Vec3; 6] {
    let p = cam.forward() * (0.5 * (cam.near + cam.far));
    std::array::from_fn(|k| {
        let n = f.planes[k].truncate();
        p - n * f.distance(k, p)
    })
}

/// An instance whose clip sphere (centre one unit up, radius 0.5, scale 2) lands on `centre`.
fn instance_at(centre_relative: Vec3, eye: Vec3, heading: f32) -> (InstanceRecord, [f32; 4]) {
    let bounds = [0.0, 1.0, 0.0, 0.5];
    let pos = centre_relative + eye - Vec3::new(0.0, 2.0, 0.0);
    (
        InstanceRecord {
            position: pos.to_array(),
            heading,
            scale: 2.0,
            ..Default::default()
        },
        bounds,
    )
}

fn cameras() -> Vec<Camera> {
    vec![
        Camera::default(),
        Camera {
            position: Vec3::new(100.0, 30.0, -250.0),
            target: Vec3::new(90.0, 0.0, -200.0),
            fov_y: 35f32.to_radians(),
            near: 0.5,
            far: 300.0,
            width: 640,
            height: 480,
        },
        Camera {
            position: Vec3::new(0.0, 80.0, 0.0),
            target: Vec3::new(0.0, 0.0, 0.0),
            ..Camera::default()
        },
    ]
}

#[test]
fn just_outside_each_plane_is_culled_and_just_inside_kept() {
    for cam in cameras() {
        let vp = cam.view_proj_relative();
        let f = Frustum::from_view_proj(&vp);
        let eye = cam.position;
        for (k, fc) in face_points(&cam, &f).into_iter().enumerate() {
            let n = f.planes[k].truncate();
            let r = 1.0; // scale 2 * radius 0.5
                         // Rounding in the planes and face centres grows with the distance.
            let eps = 1e-4 * fc.length().max(1.0);
            for heading in [0.0, 1.0, -2.5] {
                let (out, b) = instance_at(fc - n * (r + eps), eye, heading);
                let (_, m_out) = cull_instance(&f, &out, b, eye, 0.0);
                assert!(
                    !Frustum::keeps(m_out),
                    "{}: sphere just outside kept (margin {m_out})",
                    PLANE_NAMES[k]
                );
                assert!(
                    m_out.abs() < 4.0 * eps,
                    "{}: margin {m_out}",
                    PLANE_NAMES[k]
                );
                let (inn, b) = instance_at(fc - n * (r - eps), eye, heading);
                let (_, m_in) = cull_instance(&f, &inn, b, eye, 0.0);
                assert!(
                    Frustum::keeps(m_in),
                    "{}: sphere just inside culled (margin {m_in})",
                    PLANE_NAMES[k]
                );
            }
        }
    }
}

#[test]
fn margin_is_the_distance_past_the_tightest_plane() {
    let cam = Camera::default();
    let f = Frustum::from_view_proj(&cam.view_proj_relative());
    let c = cam.forward() * 20.0;
    let m = f.sphere_margin(c, 0.5);
    let tightest = (0..6)
        .map(|k| f.distance(k, c))
        .fold(f32::INFINITY, f32::min);
    assert!((m - (tightest + 0.5)).abs() < 1e-5);
    assert!(!Frustum::keeps(f32::NAN));
}

fn inside_clip(vp: &Mat4, p: Vec3) -> bool {
    let c: Vec4 = *vp * p.extend(1.0);
    c.w > 0.0 && c.x.abs() <= c.w && c.y.abs() <= c.w && c.z >= 0.0 && c.z <= c.w
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn a_sphere_with_a_point_in_view_is_never_culled(
        eye in prop::array::uniform3(-50.0f32..50.0),
        look in prop::array::uniform3(-1.0f32..1.0),
        fov in 20.0f32..100.0,
        aspect in 0.5f32..2.5,
        centre in prop::array::uniform3(-60.0f32..60.0),
        radius in 0.01f32..10.0,
        heading in -3.2f32..3.2,
        walk in 0.0f32..2.0,
        t in 0.0f32..5.0,
    ) {
        let eye = Vec3::from(eye);
        let look = Vec3::from(look);
        prop_assume!(look.length() > 0.1);
        let cam = Camera {
            position: eye,
            target: eye + look,
            fov_y: fov.to_radians(),
            near: 0.1,
            far: 80.0,
            width: (480.0 * aspect) as u32,
            height: 480,
        };
        let vp = cam.view_proj_relative();
        let f = Frustum::from_view_proj(&vp);
        let inst = InstanceRecord {
            position: centre,
            heading,
            scale: 1.0,
            walk_speed: walk,
            ..Default::default()
        };
        let (s, margin) = cull_instance(&f, &inst, [0.0, 0.0, 0.0, radius], eye, t);
        // Sample the sphere: centre and a few hundred surface and interior points.
        let mut seen = inside_clip(&vp, s.center);
        let mut g = crowd_core::scene::rng::SplitMix64::new(7);
        for _ in 0..400 {
            let d = Vec3::new(g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0));
            if d.length() > 1.0 || d.length() < 1e-3 { continue; }
            let p = s.center + d.normalize() * s.radius * g.range(0.5, 0.999);
            seen |= inside_clip(&vp, p);
        }
        if seen {
            prop_assert!(Frustum::keeps(margin), "visible sphere culled, margin {margin}");
        }
        // A sphere kept with a large margin has its centre well inside every plane.
        if margin > s.radius + 1e-3 {
            prop_assert!(inside_clip(&vp, s.center));
        }
    }
}
