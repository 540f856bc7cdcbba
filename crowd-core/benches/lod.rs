//! LOD speed (issue 3, "Speed, measured"): building the collapse order (and apart, the error bound)
//! against one `meshopt::simplify` to 2% of the same welded mesh; extracting the 10% and 100% levels
//! against a plain copy of the same number of bytes. `cargo bench -p crowd-core --bench lod`.
//! Under `cargo test` (no `--bench`) every case runs once, on spot.obj only, to keep CI fast.

use criterion::Criterion;
use crowd_core::lod::{self, builder, cost, topology::Welded, LodOptions};
use std::hint::black_box;

fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    let mut c = Criterion::default().sample_size(10).configure_from_args();
    let names: &[&str] = if bench {
        &["stanford-bunny.obj", "CesiumMan.glb", "Fox.glb", "spot.obj"]
    } else {
        &["spot.obj"]
    };
    for name in names {
        let Some(dir) = crowd_core::assets::fixtures_dir() else {
            eprintln!("SKIPPED: fixtures not found");
            return;
        };
        let ch = match crowd_core::import::load(&dir.join(name)) {
            Ok(ch) => ch,
            Err(e) => {
                eprintln!("SKIPPED {name}: {e}");
                continue;
            }
        };
        let m = &ch.mesh;
        let options = LodOptions::default();
        let w = Welded::new(m, name).unwrap();
        let flat: Vec<u32> = w.faces.iter().flatten().copied().collect();
        let bytes: &[u8] = bytemuck::cast_slice(&w.positions);
        let adapter = meshopt::VertexDataAdapter::new(bytes, 12, 0).unwrap();
        let mut g = c.benchmark_group(format!("lod/{name}"));
        g.bench_function("meshopt simplify to 2%", |b| {
            b.iter(|| {
                meshopt::simplify(
                    black_box(&flat),
                    &adapter,
                    flat.len() / 50,
                    1.0,
                    meshopt::SimplifyOptions::empty(),
                    None,
                )
            })
        });
        g.bench_function("collapse order (weld + heap)", |b| {
            b.iter(|| {
                let w = Welded::new(black_box(m), name).unwrap();
                builder::order(m, &w, Box::new(cost::QuadricCost::new(&w)), &options)
            })
        });
        let order = builder::order(m, &w, Box::new(cost::QuadricCost::new(&w)), &options);
        let pairs: Vec<(u32, u32)> = order.steps.iter().map(|s| (s.group, s.onto)).collect();
        g.bench_function("error bound (replay)", |b| {
            b.iter(|| lod::bound::track(&w, &w.positions, black_box(&pairs)))
        });
        g.bench_function("whole build", |b| {
            b.iter(|| lod::build(black_box(m), &options).unwrap())
        });
        let l = lod::build(m, &options).unwrap();
        let total = l.triangles.len();
        let offered = l.offered_levels();
        let level_at = |ratio: f32| {
            offered
                .iter()
                .rev()
                .copied()
                .find(|&n| l.tri_count[n as usize] as f32 <= ratio * total as f32)
                .unwrap_or(0)
        };
        let mut out = Vec::with_capacity(total);
        let mut copy: Vec<[u32; 3]> = vec![[0; 3]; total];
        l.extract(0, &mut out); // builds the snapshots
        eprintln!(
            "{name}: snapshots at {:?}, {} bytes (triangle table {} bytes)",
            l.extract_index.get(&l).levels(),
            l.extract_index.get(&l).bytes(),
            total * 12
        );
        for ratio in [0.1f32, 1.0] {
            let n = level_at(ratio);
            let t = l.tri_count[n as usize] as usize;
            eprintln!(
                "{name}: level {n} ({t} triangles): (snapshot, copied, writes) = {:?}",
                l.extract_index.get(&l).work(&l, n)
            );
            g.bench_function(format!("extract {}%", ratio * 100.0), |b| {
                b.iter(|| l.extract(black_box(n), &mut out))
            });
            g.bench_function(format!("extract {}% (plain walk)", ratio * 100.0), |b| {
                b.iter(|| l.extract_walk(black_box(n), &mut out))
            });
            g.bench_function(format!("copy {}% (same bytes)", ratio * 100.0), |b| {
                b.iter(|| copy[..t].copy_from_slice(black_box(&l.triangles[..t])))
            });
        }
        // The worst case near 10%: the level just above the next snapshot below it (the longest fix
        // list), for several snapshot spacings (memory against speed).
        let n10 = level_at(0.1);
        for r in [0.5f32, 0.75, 0.9, 0.95] {
            let index = lod::extract::ExtractIndex::new(&l, r);
            let levels = index.levels();
            let k = levels.partition_point(|&x| x >= n10).max(1) - 1;
            let below = levels.get(k + 1).copied().unwrap_or(0);
            let worst = offered.iter().copied().find(|&x| x > below).unwrap_or(n10);
            let t = l.tri_count[worst as usize] as usize;
            eprintln!(
                "{name}: ratio {r}: {} snapshots, {} bytes; worst level near 10%: {worst} ({t} triangles), (snapshot, copied, writes) = {:?}",
                levels.len(),
                index.bytes(),
                index.work(&l, worst)
            );
            g.bench_function(format!("extract worst near 10%, snapshots {r}"), |b| {
                b.iter(|| index.extract(&l, black_box(worst), &mut out))
            });
            g.bench_function(
                format!("copy worst near 10%, snapshots {r} (same bytes)"),
                |b| b.iter(|| copy[..t].copy_from_slice(black_box(&l.triangles[..t]))),
            );
        }
        g.finish();
    }
    c.final_summary();
}
