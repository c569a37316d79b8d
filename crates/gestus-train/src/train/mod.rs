//! Training (paper §3.1, §4.1, §4.2, §5.1): from a corpus to everything
//! `synth` and `serve` need, in one [`Model`]:
//!
//! 1. load every session: arm features, prosody `f^p`, annotated affect
//!    (`corpus`), in parallel;
//! 2. cluster the arm features into M gesture classes (`cluster`, §3.1);
//! 3. estimate Π, A and D from the gestures ([`hsmm`], eq. 1);
//! 4. fit the emission models of the requested structures (`hsmm::emission`,
//!    eq. 3–10) on the prosody and annotated affect of each class's frames —
//!    `ap` once, since `p|a`, `p|ahat` and the affect subsets all derive from
//!    its joint mixtures, which see the affect relative to its running mean
//!    (`affect::reference`, marked `relative_affect` in the model);
//! 5. train the affect SVRs (`affect`, §5.1);
//! 6. gather the gesture pool: every gesture's 40 fps arm rotations and mean
//!    affect, for unit selection (§3.3, §4.4).
//!
//! Stages 4 and 5 run side by side (rayon inside each). [`TrainReport`]
//! keeps what each stage took. With [`TrainConfig::progress`] every long
//! stage draws an indicatif bar on stderr — sessions loaded, clustering,
//! emission structures fitted, affect SVRs fitted — and none is drawn when
//! stderr is not a terminal (pipes, tests), as the clustering bar does.
//! [`prepare`] does stages 1–2 once and
//! [`train_prepared`] stages 3–6 on any subset of the sessions, so that
//! `eval` trains one model per leave-one-group-out fold without reloading
//! or re-clustering.
//!
//! # The `p|…hat` structures' training affect
//! Their joint mixture can learn from the annotated affect (as `ap` and
//! `p|a` do; the paper's reading) or from the affect the SVRs estimate —
//! what synthesis will feed them ([`HatAffect`]). The estimate is
//! cross-fitted: each training group's from SVRs trained on the other
//! groups, so the mixture sees the errors the SVRs make on an unseen
//! speaker, not their near-perfect fit on frames they were trained on; it
//! costs one SVR training per group. It wins on every figure of the
//! structure a live stream uses (`docs/evaluation.md` has the measurement),
//! so [`HatAffect::Estimated`] is the default; `--hat-affect annotated`
//! (`gestus train`, `gestus eval`) gives the paper's reading: every `p|…`
//! from `ap`.

pub mod affect;
pub mod hsmm;

use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar};
use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

use crate::cluster::{ClusterConfig, ClusterError, ClusterFit};
use crate::corpus::{Corpus, CorpusError, SessionData};
use crate::progress;
use gestus_core::affect::reference::relative_affect;
use gestus_core::affect::{AffectConfig, AffectError, AffectParams};
use gestus_core::hsmm::emission::{
    frames_by_class, EmissionError, EmissionModel, EmissionParameters,
};
use gestus_core::hsmm::{AffectSource, Structure};
use gestus_core::hsmm::{HsmmError, D_MAX_FRAMES};
use gestus_core::mocap::Skeleton;
use gestus_core::mocap::{ArmBone, JointMap};
use gestus_core::model::{HsmmParameters, Model, PoolSegment, SkeletonSpec, MODEL_VERSION};
use gestus_core::prosody::ProsodyConfig;
use gestus_core::segment::GestureSegment;

/// What to train.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// Gesture classes M (the paper settles on 40).
    pub classes: usize,
    /// Gaussian components per class, K.
    pub mixtures: usize,
    /// Structures to train; `p|…` structures are served from `ap`.
    pub structures: Vec<Structure>,
    pub seed: u64,
    pub prosody: ProsodyConfig,
    pub affect: AffectConfig,
    /// Show progress bars (loading, clustering, emissions, SVRs) on a
    /// terminal.
    pub progress: bool,
    /// The affect the `p|…hat` structures' joint mixture is trained on.
    pub hat_affect: HatAffect,
}

/// The affect stream the joint mixture behind the `p|…hat` structures is
/// trained on (the module doc says why the estimate is the default).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HatAffect {
    /// The annotated affect, as in the paper: `p|…hat` share `ap`'s mixture.
    Annotated,
    /// The SVRs' cross-fitted estimate (each group's from SVRs trained on
    /// the other groups): a joint mixture of its own, stored as `p|ahat`,
    /// trained on what synthesis will feed it.
    Estimated,
}

/// A `--hat-affect` value that is neither `annotated` nor `estimated`.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("`{0}`: want annotated or estimated")]
pub struct UnknownHatAffect(pub String);

impl std::str::FromStr for HatAffect {
    type Err = UnknownHatAffect;

    fn from_str(s: &str) -> Result<Self, UnknownHatAffect> {
        match s {
            "annotated" => Ok(HatAffect::Annotated),
            "estimated" => Ok(HatAffect::Estimated),
            _ => Err(UnknownHatAffect(s.to_string())),
        }
    }
}

impl std::fmt::Display for HatAffect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            HatAffect::Annotated => "annotated",
            HatAffect::Estimated => "estimated",
        })
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            classes: 40,
            mixtures: 4,
            structures: Structure::PAPER.to_vec(),
            seed: 1,
            prosody: ProsodyConfig::default(),
            affect: AffectConfig::default(),
            progress: false,
            hat_affect: HatAffect::Estimated,
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    #[error(transparent)]
    Corpus(#[from] CorpusError),
    #[error("clustering: {0}")]
    Cluster(#[from] ClusterError),
    #[error(transparent)]
    Hsmm(#[from] HsmmError),
    #[error("emissions: {0}")]
    Emission(#[from] EmissionError),
    #[error("affect estimator: {0}")]
    Affect(#[from] AffectError),
    #[error("training: {0}")]
    Prosody(#[from] gestus_core::prosody::ProsodyConfigError),
    #[error("training: {0}")]
    Invalid(String),
}

/// How long each stage took, and what it made.
#[derive(Clone, Debug, Default)]
pub struct TrainReport {
    pub sessions: usize,
    pub frames: usize,
    pub gestures: usize,
    pub load: Duration,
    pub cluster: Duration,
    pub emissions_and_affect: Duration,
    pub total: Duration,
}

/// The emission structures that are trained (rather than derived): every
/// `p|…` comes from `ap`, except that with [`HatAffect::Estimated`] the
/// `p|…hat` ones come from `p|ahat`, a joint mixture of its own.
fn trained_structures(requested: &[Structure], hat: HatAffect) -> Vec<Structure> {
    let mut out = Vec::new();
    for &s in requested {
        let t = match s {
            Structure::ProsodyGivenAffect {
                source: AffectSource::Estimated,
                ..
            } if hat == HatAffect::Estimated => Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
            Structure::ProsodyGivenAffect { .. } => Structure::Joint,
            other => other,
        };
        if !out.contains(&t) {
            out.push(t);
        }
    }
    out
}

/// Progress bars on stderr, or hidden ones when not wanted or stderr is
/// not a terminal. Stages that run one after another get a bar each; the
/// two that run side by side share one [`MultiProgress`] so they do not
/// draw over each other.
struct Bars {
    draw: bool,
}

impl Bars {
    fn new(enabled: bool) -> Bars {
        Bars {
            draw: progress::drawn(enabled),
        }
    }

    /// A bar of `steps` steps named `what`, counting `unit`.
    fn bar(&self, what: &str, steps: usize, unit: &str) -> ProgressBar {
        let template = format!("{what:<15} {{bar:30}} {{pos}}/{{len}} {unit}  {{elapsed}}");
        let bar = progress::bar(self.draw, Some(steps as u64), &template);
        if self.draw {
            bar.enable_steady_tick(Duration::from_millis(250));
        }
        bar
    }

    /// Bars for stages that run at the same time.
    fn side_by_side(&self, bars: [(&str, usize, &str); 2]) -> (MultiProgress, [ProgressBar; 2]) {
        let multi = MultiProgress::with_draw_target(progress::target(self.draw));
        let bars = bars.map(|(what, steps, unit)| multi.add(self.bar(what, steps, unit)));
        (multi, bars)
    }
}

/// A corpus loaded and clustered: what every model trained on the corpus,
/// or on some of its sessions, shares (`eval` trains one per fold from it).
#[derive(Clone, Debug)]
pub struct Prepared {
    /// Every session's streams, in manifest order.
    pub data: Vec<SessionData>,
    /// `T × 6` prosody features `f^p` of every session.
    pub prosody: Vec<Array2<f32>>,
    /// The clustering of every session's motion into M classes.
    pub fit: ClusterFit,
    /// The gesture segments of [`ClusterFit::gestures`], session then time
    /// order.
    pub gestures: Vec<GestureSegment>,
    pub load: Duration,
    pub cluster: Duration,
}

impl TrainConfig {
    /// The clustering settings of this configuration, for `classes` classes.
    pub fn cluster_config(&self, classes: usize) -> ClusterConfig {
        ClusterConfig {
            n_classes: classes,
            seed: self.seed,
            progress: self.progress,
            ..ClusterConfig::default()
        }
    }
}

/// Stages 1–2: loads every session of `corpus` and clusters all of their
/// motion into `config.classes` classes.
pub fn prepare(corpus: &Corpus, config: &TrainConfig) -> Result<Prepared, TrainError> {
    let start = Instant::now();
    let prosody_params = config.prosody.clone().check()?;
    let bars = Bars::new(config.progress);
    let loading = bars.bar("loading", corpus.sessions().len(), "sessions");
    let data = corpus.load_with_progress(&prosody_params, &|| loading.inc(1))?;
    loading.finish();
    let load = start.elapsed();
    let t = Instant::now();
    let views: Vec<ArrayView2<'_, f32>> = data.iter().map(|s| s.gesture.view()).collect();
    let fit = config.cluster_config(config.classes).check()?.fit(&views)?;
    let gestures = fit.gestures();
    let prosody = data.iter().map(SessionData::prosody_features).collect();
    Ok(Prepared {
        data,
        prosody,
        fit,
        gestures,
        load,
        cluster: t.elapsed(),
    })
}

/// Trains a model on `corpus`: [`prepare`], then [`train_prepared`] on
/// every session.
pub fn train(corpus: &Corpus, config: &TrainConfig) -> Result<(Model, TrainReport), TrainError> {
    let start = Instant::now();
    if config.structures.is_empty() {
        return Err(TrainError::Invalid("no structures to train".into()));
    }
    let prepared = prepare(corpus, config)?;
    let all: Vec<usize> = (0..prepared.data.len()).collect();
    let (model, mut report) = train_prepared(corpus, &prepared, &all, config)?;
    report.total = start.elapsed();
    Ok((model, report))
}

/// Stages 3–6 on the sessions `sessions` (indices into the corpus) of a
/// prepared corpus: the HSMM, the emissions and the SVRs learn from those
/// sessions only, and the pool holds only their gestures.
pub fn train_prepared(
    corpus: &Corpus,
    prepared: &Prepared,
    sessions: &[usize],
    config: &TrainConfig,
) -> Result<(Model, TrainReport), TrainError> {
    let start = Instant::now();
    let affect_params = config.affect.clone().check()?;
    let prosody_params = config.prosody.clone().check()?;
    if config.structures.is_empty() {
        return Err(TrainError::Invalid("no structures to train".into()));
    }
    if sessions.is_empty() || sessions.iter().any(|&s| s >= prepared.data.len()) {
        return Err(TrainError::Invalid(format!(
            "sessions {sessions:?}: want a non-empty subset of the corpus's {}",
            prepared.data.len()
        )));
    }
    let chosen = |s: usize| sessions.contains(&s);
    let gestures: Vec<GestureSegment> = prepared
        .gestures
        .iter()
        .filter(|g| chosen(g.session))
        .copied()
        .collect();
    let segments: Vec<GestureSegment> = prepared
        .fit
        .segments
        .iter()
        .filter(|g| chosen(g.session))
        .copied()
        .collect();
    let data: Vec<SessionData> = sessions.iter().map(|&s| prepared.data[s].clone()).collect();
    let mut report = TrainReport {
        sessions: data.len(),
        frames: data.iter().map(SessionData::frames).sum(),
        gestures: gestures.len(),
        load: prepared.load,
        cluster: prepared.cluster,
        ..TrainReport::default()
    };

    let hsmm = hsmm::estimate_hsmm(&gestures, config.classes, D_MAX_FRAMES)?;

    let t = Instant::now();
    let prosody_views: Vec<_> = prepared.prosody.iter().map(|p| p.view()).collect();
    let affect_views: Vec<_> = prepared.data.iter().map(|s| s.affect.view()).collect();
    let frames = frames_by_class(&segments, &prosody_views, &affect_views, config.classes)?;
    // The joint mixtures see the annotated affect on f^p's reference
    // (`affect::reference`); the SVR's estimate is already a function of f^p.
    let relative = |affect: &[ArrayView2<'_, f32>]| -> Vec<Array2<f32>> {
        affect
            .iter()
            .map(|a| relative_affect(*a, &prosody_params, gestus_core::clock::FPS as f32))
            .collect()
    };
    let relative_annotated = relative(&affect_views);
    let relative_views: Vec<_> = relative_annotated.iter().map(|a| a.view()).collect();
    let joint_frames = frames_by_class(&segments, &prosody_views, &relative_views, config.classes)?;
    let to_train = trained_structures(&config.structures, config.hat_affect);
    let estimated_frames = if to_train.contains(&Structure::PROSODY_GIVEN_ESTIMATED_AFFECT) {
        let estimated = cross_fitted_affect(prepared, sessions, &affect_params, config.seed)?;
        let estimated_views: Vec<_> = estimated.iter().map(|a| a.view()).collect();
        Some(frames_by_class(
            &segments,
            &prosody_views,
            &estimated_views,
            config.classes,
        )?)
    } else {
        None
    };
    let bars = Bars::new(config.progress);
    let (_multi, [fitting, svrs]) = bars.side_by_side([
        ("emission models", to_train.len(), "structures"),
        ("affect SVRs", 3, "attributes"),
    ]);
    let (emissions, affect) = rayon::join(
        || {
            to_train
                .into_iter()
                .map(|s| {
                    let (frames, relative_affect) = match (&estimated_frames, s) {
                        (Some(e), Structure::ProsodyGivenAffect { .. }) => (e, false),
                        _ if s.uses_joint() => (&joint_frames, true),
                        _ => (&frames, false),
                    };
                    let fit =
                        EmissionModel::fit(s, frames, config.mixtures, config.seed).map(|f| {
                            EmissionParameters {
                                relative_affect,
                                ..f.model.parameters()
                            }
                        });
                    fitting.inc(1);
                    fit
                })
                .collect::<Result<Vec<_>, _>>()
        },
        || affect::train_with_progress(&data, &affect_params, config.seed, &|| svrs.inc(1)),
    );
    fitting.finish();
    svrs.finish();
    let (emissions, affect) = (emissions?, affect?);
    report.emissions_and_affect = t.elapsed();

    let pool = gesture_pool(corpus, &prepared.data, &gestures)?;
    let first = corpus
        .sessions()
        .first()
        .ok_or_else(|| TrainError::Invalid("the corpus has no sessions".into()))?;
    let skeleton = skeleton_spec(first.skeleton(), first.joint_map(), &pool_bones(corpus));
    report.total = start.elapsed();
    let model = Model {
        version: MODEL_VERSION,
        description: format!(
            "{}: {} sessions, {:.1} min; M = {}, K = {}, seed {}",
            corpus.name(),
            report.sessions,
            report.frames as f64 / 40.0 / 60.0,
            config.classes,
            config.mixtures,
            config.seed
        ),
        fps: gestus_core::clock::FPS,
        prosody: config.prosody.clone(),
        affect,
        hsmm: HsmmParameters {
            initial: hsmm.log_initial().iter().map(|l| l.exp()).collect(),
            transition: hsmm
                .log_transition()
                .rows()
                .into_iter()
                .map(|r| r.iter().map(|l| l.exp()).collect())
                .collect(),
            duration: hsmm
                .log_duration()
                .rows()
                .into_iter()
                .map(|r| r.iter().map(|l| l.exp()).collect())
                .collect(),
        },
        emissions,
        pool,
        skeleton,
        emission_weights: Vec::new(),
    };
    Ok((model, report))
}

/// The SVRs' affect estimate for every session in `sessions` (the others
/// get an empty `0 × 3`), each from SVRs that did not see it: one SVR set
/// per group of `sessions`, trained on the other groups (by session if all
/// are one group; in-sample from SVRs on all of them if there is only one
/// session). This is the affect a `p|…hat` structure sees at synthesis, on a
/// speaker it was not trained on.
fn cross_fitted_affect(
    prepared: &Prepared,
    sessions: &[usize],
    params: &AffectParams,
    seed: u64,
) -> Result<Vec<Array2<f32>>, TrainError> {
    let group_of = |s: usize| prepared.data[s].group.as_str();
    let mut groups: Vec<&str> = sessions.iter().map(|&s| group_of(s)).collect();
    groups.sort_unstable();
    groups.dedup();
    let held_out: Vec<Vec<usize>> = if groups.len() > 1 {
        groups
            .iter()
            .map(|g| {
                sessions
                    .iter()
                    .copied()
                    .filter(|&s| group_of(s) == *g)
                    .collect()
            })
            .collect()
    } else {
        sessions.iter().map(|&s| vec![s]).collect()
    };
    let mut out = vec![Array2::zeros((0, 3)); prepared.data.len()];
    if held_out.len() < 2 {
        let data: Vec<SessionData> = sessions.iter().map(|&s| prepared.data[s].clone()).collect();
        let model = affect::train(&data, params, seed)?;
        for &s in sessions {
            out[s] = model.predict(&prepared.data[s].prosody)?;
        }
        return Ok(out);
    }
    let estimates: Vec<Vec<(usize, Array2<f32>)>> = held_out
        .par_iter()
        .map(|test| -> Result<_, TrainError> {
            let data: Vec<SessionData> = sessions
                .iter()
                .filter(|s| !test.contains(s))
                .map(|&s| prepared.data[s].clone())
                .collect();
            let model = affect::train(&data, params, seed)?;
            test.iter()
                .map(|&s| Ok((s, model.predict(&prepared.data[s].prosody)?)))
                .collect()
        })
        .collect::<Result<_, _>>()?;
    for (s, a) in estimates.into_iter().flatten() {
        out[s] = a;
    }
    Ok(out)
}

/// Every gesture with its 40 fps arm rotations and mean annotated affect.
fn gesture_pool(
    corpus: &Corpus,
    data: &[SessionData],
    gestures: &[GestureSegment],
) -> Result<Vec<PoolSegment>, TrainError> {
    let bones: Vec<ArmBone> = pool_bones(corpus);
    gestures
        .iter()
        .map(|g| {
            let session = &corpus.sessions()[g.session];
            let affect = &data[g.session].affect;
            let n = g.duration_frames().max(1) as f32;
            let mut mean_affect = [0.0f32; 3];
            for k in g.start_frame..g.end_frame {
                for (d, m) in mean_affect.iter_mut().enumerate() {
                    *m += affect[[k, d]] / n;
                }
            }
            let series: Vec<&[nalgebra::UnitQuaternion<f64>]> = bones
                .iter()
                .map(|&b| {
                    session.mocap().rotations(b).ok_or_else(|| {
                        TrainError::Invalid(format!(
                            "session {}: no {}",
                            session.id(),
                            b.vrm_name()
                        ))
                    })
                })
                .collect::<Result<_, _>>()?;
            let rotations = (g.start_frame..g.end_frame)
                .map(|k| {
                    series
                        .iter()
                        .map(|s| {
                            let q = s[k.min(s.len() - 1)];
                            [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
                        })
                        .collect()
                })
                .collect();
            Ok(PoolSegment {
                class: g.class,
                session: session.id().to_string(),
                start_frame: g.start_frame,
                mean_affect,
                rotations,
            })
        })
        .collect()
}

/// The arm bones every session maps (hands only if all have them).
fn pool_bones(corpus: &Corpus) -> Vec<ArmBone> {
    ArmBone::ALL
        .into_iter()
        .filter(|&b| {
            corpus
                .sessions()
                .iter()
                .all(|s| s.joint_map().joint(b).is_some())
        })
        .collect()
}

/// The bundle's form of a skeleton, with the animated bones in the pool's
/// order. BVH says nothing of units or up axis; they are read off the spine
/// (the joints named spine, neck or head): the axis their offsets mostly
/// follow is up, and a spine longer than 5 units is taken to be in
/// centimetres.
fn skeleton_spec(skeleton: &Skeleton, map: &JointMap, bones: &[ArmBone]) -> SkeletonSpec {
    let mut spine = [0.0f64; 3];
    for j in skeleton.joints() {
        let name = j.name.to_ascii_lowercase();
        if ["spine", "neck", "head"].iter().any(|k| name.contains(k)) {
            for (s, o) in spine.iter_mut().zip(j.offset.iter()) {
                *s += o.abs();
            }
        }
    }
    let up = (0..3)
        .max_by(|&a, &b| spine[a].total_cmp(&spine[b]))
        .unwrap_or(1);
    let units = if spine.iter().sum::<f64>() > 5.0 {
        "cm"
    } else {
        "m"
    };
    let mut spec = SkeletonSpec::from_skeleton(skeleton, map, units, ["x", "y", "z"][up]);
    spec.arm_bones = bones
        .iter()
        .filter_map(|&b| map.joint(b).map(|j| (b, j)))
        .collect();
    spec
}
