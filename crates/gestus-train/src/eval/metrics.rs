//! The paper's objective metrics (§4.3): the weighted duration KLD and its
//! weighted standard deviation (eq. 12–13) and the gesture–prosody KLD of
//! joint (class, prosody cluster) histograms (eq. 14–15). Offline; no delay.
//!
//! **Zero bins.** A histogram with an empty bin has an infinite KLD against
//! one without, so every histogram is Lidstone-smoothed before the
//! divergence: `p_k = (c_k + α) / (N + α·B)` with α = [`PSEUDO_COUNT`]
//! (0.01 counts per bin) over its B bins. A bin one histogram has once and
//! the other never then costs `log(1/α) ≈ 4.6` nats times its share, and
//! how many bins a histogram has does not change what one empty bin costs.
//! A histogram with no counts at all is uniform. Logarithms are natural
//! (nats).
//!
//! **Weights.** ω_i = T_i / Σ_j T_j with T_i the frames of the original
//! gestures of class i (§4.3.1): classes the original never shows carry no
//! weight, whatever the synthesis does with them.
//!
//! **Directions.** `O‖S` is D_KL(original ‖ synthesised) = Σ o·log(o/s),
//! `S‖O` the reverse. The paper's text calls the gesture–prosody measure
//! symmetric while eq. (15) writes one direction; [`gesture_prosody_kld`]
//! gives both and their mean, and the tables report the mean.

use gestus_core::hsmm::D_MAX_FRAMES;

/// Lidstone pseudo-count added to every histogram bin (see the module doc).
pub const PSEUDO_COUNT: f64 = 0.01;

/// The smoothed pmf of a histogram (module doc).
pub fn smoothed_pmf(counts: &[f64]) -> Vec<f64> {
    let total: f64 = counts.iter().sum::<f64>() + PSEUDO_COUNT * counts.len() as f64;
    counts.iter().map(|c| (c + PSEUDO_COUNT) / total).collect()
}

/// D_KL(p ‖ q) = Σ p_k ln(p_k / q_k), nats, for pmfs with q_k > 0 wherever
/// p_k > 0 (zero terms of p add nothing).
pub fn kl_divergence(p: &[f64], q: &[f64]) -> f64 {
    p.iter()
        .zip(q)
        .filter(|(&pk, _)| pk > 0.0)
        .map(|(&pk, &qk)| pk * (pk / qk).ln())
        .sum()
}

/// Both directions of the KLD between two histograms, each smoothed:
/// `(D(a‖b), D(b‖a))`.
pub fn kl_both_ways(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (pa, pb) = (smoothed_pmf(a), smoothed_pmf(b));
    (kl_divergence(&pa, &pb), kl_divergence(&pb, &pa))
}

/// Duration KLD of eq. (12)–(13), nats.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DurationKld {
    /// Σ ω_i D_KL(d_i ‖ d̂_i).
    pub o_s: f64,
    /// Σ ω_i D_KL(d̂_i ‖ d_i).
    pub s_o: f64,
    /// D_KL^d = Σ ω_i ½ [D(O‖S) + D(S‖O)] (eq. 12).
    pub mean: f64,
    /// Weighted standard deviation of the per-class D(O‖S).
    pub std_o_s: f64,
    /// Weighted standard deviation of the per-class D(S‖O).
    pub std_s_o: f64,
    /// S_KL^d of eq. (13): of the per-class symmetric means.
    pub std: f64,
}

impl DurationKld {
    /// The six numbers in Table 1's row order.
    pub fn rows(&self) -> [f64; 6] {
        [
            self.o_s,
            self.s_o,
            self.mean,
            self.std_o_s,
            self.std_s_o,
            self.std,
        ]
    }
}

/// Per-class duration histograms over 1..=[`D_MAX_FRAMES`] (longer
/// segments count at D_MAX), and each class's total frames.
#[derive(Clone, Debug, PartialEq)]
pub struct DurationHistograms {
    /// `counts[i][τ − 1]`: segments of class i lasting τ frames.
    pub counts: Vec<Vec<f64>>,
    /// Total frames of class i's segments.
    pub frames: Vec<f64>,
}

impl DurationHistograms {
    pub fn new(classes: usize) -> Self {
        DurationHistograms {
            counts: vec![vec![0.0; D_MAX_FRAMES]; classes],
            frames: vec![0.0; classes],
        }
    }

    /// Counts one segment of `class` lasting `duration_frames` (≥ 1).
    pub fn add(&mut self, class: usize, duration_frames: usize) {
        let bin = duration_frames.clamp(1, D_MAX_FRAMES) - 1;
        self.counts[class][bin] += 1.0;
        self.frames[class] += duration_frames as f64;
    }

    /// The median segment length over all classes, in frames (0 if empty).
    pub fn median_frames(&self) -> usize {
        let mut by_length = vec![0.0; D_MAX_FRAMES];
        for class in &self.counts {
            by_length.iter_mut().zip(class).for_each(|(x, y)| *x += y);
        }
        let half = by_length.iter().sum::<f64>() / 2.0;
        let mut seen = 0.0;
        for (bin, &n) in by_length.iter().enumerate() {
            seen += n;
            if n > 0.0 && seen >= half {
                return bin + 1;
            }
        }
        0
    }

    /// Adds another set of histograms of the same classes.
    pub fn merge(&mut self, other: &DurationHistograms) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
        self.frames
            .iter_mut()
            .zip(&other.frames)
            .for_each(|(x, y)| *x += y);
    }
}

/// The class weights ω_i = T_i / Σ T_j (all zero if there are no frames).
pub fn class_weights(frames: &[f64]) -> Vec<f64> {
    let total: f64 = frames.iter().sum();
    frames
        .iter()
        .map(|&t| if total > 0.0 { t / total } else { 0.0 })
        .collect()
}

/// Σ ω_i x_i and sqrt(Σ ω_i (x_i − mean)²).
fn weighted_mean_std(weights: &[f64], x: &[f64]) -> (f64, f64) {
    let mean: f64 = weights.iter().zip(x).map(|(w, v)| w * v).sum();
    let var: f64 = weights
        .iter()
        .zip(x)
        .map(|(w, v)| w * (v - mean).powi(2))
        .sum();
    (mean, var.sqrt())
}

/// Eq. (12)–(13) from the original and synthesised duration histograms;
/// the weights are the original's (module doc).
pub fn duration_kld(
    original: &DurationHistograms,
    synthesised: &DurationHistograms,
) -> DurationKld {
    let weights = class_weights(&original.frames);
    let mut o_s = vec![0.0; weights.len()];
    let mut s_o = vec![0.0; weights.len()];
    for (i, &w) in weights.iter().enumerate() {
        if w > 0.0 {
            (o_s[i], s_o[i]) = kl_both_ways(&original.counts[i], &synthesised.counts[i]);
        }
    }
    let symmetric: Vec<f64> = o_s.iter().zip(&s_o).map(|(a, b)| 0.5 * (a + b)).collect();
    let (o_s_mean, std_o_s) = weighted_mean_std(&weights, &o_s);
    let (s_o_mean, std_s_o) = weighted_mean_std(&weights, &s_o);
    let (mean, std) = weighted_mean_std(&weights, &symmetric);
    DurationKld {
        o_s: o_s_mean,
        s_o: s_o_mean,
        mean,
        std_o_s,
        std_s_o,
        std,
    }
}

/// Joint (gesture class, prosody cluster) counts, M × Q, row-major: eq. (14)
/// before normalising.
#[derive(Clone, Debug, PartialEq)]
pub struct JointCounts {
    pub classes: usize,
    pub clusters: usize,
    pub counts: Vec<f64>,
}

impl JointCounts {
    pub fn new(classes: usize, clusters: usize) -> Self {
        JointCounts {
            classes,
            clusters,
            counts: vec![0.0; classes * clusters],
        }
    }

    /// Counts frames: `labels[t]` is the class, `clusters[t]` the prosody
    /// cluster of frame t.
    pub fn add_frames(&mut self, labels: &[u16], clusters: &[u16]) {
        for (&g, &p) in labels.iter().zip(clusters) {
            self.counts[g as usize * self.clusters + p as usize] += 1.0;
        }
    }

    /// The joint pmf P(g_i, p_j) of eq. (14), unsmoothed.
    pub fn pmf(&self) -> Vec<f64> {
        let total: f64 = self.counts.iter().sum();
        self.counts
            .iter()
            .map(|c| if total > 0.0 { c / total } else { 0.0 })
            .collect()
    }
}

/// Eq. (15) between the original's and the synthesis's joint counts:
/// `(D(O‖S), D(S‖O), mean)`, smoothed (module doc).
pub fn gesture_prosody_kld(original: &JointCounts, synthesised: &JointCounts) -> (f64, f64, f64) {
    let (o_s, s_o) = kl_both_ways(&original.counts, &synthesised.counts);
    (o_s, s_o, 0.5 * (o_s + s_o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kld_of_known_pmfs() {
        // D([½, ½] ‖ [¼, ¾]) = ½ ln 2 + ½ ln(2/3) = ½ ln(4/3).
        let d = kl_divergence(&[0.5, 0.5], &[0.25, 0.75]);
        assert!((d - 0.5 * (4.0f64 / 3.0).ln()).abs() < 1e-15);
        // Reverse: ¼ ln(½) + ¾ ln(3/2).
        let r = kl_divergence(&[0.25, 0.75], &[0.5, 0.5]);
        assert!((r - (0.25 * 0.5f64.ln() + 0.75 * 1.5f64.ln())).abs() < 1e-15);
        assert_eq!(kl_divergence(&[0.3, 0.7], &[0.3, 0.7]), 0.0);
        // A zero of p adds nothing.
        assert!((kl_divergence(&[0.0, 1.0], &[0.5, 0.5]) - 2.0f64.ln()).abs() < 1e-15);
    }

    #[test]
    fn smoothing_of_zero_bins() {
        // Counts [1, 0]: (1.01 / 1.02, 0.01 / 1.02).
        let p = smoothed_pmf(&[1.0, 0.0]);
        assert!((p[0] - 1.01 / 1.02).abs() < 1e-15 && (p[1] - 0.01 / 1.02).abs() < 1e-15);
        assert_eq!(smoothed_pmf(&[0.0; 4]), vec![0.25; 4]);
        // Disjoint one-count histograms: D = p·ln(p/q) + q·ln(q/p) with p =
        // 1.01/1.02, q = 0.01/1.02, i.e. (p − q)·ln 101.
        let (ab, ba) = kl_both_ways(&[1.0, 0.0], &[0.0, 1.0]);
        let want = (1.0 / 1.02) * 101.0f64.ln();
        assert!((ab - want).abs() < 1e-12 && (ba - want).abs() < 1e-12);
    }

    #[test]
    fn duration_kld_weights_classes_by_original_frames() {
        let mut original = DurationHistograms::new(3);
        let mut synthesised = DurationHistograms::new(3);
        // Class 0: 30 frames, synthesised exactly (KLD 0).
        original.add(0, 10);
        original.add(0, 20);
        synthesised.add(0, 10);
        synthesised.add(0, 20);
        // Class 1: 10 frames, synthesised one frame off.
        original.add(1, 10);
        synthesised.add(1, 11);
        // Class 2: never in the original: weight 0, whatever is synthesised.
        synthesised.add(2, 50);
        assert_eq!(class_weights(&original.frames), vec![0.75, 0.25, 0.0]);
        let k = duration_kld(&original, &synthesised);
        // Class 1's two disjoint single counts over 200 bins: p = 1.01/3,
        // q = 0.01/3 (N + αB = 1 + 2 = 3); D = (p − q)·ln 101 = ln(101)/3.
        let d1 = 101.0f64.ln() / 3.0;
        assert!((k.o_s - 0.25 * d1).abs() < 1e-12);
        assert!((k.s_o - 0.25 * d1).abs() < 1e-12);
        assert!((k.mean - 0.25 * d1).abs() < 1e-12);
        // Weighted std of {0 (w ¾), d1 (w ¼)}: sqrt(¾·(¼d1)² + ¼·(¾d1)²) = d1·√3/4.
        assert!((k.std - d1 * 3.0f64.sqrt() / 4.0).abs() < 1e-12);
        assert!((k.std_o_s - k.std).abs() < 1e-12);
        // Durations past D_MAX count at D_MAX.
        original.add(0, 500);
        assert_eq!(original.counts[0][D_MAX_FRAMES - 1], 1.0);
    }

    #[test]
    fn gesture_prosody_kld_is_zero_for_equal_labels_and_grows_with_disagreement() {
        let labels: Vec<u16> = (0..100).map(|t| (t / 10 % 3) as u16).collect();
        let clusters: Vec<u16> = (0..100).map(|t| (t % 4) as u16).collect();
        let mut o = JointCounts::new(3, 4);
        o.add_frames(&labels, &clusters);
        assert_eq!(gesture_prosody_kld(&o, &o), (0.0, 0.0, 0.0));
        assert!((o.pmf().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let mut near = JointCounts::new(3, 4);
        let mut shifted = labels.clone();
        shifted[..10].iter_mut().for_each(|g| *g = 2);
        near.add_frames(&shifted, &clusters);
        let mut far = JointCounts::new(3, 4);
        far.add_frames(&[1; 100], &clusters);
        let (_, _, d_near) = gesture_prosody_kld(&o, &near);
        let (_, _, d_far) = gesture_prosody_kld(&o, &far);
        assert!(d_near > 0.0 && d_far > d_near, "{d_near} {d_far}");
    }
}
