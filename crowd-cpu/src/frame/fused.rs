//! Cull, select and allocate in one pass, for the policies that decide each instance alone
//! (`screen`, `fixed`, `full`: [`LodPolicy::per_instance`]).
//!
//! Why: at a million instances the separate stages write every kept instance's candidate (20
//! bytes) into chunk blocks, pack the blocks (a copy), read every candidate again to select its
//! level, and read candidates and levels a third time to allocate, one thread. Here each chunk of
//! instances is culled, and each kept instance's level and triangle count found while its sphere
//! is in registers, straight into the chunk's block of [`PlannedInstance`]s with offsets local to
//! the chunk, then copied into its place in the plan, adding the sums of the chunks before it,
//! as soon as those are published (a decoupled look-back: a chunk finished before one of its
//! predecessors waits in its thread's second block, or is parked and placed after the pass; no
//! thread ever waits). Each chunk writes its own ranges only, and the offsets are integer sums
//! in instance order: the same plan whatever the split.
//!
//! Kernels ([`Kernel`], chosen at run time): the plain loop below, eight lanes with AVX2
//! (`fused_avx2.rs`), sixteen with AVX-512F (`fused_avx512.rs`); the margins are written only
//! when the caller asks for them.
//!
//! Exactness: the sphere and margin are [`Frustum::cull_lanes`]'s (the bits of `cull_instance`),
//! the level is [`PerInstance::level`] on the same [`Candidate`] the two-pass path builds (the
//! policy's own functions), and the triangle count and offsets follow `plan::allocate` line by
//! line; tests compare whole plans and margins against the two-pass path.
//!
//! [`LodPolicy::per_instance`]: crowd_core::policy::LodPolicy::per_instance

use super::stages::{clip_bounds, CULL_CHUNK};
use crowd_core::cull::{CullLanes, CullResult, Frustum, LANES};
use crowd_core::frame::{FramePlan, InstanceRecord, PlannedInstance};
use crowd_core::policy::{Candidate, ErrorSearch, PerInstance, SelectInput};
use crowd_core::pool::CharacterPool;
use crowd_core::CoreError;
use glam::Vec3;
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};

/// The fused pass's buffers, kept from frame to frame.
#[derive(Debug, Default)]
pub struct FusedScratch {
    /// Per chunk, its sums, published for the chunks after it.
    published: Vec<Published>,
    /// Per chunk, room for its planned entries when they cannot go straight to their place.
    blocks: Vec<PlannedInstance>,
    /// Per character, its level when the rule ignores the instance (`fixed`, `full`).
    char_levels: Vec<u32>,
    /// Per instance, the last heading seen and its `sin_cos` (as `stages::CullScratch` keeps
    /// them, one array per quantity so that a SIMD kernel loads eight at once).
    headings: Headings,
    /// The pool's tables laid out for the SIMD kernel, rebuilt every frame.
    tables: Tables,
    /// The widest kernel to use where the CPU has it (the widest by default).
    kernel: Option<Kernel>,
    /// The kernel the last pass ran.
    ran: Option<Kernel>,
    /// How many chunks the last pass parked.
    parked: usize,
    /// Whether [`super::CpuCrowd`]'s fused frames leave the margins out (see
    /// [`super::CpuCrowd::set_margins`]).
    no_margins: bool,
    /// Tests: every chunk parks its entries (the path taken when a chunk finishes before the
    /// ones before it).
    always_park: bool,
}

impl FusedScratch {
    /// Turns the SIMD kernels off (`false`) or back on (the widest the CPU has), for comparing
    /// them with the plain loop: all give the same bits.
    pub fn set_simd(&mut self, on: bool) {
        self.kernel = (!on).then_some(Kernel::Plain);
    }

    /// Uses at most kernel `k` (the CPU's best at or below it), for comparing kernels: all give
    /// the same bits.
    pub fn set_kernel(&mut self, k: Kernel) {
        self.kernel = Some(k);
    }

    /// The kernel the last pass ran (`None` before the first): the next pass's [`Self::kernel`],
    /// or a narrower one where the pool's tables did not suit it.
    pub fn last_kernel(&self) -> Option<Kernel> {
        self.ran
    }

    /// How many chunks of [`stages::CULL_CHUNK`](super::stages::CULL_CHUNK) instances the last
    /// pass parked (finished while a chunk before them was still being done, so placed after
    /// the pass): few on idle cores, most of them when a thread is preempted for long.
    pub fn parked_chunks(&self) -> usize {
        self.parked
    }

    /// The kernel the next pass runs (the widest allowed that the CPU has), unless the pool's
    /// tables do not suit it (see [`Self::last_kernel`]).
    pub fn kernel(&self) -> Kernel {
        let wanted = self.kernel.unwrap_or(Kernel::Avx512);
        if wanted >= Kernel::Avx512 && avx512::available() {
            Kernel::Avx512
        } else if wanted >= Kernel::Avx2 && avx2::available() {
            Kernel::Avx2
        } else {
            Kernel::Plain
        }
    }

    /// Makes every chunk park its entries and place them after the pass (`true`), as a chunk
    /// does when it finishes before the chunks before it: for measuring what direct placement
    /// saves (the same plan either way).
    pub fn set_park_every_chunk(&mut self, on: bool) {
        self.always_park = on;
    }

    /// Forgets the headings (as if every instance had turned), so that the next pass computes
    /// every `sin_cos` (as `stages::CullScratch::forget_headings`).
    pub fn forget_headings(&mut self) {
        let nan = f32::from_bits(u32::MAX);
        let (s, c) = nan.sin_cos();
        self.headings.bits.fill(nan.to_bits());
        self.headings.sin.fill(s);
        self.headings.cos.fill(c);
    }
}

/// The kernels of the fused pass, narrowest first: each gives the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kernel {
    /// The plain loop (`Frustum::cull_lanes` and the policy's functions).
    Plain,
    /// Eight instances at a time (x86-64 with AVX2, `fused_avx2.rs`).
    Avx2,
    /// Sixteen instances at a time (x86-64 with AVX-512F, `fused_avx512.rs`).
    Avx512,
}

/// Headings and their `f32::sin_cos`, one entry per instance: an entry whose bits match the
/// heading gives exactly what computing `sin_cos` again would.
#[derive(Clone, Debug, Default)]
struct Headings {
    bits: Vec<u32>,
    sin: Vec<f32>,
    cos: Vec<f32>,
}

impl Headings {
    /// Sized to `n` instances; new entries hold heading 0 (bits 0, `sin_cos` (0, 1)).
    fn resize(&mut self, n: usize) {
        self.bits.resize(n, 0);
        self.sin.resize(n, 0.0);
        self.cos.resize(n, 1.0);
    }
}

/// One chunk's slices of [`Headings`].
struct HeadingsMut<'a> {
    bits: &'a mut [u32],
    sin: &'a mut [f32],
    cos: &'a mut [f32],
}

impl HeadingsMut<'_> {
    /// Entries `k..`.
    fn from(&mut self, k: usize) -> HeadingsMut<'_> {
        HeadingsMut {
            bits: &mut self.bits[k..],
            sin: &mut self.sin[k..],
            cos: &mut self.cos[k..],
        }
    }

    /// `h.sin_cos()` through entry `k` (computed and stored when the bits differ).
    #[inline(always)]
    fn sin_cos(&mut self, k: usize, h: f32) -> (f32, f32) {
        if self.bits[k] != h.to_bits() {
            let (s, c) = h.sin_cos();
            (self.bits[k], self.sin[k], self.cos[k]) = (h.to_bits(), s, c);
        }
        (self.sin[k], self.cos[k])
    }
}

/// The pool's tables as the SIMD kernel reads them (see `fused_avx2.rs`), rebuilt every frame
/// (a few kilobytes per character, some microseconds).
#[derive(Clone, Debug, Default)]
pub(crate) struct Tables {
    /// `pool.clips[k].bounds`, 16 bytes apart (at least one entry).
    pub bounds: Vec<[f32; 4]>,
    /// Whether the level tables below were built (they are not for a corrupt pool).
    pub ready: bool,
    /// Per character: its search parameters for `screen`.
    pub chars: Vec<CharSearch>,
    /// Per character: `(n, t)` of every instance for `fixed` and `full`.
    pub fixed: Vec<[u32; 2]>,
    /// Every character's buckets, back to back: `(n, t)` of the bucket's run when no run
    /// starts inside the bucket, else `(IMPURE | run, 0)` (the run to scan from).
    pub bucket: Vec<[u32; 2]>,
    /// Every character's run values (strictly decreasing, then `-inf`), back to back.
    pub x: Vec<f32>,
    /// `(n, t)` of every run of `x`: `n = max(level, min_level)`, `t = tri_count[min(n, last)]`.
    pub nt: Vec<[u32; 2]>,
    /// The same per character and per clip, one column per quantity (the 16-lane kernel).
    pub columns: Columns,
}

/// The pool's per-character and per-clip values as columns, for the 16-lane kernel
/// (`fused_avx512.rs`), which reads them per lane: from registers when there are at most 16 of
/// each, else by gathers. Rebuilt with [`Tables`].
#[derive(Clone, Debug, Default)]
pub(crate) struct Columns {
    /// Whether they were built (the level tables are ready and the kernel may run).
    pub built: bool,
    /// Per character: `clip_offset` and `clip_count` of the pool's record.
    pub clip_offset: Vec<u32>,
    /// See `clip_offset`.
    pub clip_count: Vec<u32>,
    /// Per character: `u32::MAX` where its search qualified ([`CharSearch::fast`]), else 0.
    pub fast: Vec<u32>,
    /// Per character: [`CharSearch::hi`].
    pub hi: Vec<u32>,
    /// Per character: [`CharSearch::lo`].
    pub lo: Vec<u32>,
    /// Per character: [`CharSearch::shift`].
    pub shift: Vec<u32>,
    /// Per character: `bucket_at - base` (wrapping), so that bits `u` in `[lo, hi)` read
    /// `bucket[(u >> shift) + bucket_add]`.
    pub bucket_add: Vec<u32>,
    /// Per character: the entry of [`Tables::bucket`] holding `nt_lo` (thresholds below `lo`);
    /// `nt_hi` (at or above `hi`) is the next one.
    pub lo_slot: Vec<u32>,
    /// Per character: `(n, t)` of the rule's level for `fixed` and `full`, as [`Tables::fixed`].
    pub fixed_n: Vec<u32>,
    /// See `fixed_n`.
    pub fixed_t: Vec<u32>,
    /// Per clip: its bounds `(x, y, z, r)`, as [`Tables::bounds`] (at least one entry).
    pub bounds: [Vec<f32>; 4],
}

impl Columns {
    /// Rebuilt from `pool` and the tables above (built first).
    fn rebuild(&mut self, pool: &CharacterPool, t: &Tables) {
        let chars = &pool.characters;
        self.clip_offset.clear();
        self.clip_offset.extend(chars.iter().map(|c| c.clip_offset));
        self.clip_count.clear();
        self.clip_count.extend(chars.iter().map(|c| c.clip_count));
        for (k, col) in self.bounds.iter_mut().enumerate() {
            col.clear();
            col.extend(t.bounds.iter().map(|b| b[k]));
        }
        // The kernel needs the search parameters of every character (and for `fixed`, its
        // level; `screen` has none).
        self.built = t.ready && t.chars.len() == chars.len();
        let cols = [
            &mut self.fast,
            &mut self.hi,
            &mut self.lo,
            &mut self.shift,
            &mut self.bucket_add,
            &mut self.lo_slot,
            &mut self.fixed_n,
            &mut self.fixed_t,
        ];
        for col in cols {
            col.clear();
        }
        if !self.built {
            return;
        }
        for (k, p) in t.chars.iter().enumerate() {
            let f = t.fixed.get(k).copied().unwrap_or_default();
            self.fast.push(if p.fast { u32::MAX } else { 0 });
            self.hi.push(p.hi);
            self.lo.push(p.lo);
            self.shift.push(p.shift);
            self.bucket_add.push(p.bucket_at.wrapping_sub(p.base));
            self.lo_slot.push(p.lo_slot);
            self.fixed_n.push(f[0]);
            self.fixed_t.push(f[1]);
        }
    }
}

/// Marks a bucket of [`Tables::bucket`] whose thresholds do not all select the same run.
const IMPURE: u32 = 1 << 31;

/// One character's [`crowd_core::policy::SearchParts`] for [`Tables::screen`], its tables'
/// offsets made global.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CharSearch {
    /// Whether the character's search qualified (else the reference answers).
    pub fast: bool,
    /// Threshold bits at or above: `nt_hi`.
    pub hi: u32,
    /// Threshold bits below: `nt_lo`.
    pub lo: u32,
    /// Bucket of bits `u`: `bucket_at + (u >> shift) - base`.
    pub shift: u32,
    /// See `shift`.
    pub base: u32,
    /// See `shift`.
    pub bucket_at: u32,
    /// Where the character's runs start in `x` and `nt`.
    pub run_at: u32,
    /// `(n, t)` of run 0.
    pub nt_hi: [u32; 2],
    /// `(n, t)` of run `positive`.
    pub nt_lo: [u32; 2],
    /// The entry of [`Tables::bucket`] that holds `nt_lo`, then `nt_hi` (after the character's
    /// buckets), so that the 16-lane kernel reads every threshold's `(n, t)` by one gather.
    pub lo_slot: u32,
}

/// `(n, t)` of a level: `n` as given, `t = tri_count[min(n, vertex_count)]` (as allocation).
fn with_tris(lod: &crowd_core::policy::CharLod<'_>, n: u32) -> [u32; 2] {
    [n, lod.tri_count[(n as usize).min(lod.tri_count.len() - 1)]]
}

impl Tables {
    /// Rebuilds the tables for `pool`, `input` and the rule's per-character levels.
    fn rebuild(&mut self, pool: &CharacterPool, input: &SelectInput<'_>, char_levels: &[u32]) {
        self.bounds.clear();
        self.bounds.extend(pool.clips.iter().map(|c| c.bounds));
        if self.bounds.is_empty() {
            self.bounds.push([0.0; 4]);
        }
        self.chars.clear();
        self.fixed.clear();
        self.bucket.clear();
        self.x.clear();
        self.nt.clear();
        let chars = &input.chars;
        // A pool whose tables are empty or absurd keeps the plain functions.
        self.ready = chars.iter().all(|c| {
            !c.tri_count.is_empty() && c.vertex_count < IMPURE && c.level_up.len() < IMPURE as usize
        });
        if !self.ready {
            return;
        }
        self.fixed.extend(
            chars
                .iter()
                .zip(char_levels)
                .map(|(lod, &n)| with_tris(lod, n)),
        );
        let searches = input.searches();
        for (c, lod) in chars.iter().enumerate() {
            let parts = searches.and_then(|s| s[c].parts());
            let Some(p) = parts else {
                self.chars.push(CharSearch::default());
                continue;
            };
            let run_at = self.x.len() as u32;
            let bucket_at = self.bucket.len() as u32;
            let nt_of = |run: usize| with_tris(lod, p.level[run].max(lod.min_level));
            self.x.extend_from_slice(p.x);
            self.nt.extend((0..p.level.len()).map(nt_of));
            // A bucket covers bits [max(bottom, lo), min(top, hi - 1)]; its stored run is that
            // of its top. It is pure when its bottom selects the same run.
            for (b, &run) in p.bucket.iter().enumerate() {
                let bottom = (((b as u64 + p.base as u64) << p.shift) as u32).max(p.lo);
                let at_bottom = p.x.partition_point(|&v| v > f32::from_bits(bottom)) as u32;
                self.bucket.push(if at_bottom == run {
                    nt_of(run as usize)
                } else {
                    [IMPURE | run, 0]
                });
            }
            let lo_slot = self.bucket.len() as u32;
            self.bucket.push(nt_of(p.positive as usize));
            self.bucket.push(nt_of(0));
            self.chars.push(CharSearch {
                fast: true,
                lo_slot,
                hi: p.hi,
                lo: p.lo,
                shift: p.shift,
                base: p.base,
                bucket_at,
                run_at,
                nt_hi: nt_of(0),
                nt_lo: nt_of(p.positive as usize),
            });
        }
        if self.x.len() >= IMPURE as usize || self.bucket.len() >= IMPURE as usize {
            self.ready = false;
        }
    }

    /// Rebuilds the tables and their columns.
    fn rebuild_all(&mut self, pool: &CharacterPool, input: &SelectInput<'_>, char_levels: &[u32]) {
        self.rebuild(pool, input, char_levels);
        let mut columns = std::mem::take(&mut self.columns);
        columns.rebuild(pool, self);
        self.columns = columns;
    }

    /// `(n, t)` of a kept instance of character `ch` whose `screen` threshold is `e`, as
    /// `ErrorSearch::level` then `max(min_level)` then allocation's triangle count give them;
    /// `None` where the reference must answer (a negative or NaN threshold, a table that did
    /// not qualify).
    #[inline(always)]
    pub fn screen(&self, ch: usize, e: f32) -> Option<[u32; 2]> {
        let p = &self.chars[ch];
        let u = e.to_bits();
        if !p.fast || u > 0x7f80_0000 {
            return None;
        }
        Some(if u >= p.hi {
            p.nt_hi
        } else if u < p.lo {
            p.nt_lo
        } else {
            let b = self.bucket[(p.bucket_at + (u >> p.shift) - p.base) as usize];
            if b[0] & IMPURE == 0 {
                b
            } else {
                // The scan of ErrorSearch::level, ended by the character's -inf sentinel.
                let mut r = (p.run_at + (b[0] & !IMPURE)) as usize;
                while self.x[r] > e {
                    r += 1;
                }
                self.nt[r]
            }
        })
    }
}

/// The buffers of a frame that the chunks write in their own ranges (see
/// [`cull_select_allocate`]).
#[derive(Clone, Copy)]
struct Shared {
    margins: *mut f32,
    bits: *mut u32,
    sin: *mut f32,
    cos: *mut f32,
    plan: *mut PlannedInstance,
    blocks: *mut PlannedInstance,
}

// SAFETY: the pointers are only used for the disjoint ranges of claimed chunks.
unsafe impl Send for Shared {}
// SAFETY: as above.
unsafe impl Sync for Shared {}

thread_local! {
    /// Each thread's two blocks of one chunk's planned entries (offsets local to the chunk):
    /// the chunk being done, and the last one if it waits for its place.
    static BLOCKS: RefCell<[Vec<PlannedInstance>; 2]> =
        const { RefCell::new([Vec::new(), Vec::new()]) };
}

/// Entries per chunk in [`FusedScratch::blocks`]: a chunk's instances and the kernels' slack.
const PARK_STRIDE: usize = CULL_CHUNK + avx512::SLACK;

/// What one chunk has published for the chunks after it (decoupled look-back): its own sums
/// (`state` [`AGGREGATE`]), then, once known, the sums of every chunk up to it (`state`
/// [`INCLUSIVE`]). The state is stored (release) after the sums it announces, and loaded
/// (acquire) before they are read.
#[derive(Debug, Default)]
struct Published {
    state: AtomicU32,
    /// Whether this chunk holds an invalid instance.
    bad: AtomicBool,
    /// Whether its entries wait in `FusedScratch::blocks` for their place.
    deferred: AtomicBool,
    own: [AtomicU64; 3],
    inclusive: [AtomicU64; 3],
}

/// [`Published::state`]: the chunk's own sums are stored.
const AGGREGATE: u32 = 1;
/// [`Published::state`]: the sums up to and including the chunk are stored too.
const INCLUSIVE: u32 = 2;

fn sums(t: &ChunkTotals) -> [u64; 3] {
    [t.kept as u64, t.vertices, t.triangles]
}

fn totals(s: [u64; 3]) -> ChunkTotals {
    ChunkTotals {
        kept: s[0] as u32,
        bad: false,
        vertices: s[1],
        triangles: s[2],
    }
}

fn add(a: [u64; 3], b: [u64; 3]) -> [u64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn store(to: &[AtomicU64; 3], s: [u64; 3]) {
    for (a, v) in to.iter().zip(s) {
        a.store(v, Ordering::Relaxed);
    }
}

fn load(from: &[AtomicU64; 3]) -> [u64; 3] {
    from.each_ref().map(|a| a.load(Ordering::Relaxed))
}

/// The sums of the chunks before `k`, if every one of them has published: summed back to the
/// nearest inclusive sums. Never waits: `None` when a chunk before is still being done.
fn look_back(published: &[Published], k: usize) -> Option<[u64; 3]> {
    let mut sum = [0; 3];
    for p in published[..k].iter().rev() {
        match p.state.load(Ordering::Acquire) {
            INCLUSIVE => return Some(add(sum, load(&p.inclusive))),
            AGGREGATE => sum = add(sum, load(&p.own)),
            _ => return None,
        }
    }
    Some(sum)
}

/// Copies a chunk's `block` (offsets local to the chunk) to `plan` from entry `before.kept`,
/// adding the offsets of the chunks before it.
///
/// # Safety
/// `plan` must have room for `before.kept + block.len()` entries, and no other thread may write
/// that range.
unsafe fn place(block: &[PlannedInstance], before: &ChunkTotals, plan: *mut PlannedInstance) {
    // Every offset fits in u32 once the totals pass the checks (else the plan is left empty).
    let (vb, ib) = (before.vertices as u32, (3 * before.triangles) as u32);
    // SAFETY: the caller's range, which `block` (a thread's own buffer) does not overlap.
    let to = unsafe { std::slice::from_raw_parts_mut(plan.add(before.kept as usize), block.len()) };
    #[cfg(target_arch = "x86_64")]
    if avx512::available() {
        // SAFETY: the CPU has AVX-512F.
        unsafe { place_avx512(block, vb, ib, to) };
        return;
    }
    place_words(block, vb, ib, to);
}

/// [`place_words`] compiled for AVX-512 (five loads, adds and stores per 16 entries).
#[cfg(target_arch = "x86_64")]
#[clippy::msrv = "1.89"]
#[target_feature(enable = "avx512f")]
fn place_avx512(block: &[PlannedInstance], vb: u32, ib: u32, to: &mut [PlannedInstance]) {
    place_words(block, vb, ib, to);
}

/// `to[j] = block[j]` with `vb` and `ib` added to the offsets: 16 entries (80 words) at a time,
/// as one add of a fixed pattern per word, which the compiler turns into vector operations.
#[inline(always)]
fn place_words(block: &[PlannedInstance], vb: u32, ib: u32, to: &mut [PlannedInstance]) {
    let mut pat = [0u32; 80];
    for e in pat.chunks_exact_mut(5) {
        e[3] = vb;
        e[4] = ib;
    }
    let src: &[u32] = bytemuck::cast_slice(block);
    let dst: &mut [u32] = bytemuck::cast_slice_mut(to);
    let whole = src.len() / 80 * 80;
    for (d, s) in dst[..whole]
        .chunks_exact_mut(80)
        .zip(src[..whole].chunks_exact(80))
    {
        for ((d, s), p) in d.iter_mut().zip(s).zip(&pat) {
            *d = s.wrapping_add(*p);
        }
    }
    for ((d, s), p) in dst[whole..].iter_mut().zip(&src[whole..]).zip(&pat) {
        *d = s.wrapping_add(*p);
    }
}

/// One chunk's sums (or, published, the sums of every chunk up to it).
#[derive(Clone, Copy, Debug, Default)]
struct ChunkTotals {
    /// Instances planned (kept by the frustum, given vertices).
    kept: u32,
    /// Whether an instance of the chunk names a character or clip that does not exist.
    bad: bool,
    /// Sum of their `n`.
    vertices: u64,
    /// Sum of their `t`.
    triangles: u64,
}

/// What the fused pass did with a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fused {
    /// The plan is made.
    Planned,
    /// Instance `.0` names a character or clip the pool lacks (the first one); the plan is
    /// cleared.
    BadInstance(usize),
    /// The frame's vertices exceed the policy's budget: the policy must select over the
    /// candidates (the two-pass path); the margins are made, the plan is not.
    OverBudget,
}

/// The per-frame constants of the pass.
struct Ctx<'a> {
    pool: &'a CharacterPool,
    frustum: &'a Frustum,
    eye: Vec3,
    time: f32,
    input: &'a SelectInput<'a>,
    rule: PerInstance,
    search: Option<&'a [ErrorSearch]>,
    /// Per character, its level under a rule that ignores the instance; empty for `screen`.
    char_levels: &'a [u32],
    /// The tables of the SIMD kernels, and the kernel to run.
    tables: &'a Tables,
    kernel: Kernel,
    /// Whether the margins are written.
    margins: bool,
}

/// Culls every instance, selects the kept ones' levels by `rule` and allocates them into `plan`,
/// as `stages::cull`, then the policy's `select`, then `plan::allocate` would (the same margins,
/// plan and errors). `input` gives the pool's tables and the view (its candidates are not read);
/// `budget` is the policy's. `margins`, when given, gets every instance's cull margin (as
/// `stages::cull` writes them; 4 bytes per instance written per frame, so only when asked for).
/// Fails on the limits of `plan::check_limits`, leaving the plan empty.
#[allow(clippy::too_many_arguments)]
pub fn cull_select_allocate(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    frustum: &Frustum,
    eye: Vec3,
    time: f32,
    input: &SelectInput<'_>,
    rule: PerInstance,
    budget: Option<u64>,
    max_vertices: u64,
    margins: Option<&mut Vec<f32>>,
    scratch: &mut FusedScratch,
    plan: &mut FramePlan,
) -> Result<Fused, CoreError> {
    let n = instances.len();
    let want_margins = margins.is_some();
    let margins = margins.map(|m| {
        m.resize(n, 0.0);
        m.as_mut_ptr()
    });
    let chunks = n.div_ceil(CULL_CHUNK);
    scratch.published.clear();
    scratch.published.resize_with(chunks, Published::default);
    // Written only for chunks that park their entries (sized once), one block per chunk.
    scratch
        .blocks
        .resize(chunks * PARK_STRIDE, PlannedInstance::default());
    rule.character_levels(input, &mut scratch.char_levels);
    let mut kernel = scratch.kernel();
    if kernel != Kernel::Plain {
        scratch
            .tables
            .rebuild_all(pool, input, &scratch.char_levels);
        if kernel == Kernel::Avx512 && !avx512::usable(&scratch.tables) {
            kernel = Kernel::Avx2;
        }
    }
    scratch.ran = Some(kernel);
    scratch.headings.resize(n);
    let ctx = Ctx {
        pool,
        frustum,
        eye,
        time,
        input,
        rule,
        search: input.searches(),
        char_levels: &scratch.char_levels,
        tables: &scratch.tables,
        kernel,
        margins: want_margins,
    };
    // Room for every instance; the planned prefix is written below and the length set last.
    plan.instances.clear();
    plan.instances.reserve(n);
    plan.vertices = 0;
    plan.triangles = 0;
    let h = &mut scratch.headings;
    let shared = Shared {
        margins: margins.unwrap_or(std::ptr::null_mut()),
        bits: h.bits.as_mut_ptr(),
        sin: h.sin.as_mut_ptr(),
        cos: h.cos.as_mut_ptr(),
        plan: plan.instances.as_mut_ptr(),
        blocks: scratch.blocks.as_mut_ptr(),
    };
    // A reference, so that the closure captures the whole (Sync) struct, not its raw fields.
    let shared = &shared;
    let published = &scratch.published[..];
    let next = AtomicUsize::new(0);
    let always_park = scratch.always_park;
    // Places chunk `k`'s entries `block` (sums `own`, published) if the chunks before it have
    // all published theirs; `false` (nothing done) if one is still being done.
    let try_place = |k: usize, own: &ChunkTotals, block: &[PlannedInstance]| -> bool {
        let Some(before) = look_back(published, k).filter(|_| !always_park) else {
            return false;
        };
        let p = &published[k];
        store(&p.inclusive, add(before, sums(own)));
        p.state.store(INCLUSIVE, Ordering::Release);
        // SAFETY: the chunk's own range of the plan (its place follows from the sums before
        // it), within its capacity of `n`.
        unsafe { place(&block[..own.kept as usize], &totals(before), shared.plan) };
        true
    };
    // Chunk `k`'s own block of `blocks`, where its parked entries wait for their place.
    let park_block = |k: usize| {
        // SAFETY: chunk k's own range of `blocks` (`chunks * PARK_STRIDE` entries), which only
        // the thread that claimed chunk k writes.
        unsafe { std::slice::from_raw_parts_mut(shared.blocks.add(k * PARK_STRIDE), PARK_STRIDE) }
    };
    // Parks chunk `k`'s entries in its own block of `blocks`, placed after the pass.
    let park = |k: usize, own: &ChunkTotals, block: &[PlannedInstance]| {
        published[k].deferred.store(true, Ordering::Relaxed);
        let kept = &block[..own.kept as usize];
        park_block(k)[..kept.len()].copy_from_slice(kept);
    };
    rayon::broadcast(|_| {
        BLOCKS.with(|blocks| {
            let mut blocks = blocks.borrow_mut();
            for b in blocks.iter_mut() {
                b.resize(PARK_STRIDE, PlannedInstance::default());
            }
            let [b0, b1] = &mut *blocks;
            let mut cur = (b0, b1);
            // This thread's last chunk when the chunks before it were not all done yet: its
            // number and sums, its entries in `cur.1`. It is placed after the next chunk (by
            // then they most often are), else parked: no thread ever waits.
            let mut pending: Option<(usize, ChunkTotals)> = None;
            // Whether a chunk before this thread's last ones is still not done (its thread
            // was preempted, most often): then the next chunks are written straight into their
            // parking blocks, which saves copying them there when they cannot be placed.
            let mut behind = always_park;
            loop {
                // Chunks are claimed in order: most find the sums of the chunks before them
                // published when they are done.
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= chunks {
                    break;
                }
                let first = k * CULL_CHUNK;
                let len = CULL_CHUNK.min(n - first);
                // SAFETY: chunk k is this thread's alone (claimed above), and these are its
                // ranges of buffers of `n` entries, which no other chunk touches.
                let (m, hs) = unsafe {
                    (
                        if want_margins {
                            std::slice::from_raw_parts_mut(shared.margins.add(first), len)
                        } else {
                            &mut []
                        },
                        HeadingsMut {
                            bits: std::slice::from_raw_parts_mut(shared.bits.add(first), len),
                            sin: std::slice::from_raw_parts_mut(shared.sin.add(first), len),
                            cos: std::slice::from_raw_parts_mut(shared.cos.add(first), len),
                        },
                    )
                };
                let direct = behind;
                let out = if direct { park_block(k) } else { &mut *cur.0 };
                let own = chunk(&ctx, first, &instances[first..first + len], hs, m, out);
                let p = &published[k];
                store(&p.own, sums(&own));
                p.bad.store(own.bad, Ordering::Relaxed);
                p.state.store(AGGREGATE, Ordering::Release);
                if let Some((pk, pown)) = pending.take() {
                    if !try_place(pk, &pown, cur.1) {
                        park(pk, &pown, cur.1);
                        behind = true;
                    }
                }
                if try_place(k, &own, out) {
                    behind = always_park;
                } else if direct {
                    p.deferred.store(true, Ordering::Relaxed);
                } else {
                    pending = Some((k, own));
                    cur = (cur.1, cur.0);
                }
            }
            if let Some((pk, pown)) = pending {
                if !try_place(pk, &pown, cur.1) {
                    park(pk, &pown, cur.1);
                }
            }
        })
    });
    // Every chunk has published its sums: place the parked blocks.
    let mut before = [0u64; 3];
    let mut parked = Vec::new();
    for (k, p) in published.iter().enumerate() {
        if p.deferred.load(Ordering::Relaxed) {
            parked.push((k, before));
        }
        before = add(before, load(&p.own));
    }
    let all = totals(before);
    scratch.parked = parked.len();
    let blocks = &scratch.blocks;
    parked.par_iter().for_each(|&(k, before)| {
        let kept = published[k].own[0].load(Ordering::Relaxed) as usize;
        let first = k * PARK_STRIDE;
        // SAFETY: chunk k's own range of the plan; the chunks' ranges are disjoint.
        unsafe { place(&blocks[first..first + kept], &totals(before), shared.plan) };
    });

    if let Some(c) = published.iter().position(|p| p.bad.load(Ordering::Relaxed)) {
        let first = c * CULL_CHUNK;
        let end = (first + CULL_CHUNK).min(n);
        let bad = (first..end).find(|&i| clip_bounds(pool, &instances[i]).is_none());
        // A chunk is marked bad only for such an instance.
        return Ok(Fused::BadInstance(bad.unwrap_or(first)));
    }
    let (kept, v, t) = (all.kept as usize, all.vertices, all.triangles);
    plan.culled = n.saturating_sub(kept) as u32;
    if budget.is_some_and(|b| v > b) {
        return Ok(Fused::OverBudget);
    }
    crowd_core::plan::check_limits(v, t, max_vertices)?;
    plan.vertices = v;
    plan.triangles = t;
    // SAFETY: every chunk wrote its planned entries at its prefix-summed place, so entries
    // 0..kept are written (PlannedInstance is plain data), and kept <= n <= capacity.
    unsafe { plan.instances.set_len(kept) };
    Ok(Fused::Planned)
}

/// Batches of [`LANES`] staged together by [`chunk_scalar`] (256 instances, about 13 KB of lanes).
const GROUP: usize = 32;

/// One chunk: instances `inst` (the first being instance `first`, with their heading entries
/// `hs`) into their margins `m` and their planned entries at the front of `out`, offsets counted
/// from the chunk's start. The SIMD kernel takes the whole batches of eight where it runs, the
/// plain loop the rest.
#[inline(never)]
fn chunk(
    ctx: &Ctx<'_>,
    first: usize,
    inst: &[InstanceRecord],
    mut hs: HeadingsMut<'_>,
    m: &mut [f32],
    out: &mut [PlannedInstance],
) -> ChunkTotals {
    let mut totals = ChunkTotals::default();
    let mut done = 0;
    if ctx.kernel == Kernel::Avx512 {
        // SAFETY: `ctx.kernel` is Avx512 only where `avx512::available()` and `usable`; `out`
        // has `SLACK` entries past the chunk's and `m` is the chunk's when written.
        done = unsafe { avx512::chunk(ctx, first, inst, &mut hs, m, out, &mut totals) };
    }
    if ctx.kernel >= Kernel::Avx2 {
        let mut rest = hs.from(done);
        let m = if ctx.margins {
            &mut m[done..]
        } else {
            &mut m[..]
        };
        // SAFETY: `ctx.kernel` is Avx2 or more only where `avx2::available()`.
        done += unsafe {
            avx2::chunk(
                ctx,
                first + done,
                &inst[done..],
                &mut rest,
                m,
                out,
                &mut totals,
            )
        };
    }
    let m = if ctx.margins { &mut m[done..] } else { m };
    chunk_scalar(
        ctx,
        first + done,
        &inst[done..],
        hs.from(done),
        m,
        out,
        &mut totals,
    );
    totals
}

/// Appends a planned entry for kept instance `id` (of character `ch`) at level `n` to `out`
/// (at `totals.kept`), as `plan::allocate` does: level 0 is left out (counted as culled).
#[inline(always)]
fn plan_one(
    ctx: &Ctx<'_>,
    id: u32,
    ch: u32,
    n: u32,
    out: &mut [PlannedInstance],
    totals: &mut ChunkTotals,
) {
    if n == 0 {
        return;
    }
    let lod = &ctx.input.chars[ch as usize];
    let tris = lod.tri_count[(n as usize).min(lod.tri_count.len() - 1)];
    push(id, n, tris, out, totals);
}

/// Appends `(id, n, t)` at the chunk's running offsets.
#[inline(always)]
fn push(id: u32, n: u32, t: u32, out: &mut [PlannedInstance], totals: &mut ChunkTotals) {
    out[totals.kept as usize] = PlannedInstance {
        id,
        n,
        t,
        // Local to the chunk; wrapped like the totals, which are checked before use.
        vertex_offset: totals.vertices as u32,
        index_offset: (3 * totals.triangles) as u32,
    };
    totals.kept += 1;
    totals.vertices += n as u64;
    totals.triangles += t as u64;
}

/// The level of kept candidate `c` by the frame's rule.
#[inline(always)]
fn level_of(ctx: &Ctx<'_>, c: &Candidate) -> u32 {
    match ctx.char_levels.get(c.character as usize) {
        Some(&n) => n,
        None => ctx.rule.level(ctx.input, ctx.search, c),
    }
}

/// The plain loop of [`chunk`] (all of it where the SIMD kernel does not run).
///
/// The instances go [`GROUP`] batches at a time through three loops: the records are copied into
/// lanes, every batch of lanes is culled, then the kept instances get their levels. Why not one
/// batch at a time: the lanes are written one float at a time and read as vectors, and a vector
/// load right after the scalar stores it reads cannot take their values from the store buffer
/// (it waits for them to reach the cache); by the time a group's first batch is culled its
/// stores have long landed.
fn chunk_scalar(
    ctx: &Ctx<'_>,
    first: usize,
    inst: &[InstanceRecord],
    mut hs: HeadingsMut<'_>,
    m: &mut [f32],
    out: &mut [PlannedInstance],
    totals: &mut ChunkTotals,
) {
    let mut lanes = [CullLanes::default(); GROUP];
    let mut culled = [CullResult::default(); GROUP];
    for (g, group) in inst.chunks(GROUP * LANES).enumerate() {
        let gfirst = g * GROUP * LANES;
        let batches = group.len().div_ceil(LANES);
        // Bit j of invalid[b]: lane j of batch b names a character or clip the pool lacks.
        let mut invalid = [0u8; GROUP];
        for (b, batch) in group.chunks(LANES).enumerate() {
            for (j, i) in batch.iter().enumerate() {
                let bounds = clip_bounds(ctx.pool, i);
                invalid[b] |= (bounds.is_none() as u8) << j;
                // An invalid lane computes on zeros (and a short batch's last lanes on stale
                // values); their margins are replaced or unused below.
                let sc = hs.sin_cos(gfirst + b * LANES + j, i.heading);
                lanes[b].set(j, i, bounds.unwrap_or_default(), sc);
            }
        }
        for (r, l) in culled.iter_mut().zip(&lanes).take(batches) {
            *r = ctx.frustum.cull_lanes(l, ctx.eye, ctx.time);
        }
        totals.bad |= invalid.iter().any(|&b| b != 0);
        for (b, batch) in group.chunks(LANES).enumerate() {
            let r = &culled[b];
            for (j, i) in batch.iter().enumerate() {
                let k = gfirst + b * LANES + j;
                let margin = if invalid[b] >> j & 1 == 0 {
                    r.margin[j]
                } else {
                    f32::NAN
                };
                if ctx.margins {
                    m[k] = margin;
                }
                if !Frustum::keeps(margin) {
                    continue;
                }
                let c = Candidate {
                    id: (first + k) as u32,
                    character: i.character,
                    distance: r.distance[j],
                    radius: r.radius[j],
                    scale: i.scale,
                };
                plan_one(ctx, c.id, c.character, level_of(ctx, &c), out, totals);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[path = "fused_avx2.rs"]
mod avx2;

// AVX-512 intrinsics are stable since 1.89 (see the module's doc).
#[cfg(target_arch = "x86_64")]
#[clippy::msrv = "1.89"]
#[path = "fused_avx512.rs"]
mod avx512;

/// No 16-lane kernel off x86-64.
#[cfg(not(target_arch = "x86_64"))]
mod avx512 {
    pub(super) const SLACK: usize = 0;
    #[cfg(test)]
    pub(super) fn slow_lanes() -> usize {
        0
    }
    pub(super) fn available() -> bool {
        false
    }
    pub(super) fn usable(_: &super::Tables) -> bool {
        false
    }
    pub(super) unsafe fn chunk(
        _: &super::Ctx<'_>,
        _: usize,
        _: &[super::InstanceRecord],
        _: &mut super::HeadingsMut<'_>,
        _: &mut [f32],
        _: &mut [super::PlannedInstance],
        _: &mut super::ChunkTotals,
    ) -> usize {
        0
    }
}

/// No SIMD kernel off x86-64: the plain loop does everything.
#[cfg(not(target_arch = "x86_64"))]
mod avx2 {
    pub(super) fn available() -> bool {
        false
    }
    pub(super) unsafe fn chunk(
        _: &super::Ctx<'_>,
        _: usize,
        _: &[super::InstanceRecord],
        _: &mut super::HeadingsMut<'_>,
        _: &mut [f32],
        _: &mut [super::PlannedInstance],
        _: &mut super::ChunkTotals,
    ) -> usize {
        0
    }
}

impl super::CpuCrowd {
    /// Whether the frames planned by the fused pass (`screen`, `fixed`, `full` within their
    /// budget) write every instance's cull margin for [`Self::margins`] (on by default; the
    /// frames of the stages always do). Off, the pass skips a write of 4 bytes per instance,
    /// and `margins` keeps the last frame that wrote them.
    pub fn set_margins(&mut self, on: bool) {
        self.fused.no_margins = !on;
    }

    /// Plans the frame through [`cull_select_allocate`] when it can (a policy that decides each
    /// instance alone, the frame within the policy's budget; occlusion splits the plan it makes,
    /// frame/occlusion.rs), filling the margins,
    /// the plan and the cull, select and allocate timings; `Ok(false)` when the stages must run
    /// one after the other instead.
    pub(super) fn plan_fused(
        &mut self,
        instances: &[InstanceRecord],
        frustum: &Frustum,
        view: crowd_core::policy::View,
    ) -> Result<bool, super::FrameError> {
        let Some(rule) = self.policy.per_instance() else {
            return Ok(false);
        };
        let t = std::time::Instant::now();
        let input = SelectInput::new(&self.pool, view, &[]);
        let fused = cull_select_allocate(
            &self.pool,
            instances,
            frustum,
            self.camera.position,
            self.time,
            &input,
            rule,
            self.policy.budget(),
            self.config.max_vertices,
            (!self.fused.no_margins).then_some(&mut self.margins),
            &mut self.fused,
            &mut self.plan,
        );
        self.timings.cull = super::ms(t);
        self.timings.select = 0.0;
        self.timings.allocate = 0.0;
        match fused {
            Ok(Fused::Planned) => Ok(true),
            Ok(Fused::OverBudget) => Ok(false),
            Ok(Fused::BadInstance(index)) => {
                self.plan = FramePlan::default();
                let i = &instances[index];
                Err(super::FrameError::BadInstance {
                    index,
                    what: format!(
                        "character {} clip {} is not in the pool ({} characters)",
                        i.character,
                        i.clip,
                        self.pool.characters.len()
                    ),
                })
            }
            Err(e) => Err(e.into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{stages, RayonExec};
    use crowd_core::policy::{PolicySpec, View};
    use crowd_core::pool::{CharacterRecord, ClipRecord};
    use crowd_core::scene::Camera;

    /// Three characters with small LOD tables: one ordinary, one whose coarsest level has no
    /// vertex but a triangle (so that a far instance gets level 0 and is counted as culled), one
    /// whose errors are all equal.
    fn pool() -> CharacterPool {
        let mut pool = CharacterPool::default();
        let tables: [(&[u32], &[f32], &[u32]); 3] = [
            (
                &[0, 0, 1, 2, 2, 3, 5],
                &[0.09, 0.04, 0.04, 0.01, 0.005, 0.005, 0.0],
                &[0, 2, 2, 3, 6, 6, 6],
            ),
            (&[1, 1, 2, 4], &[0.5, 0.02, 0.001, 0.0], &[0, 1, 2, 3]),
            (&[0, 1, 1], &[0.03, 0.03, 0.03], &[0, 2, 2]),
        ];
        for (k, (tri, err, up)) in tables.iter().enumerate() {
            pool.characters.push(CharacterRecord {
                vertex_count: tri.len() as u32 - 1,
                triangle_count: *tri.last().unwrap(),
                lod_offset: pool.tri_count.len() as u32,
                clip_offset: pool.clips.len() as u32,
                clip_count: 2,
                ..Default::default()
            });
            pool.tri_count.extend_from_slice(tri);
            pool.lod_error.extend_from_slice(err);
            pool.level_up.extend_from_slice(up);
            for b in [[0.0, 0.9, 0.1, 1.0], [0.2, 0.4, -0.3, 0.6 + k as f32]] {
                pool.clips.push(ClipRecord {
                    bounds: b,
                    ..Default::default()
                });
            }
        }
        pool
    }

    /// A spread of instances around the default camera, near and far, some degenerate.
    fn instances(n: usize) -> Vec<InstanceRecord> {
        let odd = [0.0, -0.0, f32::NAN, f32::INFINITY, 1e-40, 1e30];
        (0..n)
            .map(|k| {
                let f = k as f32;
                let reach = [20.0, 90.0, 400.0][k % 3];
                let mut i = InstanceRecord {
                    position: [(f * 0.37).sin() * reach, 0.0, (f * 0.11).cos() * reach],
                    heading: f * 0.7,
                    scale: 0.5 + (k % 5) as f32 * 0.3,
                    character: (k % 3) as u32,
                    clip: (k / 3 % 2) as u32,
                    walk_speed: (k % 4) as f32,
                    ..Default::default()
                };
                if k % 97 == 0 {
                    i.heading = odd[k % odd.len()];
                    i.scale = odd[(k / 7) % odd.len()];
                }
                i
            })
            .collect()
    }

    fn view(cam: &Camera) -> View {
        View {
            projection_scale: cam.projection_scale(),
            near: cam.near,
        }
    }

    /// The stages one after the other: cull, the policy's select, allocate.
    fn two_pass(
        pool: &CharacterPool,
        inst: &[InstanceRecord],
        cam: &Camera,
        policy: &dyn crowd_core::policy::LodPolicy,
        max_vertices: u64,
    ) -> (Result<FramePlan, String>, Vec<f32>) {
        let f = Frustum::from_view_proj(&cam.view_proj_relative());
        let (mut margins, mut counts, mut cands) = (Vec::new(), Vec::new(), Vec::new());
        let mut scratch = stages::CullScratch::default();
        let bad = stages::cull(
            pool,
            inst,
            &f,
            cam.position,
            1.5,
            &mut margins,
            &mut counts,
            &mut scratch,
            &mut cands,
        );
        assert_eq!(bad, None);
        let input = SelectInput::new(pool, view(cam), &cands);
        let mut levels = vec![0; cands.len()];
        policy.select(&input, &RayonExec, &mut levels);
        let mut plan = FramePlan::default();
        let r = crowd_core::plan::allocate(&input, &levels, inst.len(), max_vertices, &mut plan);
        (r.map(|_| plan).map_err(|e| e.to_string()), margins)
    }

    fn fused(
        pool: &CharacterPool,
        inst: &[InstanceRecord],
        cam: &Camera,
        policy: &dyn crowd_core::policy::LodPolicy,
        max_vertices: u64,
        scratch: &mut FusedScratch,
    ) -> (Result<(Fused, FramePlan), String>, Vec<f32>) {
        let f = Frustum::from_view_proj(&cam.view_proj_relative());
        let input = SelectInput::new(pool, view(cam), &[]);
        let (mut margins, mut plan) = (Vec::new(), FramePlan::default());
        let r = cull_select_allocate(
            pool,
            inst,
            &f,
            cam.position,
            1.5,
            &input,
            policy.per_instance().unwrap(),
            policy.budget(),
            max_vertices,
            Some(&mut margins),
            scratch,
            &mut plan,
        );
        (r.map(|o| (o, plan)).map_err(|e| e.to_string()), margins)
    }

    fn bits(m: &[f32]) -> Vec<u32> {
        m.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn fused_plans_and_margins_are_the_two_pass_ones() {
        let pool = pool();
        let cam = Camera::default();
        let mut scratch = Default::default();
        let specs = [
            PolicySpec::Screen { pixels: 1.0 },
            PolicySpec::Screen { pixels: 0.0 },
            PolicySpec::Screen { pixels: 40.0 },
            PolicySpec::Fixed { ratio: 0.3 },
            PolicySpec::Fixed { ratio: 0.0 },
            PolicySpec::Full,
        ];
        // Several chunks and a ragged end; then fewer instances with the same scratch.
        for n in [3 * CULL_CHUNK + 13, CULL_CHUNK - 3, 0] {
            let inst = instances(n);
            for spec in specs {
                let policy = spec.build(None);
                let (want, want_m) = two_pass(&pool, &inst, &cam, &*policy, u64::MAX);
                let (got, got_m) = fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut scratch);
                let want = want.unwrap();
                assert_eq!(
                    got.unwrap(),
                    (Fused::Planned, want.clone()),
                    "{spec} at {n}"
                );
                assert_eq!(bits(&got_m), bits(&want_m), "margins, {spec} at {n}");
                if n > 0 {
                    assert!(want.instances.len() > 10 && (want.culled as usize) > 10);
                }
            }
        }
    }

    #[test]
    fn budgets_and_limits_as_the_two_pass_path() {
        let pool = pool();
        let cam = Camera::default();
        let inst = instances(2 * CULL_CHUNK + 100);
        let mut scratch = Default::default();
        let spec = PolicySpec::Screen { pixels: 1.0 };
        let (plan, _) = two_pass(&pool, &inst, &cam, &*spec.build(None), u64::MAX);
        let total = plan.unwrap().vertices;
        // Within the budget (to the vertex): planned here. Past it: left to the policy.
        let policy = spec.build(Some(total));
        let (want, _) = two_pass(&pool, &inst, &cam, &*policy, u64::MAX);
        let (got, _) = fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut scratch);
        assert_eq!(got.unwrap(), (Fused::Planned, want.unwrap()));
        let policy = spec.build(Some(total - 1));
        let (got, _) = fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut scratch);
        assert_eq!(got.unwrap().0, Fused::OverBudget);
        // The vertex limit: the same error, an empty plan.
        let policy = spec.build(None);
        for max in [total, total - 1] {
            let (want, _) = two_pass(&pool, &inst, &cam, &*policy, max);
            let (got, _) = fused(&pool, &inst, &cam, &*policy, max, &mut scratch);
            assert_eq!(got.map(|g| g.1), want, "max_vertices {max}");
        }
    }

    #[test]
    fn the_first_instance_naming_a_missing_clip_is_reported() {
        let pool = pool();
        let cam = Camera::default();
        let mut inst = instances(3 * CULL_CHUNK);
        inst[2 * CULL_CHUNK + 9].clip = 2;
        inst[2 * CULL_CHUNK + 30].character = 3;
        inst[CULL_CHUNK + 7].character = 9;
        let policy = PolicySpec::default().build(None);
        let mut scratch = Default::default();
        let (got, m) = fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut scratch);
        assert_eq!(got.unwrap().0, Fused::BadInstance(CULL_CHUNK + 7));
        assert!(m[CULL_CHUNK + 7].is_nan() && m[2 * CULL_CHUNK + 9].is_nan());
    }

    /// Instances made of awkward values: zeros of both signs (on the eye, so that centres and
    /// margins come out as zeros), NaN, infinities, denormals, huge values.
    fn awkward(n: usize, eye: Vec3) -> Vec<InstanceRecord> {
        let odd = [
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            -f32::INFINITY,
            1e-40,
            -3.5,
            1e30,
            1.0,
        ];
        (0..n)
            .map(|k| {
                let v = |a: usize| odd[(k / 3 + a * (k % 7 + 1)) % odd.len()];
                let on_eye = k % 5 == 0;
                InstanceRecord {
                    position: if on_eye {
                        eye.to_array()
                    } else {
                        [v(0) * 10.0, v(1), v(2) * 20.0]
                    },
                    heading: v(3),
                    scale: if k % 4 == 0 { 1.0 } else { v(4) },
                    walk_speed: if k % 3 == 0 { 0.0 } else { v(5) },
                    character: (k % 3) as u32,
                    clip: (k / 3 % 2) as u32,
                    ..Default::default()
                }
            })
            .collect()
    }

    /// `pool()`'s characters repeated to `chars` characters (the 16-lane kernel gathers their
    /// values past 16 characters or clips), with `inst` spread over them.
    fn wide(chars: usize, inst: &[InstanceRecord]) -> (CharacterPool, Vec<InstanceRecord>) {
        let small = pool();
        let mut pool = small.clone();
        pool.characters.clear();
        pool.clips.clear();
        for k in 0..chars {
            let mut rec = small.characters[k % 3];
            rec.clip_offset = pool.clips.len() as u32;
            pool.characters.push(rec);
            let from = small.characters[k % 3].clip_offset as usize;
            pool.clips.extend_from_slice(&small.clips[from..from + 2]);
        }
        let inst = inst
            .iter()
            .enumerate()
            .map(|(k, i)| InstanceRecord {
                character: (i.character as usize + 3 * (k % (chars / 3))) as u32,
                ..*i
            })
            .collect();
        (pool, inst)
    }

    /// One character of 300 levels whose errors fall by 7% a level: most of its search's
    /// buckets hold a run start, so that many thresholds take the scan; `inst` all of it.
    fn dense(inst: &[InstanceRecord]) -> (CharacterPool, Vec<InstanceRecord>) {
        let v = 300u32;
        let mut pool = CharacterPool::default();
        pool.characters.push(CharacterRecord {
            vertex_count: v,
            triangle_count: v,
            clip_count: 2,
            ..Default::default()
        });
        pool.tri_count.extend(0..=v);
        pool.lod_error.extend((0..=v).map(|n| {
            if n == v {
                0.0
            } else {
                1e3 * 0.93f32.powi(n as i32)
            }
        }));
        pool.level_up.extend(0..=v);
        for b in [[0.0, 0.9, 0.1, 1.0], [0.2, 0.4, -0.3, 0.6]] {
            pool.clips.push(ClipRecord {
                bounds: b,
                ..Default::default()
            });
        }
        let inst = inst
            .iter()
            .map(|i| InstanceRecord { character: 0, ..*i })
            .collect();
        (pool, inst)
    }

    #[test]
    fn the_simd_kernels_give_the_plain_loops_bits() {
        let cam = Camera::default();
        let f = Frustum::from_view_proj(&cam.view_proj_relative());
        let mut plain = FusedScratch::default();
        plain.set_simd(false);
        let kernels = [Kernel::Avx2, Kernel::Avx512];
        let mut simd = kernels.map(|k| {
            let mut s = FusedScratch::default();
            s.set_kernel(k);
            s
        });
        let mut parked = FusedScratch {
            always_park: true,
            ..FusedScratch::default()
        };
        let slow_before = avx512::slow_lanes();
        for chars in [3, 21, 0] {
            for inst in [
                awkward(CULL_CHUNK + 61, cam.position),
                instances(2 * CULL_CHUNK + 5),
            ] {
                let (pool, inst) = match chars {
                    3 => (pool(), inst),
                    0 => dense(&inst),
                    _ => wide(chars, &inst),
                };
                for spec in [
                    PolicySpec::Screen { pixels: 1.0 },
                    PolicySpec::Screen { pixels: 0.0 },
                    PolicySpec::Screen { pixels: 40.0 },
                    PolicySpec::Fixed { ratio: 0.5 },
                    PolicySpec::Full,
                ] {
                    let policy = spec.build(None);
                    // Twice: headings computed, then from the cache; then every heading
                    // forgotten.
                    for round in 0..3 {
                        let (want, want_m) =
                            fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut plain);
                        let want = want.unwrap();
                        for s in simd.iter_mut() {
                            if round == 2 {
                                s.forget_headings();
                            }
                            let (got, got_m) = fused(&pool, &inst, &cam, &*policy, u64::MAX, s);
                            let k = s.last_kernel().unwrap();
                            assert_eq!(k, s.kernel());
                            assert_eq!(got.unwrap(), want, "{k:?} {chars} {spec}, round {round}");
                            assert_eq!(bits(&got_m), bits(&want_m), "margins, {k:?} {spec}");
                        }
                        let (p, p_m) = fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut parked);
                        assert_eq!(p.unwrap(), want, "{spec}, parked");
                        assert_eq!(bits(&p_m), bits(&want_m), "margins, {spec}, parked");
                    }
                    // Without margins: the same plan.
                    let input = SelectInput::new(&pool, view(&cam), &[]);
                    let mut plan = FramePlan::default();
                    let r = cull_select_allocate(
                        &pool,
                        &inst,
                        &f,
                        cam.position,
                        1.5,
                        &input,
                        policy.per_instance().unwrap(),
                        None,
                        u64::MAX,
                        None,
                        &mut simd[1],
                        &mut plan,
                    );
                    let (want, _) = fused(&pool, &inst, &cam, &*policy, u64::MAX, &mut plain);
                    assert_eq!(Ok((r.unwrap(), plan)), want, "{spec} without margins");
                }
                // The margins are cull_instance's, bit for bit.
                let (_, m) = fused(
                    &pool,
                    &inst,
                    &cam,
                    &*PolicySpec::Full.build(None),
                    u64::MAX,
                    &mut simd[1],
                );
                for (k, i) in inst.iter().enumerate() {
                    let b = clip_bounds(&pool, i).unwrap();
                    let (_, want) = crowd_core::cull::cull_instance(&f, i, b, cam.position, 1.5);
                    assert_eq!(
                        m[k].to_bits(),
                        want.to_bits(),
                        "margin of instance {k}: {i:?}"
                    );
                }
            }
        }
        if avx512::available() {
            assert_eq!(simd[1].last_kernel(), Some(Kernel::Avx512));
            // The 16-lane kernel answered some lanes one by one (a bucket holding a run start,
            // a NaN threshold), so that path is compared too.
            assert!(avx512::slow_lanes() > slow_before);
        }
    }
}
