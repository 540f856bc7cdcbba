//! CPU skinning throughput (position and normal, 4 influences), LBS and DQS:
//! - `skin_100k_1core`: 100k vertices (in cache), on the calling thread only;
//! - `skin_2m_2cores`: 2M vertices (far beyond L2) on the rayon pool, against a plain parallel copy
//!   of the same bytes (read each 64-byte pool vertex, write each 48-byte frame vertex) measured in
//!   the same run: the machine's memory-bandwidth bound for this traffic.
//!
//! Run: `cargo bench -p crowd-cpu --bench skin`. Figures go to crowd-cpu/SKINNING.md.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use crowd_core::frame::FrameVertex;
use crowd_core::pool::PoolVertex;
use crowd_cpu::skin::{
    blend_dq_palette, skin_frame, skin_range, DqJoint, Palette, Placement, SkinJob,
};
use glam::{Affine3A, Quat, Vec3};
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Duration;

const JOINTS: usize = 32;

struct Lcg(u64);
impl Lcg {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn vertices(n: usize) -> Vec<PoolVertex> {
    let mut g = Lcg(7);
    (0..n)
        .map(|_| {
            let p = [g.f() * 2.0 - 1.0, g.f() * 2.0, g.f() * 2.0 - 1.0];
            let nrm = Vec3::new(g.f() - 0.5, g.f() - 0.5, g.f() - 0.5).normalize_or(Vec3::Y);
            let j: [u32; 4] = [0; 4].map(|_| (g.f() * JOINTS as f32) as u32 % JOINTS as u32);
            let mut w = [g.f() + 0.5, g.f(), g.f(), g.f() * 0.5];
            w.sort_by(|a, b| b.total_cmp(a));
            let s: f32 = w.iter().sum();
            PoolVertex {
                position: p,
                material: 0,
                normal: nrm.to_array(),
                flags: 0,
                uv: [g.f(), g.f()],
                joints: [j[0] | j[1] << 16, j[2] | j[3] << 16],
                weights: w.map(|x| x / s),
            }
        })
        .collect()
}

fn palettes() -> (Vec<Affine3A>, Vec<DqJoint>, Option<f32>) {
    let mut g = Lcg(11);
    let lin: Vec<Affine3A> = (0..JOINTS)
        .map(|_| {
            let q = Quat::from_scaled_axis(Vec3::new(g.f(), g.f(), g.f()) * 2.0 - 1.0);
            Affine3A::from_scale_rotation_translation(
                Vec3::splat(1.3),
                q,
                Vec3::new(g.f(), g.f(), g.f()),
            )
        })
        .collect();
    let dqs: Vec<_> = lin
        .iter()
        .map(|a| crowd_core::anim::dq::decompose(&glam::Mat4::from(*a)))
        .collect();
    let mut dq = vec![];
    let u = blend_dq_palette(&dqs, &dqs, 0.0, &Placement::IDENTITY, &mut dq);
    (lin, dq, u)
}

fn one_core(c: &mut Criterion) {
    let n = 100_000;
    let verts = vertices(n);
    let (lin, dq, u) = palettes();
    let mut out = vec![FrameVertex::default(); n];
    let mut g = c.benchmark_group("skin_100k_1core");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("lbs", |b| {
        b.iter(|| skin_range(black_box(&verts), &mut out, Palette::Linear(&lin), 0))
    });
    g.bench_function("dqs", |b| {
        b.iter(|| {
            skin_range(
                black_box(&verts),
                &mut out,
                Palette::DualQuat {
                    joints: &dq,
                    uniform_scale: u,
                },
                0,
            )
        })
    });
    g.finish();
    println!(
        "wide SIMD build in use: {}",
        crowd_cpu::skin::uses_wide_simd()
    );
}

fn two_cores(c: &mut Criterion) {
    let n = 2_000_000;
    // Instance-sized ranges, as a frame has them.
    let per = 2500;
    let verts = vertices(per);
    let (lin, dq, u) = palettes();
    let src: Vec<PoolVertex> = (0..n).map(|i| verts[i % per]).collect();
    let mut out = vec![FrameVertex::default(); n];
    fn jobs<'a>(src: &'a [PoolVertex], per: usize, palette: Palette<'a>) -> Vec<SkinJob<'a>> {
        (0..src.len() / per)
            .map(|k| SkinJob {
                vertices: &src[k * per..(k + 1) * per],
                palette,
                out_offset: k * per,
                slot: k as u32,
            })
            .collect()
    }
    let lin_jobs = jobs(&src, per, Palette::Linear(&lin));
    let dq_jobs = jobs(
        &src,
        per,
        Palette::DualQuat {
            joints: &dq,
            uniform_scale: u,
        },
    );
    let bytes = n * (std::mem::size_of::<PoolVertex>() + std::mem::size_of::<FrameVertex>());
    let mut g = c.benchmark_group("skin_2m_2cores");
    g.throughput(Throughput::Bytes(bytes as u64));
    g.bench_function("copy", |b| {
        b.iter(|| {
            src.par_chunks(crowd_cpu::skin::CHUNK)
                .zip(out.par_chunks_mut(crowd_cpu::skin::CHUNK))
                .for_each(|(s, d)| {
                    for (v, o) in s.iter().zip(d.iter_mut()) {
                        *o = FrameVertex {
                            position: v.position,
                            slot: v.flags,
                            normal: v.normal,
                            material: v.material,
                            uv: v.uv,
                            _pad: v.joints,
                        };
                    }
                    black_box(&d);
                })
        })
    });
    g.bench_function("lbs", |b| {
        b.iter(|| skin_frame(black_box(&lin_jobs), &mut out).unwrap())
    });
    g.bench_function("dqs", |b| {
        b.iter(|| skin_frame(black_box(&dq_jobs), &mut out).unwrap())
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
}

criterion_group! { name = benches; config = config(); targets = one_core, two_cores }
criterion_main!(benches);
