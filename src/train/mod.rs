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
//!    its joint mixtures;
//! 5. train the affect SVRs (`affect`, §5.1);
//! 6. gather the gesture pool: every gesture's 40 fps arm rotations and mean
//!    affect, for unit selection (§3.3, §4.4).
//!
//! Stages 4 and 5 run side by side (rayon inside each). [`TrainReport`]
//! keeps what each stage took. With [`TrainConfig::progress`] every long
//! stage draws an indicatif bar on stderr — sessions loaded, clustering,
//! emission structures fitted, affect SVRs fitted — and none is drawn when
//! stderr is not a terminal (pipes, tests), as the clustering bar does.

pub mod hsmm;

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use ndarray::ArrayView2;

use crate::affect::{AffectConfig, AffectError, AffectModel};
use crate::cluster::{ClusterConfig, ClusterError, GestureSegment};
use crate::corpus::{Corpus, CorpusError, SessionData};
use crate::hsmm::emission::{frames_by_class, EmissionError, EmissionModel, Structure};
use crate::hsmm::{HsmmError, D_MAX_FRAMES};
use crate::mocap::bvh::Skeleton;
use crate::mocap::joints::{ArmBone, JointMap};
use crate::model::{HsmmParameters, Model, PoolSegment, SkeletonSpec, MODEL_VERSION};
use crate::prosody::ProsodyConfig;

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
/// `p|…` comes from `ap`.
fn trained_structures(requested: &[Structure]) -> Vec<Structure> {
    let mut out = Vec::new();
    for &s in requested {
        let t = match s {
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
            draw: enabled && std::io::stderr().is_terminal(),
        }
    }

    fn target(&self) -> ProgressDrawTarget {
        if self.draw {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        }
    }

    /// A bar of `steps` steps named `what`, counting `unit`.
    fn bar(&self, what: &str, steps: usize, unit: &str) -> ProgressBar {
        let bar = ProgressBar::with_draw_target(Some(steps as u64), self.target());
        let template = format!("{what:<15} {{bar:30}} {{pos}}/{{len}} {unit}  {{elapsed}}");
        if let Ok(style) = ProgressStyle::with_template(&template) {
            bar.set_style(style);
        }
        if self.draw {
            bar.enable_steady_tick(Duration::from_millis(250));
        }
        bar
    }

    /// Bars for stages that run at the same time.
    fn side_by_side(&self, bars: [(&str, usize, &str); 2]) -> (MultiProgress, [ProgressBar; 2]) {
        let multi = MultiProgress::with_draw_target(self.target());
        let bars = bars.map(|(what, steps, unit)| multi.add(self.bar(what, steps, unit)));
        (multi, bars)
    }
}

/// Trains a model on `corpus`.
pub fn train(corpus: &Corpus, config: &TrainConfig) -> Result<(Model, TrainReport), TrainError> {
    let start = Instant::now();
    let mut report = TrainReport::default();
    let prosody_params = config
        .prosody
        .clone()
        .check()
        .map_err(|e| TrainError::Invalid(e.to_string()))?;
    let affect_params = config.affect.clone().check()?;
    if config.structures.is_empty() {
        return Err(TrainError::Invalid("no structures to train".into()));
    }

    let bars = Bars::new(config.progress);
    let loading = bars.bar("loading", corpus.sessions().len(), "sessions");
    let data = corpus.load_with_progress(&prosody_params, &|| loading.inc(1))?;
    loading.finish();
    report.sessions = data.len();
    report.frames = data.iter().map(SessionData::frames).sum();
    report.load = start.elapsed();

    let t = Instant::now();
    let views: Vec<ArrayView2<'_, f32>> = data.iter().map(|s| s.gesture.view()).collect();
    let fit = ClusterConfig {
        n_classes: config.classes,
        seed: config.seed,
        progress: config.progress,
        ..ClusterConfig::default()
    }
    .check()?
    .fit(&views)?;
    let gestures = fit.gestures();
    report.gestures = gestures.len();
    report.cluster = t.elapsed();

    let hsmm = hsmm::estimate_hsmm(&gestures, config.classes, D_MAX_FRAMES)?;

    let t = Instant::now();
    let prosody: Vec<_> = data.iter().map(SessionData::prosody_features).collect();
    let prosody_views: Vec<_> = prosody.iter().map(|p| p.view()).collect();
    let affect_views: Vec<_> = data.iter().map(|s| s.affect.view()).collect();
    let frames = frames_by_class(&fit.segments, &prosody_views, &affect_views, config.classes)?;
    let structures = trained_structures(&config.structures);
    let (_multi, [fitting, svrs]) = bars.side_by_side([
        ("emission models", structures.len(), "structures"),
        ("affect SVRs", 3, "attributes"),
    ]);
    let (emissions, affect) = rayon::join(
        || {
            structures
                .into_iter()
                .map(|s| {
                    let fit = EmissionModel::fit(s, &frames, config.mixtures, config.seed)
                        .map(|f| f.model.parameters());
                    fitting.inc(1);
                    fit
                })
                .collect::<Result<Vec<_>, _>>()
        },
        || AffectModel::train_with_progress(&data, &affect_params, config.seed, &|| svrs.inc(1)),
    );
    fitting.finish();
    svrs.finish();
    let (emissions, affect) = (emissions?, affect?);
    report.emissions_and_affect = t.elapsed();

    let pool = gesture_pool(corpus, &data, &gestures)?;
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
        fps: crate::clock::FPS,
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
    };
    Ok((model, report))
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
