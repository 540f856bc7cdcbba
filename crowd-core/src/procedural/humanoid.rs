//! The procedural humanoid: 22 joints, a trunk from the crotch to the crown, arms from patches on the
//! sides of the chest, legs from the crotch; three materials (skin, clothes, shoes); idle, walk and run.
//!
//! Model space: metres, Y up, facing +Z, the character's left on +X, standing on y = 0 in an A-pose
//! (arms 45 degrees down). Rest rotations are identity, so every clip rotation is in model axes.
//! Proportions scale the adult (1.81 m) into other builds, such as the child.

use super::body::{Attach, BodySpec, LimbSpec, Side, Start, TubeSpec};
use super::clips::{author, rest_position, rx, ry, rz, Contact, JointDef, Timing};
use super::locomotion::{self, Leg, Steps};
use super::tube::Station;
use crate::clip::Clip;
use crate::material::Material;
use crate::skeleton::Skeleton;
use glam::{Quat, Vec3};
use std::f32::consts::{FRAC_1_SQRT_2, PI, TAU};

/// Body proportions relative to the adult.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Proportions {
    /// Overall scale.
    pub scale: f32,
    /// Extra girth of trunk and limbs.
    pub girth: f32,
    /// Size of the head and neck.
    pub head: f32,
    /// How far the clips lower the arms from the A-pose, radians.
    pub arm_down: f32,
}

/// The adult: 1.81 m.
pub(crate) const ADULT: Proportions = Proportions {
    scale: 1.0,
    girth: 1.0,
    head: 1.0,
    arm_down: 37.0 * PI / 180.0,
};

/// A child: about 1.25 m, stockier, with a larger head.
pub(crate) const CHILD: Proportions = Proportions {
    scale: 0.66,
    girth: 1.12,
    head: 1.3,
    arm_down: 33.0 * PI / 180.0,
};

const SKIN: u32 = 0;
const CLOTHES: u32 = 1;
const SHOES: u32 = 2;

/// Height of the neck's base in the adult: above it the head scale applies.
const NECK_Y: f32 = 1.51;

// Joint indices.
const PELVIS: usize = 0;
const SPINE: [usize; 3] = [1, 2, 3];
const NECK: usize = 4;
const HEAD: usize = 5;
const CLAVICLE: [usize; 2] = [6, 10];
const UPPERARM: [usize; 2] = [7, 11];
const FOREARM: [usize; 2] = [8, 12];
const HAND: [usize; 2] = [9, 13];
const THIGH: [usize; 2] = [14, 18];
const CALF: [usize; 2] = [15, 19];
const FOOT: [usize; 2] = [16, 20];
const TOES: [usize; 2] = [17, 21];

/// Number of joints.
pub(crate) const JOINTS: usize = 22;

impl Proportions {
    fn trunk_station(&self, p: [f32; 3], ru: f32, rv: f32) -> Station {
        let (s, g, h) = (self.scale, self.girth, self.head);
        if p[1] <= NECK_Y {
            Station::new([p[0] * s, p[1] * s, p[2] * s], ru * g * s, rv * g * s)
        } else {
            Station::new(
                [
                    p[0] * h * s,
                    (NECK_Y + (p[1] - NECK_Y) * h) * s,
                    p[2] * h * s,
                ],
                ru * h * s,
                rv * h * s,
            )
        }
    }

    fn trunk_pos(&self, p: [f32; 3]) -> Vec3 {
        self.trunk_station(p, 0.0, 0.0).pos
    }

    /// A limb point: shifted out with the trunk's girth (`side_x` is where the limb meets the trunk
    /// in the adult) and scaled; `sign` is +1 on the left, -1 on the right.
    fn limb_pos(&self, p: Vec3, side_x: f32, sign: f32) -> Vec3 {
        Vec3::new(sign * (p.x + (self.girth - 1.0) * side_x), p.y, p.z) * self.scale
    }

    fn limb_station(&self, p: Vec3, ru: f32, rv: f32, side_x: f32, sign: f32) -> Station {
        let g = self.girth * self.scale;
        Station {
            pos: self.limb_pos(p, side_x, sign),
            ru: ru * g,
            rv: rv * g,
        }
    }
}

/// Where the arm meets the trunk (adult x) and where the leg does.
const ARM_X: f32 = 0.17;
const LEG_X: f32 = 0.08;

/// Adult arm landmarks (left): shoulder pivot and the unit direction of the A-posed arm.
fn arm_landmarks() -> (Vec3, Vec3) {
    (
        Vec3::new(0.205, 1.40, 0.0),
        Vec3::new(FRAC_1_SQRT_2, -FRAC_1_SQRT_2, 0.0),
    )
}

/// Adult leg stations (left): position, ru (across, X), rv (depth; the foot's height).
fn leg_stations() -> [([f32; 3], f32, f32); 11] {
    [
        ([0.078, 0.835, 0.0], 0.09, 0.09),
        ([0.085, 0.73, 0.005], 0.082, 0.082),
        ([0.088, 0.61, 0.01], 0.068, 0.068),
        ([0.09, 0.49, 0.012], 0.052, 0.052), // knee
        ([0.09, 0.37, -0.008], 0.05, 0.056),
        ([0.09, 0.21, -0.002], 0.037, 0.037),
        ([0.09, 0.09, -0.01], 0.034, 0.034),  // ankle
        ([0.09, 0.045, 0.0], 0.04, 0.04),     // heel
        ([0.09, 0.04, 0.07], 0.045, 0.035),   // instep
        ([0.095, 0.03, 0.135], 0.046, 0.028), // ball
        ([0.10, 0.026, 0.2], 0.0, 0.0),       // toe tip
    ]
}

/// The body and joints of a humanoid of proportions `pr`.
pub(crate) fn spec(pr: &Proportions) -> (BodySpec, Vec<JointDef>) {
    #[rustfmt::skip]
    let trunk_stations = [
        ([0.0, 0.84, 0.0], 0.165, 0.105),
        ([0.0, 0.93, 0.0], 0.175, 0.112),
        ([0.0, 1.01, 0.0], 0.16, 0.102),
        ([0.0, 1.08, 0.0], 0.145, 0.095),  // spine_01
        ([0.0, 1.20, 0.0], 0.15, 0.10),    // spine_02
        ([0.0, 1.32, 0.0], 0.165, 0.108),  // spine_03
        ([0.0, 1.42, 0.0], 0.175, 0.10),
        ([0.0, 1.47, 0.0], 0.14, 0.085),
        ([0.0, 1.51, 0.0], 0.07, 0.065),   // neck
        ([0.0, 1.56, 0.005], 0.055, 0.058),
        ([0.0, 1.62, 0.015], 0.075, 0.088), // head
        ([0.0, 1.70, 0.015], 0.09, 0.102),
        ([0.0, 1.76, 0.008], 0.08, 0.09),
        ([0.0, 1.795, 0.0], 0.045, 0.05),
        ([0.0, 1.81, 0.0], 0.0, 0.0),
    ];
    let trunk = TubeSpec {
        name: "humanoid trunk",
        stations: trunk_stations
            .iter()
            .map(|&(p, ru, rv)| pr.trunk_station(p, ru, rv))
            .collect(),
        // Around the trunk from the left side (+X) towards the back (v = Y x X = -Z).
        u0: Vec3::X,
        chain: vec![
            (0, PELVIS as u16),
            (3, SPINE[0] as u16),
            (4, SPINE[1] as u16),
            (5, SPINE[2] as u16),
            (8, NECK as u16),
            (10, HEAD as u16),
        ],
        materials: (0..14)
            .map(|i| if i < 8 { CLOTHES } else { SKIN })
            .collect(),
        // The shoulders and the widest part of the head.
        keep: vec![6, 11],
    };
    let (shoulder, d) = arm_landmarks();
    let elbow = shoulder + d * 0.28;
    let wrist = elbow + d * 0.25;
    let arm_points = [
        (Vec3::new(ARM_X, 1.385, 0.0), 0.05, 0.05),
        (shoulder, 0.056, 0.056),
        (shoulder + d * 0.14, 0.046, 0.046),
        (elbow, 0.039, 0.039),
        (elbow + d * 0.125, 0.037, 0.037),
        (wrist, 0.031, 0.023),
        (wrist + d * 0.08, 0.045, 0.017),
        (wrist + d * 0.155, 0.036, 0.013),
        (wrist + d * 0.185, 0.0, 0.0),
    ];
    let mut limbs = Vec::new();
    for (i, sign) in [(0usize, 1.0f32), (1, -1.0)] {
        let side = if i == 0 { Side::Left } else { Side::Right };
        limbs.push(LimbSpec {
            tube: TubeSpec {
                name: if i == 0 {
                    "humanoid left arm"
                } else {
                    "humanoid right arm"
                },
                stations: arm_points
                    .iter()
                    .map(|&(p, ru, rv)| pr.limb_station(p, ru, rv, ARM_X, sign))
                    .collect(),
                // Across the arm front to back, so the hand is wide along Z.
                u0: Vec3::Z,
                chain: vec![
                    (0, CLAVICLE[i] as u16),
                    (1, UPPERARM[i] as u16),
                    (3, FOREARM[i] as u16),
                    (5, HAND[i] as u16),
                ],
                materials: (0..8).map(|k| if k < 4 { CLOTHES } else { SKIN }).collect(),
                keep: vec![],
            },
            attach: Attach::Patch {
                station: 5,
                frac: 0.55,
                phi: 0.0,
                width: 0.105 * pr.girth * pr.scale,
                height: 0.105 * pr.girth * pr.scale,
                side,
            },
            blend: 0.03 * pr.scale,
        });
    }
    let legs = leg_stations();
    for (i, sign) in [(0usize, 1.0f32), (1, -1.0)] {
        limbs.push(LimbSpec {
            tube: TubeSpec {
                name: if i == 0 {
                    "humanoid left leg"
                } else {
                    "humanoid right leg"
                },
                stations: legs
                    .iter()
                    .map(|&(p, ru, rv)| pr.limb_station(Vec3::from(p), ru, rv, LEG_X, sign))
                    .collect(),
                u0: Vec3::X,
                chain: vec![
                    (0, THIGH[i] as u16),
                    (3, CALF[i] as u16),
                    (6, FOOT[i] as u16),
                    (9, TOES[i] as u16),
                ],
                materials: (0..10)
                    .map(|k| if k < 5 { CLOTHES } else { SHOES })
                    .collect(),
                // The heel, so the sole stays flat.
                keep: vec![7],
            },
            attach: Attach::Pants(if i == 0 { Side::Left } else { Side::Right }),
            blend: 0.12 * pr.scale,
        });
    }
    let body = BodySpec {
        trunk,
        start: Start::Pants {
            dip: 0.02 * pr.scale,
        },
        limbs,
        perimeter: 0.88 * pr.girth * pr.scale,
    };

    let t = |p: [f32; 3]| pr.trunk_pos(p);
    let arm = |p: Vec3, sign: f32| pr.limb_pos(p, ARM_X, sign);
    let leg = |k: usize, sign: f32| pr.limb_pos(Vec3::from(legs[k].0), LEG_X, sign);
    let mut joints = vec![
        JointDef {
            name: "pelvis",
            parent: None,
            pos: t([0.0, 0.95, 0.0]),
        },
        JointDef {
            name: "spine_01",
            parent: Some(PELVIS),
            pos: t([0.0, 1.08, 0.0]),
        },
        JointDef {
            name: "spine_02",
            parent: Some(SPINE[0]),
            pos: t([0.0, 1.20, 0.0]),
        },
        JointDef {
            name: "spine_03",
            parent: Some(SPINE[1]),
            pos: t([0.0, 1.32, 0.0]),
        },
        JointDef {
            name: "neck",
            parent: Some(SPINE[2]),
            pos: t([0.0, 1.51, 0.0]),
        },
        JointDef {
            name: "head",
            parent: Some(NECK),
            pos: t([0.0, 1.62, 0.015]),
        },
    ];
    for (i, sign) in [(0usize, 1.0f32), (1, -1.0)] {
        let names = if i == 0 {
            ["clavicle_l", "upperarm_l", "forearm_l", "hand_l"]
        } else {
            ["clavicle_r", "upperarm_r", "forearm_r", "hand_r"]
        };
        let base = joints.len();
        joints.push(JointDef {
            name: names[0],
            parent: Some(SPINE[2]),
            pos: arm(Vec3::new(0.04, 1.44, 0.0), sign),
        });
        joints.push(JointDef {
            name: names[1],
            parent: Some(base),
            pos: arm(shoulder, sign),
        });
        joints.push(JointDef {
            name: names[2],
            parent: Some(base + 1),
            pos: arm(elbow, sign),
        });
        joints.push(JointDef {
            name: names[3],
            parent: Some(base + 2),
            pos: arm(wrist, sign),
        });
    }
    for (i, sign) in [(0usize, 1.0f32), (1, -1.0)] {
        let names = if i == 0 {
            ["thigh_l", "calf_l", "foot_l", "toes_l"]
        } else {
            ["thigh_r", "calf_r", "foot_r", "toes_r"]
        };
        let base = joints.len();
        let hip = pr.limb_pos(Vec3::new(0.09, 0.93, 0.0), LEG_X, sign);
        joints.push(JointDef {
            name: names[0],
            parent: Some(PELVIS),
            pos: hip,
        });
        joints.push(JointDef {
            name: names[1],
            parent: Some(base),
            pos: leg(3, sign),
        });
        joints.push(JointDef {
            name: names[2],
            parent: Some(base + 1),
            pos: leg(6, sign),
        });
        joints.push(JointDef {
            name: names[3],
            parent: Some(base + 2),
            pos: leg(9, sign),
        });
    }
    debug_assert_eq!(joints.len(), JOINTS);
    (body, joints)
}

/// The humanoid's materials: light base colours (instances tint them).
pub(crate) fn materials() -> Vec<Material> {
    let m = |name: &str, c: [f32; 3]| Material {
        name: name.into(),
        base_color: [c[0], c[1], c[2], 1.0],
        texture: None,
        double_sided: false,
    };
    vec![
        m("skin", [0.92, 0.78, 0.68]),
        m("clothes", [0.82, 0.84, 0.88]),
        m("shoes", [0.66, 0.62, 0.58]),
    ]
}

/// A gait's whole-body parameters (lengths for the adult; the proportions scale them).
#[derive(Clone, Copy, Debug)]
struct Style {
    steps: Steps,
    /// Peak forward swing of an arm, radians (opposite to its leg).
    arm_swing: f32,
    /// Elbow bend, radians, and extra bend as the arm swings forward.
    elbow: f32,
    elbow_gain: f32,
    /// Forward lean of the spine.
    lean: f32,
    /// Pelvis yaw towards the forward leg.
    pelvis_yaw: f32,
}

const fn deg(d: f32) -> f32 {
    d * PI / 180.0
}

const WALK: Style = Style {
    steps: Steps {
        timing: Timing {
            name: "walk",
            duration: 1.1,
            keys: 24,
        },
        duty: 0.6,
        speed: 1.2,
        dip: 0.015,
        lift: 0.0,
        clearance: 0.07,
        tuck: 0.0,
        push: deg(20.0),
        toe_up: deg(10.0),
    },
    arm_swing: deg(18.0),
    elbow: deg(14.0),
    elbow_gain: 0.8,
    lean: deg(3.0),
    pelvis_yaw: deg(5.0),
};

const RUN: Style = Style {
    steps: Steps {
        timing: Timing {
            name: "run",
            duration: 0.72,
            keys: 24,
        },
        duty: 0.38,
        speed: 2.9,
        dip: 0.05,
        lift: 0.05,
        clearance: 0.16,
        tuck: 0.14,
        push: deg(25.0),
        toe_up: deg(10.0),
    },
    arm_swing: deg(34.0),
    elbow: deg(80.0),
    elbow_gain: 0.3,
    lean: deg(9.0),
    pelvis_yaw: deg(8.0),
};

/// The hinge axis of the elbow in the rest pose: perpendicular to the arm and to the facing.
fn elbow_axis(skel: &Skeleton, side: usize) -> Vec3 {
    let d = (skel.rest[FOREARM[side]].translation).normalize_or_zero();
    Vec3::Z.cross(d).normalize_or(Vec3::X)
}

fn arm_rotations(
    rot: &mut [Quat],
    skel: &Skeleton,
    pr: &Proportions,
    side: usize,
    swing: f32,
    bend: f32,
) {
    let down = if side == 0 { -pr.arm_down } else { pr.arm_down };
    rot[UPPERARM[side]] = rx(-swing) * rz(down);
    rot[FOREARM[side]] = Quat::from_axis_angle(elbow_axis(skel, side), -bend);
}

/// Both legs: the left strikes at phase 0, the right half a cycle later; each foot is supported under
/// the ball of the foot, its heel rising before toe-off.
fn legs(skel: &Skeleton) -> [Leg; 2] {
    [0, 1].map(|side| {
        let ball = rest_position(skel, TOES[side]);
        Leg {
            offset: 0.5 * side as f32,
            joints: [THIGH[side], CALF[side], FOOT[side]],
            toes: Some(TOES[side]),
            knee_forward: true,
            support: Vec3::new(ball.x, 0.0, ball.z),
        }
    })
}

fn locomotion(st: &Style, pr: &Proportions, skel: &Skeleton, contacts: &[Contact]) -> Clip {
    let s = pr.scale;
    let steps = Steps {
        speed: st.steps.speed * s,
        dip: st.steps.dip * s,
        lift: st.steps.lift * s,
        clearance: st.steps.clearance * s,
        tuck: st.steps.tuck * s,
        ..st.steps
    };
    locomotion::clip(skel, PELVIS, &legs(skel), &steps, contacts, |p| {
        let mut rot = vec![Quat::IDENTITY; JOINTS];
        // Phase 0: the left foot strikes ahead, so the left hip is forward (a negative yaw) and the
        // left arm back.
        let c = (TAU * p).cos();
        let yaw = -st.pelvis_yaw * c;
        rot[PELVIS] = ry(yaw);
        rot[SPINE[0]] = rx(st.lean);
        rot[SPINE[1]] = ry(-0.6 * yaw);
        rot[SPINE[2]] = ry(-0.6 * yaw);
        rot[NECK] = ry(0.2 * yaw) * rx(-0.7 * st.lean);
        for (side, sign) in [(0, -1.0), (1, 1.0)] {
            let swing = sign * st.arm_swing * c;
            let bend = st.elbow + st.elbow_gain * swing.max(0.0);
            arm_rotations(&mut rot, skel, pr, side, swing, bend);
        }
        rot
    })
}

/// The rotations of a leg bent by `k` with its foot kept flat (the idle's weight shift).
fn soften(rot: &mut [Quat], side: usize, k: f32) {
    rot[THIGH[side]] = rx(-0.5 * k);
    rot[CALF[side]] = rx(k);
    rot[FOOT[side]] = rx(-0.5 * k);
}

fn idle(pr: &Proportions, skel: &Skeleton, contacts: &[Contact]) -> Clip {
    let timing = Timing {
        name: "idle",
        duration: 4.0,
        keys: 32,
    };
    author(timing, skel, PELVIS, contacts, |p| {
        let mut rot = vec![Quat::IDENTITY; JOINTS];
        let breath = (TAU * 2.0 * p).sin();
        rot[SPINE[1]] = rx(-0.012 * breath);
        rot[SPINE[2]] = rx(0.018 * breath);
        rot[CLAVICLE[0]] = rz(0.02 * breath);
        rot[CLAVICLE[1]] = rz(-0.02 * breath);
        rot[NECK] = rx(0.03 * (TAU * p + 1.0).sin());
        rot[HEAD] = ry(0.15 * (TAU * p).sin());
        // Weight shifts from one leg to the other: one knee softens at a time.
        let w = (TAU * p).sin();
        soften(&mut rot, 0, 0.06 * w.max(0.0));
        soften(&mut rot, 1, 0.06 * (-w).max(0.0));
        for side in 0..2 {
            let sway = 0.04 * (TAU * p + 0.5 + side as f32 * 0.4).sin();
            arm_rotations(&mut rot, skel, pr, side, sway, 0.15);
        }
        (rot, 0.0)
    })
}

/// Idle, walk and run.
pub(crate) fn clips(pr: &Proportions, skel: &Skeleton, contacts: &[Contact]) -> Vec<Clip> {
    vec![
        idle(pr, skel, contacts),
        locomotion(&WALK, pr, skel, contacts),
        locomotion(&RUN, pr, skel, contacts),
    ]
}
