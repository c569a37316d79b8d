//! Clustering parameters, linfa style: a plain [`ClusterConfig`] anyone can
//! fill in, validated once by [`ClusterConfig::check`] into a
//! [`ClusterParams`] that `fit` trusts.

use super::error::ClusterError;

/// The column layout of the mocap stage's arm features: 12 joint rotation
/// components (rad) followed by their 12 velocities (rad/s).
pub const ARM_VELOCITY_COLUMNS: std::ops::Range<usize> = 12..24;

/// Unchecked clustering parameters. Defaults follow the paper where it says
/// something (M = 40, §5.2) and the module doc where it does not.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterConfig {
    /// M, the number of gesture classes (branches).
    pub n_classes: usize,
    /// S, left-to-right states per branch.
    pub states_per_branch: usize,
    /// Shortest gesture segment, in frames. Rounded up to a multiple of
    /// `states_per_branch`, because every state holds at least
    /// ⌈min_segment_frames / S⌉ frames.
    pub min_segment_frames: usize,
    /// Longest segment of the initial speed-minimum cut, in frames. Only the
    /// initialisation uses it; decoding does not bound durations.
    pub init_max_segment_frames: usize,
    /// Width of the moving average applied to arm speed before cutting at its
    /// minima, in frames.
    pub speed_smoothing_frames: usize,
    /// How far arm speed must rise on both sides of a minimum for the initial
    /// cut to use it, as a fraction of the session's speed spread (90th − 10th
    /// percentile).
    pub cut_prominence_ratio: f64,
    /// Which feature columns are velocities (rad/s); their norm is arm speed.
    pub velocity_columns: Vec<usize>,
    /// Independent k-means++ restarts; the lowest inertia wins.
    pub kmeans_restarts: usize,
    /// Lloyd iterations per k-means run, at most.
    pub kmeans_max_iterations: usize,
    /// Viterbi re-estimation rounds, at most.
    pub max_iterations: usize,
    /// Whole fits from different initialisations (seeds `seed`, `seed + 1`,
    /// …); the one with the highest log-likelihood is kept. Hard EM settles
    /// in local optima (two gestures merged, another split in its phases);
    /// restarts complement the split–merge moves.
    pub restarts: usize,
    /// Rounds of split–merge moves after EM (after Ueda et al. 2000, "SMEM";
    /// see the module doc): two classes merged (pooled, or joined as the
    /// phases of one gesture), a third split, EM rerun, and the move kept if
    /// the log-likelihood rises. Rounds stop early when no move is kept.
    /// 0 turns them off.
    pub split_merge_rounds: usize,
    /// Stop when the total log-likelihood improves by less than this fraction
    /// of its magnitude.
    pub relative_tolerance: f64,
    /// Variance floor, as a fraction of each column's global variance.
    pub variance_floor_ratio: f64,
    /// Seed of every random choice (k-means++ and re-seeding splits).
    pub seed: u64,
    /// Draw an indicatif progress bar on stderr (only when it is a terminal).
    pub progress: bool,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self {
            n_classes: 40,
            states_per_branch: 8,
            min_segment_frames: 12,
            init_max_segment_frames: 200,
            speed_smoothing_frames: 5,
            cut_prominence_ratio: 0.2,
            velocity_columns: ARM_VELOCITY_COLUMNS.collect(),
            kmeans_restarts: 4,
            kmeans_max_iterations: 100,
            max_iterations: 30,
            restarts: 2,
            split_merge_rounds: 10,
            relative_tolerance: 1e-4,
            variance_floor_ratio: 1e-2,
            seed: 0,
            progress: false,
        }
    }
}

/// Checked parameters: every field is in range. Build with
/// [`ClusterConfig::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterParams {
    pub(super) config: ClusterConfig,
    pub(super) min_state_frames: usize,
}

fn invalid(name: &'static str, reason: impl Into<String>) -> ClusterError {
    ClusterError::InvalidParameter {
        name,
        reason: reason.into(),
    }
}

impl ClusterConfig {
    /// Validates the parameters.
    pub fn check(self) -> Result<ClusterParams, ClusterError> {
        if self.n_classes == 0 {
            return Err(invalid("n_classes", "must be at least 1"));
        }
        if u32::try_from(self.n_classes).is_err() {
            return Err(invalid("n_classes", "must fit in 32 bits"));
        }
        if !(1..=u8::MAX as usize).contains(&self.states_per_branch) {
            return Err(invalid("states_per_branch", "must be in 1..=255"));
        }
        if self.min_segment_frames == 0 {
            return Err(invalid("min_segment_frames", "must be at least 1"));
        }
        let min_state_frames = self.min_segment_frames.div_ceil(self.states_per_branch);
        let min_segment_frames = min_state_frames * self.states_per_branch;
        if self.init_max_segment_frames < 2 * min_segment_frames {
            return Err(invalid(
                "init_max_segment_frames",
                format!(
                    "must be at least twice the effective minimum segment \
                     ({min_segment_frames} frames)"
                ),
            ));
        }
        if self.speed_smoothing_frames == 0 {
            return Err(invalid("speed_smoothing_frames", "must be at least 1"));
        }
        if !(self.cut_prominence_ratio.is_finite() && self.cut_prominence_ratio >= 0.0) {
            return Err(invalid("cut_prominence_ratio", "must be finite and ≥ 0"));
        }
        if self.velocity_columns.is_empty() {
            return Err(invalid("velocity_columns", "must name at least one column"));
        }
        if self.kmeans_restarts == 0 {
            return Err(invalid("kmeans_restarts", "must be at least 1"));
        }
        if self.kmeans_max_iterations == 0 {
            return Err(invalid("kmeans_max_iterations", "must be at least 1"));
        }
        if self.max_iterations == 0 {
            return Err(invalid("max_iterations", "must be at least 1"));
        }
        if self.restarts == 0 {
            return Err(invalid("restarts", "must be at least 1"));
        }
        if !(self.relative_tolerance.is_finite() && self.relative_tolerance >= 0.0) {
            return Err(invalid("relative_tolerance", "must be finite and ≥ 0"));
        }
        if !(self.variance_floor_ratio.is_finite() && self.variance_floor_ratio > 0.0) {
            return Err(invalid("variance_floor_ratio", "must be finite and > 0"));
        }
        Ok(ClusterParams {
            config: self,
            min_state_frames,
        })
    }
}

impl ClusterParams {
    /// The parameters as given.
    pub fn config(&self) -> &ClusterConfig {
        &self.config
    }

    /// Frames every branch state holds at least: ⌈min_segment_frames / S⌉.
    pub fn min_state_frames(&self) -> usize {
        self.min_state_frames
    }

    /// The effective minimum segment length: S · ⌈min_segment_frames / S⌉.
    pub fn min_segment_frames(&self) -> usize {
        self.min_state_frames * self.config.states_per_branch
    }
}
