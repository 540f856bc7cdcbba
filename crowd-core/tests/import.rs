//! Import of the shared real characters (counts from ../shared/fixtures/README.md) and of small
//! generated glTF and OBJ files, one feature each.

mod support;

use std::collections::{HashMap, HashSet};

use crowd_core::assets::fixture_for_test;
use crowd_core::clip::{ChannelTarget, Interpolation};
use crowd_core::import::load;
use crowd_core::material::WrapMode;
use crowd_core::validate::validate;
use crowd_core::{Character, Skeleton};
use glam::{Mat4, Vec3};
use serde_json::json;
use support::*;

/// Loads a shared fixture (None, and a loud skip, when the fixtures are absent).
fn fixture(name: &str) -> Option<Character> {
    let path = fixture_for_test(name)?;
    let c = load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    validate(&c).unwrap_or_else(|e| panic!("{name} fails validation: {e}"));
    Some(c)
}

/// Rest-pose global transform of every joint.
fn rest_globals(sk: &Skeleton) -> Vec<Mat4> {
    fn glob(sk: &Skeleton, g: &mut Vec<Option<Mat4>>, j: usize) -> Mat4 {
        if let Some(m) = g[j] {
            return m;
        }
        let local = sk.rest[j].matrix();
        let m = match sk.parents[j] {
            Some(p) => glob(sk, g, p as usize) * local,
            None => sk.root_parent[j] * local,
        };
        g[j] = Some(m);
        m
    }
    let mut g = vec![None; sk.joint_count()];
    (0..sk.joint_count()).map(|j| glob(sk, &mut g, j)).collect()
}

/// The largest distance between a vertex skinned with the rest pose and its stored position.
fn rest_pose_error(c: &Character) -> f32 {
    let g = rest_globals(&c.skeleton);
    let palette: Vec<Mat4> = g
        .iter()
        .zip(&c.skeleton.inverse_bind)
        .map(|(g, b)| *g * *b)
        .collect();
    let m = &c.mesh;
    (0..m.vertex_count())
        .map(|v| {
            let p = m.positions[v];
            let q: Vec3 = (0..4)
                .map(|k| m.weights[v][k] * palette[m.joints[v][k] as usize].transform_point3(p))
                .sum();
            (q - p).length()
        })
        .fold(0.0, f32::max)
}

/// Edges of the mesh welded by seam group, with the number of triangles on each.
fn welded_edges(c: &Character) -> HashMap<(u32, u32), usize> {
    let g = &c.mesh.seams.group_of;
    let mut edges = HashMap::new();
    for t in &c.mesh.triangles {
        for k in 0..3 {
            let (a, b) = (g[t[k] as usize], g[t[(k + 1) % 3] as usize]);
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    edges
}

fn distinct_positions(c: &Character) -> usize {
    let set: HashSet<[u32; 3]> = c
        .mesh
        .positions
        .iter()
        .map(|p| p.to_array().map(|x| (x + 0.0).to_bits()))
        .collect();
    set.len()
}

fn max_influences(c: &Character) -> usize {
    c.mesh
        .weights
        .iter()
        .map(|w| w.iter().filter(|x| **x > 0.0).count())
        .max()
        .unwrap_or(0)
}

fn clip_durations(c: &Character) -> Vec<(String, f32)> {
    c.clips
        .iter()
        .map(|k| (k.name.clone(), k.duration))
        .collect()
}

/// Checks shared by every skinned or static fixture: the stored mesh is the rest pose, every file
/// vertex is used and each vertex's source is in range.
fn common_checks(name: &str, c: &Character) {
    let height = c.height();
    let err = rest_pose_error(c);
    assert!(
        err <= 1e-5 * height,
        "{name}: rest pose is {err} from the stored mesh (height {height})"
    );
    assert!(c
        .mesh
        .source_index
        .iter()
        .all(|&s| (s as usize) < c.source_vertices));
    assert_eq!(c.mesh.seams.group_of.len(), c.mesh.vertex_count());
}

#[test]
fn cesium_man() {
    let Some(c) = fixture("CesiumMan.glb") else {
        return;
    };
    common_checks("CesiumMan", &c);
    assert_eq!(c.mesh.triangle_count(), 4672);
    assert_eq!(c.source_vertices, 3273);
    assert_eq!(c.skeleton.joint_count(), 19);
    assert_eq!(c.clips.len(), 1);
    assert_eq!(c.clips[0].name, "animation_0");
    assert!((c.clips[0].duration - 2.0).abs() < 0.05);
    let first = c.clips[0]
        .channels
        .iter()
        .map(|ch| ch.times[0])
        .fold(f32::MAX, f32::min);
    assert!((first - 0.0417).abs() < 1e-3, "first key at {first}");
    // Stands Y-up on the ground in the scene's root space (Z_UP and Armature applied).
    let (lo, hi) = c.mesh.bounds();
    let ext = hi - lo;
    assert!(
        ext.y > 1.4 && ext.y < 1.6 && ext.y > 2.0 * ext.z,
        "bounds {lo} {hi}"
    );
    assert!(lo.y.abs() < 0.02, "feet at {}", lo.y);
    // The root joint's non-joint ancestors are kept for the pose.
    let roots: Vec<usize> = (0..19)
        .filter(|&j| c.skeleton.parents[j].is_none())
        .collect();
    assert_eq!(roots.len(), 1);
    assert_ne!(c.skeleton.root_parent[roots[0]], Mat4::IDENTITY);
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    let tex = c.materials[0].texture.as_ref().expect("textured");
    assert_eq!(
        (tex.width, tex.height, tex.wrap_u),
        (1024, 1024, WrapMode::Repeat)
    );
    assert!(c.mesh.has_uvs && !c.mesh.flat_shaded);
    // UV seams split vertices, the table ties them together again.
    assert!(c.mesh.seams.group_count() < c.mesh.vertex_count());
    assert_eq!(c.mesh.seams.group_count(), distinct_positions(&c));
}

#[test]
fn fox_is_one_surface_of_290_points() {
    let Some(c) = fixture("Fox.glb") else {
        return;
    };
    common_checks("Fox", &c);
    assert_eq!(c.mesh.triangle_count(), 576);
    assert_eq!(c.source_vertices, 1728);
    assert_eq!(c.mesh.vertex_count(), 1728);
    assert_eq!(c.skeleton.joint_count(), 24);
    assert!(c.mesh.flat_shaded);
    assert_eq!(distinct_positions(&c), 290);
    let skins: HashSet<([u32; 3], [u16; 4], [u32; 4])> = (0..c.mesh.vertex_count())
        .map(|v| {
            (
                c.mesh.positions[v].to_array().map(f32::to_bits),
                c.mesh.joints[v],
                c.mesh.weights[v].map(f32::to_bits),
            )
        })
        .collect();
    assert_eq!(c.mesh.seams.group_count(), skins.len());
    assert_eq!(c.mesh.seams.group_count(), 290);
    // Welded by the table, the soup's triangles share edges: no edge is left on a single triangle.
    let edges = welded_edges(&c);
    let boundary = edges.values().filter(|&&n| n == 1).count();
    assert_eq!(boundary, 0, "{boundary} open edges of {}", edges.len());
    // Each corner has its face's normal.
    for t in &c.mesh.triangles {
        let [a, b, p] = t.map(|v| c.mesh.positions[v as usize]);
        let n = (b - a).cross(p - a).normalize();
        for &v in t {
            assert!(c.mesh.normals[v as usize].dot(n) > 0.999);
        }
    }
    let clips = clip_durations(&c);
    let expect = [("Survey", 3.417), ("Walk", 0.708), ("Run", 1.158)];
    assert_eq!(clips.len(), 3);
    for ((name, d), (en, ed)) in clips.iter().zip(expect) {
        assert_eq!(name, en);
        assert!((d - ed).abs() < 2e-3, "{name} lasts {d}");
    }
    let (lo, hi) = c.mesh.bounds();
    assert!((hi.y - lo.y - 79.0).abs() < 2.0, "about 79 tall: {lo} {hi}");
}

#[test]
fn rigged_figure() {
    let Some(c) = fixture("RiggedFigure.glb") else {
        return;
    };
    common_checks("RiggedFigure", &c);
    assert_eq!(c.mesh.triangle_count(), 256);
    assert_eq!(c.source_vertices, 370);
    assert_eq!(c.skeleton.joint_count(), 19);
    assert_eq!(c.clips.len(), 1);
    assert!((c.clips[0].duration - 1.25).abs() < 1e-3);
    assert_eq!(c.clips[0].keys(), 2);
    let (lo, hi) = c.mesh.bounds();
    assert!(hi.y - lo.y > 1.3 && lo.y.abs() < 0.02, "Y-up: {lo} {hi}");
    assert!(!c.mesh.has_uvs);
}

#[test]
fn simple_skin_from_data_uris() {
    let Some(c) = fixture("SimpleSkin.gltf") else {
        return;
    };
    common_checks("SimpleSkin", &c);
    assert_eq!(c.mesh.triangle_count(), 8);
    assert_eq!(c.source_vertices, 10);
    assert_eq!(c.skeleton.joint_count(), 2);
    assert_eq!(c.clips.len(), 1);
    assert!((c.clips[0].duration - 5.5).abs() < 1e-3);
    // No normals: flat, and the strip is planar, so no vertex needed splitting.
    assert!(c.mesh.flat_shaded);
    assert_eq!(c.mesh.vertex_count(), 10);
}

#[test]
fn greenman_8_bit_joints_four_clips() {
    let Some(c) = fixture("greenman.glb") else {
        return;
    };
    common_checks("greenman", &c);
    assert_eq!(c.mesh.triangle_count(), 356);
    assert_eq!(c.source_vertices, 196);
    assert_eq!(c.skeleton.joint_count(), 12);
    let names: Vec<String> = c.clips.iter().map(|k| k.name.clone()).collect();
    assert_eq!(names, ["0_pose", "1_idle", "2_move", "3_attack"]);
    assert!(c.materials[0].double_sided);
    assert!(c.materials[0].texture.is_some());
}

#[test]
fn box_animated_is_a_rigid_character() {
    let Some(c) = fixture("BoxAnimated.glb") else {
        return;
    };
    common_checks("BoxAnimated", &c);
    assert_eq!(c.mesh.triangle_count(), 254);
    assert_eq!(c.source_vertices, 320);
    assert_eq!(c.clips.len(), 1);
    // Every animated node is a joint that a channel drives, and every vertex rides one joint.
    let driven: HashSet<u32> = c.clips[0].channels.iter().map(|ch| ch.joint).collect();
    assert_eq!(driven.len(), 2);
    assert_eq!(max_influences(&c), 1);
    let used: HashSet<u16> = c.mesh.joints.iter().map(|j| j[0]).collect();
    assert!(
        used.iter().any(|j| driven.contains(&(*j as u32))),
        "some mesh must move"
    );
    assert_eq!(c.materials.len(), 2);
    assert!(c.warnings.iter().any(|w| w.contains("rigid")));
    // A channel whose first key is after 0 keeps it.
    assert!(c.clips[0].channels.iter().any(|ch| ch.times[0] > 1.0));
}

#[test]
fn spot_is_a_closed_genus_0_surface() {
    let Some(c) = fixture("spot.obj") else {
        return;
    };
    common_checks("spot", &c);
    assert_eq!(c.mesh.triangle_count(), 5856);
    assert_eq!(c.source_vertices, 2930);
    assert_eq!(c.mesh.seams.group_count(), 2930);
    assert!(c.mesh.vertex_count() > 2930, "UV seams split vertices");
    let edges = welded_edges(&c);
    assert!(edges.values().all(|&n| n == 2), "closed manifold");
    let euler = 2930 - edges.len() as i64 + 5856;
    assert_eq!(euler, 2);
    assert_eq!(c.skeleton.joint_count(), 1);
    assert!(c.clips.is_empty());
    assert!(c.mesh.has_uvs);
    assert!(
        c.materials[0].texture.is_some(),
        "spot_texture.png beside it"
    );
    // Smooth normals: the copies of a position along a UV seam share one normal.
    for g in 0..c.mesh.seams.group_count() as u32 {
        let members = c.mesh.seams.group(g);
        let n0 = c.mesh.normals[members[0] as usize];
        assert!(members
            .iter()
            .all(|&v| c.mesh.normals[v as usize].dot(n0) > 0.9999));
    }
}

#[test]
fn stanford_bunny_has_its_holes() {
    let Some(c) = fixture("stanford-bunny.obj") else {
        return;
    };
    assert_eq!(c.mesh.triangle_count(), 69451);
    assert_eq!(c.source_vertices, 35947);
    let boundary = welded_edges(&c).values().filter(|&&n| n == 1).count();
    assert_eq!(boundary, 223);
    assert!(!c.mesh.has_uvs);
}

#[test]
fn every_fixture_loads_and_validates() {
    let Some(dir) = crowd_core::assets::fixtures_dir() else {
        let _ = fixture_for_test("CesiumMan.glb");
        return;
    };
    let mut loaded = 0;
    for sub in ["", "bad"] {
        for entry in std::fs::read_dir(dir.join(sub)).unwrap() {
            let path = entry.unwrap().path();
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
            if !["glb", "gltf", "obj"].contains(&ext) {
                continue;
            }
            let c = load(&path).unwrap_or_else(|e| panic!("{e}"));
            validate(&c).unwrap();
            assert!(c.mesh.triangle_count() > 0);
            loaded += 1;
        }
    }
    assert_eq!(loaded, 10);
}

// ---- generated glTF, one feature each ----------------------------------------------------------

#[test]
fn joints_and_normalized_integer_weights() {
    let mut g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    // Replace the float weights by normalized u8 (128 + 127 = 255) and the joints by u16.
    let w = g.u8s(&[128, 127, 0, 0].repeat(3), "VEC4", true);
    let j = g.u16s(&[0, 1, 0, 0].repeat(3), "VEC4", false);
    g.json["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"] = json!(w);
    g.json["meshes"][0]["primitives"][0]["attributes"]["JOINTS_0"] = json!(j);
    let c = load(&g.write("u8-weights.gltf")).unwrap();
    let weight_warnings =
        |c: &Character| c.warnings.iter().filter(|w| w.contains("weight")).count();
    assert_eq!(weight_warnings(&c), 0, "{:?}", c.warnings);
    assert!((c.mesh.weights[0][0] - 128.0 / 255.0).abs() < 1e-6);
    assert_eq!(max_influences(&c), 2);
    // The same in a .glb with u16 weights.
    let w16 = g.u16s(&[40000, 25535, 0, 0].repeat(3), "VEC4", true);
    g.json["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"] = json!(w16);
    let c = load(&g.write("u16-weights.glb")).unwrap();
    assert_eq!(weight_warnings(&c), 0, "{:?}", c.warnings);
    assert!((c.mesh.weights[0][0] - 40000.0 / 65535.0).abs() < 1e-6);
}

#[test]
fn unnormalized_weights_are_renormalized_and_counted() {
    let w = [0.5, 0.2, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0];
    let g = skinned_triangle(&[0, 1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0], &w);
    let c = load(&g.write("unnormalized.gltf")).unwrap();
    assert!(
        c.warnings
            .iter()
            .any(|w| w.contains("renormalized skin weights of 2 vertices")),
        "{:?}",
        c.warnings
    );
    assert!((c.mesh.weights[0][0] - 0.5 / 0.7).abs() < 1e-6);
    assert_eq!(c.mesh.weights[2], [1.0, 0.0, 0.0, 0.0]);
}

#[test]
fn more_than_four_influences_keep_the_four_largest() {
    let mut g = skinned_triangle(&[0; 12], &[0.0; 12]);
    // Six joints; vertex 0 has six influences across JOINTS_0/1, the others one.
    g.json["nodes"] = json!([
        {"mesh": 0, "skin": 0},
        {"children": [2, 3, 4, 5, 6]}, {}, {}, {}, {}, {}
    ]);
    g.json["skins"] = json!([{"joints": [1, 2, 3, 4, 5, 6]}]);
    let j0 = g.u8s(&[0, 1, 2, 3, 0, 0, 0, 0, 1, 0, 0, 0], "VEC4", false);
    let w0 = g.floats(
        &[0.1, 0.3, 0.05, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        "VEC4",
    );
    let j1 = g.u8s(&[4, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], "VEC4", false);
    let w1 = g.floats(
        &[0.25, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        "VEC4",
    );
    let attrs = &mut g.json["meshes"][0]["primitives"][0]["attributes"];
    attrs["JOINTS_0"] = json!(j0);
    attrs["WEIGHTS_0"] = json!(w0);
    attrs["JOINTS_1"] = json!(j1);
    attrs["WEIGHTS_1"] = json!(w1);
    let c = load(&g.write("six-influences.gltf")).unwrap();
    assert!(
        c.warnings
            .iter()
            .any(|w| w.contains("1 vertices had more than 4 influences")),
        "{:?}",
        c.warnings
    );
    // Kept: 0.3 (joint slot 1), 0.25 (slot 4), 0.2 (slot 3), 0.1 (slot 0 or 5: the lower slot wins).
    let v = c.mesh.source_index.iter().position(|&s| s == 0).unwrap();
    let sum = 0.3 + 0.25 + 0.2 + 0.1;
    assert_eq!(c.mesh.joints[v], [1, 4, 3, 0]);
    for (w, e) in c.mesh.weights[v].iter().zip([0.3, 0.25, 0.2, 0.1]) {
        assert!((w - e / sum).abs() < 1e-6);
    }
    validate(&c).unwrap();
}

#[test]
fn skinned_node_transforms_are_ignored_and_joint_ancestors_kept() {
    let mut g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    // The mesh node sits under a node far away (ignored by the spec); the root joint sits under a
    // non-joint node that turns Z up into Y up (kept, as root_parent).
    g.json["nodes"] = json!([
        {"mesh": 0, "skin": 0},
        {"children": [2], "translation": [0.0, 1.0, 0.0]},
        {"translation": [0.0, 1.0, 0.0]},
        {"children": [0], "translation": [100.0, 0.0, 0.0]},
        {"children": [1], "rotation": [-0.70710677, 0.0, 0.0, 0.70710677]}
    ]);
    let ibm = Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)).to_cols_array();
    let ibm2 = Mat4::from_translation(Vec3::new(0.0, -2.0, 0.0)).to_cols_array();
    let acc = g.floats(&[ibm, ibm2].concat(), "MAT4");
    g.json["skins"] = json!([{"joints": [1, 2], "inverseBindMatrices": acc}]);
    let c = load(&g.write("ignored-parents.gltf")).unwrap();
    validate(&c).unwrap();
    // Bind shape: the triangle (in the XY plane) rotated by -90 degrees about X: y -> -z.
    let expect = [Vec3::ZERO, Vec3::X, Vec3::new(0.0, 0.0, -1.0)];
    for (p, e) in c.mesh.positions.iter().zip(expect) {
        assert!((*p - e).length() < 1e-5, "{p} vs {e}");
    }
    let root = c.skeleton.parents.iter().position(|p| p.is_none()).unwrap();
    let r = Mat4::from_quat(glam::Quat::from_xyzw(-0.70710677, 0.0, 0.0, 0.70710677));
    assert!(c.skeleton.root_parent[root].abs_diff_eq(r, 1e-6));
    assert!(rest_pose_error(&c) < 1e-5);
}

#[test]
fn missing_inverse_bind_matrices_are_identity() {
    let g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    let c = load(&g.write("no-ibm.gltf")).unwrap();
    // The file's bind: joint 1 (at y = 1) times identity places the triangle one unit up.
    let (lo, hi) = c.mesh.bounds();
    assert!(
        (lo.y - 1.0).abs() < 1e-6 && (hi.y - 2.0).abs() < 1e-6,
        "{lo} {hi}"
    );
    assert!(rest_pose_error(&c) < 1e-6);
}

#[test]
fn samplers_step_linear_cubic_and_clip_names() {
    let mut g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    let t = g.floats(&[0.5, 1.0, 1.5], "SCALAR");
    let tr = g.floats(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0], "VEC3");
    let rot = g.floats(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0], "VEC4");
    let t2 = g.floats(&[0.0, 2.0], "SCALAR");
    // CUBICSPLINE: in-tangent, value, out-tangent per key.
    let sc = g.floats(&[0.0; 18].map(|_| 1.0), "VEC3");
    let t3 = g.floats(&[0.0, 0.25], "SCALAR");
    g.set(
        "animations",
        json!([
            {"channels": [
                {"sampler": 0, "target": {"node": 1, "path": "translation"}},
                {"sampler": 1, "target": {"node": 2, "path": "rotation"}},
                {"sampler": 2, "target": {"node": 2, "path": "scale"}}
             ],
             "samplers": [
                {"input": t, "output": tr, "interpolation": "STEP"},
                {"input": t2, "output": rot, "interpolation": "LINEAR"},
                {"input": t2, "output": sc, "interpolation": "CUBICSPLINE"}
             ]},
            {"name": "wave", "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}],
             "samplers": [{"input": t3, "output": tr, "interpolation": "LINEAR"}]},
            {"channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}],
             "samplers": [{"input": t, "output": tr}]}
        ]),
    );
    // The second animation's output has 3 values for 2 keys: fix it to a 2-key output.
    let tr2 = g.floats(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0], "VEC3");
    g.json["animations"][1]["samplers"][0]["output"] = json!(tr2);
    let c = load(&g.write("samplers.gltf")).unwrap();
    validate(&c).unwrap();
    let names: Vec<&str> = c.clips.iter().map(|k| k.name.as_str()).collect();
    assert_eq!(names, ["animation_0", "wave", "animation_2"]);
    let a = &c.clips[0];
    assert_eq!(a.duration, 2.0);
    assert_eq!(a.keys(), 3);
    let by = |target| a.channels.iter().find(|ch| ch.target == target).unwrap();
    let step = by(ChannelTarget::Translation);
    assert_eq!(step.interpolation, Interpolation::Step);
    assert_eq!(step.times, [0.5, 1.0, 1.5]);
    assert_eq!(step.values[2], [2.0, 0.0, 0.0, 0.0]);
    let lin = by(ChannelTarget::Rotation);
    assert_eq!(lin.interpolation, Interpolation::Linear);
    // Rotation keys are unit quaternions (the second was stored at length 2).
    assert!((glam::Quat::from_array(lin.values[0]).length() - 1.0).abs() < 1e-6);
    let cubic = by(ChannelTarget::Scale);
    assert_eq!(cubic.interpolation, Interpolation::CubicSpline);
    assert_eq!(cubic.values.len(), 6);
    assert!((c.clips[1].duration - 0.25).abs() < 1e-6);
}

#[test]
fn channels_on_non_joints_and_morph_targets_are_ignored_with_counts() {
    let mut g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    let t = g.floats(&[0.0, 1.0], "SCALAR");
    let tr = g.floats(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0], "VEC3");
    let mw = g.floats(&[0.0, 1.0], "SCALAR");
    let disp = g.floats(&[0.0; 9], "VEC3");
    g.json["meshes"][0]["primitives"][0]["targets"] = json!([{"POSITION": disp}]);
    g.set(
        "animations",
        json!([{"channels": [
                {"sampler": 0, "target": {"node": 1, "path": "translation"}},
                {"sampler": 0, "target": {"node": 0, "path": "translation"}},
                {"sampler": 1, "target": {"node": 0, "path": "weights"}}
            ],
            "samplers": [{"input": t, "output": tr}, {"input": t, "output": mw}]}]),
    );
    let c = load(&g.write("non-joint-channels.gltf")).unwrap();
    assert_eq!(c.clips[0].channels.len(), 1);
    let has = |s: &str| c.warnings.iter().any(|w| w.contains(s));
    assert!(has("ignored 1 animation channels"), "{:?}", c.warnings);
    assert!(
        has("ignored 1 morph-target weight channels"),
        "{:?}",
        c.warnings
    );
    assert!(has("morph targets of 1 primitives"), "{:?}", c.warnings);
}

#[test]
fn missing_normals_give_flat_faces_split_per_face() {
    // A roof: two triangles sharing an edge at an angle, indexed, without normals.
    let mut g = GltfFile::new();
    let pos = g.floats(
        &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0],
        "VEC3",
    );
    let idx = g.u16s(&[0, 1, 2, 2, 1, 3], "SCALAR", false);
    g.set(
        "meshes",
        json!([{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]),
    );
    g.set("nodes", json!([{"mesh": 0}]));
    let c = load(&g.write("roof.gltf")).unwrap();
    assert!(c.mesh.flat_shaded);
    assert!(!c.mesh.has_uvs);
    assert_eq!(c.source_vertices, 4);
    assert_eq!(c.mesh.vertex_count(), 6, "the shared edge splits per face");
    assert_eq!(c.mesh.seams.group_count(), 4, "one surface");
    assert_eq!(c.skeleton.joint_count(), 1);
}

#[test]
fn mixed_flat_and_smooth_primitives_are_not_marked_flat() {
    let mut g = GltfFile::new();
    let pos = g.floats(&TRIANGLE, "VEC3");
    let nrm = g.floats(&[0.0, 0.0, 1.0].repeat(3), "VEC3");
    g.set(
        "meshes",
        json!([{"primitives": [
            {"attributes": {"POSITION": pos, "NORMAL": nrm}},
            {"attributes": {"POSITION": pos}}
        ]}]),
    );
    g.set("nodes", json!([{"mesh": 0}]));
    let c = load(&g.write("mixed-normals.gltf")).unwrap();
    assert!(!c.mesh.flat_shaded);
    assert!(c
        .warnings
        .iter()
        .any(|w| w.contains("not marked flat-shaded")));
    // Primitives counted through in file order.
    assert_eq!(c.source_vertices, 6);
    let sources: HashSet<u32> = c.mesh.source_index.iter().copied().collect();
    assert_eq!(sources, (0..6).collect());
}

#[test]
fn strips_fans_and_unindexed_primitives() {
    let mut g = GltfFile::new();
    // A strip zig-zags, a fan goes around its first vertex.
    let strip = g.floats(
        &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0],
        "VEC3",
    );
    let fan = g.floats(
        &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0],
        "VEC3",
    );
    g.set(
        "meshes",
        json!([{"primitives": [
            {"attributes": {"POSITION": strip}, "mode": 5},
            {"attributes": {"POSITION": fan}, "mode": 6}
        ]}]),
    );
    g.set("nodes", json!([{"mesh": 0}]));
    let c = load(&g.write("strip-fan.gltf")).unwrap();
    assert_eq!(c.mesh.triangle_count(), 4);
    // Every triangle faces +Z (strip winding alternates, as the spec says).
    for t in &c.mesh.triangles {
        let [a, b, p] = t.map(|v| c.mesh.positions[v as usize]);
        assert!((b - a).cross(p - a).z > 0.0, "{t:?}");
    }
}

#[test]
fn materials_textures_and_wrap_modes() {
    let mut g = one_triangle();
    let uv = g.floats(&[0.0, 0.0, 1.0, 0.0, 0.0, 1.0], "VEC2");
    g.json["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(uv);
    g.json["meshes"][0]["primitives"][0]["material"] = json!(0);
    let png = png(2, 3, [10, 20, 30, 255]);
    g.set(
        "images",
        json!([{"uri": format!("data:image/png;base64,{}", base64(&png))}]),
    );
    g.set("samplers", json!([{"wrapS": 33071, "wrapT": 33648}]));
    g.set("textures", json!([{"source": 0, "sampler": 0}]));
    g.set(
        "materials",
        json!([{"name": "skin", "doubleSided": true, "pbrMetallicRoughness": {
            "baseColorFactor": [0.5, 0.25, 1.0, 1.0], "baseColorTexture": {"index": 0}}}]),
    );
    let c = load(&g.write("textured.gltf")).unwrap();
    let m = &c.materials[0];
    assert_eq!(m.name, "skin");
    assert_eq!(m.base_color, [0.5, 0.25, 1.0, 1.0]);
    assert!(m.double_sided);
    let t = m.texture.as_ref().unwrap();
    assert_eq!((t.width, t.height), (2, 3));
    assert_eq!(&t.rgba8[..4], &[10, 20, 30, 255]);
    assert_eq!(
        (t.wrap_u, t.wrap_v),
        (WrapMode::ClampToEdge, WrapMode::MirroredRepeat)
    );
    assert!(c.mesh.has_uvs);
    // The image in a GLB buffer view, the same.
    let mut g2 = one_triangle();
    let view_acc = g2.u8s(&png, "SCALAR", false);
    let view = g2.json["accessors"][view_acc]["bufferView"].clone();
    g2.set(
        "images",
        json!([{"bufferView": view, "mimeType": "image/png"}]),
    );
    g2.set("textures", json!([{"source": 0}]));
    g2.set(
        "materials",
        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]),
    );
    g2.json["meshes"][0]["primitives"][0]["material"] = json!(0);
    let c = load(&g2.write("textured.glb")).unwrap();
    assert_eq!(c.materials[0].name, "material_0");
    assert!(c.materials[0].texture.is_some());
    assert!(
        c.warnings
            .iter()
            .any(|w| w.contains("lack the texture coordinate set")),
        "{:?}",
        c.warnings
    );
}

#[test]
fn several_skins_merge_into_one_skeleton() {
    let mut g = GltfFile::new();
    let pos = g.floats(&TRIANGLE, "VEC3");
    let j = g.u8s(&[0; 12], "VEC4", false);
    let w = g.floats(&[1.0, 0.0, 0.0, 0.0].repeat(3), "VEC4");
    g.set(
        "meshes",
        json!([{"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": j, "WEIGHTS_0": w}}]}]),
    );
    g.set(
        "nodes",
        json!([
            {"mesh": 0, "skin": 0}, {"mesh": 0, "skin": 1},
            {"children": [3]}, {"translation": [1.0, 0.0, 0.0]}
        ]),
    );
    g.set("skins", json!([{"joints": [2]}, {"joints": [3]}]));
    let c = load(&g.write("two-skins.gltf")).unwrap();
    validate(&c).unwrap();
    assert_eq!(c.skeleton.joint_count(), 2);
    assert_eq!(c.mesh.triangle_count(), 2);
    assert!(c.warnings.iter().any(|w| w.contains("merged 2 skins")));
    let used: HashSet<u16> = c.mesh.joints.iter().map(|j| j[0]).collect();
    assert_eq!(used.len(), 2);
    // One mesh used twice is one file primitive: its source vertices are shared.
    assert_eq!(c.source_vertices, 3);
    // The second copy is placed by joint 3's bind (x + 1).
    let (_, hi) = c.mesh.bounds();
    assert!((hi.x - 2.0).abs() < 1e-6);
}

#[test]
fn sparse_accessors_replace_their_base_values() {
    let mut g = one_triangle();
    // Vertex 2 moved from (0, 1, 0) to (0, 2, 0) by a sparse substitution.
    let idx = g.u16s(&[2], "SCALAR", false);
    let val = g.floats(&[0.0, 2.0, 0.0], "VEC3");
    let iv = g.json["accessors"][idx]["bufferView"].clone();
    let vv = g.json["accessors"][val]["bufferView"].clone();
    g.json["accessors"][0]["sparse"] = json!({
        "count": 1,
        "indices": {"bufferView": iv, "componentType": U16},
        "values": {"bufferView": vv}
    });
    g.json["accessors"][0]["max"] = json!([1.0, 2.0, 0.0]);
    let c = load(&g.write("sparse.gltf")).unwrap();
    let (_, hi) = c.mesh.bounds();
    assert_eq!(hi.y, 2.0);
}

#[test]
fn mirroring_transform_keeps_front_faces_counter_clockwise() {
    let mut g = one_triangle();
    let nrm = g.floats(&[0.0, 0.0, 1.0].repeat(3), "VEC3");
    g.json["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(nrm);
    g.set("nodes", json!([{"mesh": 0, "scale": [-1.0, 1.0, 1.0]}]));
    let c = load(&g.write("mirrored.gltf")).unwrap();
    let t = c.mesh.triangles[0];
    let [a, b, p] = t.map(|v| c.mesh.positions[v as usize]);
    let face = (b - a).cross(p - a).normalize();
    assert!(face.dot(c.mesh.normals[t[0] as usize]) > 0.999);
}

// ---- generated OBJ ---------------------------------------------------------------------------

#[test]
fn obj_polygons_materials_and_textures() {
    let dir = temp_dir().join("obj-mtl");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("red.png"), png(4, 4, [255, 0, 0, 255])).unwrap();
    std::fs::write(
        dir.join("quad.mtl"),
        "newmtl red\nKd 0.9 0.1 0.1\nd 0.5\nmap_Kd red.png\nnewmtl blue\nKd 0 0 1\n",
    )
    .unwrap();
    let obj = "mtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 5 5 5\n\
               vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
               usemtl red\nf 1/1 2/2 3/3 4/4\nusemtl blue\nf 1/1 3/3 4/4\n";
    let path = dir.join("quad.obj");
    std::fs::write(&path, obj).unwrap();
    let c = load(&path).unwrap();
    assert_eq!(c.mesh.triangle_count(), 3, "quad triangulated, plus one");
    assert_eq!(c.source_vertices, 5);
    assert_eq!(c.materials.len(), 2);
    assert_eq!(c.materials[0].base_color, [0.9, 0.1, 0.1, 0.5]);
    assert!(c.materials[0].texture.is_some());
    assert!(c.materials[1].texture.is_none());
    assert!(c
        .warnings
        .iter()
        .any(|w| w.contains("1 vertices that no face uses")));
    // OBJ's v = 0 is the bottom of the image: flipped.
    let v0 = c.mesh.source_index.iter().position(|&s| s == 0).unwrap();
    assert_eq!(c.mesh.uvs[v0], glam::Vec2::new(0.0, 1.0));
    // Smooth normals of a flat quad: +Z.
    assert!(c.mesh.normals.iter().all(|n| (n.z - 1.0).abs() < 1e-6));
    // Materials split the shared vertices; the table keeps them one point.
    assert_eq!(c.mesh.seams.group_count(), 4);
}

#[test]
fn obj_smooth_normals_are_area_weighted_over_shared_positions() {
    // Two faces meeting at the origin: a big one in the XY plane, a small one in XZ. The file repeats
    // the origin as vertex 5 for the second face: the normal is summed over the shared position, and
    // the exact duplicate is one vertex (it takes the first file index).
    let obj = "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 1 0 0\nv 0 0 0\nv 0 0 -1\nf 1 2 3\nf 5 6 4\n";
    let path = write_temp("weighted.obj", obj.as_bytes());
    let c = load(&path).unwrap();
    let origin: Vec<usize> = (0..c.mesh.vertex_count())
        .filter(|&v| c.mesh.positions[v] == Vec3::ZERO)
        .collect();
    assert_eq!(origin.len(), 1);
    assert_eq!(c.mesh.source_index[origin[0]], 0);
    let n = c.mesh.normals[origin[0]];
    // Areas 50 (normal +Z) and 0.5 (normal -Y): the sum weighs them 100 to 1.
    let expect = (Vec3::Z * 100.0 - Vec3::Y).normalize();
    assert!((n - expect).length() < 1e-5, "{n}");
    assert!(c.warnings.iter().any(|w| w.contains("smooth")));
}

#[test]
fn obj_without_its_material_library_uses_the_default() {
    let obj = "mtllib missing.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl gone\nf 1 2 3\n";
    let c = load(&write_temp("no-mtl.obj", obj.as_bytes())).unwrap();
    assert_eq!(c.materials.len(), 1);
    assert_eq!(c.materials[0].name, "default");
    assert!(!c.warnings.is_empty());
}
