//! The model bundle: everything `synth` and `serve` need, in one versioned
//! file — the prosody settings, the affect SVRs, the HSMM (Π, A, D), the
//! emission models of every trained structure, the gesture pool for unit
//! selection, and the skeleton to animate. Not a streaming stage.
//!
//! [`Model`] is the content; its fields are plain serialisable data (no −∞:
//! probabilities, not logs), so the JSON form documented in
//! `proto/model.schema.json` can be read by other tools.

use serde::{Deserialize, Serialize};

use crate::affect::AffectModel;
use crate::hsmm::emission::EmissionParameters;
use crate::mocap::joints::ArmBone;
use crate::prosody::ProsodyConfig;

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
