//! Software rasterizer throughput at 1280x720: triangles per second for small (about 2 pixels) and
//! large (about a quarter of the screen) triangles, pixels (depth-tested fragments) per second, and a
//! crowd-like scene of many small lit, partly textured meshes on a ground; each with the global rayon
//! pool and with one thread. Figures go to crowd-cpu/RASTER.md.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use crowd_core::frame::FrameVertex;
use crowd_core::material::{Texture, WrapMode};
use crowd_core::pool::MaterialRecord;
use crowd_cpu::raster::*;
use glam::{Mat4, Vec3, Vec4};
use std::hint::black_box;

const W: u32 = 1280;
const H: u32 = 720;

struct Scene {
    vertices: Vec<FrameVertex>,
    indices: Vec<u32>,
    materials: Vec<MaterialRecord>,
    textures: Vec<Texture>,
    tints: Vec<[f32; 4]>,
    view_proj: Mat4,
    ground: Option<GroundMesh>,
}

impl Scene {
    fn input(&self) -> FrameInput<'_> {
        let mut i = FrameInput::new(
            &self.vertices,
            &self.indices,
            &self.materials,
            &self.textures,
            &self.tints,
            self.view_proj,
        );
        i.ground = self.ground.as_ref();
        i
    }
}

fn material(color: [f32; 4], texture_layer: i32) -> MaterialRecord {
    MaterialRecord {
        base_color: color,
        texture_layer,
        wrap_u: 0,
        wrap_v: 0,
        double_sided: 0,
    }
}

/// A vertex at pixel (x, y), depth z, for the identity view_proj.
fn px(x: f32, y: f32, z: f32) -> FrameVertex {
    FrameVertex {
        position: [2.0 * x / W as f32 - 1.0, 1.0 - 2.0 * y / H as f32, z],
        normal: [0.0, 0.0, 1.0],
        ..Default::default()
    }
}

/// A screen-filling grid of triangles `cell` pixels on a side (two per cell).
fn grid(cell: f32) -> Scene {
    let (nx, ny) = ((W as f32 / cell) as u32, (H as f32 / cell) as u32);
    let mut vertices = vec![];
    for j in 0..=ny {
        for i in 0..=nx {
            let z = 0.3 + 0.4 * ((i * 7 + j * 13) % 17) as f32 / 17.0;
            vertices.push(px(i as f32 * cell + 0.3, j as f32 * cell + 0.2, z));
        }
    }
    let at = |i: u32, j: u32| j * (nx + 1) + i;
    let mut indices = vec![];
    for j in 0..ny {
        for i in 0..nx {
            indices.extend([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            indices.extend([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    Scene {
        vertices,
        indices,
        materials: vec![material([0.8, 0.6, 0.4, 1.0], -1)],
        textures: vec![],
        tints: vec![[1.0; 4]],
        view_proj: Mat4::IDENTITY,
        ground: None,
    }
}

/// `n` large overlapping triangles at random depths, each about a quarter of the screen.
fn large(n: u32) -> Scene {
    let mut vertices = vec![];
    for k in 0..n {
        let (x, y) = (((k * 197) % 700) as f32, ((k * 131) % 300) as f32);
        let z = 0.1 + 0.8 * ((k * 37) % 101) as f32 / 101.0;
        vertices.extend([
            px(x, y, z),
            px(x, y + 420.0, z),
            px(x + 580.0, y + 210.0, z),
        ]);
    }
    let indices = (0..vertices.len() as u32).collect();
    Scene {
        vertices,
        indices,
        ..grid(640.0)
    }
}

/// A UV sphere (outward counter-clockwise faces).
fn sphere(c: Vec3, r: f32, rings: u32, seg: u32, slot: u32, material: u32, out: &mut Scene) {
    let base = out.vertices.len() as u32;
    for i in 0..=rings {
        let t = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=seg {
            let p = std::f32::consts::TAU * j as f32 / seg as f32;
            let n = Vec3::new(t.sin() * p.cos(), t.cos(), -t.sin() * p.sin());
            out.vertices.push(FrameVertex {
                position: (c + n * r).to_array(),
                slot,
                normal: n.to_array(),
                material,
                uv: [j as f32 / seg as f32, i as f32 / rings as f32],
                _pad: [0; 2],
            });
        }
    }
    let at = |i: u32, j: u32| base + i * (seg + 1) + j;
    for i in 0..rings {
        for j in 0..seg {
            let (a, b, cc, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if i > 0 {
                out.indices.extend([a, b, d]);
            }
            if i + 1 < rings {
                out.indices.extend([b, cc, d]);
            }
        }
    }
}

/// A crowd stand-in: 40 x 25 bodies (spheres of 960 triangles) on a ground, perspective camera.
fn crowd() -> Scene {
    let tex = Texture {
        width: 64,
        height: 64,
        rgba8: (0..64 * 64)
            .flat_map(|i| {
                let (x, y) = (i % 64, i / 64);
                [(x * 4) as u8, (y * 4) as u8, 128, 255]
            })
            .collect(),
        wrap_u: WrapMode::Repeat,
        wrap_v: WrapMode::Repeat,
    };
    let mut s = Scene {
        vertices: vec![],
        indices: vec![],
        materials: vec![
            material([0.8, 0.5, 0.4, 1.0], -1),
            material([1.0, 1.0, 1.0, 1.0], 0),
        ],
        textures: vec![tex],
        tints: vec![],
        view_proj: Mat4::IDENTITY,
        ground: Some(GroundMesh::around_camera(
            Vec3::new(0.0, 6.0, 0.0),
            &Ground::default(),
        )),
    };
    let mut slot = 0;
    for row in 0..25 {
        for col in 0..40 {
            let c = Vec3::new(col as f32 * 1.5 - 30.0, 0.9 - 6.0, -5.0 - row as f32 * 2.0);
            sphere(c, 0.9, 20, 26, slot, slot % 2, &mut s);
            s.tints
                .push([1.0, 0.8 + 0.01 * (slot % 20) as f32, 0.9, 1.0]);
            slot += 1;
        }
    }
    let f = 1.0 / 30f32.to_radians().tan();
    let (n, z) = (0.1f32, 500.0f32);
    let r = 1.0 / (n - z);
    let proj = Mat4::from_cols(
        Vec4::new(f * H as f32 / W as f32, 0.0, 0.0, 0.0),
        Vec4::new(0.0, f, 0.0, 0.0),
        Vec4::new(0.0, 0.0, z * r, -1.0),
        Vec4::new(0.0, 0.0, n * z * r, 0.0),
    );
    let d = Vec3::new(0.0, -0.35, -1.0).normalize();
    let sx = d.cross(Vec3::Y).normalize();
    let u = sx.cross(d);
    let view = Mat4::from_cols(
        Vec4::new(sx.x, u.x, -d.x, 0.0),
        Vec4::new(sx.y, u.y, -d.y, 0.0),
        Vec4::new(sx.z, u.z, -d.z, 0.0),
        Vec4::W,
    );
    s.view_proj = proj * view;
    s
}

fn run(r: &mut Rasterizer, t: &mut RenderTarget, s: &Scene) -> RasterStats {
    t.clear_to(&Lighting::default());
    r.draw(t, &s.input()).expect("draw")
}

fn bench(c: &mut Criterion) {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let threads = rayon::current_num_threads();
    let mut r = Rasterizer::new();
    let mut t = RenderTarget::new(W, H).unwrap();

    let scenes = [
        ("small_triangles", grid(2.0)),
        ("large_triangles", large(64)),
        ("crowd_spheres", crowd()),
    ];
    for (name, scene) in &scenes {
        let stats = run(&mut r, &mut t, scene);
        eprintln!(
            "{name}: {} triangles, {} drawn, {} fragments, {} covered pixels",
            stats.triangles, stats.drawn, stats.fragments, stats.covered_pixels
        );
        let mut g = c.benchmark_group(format!("raster/{name}/triangles"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(stats.triangles));
        g.bench_function(BenchmarkId::new("threads", threads), |b| {
            b.iter(|| black_box(run(&mut r, &mut t, scene)))
        });
        g.bench_function(BenchmarkId::new("threads", 1), |b| {
            b.iter(|| one.install(|| black_box(run(&mut r, &mut t, scene))))
        });
        g.finish();
        let mut g = c.benchmark_group(format!("raster/{name}/fragments"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(stats.fragments));
        g.bench_function(BenchmarkId::new("threads", threads), |b| {
            b.iter(|| black_box(run(&mut r, &mut t, scene)))
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
