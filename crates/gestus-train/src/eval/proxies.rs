//! Beyond the paper: what an animator would look at in an arm animation,
//! measured on the same 40 fps poses for the original mocap and for each
//! structure's synthesis. Offline; no delay.
//!
//! - **Mean jerk** (rad/s³): the angular velocity of each bone is
//!   `ω_k = log(q_k⁻¹ q_{k+1}) · fps` (rotation vector of the frame step),
//!   jerk its second difference · fps²; the mean of |jerk| over bones and
//!   frames. Smooth motion has little; pops at unit joins have a lot.
//! - **Largest boundary jump** (degrees): the largest rotation of any bone
//!   between the last frame of one unit and the first of the next.
//! - **Stroke–intensity alignment**: strokes are peaks of arm speed (sum of
//!   the bones' |ω|), intensity peaks are peaks of the frame intensity (dB);
//!   a peak is a local maximum above the signal's 60th percentile, and of
//!   two peaks closer than [`PEAK_SEPARATION_FRAMES`] only the higher is
//!   kept. The score is the fraction of strokes with an intensity peak
//!   within ±[`ALIGNMENT_TOLERANCE_FRAMES`] (100 ms), and the mean distance
//!   (ms) from a stroke to its nearest intensity peak. The synthetic corpus
//!   plants a stressed syllable on every stroke, so its original mocap
//!   scores high; a synthesis that puts strokes where speech has none scores
//!   near chance.

use nalgebra::UnitQuaternion;

use gestus_core::animation::Pose;
use gestus_core::clock::FPS;

/// Peaks closer than this (200 ms) count once.
pub const PEAK_SEPARATION_FRAMES: usize = 8;
/// A stroke is aligned with an intensity peak within this (100 ms).
pub const ALIGNMENT_TOLERANCE_FRAMES: usize = 4;

/// The animator's proxies of one animation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Proxies {
    /// Frames the figures are over.
    pub frames: usize,
    pub mean_jerk_rad_s3: f64,
    pub max_boundary_jump_deg: f64,
    /// Fraction of strokes within ±100 ms of an intensity peak.
    pub aligned_strokes: f64,
    /// Mean distance from a stroke to the nearest intensity peak, ms.
    pub stroke_offset_ms: f64,
    pub strokes: usize,
}

impl Proxies {
    /// Frame-weighted mean of several animations' figures (the largest jump
    /// is the largest of all; the alignment is weighted by strokes).
    pub fn combine(parts: &[Proxies]) -> Proxies {
        let frames: usize = parts.iter().map(|p| p.frames).sum();
        let strokes: usize = parts.iter().map(|p| p.strokes).sum();
        let by = |w: &dyn Fn(&Proxies) -> f64, f: &dyn Fn(&Proxies) -> f64, total: f64| {
            if total > 0.0 {
                parts.iter().map(|p| w(p) * f(p)).sum::<f64>() / total
            } else {
                0.0
            }
        };
        Proxies {
            frames,
            mean_jerk_rad_s3: by(&|p| p.frames as f64, &|p| p.mean_jerk_rad_s3, frames as f64),
            max_boundary_jump_deg: parts
                .iter()
                .map(|p| p.max_boundary_jump_deg)
                .fold(0.0, f64::max),
            aligned_strokes: by(
                &|p| p.strokes as f64,
                &|p| p.aligned_strokes,
                strokes as f64,
            ),
            stroke_offset_ms: by(
                &|p| p.strokes as f64,
                &|p| p.stroke_offset_ms,
                strokes as f64,
            ),
            strokes,
        }
    }
}

fn step(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> nalgebra::Vector3<f64> {
    (a.inverse() * b).scaled_axis()
}

/// The figures of `poses` (`bones` bones used per pose), with units
/// starting at the frames in `boundaries` and `intensity_db` per frame.
pub fn proxies(
    poses: &[Pose],
    bones: usize,
    boundaries: &[usize],
    intensity_db: &[f32],
) -> Proxies {
    let frames = poses.len();
    let fps = f64::from(FPS);
    let velocity: Vec<Vec<nalgebra::Vector3<f64>>> = poses
        .windows(2)
        .map(|w| (0..bones).map(|b| step(&w[0][b], &w[1][b]) * fps).collect())
        .collect();
    let mut jerk_sum = 0.0;
    let mut jerk_n = 0usize;
    for w in velocity.windows(3) {
        for ((a, b), c) in w[0].iter().zip(&w[1]).zip(&w[2]) {
            jerk_sum += ((c - 2.0 * b + a) * fps * fps).norm();
            jerk_n += 1;
        }
    }
    let max_boundary_jump_deg = boundaries
        .iter()
        .filter(|&&k| k > 0 && k < frames)
        .flat_map(|&k| (0..bones).map(move |b| (k, b)))
        .map(|(k, b)| poses[k - 1][b].angle_to(&poses[k][b]).to_degrees())
        .fold(0.0, f64::max);
    let speed: Vec<f64> = velocity
        .iter()
        .map(|v| v.iter().map(|w| w.norm()).sum())
        .collect();
    let intensity: Vec<f64> = intensity_db.iter().map(|&v| f64::from(v)).collect();
    let strokes = peaks(&speed);
    let loud = peaks(&intensity[..intensity.len().min(frames)]);
    let (mut aligned, mut offset_sum) = (0usize, 0.0);
    for &s in &strokes {
        // `speed[k]` is the step from frame k to k + 1: centre it at k + ½.
        let nearest = loud
            .iter()
            .map(|&l| (l as f64 - (s as f64 + 0.5)).abs())
            .fold(f64::INFINITY, f64::min);
        if nearest <= ALIGNMENT_TOLERANCE_FRAMES as f64 {
            aligned += 1;
        }
        if nearest.is_finite() {
            offset_sum += nearest * 1000.0 / fps;
        }
    }
    let n = strokes.len();
    Proxies {
        frames,
        mean_jerk_rad_s3: if jerk_n > 0 {
            jerk_sum / jerk_n as f64
        } else {
            0.0
        },
        max_boundary_jump_deg,
        aligned_strokes: if n > 0 {
            aligned as f64 / n as f64
        } else {
            0.0
        },
        stroke_offset_ms: if n > 0 { offset_sum / n as f64 } else { 0.0 },
        strokes: n,
    }
}

/// Peaks of `x` (module doc): local maxima above the 60th percentile, the
/// higher of any two within [`PEAK_SEPARATION_FRAMES`] kept; in time order.
pub fn peaks(x: &[f64]) -> Vec<usize> {
    if x.len() < 3 {
        return Vec::new();
    }
    let mut sorted = x.to_vec();
    sorted.sort_by(f64::total_cmp);
    let threshold = sorted[sorted.len() * 6 / 10];
    let mut candidates: Vec<usize> = (1..x.len() - 1)
        .filter(|&k| x[k] > threshold && x[k] > x[k - 1] && x[k] >= x[k + 1])
        .collect();
    candidates.sort_by(|&a, &b| x[b].total_cmp(&x[a]).then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::new();
    for c in candidates {
        if kept
            .iter()
            .all(|&k| k.abs_diff(c) >= PEAK_SEPARATION_FRAMES)
        {
            kept.push(c);
        }
    }
    kept.sort_unstable();
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestus_core::animation::identity_pose;
    use nalgebra::Vector3;

    fn about_x(angles: &[f64]) -> Vec<Pose> {
        angles
            .iter()
            .map(|&a| {
                let mut p = identity_pose();
                p[0] = UnitQuaternion::from_scaled_axis(Vector3::x() * a);
                p
            })
            .collect()
    }

    #[test]
    fn jerk_and_jumps_by_hand() {
        // Constant angular velocity: no jerk.
        let steady: Vec<f64> = (0..50).map(|k| 0.01 * k as f64).collect();
        let p = proxies(&about_x(&steady), 1, &[], &[0.0; 50]);
        assert!(p.mean_jerk_rad_s3 < 1e-6, "{}", p.mean_jerk_rad_s3);
        // Angle 0 then 0.1 rad from frame 10: one jump of 0.1 rad (5.73°) at
        // the boundary; ω = 4 rad/s on one step, so the jerk (second
        // difference of ω times fps²) is 4·1600, −8·1600, 4·1600 on three
        // windows: mean over the 47 windows = 16·1600/47.
        let jump: Vec<f64> = (0..50).map(|k| if k < 10 { 0.0 } else { 0.1 }).collect();
        let p = proxies(&about_x(&jump), 1, &[10, 30], &[0.0; 50]);
        assert!((p.max_boundary_jump_deg - 0.1f64.to_degrees()).abs() < 1e-9);
        assert!((p.mean_jerk_rad_s3 - 16.0 * 1600.0 / 47.0).abs() < 1e-6);
    }

    #[test]
    fn peaks_and_alignment() {
        let mut x = vec![0.0; 40];
        x[5] = 1.0;
        x[8] = 0.9; // within 8 frames of the higher peak at 5: dropped
        x[20] = 2.0;
        x[30] = 0.5;
        assert_eq!(peaks(&x), vec![5, 20, 30]);
        // Strokes (speed peaks) at steps 9→10 and 29→30; intensity peaks at
        // frames 10 and 35: the first is aligned (½ frame), the second is
        // 5.5 frames off.
        let mut angles = vec![0.0; 40];
        let mut a = 0.0;
        for (k, v) in angles.iter_mut().enumerate() {
            a += match k {
                10 | 30 => 0.2,
                _ => 0.0,
            };
            *v = a;
        }
        let mut intensity = vec![50.0f32; 40];
        intensity[10] = 70.0;
        intensity[35] = 70.0;
        let p = proxies(&about_x(&angles), 1, &[], &intensity);
        assert_eq!(p.strokes, 2);
        assert!((p.aligned_strokes - 0.5).abs() < 1e-12);
        assert!((p.stroke_offset_ms - (0.5 + 5.5) / 2.0 * 25.0).abs() < 1e-9);
    }
}
