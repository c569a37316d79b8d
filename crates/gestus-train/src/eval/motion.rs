//! How arms move, in figures a person's motion capture can be held to:
//! `gestus motion-stats`, and the seam where synthesised and original
//! motion are compared. Offline; no delay.
//!
//! From a [`Bvh`] and its [`JointMap`], [`ArmTracks::from_bvh`] takes, per
//! frame and per arm, three tracks (nothing else of the skeleton is used):
//! - the **upper arm's orientation relative to the chest**, `C⁻¹·U` of the
//!   global rotations;
//! - the **forearm's orientation relative to the upper arm**, `U⁻¹·F`;
//! - the **wrist's position in the chest's frame**, `C⁻¹·p`, in metres.
//!
//! [`Speeds::from_tracks`] turns them into speeds at the motion's own frame
//! rate, one value per pair of consecutive frames (n − 1 per arm):
//! - upper-arm and forearm angular speed: the angle of `q_t⁻¹·q_{t+1}` ×
//!   fps, in °/s;
//! - hand speed: `|p_{t+1} − p_t|` × fps, in m/s.
//!
//! [`MotionStats::from_speeds`] gives the figures: percentiles 50, 90 and 99
//! of each speed, both arms pooled; and **movement peaks per minute**: the
//! mean of the two hands' speeds, smoothed by a 0.1 s moving average, and
//! its peaks of topographic prominence ≥ 0.15 m/s ([`find_peaks`], as
//! `scipy.signal.find_peaks(x, prominence=0.15)` finds them), per minute of
//! motion. [`markdown`] prints them as a table (with A/B ratios for two
//! motions) and [`write_svg`] draws the speed distributions side by side and
//! the wrists' height and forward position over the first 10 s.
//!
//! Choices:
//! - **The chest** is the nearest common ancestor of the two upper arms
//!   (ZEGGS `Spine3`, CMU `thorax`, SMPL-X `spine3`, gestus's `Spine1`): the
//!   parent of the shoulder (clavicle) joints without relying on their
//!   names, so clavicle motion counts as upper-arm motion.
//! - **The wrist** is the hand joint of the map; a map without hands takes
//!   the forearm's first child joint, else its first end site.
//! - **Units**: BVH does not state them. Unless given ([`Units`]), they are
//!   read off the arm: an upper arm plus forearm (the rest-pose offsets of
//!   the forearm and wrist joints) longer than 5 units is in centimetres
//!   (a person's is about 0.55 m), else in metres.
//! - **Frame rate**: [`Bvh::nominal_frame_time_s`] (0.033333 s is 30 fps).
//! - **Percentiles** interpolate linearly between order statistics (numpy's
//!   default): rank `p/100 · (n − 1)`.
//! - **Smoothing** keeps whole windows only (numpy's `mode="valid"`): the
//!   window is `round(0.1 s · fps)` frames, at least 1 (3 at 30 fps, 4 at
//!   40 fps), and a minute is the motion's frames ÷ fps ÷ 60.
//! - **Up and forward** (for the pose strip only): lateral is the left upper
//!   arm minus the right in the chest's rest frame, up the shoulders' mean
//!   direction from the chest made orthogonal to it, forward lateral × up
//!   (right-handed axes: +Z for a Y-up skeleton facing +Z).

use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use plotters::prelude::*;

use super::stats::percentile;
use gestus_core::animation::Pose;
use gestus_core::mocap::{ArmBone, Bvh, JointMap, JointMapError, Skeleton};
use gestus_core::model::SkeletonSpec;

/// Peaks of the smoothed mean hand speed count from this prominence, m/s.
pub const PEAK_PROMINENCE_M_S: f64 = 0.15;
/// The moving average before peak finding, seconds.
pub const SMOOTHING_S: f64 = 0.1;
/// The pose strip of [`write_svg`] shows this many seconds.
pub const STRIP_S: f64 = 10.0;

/// Why a motion's arm tracks could not be taken.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MotionError {
    #[error("no arm joints: {0}")]
    Joints(#[from] JointMapError),
    #[error("the two upper arms `{left}` and `{right}` share no ancestor to take as the chest")]
    NoChest { left: String, right: String },
    #[error("the forearm `{0}` has no hand joint, child joint or end site to take as the wrist")]
    NoWrist(String),
    #[error("{0} frame(s): speeds need at least 2")]
    TooShort(usize),
    #[error("the model's skeleton: {0}")]
    Model(#[from] gestus_core::model::ModelError),
    #[error("the model's skeleton: {0}")]
    Bvh(#[from] gestus_core::mocap::BvhError),
}

/// The length unit of a skeleton's offsets and positions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    Metres,
    Centimetres,
}

impl Units {
    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
        }
    }

    /// The units of `skeleton`, read off the arm (see the module doc).
    pub fn infer(skeleton: &Skeleton, map: &JointMap) -> Units {
        let j = skeleton.joints();
        let arm: f64 = [ArmBone::LeftLowerArm, ArmBone::RightLowerArm]
            .into_iter()
            .filter_map(|b| map.joint(b))
            .map(|f| {
                let wrist = wrist_offset(skeleton, map, f).map_or(0.0, |o| o.norm());
                j[f].offset.norm() + wrist
            })
            .fold(0.0, f64::max);
        if arm > 5.0 {
            Units::Centimetres
        } else {
            Units::Metres
        }
    }
}

/// A unit name that is not one of [`Units`]'s.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("unknown units `{0}` (cm or m)")]
pub struct UnknownUnits(pub String);

impl FromStr for Units {
    type Err = UnknownUnits;
    fn from_str(s: &str) -> Result<Self, UnknownUnits> {
        match s.to_ascii_lowercase().as_str() {
            "m" => Ok(Units::Metres),
            "cm" => Ok(Units::Centimetres),
            _ => Err(UnknownUnits(s.to_string())),
        }
    }
}

impl std::fmt::Display for Units {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Units::Metres => "m",
            Units::Centimetres => "cm",
        })
    }
}

/// One arm's tracks, a value per frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArmTrack {
    /// The upper arm's orientation relative to the chest.
    pub upper_arm: Vec<UnitQuaternion<f64>>,
    /// The forearm's orientation relative to the upper arm.
    pub forearm: Vec<UnitQuaternion<f64>>,
    /// The wrist's position in the chest's frame, metres.
    pub wrist_m: Vec<Vector3<f64>>,
}

/// Both arms' tracks at the motion's frame rate.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmTracks {
    pub fps: f64,
    pub left: ArmTrack,
    pub right: ArmTrack,
    /// Unit "up" and "forward" in the chest's frame (for the pose strip).
    pub up: Vector3<f64>,
    pub forward: Vector3<f64>,
}

/// The wrist's offset from forearm joint `f` (the hand joint's, else the
/// first child's, else the first end site's), `None` if it has none.
fn wrist_offset(skeleton: &Skeleton, map: &JointMap, f: usize) -> Option<Vector3<f64>> {
    let hand = [ArmBone::LeftHand, ArmBone::RightHand]
        .into_iter()
        .filter_map(|b| map.joint(b))
        .find(|&h| skeleton.joints()[h].parent == Some(f));
    hand.or_else(|| skeleton.joints().iter().position(|j| j.parent == Some(f)))
        .map(|h| skeleton.joints()[h].offset)
        .or_else(|| {
            skeleton
                .end_sites()
                .iter()
                .find(|e| e.parent == f)
                .map(|e| e.offset)
        })
}

/// Where the wrist of one arm is: a joint, or a point fixed to the forearm.
#[derive(Clone, Copy)]
enum Wrist {
    Joint(usize),
    EndSite(usize, Vector3<f64>),
}

struct ArmJoints {
    upper: usize,
    forearm: usize,
    wrist: Wrist,
}

fn arm_joints(
    skeleton: &Skeleton,
    map: &JointMap,
    [u, f, h]: [ArmBone; 3],
) -> Result<ArmJoints, MotionError> {
    // Required bones are always mapped.
    let upper = map.joint(u).ok_or(JointMapError::NotDetected {
        convention: map.source(),
        missing: vec![u.spec_key().to_string()],
    })?;
    let forearm = map.joint(f).ok_or(JointMapError::NotDetected {
        convention: map.source(),
        missing: vec![f.spec_key().to_string()],
    })?;
    let joints = skeleton.joints();
    let wrist = match map
        .joint(h)
        .or_else(|| joints.iter().position(|j| j.parent == Some(forearm)))
    {
        Some(j) => Wrist::Joint(j),
        None => match skeleton.end_sites().iter().find(|e| e.parent == forearm) {
            Some(e) => Wrist::EndSite(forearm, e.offset),
            None => return Err(MotionError::NoWrist(joints[forearm].name.clone())),
        },
    };
    Ok(ArmJoints {
        upper,
        forearm,
        wrist,
    })
}

/// The nearest common ancestor of `a` and `b`, neither of them itself.
fn common_ancestor(skeleton: &Skeleton, a: usize, b: usize) -> Option<usize> {
    let joints = skeleton.joints();
    let mut c = joints[a].parent;
    while let Some(j) = c {
        if skeleton.is_ancestor(j, b) && j != b {
            return Some(j);
        }
        c = joints[j].parent;
    }
    None
}

/// Joint `j`'s rest position in the frame of its ancestor `chest`.
fn rest_from(skeleton: &Skeleton, chest: usize, mut j: usize) -> Vector3<f64> {
    let joints = skeleton.joints();
    let mut p = Vector3::zeros();
    while j != chest {
        p += joints[j].offset;
        match joints[j].parent {
            Some(q) => j = q,
            None => break,
        }
    }
    p
}

impl ArmTracks {
    /// The tracks of `poses` (one per frame, `spec.arm_bones` order, the
    /// rest of the skeleton at rest) on a model's skeleton `spec`, at
    /// `fps`: how `gestus eval` measures synthesised and original motion.
    pub fn from_poses(spec: &SkeletonSpec, poses: &[Pose], fps: f64) -> Result<Self, MotionError> {
        let skeleton = spec.to_skeleton()?;
        let map = JointMap::detect(&skeleton)?;
        let mut bvh = Bvh::rest(skeleton, 1.0 / fps, poses.len())?;
        for (k, pose) in poses.iter().enumerate() {
            let rotations = bvh.rotations_mut(k);
            for (slot, &(_, joint)) in pose.iter().zip(&spec.arm_bones) {
                rotations[joint] = *slot;
            }
        }
        let units = if spec.units == "m" {
            Units::Metres
        } else {
            Units::Centimetres
        };
        Self::from_bvh(&bvh, &map, Some(units))
    }

    /// The tracks of `bvh`'s arms, `map`'s joints, in `units` (inferred
    /// from the skeleton when `None`).
    pub fn from_bvh(bvh: &Bvh, map: &JointMap, units: Option<Units>) -> Result<Self, MotionError> {
        let skeleton = bvh.skeleton();
        if bvh.frames() < 2 {
            return Err(MotionError::TooShort(bvh.frames()));
        }
        let left = arm_joints(
            skeleton,
            map,
            [
                ArmBone::LeftUpperArm,
                ArmBone::LeftLowerArm,
                ArmBone::LeftHand,
            ],
        )?;
        let right = arm_joints(
            skeleton,
            map,
            [
                ArmBone::RightUpperArm,
                ArmBone::RightLowerArm,
                ArmBone::RightHand,
            ],
        )?;
        let chest = common_ancestor(skeleton, left.upper, right.upper).ok_or_else(|| {
            MotionError::NoChest {
                left: skeleton.joints()[left.upper].name.clone(),
                right: skeleton.joints()[right.upper].name.clone(),
            }
        })?;
        let scale = units
            .unwrap_or_else(|| Units::infer(skeleton, map))
            .metres();

        let lateral = (rest_from(skeleton, chest, left.upper)
            - rest_from(skeleton, chest, right.upper))
        .try_normalize(1e-12)
        .unwrap_or_else(Vector3::x);
        let mid = (rest_from(skeleton, chest, left.upper)
            + rest_from(skeleton, chest, right.upper))
            / 2.0;
        let up = (mid - lateral * mid.dot(&lateral))
            .try_normalize(1e-12)
            .unwrap_or_else(|| {
                let y = Vector3::y();
                (y - lateral * y.dot(&lateral))
                    .try_normalize(1e-12)
                    .unwrap_or_else(Vector3::z)
            });
        let forward = lateral.cross(&up);

        let mut tracks = ArmTracks {
            fps: 1.0 / bvh.nominal_frame_time_s(),
            left: ArmTrack::default(),
            right: ArmTrack::default(),
            up,
            forward,
        };
        for frame in 0..bvh.frames() {
            let g = bvh.global_transforms(frame);
            let c: &Isometry3<f64> = &g[chest];
            for (arm, track) in [(&left, &mut tracks.left), (&right, &mut tracks.right)] {
                let u = &g[arm.upper];
                let f = &g[arm.forearm];
                let wrist: Point3<f64> = match arm.wrist {
                    Wrist::Joint(j) => g[j].translation.vector.into(),
                    Wrist::EndSite(j, offset) => g[j] * Point3::from(offset),
                };
                track.upper_arm.push(c.rotation.inverse() * u.rotation);
                track.forearm.push(u.rotation.inverse() * f.rotation);
                track
                    .wrist_m
                    .push(c.inverse_transform_point(&wrist).coords * scale);
            }
        }
        Ok(tracks)
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.left.wrist_m.len()
    }
}

/// The angle between two rotations, radians (precise near zero).
pub fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let d = a.inverse() * b;
    2.0 * d.imag().norm().atan2(d.w.abs())
}

/// The speed series of a motion, one value per pair of consecutive frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Speeds {
    pub fps: f64,
    /// Frames of the motion (one more than each arm's speed values).
    pub frames: usize,
    /// Upper-arm angular speed, °/s: the left arm's values, then the right's.
    pub upper_arm_deg_s: Vec<f64>,
    /// Forearm angular speed, °/s, left then right.
    pub forearm_deg_s: Vec<f64>,
    /// Hand speed, m/s, left then right.
    pub hand_m_s: Vec<f64>,
    /// The mean of the two hands' speeds, m/s, per pair of frames.
    pub mean_hand_m_s: Vec<f64>,
}

impl Speeds {
    /// The speeds of `tracks` (see the module doc).
    pub fn from_tracks(tracks: &ArmTracks) -> Self {
        let fps = tracks.fps;
        let angular = |q: &[UnitQuaternion<f64>]| -> Vec<f64> {
            q.windows(2)
                .map(|w| angle_between(&w[0], &w[1]).to_degrees() * fps)
                .collect()
        };
        let linear = |p: &[Vector3<f64>]| -> Vec<f64> {
            p.windows(2).map(|w| (w[1] - w[0]).norm() * fps).collect()
        };
        let (l, r) = (&tracks.left, &tracks.right);
        let left_hand = linear(&l.wrist_m);
        let right_hand = linear(&r.wrist_m);
        let mean_hand_m_s = left_hand
            .iter()
            .zip(&right_hand)
            .map(|(a, b)| (a + b) / 2.0)
            .collect();
        Speeds {
            fps,
            frames: tracks.frames(),
            upper_arm_deg_s: [angular(&l.upper_arm), angular(&r.upper_arm)].concat(),
            forearm_deg_s: [angular(&l.forearm), angular(&r.forearm)].concat(),
            hand_m_s: [left_hand, right_hand].concat(),
            mean_hand_m_s,
        }
    }
}

/// Percentiles 50, 90 and 99 of a speed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
}

impl Percentiles {
    /// Of `values` (NaN if empty).
    pub fn of(values: &[f64]) -> Self {
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Percentiles {
            p50: percentile(&sorted, 50.0),
            p90: percentile(&sorted, 90.0),
            p99: percentile(&sorted, 99.0),
        }
    }
}

/// The means of every whole window of `window` consecutive values
/// (numpy's `convolve(x, ones(w)/w, mode="valid")`); empty if `x` is
/// shorter than the window.
pub fn moving_average(x: &[f64], window: usize) -> Vec<f64> {
    let w = window.max(1);
    x.windows(w)
        .map(|s| s.iter().sum::<f64>() / w as f64)
        .collect()
}

/// The indices of the peaks of `x` whose topographic prominence is at least
/// `min_prominence`, as `scipy.signal.find_peaks(x, prominence=…)` finds
/// them: a peak is a sample (the middle one, rounding down, of a flat top)
/// above its neighbours on both sides, never the first or last sample; its
/// prominence is its height above the higher of the two lowest points
/// reached on each side before the signal rises above the peak (or ends).
pub fn find_peaks(x: &[f64], min_prominence: f64) -> Vec<usize> {
    local_maxima(x)
        .into_iter()
        .filter(|&i| prominence(x, i) >= min_prominence)
        .collect()
}

/// scipy's `_local_maxima_1d`: strict rises and falls around flat tops.
fn local_maxima(x: &[f64]) -> Vec<usize> {
    let mut peaks = Vec::new();
    if x.len() < 3 {
        return peaks;
    }
    let last = x.len() - 1;
    let mut i = 1;
    while i < last {
        if x[i - 1] < x[i] {
            let mut ahead = i + 1;
            while ahead < last && x[ahead] == x[i] {
                ahead += 1;
            }
            if x[ahead] < x[i] {
                peaks.push((i + ahead - 1) / 2);
                i = ahead;
                continue;
            }
        }
        i += 1;
    }
    peaks
}

/// scipy's `_peak_prominences` without a window.
fn prominence(x: &[f64], peak: usize) -> f64 {
    let top = x[peak];
    let mut left_min = top;
    let mut i = peak;
    loop {
        if x[i] > top {
            break;
        }
        left_min = left_min.min(x[i]);
        if i == 0 {
            break;
        }
        i -= 1;
    }
    let mut right_min = top;
    for &v in &x[peak..] {
        if v > top {
            break;
        }
        right_min = right_min.min(v);
    }
    top - left_min.max(right_min)
}

/// The figures of one motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionStats {
    pub fps: f64,
    pub frames: usize,
    pub duration_s: f64,
    pub upper_arm_deg_s: Percentiles,
    pub forearm_deg_s: Percentiles,
    pub hand_m_s: Percentiles,
    /// Peaks of the smoothed mean hand speed.
    pub peaks: usize,
    pub peaks_per_minute: f64,
}

impl MotionStats {
    /// The figures of `speeds` (see the module doc).
    pub fn from_speeds(speeds: &Speeds) -> Self {
        let window = ((SMOOTHING_S * speeds.fps).round() as usize).max(1);
        let smooth = moving_average(&speeds.mean_hand_m_s, window);
        let peaks = find_peaks(&smooth, PEAK_PROMINENCE_M_S).len();
        let duration_s = speeds.frames as f64 / speeds.fps;
        MotionStats {
            fps: speeds.fps,
            frames: speeds.frames,
            duration_s,
            upper_arm_deg_s: Percentiles::of(&speeds.upper_arm_deg_s),
            forearm_deg_s: Percentiles::of(&speeds.forearm_deg_s),
            hand_m_s: Percentiles::of(&speeds.hand_m_s),
            peaks,
            peaks_per_minute: peaks as f64 / (duration_s / 60.0),
        }
    }

    /// The figures of `tracks`.
    pub fn from_tracks(tracks: &ArmTracks) -> Self {
        Self::from_speeds(&Speeds::from_tracks(tracks))
    }

    /// The figures of several motions pooled (as `gestus eval` reports its
    /// held-out sessions): percentiles over every value of every motion,
    /// peaks counted in each motion and divided by their total minutes.
    /// `None` for no motions.
    pub fn pooled(motions: &[Speeds]) -> Option<Self> {
        let first = motions.first()?;
        let all = |f: fn(&Speeds) -> &Vec<f64>| -> Vec<f64> {
            motions.iter().flat_map(|m| f(m).iter().copied()).collect()
        };
        let peaks: usize = motions.iter().map(|m| Self::from_speeds(m).peaks).sum();
        let frames: usize = motions.iter().map(|m| m.frames).sum();
        let duration_s: f64 = motions.iter().map(|m| m.frames as f64 / m.fps).sum();
        Some(MotionStats {
            fps: first.fps,
            frames,
            duration_s,
            upper_arm_deg_s: Percentiles::of(&all(|m| &m.upper_arm_deg_s)),
            forearm_deg_s: Percentiles::of(&all(|m| &m.forearm_deg_s)),
            hand_m_s: Percentiles::of(&all(|m| &m.hand_m_s)),
            peaks,
            peaks_per_minute: peaks as f64 / (duration_s / 60.0),
        })
    }

    /// The figures in table order: name (with unit), value.
    pub fn rows(&self) -> [(&'static str, f64); 10] {
        let (h, u, f) = (self.hand_m_s, self.upper_arm_deg_s, self.forearm_deg_s);
        [
            ("hand speed p50 (m/s)", h.p50),
            ("hand speed p90 (m/s)", h.p90),
            ("hand speed p99 (m/s)", h.p99),
            ("upper-arm angular speed p50 (°/s)", u.p50),
            ("upper-arm angular speed p90 (°/s)", u.p90),
            ("upper-arm angular speed p99 (°/s)", u.p99),
            ("forearm angular speed p50 (°/s)", f.p50),
            ("forearm angular speed p90 (°/s)", f.p90),
            ("forearm angular speed p99 (°/s)", f.p99),
            ("movement peaks per minute", self.peaks_per_minute),
        ]
    }
}

/// A figure as the table prints it: m/s with 2 decimals, the rest with 1.
fn figure(name: &str, v: f64) -> String {
    if name.contains("m/s") {
        format!("{v:.2}")
    } else {
        format!("{v:.1}")
    }
}

/// The figures of one or more named motions as a Markdown table, one
/// column per motion, and with exactly two a column of the ratios A/B.
pub fn markdown(motions: &[(&str, &MotionStats)]) -> String {
    let mut out = String::new();
    let _ = write!(out, "| figure |");
    for (name, _) in motions {
        let _ = write!(out, " {name} |");
    }
    let ratio = motions.len() == 2;
    if ratio {
        out.push_str(" A/B |");
    }
    out.push_str("\n|---|");
    for _ in 0..motions.len() + usize::from(ratio) {
        out.push_str("---:|");
    }
    out.push('\n');
    let mut context = |label: &str, f: &dyn Fn(&MotionStats) -> String| {
        let _ = write!(out, "| {label} |");
        for (_, s) in motions {
            let _ = write!(out, " {} |", f(s));
        }
        if ratio {
            out.push_str(" |");
        }
        out.push('\n');
    };
    context("frames (fps)", &|s| format!("{} ({:.0})", s.frames, s.fps));
    context("duration (s)", &|s| format!("{:.2}", s.duration_s));
    let rows: Vec<_> = motions.iter().map(|(_, s)| s.rows()).collect();
    let names = rows.first().map(|r| r.map(|(name, _)| name));
    for (k, name) in names.into_iter().flatten().enumerate() {
        let _ = write!(out, "| {name} |");
        for r in &rows {
            let _ = write!(out, " {} |", figure(name, r[k].1));
        }
        if ratio {
            let (a, b) = (rows[0][k].1, rows[1][k].1);
            let _ = write!(out, " {:.2} |", a / b);
        }
        out.push('\n');
    }
    out
}

/// What plotters reports (its error type is generic over the backend).
pub type PlotError = Box<dyn std::error::Error + Send + Sync>;

const COLOURS: [RGBColor; 4] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
];

/// A named motion for [`write_svg`].
pub struct Plotted<'a> {
    pub name: &'a str,
    pub tracks: &'a ArmTracks,
    pub speeds: &'a Speeds,
}

/// The fraction of `values` in each of `bins` equal bins over [0, top).
fn histogram(values: &[f64], top: f64, bins: usize) -> Vec<(f64, f64)> {
    let mut counts = vec![0usize; bins];
    for &v in values {
        let b = ((v / top) * bins as f64).floor();
        if b >= 0.0 && (b as usize) < bins {
            counts[b as usize] += 1;
        }
    }
    let n = values.len().max(1) as f64;
    counts
        .iter()
        .enumerate()
        .map(|(b, &c)| ((b as f64 + 0.5) * top / bins as f64, c as f64 / n))
        .collect()
}

/// The SVG at `path`: on top, the three speed distributions with every
/// motion's histogram in one panel each; below, one strip per motion (the
/// first above the second): the wrists' height and forward position in the
/// chest's frame over the first [`STRIP_S`] seconds.
pub fn write_svg(path: &Path, motions: &[Plotted<'_>]) -> Result<(), PlotError> {
    const BINS: usize = 40;
    let width = 1200;
    let height = 340 + 240 * motions.len() as u32;
    let root = SVGBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(36);
    title.titled(
        "Arm motion: speed distributions (both arms pooled) and the wrists over the first 10 s",
        ("sans-serif", 18),
    )?;
    let (top, strips) = body.split_vertically(300);
    type Pick = fn(&Speeds) -> &[f64];
    let panels: [(&str, &str, Pick); 3] = [
        ("hand speed", "m/s", |s| s.hand_m_s.as_slice()),
        ("upper-arm angular speed", "°/s", |s| {
            s.upper_arm_deg_s.as_slice()
        }),
        ("forearm angular speed", "°/s", |s| {
            s.forearm_deg_s.as_slice()
        }),
    ];
    for (area, (name, unit, pick)) in top.split_evenly((1, 3)).iter().zip(panels) {
        // The axis ends past the highest 99th percentile, so tails show.
        let end = motions
            .iter()
            .map(|m| Percentiles::of(pick(m.speeds)).p99)
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
            .max(1e-6)
            * 1.25;
        let series: Vec<Vec<(f64, f64)>> = motions
            .iter()
            .map(|m| histogram(pick(m.speeds), end, BINS))
            .collect();
        let peak = series
            .iter()
            .flatten()
            .map(|p| p.1)
            .fold(0.0, f64::max)
            .max(1e-6);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name} ({unit})"), ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(44)
            .build_cartesian_2d(0.0..end, 0.0..peak * 1.1)?;
        chart
            .configure_mesh()
            .x_desc(unit)
            .y_desc("fraction of frames")
            .x_labels(6)
            .y_labels(5)
            .draw()?;
        for (k, (m, points)) in motions.iter().zip(series).enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
                .label(m.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .draw()?;
    }
    let strip_areas = strips.split_evenly((motions.len().max(1), 1));
    for (area, m) in strip_areas.iter().zip(motions) {
        let t = m.tracks;
        let n = t.frames().min((STRIP_S * t.fps).ceil() as usize);
        type Direction = fn(&ArmTracks) -> Vector3<f64>;
        let lines: [(&str, &ArmTrack, Direction, RGBColor); 4] = [
            ("left wrist height", &t.left, |t| t.up, COLOURS[1]),
            ("right wrist height", &t.right, |t| t.up, COLOURS[2]),
            (
                "left wrist forward",
                &t.left,
                |t| t.forward,
                RGBColor(255, 127, 14),
            ),
            ("right wrist forward", &t.right, |t| t.forward, COLOURS[3]),
        ];
        let values: Vec<Vec<(f64, f64)>> = lines
            .iter()
            .map(|(_, arm, axis, _)| {
                let a = axis(t);
                arm.wrist_m[..n]
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (i as f64 / t.fps, p.dot(&a)))
                    .collect()
            })
            .collect();
        let (lo, hi) = values
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo - 0.05, hi + 0.05)
        } else {
            (-1.0, 1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{}: wrists in the chest's frame (m)", m.name),
                ("sans-serif", 14),
            )
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(44)
            .build_cartesian_2d(0.0..STRIP_S, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("m")
            .x_labels(11)
            .y_labels(5)
            .draw()?;
        for ((label, _, _, colour), points) in lines.iter().zip(values) {
            let colour = *colour;
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(1)))?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestus_core::mocap::Axis;
    use gestus_core::mocap::{Channel, EndSite, Joint};

    /// Hips → Spine (the chest) → {Left,Right}Shoulder → Arm → ForeArm →
    /// Hand, in cm: upper arm 30, forearm 25 along ±X.
    fn skeleton() -> Skeleton {
        let rot = vec![
            Channel::Rotation(Axis::Z),
            Channel::Rotation(Axis::Y),
            Channel::Rotation(Axis::X),
        ];
        let mut joints = vec![
            Joint {
                name: "Hips".into(),
                parent: None,
                offset: Vector3::new(0.0, 100.0, 0.0),
                channels: rot.clone(),
            },
            Joint {
                name: "Spine".into(),
                parent: Some(0),
                offset: Vector3::new(0.0, 30.0, 0.0),
                channels: rot.clone(),
            },
        ];
        let mut ends = Vec::new();
        for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
            let mut parent = 1;
            for (name, len) in [
                ("Shoulder", 5.0),
                ("Arm", 10.0),
                ("ForeArm", 30.0),
                ("Hand", 25.0),
            ] {
                let offset = if name == "Shoulder" {
                    Vector3::new(x * len, 15.0, 0.0)
                } else {
                    Vector3::new(x * len, 0.0, 0.0)
                };
                joints.push(Joint {
                    name: format!("{side}{name}"),
                    parent: Some(parent),
                    offset,
                    channels: rot.clone(),
                });
                parent = joints.len() - 1;
            }
            ends.push(EndSite {
                parent,
                offset: Vector3::new(x * 8.0, 0.0, 0.0),
            });
        }
        Skeleton::new(joints, ends).unwrap()
    }

    /// 2 s at 40 fps; `pose(joint name, t)` sets local rotations.
    fn motion(pose: impl Fn(&str, f64) -> UnitQuaternion<f64>) -> Bvh {
        let s = skeleton();
        let names: Vec<String> = s.joints().iter().map(|j| j.name.clone()).collect();
        let mut bvh = Bvh::rest(s, 0.025, 80).unwrap();
        for f in 0..80 {
            let t = f as f64 * 0.025;
            for (q, name) in bvh.rotations_mut(f).iter_mut().zip(&names) {
                *q = pose(name.as_str(), t);
            }
        }
        bvh
    }

    fn stats(bvh: &Bvh) -> (ArmTracks, MotionStats) {
        let map = JointMap::detect(bvh.skeleton()).unwrap();
        let tracks = ArmTracks::from_bvh(bvh, &map, None).unwrap();
        let s = MotionStats::from_tracks(&tracks);
        (tracks, s)
    }

    fn all(p: Percentiles, want: f64, tol: f64) {
        for v in [p.p50, p.p90, p.p99] {
            assert!((v - want).abs() < tol, "{p:?} want {want}");
        }
    }

    #[test]
    fn an_upper_arm_turning_at_90_deg_s_gives_90_at_every_percentile() {
        // Both upper arms turn about different axes at 90 °/s, the chest
        // and clavicle turn too: only the motion relative to the chest counts.
        let bvh = motion(|name, t| match name {
            "LeftArm" => {
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), (90.0 * t).to_radians())
            }
            "RightArm" => {
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (-90.0 * t).to_radians())
            }
            "Hips" => UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (40.0 * t).to_radians()),
            "Spine" => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), (25.0 * t).to_radians()),
            _ => UnitQuaternion::identity(),
        });
        let (tracks, s) = stats(&bvh);
        assert_eq!(tracks.fps, 40.0);
        all(s.upper_arm_deg_s, 90.0, 1e-6);
        all(s.forearm_deg_s, 0.0, 1e-6);
    }

    #[test]
    fn a_forearm_turning_at_200_deg_s_gives_200_whatever_the_upper_arm_does() {
        let bvh = motion(|name, t| match name {
            "LeftForeArm" | "RightForeArm" => {
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), (200.0 * t).to_radians())
            }
            "LeftArm" => {
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (50.0 * t).to_radians())
            }
            _ => UnitQuaternion::identity(),
        });
        let (_, s) = stats(&bvh);
        all(s.forearm_deg_s, 200.0, 1e-6);
    }

    #[test]
    fn a_hand_on_a_circle_moves_at_the_chord_speed_in_metres() {
        // The whole arm (shoulder to wrist 30 + 25 cm) swings about the
        // shoulder at 60 °/s: each frame the wrist moves a chord of
        // 2 r sin(Δθ/2), in m.
        let w = 60.0f64.to_radians();
        let bvh = motion(|name, t| match name {
            "LeftArm" | "RightArm" => UnitQuaternion::from_axis_angle(&Vector3::z_axis(), w * t),
            _ => UnitQuaternion::identity(),
        });
        let (tracks, s) = stats(&bvh);
        let chord = 2.0 * 0.55 * (w * 0.025 / 2.0).sin() * 40.0;
        all(s.hand_m_s, chord, 1e-9);
        assert!((chord - 0.55 * w).abs() < 1e-3);
        // In the chest's rest frame: up is +Y, forward +Z.
        assert!((tracks.up - Vector3::y()).norm() < 1e-12);
        assert!((tracks.forward - Vector3::z()).norm() < 1e-12);
        // Given units override the inferred ones.
        let map = JointMap::detect(bvh.skeleton()).unwrap();
        let metres = ArmTracks::from_bvh(&bvh, &map, Some(Units::Metres)).unwrap();
        let s_m = MotionStats::from_tracks(&metres);
        all(s_m.hand_m_s, chord * 100.0, 1e-6);
    }

    #[test]
    fn units_are_inferred_from_the_arm_length() {
        let s = skeleton();
        let map = JointMap::detect(&s).unwrap();
        assert_eq!(Units::infer(&s, &map), Units::Centimetres);
        let joints: Vec<Joint> = s
            .joints()
            .iter()
            .map(|j| Joint {
                offset: j.offset * 0.01,
                ..j.clone()
            })
            .collect();
        let m = Skeleton::new(joints, s.end_sites().to_vec()).unwrap();
        assert_eq!(Units::infer(&m, &map), Units::Metres);
        assert_eq!("CM".parse::<Units>(), Ok(Units::Centimetres));
        assert!("mm".parse::<Units>().is_err());
    }

    #[test]
    fn peaks_count_from_a_prominence_of_0_15() {
        // Bumps of 0.5, 0.3, 0.149 (too low), 0.2 over a baseline of 0.1;
        // then a big peak with a shoulder 0.05 prominent, then a flat top.
        let x = [
            0.1, 0.6, 0.1, 0.4, 0.1, 0.249, 0.1, 0.3, 0.1, 1.0, 0.9, 0.95, 0.1, 0.5, 0.5, 0.5, 0.1,
        ];
        let peaks = find_peaks(&x, PEAK_PROMINENCE_M_S);
        assert_eq!(peaks, vec![1, 3, 7, 9, 14]);
        assert!((prominence(&x, 5) - 0.149).abs() < 1e-12);
        assert!((prominence(&x, 11) - 0.05).abs() < 1e-12);
        // A peak's base on each side is the lowest point before higher
        // ground: the 0.4 stands 0.3 above the valleys beside it.
        assert!((prominence(&x, 3) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn peaks_per_minute_from_a_mean_hand_speed() {
        // 30 s at 40 fps of a mean hand speed with a bump every 1.5 s, each
        // 0.5 s wide: 14 of 0.3 m/s and 6 (every third) of 0.14 m/s, which
        // do not count.
        let fps = 40.0;
        let n = 1200;
        let mean: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fps;
                let k = (t / 1.5).floor() as usize;
                let phase = t - k as f64 * 1.5;
                let h = if k % 3 == 2 { 0.14 } else { 0.3 };
                if phase < 0.5 {
                    0.2 + h * (std::f64::consts::PI * phase / 0.5).sin()
                } else {
                    0.2
                }
            })
            .collect();
        let speeds = Speeds {
            fps,
            frames: n + 1,
            upper_arm_deg_s: vec![1.0],
            forearm_deg_s: vec![1.0],
            hand_m_s: vec![1.0],
            mean_hand_m_s: mean,
        };
        let s = MotionStats::from_speeds(&speeds);
        assert_eq!(s.peaks, 14);
        assert!((s.peaks_per_minute - 14.0 / ((n + 1) as f64 / fps / 60.0)).abs() < 1e-9);
    }

    #[test]
    fn percentiles_interpolate_like_numpy() {
        let v: Vec<f64> = (0..=10).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 5.0);
        assert!((percentile(&v, 99.0) - 9.9).abs() < 1e-12);
        assert!((percentile(&[1.0, 2.0], 90.0) - 1.9).abs() < 1e-12);
        assert!(percentile(&[], 50.0).is_nan());
        assert_eq!(
            moving_average(&[1.0, 2.0, 3.0, 4.0], 2),
            vec![1.5, 2.5, 3.5]
        );
    }

    #[test]
    fn the_table_has_a_ratio_column_for_two_motions() {
        let bvh = motion(|name, t| match name {
            "LeftArm" | "RightArm" => {
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), (90.0 * t).to_radians())
            }
            _ => UnitQuaternion::identity(),
        });
        let (_, s) = stats(&bvh);
        let one = markdown(&[("a.bvh", &s)]);
        assert!(one.starts_with("| figure | a.bvh |\n"), "{one}");
        assert!(
            one.contains("| upper-arm angular speed p90 (°/s) | 90.0 |"),
            "{one}"
        );
        let two = markdown(&[("a.bvh", &s), ("b.bvh", &s)]);
        assert!(two.contains("| 90.0 | 90.0 | 1.00 |"), "{two}");
    }

    #[test]
    fn arms_without_a_chest_or_a_wrist_are_refused() {
        let s = skeleton();
        let without = |removed: &dyn Fn(&Joint) -> bool, root: Option<&str>| {
            // Without the joints `removed` picks; `root` becomes a second root.
            let keep: Vec<usize> = (0..s.len()).filter(|&j| !removed(&s.joints()[j])).collect();
            let joints: Vec<Joint> = keep
                .iter()
                .map(|&j| {
                    let mut joint = s.joints()[j].clone();
                    joint.parent = match joint.parent {
                        _ if Some(joint.name.as_str()) == root => None,
                        p => p.and_then(|p| keep.iter().position(|&k| k == p)),
                    };
                    joint
                })
                .collect();
            let skeleton = Skeleton::new(joints, Vec::new()).unwrap();
            let bvh = Bvh::rest(skeleton, 0.025, 3).unwrap();
            let map = JointMap::detect(bvh.skeleton()).unwrap();
            ArmTracks::from_bvh(&bvh, &map, None)
                .unwrap_err()
                .to_string()
        };
        let e = without(&|_| false, Some("RightShoulder"));
        assert!(e.contains("share no ancestor"), "{e}");
        let e = without(&|j| j.name.ends_with("Hand"), None);
        assert!(e.contains("`LeftForeArm` has no hand joint"), "{e}");
    }

    #[test]
    fn one_frame_is_too_short() {
        let bvh = motion(|_, _| UnitQuaternion::identity());
        let map = JointMap::detect(bvh.skeleton()).unwrap();
        let one = Bvh::rest(bvh.skeleton().clone(), 0.025, 1).unwrap();
        let e = ArmTracks::from_bvh(&one, &map, None).unwrap_err();
        assert!(e.to_string().contains("need at least 2"), "{e}");
    }
}
