//! Walk and run cycles with planted feet, for any number of legs.
//!
//! In stance, each leg's support point (under the ball of the foot, or the paw) lies on the ground and
//! slides back along -Z at exactly the clip's ground speed, from half a stance travel ahead of its rest
//! position to half behind; two-bone inverse kinematics in the sagittal (y-z) plane puts the leg there.
//! The root sits a little below the highest height at which every planted leg reaches its foot (so
//! knees never lock); in a run's flight it follows a bump between the last toe-off and the next strike.
//! In swing, the support point follows an arc from where it left the ground to where it will strike,
//! and the same inverse kinematics follows it (so a swinging foot never dips into the ground). The ground speed is therefore known by
//! construction: `speed`, and the stride `speed * duration`.

use super::clips::{author_keys, locals, rest_position, rx, Contact, Timing};
use super::skin::smoothstep;
use crate::anim::pose::Poser;
use crate::clip::Clip;
use crate::skeleton::Skeleton;
use glam::{Quat, Vec3};
use std::f32::consts::PI;

/// One leg of a rig.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Leg {
    /// The leg's phase is the cycle's plus this (0 = its foot strikes the ground).
    pub offset: f32,
    /// Upper joint (hip or shoulder), middle joint (knee or elbow) and foot joint.
    pub joints: [usize; 3],
    /// A toes joint kept flat while the heel rises.
    pub toes: Option<usize>,
    /// Whether the middle joint bends forward (a knee) or backward (a dog's elbow).
    pub knee_forward: bool,
    /// Rest position of the support point, on the ground (y = 0) under the foot.
    pub support: Vec3,
}

/// The cycle's parameters.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Steps {
    /// Name, duration and keys.
    pub timing: Timing,
    /// Fraction of the cycle each foot is planted.
    pub duty: f32,
    /// Ground speed, metres per second.
    pub speed: f32,
    /// How far the root sits below the highest pose in which every planted foot is reached.
    pub dip: f32,
    /// Height of a run's flight above the line between toe-off and strike.
    pub lift: f32,
    /// Height of the foot's arc in swing, metres.
    pub clearance: f32,
    /// How far back the foot is pulled at mid-swing (a run's heel kick), metres.
    pub tuck: f32,
    /// Heel raise at toe-off, radians (the foot turns about its support point).
    pub push: f32,
    /// Peak toe lift in mid-swing, radians.
    pub toe_up: f32,
}

/// A leg's rest geometry in the sagittal plane.
#[derive(Clone, Copy, Debug)]
struct Bones {
    /// Lengths of the upper and lower bone in the y-z plane.
    l1: f32,
    l2: f32,
    /// Forward angles of the upper and lower bone at rest (0 = straight down, positive = forward).
    a1: f32,
    a2: f32,
    /// Rest positions of the foot joint and the support point.
    foot: Vec3,
}

/// Forward angle of a vector in the y-z plane: 0 pointing down, positive towards +Z.
fn forward_angle(v: Vec3) -> f32 {
    v.z.atan2(-v.y)
}

/// Rotation about X by `a` of a point in the y-z plane.
fn turn(v: Vec3, a: f32) -> Vec3 {
    rx(a) * v
}

impl Bones {
    fn new(skel: &Skeleton, leg: &Leg) -> Bones {
        let [h, k, a] = leg.joints.map(|j| rest_position(skel, j));
        let (v1, v2) = (k - h, a - k);
        Bones {
            l1: v1.y.hypot(v1.z),
            l2: v2.y.hypot(v2.z),
            a1: forward_angle(v1),
            a2: forward_angle(v2),
            foot: a,
        }
    }

    fn reach(&self) -> f32 {
        0.999 * (self.l1 + self.l2)
    }

    /// Rotations about X of the upper and middle joint (the upper one in model axes) that put the
    /// foot joint at `target` from the upper joint at `hip`.
    fn ik(&self, hip: Vec3, target: Vec3, knee_forward: bool) -> (f32, f32) {
        let d = Vec3::new(0.0, target.y - hip.y, target.z - hip.z);
        let lo = (self.l1 - self.l2).abs() + 1e-5;
        let dist = d.length().clamp(lo, self.reach());
        let phi = forward_angle(d);
        let cos_b = ((self.l1 * self.l1 + dist * dist - self.l2 * self.l2)
            / (2.0 * self.l1 * dist))
            .clamp(-1.0, 1.0);
        let cos_g = ((self.l2 * self.l2 + dist * dist - self.l1 * self.l1)
            / (2.0 * self.l2 * dist))
            .clamp(-1.0, 1.0);
        let (b, g) = (cos_b.acos(), cos_g.acos());
        let (upper, lower) = if knee_forward {
            (phi + b, phi - g)
        } else {
            (phi - b, phi + g)
        };
        // A rotation by r about X lowers a bone's forward angle by r.
        let r1 = self.a1 - upper;
        let r2 = self.a2 - lower - r1;
        (r1, r2)
    }
}

/// One leg's planted target at stance fraction `u`: the foot joint's position and the foot's pitch.
fn stance_target(steps: &Steps, leg: &Leg, bones: &Bones, u: f32) -> (Vec3, f32) {
    let travel = steps.speed * steps.duty * steps.timing.duration;
    let pitch = steps.push * smoothstep((u - 0.7) / 0.3);
    let support = leg.support + Vec3::Z * (travel * (0.5 - u));
    (support + turn(bones.foot - leg.support, pitch), pitch)
}

/// One leg's target at swing fraction `w`: the support point travels from where it left the ground
/// to where it will strike, raised by `clearance` and pulled back by `tuck` at mid-swing, while the
/// heel raise of toe-off unwinds and the toes lift.
fn swing_target(steps: &Steps, leg: &Leg, bones: &Bones, w: f32) -> (Vec3, f32) {
    let travel = steps.speed * steps.duty * steps.timing.duration;
    let arc = (PI * w).sin();
    let z = travel * (-0.5 + smoothstep(w)) - steps.tuck * arc;
    let support = leg.support + Vec3::new(0.0, steps.clearance * arc, z);
    let pitch = steps.push * (1.0 - smoothstep(w / 0.35)) - steps.toe_up * arc;
    (support + turn(bones.foot - leg.support, pitch), pitch)
}

/// Global positions and rotations of the joints for body rotations `rot` (legs as they are in `rot`)
/// with the root at rest.
fn frame(skel: &Skeleton, rot: &[Quat]) -> Vec<(Vec3, Quat)> {
    Poser::new(skel)
        .globals(&locals(skel, rot))
        .iter()
        .map(|m| {
            let (_, r, t) = m.to_scale_rotation_translation();
            (t.as_vec3(), r.as_quat())
        })
        .collect()
}

/// A clip of `steps` for legs `legs` under a body whose other joints `body(phase)` poses; `root` is
/// the skeleton's root joint, `contacts` the points that must not sink below the ground.
pub(crate) fn clip(
    skel: &Skeleton,
    root: usize,
    legs: &[Leg],
    steps: &Steps,
    contacts: &[Contact],
    body: impl Fn(f32) -> Vec<Quat>,
) -> Clip {
    let bones: Vec<Bones> = legs.iter().map(|l| Bones::new(skel, l)).collect();
    let duty = steps.duty;
    let phase_of = |leg: &Leg, p: f32| (p + leg.offset).rem_euclid(1.0);
    // The root's offset at `p` from the planted legs, None when none is planted (a flight).
    let root_offset = |p: f32| -> Option<f32> {
        let f = frame(skel, &body(p));
        let mut best: Option<f32> = None;
        for (leg, b) in legs.iter().zip(&bones) {
            let q = phase_of(leg, p);
            if q > duty + 1e-6 {
                continue;
            }
            let (target, _) = stance_target(steps, leg, b, (q / duty).min(1.0));
            let hip = f[leg.joints[0]].0;
            let dz = target.z - hip.z;
            let reach = b.reach();
            let up = if dz.abs() < reach {
                (reach * reach - dz * dz).sqrt()
            } else {
                0.0
            };
            let o = target.y + up - hip.y;
            best = Some(best.map_or(o, |x: f32| x.min(o)));
        }
        best.map(|o| o.min(0.0) - steps.dip)
    };
    // The rotations of a leg at `p` given the root offset there.
    let leg_pose = |rot: &mut [Quat], f: &[(Vec3, Quat)], leg: &Leg, b: &Bones, p: f32, dy: f32| {
        let q = phase_of(leg, p);
        let hip_at = |f: &[(Vec3, Quat)], dy: f32| f[leg.joints[0]].0 + Vec3::Y * dy;
        let (r1, r2, pitch, toes) = if q <= duty + 1e-6 {
            let (target, pitch) = stance_target(steps, leg, b, (q / duty).min(1.0));
            let (r1, r2) = b.ik(hip_at(f, dy), target, leg.knee_forward);
            (r1, r2, pitch, pitch)
        } else {
            let w = (q - duty) / (1.0 - duty);
            let (target, pitch) = swing_target(steps, leg, b, w);
            let (r1, r2) = b.ik(hip_at(f, dy), target, leg.knee_forward);
            let fold = steps.push * (1.0 - smoothstep(w / 0.35));
            (r1, r2, pitch, fold)
        };
        // The upper joint's rotation in model axes, whatever its parent's orientation.
        let parent = skel.parents[leg.joints[0]].map_or(Quat::IDENTITY, |p| f[p as usize].1);
        rot[leg.joints[0]] = parent.inverse() * rx(r1);
        rot[leg.joints[1]] = rx(r2);
        // The foot's pitch in model space is r1 + r2 + its own.
        rot[leg.joints[2]] = rx(pitch - r1 - r2);
        if let Some(t) = leg.toes {
            rot[t] = rx(-toes);
        }
    };

    let keys = steps.timing.keys.max(2);
    let phases: Vec<f32> = (0..keys).map(|k| k as f32 / keys as f32).collect();
    // Root offsets, with flights bridged linearly between their neighbours plus the lift.
    let planted: Vec<Option<f32>> = phases.iter().map(|&p| root_offset(p)).collect();
    let mut dys = vec![0.0f32; keys];
    for k in 0..keys {
        dys[k] = match planted[k] {
            Some(o) => o,
            None => {
                let prev = (1..keys).find_map(|i| planted[(k + keys - i) % keys].map(|o| (i, o)));
                let next = (1..keys).find_map(|i| planted[(k + i) % keys].map(|o| (i, o)));
                match (prev, next) {
                    (Some((i, a)), Some((j, b))) => {
                        let t = i as f32 / (i + j) as f32;
                        a + (b - a) * t + steps.lift * (PI * t).sin()
                    }
                    _ => 0.0,
                }
            }
        };
    }
    let poses = phases
        .iter()
        .zip(&dys)
        .map(|(&p, &dy)| {
            let mut rot = body(p);
            rot.resize(skel.joint_count(), Quat::IDENTITY);
            let f = frame(skel, &rot);
            for (leg, b) in legs.iter().zip(&bones) {
                leg_pose(&mut rot, &f, leg, b, p, dy);
            }
            (rot, dy)
        })
        .collect();
    author_keys(steps.timing, skel, root, contacts, poses)
}
