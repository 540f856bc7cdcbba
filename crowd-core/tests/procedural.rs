//! The procedural characters (issue 2, item 6): for random kinds and detail levels the mesh is one
//! closed, consistently outward-wound surface once seam partners are welded; weights are normalized
//! with valid joints; every joint moves vertices; the bounds hold the rest pose, which stands on y = 0;
//! the triangle count is near the detail asked for; no triangle is degenerate. And the clips: idle,
//! walk and run loop, keep the feet on (never under) the ground, walk with legs in antiphase and arms
//! countering, and move at the ground speed `gait` reports.

use crowd_core::anim::pose::Poser;
use crowd_core::anim::rest_skinning_matrices;
use crowd_core::anim::skin::skin_positions_lbs;
use crowd_core::clip::{ChannelTarget, Interpolation};
use crowd_core::procedural::{self, gait, gait_of, ProceduralKind, DETAIL_TOLERANCE};
use crowd_core::{validate, Character};
use glam::{Mat4, Vec3};
use proptest::prelude::*;
use std::collections::HashMap;

/// Weight above which a vertex counts as moved by a joint.
const MOVES: f32 = 0.25;

/// Every undirected edge of the welded mesh (seam partners merged) with its triangle count, and
/// every directed edge with its count.
/// Edge use counts keyed by welded vertex pair.
type EdgeCounts = HashMap<(u32, u32), u32>;

fn welded_edges(c: &Character) -> (EdgeCounts, EdgeCounts) {
    let g = &c.mesh.seams.group_of;
    let mut und = HashMap::new();
    let mut dir = HashMap::new();
    for t in &c.mesh.triangles {
        for k in 0..3 {
            let (a, b) = (g[t[k] as usize], g[t[(k + 1) % 3] as usize]);
            *und.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            *dir.entry((a, b)).or_insert(0) += 1;
        }
    }
    (und, dir)
}

fn signed_volume(c: &Character) -> f64 {
    let p = &c.mesh.positions;
    c.mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, d] = t.map(|i| p[i as usize].as_dvec3());
            a.dot(b.cross(d)) / 6.0
        })
        .sum()
}

/// Every check of the rest mesh; returns a description of the first failure.
fn check_mesh(c: &Character, detail: u32) -> Result<(), String> {
    validate::validate(c).map_err(|e| e.to_string())?;
    let m = &c.mesh;
    let joints = c.skeleton.joint_count();

    // Closed and consistently wound: each welded edge in exactly two triangles, once each way.
    let (und, dir) = welded_edges(c);
    if let Some((e, n)) = und.iter().find(|(_, n)| **n != 2) {
        return Err(format!("edge {e:?} is in {n} triangles"));
    }
    if let Some((e, n)) = dir.iter().find(|(_, n)| **n != 1) {
        return Err(format!(
            "directed edge {e:?} appears {n} times (inconsistent winding)"
        ));
    }
    // One connected surface, and a sphere's Euler characteristic (V - E + F = 2).
    let groups = m.seams.group_count() as i64;
    let euler = groups - und.len() as i64 + m.triangles.len() as i64;
    if euler != 2 {
        return Err(format!("Euler characteristic {euler}, not 2"));
    }
    let vol = signed_volume(c);
    if vol <= 0.0 {
        return Err(format!(
            "signed volume {vol} is not positive (winding points inward)"
        ));
    }

    // Seam partners share position and skin; the mesh really has UV seams.
    let mut split = 0;
    for g in 0..m.seams.group_count() as u32 {
        let vs = m.seams.group(g);
        split += usize::from(vs.len() > 1);
        for &v in vs {
            let (v, w) = (v as usize, vs[0] as usize);
            if m.positions[v] != m.positions[w]
                || m.weights[v] != m.weights[w]
                || m.joints[v] != m.joints[w]
            {
                return Err(format!("seam partners {v} and {w} differ"));
            }
        }
    }
    if split == 0 {
        return Err("no vertex is split by a UV seam".into());
    }

    // Weights: normalized, sorted, valid joints; each joint moves some vertex.
    let mut moved = vec![false; joints];
    for (v, (js, ws)) in m.joints.iter().zip(&m.weights).enumerate() {
        let sum: f32 = ws.iter().sum();
        if (sum - 1.0).abs() > 1e-4 {
            return Err(format!("vertex {v} weights sum to {sum}"));
        }
        if ws.windows(2).any(|w| w[0] < w[1]) {
            return Err(format!("vertex {v} weights {ws:?} are not sorted"));
        }
        for k in 0..4 {
            if ws[k] > 0.0 {
                if js[k] as usize >= joints {
                    return Err(format!("vertex {v} names joint {}", js[k]));
                }
                if ws[k] > MOVES {
                    moved[js[k] as usize] = true;
                }
            }
        }
    }
    if let Some(j) = moved.iter().position(|m| !m) {
        return Err(format!("joint {} moves no vertex", c.skeleton.names[j]));
    }

    // Bounds hold every vertex; the rest pose stands on y = 0.
    let (lo, hi) = m.bounds();
    if m.positions
        .iter()
        .any(|p| p.cmplt(lo).any() || p.cmpgt(hi).any())
    {
        return Err("a vertex lies outside the bounds".into());
    }
    if lo.y.abs() > 1e-6 {
        return Err(format!("the lowest vertex is at y = {}", lo.y));
    }

    // Triangle count near the detail.
    let t = m.triangles.len() as f32;
    if (t - detail as f32).abs() > DETAIL_TOLERANCE * detail as f32 {
        return Err(format!("{t} triangles for detail {detail}"));
    }

    // No degenerate triangle: three distinct surface points and a real area.
    let g = &m.seams.group_of;
    for (i, tri) in m.triangles.iter().enumerate() {
        let [a, b, d] = tri.map(|v| g[v as usize]);
        if a == b || b == d || a == d {
            return Err(format!("triangle {i} repeats a surface point"));
        }
        let [p, q, r] = tri.map(|v| m.positions[v as usize]);
        let area = 0.5 * (q - p).cross(r - p).length();
        if area <= 1e-9 {
            return Err(format!("triangle {i} has area {area}"));
        }
    }
    Ok(())
}

fn kind() -> impl Strategy<Value = ProceduralKind> {
    prop::sample::select(ProceduralKind::ALL.to_vec())
}

proptest! {
    // Each case builds a whole character (up to 50,000 triangles): 24 cases stay within seconds.
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn generated_meshes_are_closed_skinned_and_near_their_detail(
        kind in kind(),
        detail in 500u32..=50_000,
    ) {
        let c = procedural::generate(kind, detail).unwrap();
        prop_assert_eq!(c.name.as_str(), kind.name());
        if let Err(e) = check_mesh(&c, detail) {
            return Err(TestCaseError::fail(format!("{kind} at detail {detail}: {e}")));
        }
    }
}

#[test]
fn every_kind_at_the_ends_of_the_detail_range() {
    for kind in ProceduralKind::ALL {
        for detail in [procedural::MIN_DETAIL, 500, 5_000, 50_000] {
            let c = procedural::generate(kind, detail).unwrap();
            check_mesh(&c, detail).unwrap_or_else(|e| panic!("{kind} at {detail}: {e}"));
            eprintln!(
                "{kind} detail {detail}: {} triangles, {} vertices ({} points), {} joints",
                c.mesh.triangles.len(),
                c.mesh.vertex_count(),
                c.source_vertices,
                c.skeleton.joint_count()
            );
        }
    }
}

#[test]
fn humanoid_shape_skeleton_and_materials() {
    let c = procedural::humanoid(5_000).unwrap();
    assert!(c.skeleton.joint_count() >= 20);
    let (lo, hi) = c.mesh.bounds();
    let height = hi.y - lo.y;
    assert!((1.7..1.9).contains(&height), "height {height}");
    // Facing +Z: the toes reach further forward than the heels reach back.
    assert!(hi.z > -lo.z, "bounds {lo} {hi}");
    // Left is +X and the mesh is mirror-symmetric.
    assert!((hi.x + lo.x).abs() < 1e-3, "bounds {lo} {hi}");
    for name in [
        "pelvis",
        "spine_01",
        "spine_02",
        "spine_03",
        "neck",
        "head",
        "clavicle_l",
        "upperarm_l",
        "forearm_l",
        "hand_l",
        "upperarm_r",
        "forearm_r",
        "hand_r",
        "thigh_l",
        "calf_l",
        "foot_l",
        "thigh_r",
        "calf_r",
        "foot_r",
    ] {
        assert!(
            c.skeleton.names.iter().any(|n| n == name),
            "no joint {name}"
        );
    }
    let hand = c.skeleton.names.iter().position(|n| n == "hand_l").unwrap();
    let pos = |j: usize| {
        let mut m = Mat4::IDENTITY;
        let mut k = Some(j);
        while let Some(i) = k {
            m = c.skeleton.rest[i].matrix() * m;
            k = c.skeleton.parents[i].map(|p| p as usize);
        }
        m.w_axis.truncate()
    };
    assert!(pos(hand).x > 0.3, "the left hand is on +X");
    // Several light, untextured materials, each used.
    assert!(c.materials.len() >= 2);
    for (i, mat) in c.materials.iter().enumerate() {
        assert!(mat.texture.is_none());
        assert!(
            mat.base_color[..3].iter().all(|&x| x >= 0.5),
            "{} is dark",
            mat.name
        );
        assert!(
            c.mesh.vertex_materials.contains(&(i as u32)),
            "{} unused",
            mat.name
        );
    }
}

#[test]
fn rest_pose_is_the_bind_pose() {
    for kind in ProceduralKind::ALL {
        let c = procedural::generate(kind, 2_000).unwrap();
        let mut mats = Vec::new();
        rest_skinning_matrices(&c.skeleton, &mut mats);
        for (j, m) in mats.iter().enumerate() {
            assert!(m.abs_diff_eq(Mat4::IDENTITY, 1e-5), "{kind} joint {j}: {m}");
        }
    }
}

#[test]
fn clips_are_looping_linear_keyframes() {
    for kind in ProceduralKind::ALL {
        let c = procedural::generate(kind, 1_000).unwrap();
        for name in ["idle", "walk", "run"] {
            let clip = &c.clips[c
                .clip_index(name)
                .unwrap_or_else(|| panic!("{kind} has no {name}"))];
            assert!(clip.looping && clip.duration > 0.0);
            assert!(clip.keys() >= 17, "{kind} {name}: {} keys", clip.keys());
            let max_t = clip
                .channels
                .iter()
                .map(|ch| *ch.times.last().unwrap())
                .fold(0.0, f32::max);
            assert_eq!(max_t, clip.duration);
            let rotations = clip
                .channels
                .iter()
                .filter(|ch| ch.target == ChannelTarget::Rotation)
                .count();
            assert!(
                rotations >= 6,
                "{kind} {name}: {rotations} rotation channels"
            );
            assert!(clip
                .channels
                .iter()
                .any(|ch| ch.target == ChannelTarget::Translation && ch.joint == 0));
            for ch in &clip.channels {
                assert_eq!(ch.interpolation, Interpolation::Linear);
                assert_eq!(ch.times[0], 0.0);
                // The loop closes: the last key is the first.
                let (a, b) = (ch.values[0], *ch.values.last().unwrap());
                let same = (0..4).all(|i| (a[i] - b[i]).abs() < 1e-5);
                assert!(
                    same,
                    "{kind} {name} joint {} does not loop: {a:?} {b:?}",
                    ch.joint
                );
            }
        }
    }
}

/// Lowest skinned vertex over a clip, sampled `n` times: `(min, max)` of it.
fn lowest_over_clip(c: &Character, clip: usize, n: usize) -> (f32, f32) {
    let mut poser = Poser::new(&c.skeleton);
    let (mut mats, mut pos) = (Vec::new(), Vec::new());
    let d = c.clips[clip].duration;
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for i in 0..n {
        poser.skinning(Some(&c.clips[clip]), d * i as f32 / n as f32, &mut mats);
        skin_positions_lbs(&c.mesh, &mats, &mut pos);
        let y = pos.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
        lo = lo.min(y);
        hi = hi.max(y);
    }
    (lo, hi)
}

#[test]
fn feet_stay_on_the_ground() {
    for kind in ProceduralKind::ALL {
        let c = procedural::generate(kind, 3_000).unwrap();
        for name in ["idle", "walk", "run"] {
            let i = c.clip_index(name).unwrap();
            let (lo, hi) = lowest_over_clip(&c, i, 48);
            eprintln!("{kind} {name}: lowest vertex between {lo:.4} and {hi:.4} m");
            // Never through the floor by more than skinning's blend of the sole.
            assert!(lo > -0.01, "{kind} {name} sinks to {lo}");
            // Planted except in a run's flight.
            let flight = if name == "run" { 0.06 } else { 0.01 };
            assert!(hi < flight, "{kind} {name} floats at {hi}");
        }
    }
}

fn joint_world(c: &Character, clip: usize, t: f32) -> Vec<Vec3> {
    let mut poser = Poser::new(&c.skeleton);
    poser
        .sample_globals(Some(&c.clips[clip]), t)
        .iter()
        .map(|m| m.w_axis.truncate().as_vec3())
        .collect()
}

#[test]
fn gaits_are_mirror_symmetric_half_a_cycle_apart() {
    // Legs in antiphase: each left joint at time t is where the mirrored right joint is half a
    // cycle later (and the whole pose with it).
    for kind in ProceduralKind::ALL {
        let c = procedural::generate(kind, 1_500).unwrap();
        let names = &c.skeleton.names;
        for name in ["walk", "run"] {
            let clip = c.clip_index(name).unwrap();
            let d = c.clips[clip].duration;
            for i in 0..12 {
                let t = d * i as f32 / 12.0;
                let (now, later) = (joint_world(&c, clip, t), joint_world(&c, clip, t + d / 2.0));
                for (j, n) in names.iter().enumerate() {
                    let Some(stem) = n.strip_suffix("_l") else {
                        continue;
                    };
                    let r = names
                        .iter()
                        .position(|m| *m == format!("{stem}_r"))
                        .unwrap();
                    let mirrored = later[r] * Vec3::new(-1.0, 1.0, 1.0);
                    assert!(
                        now[j].distance(mirrored) < 2e-3,
                        "{kind} {name} t={t}: {n} at {} but {stem}_r half a cycle later at {}",
                        now[j],
                        later[r]
                    );
                }
            }
        }
    }
}

#[test]
fn humanoid_arms_counter_the_legs() {
    let c = procedural::humanoid(1_500).unwrap();
    let j = |n: &str| c.skeleton.names.iter().position(|m| m == n).unwrap();
    let (foot, hand) = (j("foot_l"), j("hand_l"));
    for name in ["walk", "run"] {
        let clip = c.clip_index(name).unwrap();
        let d = c.clips[clip].duration;
        let samples: Vec<(f32, f32)> = (0..40)
            .map(|i| {
                let p = joint_world(&c, clip, d * i as f32 / 40.0);
                (p[foot].z, p[hand].z)
            })
            .collect();
        let mean =
            |f: fn(&(f32, f32)) -> f32| samples.iter().map(f).sum::<f32>() / samples.len() as f32;
        let (mf, mh) = (mean(|s| s.0), mean(|s| s.1));
        let cov: f32 = samples.iter().map(|s| (s.0 - mf) * (s.1 - mh)).sum();
        let vf: f32 = samples.iter().map(|s| (s.0 - mf).powi(2)).sum();
        let vh: f32 = samples.iter().map(|s| (s.1 - mh).powi(2)).sum();
        let corr = cov / (vf * vh).sqrt();
        assert!(
            corr < -0.7,
            "{name}: left hand and left foot correlate {corr}"
        );
        let swing = samples
            .iter()
            .map(|s| s.1)
            .fold(f32::NEG_INFINITY, f32::max)
            - samples.iter().map(|s| s.1).fold(f32::INFINITY, f32::min);
        assert!(swing > 0.1, "{name}: the hand swings only {swing} m");
    }
}

/// How much a planted vertex slides when the character moves at `speed`: over the samples where the
/// lowest vertex is within 2 mm of the floor and not rising or falling (a foot leaving or reaching the
/// ground is not planted), the mean of |its velocity along Z + speed|, relative to `speed`. Zero for
/// feet that stay put on the ground.
fn slip(c: &Character, clip: usize, speed: f32) -> f32 {
    let n = 96;
    let d = c.clips[clip].duration;
    let dt = d / n as f32;
    let mut poser = Poser::new(&c.skeleton);
    let (mut mats, mut now, mut next) = (Vec::new(), Vec::new(), Vec::new());
    let (mut sum, mut count) = (0.0, 0);
    for i in 0..n {
        poser.skinning(Some(&c.clips[clip]), i as f32 * dt, &mut mats);
        skin_positions_lbs(&c.mesh, &mats, &mut now);
        poser.skinning(Some(&c.clips[clip]), (i as f32 + 0.1) * dt, &mut mats);
        skin_positions_lbs(&c.mesh, &mats, &mut next);
        let (v, p) = now
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.y.total_cmp(&b.1.y))
            .unwrap();
        let vy = (next[v].y - p.y) / (0.1 * dt);
        if p.y < 0.002 && vy.abs() < 0.05 {
            let vz = (next[v].z - p.z) / (0.1 * dt);
            sum += (vz + speed).abs();
            count += 1;
        }
    }
    assert!(
        count > n / 8,
        "the feet are planted in only {count} of {n} samples"
    );
    sum / count as f32 / speed
}

#[test]
fn gait_reports_the_speed_the_feet_show() {
    for kind in ProceduralKind::ALL {
        let c = procedural::generate(kind, 3_000).unwrap();
        let idle = gait_of(&c, "idle").unwrap();
        let walk = gait_of(&c, "walk").unwrap();
        let run = gait_of(&c, "run").unwrap();
        eprintln!(
            "{kind}: idle {:.3} m/s; walk {:.3} m/s, stride {:.3} m per {:.2} s; run {:.3} m/s, stride {:.3} m per {:.2} s",
            idle.ground_speed, walk.ground_speed, walk.stride_length, walk.cycle_s,
            run.ground_speed, run.stride_length, run.cycle_s
        );
        assert!(
            idle.ground_speed.abs() < 0.05,
            "{kind} idle moves at {}",
            idle.ground_speed
        );
        let height = c.height();
        assert!(
            walk.ground_speed > 0.4 * height,
            "{kind} walks at {}",
            walk.ground_speed
        );
        assert!(
            run.ground_speed > 1.3 * walk.ground_speed,
            "{kind} runs at {}",
            run.ground_speed
        );
        assert!((walk.stride_length - walk.ground_speed * walk.cycle_s).abs() < 1e-5);
        for (name, g) in [("walk", walk), ("run", run)] {
            let s = slip(&c, c.clip_index(name).unwrap(), g.ground_speed);
            eprintln!(
                "{kind} {name}: planted vertex slips {:.1}% of the ground speed",
                100.0 * s
            );
            assert!(
                s < 0.2,
                "{kind} {name}: the planted foot slides, {s} of the ground speed"
            );
        }
    }
    let c = procedural::quadruped(1_000).unwrap();
    assert!(gait(&c, 7).is_err());
}

#[test]
fn generation_is_deterministic() {
    let a = procedural::quadruped(4_000).unwrap();
    let b = procedural::quadruped(4_000).unwrap();
    assert_eq!(a, b);
}
