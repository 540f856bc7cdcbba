//! meshoptimizer's pass schedule ([`Schedule::Passes`](super::super::options::Schedule)) on our
//! builder: a port of the main loop of meshoptimizer 1.3's `meshopt_simplifyEdge` with
//! `pickEdgeCollapses`, `rankEdgeCollapses`, `sortEdgeCollapses` and `performEdgeCollapses`
//! (vendored in the `meshopt` crate, `vendor/src/simplifier.cpp`), as a research option beside
//! the greedy heap of [`super::order`].
//!
//! Each pass, on the mesh as it is:
//! - **pick and rank**: one candidate per edge, in face order (an interior edge at its half-edge
//!   from the larger point to the smaller, as meshoptimizer skips the other, a border edge at its
//!   face); of the two directions, where both are allowed, the one with the smaller cost is kept
//!   (the first on a tie). The cost is the builder's ([`Builder::candidates`]: `Q_u(v)/w_u` with
//!   the seam cost; meshoptimizer's error is the same quadric mean);
//! - **sort**: by meshoptimizer's counting sort on 12 bits of the error as an `f32` (8 of
//!   exponent, 4 of mantissa: errors within about 6% tie, and ties keep their edge order), or
//!   exactly ([`PassOptions::coarse_sort`]);
//! - **perform** in that order, stopping when the pass's triangle goal is met (the triangles
//!   left, less [`PassOptions::aim`] while above it; or, with [`PassOptions::keep`], all but
//!   that fraction of them), or at a candidate whose error is over
//!   [`PassOptions::goal_factor`] times that of the candidate at sorted position `goal / 2` (the
//!   edge goal, moved up by one for every candidate found illegal) and over the largest error so
//!   far, once a sixth of the goal is removed. A candidate with an end moved or moved onto in
//!   this pass is skipped; the others are checked against the mesh as it is now
//!   ([`Builder::legal`]), applied ([`Builder::apply`]) and both their ends locked.
//!
//! Where it differs from meshoptimizer, to keep our constraints (issue 3's rules):
//! - legality is [`Builder::legal`] (the link condition, coincident faces, the last face,
//!   materials and the 75-degree flip test) where meshoptimizer checks only flips; every
//!   rejection moves the edge goal, as meshoptimizer's flips do;
//! - the skin-weight limit as a tier: while any candidate within the limit exists, a pass holds
//!   only those; meshoptimizer has no such limit;
//! - a pass that makes no collapse is followed by one with both directions of every edge and
//!   both tiers (tier first), so that the order stops only when no legal collapse is left
//!   (meshoptimizer stops at a pass with no collapse);
//! - a welded point moves all its copies at once, so locking the point locks its seam partners;
//! - the quadrics are summed at each collapse ([`Builder::apply`] calls
//!   `CollapseCost::collapsed`), not after the pass: with both ends locked, no later candidate of
//!   the pass reads either, so the order is the same;
//! - the triangles removed are counted as they die (meshoptimizer estimates 1 for a border
//!   collapse, 2 for the others); the target is the coarsest level (or a fraction of each
//!   pass's triangles), not one level: every level is a prefix of the one order.

use super::{Best, Builder, Cand, Order, Reject, F_ALIVE};
use crate::lod::options::PassOptions;
use crate::lod::topology::VertexKind;

/// One candidate of a pass: `u` onto `v` with the builder's rank of it.
#[derive(Clone, Copy, Debug)]
struct Edge {
    u: u32,
    v: u32,
    tier: u8,
    cost: f64,
    weight_broken: bool,
}

/// meshoptimizer's sort key: the error's `f32` bits without the sign, top 12 (exponent and 4
/// mantissa bits), clamped to its 2,560 bins.
fn coarse_key(cost: f64) -> u32 {
    const BINS: u32 = 2048 + 512;
    let bits = (cost.max(0.0) as f32).to_bits();
    ((bits << 1) >> (32 - 12)).min(BINS - 1)
}

/// The collapse order of `b` by passes (see the module).
pub(super) fn order(b: &mut Builder, p: PassOptions) -> Order {
    let groups = b.pts.len();
    let mut out = b.new_order();
    let (mut dead, mut changed) = (Vec::new(), Vec::new());
    let mut locked = vec![false; groups];
    // Every point's candidates, by point (`start[u]..start[u + 1]`), and which edges are listed.
    let (mut start, mut cands, mut listed) = (Vec::new(), Vec::<Cand>::new(), Vec::new());
    let mut own = Vec::new();
    let mut edges: Vec<Edge> = Vec::new();
    let mut sorted: Vec<u32> = Vec::new();
    let mut live_faces = b.live.face_alive.iter().filter(|&&a| a).count();
    let mut result_error = 0.0f64;
    // The pass after one that made no collapse: both directions, both tiers.
    let mut every = false;
    loop {
        start.clear();
        cands.clear();
        for u in 0..groups as u32 {
            start.push(cands.len() as u32);
            gather(b, u, &mut own);
            cands.extend_from_slice(&own);
        }
        start.push(cands.len() as u32);
        listed.clear();
        listed.resize(cands.len(), false);
        let within = cands.iter().any(|c| c.0 == 0);
        let find = |a: u32, v: u32| {
            let (s, e) = (start[a as usize] as usize, start[a as usize + 1] as usize);
            (s..e).find(|&i| cands[i].2 == v)
        };
        let as_edge = |u: u32, c: &Cand| Edge {
            u,
            v: c.2,
            tier: c.0,
            cost: c.1,
            weight_broken: c.3,
        };
        edges.clear();
        // Interior half-edges from the smaller point, skipped in the first sweep, are listed in
        // the second only if the larger one's did not list them (faces wound inconsistently).
        for sweep in 0..2 {
            for f in 0..b.live.faces.len() {
                if !b.live.face_alive[f] {
                    continue;
                }
                let face = b.live.faces[f];
                for k in 0..3 {
                    let (a, c) = (face[k], face[(k + 1) % 3]);
                    if sweep == 0 && a < c && b.edge_faces(a, c) != 1 {
                        continue;
                    }
                    // An edge with no candidate either way, or listed already, is passed over.
                    let (ia, ic) = (find(a, c), find(c, a));
                    let both = [ia, ic].into_iter().flatten();
                    if ia.or(ic).is_none() || both.clone().any(|i| listed[i]) {
                        continue;
                    }
                    for i in both {
                        listed[i] = true;
                    }
                    // Within the weight limit only, while any candidate is.
                    let keep =
                        |i: Option<usize>| i.filter(|&i| every || !within || cands[i].0 == 0);
                    let (ia, ic) = (keep(ia), keep(ic));
                    if every {
                        edges.extend(ia.map(|i| as_edge(a, &cands[i])));
                        edges.extend(ic.map(|i| as_edge(c, &cands[i])));
                        continue;
                    }
                    // The smaller error, the first direction on a tie (`rev = ej < ei`).
                    let pick = match (ia, ic) {
                        (Some(i), Some(j)) => {
                            if (cands[j].0, cands[j].1) < (cands[i].0, cands[i].1) {
                                Some((c, j))
                            } else {
                                Some((a, i))
                            }
                        }
                        (Some(i), None) => Some((a, i)),
                        (None, Some(j)) => Some((c, j)),
                        (None, None) => None,
                    };
                    edges.extend(pick.map(|(u, i)| as_edge(u, &cands[i])));
                }
            }
        }
        if edges.is_empty() {
            break;
        }
        sorted.clear();
        sorted.extend(0..edges.len() as u32);
        // Stable: ties keep their edge order. The tier above the error (only the pass after
        // one without collapses mixes the tiers).
        if p.coarse_sort {
            sorted.sort_by_key(|&i| {
                let e = &edges[i as usize];
                (e.tier, coarse_key(e.cost))
            });
        } else {
            sorted.sort_by(|&i, &j| {
                let (a, c) = (&edges[i as usize], &edges[j as usize]);
                a.tier.cmp(&c.tier).then(a.cost.total_cmp(&c.cost))
            });
        }
        let target = if p.keep > 0.0 {
            (live_faces as f64 * f64::from(p.keep)) as usize
        } else if live_faces > p.aim as usize {
            p.aim as usize
        } else {
            0
        };
        // At least one triangle to remove while any is left (a fraction of 1 would stop here).
        let goal = live_faces - target.min(live_faces.saturating_sub(1));
        let mut edge_goal = goal / 2;
        let (mut removed, mut made) = (0usize, 0usize);
        locked.fill(false);
        for &i in &sorted {
            let e = edges[i as usize];
            if removed >= goal {
                break;
            }
            let error_goal = match sorted.get(edge_goal) {
                Some(&k) => f64::from(p.goal_factor) * edges[k as usize].cost,
                None => f64::MAX,
            };
            if e.cost > error_goal && e.cost > result_error && removed > goal / 6 {
                break;
            }
            let (u, v) = (e.u, e.v);
            if locked[u as usize] || locked[v as usize] {
                continue;
            }
            b.stamp(u);
            if b.legal(u, v) != Reject::None {
                edge_goal += 1;
                continue;
            }
            let Some((members, seam_break)) = b.member_targets(u, v) else {
                edge_goal += 1;
                continue;
            };
            let best = Best {
                onto: v,
                tier: e.tier,
                cost: e.cost,
                weight_broken: e.weight_broken,
                seam_break,
            };
            b.apply(u, v, best, members, &mut out, &mut dead, &mut changed);
            removed += dead.len();
            live_faces -= dead.len();
            locked[u as usize] = true;
            locked[v as usize] = true;
            result_error = result_error.max(e.cost);
            made += 1;
        }
        if made == 0 && every {
            break;
        }
        every = made == 0;
    }
    // Why each point left stopped: its checked evaluation (none has a legal collapse left).
    for g in 0..groups as u32 {
        let (found, _) = b.evaluate(g, true);
        debug_assert!(found.is_none(), "point {g} has a legal collapse left");
    }
    b.stop_reasons(&mut out.stop);
    out
}

/// Every candidate of `u` into `out` as [`Builder::evaluate`] ranks them (none for a point that
/// is gone or locked for good).
fn gather(b: &mut Builder, u: u32, out: &mut Vec<Cand>) {
    out.clear();
    let pu = b.pts[u as usize];
    if !pu.flag(F_ALIVE) || pu.kind == VertexKind::Complex {
        return;
    }
    b.stamp(u);
    b.scratch_cost.clear();
    let nu = &b.scratch_u[..b.scratch_n];
    b.cost.costs(&b.live, u, nu, &mut b.scratch_cost);
    b.candidates(u, &pu, nu, &b.scratch_cost, out);
}
