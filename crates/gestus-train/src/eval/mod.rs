//! The paper's evaluation (§4.3, §5), rerun on any corpus: `gestus eval`.
//! Offline; no delay.
//!
//! - [`metrics`]: duration KLD (eq. 12–13), gesture–prosody KLD (eq.
//!   14–15), how zero bins are smoothed.
//! - [`calibrate`]: the emission weight per structure that makes decoded
//!   durations follow the duration pmfs, and eq. (2) beside it.
//! - [`cca`]: the weighted gesture–affect canonical correlation (eq. 11,
//!   Fig. 4).
//! - [`stats`]: the resampling and the t-test of §5.3.
//! - [`motion`]: how arms move (angular and hand speeds, movement peaks),
//!   for `gestus motion-stats` and comparisons with real motion capture.
//! - [`proxies`]: animator proxies beyond the paper (jerk, boundary jumps,
//!   stroke–intensity alignment).
//! - [`report`]: Tables 1–4 and the rest as Markdown and CSV; [`plots`]: the
//!   SVG figures.
//!
//! # The experiment, and our reading of §5
//! 1. **Features once.** Every session's prosody `f^p` and annotated affect
//!    are computed once ([`crate::train::prepare`]).
//! 2. **Clustering once, on all of the corpus's motion.** §5.2 clusters the
//!    whole database's gestures to choose M (Fig. 4), then trains the HSMMs
//!    leave-one-pair-out "using each time the data from one actor pair as
//!    the test set"; we read that the gesture classes (and so the original
//!    label sequences ℓ of the held-out group) come from that one
//!    clustering, while everything learned from speech or affect — Π, A, D,
//!    the emissions, the SVRs, the prosody quantiser, the gesture pool — is
//!    learned on the training groups only. The clustering sees the held-out
//!    group's motion, never its speech or affect; one clustering also keeps
//!    the class identities the same in every fold, which the per-class
//!    metrics need.
//! 3. **Leave one group out.** For each held-out group: train on the others
//!    ([`crate::train::train_prepared`]); for each structure decode every
//!    held-out session with the offline Viterbi decoder (eq. 2) from its
//!    prosody and its annotated affect (`p|…`, `a`, `ap`) or the fold's SVR
//!    estimate (`p|…hat`); animate the decoded segments by unit selection
//!    over the fold's pool (all frames treated as speech).
//! 4. **Scores over all folds.** Original and synthesised durations and
//!    (class, prosody cluster) frames of all held-out sessions are pooled;
//!    the prosody clusters are the k-means ([`crate::cluster`]'s, seeded,
//!    fitted on at most [`QUANTISER_FRAMES`] evenly spaced training frames
//!    of the fold) for Q = 16, 32, 64. Durations are those of the original
//!    gestures of the held-out sessions, not the model's d_i(τ) (which the
//!    training groups gave): the question is whether synthesis reproduces
//!    the held-out speaker's gesture timing.
//! 5. **Significance** ([`stats`]): a block bootstrap (R = 100) gives every
//!    metric R paired values per structure; the tables show their mean and
//!    a paired two-tailed t-test against `p` and `a`.
//!
//! Affect estimation is scored as in §5.1, leave-one-group-out, pooled over
//! the held-out sessions (the fold's SVRs against the annotation).

pub mod calibrate;
pub mod cca;
mod error;
pub mod metrics;
pub mod motion;
pub mod plots;
pub mod proxies;
pub mod report;
pub mod stats;

pub use error::EvalError;

use std::time::{Duration, Instant};

use ndarray::{Array2, ArrayView2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::corpus::Corpus;
use crate::progress;
use crate::train::{prepare, train_prepared, Prepared, TrainConfig};
use gestus_core::affect::metrics::{mse, pearson};
use gestus_core::affect::reference::relative_affect;
use gestus_core::animation::DEFAULT_MAX_CANDIDATES_PER_CLASS;
use gestus_core::animation::{animate_offline, identity_pose, ForearmRoll, Pose, UnitPool, Wander};
use gestus_core::clock::FPS;
use gestus_core::hsmm::decode::{viterbi, Segment};
use gestus_core::hsmm::{Structure, PROSODY_DIMS};
use gestus_core::kmeans::kmeans;
use gestus_core::model::Model;
use gestus_core::segment::GestureSegment;

use metrics::{duration_kld, gesture_prosody_kld, DurationHistograms, DurationKld, JointCounts};
use motion::{ArmTracks, MotionStats, Speeds};
use proxies::Proxies;
use stats::{block_draws, paired_t_test, PairedTest, BLOCK_FRAMES};

/// The prosody quantiser's k-means sees at most this many training frames.
pub const QUANTISER_FRAMES: usize = 12_000;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalConfig {
    /// Classes M, mixtures K, seed, the `p|…hat` training affect, and the
    /// structures to evaluate (each fold trains them).
    pub train: TrainConfig,
    /// The held-out groups to run (None: every group).
    pub folds: Option<Vec<String>>,
    /// The M values of the Fig. 4 sweep (empty: no sweep).
    pub sweep_classes: Vec<usize>,
    /// Prosody quantisation levels Q of Table 2 (the last one is Tables
    /// 3–4's).
    pub quantisation_levels: Vec<usize>,
    /// Resampling iterations R.
    pub resamples: usize,
    /// Progress bars on a terminal.
    pub progress: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            train: TrainConfig {
                structures: Structure::ALL.to_vec(),
                ..TrainConfig::default()
            },
            folds: None,
            sweep_classes: (1..=9).map(|k| 10 * k).collect(),
            quantisation_levels: vec![16, 32, 64],
            resamples: stats::RESAMPLES,
            progress: false,
        }
    }
}

/// A metric's paired test against one baseline.
#[derive(Clone, Debug, PartialEq)]
pub struct Significance {
    /// "D_KL^d" or "D_KL^gp(Q)".
    pub metric: String,
    pub baseline: Structure,
    pub test: PairedTest,
}

/// Everything measured for one structure.
#[derive(Clone, Debug, PartialEq)]
pub struct StructureScores {
    pub structure: Structure,
    /// Table 1's figures, mean over the resamples.
    pub duration: DurationKld,
    /// The same on all held-out data once (no resampling).
    pub duration_all: DurationKld,
    /// (Q, mean over resamples of the symmetric D_KL^gp(Q)).
    pub gesture_prosody: Vec<(usize, f64)>,
    /// (Q, D(O‖S), D(S‖O), mean) on all held-out data once.
    pub gesture_prosody_all: Vec<(usize, f64, f64, f64)>,
    pub significance: Vec<Significance>,
    pub proxies: Proxies,
    /// Synthesised durations pooled over the folds (for the plots).
    pub durations: DurationHistograms,
    /// Joint counts at the first Q, pooled over the folds (for the plots).
    pub joint: JointCounts,
}

/// D_KL^d of eq. (2) and of the calibrated emission weight (see
/// [`calibrate`]), both over every held-out session.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibratedScores {
    pub structure: Structure,
    /// Eq. (2): the weight 1.
    pub eq2: DurationKld,
    pub calibrated: DurationKld,
    /// Per fold: the weight chosen on the other folds' sessions.
    pub weights: Vec<(String, f64)>,
    /// Median decoded segment, in frames, under eq. (2) and calibrated.
    pub eq2_median_frames: usize,
    pub calibrated_median_frames: usize,
    /// True when only one fold ran, so its weight was chosen on itself.
    pub in_sample: bool,
}

/// Stage times.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EvalTiming {
    pub prepare: Duration,
    pub sweep: Duration,
    pub folds: Duration,
    pub scoring: Duration,
    pub total: Duration,
}

/// The evaluation's results.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalReport {
    pub corpus: String,
    pub classes: usize,
    pub mixtures: usize,
    pub hat_affect: crate::train::HatAffect,
    pub folds: Vec<String>,
    pub held_out_frames: usize,
    pub resamples: usize,
    pub quantisation_levels: Vec<usize>,
    /// Fig. 4: (M, ρ̄_M^a for A, V, D).
    pub sweep: Vec<(usize, [f64; 3])>,
    pub scores: Vec<StructureScores>,
    /// Eq. (2) beside the calibrated emission weight, for the structures of
    /// [`calibrate::CALIBRATED`] that were evaluated.
    pub calibrated: Vec<CalibratedScores>,
    /// §5.1 on the held-out sessions: MSE and Pearson per attribute.
    pub affect_mse: [f64; 3],
    pub affect_pearson: [f64; 3],
    /// The proxies of the original mocap of the held-out sessions.
    pub original_proxies: Proxies,
    /// How the arms move (`gestus motion-stats`'s figures), the held-out
    /// sessions pooled: per structure the synthesis, and the original.
    pub motion: Vec<(Structure, MotionStats)>,
    pub original_motion: Option<MotionStats>,
    /// Original durations pooled over the folds (for the plots).
    pub original_durations: DurationHistograms,
    /// Original joint counts at the first Q (for the plots).
    pub original_joint: JointCounts,
    pub timing: EvalTiming,
}

impl EvalReport {
    /// The scores of `structure`, if it was evaluated.
    pub fn scores(&self, structure: Structure) -> Option<&StructureScores> {
        self.scores.iter().find(|s| s.structure == structure)
    }
}

/// Gesture segments as (start frame, class, duration frames).
type Spans = Vec<(usize, usize, usize)>;

/// Per structure: the duration KLD and (D(O‖S), D(S‖O), mean) of D^gp per Q.
type TallyScores = Vec<(DurationKld, Vec<(f64, f64, f64)>)>;

/// One held-out session's outcome in one fold.
struct HeldOut {
    /// Original class per frame.
    labels: Vec<u16>,
    /// Original gestures.
    gestures: Spans,
    /// Prosody cluster per frame, per Q.
    clusters: Vec<Vec<u16>>,
    /// Per structure: class per frame and segments (start, class, duration).
    synthesised: Vec<(Vec<u16>, Spans)>,
    proxies: Vec<Proxies>,
    /// Per structure: decoded durations at every [`calibrate::WEIGHT_GRID`]
    /// weight (empty for a structure not in [`calibrate::CALIBRATED`]).
    by_weight: Vec<Vec<DurationHistograms>>,
    /// The held-out group.
    fold: String,
    original_proxies: Proxies,
    /// Per structure: the synthesised motion's speeds.
    motion: Vec<Speeds>,
    original_motion: Speeds,
    estimated_affect: Array2<f32>,
    annotated_affect: Array2<f32>,
}

/// Runs the whole evaluation of `corpus` (see the module doc).
pub fn evaluate(corpus: &Corpus, config: &EvalConfig) -> Result<EvalReport, EvalError> {
    let start = Instant::now();
    corpus.require_groups(2)?;
    if config.train.structures.is_empty() {
        return Err(EvalError::Invalid("no structures to evaluate".into()));
    }
    if config.resamples < 2 {
        return Err(EvalError::Invalid(format!(
            "{} resamples: the t-test needs at least 2",
            config.resamples
        )));
    }
    if let Some(&q) = config
        .quantisation_levels
        .iter()
        .find(|&&q| q == 0 || q > u16::MAX as usize)
    {
        return Err(EvalError::Invalid(format!("prosody quantisation Q = {q}")));
    }
    if config.quantisation_levels.is_empty() {
        return Err(EvalError::Invalid("no prosody quantisation level".into()));
    }
    let groups: Vec<String> = corpus.groups().iter().map(|g| g.to_string()).collect();
    let folds: Vec<String> = match &config.folds {
        None => groups.clone(),
        Some(chosen) => {
            if let Some(bad) = chosen.iter().find(|g| !groups.contains(g)) {
                return Err(EvalError::Invalid(format!(
                    "no group `{bad}` in the corpus (groups: {})",
                    groups.join(", ")
                )));
            }
            chosen.clone()
        }
    };
    if folds.is_empty() {
        return Err(EvalError::Invalid("no folds to run".into()));
    }
    let mut timing = EvalTiming::default();
    let train = TrainConfig {
        progress: false,
        ..config.train.clone()
    };
    let prepared = prepare(corpus, &train)?;
    timing.prepare = start.elapsed();

    let t = Instant::now();
    let sweep = sweep(&prepared, &train, &config.sweep_classes, config.progress)?;
    timing.sweep = t.elapsed();

    let t = Instant::now();
    let bar = progress::bar(
        config.progress,
        Some(folds.len() as u64),
        "folds      {bar:30} {pos}/{len} groups held out  {msg}",
    );
    let mut held_out = Vec::new();
    for group in &folds {
        bar.set_message(group.clone());
        held_out.extend(run_fold(corpus, &prepared, &train, config, group)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    timing.folds = t.elapsed();

    let t = Instant::now();
    let mut report = score(corpus, config, &held_out, folds, sweep);
    timing.scoring = t.elapsed();
    timing.total = start.elapsed();
    report.timing = timing;
    Ok(report)
}

/// Fig. 4: ρ̄_M^a for every M of the sweep, each from its own clustering of
/// all the motion (the experiment's own M reuses the prepared one).
fn sweep(
    prepared: &Prepared,
    train: &TrainConfig,
    classes: &[usize],
    progress: bool,
) -> Result<Vec<(usize, [f64; 3])>, EvalError> {
    let bar = progress::bar(
        progress,
        Some(classes.len() as u64),
        "Fig. 4     {bar:30} {pos}/{len} clusterings  M = {msg}",
    );
    let views: Vec<ArrayView2<'_, f32>> = prepared.data.iter().map(|s| s.gesture.view()).collect();
    let mut out = Vec::new();
    for &m in classes {
        bar.set_message(m.to_string());
        let gestures = if m == train.classes {
            prepared.gestures.clone()
        } else {
            train.cluster_config(m).check()?.fit(&views)?.gestures()
        };
        out.push((
            m,
            cca::weighted_gesture_affect_correlation(&prepared.data, &gestures, m),
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

/// Class per frame of `session` from the gesture segments.
fn frame_labels(gestures: &[GestureSegment], session: usize, frames: usize) -> Vec<u16> {
    let mut labels = vec![0u16; frames];
    for g in gestures.iter().filter(|g| g.session == session) {
        labels[g.start_frame..g.end_frame.min(frames)].fill(g.class as u16);
    }
    labels
}

/// k-means centres (Q × 6) of at most [`QUANTISER_FRAMES`] evenly spaced
/// prosody frames of `sessions`.
fn fit_quantiser(prepared: &Prepared, sessions: &[usize], q: usize, seed: u64) -> Array2<f64> {
    let total: usize = sessions.iter().map(|&s| prepared.prosody[s].nrows()).sum();
    let stride = total.div_ceil(QUANTISER_FRAMES).max(1);
    let rows: Vec<[f64; PROSODY_DIMS]> = sessions
        .iter()
        .flat_map(|&s| prepared.prosody[s].rows().into_iter())
        .step_by(stride)
        .map(|r| std::array::from_fn(|j| f64::from(r[j])))
        .collect();
    let data = Array2::from_shape_fn((rows.len(), PROSODY_DIMS), |(i, j)| rows[i][j]);
    let k = q.min(rows.len()).max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ q as u64);
    let labels = kmeans(data.view(), k, 2, 50, &mut rng);
    let mut centres = Array2::zeros((k, PROSODY_DIMS));
    let mut counts = vec![0.0; k];
    for (row, &c) in data.rows().into_iter().zip(&labels) {
        let mut centre = centres.row_mut(c);
        centre += &row;
        counts[c] += 1.0;
    }
    for (mut centre, &n) in centres.rows_mut().into_iter().zip(&counts) {
        if n > 0.0 {
            centre /= n;
        }
    }
    centres
}

/// The nearest centre of each prosody frame.
fn quantise(prosody: ArrayView2<'_, f32>, centres: &Array2<f64>) -> Vec<u16> {
    prosody
        .rows()
        .into_iter()
        .map(|row| {
            let mut best = (0usize, f64::INFINITY);
            for (c, centre) in centres.rows().into_iter().enumerate() {
                let d: f64 = row
                    .iter()
                    .zip(centre)
                    .map(|(&x, &m)| (f64::from(x) - m).powi(2))
                    .sum();
                if d < best.1 {
                    best = (c, d);
                }
            }
            best.0 as u16
        })
        .collect()
}

/// The original mocap of `session` as poses of the model's arm bones.
fn original_poses(corpus: &Corpus, model: &Model, session: usize, frames: usize) -> Vec<Pose> {
    let mocap = corpus.sessions()[session].mocap();
    let series: Vec<Option<&[nalgebra::UnitQuaternion<f64>]>> = model
        .skeleton
        .arm_bones
        .iter()
        .map(|&(bone, _)| mocap.rotations(bone))
        .collect();
    (0..frames)
        .map(|k| {
            let mut pose = identity_pose();
            for (slot, s) in pose.iter_mut().zip(&series) {
                if let Some(s) = s {
                    *slot = s[k.min(s.len() - 1)];
                }
            }
            pose
        })
        .collect()
}

/// One fold: train on every group but `group`, synthesise its sessions.
fn run_fold(
    corpus: &Corpus,
    prepared: &Prepared,
    train: &TrainConfig,
    config: &EvalConfig,
    group: &str,
) -> Result<Vec<HeldOut>, EvalError> {
    let (test, training): (Vec<usize>, Vec<usize>) =
        (0..prepared.data.len()).partition(|&s| prepared.data[s].group == group);
    let (model, _) = train_prepared(corpus, prepared, &training, train)?;
    let prosody_params = model.prosody_params()?;
    let hsmm = model.hsmm()?;
    let pool = UnitPool::new(
        &model.pool,
        &model.skeleton,
        DEFAULT_MAX_CANDIDATES_PER_CLASS,
    )?;
    // As served: the roll and the wander the pool's motion needs.
    let roll = ForearmRoll::for_pool(&model.skeleton, &pool);
    let wander_rms_rad = Wander::rms_for_pool(&model.skeleton, &pool);
    let bones = model.skeleton.arm_bones.len();
    let quantisers: Vec<Array2<f64>> = config
        .quantisation_levels
        .par_iter()
        .map(|&q| fit_quantiser(prepared, &training, q, train.seed))
        .collect();
    let emissions = train
        .structures
        .iter()
        .map(|&s| model.emission_model(s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::new();
    for &s in &test {
        let data = &prepared.data[s];
        let frames = data.frames();
        let estimated = model.affect.predict(&data.prosody)?;
        // What a structure trained on relative affect is given; unit
        // selection matches the pool's absolute affect.
        let relative = |a: &Array2<f32>| relative_affect(a.view(), &prosody_params, FPS as f32);
        let (relative_estimated, relative_annotated) =
            (relative(&estimated), relative(&data.affect));
        let intensity: Vec<f32> = data.prosody.iter().map(|f| f.intensity_db).collect();
        let speech = vec![true; frames];
        let prosody = &prepared.prosody[s];
        let synthesised = emissions
            .par_iter()
            .map(|em| -> Result<_, EvalError> {
                let structure = em.structure();
                let (affect, given) = calibrate::given_affect(
                    em,
                    [&data.affect, &relative_annotated],
                    [&estimated, &relative_estimated],
                );
                let scores = calibrate::emission_scores(em, prosody.view(), given.view());
                let path = viterbi(&hsmm, scores.view()).map_err(|source| EvalError::Decode {
                    session: data.id.clone(),
                    structure,
                    source,
                })?;
                let by_weight = if calibrate::CALIBRATED.contains(&structure) {
                    calibrate::histograms_by_weight(&hsmm, scores.view()).map_err(|source| {
                        EvalError::Decode {
                            session: data.id.clone(),
                            structure,
                            source,
                        }
                    })?
                } else {
                    Vec::new()
                };
                let rows: Vec<[f32; 3]> = (0..frames)
                    .map(|t| std::array::from_fn(|j| affect[[t, j]]))
                    .collect();
                let mut animation = animate_offline(&pool, &path.segments, &rows, &speech)?;
                // As served: the pipeline's roll and wander on top.
                let mut wander = Wander::new(&model.skeleton, wander_rms_rad);
                for (k, (pose, &active)) in animation.poses.iter_mut().zip(&speech).enumerate() {
                    roll.apply(pose);
                    wander.apply(pose, k as u64, active);
                }
                let starts: Vec<usize> = path.segments.iter().map(|g| g.start_frame).collect();
                let proxies = proxies::proxies(&animation.poses, bones, &starts, &intensity);
                let speeds = Speeds::from_tracks(&ArmTracks::from_poses(
                    &model.skeleton,
                    &animation.poses,
                    f64::from(FPS),
                )?);
                let labels = path.labels.iter().map(|&c| c as u16).collect();
                let segments = path
                    .segments
                    .iter()
                    .map(
                        |&Segment {
                             class,
                             start_frame,
                             duration_frames,
                         }| { (start_frame, class, duration_frames) },
                    )
                    .collect();
                Ok(((labels, segments), (proxies, (by_weight, speeds))))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let (synthesised, rest): (Vec<_>, Vec<_>) = synthesised.into_iter().unzip();
        let (proxies, rest): (Vec<_>, Vec<_>) = rest.into_iter().unzip();
        let (by_weight, motion): (Vec<_>, Vec<_>) = rest.into_iter().unzip();
        let gestures: Spans = prepared
            .gestures
            .iter()
            .filter(|g| g.session == s)
            .map(|g| (g.start_frame, g.class, g.duration_frames()))
            .collect();
        let starts: Vec<usize> = gestures.iter().map(|g| g.0).collect();
        let originals = original_poses(corpus, &model, s, frames);
        let original_proxies = proxies::proxies(&originals, bones, &starts, &intensity);
        let original_motion = Speeds::from_tracks(&ArmTracks::from_poses(
            &model.skeleton,
            &originals,
            f64::from(FPS),
        )?);
        out.push(HeldOut {
            labels: frame_labels(&prepared.gestures, s, frames),
            gestures,
            clusters: quantisers
                .iter()
                .map(|c| quantise(prosody.view(), c))
                .collect(),
            synthesised,
            proxies,
            by_weight,
            fold: group.to_string(),
            original_proxies,
            motion,
            original_motion,
            estimated_affect: estimated,
            annotated_affect: data.affect.clone(),
        });
    }
    Ok(out)
}

/// A stretch of one held-out session: the resampling unit.
struct Block {
    session: usize,
    frames: std::ops::Range<usize>,
}

/// The histograms of one draw of blocks (each block as often as drawn).
struct Tally {
    original: DurationHistograms,
    synthesised: Vec<DurationHistograms>,
    /// `[q][0]` the original's, `[q][1 + k]` structure k's.
    joint: Vec<Vec<JointCounts>>,
}

fn tally(
    held_out: &[HeldOut],
    blocks: &[Block],
    draw: &[usize],
    classes: usize,
    levels: &[usize],
) -> Tally {
    let structures = held_out.first().map_or(0, |h| h.synthesised.len());
    let mut t = Tally {
        original: DurationHistograms::new(classes),
        synthesised: vec![DurationHistograms::new(classes); structures],
        joint: levels
            .iter()
            .map(|&q| vec![JointCounts::new(classes, q); structures + 1])
            .collect(),
    };
    let inside = |r: &std::ops::Range<usize>, start: usize| r.contains(&start);
    for &b in draw {
        let Block { session, frames } = &blocks[b];
        let h = &held_out[*session];
        for &(start, class, duration) in &h.gestures {
            if inside(frames, start) {
                t.original.add(class, duration);
            }
        }
        for (k, (labels, segments)) in h.synthesised.iter().enumerate() {
            for &(start, class, duration) in segments {
                if inside(frames, start) {
                    t.synthesised[k].add(class, duration);
                }
            }
            for (q, clusters) in h.clusters.iter().enumerate() {
                t.joint[q][k + 1].add_frames(&labels[frames.clone()], &clusters[frames.clone()]);
            }
        }
        for (q, clusters) in h.clusters.iter().enumerate() {
            t.joint[q][0].add_frames(&h.labels[frames.clone()], &clusters[frames.clone()]);
        }
    }
    t
}

/// The scores of one tally.
fn tally_scores(t: &Tally) -> TallyScores {
    (0..t.synthesised.len())
        .map(|k| {
            (
                duration_kld(&t.original, &t.synthesised[k]),
                t.joint
                    .iter()
                    .map(|j| gesture_prosody_kld(&j[0], &j[k + 1]))
                    .collect(),
            )
        })
        .collect()
}

fn score(
    corpus: &Corpus,
    config: &EvalConfig,
    held_out: &[HeldOut],
    folds: Vec<String>,
    sweep: Vec<(usize, [f64; 3])>,
) -> EvalReport {
    let classes = config.train.classes;
    let levels = &config.quantisation_levels;
    let structures = &config.train.structures;
    let mut blocks = Vec::new();
    for (session, h) in held_out.iter().enumerate() {
        let n = h.labels.len();
        let count = n.div_ceil(BLOCK_FRAMES).max(1);
        for b in 0..count {
            blocks.push(Block {
                session,
                frames: (b * n / count)..((b + 1) * n / count),
            });
        }
    }
    let all: Vec<usize> = (0..blocks.len()).collect();
    let full = tally(held_out, &blocks, &all, classes, levels);
    let full_scores = tally_scores(&full);
    let draws = block_draws(blocks.len(), config.resamples, config.train.seed);
    let resampled: Vec<TallyScores> = draws
        .par_iter()
        .map(|d| tally_scores(&tally(held_out, &blocks, d, classes, levels)))
        .collect();
    let r = resampled.len() as f64;
    let series = |k: usize, metric: usize| -> Vec<f64> {
        resampled
            .iter()
            .map(|it| match metric {
                0 => it[k].0.mean,
                q => it[k].1[q - 1].2,
            })
            .collect()
    };
    let metric_name = |metric: usize| match metric {
        0 => "D_KL^d".to_string(),
        q => format!("D_KL^gp({})", levels[q - 1]),
    };
    let baselines: Vec<(usize, Structure)> = [Structure::Prosody, Structure::Affect]
        .into_iter()
        .filter_map(|b| structures.iter().position(|&s| s == b).map(|k| (k, b)))
        .collect();
    let scores = structures
        .iter()
        .enumerate()
        .map(|(k, &structure)| {
            let mut mean = [0.0; 6];
            for it in &resampled {
                for (m, v) in mean.iter_mut().zip(it[k].0.rows()) {
                    *m += v / r;
                }
            }
            let [o_s, s_o, m, std_o_s, std_s_o, std] = mean;
            let mut significance = Vec::new();
            for &(b, baseline) in &baselines {
                if b == k {
                    continue;
                }
                for metric in 0..=levels.len() {
                    significance.push(Significance {
                        metric: metric_name(metric),
                        baseline,
                        test: paired_t_test(&series(k, metric), &series(b, metric)),
                    });
                }
            }
            let parts: Vec<Proxies> = held_out.iter().map(|h| h.proxies[k]).collect();
            StructureScores {
                structure,
                duration: DurationKld {
                    o_s,
                    s_o,
                    mean: m,
                    std_o_s,
                    std_s_o,
                    std,
                },
                duration_all: full_scores[k].0,
                gesture_prosody: levels
                    .iter()
                    .enumerate()
                    .map(|(q, &level)| (level, series(k, q + 1).iter().sum::<f64>() / r))
                    .collect(),
                gesture_prosody_all: levels
                    .iter()
                    .zip(&full_scores[k].1)
                    .map(|(&level, &(a, b, c))| (level, a, b, c))
                    .collect(),
                significance,
                proxies: Proxies::combine(&parts),
                durations: full.synthesised[k].clone(),
                joint: full.joint[0][k + 1].clone(),
            }
        })
        .collect();
    let mut affect_mse = [0.0; 3];
    let mut affect_pearson = [0.0; 3];
    for d in 0..3 {
        let column = |pick: &dyn Fn(&HeldOut) -> &Array2<f32>| -> Vec<f32> {
            held_out
                .iter()
                .flat_map(|h| pick(h).column(d).to_vec())
                .collect()
        };
        let estimated = column(&|h| &h.estimated_affect);
        let annotated = column(&|h| &h.annotated_affect);
        affect_mse[d] = mse(&estimated, &annotated);
        affect_pearson[d] = pearson(&estimated, &annotated);
    }
    let originals: Vec<Proxies> = held_out.iter().map(|h| h.original_proxies).collect();
    let calibrated = calibrated_scores(held_out, structures, classes);
    EvalReport {
        corpus: corpus.name().to_string(),
        classes,
        mixtures: config.train.mixtures,
        hat_affect: config.train.hat_affect,
        folds,
        held_out_frames: held_out.iter().map(|h| h.labels.len()).sum(),
        resamples: config.resamples,
        quantisation_levels: levels.clone(),
        sweep,
        scores,
        calibrated,
        affect_mse,
        affect_pearson,
        original_proxies: Proxies::combine(&originals),
        motion: structures
            .iter()
            .enumerate()
            .filter_map(|(k, &structure)| {
                let speeds: Vec<Speeds> = held_out.iter().map(|h| h.motion[k].clone()).collect();
                MotionStats::pooled(&speeds).map(|m| (structure, m))
            })
            .collect(),
        original_motion: MotionStats::pooled(
            &held_out
                .iter()
                .map(|h| h.original_motion.clone())
                .collect::<Vec<_>>(),
        ),
        original_durations: full.original,
        original_joint: full.joint[0][0].clone(),
        timing: EvalTiming::default(),
    }
}

/// Eq. (2) against the calibrated weight: each fold's weight is the best on
/// the other folds' held-out sessions, then that fold's sessions decoded at
/// it are pooled (see [`calibrate`]).
fn calibrated_scores(
    held_out: &[HeldOut],
    structures: &[Structure],
    classes: usize,
) -> Vec<CalibratedScores> {
    let originals: Vec<DurationHistograms> = held_out
        .iter()
        .map(|h| {
            let mut o = DurationHistograms::new(classes);
            for &(_, class, duration) in &h.gestures {
                o.add(class, duration);
            }
            o
        })
        .collect();
    let mut folds: Vec<&str> = held_out.iter().map(|h| h.fold.as_str()).collect();
    folds.dedup();
    let in_sample = folds.len() < 2;
    let mut original = DurationHistograms::new(classes);
    originals.iter().for_each(|o| original.merge(o));
    structures
        .iter()
        .enumerate()
        .filter(|(_, s)| calibrate::CALIBRATED.contains(s))
        .map(|(k, &structure)| {
            let mut eq2 = DurationHistograms::new(classes);
            let mut chosen = DurationHistograms::new(classes);
            let mut weights = Vec::new();
            for &fold in &folds {
                let others = |h: &&HeldOut| in_sample || h.fold != fold;
                let mut o = DurationHistograms::new(classes);
                let mut by_weight =
                    vec![DurationHistograms::new(classes); calibrate::WEIGHT_GRID.len()];
                for (h, oh) in held_out.iter().zip(&originals) {
                    if others(&h) {
                        o.merge(oh);
                        by_weight
                            .iter_mut()
                            .zip(&h.by_weight[k])
                            .for_each(|(b, x)| b.merge(x));
                    }
                }
                let (w, _) = calibrate::best_weight(&o, &by_weight);
                let at = calibrate::WEIGHT_GRID
                    .iter()
                    .position(|&g| g == w)
                    .expect("the best weight is on the grid");
                for h in held_out.iter().filter(|h| h.fold == fold) {
                    eq2.merge(&h.by_weight[k][0]);
                    chosen.merge(&h.by_weight[k][at]);
                }
                weights.push((fold.to_string(), w));
            }
            CalibratedScores {
                structure,
                eq2: duration_kld(&original, &eq2),
                calibrated: duration_kld(&original, &chosen),
                weights,
                eq2_median_frames: eq2.median_frames(),
                calibrated_median_frames: chosen.median_frames(),
                in_sample,
            }
        })
        .collect()
}
