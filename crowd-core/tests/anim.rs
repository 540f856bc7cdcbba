//! Animation and skinning: sampling as glTF defines it, joint order, the skinning properties of
//! issue 4 (identity, rigid commute, rigid regions, bake against exact), every fixture playing inside
//! its bounds, the twist test, non-uniform scale and a skeleton far from the origin.

use crowd_core::anim::bake::{bake_at_rate, bake_clip_adaptive};
use crowd_core::anim::dq::{decompose, dqs_palette, polar};
use crowd_core::anim::pose::{global_matrices, Poser};
use crowd_core::anim::sample::{clip_time, sample_channel};
use crowd_core::anim::skin::{lbs_vertex, skin_mesh};
use crowd_core::anim::{
    bake_all, frame_blend, rest_skinning_matrices, sample_local, BakeOptions, SkinMethod,
};
use crowd_core::clip::{Channel, ChannelTarget, Clip, Interpolation};
use crowd_core::material::Material;
use crowd_core::mesh::{SeamTable, SourceMesh};
use crowd_core::{Character, Skeleton, Transform};
use glam::{DMat4, DVec3, Mat3, Mat4, Quat, Vec3, Vec4};
use proptest::prelude::*;

// ---------------------------------------------------------------------------------------------
// Builders

fn character(mesh: SourceMesh, skeleton: Skeleton, clips: Vec<Clip>) -> Character {
    Character {
        name: "test".into(),
        source_vertices: mesh.positions.len(),
        mesh,
        skeleton,
        clips,
        materials: vec![Material::default()],
        warnings: vec![],
    }
}

/// A mesh from positions, normals and (joint, weight) lists; weights sorted largest first.
fn mesh_of(
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    skins: Vec<Vec<(u16, f32)>>,
    triangles: Vec<[u32; 3]>,
) -> SourceMesh {
    let n = positions.len();
    let mut joints = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    for mut s in skins {
        s.sort_by(|a, b| b.1.total_cmp(&a.1));
        let (mut j, mut w) = ([0u16; 4], [0f32; 4]);
        for (k, (jj, ww)) in s.into_iter().take(4).enumerate() {
            j[k] = jj;
            w[k] = ww;
        }
        let sum: f32 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= sum);
        joints.push(j);
        weights.push(w);
    }
    SourceMesh {
        positions,
        normals,
        uvs: vec![glam::Vec2::ZERO; n],
        joints,
        weights,
        triangles,
        vertex_materials: vec![0; n],
        source_index: (0..n as u32).collect(),
        seams: SeamTable::identity(n),
        flat_shaded: false,
        has_uvs: false,
    }
}

/// A closed cylinder along +Y from 0 to `length`, radius `r`, on two joints: joint 0 at the origin,
/// joint 1 at the middle. Weights ramp linearly from joint 0 to joint 1 over `blend` around the
/// middle (the classic candy-wrapper set-up).
fn two_bone_tube(length: f32, r: f32, rings: usize, segments: usize, blend: f32) -> Character {
    let mid = length * 0.5;
    let (mut pos, mut nrm, mut skin, mut tris) = (vec![], vec![], vec![], vec![]);
    let weight_at = |y: f32| ((y - (mid - blend * 0.5)) / blend).clamp(0.0, 1.0);
    let skin_at = |y: f32| {
        let w1 = weight_at(y);
        vec![(0u16, 1.0 - w1), (1u16, w1)]
    };
    for i in 0..rings {
        let y = length * i as f32 / (rings - 1) as f32;
        for s in 0..segments {
            let a = std::f32::consts::TAU * s as f32 / segments as f32;
            let (sa, ca) = a.sin_cos();
            pos.push(Vec3::new(r * ca, y, r * sa));
            nrm.push(Vec3::new(ca, 0.0, sa));
            skin.push(skin_at(y));
        }
    }
    for i in 0..rings - 1 {
        for s in 0..segments {
            let a = (i * segments + s) as u32;
            let b = (i * segments + (s + 1) % segments) as u32;
            let (c, d) = (a + segments as u32, b + segments as u32);
            // Outward-facing, counter-clockwise seen from outside.
            tris.push([a, c, b]);
            tris.push([b, c, d]);
        }
    }
    for (cap, y, down) in [(0usize, 0.0f32, true), (rings - 1, length, false)] {
        let centre = pos.len() as u32;
        pos.push(Vec3::new(0.0, y, 0.0));
        nrm.push(if down { -Vec3::Y } else { Vec3::Y });
        skin.push(skin_at(y));
        for s in 0..segments {
            let a = (cap * segments + s) as u32;
            let b = (cap * segments + (s + 1) % segments) as u32;
            tris.push(if down { [centre, a, b] } else { [centre, b, a] });
        }
    }
    let skeleton = Skeleton {
        names: vec!["lower".into(), "upper".into()],
        parents: vec![None, Some(0)],
        rest: vec![
            Transform::IDENTITY,
            Transform {
                translation: Vec3::new(0.0, mid, 0.0),
                ..Transform::IDENTITY
            },
        ],
        inverse_bind: vec![
            Mat4::IDENTITY,
            Mat4::from_translation(Vec3::new(0.0, -mid, 0.0)),
        ],
        root_parent: vec![Mat4::IDENTITY, Mat4::IDENTITY],
    };
    character(mesh_of(pos, nrm, skin, tris), skeleton, vec![])
}

/// Signed volume of a closed triangle mesh (divergence theorem).
fn volume(positions: &[Vec3], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize].as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// A random skeleton: `n` joints with parents listed in a scrambled order, rest transforms from
/// `params`, inverse binds that make the rest pose the bind pose, and a mesh of `verts` points.
#[derive(Clone, Debug)]
struct RandomRig {
    character: Character,
}

fn rig_strategy(uniform_scale: bool) -> impl Strategy<Value = RandomRig> {
    (2usize..7)
        .prop_flat_map(move |n| {
            (
                Just(n),
                proptest::collection::vec(0usize..1000, n),
                proptest::collection::vec(
                    (
                        prop::array::uniform3(-1.0f32..1.0),
                        prop::array::uniform4(-1.0f32..1.0),
                        prop::array::uniform3(0.6f32..1.6),
                    ),
                    n,
                ),
                proptest::collection::vec(
                    (
                        prop::array::uniform3(-2.0f32..2.0),
                        prop::array::uniform4(0usize..1000),
                        prop::array::uniform4(0.05f32..1.0),
                        1usize..5,
                    ),
                    8..40,
                ),
                Just(uniform_scale),
            )
        })
        .prop_map(|(n, parent_seed, trs, verts, uniform)| {
            // Joint k (in build order) has a parent among 0..k; then the list is reversed so that
            // parents come after their children in the file order.
            let perm: Vec<usize> = (0..n).rev().collect(); // build index -> file index
            let mut parents = vec![None; n];
            let mut rest = vec![Transform::IDENTITY; n];
            for k in 0..n {
                let file = perm[k];
                parents[file] = (k > 0).then(|| perm[parent_seed[k] % k] as u32);
                let (t, q, s) = trs[k];
                let q = Quat::from_vec4(Vec4::from_array(q)).normalize();
                let q = if q.is_finite() { q } else { Quat::IDENTITY };
                let s = if uniform {
                    Vec3::ONE
                } else {
                    Vec3::from_array(s)
                };
                rest[file] = Transform {
                    translation: Vec3::from_array(t),
                    rotation: q,
                    scale: s,
                };
            }
            let mut skeleton = Skeleton {
                names: (0..n).map(|i| format!("j{i}")).collect(),
                parents,
                rest,
                inverse_bind: vec![Mat4::IDENTITY; n],
                root_parent: vec![Mat4::IDENTITY; n],
            };
            // Inverse binds from a reference recursion written here, not the library's ordering.
            let g = reference_globals(&skeleton, &skeleton.rest);
            skeleton.inverse_bind = g.iter().map(|m| m.inverse().as_mat4()).collect();
            let (mut pos, mut nrm, mut skin) = (vec![], vec![], vec![]);
            for (p, js, ws, count) in verts {
                pos.push(Vec3::from_array(p));
                nrm.push(Vec3::from_array(p).normalize_or(Vec3::Y));
                skin.push(
                    (0..count)
                        .map(|k| ((js[k] % n) as u16, ws[k]))
                        .collect::<Vec<_>>(),
                );
            }
            let tris = vec![[0, 1, 2]];
            RandomRig {
                character: character(mesh_of(pos, nrm, skin, tris), skeleton, vec![]),
            }
        })
}

/// Globals by plain recursion (the test's own reference of the hierarchy).
fn reference_globals(s: &Skeleton, locals: &[Transform]) -> Vec<DMat4> {
    fn go(s: &Skeleton, locals: &[Transform], j: usize) -> DMat4 {
        let l = crowd_core::anim::pose::transform_dmat4(&locals[j]);
        match s.parents[j] {
            Some(p) => go(s, locals, p as usize) * l,
            None => s.root_parent[j].as_dmat4() * l,
        }
    }
    (0..s.joint_count()).map(|j| go(s, locals, j)).collect()
}

fn random_locals(s: &Skeleton, seed: u64) -> Vec<Transform> {
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((x >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
    };
    s.rest
        .iter()
        .map(|r| Transform {
            translation: r.translation,
            rotation: (r.rotation
                * Quat::from_scaled_axis(Vec3::new(next(), next(), next()) * 0.8))
            .normalize(),
            scale: r.scale,
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Sampling

fn channel(
    target: ChannelTarget,
    interp: Interpolation,
    times: &[f32],
    values: &[[f32; 4]],
) -> Channel {
    Channel {
        joint: 0,
        target,
        interpolation: interp,
        times: times.to_vec(),
        values: values.to_vec(),
    }
}

#[test]
fn step_linear_and_holding() {
    let c = channel(
        ChannelTarget::Translation,
        Interpolation::Linear,
        &[0.5, 1.5],
        &[[0.0, 0.0, 0.0, 0.0], [2.0, 4.0, 0.0, 0.0]],
    );
    assert_eq!(
        sample_channel(&c, 0.0).unwrap().x,
        0.0,
        "before the first key: held"
    );
    assert!((sample_channel(&c, 1.0).unwrap().y - 2.0).abs() < 1e-6);
    assert_eq!(
        sample_channel(&c, 9.0).unwrap().x,
        2.0,
        "after the last key: held"
    );
    let s = Channel {
        interpolation: Interpolation::Step,
        ..c
    };
    assert_eq!(sample_channel(&s, 1.49).unwrap().x, 0.0);
    assert_eq!(sample_channel(&s, 1.5).unwrap().x, 2.0);
}

#[test]
fn linear_rotation_is_shortest_path_slerp() {
    // Key 1 is the 90-degree rotation about Y written with the opposite sign: the short way is 90
    // degrees, the long way 270.
    let q1 = -Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let c = channel(
        ChannelTarget::Rotation,
        Interpolation::Linear,
        &[0.0, 1.0],
        &[[0.0, 0.0, 0.0, 1.0], q1.to_array()],
    );
    let q = Quat::from_vec4(sample_channel(&c, 0.5).unwrap());
    let expect = Quat::from_rotation_y(std::f32::consts::FRAC_PI_4);
    assert!(q.angle_between(expect) < 1e-5, "{q:?}");
    // Constant angular speed (slerp, not nlerp): a quarter of the way is 22.5 degrees.
    let q = Quat::from_vec4(sample_channel(&c, 0.25).unwrap());
    assert!((q.angle_between(Quat::IDENTITY) - std::f32::consts::PI / 8.0).abs() < 1e-5);
}

#[test]
fn cubic_spline_uses_scaled_tangents() {
    // p(t) = t^2 on [0, 2]: values 0 and 4, tangents dp/dt = 0 and 4 (per second); the spline
    // scales them by the interval (2 s), so the midpoint must be exactly 1.
    let v = |x: f32| [x, 0.0, 0.0, 0.0];
    let c = channel(
        ChannelTarget::Translation,
        Interpolation::CubicSpline,
        &[0.0, 2.0],
        &[v(0.0), v(0.0), v(0.0), v(4.0), v(4.0), v(0.0)],
    );
    for t in [0.0f32, 0.5, 1.0, 1.7, 2.0] {
        let x = sample_channel(&c, t).unwrap().x;
        assert!((x - t * t).abs() < 1e-5, "t={t}: {x}");
    }
    // Cubic rotations come back normalized.
    let q = |a: f32| Quat::from_rotation_z(a).to_array();
    let z = [0.0; 4];
    let r = channel(
        ChannelTarget::Rotation,
        Interpolation::CubicSpline,
        &[0.0, 1.0],
        &[z, q(0.0), z, z, q(1.5), z],
    );
    let out = sample_channel(&r, 0.5).unwrap();
    assert!((out.length() - 1.0).abs() < 1e-6);
}

#[test]
fn looping_late_first_key_and_rest_for_unanimated_parts() {
    let mut skel = Skeleton::single();
    skel.names.push("b".into());
    skel.parents.push(Some(0));
    skel.rest.push(Transform {
        translation: Vec3::new(0.0, 1.0, 0.0),
        rotation: Quat::from_rotation_x(0.3),
        scale: Vec3::splat(2.0),
    });
    skel.inverse_bind.push(Mat4::IDENTITY);
    skel.root_parent.push(Mat4::IDENTITY);
    let clip = Clip {
        name: "c".into(),
        duration: 2.0,
        looping: true,
        channels: vec![Channel {
            joint: 1,
            ..channel(
                ChannelTarget::Rotation,
                Interpolation::Linear,
                &[0.5, 2.0],
                &[
                    Quat::from_rotation_y(0.2).to_array(),
                    Quat::from_rotation_y(1.0).to_array(),
                ],
            )
        }],
    };
    assert!((clip_time(&clip, 2.5) - 0.5).abs() < 1e-6);
    assert!((clip_time(&clip, -0.5) - 1.5).abs() < 1e-6);
    let a = sample_local(&skel, &clip, 0.1);
    assert!(
        a[1].rotation.angle_between(Quat::from_rotation_y(0.2)) < 1e-6,
        "held before key"
    );
    assert_eq!(
        a[1].translation,
        Vec3::new(0.0, 1.0, 0.0),
        "rest translation kept"
    );
    assert_eq!(a[1].scale, Vec3::splat(2.0), "rest scale kept");
    assert_eq!(
        a[0],
        Transform::IDENTITY,
        "joint without channel keeps rest"
    );
    let b = sample_local(&skel, &clip, 4.1);
    assert!(
        a[1].rotation.angle_between(b[1].rotation) < 1e-5,
        "period = duration"
    );
    let once = Clip {
        looping: false,
        ..clip.clone()
    };
    let end = sample_local(&skel, &once, 7.0);
    assert!(end[1].rotation.angle_between(Quat::from_rotation_y(1.0)) < 1e-6);
}

#[test]
fn frame_blend_formula() {
    // 31 frames over 1 s at 30 Hz.
    assert_eq!(frame_blend(30.0, 31, 1.0, true, 0.0), (0, 1, 0.0));
    let (a, b, w) = frame_blend(30.0, 31, 1.0, true, 0.5 + 1.0 / 60.0);
    assert_eq!((a, b), (15, 16));
    assert!((w - 0.5).abs() < 1e-3);
    let (a, b, w) = frame_blend(30.0, 31, 1.0, false, 5.0);
    assert_eq!((a, b, w), (29, 30, 1.0), "clamped at the end");
    let (a, _, w) = frame_blend(30.0, 31, 1.0, true, 1.25);
    assert!(a == 7 && (w - 0.5).abs() < 1e-3, "wraps: {a} {w}");
    assert_eq!(frame_blend(30.0, 1, 0.0, true, 3.0), (0, 0, 0.0));
    assert_eq!(frame_blend(30.0, 31, 1.0, true, f32::NAN), (0, 1, 0.0));
    let (_, _, w) = frame_blend(30.0, 31, 1.0, true, -0.01);
    assert!((0.0..=1.0).contains(&w));
}

// ---------------------------------------------------------------------------------------------
// Skinning properties

fn height(c: &Character) -> f32 {
    c.height().max(1e-3)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Every joint at its bind global (the inverse of its inverse bind): the skinned mesh is the
    /// stored mesh, with either method, whatever order the joints are listed in.
    #[test]
    fn identity_palette_gives_the_stored_mesh(rig in rig_strategy(false)) {
        let c = &rig.character;
        let mut m = Vec::new();
        rest_skinning_matrices(&c.skeleton, &mut m);
        let h = height(c);
        for method in [SkinMethod::Linear, SkinMethod::DualQuat] {
            let (mut p, mut n) = (vec![], vec![]);
            skin_mesh(&c.mesh, &m, method, &mut p, &mut n);
            for v in 0..p.len() {
                prop_assert!(p[v].distance(c.mesh.positions[v]) <= 1e-5 * h,
                    "{method:?} vertex {v}: {} vs {}", p[v], c.mesh.positions[v]);
                prop_assert!(n[v].distance(c.mesh.normals[v]) <= 1e-4);
            }
        }
    }

    /// Moving the whole skeleton rigidly moves the skinned mesh by the same transform.
    #[test]
    fn skinning_commutes_with_a_rigid_transform(
        rig in rig_strategy(false),
        seed in 0u64..1000,
        axis in prop::array::uniform3(-1.0f32..1.0),
        angle in -3.0f32..3.0,
        shift in prop::array::uniform3(-5.0f32..5.0),
    ) {
        let c = &rig.character;
        let r = Quat::from_axis_angle(Vec3::from_array(axis).normalize_or(Vec3::X), angle);
        let rigid = Mat4::from_rotation_translation(r, Vec3::from_array(shift));
        let mut moved = c.skeleton.clone();
        for (j, p) in moved.parents.iter().enumerate() {
            if p.is_none() {
                moved.root_parent[j] = rigid * moved.root_parent[j];
            }
        }
        let locals = random_locals(&c.skeleton, seed);
        let (mut m0, mut m1) = (vec![], vec![]);
        Poser::new(&c.skeleton).skinning_from_locals(&locals, &mut m0);
        Poser::new(&moved).skinning_from_locals(&locals, &mut m1);
        let tol = 2e-5 * (height(c) + Vec3::from_array(shift).length() + 4.0);
        for method in [SkinMethod::Linear, SkinMethod::DualQuat] {
            let (mut p0, mut n0, mut p1, mut n1) = (vec![], vec![], vec![], vec![]);
            skin_mesh(&c.mesh, &m0, method, &mut p0, &mut n0);
            skin_mesh(&c.mesh, &m1, method, &mut p1, &mut n1);
            for v in 0..p0.len() {
                let expect = rigid.transform_point3(p0[v]);
                prop_assert!(p1[v].distance(expect) <= tol, "{method:?} {v}: {} vs {expect}", p1[v]);
                prop_assert!(n1[v].distance(r * n0[v]) <= 1e-3, "{method:?} normal {v}");
            }
        }
    }

    /// Vertices weighted to one bone move rigidly: each is that bone's matrix times it, and their
    /// distances are kept (scale-free skeleton).
    #[test]
    fn one_bone_regions_move_rigidly(rig in rig_strategy(true), seed in 0u64..1000) {
        let mut c = rig.character.clone();
        let k = (seed as usize) % c.skeleton.joint_count();
        for v in 0..c.mesh.positions.len() / 2 {
            c.mesh.joints[v] = [k as u16, 0, 0, 0];
            c.mesh.weights[v] = [1.0, 0.0, 0.0, 0.0];
        }
        let region = c.mesh.positions.len() / 2;
        let locals = random_locals(&c.skeleton, seed);
        let mut m = vec![];
        Poser::new(&c.skeleton).skinning_from_locals(&locals, &mut m);
        let h = height(&c);
        for method in [SkinMethod::Linear, SkinMethod::DualQuat] {
            let (mut p, mut n) = (vec![], vec![]);
            skin_mesh(&c.mesh, &m, method, &mut p, &mut n);
            for a in 0..region {
                let expect = m[k].transform_point3(c.mesh.positions[a]);
                prop_assert!(p[a].distance(expect) <= 2e-5 * (h + 4.0));
                for b in 0..region {
                    let d0 = c.mesh.positions[a].distance(c.mesh.positions[b]);
                    let d1 = p[a].distance(p[b]);
                    prop_assert!((d0 - d1).abs() <= 2e-5 * (h + 4.0), "{method:?} {a}-{b}: {d0} vs {d1}");
                }
            }
        }
    }

    /// Baked and exact sampling agree within the bake's reported error (measured at fixed times
    /// inside each frame interval; here at random times), and that error is within the bound.
    #[test]
    fn baked_and_exact_agree(rig in rig_strategy(false), seed in 0u64..1000, times in proptest::collection::vec(-1.0f32..4.0, 8)) {
        let mut c = rig.character.clone();
        // A smooth clip: every joint rotates through three random poses, LINEAR, keys at 12 Hz.
        let keys = 13;
        let mut channels = vec![];
        for j in 0..c.skeleton.joint_count() {
            let poses: Vec<_> = (0..4).map(|i| random_locals(&c.skeleton, seed * 7 + i)[j].rotation).collect();
            let times: Vec<f32> = (0..keys).map(|k| 0.1 + k as f32 / 12.0).collect();
            let values = (0..keys).map(|k| {
                let s = k as f32 / (keys - 1) as f32 * 3.0;
                let i = (s.floor() as usize).min(2);
                poses[i].slerp(poses[i + 1], s - i as f32).to_array()
            }).collect();
            channels.push(Channel { joint: j as u32, target: ChannelTarget::Rotation, interpolation: Interpolation::Linear, times, values });
        }
        let duration = 0.1 + (keys - 1) as f32 / 12.0;
        c.clips = vec![Clip { name: "smooth".into(), duration, channels, looping: true }];
        let opts = BakeOptions::default();
        let baked = bake_clip_adaptive(&c, &c.clips[0], &opts);
        prop_assert!(baked.rate_hz >= 30.0);
        let bound = opts.error_bound(&c);
        prop_assert!(baked.max_error <= bound || baked.rate_hz >= opts.max_rate_hz * 0.99,
            "error {} over bound {bound} at {} Hz", baked.max_error, baked.rate_hz);
        let mut poser = Poser::new(&c.skeleton);
        let (mut exact, mut pal) = (vec![], vec![]);
        let h = height(&c);
        for t in times {
            poser.skinning(Some(&c.clips[0]), t, &mut exact);
            baked.palette_at(duration, true, t, &mut pal);
            for v in 0..c.mesh.positions.len() {
                let (j, w, p) = (c.mesh.joints[v].map(u32::from), c.mesh.weights[v], c.mesh.positions[v]);
                let a = lbs_vertex(&exact, j, w, p, Vec3::Y).0;
                let b = lbs_vertex(&pal, j, w, p, Vec3::Y).0;
                // Between measurement points the error may exceed the measured maximum a little
                // (the measurement samples at 1/4, 1/2, 3/4 of each interval).
                let allowed = baked.max_error * 1.25 + 1e-5 * h;
                prop_assert!(a.distance(b) <= allowed, "t={t} v={v}: {} > {allowed}", a.distance(b));
                prop_assert!(a.distance(b) <= bound.max(allowed));
            }
        }
    }
}

#[test]
fn joint_order_does_not_matter() {
    // The same two-bone chain listed child first: identical globals.
    let tube = two_bone_tube(2.0, 0.2, 9, 8, 0.5);
    let s = &tube.skeleton;
    let swapped = Skeleton {
        names: vec![s.names[1].clone(), s.names[0].clone()],
        parents: vec![Some(1), None],
        rest: vec![s.rest[1], s.rest[0]],
        inverse_bind: vec![s.inverse_bind[1], s.inverse_bind[0]],
        root_parent: vec![s.root_parent[1], s.root_parent[0]],
    };
    let locals = [
        Transform {
            rotation: Quat::from_rotation_z(0.4),
            ..s.rest[0]
        },
        Transform {
            rotation: Quat::from_rotation_x(0.9),
            ..s.rest[1]
        },
    ];
    let a = global_matrices(s, &locals);
    let b = global_matrices(&swapped, &[locals[1], locals[0]]);
    assert!(a[0].abs_diff_eq(b[1], 1e-12) && a[1].abs_diff_eq(b[0], 1e-12));
    assert_eq!(Poser::new(&swapped).order(), &[1, 0]);
}

#[test]
fn broken_hierarchies_do_not_panic() {
    let mut s = Skeleton::single();
    s.parents = vec![Some(0)];
    let mut m = vec![];
    rest_skinning_matrices(&s, &mut m);
    assert_eq!(m.len(), 1);
    let cyc = Skeleton {
        names: vec!["a".into(), "b".into()],
        parents: vec![Some(1), Some(0)],
        rest: vec![Transform::IDENTITY; 2],
        inverse_bind: vec![],
        root_parent: vec![],
    };
    rest_skinning_matrices(&cyc, &mut m);
    assert!(m.iter().all(|x| x.is_finite()));
}

// ---------------------------------------------------------------------------------------------
// Stability where methods fail

#[test]
fn twist_keeps_volume_with_dqs() {
    let tube = two_bone_tube(2.0, 0.2, 41, 48, 0.6);
    let v0 = volume(&tube.mesh.positions, &tube.mesh.triangles);
    assert!(v0 > 0.0, "tube is outward-facing");
    let mut poser = Poser::new(&tube.skeleton);
    println!("twist  LBS volume  DQS volume  (fraction of rest)");
    let mut last = (0.0, 0.0);
    for deg in (0..=180).step_by(30) {
        let mut locals = tube.skeleton.rest.clone();
        locals[1].rotation = Quat::from_rotation_y((deg as f32).to_radians());
        let mut m = vec![];
        poser.skinning_from_locals(&locals, &mut m);
        let mut frac = [0.0; 2];
        for (i, method) in [SkinMethod::Linear, SkinMethod::DualQuat]
            .into_iter()
            .enumerate()
        {
            let (mut p, mut n) = (vec![], vec![]);
            skin_mesh(&tube.mesh, &m, method, &mut p, &mut n);
            frac[i] = volume(&p, &tube.mesh.triangles) / v0;
        }
        println!("{deg:5}  {:10.4}  {:10.4}", frac[0], frac[1]);
        last = (frac[0], frac[1]);
    }
    assert!(
        last.1 >= 0.95,
        "DQS keeps {:.3} of the volume at 180 degrees",
        last.1
    );
    // LBS at 180 degrees shrinks the blend region's cross-section by (1 - 2w)^2, a third of it on
    // average: 1 - 0.6 / 3 = 0.8 of the volume is left.
    assert!(
        last.0 < 0.85,
        "LBS should collapse under a half twist (kept {:.3})",
        last.0
    );
}

#[test]
fn non_uniform_scale() {
    // Joint 1 scales (3, 1, 1) in its own frame, rotated 30 degrees about Z: shear in model space.
    let tube = two_bone_tube(2.0, 0.2, 21, 16, 0.6);
    let mut locals = tube.skeleton.rest.clone();
    locals[1].scale = Vec3::new(3.0, 1.0, 1.0);
    locals[1].rotation = Quat::from_rotation_z(0.5);
    let mut m = vec![];
    Poser::new(&tube.skeleton).skinning_from_locals(&locals, &mut m);

    // Polar decomposition: exact product, proper rotation, symmetric stretch.
    let a = Mat3::from_mat4(m[1]);
    let (r, s) = polar(&a);
    assert!((r * s).abs_diff_eq(a, 1e-5));
    assert!((r.determinant() - 1.0).abs() < 1e-5);
    assert!(s.abs_diff_eq(s.transpose(), 1e-5));
    assert!(!decompose(&m[1]).rigid && decompose(&m[0]).rigid);

    let mut dqs = vec![];
    dqs_palette(&m, &mut dqs);
    let mesh = &tube.mesh;
    for v in 0..mesh.positions.len() {
        let (j, w, p, n) = (
            mesh.joints[v].map(u32::from),
            mesh.weights[v],
            mesh.positions[v],
            mesh.normals[v],
        );
        let (pl, nl) = lbs_vertex(&m, j, w, p, n);
        let (pd, nd) = crowd_core::anim::dqs_vertex(&dqs, j, w, p, n);
        if w[0] == 1.0 {
            // One bone: both methods are that matrix exactly, and the normal its inverse transpose.
            let expect = m[j[0] as usize].transform_point3(p);
            let inv_t = Mat3::from_mat4(m[j[0] as usize]).inverse().transpose();
            let nexp = (inv_t * n).normalize();
            assert!(
                pl.distance(expect) < 1e-5 && pd.distance(expect) < 1e-5,
                "v{v}"
            );
            assert!(
                nl.distance(nexp) < 1e-4 && nd.distance(nexp) < 1e-4,
                "v{v}: {nl} {nd} {nexp}"
            );
        }
        assert!(pd.is_finite() && (nd.length() - 1.0).abs() < 1e-4);
    }
    // Normals stay perpendicular to the skinned surface under non-uniform scale (LBS: the normal of a
    // ring vertex against the ring's tangent on the stretched, single-bone part).
    let (mut p, mut n) = (vec![], vec![]);
    skin_mesh(mesh, &m, SkinMethod::Linear, &mut p, &mut n);
    // The symmetric chord of a ring is parallel to the tangent at its middle vertex, and affine maps
    // keep that, so the inverse-transpose normal must be exactly perpendicular to both chords.
    let top = 20 * 16; // last ring, weighted to joint 1 only
    for s in 0..16 {
        let a = top + s;
        let (b, c) = (top + (s + 1) % 16, top + (s + 15) % 16);
        let t1 = (p[b] - p[c]).normalize();
        let t2 = (p[a - 16] - p[a]).normalize();
        let naive = (Mat3::from_mat4(m[1]) * mesh.normals[a]).normalize();
        assert!(
            n[a].dot(t1).abs() < 1e-4 && n[a].dot(t2).abs() < 1e-4,
            "{s}: {} {}",
            n[a].dot(t1),
            n[a].dot(t2)
        );
        // Transforming the normal by the matrix itself would not be perpendicular here.
        if s % 4 == 2 {
            assert!(
                naive.dot(t1).abs() > 0.05,
                "{s}: the test must be able to fail"
            );
        }
    }
}

#[test]
fn far_from_origin_keeps_millimetres() {
    // The two-bone tube placed 1,000 m away (root parent and inverse binds moved, mesh moved), then
    // posed: positions against an f64 reference of the same maths.
    let offset = Vec3::new(1000.0, 20.0, -1000.0);
    let mut tube = two_bone_tube(2.0, 0.2, 11, 12, 0.6);
    for p in &mut tube.mesh.positions {
        *p += offset;
    }
    let to = Mat4::from_translation(offset);
    tube.skeleton.root_parent[0] = to;
    for ib in &mut tube.skeleton.inverse_bind {
        *ib *= to.inverse();
    }
    let mut locals = tube.skeleton.rest.clone();
    locals[0].rotation = Quat::from_rotation_x(0.7);
    locals[1].rotation = Quat::from_rotation_z(1.1) * Quat::from_rotation_y(0.4);
    let mut m = vec![];
    Poser::new(&tube.skeleton).skinning_from_locals(&locals, &mut m);
    let g = reference_globals(&tube.skeleton, &locals);
    let mut worst = [0.0f64; 2];
    for (i, method) in [SkinMethod::Linear, SkinMethod::DualQuat]
        .into_iter()
        .enumerate()
    {
        let (mut p, mut n) = (vec![], vec![]);
        skin_mesh(&tube.mesh, &m, method, &mut p, &mut n);
        for (v, out) in p.iter().enumerate() {
            let (j, w) = (tube.mesh.joints[v], tube.mesh.weights[v]);
            let src = tube.mesh.positions[v].as_dvec3();
            // f64 reference: LBS, exact for one bone; two-bone DQS differs from LBS by its own blend,
            // so it is compared only where one bone dominates.
            let mut r = DVec3::ZERO;
            for k in 0..4 {
                let jm = g[j[k] as usize] * tube.skeleton.inverse_bind[j[k] as usize].as_dmat4();
                r += jm.transform_point3(src) * w[k] as f64;
            }
            if method == SkinMethod::DualQuat && w[0] < 1.0 {
                continue;
            }
            worst[i] = worst[i].max(out.as_dvec3().distance(r));
        }
    }
    println!(
        "1,000 m from the origin: worst error LBS {:.2e} m, DQS {:.2e} m",
        worst[0], worst[1]
    );
    assert!(worst[0] < 1e-3 && worst[1] < 1e-3, "{worst:?}");
}

// ---------------------------------------------------------------------------------------------
// Bakes

#[test]
fn clip_less_characters_get_a_rest_bake() {
    let tube = two_bone_tube(2.0, 0.2, 5, 6, 0.5);
    let baked = bake_all(&tube, &BakeOptions::default());
    assert_eq!(baked.len(), 1);
    assert_eq!(baked[0].frame_count, 1);
    assert_eq!(baked[0].max_error, 0.0);
    for p in &tube.mesh.positions {
        assert!(baked[0].bounds.contains(*p, 1e-6));
    }
}

#[test]
fn bake_frames_cover_the_clip_and_raise_the_rate_when_needed() {
    let mut tube = two_bone_tube(2.0, 0.2, 9, 8, 0.5);
    // A fast spin: four full turns a second about X, keyed at 64 Hz (LINEAR).
    let times: Vec<f32> = (0..=64).map(|k| k as f32 / 64.0).collect();
    let values = times
        .iter()
        .map(|t| Quat::from_rotation_x(t * 8.0 * std::f32::consts::PI).to_array())
        .collect();
    tube.clips = vec![Clip {
        name: "spin".into(),
        duration: 1.0,
        looping: true,
        channels: vec![Channel {
            joint: 1,
            target: ChannelTarget::Rotation,
            interpolation: Interpolation::Linear,
            times,
            values,
        }],
    }];
    let low = bake_at_rate(&tube, &tube.clips[0], 10.0);
    assert_eq!(low.frame_count, 11);
    assert!((low.rate_hz - 10.0).abs() < 1e-4);
    let opts = BakeOptions::default();
    let adaptive = bake_clip_adaptive(&tube, &tube.clips[0], &opts);
    assert!(
        adaptive.rate_hz >= 64.0,
        "at least the key rate: {}",
        adaptive.rate_hz
    );
    assert!(
        low.max_error > adaptive.max_error * 4.0,
        "{} vs {}",
        low.max_error,
        adaptive.max_error
    );
    assert!(
        adaptive.max_error <= opts.error_bound(&tube),
        "{} at {} Hz",
        adaptive.max_error,
        adaptive.rate_hz
    );
    // Last frame is the clip's end, not its wrapped start.
    let mut exact = vec![];
    let mut poser = Poser::new(&tube.skeleton);
    poser.skinning_at_clip_time(Some(&tube.clips[0]), 1.0, &mut exact);
    let last = adaptive.frame(adaptive.frame_count - 1);
    assert!(last
        .iter()
        .zip(&exact)
        .all(|(a, b)| a.abs_diff_eq(*b, 1e-5)));
}

// ---------------------------------------------------------------------------------------------
// Fixtures

const SKINNED: [&str; 5] = [
    "CesiumMan.glb",
    "Fox.glb",
    "RiggedFigure.glb",
    "SimpleSkin.gltf",
    "greenman.glb",
];

#[test]
fn every_skinned_fixture_plays_inside_its_bounds() {
    for name in SKINNED {
        let Some(path) = crowd_core::assets::fixture_for_test(name) else {
            continue;
        };
        let c = crowd_core::import::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        plays_inside_its_bounds(name, &c);
    }
}

#[test]
fn every_procedural_character_plays_inside_its_bounds() {
    // The default scene's characters, as it builds them.
    for (kind, detail) in crowd_core::scene::default::DEFAULT_CHARACTERS {
        let c = crowd_core::procedural::generate(kind, detail).unwrap();
        plays_inside_its_bounds(&format!("{kind:?}"), &c);
    }
}

/// Every clip of `c` sampled at 10 times, LBS and DQS: every vertex inside the clip's sphere and box.
fn plays_inside_its_bounds(name: &str, c: &crowd_core::Character) {
    let opts = BakeOptions::default();
    let baked = bake_all(c, &opts);
    assert_eq!(baked.len(), c.clips.len().max(1));
    let mut poser = Poser::new(&c.skeleton);
    let mut m = vec![];
    for (clip, b) in c.clips.iter().zip(&baked) {
        // The rule at work: the first rate tried and its error, then what was kept.
        let first = opts.initial_rate(clip);
        let first_error = bake_at_rate(c, clip, first).max_error;
        println!(
            "| {name} | {} | {:.1} | {:.2}% | {} | {:.1} | {:.3e} | {:.3}% | {:.4} |",
            clip.name,
            first,
            100.0 * first_error / c.height(),
            b.frame_count,
            b.rate_hz,
            b.max_error,
            100.0 * b.max_error / c.height(),
            b.bounds.radius
        );
        assert!(b.max_error <= opts.error_bound(c) || b.rate_hz >= opts.max_rate_hz * 0.99);
        for i in 0..10 {
            let t = clip.duration * i as f32 / 9.0 + 0.013 * i as f32;
            poser.skinning(Some(clip), t, &mut m);
            for method in [SkinMethod::Linear, SkinMethod::DualQuat] {
                let (mut p, mut n) = (vec![], vec![]);
                skin_mesh(&c.mesh, &m, method, &mut p, &mut n);
                for (v, q) in p.iter().enumerate() {
                    assert!(
                        b.bounds.contains(*q, 1e-6),
                        "{name} {} t={t} {method:?} vertex {v} at {q} outside {:?}",
                        clip.name,
                        b.bounds
                    );
                    let [lo, hi] = b.bounds_box;
                    assert!(
                        q.cmpge(lo).all() && q.cmple(hi).all(),
                        "{name} {} t={t} {method:?} vertex {v} at {q} outside the box {lo}..{hi}",
                        clip.name
                    );
                }
            }
            plays_inside_its_interval_box(name, c, clip, b, t, &m);
        }
        let [clo, chi] = b.bounds_box;
        assert_eq!(
            b.interval_boxes.len(),
            b.frame_count.saturating_sub(1).max(1) as usize
        );
        for [lo, hi] in &b.interval_boxes {
            assert!(lo.cmpge(clo).all() && hi.cmple(chi).all() && lo.cmple(*hi).all());
        }
    }
}

/// At clip time `t` (`exact` the exactly sampled palette), the exact and the bake-blended
/// positions, LBS and DQS, lie in the box of the interval `frame_blend` picks (what occlusion
/// culling tests).
fn plays_inside_its_interval_box(
    name: &str,
    c: &crowd_core::Character,
    clip: &crowd_core::clip::Clip,
    b: &crowd_core::anim::BakedClip,
    t: f32,
    exact: &[glam::Mat4],
) {
    let (f0, _, _) =
        crowd_core::anim::frame_blend(b.rate_hz, b.frame_count, clip.duration, clip.looping, t);
    let [lo, hi] = b.interval_boxes[f0 as usize];
    let mut blended = vec![];
    b.palette_at(clip.duration, clip.looping, t, &mut blended);
    for (palette, which) in [(exact, "exact"), (&blended[..], "blended")] {
        for method in [SkinMethod::Linear, SkinMethod::DualQuat] {
            let (mut p, mut n) = (vec![], vec![]);
            skin_mesh(&c.mesh, palette, method, &mut p, &mut n);
            for (v, q) in p.iter().enumerate() {
                assert!(
                    q.cmpge(lo).all() && q.cmple(hi).all(),
                    "{name} {} t={t} {which} {method:?} vertex {v} at {q} outside interval \
                     {f0}'s box {lo}..{hi}",
                    clip.name
                );
            }
        }
    }
}
