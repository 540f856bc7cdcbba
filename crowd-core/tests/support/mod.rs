//! Test support for the import tests: a small glTF writer (JSON with `data:` URIs, or GLB) so tests make
//! the exact file they need, broken or not, in a temporary folder. Nothing here is copied from the
//! shared fixtures.
#![allow(dead_code)]

use std::path::PathBuf;

use serde_json::{json, Value};

/// A glTF under construction: its JSON and one binary buffer.
pub struct GltfFile {
    /// The JSON document; `buffers` and `bufferViews` are managed by the accessor helpers.
    pub json: Value,
    /// Buffer 0.
    pub bin: Vec<u8>,
}

/// glTF component types.
pub const F32: u32 = 5126;
/// glTF component types.
pub const U16: u32 = 5123;
/// glTF component types.
pub const U8: u32 = 5121;
/// glTF component types.
pub const U32: u32 = 5125;

impl Default for GltfFile {
    fn default() -> Self {
        Self::new()
    }
}

impl GltfFile {
    /// An empty asset.
    pub fn new() -> Self {
        GltfFile {
            json: json!({
                "asset": {"version": "2.0"},
                "bufferViews": [],
                "accessors": [],
            }),
            bin: Vec::new(),
        }
    }

    /// Appends raw bytes as a buffer view and an accessor over it; returns the accessor index.
    pub fn accessor(
        &mut self,
        bytes: &[u8],
        component: u32,
        ty: &str,
        count: usize,
        normalized: bool,
    ) -> usize {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        let views = self.json["bufferViews"].as_array_mut().unwrap();
        views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()}));
        let view = views.len() - 1;
        let mut acc =
            json!({"bufferView": view, "componentType": component, "count": count, "type": ty});
        if normalized {
            acc["normalized"] = json!(true);
        }
        let accs = self.json["accessors"].as_array_mut().unwrap();
        accs.push(acc);
        accs.len() - 1
    }

    /// A float accessor (`ty` VEC3, VEC2, SCALAR, MAT4...). POSITION accessors get min/max.
    pub fn floats(&mut self, data: &[f32], ty: &str) -> usize {
        let n = components(ty);
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let a = self.accessor(&bytes, F32, ty, data.len() / n, false);
        if ty == "VEC3" {
            let mut lo = vec![f32::MAX; 3];
            let mut hi = vec![f32::MIN; 3];
            for p in data.chunks(3) {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            self.json["accessors"][a]["min"] = json!(lo);
            self.json["accessors"][a]["max"] = json!(hi);
        }
        a
    }

    /// A u16 accessor.
    pub fn u16s(&mut self, data: &[u16], ty: &str, normalized: bool) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.accessor(&bytes, U16, ty, data.len() / components(ty), normalized)
    }

    /// A u8 accessor.
    pub fn u8s(&mut self, data: &[u8], ty: &str, normalized: bool) -> usize {
        self.accessor(data, U8, ty, data.len() / components(ty), normalized)
    }

    /// A u32 accessor.
    pub fn u32s(&mut self, data: &[u32], ty: &str) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.accessor(&bytes, U32, ty, data.len() / components(ty), false)
    }

    /// Sets a top-level array (nodes, meshes, skins, animations, materials...).
    pub fn set(&mut self, key: &str, value: Value) {
        self.json[key] = value;
    }

    fn with_buffer(&self, uri: Option<String>) -> Value {
        let mut j = self.json.clone();
        let mut buffer = json!({"byteLength": self.bin.len()});
        if let Some(uri) = uri {
            buffer["uri"] = json!(uri);
        }
        j["buffers"] = json!([buffer]);
        if j.get("scenes").is_none() {
            let roots: Vec<usize> = (0..j["nodes"].as_array().map_or(0, |n| n.len()))
                .filter(|i| {
                    !j["nodes"].as_array().unwrap().iter().any(|n| {
                        n["children"]
                            .as_array()
                            .is_some_and(|c| c.contains(&json!(i)))
                    })
                })
                .collect();
            j["scenes"] = json!([{"nodes": roots}]);
            j["scene"] = json!(0);
        }
        j
    }

    /// The `.gltf` text with the buffer as a `data:` URI.
    pub fn gltf_text(&self) -> String {
        let uri = format!("data:application/octet-stream;base64,{}", base64(&self.bin));
        serde_json::to_string(&self.with_buffer(Some(uri))).unwrap()
    }

    /// The `.glb` bytes.
    pub fn glb(&self) -> Vec<u8> {
        let mut json = serde_json::to_vec(&self.with_buffer(None)).unwrap();
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let mut bin = self.bin.clone();
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        let total = 12 + 8 + json.len() + 8 + bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        out
    }

    /// Writes the file as `name` (`.gltf` text or `.glb` by its extension) in the test folder.
    pub fn write(&self, name: &str) -> PathBuf {
        if name.ends_with(".glb") {
            write_temp(name, &self.glb())
        } else {
            write_temp(name, self.gltf_text().as_bytes())
        }
    }
}

fn components(ty: &str) -> usize {
    match ty {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT4" => 16,
        other => panic!("unknown accessor type {other}"),
    }
}

/// A folder of this test process's own files.
pub fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crowd-import-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `bytes` as `name` in [`temp_dir`] and returns the path.
pub fn write_temp(name: &str, bytes: &[u8]) -> PathBuf {
    let path = temp_dir().join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                out.push(A[(n >> (18 - 6 * k)) as usize & 63] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A PNG of `w` x `h` texels of one colour, for embedded textures.
pub fn png(w: u32, h: u32, rgba: [u8; 4]) -> Vec<u8> {
    let img = image::RgbaImage::from_pixel(w, h, image::Rgba(rgba));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// Positions of a unit right triangle in the XY plane, counter-clockwise seen from +Z.
pub const TRIANGLE: [f32; 9] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// A file with one static triangle mesh node (positions only), for tests to extend.
pub fn one_triangle() -> GltfFile {
    let mut g = GltfFile::new();
    let pos = g.floats(&TRIANGLE, "VEC3");
    g.set(
        "meshes",
        json!([{"primitives": [{"attributes": {"POSITION": pos}}]}]),
    );
    g.set("nodes", json!([{"mesh": 0}]));
    g
}

/// A skinned triangle: joint nodes 1 (root) and 2 (its child), mesh node 0; vertex weights are
/// `weights` (4 per vertex) on joints `joints` (4 per vertex), as floats.
pub fn skinned_triangle(joints: &[u8; 12], weights: &[f32; 12]) -> GltfFile {
    let mut g = GltfFile::new();
    let pos = g.floats(&TRIANGLE, "VEC3");
    let j = g.u8s(joints, "VEC4", false);
    let w = g.floats(weights, "VEC4");
    g.set(
        "meshes",
        json!([{"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": j, "WEIGHTS_0": w}}]}]),
    );
    g.set(
        "nodes",
        json!([
            {"mesh": 0, "skin": 0},
            {"children": [2], "translation": [0.0, 1.0, 0.0]},
            {"translation": [0.0, 1.0, 0.0]}
        ]),
    );
    g.set("skins", json!([{"joints": [1, 2]}]));
    g
}
