//! AVX-512F linear blend skinning, sixteen vertices at a time, chosen at run time (see
//! `super::Kernel::Avx512`). Compiled only where the compiler has AVX-512 (Rust 1.89; `build.rs`
//! sets `crowd_avx512`), so the workspace's minimum Rust still builds, with the AVX2 kernels.
//!
//! Why it pays on top of AVX2: the AVX2 kernel is bound by its shuffles (the transposes between
//! the per-vertex AoS blend and the 8-wide maths run on one port) and spills registers. Here one
//! joint matrix (16 floats, `Affine3A`) is exactly one register, so the blend is four FMAs per
//! vertex instead of eight; a transpose moves 16 lanes per shuffle instead of 8; and 32 registers
//! hold the whole working set.
//!
//! Layout of one step: joint offsets by two 16-lane gathers (unpacked, clamped and scaled 16-wide),
//! the blend per vertex (`[c0 | c1 | c2 | t]`), a 16x16 transpose of the blended matrices into
//! 12 registers (52 shuffles: the padding lanes are never formed), positions, normals and
//! materials by eight 256-bit pairs of vertices and a partial transpose, the maths 16-wide, and
//! the inverse transpose into the frame vertices' first 32 bytes (UVs copied as in AVX2).
//!
//! The DQS kernels stay AVX2 (`super::avx2`): their blend is half as wide.

#![allow(unsafe_op_in_unsafe_fn)]

use super::avx2::offset;
use crowd_core::frame::FrameVertex;
use crowd_core::pool::PoolVertex;
use glam::Affine3A;
use std::arch::x86_64::*;

/// Whether the CPU has what this kernel needs.
pub fn available() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("fma")
}

/// Byte offsets into the palette of the four influences of sixteen consecutive vertices,
/// `[influence][vertex]`, each joint index clamped to `last`.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn joint_offsets(src: *const PoolVertex, last: u32) -> [[u32; 16]; 4] {
    // A vertex is 16 dwords; its joint words are dwords 10 and 11.
    let idx = _mm512_setr_epi32(
        0, 16, 32, 48, 64, 80, 96, 112, 128, 144, 160, 176, 192, 208, 224, 240,
    );
    let base = src as *const i32;
    let j01 = _mm512_i32gather_epi32::<4>(idx, base.add(10) as _);
    let j23 = _mm512_i32gather_epi32::<4>(idx, base.add(11) as _);
    let low = _mm512_set1_epi32(0xffff);
    let lastv = _mm512_set1_epi32(last as i32);
    // 64 bytes per `Affine3A`.
    let off = |j: __m512i| _mm512_slli_epi32::<6>(_mm512_min_epu32(j, lastv));
    let js = [
        _mm512_and_si512(j01, low),
        _mm512_srli_epi32::<16>(j01),
        _mm512_and_si512(j23, low),
        _mm512_srli_epi32::<16>(j23),
    ];
    let mut out = [[0u32; 16]; 4];
    for (o, j) in out.iter_mut().zip(js) {
        _mm512_storeu_si512(o.as_mut_ptr() as _, off(j));
    }
    out
}

/// The 16 blended matrices `[c0 | c1 | c2 | t]` (one vertex per register) as 12 registers of 16
/// vertices: `[c0x, c0y, c0z, c1x, c1y, c1z, c2x, c2y, c2z, tx, ty, tz]`.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn transpose_matrices(r: &[__m512; 16]) -> [__m512; 12] {
    // Per group of four vertices, within each 128-bit block k (c0, c1, c2, t): components x, y, z
    // of the four vertices (`v[g][c]`); the w (padding) components are skipped.
    let mut v = [[_mm512_setzero_ps(); 3]; 4];
    for (g, vg) in v.iter_mut().enumerate() {
        let l0 = _mm512_unpacklo_ps(r[4 * g], r[4 * g + 1]);
        let l1 = _mm512_unpacklo_ps(r[4 * g + 2], r[4 * g + 3]);
        let h0 = _mm512_unpackhi_ps(r[4 * g], r[4 * g + 1]);
        let h1 = _mm512_unpackhi_ps(r[4 * g + 2], r[4 * g + 3]);
        vg[0] = _mm512_shuffle_ps::<0x44>(l0, l1);
        vg[1] = _mm512_shuffle_ps::<0xEE>(l0, l1);
        vg[2] = _mm512_shuffle_ps::<0x44>(h0, h1);
    }
    // Then a 4x4 transpose of 128-bit blocks across the groups, per component.
    let mut out = [_mm512_setzero_ps(); 12];
    for c in 0..3 {
        let t0 = _mm512_shuffle_f32x4::<0x44>(v[0][c], v[1][c]);
        let t1 = _mm512_shuffle_f32x4::<0xEE>(v[0][c], v[1][c]);
        let t2 = _mm512_shuffle_f32x4::<0x44>(v[2][c], v[3][c]);
        let t3 = _mm512_shuffle_f32x4::<0xEE>(v[2][c], v[3][c]);
        out[c] = _mm512_shuffle_f32x4::<0x88>(t0, t2);
        out[3 + c] = _mm512_shuffle_f32x4::<0xDD>(t0, t2);
        out[6 + c] = _mm512_shuffle_f32x4::<0x88>(t1, t3);
        out[9 + c] = _mm512_shuffle_f32x4::<0xDD>(t1, t3);
    }
    out
}

/// Pairs 128-bit blocks of `r[c]` and `r[c + 4]` (`c` in 0..4) by two-source permutes: output `c`
/// takes blocks (a0, b0, a2, b2) of `a = r[c]`, `b = r[c + 4]`, output `c + 4` blocks
/// (a1, b1, a3, b3). [`load_front`] and [`store_vertices`] both use it; an output dropped by the
/// caller is dead code once inlined.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn pair_blocks(r: &[__m512; 8]) -> [__m512; 8] {
    let lo = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27);
    let hi = _mm512_setr_epi32(4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31);
    [
        _mm512_permutex2var_ps(r[0], lo, r[4]),
        _mm512_permutex2var_ps(r[1], lo, r[5]),
        _mm512_permutex2var_ps(r[2], lo, r[6]),
        _mm512_permutex2var_ps(r[3], lo, r[7]),
        _mm512_permutex2var_ps(r[0], hi, r[4]),
        _mm512_permutex2var_ps(r[1], hi, r[5]),
        _mm512_permutex2var_ps(r[2], hi, r[6]),
        _mm512_permutex2var_ps(r[3], hi, r[7]),
    ]
}

/// The eight words at byte `OFF` (0 or 32) of sixteen consecutive vertices as eight 16-wide
/// columns: vertices `i` and `i + 8` share a register, then an 8x8 transpose in both halves at
/// once, then one two-source permute per column (a column the caller drops is dead code once
/// inlined).
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn load_half<const OFF: usize>(src: *const PoolVertex) -> [__m512; 8] {
    let r: [__m512; 8] = std::array::from_fn(|i| {
        let lo = _mm256_loadu_ps((src.add(i) as *const u8).add(OFF) as *const f32);
        let hi = _mm256_loadu_pd((src.add(i + 8) as *const u8).add(OFF) as *const f64);
        _mm512_castpd_ps(_mm512_insertf64x4::<1>(
            _mm512_castpd256_pd512(_mm256_castps_pd(lo)),
            hi,
        ))
    });
    let t0 = _mm512_unpacklo_ps(r[0], r[1]);
    let t1 = _mm512_unpackhi_ps(r[0], r[1]);
    let t2 = _mm512_unpacklo_ps(r[2], r[3]);
    let t3 = _mm512_unpackhi_ps(r[2], r[3]);
    let t4 = _mm512_unpacklo_ps(r[4], r[5]);
    let t5 = _mm512_unpackhi_ps(r[4], r[5]);
    let t6 = _mm512_unpacklo_ps(r[6], r[7]);
    let t7 = _mm512_unpackhi_ps(r[6], r[7]);
    // s[c]: blocks (column c, rows 0-3), (column c + 4, rows 0-3), then the same for rows 8-11;
    // s[c + 4] the same for rows 4-7 and 12-15.
    let s = [
        _mm512_shuffle_ps::<0x44>(t0, t2),
        _mm512_shuffle_ps::<0xEE>(t0, t2),
        _mm512_shuffle_ps::<0x44>(t1, t3),
        _mm512_shuffle_ps::<0xEE>(t1, t3),
        _mm512_shuffle_ps::<0x44>(t4, t6),
        _mm512_shuffle_ps::<0xEE>(t4, t6),
        _mm512_shuffle_ps::<0x44>(t5, t7),
        _mm512_shuffle_ps::<0xEE>(t5, t7),
    ];
    pair_blocks(&s)
}

/// Position, material and normal of sixteen consecutive vertices (the first 32 bytes of each),
/// `[px, py, pz, material, nx, ny, nz]`.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn load_front(src: *const PoolVertex) -> [__m512; 7] {
    let [px, py, pz, mat, nx, ny, nz, _] = load_half::<0>(src);
    [px, py, pz, mat, nx, ny, nz]
}

/// The frame vertices' first 32 bytes from 16-wide columns `[px, py, pz, slot, nx, ny, nz,
/// material]` (the inverse of [`load_front`]): row `i` holds vertex `i`'s, then vertex `i + 8`'s.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn vertex_rows(c: [__m512; 8]) -> [__m512; 8] {
    let s = pair_blocks(&c);
    // Row i: vertex i's first 32 bytes, then vertex i + 8's.
    let mut rows = [_mm512_setzero_ps(); 8];
    for g in 0..2 {
        let s = &s[4 * g..4 * g + 4];
        let t0 = _mm512_unpacklo_ps(s[0], s[1]);
        let t1 = _mm512_unpackhi_ps(s[0], s[1]);
        let t2 = _mm512_unpacklo_ps(s[2], s[3]);
        let t3 = _mm512_unpackhi_ps(s[2], s[3]);
        rows[4 * g] = _mm512_shuffle_ps::<0x44>(t0, t2);
        rows[4 * g + 1] = _mm512_shuffle_ps::<0xEE>(t0, t2);
        rows[4 * g + 2] = _mm512_shuffle_ps::<0x44>(t1, t3);
        rows[4 * g + 3] = _mm512_shuffle_ps::<0xEE>(t1, t3);
    }
    rows
}

/// Writes sixteen frame vertices from 16-wide columns `[px, py, pz, slot, nx, ny, nz, material]`
/// at `$d` ([`vertex_rows`]), then their UVs and zeroed padding from the source `$s`; with
/// `$stream` true, by 16-byte non-temporal stores (`$d` 16-byte aligned). A macro for the reason
/// [`blended_to_frame`] is one: as a function, LLVM kept it out of line in the table kernels.
macro_rules! store_vertices {
    ($stream:ident, $s:expr, $d:expr, $c:expr) => {{
        let (src, dst, rows): (*const PoolVertex, *mut FrameVertex, [__m512; 8]) =
            ($s, $d, vertex_rows($c));
        // Vertex after vertex, spelled out (as a loop, LLVM kept it rolled in some kernels, the rows
        // going through the stack): with `STREAM` each output line is then written whole in a short
        // span (the write-combining buffers are few; a line flushed half-written costs a read of it);
        // ordinary stores (and the reads for ownership they cause) walk the output in order, as the
        // hardware prefetchers expect.
        put_vertex::<$stream, false>(src, dst, 0, rows[0]);
        put_vertex::<$stream, false>(src, dst, 1, rows[1]);
        put_vertex::<$stream, false>(src, dst, 2, rows[2]);
        put_vertex::<$stream, false>(src, dst, 3, rows[3]);
        put_vertex::<$stream, false>(src, dst, 4, rows[4]);
        put_vertex::<$stream, false>(src, dst, 5, rows[5]);
        put_vertex::<$stream, false>(src, dst, 6, rows[6]);
        put_vertex::<$stream, false>(src, dst, 7, rows[7]);
        put_vertex::<$stream, true>(src, dst, 8, rows[0]);
        put_vertex::<$stream, true>(src, dst, 9, rows[1]);
        put_vertex::<$stream, true>(src, dst, 10, rows[2]);
        put_vertex::<$stream, true>(src, dst, 11, rows[3]);
        put_vertex::<$stream, true>(src, dst, 12, rows[4]);
        put_vertex::<$stream, true>(src, dst, 13, rows[5]);
        put_vertex::<$stream, true>(src, dst, 14, rows[6]);
        put_vertex::<$stream, true>(src, dst, 15, rows[7]);
    }};
}
pub(super) use store_vertices;

/// Frame vertex `i`: its first 32 bytes from the low (`HIGH` false) or high half of `row`, then
/// its UV and zeroed padding from the source; with `STREAM`, by 16-byte non-temporal stores.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn put_vertex<const STREAM: bool, const HIGH: bool>(
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    i: usize,
    row: __m512,
) {
    let uv = _mm_loadl_epi64((src.add(i) as *const u8).add(32) as *const __m128i);
    let p = dst.add(i) as *mut f32;
    if STREAM {
        let (a, b) = if HIGH {
            (
                _mm512_extractf32x4_ps::<2>(row),
                _mm512_extractf32x4_ps::<3>(row),
            )
        } else {
            (
                _mm512_castps512_ps128(row),
                _mm512_extractf32x4_ps::<1>(row),
            )
        };
        _mm_stream_ps(p, a);
        _mm_stream_ps(p.add(4), b);
        _mm_stream_si128(p.add(8) as *mut __m128i, uv);
    } else {
        if HIGH {
            let high = _mm512_extractf64x4_pd::<1>(_mm512_castps_pd(row));
            _mm256_storeu_pd(p as *mut f64, high);
        } else {
            _mm256_storeu_ps(p, _mm512_castps512_ps256(row));
        }
        _mm_storeu_si128(p.add(8) as *mut __m128i, uv);
    }
}

pub(super) type V3 = (__m512, __m512, __m512);

/// How many vertices ahead the source is prefetched.
pub(super) const PREFETCH: usize = 32;

/// `a x b`, sixteen at a time.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn cross(a: V3, b: V3) -> V3 {
    (
        _mm512_fmsub_ps(a.1, b.2, _mm512_mul_ps(a.2, b.1)),
        _mm512_fmsub_ps(a.2, b.0, _mm512_mul_ps(a.0, b.2)),
        _mm512_fmsub_ps(a.0, b.1, _mm512_mul_ps(a.1, b.0)),
    )
}

/// `v / |v|`, or `fallback` where `|v|^2` is tiny or not finite: the reciprocal square root
/// estimate (relative error under 2^-14) and one Newton step (then within a few ulps).
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn normalize(v: V3, fallback: V3) -> V3 {
    let l2 = _mm512_fmadd_ps(v.0, v.0, _mm512_fmadd_ps(v.1, v.1, _mm512_mul_ps(v.2, v.2)));
    let ok = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(l2, _mm512_set1_ps(1e-30))
        & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(l2, _mm512_set1_ps(f32::INFINITY));
    let y = _mm512_rsqrt14_ps(l2);
    // y (1.5 - 0.5 l2 y^2)
    let h = _mm512_mul_ps(_mm512_mul_ps(l2, _mm512_set1_ps(0.5)), y);
    let inv = _mm512_mul_ps(y, _mm512_fnmadd_ps(h, y, _mm512_set1_ps(1.5)));
    (
        _mm512_mask_mul_ps(fallback.0, ok, v.0, inv),
        _mm512_mask_mul_ps(fallback.1, ok, v.1, inv),
        _mm512_mask_mul_ps(fallback.2, ok, v.2, inv),
    )
}

/// The rest of LBS for sixteen vertices once their matrices are blended, `$m` = `[c0x, c0y, c0z,
/// c1x, c1y, c1z, c2x, c2y, c2z, tx, ty, tz]` 16-wide (both LBS kernels end here): position,
/// cofactor normal with the determinant's sign, normalization, and the sixteen frame vertices
/// written from `$s` to `$d`. A macro, not a function: `#[inline]` on a `target_feature` function
/// is only a hint, and LLVM kept this one out of line in the table kernel (twelve registers passed
/// through memory); `#[inline(always)]` is not allowed there.
macro_rules! blended_to_frame {
    ($stream:ident, $m:expr, $s:expr, $d:expr, $slot_v:expr) => {{
        let (m, s, d, slot_v): ([__m512; 12], *const PoolVertex, *mut FrameVertex, __m512) =
            ($m, $s, $d, $slot_v);
        let sign_bit = _mm512_set1_epi32(i32::MIN);
        let [c0x, c0y, c0z, c1x, c1y, c1z, c2x, c2y, c2z, tx, ty, tz] = m;
        let [px, py, pz, mat, nx, ny, nz] = load_front(s);
        let (c0, c1, c2) = ((c0x, c0y, c0z), (c1x, c1y, c1z), (c2x, c2y, c2z));
        // Position: c0 px + c1 py + c2 pz + t.
        let ox = _mm512_fmadd_ps(
            c0x,
            px,
            _mm512_fmadd_ps(c1x, py, _mm512_fmadd_ps(c2x, pz, tx)),
        );
        let oy = _mm512_fmadd_ps(
            c0y,
            px,
            _mm512_fmadd_ps(c1y, py, _mm512_fmadd_ps(c2y, pz, ty)),
        );
        let oz = _mm512_fmadd_ps(
            c0z,
            px,
            _mm512_fmadd_ps(c1z, py, _mm512_fmadd_ps(c2z, pz, tz)),
        );
        // Cofactor columns k0 = c1 x c2, k1 = c2 x c0, k2 = c0 x c1; normal k0 nx + k1 ny + k2 nz.
        let k0 = cross(c1, c2);
        let k1 = cross(c2, c0);
        let k2 = cross(c0, c1);
        let mx = _mm512_fmadd_ps(k0.0, nx, _mm512_fmadd_ps(k1.0, ny, _mm512_mul_ps(k2.0, nz)));
        let my = _mm512_fmadd_ps(k0.1, nx, _mm512_fmadd_ps(k1.1, ny, _mm512_mul_ps(k2.1, nz)));
        let mz = _mm512_fmadd_ps(k0.2, nx, _mm512_fmadd_ps(k1.2, ny, _mm512_mul_ps(k2.2, nz)));
        // sign(det), det = c0 . k0: flip where negative (a mirroring blend).
        let det = _mm512_fmadd_ps(
            c0x,
            k0.0,
            _mm512_fmadd_ps(c0y, k0.1, _mm512_mul_ps(c0z, k0.2)),
        );
        let flip = _mm512_and_si512(_mm512_castps_si512(det), sign_bit);
        let f = |m: __m512| _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(m), flip));
        let (mx, my, mz) = normalize((f(mx), f(my), f(mz)), (nx, ny, nz));
        store_vertices!($stream, s, d, [ox, oy, oz, slot_v, mx, my, mz, mat]);
    }};
}
pub(super) use blended_to_frame;

/// The last `n - base` (fewer than 16) vertices as one block of sixteen through `block` (for the
/// table kernels, with the tables they already laid out): copied into a stack block padded with
/// the last vertex, skinned there and the real ones copied out. Lanes are independent, so each
/// vertex gets the bits a full block would give it; before this the AVX2 kernel and the portable
/// loop took these (an instance of the default scene has 120 vertices on average, so about 7 of
/// them: 6% of the skin stage's samples for 6% of its vertices, the portable loop alone 4%).
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn padded_tail(
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    base: usize,
    n: usize,
    block: impl Fn(*const PoolVertex, *mut FrameVertex),
) {
    let rest = n - base;
    if rest == 0 {
        return;
    }
    // Vertex by vertex in registers (64 bytes in, 48 out): `copy_nonoverlapping` of a variable
    // count became a call to `memmove`.
    let mut s = [*src.add(n - 1); 16];
    for i in 0..rest {
        let v = _mm512_loadu_ps(src.add(base + i) as *const f32);
        _mm512_storeu_ps(s.as_mut_ptr().add(i) as *mut f32, v);
    }
    let mut d = [FrameVertex::default(); 16];
    block(s.as_ptr(), d.as_mut_ptr());
    for i in 0..rest {
        let (from, to) = (
            d.as_ptr().add(i) as *const f32,
            dst.add(base + i) as *mut f32,
        );
        _mm256_storeu_ps(to, _mm256_loadu_ps(from));
        _mm_storeu_ps(to.add(8), _mm_loadu_ps(from.add(8)));
    }
}

/// Linear blend skinning of `n` vertices, `n` a multiple of 16.
///
/// # Safety
/// AVX-512F, AVX2 and FMA must be available; `src` and `dst` must hold `n` vertices; `pal` must
/// hold `last + 1` matrices; with `STREAM` (non-temporal stores), `dst` must be 16-byte aligned.
#[target_feature(enable = "avx512f,avx2,fma")]
pub unsafe fn lbs<const STREAM: bool>(
    pal: *const Affine3A,
    last: u32,
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let slot_v = _mm512_castsi512_ps(_mm512_set1_epi32(slot as i32));
    let pal_bytes = pal as *const u8;
    let mut base = 0;
    // Software pipelining: the next block's joint offsets (two gathers, the head of a long
    // dependency chain) are formed while this block is blended; one block of this loop is larger
    // than the out-of-order window, which would otherwise wait for them every time.
    let mut next = if n >= 16 {
        joint_offsets(src, last)
    } else {
        [[0; 16]; 4]
    };
    while base + 16 <= n {
        let s = src.add(base);
        let d = dst.add(base);
        let offs = next;
        if base + 32 <= n {
            next = joint_offsets(s.add(16), last);
        }
        // The block after next into L1: from L3 (the 100k case) a line takes longer than the
        // out-of-order window reaches ahead. A prefetch never faults; `wrapping_add` keeps the
        // pointer arithmetic defined past the end.
        for i in 0..16 {
            _mm_prefetch::<_MM_HINT_T0>(s.wrapping_add(PREFETCH + i) as *const i8);
        }
        let blend = |i: usize| {
            let w = (s.add(i) as *const f32).add(12);
            let [p0, p1, p2, p3] =
                [0, 1, 2, 3].map(|k| pal_bytes.add(offset(&offs, k, i)) as *const f32);
            let mut a = _mm512_mul_ps(_mm512_set1_ps(*w), _mm512_loadu_ps(p0));
            a = _mm512_fmadd_ps(_mm512_set1_ps(*w.add(1)), _mm512_loadu_ps(p1), a);
            a = _mm512_fmadd_ps(_mm512_set1_ps(*w.add(2)), _mm512_loadu_ps(p2), a);
            _mm512_fmadd_ps(_mm512_set1_ps(*w.add(3)), _mm512_loadu_ps(p3), a)
        };
        // Spelled out so that the sixteen rows live in registers (a loop kept them in memory).
        let rows = [
            blend(0),
            blend(1),
            blend(2),
            blend(3),
            blend(4),
            blend(5),
            blend(6),
            blend(7),
            blend(8),
            blend(9),
            blend(10),
            blend(11),
            blend(12),
            blend(13),
            blend(14),
            blend(15),
        ];
        blended_to_frame!(STREAM, transpose_matrices(&rows), s, d, slot_v);
        base += 16;
    }
    if STREAM {
        // Non-temporal stores are weakly ordered: fence them before anyone reads the output.
        _mm_sfence();
    }
}
