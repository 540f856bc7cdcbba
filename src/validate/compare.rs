//! The comparison of DESIGN.md "Agreement between the backends": two frames of the same request,
//! quantity by quantity, with near ties found by their margins and exempted, counted.
//!
//! Near ties:
//! - culling: an instance kept by one side and culled by the other is exempt when its margin
//!   ([`super::reference::margin`], the signed `min_k (n_k . c + d_k + r)`) is within
//!   `cull_eps * (|c| + r + 1)`: a few ulps of the numbers the margin is made of;
//! - levels: an instance whose `n_i` differs is exempt when the other side's `n_i` lies between the
//!   least and the largest level the policy gives it when every candidate's distance is nudged by a
//!   relative `policy_eps` (uniformly up and down, and in two opposite per-instance patterns, so
//!   both a per-instance rounding and the budget's global threshold move), on the candidate sets of
//!   both sides (which differ only by cull near ties); and where a budget couples the instances,
//!   an instance whose `n_i` differs because such a near tie handed its vertices on to it
//!   ([`passed_on`]: the totals equal, the other differences at most what the near ties moved).
//!
//! Images ([`compare_images`]): a character pixel agrees when its colour is within `color` and its
//! depth within [`DepthSlack::allowed`] (1e-5, plus the position tolerance through the depth
//! buffer's slope, plus the depth gradient times the vertices' screen motion and one snapping
//! step). A disagreeing pixel is exempt, counted, where the tolerated positions cannot decide it:
//! the surface may move half a pixel ([`Tolerances::unresolved_px`]), the depth buffer cannot
//! separate surfaces 1% of a height apart ([`Tolerances::unresolved_depth`]), or a character meets
//! the ground within the two grounds' own depth disagreement. The rest must stay within
//! [`Tolerances::pixel_allowance`]: 0.5% of the covered pixels, never fewer than 2.
//!
//! A frame a backend clamped to its capacities (`FrameOutput::overflow`) is compared on the plan
//! prefix it drew; the report says so in [`Report::clamped`] and checks the overflow count.

use super::backend::{FrameImage, FrameOutput, FrameRequest};
use super::depth::{vertex_reach, DepthSlack};
use super::reference::{clip_of, levels, margin};
use super::report::{Quantity, Report};
use crowd_core::cull::Frustum;
use crowd_core::frame::FramePlan;
use crowd_core::policy::Candidate;
use crowd_core::pool::CharacterPool;
use crowd_core::scene::instance::sphere_relative;
use crowd_core::shading::GROUND_ID;
use std::collections::{HashMap, HashSet};

/// The tolerances of the comparison (defaults: DESIGN.md's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Cull near-tie band, relative to `|centre| + radius + 1` (world units).
    pub cull_eps: f32,
    /// Relative nudge of the distances when looking for level near ties.
    pub policy_eps: f32,
    /// Positions: largest distance over the instance's height (character height times scale),
    /// plus [`Tolerances::position_ulps`] roundings of the coordinates' own size.
    pub position: f32,
    /// Positions: `f32` roundings of the largest coordinate allowed on top of
    /// [`Tolerances::position`] (two independent `f32` results of the same point differ by about
    /// that; 1e-5 of a 1.8 m character is one rounding at 150 m from the camera).
    pub position_ulps: f32,
    /// As [`Tolerances::position_ulps`] for DQS: crowd-cpu's DQS carries the camera-relative
    /// translation inside the dual quaternion, whose decoding loses about 3 bits (measured: up to
    /// 7 roundings of the distance), so far instances need more than LBS.
    pub position_ulps_dqs: f32,
    /// Normals: largest distance between the unit normals.
    pub normal: f32,
    /// Colour: largest difference per channel, in 1/255 steps.
    pub color: u8,
    /// Depth: largest difference in depth-buffer units, on top of the position tolerance carried
    /// through the projection's slope at the pixel (see [`DepthSlack`]: the flat 1e-5 alone is
    /// stricter than the positions next to the near plane).
    pub depth: f32,
    /// Least fraction of the character pixels that must agree (colour and depth each).
    pub pixel_fraction: f64,
    /// Disagreeing pixels always allowed, however few pixels are covered (the fraction alone
    /// allows none below 200 pixels): see [`Tolerances::pixel_allowance`].
    pub min_pixels: u64,
    /// A disagreeing pixel where the position tolerance moves the surface this many pixels on
    /// screen or more ([`DepthSlack::reach_px`]) is exempt, counted (positions within tolerance do
    /// not decide which surface covers its centre).
    pub unresolved_px: f32,
    /// A pixel whose two depths agree but whose colours or owners do not is exempt, counted, where
    /// the depth buffer cannot separate surfaces this fraction of the owner's height apart
    /// ([`DepthSlack::resolution`]): which surface wins the depth test there is rounding.
    pub unresolved_depth: f32,
}

impl Tolerances {
    /// Disagreeing pixels allowed among `covered`: `(1 - pixel_fraction) * covered`, at least
    /// [`Tolerances::min_pixels`].
    pub fn pixel_allowance(&self, covered: u64) -> u64 {
        (((1.0 - self.pixel_fraction) * covered as f64).floor() as u64).max(self.min_pixels)
    }
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            cull_eps: 1e-6,
            policy_eps: 1e-5,
            position: 1e-5,
            position_ulps: 4.0,
            position_ulps_dqs: 16.0,
            normal: 1e-4,
            color: 1,
            depth: 1e-5,
            pixel_fraction: 0.995,
            min_pixels: 2,
            unresolved_px: 0.5,
            unresolved_depth: 0.01,
        }
    }
}

/// Names of the quantities, as they appear in a report.
pub mod names {
    /// Culled set.
    pub const CULL: &str = "culled set";
    /// Plan offsets are the prefix sums (each side on its own).
    pub const OFFSETS: &str = "plan offsets";
    /// Vertex counts.
    pub const N: &str = "n_i";
    /// Triangle counts.
    pub const T: &str = "t_i";
    /// Instance-local indices.
    pub const INDICES: &str = "indices";
    /// Skinned positions.
    pub const POSITIONS: &str = "positions";
    /// Skinned normals.
    pub const NORMALS: &str = "normals";
    /// UV, material, flags and slot of each vertex.
    pub const ATTRIBUTES: &str = "vertex attributes";
    /// Image colour.
    pub const COLOR: &str = "image colour";
    /// Image depth.
    pub const DEPTH: &str = "image depth";
    /// A clamped frame's report of what it dropped.
    pub const CAPACITY: &str = "capacity clamp";
}

fn candidate(
    pool: &CharacterPool,
    request: &FrameRequest<'_>,
    id: u32,
    factor: f32,
) -> Option<Candidate> {
    let inst = request.instances.get(id as usize)?;
    let clip = clip_of(pool, inst)?;
    let s = sphere_relative(inst, clip.bounds, request.camera.position, request.time);
    Some(Candidate {
        id,
        character: inst.character,
        distance: s.center.length() * factor,
        radius: s.radius,
        scale: inst.scale,
    })
}

/// A per-instance sign, +1 or -1, from a hash of the id.
fn sign(id: u32) -> f32 {
    let h = (id as u64 ^ 0x9e37_79b9_7f4a_7c15).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    if (h >> 31) & 1 == 0 {
        1.0
    } else {
        -1.0
    }
}

/// The range of levels each instance gets over the nudged runs of the policy.
fn level_ranges(
    pool: &CharacterPool,
    request: &FrameRequest<'_>,
    sets: [&[u32]; 2],
    eps: f32,
) -> HashMap<u32, (u32, u32)> {
    let mut range: HashMap<u32, (u32, u32)> = HashMap::new();
    let patterns: [&dyn Fn(u32) -> f32; 5] = [
        &|_| 1.0,
        &|_| 1.0 + eps,
        &|_| 1.0 - eps,
        &|id| 1.0 + eps * sign(id),
        &|id| 1.0 - eps * sign(id),
    ];
    for ids in sets {
        for f in patterns {
            let cands: Vec<Candidate> = ids
                .iter()
                .filter_map(|&id| candidate(pool, request, id, f(id)))
                .collect();
            for (c, n) in cands.iter().zip(levels(pool, request, &cands)) {
                let r = range.entry(c.id).or_insert((n, n));
                r.0 = r.0.min(n);
                r.1 = r.1.max(n);
            }
        }
    }
    range
}

/// The instances whose `n_i` differs only because a near tie elsewhere handed its vertices on
/// through a budget that couples the instances (the paper's policy, or any policy under a frame
/// budget): the paper's remainder goes out in instance order, so a near tie that leaves one
/// side two vertices more lets that side raise another instance by one step (session 9's run:
/// instance 2761 at 82 or 80 vertices, a nudge's range, and so instance 1816 at 57 or 59).
/// They are exempt when, over the instances both sides drew, the two totals are equal (the
/// budget spent the same) and the other differences add up to at most what the near ties moved.
fn passed_on(
    request: &FrameRequest<'_>,
    a: &FramePlan,
    b: &FramePlan,
    both: &[(u32, usize, usize)],
    nudged: impl Fn(u32, u32, u32) -> bool,
) -> HashSet<u32> {
    let coupled = request.budget.is_some()
        || matches!(request.policy, crowd_core::policy::PolicySpec::Paper { .. });
    if !coupled {
        return HashSet::new();
    }
    let (mut total_a, mut total_b, mut moved, mut rest) = (0u64, 0u64, 0u64, 0u64);
    let mut others = HashSet::new();
    for &(id, s, t) in both {
        let (na, nb) = (a.instances[s].n, b.instances[t].n);
        total_a += u64::from(na);
        total_b += u64::from(nb);
        if na == nb {
            continue;
        }
        if nudged(id, na, nb) {
            moved += u64::from(na.abs_diff(nb));
        } else {
            rest += u64::from(na.abs_diff(nb));
            others.insert(id);
        }
    }
    if total_a == total_b && rest <= moved {
        others
    } else {
        HashSet::new()
    }
}

fn check_offsets(q: &mut Quantity, side: &str, plan: &FramePlan) {
    let (mut v, mut t) = (0u64, 0u64);
    for (slot, e) in plan.instances.iter().enumerate() {
        let ok = e.vertex_offset as u64 == v && e.index_offset as u64 == 3 * t;
        q.record(ok, false, 0.0, || {
            format!(
                "{side}: slot {slot} (instance {}) at vertex {} index {}, expected {v} and {}",
                e.id,
                e.vertex_offset,
                e.index_offset,
                3 * t
            )
        });
        v += e.n as u64;
        t += e.t as u64;
    }
    let totals = plan.vertices == v && plan.triangles == t;
    q.record(totals, false, 0.0, || {
        format!(
            "{side}: totals {} vertices {} triangles, the entries sum to {v} and {t}",
            plan.vertices, plan.triangles
        )
    });
}

/// Compares frame `b` against frame `a`, both drawn for `request` from `pool`.
pub fn compare(
    pool: &CharacterPool,
    request: &FrameRequest<'_>,
    a: &FrameOutput,
    b: &FrameOutput,
    tol: &Tolerances,
) -> Report {
    let mut report = Report {
        a: a.backend.clone(),
        b: b.backend.clone(),
        instances: request.instances.len(),
        ..Report::default()
    };
    let cam = &request.camera;
    let eye = cam.position;
    let frustum = Frustum::from_view_proj(&cam.view_proj_relative());

    // Plans: each side's slot of every visible instance.
    let slots = |p: &FramePlan| -> HashMap<u32, usize> {
        p.instances
            .iter()
            .enumerate()
            .map(|(s, e)| (e.id, s))
            .collect()
    };
    let (sa, sb) = (slots(&a.plan), slots(&b.plan));

    let mut offsets = Quantity::new(names::OFFSETS, "-", "exact prefix sums");
    check_offsets(&mut offsets, "a", &a.plan);
    check_offsets(&mut offsets, "b", &b.plan);

    // A side that dropped plan entries for its capacities (by design: crowd-gpu clamps a frame over
    // its buffers and reports it) has a prefix of the plan: the other side's entries past it are
    // "clamped", checked by the capacity quantity instead of the culled set.
    let clamped_ids = |x: &FrameOutput, other: &FrameOutput| -> HashSet<u32> {
        if x.overflow == 0 {
            return HashSet::new();
        }
        other
            .plan
            .instances
            .iter()
            .skip(x.plan.instances.len())
            .map(|e| e.id)
            .collect()
    };
    let (clamped_a, clamped_b) = (clamped_ids(a, b), clamped_ids(b, a));

    // Culling.
    let mut cull = Quantity::new(
        names::CULL,
        "m (margin)",
        &format!("identical; |margin| <= {:e} (|c|+r+1) exempt", tol.cull_eps),
    );
    for (id, inst) in request.instances.iter().enumerate() {
        let id = id as u32;
        let (va, vb) = (sa.contains_key(&id), sb.contains_key(&id));
        if va != vb && (clamped_a.contains(&id) || clamped_b.contains(&id)) {
            continue;
        }
        let m = margin(pool, &frustum, inst, eye, request.time).unwrap_or(f32::NAN);
        let band = clip_of(pool, inst).map_or(0.0, |c| {
            let s = sphere_relative(inst, c.bounds, eye, request.time);
            tol.cull_eps * (s.center.length() + s.radius + 1.0)
        });
        let diff = if va == vb { 0.0 } else { m.abs() as f64 };
        cull.record(va == vb, m.abs() <= band, diff, || {
            format!(
                "instance {id}: {} by a, {} by b, margin {m:e} (band {band:e})",
                if va { "kept" } else { "culled" },
                if vb { "kept" } else { "culled" }
            )
        });
    }

    // Levels.
    let mut nq = Quantity::new(
        names::N,
        "vertices",
        &format!(
            "identical; within the levels of a {:e} nudge exempt",
            tol.policy_eps
        ),
    );
    let mut tq = Quantity::new(names::T, "triangles", "identical where n_i agrees");
    let both: Vec<(u32, usize, usize)> = a
        .plan
        .instances
        .iter()
        .enumerate()
        .filter_map(|(s, e)| sb.get(&e.id).map(|&t| (e.id, s, t)))
        .collect();
    let any_n_differs = both
        .iter()
        .any(|&(_, s, t)| a.plan.instances[s].n != b.plan.instances[t].n);
    let ranges = if any_n_differs {
        let ids = |p: &FramePlan| p.instances.iter().map(|e| e.id).collect::<Vec<_>>();
        let (ia, ib) = (ids(&a.plan), ids(&b.plan));
        level_ranges(pool, request, [&ia, &ib], tol.policy_eps)
    } else {
        HashMap::new()
    };
    let nudged = |id: u32, na: u32, nb: u32| {
        ranges
            .get(&id)
            .is_some_and(|&(lo, hi)| (lo..=hi).contains(&nb) && (lo..=hi).contains(&na))
    };
    let passed_on = passed_on(request, &a.plan, &b.plan, &both, nudged);
    let mut same_n = Vec::new();
    for &(id, s, t) in &both {
        let (ea, eb) = (&a.plan.instances[s], &b.plan.instances[t]);
        let agree = ea.n == eb.n;
        let exempt = nudged(id, ea.n, eb.n) || passed_on.contains(&id);
        nq.record(agree, exempt, (ea.n as f64 - eb.n as f64).abs(), || {
            format!(
                "instance {id}: n {} (a) vs {} (b), nudged range {:?}",
                ea.n,
                eb.n,
                ranges.get(&id)
            )
        });
        if agree {
            tq.record(
                ea.t == eb.t,
                false,
                (ea.t as f64 - eb.t as f64).abs(),
                || {
                    format!(
                        "instance {id}: t {} (a) vs {} (b) at n {}",
                        ea.t, eb.t, ea.n
                    )
                },
            );
            if ea.t == eb.t {
                same_n.push((id, s, t));
            }
        }
    }
    report.decisions = request.instances.len() as u64 + both.len() as u64;
    report.near_ties = cull.exempt + nq.exempt;

    // Capacities: a side that says it dropped N entries dropped exactly the other side's last N
    // (give or take the cull near ties, which shift the plan's length).
    let mut capq = Quantity::new(
        names::CAPACITY,
        "entries",
        "entries dropped = the side's reported overflow (a clamped frame compares its prefix)",
    );
    for (side, x, dropped) in [("a", a, &clamped_a), ("b", b, &clamped_b)] {
        if x.overflow == 0 && x.capped.is_empty() {
            continue;
        }
        let diff = (dropped.len() as f64 - x.overflow as f64).abs();
        capq.record(diff <= cull.exempt as f64, false, diff, || {
            format!(
                "{side}: reports {} entries dropped for its capacities, the other side has {} more",
                x.overflow,
                dropped.len()
            )
        });
        if x.overflow > 0 {
            report.clamped.push(format!(
                "{side} ({}) dropped {} plan entries for its capacities ({}); those instances and \
                 the images are not compared",
                x.backend,
                x.overflow,
                if x.capped.is_empty() {
                    "nothing capped".to_string()
                } else {
                    x.capped.join("; ")
                }
            ));
        }
    }

    // Indices, positions, normals, attributes, for every instance whose n_i (and t_i) agree.
    let mut iq = Quantity::new(
        names::INDICES,
        "indices",
        "identical instance-local indices",
    );
    let ulps = match request.method {
        crowd_core::anim::SkinMethod::Linear => tol.position_ulps,
        crowd_core::anim::SkinMethod::DualQuat => tol.position_ulps_dqs,
    };
    let mut pq = Quantity::new(
        names::POSITIONS,
        "x height",
        &format!(
            "{:e} of the instance height + {} ulp of the coordinates",
            tol.position, ulps
        ),
    );
    let mut normq = Quantity::new(names::NORMALS, "unit", &format!("{:e}", tol.normal));
    let mut attq = Quantity::new(
        names::ATTRIBUTES,
        "-",
        "identical uv, material, flags; slot = own plan slot",
    );
    for &(id, s, t) in &same_n {
        let (ea, eb) = (&a.plan.instances[s], &b.plan.instances[t]);
        let inst = &request.instances[id as usize];
        let (ia0, ib0) = (ea.index_offset as usize, eb.index_offset as usize);
        let len = 3 * ea.t as usize;
        let (ia, ib) = (a.indices.get(ia0..ia0 + len), b.indices.get(ib0..ib0 + len));
        let (bad, first) = match (ia, ib) {
            (Some(x), Some(y)) => {
                let mut bad = 0u64;
                let mut first = None;
                for (k, (&i, &j)) in x.iter().zip(y).enumerate() {
                    let (li, lj) = (
                        i.wrapping_sub(ea.vertex_offset),
                        j.wrapping_sub(eb.vertex_offset),
                    );
                    if li != lj {
                        bad += 1;
                        first.get_or_insert((k, li, lj));
                    }
                }
                (bad, first)
            }
            _ => (len as u64, None),
        };
        iq.record(bad == 0, false, bad as f64, || match first {
            Some((k, li, lj)) => format!(
                "instance {id}: {bad} of {len} indices differ; first at {k}: {li} (a) vs {lj} (b)"
            ),
            None => format!("instance {id}: index range {ia0}+{len} or {ib0}+{len} out of bounds"),
        });

        let height = instance_height(pool, inst);
        let n = ea.n as usize;
        let (va0, vb0) = (ea.vertex_offset as usize, eb.vertex_offset as usize);
        let (xa, xb) = (a.vertices.get(va0..va0 + n), b.vertices.get(vb0..vb0 + n));
        let (Some(xa), Some(xb)) = (xa, xb) else {
            pq.record(false, false, f64::INFINITY, || {
                format!("instance {id}: vertex range out of bounds")
            });
            continue;
        };
        for (k, (u, v)) in xa.iter().zip(xb).enumerate() {
            let dp = dist(u.position, v.position) / height;
            let size = u
                .position
                .iter()
                .chain(&v.position)
                .fold(0f32, |m, x| m.max(x.abs()));
            let allowed = tol.position + ulps * f32::EPSILON * size / height;
            pq.record(dp <= allowed, false, dp as f64, || {
                format!(
                    "instance {id} vertex {k}: {:?} (a) vs {:?} (b), {dp:e} of height {height}",
                    u.position, v.position
                )
            });
            let dn = dist(u.normal, v.normal);
            normq.record(dn <= tol.normal, false, dn as f64, || {
                format!(
                    "instance {id} vertex {k}: normal {:?} (a) vs {:?} (b)",
                    u.normal, v.normal
                )
            });
            let same = u.uv == v.uv
                && u.material == v.material
                && u._pad == v._pad
                && u.slot == s as u32
                && v.slot == t as u32;
            attq.record(same, false, 0.0, || {
                format!(
                    "instance {id} vertex {k}: uv {:?}/{:?} material {}/{} flags {:?}/{:?} slot {}/{} (plan slots {s}/{t})",
                    u.uv, v.uv, u.material, v.material, u._pad, v._pad, u.slot, v.slot
                )
            });
        }
    }

    report.quantities = vec![offsets, cull, nq, tq, iq, pq, normq, attq];
    if capq.compared > 0 {
        report.quantities.push(capq);
    }
    let whole = a.overflow == 0 && b.overflow == 0;
    if let (Some(ia), Some(ib), true) = (&a.image, &b.image, whole) {
        let heights = |p: &FramePlan| -> Vec<f32> {
            p.instances
                .iter()
                .map(|e| instance_height(pool, &request.instances[e.id as usize]))
                .collect()
        };
        let reach = |x: &FrameOutput| -> Vec<f32> {
            x.plan
                .instances
                .iter()
                .map(|e| {
                    let h = instance_height(pool, &request.instances[e.id as usize]);
                    let r = e.vertex_offset as usize..(e.vertex_offset + e.n) as usize;
                    let v = x.vertices.get(r).unwrap_or(&[]);
                    vertex_reach(cam, tol.position, ulps, h, v)
                })
                .collect()
        };
        let slack = DepthSlack::new(
            cam,
            tol.depth,
            tol.position,
            ulps,
            [heights(&a.plan), heights(&b.plan)],
            [reach(a), reach(b)],
        );
        let (c, d) = compare_images(ia, ib, &a.plan, &b.plan, tol, &slack);
        report.quantities.push(c);
        report.quantities.push(d);
    }
    report.ok = report.quantities.iter().all(|q| q.ok);
    report
}

/// The height the position tolerance is relative to: the character's height times |scale| (1 when
/// that is not positive, or the character is missing).
fn instance_height(pool: &CharacterPool, inst: &crowd_core::frame::InstanceRecord) -> f32 {
    let h = pool
        .characters
        .get(inst.character as usize)
        .map_or(1.0, |c| c.height)
        * inst.scale.abs();
    if h > 0.0 {
        h
    } else {
        1.0
    }
}

/// Whether pixel `px`, ground on one side and a character on the other, is a contact of the two
/// that the backends' ground depths cannot order: the character's depth is within the ground
/// depths' own disagreement (largest over the pixels within 2 of `px` that both sides show as
/// ground) plus `allowed` of the ground's depth. Why: the ground (`GroundMesh::around_camera`, as
/// wide as the far distance) is clipped at the near plane in `f32` by each backend, so its depth is
/// off by up to a pixel's depth gradient on either (measured when it was still two triangles
/// reaching past the far plane: 1.5e-4 and 2.1e-4 around the exact plane's 0.9910 with a 30 km
/// ground); where a character's feet meet it, which wins is that rounding.
fn ground_contact(a: &FrameImage, b: &FrameImage, px: usize, allowed: f32) -> bool {
    let (ga, gb) = (a.ids[px] == GROUND_ID, b.ids[px] == GROUND_ID);
    let (ca, cb) = (a.ids[px] < GROUND_ID, b.ids[px] < GROUND_ID);
    if !((ga && cb) || (gb && ca)) {
        return false;
    }
    let (w, h) = (a.width as i64, a.height as i64);
    let (x, y) = ((px as i64) % w, (px as i64) / w);
    let mut spread = None::<f32>;
    for dy in -2..=2 {
        for dx in -2..=2 {
            let (qx, qy) = (x + dx, y + dy);
            if qx < 0 || qy < 0 || qx >= w || qy >= h {
                continue;
            }
            let q = (qy * w + qx) as usize;
            if a.ids[q] == GROUND_ID && b.ids[q] == GROUND_ID {
                let e = (a.depth[q] - b.depth[q]).abs();
                spread = Some(spread.map_or(e, |s: f32| s.max(e)));
            }
        }
    }
    let Some(spread) = spread else {
        return false;
    };
    (a.depth[px] - b.depth[px]).abs() <= spread + allowed
}

/// The largest depth change from pixel `px` to a 4-neighbour owned by the same slot, in `image`
/// (0 where no neighbour shares its owner): the surface's depth gradient per pixel, from above.
fn depth_gradient(image: &FrameImage, px: usize) -> f32 {
    let (w, h) = (image.width as usize, image.height as usize);
    let (x, y) = (px % w, px / w);
    let own = image.ids[px];
    let d = image.depth[px];
    let mut g = 0f32;
    let mut look = |q: usize| {
        if image.ids[q] == own {
            let e = (image.depth[q] - d).abs();
            if e.is_finite() {
                g = g.max(e);
            }
        }
    };
    if x > 0 {
        look(px - 1);
    }
    if x + 1 < w {
        look(px + 1);
    }
    if y > 0 {
        look(px - w);
    }
    if y + 1 < h {
        look(px + w);
    }
    g
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if l.is_nan() {
        f32::INFINITY
    } else {
        l
    }
}

/// Colour and depth of the pixels either image covers with a character (ids mapped from plan
/// slots to instance ids; the ground and the background not counted). Each passes when at least
/// `pixel_fraction` of those pixels agree; a pixel's depth agrees within `slack` (the flat depth
/// tolerance plus the position tolerance through the projection, [`DepthSlack`]).
pub fn compare_images(
    a: &FrameImage,
    b: &FrameImage,
    pa: &FramePlan,
    pb: &FramePlan,
    tol: &Tolerances,
    slack: &DepthSlack,
) -> (Quantity, Quantity) {
    let pct = tol.pixel_fraction * 100.0;
    let mut cq = Quantity::new(
        names::COLOR,
        "1/255",
        &format!(
            "{pct}% of character pixels (at least all but {}) within {}/255",
            tol.min_pixels, tol.color
        ),
    );
    let mut dq = Quantity::new(
        names::DEPTH,
        "depth",
        &format!(
            "{pct}% of character pixels (at least all but {}) within {:e} + d'(z) x position tolerance",
            tol.min_pixels, tol.depth
        ),
    );
    if a.width != b.width || a.height != b.height {
        let what = format!(
            "sizes {}x{} and {}x{}",
            a.width, a.height, b.width, b.height
        );
        cq.record(false, false, f64::INFINITY, || what.clone());
        dq.record(false, false, f64::INFINITY, || what);
        return (cq, dq);
    }
    let id_of = |p: &FramePlan, slot: u32| -> Option<u32> {
        (slot < GROUND_ID).then(|| {
            p.instances
                .get(slot as usize)
                .map_or(u32::MAX - 2, |e| e.id)
        })
    };
    let w = a.width as usize;
    let mut cbad = Vec::new();
    let mut dbad = Vec::new();
    let (mut covered, mut cagree, mut dagree, mut cexempt, mut dexempt) = (0u64, 0, 0, 0, 0);
    let (mut cmax, mut dmax) = (0u8, 0f32);
    for px in 0..a.ids.len().min(b.ids.len()) {
        let (ia, ib) = (id_of(pa, a.ids[px]), id_of(pb, b.ids[px]));
        if ia.is_none() && ib.is_none() {
            continue;
        }
        covered += 1;
        let (ca, cb) = (a.color[px], b.color[px]);
        let c = (0..4).map(|k| ca[k].abs_diff(cb[k])).max().unwrap_or(0);
        cmax = cmax.max(c);
        let d = (a.depth[px] - b.depth[px]).abs();
        let d = if d.is_nan() { f32::INFINITY } else { d };
        dmax = dmax.max(d);
        let slots = [a.ids[px], b.ids[px]].map(|s| (s < GROUND_ID).then_some(s));
        let gradient = depth_gradient(a, px).max(depth_gradient(b, px));
        let allowed = slack.allowed(px, a.depth[px], b.depth[px], slots, gradient);
        let (c_ok, d_ok) = (c <= tol.color, d <= allowed);
        // Where the position tolerance alone moves the surface half a pixel, which surface covers
        // the pixel centre is not decided: such a pixel is exempt, counted.
        let reach = slack
            .reach_px(px, a.depth[px], b.depth[px], slots)
            .max(slack.slot_reach(slots));
        let resolution = slack.resolution(a.depth[px], b.depth[px], slots);
        let unresolved = !(c_ok && d_ok)
            && (reach >= tol.unresolved_px
                || (d_ok && resolution >= tol.unresolved_depth)
                || ground_contact(a, b, px, allowed));
        let at = || {
            format!(
                "pixel ({}, {}), instance {ia:?} (a) / {ib:?} (b), reach {reach:.2e} px, \
                 gradient {gradient:.2e}, depth resolution {resolution:.2e} h",
                px % w,
                px / w,
            )
        };
        if c_ok {
            cagree += 1;
        } else if unresolved {
            cexempt += 1;
        } else if cbad.len() < 5 {
            cbad.push(format!("{}: {ca:?} (a) vs {cb:?} (b)", at()));
        }
        if d_ok {
            dagree += 1;
        } else if unresolved {
            dexempt += 1;
        } else if dbad.len() < 5 {
            dbad.push(format!(
                "{}: depth {} (a) vs {} (b), allowed {allowed:e}",
                at(),
                a.depth[px],
                b.depth[px]
            ));
        }
    }
    let allowance = tol.pixel_allowance(covered);
    for (q, agree, exempt, max, bad) in [
        (&mut cq, cagree, cexempt, cmax as f64, cbad),
        (&mut dq, dagree, dexempt, dmax as f64, dbad),
    ] {
        q.compared = covered;
        q.agree = agree;
        q.exempt = exempt;
        q.largest = max;
        q.ok = covered - agree - exempt <= allowance;
        if !q.ok {
            q.examples = bad;
        }
    }
    (cq, dq)
}
