//! [`super::blend_linear_palette`] with AVX (four `f64` lanes), chosen at run time: the same
//! operations in the same order as the portable path ([`super::blend_linear_palette_portable`],
//! glam's scalar `f64` `DAffine3` product), so the same bits, joint by joint.
//!
//! The trick: the pool stores each matrix as three rows `[m_i0, m_i1, m_i2, t_i]`, and the
//! placement's product `P * D` is, row by row, `row_i = P_i0 d_0 + P_i1 d_1 + P_i2 d_2` (plus the
//! placement's translation in the last lane), where glam forms column `k` as `(P_x D_0k + P_y D_1k) +
//! P_z D_2k` and the translation as `((P_x t_0 + P_y t_1) + P_z t_2) + P_t`: element for element the
//! same products and sums in the same order. So each joint is three `f64x4` rows, nine
//! multiplies and nine adds, instead of glam's 36 scalar multiplies and 30 adds, and one 4x4
//! transpose at the end into `Affine3A`'s columns. No FMA: an FMA rounds once where glam rounds
//! twice. The translation is added as `[-0, -0, -0, P_t]`: `x + (-0.0)` is `x` for every `x`,
//! `-0.0` included (`+0.0` would turn a `-0.0` entry into `+0.0`).

#![allow(unsafe_op_in_unsafe_fn)]

use crowd_core::pool::PaletteMatrix;
use glam::{Affine3A, DAffine3, Mat3A, Vec3A};
use std::arch::x86_64::*;

/// Whether the CPU has what this needs (AVX; the AVX2 test keeps one feature check for all).
pub fn available() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// Rows `[r0, r1, r2]` (each `[x, y, z, t]`) as the columns of an `Affine3A`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn rows_to_affine(r0: __m128, r1: __m128, r2: __m128) -> Affine3A {
    let zero = _mm_setzero_ps();
    let t0 = _mm_unpacklo_ps(r0, r1);
    let t1 = _mm_unpackhi_ps(r0, r1);
    let t2 = _mm_unpacklo_ps(r2, zero);
    let t3 = _mm_unpackhi_ps(r2, zero);
    Affine3A {
        matrix3: Mat3A::from_cols(
            Vec3A::from(_mm_movelh_ps(t0, t2)),
            Vec3A::from(_mm_movehl_ps(t2, t0)),
            Vec3A::from(_mm_movelh_ps(t1, t3)),
        ),
        translation: Vec3A::from(_mm_movehl_ps(t3, t1)),
    }
}

/// `placement * ((1 - w) a + w b)` joint by joint into `out` (cleared first); `placement` `None`:
/// the identity (the blend alone).
///
/// # Safety
/// The CPU must have AVX2 ([`available`]).
#[target_feature(enable = "avx2")]
pub unsafe fn blend_linear_palette(
    a: &[PaletteMatrix],
    b: &[PaletteMatrix],
    w: f32,
    placement: Option<&DAffine3>,
    out: &mut Vec<Affine3A>,
) {
    out.clear();
    let n = a.len().min(b.len());
    out.reserve(n);
    let (wa, wb) = (_mm_set1_ps(1.0 - w), _mm_set1_ps(w));
    // Plain loops, no closures or iterator adaptors: LLVM kept one of those out of line.
    // P_ik broadcast (column k of the placement, element i), and the last lane's translation.
    let (pk, pt) = match placement {
        Some(p) => {
            let cols = [p.matrix3.x_axis, p.matrix3.y_axis, p.matrix3.z_axis];
            let mut pk = [[_mm256_setzero_pd(); 3]; 3];
            let mut pt = [_mm256_setzero_pd(); 3];
            for i in 0..3 {
                for k in 0..3 {
                    pk[i][k] = _mm256_set1_pd(cols[k][i]);
                }
                pt[i] = _mm256_setr_pd(-0.0, -0.0, -0.0, p.translation[i]);
            }
            (pk, pt)
        }
        None => ([[_mm256_setzero_pd(); 3]; 3], [_mm256_setzero_pd(); 3]),
    };
    for j in 0..n {
        let (a, b) = (&a[j].rows, &b[j].rows);
        // Row i of the blend: (1 - w) a_i + w b_i, as glam's `Mat3A * f32 + Mat3A * f32`.
        let mut r = [_mm_setzero_ps(); 3];
        for i in 0..3 {
            r[i] = _mm_add_ps(
                _mm_mul_ps(_mm_loadu_ps(a[i].as_ptr()), wa),
                _mm_mul_ps(_mm_loadu_ps(b[i].as_ptr()), wb),
            );
        }
        if placement.is_some() {
            let d = [
                _mm256_cvtps_pd(r[0]),
                _mm256_cvtps_pd(r[1]),
                _mm256_cvtps_pd(r[2]),
            ];
            for i in 0..3 {
                let s = _mm256_add_pd(_mm256_mul_pd(pk[i][0], d[0]), _mm256_mul_pd(pk[i][1], d[1]));
                let s = _mm256_add_pd(s, _mm256_mul_pd(pk[i][2], d[2]));
                r[i] = _mm256_cvtpd_ps(_mm256_add_pd(s, pt[i]));
            }
        }
        out.push(rows_to_affine(r[0], r[1], r[2]));
    }
}
