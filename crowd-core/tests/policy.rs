//! LOD policies on synthetic LOD tables: offered levels only, never below the coarsest drawable level,
//! the paper formula's budget rules, the screen policy's error rule and monotonicity, budgets.

use crowd_core::policy::{
    levels, paper, screen, Candidate, LodPolicy, PolicySpec, SelectInput, Sequential, View,
};
use crowd_core::pool::{CharacterPool, CharacterRecord};
use proptest::prelude::*;

/// One character's tables: `offered` levels (ascending, last = V), triangles and errors per level.
#[derive(Clone, Debug)]
struct Tables {
    v: u32,
    offered: Vec<u32>,
}

impl Tables {
    fn level_up(&self) -> Vec<u32> {
        (0..=self.v)
            .map(|n| *self.offered.iter().find(|&&l| l >= n).unwrap())
            .collect()
    }
    /// About 2 triangles per vertex, none below 3 vertices.
    fn tri_count(&self) -> Vec<u32> {
        (0..=self.v)
            .map(|n| if n < 3 { 0 } else { 2 * n - 4 })
            .collect()
    }
    /// error[n] is the error of level_up[n]: decreasing in the level, 0 at V.
    fn error(&self) -> Vec<f32> {
        self.level_up()
            .iter()
            .map(|&l| 0.5 * (self.v - l) as f32 / self.v as f32)
            .collect()
    }
}

fn pool_of(chars: &[Tables]) -> CharacterPool {
    let mut pool = CharacterPool::default();
    for t in chars {
        let tri = t.tri_count();
        pool.characters.push(CharacterRecord {
            vertex_count: t.v,
            triangle_count: tri[t.v as usize],
            lod_offset: pool.tri_count.len() as u32,
            ..Default::default()
        });
        pool.tri_count.extend(tri);
        pool.lod_error.extend(t.error());
        pool.level_up.extend(t.level_up());
    }
    pool
}

fn tables() -> impl Strategy<Value = Tables> {
    (4u32..120).prop_flat_map(|v| {
        proptest::collection::btree_set(0..v, 0..(v as usize).min(12)).prop_map(move |set| {
            let mut offered: Vec<u32> = set.into_iter().collect();
            offered.push(v);
            Tables { v, offered }
        })
    })
}

fn candidates(chars: usize) -> impl Strategy<Value = Vec<Candidate>> {
    proptest::collection::vec(
        (0..chars as u32, 0.05f32..300.0, 0.2f32..3.0, 0.3f32..2.5),
        0..60,
    )
    .prop_map(|v| {
        v.into_iter()
            .enumerate()
            .map(|(i, (character, distance, radius, scale))| Candidate {
                id: i as u32 * 3,
                character,
                distance,
                radius: radius * scale,
                scale,
            })
            .collect()
    })
}

fn scene() -> impl Strategy<Value = (Vec<Tables>, Vec<Candidate>)> {
    proptest::collection::vec(tables(), 1..4).prop_flat_map(|t| {
        let n = t.len();
        (Just(t), candidates(n))
    })
}

const VIEW: View = View {
    projection_scale: 720.0 / (2.0 * 0.577_350_3), // 60 degrees at 720 pixels
    near: 0.1,
};

fn run(policy: &dyn LodPolicy, input: &SelectInput<'_>) -> Vec<u32> {
    let mut out = vec![0; input.candidates.len()];
    policy.select(input, &Sequential, &mut out);
    out
}

fn assert_offered(input: &SelectInput<'_>, out: &[u32]) {
    for (c, &n) in input.candidates.iter().zip(out) {
        let lod = input.lod(c);
        assert_eq!(lod.level_up[n as usize], n, "level {n} is not offered");
        assert!(
            n >= lod.min_level,
            "level {n} below the minimum {}",
            lod.min_level
        );
    }
}

fn sum(out: &[u32]) -> u64 {
    out.iter().map(|&n| n as u64).sum()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn every_policy_picks_offered_levels_at_least_the_minimum(
        (t, c) in scene(),
        spec in prop_oneof![
            (0.0f32..8.0).prop_map(|pixels| PolicySpec::Screen { pixels }),
            (1u64..20_000, 1.1f32..6.0).prop_map(|(n, alpha)| PolicySpec::Paper { n, alpha }),
            (0.0f32..=1.0).prop_map(|ratio| PolicySpec::Fixed { ratio }),
            Just(PolicySpec::Full),
        ],
        budget in proptest::option::of(0u64..20_000),
    ) {
        let pool = pool_of(&t);
        let input = SelectInput::new(&pool, VIEW, &c);
        let policy = spec.build(budget);
        let out = run(&*policy, &input);
        assert_offered(&input, &out);
        let min = input.min_total(&Sequential);
        if let Some(b) = budget {
            prop_assert!(sum(&out) <= b.max(min), "{} > max({b}, {min})", sum(&out));
        }
    }

    #[test]
    fn paper_stays_within_max_of_n_and_minima_and_spends_the_budget(
        (t, c) in scene(),
        n in 1u64..20_000,
        alpha in 1.1f32..6.0,
    ) {
        let pool = pool_of(&t);
        let input = SelectInput::new(&pool, VIEW, &c);
        let out = run(&*PolicySpec::Paper { n, alpha }.build(None), &input);
        let used = sum(&out);
        let min = input.min_total(&Sequential);
        prop_assert!(used <= n.max(min), "{used} > max({n}, {min})");
        let demand: u64 = c.iter().map(|c| input.lod(c).vertex_count as u64).sum();
        if demand > n && min < n {
            // Less is left than any instance's next level step (so less than one step each).
            let left = n - used;
            for (c, &l) in c.iter().zip(&out) {
                if let Some(next) = levels::next_offered(input.lod(c).level_up, l) {
                    prop_assert!(left < (next - l) as u64, "{left} left, a step of {} fits", next - l);
                }
            }
        }
        if demand <= n {
            for (c, &l) in c.iter().zip(&out) {
                prop_assert_eq!(l, input.lod(c).vertex_count);
            }
        }
    }

    #[test]
    fn screen_is_monotone_in_the_threshold((t, c) in scene(), a in 0.0f32..10.0, b in 0.0f32..10.0) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let pool = pool_of(&t);
        let input = SelectInput::new(&pool, VIEW, &c);
        let fine = run(&*PolicySpec::Screen { pixels: lo }.build(None), &input);
        let coarse = run(&*PolicySpec::Screen { pixels: hi }.build(None), &input);
        for (f, k) in fine.iter().zip(&coarse) {
            prop_assert!(k <= f, "threshold {hi} gave {k} > {f} at {lo}");
        }
    }

    #[test]
    fn screen_never_draws_a_level_coarser_than_its_error_allows((t, c) in scene(), pixels in 0.0f32..10.0) {
        let pool = pool_of(&t);
        let input = SelectInput::new(&pool, VIEW, &c);
        let out = run(&*PolicySpec::Screen { pixels }.build(None), &input);
        for (c, &n) in c.iter().zip(&out) {
            let lod = input.lod(c);
            let e = screen::projected_error(lod.error[n as usize], c, &VIEW);
            prop_assert!(e <= pixels * (1.0 + 1e-5), "level {n} projects to {e} px > {pixels}");
            // And it is the fewest such vertices: the next coarser offered level is over the threshold.
            let coarser = levels::offered_at_most(lod.level_up, n.saturating_sub(1));
            if coarser < n && coarser >= lod.min_level {
                let e = screen::projected_error(lod.error[coarser as usize], c, &VIEW);
                prop_assert!(e > pixels * (1.0 - 1e-5), "coarser level {coarser} would do ({e} px)");
            }
        }
    }

    #[test]
    fn screen_with_a_budget_fits_with_one_raised_threshold((t, c) in scene(), budget in 0u64..5_000) {
        let pool = pool_of(&t);
        let input = SelectInput::new(&pool, VIEW, &c);
        let s = screen::Screen { pixels: 1.0, budget: Some(budget) };
        let out = run(&s, &input);
        let min = input.min_total(&Sequential);
        prop_assert!(sum(&out) <= budget.max(min));
        let p = s.effective_pixels(&input, &Sequential);
        prop_assert!(p >= 1.0);
        // The levels are exactly those of the plain policy at the raised threshold.
        let plain = run(&*PolicySpec::Screen { pixels: p }.build(None), &input);
        if p.is_finite() {
            prop_assert_eq!(&out, &plain);
        }
    }
}

#[test]
fn paper_gives_more_to_the_near_and_the_detailed() {
    let t = vec![
        Tables {
            v: 1000,
            offered: (0..=1000).collect(),
        },
        Tables {
            v: 100,
            offered: (0..=100).collect(),
        },
    ];
    let pool = pool_of(&t);
    let c = [
        Candidate {
            id: 0,
            character: 0,
            distance: 5.0,
            radius: 1.0,
            scale: 1.0,
        },
        Candidate {
            id: 1,
            character: 0,
            distance: 50.0,
            radius: 1.0,
            scale: 1.0,
        },
        Candidate {
            id: 2,
            character: 1,
            distance: 5.0,
            radius: 1.0,
            scale: 1.0,
        },
    ];
    let input = SelectInput::new(&pool, VIEW, &c);
    let out = run(
        &*PolicySpec::Paper { n: 600, alpha: 3.0 }.build(None),
        &input,
    );
    assert!(out[0] > out[1], "{out:?}");
    assert!(out[0] > out[2], "{out:?}");
    assert_eq!(sum(&out), 600, "{out:?}");
    // Weights follow the formula: q ~ (A / D)^(1/alpha) * P^(beta/alpha), so the ratio of two
    // instances of one character is (D1 / D0)^(3/alpha) (A ~ 1/D^2).
    let q0 = paper::weight(&c[0], &VIEW, 3.0, 1.0);
    let q1 = paper::weight(&c[1], &VIEW, 3.0, 1.0);
    assert!((q0 / q1 - 10.0).abs() < 1e-3, "{}", q0 / q1);
}

#[test]
fn camera_inside_a_sphere_gives_no_infinity() {
    let t = vec![Tables {
        v: 50,
        offered: (0..=50).collect(),
    }];
    let pool = pool_of(&t);
    let c = [
        Candidate {
            id: 0,
            character: 0,
            distance: 0.0,
            radius: 1.0,
            scale: 1.0,
        },
        Candidate {
            id: 1,
            character: 0,
            distance: 10.0,
            radius: 1.0,
            scale: 1.0,
        },
    ];
    let input = SelectInput::new(&pool, VIEW, &c);
    assert!(paper::weight(&c[0], &VIEW, 3.0, 1.0).is_finite());
    let out = run(
        &*PolicySpec::Paper { n: 60, alpha: 3.0 }.build(None),
        &input,
    );
    assert_eq!(out[0], 50, "{out:?}");
    assert_eq!(sum(&out), 60);
    let out = run(&*PolicySpec::default().build(None), &input);
    assert_eq!(
        out[0], 50,
        "the nearest sphere point is behind the eye: full detail"
    );
}

#[test]
fn fixed_takes_that_fraction_of_the_triangles() {
    let t = vec![Tables {
        v: 100,
        offered: vec![10, 40, 70, 100],
    }];
    let pool = pool_of(&t);
    let c = [Candidate {
        id: 0,
        character: 0,
        distance: 10.0,
        radius: 1.0,
        scale: 1.0,
    }];
    let input = SelectInput::new(&pool, VIEW, &c);
    // 196 triangles; half is 98, first reached at 51 vertices, offered 70.
    assert_eq!(
        run(&*PolicySpec::Fixed { ratio: 0.5 }.build(None), &input),
        [70]
    );
    assert_eq!(
        run(&*PolicySpec::Fixed { ratio: 0.0 }.build(None), &input),
        [10]
    );
    assert_eq!(run(&*PolicySpec::Full.build(None), &input), [100]);
    assert_eq!(run(&*PolicySpec::Full.build(Some(75)), &input), [70]);
}
