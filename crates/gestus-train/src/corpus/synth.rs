//! The synthetic corpus: mocap, speech and affect with planted structure,
//! written as a complete corpus (`gestus corpus synth`). The paper's corpus
//! (USC CreativeIT) is not public; this one is the yardstick every later
//! stage is tested against, because its truth is known.
//!
//! What is planted, per session (one speaker per group):
//! - **Affect**: slowly varying activation, valence and dominance around a
//!   session-level emotion (two sinusoids of periods 15–90 s each), in [−1, 1].
//! - **Gestures**: `classes` of the eight [`PROTOTYPES`] (beats, raises, open
//!   arms, a point, a hold; left, right or both arms), chained by a fixed
//!   Markov chain without self-transitions whose next-class probabilities are
//!   tilted by the current affect (`exp(β·[A V D])`: higher activation and
//!   dominance favour open, raised arms, as the paper's Fig. 5 observes; low
//!   activation favours holds). Each class has its own log-normal duration
//!   distribution, shortened by activation; gesture amplitude grows with
//!   activation and dominance. Consecutive gestures blend by a
//!   minimum-jerk move over the speaker's transition time (0.25–0.35 s); a
//!   slow wander and a little smooth noise keep every joint alive.
//! - **Speakers** ([`SPEAKER_STYLES`]): each group gestures at its own tempo,
//!   width and transition time.
//! - **Speech** ([`super::speech`]): a stressed syllable at every gesture
//!   stroke (the phonological synchrony rule of §1), silence during holds,
//!   and a voice whose pitch level, range, loudness and rate follow affect
//!   (higher activation: higher, wider, louder, faster; dominance widens and
//!   louders; valence raises pitch a little).
//!
//! Files per session `sNN`: `.bvh` (60 fps, Y up, cm, arms hanging at the
//! rest pose), `.wav` (16 kHz), `.affect.csv` (20 Hz, to exercise
//! resampling), `.labels.csv` (`frame,t,class` at 40 fps: the planted
//! gesture of each frame) and `.f0.csv` (`frame,t,f0_hz`: the planted F0, 0
//! unvoiced, −1 at voicing boundaries); plus `corpus.toml` and
//! `classes.csv` (`class,name,mean_duration_s`). Deterministic for a seed.
//!
//! Written by hand: the planted structure is this project's own test design.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};

use super::gestures::reach;
use super::gestures::{ArmPose, PROTOTYPES};
use super::manifest::{Manifest, SessionEntry, MANIFEST_VERSION};
use super::speech::{plan_syllables, render, Syllable, Voice, SPEECH_RATE_HZ};
use gestus_core::audio::wav::write_mono_i16;
use gestus_core::clock;
use gestus_core::mocap::{Axis, EulerOrder};
use gestus_core::mocap::{Bvh, BvhError, Channel, EndSite, Joint, Skeleton};
use gestus_core::rng::SeededRng;

/// Frame rate of the written mocap (not 40 fps, so training resamples).
pub const MOCAP_FPS: f64 = 60.0;
/// Rate of the written affect CSV.
const AFFECT_CSV_HZ: f64 = 20.0;
/// Each speaker's gesturing style, by group (cycled past four): how long
/// their gestures last (× the class's mean), how wide (× the amplitude)
/// and how long they take from one gesture's end to the next's start, s.
/// The spread is that between the two real takes the corpus is calibrated
/// against (docs/evaluation.md).
const SPEAKER_STYLES: [SpeakerStyle; 4] = [
    SpeakerStyle {
        tempo: 1.0,
        amplitude: 1.0,
        transition_s: 0.3,
    },
    SpeakerStyle {
        tempo: 1.12,
        amplitude: 0.85,
        transition_s: 0.35,
    },
    SpeakerStyle {
        tempo: 0.92,
        amplitude: 1.08,
        transition_s: 0.25,
    },
    SpeakerStyle {
        tempo: 1.05,
        amplitude: 0.92,
        transition_s: 0.32,
    },
];

/// See [`SPEAKER_STYLES`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct SpeakerStyle {
    tempo: f64,
    amplitude: f64,
    transition_s: f64,
}

/// Corpus size and seed, as the user gives them.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    pub seed: u64,
    pub sessions: usize,
    pub minutes_per_session: f64,
    pub groups: usize,
    /// How many of the prototypes to use (1 to 8).
    pub classes: usize,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            seed: 1,
            sessions: 8,
            minutes_per_session: 2.0,
            groups: 4,
            classes: PROTOTYPES.len(),
        }
    }
}

/// Checked [`SynthConfig`].
#[derive(Clone, Debug, PartialEq)]
pub struct SynthParams(SynthConfig);

impl std::ops::Deref for SynthParams {
    type Target = SynthConfig;
    fn deref(&self) -> &SynthConfig {
        &self.0
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SynthError {
    #[error("synthetic corpus: {0}")]
    BadConfig(String),
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write WAV: {source}")]
    Wav { path: PathBuf, source: hound::Error },
    #[error("building the synthetic skeleton: {0}")]
    Skeleton(#[from] BvhError),
}

impl SynthConfig {
    pub fn check(self) -> Result<SynthParams, SynthError> {
        let bad = |m: String| Err(SynthError::BadConfig(m));
        if self.sessions == 0 || self.sessions > 1000 {
            return bad(format!("sessions = {}: must be 1 to 1000", self.sessions));
        }
        if !(self.minutes_per_session >= 0.1 && self.minutes_per_session <= 120.0) {
            return bad(format!(
                "minutes = {}: must be 0.1 to 120",
                self.minutes_per_session
            ));
        }
        if self.groups == 0 || self.groups > self.sessions {
            return bad(format!(
                "groups = {}: must be 1 to the number of sessions ({})",
                self.groups, self.sessions
            ));
        }
        if self.classes == 0 || self.classes > PROTOTYPES.len() {
            return bad(format!(
                "classes = {}: must be 1 to {}",
                self.classes,
                PROTOTYPES.len()
            ));
        }
        Ok(SynthParams(self))
    }
}

/// One planted gesture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantedSegment {
    pub start_s: f64,
    pub end_s: f64,
    pub class: usize,
    pub amplitude: f64,
}

impl PlantedSegment {
    pub fn stroke_s(&self) -> f64 {
        self.start_s + PROTOTYPES[self.class].stroke_u * (self.end_s - self.start_s)
    }
}

/// One synthesised session, in memory.
pub struct SynthSession {
    pub id: String,
    pub group: String,
    pub duration_s: f64,
    pub bvh: Bvh,
    pub samples: Vec<f32>,
    /// Per 40 fps frame: [activation, valence, dominance].
    pub affect: Vec<[f32; 3]>,
    /// Per 40 fps frame: the planted class.
    pub labels: Vec<u16>,
    /// Per 40 fps frame: planted F0 (0 unvoiced, −1 boundary).
    pub f0_truth_hz: Vec<f32>,
    pub segments: Vec<PlantedSegment>,
    pub syllables: Vec<Syllable>,
}

/// The skeleton the synthetic corpus is written on: GENEA/ZEGGS joint names,
/// Y up, centimetres, arms hanging at zero rotation.
pub fn skeleton() -> Result<Skeleton, BvhError> {
    let rot = || {
        vec![
            Channel::Rotation(Axis::Z),
            Channel::Rotation(Axis::Y),
            Channel::Rotation(Axis::X),
        ]
    };
    let mut joints = Vec::new();
    let mut ends = Vec::new();
    let add = |name: &str, parent: Option<usize>, offset: [f64; 3], joints: &mut Vec<Joint>| {
        let mut channels = rot();
        if parent.is_none() {
            channels = [Axis::X, Axis::Y, Axis::Z]
                .map(Channel::Position)
                .into_iter()
                .chain(channels)
                .collect();
        }
        joints.push(Joint {
            name: name.to_string(),
            parent,
            offset: Vector3::from(offset),
            channels,
        });
        joints.len() - 1
    };
    let hips = add("Hips", None, [0.0, 100.0, 0.0], &mut joints);
    let spine = add("Spine", Some(hips), [0.0, 10.0, 0.0], &mut joints);
    let spine1 = add("Spine1", Some(spine), [0.0, 15.0, 0.0], &mut joints);
    let neck = add("Neck", Some(spine1), [0.0, 20.0, 0.0], &mut joints);
    let head = add("Head", Some(neck), [0.0, 10.0, 0.0], &mut joints);
    ends.push(EndSite {
        parent: head,
        offset: Vector3::new(0.0, 15.0, 0.0),
    });
    for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
        let sh = add(
            &format!("{side}Shoulder"),
            Some(spine1),
            [4.0 * x, 17.0, 0.0],
            &mut joints,
        );
        let a = add(
            &format!("{side}Arm"),
            Some(sh),
            [14.0 * x, 0.0, 0.0],
            &mut joints,
        );
        let f = add(
            &format!("{side}ForeArm"),
            Some(a),
            [0.0, -28.0, 0.0],
            &mut joints,
        );
        let h = add(
            &format!("{side}Hand"),
            Some(f),
            [0.0, -25.0, 0.0],
            &mut joints,
        );
        ends.push(EndSite {
            parent: h,
            offset: Vector3::new(0.0, -8.0, 0.0),
        });
    }
    for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
        let up = add(
            &format!("{side}UpLeg"),
            Some(hips),
            [9.0 * x, -5.0, 0.0],
            &mut joints,
        );
        let leg = add(
            &format!("{side}Leg"),
            Some(up),
            [0.0, -45.0, 0.0],
            &mut joints,
        );
        let foot = add(
            &format!("{side}Foot"),
            Some(leg),
            [0.0, -42.0, 0.0],
            &mut joints,
        );
        ends.push(EndSite {
            parent: foot,
            offset: Vector3::new(0.0, -5.0, 10.0),
        });
    }
    Skeleton::new(joints, ends)
}

/// The local rotations of an upper arm and forearm for a pose; `side` is
/// +1 for the left arm (abduction towards +X), −1 for the right.
fn arm_rotations(p: &ArmPose, side: f64) -> (UnitQuaternion<f64>, UnitQuaternion<f64>) {
    let shoulder = EulerOrder::ZYX.to_quaternion([
        (side * p.abduct_deg).to_radians(),
        0.0,
        (-p.flex_deg).to_radians(),
    ]);
    let elbow = EulerOrder::ZYX.to_quaternion([0.0, 0.0, (-p.elbow_deg).to_radians()]);
    (shoulder, elbow)
}

fn lognormal(rng: &mut SeededRng, mean: f64, sd: f64) -> f64 {
    let s2 = (1.0 + (sd / mean).powi(2)).ln();
    (mean.ln() - 0.5 * s2 + s2.sqrt() * rng.normal()).exp()
}

/// The fixed next-class preferences shared by every session (from the
/// corpus seed), zero on the diagonal.
fn base_transitions(classes: usize, rng: &mut SeededRng) -> Vec<Vec<f64>> {
    (0..classes)
        .map(|i| {
            (0..classes)
                .map(|j| {
                    if i == j {
                        0.0
                    } else {
                        0.3 + rng.uniform().powi(2) * 2.0
                    }
                })
                .collect()
        })
        .collect()
}

/// Each arm joint's slow wander: two sinusoids of periods 2.5–5 s, up to
/// 4° at the shoulder and 6° at the elbow (before the speaker's width).
struct Wander {
    terms: [[(f64, f64, f64); 2]; 6],
}

impl Wander {
    fn new(rng: &mut SeededRng) -> Self {
        Wander {
            terms: std::array::from_fn(|j| {
                let amp_deg = if j % 3 == 2 { 3.0 } else { 2.0 };
                std::array::from_fn(|_| {
                    (amp_deg, 2.5 + 2.5 * rng.uniform(), 2.0 * PI * rng.uniform())
                })
            }),
        }
    }

    /// Joint `j`'s wander at `t_s`, degrees (before scaling).
    fn at(&self, j: usize, t_s: f64) -> f64 {
        self.terms[j]
            .iter()
            .map(|&(amp, period, phase)| amp * (2.0 * PI * t_s / period + phase).sin())
            .sum()
    }
}

/// Slowly varying affect around a session-level emotion.
struct AffectCurve {
    base: [f64; 3],
    terms: [[(f64, f64, f64); 2]; 3],
}

impl AffectCurve {
    fn new(rng: &mut SeededRng) -> Self {
        let mut base = [0.0; 3];
        let mut terms = [[(0.0, 0.0, 0.0); 2]; 3];
        for d in 0..3 {
            base[d] = rng.uniform() * 1.0 - 0.5;
            terms[d] = [
                (0.3, 40.0 + 50.0 * rng.uniform(), 2.0 * PI * rng.uniform()),
                (0.12, 15.0 + 10.0 * rng.uniform(), 2.0 * PI * rng.uniform()),
            ];
        }
        AffectCurve { base, terms }
    }

    fn at(&self, t_s: f64) -> [f64; 3] {
        std::array::from_fn(|d| {
            let v: f64 = self.terms[d]
                .iter()
                .map(|&(amp, period, phase)| amp * (2.0 * PI * t_s / period + phase).sin())
                .sum();
            (self.base[d] + v).clamp(-0.95, 0.95)
        })
    }
}

/// The voice of a speaker (`base_f0_hz`) in affect `a`, for a gesture class.
fn voice_for(base_f0_hz: f64, a: [f64; 3], class: usize) -> Voice {
    let [act, val, dom] = a;
    let emphatic = matches!(
        PROTOTYPES[class].name,
        "raise_both" | "open_arms" | "point_right"
    );
    Voice {
        base_f0_hz: base_f0_hz * 2f64.powf((2.5 * act + 1.0 * val) / 12.0),
        range_st: (4.0 + 3.0 * act + 1.5 * dom).max(1.5) * if emphatic { 1.3 } else { 1.0 },
        loudness: (0.35 + 0.15 * act + 0.1 * dom).clamp(0.1, 0.8)
            * if emphatic { 1.2 } else { 1.0 },
        syllable_rate_hz: (4.0 + 1.0 * act).max(2.5),
    }
}

/// Synthesises session `index` of a corpus.
pub fn synthesise_session(params: &SynthParams, index: usize) -> Result<SynthSession, SynthError> {
    let mut corpus_rng = SeededRng::new(params.seed);
    let transitions = base_transitions(params.classes, &mut corpus_rng);
    let group = index % params.groups;
    // One speaker per group: pitch floors spread over low to high voices.
    let speaker_f0_hz = 90.0 * 2f64.powf(group as f64 / params.groups.max(2) as f64 * 1.3);
    let style = SPEAKER_STYLES[group % SPEAKER_STYLES.len()];
    let mut rng = SeededRng::new(
        params
            .seed
            .wrapping_mul(0x9E37_79B9)
            .wrapping_add(index as u64 + 1),
    );
    let duration_s =
        (params.minutes_per_session * 60.0 * clock::FPS as f64).round() / clock::FPS as f64;
    let affect = AffectCurve::new(&mut rng);

    // Gesture segments.
    let mut segments = Vec::new();
    let mut t = 0.0;
    let mut class = rng.below(params.classes as u64) as usize;
    while t < duration_s {
        let a = affect.at(t);
        let p = &PROTOTYPES[class];
        let len = lognormal(&mut rng, p.mean_duration_s, p.sd_duration_s)
            * style.tempo
            * (1.0 - 0.15 * a[0]);
        let len = len.clamp(0.5, 5.0);
        let end = (t + len).min(duration_s);
        let amplitude = style.amplitude * (0.85 + 0.15 * a[0] + 0.1 * a[2]).clamp(0.6, 1.15);
        segments.push(PlantedSegment {
            start_s: t,
            end_s: end,
            class,
            amplitude,
        });
        t = end;
        let w: Vec<f64> = (0..params.classes)
            .map(|j| {
                let tilt: f64 = (0..3).map(|d| PROTOTYPES[j].affinity[d] * a[d]).sum();
                transitions[class][j] * tilt.exp()
            })
            .collect();
        class = sample(&w, rng.uniform());
    }
    // A segment cut short by the session's end keeps its class; drop a
    // sliver too short to be a gesture by merging it into the previous one.
    if segments.len() > 1 && segments.last().is_some_and(|s| s.end_s - s.start_s < 0.4) {
        segments.pop();
        if let Some(last) = segments.last_mut() {
            last.end_s = duration_s;
        }
    }

    // Motion at 60 fps.
    let skeleton = skeleton()?;
    let mocap_frames = (duration_s * MOCAP_FPS).round() as usize;
    let mut bvh = Bvh::rest(skeleton, 1.0 / MOCAP_FPS, mocap_frames)?;
    let idx = |name: &str| bvh.skeleton().index_of(name).unwrap_or(0);
    let joints = [
        idx("LeftArm"),
        idx("LeftForeArm"),
        idx("RightArm"),
        idx("RightForeArm"),
    ];
    let spine = idx("Spine1");
    let mut noise = [0.0f64; 6];
    let wander = Wander::new(&mut rng);
    let mut seg = 0;
    let mut prev_end = [ArmPose::REST; 2];
    let mut prev_seg = usize::MAX;
    for f in 0..mocap_frames {
        let t = f as f64 / MOCAP_FPS;
        while seg + 1 < segments.len() && t >= segments[seg].end_s {
            seg += 1;
        }
        let s = &segments[seg];
        let p = &PROTOTYPES[s.class];
        if seg != prev_seg {
            if prev_seg != usize::MAX {
                let q = &segments[prev_seg];
                prev_end = (PROTOTYPES[q.class].pose)(1.0, q.amplitude);
            }
            prev_seg = seg;
        }
        let u = ((t - s.start_s) / (s.end_s - s.start_s)).clamp(0.0, 1.0);
        let mut pose = (p.pose)(u, s.amplitude);
        let start = (p.pose)(0.0, s.amplitude);
        let w = 1.0 - reach(0.0, style.transition_s, t - s.start_s);
        for side in 0..2 {
            let offset = ArmPose {
                flex_deg: prev_end[side].flex_deg - start[side].flex_deg,
                abduct_deg: prev_end[side].abduct_deg - start[side].abduct_deg,
                elbow_deg: prev_end[side].elbow_deg - start[side].elbow_deg,
            };
            pose[side] = pose[side].lerp(
                ArmPose {
                    flex_deg: pose[side].flex_deg + offset.flex_deg,
                    abduct_deg: pose[side].abduct_deg + offset.abduct_deg,
                    elbow_deg: pose[side].elbow_deg + offset.elbow_deg,
                },
                w,
            );
        }
        // Smooth noise (AR(1), about 1° standard deviation).
        for n in noise.iter_mut() {
            *n = 0.97 * *n + 0.25 * rng.normal();
        }
        // People's hands are never still: a slow wander (periods 2.5–5 s)
        // of a few degrees per joint, wider as activation rises.
        let wander_deg = style.amplitude * (1.0 + 0.3 * affect.at(t)[0]);
        for (side, sign) in [(0usize, 1.0), (1, -1.0)] {
            let w = |j: usize| wander_deg * wander.at(3 * side + j, t);
            let p = ArmPose {
                flex_deg: pose[side].flex_deg + noise[3 * side] + w(0),
                abduct_deg: pose[side].abduct_deg + noise[3 * side + 1] + w(1),
                elbow_deg: pose[side].elbow_deg + noise[3 * side + 2] + w(2),
            };
            let (sh, el) = arm_rotations(&p, sign);
            let r = bvh.rotations_mut(f);
            r[joints[2 * side]] = sh;
            r[joints[2 * side + 1]] = el;
        }
        let breathe = 1.0f64.to_radians() * (2.0 * PI * t / 4.0).sin();
        bvh.rotations_mut(f)[spine] = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), breathe);
    }

    // Speech: a stressed syllable on every stroke, silence during holds.
    let mut syllables = Vec::new();
    for s in &segments {
        if !PROTOTYPES[s.class].speech || s.end_s - s.start_s < 0.45 {
            continue;
        }
        let voice = voice_for(speaker_f0_hz, affect.at(s.start_s), s.class);
        plan_syllables(
            s.start_s,
            s.end_s,
            &voice,
            &[s.stroke_s()],
            &mut rng,
            &mut syllables,
        );
    }
    let utterance = render(&syllables, duration_s, &mut rng);

    let frames = clock::frames_in(duration_s) as usize;
    let labels = (0..frames)
        .map(|k| {
            let t = clock::frame_centre_s(k as u64);
            let i = segments
                .partition_point(|s| s.end_s <= t)
                .min(segments.len() - 1);
            segments[i].class as u16
        })
        .collect();
    let affect_frames = (0..frames)
        .map(|k| affect.at(clock::frame_centre_s(k as u64)).map(|v| v as f32))
        .collect();
    Ok(SynthSession {
        id: format!("s{:02}", index + 1),
        group: format!("speaker{}", group + 1),
        duration_s,
        bvh,
        samples: utterance.samples,
        affect: affect_frames,
        labels,
        f0_truth_hz: utterance.f0_truth_hz,
        segments,
        syllables: utterance.syllables,
    })
}

/// Index drawn from weights `w` with a uniform `u`.
fn sample(w: &[f64], u: f64) -> usize {
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    for (i, &x) in w.iter().enumerate() {
        acc += x / total;
        if u < acc {
            return i;
        }
    }
    w.len() - 1
}

fn write_text(path: &Path, text: &str) -> Result<(), SynthError> {
    std::fs::write(path, text).map_err(|source| SynthError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a whole synthetic corpus into `dir` (created if missing) and
/// returns its manifest. Sessions are synthesised on two threads.
pub fn write_corpus(dir: &Path, params: &SynthParams) -> Result<Manifest, SynthError> {
    std::fs::create_dir_all(dir).map_err(|source| SynthError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let indices: Vec<usize> = (0..params.sessions).collect();
    let results: Vec<Result<SessionEntry, SynthError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = indices
            .chunks(params.sessions.div_ceil(2))
            .map(|chunk| {
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|&i| write_session(dir, params, i))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let sessions = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    let mut classes = String::from("class,name,mean_duration_s\n");
    for (i, p) in PROTOTYPES.iter().take(params.classes).enumerate() {
        let _ = writeln!(classes, "{i},{},{}", p.name, p.mean_duration_s);
    }
    write_text(&dir.join("classes.csv"), &classes)?;
    let manifest = Manifest {
        version: MANIFEST_VERSION,
        name: format!("synthetic (seed {})", params.seed),
        joint_map: None,
        sessions,
    };
    write_text(&dir.join("corpus.toml"), &manifest.to_toml())?;
    Ok(manifest)
}

fn write_session(
    dir: &Path,
    params: &SynthParams,
    index: usize,
) -> Result<SessionEntry, SynthError> {
    let s = synthesise_session(params, index)?;
    let file = |ext: &str| PathBuf::from(format!("{}.{ext}", s.id));
    let bvh_path = dir.join(file("bvh"));
    s.bvh
        .write_file(&bvh_path)
        .map_err(|source| SynthError::Write {
            path: bvh_path.clone(),
            source,
        })?;
    let wav_path = dir.join(file("wav"));
    write_mono_i16(&wav_path, SPEECH_RATE_HZ, &s.samples).map_err(|source| SynthError::Wav {
        path: wav_path.clone(),
        source,
    })?;
    let mut affect = String::from("t,activation,valence,dominance\n");
    let curve_frames = (s.duration_s * AFFECT_CSV_HZ) as usize;
    for k in 0..=curve_frames {
        let t = k as f64 / AFFECT_CSV_HZ;
        // Resample the 40 fps planted affect at 20 Hz (every second frame's
        // neighbourhood), linearly.
        let x = (t / clock::HOP_S - 1.0).clamp(0.0, (s.affect.len() - 1) as f64);
        let (i, w) = (x.floor() as usize, x.fract());
        let j = (i + 1).min(s.affect.len() - 1);
        let v: Vec<f64> = (0..3)
            .map(|d| s.affect[i][d] as f64 * (1.0 - w) + s.affect[j][d] as f64 * w)
            .collect();
        let _ = writeln!(affect, "{t:.3},{:.4},{:.4},{:.4}", v[0], v[1], v[2]);
    }
    write_text(&dir.join(file("affect.csv")), &affect)?;
    let mut labels = String::from("frame,t,class\n");
    let mut f0 = String::from("frame,t,f0_hz\n");
    for (k, (&c, &f)) in s.labels.iter().zip(&s.f0_truth_hz).enumerate() {
        let t = clock::frame_centre_s(k as u64);
        let _ = writeln!(labels, "{k},{t:.3},{c}");
        let _ = writeln!(f0, "{k},{t:.3},{f:.2}");
    }
    write_text(&dir.join(file("labels.csv")), &labels)?;
    write_text(&dir.join(file("f0.csv")), &f0)?;
    Ok(SessionEntry {
        id: s.id.clone(),
        group: s.group.clone(),
        bvh: file("bvh"),
        wav: file("wav"),
        offset_s: 0.0,
        affect_csv: Some(file("affect.csv")),
        emotion: None,
        labels_csv: Some(file("labels.csv")),
        f0_csv: Some(file("f0.csv")),
    })
}
