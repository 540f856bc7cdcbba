//! The fast CPU skinning loop against crowd-core's scalar reference, the frame-level job layout, and
//! the pool path (bake, frame blend, placement relative to the camera) on a real character.

use crowd_core::anim::{bake_all, BakeOptions, Poser, SkinMethod};
use crowd_core::frame::FrameVertex;
use crowd_core::lod::LodMesh;
use crowd_core::pool::{CharacterPool, PaletteMatrix, PoolEntry, PoolVertex};
use crowd_cpu::skin::{
    blend_dq_palette, blend_linear_palette, blend_linear_palette_portable, pose_palette,
    skin_frame, skin_frame_soa, skin_frame_stores, skin_range, skin_range_stores, skin_range_with,
    skin_reference, DqJoint, DqsTable, Kernel, Palette, PaletteScratch, Placement, SkinError,
    SkinJob, Stores,
};
use glam::{Affine3A, DVec3, Mat3, Mat4, Quat, Vec3};
use proptest::prelude::*;

fn vertex(p: [f32; 3], n: [f32; 3], j: [u16; 4], w: [f32; 4]) -> PoolVertex {
    PoolVertex {
        position: p,
        material: 7,
        normal: n,
        flags: 0,
        uv: [0.25, 0.75],
        joints: [
            j[0] as u32 | (j[1] as u32) << 16,
            j[2] as u32 | (j[3] as u32) << 16,
        ],
        weights: w,
    }
}

fn vertex_strategy(joints: u16) -> impl Strategy<Value = PoolVertex> {
    (
        prop::array::uniform3(-2.0f32..2.0),
        prop::array::uniform3(-1.0f32..1.0),
        prop::array::uniform4(0..joints),
        prop::array::uniform4(0.0f32..1.0),
        1usize..5,
    )
        .prop_map(|(p, n, j, w, count)| {
            let mut w = w;
            for x in w.iter_mut().skip(count) {
                *x = 0.0;
            }
            w[0] += 0.05;
            w.sort_by(|a, b| b.total_cmp(a));
            let s: f32 = w.iter().sum();
            let n = Vec3::from(n).normalize_or(Vec3::Y).to_array();
            vertex(p, n, j, w.map(|x| x / s))
        })
}

/// Random joint matrices: rotation, translation and (when `stretch`) non-uniform scale.
fn palette_strategy(joints: usize, stretch: bool) -> impl Strategy<Value = Vec<Mat4>> {
    proptest::collection::vec(
        (
            prop::array::uniform3(-1.0f32..1.0),
            -3.0f32..3.0,
            prop::array::uniform3(-3.0f32..3.0),
            prop::array::uniform3(0.5f32..2.0),
        ),
        joints,
    )
    .prop_map(move |js| {
        js.into_iter()
            .map(|(axis, angle, t, s)| {
                let q = Quat::from_axis_angle(Vec3::from(axis).normalize_or(Vec3::X), angle);
                let s = if stretch { Vec3::from(s) } else { Vec3::ONE };
                // Scale in a rotated frame, so that the stretch has shear in model space.
                Mat4::from_rotation_translation(q, Vec3::from(t))
                    * Mat4::from_quat(Quat::from_rotation_z(0.4))
                    * Mat4::from_scale(s)
                    * Mat4::from_quat(Quat::from_rotation_z(-0.4))
            })
            .collect()
    })
}

fn dq_palette_of(m: &[Mat4], placement: &Placement) -> (Vec<DqJoint>, Option<f32>) {
    let dqs: Vec<_> = m.iter().map(crowd_core::anim::dq::decompose).collect();
    let mut out = vec![];
    let u = blend_dq_palette(&dqs, &dqs, 0.0, placement, &mut out);
    (out, u)
}

/// The three palette kinds of one case: LBS, DQS on rigid joints (the uniform-scale fast path) and
/// DQS on stretched joints (the general path).
struct Palettes {
    lin: Vec<Affine3A>,
    dq: (Vec<DqJoint>, Option<f32>),
    stretched: (Vec<DqJoint>, Option<f32>),
}

impl Palettes {
    fn new(m: &[Mat4], stretched: &[Mat4], place: &Placement) -> Self {
        Palettes {
            lin: m.iter().map(|m| Affine3A::from_mat4(*m)).collect(),
            dq: dq_palette_of(m, place),
            stretched: dq_palette_of(stretched, place),
        }
    }

    fn all(&self) -> [Palette<'_>; 3] {
        [
            Palette::Linear(&self.lin),
            Palette::DualQuat {
                joints: &self.dq.0,
                uniform_scale: self.dq.1,
            },
            Palette::DualQuat {
                joints: &self.stretched.0,
                uniform_scale: self.stretched.1,
            },
        ]
    }
}

/// `n` frame vertices filled with `fill`, inside `buf`, starting `words` 4-byte words past a
/// 16-byte boundary: aligned for streaming stores only when `words` is 0 (a slice of 48-byte
/// vertices keeps its start's alignment, so offsets in whole vertices would not misalign it).
fn frame_at(buf: &mut Vec<u32>, n: usize, words: usize, fill: FrameVertex) -> &mut [FrameVertex] {
    let per = std::mem::size_of::<FrameVertex>() / 4;
    *buf = vec![0; n * per + 8];
    let start = (16 - buf.as_ptr() as usize % 16) % 16 / 4 + words;
    let out: &mut [FrameVertex] = bytemuck::cast_slice_mut(&mut buf[start..start + n * per]);
    out.fill(fill);
    out
}

fn check_against_reference(job: &SkinJob<'_>, tol_p: f32) -> Result<(), TestCaseError> {
    let mut out = vec![FrameVertex::default(); job.vertices.len()];
    skin_range(job.vertices, &mut out, job.palette, job.slot);
    let reference = skin_reference(job);
    for (i, (o, (p, n))) in out.iter().zip(&reference).enumerate() {
        prop_assert!(
            Vec3::from(o.position).distance(*p) <= tol_p,
            "vertex {i}: {:?} vs {p}",
            o.position
        );
        prop_assert!(
            Vec3::from(o.normal).distance(*n) <= 1e-4,
            "normal {i}: {:?} vs {n}",
            o.normal
        );
        prop_assert_eq!(o.slot, job.slot);
        prop_assert_eq!(o.material, job.vertices[i].material);
        prop_assert_eq!(o.uv, job.vertices[i].uv);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    #[test]
    fn fast_lbs_matches_reference(
        verts in proptest::collection::vec(vertex_strategy(12), 1..300),
        m in palette_strategy(12, true),
    ) {
        let pal: Vec<Affine3A> = m.iter().map(|m| Affine3A::from_mat4(*m)).collect();
        let job = SkinJob { vertices: &verts, palette: Palette::Linear(&pal), out_offset: 0, slot: 3 };
        check_against_reference(&job, 1e-5 * 8.0)?;
    }

    #[test]
    fn fast_dqs_matches_reference(
        verts in proptest::collection::vec(vertex_strategy(12), 1..300),
        m in palette_strategy(12, false),
        stretched in palette_strategy(12, true),
        scale in 0.5f32..3.0,
    ) {
        let place = Placement { rotation: Quat::from_rotation_y(0.3), scale, translation: Vec3::new(1.0, 2.0, 3.0) };
        // Rigid joints: the uniform-scale fast path.
        let (dq, u) = dq_palette_of(&m, &place);
        prop_assert_eq!(u, Some(scale));
        let job = SkinJob { vertices: &verts, palette: Palette::DualQuat { joints: &dq, uniform_scale: u }, out_offset: 0, slot: 1 };
        check_against_reference(&job, 1e-5 * 20.0)?;
        // Stretched joints: the general path.
        let (dq, u) = dq_palette_of(&stretched, &place);
        prop_assert_eq!(u, None);
        let job = SkinJob { vertices: &verts, palette: Palette::DualQuat { joints: &dq, uniform_scale: u }, out_offset: 0, slot: 1 };
        check_against_reference(&job, 1e-5 * 40.0)?;
    }

    /// Every kernel this CPU has gives the same vertices (within rounding) as the portable one, for
    /// lengths that are not multiples of the SIMD width, and the same bits for slot, material, UV.
    #[test]
    fn kernels_agree(
        verts in proptest::collection::vec(vertex_strategy(12), 1..100),
        m in palette_strategy(12, false),
        stretched in palette_strategy(12, true),
    ) {
        let place = Placement { rotation: Quat::from_rotation_y(1.0), scale: 1.7, translation: Vec3::ONE };
        let palettes = Palettes::new(&m, &stretched, &place);
        for palette in palettes.all() {
            let mut base = vec![FrameVertex::default(); verts.len()];
            skin_range_with(Kernel::Portable, &verts, &mut base, palette, 9);
            for k in Kernel::ALL.into_iter().filter(|k| k.available()) {
                let mut out = vec![FrameVertex { _pad: [7, 7], ..FrameVertex::default() }; verts.len()];
                skin_range_with(k, &verts, &mut out, palette, 9);
                for (i, (a, b)) in base.iter().zip(&out).enumerate() {
                    prop_assert!(Vec3::from(a.position).distance(Vec3::from(b.position)) <= 1e-5 * 40.0, "{k:?} {i}");
                    prop_assert!(Vec3::from(a.normal).distance(Vec3::from(b.normal)) <= 1e-5, "{k:?} {i}");
                    prop_assert_eq!((a.slot, a.material, a.uv, a._pad), (b.slot, b.material, b.uv, b._pad));
                }
            }
        }
    }

    /// Streaming (non-temporal) stores write the same bits as ordinary ones, for every kernel and
    /// palette kind, into outputs 16-byte aligned (`words` 0: streamed) and not (ordinary stores).
    #[test]
    fn streaming_stores_write_the_same_bits(
        verts in proptest::collection::vec(vertex_strategy(12), 1..100),
        m in palette_strategy(12, false),
        stretched in palette_strategy(12, true),
        words in 0usize..4,
    ) {
        let place = Placement { rotation: Quat::from_rotation_y(0.2), scale: 1.1, translation: Vec3::ONE };
        let palettes = Palettes::new(&m, &stretched, &place);
        let (mut buf_a, mut buf_b) = (vec![], vec![]);
        for palette in palettes.all() {
            for k in Kernel::ALL.into_iter().filter(|k| k.available()) {
                let a = frame_at(&mut buf_a, verts.len(), words, FrameVertex::default());
                let b = frame_at(&mut buf_b, verts.len(), words, FrameVertex { slot: 5, ..FrameVertex::default() });
                prop_assert_eq!(b.as_ptr() as usize % 16, 4 * words);
                skin_range_stores(k, Stores::Cached, &verts, a, palette, 2);
                skin_range_stores(k, Stores::Streaming, &verts, b, palette, 2);
                prop_assert_eq!(&*a, &*b, "{:?}", k);
            }
        }
    }

    /// With rigid joints and equal weights on one joint, DQS and LBS agree (both exact).
    #[test]
    fn dqs_and_lbs_agree_on_one_bone(m in palette_strategy(4, false), p in prop::array::uniform3(-2.0f32..2.0)) {
        let v = [vertex(p, [0.0, 1.0, 0.0], [2, 0, 0, 0], [1.0, 0.0, 0.0, 0.0])];
        let lin: Vec<Affine3A> = m.iter().map(|m| Affine3A::from_mat4(*m)).collect();
        let (dq, u) = dq_palette_of(&m, &Placement::IDENTITY);
        let (mut a, mut b) = ([FrameVertex::default()], [FrameVertex::default()]);
        skin_range(&v, &mut a, Palette::Linear(&lin), 0);
        skin_range(&v, &mut b, Palette::DualQuat { joints: &dq, uniform_scale: u }, 0);
        prop_assert!(Vec3::from(a[0].position).distance(Vec3::from(b[0].position)) < 1e-4);
        prop_assert!(Vec3::from(a[0].normal).distance(Vec3::from(b[0].normal)) < 1e-4);
    }
}

#[test]
fn frame_jobs_write_their_ranges_and_reject_bad_layouts() {
    let verts: Vec<PoolVertex> = (0..5000)
        .map(|i| {
            let f = i as f32 * 1e-3;
            vertex(
                [f, -f, 0.5],
                [0.0, 0.0, 1.0],
                [0, 1, 0, 0],
                [0.7, 0.3, 0.0, 0.0],
            )
        })
        .collect();
    let pal = [
        Affine3A::from_translation(Vec3::X),
        Affine3A::from_rotation_y(0.5),
    ];
    let palette = Palette::Linear(&pal);
    let jobs = [
        SkinJob {
            vertices: &verts[..10],
            palette,
            out_offset: 0,
            slot: 0,
        },
        SkinJob {
            vertices: &verts[..4500],
            palette,
            out_offset: 20,
            slot: 1,
        },
        SkinJob {
            vertices: &verts[100..110],
            palette,
            out_offset: 4520,
            slot: 2,
        },
    ];
    let sentinel = FrameVertex {
        slot: 99,
        ..FrameVertex::default()
    };
    let mut out = vec![sentinel; 4530];
    skin_frame(&jobs, &mut out).unwrap();
    assert!(out[10..20].iter().all(|v| *v == sentinel), "gaps untouched");
    for job in &jobs {
        let mut one = vec![FrameVertex::default(); job.vertices.len()];
        skin_range(job.vertices, &mut one, job.palette, job.slot);
        assert_eq!(&out[job.out_offset..job.out_offset + one.len()], &one[..]);
    }
    let (mut p, mut n) = (vec![[0.0; 3]; 4530], vec![[0.0; 3]; 4530]);
    skin_frame_soa(&jobs, &mut p, &mut n).unwrap();
    // The SoA path has no AVX-512 kernel: the same vertices within rounding (on an AVX-512 CPU
    // the frame path's blocks and padded tails round differently from the AVX2 build).
    for (k, v) in out
        .iter()
        .enumerate()
        .filter(|(k, _)| !(10..20).contains(k))
    {
        assert!(
            Vec3::from(p[k]).distance(Vec3::from(v.position)) <= 1e-5 * 8.0,
            "{k}"
        );
        assert!(
            Vec3::from(n[k]).distance(Vec3::from(v.normal)) <= 1e-5,
            "{k}"
        );
    }

    let mut streamed = vec![sentinel; 4530];
    skin_frame_stores(&jobs, &mut streamed, Stores::Streaming).unwrap();
    assert_eq!(streamed, out, "streaming stores, same frame");

    let overlap = [jobs[1], jobs[0]];
    assert_eq!(
        skin_frame(&overlap, &mut out),
        Err(SkinError::Overlap { job: 1 })
    );
    let mut short = vec![FrameVertex::default(); 100];
    assert!(matches!(
        skin_frame(&jobs, &mut short),
        Err(SkinError::OutOfRange { job: 1, .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// Palette sizes on both sides of the AVX-512 table kernels' limits (16 joints: one table
    /// register, 32: two, 64: four; past that the gather kernel and AVX2 DQS): every kernel agrees
    /// with the portable one, on vertices whose joint indices run past the palette (clamped to its
    /// last joint by every kernel), over lengths with full 16-vertex blocks and a tail.
    #[test]
    fn kernels_agree_across_palette_sizes(
        joints in prop::sample::select(vec![1usize, 5, 16, 17, 32, 33, 48, 64, 65, 70]),
        verts in proptest::collection::vec(vertex_strategy(80), 16..70),
        m in palette_strategy(70, false),
        stretched in palette_strategy(70, true),
    ) {
        let place = Placement { rotation: Quat::from_rotation_y(-0.7), scale: 0.8, translation: Vec3::ONE };
        let palettes = Palettes::new(&m[..joints], &stretched[..joints], &place);
        for palette in palettes.all() {
            let mut base = vec![FrameVertex::default(); verts.len()];
            skin_range_with(Kernel::Portable, &verts, &mut base, palette, 4);
            for k in Kernel::ALL.into_iter().filter(|k| k.available()) {
                let mut out = vec![FrameVertex::default(); verts.len()];
                skin_range_with(k, &verts, &mut out, palette, 4);
                for (i, (a, b)) in base.iter().zip(&out).enumerate() {
                    prop_assert!(Vec3::from(a.position).distance(Vec3::from(b.position)) <= 1e-5 * 40.0, "{k:?} {joints} joints, vertex {i}");
                    prop_assert!(Vec3::from(a.normal).distance(Vec3::from(b.normal)) <= 1e-5, "{k:?} {joints} joints, vertex {i}");
                    prop_assert_eq!((a.slot, a.material, a.uv, a._pad), (b.slot, b.material, b.uv, b._pad));
                }
            }
        }
    }

    /// The AVX-512 LBS table kernel does the gather kernel's arithmetic in the same order: the same
    /// bits, for palettes it takes (up to 64 joints).
    #[test]
    fn avx512_table_and_gather_kernels_give_the_same_bits(
        joints in prop::sample::select(vec![1usize, 12, 16, 17, 32, 33, 50, 64]),
        verts in proptest::collection::vec(vertex_strategy(72), 16..70),
        m in palette_strategy(64, true),
    ) {
        if !Kernel::Avx512.available() {
            return Ok(());
        }
        let lin: Vec<Affine3A> = m[..joints].iter().map(|m| Affine3A::from_mat4(*m)).collect();
        let mut a = vec![FrameVertex::default(); verts.len()];
        let mut b = vec![FrameVertex::default(); verts.len()];
        skin_range_with(Kernel::Avx512, &verts, &mut a, Palette::Linear(&lin), 1);
        skin_range_with(Kernel::Avx512Gather, &verts, &mut b, Palette::Linear(&lin), 1);
        prop_assert_eq!(a, b);
    }
}

/// One palette entry's float: ordinary values, signed zeros, large and tiny ones.
fn palette_float() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -3.0f32..3.0,
        1 => Just(-0.0f32),
        1 => Just(0.0f32),
        1 => -1e6f32..1e6,
        1 => -1e-30f32..1e-30,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// `blend_linear_palette` (four f64 lanes where the CPU has AVX2) gives the same bits as the
    /// portable glam path, for any blend weight and placement (the identity included).
    #[test]
    fn linear_palette_blend_same_bits_as_portable(
        rows in proptest::collection::vec(prop::array::uniform12(palette_float()), 2..40),
        w in prop_oneof![Just(0.0f32), Just(1.0f32), 0.0f32..1.0],
        angle in -4.0f32..4.0,
        scale in prop_oneof![Just(1.0f32), 0.01f32..100.0],
        t in prop::array::uniform3(prop_oneof![Just(0.0f32), -5000.0f32..5000.0]),
        identity in any::<bool>(),
    ) {
        let m: Vec<PaletteMatrix> = rows
            .iter()
            .map(|r| PaletteMatrix { rows: [[r[0], r[1], r[2], r[3]], [r[4], r[5], r[6], r[7]], [r[8], r[9], r[10], r[11]]] })
            .collect();
        let (a, b) = m.split_at(m.len() / 2);
        let place = if identity {
            Placement::IDENTITY
        } else {
            Placement { rotation: Quat::from_rotation_y(angle), scale, translation: Vec3::from(t) }
        };
        let (mut fast, mut portable) = (vec![], vec![]);
        blend_linear_palette(a, b, w, &place, &mut fast);
        blend_linear_palette_portable(a, b, w, &place, &mut portable);
        prop_assert_eq!(fast.len(), portable.len());
        for (j, (f, p)) in fast.iter().zip(&portable).enumerate() {
            let bits = |m: &Affine3A| m.to_cols_array().map(f32::to_bits);
            prop_assert_eq!(bits(f), bits(p), "joint {}", j);
        }
    }
}

#[test]
fn bad_joint_indices_and_empty_palettes_do_not_panic() {
    let v = [vertex(
        [1.0, 2.0, 3.0],
        [0.0, 1.0, 0.0],
        [9, 65535, 3, 0],
        [0.5, 0.3, 0.2, 0.0],
    )];
    let mut out = [FrameVertex::default()];
    skin_range(&v, &mut out, Palette::Linear(&[]), 0);
    assert_eq!(out[0].position, [1.0, 2.0, 3.0]);
    skin_range(&v, &mut out, Palette::Linear(&[Affine3A::IDENTITY]), 0);
    assert!(Vec3::from(out[0].position).distance(Vec3::new(1.0, 2.0, 3.0)) < 1e-6);
    skin_range(
        &v,
        &mut out,
        Palette::DualQuat {
            joints: &[],
            uniform_scale: None,
        },
        0,
    );
    assert_eq!(out[0].position, [1.0, 2.0, 3.0]);
}

/// The pool path on CesiumMan: at a baked frame time the blend weight is 0, so the fast loop on the
/// pool's palette must reproduce exact sampling skinned by the reference, for LBS and DQS, placed
/// 1,000 m from the origin and seen from 3 m away (camera-relative output).
#[test]
fn pool_palette_far_from_origin_matches_exact_sampling() {
    let Some(path) = crowd_core::assets::fixture_for_test("CesiumMan.glb") else {
        return;
    };
    let c = crowd_core::import::load(&path).unwrap();
    let lod = LodMesh::full_only(&c.mesh);
    let baked = bake_all(&c, &BakeOptions::default());
    let pool = CharacterPool::build(&[PoolEntry {
        character: &c,
        lod: &lod,
        baked: &baked,
    }])
    .unwrap();
    let dqs = DqsTable::new(&pool);
    let clip = pool.clips_of(0)[0];
    let verts = pool.vertices_of(0);
    let world = DVec3::new(1000.0, 0.0, -1000.0);
    let camera = world + DVec3::new(0.0, 1.5, 3.0);
    let heading = 0.7f32;
    let placement = Placement::new(world, heading, 1.0, camera);
    let mut scratch = PaletteScratch::default();
    let mut poser = Poser::new(&c.skeleton);
    let mut exact = vec![];
    let h = c.height();
    for frame in [0u32, 17, clip.frame_count / 2] {
        let t = frame as f32 / clip.rate_hz;
        poser.skinning(Some(&c.clips[0]), t, &mut exact);
        for method in [SkinMethod::Linear, SkinMethod::DualQuat] {
            pose_palette(
                &pool,
                Some(&dqs),
                &clip,
                t,
                &placement,
                method,
                &mut scratch,
            );
            let job = SkinJob {
                vertices: verts,
                palette: scratch.palette(method),
                out_offset: 0,
                slot: 5,
            };
            let mut out = vec![FrameVertex::default(); verts.len()];
            skin_frame(std::slice::from_ref(&job), &mut out).unwrap();
            // Reference: exact matrices, core per-vertex function, placed in f64.
            let dq: Vec<_> = exact.iter().map(crowd_core::anim::dq::decompose).collect();
            let mut worst = 0.0f64;
            for (i, v) in verts.iter().enumerate() {
                let j = [0, 1, 2, 3].map(|k| v.joint(k));
                let (p, _) = match method {
                    SkinMethod::Linear => crowd_core::anim::lbs_vertex(
                        &exact,
                        j,
                        v.weights,
                        v.position.into(),
                        v.normal.into(),
                    ),
                    SkinMethod::DualQuat => crowd_core::anim::dqs_vertex(
                        &dq,
                        j,
                        v.weights,
                        v.position.into(),
                        v.normal.into(),
                    ),
                };
                let rot = glam::DQuat::from_rotation_y(heading as f64);
                let expect = rot * p.as_dvec3() + (world - camera);
                worst = worst.max(Vec3::from(out[i].position).as_dvec3().distance(expect));
            }
            println!("CesiumMan frame {frame} {method:?}: worst {worst:.2e} m (height {h:.2})");
            assert!(
                worst <= 1e-5 * h as f64 + 2e-6,
                "{method:?} frame {frame}: {worst}"
            );
        }
    }
    // Mid-frame: LBS from the bake stays within the bake's measured error of exact sampling.
    let t = 7.5 / clip.rate_hz;
    poser.skinning(Some(&c.clips[0]), t, &mut exact);
    pose_palette(
        &pool,
        None,
        &clip,
        t,
        &Placement::IDENTITY,
        SkinMethod::Linear,
        &mut scratch,
    );
    let job = SkinJob {
        vertices: verts,
        palette: scratch.palette(SkinMethod::Linear),
        out_offset: 0,
        slot: 0,
    };
    let mut out = vec![FrameVertex::default(); verts.len()];
    skin_frame(std::slice::from_ref(&job), &mut out).unwrap();
    for (i, v) in verts.iter().enumerate() {
        let j = [0, 1, 2, 3].map(|k| v.joint(k));
        let (p, _) =
            crowd_core::anim::lbs_vertex(&exact, j, v.weights, v.position.into(), v.normal.into());
        assert!(Vec3::from(out[i].position).distance(p) <= clip.bake_error * 1.25 + 1e-5 * h);
    }
}

#[test]
fn linear_palette_blend_is_linear_and_placed() {
    let a = [crowd_core::pool::PaletteMatrix::from_mat4(
        &Mat4::from_translation(Vec3::X),
    )];
    let b = [crowd_core::pool::PaletteMatrix::from_mat4(
        &Mat4::from_translation(Vec3::Y * 3.0),
    )];
    let mut out = vec![];
    let place = Placement {
        rotation: Quat::IDENTITY,
        scale: 2.0,
        translation: Vec3::Z,
    };
    blend_linear_palette(&a, &b, 0.25, &place, &mut out);
    let t = Vec3::from(out[0].translation);
    assert!(t.distance(Vec3::new(1.5, 1.5, 1.0)) < 1e-6, "{t}");
    assert!(Mat3::from(out[0].matrix3).abs_diff_eq(Mat3::IDENTITY * 2.0, 1e-6));
}
