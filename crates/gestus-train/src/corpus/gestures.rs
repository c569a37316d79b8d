//! The synthetic corpus's planted gesture classes: each a prototype that
//! gives both arms' poses over the gesture's phase (0–1) and its amplitude,
//! with its duration distribution, its affect affinity and where its stroke
//! falls. [`super::synth`] chains, times and renders them.
//!
//! Written by hand: the planted shapes are this project's own test design.

use std::f64::consts::PI;

use gestus_core::animation::min_jerk;

/// One arm's pose: shoulder flexion (forward), abduction (sideways), elbow
/// flexion, degrees.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmPose {
    pub flex_deg: f64,
    pub abduct_deg: f64,
    pub elbow_deg: f64,
}

impl ArmPose {
    pub(crate) const REST: ArmPose = ArmPose {
        flex_deg: 5.0,
        abduct_deg: 8.0,
        elbow_deg: 15.0,
    };

    pub(crate) fn lerp(self, other: ArmPose, w: f64) -> ArmPose {
        ArmPose {
            flex_deg: self.flex_deg + (other.flex_deg - self.flex_deg) * w,
            abduct_deg: self.abduct_deg + (other.abduct_deg - self.abduct_deg) * w,
            elbow_deg: self.elbow_deg + (other.elbow_deg - self.elbow_deg) * w,
        }
    }
}

/// A planted gesture class.
pub struct Prototype {
    pub name: &'static str,
    pub mean_duration_s: f64,
    pub sd_duration_s: f64,
    /// Tilt of the choice probability by [A, V, D].
    pub affinity: [f64; 3],
    /// Where in the gesture (0–1) the stroke falls.
    pub stroke_u: f64,
    /// Whether the speaker talks through it.
    pub speech: bool,
    /// The [left, right] arm poses at phase `u` for amplitude `amp`.
    pub pose: fn(u: f64, amp: f64) -> [ArmPose; 2],
}

fn bump(u: f64) -> f64 {
    (PI * u).sin().powi(2)
}

/// The minimum-jerk reach from 0 at `x = a` to 1 at `x = b`.
pub(crate) fn reach(a: f64, b: f64, x: f64) -> f64 {
    min_jerk((x - a) / (b - a))
}

/// Preparation (the first 30 %), stroke and hold, retraction (the last
/// 30 %), each move a minimum-jerk reach.
fn plateau(u: f64) -> f64 {
    reach(0.0, 0.3, u) * (1.0 - reach(0.7, 1.0, u))
}

fn arm(flex_deg: f64, abduct_deg: f64, elbow_deg: f64) -> ArmPose {
    ArmPose {
        flex_deg,
        abduct_deg,
        elbow_deg,
    }
}

fn beat_right(u: f64, amp: f64) -> [ArmPose; 2] {
    let b = bump(u);
    [
        ArmPose::REST,
        arm(25.0 + 5.0 * b, 12.0, 70.0 + 35.0 * amp * b),
    ]
}

/// Beats out to the side: not a mirror of the right beat, so the two left
/// gestures (this and the raise) differ in more than one joint.
fn beat_left(u: f64, amp: f64) -> [ArmPose; 2] {
    let b = bump(u);
    [
        arm(15.0, 45.0 + 5.0 * b, 55.0 + 35.0 * amp * b),
        ArmPose::REST,
    ]
}

fn raise_left(u: f64, amp: f64) -> [ArmPose; 2] {
    let b = bump(u);
    [
        arm(
            30.0 + 45.0 * amp * b,
            15.0 + 20.0 * b,
            50.0 + 50.0 * amp * b,
        ),
        ArmPose::REST,
    ]
}

/// The eight prototypes, in class order.
pub const PROTOTYPES: [Prototype; 8] = [
    Prototype {
        name: "hold",
        mean_duration_s: 2.2,
        sd_duration_s: 0.6,
        affinity: [-1.5, 0.0, -1.0],
        stroke_u: 0.5,
        speech: false,
        pose: |u, _| {
            let sway = 2.0 * (2.0 * PI * u).sin();
            [arm(8.0, 8.0, 20.0 + sway), arm(8.0, 8.0, 20.0 - sway)]
        },
    },
    Prototype {
        name: "beat_right",
        mean_duration_s: 0.85,
        sd_duration_s: 0.15,
        affinity: [0.3, 0.0, 0.0],
        stroke_u: 0.5,
        speech: true,
        pose: beat_right,
    },
    Prototype {
        name: "beat_left",
        mean_duration_s: 0.85,
        sd_duration_s: 0.15,
        affinity: [0.3, 0.0, 0.0],
        stroke_u: 0.5,
        speech: true,
        pose: beat_left,
    },
    Prototype {
        name: "raise_both",
        mean_duration_s: 2.0,
        sd_duration_s: 0.4,
        affinity: [1.0, 0.3, 0.8],
        stroke_u: 0.3,
        speech: true,
        pose: |u, amp| {
            let p = plateau(u);
            let a = arm(
                30.0 + 50.0 * amp * p,
                12.0 + 8.0 * amp * p,
                40.0 + 50.0 * amp * p,
            );
            [a, a]
        },
    },
    Prototype {
        name: "open_arms",
        mean_duration_s: 2.3,
        sd_duration_s: 0.5,
        affinity: [1.2, 0.8, 0.5],
        stroke_u: 0.5,
        speech: true,
        pose: |u, amp| {
            let b = bump(u);
            let a = arm(
                20.0 + 20.0 * amp * b,
                35.0 + 40.0 * amp * b,
                30.0 + 30.0 * amp * b,
            );
            [a, a]
        },
    },
    Prototype {
        name: "point_right",
        mean_duration_s: 1.6,
        sd_duration_s: 0.3,
        affinity: [0.3, -0.3, 1.2],
        stroke_u: 0.3,
        speech: true,
        pose: |u, amp| {
            let p = plateau(u);
            [
                arm(5.0, 8.0, 30.0),
                arm(40.0 + 50.0 * amp * p, 15.0 + 10.0 * p, 20.0 - 10.0 * p),
            ]
        },
    },
    Prototype {
        name: "raise_left",
        mean_duration_s: 1.8,
        sd_duration_s: 0.35,
        affinity: [0.5, 0.0, 0.3],
        stroke_u: 0.5,
        speech: true,
        pose: raise_left,
    },
    Prototype {
        name: "beat_both",
        mean_duration_s: 0.95,
        sd_duration_s: 0.15,
        affinity: [0.8, 0.0, 0.5],
        stroke_u: 0.5,
        speech: true,
        pose: |u, amp| {
            let b = bump(u);
            let a = arm(30.0, 20.0, 85.0 + 30.0 * amp * b);
            [a, a]
        },
    },
];
