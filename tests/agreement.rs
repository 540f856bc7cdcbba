//! Cross-validation of the backends (issue 8): random scenes drawn by the CPU frame, the
//! independent reference of `crowd::validate::reference` and, where an adapter exists, the GPU
//! frame; every pair compared by `crowd::validate::compare` (DESIGN.md "Agreement between the
//! backends"). GPU comparisons skip loudly without an adapter and fail under CROWD_REQUIRE_GPU=1.
//!
//! Tolerances (crowd::validate::compare and ::depth say why):
//! - depth: 1e-5 plus the position tolerance carried through the projection, `d'(z) * (1e-5 h +
//!   ulps)` (`d'(z) = f n / ((f - n) z^2)`, large next to the near plane), plus the surface's depth
//!   gradient per pixel times its vertices' screen motion and one 1/256-pixel snapping step;
//! - images: at least 99.5% of the character pixels agree, and never fewer than all but 2; pixels
//!   that the tolerated positions cannot decide are exempt and counted (the surface moves half a
//!   pixel or more; the depth buffer cannot separate surfaces 1% of a height apart (z-fighting far
//!   away); a character meeting the ground within the two grounds' own depth disagreement);
//! - a GPU frame clamped to its capacities is compared on the prefix it drew, its overflow count
//!   checked, and counted ("with a frame clamped").
//!
//! Cases: each property runs a fixed number of cases (`CASES_*`: 48 random crowds of 0-3,000
//! instances with images, 4 crowds of 5,000-20,000 or 100,000 without, 16 fixture crowds with
//! images), once CPU-vs-reference and once GPU-vs-CPU: 136 random frames, plus the tests below. It
//! prints the near ties it exempted against the decisions taken (the suite asserts under 0.1%)
//! and the image pixels exempted. Measured on the shared 2-core box (load ~5, lavapipe, dev
//! profile): `cargo test --test agreement` 90 s of tests, 2m07 with the build.
//!
//! Bugs planted on purpose (one at a time, never committed) and what caught them:
//! - crowd-core cull / CPU side (session 1): collapse walk off-by-one, one plane's sign, transposed
//!   skinning matrix, skipped normal normalization: all caught by the cpu/reference properties;
//! - shaders/cull.wgsl, right plane's sign flipped: all three gpu/cpu properties and
//!   `a_clamped_gpu_frame_is_reported_and_its_prefix_compared` (culled set);
//! - shaders/generate.wgsl, collapse walk `i > n` instead of `i >= n`: the three gpu/cpu
//!   properties (indices; images on the fixtures);
//! - shaders/skin.wgsl, LBS palette matrix transposed (palette_affine): all three gpu/cpu
//!   properties and the clamped-frame test (positions up to 1.1 heights off, normals);
//! - shaders/skin.wgsl, LBS normal not normalized (skin_lbs): all three gpu/cpu properties and
//!   the clamped-frame test (normals up to 3 off).
//!
//! Each plant was caught by every GPU property within its 4-48 cases, so the case counts are
//! enough for these bugs; the run under a plant takes 1.5-6.5 minutes (shrinking big crowds).

use crowd::validate::compare::names;
use crowd::validate::gpu::gpu_backend;
use crowd::validate::reference::{candidates, Reference};
use crowd::validate::{cpu::Cpu, run_pair, Backend, FrameRequest, Report, Tolerances};
use crowd_core::anim::SkinMethod;
use crowd_core::cull::Frustum;
use crowd_core::frame::InstanceRecord;
use crowd_core::policy::PolicySpec;
use crowd_core::pool::CharacterPool;
use crowd_core::procedural::ProceduralKind;
use crowd_core::scene::rng::SplitMix64;
use crowd_core::scene::Camera;
use crowd_core::Character;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use glam::Vec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::sync::{Mutex, OnceLock};

/// Cases of the main property (small and medium crowds, images on). The GPU half costs about
/// 0.5 s a case on lavapipe; the whole file stays well under CI's 10 minutes.
const CASES_MAIN: u32 = 48;
/// Cases of the crowd-size property (up to 100,000 instances, no images).
const CASES_BIG: u32 = 4;
/// Cases over the real characters.
const CASES_FIXTURES: u32 = 16;

/// Procedural characters at crowd detail (the LOD builder runs in the dev profile).
fn procedural() -> &'static CharacterPool {
    static POOL: OnceLock<CharacterPool> = OnceLock::new();
    POOL.get_or_init(|| {
        let chars: Vec<Character> = ProceduralKind::ALL
            .iter()
            .map(|&k| crowd_core::procedural::generate(k, 800).expect("procedural character"))
            .collect();
        prepare_pool(&chars, &PrepareOptions::default())
            .expect("pool")
            .0
    })
}

/// The shared fixtures that are characters (the bunny left out: 69k triangles is too slow to
/// simplify in the dev profile for a test), or `None` when the folder is missing (skipped loudly
/// by `fixture_for_test`, a failure under CI).
fn fixtures() -> Option<&'static CharacterPool> {
    static POOL: OnceLock<Option<CharacterPool>> = OnceLock::new();
    POOL.get_or_init(|| {
        let names = [
            "CesiumMan.glb",
            "Fox.glb",
            "RiggedFigure.glb",
            "SimpleSkin.gltf",
            "greenman.glb",
            "BoxAnimated.glb",
            "spot.obj",
        ];
        let mut chars = Vec::new();
        for n in names {
            let p = crowd_core::assets::fixture_for_test(n)?;
            chars.push(crowd_core::import::load(&p).unwrap_or_else(|e| panic!("{n}: {e}")));
        }
        Some(
            prepare_pool(&chars, &PrepareOptions::default())
                .expect("pool")
                .0,
        )
    })
    .as_ref()
}

/// Near ties, decisions and comparisons over the whole suite.
static TIES: Mutex<(u64, u64, u64)> = Mutex::new((0, 0, 0));
/// Comparisons in which a backend clamped the frame to its capacities (compared on the prefix
/// it drew, with its overflow count checked; no images).
static CLAMPED: Mutex<u64> = Mutex::new(0);
/// Image pixels (colour and depth checks together): exempt as undecided by the tolerated
/// positions, disagreeing within the allowance, compared.
static PIXELS: Mutex<(u64, u64, u64)> = Mutex::new((0, 0, 0));

fn gpu_for(pool: &CharacterPool) -> Option<Box<dyn Backend>> {
    match gpu_backend(pool).expect("gpu set-up") {
        Ok(g) => Some(g),
        Err(why) => {
            if std::env::var("CROWD_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("CROWD_REQUIRE_GPU=1 but no GPU backend: {}", why.0);
            }
            static ONCE: OnceLock<()> = OnceLock::new();
            ONCE.get_or_init(|| eprintln!("SKIPPED (GPU half): {}", why.0));
            None
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum CameraMode {
    /// Among the instances, at eye height.
    InsideCrowd,
    /// Inside the bounding sphere of one instance.
    InsideSphere,
    /// Looking so that a frustum side plane runs along a row of instances.
    AlongPlane,
    /// Outside the crowd looking at it.
    Overview,
}

#[derive(Clone, Debug)]
struct Case {
    seed: u64,
    count: usize,
    /// Half side of the square the crowd stands in.
    spread: f32,
    /// Offset of the whole crowd from the origin (far: up to 1e4 m).
    offset: Vec3,
    camera: CameraMode,
    fov_deg: f32,
    width: u32,
    height: u32,
    time: f32,
    policy: PolicySpec,
    /// The frame's vertex budget.
    budget: Option<Budget>,
    method: SkinMethod,
    image: bool,
}

/// A frame vertex budget.
#[derive(Clone, Copy, Debug)]
enum Budget {
    /// This fraction of the visible instances' count (below 1: fewer vertices than visible
    /// instances, so every policy is squeezed to its coarsest levels).
    PerVisible(f32),
    /// This many vertices (the big crowds: a budget that fits the GPU's frame buffers).
    Vertices(u64),
}

fn policy() -> impl Strategy<Value = PolicySpec> {
    prop_oneof![
        (0.0f32..8.0).prop_map(|pixels| PolicySpec::Screen { pixels }),
        (1u64..400_000, 1.05f32..4.0).prop_map(|(n, alpha)| PolicySpec::Paper { n, alpha }),
        (0.0f32..=1.0).prop_map(|ratio| PolicySpec::Fixed { ratio }),
        Just(PolicySpec::Full),
    ]
}

fn fov() -> impl Strategy<Value = f32> {
    prop_oneof![1 => 0.01f32..1.0, 4 => 20.0f32..100.0, 1 => 150.0f32..179.0]
}

fn small_budget() -> impl Strategy<Value = Option<Budget>> {
    prop_oneof![2 => Just(None), 1 => (0.05f32..3.0).prop_map(|f| Some(Budget::PerVisible(f)))]
}

/// Budgets of the big crowds: mostly ones a GPU's frame buffers hold (up to 2 M vertices, 96 MB),
/// some below the visible count, and one case in six with none, which at 100,000 instances and a
/// detailed policy is more than lavapipe's 2 GiB buffers hold: the GPU then clamps the frame by
/// design, and the comparison checks the prefix it drew and its overflow count (counted, printed).
fn big_budget() -> impl Strategy<Value = Option<Budget>> {
    prop_oneof![
        1 => Just(None),
        1 => (0.05f32..3.0).prop_map(|f| Some(Budget::PerVisible(f))),
        4 => (50_000u64..2_000_000).prop_map(|v| Some(Budget::Vertices(v))),
    ]
}

fn case(
    counts: impl Strategy<Value = usize>,
    budgets: impl Strategy<Value = Option<Budget>>,
    image: bool,
) -> impl Strategy<Value = Case> {
    (
        any::<u64>(),
        counts,
        prop_oneof![2 => 2.0f32..60.0, 1 => 60.0f32..2000.0],
        prop_oneof![2 => Just(Vec3::ZERO), 1 => (-1e4f32..1e4, -1e4f32..1e4).prop_map(|(x, z)| Vec3::new(x, 0.0, z))],
        prop_oneof![
            Just(CameraMode::InsideCrowd),
            Just(CameraMode::InsideSphere),
            Just(CameraMode::AlongPlane),
            Just(CameraMode::Overview)
        ],
        fov(),
        (16u32..160, 16u32..120),
        0.0f32..100.0,
        policy(),
        budgets,
        prop_oneof![Just(SkinMethod::Linear), Just(SkinMethod::DualQuat)],
    )
        .prop_map(
            move |(seed, count, spread, offset, camera, fov_deg, (width, height), time, policy, budget, method)| Case {
                seed,
                count,
                spread,
                offset,
                camera,
                fov_deg,
                width,
                height,
                time,
                policy,
                budget,
                method,
                image,
            },
        )
}

/// The instances and camera of a case: random positions in the square, headings, scales, clips,
/// time offsets, speeds and tints from the seed.
fn scene(pool: &CharacterPool, c: &Case) -> (Vec<InstanceRecord>, Camera) {
    let mut rng = SplitMix64::new(c.seed);
    let chars = pool.characters.len();
    let mut inst: Vec<InstanceRecord> = (0..c.count)
        .map(|_| {
            let ch = rng.below(chars);
            let clips = pool.characters[ch].clip_count.max(1) as usize;
            let x = rng.range(-c.spread, c.spread);
            let z = rng.range(-c.spread, c.spread);
            InstanceRecord {
                position: (c.offset + Vec3::new(x, 0.0, z)).to_array(),
                heading: rng.range(-std::f32::consts::PI, std::f32::consts::PI),
                scale: rng.range(0.5, 2.0),
                character: ch as u32,
                clip: rng.below(clips) as u32,
                time_offset: rng.range(0.0, 10.0),
                speed: rng.range(0.5, 1.5),
                walk_speed: if rng.below(2) == 0 {
                    0.0
                } else {
                    rng.range(0.0, 1.5)
                },
                _pad: [0.0; 2],
                tint: [
                    rng.range(0.3, 1.0),
                    rng.range(0.3, 1.0),
                    rng.range(0.3, 1.0),
                    1.0,
                ],
            }
        })
        .collect();
    let height = pool
        .characters
        .iter()
        .map(|r| r.height)
        .fold(1.0f32, f32::max);
    let mut cam = Camera {
        fov_y: c.fov_deg.to_radians(),
        near: 0.05,
        far: 4.0 * c.spread + 200.0 * height,
        width: c.width,
        height: c.height,
        ..Camera::default()
    };
    let centre = c.offset + Vec3::new(0.0, 1.0, 0.0);
    match c.camera {
        CameraMode::InsideCrowd => {
            cam.position = centre + Vec3::new(rng.range(-1.0, 1.0), 0.7, rng.range(-1.0, 1.0));
            cam.target = cam.position + Vec3::new(rng.range(-1.0, 1.0), -0.1, rng.range(-1.0, 1.0));
        }
        CameraMode::InsideSphere => {
            let p = inst.first().map_or(c.offset, |i| Vec3::from(i.position));
            cam.position = p + Vec3::new(0.05, 0.5 * height.min(2.0), 0.05);
            cam.target = cam.position + Vec3::new(rng.range(-1.0, 1.0), 0.0, 1.0);
        }
        CameraMode::Overview => {
            let d = 1.5 * c.spread + 5.0;
            cam.position = centre + Vec3::new(-d, 0.4 * d, -d);
            cam.target = centre;
        }
        CameraMode::AlongPlane => {
            cam.position = centre + Vec3::new(-c.spread - 2.0, 0.5, 0.0);
            cam.target = centre;
            // Put a row of instances on the left plane, each sphere touching it from outside.
            let frustum = Frustum::from_view_proj(&cam.view_proj_relative());
            let plane = frustum.planes[0];
            let n = plane.truncate();
            let along = n.cross(Vec3::Y).normalize_or(Vec3::X);
            let row = inst.len().min(64);
            for (k, i) in inst.iter_mut().take(row).enumerate() {
                let Some(clip) = crowd::validate::reference::clip_of(pool, i) else {
                    continue;
                };
                i.walk_speed = 0.0;
                i.heading = 0.0;
                let r = clip.bounds[3] * i.scale;
                let local = Vec3::from_slice(&clip.bounds[..3]) * i.scale;
                // A point of the plane (relative to the eye), then the centre pushed out by r.
                let on_plane = -n * plane.w + along * (2.0 + k as f32 * 1.5);
                let centre_rel = on_plane - n * r;
                let origin = centre_rel - local + cam.position;
                i.position = origin.to_array();
            }
        }
    }
    (inst, cam)
}

fn record(r: &Report) {
    let mut t = TIES.lock().unwrap();
    t.0 += r.near_ties;
    t.1 += r.decisions;
    t.2 += 1;
    if !r.clamped.is_empty() {
        *CLAMPED.lock().unwrap() += 1;
    }
    let mut px = PIXELS.lock().unwrap();
    for q in &r.quantities {
        if q.name == names::COLOR || q.name == names::DEPTH {
            px.0 += q.exempt;
            px.1 += q.compared - q.agree - q.exempt;
            px.2 += q.compared;
        }
    }
}

/// The backends of one property, made once and reused from case to case (as an app reuses its
/// renderer; the GPU's set-up is the slow part).
struct Backends {
    reference: Reference,
    cpu: Cpu,
    gpu: Option<Box<dyn Backend>>,
    /// Which pair the property compares.
    pair: Pair,
}

/// The pair a property compares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pair {
    /// The CPU frame against the independent reference (no GPU needed).
    CpuReference,
    /// The GPU frame against the CPU frame (skips loudly without an adapter).
    GpuCpu,
}

/// The frame request of case `c` over `instances` seen by `camera`, with the frame budget
/// `budget` (vertices) that its [`Budget`] gives.
fn request_for<'a>(
    c: &Case,
    instances: &'a [InstanceRecord],
    camera: Camera,
    budget: Option<u64>,
) -> FrameRequest<'a> {
    FrameRequest {
        instances,
        camera,
        time: c.time,
        policy: c.policy,
        budget,
        method: c.method,
        image: c.image,
    }
}

/// Runs one case through every pair; the reports of the failing pairs as an error.
fn check(pool: &CharacterPool, b: &mut Backends, c: &Case) -> Result<(), TestCaseError> {
    let (instances, camera) = scene(pool, c);
    let visible = candidates(pool, &instances, &camera, c.time)
        .map_err(|e| TestCaseError::fail(e.to_string()))?
        .len();
    let budget = c.budget.map(|b| match b {
        Budget::PerVisible(f) => ((visible as f32 * f) as u64).max(1),
        Budget::Vertices(v) => v,
    });
    let request = request_for(c, &instances, camera, budget);
    let tol = Tolerances::default();
    if b.pair == Pair::CpuReference {
        let r = run_pair(pool, &request, &mut b.reference, &mut b.cpu, &tol)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        record(&r);
        prop_assert!(r.ok, "cpu vs reference, {c:?}\n{r}");
    }
    if let Some(g) = b.gpu.as_mut() {
        let r = run_pair(pool, &request, &mut b.cpu, g.as_mut(), &tol)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        record(&r);
        prop_assert!(r.ok, "gpu vs cpu, {c:?}\n{r}");
    }
    Ok(())
}

fn run_property(
    name: &str,
    pair: Pair,
    cases: u32,
    pool: &CharacterPool,
    strategy: impl Strategy<Value = Case>,
) {
    let gpu = match pair {
        Pair::CpuReference => None,
        Pair::GpuCpu => match gpu_for(pool) {
            Some(g) => Some(g),
            None => return,
        },
    };
    let backends = std::cell::RefCell::new(Backends {
        reference: Reference::new(pool.clone()),
        cpu: Cpu::new(pool.clone()).expect("cpu backend"),
        gpu,
        pair,
    });
    let mut runner = TestRunner::new(Config {
        cases,
        // Shrinking re-runs whole frames; a few steps already give a readable case.
        max_shrink_iters: 8,
        ..Config::default()
    });
    let result = runner.run(&strategy, |c| check(pool, &mut backends.borrow_mut(), &c));
    let t = *TIES.lock().unwrap();
    eprintln!(
        "{name}: {cases} cases; suite so far: {} comparisons ({} of them with a frame clamped to \
         the GPU's capacities), near ties exempted {} of {} decisions ({:.4}%)",
        t.2,
        *CLAMPED.lock().unwrap(),
        t.0,
        t.1,
        if t.1 > 0 {
            100.0 * t.0 as f64 / t.1 as f64
        } else {
            0.0
        }
    );
    let px = *PIXELS.lock().unwrap();
    eprintln!(
        "{name}: image pixel checks so far: {} compared, {} exempt as undecided by the tolerated \
         positions, {} disagreeing within the allowance",
        px.2, px.0, px.1
    );
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
    assert!(
        t.0 as f64 <= 1e-3 * t.1 as f64,
        "near ties {} of {} decisions: over 0.1%",
        t.0,
        t.1
    );
}

fn small_counts() -> impl Strategy<Value = usize> {
    prop_oneof![2 => 0usize..8, 6 => 8usize..300, 1 => 300usize..3000]
}

fn big_counts() -> impl Strategy<Value = usize> {
    prop_oneof![1 => 5_000usize..20_000, 1 => Just(100_000usize)]
}

fn fixture_counts() -> impl Strategy<Value = usize> {
    prop_oneof![1 => 0usize..4, 4 => 4usize..200]
}

#[test]
fn cpu_matches_reference_on_random_crowds() {
    let s = case(small_counts(), small_budget(), true);
    run_property(
        "cpu/reference random crowds",
        Pair::CpuReference,
        CASES_MAIN,
        procedural(),
        s,
    );
}

#[test]
fn cpu_matches_reference_on_big_crowds() {
    let s = case(big_counts(), big_budget(), false);
    run_property(
        "cpu/reference big crowds",
        Pair::CpuReference,
        CASES_BIG,
        procedural(),
        s,
    );
}

#[test]
fn cpu_matches_reference_on_the_real_characters() {
    let Some(pool) = fixtures() else { return };
    let s = case(fixture_counts(), small_budget(), true);
    run_property(
        "cpu/reference fixtures",
        Pair::CpuReference,
        CASES_FIXTURES,
        pool,
        s,
    );
}

#[test]
fn gpu_matches_cpu_on_random_crowds() {
    let s = case(small_counts(), small_budget(), true);
    run_property(
        "gpu/cpu random crowds",
        Pair::GpuCpu,
        CASES_MAIN,
        procedural(),
        s,
    );
}

#[test]
fn gpu_matches_cpu_on_big_crowds() {
    let s = case(big_counts(), big_budget(), false);
    run_property(
        "gpu/cpu big crowds",
        Pair::GpuCpu,
        CASES_BIG,
        procedural(),
        s,
    );
}

#[test]
fn gpu_matches_cpu_on_the_real_characters() {
    let Some(pool) = fixtures() else { return };
    let s = case(fixture_counts(), small_budget(), true);
    run_property("gpu/cpu fixtures", Pair::GpuCpu, CASES_FIXTURES, pool, s);
}

/// A case the fixture property found (session 2): a 161-degree camera inside a bounding sphere,
/// where 33 pixels showed a CPU foot and the GPU's ground. The CPU was wrong: its ground (then two
/// triangles reaching past the far plane) was clipped at the far plane on rounding noise and lost a
/// third of the image. The ground is now a graded grid inside the far plane
/// (`GroundMesh::around_camera`), and this case must agree.
#[test]
fn gpu_matches_cpu_where_feet_meet_the_ground_under_a_wide_camera() {
    let Some(pool) = fixtures() else { return };
    let c = Case {
        seed: 866341354877332594,
        count: 54,
        spread: 5.3557115,
        offset: Vec3::ZERO,
        camera: CameraMode::InsideSphere,
        fov_deg: 160.70581,
        width: 85,
        height: 93,
        time: 40.395058,
        policy: PolicySpec::Fixed { ratio: 0.7329895 },
        budget: None,
        method: SkinMethod::Linear,
        image: true,
    };
    run_property("gpu/cpu ground contact", Pair::GpuCpu, 1, pool, Just(c));
}

/// The second such case (session 2): a 128-degree camera inside a crowd 9.6 km from the origin,
/// characters of the CPU where the GPU showed the ground, from the same clipped ground.
#[test]
fn gpu_matches_cpu_on_the_ground_far_from_the_origin() {
    let Some(pool) = fixtures() else { return };
    let c = Case {
        seed: 3732022210733286216,
        count: 162,
        spread: 22.565304,
        offset: Vec3::new(9649.399, 0.0, 189.88225),
        camera: CameraMode::InsideCrowd,
        fov_deg: 128.00453,
        width: 57,
        height: 97,
        time: 14.5389185,
        policy: PolicySpec::Fixed { ratio: 0.07020539 },
        budget: Some(Budget::PerVisible(2.8766518)),
        method: SkinMethod::DualQuat,
        image: true,
    };
    run_property("gpu/cpu ground far away", Pair::GpuCpu, 1, pool, Just(c));
}

/// The case CI found at session 4's end: a 155-degree camera inside a sphere, 3.7 km from the
/// origin, where every one of a greenman instance's 549 pixels differed in colour: its 3-vertex
/// level had two double-sided faces back to back, which the LOD builder no longer makes
/// (`Builder::makes_coincident_faces`).
#[test]
fn gpu_matches_cpu_inside_a_sphere_far_from_the_origin() {
    let Some(pool) = fixtures() else { return };
    let c = Case {
        seed: 11824094520958009669,
        count: 128,
        spread: 7.9195647,
        offset: Vec3::new(-2172.2283, 0.0, 2998.0376),
        camera: CameraMode::InsideSphere,
        fov_deg: 155.35304,
        width: 55,
        height: 67,
        time: 34.68437,
        policy: PolicySpec::Fixed { ratio: 0.9143013 },
        budget: Some(Budget::PerVisible(1.13289)),
        method: SkinMethod::Linear,
        image: true,
    };
    run_property(
        "gpu/cpu inside a sphere far away",
        Pair::GpuCpu,
        1,
        pool,
        Just(c),
    );
}

/// The case of session 9's full run: the paper's policy under a vertex budget over 7,337
/// instances. Instance 2761 is a near tie (82 vertices on the CPU, 80 on the GPU, both within a
/// nudge's range); the two vertices the GPU saved went to instance 1816 in the remainder pass (57
/// on the CPU, 59 on the GPU), which the comparison now exempts as passed on
/// (`compare::passed_on`).
fn papers_budget_case() -> Case {
    Case {
        seed: 14188507213388740380,
        count: 7337,
        spread: 13.189939,
        offset: Vec3::new(-7877.367, 0.0, 765.3552),
        camera: CameraMode::InsideSphere,
        fov_deg: 30.717632,
        width: 114,
        height: 52,
        time: 45.549973,
        policy: PolicySpec::Paper {
            n: 161551,
            alpha: 3.9418447,
        },
        budget: Some(Budget::Vertices(297388)),
        method: SkinMethod::Linear,
        image: false,
    }
}

#[test]
fn gpu_matches_cpu_on_a_big_crowd_under_the_papers_budget() {
    run_property(
        "gpu/cpu paper budget, big crowd",
        Pair::GpuCpu,
        1,
        procedural(),
        Just(papers_budget_case()),
    );
}

/// The exemption of levels passed on through the budget cannot hide a wrong level: on the CPU
/// frame of [`papers_budget_case`], the GPU's pair of changes (2761 down two vertices, 1816 up
/// two) is exempt, but two vertices moved between instances with no near tie are caught, and so
/// are changes that add up to more than the near tie moved.
#[test]
fn a_level_passed_on_through_the_budget_is_exempt_and_a_planted_one_is_not() {
    let pool = procedural();
    let c = papers_budget_case();
    let (instances, camera) = scene(pool, &c);
    let request = request_for(&c, &instances, camera, Some(297388));
    let a = Cpu::new(pool.clone())
        .expect("cpu")
        .frame(&request)
        .expect("cpu frame");
    let n_of = |id: u32| a.plan.instances.iter().find(|e| e.id == id).map(|e| e.n);
    assert_eq!(
        (n_of(2761), n_of(1816)),
        (Some(82), Some(57)),
        "the case moved"
    );
    // Two other drawn instances, away from any near tie.
    let (x, y) = (a.plan.instances[10].id, a.plan.instances[20].id);
    let planted = |changes: &[(u32, i64)]| {
        let mut b = a.clone();
        for e in &mut b.plan.instances {
            if let Some(&(_, d)) = changes.iter().find(|(id, _)| *id == e.id) {
                e.n = (e.n as i64 + d) as u32;
            }
        }
        let r = crowd::validate::compare::compare(pool, &request, &a, &b, &Tolerances::default());
        r.quantity(names::N).expect("n_i compared").ok
    };
    assert!(planted(&[(2761, -2), (1816, 2)]), "passed on: exempt");
    assert!(
        !planted(&[(x, 2), (y, -2)]),
        "moved without a near tie: caught"
    );
    assert!(
        !planted(&[(2761, -2), (1816, 2), (x, 2), (y, -2)]),
        "more than the near tie moved: caught"
    );
    assert!(!planted(&[(2761, -2), (1816, 4)]), "totals differ: caught");
}

/// The CPU frame of a hand-made scene: characters 0 and 1 of the procedural pool standing at the
/// origin and beside it, seen by `camera`.
fn cpu_frame_of(camera: Camera) -> (Vec<InstanceRecord>, crowd::validate::FrameOutput) {
    let pool = procedural();
    let mut base = InstanceRecord {
        position: [0.0; 3],
        heading: 0.3,
        scale: 1.0,
        character: 0,
        clip: 0,
        time_offset: 0.0,
        speed: 1.0,
        walk_speed: 0.0,
        _pad: [0.0; 2],
        tint: [1.0; 4],
    };
    let mut instances = vec![base];
    base.character = 1;
    base.position = [0.7, 0.0, 0.6];
    instances.push(base);
    let request = FrameRequest {
        instances: &instances,
        camera,
        time: 0.5,
        policy: PolicySpec::Full,
        budget: None,
        method: SkinMethod::Linear,
        image: true,
    };
    let out = Cpu::new(pool.clone())
        .expect("cpu")
        .frame(&request)
        .expect("cpu frame");
    (instances, out)
}

/// `out` with every camera-relative vertex moved along its eye ray by `shift(position, allowed)`
/// (in metres; `allowed` is the position tolerance of that vertex), and re-rasterized. Moving
/// along the rays keeps every projection, so only the depth changes.
fn moved_along_rays(
    instances: &[InstanceRecord],
    camera: &Camera,
    out: &crowd::validate::FrameOutput,
    shift: impl Fn(Vec3, f32) -> f32,
) -> crowd::validate::FrameOutput {
    let pool = procedural();
    let tol = Tolerances::default();
    let mut b = out.clone();
    for (slot, e) in out.plan.instances.iter().enumerate() {
        let inst = &instances[e.id as usize];
        let h = pool.characters[inst.character as usize].height * inst.scale;
        let range = e.vertex_offset as usize..(e.vertex_offset + e.n) as usize;
        for v in &mut b.vertices[range] {
            assert_eq!(v.slot as usize, slot);
            let p = Vec3::from(v.position);
            let size = p.abs().max_element();
            let allowed = tol.position * h + tol.position_ulps * f32::EPSILON * size;
            let s = shift(p, allowed);
            v.position = (p + p.normalize() * s).to_array();
        }
    }
    b.image = Some(
        crowd::validate::cpu::rasterize(pool, instances, &b.plan, &b.vertices, &b.indices, camera)
            .expect("raster"),
    );
    b
}

fn depth_and_colour(
    instances: &[InstanceRecord],
    camera: Camera,
    a: &crowd::validate::FrameOutput,
    b: &crowd::validate::FrameOutput,
    tol: &Tolerances,
) -> (crowd::validate::Quantity, crowd::validate::Quantity, Report) {
    let request = FrameRequest {
        instances,
        camera,
        time: 0.5,
        policy: PolicySpec::Full,
        budget: None,
        method: SkinMethod::Linear,
        image: true,
    };
    let r = crowd::validate::compare(procedural(), &request, a, b, tol);
    let q = |n| r.quantity(n).expect("quantity").clone();
    (q(names::DEPTH), q(names::COLOR), r)
}

/// The depth tolerance follows the position tolerance next to the near plane: vertices moved
/// along their rays by 0.9 of the position tolerance (as two backends may differ) pass, where a
/// flat 1e-5 (the tolerance before) raises the false alarms issue 8 saw.
#[test]
fn depth_tolerance_follows_the_position_tolerance_next_to_the_near_plane() {
    let camera = Camera {
        position: Vec3::new(0.0, 1.0, -0.3),
        target: Vec3::new(0.0, 1.0, 1.0),
        fov_y: 90f32.to_radians(),
        near: 0.05,
        far: 100.0,
        width: 96,
        height: 64,
    };
    let (instances, a) = cpu_frame_of(camera);
    let b = moved_along_rays(&instances, &camera, &a, |_, allowed| -0.9 * allowed);
    let (depth, _, r) = depth_and_colour(&instances, camera, &a, &b, &Tolerances::default());
    let image = a.image.as_ref().expect("image");
    let nearest = image.depth.iter().copied().fold(1.0f32, f32::min);
    eprintln!("nearest depth {nearest}; {}", r);
    assert!(
        depth.compared > 500,
        "the character fills the view: {depth:?}"
    );
    assert!(nearest < 0.8, "surfaces next to the near plane: {nearest}");
    assert!(r.quantity(names::POSITIONS).is_some_and(|q| q.ok), "{r}");
    assert!(depth.ok, "{r}");
    // The flat 1e-5 alone fails the same frames.
    let flat = Tolerances {
        position: 0.0,
        position_ulps: 0.0,
        ..Tolerances::default()
    };
    let (depth, _, r) = depth_and_colour(&instances, camera, &a, &b, &flat);
    assert!(!depth.ok, "a flat 1e-5 should flag the near pixels: {r}");
}

/// The depth check can fail: vertices 0.1% further along their rays (a wrong depth with the
/// right projection, so the colours agree) are caught by the depth comparison.
#[test]
fn depth_tolerance_catches_a_planted_depth_error() {
    let camera = Camera {
        position: Vec3::new(0.3, 1.2, -2.5),
        target: Vec3::new(0.3, 1.0, 0.0),
        fov_y: 50f32.to_radians(),
        near: 0.05,
        far: 100.0,
        width: 96,
        height: 64,
    };
    let (instances, a) = cpu_frame_of(camera);
    let b = moved_along_rays(&instances, &camera, &a, |p, _| 1e-3 * p.length());
    let (depth, colour, r) = depth_and_colour(&instances, camera, &a, &b, &Tolerances::default());
    eprintln!("{r}");
    assert!(depth.compared > 200, "{depth:?}");
    assert!(colour.ok, "the projection is unchanged: {r}");
    assert!(!depth.ok, "the planted depth error must be caught: {r}");
    assert!(depth.agree < depth.compared / 10, "{depth:?}");
}

/// A frame over the GPU's capacities (limits lowered to 1 MiB buffers) is clamped by design: the
/// comparison says so (`Report::clamped`), checks the prefix the GPU drew and that its overflow
/// count is the number of entries missing; a GPU that dropped entries without saying so fails.
#[test]
fn a_clamped_gpu_frame_is_reported_and_its_prefix_compared() {
    let pool = procedural();
    let max_buffer = 1u64 << 20;
    let Some(ctx) = crowd_gpu::device::test_context_with_limits("clamped frame", |l| {
        l.max_buffer_size = max_buffer;
        l.max_storage_buffer_binding_size = l.max_storage_buffer_binding_size.min(max_buffer);
    }) else {
        return;
    };
    let mut gpu = crowd::validate::gpu::gpu_backend_on(ctx, pool).expect("gpu");
    let c = Case {
        seed: 11,
        count: 120,
        spread: 12.0,
        offset: Vec3::ZERO,
        camera: CameraMode::Overview,
        fov_deg: 60.0,
        width: 64,
        height: 48,
        time: 1.0,
        policy: PolicySpec::Full,
        budget: None,
        method: SkinMethod::Linear,
        image: true,
    };
    let (instances, camera) = scene(pool, &c);
    let request = request_for(&c, &instances, camera, None);
    let mut cpu = Cpu::new(pool.clone()).expect("cpu");
    let a = cpu.frame(&request).expect("cpu frame");
    let b = gpu.frame(&request).expect("gpu frame");
    assert!(b.overflow > 0, "the frame must overflow 1 MiB buffers");
    let tol = Tolerances::default();
    let r = crowd::validate::compare(pool, &request, &a, &b, &tol);
    eprintln!("{r}");
    assert!(r.ok, "{r}");
    assert_eq!(r.clamped.len(), 1, "{r}");
    assert!(
        r.quantity(names::COLOR).is_none(),
        "no images of a clamped frame"
    );
    // A GPU that dropped the entries without counting them disagrees on the culled set.
    let silent = crowd::validate::FrameOutput {
        overflow: 0,
        ..b.clone()
    };
    let r = crowd::validate::compare(pool, &request, &a, &silent, &tol);
    assert!(!r.ok && r.failures().contains(&names::CULL), "{r}");
    // One that miscounts them fails the capacity check.
    let miscounted = crowd::validate::FrameOutput {
        overflow: b.overflow + 1,
        ..b
    };
    let r = crowd::validate::compare(pool, &request, &a, &miscounted, &tol);
    assert!(!r.ok && r.failures().contains(&names::CAPACITY), "{r}");
}
