//! The procedural quadruped, a large dog: 19 joints (pelvis, two spine joints, neck, head, a tail of
//! two, four legs of three), a trunk from the rump to the nose, legs and tail from patches; two
//! materials (fur, and a light one for muzzle and paws); idle, walk (a lateral-sequence walk) and run
//! (a trot). Model space as the humanoid's: metres, Y up, facing +Z, standing on y = 0.

use super::body::{Attach, BodySpec, LimbSpec, Side, Start, TubeSpec};
use super::clips::{author, rest_position, rx, ry, Contact, JointDef, Timing};
use super::locomotion::{self, Leg, Steps};
use super::tube::Station;
use crate::clip::Clip;
use crate::material::Material;
use crate::skeleton::Skeleton;
use glam::{Quat, Vec3};
use std::f32::consts::{PI, TAU};

const FUR: u32 = 0;
const LIGHT: u32 = 1;

const PELVIS: usize = 0;
const SPINE: [usize; 2] = [1, 2];
const NECK: usize = 3;
const HEAD: usize = 4;
const TAIL: [usize; 2] = [5, 6];
/// Upper, lower and foot joints of the front legs (left, right) and the hind legs.
const FRONT: [[usize; 3]; 2] = [[7, 8, 9], [10, 11, 12]];
const HIND: [[usize; 3]; 2] = [[13, 14, 15], [16, 17, 18]];

/// Number of joints.
pub(crate) const JOINTS: usize = 19;

fn mirror(p: [f32; 3], sign: f32) -> Vec3 {
    Vec3::new(p[0] * sign, p[1], p[2])
}

/// The body and joints.
pub(crate) fn spec() -> (BodySpec, Vec<JointDef>) {
    // Along +Z from the rump to the nose; u = X (half-width), v = Z x X = Y (half-height).
    #[rustfmt::skip]
    let trunk_stations = [
        Station::new([0.0, 0.57, -0.50], 0.0, 0.0),
        Station::new([0.0, 0.575, -0.47], 0.06, 0.07),
        Station::new([0.0, 0.58, -0.42], 0.095, 0.11),
        Station::new([0.0, 0.575, -0.32], 0.11, 0.13),   // pelvis region
        Station::new([0.0, 0.565, -0.12], 0.115, 0.13),  // spine_01
        Station::new([0.0, 0.565, 0.08], 0.12, 0.14),    // spine_02
        Station::new([0.0, 0.58, 0.24], 0.12, 0.15),
        Station::new([0.0, 0.62, 0.36], 0.10, 0.13),
        Station::new([0.0, 0.70, 0.44], 0.065, 0.075),   // neck
        Station::new([0.0, 0.78, 0.50], 0.06, 0.065),
        Station::new([0.0, 0.83, 0.55], 0.075, 0.08),    // head
        Station::new([0.0, 0.835, 0.62], 0.07, 0.07),
        Station::new([0.0, 0.80, 0.71], 0.038, 0.04),
        Station::new([0.0, 0.79, 0.765], 0.0, 0.0),
    ];
    let trunk = TubeSpec {
        name: "quadruped trunk",
        stations: trunk_stations.to_vec(),
        u0: Vec3::X,
        chain: vec![
            (0, PELVIS as u16),
            (4, SPINE[0] as u16),
            (5, SPINE[1] as u16),
            (8, NECK as u16),
            (10, HEAD as u16),
        ],
        materials: (0..13).map(|i| if i < 11 { FUR } else { LIGHT }).collect(),
        // Rump, hips and chest (where the legs join) and withers.
        keep: vec![2, 3, 6, 7],
    };
    let mut limbs = vec![LimbSpec {
        tube: TubeSpec {
            name: "quadruped tail",
            stations: vec![
                Station::round([0.0, 0.655, -0.445], 0.03),
                Station::round([0.0, 0.685, -0.52], 0.028),
                Station::round([0.0, 0.675, -0.62], 0.022),
                Station::round([0.0, 0.62, -0.73], 0.016),
                Station::round([0.0, 0.55, -0.81], 0.0),
            ],
            u0: Vec3::X,
            chain: vec![(0, TAIL[0] as u16), (2, TAIL[1] as u16)],
            materials: vec![FUR; 4],
            keep: vec![],
        },
        attach: Attach::Patch {
            station: 1,
            frac: 0.5,
            phi: PI / 2.0,
            width: 0.055,
            height: 0.055,
            side: Side::Centre,
        },
        blend: 0.04,
    }];
    // Down-left under the trunk: angle -60 degrees from +X towards +Y.
    let under = -PI / 3.0;
    #[rustfmt::skip]
    let front: [([f32; 3], f32, f32); 7] = [
        ([0.06, 0.45, 0.24], 0.05, 0.05),
        ([0.068, 0.37, 0.245], 0.048, 0.048),
        ([0.073, 0.29, 0.235], 0.038, 0.038), // elbow
        ([0.075, 0.19, 0.245], 0.03, 0.03),
        ([0.075, 0.09, 0.255], 0.026, 0.026), // wrist
        ([0.075, 0.03, 0.28], 0.032, 0.024),
        ([0.075, 0.022, 0.32], 0.0, 0.0),
    ];
    #[rustfmt::skip]
    let hind: [([f32; 3], f32, f32); 7] = [
        ([0.055, 0.462, -0.32], 0.05, 0.05),
        ([0.068, 0.38, -0.305], 0.052, 0.052),
        ([0.075, 0.29, -0.27], 0.04, 0.04),   // stifle
        ([0.075, 0.15, -0.345], 0.027, 0.027), // hock
        ([0.075, 0.06, -0.33], 0.026, 0.026),
        ([0.075, 0.028, -0.29], 0.032, 0.024),
        ([0.075, 0.02, -0.25], 0.0, 0.0),
    ];
    for (i, sign) in [(0usize, 1.0f32), (1, -1.0)] {
        let side = if i == 0 { Side::Left } else { Side::Right };
        let tube =
            |name, pts: &[([f32; 3], f32, f32)], chain: Vec<(usize, u16)>, fur: usize| TubeSpec {
                name,
                stations: pts
                    .iter()
                    .map(|&(p, ru, rv)| Station {
                        pos: mirror(p, sign),
                        ru,
                        rv,
                    })
                    .collect(),
                u0: Vec3::X,
                chain,
                materials: (0..pts.len() - 1)
                    .map(|k| if k < fur { FUR } else { LIGHT })
                    .collect(),
                // The paw.
                keep: vec![5],
            };
        let [fu, fl, ff] = FRONT[i].map(|j| j as u16);
        let [hu, hl, hf] = HIND[i].map(|j| j as u16);
        limbs.push(LimbSpec {
            tube: tube(
                if i == 0 {
                    "quadruped front left leg"
                } else {
                    "quadruped front right leg"
                },
                &front,
                vec![(0, fu), (2, fl), (4, ff)],
                4,
            ),
            attach: Attach::Patch {
                station: 6,
                frac: 0.0,
                phi: under,
                width: 0.09,
                height: 0.09,
                side,
            },
            blend: 0.05,
        });
        limbs.push(LimbSpec {
            tube: tube(
                if i == 0 {
                    "quadruped hind left leg"
                } else {
                    "quadruped hind right leg"
                },
                &hind,
                vec![(0, hu), (2, hl), (3, hf)],
                3,
            ),
            attach: Attach::Patch {
                station: 3,
                frac: 0.0,
                phi: under,
                width: 0.09,
                height: 0.09,
                side,
            },
            blend: 0.05,
        });
    }
    let body = BodySpec {
        trunk,
        start: Start::Pole,
        limbs,
        perimeter: 0.82,
    };
    let mut joints = vec![
        JointDef {
            name: "pelvis",
            parent: None,
            pos: Vec3::new(0.0, 0.575, -0.32),
        },
        JointDef {
            name: "spine_01",
            parent: Some(PELVIS),
            pos: Vec3::new(0.0, 0.565, -0.12),
        },
        JointDef {
            name: "spine_02",
            parent: Some(SPINE[0]),
            pos: Vec3::new(0.0, 0.565, 0.08),
        },
        JointDef {
            name: "neck",
            parent: Some(SPINE[1]),
            pos: Vec3::new(0.0, 0.70, 0.44),
        },
        JointDef {
            name: "head",
            parent: Some(NECK),
            pos: Vec3::new(0.0, 0.83, 0.55),
        },
        JointDef {
            name: "tail_01",
            parent: Some(PELVIS),
            pos: Vec3::new(0.0, 0.655, -0.445),
        },
        JointDef {
            name: "tail_02",
            parent: Some(TAIL[0]),
            pos: Vec3::new(0.0, 0.675, -0.62),
        },
    ];
    let names = [
        ["front_upper_l", "front_lower_l", "front_foot_l"],
        ["front_upper_r", "front_lower_r", "front_foot_r"],
        ["hind_upper_l", "hind_lower_l", "hind_foot_l"],
        ["hind_upper_r", "hind_lower_r", "hind_foot_r"],
    ];
    for (leg, (pts, parent, top)) in [
        (&front, SPINE[1], [0.07, 0.52, 0.24]),
        (&front, SPINE[1], [0.07, 0.52, 0.24]),
        (&hind, PELVIS, [0.07, 0.52, -0.32]),
        (&hind, PELVIS, [0.07, 0.52, -0.32]),
    ]
    .into_iter()
    .enumerate()
    {
        let sign = if leg % 2 == 0 { 1.0 } else { -1.0 };
        let (lower, foot) = if leg < 2 { (2, 4) } else { (2, 3) };
        let base = joints.len();
        joints.push(JointDef {
            name: names[leg][0],
            parent: Some(parent),
            pos: mirror(top, sign),
        });
        joints.push(JointDef {
            name: names[leg][1],
            parent: Some(base),
            pos: mirror(pts[lower].0, sign),
        });
        joints.push(JointDef {
            name: names[leg][2],
            parent: Some(base + 1),
            pos: mirror(pts[foot].0, sign),
        });
    }
    debug_assert_eq!(joints.len(), JOINTS);
    (body, joints)
}

/// Fur and a light colour for muzzle and paws.
pub(crate) fn materials() -> Vec<Material> {
    let m = |name: &str, c: [f32; 3]| Material {
        name: name.into(),
        base_color: [c[0], c[1], c[2], 1.0],
        texture: None,
        double_sided: false,
    };
    vec![
        m("fur", [0.86, 0.76, 0.62]),
        m("muzzle_paws", [0.95, 0.93, 0.9]),
    ]
}

#[derive(Clone, Copy, Debug)]
struct Style {
    steps: Steps,
    /// Phase offset of each leg: front left, front right, hind left, hind right.
    phases: [f32; 4],
    yaw: f32,
    tail: f32,
    nod: f32,
}

const fn deg(d: f32) -> f32 {
    d * PI / 180.0
}

/// A lateral-sequence walk: hind left, front left, hind right, front right.
const WALK: Style = Style {
    steps: Steps {
        timing: Timing {
            name: "walk",
            duration: 0.8,
            keys: 24,
        },
        duty: 0.65,
        speed: 0.8,
        dip: 0.02,
        lift: 0.0,
        clearance: 0.05,
        tuck: 0.0,
        push: 0.0,
        toe_up: deg(5.0),
    },
    phases: [0.25, 0.75, 0.0, 0.5],
    yaw: deg(3.0),
    tail: deg(12.0),
    nod: deg(3.0),
};

/// A trot: diagonal pairs together, with a short flight.
const RUN: Style = Style {
    steps: Steps {
        timing: Timing {
            name: "run",
            duration: 0.5,
            keys: 24,
        },
        duty: 0.4,
        speed: 2.0,
        dip: 0.03,
        lift: 0.03,
        clearance: 0.08,
        tuck: 0.02,
        push: 0.0,
        toe_up: deg(5.0),
    },
    phases: [0.0, 0.5, 0.5, 0.0],
    yaw: deg(2.0),
    tail: deg(8.0),
    nod: deg(4.0),
};

/// The four legs with the phase offsets of `st`. The front legs bend at the elbow, backwards; the
/// hind legs at the stifle, forwards. Each paw is supported under its centre, a little ahead of the
/// wrist or hock.
fn legs(skel: &Skeleton, st: &Style) -> Vec<Leg> {
    [
        (FRONT[0], true),
        (FRONT[1], true),
        (HIND[0], false),
        (HIND[1], false),
    ]
    .into_iter()
    .enumerate()
    .map(|(i, (joints, front))| {
        let foot = rest_position(skel, joints[2]);
        let ahead = if front { 0.025 } else { 0.055 };
        Leg {
            offset: st.phases[i],
            joints,
            toes: None,
            knee_forward: !front,
            support: Vec3::new(foot.x, 0.0, foot.z + ahead),
        }
    })
    .collect()
}

fn locomotion(st: &Style, skel: &Skeleton, contacts: &[Contact]) -> Clip {
    locomotion::clip(skel, PELVIS, &legs(skel, st), &st.steps, contacts, |p| {
        let mut rot = vec![Quat::IDENTITY; JOINTS];
        let sway = (TAU * p).sin();
        rot[PELVIS] = ry(st.yaw * sway);
        rot[SPINE[1]] = ry(-st.yaw * sway);
        // Nods twice a cycle, the same for both halves (so the clip stays mirror-symmetric).
        rot[NECK] = rx(st.nod * (TAU * 2.0 * p).sin());
        rot[TAIL[0]] = ry(st.tail * sway);
        rot[TAIL[1]] = ry(1.5 * st.tail * (TAU * p - 0.9).sin());
        rot
    })
}

fn idle(skel: &Skeleton, contacts: &[Contact]) -> Clip {
    let timing = Timing {
        name: "idle",
        duration: 4.0,
        keys: 32,
    };
    author(timing, skel, PELVIS, contacts, |p| {
        let mut rot = vec![Quat::IDENTITY; JOINTS];
        let breath = (TAU * 3.0 * p).sin();
        rot[SPINE[0]] = rx(0.01 * breath);
        rot[SPINE[1]] = rx(-0.01 * breath);
        rot[NECK] = ry(0.2 * (TAU * p).sin()) * rx(0.05 * (TAU * 2.0 * p).sin());
        rot[HEAD] = rx(-0.03 * (TAU * 2.0 * p).sin());
        rot[TAIL[0]] = ry(0.25 * (TAU * 4.0 * p).sin());
        rot[TAIL[1]] = ry(0.3 * (TAU * 4.0 * p - 0.9).sin());
        (rot, 0.0)
    })
}

/// Idle, walk and run.
pub(crate) fn clips(skel: &Skeleton, contacts: &[Contact]) -> Vec<Clip> {
    vec![
        idle(skel, contacts),
        locomotion(&WALK, skel, contacts),
        locomotion(&RUN, skel, contacts),
    ]
}
