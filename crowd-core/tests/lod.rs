//! The progressive-mesh builder on hand-built, random and adversarial meshes (issue 3, "Done when"),
//! the bound against measured Hausdorff distance, the cache, and the real fixtures.

use crowd_core::lod::{self, measure, CostKind, LodMesh, LodOptions, PassOptions, Schedule};
use crowd_core::{SeamTable, SourceMesh};
use glam::{Vec2, Vec3};
use proptest::prelude::*;

/// A mesh from positions and triangles; vertices at the same position form one seam group.
fn mesh_from(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> SourceMesh {
    let n = positions.len();
    let mut ids = std::collections::HashMap::new();
    let groups: Vec<u32> = positions
        .iter()
        .map(|p| {
            let next = ids.len() as u32;
            *ids.entry(p.to_array().map(f32::to_bits)).or_insert(next)
        })
        .collect();
    SourceMesh {
        normals: vec![Vec3::Y; n],
        uvs: positions.iter().map(|p| Vec2::new(p.x, p.z)).collect(),
        joints: vec![[0; 4]; n],
        weights: vec![[1.0, 0.0, 0.0, 0.0]; n],
        vertex_materials: vec![0; n],
        source_index: (0..n as u32).collect(),
        seams: SeamTable::from_groups(&groups),
        flat_shaded: false,
        has_uvs: true,
        triangles,
        positions,
    }
}

/// A height field over an `nx` x `nz` grid of unit cells.
fn grid(nx: u32, nz: u32, height: impl Fn(f32, f32) -> f32) -> SourceMesh {
    let mut p = Vec::new();
    for j in 0..=nz {
        for i in 0..=nx {
            let (x, z) = (i as f32, j as f32);
            p.push(Vec3::new(x, height(x, z), z));
        }
    }
    let mut t = Vec::new();
    let w = nx + 1;
    for j in 0..nz {
        for i in 0..nx {
            let a = j * w + i;
            t.push([a, a + w, a + 1]);
            t.push([a + 1, a + w, a + w + 1]);
        }
    }
    mesh_from(p, t)
}

/// A closed UV sphere (poles shared), `rings` x `segments`.
fn sphere(rings: u32, segments: u32, bump: f32) -> SourceMesh {
    let mut p = vec![Vec3::Y];
    for r in 1..rings {
        let th = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let ph = std::f32::consts::TAU * s as f32 / segments as f32;
            let rad = 1.0 + bump * (3.0 * ph).sin() * (2.0 * th).sin();
            p.push(Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * rad);
        }
    }
    p.push(-Vec3::Y);
    let south = p.len() as u32 - 1;
    let at = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
    let mut t = Vec::new();
    for s in 0..segments {
        t.push([0, at(1, s + 1), at(1, s)]);
        t.push([south, at(rings - 1, s), at(rings - 1, s + 1)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            let (a, b, c, d) = (at(r, s), at(r, s + 1), at(r + 1, s), at(r + 1, s + 1));
            t.push([a, b, c]);
            t.push([b, d, c]);
        }
    }
    mesh_from(p, t)
}

/// Splits every vertex of `m` whose x is above `x` into its own copy per triangle side... simply:
/// gives the triangles on the positive side of the plane their own copies of the vertices they use,
/// with other UVs, as a texture seam does.
fn with_seam(m: &SourceMesh, x: f32) -> SourceMesh {
    let mut positions = m.positions.clone();
    let mut copy = std::collections::HashMap::new();
    let mut triangles = m.triangles.clone();
    for t in triangles.iter_mut() {
        let c = t.map(|i| m.positions[i as usize]);
        if (c[0] + c[1] + c[2]).x / 3.0 > x {
            for i in t.iter_mut() {
                let new = *copy.entry(*i).or_insert_with(|| {
                    positions.push(m.positions[*i as usize]);
                    positions.len() as u32 - 1
                });
                *i = new;
            }
        }
    }
    let mut out = mesh_from(positions, triangles);
    for (k, uv) in out.uvs.iter_mut().enumerate() {
        if k >= m.positions.len() {
            *uv += Vec2::splat(0.5);
        }
    }
    out
}

/// Every triangle with its own three vertices, as Fox.glb after import (flat-shaded).
fn soup(m: &SourceMesh) -> SourceMesh {
    let mut p = Vec::new();
    let mut t = Vec::new();
    for tri in &m.triangles {
        let base = p.len() as u32;
        for &i in tri {
            p.push(m.positions[i as usize]);
        }
        t.push([base, base + 1, base + 2]);
    }
    let mut out = mesh_from(p, t);
    out.flat_shaded = true;
    out
}

/// Checks everything the issue's "Done when" asks of a built mesh, at every offered level (or at
/// up to `max_levels` of them, evenly spread).
fn check(m: &SourceMesh, lod: &LodMesh, max_levels: usize) {
    lod.check_tables().unwrap();
    let v = m.vertex_count();
    assert_eq!(lod.vertex_count() as usize, v);
    let levels = lod.offered_levels();
    // Gaps: at most 2% of V or the largest seam group.
    let biggest = (0..m.seams.group_count() as u32)
        .map(|g| m.seams.group(g).len())
        .max()
        .unwrap_or(1);
    let allowed = ((v as f32 * 0.02).ceil() as usize).max(biggest);
    for pair in levels.windows(2) {
        assert!(
            (pair[1] - pair[0]) as usize <= allowed,
            "gap {} -> {} exceeds {allowed}",
            pair[0],
            pair[1]
        );
    }
    let step = (levels.len() / max_levels.max(1)).max(1);
    let positions: Vec<Vec3> = lod
        .vertex_order
        .iter()
        .map(|&i| m.positions[i as usize])
        .collect();
    let mut new_of = vec![0u32; v];
    for (i, &o) in lod.vertex_order.iter().enumerate() {
        new_of[o as usize] = i as u32;
    }
    let mut used = vec![false; v];
    for t in &lod.triangles {
        for &i in t {
            used[lod.vertex_order[i as usize] as usize] = true;
        }
    }
    check_fast_extract(lod, &levels, step);
    let full_coincident = coincident_faces(&positions, lod, v as u32);
    for &n in levels.iter().step_by(step).chain(levels.last()) {
        lod.check_level(n).unwrap();
        // No level puts two faces on one triangle of positions that the full mesh does not have:
        // their pixels would be decided by rounding in the depth test.
        if full_coincident == 0 {
            assert_eq!(
                coincident_faces(&positions, lod, n),
                0,
                "level {n} has coincident faces"
            );
        }
        // No crack: all copies of a surface point that triangles use land on one position.
        for g in 0..m.seams.group_count() as u32 {
            let members: Vec<u32> = m
                .seams
                .group(g)
                .iter()
                .copied()
                .filter(|&a| used[a as usize])
                .collect();
            if members.is_empty() {
                continue;
            }
            let p0 = positions[lod::walk(&lod.collapse, new_of[members[0] as usize], n) as usize];
            for &a in &members[1..] {
                let p = positions[lod::walk(&lod.collapse, new_of[a as usize], n) as usize];
                assert_eq!(p, p0, "seam group {g} cracks at level {n}");
            }
        }
    }
}

/// Faces of level `n` whose three corner positions (in any order) are those of another face.
fn coincident_faces(positions: &[Vec3], lod: &LodMesh, n: u32) -> usize {
    let mut tris = Vec::new();
    lod.extract(n, &mut tris);
    let mut keys: Vec<[[u32; 3]; 3]> = tris
        .iter()
        .map(|t| {
            let mut k = t.map(|i| positions[i as usize].to_array().map(f32::to_bits));
            k.sort_unstable();
            k
        })
        .collect();
    keys.sort_unstable();
    keys.windows(2).filter(|w| w[0] == w[1]).count()
}

/// The snapshot extraction gives the plain walk's triangles, bit for bit, at every requested n
/// (offered or not, and past V), for the default snapshots and for other spacings.
fn check_fast_extract(lod: &LodMesh, levels: &[u32], step: usize) {
    let v = lod.vertex_count();
    let ns: Vec<u32> = if v <= 400 {
        (0..=v + 2).collect()
    } else {
        levels
            .iter()
            .step_by(step)
            .flat_map(|&n| [n.saturating_sub(1), n, n + 1])
            .chain([0, v, v + 1, u32::MAX])
            .collect()
    };
    let (mut fast, mut slow) = (Vec::new(), Vec::new());
    let others: Vec<lod::extract::ExtractIndex> = [0.0, 0.5, 0.99]
        .iter()
        .map(|&r| lod::extract::ExtractIndex::new(lod, r))
        .collect();
    for &n in &ns {
        let used = lod.extract_walk(n, &mut slow);
        assert_eq!(lod.extract(n, &mut fast), used, "level used for n = {n}");
        assert_eq!(fast, slow, "snapshot extraction differs at n = {n}");
        for index in &others {
            assert_eq!(index.extract(lod, n, &mut fast), used);
            assert_eq!(
                fast,
                slow,
                "snapshots {:?} differ at n = {n}",
                index.levels()
            );
        }
    }
}

/// Measured symmetric Hausdorff distance between the full mesh and level n, model units.
fn measured(m: &SourceMesh, lod: &LodMesh, n: u32, samples: usize) -> f32 {
    let positions: Vec<Vec3> = lod
        .vertex_order
        .iter()
        .map(|&i| m.positions[i as usize])
        .collect();
    let mut tris = Vec::new();
    lod.extract(n, &mut tris);
    measure::hausdorff(
        measure::Surface {
            positions: &m.positions,
            triangles: &m.triangles,
        },
        measure::Surface {
            positions: &positions,
            triangles: &tris,
        },
        samples,
    )
}

#[test]
fn closed_sphere_goes_all_the_way_down() {
    let m = sphere(12, 16, 0.1);
    for cost in [CostKind::Quadric, CostKind::Melax, CostKind::Pose] {
        let options = LodOptions {
            cost,
            ..LodOptions::default()
        };
        let lod = lod::build(&m, &options).unwrap();
        check(&m, &lod, usize::MAX);
        let coarsest = lod.level_at_least(0);
        assert!(
            coarsest <= 6,
            "{cost:?}: stopped at {coarsest} of {} vertices",
            m.vertex_count()
        );
        assert!(lod.tri_count[coarsest as usize] >= 2);
    }
}

#[test]
fn open_grid_slides_its_border() {
    let m = grid(12, 12, |x, z| 0.3 * (x * 0.7).sin() * (z * 0.5).cos());
    let lod = lod::build(&m, &LodOptions::default()).unwrap();
    check(&m, &lod, usize::MAX);
    let coarsest = lod.level_at_least(0) as usize;
    assert!(
        coarsest * 50 <= m.vertex_count() * 3,
        "stopped at {coarsest}"
    );
}

#[test]
fn seams_collapse_together_and_never_crack() {
    let m = with_seam(&sphere(10, 14, 0.05), 0.1);
    assert!(m.seams.group_count() < m.vertex_count());
    let lod = lod::build(&m, &LodOptions::default()).unwrap();
    check(&m, &lod, usize::MAX);
    assert!(lod.level_at_least(0) <= 12);
}

#[test]
fn a_triangle_soup_simplifies_as_one_surface() {
    let m = soup(&sphere(10, 12, 0.1));
    let lod = lod::build(&m, &LodOptions::default()).unwrap();
    check(&m, &lod, usize::MAX);
    let coarsest = lod.level_at_least(0) as usize;
    let t = lod.tri_count[coarsest] as usize;
    assert!(
        t * 10 <= m.triangle_count(),
        "soup only went down to {t} of {} triangles",
        m.triangle_count()
    );
    no_hole_opens(&m, &lod, 7);
}

/// Every edge of the welded surface of every `step`-th offered level of a closed mesh still has
/// two faces.
fn no_hole_opens(m: &SourceMesh, lod: &LodMesh, step: usize) {
    let group = |i: u32| m.seams.group_of[lod.vertex_order[i as usize] as usize];
    for &n in lod.offered_levels().iter().step_by(step) {
        let tris = lod.check_level(n).unwrap();
        let mut edges = std::collections::HashMap::new();
        for t in &tris {
            for k in 0..3 {
                let (a, b) = (group(t[k]), group(t[(k + 1) % 3]));
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(
            edges.values().all(|&c| c == 2),
            "a hole opened at level {n}"
        );
    }
}

/// A grid with junk: duplicate faces, a degenerate and a zero-area one, a non-manifold edge, an
/// isolated vertex and a second component.
fn adversarial() -> SourceMesh {
    let base = grid(4, 4, |x, z| x * z * 0.05);
    let mut p = base.positions.clone();
    let mut t = base.triangles.clone();
    t.push(t[3]); // duplicate
    t.push([t[5][0], t[5][2], t[5][1]]); // duplicate, reversed
    t.push([0, 0, 1]); // degenerate by index
    t.push([0, 1, 2]); // zero area (collinear)
    t.push([6, 7, 12]); // a third face on edge 6-7: non-manifold
    p.push(Vec3::splat(9.0)); // isolated vertex
    let off = p.len() as u32; // a second component
    p.extend([
        Vec3::new(10.0, 0.0, 0.0),
        Vec3::new(11.0, 0.0, 0.0),
        Vec3::new(10.0, 1.0, 0.0),
    ]);
    t.push([off, off + 1, off + 2]);
    mesh_from(p, t)
}

#[test]
fn adversarial_meshes_do_not_break_it() {
    let m = adversarial();
    let (lod, report) = lod::build_with_report(&m, &LodOptions::default(), "adversarial").unwrap();
    check(&m, &lod, usize::MAX);
    assert_eq!(report.dropped_triangles, 1);
    assert_eq!(report.unused_vertices, 1);
    assert!(report.stop.locked > 0, "{:?}", report.stop);
}

#[test]
fn empty_and_bad_input() {
    let empty = mesh_from(Vec::new(), Vec::new());
    let lod = lod::build(&empty, &LodOptions::default()).unwrap();
    lod.check_tables().unwrap();
    let mut out = Vec::new();
    assert_eq!(lod.extract(0, &mut out), 0);
    let mut bad = grid(2, 2, |_, _| 0.0);
    bad.triangles.push([0, 1, 99]);
    let e = lod::build(&bad, &LodOptions::default()).unwrap_err();
    assert!(e.to_string().contains("99"), "{e}");
    let mut nan = grid(2, 2, |_, _| 0.0);
    nan.positions[3].y = f32::NAN;
    assert!(lod::build(&nan, &LodOptions::default()).is_err());
    let pose_len = LodOptions {
        poses: vec![vec![Vec3::ZERO; 2]],
        ..LodOptions::default()
    };
    assert!(lod::build(&grid(2, 2, |_, _| 0.0), &pose_len).is_err());
}

#[test]
fn bound_holds_against_measured_hausdorff() {
    for m in [
        sphere(14, 18, 0.15),
        grid(14, 14, |x, z| 0.6 * (x * 0.6).sin() * (z * 0.45).cos()),
    ] {
        // The bound replays whatever order it is given: the pass schedule's too.
        for schedule in [Schedule::Greedy, PASSES[0]] {
            let options = LodOptions {
                schedule,
                ..LodOptions::default()
            };
            let lod = lod::build(&m, &options).unwrap();
            let t = m.triangle_count() as f32;
            let levels = lod.offered_levels();
            for ratio in [0.5f32, 0.25, 0.1, 0.05] {
                let n = *levels
                    .iter()
                    .rev()
                    .find(|&&n| lod.tri_count[n as usize] as f32 <= ratio * t)
                    .unwrap_or(&levels[0]);
                let d = measured(&m, &lod, n, 20_000);
                let bound = lod.error[n as usize];
                assert!(
                    d <= bound,
                    "{schedule:?} ratio {ratio}: measured {d} > bound {bound}"
                );
            }
        }
    }
}

#[test]
fn pose_cost_uses_poses_and_bounds_them() {
    // A bent copy of the grid as the one pose: the bound must hold in it too.
    let m = grid(10, 10, |_, _| 0.0);
    let bent: Vec<Vec3> = m
        .positions
        .iter()
        .map(|p| {
            if p.x > 5.0 {
                Vec3::new(5.0, p.x - 5.0, p.z)
            } else {
                *p
            }
        })
        .collect();
    let options = LodOptions {
        cost: CostKind::Pose,
        poses: vec![bent.clone()],
        ..LodOptions::default()
    };
    let lod = lod::build(&m, &options).unwrap();
    check(&m, &lod, usize::MAX);
    let posed = SourceMesh {
        positions: bent,
        ..m.clone()
    };
    for &n in lod.offered_levels().iter().step_by(9) {
        let d = measured(&posed, &lod, n, 5_000);
        assert!(
            d <= lod.error[n as usize] + 1e-5,
            "level {n}: {d} > {}",
            lod.error[n as usize]
        );
    }
}

#[test]
fn cache_hits_and_rebuilds_a_corrupt_file() {
    let dir = std::env::temp_dir().join(format!("crowd-lod-cache-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let m = sphere(6, 8, 0.0);
    let o = LodOptions::default();
    let (a, _, first) = lod::cache::build_cached(&m, &o, "sphere", Some(&dir)).unwrap();
    let lod::cache::CacheOutcome::Built(path) = first else {
        panic!("first build should store: {first:?}")
    };
    let (b, report, second) = lod::cache::build_cached(&m, &o, "sphere", Some(&dir)).unwrap();
    assert!(matches!(second, lod::cache::CacheOutcome::Hit(_)));
    assert!(report.is_none());
    assert_eq!(a, b);
    // Corrupt it: a byte flipped in the middle, then a truncated file.
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x55;
    std::fs::write(&path, &bytes).unwrap();
    let (c, _, third) = lod::cache::build_cached(&m, &o, "sphere", Some(&dir)).unwrap();
    assert!(matches!(third, lod::cache::CacheOutcome::Warned(ref w) if w.contains("unusable")));
    assert_eq!(a, c);
    std::fs::write(&path, &bytes[..10]).unwrap();
    let (d, _, _) = lod::cache::build_cached(&m, &o, "sphere", Some(&dir)).unwrap();
    assert_eq!(a, d);
    // Other options, other key.
    let melax = LodOptions {
        cost: CostKind::Melax,
        ..o.clone()
    };
    assert_ne!(lod::cache::key(&m, &o), lod::cache::key(&m, &melax));
    // A cached greedy order is never served for passes, nor one pass variant for another.
    let keys: Vec<[u64; 2]> = std::iter::once(Schedule::Greedy)
        .chain(PASSES)
        .map(|schedule| {
            lod::cache::key(
                &m,
                &LodOptions {
                    schedule,
                    ..o.clone()
                },
            )
        })
        .collect();
    for (i, a) in keys.iter().enumerate() {
        assert!(keys[i + 1..].iter().all(|b| b != a), "schedule {i}'s key");
    }
    let passes = LodOptions {
        schedule: PASSES[0],
        ..o.clone()
    };
    let (e, _, fifth) = lod::cache::build_cached(&m, &passes, "sphere", Some(&dir)).unwrap();
    assert!(
        matches!(fifth, lod::cache::CacheOutcome::Built(_)),
        "{fifth:?}"
    );
    assert_eq!(e, lod::build(&m, &passes).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The pass schedules the tests run: meshoptimizer's (the coarsest level as the target, its
/// 12-bit sort), each pass aiming at half its triangles with an exact sort, and small passes
/// (an eighth of the triangles each at most, many passes).
const PASSES: [Schedule; 3] = [
    Schedule::Passes(PassOptions {
        keep: 0.0,
        coarse_sort: true,
        goal_factor: 1.5,
        aim: 0,
    }),
    Schedule::Passes(PassOptions {
        keep: 0.5,
        coarse_sort: false,
        goal_factor: 1.5,
        aim: 0,
    }),
    Schedule::Passes(PassOptions {
        keep: 0.875,
        coarse_sort: true,
        goal_factor: 1.5,
        aim: 0,
    }),
];

/// The pass schedule keeps every invariant that the greedy one is tested for, on the hand-built
/// and adversarial meshes of the tests above (each cost on the sphere): every offered level
/// extracts, no degenerate or coincident face, monotone tables, no crack, no hole in the soup,
/// and it goes as far down as the greedy order (debug builds also check that no legal collapse
/// is left where the passes stop).
#[test]
fn passes_keep_every_invariant() {
    let meshes = [
        ("sphere", sphere(12, 16, 0.1)),
        (
            "grid",
            grid(12, 12, |x, z| 0.3 * (x * 0.7).sin() * (z * 0.5).cos()),
        ),
        ("seams", with_seam(&sphere(10, 14, 0.05), 0.1)),
        ("soup", soup(&sphere(10, 12, 0.1))),
        ("adversarial", adversarial()),
    ];
    for schedule in PASSES {
        for (name, m) in &meshes {
            let costs: &[CostKind] = if *name == "sphere" {
                &[CostKind::Quadric, CostKind::Melax, CostKind::Pose]
            } else {
                &[CostKind::Quadric]
            };
            for &cost in costs {
                let greedy = LodOptions {
                    cost,
                    ..LodOptions::default()
                };
                let options = LodOptions {
                    schedule,
                    ..greedy.clone()
                };
                let (lod, report) = lod::build_with_report(m, &options, name).unwrap();
                check(m, &lod, usize::MAX);
                let coarsest = lod.level_at_least(0);
                let t = lod.tri_count[coarsest as usize];
                let g = lod::build(m, &greedy).unwrap();
                let gt = g.tri_count[g.level_at_least(0) as usize];
                // The same rules stop both, so both get about as far (a few triangles apart:
                // which collapses are left at the end depends on the order).
                assert!(
                    t <= gt + 4,
                    "{name} {cost:?} {schedule:?}: {t} triangles left, greedy {gt} ({})",
                    report.stop
                );
                if *name == "soup" {
                    no_hole_opens(m, &lod, 5);
                }
            }
        }
    }
}

/// The pass schedule on the skinned fixtures (seams, skin weights, a soup): every invariant at
/// 30 levels, and down to 2% of the triangles.
#[test]
fn passes_on_the_skinned_fixtures() {
    for name in ["Fox.glb", "CesiumMan.glb"] {
        let Some(path) = crowd_core::assets::fixture_for_test(name) else {
            continue;
        };
        let c = crowd_core::import::load(&path).unwrap();
        for schedule in PASSES {
            let options = LodOptions {
                schedule,
                ..LodOptions::default()
            };
            let (lod, report) = lod::build_for_character_with_report(&c, &options).unwrap();
            check(&c.mesh, &lod, 30);
            let t = lod.tri_count[lod.level_at_least(0) as usize] as usize;
            assert!(
                t * 50 <= c.mesh.triangle_count(),
                "{name} {schedule:?}: stopped at {t} of {} triangles: {}",
                c.mesh.triangle_count(),
                report.stop
            );
        }
    }
}

/// Random meshes: a perturbed grid with holes punched, maybe seams, maybe a soup, maybe junk.
fn random_mesh() -> impl Strategy<Value = SourceMesh> {
    (
        3u32..9,
        3u32..9,
        proptest::collection::vec(-0.5f32..0.5, 100),
        proptest::collection::vec(any::<bool>(), 8),
        0u8..4,
        proptest::collection::vec((0u32..100, 0u32..100, 0u32..100), 0..6),
    )
        .prop_map(|(nx, nz, noise, holes, variant, junk)| {
            let mut m = grid(nx, nz, |x, z| noise[((x as usize) * 7 + z as usize) % 100]);
            // Punch holes: drop some triangles.
            let keep: Vec<[u32; 3]> = m
                .triangles
                .iter()
                .enumerate()
                .filter(|(k, _)| !(holes[k % 8] && k % 5 == 0))
                .map(|(_, t)| *t)
                .collect();
            m = mesh_from(m.positions.clone(), keep);
            m = match variant {
                1 => with_seam(&m, nx as f32 * 0.5),
                2 => soup(&m),
                _ => m,
            };
            // Junk triangles on existing vertices (duplicates, non-manifold fans, degenerate ones).
            let v = m.vertex_count() as u32;
            let mut t = m.triangles.clone();
            for (a, b, c) in junk {
                t.push([a % v, b % v, c % v]);
            }
            let flat = m.flat_shaded;
            let mut out = SourceMesh { triangles: t, ..m };
            out.flat_shaded = flat;
            out
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn random_meshes_keep_every_invariant(m in random_mesh(), cost in 0u8..3) {
        let cost = [CostKind::Quadric, CostKind::Melax, CostKind::Pose][cost as usize];
        let lod = lod::build(&m, &LodOptions { cost, ..LodOptions::default() }).unwrap();
        check(&m, &lod, 40);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// The same random meshes by the pass schedules (fewer cases: the greedy test above covers
    /// the builder's rules, this the passes' use of them).
    #[test]
    fn random_meshes_keep_every_invariant_by_passes(
        m in random_mesh(),
        cost in 0u8..3,
        schedule in 0usize..3,
    ) {
        let cost = [CostKind::Quadric, CostKind::Melax, CostKind::Pose][cost as usize];
        let options = LodOptions { cost, schedule: PASSES[schedule], ..LodOptions::default() };
        let lod = lod::build(&m, &options).unwrap();
        check(&m, &lod, 40);
    }
}

/// Builds a fixture with the default options and checks it at some levels.
fn fixture(name: &str) -> Option<(crowd_core::Character, LodMesh, lod::LodReport)> {
    let path = crowd_core::assets::fixture_for_test(name)?;
    let c = crowd_core::import::load(&path).unwrap();
    let (lod, report) = lod::build_for_character_with_report(&c, &LodOptions::default()).unwrap();
    check(&c.mesh, &lod, 30);
    Some((c, lod, report))
}

#[test]
fn fox_soup_reaches_two_percent() {
    let Some((c, lod, report)) = fixture("Fox.glb") else {
        return;
    };
    let coarsest = lod.level_at_least(0) as usize;
    let t = lod.tri_count[coarsest] as usize;
    assert!(
        t * 50 <= c.mesh.triangle_count() || report.stop != lod::StopReasons::default(),
        "Fox stopped at {t} triangles: {}",
        report.stop
    );
}

#[test]
fn cesium_man_reaches_two_percent_or_says_why() {
    let Some((c, lod, report)) = fixture("CesiumMan.glb") else {
        return;
    };
    let coarsest = lod.level_at_least(0) as usize;
    let t = lod.tri_count[coarsest] as usize;
    assert!(
        t * 50 <= c.mesh.triangle_count(),
        "CesiumMan stopped at {t} of {} triangles: {}",
        c.mesh.triangle_count(),
        report.stop
    );
}

#[test]
fn spot_bound_holds_at_the_issue_ratios() {
    let Some((c, lod, _)) = fixture("spot.obj") else {
        return;
    };
    let t = c.mesh.triangle_count() as f32;
    let levels = lod.offered_levels();
    for ratio in [0.5f32, 0.25, 0.1, 0.05, 0.02] {
        let n = *levels
            .iter()
            .rev()
            .find(|&&n| lod.tri_count[n as usize] as f32 <= ratio * t)
            .unwrap_or(&levels[0]);
        let d = measured(&c.mesh, &lod, n, 50_000);
        assert!(
            d <= lod.error[n as usize],
            "ratio {ratio}: measured {d} > bound {}",
            lod.error[n as usize]
        );
    }
}

#[test]
fn cesium_man_bound_holds_in_skinned_poses() {
    let Some((c, lod, _)) = fixture("CesiumMan.glb") else {
        return;
    };
    let poses = lod::character_poses(&c);
    assert!(!poses.is_empty());
    let t = c.mesh.triangle_count() as f32;
    let levels = lod.offered_levels();
    for pose in [&poses[0], &poses[poses.len() / 2]] {
        let posed = SourceMesh {
            positions: pose.clone(),
            ..c.mesh.clone()
        };
        for ratio in [0.5f32, 0.1, 0.02] {
            let n = *levels
                .iter()
                .rev()
                .find(|&&n| lod.tri_count[n as usize] as f32 <= ratio * t)
                .unwrap_or(&levels[0]);
            let d = measured(&posed, &lod, n, 20_000);
            let bound = lod.error[n as usize];
            if d > bound {
                let positions: Vec<Vec3> = lod
                    .vertex_order
                    .iter()
                    .map(|&i| posed.positions[i as usize])
                    .collect();
                let mut tris = Vec::new();
                lod.extract(n, &mut tris);
                let full = measure::Surface {
                    positions: &posed.positions,
                    triangles: &posed.triangles,
                };
                let simp = measure::Surface {
                    positions: &positions,
                    triangles: &tris,
                };
                let bf = lod::geom::Bvh::new(&posed.positions, &posed.triangles);
                let bs = lod::geom::Bvh::new(&positions, &tris);
                eprintln!(
                    "full->simp {} simp->full {}",
                    measure::one_sided(&measure::sample(full, 20000, 1), &bs),
                    measure::one_sided(&measure::sample(simp, 20000, 2), &bf)
                );
            }
            assert!(
                d <= bound,
                "ratio {ratio}: posed measured {d} > bound {bound}"
            );
        }
    }
}

#[test]
fn a_character_is_cached_with_its_poses() {
    let Some(path) = crowd_core::assets::fixture_for_test("Fox.glb") else {
        return;
    };
    let c = crowd_core::import::load(&path).unwrap();
    let dir = std::env::temp_dir().join(format!("crowd-lod-cache-fox-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = LodOptions::default();
    let (a, _, first) = lod::cache::build_character_cached(&c, &o, Some(&dir)).unwrap();
    assert!(
        matches!(first, lod::cache::CacheOutcome::Built(_)),
        "{first:?}"
    );
    let (b, _, second) = lod::cache::build_character_cached(&c, &o, Some(&dir)).unwrap();
    assert!(
        matches!(second, lod::cache::CacheOutcome::Hit(_)),
        "{second:?}"
    );
    assert_eq!(a, b);
    assert_eq!(a, lod::build_for_character(&c, &o).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Prints a digest of each fixture's collapse order (qem) and checks it against the digest of the
/// order this builder is known to make, so that a speed change can show that the order is unchanged:
/// `cargo test -p crowd-core --test lod order_digests -- --ignored --nocapture`. A change that means
/// to change the order updates the table here (and `lod::cache::BUILDER_VERSION`, and LOD.md's
/// accuracy table, which was measured on the order of these digests).
#[test]
#[ignore]
fn order_digests() {
    use crowd_core::lod::{builder, cost, topology::Welded};
    const EXPECTED: [(&str, u64); 4] = [
        ("stanford-bunny.obj", 0xd23a_c287_cb83_978c),
        ("CesiumMan.glb", 0x7001_5ee6_e592_4993),
        ("Fox.glb", 0xa788_2d7a_517b_1e1c),
        ("spot.obj", 0xf6b4_df56_696c_db61),
    ];
    let mut wrong = Vec::new();
    for (name, expected) in EXPECTED {
        let Some(path) = crowd_core::assets::fixture_for_test(name) else {
            continue;
        };
        let ch = crowd_core::import::load(&path).unwrap();
        let t0 = std::time::Instant::now();
        let w = Welded::new(&ch.mesh, name).unwrap();
        let order = builder::order(
            &ch.mesh,
            &w,
            Box::new(cost::QuadricCost::new(&w)),
            &LodOptions::default(),
        );
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: u32| {
            for b in x.to_le_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
            }
        };
        for s in &order.steps {
            eat(s.group);
            eat(s.onto);
            for &(a, b) in &s.members {
                eat(a);
                eat(b);
            }
        }
        for &d in &order.face_death {
            eat(d);
        }
        println!(
            "{name}: {} steps, digest {h:016x}, stop {:?} ({:.0} ms in this profile)",
            order.steps.len(),
            order.stop,
            t0.elapsed().as_secs_f64() * 1e3
        );
        if h != expected {
            wrong.push(name);
        }
    }
    assert!(wrong.is_empty(), "collapse order changed for {wrong:?}");
}
