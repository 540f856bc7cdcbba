//! AVX-512F skinning for palettes of up to 64 joints (every fixture character has 24 or fewer),
//! sixteen vertices at a time, chosen at run time (see `super::Kernel::Avx512`): the palette is
//! laid out once per call as structure-of-arrays tables (one row of 16, 32 or 64 floats per matrix
//! or dual quaternion component), and each component of the four influences of sixteen vertices
//! is one permute of that row by the sixteen joint indices (`vpermps` for up to 16 joints,
//! `vpermt2ps` for up to 32; two of those and a blend for up to 64).
//!
//! Why this beats the gather kernel (`super::avx512`, still used for larger palettes): that one
//! blends each vertex's four joint matrices as rows (64 scalar offset reads, 64 matrix loads and
//! 64 weight broadcasts per 16 vertices), then transposes the sixteen blended rows (52 shuffles).
//! Here the blend is already in columns: 48 permutes (LBS) replace the transpose and all those
//! loads; joints and weights come in by the same partial transpose as positions and normals. The
//! arithmetic is the same FMAs in the same order, so LBS gives the same bits as the gather kernel,
//! and DQS the same blend as the AVX2 kernel (the antipodality dots are summed in another order).

#![allow(unsafe_op_in_unsafe_fn)]

use super::avx512::PREFETCH;
use super::avx512::{
    blended_to_frame, cross, load_front, load_half, normalize, padded_tail, put_vertex,
    store_vertices, vertex_rows,
};
use super::DqJoint;
use crowd_core::frame::FrameVertex;
use crowd_core::pool::PoolVertex;
use glam::Affine3A;
use std::arch::x86_64::*;

/// The most joints a palette may have for these kernels.
pub const MAX_JOINTS: usize = 64;

/// `C` component rows of `N` joints (16, 32 or 64: the palette's size rounded up); entries past
/// the palette's last joint stay zero (indices are clamped to it, so they are never picked).
#[repr(C, align(64))]
struct Tables<const C: usize, const N: usize>([[f32; N]; C]);

impl<const C: usize, const N: usize> Tables<C, N> {
    /// Tables for `joints` (at most `N` of them), component `k` of joint `j` from `comp(j, k)`.
    #[inline]
    fn new<T>(joints: &[T], comp: impl Fn(&T, usize) -> f32) -> Self {
        let mut t = Tables([[0.0; N]; C]);
        for (j, x) in joints.iter().take(N).enumerate() {
            for (k, row) in t.0.iter_mut().enumerate() {
                row[j] = comp(x, k);
            }
        }
        t
    }

    /// Row `c` at the joints `idx`, sixteen at a time: one permute for 16 joints (`vpermps`),
    /// one two-table permute for 32 (`vpermt2ps`), two and a blend on index bit 5 for 64.
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn at(&self, c: usize, idx: __m512i) -> __m512 {
        let row = self.0[c].as_ptr();
        match N {
            16 => _mm512_permutexvar_ps(idx, _mm512_load_ps(row)),
            32 => pair(row, idx),
            _ => {
                // `vpermt2ps` reads the low five bits; bit 5 picks the upper 32 joints.
                let upper = _mm512_cmpgt_epu32_mask(idx, _mm512_set1_epi32(31));
                _mm512_mask_blend_ps(upper, pair(row, idx), pair(row.add(32), idx))
            }
        }
    }
}

/// Row `$c` of tables `$t` at the four influences' joints `$idx`: spelled out, not `idx.map(..)`
/// (LLVM kept those closures out of line once the 64-joint lookup made them larger: 20 times
/// slower).
macro_rules! look4 {
    ($t:expr, $c:expr, $idx:expr) => {
        [
            $t.at($c, $idx[0]),
            $t.at($c, $idx[1]),
            $t.at($c, $idx[2]),
            $t.at($c, $idx[3]),
        ]
    };
}

/// The 32 floats at `row` (64-byte aligned) at the joints `idx` (low five bits), sixteen at a time.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn pair(row: *const f32, idx: __m512i) -> __m512 {
    _mm512_permutex2var_ps(_mm512_load_ps(row), idx, _mm512_load_ps(row.add(16)))
}

/// Joint indices (each clamped to `last`) and weights of sixteen consecutive vertices,
/// `[influence]` 16-wide, and the block after next prefetched.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn influences(s: *const PoolVertex, last: __m512i) -> ([__m512i; 4], [__m512; 4]) {
    // From L3 (the 100k case) a line takes longer than the out-of-order window reaches ahead. A
    // prefetch never faults; `wrapping_add` keeps the pointer arithmetic defined past the end.
    for i in 0..16 {
        _mm_prefetch::<_MM_HINT_T0>(s.wrapping_add(PREFETCH + i) as *const i8);
    }
    // Bytes 32..64: uv (2 words), joints (2 words, two u16 each), weights (4).
    let [_, _, j01, j23, w0, w1, w2, w3] = load_half::<32>(s);
    let (j01, j23) = (_mm512_castps_si512(j01), _mm512_castps_si512(j23));
    let low = _mm512_set1_epi32(0xffff);
    let idx = [
        _mm512_min_epu32(_mm512_and_si512(j01, low), last),
        _mm512_min_epu32(_mm512_srli_epi32::<16>(j01), last),
        _mm512_min_epu32(_mm512_and_si512(j23, low), last),
        _mm512_min_epu32(_mm512_srli_epi32::<16>(j23), last),
    ];
    (idx, [w0, w1, w2, w3])
}

/// `w0 x0 + w1 x1 + w2 x2 + w3 x3` in the kernels' order (a product, then three FMAs).
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn blend4(w: &[__m512; 4], x: [__m512; 4]) -> __m512 {
    let mut a = _mm512_mul_ps(w[0], x[0]);
    a = _mm512_fmadd_ps(w[1], x[1], a);
    a = _mm512_fmadd_ps(w[2], x[2], a);
    _mm512_fmadd_ps(w[3], x[3], a)
}

/// The `STREAM` of the padded tails' stack blocks: ordinary stores (a literal `false` cannot pass
/// through the store macros as a const argument).
const PLAIN: bool = false;

/// Sixteen vertices from `$s` to `$d` with the tables `$t`: a macro, not a function, so that it is
/// inlined into the loop and the tail (as a function LLVM kept it out of line).
macro_rules! lbs_block {
    ($stream:ident, $t:expr, $last:expr, $slot_v:expr, $s:expr, $d:expr) => {{
        let (t, s, d) = ($t, $s, $d);
        let (idx, w) = influences(s, $last);
        // Column-wise blend: component c of the 16 blended matrices.
        let m = [
            blend4(&w, look4!(t, 0, idx)),
            blend4(&w, look4!(t, 1, idx)),
            blend4(&w, look4!(t, 2, idx)),
            blend4(&w, look4!(t, 3, idx)),
            blend4(&w, look4!(t, 4, idx)),
            blend4(&w, look4!(t, 5, idx)),
            blend4(&w, look4!(t, 6, idx)),
            blend4(&w, look4!(t, 7, idx)),
            blend4(&w, look4!(t, 8, idx)),
            blend4(&w, look4!(t, 9, idx)),
            blend4(&w, look4!(t, 10, idx)),
            blend4(&w, look4!(t, 11, idx)),
        ];
        blended_to_frame!($stream, m, s, d, $slot_v);
    }};
}

/// Linear blend skinning of `n` vertices, sixteen at a time, the last `n % 16` as one padded block.
///
/// # Safety
/// AVX-512F, AVX2 and FMA must be available; `src` and `dst` must hold `n` vertices; `pal` must
/// hold 1 to [`MAX_JOINTS`] matrices; with `STREAM` (non-temporal stores), `dst` must be 16-byte
/// aligned.
#[target_feature(enable = "avx512f,avx2,fma")]
pub unsafe fn lbs<const STREAM: bool>(
    pal: &[Affine3A],
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let comp = |m: &Affine3A, k: usize| {
        let cols = [
            m.matrix3.x_axis,
            m.matrix3.y_axis,
            m.matrix3.z_axis,
            m.translation,
        ];
        cols[k / 3][k % 3]
    };
    let last = pal.len().clamp(1, MAX_JOINTS) as u32 - 1;
    match last {
        0..16 => lbs_loop::<STREAM, 16>(&Tables::new(pal, comp), last, src, dst, n, slot),
        16..32 => lbs_loop::<STREAM, 32>(&Tables::new(pal, comp), last, src, dst, n, slot),
        _ => lbs_loop::<STREAM, 64>(&Tables::new(pal, comp), last, src, dst, n, slot),
    }
}

#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn lbs_loop<const STREAM: bool, const N: usize>(
    t: &Tables<12, N>,
    last: u32,
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let slot_v = _mm512_castsi512_ps(_mm512_set1_epi32(slot as i32));
    let last = _mm512_set1_epi32(last as i32);
    let mut base = 0;
    while base + 16 <= n {
        lbs_block!(STREAM, t, last, slot_v, src.add(base), dst.add(base));
        base += 16;
    }
    if STREAM {
        // Non-temporal stores are weakly ordered: fence them before anyone reads the output.
        _mm_sfence();
    }
    // The stack block with ordinary stores: its lines are read back at once.
    padded_tail(src, dst, base, n, |s, d| {
        lbs_block!(PLAIN, t, last, slot_v, s, d)
    });
}

/// Dual-quaternion skinning of `n` vertices (as [`lbs`], a padded last block) with a palette whose stretches
/// are all `scale * I` (the uniform fast path): the AVX2 kernel's formulas, sixteen wide.
///
/// # Safety
/// As [`lbs`], with `pal` 1 to [`MAX_JOINTS`] joints.
#[target_feature(enable = "avx512f,avx2,fma")]
pub unsafe fn dqs_uniform<const STREAM: bool>(
    pal: &[DqJoint],
    scale: f32,
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let comp = |q: &DqJoint, k: usize| if k < 4 { q.real[k] } else { q.dual[k - 4] };
    let last = pal.len().clamp(1, MAX_JOINTS) as u32 - 1;
    match last {
        0..16 => dqs_loop::<STREAM, 16>(&Tables::new(pal, comp), last, scale, src, dst, n, slot),
        16..32 => dqs_loop::<STREAM, 32>(&Tables::new(pal, comp), last, scale, src, dst, n, slot),
        _ => dqs_loop::<STREAM, 64>(&Tables::new(pal, comp), last, scale, src, dst, n, slot),
    }
}

#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn dqs_loop<const STREAM: bool, const N: usize>(
    t: &Tables<8, N>,
    last: u32,
    scale: f32,
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let slot_v = _mm512_castsi512_ps(_mm512_set1_epi32(slot as i32));
    let last = _mm512_set1_epi32(last as i32);
    let scale_v = _mm512_set1_ps(scale);
    let mut base = 0;
    while base + 16 <= n {
        dqs_block::<STREAM, N>(t, last, scale_v, slot_v, src.add(base), dst.add(base));
        base += 16;
    }
    if STREAM {
        // Non-temporal stores are weakly ordered: fence them before anyone reads the output.
        _mm_sfence();
    }
    padded_tail(src, dst, base, n, |s, d| {
        dqs_block::<false, N>(t, last, scale_v, slot_v, s, d)
    });
}

/// Sixteen vertices from `s` to `d`.
#[inline]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn dqs_block<const STREAM: bool, const N: usize>(
    t: &Tables<8, N>,
    last: __m512i,
    scale_v: __m512,
    slot_v: __m512,
    s: *const PoolVertex,
    d: *mut FrameVertex,
) {
    let sign_bit = _mm512_set1_epi32(i32::MIN);
    let (idx, w) = influences(s, last);
    // Rotation parts of the four influences, [component][influence].
    let r = [
        look4!(t, 0, idx),
        look4!(t, 1, idx),
        look4!(t, 2, idx),
        look4!(t, 3, idx),
    ];
    // Antipodality against the first influence: flip weight k where r0 . rk < 0 (its sign bit,
    // as the AVX2 kernel does).
    let dot = |k: usize| {
        _mm512_fmadd_ps(
            r[0][0],
            r[0][k],
            _mm512_fmadd_ps(
                r[1][0],
                r[1][k],
                _mm512_fmadd_ps(r[2][0], r[2][k], _mm512_mul_ps(r[3][0], r[3][k])),
            ),
        )
    };
    let flip = |w: __m512, d: __m512| {
        let sign = _mm512_and_si512(_mm512_castps_si512(d), sign_bit);
        _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(w), sign))
    };
    let w = [
        w[0],
        flip(w[1], dot(1)),
        flip(w[2], dot(2)),
        flip(w[3], dot(3)),
    ];
    let [rx, ry, rz, rw] = [
        blend4(&w, r[0]),
        blend4(&w, r[1]),
        blend4(&w, r[2]),
        blend4(&w, r[3]),
    ];
    let [dx, dy, dz, dw] = [
        blend4(&w, look4!(t, 4, idx)),
        blend4(&w, look4!(t, 5, idx)),
        blend4(&w, look4!(t, 6, idx)),
        blend4(&w, look4!(t, 7, idx)),
    ];
    // As the AVX2 kernel: for the blend `(r, rw) + eps (d, dw)`, `n2 = |(r, rw)|^2`, the unit
    // dual quaternion moves `p` to `p + k (r x (r x p + rw p) + rw d - dw r + r x d)` with
    // `k = 2 / n2`; where the blend vanished (`n2` tiny or not finite): the scaled vertex.
    let n2 = _mm512_fmadd_ps(
        rx,
        rx,
        _mm512_fmadd_ps(ry, ry, _mm512_fmadd_ps(rz, rz, _mm512_mul_ps(rw, rw))),
    );
    let ok = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(n2, _mm512_set1_ps(1e-30))
        & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(n2, _mm512_set1_ps(f32::INFINITY));
    let k = _mm512_maskz_div_ps(ok, _mm512_set1_ps(2.0), n2);
    let [px, py, pz, mat, nx, ny, nz] = load_front(s);
    let p = (
        _mm512_mul_ps(px, scale_v),
        _mm512_mul_ps(py, scale_v),
        _mm512_mul_ps(pz, scale_v),
    );
    let r3 = (rx, ry, rz);
    let rot_arm = |v: (__m512, __m512, __m512)| {
        // r x (r x v + rw v)
        let u = cross(r3, v);
        let u = (
            _mm512_fmadd_ps(rw, v.0, u.0),
            _mm512_fmadd_ps(rw, v.1, u.1),
            _mm512_fmadd_ps(rw, v.2, u.2),
        );
        cross(r3, u)
    };
    let e = rot_arm(p);
    let g = cross(r3, (dx, dy, dz));
    let bx = _mm512_add_ps(e.0, _mm512_fmadd_ps(rw, dx, _mm512_fnmadd_ps(dw, rx, g.0)));
    let by = _mm512_add_ps(e.1, _mm512_fmadd_ps(rw, dy, _mm512_fnmadd_ps(dw, ry, g.1)));
    let bz = _mm512_add_ps(e.2, _mm512_fmadd_ps(rw, dz, _mm512_fnmadd_ps(dw, rz, g.2)));
    let ox = _mm512_mask_blend_ps(ok, p.0, _mm512_fmadd_ps(k, bx, p.0));
    let oy = _mm512_mask_blend_ps(ok, p.1, _mm512_fmadd_ps(k, by, p.1));
    let oz = _mm512_mask_blend_ps(ok, p.2, _mm512_fmadd_ps(k, bz, p.2));
    // The normal: rotated only (k is 0 where the blend vanished); `normalize` falls back to
    // the input where this is not finite.
    let e = rot_arm((nx, ny, nz));
    let m = (
        _mm512_fmadd_ps(k, e.0, nx),
        _mm512_fmadd_ps(k, e.1, ny),
        _mm512_fmadd_ps(k, e.2, nz),
    );
    let (mx, my, mz) = normalize(m, (nx, ny, nz));
    store_vertices!(STREAM, s, d, [ox, oy, oz, slot_v, mx, my, mz, mat]);
}
