//! Bad input: every broken file is a clear error naming the file and what is wrong, or, where the
//! problem is fixable, a character with a counted warning; never a panic. The broken files are made
//! here (patched copies of fixtures in memory, or small generated glTF/OBJ), never committed.

mod support;

use std::path::Path;

use crowd_core::assets::fixture_for_test;
use crowd_core::import::load;
use crowd_core::validate::{validate, MAX_JOINTS};
use crowd_core::CoreError;
use serde_json::{json, Value};
use support::*;

/// Loads `path` expecting an error; checks it names the file and contains `what`; returns the message.
fn expect_error(path: &Path, what: &str) -> String {
    match load(path) {
        Ok(c) => panic!(
            "{}: loaded ({:?}) but should fail",
            path.display(),
            c.warnings
        ),
        Err(e) => {
            let msg = e.to_string();
            let name = path.file_name().unwrap().to_string_lossy();
            assert!(msg.contains(&*name), "error does not name the file: {msg}");
            assert!(
                msg.to_lowercase().contains(&what.to_lowercase()),
                "error should say '{what}': {msg}"
            );
            assert!(!msg.contains("panicked"), "a parser panicked: {msg}");
            msg
        }
    }
}

/// The JSON of a GLB and the offset of its BIN chunk's data.
fn split_glb(bytes: &[u8]) -> (Value, usize) {
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let json: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    (json, 20 + json_len + 8)
}

/// Byte offset in the GLB of element 0 of accessor `a`.
fn accessor_bytes(json: &Value, bin: usize, a: usize) -> usize {
    let acc = &json["accessors"][a];
    let view = &json["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
    bin + view["byteOffset"].as_u64().unwrap_or(0) as usize
        + acc["byteOffset"].as_u64().unwrap_or(0) as usize
}

fn fixture_bytes(name: &str) -> Option<Vec<u8>> {
    fixture_for_test(name).map(|p| std::fs::read(p).unwrap())
}

#[test]
fn old_unnormalized_fixtures_are_fixed_and_counted() {
    for (name, count) in [
        ("bad/CesiumMan.old-unnormalized-weights.glb", 210),
        ("bad/RiggedFigure.old-unnormalized-weights.glb", 31),
    ] {
        let Some(path) = fixture_for_test(name) else {
            return;
        };
        let c = load(&path).unwrap();
        validate(&c).unwrap();
        let needle = format!("renormalized skin weights of {count} vertices");
        assert!(
            c.warnings.iter().any(|w| w.contains(&needle)),
            "{name}: {:?}",
            c.warnings
        );
    }
}

#[test]
fn missing_files() {
    for name in ["nowhere.glb", "nowhere.gltf", "nowhere.obj"] {
        let path = temp_dir().join(name);
        let e = load(&path).unwrap_err();
        assert!(matches!(e, CoreError::Io { .. }), "{e}");
        assert!(e.to_string().contains(name));
    }
}

#[test]
fn unsupported_extension() {
    let path = write_temp("model.fbx", b"whatever");
    expect_error(&path, "unsupported file type");
    let path = write_temp("model", b"whatever");
    expect_error(&path, "no extension");
}

#[test]
fn truncated_glb() {
    let Some(bytes) = fixture_bytes("CesiumMan.glb") else {
        return;
    };
    let n = bytes.len();
    for cut in [0, 4, 11, 12, 19, 20, 200, n / 3, n / 2, n - 1] {
        let path = write_temp(&format!("truncated-{cut}.glb"), &bytes[..cut]);
        expect_error(&path, "");
    }
    // Headers patched to agree with the cut: the buffer is then shorter than it says.
    let cut = n / 2;
    let mut short = bytes[..cut].to_vec();
    let (json, bin) = split_glb(&bytes);
    short[8..12].copy_from_slice(&(cut as u32).to_le_bytes());
    short[bin - 8..bin - 4].copy_from_slice(&((cut - bin) as u32).to_le_bytes());
    drop(json);
    let path = write_temp("truncated-consistent.glb", &short);
    expect_error(&path, "truncated");
}

#[test]
fn glb_with_an_index_out_of_range() {
    let Some(mut bytes) = fixture_bytes("CesiumMan.glb") else {
        return;
    };
    let (json, bin) = split_glb(&bytes);
    let a = json["meshes"][0]["primitives"][0]["indices"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(json["accessors"][a]["componentType"], 5123);
    let at = accessor_bytes(&json, bin, a) + 2 * 7;
    bytes[at..at + 2].copy_from_slice(&60000u16.to_le_bytes());
    let path = write_temp("index-out-of-range.glb", &bytes);
    let msg = expect_error(&path, "out of range");
    assert!(msg.contains("mesh 0") && msg.contains("60000"), "{msg}");
}

#[test]
fn nan_positions() {
    let Some(mut bytes) = fixture_bytes("RiggedFigure.glb") else {
        return;
    };
    let (json, bin) = split_glb(&bytes);
    let a = json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize;
    let at = accessor_bytes(&json, bin, a) + 12 * 5 + 4;
    bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let path = write_temp("nan-position.glb", &bytes);
    let msg = expect_error(&path, "non-finite position");
    assert!(msg.contains("vertex 5"), "{msg}");
    // And in an OBJ.
    let path = write_temp("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_error(&path, "non-finite position");
    let path = write_temp("inf.obj", b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_error(&path, "non-finite position");
}

#[test]
fn more_joints_than_the_pool_allows() {
    let n = MAX_JOINTS + 44;
    let mut g = GltfFile::new();
    let pos = g.floats(&TRIANGLE, "VEC3");
    let j = g.u8s(&[0; 12], "VEC4", false);
    let w = g.floats(&[1.0, 0.0, 0.0, 0.0].repeat(3), "VEC4");
    g.set(
        "meshes",
        json!([{"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": j, "WEIGHTS_0": w}}]}]),
    );
    let mut nodes = vec![json!({"mesh": 0, "skin": 0})];
    for i in 0..n {
        nodes.push(if i + 1 < n {
            json!({"children": [i + 2]})
        } else {
            json!({})
        });
    }
    g.set("nodes", Value::Array(nodes));
    g.set("skins", json!([{"joints": (1..=n).collect::<Vec<_>>()}]));
    let path = g.write("too-many-joints.gltf");
    let e = load(&path).unwrap_err();
    assert!(matches!(e, CoreError::Limit { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("too-many-joints.gltf")
            && msg.contains(&MAX_JOINTS.to_string())
            && msg.contains(&n.to_string()),
        "{msg}"
    );
}

#[test]
fn lines_and_points_instead_of_triangles() {
    for (mode, name) in [(0, "points"), (1, "lines"), (3, "line-strip")] {
        let mut g = one_triangle();
        g.json["meshes"][0]["primitives"][0]["mode"] = json!(mode);
        let path = g.write(&format!("only-{name}.glb"));
        expect_error(&path, "no triangles");
    }
    // Mixed with triangles: skipped and counted.
    let mut g = one_triangle();
    let prim = g.json["meshes"][0]["primitives"][0].clone();
    let mut lines = prim.clone();
    lines["mode"] = json!(1);
    g.json["meshes"][0]["primitives"] = json!([lines, prim, lines]);
    let c = load(&g.write("lines-and-triangles.gltf")).unwrap();
    assert_eq!(c.mesh.triangle_count(), 1);
    assert!(
        c.warnings
            .iter()
            .any(|w| w.contains("skipped 2 primitives of points or lines")),
        "{:?}",
        c.warnings
    );
    // OBJ: lines only is an error, lines beside faces a warning.
    let path = write_temp(
        "lines.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nl 2 3\np 1\n",
    );
    let msg = expect_error(&path, "no faces");
    assert!(msg.contains("2 line and 1 point"), "{msg}");
    let path = write_temp(
        "lines-faces.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nf 1 2 3\n",
    );
    let c = load(&path).unwrap();
    assert!(
        c.warnings.iter().any(|w| w.contains("skipped 1 line")),
        "{:?}",
        c.warnings
    );
}

#[test]
fn malformed_gltf_documents() {
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.gltf", vec![], "json"),
        ("garbage.gltf", b"{ this is not json".to_vec(), "json"),
        ("garbage.glb", b"glTF\x02\0\0\0garbage".to_vec(), "glb"),
        ("not-a-glb.glb", b"PK\x03\x04 a zip file".to_vec(), "json"),
        (
            "no-meshes.gltf",
            br#"{"asset":{"version":"2.0"},"nodes":[{}],"scenes":[{"nodes":[0]}]}"#.to_vec(),
            "no mesh",
        ),
        (
            "external-bin-missing.gltf",
            br#"{"asset":{"version":"2.0"},"buffers":[{"uri":"missing.bin","byteLength":12}]}"#
                .to_vec(),
            "missing.bin",
        ),
    ];
    for (name, bytes, what) in cases {
        let path = write_temp(name, &bytes);
        expect_error(&path, what);
    }
}

#[test]
fn malformed_accessors_and_indices() {
    // POSITION given as VEC2: refused before the reader misreads it.
    let mut g = one_triangle();
    let p2 = g.floats(&[0.0; 6], "VEC2");
    g.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(p2);
    expect_error(&g.write("vec2-positions.gltf"), "POSITION");
    // An accessor longer than its buffer view.
    let mut g = one_triangle();
    g.json["accessors"][0]["count"] = json!(30);
    expect_error(&g.write("accessor-too-long.glb"), "past the end");
    // A buffer view beyond its buffer.
    let mut g = one_triangle();
    g.json["bufferViews"][0]["byteLength"] = json!(4000);
    g.json["accessors"][0]["count"] = json!(300);
    expect_error(&g.write("view-too-long.glb"), "past the end");
    // Float indices.
    let mut g = one_triangle();
    let fi = g.floats(&[0.0, 1.0, 2.0], "SCALAR");
    g.json["meshes"][0]["primitives"][0]["indices"] = json!(fi);
    expect_error(&g.write("float-indices.gltf"), "indices");
    // Index out of range in u32 indices.
    let mut g = one_triangle();
    let ix = g.u32s(&[0, 1, 3], "SCALAR");
    g.json["meshes"][0]["primitives"][0]["indices"] = json!(ix);
    expect_error(&g.write("index-3-of-3.gltf"), "out of range");
    // NORMAL with a different count from POSITION.
    let mut g = one_triangle();
    let n = g.floats(&[0.0, 0.0, 1.0, 0.0, 0.0, 1.0], "VEC3");
    g.json["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(n);
    expect_error(&g.write("normal-count.gltf"), "NORMAL has 2 entries");
    // Triangles mode with two indices: nothing triangular.
    let mut g = one_triangle();
    let ix = g.u16s(&[0, 1], "SCALAR", false);
    g.json["meshes"][0]["primitives"][0]["indices"] = json!(ix);
    expect_error(&g.write("two-indices.gltf"), "no triangles");
    // A stride shorter than the element.
    let mut g = one_triangle();
    g.json["bufferViews"][0]["byteStride"] = json!(4);
    expect_error(&g.write("short-stride.gltf"), "");
}

#[test]
fn broken_skins() {
    // A weight naming a joint the skin does not have.
    let g = skinned_triangle(
        &[0, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    expect_error(&g.write("joint-5-of-2.gltf"), "names joint 5");
    // A skinned node whose primitive has no JOINTS_0.
    let mut g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    let attrs = g.json["meshes"][0]["primitives"][0]["attributes"]
        .as_object_mut()
        .unwrap();
    attrs.remove("JOINTS_0");
    attrs.remove("WEIGHTS_0");
    expect_error(&g.write("skin-without-joints.gltf"), "JOINTS_0");
    // Too few inverse bind matrices.
    let mut g = skinned_triangle(
        &[0; 12],
        &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
    );
    let ibm = g.floats(&glam::Mat4::IDENTITY.to_cols_array(), "MAT4");
    g.json["skins"][0]["inverseBindMatrices"] = json!(ibm);
    expect_error(&g.write("one-ibm-for-two.gltf"), "1 matrices for 2 joints");
    // Zero and negative weights are fixed and counted.
    let w = [0.0, 0.0, 0.0, 0.0, 1.0, -0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let g = skinned_triangle(&[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], &w);
    let c = load(&g.write("zero-negative-weights.gltf")).unwrap();
    let has = |s: &str| c.warnings.iter().any(|w| w.contains(s));
    assert!(has("1 vertices had no skin weight"), "{:?}", c.warnings);
    assert!(
        has("1 vertices had negative skin weights"),
        "{:?}",
        c.warnings
    );
    validate(&c).unwrap();
    // NaN weight.
    let w = [
        f32::NAN,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
    ];
    let g = skinned_triangle(&[0; 12], &w);
    expect_error(&g.write("nan-weight.gltf"), "non-finite skin weight");
}

#[test]
fn broken_animations() {
    let base = || {
        skinned_triangle(
            &[0; 12],
            &[1.0, 0.0, 0.0, 0.0].repeat(3).try_into().unwrap(),
        )
    };
    let with = |g: &mut GltfFile, times: &[f32], values: &[f32], interp: &str| {
        let t = g.floats(times, "SCALAR");
        let v = g.floats(values, "VEC3");
        g.set(
            "animations",
            json!([{"name": "walk", "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}],
                    "samplers": [{"input": t, "output": v, "interpolation": interp}]}]),
        );
    };
    // Repeated key times: dropped and counted.
    let mut g = base();
    with(&mut g, &[0.0, 1.0, 1.0, 2.0], &[0.0; 12], "LINEAR");
    let c = load(&g.write("repeated-keys.gltf")).unwrap();
    assert_eq!(c.clips[0].channels[0].times, [0.0, 1.0, 2.0]);
    assert!(c
        .warnings
        .iter()
        .any(|w| w.contains("dropped 1 animation keys")));
    // Negative time: an error naming the clip.
    let mut g = base();
    with(&mut g, &[-1.0, 1.0], &[0.0; 6], "LINEAR");
    let msg = expect_error(&g.write("negative-key.gltf"), "negative");
    assert!(msg.contains("walk"), "{msg}");
    // CUBICSPLINE with one value per key.
    let mut g = base();
    with(&mut g, &[0.0, 1.0], &[0.0; 6], "CUBICSPLINE");
    expect_error(&g.write("cubic-short.gltf"), "expected 6");
    // Rotation output as VEC3.
    let mut g = base();
    with(&mut g, &[0.0, 1.0], &[0.0; 6], "LINEAR");
    g.json["animations"][0]["channels"][0]["target"]["path"] = json!("rotation");
    expect_error(&g.write("rotation-vec3.gltf"), "output");
}

#[test]
fn broken_nodes_textures_and_extensions() {
    // A parent cycle.
    let mut g = one_triangle();
    g.set(
        "nodes",
        json!([{"mesh": 0}, {"children": [2]}, {"children": [1]}]),
    );
    g.set("scenes", json!([{"nodes": [0]}]));
    expect_error(&g.write("node-cycle.gltf"), "");
    // A node that is two nodes' child.
    let mut g = one_triangle();
    g.set(
        "nodes",
        json!([{"mesh": 0}, {"children": [0]}, {"children": [0]}]),
    );
    expect_error(&g.write("two-parents.gltf"), "two parents");
    // An image that is not an image: loads without the texture, with a warning.
    let mut g = one_triangle();
    g.set(
        "images",
        json!([{"uri": format!("data:image/png;base64,{}", base64(b"not a png"))}]),
    );
    g.set("textures", json!([{"source": 0}]));
    g.set(
        "materials",
        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]),
    );
    g.json["meshes"][0]["primitives"][0]["material"] = json!(0);
    let c = load(&g.write("bad-image.gltf")).unwrap();
    assert!(c.materials[0].texture.is_none());
    assert!(
        c.warnings.iter().any(|w| w.contains("image 0 not loaded")),
        "{:?}",
        c.warnings
    );
    // An image in a buffer view without a MIME type (the gltf crate's own accessor would panic).
    let mut g = one_triangle();
    let a = g.u8s(&png(1, 1, [1, 2, 3, 4]), "SCALAR", false);
    let view = g.json["accessors"][a]["bufferView"].clone();
    g.set("images", json!([{"bufferView": view}]));
    g.set("textures", json!([{"source": 0}]));
    g.set(
        "materials",
        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]),
    );
    g.json["meshes"][0]["primitives"][0]["material"] = json!(0);
    match load(&g.write("image-without-mime.glb")) {
        Ok(c) => assert!(c.materials[0].texture.is_some()),
        Err(e) => assert!(!e.to_string().contains("panicked"), "{e}"),
    }
    // A required extension crowd cannot read.
    let mut g = one_triangle();
    g.set("extensionsUsed", json!(["KHR_draco_mesh_compression"]));
    g.set("extensionsRequired", json!(["KHR_draco_mesh_compression"]));
    expect_error(&g.write("draco.gltf"), "KHR_draco_mesh_compression");
}

#[test]
fn broken_obj_files() {
    let cases: [(&str, &[u8], &str); 4] = [
        (
            "face-out-of-range.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
            "out of bounds",
        ),
        (
            "bad-number.obj",
            b"v 0 zero 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            "parse",
        ),
        ("empty.obj", b"", "no faces"),
        (
            "uv-out-of-range.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/5 3/1\n",
            "out of bounds",
        ),
    ];
    for (name, bytes, what) in cases {
        expect_error(&write_temp(name, bytes), what);
    }
    // A material library with a short colour line (tobj panics on it): the default material, warned.
    let dir = temp_dir().join("short-kd");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.mtl"), "newmtl a\nKd 0.5\n").unwrap();
    let path = dir.join("short-kd.obj");
    std::fs::write(
        &path,
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
    )
    .unwrap();
    let c = load(&path).unwrap();
    assert_eq!(c.materials[0].name, "default");
}

/// How many mutants each mutation test tries: 150, or `CROWD_MUTANTS` for a deeper search.
fn mutants() -> usize {
    std::env::var("CROWD_MUTANTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(150)
}

/// A small deterministic generator for the mutation tests.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Whatever a mutated file holds, loading it returns a validated character or an error that names
/// the file; nothing panics.
/// The file is removed afterwards unless the check fails.
fn check_mutant(path: &Path) {
    match load(path) {
        Ok(c) => validate(&c).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
        Err(e) => {
            let msg = e.to_string();
            assert!(!msg.contains("panicked"), "{msg}");
            assert!(
                msg.contains(&*path.file_name().unwrap().to_string_lossy()),
                "{msg}"
            );
        }
    }
    let _ = std::fs::remove_file(path);
}

#[test]
fn mutated_glb_bytes_never_panic() {
    let Some(bytes) = fixture_bytes("RiggedFigure.glb") else {
        return;
    };
    let (_, bin) = split_glb(&bytes);
    let mut rng = Lcg(2019);
    for i in 0..mutants() {
        let mut m = bytes.clone();
        for _ in 0..1 + rng.below(8) {
            // Mostly the binary chunk (numbers), sometimes the JSON or headers.
            let at = if rng.below(4) == 0 {
                rng.below(bin)
            } else {
                bin + rng.below(bytes.len() - bin)
            };
            m[at] = rng.next() as u8;
        }
        check_mutant(&write_temp(&format!("mutant-{i}.glb"), &m));
    }
    for cut in (0..bytes.len()).step_by(bytes.len() / 25) {
        check_mutant(&write_temp(&format!("cut-{cut}.glb"), &bytes[..cut]));
    }
}

#[test]
fn mutated_gltf_numbers_never_panic() {
    // Change digits of the JSON (outside base64 buffers): indices, counts, offsets, modes and
    // component types change while the JSON stays valid.
    if let Some(text) = fixture_bytes("SimpleSkin.gltf") {
        let data_start = text
            .windows(5)
            .position(|w| w == b"data:")
            .unwrap_or(text.len());
        mutate_digits(&text, 0..data_start, "gltf", 7);
    }
    if let Some(glb) = fixture_bytes("RiggedFigure.glb") {
        let (_, bin) = split_glb(&glb);
        mutate_digits(&glb, 20..bin - 8, "glb", 11);
    }
}

fn mutate_digits(bytes: &[u8], range: std::ops::Range<usize>, ext: &str, seed: u64) {
    let digits: Vec<usize> = range.filter(|&i| bytes[i].is_ascii_digit()).collect();
    let mut rng = Lcg(seed);
    for i in 0..mutants() {
        let mut m = bytes.to_vec();
        for _ in 0..1 + rng.below(3) {
            let at = digits[rng.below(digits.len())];
            m[at] = b'0' + rng.below(10) as u8;
        }
        check_mutant(&write_temp(&format!("digits-{i}.{ext}"), &m));
    }
}

#[test]
fn mutated_obj_text_never_panics() {
    let obj = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
                f 1/1/1 2/2/1 3/3/1 4/1/1\nf -1/-1 -2/-2 -3/-3\nl 1 2\no second\nf 1 3 4\n";
    let alphabet = b"0123456789-/ .\nfvtnl";
    let mut rng = Lcg(3);
    for i in 0..mutants() {
        let mut m = obj.to_vec();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(m.len());
            m[at] = alphabet[rng.below(alphabet.len())];
        }
        check_mutant(&write_temp(&format!("mutant-{i}.obj"), &m));
    }
}
