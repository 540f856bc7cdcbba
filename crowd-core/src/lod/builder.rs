//! The collapse loop: repeatedly the cheapest legal half-edge collapse of a welded point onto a
//! neighbour, with a heap of each point's best collapse (one entry per point, updated in place),
//! until no legal collapse remains. The result is an [`Order`]: the steps, each moving every copy of one point.
//! [`Schedule::Passes`] orders them by meshoptimizer's passes instead (`passes.rs`), with the same
//! candidates, legality and collapses.

use super::cost::CollapseCost;
use super::options::{LodOptions, Schedule, StopReasons};
use super::topology::{corner_after, other_corners, third_corner, Live, VertexKind, Welded};
use crate::mesh::SourceMesh;
use queue::Queue;
use std::cell::Cell;

// meshoptimizer's pass schedule ([`Schedule::Passes`]), in `lod/passes.rs`: a child of this
// module, so that it drives the same `Builder` (its evaluation, legality and apply).
#[path = "passes.rs"]
mod passes;

/// One collapse: welded point `group` onto `onto`, each copy `(vertex, target)` of it onto a copy of
/// `onto`.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The welded point removed.
    pub group: u32,
    /// The welded point it moves onto.
    pub onto: u32,
    /// Each source vertex of `group` and the source vertex of `onto` it moves onto.
    pub members: Members,
}

/// The copies that a [`Step`] moves, `(vertex, target)` each; reads as a slice. A point with one
/// copy (most of them) keeps its pair inline, so that its step needs no allocation (one per step
/// was 7 M of the bunny's 260 M order instructions, callgrind).
#[derive(Clone, Debug)]
pub enum Members {
    /// One copy.
    One((u32, u32)),
    /// Any number of copies.
    Many(Vec<(u32, u32)>),
}

impl std::ops::Deref for Members {
    type Target = [(u32, u32)];

    fn deref(&self) -> &[(u32, u32)] {
        match self {
            Members::One(pair) => std::slice::from_ref(pair),
            Members::Many(pairs) => pairs,
        }
    }
}

impl PartialEq for Members {
    /// As slices (one pair inline equals a list of that one pair).
    fn eq(&self, other: &Members) -> bool {
        **self == **other
    }
}

impl<'a> IntoIterator for &'a Members {
    type Item = &'a (u32, u32);
    type IntoIter = std::slice::Iter<'a, (u32, u32)>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// The collapse order of a mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Order {
    /// The steps, first collapse first.
    pub steps: Vec<Step>,
    /// For each face of the welded mesh, the step at which it dies (`u32::MAX`: never).
    pub face_death: Vec<u32>,
    /// Steps taken past the skin-weight limit.
    pub weight_limit_broken: usize,
    /// Steps that left a seam.
    pub seam_breaks: usize,
    /// Why the remaining points did not collapse.
    pub stop: StopReasons,
}

/// Why a point's last evaluation found no legal collapse.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Reject {
    None,
    Locked,
    Border,
    Topology,
    Flip,
    Material,
    LastFace,
}

/// The tier in the top bit over the cost's bits: a non-negative float's bits order as the float, so
/// this orders as (tier, cost), in one integer comparison.
fn heap_key(tier: u8, cost: f64) -> u64 {
    let cost = if cost > 0.0 { cost } else { 0.0 };
    (u64::from(tier.min(1)) << 63) | cost.to_bits()
}

/// A candidate collapse found by [`Builder::evaluate`].
#[derive(Clone, Copy, Debug)]
struct Best {
    onto: u32,
    tier: u8,
    cost: f64,
    weight_broken: bool,
    seam_break: bool,
}

/// Each point's state in the loop, 32 bytes: its best collapse, its flags and the read-only facts
/// that an evaluation reads of every neighbour. These were nine arrays, so that a point's first
/// touch cost up to nine cache misses (the loop is bound by them: LOD.md, "Speed").
#[derive(Clone, Copy, Debug)]
struct Point {
    /// The best collapse's cost (when `onto != NO_BEST`).
    cost: f64,
    /// The best collapse's target, [`NO_BEST`] when there is none.
    onto: u32,
    /// Points whose first members have bit-identical joints and weights share a class.
    weight_class: u32,
    /// The point's first member (source vertex).
    first: u32,
    /// [`weight_difference`] of the first member with itself.
    self_difference: f32,
    /// Stamp: equal to `Builder::stamp_u` while this point is a neighbour of the stamped point.
    mark: u32,
    /// The best collapse's tier.
    tier: u8,
    kind: VertexKind,
    /// Why the last evaluation found no legal collapse.
    reject: Reject,
    /// [`F_WEIGHT`], [`F_SEAM`], [`F_DIRTY`], [`F_CHECKED`], [`F_ALIVE`], [`F_ONE_COPY`],
    /// [`F_STALE`], [`F_ORIENTED`].
    flags: u8,
}

const _: () = assert!(std::mem::size_of::<Point>() == 32);

/// [`Point::onto`] of a point with no collapse.
const NO_BEST: u32 = u32::MAX;
/// The best collapse breaks the weight limit.
const F_WEIGHT: u8 = 1;
/// The best collapse leaves a seam.
const F_SEAM: u8 = 2;
/// The point's neighbourhood changed since its entry was made: re-evaluate it when it comes up.
const F_DIRTY: u8 = 4;
/// The point's entry was checked legal when it was made (see [`Builder::refresh`]).
const F_CHECKED: u8 = 8;
/// The point has not collapsed.
const F_ALIVE: u8 = 16;
/// The point has one member.
const F_ONE_COPY: u8 = 32;
/// The point lost a neighbour that no step told it of (its only faces with both points of a
/// collapse died, so it is not next to the point kept): its best collapse and [`Builder::second`]
/// may name a point that is no longer a neighbour, so it is not [`Builder::simple`] until its next
/// evaluation.
const F_STALE: u8 = 64;
/// Each neighbour of the point follows it (is the next corner after it) in exactly one of its
/// faces: a closed fan with its faces wound one way, as on most of a consistently oriented
/// surface. Its neighbours are then the corners after it, one per face, with no test for
/// repeats ([`Builder::stamp`]). Set for manifold points whose fans have it at the start; kept
/// by every collapse onto the point from a point that has it too (the two fans share the faces
/// on the edge collapsed, so they are wound the same way), and by every collapse beside it (a
/// face keeps its winding when a corner moves); cleared on the point kept otherwise.
const F_ORIENTED: u8 = 128;

impl Point {
    fn best(&self) -> Option<Best> {
        (self.onto != NO_BEST).then_some(Best {
            onto: self.onto,
            tier: self.tier,
            cost: self.cost,
            weight_broken: self.flags & F_WEIGHT != 0,
            seam_break: self.flags & F_SEAM != 0,
        })
    }

    fn set_best(&mut self, best: Option<Best>) {
        self.flags &= !(F_WEIGHT | F_SEAM);
        match best {
            Some(b) => {
                self.onto = b.onto;
                self.tier = b.tier;
                self.cost = b.cost;
                if b.weight_broken {
                    self.flags |= F_WEIGHT;
                }
                if b.seam_break {
                    self.flags |= F_SEAM;
                }
            }
            None => self.onto = NO_BEST,
        }
    }

    fn flag(&self, f: u8) -> bool {
        self.flags & f != 0
    }

    fn set_flag(&mut self, f: u8, on: bool) {
        if on {
            self.flags |= f;
        } else {
            self.flags &= !f;
        }
    }
}

/// Where a neighbour of the point kept by a collapse was before it, for [`Builder::update_simple`]
/// (one that was not next to the point removed has the same candidates as before).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Was {
    /// Next to the point removed only: it loses that one and gains the point kept.
    NextToG,
    /// On a face with both (it dies): it loses the point removed.
    NextToBoth,
}

/// A candidate of [`Builder::evaluate`]: tier (1 past the weight limit), cost, target, past the
/// weight limit, leaves a seam.
type Cand = (u8, f64, u32, bool, bool);

/// The order of candidates: tier, cost, then point index (the neighbours are not sorted), a total
/// order on the candidates of one point.
fn by_rank(a: &Cand, b: &Cand) -> std::cmp::Ordering {
    a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2))
}

/// A one-copy candidate's rank as one integer, in [`by_rank`]'s order: the tier over the cost's
/// bits mapped to their total order ([`f64::total_cmp`]'s map, made unsigned) over the target.
/// One comparison instead of three; the evaluation's loop is most of the order's time.
type Key = u128;

/// No candidate.
const NO_KEY: Key = Key::MAX;

/// The [`Key`] of tier `tier`, cost `cost` and target `v`.
#[inline(always)]
fn key_of(tier: u8, cost: f64, v: u32) -> Key {
    let b = cost.to_bits();
    // `total_cmp`'s map (`b ^ (sign >> 1)`), made unsigned (`^ 1 << 63`), in one mask: all
    // ones for a negative cost, the top bit for a positive one.
    let ord = b ^ ((((b as i64) >> 63) as u64) | (1 << 63));
    (Key::from(tier) << 96) | (Key::from(ord) << 32) | Key::from(v)
}

/// The candidate of a [`Key`] (one copy: no seam).
#[inline(always)]
fn unkey(k: Key) -> Best {
    let tier = (k >> 96) as u8;
    let ord = ((k >> 32) as u64) ^ (1 << 63);
    let b = ord ^ ((((ord as i64) >> 63) as u64) >> 1);
    Best {
        onto: k as u32,
        tier,
        cost: f64::from_bits(b),
        weight_broken: tier != 0,
        seam_break: false,
    }
}

/// The target of a [`Key`] ([`NO_BEST`] for [`NO_KEY`]).
#[inline(always)]
fn key_onto(k: Key) -> u32 {
    k as u32
}

/// A candidate's cost as its key orders it: a NaN or infinite cost (a degenerate quadric) as the
/// largest finite one, so that such a collapse waits for every other.
#[inline(always)]
fn finite_cost(cost: f64) -> f64 {
    if cost.is_finite() {
        cost
    } else {
        f64::MAX
    }
}

/// The least two of `best`, `second` (`best <= second`) and `k`, as `(best, second)`: by min and
/// max (whether a candidate beats the best is a coin toss early on; as an `if` the compiler kept
/// it a branch), the same two keys as `if k < best { .. } else if k < second { .. }`.
#[inline(always)]
fn two_least(best: Key, second: Key, k: Key) -> (Key, Key) {
    (best.min(k), second.min(best.max(k)))
}

/// Builder state: the welded mesh as it shrinks, and the source vertices' triangles as they move.
struct Builder<'a> {
    mesh: &'a SourceMesh,
    w: &'a Welded,
    live: Live,
    cost: Box<dyn CollapseCost + 'a>,
    options: &'a LodOptions,
    /// Where each source vertex was moved (itself while it has not): a live source triangle's
    /// corners now are where its first corners' chains end ([`Builder::current`]). The builder
    /// kept every triangle's corners and every vertex's triangles up to date at each step; only
    /// the few points with several copies ever read them.
    moved_to: Vec<Cell<u32>>,
    /// What the loop reads and writes of each point, in one record (see [`Point`]).
    pts: Vec<Point>,
    /// Each point's best collapse by (key, point); a point with none is not in it.
    heap: Queue,
    /// Each point's second-best candidate from its last unchecked evaluation, kept up to date while
    /// the point is [`Builder::simple`] (target [`NO_BEST`]: not known). When a point's best target
    /// is removed, the new best is this or the new neighbour, with no evaluation (see `order`).
    second: Vec<Key>,
    scratch_u: Vec<u32>,
    /// How many of `scratch_u` are the stamped point's neighbours (the rest is room, kept so
    /// that a stamp writes by index without growing or clearing the vector).
    scratch_n: usize,
    scratch_c: Vec<Cand>,
    scratch_cost: Vec<f64>,
    /// The point whose neighbours `scratch_u` holds, stamped in `mark_u` (`u32::MAX`: none; every
    /// collapse resets it).
    stamped: u32,
    /// Per-group stamps for neighbour sets without sorting: `mark_v[g] == stamp_v` while g is a
    /// neighbour of one candidate (`Point::mark` likewise for the point being evaluated).
    mark_v: Vec<u32>,
    stamp_u: u32,
    /// Every point's first member has the same joints and weights (one weight class; every
    /// unskinned mesh): a candidate's tier is then its point's own, with no neighbour's record
    /// read ([`Builder::two_least_off_border`]).
    one_class: bool,
    stamp_v: u32,
    /// Cost added to a collapse that leaves a seam (see [`SEAM_FLOOR`]); 0, unused, when no
    /// point has copies.
    seam_floor: f64,
    /// [`CollapseCost::pairwise`] of `cost`.
    pairwise: bool,
    /// The last legality check's pair and its shared faces ([`Builder::edge_faces`]), until the
    /// next collapse: the target test of the collapse just checked needs the same count.
    last_shared: (u32, u32, usize),
}

/// A collapse that leaves a seam costs its geometric cost plus that of a deviation of this fraction
/// of the mean edge length, so that seams wait for the cheap clean collapses without stopping the
/// mesh from getting coarse (a strict "clean collapses first" order cost CesiumMan three times
/// meshoptimizer's error at 5% of its triangles). Session 3 also multiplied the geometric cost by
/// 8; without the factor spot.obj's 2% level has 1.05 times meshoptimizer's error instead of 1.34
/// (LOD.md). Session 4's first try of that broke a CPU/GPU agreement case through coincident
/// faces, which [`Builder::makes_coincident_faces`] now rejects.
const SEAM_FLOOR: f64 = 0.25;

/// A collapse is rejected when it turns a face's normal by more than about 75 degrees (cosine 0.25,
/// meshoptimizer's cutoff), not only when it flips it: a series of collapses each just under 90
/// degrees folds the surface, and with the plain flip test the bunny's measured error at 10% of its
/// triangles was 1.7 times meshoptimizer's (1.0 with this and the quadrics of `cost.rs`).
const FLIP_COS: f32 = 0.25;

/// Orders the collapses of `w` (welded from `mesh`) with `cost`, by `options.schedule`.
pub fn order(
    mesh: &SourceMesh,
    w: &Welded,
    cost: Box<dyn CollapseCost + '_>,
    options: &LodOptions,
) -> Order {
    let mut b = Builder::new(mesh, w, cost, options);
    if let Schedule::Passes(p) = options.schedule {
        return passes::order(&mut b, p);
    }
    let groups = w.group_count();
    // Every point's first entry, and the queue built from them at once (in linear time; a push
    // each sifted up. The points come out in the same order: (key, point) orders them totally).
    let mut first = Vec::with_capacity(groups);
    for g in 0..groups as u32 {
        if let Some(key) = b.settle(g, false) {
            first.push((key, g));
        }
    }
    b.heap = Queue::from_entries(groups, first);
    let mut out = b.new_order();
    let (mut dead, mut changed, mut nbrs) = (Vec::new(), Vec::new(), Vec::new());
    // The point at the top stays in the queue until it collapses: a re-evaluation (dirty, or
    // illegal) updates its entry in place, and mostly it stays at the top (a pairwise cost has
    // not changed), so the old lazy heap's push and pop of each re-evaluation are gone.
    while let Some(g) = b.heap.peek() {
        if b.pts[g as usize].flag(F_DIRTY) {
            b.refresh(g, false);
            continue;
        }
        let Some(best) = b.pts[g as usize].best() else {
            continue;
        };
        if b.simple(&b.pts[g as usize]) {
            b.debug_check(g);
        }
        let v = best.onto;
        if !b.pts[g as usize].flag(F_CHECKED) {
            // The cheapest collapse by cost, its legality not checked yet (most entries go stale
            // before they come up, so checking them all when they are made was two thirds of the
            // checks): check it now; if it is illegal, find the cheapest legal one.
            b.stamp(g);
            if b.legal(g, v) != Reject::None {
                b.refresh(g, true);
                continue;
            }
        }
        let Some(members) = b.member_targets(g, v) else {
            // Cannot happen (legal checked it); re-evaluate rather than trust a stale entry.
            b.refresh(g, true);
            continue;
        };
        b.heap.remove(g);
        // g's neighbours before the collapse, in `mark_v` (the stamp of v below overwrites
        // `Point::mark`): of v's neighbours after it, only these lose a candidate (g) and may
        // gain one (v).
        b.stamp(g);
        let next_to_g = b.next_stamp_v();
        for &c in &b.scratch_u[..b.scratch_n] {
            b.mark_v[c as usize] = next_to_g;
        }
        b.apply(g, v, best, members.0, &mut out, &mut dead, &mut changed);
        // The order in which the neighbours are refreshed does not matter (each evaluation reads
        // only the mesh, and the heap orders by cost and point), so they need no sort.
        b.stamp(v);
        // The third corners of the dead faces were next to v already: they gain no candidate.
        // And a point loses g or v without being told (it is not next to v now) only when all
        // its faces with them died: it is one of these.
        let next_to_both = b.next_stamp_v();
        for &f in &dead {
            let c = third_corner(b.live.faces[f as usize], g, v);
            b.mark_v[c as usize] = next_to_both;
            if b.pts[c as usize].mark != b.stamp_u {
                b.pts[c as usize].set_flag(F_STALE, true);
            }
        }
        nbrs.clear();
        nbrs.extend_from_slice(&b.scratch_u[..b.scratch_n]);
        b.refresh(v, false);
        for &n in &nbrs {
            let p = &b.pts[n as usize];
            let onto = p.onto;
            if onto != NO_BEST && b.simple(p) {
                let mark = b.mark_v[n as usize];
                if mark == next_to_g {
                    b.update_simple(n, g, v, Was::NextToG);
                } else if mark == next_to_both {
                    b.update_simple(n, g, v, Was::NextToBoth);
                } else if onto == g {
                    // Cannot happen (its best is a neighbour and it was not next to g); evaluate
                    // rather than trust it. Otherwise its candidates did not change.
                    b.refresh(n, false);
                }
                continue;
            }
            // With a pairwise cost, a neighbour whose best collapse still exists keeps its place in
            // the heap (its cost has not changed) and is re-checked when it comes up; the others,
            // and those with no collapse at all (one may have become legal), are re-evaluated now.
            match onto {
                onto if b.pairwise && onto != NO_BEST && onto != g => {
                    b.pts[n as usize].set_flag(F_DIRTY, true)
                }
                _ => b.refresh(n, false),
            }
        }
    }
    b.stop_reasons(&mut out.stop);
    out
}

impl<'a> Builder<'a> {
    /// The builder at full detail, before any evaluation.
    fn new(
        mesh: &'a SourceMesh,
        w: &'a Welded,
        cost: Box<dyn CollapseCost + 'a>,
        options: &'a LodOptions,
    ) -> Builder<'a> {
        let groups = w.group_count();
        // The number of weight classes (set where the point records are made).
        let classes: usize;
        let mut b = Builder {
            mesh,
            w,
            live: Live::new(w, w.positions.clone()),
            pairwise: cost.pairwise(),
            last_shared: (u32::MAX, u32::MAX, 0),
            cost,
            options,
            moved_to: (0..mesh.vertex_count() as u32).map(Cell::new).collect(),
            pts: {
                // Weight class ids and each class's difference with itself (computed once per class).
                let mut ids: super::topology::FastMap<([u16; 4], [u32; 4]), (u32, f32)> =
                    super::topology::FastMap::default();
                let mut last = None;
                // Each point's member row from consecutive starts (one read a point).
                let members = &w.members;
                let pts = (members.start.windows(2).zip(&w.kinds))
                    .map(|(span, &kind)| {
                        let a = members.items[span[0] as usize] as usize;
                        let (j, wt) = (&mesh.joints[a], &mesh.weights[a]);
                        let key = (*j, wt.map(f32::to_bits));
                        let next = ids.len() as u32;
                        let one = if span[1] - span[0] == 1 {
                            F_ONE_COPY
                        } else {
                            0
                        };
                        // Nearby points mostly share their weights (all of an unskinned mesh's do):
                        // the previous point's class, without hashing, when the key is the same.
                        let (class, self_difference) = match last {
                            Some((k, c)) if k == key => c,
                            _ => *ids
                                .entry(key)
                                .or_insert_with(|| (next, weight_difference(j, wt, j, wt))),
                        };
                        last = Some((key, (class, self_difference)));
                        Point {
                            cost: 0.0,
                            onto: NO_BEST,
                            weight_class: class,
                            first: a as u32,
                            self_difference,
                            mark: 0,
                            tier: 0,
                            kind,
                            reject: Reject::None,
                            flags: F_ALIVE | one,
                        }
                    })
                    .collect();
                classes = ids.len();
                pts
            },
            // Built from the first evaluations below.
            heap: Queue::new(0),
            second: vec![NO_KEY; groups],
            scratch_u: Vec::new(),
            scratch_n: 0,
            scratch_c: Vec::new(),
            scratch_cost: Vec::new(),
            stamped: u32::MAX,
            mark_v: vec![0; groups],
            stamp_u: 0,
            one_class: classes <= 1,
            stamp_v: 0,
            // Only points with copies pay it (`evaluate_all`): none when every point has one copy
            // (the bunny), and the pass over the faces (a square root each) is then skipped.
            seam_floor: if w.members.items.len() == groups {
                0.0
            } else {
                let total: f64 = w
                    .faces
                    .iter()
                    .map(|f| {
                        (w.positions[f[1] as usize] - w.positions[f[0] as usize]).length() as f64
                    })
                    .sum();
                let mean = total / w.faces.len().max(1) as f64;
                (SEAM_FLOOR * mean).powi(2)
            },
        };
        b.mark_oriented();
        b
    }

    /// An empty [`Order`] for this mesh (room for a step per point: growing by doubling copied
    /// the steps, about 3 M of the bunny's instructions with the fans' growth, callgrind).
    fn new_order(&self) -> Order {
        Order {
            steps: Vec::with_capacity(self.pts.len()),
            face_death: vec![u32::MAX; self.w.faces.len()],
            ..Order::default()
        }
    }

    /// Counts the points left by why their last evaluation found no legal collapse.
    fn stop_reasons(&self, s: &mut StopReasons) {
        for g in 0..self.pts.len() {
            if !self.live.group_alive[g] {
                continue;
            }
            match self.pts[g].reject {
                Reject::None => {}
                Reject::Locked => s.locked += 1,
                Reject::Border => s.border += 1,
                Reject::Topology => s.topology += 1,
                Reject::Flip => s.flip += 1,
                Reject::Material => s.material += 1,
                Reject::LastFace => s.last_face += 1,
            }
        }
    }
}

/// Half the L1 distance between two joint-weight maps (0: same weights, 1: disjoint joints).
fn weight_difference(ja: &[u16; 4], wa: &[f32; 4], jb: &[u16; 4], wb: &[f32; 4]) -> f32 {
    let mut sum = 0.0;
    for k in 0..4 {
        let other: f32 = (0..4)
            .filter(|&m| jb[m] == ja[k] && wb[m] > 0.0)
            .map(|m| wb[m])
            .sum();
        if wa[k] > 0.0 {
            sum += (wa[k] - other).abs();
        }
    }
    for k in 0..4 {
        let mine = (0..4).any(|m| ja[m] == jb[k] && wa[m] > 0.0);
        if !mine && wb[k] > 0.0 {
            sum += wb[k];
        }
    }
    0.5 * sum
}

impl Builder<'_> {
    /// After `g` collapsed onto `v`: brings the [`Builder::simple`] point `n`, a neighbour of `v`
    /// that was next to `g` (`was`: or to both), up to date as its re-evaluation would, without
    /// one where the answer is known. Its candidates are those it had, less `g`, plus `v` when `v`
    /// is new to it (each at the cost it had: pairwise); a point that was not next to `g` lost
    /// and gained nothing (`order` leaves it). One whose best was `g` takes the better of its
    /// second and `v`; one whose best stays keeps it unless `v` beats it (then it is re-evaluated
    /// when it comes up, as before, so that its place in the queue is the same).
    #[inline(always)]
    fn update_simple(&mut self, n: u32, g: u32, v: u32, was: Was) {
        let p = self.pts[n as usize];
        let second = self.second[n as usize];
        // v was a candidate already when n shared a dead face with g and v.
        let new = if was == Was::NextToG {
            let cost = self.cost.cost(&self.live, n, v);
            self.candidate_key(&p, v, cost)
        } else {
            NO_KEY
        };
        if p.onto == g {
            if second == NO_KEY {
                self.refresh(n, false);
                return;
            }
            let (best, next) = if new < second {
                (new, second)
            } else {
                (second, NO_KEY)
            };
            self.second[n as usize] = next;
            let b = unkey(best);
            self.pts[n as usize].set_best(Some(b));
            self.heap.set(n, heap_key(b.tier, b.cost));
            self.debug_check(n);
            return;
        }
        let gone = key_onto(second) == g;
        if gone {
            // Its second is gone; the next one is not known.
            self.second[n as usize] = NO_KEY;
        }
        // A new candidate that does not beat the second changes nothing (the best is cheaper).
        if new < second && key_onto(new) != p.onto {
            if new < key_of(p.tier, p.cost, p.onto) {
                self.pts[n as usize].set_flag(F_DIRTY, true);
            } else if second != NO_KEY && !gone {
                self.second[n as usize] = new;
            }
        }
    }

    /// In debug builds, that the [`Builder::simple`] point `n`'s best collapse and second are
    /// what its evaluation finds.
    fn debug_check(&mut self, n: u32) {
        if cfg!(debug_assertions) {
            let p = self.pts[n as usize];
            let (best, second) = self.evaluate(n, false);
            let best = best.map(|b| (b.tier, b.cost.to_bits(), b.onto, b.weight_broken));
            let kept = p
                .best()
                .map(|b| (b.tier, b.cost.to_bits(), b.onto, b.weight_broken));
            assert_eq!(best, kept, "point {n}: kept best");
            let known = self.second[n as usize];
            if known != NO_KEY {
                assert_eq!(second, known, "point {n}: kept second");
            }
        }
    }

    /// Sets [`F_ORIENTED`] on the manifold points whose fans have it: the corners after the
    /// point, one per face, are all different (then they are all its neighbours, as a closed
    /// fan has as many neighbours as faces). The weld found them ([`Welded::oriented`]);
    /// debug builds check its answer against the rule, which is the answer for a weld without
    /// it.
    fn mark_oriented(&mut self) {
        let w = self.w;
        if w.oriented.len() == self.pts.len() {
            for (p, &oriented) in self.pts.iter_mut().zip(&w.oriented) {
                p.set_flag(F_ORIENTED, oriented && p.kind == VertexKind::Manifold);
            }
            if cfg!(debug_assertions) {
                for g in 0..self.pts.len() as u32 {
                    let by_rule = self.oriented_by_rule(g);
                    assert_eq!(self.pts[g as usize].flag(F_ORIENTED), by_rule, "point {g}");
                }
            }
            return;
        }
        for g in 0..self.pts.len() as u32 {
            let oriented = self.oriented_by_rule(g);
            self.pts[g as usize].set_flag(F_ORIENTED, oriented);
        }
    }

    /// [`F_ORIENTED`] by its rule, from `g`'s fan at the start.
    fn oriented_by_rule(&mut self, g: u32) -> bool {
        if self.pts[g as usize].kind != VertexKind::Manifold {
            return false;
        }
        // Stamped in `mark_v` (4 bytes a point, in the cache), not in the point records.
        let stamp = self.next_stamp_v();
        let mut distinct = true;
        for &f in self.live.group_faces.row(g) {
            let c = corner_after(self.live.faces[f as usize], g);
            let mark = &mut self.mark_v[c as usize];
            distinct &= *mark != stamp;
            *mark = stamp;
        }
        distinct
    }

    /// A fresh stamp for `Point::mark` (no point stamped).
    fn next_stamp_u(&mut self) -> u32 {
        self.stamp_u = self.stamp_u.wrapping_add(1);
        if self.stamp_u == 0 {
            for p in &mut self.pts {
                p.mark = 0;
            }
            self.stamp_u = 1;
        }
        self.stamp_u
    }

    /// A fresh stamp for `mark_v`.
    fn next_stamp_v(&mut self) -> u32 {
        self.stamp_v = self.stamp_v.wrapping_add(1);
        if self.stamp_v == 0 {
            self.mark_v.fill(0);
            self.stamp_v = 1;
        }
        self.stamp_v
    }

    /// Makes the collapse of `g` onto `v` and records it as the next step.
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &mut self,
        g: u32,
        v: u32,
        best: Best,
        members: Members,
        out: &mut Order,
        dead: &mut Vec<u32>,
        changed: &mut Vec<u32>,
    ) {
        let step = out.steps.len() as u32;
        self.stamped = u32::MAX;
        self.last_shared = (u32::MAX, u32::MAX, 0);
        self.move_members(&members);
        self.live.collapse(g, v, dead, changed);
        for &f in dead.iter() {
            out.face_death[f as usize] = step;
            // The dead face's third corner is the only list besides v's that still holds it (the
            // lists skip dead faces anyway; this keeps them short). Every list holds live faces
            // only after each step (a face dies only here, and its three lists are cleared or
            // tidied), so dropping this one face is the whole tidy.
            let c = third_corner(self.live.faces[f as usize], g, v);
            self.live.drop_face(c, f);
            debug_assert!(self.live.faces_of(c).count() == self.live.group_faces.row(c).len());
        }
        self.cost.collapsed(&self.live, g, v);
        out.weight_limit_broken += usize::from(best.weight_broken);
        out.seam_breaks += usize::from(best.seam_break);
        out.steps.push(Step {
            group: g,
            onto: v,
            members,
        });
        if !self.pts[g as usize].flag(F_ORIENTED) {
            self.pts[v as usize].set_flag(F_ORIENTED, false);
        }
        let p = &mut self.pts[g as usize];
        p.set_best(None);
        p.set_flag(F_ALIVE, false);
        // (v's list was tidied by the collapse.)
        debug_assert!(self.live.faces_of(v).count() == self.live.group_faces.row(v).len());
    }

    /// Re-evaluates `g`'s best collapse and puts it in the queue (or takes `g` out); `check`: the
    /// best legal collapse, else the cheapest by cost, checked when it comes up.
    fn refresh(&mut self, g: u32, check: bool) {
        match self.settle(g, check) {
            Some(key) => self.heap.set(g, key),
            None => self.heap.remove(g),
        }
    }

    /// [`Builder::refresh`] but for the queue: re-evaluates `g` and returns its queue key (`None`:
    /// no collapse).
    fn settle(&mut self, g: u32, check: bool) -> Option<u64> {
        let (best, second) = self.evaluate(g, check);
        self.second[g as usize] = second;
        let p = &mut self.pts[g as usize];
        p.set_flag(F_DIRTY | F_STALE, false);
        p.set_best(best);
        p.set_flag(F_CHECKED, check);
        best.map(|b| heap_key(b.tier, b.cost))
    }

    /// Whether `p`'s best collapse is the cheapest of its candidates as they are now, and
    /// [`Builder::second`] the next one (or not known), kept so by `order` as its neighbourhood
    /// changes: a manifold point (no border test, which depends on the fan) with one copy (no seam
    /// test) whose last evaluation was unchecked, with a pairwise cost (a candidate's cost depends
    /// only on the two points, and the point's quadric changes only when a point collapses onto it,
    /// which re-evaluates it), and no change since that it was not told of.
    fn simple(&self, p: &Point) -> bool {
        p.kind == VertexKind::Manifold
            && p.flags & (F_ONE_COPY | F_CHECKED | F_DIRTY | F_STALE) == F_ONE_COPY
            && self.pairwise
    }

    /// The candidate collapse of `u` (record `pu`) onto its neighbour `v` at `cost`, as
    /// [`Builder::evaluate`] ranks it (before seam costs).
    #[inline(always)]
    fn candidate(&self, pu: &Point, v: u32, cost: f64) -> Cand {
        let m = self.mesh;
        // Most neighbours carry the very same weights: their difference is that of u with
        // itself, computed once per point (not always 0: a joint listed twice counts twice).
        let pv = &self.pts[v as usize];
        let difference = if pu.weight_class == pv.weight_class {
            pu.self_difference
        } else {
            let (mu, mv) = (pu.first as usize, pv.first as usize);
            weight_difference(&m.joints[mu], &m.weights[mu], &m.joints[mv], &m.weights[mv])
        };
        let weight_broken = difference > self.options.weight_threshold;
        let cost = finite_cost(cost);
        (u8::from(weight_broken), cost, v, weight_broken, false)
    }

    /// [`Builder::candidate`] as a [`Key`].
    #[inline(always)]
    fn candidate_key(&self, pu: &Point, v: u32, cost: f64) -> Key {
        let c = self.candidate(pu, v, cost);
        key_of(c.0, c.1, c.2)
    }

    /// The cheapest legal collapse of `u` (with `check`; without, the cheapest that slides a border
    /// point along its border, legal or not), or `None` (recording why in `reject`); and, unchecked
    /// for a point with one copy, the second cheapest (else [`NO_KEY`]).
    fn evaluate(&mut self, u: u32, check: bool) -> (Option<Best>, Key) {
        let pu = self.pts[u as usize];
        if !pu.flag(F_ALIVE) {
            return (None, NO_KEY);
        }
        let kind = pu.kind;
        if kind == VertexKind::Complex {
            self.pts[u as usize].reject = Reject::Locked;
            return (None, NO_KEY);
        }
        self.stamp(u);
        self.scratch_cost.clear();
        let nu = &self.scratch_u[..self.scratch_n];
        self.cost.costs(&self.live, u, nu, &mut self.scratch_cost);
        let (found, second, reject) = if !check && pu.flag(F_ONE_COPY) {
            // Reads the scratch lists in place (the general rule below needs `&mut self`).
            self.cheapest_two(u, &pu, nu, &self.scratch_cost)
        } else {
            let scratch = std::mem::take(&mut self.scratch_u);
            let costs = std::mem::take(&mut self.scratch_cost);
            let found = self.evaluate_all(u, &pu, &scratch[..self.scratch_n], &costs, check);
            self.scratch_u = scratch;
            self.scratch_cost = costs;
            (found, NO_KEY, Reject::None)
        };
        if found.is_none() && reject != Reject::None {
            self.pts[u as usize].reject = reject;
        }
        (found, second)
    }

    /// Unchecked, for a point with one copy (no seam costs to add): only the cheapest two
    /// candidates are wanted, kept as they come. Returns them and, when there is none, why.
    #[inline(always)]
    fn cheapest_two(
        &self,
        u: u32,
        pu: &Point,
        nu: &[u32],
        costs: &[f64],
    ) -> (Option<Best>, Key, Reject) {
        let (mut best, mut second) = (NO_KEY, NO_KEY);
        let mut reject = Reject::Topology;
        if pu.kind == VertexKind::Border {
            for (&v, &cost) in nu.iter().zip(costs) {
                if self.edge_faces(u, v) != 1 {
                    reject = Reject::Border;
                    continue;
                }
                let k = self.candidate_key(pu, v, cost);
                (best, second) = two_least(best, second, k);
            }
        } else {
            // Every neighbour is a candidate (most evaluations): the loop with only what it
            // needs in registers, and the tier of a neighbour with u's weights (most) as u's
            // own, decided once (`candidate`'s rule, without its comparison per candidate), as
            // a constant of the loop.
            (best, second) = if pu.self_difference > self.options.weight_threshold {
                self.two_least_off_border::<1>(pu, nu, costs)
            } else {
                self.two_least_off_border::<0>(pu, nu, costs)
            };
        }
        if best == NO_KEY {
            (None, NO_KEY, reject)
        } else {
            (Some(unkey(best)), second, Reject::None)
        }
    }

    /// [`Builder::cheapest_two`]'s two least keys for a point off the border, whose tier with
    /// a neighbour of its own weight class is `OWN`.
    #[inline(always)]
    fn two_least_off_border<const OWN: u8>(
        &self,
        pu: &Point,
        nu: &[u32],
        costs: &[f64],
    ) -> (Key, Key) {
        let (mut best, mut second) = (NO_KEY, NO_KEY);
        if self.one_class {
            // Every neighbour is of u's class: no record read.
            for (&v, &cost) in nu.iter().zip(costs) {
                (best, second) = two_least(best, second, key_of(OWN, finite_cost(cost), v));
            }
            return (best, second);
        }
        let pts = &self.pts[..];
        for (&v, &cost) in nu.iter().zip(costs) {
            let tier = if pts[v as usize].weight_class == pu.weight_class {
                OWN
            } else {
                self.candidate(pu, v, cost).0
            };
            (best, second) = two_least(best, second, key_of(tier, finite_cost(cost), v));
        }
        (best, second)
    }

    /// Every candidate collapse of `u` (record `pu`) onto its neighbours `nu` at `costs` into
    /// `cands` (cleared first), ranked as [`Builder::evaluate`] ranks them: a border point only
    /// along its border (returns [`Reject::Border`] when that left a neighbour out, else
    /// [`Reject::None`]), the seam cost added for a point with copies. Legality is not checked.
    fn candidates(
        &self,
        u: u32,
        pu: &Point,
        nu: &[u32],
        costs: &[f64],
        cands: &mut Vec<Cand>,
    ) -> Reject {
        cands.clear();
        let mut reject = Reject::None;
        for (&v, &cost) in nu.iter().zip(costs) {
            if pu.kind == VertexKind::Border && self.edge_faces(u, v) != 1 {
                reject = Reject::Border;
                continue;
            }
            cands.push(self.candidate(pu, v, cost));
        }
        // Seams only matter for points with copies; find out before sorting, as they change the cost.
        if !pu.flag(F_ONE_COPY) {
            let mut tris = Vec::new();
            self.live_triangles(u, &mut tris);
            for c in cands.iter_mut() {
                if let Some((_, seam)) = self.member_targets_among(u, c.2, &tris, false) {
                    if seam && self.options.keep_seams && !self.mesh.flat_shaded {
                        c.1 += self.seam_floor;
                    }
                    c.4 = seam;
                }
            }
        }
        reject
    }

    /// [`Builder::evaluate`] by the general rule: every candidate listed, seam costs added for a
    /// point with copies, the cheapest (unchecked) or the cheapest legal one (`check`).
    fn evaluate_all(
        &mut self,
        u: u32,
        pu: &Point,
        nu: &[u32],
        costs: &[f64],
        check: bool,
    ) -> Option<Best> {
        let mut cands = std::mem::take(&mut self.scratch_c);
        let mut reject = self.candidates(u, pu, nu, costs, &mut cands);
        if check {
            cands.sort_unstable_by(by_rank);
        } else if let Some(k) = (0..cands.len()).min_by(|&a, &b| by_rank(&cands[a], &cands[b])) {
            // Unchecked, the first candidate is the answer: the cheapest, no sort needed.
            cands.swap(0, k);
            cands.truncate(1);
        }
        let mut found = None;
        for &(tier, cost, v, weight_broken, seam_break) in &cands {
            match if check {
                self.legal(u, v)
            } else {
                Reject::None
            } {
                Reject::None => {}
                r => {
                    reject = r;
                    continue;
                }
            }
            found = Some(Best {
                onto: v,
                tier,
                cost,
                weight_broken,
                seam_break,
            });
            break;
        }
        self.scratch_c = cands;
        if found.is_none() {
            self.pts[u as usize].reject = if reject == Reject::None {
                Reject::Topology
            } else {
                reject
            };
        }
        found
    }

    /// Number of live faces holding both `u` and `v`.
    fn edge_faces(&self, u: u32, v: u32) -> usize {
        self.live
            .faces_of(u)
            .filter(|&f| self.live.faces[f as usize].contains(&v))
            .count()
    }

    /// The neighbours of `u` into `scratch_u` (unsorted, each once), stamped in `mark_u`; nothing
    /// to do when they are there already (the point at the top of the queue is mostly the one
    /// just evaluated).
    #[inline(always)]
    fn stamp(&mut self, u: u32) {
        // Tested at the call (a third of the calls find the stamp there, the top point just
        // evaluated), so that those make no call.
        if self.stamped != u {
            self.stamp_new(u);
        }
    }

    /// [`Builder::stamp`] of a point not stamped now.
    #[inline(never)]
    fn stamp_new(&mut self, u: u32) {
        let stamp = self.next_stamp_u();
        // Borrowed field by field (no taking the list out and putting it back).
        let Builder {
            live,
            pts,
            scratch_u: out,
            ..
        } = self;
        let row = live.group_faces.row(u);
        // Room for every corner (written by index: no capacity check per push).
        if out.len() < 3 * row.len() {
            out.resize(3 * row.len(), 0);
        }
        let n = if pts[u as usize].flag(F_ORIENTED) {
            // The corner after u in each face, each neighbour once: no test for repeats (a
            // coin toss for the branch predictor, the order's largest source of mispredictions
            // when every face gave two corners to test).
            for (&f, o) in row.iter().zip(out.iter_mut()) {
                debug_assert!(live.face_alive[f as usize]);
                let c = corner_after(live.faces[f as usize], u);
                debug_assert!(pts[c as usize].mark != stamp, "point {u}: {c} twice");
                pts[c as usize].mark = stamp;
                *o = c;
            }
            // The same set as the general rule below: every corner of every face is stamped.
            debug_assert!(row.iter().all(|&f| other_corners(live.faces[f as usize], u)
                .iter()
                .all(|&c| pts[c as usize].mark == stamp)));
            row.len()
        } else {
            let mut n = 0;
            for &f in row {
                // Every list holds live faces only between steps (see `Builder::apply`).
                debug_assert!(live.face_alive[f as usize]);
                for c in other_corners(live.faces[f as usize], u) {
                    let p = &mut pts[c as usize];
                    if p.mark != stamp {
                        p.mark = stamp;
                        out[n] = c;
                        n += 1;
                    }
                }
            }
            n
        };
        self.scratch_n = n;
        self.stamped = u;
    }

    /// Checks everything but the order: link condition, a face left, no flip, materials. `u`'s
    /// neighbours must be stamped ([`Builder::stamp`]).
    fn legal(&mut self, u: u32, v: u32) -> Reject {
        // Link condition: the points next to both are exactly the opposite corners of the shared
        // faces. v's neighbours are stamped in `mark_v` here and those also next to u (stamped
        // in the point marks) counted, v's faces on the way; the shared faces are counted in the
        // pass over u's faces below. Without branches: whether a corner is next to u, or seen
        // already, is a coin toss for the predictor.
        let stamp_v = self.next_stamp_v();
        let stamp_u = self.stamp_u;
        let live = &self.live;
        let (mut common, mut faces_v) = (0, 0usize);
        let faces = live.group_faces.row(v);
        if self.pts[v as usize].flag(F_ORIENTED) {
            // Each neighbour of v once, as the corner after v in one face (see `stamp`).
            for &f in faces {
                debug_assert!(live.face_alive[f as usize]);
                let c = corner_after(live.faces[f as usize], v);
                self.mark_v[c as usize] = stamp_v;
                common += usize::from(self.pts[c as usize].mark == stamp_u);
            }
            faces_v = faces.len();
        } else {
            for &f in faces {
                // Every list holds live faces only between steps (see `Builder::apply`).
                debug_assert!(live.face_alive[f as usize]);
                faces_v += 1;
                for c in other_corners(live.faces[f as usize], v) {
                    let seen = &mut self.mark_v[c as usize];
                    let new = *seen != stamp_v;
                    *seen = stamp_v;
                    common += usize::from(new & (self.pts[c as usize].mark == stamp_u));
                }
            }
        }
        // One pass over u's faces: those shared with v, the others' count, whether one of them
        // would lie on a face of v ([`Builder::makes_coincident_faces`]) and whether one flips
        // (a turn of more than about 75 degrees) or is squashed to nothing. The reasons are given
        // in the order they were checked in when each had a pass of its own.
        let pv = live.positions[v as usize];
        let (mut shared, mut faces_u) = (0usize, 0usize);
        let (mut coincident, mut flip) = (false, false);
        for &f in live.group_faces.row(u) {
            // Every list holds live faces only between steps (see `Builder::apply`).
            debug_assert!(live.face_alive[f as usize]);
            faces_u += 1;
            let face = live.faces[f as usize];
            if face.contains(&v) {
                shared += 1;
                continue;
            }
            if !coincident {
                coincident = self.lands_on_face_of(u, v, face);
            }
            if flip {
                continue;
            }
            // As `Live::face_normal` and `Live::face_normal_moved`, on positions read once.
            let c = face.map(|g| live.positions[g as usize]);
            let before = (c[1] - c[0]).cross(c[2] - c[0]);
            // u's corner moved to v (a face of u holds it once): written at its index, not
            // chosen corner by corner (as selects, three masked blends of whole vectors).
            let mut m = c;
            m[usize::from(face[1] == u) + 2 * usize::from(face[2] == u)] = pv;
            let after = (m[1] - m[0]).cross(m[2] - m[0]);
            let lb = before.length();
            if lb <= f32::MIN_POSITIVE {
                continue;
            }
            let la = after.length();
            flip = la <= 1e-6 * lb || before.dot(after) <= FLIP_COS * la * lb;
        }
        self.last_shared = (u, v, shared);
        if common != shared || coincident {
            return Reject::Topology;
        }
        debug_assert!(!self.makes_coincident_faces(u, v));
        if faces_u + faces_v - 2 * shared == 0 {
            return Reject::LastFace;
        }
        if flip {
            return Reject::Flip;
        }
        if !self.has_targets(u, v) {
            return Reject::Material;
        }
        Reject::None
    }

    /// Whether `face` of `u` (not holding `v`), (u, a, b), becomes a face that `v` already has when
    /// `u` moves onto `v`: [`Builder::makes_coincident_faces`] for one face, with `v`'s
    /// neighbours stamped in `mark_v` and `u`'s in the point marks.
    #[inline(always)]
    fn lands_on_face_of(&self, u: u32, v: u32, face: [u32; 3]) -> bool {
        let common = |c: u32| {
            c != u
                && c != v
                && self.mark_v[c as usize] == self.stamp_v
                && self.pts[c as usize].mark == self.stamp_u
        };
        let [a, b] = other_corners(face, u);
        common(a)
            && common(b)
            && self.live.faces_of(v).any(|g| {
                let h = &self.live.faces[g as usize];
                h.contains(&a) && h.contains(&b)
            })
    }

    /// Whether moving `u` onto `v` turns a face of `u`, (u, a, b), into one that `v` already has,
    /// (v, a, b): the tetrahedron case that the link condition lets through. The two faces would
    /// lie on one plane with opposite (or equal) windings, and on a double-sided material which
    /// one a pixel shows is decided by rounding in the depth test, differently on each backend
    /// (tests/agreement.rs, `gpu_matches_cpu_inside_a_sphere_far_from_the_origin`: greenman's
    /// 3-vertex level, two faces back to back, lit with opposite normals). Needs `v`'s
    /// neighbours stamped in `mark_v` by [`Builder::legal`] (and `u`'s by the stamp). `legal` asks it face by face
    /// ([`Builder::lands_on_face_of`]) in its one pass; this, over all of `u`'s faces, is its
    /// debug check that the pass skips none.
    fn makes_coincident_faces(&self, u: u32, v: u32) -> bool {
        self.live.faces_of(u).any(|f| {
            let face = self.live.faces[f as usize];
            !face.contains(&v) && self.lands_on_face_of(u, v, face)
        })
    }

    /// Whether [`Builder::member_targets`] finds a target for every copy of `u` (without building the
    /// list): a copy of `v` with the copy's material, or one that shares a live triangle with it.
    fn has_targets(&self, u: u32, v: u32) -> bool {
        let m = self.mesh;
        let w = self.w;
        // One copy each with the same material (most checks): the general rule's answer, from
        // the point records (in cache) instead of the member rows.
        let (pu, pv) = (&self.pts[u as usize], &self.pts[v as usize]);
        if pu.flags & pv.flags & F_ONE_COPY != 0
            && m.vertex_materials[pu.first as usize] == m.vertex_materials[pv.first as usize]
        {
            return true;
        }
        let vs = w.members.row(v);
        let mut tris = Vec::new();
        w.members.row(u).iter().all(|&a| {
            let mat = m.vertex_materials[a as usize];
            vs.iter().any(|&b| m.vertex_materials[b as usize] == mat) || {
                if tris.is_empty() {
                    self.live_triangles(u, &mut tris);
                }
                tris.iter().any(|c| {
                    c.contains(&a) && c.iter().any(|&c| c != a && w.group_of[c as usize] == v)
                })
            }
        })
    }

    /// For every copy of `u`, the copy of `v` it moves onto, and whether any copy leaves a seam. A copy
    /// moves onto the copy of `v` that shares one of its triangles (most shared first); a copy that
    /// shares none (the other side of a seam, or a soup's other triangles) moves onto the copy of `v`
    /// with its material and the nearest UV (and normal, unless flat-shaded). `None` when some copy
    /// has no copy of `v` with its material.
    fn member_targets(&self, u: u32, v: u32) -> Option<(Members, bool)> {
        let (pu, pv) = (&self.pts[u as usize], &self.pts[v as usize]);
        if pu.flags & pv.flags & F_ONE_COPY != 0 {
            // (Each copy is its point's first member, in the point records: the member rows
            // are not read.)
            let (a, b) = (&pu.first, &pv.first);
            debug_assert!(self.w.members.row(u) == [*a] && self.w.members.row(v) == [*b]);
            // One copy each (most points): the copy of v is the target if it shares a live triangle
            // with u's copy (always, for neighbours), as the general rule below would find. With
            // one copy each, a live triangle holds a and b exactly when a live face holds u and v
            // (the corners of a live face's triangles are copies of its points), and u's faces
            // are in cache where its triangles are not.
            let shares = match self.last_shared {
                (a, b, n) if (a, b) == (u, v) => n > 0,
                _ => self.edge_faces(u, v) > 0,
            };
            debug_assert_eq!(shares, {
                let mut tris = Vec::new();
                self.live_triangles(u, &mut tris);
                tris.iter().any(|c| c.contains(a) && c.contains(b))
            });
            if shares {
                return Some((Members::One((*a, *b)), false));
            }
        }
        let mut tris = Vec::new();
        self.live_triangles(u, &mut tris);
        self.member_targets_among(u, v, &tris, true)
            .map(|(list, seam)| (Members::Many(list), seam))
    }

    /// [`Builder::member_targets`] by its general rule, with `u`'s live triangles given
    /// ([`Builder::live_triangles`]); without `list`, the targets are not kept (the list comes
    /// back empty: only the seam flag and whether every copy has a target).
    fn member_targets_among(
        &self,
        u: u32,
        v: u32,
        tris: &[[u32; 3]],
        list: bool,
    ) -> Option<(Vec<(u32, u32)>, bool)> {
        let m = self.mesh;
        let w = self.w;
        let vs = w.members.row(v);
        let mut out = Vec::with_capacity(if list { w.members.row(u).len() } else { 0 });
        let mut seam = false;
        // Votes (copy of u, copy of v, triangles shared), in one pass over the triangles: a live
        // triangle has exactly one corner in u.
        let mut votes: Vec<(u32, u32, u32)> = Vec::new();
        for corners in tris {
            let Some(&a) = corners.iter().find(|&&c| w.group_of[c as usize] == u) else {
                continue;
            };
            for &c in corners {
                if w.group_of[c as usize] == v {
                    match votes.iter_mut().find(|x| x.0 == a && x.1 == c) {
                        Some(x) => x.2 += 1,
                        None => votes.push((a, c, 1)),
                    }
                }
            }
        }
        for &a in w.members.row(u) {
            let best = votes
                .iter()
                .filter(|x| x.0 == a)
                .max_by_key(|x| (x.2, u32::MAX - x.1));
            let target = if let Some(&(_, c, _)) = best {
                c
            } else {
                let mat = m.vertex_materials[a as usize];
                if !list && seam {
                    // Only whether this copy has a target can still change the answer.
                    if !vs.iter().any(|&b| m.vertex_materials[b as usize] == mat) {
                        return None;
                    }
                    continue;
                }
                let attr = |b: u32| {
                    let (a, b) = (a as usize, b as usize);
                    let mut d = (m.uvs[a] - m.uvs[b]).length_squared();
                    if !m.flat_shaded {
                        d += (m.normals[a] - m.normals[b]).length_squared();
                    }
                    d
                };
                let (c, d) = vs
                    .iter()
                    .filter(|&&b| m.vertex_materials[b as usize] == mat)
                    .map(|&b| (b, attr(b)))
                    .min_by(|x, y| x.1.total_cmp(&y.1))?;
                // Only a copy that has triangles of its own can show a seam.
                let has_faces = tris.iter().any(|c| c.contains(&a));
                if has_faces && d > 1e-10 {
                    seam = true;
                }
                c
            };
            if list {
                out.push((a, target));
            }
        }
        Some((out, seam))
    }

    /// Moves every copy of `u` onto its target in the source triangles.
    fn move_members(&mut self, members: &[(u32, u32)]) {
        for &(a, target) in members {
            self.moved_to[a as usize].set(target);
        }
    }

    /// The source vertex at the corner that started as `i` (path halving keeps the chains short).
    fn current(&self, i: u32) -> u32 {
        let to = &self.moved_to;
        let mut x = i;
        loop {
            let p = to[x as usize].get();
            if p == x {
                return x;
            }
            let up = to[p as usize].get();
            to[x as usize].set(up);
            x = up;
        }
    }

    /// The current corners of the live source triangles around `u` (those of its live faces), into
    /// `out`: each live triangle with a copy of `u` at a corner, once.
    fn live_triangles(&self, u: u32, out: &mut Vec<[u32; 3]>) {
        out.clear();
        for f in self.live.faces_of(u) {
            for &t in self.w.face_triangles.row(f) {
                out.push(self.mesh.triangles[t as usize].map(|i| self.current(i)));
            }
        }
    }
}

/// An indexed 4-ary min-heap of points by (key, point), one entry per point, with the position of
/// each point so that an entry is updated or removed in place. The lazy heap it replaces held a
/// stale entry for every re-evaluation (the bunny: 123k pops for 35k collapses); the order of the
/// points that come out is the same, as (key, point) orders them totally.
mod queue {
    /// Children per node: four halve the depth that a removal sifts through, and four 16-byte
    /// entries are one cache line.
    const ARITY: usize = 4;
    // `Queue::down` picks the least of a full node's children as two pairs (h[0..4]).
    const _: () = assert!(ARITY == 4);

    /// See the module.
    pub struct Queue {
        /// The heap: `(key, point)`, smallest first.
        heap: Vec<(u64, u32)>,
        /// Index of each point in `heap`, `u32::MAX` when absent.
        pos: Vec<u32>,
    }

    impl Queue {
        /// An empty queue for points `0..points`.
        pub fn new(points: usize) -> Queue {
            Queue {
                heap: Vec::with_capacity(points),
                pos: vec![u32::MAX; points],
            }
        }

        /// A queue for points `0..points` holding `entries` (`(key, point)`, each point once),
        /// built at once: each inner node sifted down, last first (linear in the entries).
        pub fn from_entries(points: usize, entries: Vec<(u64, u32)>) -> Queue {
            let mut pos = vec![u32::MAX; points];
            for (i, e) in entries.iter().enumerate() {
                pos[e.1 as usize] = i as u32;
            }
            let mut q = Queue { heap: entries, pos };
            // Every node with a child (child of i: ARITY * i + 1) lies below this bound.
            for i in (0..q.heap.len().div_ceil(ARITY)).rev() {
                q.down(i);
            }
            q
        }

        /// The point with the smallest (key, point).
        pub fn peek(&self) -> Option<u32> {
            self.heap.first().map(|e| e.1)
        }

        /// Puts `g` in with `key`, or changes its key.
        pub fn set(&mut self, g: u32, key: u64) {
            let i = self.pos[g as usize];
            if i == u32::MAX {
                self.heap.push((key, g));
                let i = self.heap.len() - 1;
                self.pos[g as usize] = i as u32;
                self.up(i);
            } else {
                let i = i as usize;
                let old = self.heap[i].0;
                self.heap[i].0 = key;
                if key < old {
                    self.up(i);
                } else if key > old {
                    self.down(i);
                }
            }
        }

        /// Takes `g` out (nothing when it is not in).
        pub fn remove(&mut self, g: u32) {
            let i = self.pos[g as usize];
            if i == u32::MAX {
                return;
            }
            let i = i as usize;
            self.pos[g as usize] = u32::MAX;
            let last = self.heap.len() - 1;
            if i == last {
                self.heap.pop();
                return;
            }
            let moved = self.heap[last];
            self.heap.pop();
            self.heap[i] = moved;
            self.pos[moved.1 as usize] = i as u32;
            if i > 0 && moved < self.heap[(i - 1) / ARITY] {
                self.up(i);
            } else {
                self.down(i);
            }
        }

        fn up(&mut self, mut i: usize) {
            let e = self.heap[i];
            while i > 0 {
                let p = (i - 1) / ARITY;
                if e < self.heap[p] {
                    self.heap[i] = self.heap[p];
                    self.pos[self.heap[i].1 as usize] = i as u32;
                    i = p;
                } else {
                    break;
                }
            }
            self.heap[i] = e;
            self.pos[e.1 as usize] = i as u32;
        }

        fn down(&mut self, mut i: usize) {
            let e = self.heap[i];
            let n = self.heap.len();
            loop {
                let l = ARITY * i + 1;
                if l >= n {
                    break;
                }
                let c = if l + ARITY <= n {
                    // A full node (all but the last): its children as one slice, one bounds
                    // check, the smaller of each pair and then of the two.
                    let h = &self.heap[l..l + ARITY];
                    let a = if h[1] < h[0] { 1 } else { 0 };
                    let b = if h[3] < h[2] { 3 } else { 2 };
                    l + if h[b] < h[a] { b } else { a }
                } else {
                    let mut c = l;
                    for k in l + 1..n {
                        if self.heap[k] < self.heap[c] {
                            c = k;
                        }
                    }
                    c
                };
                if self.heap[c] < e {
                    self.heap[i] = self.heap[c];
                    self.pos[self.heap[i].1 as usize] = i as u32;
                    i = c;
                } else {
                    break;
                }
            }
            self.heap[i] = e;
            self.pos[e.1 as usize] = i as u32;
        }
    }

    #[cfg(test)]
    mod tests {
        use super::Queue;

        /// Against a sorted list under random sets and removes, from a queue built at once
        /// ([`Queue::from_entries`]): the same points come out in the same order.
        #[test]
        fn matches_a_sorted_list() {
            let mut model: Vec<Option<u64>> = vec![None; 64];
            let mut x: u64 = 12345;
            let mut rnd = || {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x
            };
            let mut first = Vec::new();
            for g in 0..64u32 {
                if rnd() % 3 != 0 {
                    let k = rnd() % 16;
                    first.push((k, g));
                    model[g as usize] = Some(k);
                }
            }
            let mut q = Queue::from_entries(64, first);
            for _ in 0..5000 {
                let g = (rnd() % 64) as u32;
                if rnd() % 4 == 0 {
                    q.remove(g);
                    model[g as usize] = None;
                } else {
                    let k = rnd() % 16;
                    q.set(g, k);
                    model[g as usize] = Some(k);
                }
                let best = (0..64u32)
                    .filter_map(|g| model[g as usize].map(|k| (k, g)))
                    .min()
                    .map(|e| e.1);
                assert_eq!(q.peek(), best);
            }
        }
    }
}
