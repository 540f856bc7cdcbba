//! Quality side by side with meshoptimizer (issue 3, "Accuracy, measured"): the measured symmetric
//! Hausdorff distance of our levels and of `meshopt::simplify` on the same welded mesh, at the same
//! triangle counts, relative to the bounding-box diagonal; for skinned characters also the worst over
//! skinned poses. Prints a table; slow, so ignored by default:
//! `cargo test --release -p crowd-core --test lod_quality -- --ignored --nocapture`.

use crowd_core::lod::options::{PassOptions, Schedule};
use crowd_core::lod::{self, measure, topology::Welded, CostKind, LodMesh, LodOptions};
use glam::Vec3;

const RATIOS: [f32; 5] = [0.5, 0.25, 0.1, 0.05, 0.02];

fn level_at_most(lod: &LodMesh, triangles: usize) -> u32 {
    let levels = lod.offered_levels();
    levels
        .iter()
        .rev()
        .copied()
        .find(|&n| lod.tri_count[n as usize] as usize <= triangles)
        .unwrap_or(levels[0])
}

fn hd(a: (&[Vec3], &[[u32; 3]]), b: (&[Vec3], &[[u32; 3]]), samples: usize) -> f32 {
    hd_seeded(a, b, samples, 0x0005_eeda)
}

/// [`hd`] with the samples drawn from `seed` ([`measure::hausdorff`]'s seed gives [`hd`]).
fn hd_seeded(
    a: (&[Vec3], &[[u32; 3]]),
    b: (&[Vec3], &[[u32; 3]]),
    samples: usize,
    seed: u64,
) -> f32 {
    measure::hausdorff_seeded(
        measure::Surface {
            positions: a.0,
            triangles: a.1,
        },
        measure::Surface {
            positions: b.0,
            triangles: b.1,
        },
        samples,
        seed,
    )
}

/// Samples per surface for the measured error: `LOD_SAMPLES`, 100,000 by default.
fn samples() -> usize {
    env_number("LOD_SAMPLES").unwrap_or(100_000)
}

/// The fixtures compared: `LOD_MESHES` (comma-separated), the four of the issue by default.
fn meshes() -> String {
    std::env::var("LOD_MESHES")
        .unwrap_or("spot.obj,stanford-bunny.obj,CesiumMan.glb,Fox.glb".into())
}

/// A fixture as the comparisons use it: the character, its welded mesh (what meshopt is given),
/// the welded faces flattened, and the bounding-box diagonal the errors are relative to.
struct Fixture {
    c: crowd_core::character::Character,
    w: Welded,
    flat: Vec<u32>,
    diag: f32,
}

impl Fixture {
    fn load(path: &std::path::Path, name: &str) -> Fixture {
        let c = crowd_core::import::load(path).unwrap();
        let w = Welded::new(&c.mesh, name).unwrap();
        let flat = w.faces.iter().flatten().copied().collect();
        let diag = measure::diagonal(measure::Surface {
            positions: &c.mesh.positions,
            triangles: &c.mesh.triangles,
        });
        Fixture { c, w, flat, diag }
    }
}

impl Fixture {
    /// Fixture `name` from the shared assets (None, said loudly, where they are missing), as
    /// [`Fixture::maybe_unseamed`] gives it.
    fn for_test(name: &str) -> Option<Fixture> {
        let path = crowd_core::assets::fixture_for_test(name)?;
        Some(Fixture::load(&path, name).maybe_unseamed())
    }

    /// The fixture with `LOD_UNSEAMED=1`: its welded mesh made the source mesh (one vertex per
    /// surface point, the attributes of the point's first member, no seams), so that our builder is
    /// given exactly what meshoptimizer is given and no seam rule applies; without it, unchanged.
    fn maybe_unseamed(self) -> Fixture {
        if std::env::var_os("LOD_UNSEAMED").is_none() {
            return self;
        }
        let (m, w) = (&self.c.mesh, &self.w);
        let first: Vec<usize> = (0..w.group_count() as u32)
            .map(|g| w.members.row(g)[0] as usize)
            .collect();
        let mesh = crowd_core::mesh::SourceMesh {
            positions: w.positions.clone(),
            normals: first.iter().map(|&i| m.normals[i]).collect(),
            uvs: first.iter().map(|&i| m.uvs[i]).collect(),
            joints: first.iter().map(|&i| m.joints[i]).collect(),
            weights: first.iter().map(|&i| m.weights[i]).collect(),
            triangles: w.faces.clone(),
            vertex_materials: first.iter().map(|&i| m.vertex_materials[i]).collect(),
            source_index: first.iter().map(|&i| m.source_index[i]).collect(),
            seams: crowd_core::mesh::SeamTable::identity(first.len()),
            flat_shaded: m.flat_shaded,
            has_uvs: m.has_uvs,
        };
        let c = crowd_core::character::Character { mesh, ..self.c };
        let w = Welded::new(&c.mesh, "unseamed").unwrap();
        let flat = w.faces.iter().flatten().copied().collect();
        Fixture { c, w, flat, ..self }
    }

    /// The welded positions as meshopt reads them.
    fn adapter(&self) -> meshopt::VertexDataAdapter<'_> {
        meshopt::VertexDataAdapter::new(bytemuck::cast_slice(&self.w.positions), 12, 0).unwrap()
    }

    /// Pose `p` (positions per source vertex) at each welded point (its first member's).
    fn group_pose(&self, p: &[Vec3]) -> Vec<Vec3> {
        (0..self.w.group_count() as u32)
            .map(|g| p[self.w.members.row(g)[0] as usize])
            .collect()
    }

    /// The measured error, relative to the diagonal, of `l`'s largest level with at most `tris`
    /// triangles, the mesh in `positions` (per source vertex: the bind pose or a skinned one);
    /// and that level's triangle count.
    fn our_error(
        &self,
        l: &LodMesh,
        tris: usize,
        positions: &[Vec3],
        samples: usize,
    ) -> (usize, f32) {
        let (reordered, out) = our_level(l, tris, positions);
        let full = (positions, &self.c.mesh.triangles[..]);
        (out.len(), hd(full, (&reordered, &out), samples) / self.diag)
    }
}

/// `l`'s largest level with at most `tris` triangles as a surface: the positions (per source
/// vertex, bind pose or skinned) in the level's vertex order, and its triangles.
fn our_level(l: &LodMesh, tris: usize, positions: &[Vec3]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut out = Vec::new();
    l.extract(level_at_most(l, tris), &mut out);
    let reordered = l
        .vertex_order
        .iter()
        .map(|&i| positions[i as usize])
        .collect();
    (reordered, out)
}

/// The schedule from the environment: `LOD_SCHEDULE=passes` for meshoptimizer's passes
/// (`LOD_PASS_KEEP=f`: each pass aims at that fraction of its triangles, 0.5 to halve, 0 by
/// default; `LOD_PASS_EXACT=1`: an exact sort instead of the 12-bit one; `LOD_PASS_FACTOR`: the
/// error goal's factor, 1.5; `quick_compare`'s `LOD_PASS_AIM=1`: each ratio's own build aimed at
/// meshoptimizer's target), else greedy.
fn env_schedule() -> Schedule {
    let Some(s) = std::env::var("LOD_SCHEDULE").ok() else {
        return Schedule::Greedy;
    };
    match Schedule::parse(&s).expect("LOD_SCHEDULE: greedy or passes") {
        Schedule::Passes(_) => Schedule::Passes(PassOptions {
            keep: env_number("LOD_PASS_KEEP").unwrap_or(PassOptions::default().keep),
            coarse_sort: std::env::var_os("LOD_PASS_EXACT").is_none(),
            goal_factor: env_number("LOD_PASS_FACTOR")
                .unwrap_or(PassOptions::default().goal_factor),
            ..PassOptions::default()
        }),
        greedy => greedy,
    }
}

/// A number from the environment variable `name`, if set (a value that is not one stops the
/// run rather than being ignored).
fn env_number<T: std::str::FromStr>(name: &str) -> Option<T> {
    let s = std::env::var(name).ok()?;
    Some(
        s.parse()
            .unwrap_or_else(|_| panic!("{name}: not a number: {s}")),
    )
}

/// The builder's options, with `LOD_NOSEAM=1` (no seam cost), `LOD_WEIGHT` (the skin-weight
/// limit) and the schedule ([`env_schedule`]) from the environment.
fn env_options() -> LodOptions {
    let schedule = env_schedule();
    if schedule != Schedule::Greedy {
        eprintln!("schedule: {schedule:?}");
    }
    LodOptions {
        schedule,
        keep_seams: std::env::var_os("LOD_NOSEAM").is_none(),
        weight_threshold: env_number("LOD_WEIGHT")
            .unwrap_or(LodOptions::default().weight_threshold),
        ..LodOptions::default()
    }
}

/// `meshopt::simplify` of the triangles `indices` towards `target` triangles (no flags, target
/// error 1.0): its indices, flat.
fn meshopt_to(
    indices: &[u32],
    adapter: &meshopt::VertexDataAdapter<'_>,
    target: usize,
) -> Vec<u32> {
    meshopt::simplify(
        indices,
        adapter,
        target * 3,
        1.0,
        meshopt::SimplifyOptions::empty(),
        None,
    )
}

/// Flat indices as triangles.
fn triangles(flat: &[u32]) -> Vec<[u32; 3]> {
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

#[test]
#[ignore]
fn quality_against_meshopt() {
    let samples = samples();
    println!("| mesh | ratio | meshopt tris | meshopt | qem tris | qem | qem/meshopt | qem bound | pose | posed: meshopt | posed: qem | posed: pose |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let names = meshes();
    for name in names.split(',') {
        let Some(fx) = Fixture::for_test(name) else {
            continue;
        };
        let (c, w, diag) = (&fx.c, &fx.w, fx.diag);
        let m = &c.mesh;
        let adapter = fx.adapter();
        let poses = lod::character_poses(c);
        let base = env_options();
        let (qem, report) = lod::build_with_report(m, &base, name).unwrap();
        eprintln!(
            "{name}: coarsest level {} vertices, {} triangles ({}); order {:.0} ms, bound {:.0} ms",
            report.coarsest.0, report.coarsest.1, report.stop, report.order_ms, report.bound_ms
        );
        let pose = (!poses.is_empty()).then(|| {
            lod::build(
                m,
                &LodOptions {
                    cost: CostKind::Pose,
                    poses: poses.clone(),
                    ..LodOptions::default()
                },
            )
            .unwrap()
        });
        let ours = |l: &LodMesh, tris: usize, positions: &[Vec3]| {
            fx.our_error(l, tris, positions, samples)
        };
        for ratio in RATIOS {
            let target = (ratio * w.faces.len() as f32) as usize;
            let mt = triangles(&meshopt_to(&fx.flat, &adapter, target));
            let m_err = hd((&w.positions, &w.faces), (&w.positions, &mt), samples) / diag;
            let (qt, q_err) = ours(&qem, mt.len(), &m.positions);
            let qn = level_at_most(&qem, mt.len());
            let p_err = pose.as_ref().map(|p| ours(p, mt.len(), &m.positions).1);
            let posed = |f: &dyn Fn(&Vec<Vec3>) -> f32| poses.iter().map(f).fold(0.0f32, f32::max);
            let (pm, pq, pp) = if poses.is_empty() {
                (None, None, None)
            } else {
                let pm = posed(&|p| {
                    let gp = fx.group_pose(p);
                    hd((&gp, &w.faces), (&gp, &mt), samples / 4) / diag
                });
                let pq = posed(&|p| ours(&qem, mt.len(), p).1);
                let pp = posed(&|p| ours(pose.as_ref().unwrap(), mt.len(), p).1);
                (Some(pm), Some(pq), Some(pp))
            };
            let f = |x: Option<f32>| x.map(|x| format!("{x:.5}")).unwrap_or_else(|| "-".into());
            println!(
                "| {name} | {ratio} | {} | {m_err:.5} | {qt} | {q_err:.5} | {:.2} | {:.5} | {} | {} | {} | {} |",
                mt.len(), q_err / m_err.max(1e-9), qem.error[qn as usize] / diag, f(p_err), f(pm), f(pq), f(pp)
            );
        }
    }
}

#[test]
#[ignore]
fn debug_bunny_bound() {
    let Some(path) = crowd_core::assets::fixture_for_test("stanford-bunny.obj") else {
        return;
    };
    let c = crowd_core::import::load(&path).unwrap();
    let (l, r) = lod::build_with_report(&c.mesh, &LodOptions::default(), "bunny").unwrap();
    println!("{r:?}");
    let _ = l;
}

/// Where the measured error of one level is: the worst samples of both directions, and the welded
/// points nearest to the worst one (the diagnosis of a ratio where we lose to meshoptimizer).
/// `LOD_MESHES=stanford-bunny.obj LOD_RATIO=0.1 cargo test --release -p crowd-core --test lod_quality
/// worst_samples -- --ignored --nocapture`.
#[test]
#[ignore]
fn worst_samples() {
    use crowd_core::lod::geom::Bvh;
    let name = std::env::var("LOD_MESHES").unwrap_or("stanford-bunny.obj".into());
    let ratio: f32 = env_number("LOD_RATIO").unwrap_or(0.1);
    let Some(path) = crowd_core::assets::fixture_for_test(&name) else {
        return;
    };
    let c = crowd_core::import::load(&path).unwrap();
    let m = &c.mesh;
    let w = Welded::new(m, &name).unwrap();
    let full = measure::Surface {
        positions: &m.positions,
        triangles: &m.triangles,
    };
    let diag = measure::diagonal(full);
    let (l, r) = lod::build_with_report(m, &LodOptions::default(), &name).unwrap();
    println!("{r:?}");
    let n = level_at_most(&l, (ratio * w.faces.len() as f32) as usize);
    let mut out = Vec::new();
    l.extract(n, &mut out);
    let re: Vec<Vec3> = l
        .vertex_order
        .iter()
        .map(|&i| m.positions[i as usize])
        .collect();
    let simplified = measure::Surface {
        positions: &re,
        triangles: &out,
    };
    let worst = |from: Vec<Vec3>, to: &Bvh| {
        let mut d: Vec<(f32, Vec3)> = from.iter().map(|&p| (to.nearest(p) / diag, p)).collect();
        d.sort_by(|a, b| b.0.total_cmp(&a.0));
        d.truncate(8);
        d
    };
    let to_full = worst(
        measure::sample(simplified, 30_000, 2),
        &Bvh::new(&m.positions, &m.triangles),
    );
    let to_simplified = worst(measure::sample(full, 30_000, 1), &Bvh::new(&re, &out));
    println!("level {n}, {} triangles", out.len());
    println!("full to simplified, worst: {to_simplified:?}");
    println!("simplified to full, worst: {to_full:?}");
    let p = to_simplified[0].1;
    let mut near: Vec<(f32, usize)> = w
        .positions
        .iter()
        .enumerate()
        .map(|(g, q)| ((*q - p).length() / diag, g))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    for &(d, g) in &near[..6] {
        let alive = l.vertex_order[..n as usize]
            .iter()
            .any(|&i| w.group_of[i as usize] == g as u32);
        println!(
            "  point {g} at {d:.5}: {:?}, {} faces, alive: {alive}",
            w.kinds[g],
            w.group_faces.row(g as u32).len()
        );
    }
}

/// A quick look at the collapse order's speed against one `meshopt::simplify` to 2% (the criterion
/// bench, `benches/lod.rs`, gives the figures quoted): best of `LOD_RUNS` runs each, interleaved.
#[test]
#[ignore]
fn order_speed() {
    use crowd_core::lod::{builder, cost};
    let runs: usize = env_number("LOD_RUNS").unwrap_or(5);
    let names = std::env::var("LOD_MESHES")
        .unwrap_or("stanford-bunny.obj,CesiumMan.glb,Fox.glb,spot.obj".into());
    // `LOD_SCHEDULE` as in `quick_compare`.
    let options = LodOptions {
        schedule: env_schedule(),
        ..LodOptions::default()
    };
    for name in names.split(',') {
        let Some(path) = crowd_core::assets::fixture_for_test(name) else {
            continue;
        };
        let fx = Fixture::load(&path, name);
        let (m, flat) = (&fx.c.mesh, &fx.flat);
        let adapter = fx.adapter();
        let (mut ours, mut theirs) = (f64::MAX, f64::MAX);
        for _ in 0..runs {
            let t = std::time::Instant::now();
            let w = Welded::new(m, name).unwrap();
            let o = builder::order(m, &w, Box::new(cost::QuadricCost::new(&w)), &options);
            std::hint::black_box(o);
            ours = ours.min(t.elapsed().as_secs_f64());
            if std::env::var_os("LOD_NO_PEER").is_some() {
                continue;
            }
            let t = std::time::Instant::now();
            let r = meshopt_to(flat, &adapter, flat.len() / 3 / 50);
            std::hint::black_box(r);
            theirs = theirs.min(t.elapsed().as_secs_f64());
        }
        println!(
            "{name}: order {:.2} ms, meshopt {:.2} ms, ratio {:.1}",
            ours * 1e3,
            theirs * 1e3,
            ours / theirs
        );
    }
}

/// A quicker look at the accuracy table: the collapse order and the tables without the bound replay
/// (so no "bound" column; the bunny's replay is most of the full test's time), one line per mesh with
/// qem / meshopt at each ratio, and with `LOD_POSED=1` a second line with the worst posed errors of
/// meshopt, qem and pose ("ok" where pose beats both). `LOD_MESHES`, `LOD_SAMPLES`, `LOD_WEIGHT` and
/// `LOD_NOSEAM` as in [`quality_against_meshopt`]; the experiments of LOD.md's "Why each point is
/// over" were run with it: `cargo test --release -p crowd-core --test lod_quality quick_compare --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn quick_compare() {
    use crowd_core::lod::{assemble, builder, cost};
    let samples = samples();
    let posed_on = std::env::var_os("LOD_POSED").is_some();
    let names = meshes();
    let mut met = 0;
    let mut pmet = 0;
    let mut all = Vec::new();
    for name in names.split(',') {
        let Some(fx) = Fixture::for_test(name) else {
            continue;
        };
        let (c, w, diag) = (&fx.c, &fx.w, fx.diag);
        let m = &c.mesh;
        let adapter = fx.adapter();
        let poses = if posed_on {
            lod::character_poses(c)
        } else {
            Vec::new()
        };
        let options = env_options();
        let make = |cst: Box<dyn cost::CollapseCost + '_>| {
            let o = builder::order(m, w, cst, &options);
            let b = vec![0.0; o.steps.len()];
            (
                assemble::assemble(m, w, &o, &b),
                o.stop.clone(),
                o.weight_limit_broken,
            )
        };
        let t = std::time::Instant::now();
        let (qem, stop, wb) = make(Box::new(cost::QuadricCost::new(w)));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let gposes: Vec<Vec<Vec3>> = poses.iter().map(|p| fx.group_pose(p)).collect();
        let pose = (!poses.is_empty()).then(|| make(Box::new(cost::PoseCost::new(w, &gposes))).0);
        let ours = |l: &LodMesh, tris: usize, positions: &[Vec3], s: usize| {
            fx.our_error(l, tris, positions, s).1
        };
        let mut line = format!("{name:20} ({ms:.0} ms, wb {wb}, stop {stop})");
        let mut pline = String::from("   posed:");
        // LOD_CHAINED=1: each ratio simplified from meshoptimizer's previous result, so that its
        // levels are nested as ours must be (a progressive mesh is one order for every ratio).
        let chained = std::env::var_os("LOD_CHAINED").is_some();
        // LOD_MESHOPT_SEAMS=1: meshoptimizer given the source mesh, split at its seams as its users
        // give it, so that its own seam rule (a seam point slides along its seam) applies as ours
        // does, instead of the welded mesh, where it sees no seams.
        let seams = std::env::var_os("LOD_MESHOPT_SEAMS").is_some();
        let (adapter, mut from, mpos, mfull) = if seams {
            let source =
                meshopt::VertexDataAdapter::new(bytemuck::cast_slice(&m.positions), 12, 0).unwrap();
            let flat = m.triangles.iter().flatten().copied().collect();
            (source, flat, &m.positions, &m.triangles)
        } else {
            (adapter, fx.flat.clone(), &w.positions, &w.faces)
        };
        // LOD_PASS_AIM=1 (with LOD_SCHEDULE=passes): a build for each ratio whose passes aim at
        // meshoptimizer's target first, as its run to that ratio does: the same algorithm's level
        // at the same target, which checks the port (not nested: not a progressive mesh).
        let aimed = std::env::var_os("LOD_PASS_AIM").is_some();
        for ratio in RATIOS {
            let target = (ratio * w.faces.len() as f32) as usize;
            let mo = meshopt_to(&from, &adapter, target);
            let mt = triangles(&mo);
            if chained {
                from = mo;
            }
            let m_err = hd((mpos, mfull), (mpos, &mt), samples) / diag;
            let aim_level = match options.schedule {
                Schedule::Passes(p) if aimed => {
                    let o = LodOptions {
                        schedule: Schedule::Passes(PassOptions {
                            aim: target as u32,
                            ..p
                        }),
                        ..options.clone()
                    };
                    let ord = builder::order(m, w, Box::new(cost::QuadricCost::new(w)), &o);
                    Some(assemble::assemble(m, w, &ord, &vec![0.0; ord.steps.len()]))
                }
                _ => None,
            };
            let q_err = ours(
                aim_level.as_ref().unwrap_or(&qem),
                mt.len(),
                &m.positions,
                samples,
            );
            let r = q_err / m_err.max(1e-9);
            met += usize::from(r <= 1.1);
            all.push(r);
            line += &format!(
                " | {ratio}: {r:.2} ({q_err:.5}/{m_err:.5}, {} tris)",
                mt.len()
            );
            if let Some(p) = &pose {
                let mut w3 = [0.0f32; 3];
                for (pp, gp) in poses.iter().zip(&gposes) {
                    // meshopt's indices are welded points, or source vertices with seams.
                    let mo_posed = if seams {
                        hd((pp, &m.triangles), (pp, &mt), samples / 4)
                    } else {
                        hd((gp, &w.faces), (gp, &mt), samples / 4)
                    };
                    w3[0] = w3[0].max(mo_posed / diag);
                    w3[1] = w3[1].max(ours(&qem, mt.len(), pp, samples));
                    w3[2] = w3[2].max(ours(p, mt.len(), pp, samples));
                }
                let ok = w3[2] < w3[0] && w3[2] < w3[1];
                pmet += usize::from(ok);
                pline += &format!(
                    " | {ratio}: {} m {:.5} q {:.5} p {:.5}",
                    if ok { "ok" } else { "NO" },
                    w3[0],
                    w3[1],
                    w3[2]
                );
            }
        }
        println!("{line}");
        if pose.is_some() {
            println!("{pline}");
        }
    }
    println!("MET {met}/{} posed {pmet}; ratios {all:.2?}", all.len());
}

/// How much the skin weights differ across the edges of the skinned fixtures (half the L1 distance
/// of the joint-weight maps, the builder's measure): Fox has many edges above the 0.8 limit, which is
/// what holds its qem levels back (LOD.md). `cargo test --release -p crowd-core --test lod_quality
/// weight_differences -- --ignored --nocapture`.
#[test]
#[ignore]
fn weight_differences() {
    for name in ["CesiumMan.glb", "Fox.glb"] {
        let Some(path) = crowd_core::assets::fixture_for_test(name) else {
            continue;
        };
        let c = crowd_core::import::load(&path).unwrap();
        let m = &c.mesh;
        let rigid = m
            .weights
            .iter()
            .filter(|w| w.iter().cloned().fold(0.0f32, f32::max) > 0.999)
            .count();
        let w = Welded::new(m, name).unwrap();
        let mut hist = [0usize; 11];
        for f in &w.faces {
            for k in 0..3 {
                let (a, b) = (
                    w.members.row(f[k])[0] as usize,
                    w.members.row(f[(k + 1) % 3])[0] as usize,
                );
                let mut d = 0.0f32;
                for j in 0..4 {
                    let o: f32 = (0..4)
                        .filter(|&q| m.joints[b][q] == m.joints[a][j])
                        .map(|q| m.weights[b][q])
                        .sum();
                    d += (m.weights[a][j] - o).abs();
                }
                for j in 0..4 {
                    if !(0..4).any(|q| m.joints[a][q] == m.joints[b][j] && m.weights[a][q] > 0.0) {
                        d += m.weights[b][j];
                    }
                }
                hist[((0.5 * d * 10.0).round() as usize).min(10)] += 1;
            }
        }
        println!("{name}: {} vertices, {rigid} rigid, {} joints; edge weight-difference histogram (0..1 by 0.1): {hist:?}", m.vertex_count(), c.skeleton.names.len());
    }
}

/// How tight the stored bound is on the default scene's characters (the `pose` cost, the bound over
/// the clips' poses, as the frame builds them): per level, the stored bound against the measured
/// error in the bind pose and the worst over the sampled poses, all relative to the diagonal; fails
/// where the bound is below either.
/// `cargo test --release -p crowd-core --test lod_quality bound_tightness -- --ignored --nocapture`.
#[test]
#[ignore]
fn bound_tightness() {
    use crowd_core::scene::default::DEFAULT_CHARACTERS;
    let samples = samples() / 4;
    for (kind, detail) in DEFAULT_CHARACTERS {
        let c = crowd_core::procedural::generate(kind, detail).unwrap();
        let options = LodOptions {
            cost: CostKind::Pose,
            ..LodOptions::default()
        };
        let l = lod::build_for_character(&c, &options).unwrap();
        let poses = lod::character_poses(&c);
        let m = &c.mesh;
        let diag = measure::diagonal(measure::Surface {
            positions: &m.positions,
            triangles: &m.triangles,
        });
        println!("{kind:?} {detail}: {} poses", poses.len());
        for ratio in [0.75, 0.5, 0.35, 0.25, 0.15, 0.1, 0.05] {
            let target = (ratio * m.triangles.len() as f32) as usize;
            let n = level_at_most(&l, target);
            let mut out = Vec::new();
            l.extract(n, &mut out);
            let err = |positions: &[Vec3]| {
                let reordered: Vec<Vec3> = l
                    .vertex_order
                    .iter()
                    .map(|&i| positions[i as usize])
                    .collect();
                hd((positions, &m.triangles), (&reordered, &out), samples) / diag
            };
            let bind = err(&m.positions);
            let (mut worst, mut worst_i) = (0.0f32, 0);
            for (i, p) in poses.iter().enumerate() {
                let e = err(p);
                if e > worst {
                    (worst, worst_i) = (e, i);
                }
            }
            let bound = l.error[n as usize] / diag;
            // The screen policy trusts the bound on moving characters: it must hold in every
            // sampled pose (and in the bind pose), at this sampling too.
            assert!(
                bound >= worst && bound >= bind,
                "{kind:?} at {ratio}: bound {bound} below the measured {worst} (posed) or {bind}"
            );
            println!(
                "  {ratio}: n {n} tris {} bound {bound:.5} bind {bind:.5} posed {worst:.5} (pose {worst_i}) bound/posed {:.1}",
                out.len(),
                bound / worst.max(1e-9)
            );
        }
    }
}

/// How far one point of the accuracy table can be trusted: at each ratio, meshoptimizer run
/// directly to five neighbouring triangle counts (the table's target and 2% and 4% either side of
/// it, at least 1 and 2 triangles) and our level at each of its results; then the table's point
/// itself measured with five sample draws. A ratio at one point is one draw from these spreads.
/// Prints, per point: the errors' ranges, ours / meshopt at the target and its range over the
/// neighbours, how many neighbours are within 1.1, and the ratio of the neighbourhoods' medians.
/// `LOD_MESHES`, `LOD_SAMPLES` and the builder's options as in [`quick_compare`]:
/// `cargo test --release -p crowd-core --test lod_quality spread -- --ignored --nocapture`.
#[test]
#[ignore]
fn spread() {
    use crowd_core::lod::{assemble, builder, cost};
    let samples = samples();
    let median = |v: &[f32]| {
        let mut s = v.to_vec();
        s.sort_by(f32::total_cmp);
        s[s.len() / 2]
    };
    let range = |v: &[f32]| {
        let lo = v.iter().copied().fold(f32::MAX, f32::min);
        let hi = v.iter().copied().fold(f32::MIN, f32::max);
        (lo, hi)
    };
    let (mut met_point, mut met_median, mut met_any, mut points) = (0, 0, 0, 0);
    for name in meshes().split(',') {
        let Some(fx) = Fixture::for_test(name) else {
            continue;
        };
        let (c, w, diag) = (&fx.c, &fx.w, fx.diag);
        let m = &c.mesh;
        let adapter = fx.adapter();
        let o = builder::order(m, w, Box::new(cost::QuadricCost::new(w)), &env_options());
        let qem = assemble::assemble(m, w, &o, &vec![0.0; o.steps.len()]);
        for ratio in RATIOS {
            let target = (ratio * w.faces.len() as f32) as usize;
            let step = |f: f32| ((target as f32 * f).round() as usize).max(1);
            let targets = [
                target.saturating_sub(step(0.04).max(2)),
                target.saturating_sub(step(0.02)),
                target,
                target + step(0.02),
                target + step(0.04).max(2),
            ];
            let (mut mo_err, mut our_err) = (Vec::new(), Vec::new());
            let mut at_target = None;
            for t in targets {
                let mt = triangles(&meshopt_to(&fx.flat, &adapter, t));
                let me = hd((&w.positions, &w.faces), (&w.positions, &mt), samples) / diag;
                let qe = fx.our_error(&qem, mt.len(), &m.positions, samples).1;
                if t == target {
                    at_target = Some(mt);
                }
                mo_err.push(me);
                our_err.push(qe);
            }
            let ratios: Vec<f32> = our_err
                .iter()
                .zip(&mo_err)
                .map(|(q, m)| q / m.max(1e-9))
                .collect();
            // The table's point with other sample draws: the estimate's own spread.
            let mt = at_target.expect("the target is one of the five");
            let (reordered, ours) = our_level(&qem, mt.len(), &m.positions);
            let (mut mo_draws, mut our_draws) = (Vec::new(), Vec::new());
            for seed in 0..5u64 {
                let s = 0x0005_eeda + 2 * seed;
                let seeded = |a, b| hd_seeded(a, b, samples, s) / diag;
                mo_draws.push(seeded((&w.positions, &w.faces), (&w.positions, &mt)));
                our_draws.push(seeded((&m.positions, &m.triangles), (&reordered, &ours)));
            }
            let within = ratios.iter().filter(|&&r| r <= 1.1).count();
            let of_medians = median(&our_err) / median(&mo_err).max(1e-9);
            let (rlo, rhi) = range(&ratios);
            let ((mlo, mhi), (qlo, qhi)) = (range(&mo_err), range(&our_err));
            let ((dmlo, dmhi), (dqlo, dqhi)) = (range(&mo_draws), range(&our_draws));
            points += 1;
            met_point += usize::from(ratios[2] <= 1.1);
            met_median += usize::from(of_medians <= 1.1);
            met_any += usize::from(within > 0);
            println!(
                "{name:20} {ratio:4}: targets {targets:?}: meshopt {mlo:.5}..{mhi:.5}, ours \
                 {qlo:.5}..{qhi:.5}; ours/meshopt {:.2} at the target, {rlo:.2}..{rhi:.2} over \
                 the five, {within}/5 within 1.1, medians {of_medians:.2}; five draws at the \
                 target: meshopt {dmlo:.5}..{dmhi:.5}, ours {dqlo:.5}..{dqhi:.5}",
                ratios[2]
            );
        }
    }
    println!(
        "of {points} points: {met_point} within 1.1 at the target, {met_median} by the \
         neighbourhoods' medians, {met_any} at one neighbour at least"
    );
}
