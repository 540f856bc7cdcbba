//! The 16-lane AVX-512 kernel of the fused pass (`super`): the same IEEE operations in the same
//! order as `fused_avx2.rs` (hence `Frustum::cull_lanes`, `cull_instance` and
//! `screen::level_searched`), so the same bits as the plain loop, with no per-instance scalar
//! work left on the common path.
//!
//! Why: the AVX2 kernel spent most of its time on scalar steps per instance: the clip bounds'
//! two table lookups, and for each kept instance its bucket lookup, a branch, and the plan entry
//! written field by field (then copied again into place). Here, sixteen instances at a time:
//! - the records are sixteen 64-byte loads and a transpose of permutes (eight fields, 32
//!   `vpermt2ps`);
//! - per-character and per-clip values (clip offset and count, the search parameters, the clip
//!   bounds) come from [`super::Columns`]: one `vpermd` each when the pool has at most 16
//!   characters and 16 clips (kept in registers), else gathers;
//! - the `screen` level's `(n, t)` is one gather of 8-byte bucket entries for every kept lane,
//!   the thresholds below the table's smallest error and at or above its largest reading two
//!   extra entries per character (from `Columns::lo_slot`), so no lane branches; only a
//!   bucket that holds a run start (marked `IMPURE`), a negative or NaN threshold, or a table
//!   that did not qualify, goes to the scalar answer, lane by lane;
//! - the kept instances are compressed (`vpcompressd`), their offsets are prefix sums inside the
//!   vector, and their plan entries are interleaved by permutes into five stores.
//!
//! Exactness: as `fused_avx2.rs` (no fused multiply-add; `vminps`/`vmaxps` return their second
//! operand for NaN or equal values, the NaN blend for `max`; `sqrt` and division correctly
//! rounded). Offsets are `u32` sums that wrap as the scalar `as u32` casts of the `u64` totals do;
//! the totals themselves are summed in `u64` lanes. Tests compare every path bit for bit.
//!
//! Toolchain: the AVX-512 intrinsics are stable since Rust 1.89, above the workspace's declared
//! `rust-version` (1.85); the module's declaration says so to clippy rather than the workspace,
//! whose bump would turn on newer lints across every crate.

use super::IMPURE;
use super::{level_of, Candidate, ChunkTotals, Columns, Ctx, HeadingsMut, PerInstance, Tables};
use crowd_core::frame::{InstanceRecord, PlannedInstance};
use std::arch::x86_64::*;

/// Whether the CPU has what this kernel needs.
pub(super) fn available() -> bool {
    std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("popcnt")
}

/// Lanes answered one by one so far (tests: the scalar answers are compared too).
#[cfg(test)]
static SLOW_LANES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// See [`SLOW_LANES`].
#[cfg(test)]
pub(super) fn slow_lanes() -> usize {
    SLOW_LANES.load(std::sync::atomic::Ordering::Relaxed)
}

/// Planned entries this kernel may write past the chunk's kept ones (a whole batch's five
/// stores): the block needs this much room beyond `CULL_CHUNK`.
pub(super) const SLACK: usize = 16;

/// One column of [`Columns`] as the lanes read it: its first 16 entries in a register (for
/// `vpermd`), and its address (for gathers).
#[derive(Clone, Copy)]
struct Col {
    reg: __m512i,
    ptr: *const i32,
}

#[inline]
#[target_feature(enable = "avx512f")]
fn col_u32(v: &[u32]) -> Col {
    let mut a = [0u32; 16];
    for (d, s) in a.iter_mut().zip(v) {
        *d = *s;
    }
    Col {
        // SAFETY: 64 readable bytes.
        reg: unsafe { _mm512_loadu_si512(a.as_ptr() as *const _) },
        ptr: v.as_ptr() as *const i32,
    }
}

#[inline]
#[target_feature(enable = "avx512f")]
fn col_f32(v: &[f32]) -> Col {
    // The lanes hold bits: an f32 column is its u32 bits.
    col_u32(bytemuck::cast_slice(v))
}

/// `c[idx]` in the lanes of `mask` (others: anything when `SMALL`, 0 otherwise).
///
/// # Safety
/// `SMALL`: the column has at most 16 entries. Else every lane of `mask` indexes the column.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn look<const SMALL: bool>(c: &Col, idx: __m512i, mask: __mmask16) -> __m512i {
    if SMALL {
        _mm512_permutexvar_epi32(idx, c.reg)
    } else {
        // SAFETY: the caller's indices.
        unsafe { _mm512_mask_i32gather_epi32::<4>(_mm512_setzero_si512(), mask, idx, c.ptr) }
    }
}

/// Inclusive prefix sums of the sixteen `u32` lanes (wrapping).
#[inline]
#[target_feature(enable = "avx512f")]
fn scan(x: __m512i) -> __m512i {
    let z = _mm512_setzero_si512();
    let x = _mm512_add_epi32(x, _mm512_alignr_epi32::<15>(x, z));
    let x = _mm512_add_epi32(x, _mm512_alignr_epi32::<14>(x, z));
    let x = _mm512_add_epi32(x, _mm512_alignr_epi32::<12>(x, z));
    _mm512_add_epi32(x, _mm512_alignr_epi32::<8>(x, z))
}

/// The sum of the sixteen `u32` lanes as `u64` lanes (8 partial sums).
#[inline]
#[target_feature(enable = "avx512f")]
fn widen_sum(x: __m512i) -> __m512i {
    _mm512_add_epi64(
        _mm512_cvtepu32_epi64(_mm512_castsi512_si256(x)),
        _mm512_cvtepu32_epi64(_mm512_extracti64x4_epi64::<1>(x)),
    )
}

/// A constant vector of sixteen `i32` built by `f(lane)`.
#[inline]
#[target_feature(enable = "avx512f")]
fn lanes(f: impl Fn(i32) -> i32) -> __m512i {
    let a: [i32; 16] = std::array::from_fn(|l| f(l as i32));
    // SAFETY: 64 readable bytes.
    unsafe { _mm512_loadu_si512(a.as_ptr() as *const _) }
}

/// Per output register `k` of the plan entries' interleave (lane `l` holds field
/// `(16 k + l) % 5`): the lanes whose field is `a` or `b`.
const fn field_masks(a: usize, b: usize) -> [__mmask16; 5] {
    let mut masks = [0; 5];
    let mut k = 0;
    while k < 5 {
        let mut l = 0;
        while l < 16 {
            let f = (16 * k + l) % 5;
            if f == a || f == b {
                masks[k] |= 1 << l;
            }
            l += 1;
        }
        k += 1;
    }
    masks
}

/// Per output register: the lanes taking `t` or the vertex offset.
const M23: [__mmask16; 5] = field_masks(2, 3);
/// Per output register: the lanes taking the index offset.
const M4: [__mmask16; 5] = field_masks(4, 4);

/// Records prefetched ahead of the batch being done (in batches of 16, 1 KB each): the
/// hardware prefetcher stops at 4 KB pages, and the loop body is too long for the out-of-order
/// window to reach the next page's loads early.
const PREFETCH_BATCHES: usize = 4;

/// The per-character and per-clip columns of a frame.
struct Cols {
    clip_offset: Col,
    clip_count: Col,
    fast: Col,
    hi: Col,
    lo: Col,
    shift: Col,
    bucket_add: Col,
    lo_slot: Col,
    fixed_n: Col,
    fixed_t: Col,
    bounds: [Col; 4],
    chars: u32,
    clips: u32,
}

#[inline]
#[target_feature(enable = "avx512f")]
fn cols(c: &Columns) -> Cols {
    Cols {
        clip_offset: col_u32(&c.clip_offset),
        clip_count: col_u32(&c.clip_count),
        fast: col_u32(&c.fast),
        hi: col_u32(&c.hi),
        lo: col_u32(&c.lo),
        shift: col_u32(&c.shift),
        bucket_add: col_u32(&c.bucket_add),
        lo_slot: col_u32(&c.lo_slot),
        fixed_n: col_u32(&c.fixed_n),
        fixed_t: col_u32(&c.fixed_t),
        bounds: [
            col_f32(&c.bounds[0]),
            col_f32(&c.bounds[1]),
            col_f32(&c.bounds[2]),
            col_f32(&c.bounds[3]),
        ],
        chars: c.clip_offset.len() as u32,
        clips: c.bounds[0].len() as u32,
    }
}

/// Whether [`chunk`] can run for `t`: the columns are built, and their sizes fit `i32` indices.
pub(super) fn usable(t: &Tables) -> bool {
    let c = &t.columns;
    c.built && c.clip_offset.len() < IMPURE as usize && c.bounds[0].len() < IMPURE as usize
}

/// The whole batches of sixteen of one chunk of the fused pass (see `super::chunk`): margins into
/// `m` when `ctx.margins`, planned entries appended to `out` at `totals`. Returns how many
/// instances it did (a multiple of sixteen); the caller does the rest.
///
/// # Safety
/// The CPU must have AVX-512F and POPCNT ([`available`]), [`usable`] must hold for
/// `ctx.tables`, `out` must have room for [`SLACK`] entries past the chunk's instances, and `m`
/// must be as long as `inst` when `ctx.margins`.
#[target_feature(enable = "avx512f,popcnt")]
pub(super) unsafe fn chunk(
    ctx: &Ctx<'_>,
    first: usize,
    inst: &[InstanceRecord],
    hs: &mut HeadingsMut<'_>,
    m: &mut [f32],
    out: &mut [PlannedInstance],
    totals: &mut ChunkTotals,
) -> usize {
    let c = cols(&ctx.tables.columns);
    // SAFETY: the caller's.
    unsafe {
        if c.chars <= 16 && c.clips <= 16 {
            run::<true>(ctx, &c, first, inst, hs, m, out, totals)
        } else {
            run::<false>(ctx, &c, first, inst, hs, m, out, totals)
        }
    }
}

/// How the kept lanes get their `(n, t)`.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// `screen` through the bucket table.
    Screen,
    /// One `(n, t)` per character.
    Fixed,
    /// Every kept lane by the scalar rule.
    Scalar,
}

/// [`chunk`] with the columns in registers (`SMALL`) or gathered.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,popcnt")]
unsafe fn run<const SMALL: bool>(
    ctx: &Ctx<'_>,
    c: &Cols,
    first: usize,
    inst: &[InstanceRecord],
    hs: &mut HeadingsMut<'_>,
    m: &mut [f32],
    out: &mut [PlannedInstance],
    totals: &mut ChunkTotals,
) -> usize {
    let batches = inst.len() / 16;
    let t = ctx.tables;
    assert!(out.len() >= totals.kept as usize + inst.len() + SLACK);
    assert!(!ctx.margins || m.len() >= inst.len());
    let (ex, ey, ez) = (
        _mm512_set1_ps(ctx.eye.x),
        _mm512_set1_ps(ctx.eye.y),
        _mm512_set1_ps(ctx.eye.z),
    );
    let time = _mm512_set1_ps(ctx.time);
    let mut planes = [[_mm512_setzero_ps(); 4]; 6];
    for (p, q) in planes.iter_mut().zip(&ctx.frustum.planes) {
        *p = [
            _mm512_set1_ps(q.x),
            _mm512_set1_ps(q.y),
            _mm512_set1_ps(q.z),
            _mm512_set1_ps(q.w),
        ];
    }
    let zero = _mm512_setzero_ps();
    let zi = _mm512_setzero_si512();
    let nan = _mm512_set1_ps(f32::NAN);
    let inf = _mm512_set1_ps(f32::INFINITY);
    let sign = _mm512_set1_ps(-0.0);
    let pixels = match ctx.rule {
        PerInstance::Screen { pixels } => pixels,
        PerInstance::Fixed { .. } => 0.0,
    };
    let (pix, near, proj) = (
        _mm512_set1_ps(pixels),
        _mm512_set1_ps(ctx.input.view.near),
        _mm512_set1_ps(ctx.input.view.projection_scale),
    );
    let mode = if t.ready && ctx.search.is_some() && ctx.char_levels.is_empty() {
        Mode::Screen
    } else if t.ready && !ctx.char_levels.is_empty() {
        Mode::Fixed
    } else {
        Mode::Scalar
    };
    let (chars, clips) = (
        _mm512_set1_epi32(c.chars as i32),
        _mm512_set1_epi32(c.clips as i32),
    );
    let inf_bits = _mm512_set1_epi32(0x7f80_0000);
    let impure = _mm512_set1_epi32(IMPURE as i32);
    let iota = lanes(|l| l);

    // The records' transpose (in the loop below), four rounds of two-source permutes.
    // Round 0: records 2i and 2i + 1, fields 0..7 and 9 of each (lane 8 s + field).
    const FIELDS: [i32; 8] = [0, 1, 2, 3, 4, 5, 6, 9];
    let ia = lanes(|l| 16 * (l / 8) + FIELDS[(l % 8) as usize]);
    // Round 1: four records, four fields (lane 4 rr + f, record rr's field 4 h + f).
    let ib = [
        lanes(|l| 16 * (l / 8) + 8 * ((l / 4) % 2) + l % 4),
        lanes(|l| 16 * (l / 8) + 8 * ((l / 4) % 2) + 4 + l % 4),
    ];
    // Round 2: eight records, two fields (lane 2 r + f).
    let ic = [
        lanes(|l| 16 * (l / 8) + 4 * ((l / 2) % 4) + l % 2),
        lanes(|l| 16 * (l / 8) + 4 * ((l / 2) % 4) + 2 + l % 2),
    ];
    // Round 3: sixteen records, one field.
    let id = [
        lanes(|l| 16 * (l >> 3) + 2 * (l & 7)),
        lanes(|l| 16 * (l >> 3) + 2 * (l & 7) + 1),
    ];
    // The plan entries' interleave: output register `k`, lane `l` holds field `d % 5` of entry
    // `d / 5`, `d = 16 k + l`.
    let mut inter = [zi; 5];
    for (k, v) in inter.iter_mut().enumerate() {
        let k = k as i32;
        *v = lanes(|l| (16 * k + l) / 5 + 16 * (((16 * k + l) % 5) & 1));
    }
    let even = lanes(|l| 2 * l);
    let odd = lanes(|l| 2 * l + 1);
    let last = _mm512_set1_epi32(15);

    // Running offsets local to the chunk (u32, wrapping as `push`'s casts) and exact sums.
    let mut base_n = _mm512_set1_epi32(totals.vertices as u32 as i32);
    let mut base_t = _mm512_set1_epi32(totals.triangles as u32 as i32);
    let (mut acc_n, mut acc_t) = (zi, zi);
    let mut kept = totals.kept as usize;
    let mut bad = false;

    for b in 0..batches {
        let o = b * 16;
        let rec = &inst[o..o + 16];
        let base = rec.as_ptr() as *const f32;
        let ahead = base.wrapping_add(16 * 16 * PREFETCH_BATCHES) as *const i8;
        for line in 0..16 {
            // A hint only: an address past the records is never read.
            _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(64 * line));
        }
        // Fields (position, heading, scale, character, clip, walk speed) of the sixteen records,
        // one vector each: pairs of records first (fields 0..7 and 9 of each), then three
        // rounds that halve the records per vector and double the fields, lanes in record order.
        let mut p = [_mm512_setzero_ps(); 8];
        for (i, v) in p.iter_mut().enumerate() {
            // SAFETY: records 2i and 2i + 1 of the batch (64 bytes each).
            let (a, bb) = unsafe {
                (
                    _mm512_loadu_ps(base.add(32 * i)),
                    _mm512_loadu_ps(base.add(32 * i + 16)),
                )
            };
            *v = _mm512_permutex2var_ps(a, ia, bb);
        }
        let mut q = [[zero; 2]; 4];
        for pp in 0..4 {
            for h in 0..2 {
                q[pp][h] = _mm512_permutex2var_ps(p[2 * pp], ib[h], p[2 * pp + 1]);
            }
        }
        let mut r = [[[zero; 2]; 2]; 2];
        for pp in 0..2 {
            for h in 0..2 {
                for qq in 0..2 {
                    r[pp][h][qq] = _mm512_permutex2var_ps(q[2 * pp][h], ic[qq], q[2 * pp + 1][h]);
                }
            }
        }
        let mut f = [zero; 8];
        for (g, v) in f.iter_mut().enumerate() {
            let (h, qq, ff) = (g / 4, g / 2 % 2, g % 2);
            *v = _mm512_permutex2var_ps(r[0][h][qq], id[ff], r[1][h][qq]);
        }
        let [px, py, pz, hd, k, chf, clf, walk] = f;
        let ch = _mm512_castps_si512(chf);
        let cl = _mm512_castps_si512(clf);

        // The clip index as `stages::clip_index` finds it (unsigned compares); invalid lanes
        // read entry 0 and get a NaN margin below.
        let valid_ch = _mm512_cmplt_epu32_mask(ch, chars);
        let off = look::<SMALL>(&c.clip_offset, ch, valid_ch);
        let count = look::<SMALL>(&c.clip_count, ch, valid_ch);
        let kidx = _mm512_add_epi32(off, cl);
        let valid = _mm512_mask_cmplt_epu32_mask(valid_ch, cl, count)
            & _mm512_cmpge_epu32_mask(kidx, off)
            & _mm512_cmplt_epu32_mask(kidx, clips);
        bad |= valid != 0xffff;
        let kidx = _mm512_maskz_mov_epi32(valid, kidx);
        let all = 0xffff;
        let mut bounds = [zero; 4];
        for (v, col) in bounds.iter_mut().zip(&c.bounds) {
            *v = _mm512_castsi512_ps(look::<SMALL>(col, kidx, all));
        }
        let [bx, by, bz, br] = bounds;

        // The headings' sin_cos from the cache, computed where the bits changed.
        // SAFETY: entries o..o + 16 of the chunk's headings.
        let cached = unsafe { _mm512_loadu_si512(hs.bits.as_ptr().add(o) as *const _) };
        let changed = _mm512_cmpneq_epi32_mask(cached, _mm512_castps_si512(hd));
        if changed != 0 {
            for (j, i) in rec.iter().enumerate() {
                if changed >> j & 1 != 0 {
                    hs.sin_cos(o + j, i.heading);
                }
            }
        }
        // SAFETY: as above.
        let (s, co) = unsafe {
            (
                _mm512_loadu_ps(hs.sin.as_ptr().add(o)),
                _mm512_loadu_ps(hs.cos.as_ptr().add(o)),
            )
        };

        // Frustum::cull_lanes, operation by operation (as fused_avx2.rs).
        let walked = _mm512_mul_ps(walk, time);
        let ox = _mm512_add_ps(_mm512_sub_ps(px, ex), _mm512_mul_ps(s, walked));
        let oy = _mm512_add_ps(_mm512_sub_ps(py, ey), _mm512_mul_ps(zero, walked));
        let oz = _mm512_add_ps(_mm512_sub_ps(pz, ez), _mm512_mul_ps(co, walked));
        let (lx, ly, lz) = (
            _mm512_mul_ps(bx, k),
            _mm512_mul_ps(by, k),
            _mm512_mul_ps(bz, k),
        );
        let cx = _mm512_add_ps(
            ox,
            _mm512_add_ps(_mm512_mul_ps(co, lx), _mm512_mul_ps(s, lz)),
        );
        let cy = _mm512_add_ps(oy, ly);
        let neg_s = _mm512_castsi512_ps(_mm512_xor_si512(
            _mm512_castps_si512(s),
            _mm512_castps_si512(sign),
        ));
        let cz = _mm512_add_ps(
            oz,
            _mm512_add_ps(_mm512_mul_ps(neg_s, lx), _mm512_mul_ps(co, lz)),
        );
        let rad = _mm512_mul_ps(br, k);
        let mut margin = inf;
        for q in &planes {
            let d = _mm512_add_ps(
                _mm512_add_ps(
                    _mm512_add_ps(_mm512_mul_ps(q[0], cx), _mm512_mul_ps(q[1], cy)),
                    _mm512_mul_ps(q[2], cz),
                ),
                q[3],
            );
            margin = _mm512_min_ps(_mm512_add_ps(d, rad), margin);
        }
        let margin = _mm512_mask_mov_ps(nan, valid, margin);
        if ctx.margins {
            // SAFETY: entries o..o + 16 of the chunk's margins (checked above).
            unsafe { _mm512_storeu_ps(m.as_mut_ptr().add(o), margin) };
        }
        let keep = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(margin, zero);
        if keep == 0 {
            continue;
        }
        // Fixed levels never read the distance.
        let dist = if mode == Mode::Fixed {
            zero
        } else {
            _mm512_sqrt_ps(_mm512_add_ps(
                _mm512_add_ps(_mm512_mul_ps(cx, cx), _mm512_mul_ps(cy, cy)),
                _mm512_mul_ps(cz, cz),
            ))
        };

        // (n, t) of every kept lane; the lanes of `slow` are answered one by one below.
        let (mut n, mut tv, slow, e) = match mode {
            Mode::Screen => {
                // screen::error_threshold, as fused_avx2.rs.
                let x = _mm512_sub_ps(dist, rad);
                let x_nan = _mm512_cmp_ps_mask::<_CMP_UNORD_Q>(x, x);
                let nd = _mm512_mask_mov_ps(_mm512_max_ps(near, x), x_nan, near);
                let e = _mm512_div_ps(_mm512_mul_ps(pix, nd), _mm512_mul_ps(proj, k));
                let u = _mm512_castps_si512(e);
                let fast = look::<SMALL>(&c.fast, ch, keep);
                let reference = _mm512_mask_cmpgt_epu32_mask(keep, u, inf_bits)
                    | _mm512_mask_cmpeq_epi32_mask(keep, fast, zi);
                let hi = look::<SMALL>(&c.hi, ch, keep);
                let lo = look::<SMALL>(&c.lo, ch, keep);
                let shift = look::<SMALL>(&c.shift, ch, keep);
                let add = look::<SMALL>(&c.bucket_add, ch, keep);
                let lo_slot = look::<SMALL>(&c.lo_slot, ch, keep);
                let hi_slot = _mm512_add_epi32(lo_slot, _mm512_set1_epi32(1));
                let at_hi = _mm512_cmpge_epu32_mask(u, hi);
                let below_lo = _mm512_cmplt_epu32_mask(u, lo) & !at_hi;
                let slot = _mm512_add_epi32(_mm512_srlv_epi32(u, shift), add);
                let slot = _mm512_mask_mov_epi32(slot, below_lo, lo_slot);
                let slot = _mm512_mask_mov_epi32(slot, at_hi, hi_slot);
                let g = keep & !reference;
                let tab = t.bucket.as_ptr() as *const i64;
                // SAFETY: every lane of `g` has a fast search, a threshold in [0, inf], hence a
                // slot inside its character's buckets (or its lo/hi entries).
                let (ql, qh) = unsafe {
                    (
                        _mm512_mask_i32gather_epi64::<8>(
                            zi,
                            g as u8,
                            _mm512_castsi512_si256(slot),
                            tab,
                        ),
                        _mm512_mask_i32gather_epi64::<8>(
                            zi,
                            (g >> 8) as u8,
                            _mm512_extracti64x4_epi64::<1>(slot),
                            tab,
                        ),
                    )
                };
                let n = _mm512_permutex2var_epi32(ql, even, qh);
                let tv = _mm512_permutex2var_epi32(ql, odd, qh);
                let scan = _mm512_mask_test_epi32_mask(g, n, impure);
                (n, tv, reference | scan, e)
            }
            Mode::Fixed => (
                look::<SMALL>(&c.fixed_n, ch, keep),
                look::<SMALL>(&c.fixed_t, ch, keep),
                0,
                zero,
            ),
            Mode::Scalar => (zi, zi, keep, zero),
        };
        if slow != 0 {
            #[cfg(test)]
            SLOW_LANES.fetch_add(
                slow.count_ones() as usize,
                std::sync::atomic::Ordering::Relaxed,
            );
            let mut na = [0u32; 16];
            let mut ta = [0u32; 16];
            let mut ea = [0f32; 16];
            let mut da = [0f32; 16];
            let mut ra = [0f32; 16];
            // SAFETY: 64 writable bytes each.
            unsafe {
                _mm512_storeu_si512(na.as_mut_ptr() as *mut _, n);
                _mm512_storeu_si512(ta.as_mut_ptr() as *mut _, tv);
                _mm512_storeu_ps(ea.as_mut_ptr(), e);
                _mm512_storeu_ps(da.as_mut_ptr(), dist);
                _mm512_storeu_ps(ra.as_mut_ptr(), rad);
            }
            let mut bits = slow;
            while bits != 0 {
                let j = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let chj = rec[j].character;
                let scanned = if mode == Mode::Screen {
                    t.screen(chj as usize, ea[j])
                } else {
                    None
                };
                [na[j], ta[j]] = scanned.unwrap_or_else(|| {
                    let cand = Candidate {
                        id: (first + o + j) as u32,
                        character: chj,
                        distance: da[j],
                        radius: ra[j],
                        scale: rec[j].scale,
                    };
                    let lv = level_of(ctx, &cand);
                    let lod = &ctx.input.chars[chj as usize];
                    [
                        lv,
                        lod.tri_count[(lv as usize).min(lod.tri_count.len() - 1)],
                    ]
                });
            }
            // SAFETY: 64 readable bytes each.
            unsafe {
                n = _mm512_loadu_si512(na.as_ptr() as *const _);
                tv = _mm512_loadu_si512(ta.as_ptr() as *const _);
            }
        }

        // Level 0 is left out (counted as culled), as `plan_one`.
        let planned = _mm512_mask_cmpneq_epi32_mask(keep, n, zi);
        if planned == 0 {
            continue;
        }
        let ids = _mm512_maskz_compress_epi32(
            planned,
            _mm512_add_epi32(iota, _mm512_set1_epi32((first + o) as i32)),
        );
        let nc = _mm512_maskz_compress_epi32(planned, n);
        let tc = _mm512_maskz_compress_epi32(planned, tv);
        let (incl_n, incl_t) = (scan(nc), scan(tc));
        let vo = _mm512_add_epi32(base_n, _mm512_sub_epi32(incl_n, nc));
        let io = _mm512_add_epi32(base_t, _mm512_sub_epi32(incl_t, tc));
        let io = _mm512_add_epi32(_mm512_add_epi32(io, io), io);
        base_n = _mm512_add_epi32(base_n, _mm512_permutexvar_epi32(last, incl_n));
        base_t = _mm512_add_epi32(base_t, _mm512_permutexvar_epi32(last, incl_t));
        acc_n = _mm512_add_epi64(acc_n, widen_sum(nc));
        acc_t = _mm512_add_epi64(acc_t, widen_sum(tc));
        // Entries (id, n, t, vertex_offset, index_offset), 20 bytes each, from the five vectors.
        let dst = out.as_mut_ptr().add(kept) as *mut i32;
        for kk in 0..5 {
            let a = _mm512_permutex2var_epi32(ids, inter[kk], nc);
            let bb = _mm512_permutex2var_epi32(tc, inter[kk], vo);
            let v = _mm512_mask_mov_epi32(a, M23[kk], bb);
            let v = _mm512_mask_permutexvar_epi32(v, M4[kk], inter[kk], io);
            // SAFETY: entries kept..kept + 16 of `out` (room checked above).
            unsafe { _mm512_storeu_si512(dst.add(16 * kk) as *mut _, v) };
        }
        kept += planned.count_ones() as usize;
    }
    totals.bad |= bad;
    totals.kept = kept as u32;
    totals.vertices += _mm512_reduce_add_epi64(acc_n) as u64;
    totals.triangles += _mm512_reduce_add_epi64(acc_t) as u64;
    batches * 16
}
