//! The software rasterizer on exact cases: shared edges, vertex order, the top-left rule, near-plane
//! clipping, depth, culling, perspective-correct UVs, determinism across thread counts, bad input; and
//! golden images of small scenes (`fixtures/golden/`, regenerated with `CROWD_UPDATE_GOLDEN=1`).

use crowd_core::frame::FrameVertex;
use crowd_core::material::{Texture, WrapMode};
use crowd_core::pool::MaterialRecord;
use crowd_cpu::raster::*;
use glam::{Mat4, Vec2, Vec3, Vec4};
use proptest::prelude::*;
use std::path::PathBuf;

// ---------------------------------------------------------------------------------------------------
// Helpers

const W: u32 = 64;
const H: u32 = 64;

/// A vertex at pixel coordinates (x right, y down) and depth z, for the identity view_proj on a
/// W x H target: NDC = (2 x / W - 1, 1 - 2 y / H), exact in f32 for multiples of 1/256 pixel.
fn px(x: f32, y: f32, z: f32) -> FrameVertex {
    FrameVertex {
        position: [2.0 * x / W as f32 - 1.0, 1.0 - 2.0 * y / H as f32, z],
        normal: [0.0, 0.0, 1.0],
        ..Default::default()
    }
}

fn with_slot(mut v: FrameVertex, slot: u32) -> FrameVertex {
    v.slot = slot;
    v
}

fn white() -> MaterialRecord {
    MaterialRecord {
        base_color: [1.0; 4],
        texture_layer: -1,
        wrap_u: 0,
        wrap_v: 0,
        double_sided: 0,
    }
}

/// Ambient light only: every lit pixel shows its base colour.
fn flat_light() -> Lighting {
    Lighting {
        sun_color: [0.0; 4],
        ambient: [1.0, 1.0, 1.0, 0.0],
        clear_color: [0.0, 0.0, 0.0, 1.0],
        ..Lighting::default()
    }
}

struct Scene {
    vertices: Vec<FrameVertex>,
    indices: Vec<u32>,
    materials: Vec<MaterialRecord>,
    textures: Vec<Texture>,
    tints: Vec<[f32; 4]>,
    view_proj: Mat4,
    lighting: Lighting,
    ground: Option<GroundMesh>,
    size: (u32, u32),
}

impl Scene {
    fn new(vertices: Vec<FrameVertex>, indices: Vec<u32>) -> Scene {
        let slots = vertices.iter().map(|v| v.slot + 1).max().unwrap_or(1) as usize;
        Scene {
            vertices,
            indices,
            materials: vec![white()],
            textures: vec![],
            tints: vec![[1.0; 4]; slots],
            view_proj: Mat4::IDENTITY,
            lighting: flat_light(),
            ground: None,
            size: (W, H),
        }
    }

    fn input(&self) -> FrameInput<'_> {
        let mut input = FrameInput::new(
            &self.vertices,
            &self.indices,
            &self.materials,
            &self.textures,
            &self.tints,
            self.view_proj,
        );
        input.lighting = self.lighting;
        input.ground = self.ground.as_ref();
        input
    }

    fn render(&self) -> (RenderTarget, RasterStats) {
        let mut target = RenderTarget::new(self.size.0, self.size.1).unwrap();
        target.clear_to(&self.lighting);
        let stats = Rasterizer::new()
            .draw(&mut target, &self.input())
            .expect("draw");
        (target, stats)
    }
}

/// Covered pixels as a set of (x, y).
fn coverage(t: &RenderTarget) -> Vec<(u32, u32)> {
    let mut out = vec![];
    for y in 0..t.height() {
        for x in 0..t.width() {
            if t.id(x, y).unwrap() != EMPTY_ID {
                out.push((x, y));
            }
        }
    }
    out
}

fn count_covered(t: &RenderTarget) -> u64 {
    t.ids().iter().filter(|&&i| i != EMPTY_ID).count() as u64
}

/// A perspective camera at the origin looking down -Z (camera-relative coordinates are world ones):
/// fov_y 60 degrees, near 0.1, far 100, wgpu depth (view z = -near maps to 0, -far to 1).
fn perspective(aspect: f32) -> Mat4 {
    let f = 1.0 / 30f32.to_radians().tan();
    let (n, z) = (0.1f32, 100.0f32);
    let r = 1.0 / (n - z);
    Mat4::from_cols(
        Vec4::new(f / aspect, 0.0, 0.0, 0.0),
        Vec4::new(0.0, f, 0.0, 0.0),
        Vec4::new(0.0, 0.0, z * r, -1.0),
        Vec4::new(0.0, 0.0, n * z * r, 0.0),
    )
}

/// The rotation of a right-handed view looking along `dir` with +Y up.
fn look(dir: Vec3) -> Mat4 {
    let f = dir.normalize();
    let s = f.cross(Vec3::Y).normalize();
    let u = s.cross(f);
    Mat4::from_cols(
        Vec4::new(s.x, u.x, -f.x, 0.0),
        Vec4::new(s.y, u.y, -f.y, 0.0),
        Vec4::new(s.z, u.z, -f.z, 0.0),
        Vec4::W,
    )
}

// ---------------------------------------------------------------------------------------------------
// Coverage

#[test]
fn two_triangles_sharing_an_edge_cover_their_union_once() {
    // A square whose corners lie on pixel centres, split along either diagonal: exactly the pixels with
    // 10.5 <= x + 0.5 < 40.5 (left and top edges in, right and bottom out) and likewise in y.
    let (x0, y0, x1, y1) = (10.5, 12.5, 40.5, 33.5);
    let quad = [
        px(x0, y0, 0.5),
        px(x0, y1, 0.5),
        px(x1, y1, 0.5),
        px(x1, y0, 0.5),
    ];
    let want: Vec<(u32, u32)> = (12..33)
        .flat_map(|y| (10..40).map(move |x| (x, y)))
        .collect();
    for indices in [vec![0, 1, 2, 0, 2, 3], vec![0, 1, 3, 1, 2, 3]] {
        let (t, stats) = Scene::new(quad.to_vec(), indices).render();
        assert_eq!(coverage(&t), want);
        assert_eq!(
            stats.fragments,
            want.len() as u64,
            "a pixel was covered twice"
        );
    }
    // The same with the diagonal at an awkward slope and off-centre corners.
    let quad = [
        px(3.3, 5.1, 0.5),
        px(7.9, 50.7, 0.5),
        px(60.2, 44.4, 0.5),
        px(41.0, 2.2, 0.5),
    ];
    let (a, sa) = Scene::new(quad.to_vec(), vec![0, 1, 2, 0, 2, 3]).render();
    let (b, sb) = Scene::new(quad.to_vec(), vec![0, 1, 3, 1, 2, 3]).render();
    assert_eq!(coverage(&a), coverage(&b));
    assert_eq!(sa.fragments, count_covered(&a));
    assert_eq!(sb.fragments, count_covered(&b));
}

#[test]
fn top_left_rule_on_pixel_centre_edges() {
    // A right triangle whose two legs (one horizontal, one vertical) run through pixel centres, in
    // its four orientations; the hypotenuse is offset by a quarter pixel so it passes no centre. A
    // centre on a leg is covered only when that leg is a top or a left edge.
    type Case = (&'static str, [(f32, f32); 3], Box<dyn Fn(u32, u32) -> bool>);
    let cases: [Case; 4] = [
        // Corner top-left: top edge (y = 10.5) and left edge (x = 10.5) are both in.
        (
            "top-left corner",
            [(10.5, 10.5), (10.5, 30.75), (30.75, 10.5)],
            Box::new(|x, y| {
                x >= 10 && y >= 10 && (x as f32 + 0.5 - 10.5) + (y as f32 + 0.5 - 10.5) < 20.25
            }),
        ),
        // Corner bottom-right: bottom edge (y = 30.5) and right edge (x = 30.5) are both out.
        (
            "bottom-right corner",
            [(30.5, 30.5), (30.5, 10.25), (10.25, 30.5)],
            Box::new(|x, y| {
                x < 30 && y < 30 && (30.5 - (x as f32 + 0.5)) + (30.5 - (y as f32 + 0.5)) < 20.25
            }),
        ),
        // Corner top-right: top edge in, right edge out.
        (
            "top-right corner",
            [(30.5, 10.5), (10.25, 10.5), (30.5, 30.75)],
            Box::new(|x, y| {
                x < 30 && y >= 10 && (30.5 - (x as f32 + 0.5)) + (y as f32 + 0.5 - 10.5) < 20.25
            }),
        ),
        // Corner bottom-left: left edge in, bottom edge out.
        (
            "bottom-left corner",
            [(10.5, 30.5), (30.75, 30.5), (10.5, 10.25)],
            Box::new(|x, y| {
                x >= 10 && y < 30 && (x as f32 + 0.5 - 10.5) + (30.5 - (y as f32 + 0.5)) < 20.25
            }),
        ),
    ];
    for (name, corners, inside) in &cases {
        let want: Vec<(u32, u32)> = (0..H)
            .flat_map(|y| (0..W).map(move |x| (x, y)))
            .filter(|&(x, y)| inside(x, y))
            .collect();
        for flip in [false, true] {
            let mut v: Vec<FrameVertex> = corners.iter().map(|&(x, y)| px(x, y, 0.5)).collect();
            if flip {
                v.swap(1, 2);
            }
            let mut s = Scene::new(v, vec![0, 1, 2]);
            s.materials[0].double_sided = 1;
            let (t, _) = s.render();
            assert_eq!(coverage(&t), want, "{name}, flipped {flip}");
        }
    }
}

#[test]
fn a_pixel_centre_on_a_vertex_is_covered_once() {
    // Four triangles around a vertex placed exactly on a pixel centre: that pixel once, no double.
    let c = px(20.5, 20.5, 0.5);
    let ring = [
        px(5.5, 5.5, 0.5),
        px(5.5, 35.5, 0.5),
        px(35.5, 35.5, 0.5),
        px(35.5, 5.5, 0.5),
    ];
    let mut v = vec![c];
    v.extend(ring);
    let indices = vec![0, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 1];
    let (t, stats) = Scene::new(v, indices).render();
    assert_eq!(t.id(20, 20), Some(0));
    assert_eq!(stats.fragments, count_covered(&t));
    assert_eq!(count_covered(&t), 30 * 30);
}

/// A random star-shaped polygon around `centre` as a closed fan, counter-clockwise in NDC.
fn fan(centre: Vec2, radii: &[f32], phase: f32) -> (Vec<FrameVertex>, Vec<u32>, Vec<Vec2>) {
    let n = radii.len();
    let ring: Vec<Vec2> = (0..n)
        .map(|i| {
            // Decreasing angle in y-down pixel space is counter-clockwise in NDC.
            let a = phase - i as f32 / n as f32 * std::f32::consts::TAU;
            centre + Vec2::new(a.cos(), a.sin()) * radii[i]
        })
        .collect();
    let mut v = vec![px(centre.x, centre.y, 0.5)];
    v.extend(ring.iter().map(|p| px(p.x, p.y, 0.5)));
    let indices = (0..n as u32)
        .flat_map(|i| [0, 1 + i, 1 + (i + 1) % n as u32])
        .collect();
    (v, indices, ring)
}

/// Signed distance of p to the left of a -> b in y-down pixel space... positive inside a
/// counter-clockwise-in-NDC triangle (a, b, c).
fn inside_by(p: Vec2, tri: [Vec2; 3], margin: f32) -> bool {
    let mut sign = 0.0;
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let e = (b - a).perp_dot(p - a) / (b - a).length();
        if sign == 0.0 {
            sign = e.signum();
        }
        if e * sign < margin {
            return false;
        }
    }
    true
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn closed_fans_cover_without_gaps_or_overlaps(
        cx in 20.0f32..44.0, cy in 20.0f32..44.0,
        radii in prop::collection::vec(6.0f32..19.0, 3..12),
        phase in 0.0f32..6.3,
    ) {
        let (v, indices, ring) = fan(Vec2::new(cx, cy), &radii, phase);
        let (t, stats) = Scene::new(v, indices).render();
        // No pixel twice.
        prop_assert_eq!(stats.fragments, count_covered(&t));
        // No gaps: every pixel centre well inside some triangle of the fan is covered (the margin is
        // the snapping error, 1/512 pixel, with room).
        let c = Vec2::new(cx, cy);
        for y in 0..H {
            for x in 0..W {
                let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let n = ring.len();
                let inside = (0..n).any(|i| inside_by(p, [c, ring[i], ring[(i + 1) % n]], 0.01));
                if inside {
                    prop_assert!(t.id(x, y) != Some(EMPTY_ID), "gap at {},{}", x, y);
                }
            }
        }
    }

    #[test]
    fn a_triangle_covers_the_same_pixels_whichever_vertex_comes_first(
        a in (0.0f32..64.0, 0.0f32..64.0), b in (0.0f32..64.0, 0.0f32..64.0),
        c in (0.0f32..64.0, 0.0f32..64.0),
    ) {
        let v = [px(a.0, a.1, 0.3), px(b.0, b.1, 0.6), px(c.0, c.1, 0.9)];
        let render = |order: [usize; 3]| {
            let mut s = Scene::new(order.iter().map(|&i| v[i]).collect(), vec![0, 1, 2]);
            s.materials[0].double_sided = 1;
            s.render()
        };
        let (first, _) = render([0, 1, 2]);
        for order in [[1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]] {
            let (other, _) = render(order);
            prop_assert_eq!(coverage(&first), coverage(&other), "order {:?}", order);
            // Depth is the same plane whichever way it is interpolated.
            for (d0, d1) in first.depth().iter().zip(other.depth()) {
                prop_assert!((d0 - d1).abs() <= 1e-6);
            }
        }
    }
}

#[test]
fn a_jittered_grid_mesh_covers_its_square_exactly_once() {
    // A 12 x 12 grid over [4, 60]^2 with interior vertices jittered (deterministically): a closed mesh
    // of 288 triangles of every slope; its union is the square.
    let n = 12;
    let mut v = vec![];
    let mut seed = 0x1234_5678u32;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed as f32 / u32::MAX as f32 - 0.5
    };
    for j in 0..=n {
        for i in 0..=n {
            let mut p = Vec2::new(
                4.0 + 56.0 * i as f32 / n as f32,
                4.0 + 56.0 * j as f32 / n as f32,
            );
            if i > 0 && i < n && j > 0 && j < n {
                p += Vec2::new(rnd(), rnd()) * 3.0;
            }
            v.push(px(p.x, p.y, 0.5));
        }
    }
    let mut indices = vec![];
    let id = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            // y-down grid: (i,j) -> (i,j+1) -> (i+1,j+1) is counter-clockwise in NDC.
            indices.extend([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
            indices.extend([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
        }
    }
    let (t, stats) = Scene::new(v, indices).render();
    assert_eq!(stats.culled, 0);
    assert_eq!(stats.fragments, count_covered(&t));
    let want: Vec<(u32, u32)> = (4..60).flat_map(|y| (4..60).map(move |x| (x, y))).collect();
    assert_eq!(coverage(&t), want);
}

// ---------------------------------------------------------------------------------------------------
// Clipping

#[test]
fn a_triangle_crossing_the_near_plane_is_drawn_clipped() {
    // A floor triangle one metre below the camera, reaching behind it: half of it is behind the near
    // plane. Drawn clipped, it fills the bottom of the image up to its far end.
    let floor = |x: f32, z: f32| FrameVertex {
        position: [x, -1.0, z],
        normal: [0.0, 1.0, 0.0],
        ..Default::default()
    };
    let v = vec![floor(-3.0, 2.0), floor(3.0, 2.0), floor(0.0, -20.0)];
    let mut s = Scene::new(v.clone(), vec![0, 1, 2]);
    s.view_proj = perspective(1.0);
    let (t, stats) = s.render();
    assert_eq!(stats.clipped, 1);
    assert!(stats.drawn >= 1);
    assert!(t.depth().iter().all(|&d| (0.0..=1.0).contains(&d)));
    // The bottom-centre pixel sees the floor just in front of the camera.
    assert_eq!(t.id(W / 2, H - 1), Some(0));
    // Nothing above the horizon.
    assert!((0..H / 2).all(|y| (0..W).all(|x| t.id(x, y) == Some(EMPTY_ID))));

    // The same triangle cut by hand at the near plane (z = -0.1), into pieces that need no clipping,
    // covers the same pixels except along the cut, which is outside the image.
    let cut = |a: FrameVertex, b: FrameVertex| {
        let (za, zb) = (a.position[2], b.position[2]);
        // Just in front of the near plane, so that the pieces need no clipping.
        let s = (-0.1001 - za) / (zb - za);
        floor(a.position[0] + (b.position[0] - a.position[0]) * s, -0.1001)
    };
    let (p, q) = (cut(v[0], v[2]), cut(v[1], v[2]));
    let mut hand = Scene::new(vec![p, q, v[2]], vec![0, 1, 2]);
    hand.view_proj = perspective(1.0);
    let (th, sh) = hand.render();
    assert_eq!(sh.clipped, 0);
    let (a, b) = (coverage(&t), coverage(&th));
    let differ =
        a.iter().filter(|p| !b.contains(p)).count() + b.iter().filter(|p| !a.contains(p)).count();
    assert!(
        differ <= 2,
        "{differ} pixels differ between clipped and hand-cut"
    );
}

#[test]
fn triangles_behind_the_camera_or_beyond_far_are_rejected() {
    let v = vec![
        px(10.0, 10.0, -0.5),
        px(10.0, 40.0, -0.2),
        px(40.0, 40.0, -0.1),
        px(10.0, 10.0, 1.5),
        px(10.0, 40.0, 1.2),
        px(40.0, 40.0, 1.1),
    ];
    let (t, stats) = Scene::new(v, vec![0, 1, 2, 3, 4, 5]).render();
    assert_eq!(stats.rejected, 2);
    assert_eq!(count_covered(&t), 0);
}

#[test]
fn a_triangle_crossing_the_far_plane_is_cut_there() {
    // Depth runs from 0.5 at the left to 1.5 at the right: only the part with z <= 1 is drawn.
    let v = vec![px(0.0, 0.0, 0.5), px(0.0, 64.0, 0.5), px(64.0, 32.0, 1.5)];
    let (t, stats) = Scene::new(v, vec![0, 1, 2]).render();
    assert_eq!(stats.clipped, 1);
    for y in 0..H {
        for x in 0..W {
            let z = 0.5 + (x as f32 + 0.5) / 64.0;
            if t.id(x, y) != Some(EMPTY_ID) {
                assert!(z < 1.0 + 1.0 / 64.0, "pixel {x},{y} at z {z} drawn");
            }
        }
    }
    assert!(t.id(20, 32) == Some(0));
}

#[test]
fn huge_triangles_are_clipped_to_the_guard_band_and_still_fill_the_screen() {
    let v = vec![px(-1e7, -1e7, 0.5), px(-1e7, 1e7, 0.5), px(1e7, 0.0, 0.5)];
    let (t, stats) = Scene::new(v, vec![0, 1, 2]).render();
    assert_eq!(stats.clipped, 1);
    assert_eq!(count_covered(&t), (W * H) as u64);
    assert_eq!(stats.fragments, (W * H) as u64);
}

// ---------------------------------------------------------------------------------------------------
// Depth, culling, shading

#[test]
fn interpenetrating_triangles_resolve_by_depth() {
    // A: depth 0.2 at the left, 0.8 at the right. B: the reverse. They cross at x = 32.
    let a = [px(0.0, 0.0, 0.2), px(0.0, 64.0, 0.2), px(64.0, 32.0, 0.8)].map(|v| with_slot(v, 0));
    let b = [px(64.0, 0.0, 0.2), px(0.0, 32.0, 0.8), px(64.0, 64.0, 0.2)].map(|v| with_slot(v, 1));
    for order in [0, 1] {
        let mut v: Vec<FrameVertex> = if order == 0 {
            [a, b].concat()
        } else {
            [b, a].concat()
        };
        // Every triangle counter-clockwise in NDC: B's vertex order above is already.
        v.iter_mut().for_each(|v| v.normal = [0.0, 0.0, 1.0]);
        let mut s = Scene::new(v, vec![0, 1, 2, 3, 4, 5]);
        s.materials[0].double_sided = 1;
        let (t, _) = s.render();
        let mut checked = 0;
        for y in 20..44 {
            for x in 0..64 {
                let cx = x as f32 + 0.5;
                if (cx - 32.0).abs() < 1.0 {
                    continue;
                }
                let in_a = {
                    let dy = (y as f32 + 0.5 - 32.0).abs();
                    dy < 32.0 * (1.0 - cx / 64.0) - 0.01
                };
                let in_b = {
                    let dy = (y as f32 + 0.5 - 32.0).abs();
                    dy < 32.0 * (cx / 64.0) - 0.01
                };
                let want = match (in_a, in_b) {
                    (true, true) => Some(if cx < 32.0 { 0 } else { 1 }),
                    (true, false) => Some(0),
                    (false, true) => Some(1),
                    _ => None,
                };
                if let Some(w) = want {
                    assert_eq!(t.id(x, y), Some(w), "pixel {x},{y}, order {order}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000);
    }
}

/// The same triangle at depth 0.5 twice, in slots 0 and 1 (vertices 0-2 and 3-5): every pixel
/// is an exact tie.
fn one_triangle_in_two_slots() -> Vec<FrameVertex> {
    let tri = [px(5.0, 5.0, 0.5), px(5.0, 60.0, 0.5), px(60.0, 30.0, 0.5)];
    tri.iter()
        .map(|&v| with_slot(v, 0))
        .chain(tri.iter().map(|&v| with_slot(v, 1)))
        .collect()
}

#[test]
fn equal_depth_keeps_the_first_triangle() {
    let v = one_triangle_in_two_slots();
    let (t, stats) = Scene::new(v, vec![0, 1, 2, 3, 4, 5]).render();
    assert_eq!(stats.fragments, 2 * count_covered(&t));
    assert!(t.ids().iter().all(|&i| i == 0 || i == EMPTY_ID));
}

/// With `slot_order`, an exact depth tie goes to the instance first in instance order, whatever
/// order the slots are drawn in, in one draw or in two: the rule occlusion's two phases rely on.
#[test]
fn equal_depth_goes_to_the_first_instance_in_instance_order_whatever_the_draw_order() {
    let v = one_triangle_in_two_slots();
    let scene = Scene::new(v, vec![0, 1, 2, 3, 4, 5]);
    // Slot 0 is instance 7 and slot 1 instance 3: instance order draws slot 1 first.
    let order = [7u32, 3];
    let draw = |lists: &[&[u32]], order: Option<&[u32]>| {
        let mut target = RenderTarget::new(W, H).unwrap();
        target.clear_to(&scene.lighting);
        let mut r = Rasterizer::new();
        for list in lists {
            let mut input = scene.input();
            input.indices = list;
            input.slot_order = order;
            r.draw(&mut target, &input).unwrap();
        }
        target
    };
    let (a, b): (&[u32], &[u32]) = (&[0, 1, 2], &[3, 4, 5]);
    for lists in [
        vec![a, b],
        vec![b, a],
        vec![&[0, 1, 2, 3, 4, 5][..]],
        vec![&[3, 4, 5, 0, 1, 2][..]],
    ] {
        let t = draw(&lists, Some(&order));
        assert!(count_covered(&t) > 0);
        assert!(
            t.ids().iter().all(|&i| i == 1 || i == EMPTY_ID),
            "{lists:?}"
        );
    }
    // Without an order the first drawn keeps the pixel (Less), as a GPU does.
    let t = draw(&[b, a], None);
    assert!(t.ids().iter().all(|&i| i == 1 || i == EMPTY_ID));
    let t = draw(&[a, b], None);
    assert!(t.ids().iter().all(|&i| i == 0 || i == EMPTY_ID));
}

#[test]
fn back_faces_are_culled_unless_double_sided() {
    // Clockwise in NDC: a back face.
    let v = vec![
        px(10.0, 10.0, 0.5),
        px(50.0, 10.0, 0.5),
        px(10.0, 50.0, 0.5),
    ];
    let (t, stats) = Scene::new(v.clone(), vec![0, 1, 2]).render();
    assert_eq!((stats.culled, count_covered(&t)), (1, 0));
    let mut s = Scene::new(v.clone(), vec![0, 1, 2]);
    s.materials[0].double_sided = 1;
    let (t, stats) = s.render();
    assert_eq!(stats.culled, 0);
    assert!(count_covered(&t) > 700);
    // The same triangle counter-clockwise is front-facing without double-siding.
    let (t, stats) = Scene::new(vec![v[0], v[2], v[1]], vec![0, 1, 2]).render();
    assert_eq!(stats.culled, 0);
    assert!(count_covered(&t) > 700);
}

/// The red channel of pixel (x, y) decoded to linear.
fn linear_red(t: &RenderTarget, x: u32, y: u32) -> f32 {
    srgb_decode(t.pixel(x, y).unwrap()[0] as f32 / 255.0)
}

#[test]
fn lambert_lighting_and_the_back_face_normal() {
    // Sun straight at the viewer (+Z), no ambient: a face with normal +Z is fully lit, a face with
    // normal tilted by 60 degrees half lit; a double-sided back face whose normals point away from
    // the viewer is lit as if they pointed at it.
    let light = Lighting {
        sun_direction: [0.0, 0.0, 1.0, 0.0],
        sun_color: [1.0, 1.0, 1.0, 0.0],
        ambient: [0.0; 4],
        ..flat_light()
    };
    let tilt = Vec3::new(60f32.to_radians().sin(), 0.0, 60f32.to_radians().cos());
    let tri = |n: Vec3, ccw: bool| {
        let mut v = vec![
            px(10.0, 10.0, 0.5),
            px(10.0, 50.0, 0.5),
            px(50.0, 10.0, 0.5),
        ];
        if !ccw {
            v.swap(1, 2);
        }
        v.iter_mut().for_each(|v| v.normal = n.to_array());
        v
    };
    for (n, ccw, want) in [
        (Vec3::Z, true, 1.0),
        (tilt, true, 0.5),
        (-Vec3::Z, false, 1.0),
        (-Vec3::Z, true, 0.0),
    ] {
        let mut s = Scene::new(tri(n, ccw), vec![0, 1, 2]);
        s.materials[0].double_sided = 1;
        s.lighting = light;
        let (t, _) = s.render();
        let got = linear_red(&t, 15, 15);
        assert!(
            (got - want).abs() < 0.01,
            "normal {n}, ccw {ccw}: {got} vs {want}"
        );
    }
}

#[test]
fn flat_shaded_triangles_use_their_own_normal_facing_the_eye() {
    // A triangle two metres ahead, facing the camera; vertex normals point sideways (unlit under a sun
    // behind the camera); with VERTEX_FLAT its geometric normal (towards the eye) lights it fully,
    // from the front and, double-sided, from the back.
    let light = Lighting {
        sun_direction: [0.0, 0.0, 1.0, 0.0],
        sun_color: [1.0, 1.0, 1.0, 0.0],
        ambient: [0.0; 4],
        ..flat_light()
    };
    let at = |x: f32, y: f32| FrameVertex {
        position: [x, y, -2.0],
        normal: [1.0, 0.0, 0.0],
        ..Default::default()
    };
    for ccw in [true, false] {
        let mut v = vec![at(-1.0, -1.0), at(1.0, -1.0), at(0.0, 1.0)];
        if !ccw {
            v.swap(1, 2);
        }
        let mut s = Scene::new(v, vec![0, 1, 2]);
        s.view_proj = perspective(1.0);
        s.materials[0].double_sided = 1;
        s.lighting = light;
        assert!(linear_red(&s.render().0, 32, 32) < 0.01);
        // The flag is read from the provoking (first) vertex only.
        s.vertices[1].set_flags(VERTEX_FLAT);
        s.vertices[2].set_flags(VERTEX_FLAT);
        assert!(linear_red(&s.render().0, 32, 32) < 0.01);
        s.vertices[0].set_flags(VERTEX_FLAT);
        assert!(linear_red(&s.render().0, 32, 32) > 0.99, "ccw {ccw}");
    }
}

#[test]
fn tints_multiply_or_replace() {
    let v = vec![
        px(10.0, 10.0, 0.5),
        px(10.0, 50.0, 0.5),
        px(50.0, 10.0, 0.5),
    ];
    let mut s = Scene::new(v, vec![0, 1, 2]);
    s.materials[0].base_color = [0.5, 0.25, 1.0, 1.0];
    s.tints[0] = [0.5, 1.0, 0.0, 1.0];
    let (t, _) = s.render();
    assert_eq!(
        t.pixel(15, 15).unwrap(),
        encode_pixel([0.25, 0.25, 0.0, 1.0])
    );
    let mut input_scene = s;
    let mut target = RenderTarget::new(W, H).unwrap();
    target.clear_to(&input_scene.lighting);
    input_scene.tints[0] = [0.1, 0.7, 0.3, 1.0];
    let mut input = input_scene.input();
    input.tint_mode = TintMode::Replace;
    Rasterizer::new().draw(&mut target, &input).unwrap();
    assert_eq!(
        target.pixel(15, 15).unwrap(),
        encode_pixel([0.1, 0.7, 0.3, 1.0])
    );
}

/// A `w` x 1 texture from linear grey levels (encoded to sRGB bytes).
fn grey_texture(levels: &[u8], wrap: WrapMode) -> Texture {
    Texture {
        width: levels.len() as u32,
        height: 1,
        rgba8: levels.iter().flat_map(|&l| [l, l, l, 255]).collect(),
        wrap_u: wrap,
        wrap_v: wrap,
    }
}

#[test]
fn uvs_are_interpolated_perspective_correctly() {
    // A floor strip one metre below the camera from 1 m to 9 m ahead, u running 0 -> 1 with depth,
    // textured with a black-to-white ramp (2 texels, clamped): the linear colour is 2u - 0.5 for
    // u in [0.25, 0.75], so each pixel tells its u. Compare with the ray's intersection with the floor.
    let floor = |x: f32, z: f32, u: f32| FrameVertex {
        position: [x, -1.0, z],
        normal: [0.0, 1.0, 0.0],
        uv: [u, 0.5],
        ..Default::default()
    };
    let v = vec![
        floor(-4.0, -1.0, 0.0),
        floor(4.0, -1.0, 0.0),
        floor(4.0, -9.0, 1.0),
        floor(-4.0, -9.0, 1.0),
    ];
    let mut s = Scene::new(v, vec![0, 1, 2, 0, 2, 3]);
    s.view_proj = perspective(1.0);
    s.textures = vec![grey_texture(&[0, 255], WrapMode::ClampToEdge)];
    s.materials[0].texture_layer = 0;
    s.materials[0].wrap_u = 1;
    s.materials[0].wrap_v = 1;
    let (t, _) = s.render();
    let inv = s.view_proj.inverse();
    let (mut checked, mut affine_gap) = (0, 0.0f32);
    for y in 0..H {
        let x = W / 2;
        if t.id(x, y) != Some(0) {
            continue;
        }
        let ndc = Vec2::new(
            2.0 * (x as f32 + 0.5) / W as f32 - 1.0,
            1.0 - 2.0 * (y as f32 + 0.5) / H as f32,
        );
        let near = inv.project_point3(ndc.extend(0.0));
        let far = inv.project_point3(ndc.extend(1.0));
        let dir = far - near;
        let s_hit = (-1.0 - near.y) / dir.y;
        let hit = near + dir * s_hit;
        let u = (-hit.z - 1.0) / 8.0;
        if !(0.3..=0.7).contains(&u) {
            continue;
        }
        let got = (linear_red(&t, x, y) + 0.5) / 2.0;
        assert!((got - u).abs() < 0.01, "row {y}: u {got} vs {u}");
        // What screen-linear (affine) interpolation of u would give.
        let y0 = s.view_proj.project_point3(Vec3::new(0.0, -1.0, -1.0)).y;
        let y1 = s.view_proj.project_point3(Vec3::new(0.0, -1.0, -9.0)).y;
        let affine = (ndc.y - y0) / (y1 - y0);
        affine_gap = affine_gap.max((affine - u).abs());
        checked += 1;
    }
    assert!(checked > 5, "only {checked} rows checked");
    assert!(
        affine_gap > 0.1,
        "the test cannot tell affine from perspective ({affine_gap})"
    );
}

#[test]
fn the_ground_is_drawn_below_the_crowd_with_its_own_id() {
    let mut s = Scene::new(vec![], vec![]);
    s.size = (96, 64);
    s.view_proj = perspective(1.5) * look(Vec3::new(0.0, -0.3, -1.0));
    s.ground = Some(GroundMesh::around_camera(
        Vec3::new(3.0, 1.7, 5.0),
        &Ground::default(),
    ));
    s.lighting = Lighting::default();
    let (t, stats) = s.render();
    assert_eq!(stats.covered_pixels, 0);
    assert!(stats.ground_pixels > 96 * 20);
    assert_eq!(t.id(48, 63), Some(GROUND_ID));
    assert_eq!(t.id(48, 0), Some(EMPTY_ID));
    // Seen from below, the ground is culled.
    s.ground = Some(GroundMesh::around_camera(
        Vec3::new(3.0, -1.7, 5.0),
        &Ground::default(),
    ));
    s.view_proj = perspective(1.5) * look(Vec3::new(0.0, 0.3, -1.0));
    assert_eq!(s.render().1.ground_pixels, 0);
}

// ---------------------------------------------------------------------------------------------------
// Bad input: errors, never panics

#[test]
fn bad_input_gives_errors_that_name_the_triangle() {
    let v = vec![px(1.0, 1.0, 0.5), px(1.0, 9.0, 0.5), px(9.0, 1.0, 0.5)];
    let draw = |s: &Scene| {
        let mut t = RenderTarget::new(W, H).unwrap();
        Rasterizer::new().draw(&mut t, &s.input())
    };
    let s = Scene::new(v.clone(), vec![0, 1, 3]);
    let e = draw(&s).unwrap_err().to_string();
    assert!(e.contains("triangle 0") && e.contains("index 3"), "{e}");
    let s = Scene::new(v.clone(), vec![0, 1]);
    assert!(draw(&s).unwrap_err().to_string().contains("multiple of 3"));
    let mut s = Scene::new(v.clone(), vec![0, 1, 2, 0, 1, 2]);
    s.vertices[0].material = 7;
    assert!(draw(&s).unwrap_err().to_string().contains("material 7"));
    let mut s = Scene::new(v.clone(), vec![0, 1, 2]);
    s.vertices[0].slot = 5;
    assert!(draw(&s).unwrap_err().to_string().contains("slot 5"));
    let mut s = Scene::new(v.clone(), vec![0, 1, 2]);
    s.materials[0].texture_layer = 2;
    assert!(draw(&s)
        .unwrap_err()
        .to_string()
        .contains("texture layer 2"));
    s.textures = vec![grey_texture(&[1, 2], WrapMode::Repeat); 3];
    s.textures[2].rgba8.pop();
    assert!(draw(&s).unwrap_err().to_string().contains("bytes"));
    assert!(RenderTarget::new(0, 5).is_err());
    assert!(RenderTarget::new(5, MAX_TARGET_SIZE + 1).is_err());
}

#[test]
fn non_finite_positions_are_dropped_not_drawn() {
    let mut v = vec![px(1.0, 1.0, 0.5), px(1.0, 60.0, 0.5), px(60.0, 1.0, 0.5)];
    for bad in [f32::NAN, f32::INFINITY, -f32::INFINITY] {
        v[1].position[0] = bad;
        let mut s = Scene::new(v.clone(), vec![0, 1, 2]);
        s.vertices[2].uv = [f32::NAN, 1e30];
        let (t, stats) = s.render();
        assert_eq!((count_covered(&t), stats.rejected), (0, 1));
    }
    // A NaN view_proj draws nothing either.
    let mut s = Scene::new(v, vec![0, 1, 2]);
    s.view_proj = Mat4::from_cols_array(&[f32::NAN; 16]);
    assert_eq!(count_covered(&s.render().0), 0);
}

// ---------------------------------------------------------------------------------------------------
// Determinism

/// A busy scene: many random overlapping triangles, some crossing the near plane, some back-facing,
/// two materials (one textured), a ground; perspective camera.
fn busy_scene(n: usize) -> Scene {
    let mut seed = 0x9e37_79b9u32;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed as f32 / u32::MAX as f32
    };
    let mut v = vec![];
    for i in 0..n {
        let c = Vec3::new(rnd() * 20.0 - 10.0, rnd() * 4.0, -rnd() * 30.0 + 1.0);
        for _ in 0..3 {
            let p = c + Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 1.5;
            v.push(FrameVertex {
                position: p.to_array(),
                slot: (i % 7) as u32,
                normal: Vec3::new(rnd() - 0.5, rnd(), rnd() - 0.5)
                    .normalize()
                    .to_array(),
                material: (i % 2) as u32,
                uv: [rnd() * 3.0 - 1.0, rnd() * 3.0 - 1.0],
                _pad: [u32::from(i % 5 == 0), 0],
            });
        }
    }
    let indices = (0..v.len() as u32).collect();
    let mut s = Scene::new(v, indices);
    s.size = (160, 96);
    s.materials = vec![
        MaterialRecord {
            base_color: [0.9, 0.5, 0.3, 1.0],
            double_sided: 1,
            ..white()
        },
        MaterialRecord {
            texture_layer: 0,
            wrap_u: 2,
            wrap_v: 0,
            ..white()
        },
    ];
    s.textures = vec![checker_texture(8, 8)];
    s.tints = (0..7)
        .map(|i| [1.0, 0.6 + 0.05 * i as f32, 0.8, 1.0])
        .collect();
    s.view_proj = perspective(160.0 / 96.0) * look(Vec3::new(0.0, -0.2, -1.0));
    s.lighting = Lighting::default();
    s.ground = Some(GroundMesh::around_camera(
        Vec3::new(0.0, 1.8, 0.0),
        &Ground::default(),
    ));
    s
}

fn checker_texture(w: u32, h: u32) -> Texture {
    Texture {
        width: w,
        height: h,
        rgba8: (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                if (x + y) % 2 == 0 {
                    [230, 200, 60, 255]
                } else {
                    [40, 90, 160, 255]
                }
            })
            .collect(),
        wrap_u: WrapMode::Repeat,
        wrap_v: WrapMode::Repeat,
    }
}

#[test]
fn the_image_does_not_depend_on_the_thread_count() {
    let s = busy_scene(3000);
    let render = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| s.render())
    };
    let (one, stats) = render(1);
    assert!(stats.clipped > 0 && stats.culled > 0 && stats.covered_pixels > 1000);
    for threads in [2, 3, 8] {
        let (other, other_stats) = render(threads);
        assert_eq!(other_stats, stats);
        assert!(one == other, "{threads} threads give a different image");
    }
    // And a reused rasterizer gives the same image as a fresh one.
    let mut r = Rasterizer::new();
    let mut t = RenderTarget::new(s.size.0, s.size.1).unwrap();
    for _ in 0..2 {
        t.clear_to(&s.lighting);
        r.draw(&mut t, &s.input()).unwrap();
    }
    assert!(t == one);
}

// ---------------------------------------------------------------------------------------------------
// Golden images

/// A UV sphere of `rings` x `segments`, outward counter-clockwise faces.
fn sphere(
    centre: Vec3,
    r: f32,
    rings: u32,
    segments: u32,
    slot: u32,
    material: u32,
    flat: bool,
) -> (Vec<FrameVertex>, Vec<u32>) {
    let mut v = vec![];
    for i in 0..=rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            );
            let mut fv = FrameVertex {
                position: (centre + n * r).to_array(),
                slot,
                normal: n.to_array(),
                material,
                uv: [
                    j as f32 / segments as f32 * 4.0,
                    i as f32 / rings as f32 * 2.0,
                ],
                _pad: [0; 2],
            };
            if flat {
                fv.set_flags(VERTEX_FLAT);
            }
            v.push(fv);
        }
    }
    let mut idx = vec![];
    let at = |i: u32, j: u32| i * (segments + 1) + j;
    for i in 0..rings {
        for j in 0..segments {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if i > 0 {
                idx.extend([a, b, d]);
            }
            if i + 1 < rings {
                idx.extend([b, c, d]);
            }
        }
    }
    (v, idx)
}

#[test]
fn the_test_sphere_faces_outward() {
    let (v, idx) = sphere(Vec3::new(1.0, 2.0, 3.0), 0.5, 6, 9, 0, 0, false);
    for t in idx.chunks(3) {
        let p = |i: u32| Vec3::from(v[i as usize].position);
        let n = (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0]));
        let out = (p(t[0]) + p(t[1]) + p(t[2])) / 3.0 - Vec3::new(1.0, 2.0, 3.0);
        assert!(n.dot(out) > 0.0);
    }
}

fn append(scene: &mut Scene, (v, i): (Vec<FrameVertex>, Vec<u32>)) {
    let base = scene.vertices.len() as u32;
    scene.vertices.extend(v);
    scene.indices.extend(i.into_iter().map(|i| i + base));
}

fn golden_scenes() -> Vec<(&'static str, Scene)> {
    // 1. Coverage and depth: overlapping flat triangles, one interpenetrating, one crossing the far
    //    plane, on the identity camera.
    let mut tri = Scene::new(vec![], vec![]);
    let colours = [
        [0.9, 0.2, 0.1, 1.0],
        [0.1, 0.7, 0.2, 1.0],
        [0.1, 0.3, 0.9, 1.0],
        [0.9, 0.8, 0.1, 1.0],
    ];
    tri.materials = colours
        .iter()
        .map(|&c| MaterialRecord {
            base_color: c,
            ..white()
        })
        .collect();
    let t = |a: (f32, f32, f32), b: (f32, f32, f32), c: (f32, f32, f32), m: u32| {
        let mut v = vec![px(a.0, a.1, a.2), px(b.0, b.1, b.2), px(c.0, c.1, c.2)];
        v.iter_mut().for_each(|v| v.material = m);
        (v, vec![0, 1, 2])
    };
    append(
        &mut tri,
        t((2.0, 3.0, 0.5), (8.0, 60.0, 0.5), (50.0, 20.0, 0.5), 0),
    );
    append(
        &mut tri,
        t((20.0, 10.0, 0.2), (30.0, 62.0, 0.8), (62.0, 30.0, 0.8), 1),
    );
    append(
        &mut tri,
        t((62.0, 2.0, 0.9), (10.5, 40.5, 0.1), (62.0, 50.0, 0.9), 2),
    );
    append(
        &mut tri,
        t((0.0, 44.0, 0.3), (0.0, 64.0, 1.6), (64.0, 64.0, 0.3), 3),
    );

    // 2. Lighting, perspective, clipping: smooth, flat and textured spheres on the ground.
    let mut lit = Scene::new(vec![], vec![]);
    lit.size = (128, 80);
    lit.materials = vec![
        MaterialRecord {
            base_color: [0.8, 0.35, 0.25, 1.0],
            ..white()
        },
        MaterialRecord {
            base_color: [0.3, 0.5, 0.85, 1.0],
            ..white()
        },
        MaterialRecord {
            texture_layer: 0,
            wrap_u: 0,
            wrap_v: 2,
            ..white()
        },
    ];
    lit.textures = vec![checker_texture(8, 4)];
    lit.tints = vec![[1.0; 4], [1.0, 0.9, 0.7, 1.0], [1.0; 4]];
    append(
        &mut lit,
        sphere(Vec3::new(-1.6, -0.8, -5.0), 0.9, 10, 16, 0, 0, false),
    );
    append(
        &mut lit,
        sphere(Vec3::new(0.6, -0.9, -6.5), 0.8, 6, 10, 1, 1, true),
    );
    append(
        &mut lit,
        sphere(Vec3::new(1.8, -0.5, -4.2), 1.2, 12, 20, 2, 2, false),
    );
    // A small sphere cut by the near plane: through the cut its inside (back faces, culled) shows
    // the scene behind, so it appears as a ring.
    append(
        &mut lit,
        sphere(Vec3::new(-0.08, 0.035, -0.12), 0.035, 8, 12, 1, 0, false),
    );
    lit.view_proj = perspective(1.6) * look(Vec3::new(0.0, -0.25, -1.0));
    lit.lighting = Lighting::default();
    lit.ground = Some(GroundMesh::around_camera(
        Vec3::new(0.3, 1.7, 0.0),
        &Ground {
            cell: 0.5,
            ..Ground::default()
        },
    ));

    // 3. Texture wrap modes and bilinear filtering up close, with perspective.
    let mut tex = Scene::new(vec![], vec![]);
    tex.size = (96, 64);
    tex.textures = vec![
        checker_texture(4, 4),
        grey_texture(&[0, 60, 255, 120], WrapMode::Repeat),
    ];
    tex.materials = [(0, 0), (0, 1), (0, 2), (1, 2)]
        .map(|(layer, wrap)| MaterialRecord {
            texture_layer: layer,
            wrap_u: wrap,
            wrap_v: wrap,
            ..white()
        })
        .to_vec();
    for (k, m) in (0..4u32).enumerate() {
        let x0 = -2.0 + k as f32;
        let q = |x: f32, y: f32, z: f32, u: f32, v: f32| FrameVertex {
            position: [x, y, z],
            normal: [0.0, 0.0, 1.0],
            material: m,
            uv: [u, v],
            ..Default::default()
        };
        let v = vec![
            q(x0, -1.0, -2.0, -0.5, 1.5),
            q(x0 + 0.9, -1.0, -2.0, 1.5, 1.5),
            q(x0 + 0.9, 1.0, -6.0, 1.5, -0.5),
            q(x0, 1.0, -6.0, -0.5, -0.5),
        ];
        append(&mut tex, (v, vec![0, 1, 2, 0, 2, 3]));
    }
    tex.view_proj = perspective(1.5);
    tex.lighting = flat_light();
    vec![("triangles", tri), ("lit", lit), ("textures", tex)]
}

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden")
}

/// Golden images are compared per channel within 1 (of 255), on at most 0.1% of the pixels: the
/// shading uses `powf` and `sqrt` from the platform's maths library, which may round the last bit
/// differently on another machine and move a value across a rounding boundary. Coverage and ids are
/// integer and must match exactly (checked through the colour: a missing pixel differs by far more).
#[test]
fn golden_images() {
    let update = std::env::var_os("CROWD_UPDATE_GOLDEN").is_some_and(|v| v == "1");
    let dir = golden_dir();
    for (name, scene) in golden_scenes() {
        let (t, _) = scene.render();
        let path = dir.join(format!("raster-{name}.png"));
        if update {
            std::fs::create_dir_all(&dir).unwrap();
            t.save_png(&path).unwrap();
            eprintln!("updated {}", path.display());
            continue;
        }
        let (w, h, want) = load_png(&path).unwrap_or_else(|e| {
            panic!("{e}: run with CROWD_UPDATE_GOLDEN=1 to make the golden images")
        });
        assert_eq!((w, h), (t.width(), t.height()), "{name}: size");
        let got = t.color_bytes();
        let mut off_by_one = 0;
        for (i, (g, w)) in got.chunks(4).zip(want.chunks(4)).enumerate() {
            let d = g.iter().zip(w).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
            assert!(
                d <= 1,
                "{name}: pixel {} {} is {g:?}, golden {w:?}",
                i as u32 % t.width(),
                i as u32 / t.width()
            );
            off_by_one += usize::from(d == 1);
        }
        assert!(
            off_by_one * 1000 <= got.len() / 4,
            "{name}: {off_by_one} pixels off by one"
        );
    }
}

#[test]
fn png_round_trips() {
    let (t, _) = busy_scene(200).render();
    let bytes = t.encode_png().unwrap();
    let (w, h, data) = decode_png(&bytes).unwrap();
    assert_eq!((w, h), (t.width(), t.height()));
    assert_eq!(data, t.color_bytes());
    assert!(decode_png(b"not a png").is_err());
    assert_eq!(t.depth_rgba8().len(), data.len());
    assert_eq!(t.ids_rgba8().len(), data.len());
}
