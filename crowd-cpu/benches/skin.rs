//! CPU skinning throughput (position and normal, 4 influences), LBS and DQS:
//! - `skin_100k_1core`: 100k vertices, on the calling thread only, with a copy peer on one core;
//! - `skin_2m_2cores`: 2M vertices (far beyond L2) on a two-thread rayon pool, against a plain
//!   parallel copy of the same bytes (read each 64-byte pool vertex, write each 48-byte frame vertex)
//!   measured in the same run: the bound the machine's memory bandwidth sets for this traffic; and
//!   the same copy with non-temporal stores (`copy_streaming`), the bound for streaming stores,
//!   which `skin_frame` uses for a frame this large (`Stores::Streaming`), so that the skinning
//!   is also compared with a copy that, like it, does not read the lines it writes.
//!
//! Before criterion's groups, a best-of-N table is printed (the fastest of N runs of each workload,
//! interleaved): on a shared machine whose other tenants take most of the CPU, the best run is the
//! closest to what the code does on an idle one, and the interleaving keeps the ratios to the copy
//! peer fair. Criterion's means are printed after it.
//!
//! Run: `cargo bench -p crowd-cpu --bench skin`. Figures go to crowd-cpu/SKINNING.md.

use criterion::{criterion_group, Criterion, Throughput};
use crowd_core::frame::FrameVertex;
use crowd_core::pool::PaletteMatrix;
use crowd_core::pool::PoolVertex;
use crowd_cpu::skin::{
    blend_dq_palette, blend_linear_palette, blend_linear_palette_portable, skin_frame,
    skin_frame_stores, skin_range_stores, skin_range_with, DqJoint, Kernel, Palette, Placement,
    SkinJob, Stores,
};
use glam::{Affine3A, Quat, Vec3};
use rayon::prelude::*;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Joints of the skinning palettes: `CROWD_SKIN_JOINTS` (1 to 65,535), else 32. The AVX-512 table
/// kernels take 16, 32 or 64 joints' tables; past 64 the gather kernel runs.
fn joints() -> usize {
    std::env::var("CROWD_SKIN_JOINTS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|j| (1..=65_535).contains(j))
        .unwrap_or(32)
}
const SMALL: usize = 100_000;
const LARGE: usize = 2_000_000;
/// Vertices per job in the large case: instance-sized ranges, as a frame has them.
const PER_JOB: usize = 2500;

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

/// Random vertices with four non-zero influences each, among [`joints`] joints.
fn vertices(n: usize) -> Vec<PoolVertex> {
    let mut g = Lcg(7);
    let joints = joints();
    (0..n)
        .map(|_| {
            let p = [g.f() * 2.0 - 1.0, g.f() * 2.0, g.f() * 2.0 - 1.0];
            let nrm = Vec3::new(g.f() - 0.5, g.f() - 0.5, g.f() - 0.5).normalize_or(Vec3::Y);
            let j: [u32; 4] = [0; 4].map(|_| (g.f() * joints as f32) as u32 % joints as u32);
            let mut w = [g.f() + 0.5, g.f() + 0.01, g.f() + 0.01, g.f() * 0.5 + 0.01];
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

/// Random rigid joints with a uniform scale, as an LBS and a DQS palette.
fn palettes() -> (Vec<Affine3A>, Vec<DqJoint>, Option<f32>) {
    let mut g = Lcg(11);
    let lin: Vec<Affine3A> = (0..joints())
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

/// The copy peer: the same bytes read and written, no maths.
fn copy(src: &[PoolVertex], dst: &mut [FrameVertex]) {
    for (v, o) in src.iter().zip(dst.iter_mut()) {
        *o = FrameVertex {
            position: v.position,
            slot: v.flags,
            normal: v.normal,
            material: v.material,
            uv: v.uv,
            _pad: v.joints,
        };
    }
    black_box(dst);
}

/// The copy peer with non-temporal stores (what [`Stores::Streaming`] does): the bound for the
/// bytes read and written when the written lines are not read first. x86-64 only (SSE2); elsewhere
/// the plain copy.
fn copy_streaming(src: &[PoolVertex], dst: &mut [FrameVertex]) {
    #[cfg(target_arch = "x86_64")]
    if (dst.as_ptr() as usize) % 16 == 0 {
        use std::arch::x86_64::*;
        for (v, o) in src.iter().zip(dst.iter_mut()) {
            let s = v as *const PoolVertex as *const __m128i;
            let d = o as *mut FrameVertex as *mut __m128i;
            // SAFETY: SSE2 is x86-64's baseline; `o` is 16-byte aligned (48-byte vertices from a
            // 16-byte aligned start), and both pointers cover whole vertices.
            unsafe {
                let (a, b) = (_mm_loadu_si128(s), _mm_loadu_si128(s.add(1)));
                // uv and the joint words stand in for uv and padding: the same bytes moved.
                let c = _mm_loadu_si128(s.add(2));
                _mm_stream_si128(d, a);
                _mm_stream_si128(d.add(1), b);
                _mm_stream_si128(d.add(2), c);
            }
        }
        // SAFETY: as above.
        unsafe { _mm_sfence() };
        black_box(dst);
        return;
    }
    copy(src, dst)
}

fn jobs<'a>(src: &'a [PoolVertex], palette: Palette<'a>) -> Vec<SkinJob<'a>> {
    (0..src.len() / PER_JOB)
        .map(|k| SkinJob {
            vertices: &src[k * PER_JOB..(k + 1) * PER_JOB],
            palette,
            out_offset: k * PER_JOB,
            slot: k as u32,
        })
        .collect()
}

/// The copy peers' parallel loop: `copy` over `src` into `dst` in [`CHUNK`]-sized pieces on `pool`,
/// as `skin_frame` splits its work.
///
/// [`CHUNK`]: crowd_cpu::skin::CHUNK
fn par_copy(
    pool: &rayon::ThreadPool,
    src: &[PoolVertex],
    dst: &mut [FrameVertex],
    copy: fn(&[PoolVertex], &mut [FrameVertex]),
) {
    pool.install(|| {
        src.par_chunks(crowd_cpu::skin::CHUNK)
            .zip(dst.par_chunks_mut(crowd_cpu::skin::CHUNK))
            .for_each(|(s, d)| copy(s, d))
    })
}

fn two_threads() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a two-thread pool")
}

/// Best of `runs` interleaved runs of each workload, as throughput.
fn best_of(runs: usize, work: &mut [(&str, &mut dyn FnMut())]) -> Vec<f64> {
    let mut best = vec![f64::MAX; work.len()];
    for _ in 0..runs {
        for (k, (_, f)) in work.iter_mut().enumerate() {
            let t = Instant::now();
            f();
            best[k] = best[k].min(t.elapsed().as_secs_f64());
        }
    }
    best
}

/// The core's clock while this runs, in GHz: a chain of dependent 64-bit multiplies (3 cycles
/// each on every x86-64 since 2006) timed by the wall clock, the fastest of 200 runs of 2 ms. This guest has no cycle counter
/// (`perf stat -e cycles` reports it unsupported), and its TSC runs at a fixed rate, not the core's.
/// Not x86-64: none.
fn core_ghz() -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        const STEPS: u64 = 1_000_000;
        // Many short runs, the fastest kept: on a busy box most runs are interrupted.
        let mut best = f64::MAX;
        for _ in 0..200 {
            let t = Instant::now();
            let mut x: u64 = 3;
            // SAFETY: register-only arithmetic.
            unsafe {
                std::arch::asm!(
                    "2:",
                    "imul {x}, {x}",
                    "imul {x}, {x}",
                    "sub {i}, 1",
                    "jnz 2b",
                    x = inout(reg) x,
                    i = inout(reg) STEPS => _,
                    options(nomem, nostack),
                );
            }
            black_box(x);
            best = best.min(t.elapsed().as_secs_f64());
        }
        Some((STEPS * 2 * 3) as f64 / best / 1e9)
    }
    #[cfg(not(target_arch = "x86_64"))]
    None
}

/// The load average (Linux), for the record next to the figures.
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".to_string())
}

/// A frame of `jobs` skinned with a chosen kernel and stores: `skin_frame_stores`'s loop (rayon
/// over jobs, then chunks of `CHUNK`), for peers that `skin_frame` (always the best kernel) does
/// not reach. The jobs are the bench's: contiguous, `PER_JOB` vertices each.
fn frame_with(
    pool: &rayon::ThreadPool,
    jobs: &[SkinJob<'_>],
    out: &mut [FrameVertex],
    kernel: Kernel,
    stores: Stores,
) {
    let chunk = crowd_cpu::skin::CHUNK;
    pool.install(|| {
        jobs.par_iter()
            .zip(out.par_chunks_mut(PER_JOB))
            .for_each(|(job, dst)| {
                job.vertices
                    .par_chunks(chunk)
                    .zip(dst.par_chunks_mut(chunk))
                    .for_each(|(s, d)| {
                        skin_range_stores(kernel, stores, s, d, job.palette, job.slot)
                    })
            })
    })
}

fn table() {
    let (lin, dq, u) = palettes();
    let lin_p = Palette::Linear(&lin);
    let dq_p = Palette::DualQuat {
        joints: &dq,
        uniform_scale: u,
    };
    let ghz = core_ghz();
    println!(
        "best-of table (kernel {:?}; {} joints; load average {}; core clock {})",
        Kernel::best(),
        joints(),
        load_average(),
        ghz.map_or("unknown".to_string(), |g| format!("{g:.2} GHz"))
    );
    println!(
        "| case | workload | best run | M vertices/s | cycles/vertex | GB/s moved | vs copy | vs streaming copy |"
    );
    println!("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    let bytes = (std::mem::size_of::<PoolVertex>() + std::mem::size_of::<FrameVertex>()) as f64;
    // `best[0]` is the plain copy; `stream`, where measured, the index of the streaming copy.
    // Cycles per vertex at the core clock measured above, per core doing the work.
    let print =
        |case: &str, names: &[&str], n: usize, cores: f64, best: &[f64], stream: Option<usize>| {
            for (name, t) in names.iter().zip(best) {
                let vs_stream =
                    stream.map_or("-".to_string(), |k| format!("{:.0}%", 100.0 * best[k] / t));
                let cycles = ghz.map_or("-".to_string(), |g| {
                    format!("{:.1}", t * g * 1e9 * cores / n as f64)
                });
                println!(
                "| {case} | {name} | {:.3} ms | {:.1} | {cycles} | {:.2} | {:.0}% | {vs_stream} |",
                t * 1e3,
                n as f64 / t / 1e6,
                n as f64 * bytes / t / 1e9,
                100.0 * best[0] / t
            );
            }
        };
    let has = |k: Kernel| Kernel::best() != k && k.available();
    // One core: 100k vertices (the case: 11 MB, in this box's L3 but not its L2) and
    // 4,000 (in L1/L2: the kernels' own speed). Peers: the kernels `Kernel::best()` replaced.
    for (n, runs, case) in [(SMALL, 200, "100k, 1 core"), (4000, 3000, "4k, 1 core")] {
        let src = vertices(n);
        let mut out = vec![FrameVertex::default(); n];
        let out = std::cell::RefCell::new(&mut out[..]);
        let run = |k: Kernel, p: Palette<'_>| skin_range_with(k, &src, &mut out.borrow_mut(), p, 0);
        let mut c = || copy(&src, &mut out.borrow_mut());
        let mut l = || run(Kernel::best(), lin_p);
        let mut d = || run(Kernel::best(), dq_p);
        let mut lg = || run(Kernel::Avx512Gather, lin_p);
        let mut l2 = || run(Kernel::Avx2, lin_p);
        let mut d2 = || run(Kernel::Avx2, dq_p);
        let mut lp = || run(Kernel::Portable, lin_p);
        let mut w: Vec<(&str, &mut dyn FnMut())> = vec![("copy", &mut c), ("lbs", &mut l)];
        if has(Kernel::Avx512Gather) {
            w.push(("lbs, AVX-512 gather kernel", &mut lg));
        }
        if has(Kernel::Avx2) {
            w.push(("lbs, AVX2 kernel", &mut l2));
        }
        w.push(("dqs", &mut d));
        if has(Kernel::Avx2) {
            w.push(("dqs, AVX2 kernel", &mut d2));
        }
        w.push(("lbs, portable kernel", &mut lp));
        let names: Vec<&str> = w.iter().map(|x| x.0).collect();
        let best = best_of(runs, &mut w);
        print(case, &names, n, 1.0, &best, None);
    }
    {
        let base = vertices(PER_JOB);
        let src: Vec<PoolVertex> = (0..LARGE).map(|i| base[i % PER_JOB]).collect();
        let mut out = vec![FrameVertex::default(); LARGE];
        let out = std::cell::RefCell::new(&mut out[..]);
        let pool = two_threads();
        let (lj, dj) = (jobs(&src, lin_p), jobs(&src, dq_p));
        let mut c = || par_copy(&pool, &src, &mut out.borrow_mut(), copy);
        let framed = |jobs: &[SkinJob<'_>]| {
            let mut o = out.borrow_mut();
            let o: &mut [FrameVertex] = &mut o;
            pool.install(|| skin_frame(jobs, o).unwrap())
        };
        let mut l = || framed(&lj);
        let mut d = || framed(&dj);
        let mut cs = || par_copy(&pool, &src, &mut out.borrow_mut(), copy_streaming);
        let cached = |jobs: &[SkinJob<'_>]| {
            let mut o = out.borrow_mut();
            let o: &mut [FrameVertex] = &mut o;
            pool.install(|| skin_frame_stores(jobs, o, Stores::Cached).unwrap())
        };
        let mut lc = || cached(&lj);
        let mut dc = || cached(&dj);
        let with = |jobs: &[SkinJob<'_>], k: Kernel| {
            frame_with(&pool, jobs, &mut out.borrow_mut(), k, Stores::Streaming)
        };
        let mut lg = || with(&lj, Kernel::Avx512Gather);
        let mut d2 = || with(&dj, Kernel::Avx2);
        let mut w: Vec<(&str, &mut dyn FnMut())> = vec![
            ("copy", &mut c),
            ("copy, streaming stores", &mut cs),
            ("lbs (skin_frame: streaming stores)", &mut l),
            ("dqs (skin_frame: streaming stores)", &mut d),
            ("lbs, cached stores", &mut lc),
            ("dqs, cached stores", &mut dc),
        ];
        if has(Kernel::Avx512Gather) {
            w.push(("lbs, AVX-512 gather kernel, streaming", &mut lg));
        }
        if has(Kernel::Avx2) {
            w.push(("dqs, AVX2 kernel, streaming", &mut d2));
        }
        let names: Vec<&str> = w.iter().map(|x| x.0).collect();
        let best = best_of(30, &mut w);
        print("2M, 2 cores", &names, LARGE, 2.0, &best, Some(1));
    }
    palette_table();
    println!("load average after: {}", load_average());
}

/// Palette posing (`blend_linear_palette`, per instance and frame, what `pose_palette` calls for
/// LBS): 2,000 instances of 24 joints (the fox's count), two frames blended and placed, against the
/// portable glam path (same bits), interleaved, best of 200.
fn palette_table() {
    const INSTANCES: usize = 2000;
    const JOINTS: usize = 24;
    let mut g = Lcg(5);
    let frames: Vec<PaletteMatrix> = (0..2 * JOINTS)
        .map(|_| {
            let m = glam::Mat4::from_scale_rotation_translation(
                Vec3::splat(1.0 + g.f()),
                Quat::from_scaled_axis(Vec3::new(g.f(), g.f(), g.f())),
                Vec3::new(g.f(), g.f(), g.f()),
            );
            PaletteMatrix::from_mat4(&m)
        })
        .collect();
    let (a, b) = frames.split_at(JOINTS);
    let places: Vec<(f32, Placement)> = (0..INSTANCES)
        .map(|i| {
            let p = Placement::new(
                glam::DVec3::new(i as f64, 0.0, 2.0 * i as f64),
                g.f() * 6.0,
                1.0,
                glam::DVec3::new(3.0, 1.7, -4.0),
            );
            (g.f(), p)
        })
        .collect();
    let mut out = Vec::with_capacity(JOINTS);
    let out = std::cell::RefCell::new(&mut out);
    let mut fast = || {
        for (w, p) in &places {
            blend_linear_palette(a, b, *w, p, &mut out.borrow_mut());
            black_box(&out);
        }
    };
    let mut portable = || {
        for (w, p) in &places {
            blend_linear_palette_portable(a, b, *w, p, &mut out.borrow_mut());
            black_box(&out);
        }
    };
    let mut w: Vec<(&str, &mut dyn FnMut())> = vec![
        ("portable", &mut portable),
        ("blend_linear_palette", &mut fast),
    ];
    let best = best_of(200, &mut w);
    for ((name, _), t) in w.iter().zip(&best) {
        println!(
            "| palette, {INSTANCES} instances x {JOINTS} joints, 1 core | {name} | {:.3} ms | {:.1} ns/joint | {:.0}% of portable's time |",
            t * 1e3,
            t * 1e9 / (INSTANCES * JOINTS) as f64,
            100.0 * t / best[0]
        );
    }
}

fn one_core(c: &mut Criterion) {
    let verts = vertices(SMALL);
    let (lin, dq, u) = palettes();
    let mut out = vec![FrameVertex::default(); SMALL];
    let mut g = c.benchmark_group("skin_100k_1core");
    g.throughput(Throughput::Elements(SMALL as u64));
    g.bench_function("copy", |b| b.iter(|| copy(black_box(&verts), &mut out)));
    g.bench_function("lbs", |b| {
        b.iter(|| {
            skin_range_with(
                Kernel::best(),
                black_box(&verts),
                &mut out,
                Palette::Linear(&lin),
                0,
            )
        })
    });
    g.bench_function("dqs", |b| {
        b.iter(|| {
            skin_range_with(
                Kernel::best(),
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
}

fn two_cores(c: &mut Criterion) {
    let base = vertices(PER_JOB);
    let (lin, dq, u) = palettes();
    let src: Vec<PoolVertex> = (0..LARGE).map(|i| base[i % PER_JOB]).collect();
    let mut out = vec![FrameVertex::default(); LARGE];
    let lin_jobs = jobs(&src, Palette::Linear(&lin));
    let dq_jobs = jobs(
        &src,
        Palette::DualQuat {
            joints: &dq,
            uniform_scale: u,
        },
    );
    let pool = two_threads();
    let bytes = LARGE * (std::mem::size_of::<PoolVertex>() + std::mem::size_of::<FrameVertex>());
    let mut g = c.benchmark_group("skin_2m_2cores");
    g.throughput(Throughput::Bytes(bytes as u64));
    g.bench_function("copy", |b| b.iter(|| par_copy(&pool, &src, &mut out, copy)));
    g.bench_function("copy_streaming", |b| {
        b.iter(|| par_copy(&pool, &src, &mut out, copy_streaming))
    });
    g.bench_function("lbs", |b| {
        b.iter(|| pool.install(|| skin_frame(black_box(&lin_jobs), &mut out).unwrap()))
    });
    g.bench_function("dqs", |b| {
        b.iter(|| pool.install(|| skin_frame(black_box(&dq_jobs), &mut out).unwrap()))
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

fn main() {
    // `cargo test --benches` runs this binary with `--bench` absent: keep that quick.
    if std::env::args().any(|a| a == "--bench") {
        table();
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
