//! AVX2+FMA kernels, eight vertices at a time, chosen at run time (see `super::Kernel`).
//!
//! Layout trick: the palette is blended per vertex in array-of-structs form (one joint is 16 floats,
//! two 256-bit loads, so the four influences cost 8 loads and 8 FMAs and no gather), then the eight
//! blended matrices are transposed into structure-of-arrays registers, where the position, the
//! cofactor (inverse-transpose) normal and the normalization are plain 8-wide arithmetic. Positions,
//! normals and materials of the eight source vertices come in by gathers; the results go out through
//! 4x4 transposes straight into the 48-byte frame vertices.
//!
//! Everything here is `unsafe` because of raw pointers and `target_feature`; the safe wrappers in
//! `super` check lengths and the CPU before calling.

#![allow(unsafe_op_in_unsafe_fn)]

use super::DqJoint;
use crate::simd::transpose8;
use crowd_core::frame::FrameVertex;
use crowd_core::pool::PoolVertex;
use glam::Affine3A;
use std::arch::x86_64::*;

/// Whether the CPU has what these kernels need.
pub fn available() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// Writes x, y, z and a fourth word for eight vertices as 16-byte chunks at byte `offset` of each
/// frame vertex; with `STREAM`, by non-temporal stores (`dst` 16-byte aligned).
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn store_xyzw<const STREAM: bool>(
    dst: *mut FrameVertex,
    offset: usize,
    x: __m256,
    y: __m256,
    z: __m256,
    w: __m256,
) {
    let t0 = _mm256_unpacklo_ps(x, y);
    let t1 = _mm256_unpackhi_ps(x, y);
    let t2 = _mm256_unpacklo_ps(z, w);
    let t3 = _mm256_unpackhi_ps(z, w);
    let v04 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let v15 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let v26 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let v37 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let at = |i: usize| (dst.add(i) as *mut u8).add(offset) as *mut f32;
    let put = |p: *mut f32, v: __m128| {
        if STREAM {
            _mm_stream_ps(p, v)
        } else {
            _mm_storeu_ps(p, v)
        }
    };
    put(at(0), _mm256_castps256_ps128(v04));
    put(at(1), _mm256_castps256_ps128(v15));
    put(at(2), _mm256_castps256_ps128(v26));
    put(at(3), _mm256_castps256_ps128(v37));
    put(at(4), _mm256_extractf128_ps::<1>(v04));
    put(at(5), _mm256_extractf128_ps::<1>(v15));
    put(at(6), _mm256_extractf128_ps::<1>(v26));
    put(at(7), _mm256_extractf128_ps::<1>(v37));
}

/// The eight frame vertices from their SoA results: position and slot, normal and material, then
/// UV and zeroed padding copied from the source; with `STREAM`, by non-temporal stores.
#[inline]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn store_vertices<const STREAM: bool>(
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    (ox, oy, oz): V3,
    slot: __m256,
    (mx, my, mz): V3,
    mat: __m256,
) {
    store_xyzw::<STREAM>(dst, 0, ox, oy, oz, slot);
    store_xyzw::<STREAM>(dst, 16, mx, my, mz, mat);
    for i in 0..8 {
        let uv = _mm_loadl_epi64((src.add(i) as *const u8).add(32) as *const __m128i);
        let p = (dst.add(i) as *mut u8).add(32) as *mut __m128i;
        if STREAM {
            _mm_stream_si128(p, uv)
        } else {
            _mm_storeu_si128(p, uv)
        }
    }
}

/// `1 / |v|` scaled vector, or `fallback` where `|v|^2` is tiny or not finite.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn normalize3(
    x: __m256,
    y: __m256,
    z: __m256,
    fx: __m256,
    fy: __m256,
    fz: __m256,
) -> (__m256, __m256, __m256) {
    let l2 = _mm256_fmadd_ps(x, x, _mm256_fmadd_ps(y, y, _mm256_mul_ps(z, z)));
    // l2 in (1e-30, inf): NaN compares false, so it takes the fallback too.
    let ok = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_GT_OQ>(l2, _mm256_set1_ps(1e-30)),
        _mm256_cmp_ps::<_CMP_LT_OQ>(l2, _mm256_set1_ps(f32::INFINITY)),
    );
    let inv = _mm256_div_ps(_mm256_set1_ps(1.0), _mm256_sqrt_ps(l2));
    (
        _mm256_blendv_ps(fx, _mm256_mul_ps(x, inv), ok),
        _mm256_blendv_ps(fy, _mm256_mul_ps(y, inv), ok),
        _mm256_blendv_ps(fz, _mm256_mul_ps(z, inv), ok),
    )
}

/// Byte offsets into the palette of the four influences of eight consecutive vertices,
/// `[influence][vertex]`, each joint index clamped to `last`: unpacked and clamped 8-wide instead
/// of 32 scalar operations.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn joint_offsets(src: *const PoolVertex, last: u32, stride: u32) -> [[u32; 8]; 4] {
    let idx = _mm256_setr_epi32(0, 16, 32, 48, 64, 80, 96, 112);
    let base = src as *const i32;
    let j01 = _mm256_i32gather_epi32::<4>(base.add(10), idx);
    let j23 = _mm256_i32gather_epi32::<4>(base.add(11), idx);
    let low = _mm256_set1_epi32(0xffff);
    let lastv = _mm256_set1_epi32(last as i32);
    let stridev = _mm256_set1_epi32(stride as i32);
    let off = |j: __m256i| _mm256_mullo_epi32(_mm256_min_epu32(j, lastv), stridev);
    let mut out = [[0u32; 8]; 4];
    let js = [
        _mm256_and_si256(j01, low),
        _mm256_srli_epi32::<16>(j01),
        _mm256_and_si256(j23, low),
        _mm256_srli_epi32::<16>(j23),
    ];
    for (o, j) in out.iter_mut().zip(js) {
        _mm256_storeu_si256(o.as_mut_ptr() as *mut __m256i, off(j));
    }
    out
}

/// Offset `k` of vertex `i`, read back from memory: a volatile load keeps LLVM from turning the
/// reads into lane extracts (two vector-port uops each, where a load is free on a load port).
/// `N` vertices a step: 8 here, 16 in the AVX-512 kernel.
#[inline(always)]
pub(super) fn offset<const N: usize>(offs: &[[u32; N]; 4], k: usize, i: usize) -> usize {
    // SAFETY: a plain read of an initialized local array element.
    unsafe { std::ptr::read_volatile(&offs[k][i]) as usize }
}

/// Position, material and normal of eight consecutive vertices (the first 32 bytes of each),
/// `[px, py, pz, material, nx, ny, nz]`: eight loads and a transpose (cheaper than seven gathers,
/// which would load every float separately).
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn load_front(src: *const PoolVertex) -> [__m256; 7] {
    let r: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(src.add(i) as *const f32));
    let [px, py, pz, mat, nx, ny, nz, _] = transpose8(r);
    [px, py, pz, mat, nx, ny, nz]
}

type V3 = (__m256, __m256, __m256);

/// `a x b`, eight at a time.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn cross(ax: __m256, ay: __m256, az: __m256, bx: __m256, by: __m256, bz: __m256) -> V3 {
    (
        _mm256_fmsub_ps(ay, bz, _mm256_mul_ps(az, by)),
        _mm256_fmsub_ps(az, bx, _mm256_mul_ps(ax, bz)),
        _mm256_fmsub_ps(ax, by, _mm256_mul_ps(ay, bx)),
    )
}

/// Linear blend skinning of `n` vertices, `n` a multiple of 8.
///
/// # Safety
/// AVX2 and FMA must be available; `src` and `dst` must hold `n` vertices; `pal` must hold
/// `last + 1` matrices; with `STREAM` (non-temporal stores), `dst` must be 16-byte aligned.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn lbs<const STREAM: bool>(
    pal: *const Affine3A,
    last: u32,
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let slot_v = _mm256_castsi256_ps(_mm256_set1_epi32(slot as i32));
    let sign_bit = _mm256_set1_ps(-0.0);
    let mut base = 0;
    while base + 8 <= n {
        let s = src.add(base);
        let d = dst.add(base);
        let mut lo = [_mm256_setzero_ps(); 8];
        let mut hi = [_mm256_setzero_ps(); 8];
        let offs = joint_offsets(s, last, std::mem::size_of::<Affine3A>() as u32);
        let pal_bytes = pal as *const u8;
        for i in 0..8 {
            let v = &*s.add(i);
            let [p0, p1, p2, p3] =
                [0, 1, 2, 3].map(|k| pal_bytes.add(offset(&offs, k, i)) as *const f32);
            let w = v.weights;
            let (w0, w1, w2, w3) = (
                _mm256_set1_ps(w[0]),
                _mm256_set1_ps(w[1]),
                _mm256_set1_ps(w[2]),
                _mm256_set1_ps(w[3]),
            );
            let mut a = _mm256_mul_ps(w0, _mm256_loadu_ps(p0));
            let mut b = _mm256_mul_ps(w0, _mm256_loadu_ps(p0.add(8)));
            a = _mm256_fmadd_ps(w1, _mm256_loadu_ps(p1), a);
            b = _mm256_fmadd_ps(w1, _mm256_loadu_ps(p1.add(8)), b);
            a = _mm256_fmadd_ps(w2, _mm256_loadu_ps(p2), a);
            b = _mm256_fmadd_ps(w2, _mm256_loadu_ps(p2.add(8)), b);
            a = _mm256_fmadd_ps(w3, _mm256_loadu_ps(p3), a);
            b = _mm256_fmadd_ps(w3, _mm256_loadu_ps(p3.add(8)), b);
            lo[i] = a;
            hi[i] = b;
        }
        // Columns of the blended matrices: c0, c1 from `lo`, c2 and t from `hi` (w lanes: padding).
        let [c0x, c0y, c0z, _, c1x, c1y, c1z, _] = transpose8(lo);
        let [c2x, c2y, c2z, _, tx, ty, tz, _] = transpose8(hi);
        let [px, py, pz, mat, nx, ny, nz] = load_front(s);
        // Position: c0 px + c1 py + c2 pz + t.
        let ox = _mm256_fmadd_ps(
            c0x,
            px,
            _mm256_fmadd_ps(c1x, py, _mm256_fmadd_ps(c2x, pz, tx)),
        );
        let oy = _mm256_fmadd_ps(
            c0y,
            px,
            _mm256_fmadd_ps(c1y, py, _mm256_fmadd_ps(c2y, pz, ty)),
        );
        let oz = _mm256_fmadd_ps(
            c0z,
            px,
            _mm256_fmadd_ps(c1z, py, _mm256_fmadd_ps(c2z, pz, tz)),
        );
        // Cofactor columns k0 = c1 x c2, k1 = c2 x c0, k2 = c0 x c1.
        let (k0x, k0y, k0z) = cross(c1x, c1y, c1z, c2x, c2y, c2z);
        let (k1x, k1y, k1z) = cross(c2x, c2y, c2z, c0x, c0y, c0z);
        let (k2x, k2y, k2z) = cross(c0x, c0y, c0z, c1x, c1y, c1z);
        let mx = _mm256_fmadd_ps(k0x, nx, _mm256_fmadd_ps(k1x, ny, _mm256_mul_ps(k2x, nz)));
        let my = _mm256_fmadd_ps(k0y, nx, _mm256_fmadd_ps(k1y, ny, _mm256_mul_ps(k2y, nz)));
        let mz = _mm256_fmadd_ps(k0z, nx, _mm256_fmadd_ps(k1z, ny, _mm256_mul_ps(k2z, nz)));
        // sign(det) with det = c0 . k0: flip where negative (a mirroring blend).
        let det = _mm256_fmadd_ps(c0x, k0x, _mm256_fmadd_ps(c0y, k0y, _mm256_mul_ps(c0z, k0z)));
        let flip = _mm256_and_ps(det, sign_bit);
        let (mx, my, mz) = (
            _mm256_xor_ps(mx, flip),
            _mm256_xor_ps(my, flip),
            _mm256_xor_ps(mz, flip),
        );
        let (mx, my, mz) = normalize3(mx, my, mz, nx, ny, nz);
        store_vertices::<STREAM>(s, d, (ox, oy, oz), slot_v, (mx, my, mz), mat);
        base += 8;
    }
    if STREAM {
        // Non-temporal stores are weakly ordered: fence them before anyone reads the output.
        _mm_sfence();
    }
}

/// Dual-quaternion skinning of `n` vertices (`n` a multiple of 8) with a palette whose stretches
/// are all `scale * I` (the uniform fast path).
///
/// # Safety
/// As [`lbs`].
#[target_feature(enable = "avx2,fma")]
pub unsafe fn dqs_uniform<const STREAM: bool>(
    pal: *const DqJoint,
    last: u32,
    scale: f32,
    src: *const PoolVertex,
    dst: *mut FrameVertex,
    n: usize,
    slot: u32,
) {
    let slot_v = _mm256_castsi256_ps(_mm256_set1_epi32(slot as i32));
    let scale_v = _mm256_set1_ps(scale);
    let two = _mm256_set1_ps(2.0);
    let mut base = 0;
    while base + 8 <= n {
        let s = src.add(base);
        let d = dst.add(base);
        let mut q = [_mm256_setzero_ps(); 8];
        let offs = joint_offsets(s, last, std::mem::size_of::<DqJoint>() as u32);
        let pal_bytes = pal as *const u8;
        let sign_mask = _mm_castsi128_ps(_mm_setr_epi32(0, i32::MIN, i32::MIN, i32::MIN));
        for (i, qi) in q.iter_mut().enumerate() {
            let v = s.add(i);
            let [p0, p1, p2, p3] =
                [0, 1, 2, 3].map(|k| pal_bytes.add(offset(&offs, k, i)) as *const f32);
            // Antipodality against the first influence's rotation, branch-free (the signs are
            // data, a branch would mispredict): the three dots by three horizontal adds,
            // `[d1, d1, d2, d3]`, whose sign bits (lane 0 masked off) flip the weights.
            let r0 = _mm_loadu_ps(p0);
            let m1 = _mm_mul_ps(r0, _mm_loadu_ps(p1));
            let m2 = _mm_mul_ps(r0, _mm_loadu_ps(p2));
            let m3 = _mm_mul_ps(r0, _mm_loadu_ps(p3));
            let dots = _mm_hadd_ps(_mm_hadd_ps(m1, m1), _mm_hadd_ps(m2, m3));
            let w = _mm_loadu_ps((v as *const u8).add(48) as *const f32);
            let w = _mm_xor_ps(w, _mm_and_ps(dots, sign_mask));
            // Broadcast each weight from memory (load-port uops, no shuffles).
            let mut ws = [0f32; 4];
            _mm_storeu_ps(ws.as_mut_ptr(), w);
            let wk = |k: usize| _mm256_broadcast_ss(&ws[k]);
            let mut a = _mm256_mul_ps(wk(0), _mm256_loadu_ps(p0));
            a = _mm256_fmadd_ps(wk(1), _mm256_loadu_ps(p1), a);
            a = _mm256_fmadd_ps(wk(2), _mm256_loadu_ps(p2), a);
            a = _mm256_fmadd_ps(wk(3), _mm256_loadu_ps(p3), a);
            *qi = a;
        }
        let [rx, ry, rz, rw, dx, dy, dz, dw] = transpose8(q);
        // Kavan's formulas with the blend left unnormalized: for `(r, rw) + eps (d, dw)` with
        // `|(r, rw)|^2 = n2`, the unit dual quaternion's rotation of `v` is
        // `v + k r x (r x v + rw v)` and its translation `k (rw d - dw r + r x d)`, `k = 2 / n2`:
        // one division, no square root, no scaling of the eight components. (Making the dual part
        // orthogonal to the real one, as the reference's normalization does, leaves the
        // translation unchanged.) Where the blend vanished (`n2` tiny or not finite): the scaled
        // vertex, as the reference's identity.
        let n2 = _mm256_fmadd_ps(
            rx,
            rx,
            _mm256_fmadd_ps(ry, ry, _mm256_fmadd_ps(rz, rz, _mm256_mul_ps(rw, rw))),
        );
        let ok = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(n2, _mm256_set1_ps(1e-30)),
            _mm256_cmp_ps::<_CMP_LT_OQ>(n2, _mm256_set1_ps(f32::INFINITY)),
        );
        let k = _mm256_and_ps(ok, _mm256_div_ps(two, n2));
        let [px, py, pz, mat, nx, ny, nz] = load_front(s);
        let (px, py, pz) = (
            _mm256_mul_ps(px, scale_v),
            _mm256_mul_ps(py, scale_v),
            _mm256_mul_ps(pz, scale_v),
        );
        // r x (r x p + rw p) + (rw d - dw r + r x d)
        let (ux, uy, uz) = cross(rx, ry, rz, px, py, pz);
        let (ux, uy, uz) = (
            _mm256_fmadd_ps(rw, px, ux),
            _mm256_fmadd_ps(rw, py, uy),
            _mm256_fmadd_ps(rw, pz, uz),
        );
        let (ex, ey, ez) = cross(rx, ry, rz, ux, uy, uz);
        let (gx, gy, gz) = cross(rx, ry, rz, dx, dy, dz);
        let bx = _mm256_add_ps(ex, _mm256_fmadd_ps(rw, dx, _mm256_fnmadd_ps(dw, rx, gx)));
        let by = _mm256_add_ps(ey, _mm256_fmadd_ps(rw, dy, _mm256_fnmadd_ps(dw, ry, gy)));
        let bz = _mm256_add_ps(ez, _mm256_fmadd_ps(rw, dz, _mm256_fnmadd_ps(dw, rz, gz)));
        let ox = _mm256_blendv_ps(px, _mm256_fmadd_ps(k, bx, px), ok);
        let oy = _mm256_blendv_ps(py, _mm256_fmadd_ps(k, by, py), ok);
        let oz = _mm256_blendv_ps(pz, _mm256_fmadd_ps(k, bz, pz), ok);
        // The normal: rotated only; `normalize3` falls back to the input where this is not finite.
        let (ux, uy, uz) = cross(rx, ry, rz, nx, ny, nz);
        let (ux, uy, uz) = (
            _mm256_fmadd_ps(rw, nx, ux),
            _mm256_fmadd_ps(rw, ny, uy),
            _mm256_fmadd_ps(rw, nz, uz),
        );
        let (ex, ey, ez) = cross(rx, ry, rz, ux, uy, uz);
        let (mx, my, mz) = (
            _mm256_fmadd_ps(k, ex, nx),
            _mm256_fmadd_ps(k, ey, ny),
            _mm256_fmadd_ps(k, ez, nz),
        );
        let (mx, my, mz) = normalize3(mx, my, mz, nx, ny, nz);
        store_vertices::<STREAM>(s, d, (ox, oy, oz), slot_v, (mx, my, mz), mat);
        base += 8;
    }
    if STREAM {
        // Non-temporal stores are weakly ordered: fence them before anyone reads the output.
        _mm_sfence();
    }
}
