//! The model bundle's content: [`Model`] and its parts, plain
//! serialisable data, and [`Model::validate`] with the accessors it makes
//! infallible.

use std::fmt::Write as _;

use ndarray::{Array1, Array2};
use serde::{Deserialize, Serialize};

use crate::affect::{AffectModel, ATTRIBUTES};
use crate::hsmm::emission::{EmissionModel, EmissionParameters};
use crate::hsmm::Hsmm;
use crate::hsmm::Structure;
use crate::mocap::{ArmBone, JointMap};
use crate::mocap::{Channel, EndSite, Joint, Skeleton};
use crate::prosody::{ProsodyConfig, ProsodyParams};

use super::error::ModelError;

/// The bundle format version this build writes and reads.
pub const MODEL_VERSION: u32 = 1;

/// A trained model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// [`MODEL_VERSION`] when written.
    pub version: u32,
    /// What it was trained on and how (free text for people).
    pub description: String,
    /// Frames per second of every per-frame quantity (40).
    pub fps: u32,
    /// The prosody extractor's settings the model was trained with.
    pub prosody: ProsodyConfig,
    /// The affect estimator (one ε-SVR per attribute).
    pub affect: AffectModel,
    /// Π, A, D.
    pub hsmm: HsmmParameters,
    /// One emission model per trained structure. `ap` carries the joint
    /// mixtures from which `p|a`, `p|ahat` and the affect subsets derive.
    pub emissions: Vec<EmissionParameters>,
    /// The gesture pool for unit selection.
    pub pool: Vec<PoolSegment>,
    /// The skeleton the pool's rotations belong to, and the output's.
    pub skeleton: SkeletonSpec,
    /// The emission weight each structure decodes with when served
    /// ([`Model::emission_weight`]), calibrated by `gestus train` on each
    /// group held out in turn. Absent (older bundles, or not calibrated): 1 for
    /// every structure, the paper's eq. (2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub emission_weights: Vec<EmissionWeight>,
}

/// A structure's calibrated emission weight `w`: the decoders see
/// `w · log b_i(f_t)` (see [`crate::hsmm::decode`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmissionWeight {
    pub structure: Structure,
    /// In (0, 1]; 1 is eq. (2).
    pub weight: f64,
}

impl EmissionWeight {
    /// Whether `weight` is one: in (0, 1] (1 is eq. 2).
    pub fn in_range(weight: f64) -> bool {
        weight > 0.0 && weight <= 1.0
    }
}

/// Π, A and D as probabilities.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HsmmParameters {
    /// Π, one per class.
    pub initial: Vec<f64>,
    /// A, row-major M × M, zero diagonal, rows summing to 1.
    pub transition: Vec<Vec<f64>>,
    /// d_i(τ) for τ = 1..=D frames, one row per class, rows summing to 1.
    pub duration: Vec<Vec<f64>>,
}

/// One training gesture segment, as unit selection uses it (§3.3, §4.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoolSegment {
    pub class: usize,
    /// Where it came from: session id and first frame (40 fps).
    pub session: String,
    pub start_frame: usize,
    /// Mean [activation, valence, dominance] over the segment (annotated).
    pub mean_affect: [f32; 3],
    /// Per 40 fps frame, the local rotation of each bone of
    /// [`SkeletonSpec::arm_bones`] (in that order) as a quaternion
    /// `[x, y, z, w]`. Its length is the segment's duration in frames; the
    /// first and last frames are the start and end poses.
    pub rotations: Vec<Vec<[f32; 4]>>,
}

impl PoolSegment {
    pub fn duration_frames(&self) -> usize {
        self.rotations.len()
    }
}

/// A BVH skeleton, as the bundle stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkeletonSpec {
    /// Joints in BVH (depth-first) order.
    pub joints: Vec<JointSpec>,
    /// `End Site`s: parent joint index and offset.
    pub end_sites: Vec<EndSiteSpec>,
    /// The animated arm bones: VRM bone and the index of its joint.
    pub arm_bones: Vec<(ArmBone, usize)>,
    /// Length unit of the offsets, e.g. "cm" (for people and clients).
    pub units: String,
    /// Which axis is up: "y" or "z".
    pub up_axis: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    /// BVH channel names in file order (`Xposition`, …, `Zrotation`).
    pub channels: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndSiteSpec {
    pub parent: usize,
    pub offset: [f64; 3],
}

/// Largest deviation of a pool quaternion's norm from 1 (the rotations are
/// `f32`, renormalised before use; this only catches garbage).
pub const QUATERNION_NORM_TOLERANCE: f32 = 1e-3;

/// A part of the model is invalid: which part, and why.
fn invalid(part: impl Into<String>, problem: impl std::fmt::Display) -> ModelError {
    ModelError::Invalid {
        part: part.into(),
        problem: problem.to_string(),
    }
}

/// Refuses a version this build does not read.
pub(super) fn check_version(found: u64) -> Result<(), ModelError> {
    let supported = MODEL_VERSION;
    match found.cmp(&u64::from(supported)) {
        std::cmp::Ordering::Equal => Ok(()),
        std::cmp::Ordering::Greater => Err(ModelError::NewerVersion { found, supported }),
        std::cmp::Ordering::Less => Err(ModelError::UnsupportedVersion { found, supported }),
    }
}

impl Model {
    /// Checks everything listed in the module doc; the first problem found
    /// is the error.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_version(u64::from(self.version))?;
        if self.fps != crate::clock::FPS {
            return Err(invalid(
                "fps",
                format!(
                    "{} frames per second, gestus runs at {}",
                    self.fps,
                    crate::clock::FPS
                ),
            ));
        }
        self.prosody_params()?;
        self.affect.validate().map_err(|e| invalid("affect", e))?;
        let m = self.hsmm()?.states();
        if self.emissions.is_empty() {
            return Err(invalid("emissions", "no emission structure"));
        }
        for (i, e) in self.emissions.iter().enumerate() {
            let part = || format!("emissions[{i}] (`{}`)", e.structure);
            if self.emissions[..i]
                .iter()
                .any(|o| o.structure == e.structure)
            {
                return Err(invalid(part(), "the structure is stored twice"));
            }
            e.validate().map_err(|err| invalid(part(), err))?;
            if e.classes.len() != m {
                return Err(invalid(
                    part(),
                    format!("{} classes, the HSMM has {m}", e.classes.len()),
                ));
            }
        }
        for (i, w) in self.emission_weights.iter().enumerate() {
            let part = || format!("emission_weights[{i}] (`{}`)", w.structure);
            if !EmissionWeight::in_range(w.weight) {
                return Err(invalid(
                    part(),
                    format!("weight {}: must be in (0, 1]", w.weight),
                ));
            }
            if self.emission_weights[..i]
                .iter()
                .any(|o| o.structure == w.structure)
            {
                return Err(invalid(part(), "the structure is weighted twice"));
            }
        }
        self.skeleton.to_skeleton()?;
        self.validate_pool(m)
    }

    /// The emission weight `structure` is served with: its calibrated one;
    /// for a structure without one, that of the calibrated `p|…` structure
    /// on the same affect stream (`p|A` takes `p|a`'s, `p|Ahat` takes
    /// `p|ahat`'s: the same joint mixtures, conditioned on less); else 1,
    /// eq. (2).
    pub fn emission_weight(&self, structure: Structure) -> f64 {
        let stored = |s: Structure| {
            self.emission_weights
                .iter()
                .find(|w| w.structure == s)
                .map(|w| w.weight)
        };
        stored(structure)
            .or_else(|| match structure {
                Structure::ProsodyGivenAffect { .. } => self
                    .emission_weights
                    .iter()
                    .find(|w| {
                        matches!(w.structure, Structure::ProsodyGivenAffect { .. })
                            && w.structure.affect_source() == structure.affect_source()
                    })
                    .map(|w| w.weight),
                _ => None,
            })
            .unwrap_or(1.0)
    }

    fn validate_pool(&self, m: usize) -> Result<(), ModelError> {
        if self.pool.is_empty() {
            return Err(invalid("pool", "no gesture segments"));
        }
        let bones = self.skeleton.arm_bones.len();
        for (i, seg) in self.pool.iter().enumerate() {
            let part = || {
                format!(
                    "pool[{i}] (session `{}`, frame {})",
                    seg.session, seg.start_frame
                )
            };
            if seg.class >= m {
                return Err(invalid(part(), format!("class {} but M = {m}", seg.class)));
            }
            if seg.rotations.is_empty() {
                return Err(invalid(part(), "no frames"));
            }
            if !seg.mean_affect.iter().all(|v| v.is_finite()) {
                return Err(invalid(part(), "mean affect is not finite"));
            }
            for (f, frame) in seg.rotations.iter().enumerate() {
                if frame.len() != bones {
                    return Err(invalid(
                        part(),
                        format!(
                            "frame {f} has {} rotations for {bones} arm bones",
                            frame.len()
                        ),
                    ));
                }
                for (b, q) in frame.iter().enumerate() {
                    let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt();
                    // Written so that a NaN norm fails too.
                    let unit = (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE;
                    if !unit {
                        return Err(invalid(
                            part(),
                            format!("frame {f}, bone {b}: {q:?} is not a unit quaternion"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The checked prosody settings the model was trained with.
    pub fn prosody_params(&self) -> Result<ProsodyParams, ModelError> {
        self.prosody
            .clone()
            .check()
            .map_err(|e| invalid("prosody", e))
    }

    /// Π, A and D in the log domain for the decoders.
    pub fn hsmm(&self) -> Result<Hsmm, ModelError> {
        let h = &self.hsmm;
        let part = "hsmm";
        let m = h.initial.len();
        let matrix = |name: &str, rows: &[Vec<f64>]| -> Result<Array2<f64>, ModelError> {
            let cols = rows.first().map_or(0, Vec::len);
            if let Some(r) = rows.iter().position(|r| r.len() != cols) {
                return Err(invalid(
                    part,
                    format!(
                        "{name} row {r} has {} entries, row 0 has {cols}",
                        rows[r].len()
                    ),
                ));
            }
            Array2::from_shape_vec((rows.len(), cols), rows.concat())
                .map_err(|e| invalid(part, format!("{name}: {e}")))
        };
        let transition = matrix("transition", &h.transition)?;
        let duration = matrix("duration", &h.duration)?;
        if m == 0 {
            return Err(invalid(part, "no gesture classes"));
        }
        Hsmm::new(
            Array1::from(h.initial.clone()).view(),
            transition.view(),
            duration.view(),
        )
        .map_err(|e| invalid(part, e))
    }

    /// M, the number of gesture classes.
    pub fn classes(&self) -> usize {
        self.hsmm.initial.len()
    }

    /// Every structure this model can serve, in [`Structure::ALL`] order:
    /// the stored ones, and those derived from a stored joint mixture
    /// (`ap` or any `p|…` gives `ap`, `p|a`, `p|ahat` and every subset).
    pub fn structures(&self) -> Vec<Structure> {
        Structure::ALL
            .into_iter()
            .filter(|&s| self.emission_model(s).is_ok())
            .collect()
    }

    /// The emission model of `structure`: stored, or derived from a stored
    /// joint mixture — one trained on the same affect stream first (a model
    /// trained with `HatAffect::Estimated` stores `p|ahat`, and every
    /// `p|…hat` derives from it rather than from `ap`).
    pub fn emission_model(&self, structure: Structure) -> Result<EmissionModel, ModelError> {
        let part = format!("emission structure `{structure}`");
        if let Some(stored) = self.emissions.iter().find(|e| e.structure == structure) {
            return EmissionModel::from_parameters(stored.clone()).map_err(|e| invalid(part, e));
        }
        let mut candidates: Vec<&EmissionParameters> = self.emissions.iter().collect();
        candidates.sort_by_key(|e| e.structure.affect_source() != structure.affect_source());
        let mut source = candidates
            .into_iter()
            .map(|e| EmissionModel::from_parameters(e.clone()).and_then(|m| m.derive(structure)));
        source.find_map(Result::ok).ok_or_else(|| {
            let stored: Vec<String> = self
                .emissions
                .iter()
                .map(|e| e.structure.to_string())
                .collect();
            invalid(
                part,
                format!(
                    "not stored and not derivable from the stored {}",
                    stored.join(", ")
                ),
            )
        })
    }

    /// A short summary for people (`gestus model inspect`).
    pub fn summary(&self) -> String {
        let mut out = String::new();
        let m = self.classes();
        let _ = writeln!(out, "format version {} ({} fps)", self.version, self.fps);
        let _ = writeln!(out, "description: {}", self.description);
        let _ = writeln!(
            out,
            "gesture classes (M): {m}; duration pmfs over 1..={} frames",
            self.hsmm.duration.first().map_or(0, Vec::len)
        );
        let trained: Vec<String> = self
            .emissions
            .iter()
            .map(|e| e.structure.to_string())
            .collect();
        let served: Vec<String> = self.structures().iter().map(|s| s.to_string()).collect();
        let _ = writeln!(out, "structures trained: {}", trained.join(", "));
        let _ = writeln!(out, "structures served: {}", served.join(", "));
        if self.emission_weights.is_empty() {
            let _ = writeln!(
                out,
                "emission weights: none stored (eq. 2 for every structure)"
            );
        } else {
            let weights: Vec<String> = self
                .emission_weights
                .iter()
                .map(|w| format!("{} {}", w.structure, w.weight))
                .collect();
            let _ = writeln!(out, "emission weights: {}", weights.join(", "));
        }
        for e in &self.emissions {
            let k: Vec<usize> = e.classes.iter().map(|c| c.components()).collect();
            let (lo, hi) = (k.iter().min().unwrap_or(&0), k.iter().max().unwrap_or(&0));
            let dims = e.classes.first().map_or(0, |c| c.dims);
            let range = if lo == hi {
                format!("{lo}")
            } else {
                format!("{lo} to {hi}")
            };
            let _ = writeln!(
                out,
                "  `{}`: {dims}-D, {range} mixture components per class",
                e.structure
            );
        }
        let frames: Vec<usize> = self.pool.iter().map(PoolSegment::duration_frames).collect();
        let total: usize = frames.iter().sum();
        let fps = f64::from(self.fps.max(1));
        let (lo, hi) = (
            frames.iter().min().copied().unwrap_or(0),
            frames.iter().max().copied().unwrap_or(0),
        );
        let empty = (0..m)
            .filter(|&c| !self.pool.iter().any(|s| s.class == c))
            .count();
        let _ = writeln!(
            out,
            "gesture pool: {} segments, {:.1} minutes; durations {lo} to {hi} frames ({:.2} to {:.2} s); {empty} classes without a segment",
            self.pool.len(),
            total as f64 / fps / 60.0,
            lo as f64 / fps,
            hi as f64 / fps,
        );
        let svs: Vec<String> = self
            .affect
            .svrs()
            .iter()
            .zip(ATTRIBUTES)
            .map(|(svr, name)| format!("{name} {}", svr.dual_coef.len()))
            .collect();
        let _ = writeln!(
            out,
            "affect SVRs ({}-D input): support vectors {}",
            self.affect.context.dims(),
            svs.join(", ")
        );
        let sk = &self.skeleton;
        let bones: Vec<String> = sk
            .arm_bones
            .iter()
            .map(|&(bone, j)| {
                let name = sk.joints.get(j).map_or("?", |jt| jt.name.as_str());
                format!("{} = {name}", bone.vrm_name())
            })
            .collect();
        let _ = writeln!(
            out,
            "skeleton: {} joints, {} end sites, units {}, {} up",
            sk.joints.len(),
            sk.end_sites.len(),
            sk.units,
            sk.up_axis
        );
        let _ = writeln!(out, "arm bones: {}", bones.join(", "));
        out
    }
}

impl SkeletonSpec {
    /// The pose slot of `bone` (its place in [`Self::arm_bones`]), if the
    /// skeleton animates it.
    pub fn arm_slot(&self, bone: ArmBone) -> Option<usize> {
        self.arm_bones.iter().position(|&(b, _)| b == bone)
    }

    /// The stored form of `skeleton` with the arm bones of `map`.
    pub fn from_skeleton(skeleton: &Skeleton, map: &JointMap, units: &str, up_axis: &str) -> Self {
        SkeletonSpec {
            joints: skeleton
                .joints()
                .iter()
                .map(|j| JointSpec {
                    name: j.name.clone(),
                    parent: j.parent,
                    offset: j.offset.into(),
                    channels: j.channels.iter().map(|c| c.name().to_string()).collect(),
                })
                .collect(),
            end_sites: skeleton
                .end_sites()
                .iter()
                .map(|e| EndSiteSpec {
                    parent: e.parent,
                    offset: e.offset.into(),
                })
                .collect(),
            arm_bones: map.bones().collect(),
            units: units.to_string(),
            up_axis: up_axis.to_string(),
        }
    }

    /// The skeleton, checked by [`Skeleton::new`], and the arm bones
    /// checked against it.
    pub fn to_skeleton(&self) -> Result<Skeleton, ModelError> {
        let part = "skeleton";
        let joints = self
            .joints
            .iter()
            .map(|j| {
                let channels = j
                    .channels
                    .iter()
                    .map(|c| {
                        Channel::parse(c).ok_or_else(|| {
                            invalid(
                                part,
                                format!("joint `{}`: `{c}` is not a BVH channel name", j.name),
                            )
                        })
                    })
                    .collect::<Result<_, _>>()?;
                Ok(Joint {
                    name: j.name.clone(),
                    parent: j.parent,
                    offset: j.offset.into(),
                    channels,
                })
            })
            .collect::<Result<_, ModelError>>()?;
        let end_sites = self
            .end_sites
            .iter()
            .map(|e| EndSite {
                parent: e.parent,
                offset: e.offset.into(),
            })
            .collect();
        let skeleton = Skeleton::new(joints, end_sites).map_err(|e| invalid(part, e))?;
        if !matches!(self.up_axis.as_str(), "y" | "z") {
            return Err(invalid(
                part,
                format!("up axis `{}` must be \"y\" or \"z\"", self.up_axis),
            ));
        }
        for (i, &(bone, j)) in self.arm_bones.iter().enumerate() {
            let bone_part = || format!("skeleton arm bone {}", bone.vrm_name());
            if self.arm_bones[..i].iter().any(|&(b, _)| b == bone) {
                return Err(invalid(bone_part(), "listed twice"));
            }
            if self.arm_bones[..i].iter().any(|&(_, o)| o == j) {
                return Err(invalid(
                    bone_part(),
                    format!("joint {j} is already another bone's"),
                ));
            }
            if j >= skeleton.len() {
                return Err(invalid(
                    bone_part(),
                    format!("joint {j} out of range ({} joints)", skeleton.len()),
                ));
            }
            if skeleton.rotation_order(j).is_none() {
                return Err(invalid(
                    bone_part(),
                    format!(
                        "joint `{}` has no rotation channels",
                        skeleton.joints()[j].name
                    ),
                ));
            }
        }
        if let Some(missing) = ArmBone::ALL
            .into_iter()
            .find(|b| b.is_required() && !self.arm_bones.iter().any(|&(o, _)| o == *b))
        {
            return Err(invalid(part, format!("no arm bone {}", missing.vrm_name())));
        }
        Ok(skeleton)
    }
}
