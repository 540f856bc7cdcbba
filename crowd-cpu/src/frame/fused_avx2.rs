//! The SIMD kernel of the fused pass (`super`): eight instances per step in AVX2 registers, the
//! same IEEE operations in the same order as `crowd_core::cull::Frustum::cull_lanes` (hence
//! `cull_instance`) and as `screen::level_searched`, so the same bits as the plain loop.
//!
//! Why: the plain loop copies each record into the lanes one float at a time, looks the clip
//! bounds up through two tables, and finds each kept instance's level by a scalar search whose
//! branches follow the distances. Here eight records are loaded as eight vectors and transposed,
//! the bounds are eight 16-byte loads and a transpose, and each kept instance's level and
//! triangle count is most often one load from a bucket table that holds them (`Tables::screen`).
//! (Gathers were tried for the level search: on this machine they cost more than the loads.)
//!
//! Exactness notes: Rust never fuses a multiply and an add, so neither does this; `f32::min`
//! and `f32::max` (LLVM's `minnum`/`maxnum`) return their first operand for equal values and the
//! other one for a NaN, which is what `_mm256_min_ps(v, m)` gives with `m` never NaN, and what
//! the NaN blend below gives for `max`; `sqrt` and division are correctly rounded in both. The
//! tests run both paths on awkward values (zeros of both signs, NaN, infinities) and compare bits.

use super::Candidate;
use super::{level_of, plan_one, push, ChunkTotals, Ctx, HeadingsMut, PerInstance};
use crate::frame::stages::clip_index;
use crate::simd::transpose8;
use crowd_core::frame::{InstanceRecord, PlannedInstance};
use std::arch::x86_64::*;

/// Whether the CPU has what this kernel needs.
pub(super) fn available() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// The four fields of eight 16-byte rows: `out[f][i] = rows[i][f]`.
#[inline]
#[target_feature(enable = "avx2")]
fn transpose4x8(rows: &[[f32; 4]], idx: &[usize; 8]) -> [__m256; 4] {
    let mut l = [_mm_setzero_ps(); 8];
    for (v, &k) in l.iter_mut().zip(idx) {
        // Checked: `rows[k]` is 16 readable bytes.
        let row: &[f32; 4] = &rows[k];
        // SAFETY: as above.
        *v = unsafe { _mm_loadu_ps(row.as_ptr()) };
    }
    let r0 = _mm256_set_m128(l[4], l[0]);
    let r1 = _mm256_set_m128(l[5], l[1]);
    let r2 = _mm256_set_m128(l[6], l[2]);
    let r3 = _mm256_set_m128(l[7], l[3]);
    let t0 = _mm256_unpacklo_ps(r0, r1);
    let t1 = _mm256_unpackhi_ps(r0, r1);
    let t2 = _mm256_unpacklo_ps(r2, r3);
    let t3 = _mm256_unpackhi_ps(r2, r3);
    [
        _mm256_shuffle_ps::<0x44>(t0, t2),
        _mm256_shuffle_ps::<0xEE>(t0, t2),
        _mm256_shuffle_ps::<0x44>(t1, t3),
        _mm256_shuffle_ps::<0xEE>(t1, t3),
    ]
}

/// The eight lanes of `v`.
#[inline]
#[target_feature(enable = "avx2")]
fn to_array(v: __m256) -> [f32; 8] {
    let mut a = [0f32; 8];
    // SAFETY: 32 writable bytes.
    unsafe { _mm256_storeu_ps(a.as_mut_ptr(), v) };
    a
}

/// The whole batches of eight of one chunk of the fused pass (see `super::chunk`): margins into
/// `m` when `ctx.margins`, planned entries appended to `out` at `totals`. Returns how many
/// instances it did (a multiple of eight); the caller's plain loop does the rest.
///
/// # Safety
/// The CPU must have AVX2 ([`available`]), and `m` must be as long as `inst` when
/// `ctx.margins`.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn chunk(
    ctx: &Ctx<'_>,
    first: usize,
    inst: &[InstanceRecord],
    hs: &mut HeadingsMut<'_>,
    m: &mut [f32],
    out: &mut [PlannedInstance],
    totals: &mut ChunkTotals,
) -> usize {
    let batches = inst.len() / 8;
    let t = ctx.tables;
    let (ex, ey, ez) = (
        _mm256_set1_ps(ctx.eye.x),
        _mm256_set1_ps(ctx.eye.y),
        _mm256_set1_ps(ctx.eye.z),
    );
    let time = _mm256_set1_ps(ctx.time);
    let mut planes = [[_mm256_setzero_ps(); 4]; 6];
    for (p, q) in planes.iter_mut().zip(&ctx.frustum.planes) {
        *p = [
            _mm256_set1_ps(q.x),
            _mm256_set1_ps(q.y),
            _mm256_set1_ps(q.z),
            _mm256_set1_ps(q.w),
        ];
    }
    let zero = _mm256_setzero_ps();
    let nan = _mm256_set1_ps(f32::NAN);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let sign = _mm256_set1_ps(-0.0);
    // Screen's constants (unused for the other rules).
    let pixels = match ctx.rule {
        PerInstance::Screen { pixels } => pixels,
        PerInstance::Fixed { .. } => 0.0,
    };
    let (pix, near, proj) = (
        _mm256_set1_ps(pixels),
        _mm256_set1_ps(ctx.input.view.near),
        _mm256_set1_ps(ctx.input.view.projection_scale),
    );
    // Screen with prepared searches: `Tables::screen`; fixed and full: one (n, t) per character.
    let screen = t.ready && ctx.search.is_some() && ctx.char_levels.is_empty();
    let fixed = (t.ready && !ctx.char_levels.is_empty()).then_some(&t.fixed[..]);

    for b in 0..batches {
        let o = b * 8;
        let rec = &inst[o..o + 8];
        // Fields 0..8 of the eight records: position, heading, scale, character, clip.
        let base = rec.as_ptr() as *const f32;
        let mut rows = [_mm256_setzero_ps(); 8];
        for (i, r) in rows.iter_mut().enumerate() {
            // Dwords 0..8 of record i (a record is 16 dwords).
            *r = _mm256_loadu_ps(base.add(16 * i));
        }
        let [px, py, pz, hd, k, _, _, _] = transpose8(rows);
        let walk = _mm256_setr_ps(
            rec[0].walk_speed,
            rec[1].walk_speed,
            rec[2].walk_speed,
            rec[3].walk_speed,
            rec[4].walk_speed,
            rec[5].walk_speed,
            rec[6].walk_speed,
            rec[7].walk_speed,
        );
        // The clip bounds, by the same checks as `stages::clip_bounds`; an invalid lane reads
        // entry 0 and its margin is replaced by NaN below.
        let mut idx = [0usize; 8];
        let mut invalid = 0u32;
        for (j, i) in rec.iter().enumerate() {
            match clip_index(ctx.pool, i) {
                Some(c) => idx[j] = c,
                None => invalid |= 1 << j,
            }
        }
        totals.bad |= invalid != 0;
        let [bx, by, bz, br] = transpose4x8(&t.bounds, &idx);

        // The headings' sin_cos from the cache, computed where the bits changed.
        let hb = hs.bits.as_ptr().add(o) as *const __m256i;
        let same = _mm256_cmpeq_epi32(_mm256_loadu_si256(hb), _mm256_castps_si256(hd));
        let changed = !(_mm256_movemask_ps(_mm256_castsi256_ps(same)) as u32) & 0xff;
        if changed != 0 {
            for (j, i) in rec.iter().enumerate() {
                if changed >> j & 1 != 0 {
                    hs.sin_cos(o + j, i.heading);
                }
            }
        }
        let s = _mm256_loadu_ps(hs.sin.as_ptr().add(o));
        let c = _mm256_loadu_ps(hs.cos.as_ptr().add(o));

        // Frustum::cull_lanes, operation by operation.
        let walked = _mm256_mul_ps(walk, time);
        let ox = _mm256_add_ps(_mm256_sub_ps(px, ex), _mm256_mul_ps(s, walked));
        let oy = _mm256_add_ps(_mm256_sub_ps(py, ey), _mm256_mul_ps(zero, walked));
        let oz = _mm256_add_ps(_mm256_sub_ps(pz, ez), _mm256_mul_ps(c, walked));
        let (lx, ly, lz) = (
            _mm256_mul_ps(bx, k),
            _mm256_mul_ps(by, k),
            _mm256_mul_ps(bz, k),
        );
        let cx = _mm256_add_ps(
            ox,
            _mm256_add_ps(_mm256_mul_ps(c, lx), _mm256_mul_ps(s, lz)),
        );
        let cy = _mm256_add_ps(oy, ly);
        let neg_s = _mm256_xor_ps(s, sign);
        let cz = _mm256_add_ps(
            oz,
            _mm256_add_ps(_mm256_mul_ps(neg_s, lx), _mm256_mul_ps(c, lz)),
        );
        let r = _mm256_mul_ps(br, k);
        let mut margin = inf;
        for q in &planes {
            let d = _mm256_add_ps(
                _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(q[0], cx), _mm256_mul_ps(q[1], cy)),
                    _mm256_mul_ps(q[2], cz),
                ),
                q[3],
            );
            // m.min(d + r): d + r when smaller, m when equal or NaN (m is never NaN).
            margin = _mm256_min_ps(_mm256_add_ps(d, r), margin);
        }
        let dist = _mm256_sqrt_ps(_mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(cx, cx), _mm256_mul_ps(cy, cy)),
            _mm256_mul_ps(cz, cz),
        ));
        let bad_lanes = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
            _mm256_and_si256(
                _mm256_set1_epi32(invalid as i32),
                _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128),
            ),
            _mm256_setzero_si256(),
        ));
        let margin = _mm256_blendv_ps(margin, nan, bad_lanes);
        if ctx.margins {
            _mm256_storeu_ps(m.as_mut_ptr().add(o), margin);
        }
        let keep_v = _mm256_cmp_ps::<_CMP_GT_OQ>(margin, zero);
        let keep = _mm256_movemask_ps(keep_v) as u32;
        if keep == 0 {
            continue;
        }

        let mut bits = keep;
        if screen {
            // screen::error_threshold: (pixels * max(distance - radius, near)) / (proj * scale),
            // `max` as f32::max (a NaN difference gives `near`).
            let x = _mm256_sub_ps(dist, r);
            let x_nan = _mm256_cmp_ps::<_CMP_UNORD_Q>(x, x);
            let nd = _mm256_blendv_ps(_mm256_max_ps(near, x), near, x_nan);
            let e = _mm256_div_ps(_mm256_mul_ps(pix, nd), _mm256_mul_ps(proj, k));
            let mut e_a = [0f32; 8];
            _mm256_storeu_ps(e_a.as_mut_ptr(), e);
            while bits != 0 {
                let j = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let id = (first + o + j) as u32;
                let ch = rec[j].character;
                match t.screen(ch as usize, e_a[j]) {
                    Some([n, tris]) => {
                        if n != 0 {
                            push(id, n, tris, out, totals);
                        }
                    }
                    None => {
                        // The reference answers (see `Tables::screen`).
                        let (dist_a, r_a) = (to_array(dist), to_array(r));
                        let cand = Candidate {
                            id,
                            character: ch,
                            distance: dist_a[j],
                            radius: r_a[j],
                            scale: rec[j].scale,
                        };
                        plan_one(ctx, id, ch, level_of(ctx, &cand), out, totals);
                    }
                }
            }
        } else if let Some(nt) = fixed {
            while bits != 0 {
                let j = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let [n, tris] = nt[rec[j].character as usize];
                if n != 0 {
                    push((first + o + j) as u32, n, tris, out, totals);
                }
            }
        } else {
            let (dist_a, r_a) = (to_array(dist), to_array(r));
            while bits != 0 {
                let j = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let cand = Candidate {
                    id: (first + o + j) as u32,
                    character: rec[j].character,
                    distance: dist_a[j],
                    radius: r_a[j],
                    scale: rec[j].scale,
                };
                plan_one(
                    ctx,
                    cand.id,
                    cand.character,
                    level_of(ctx, &cand),
                    out,
                    totals,
                );
            }
        }
    }
    batches * 8
}
