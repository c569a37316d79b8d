//! A session's affect on the 40 fps clock: the paper's annotated attributes
//! `f^a` (§3.1, §4.1) — activation, valence and dominance in [-1, 1], which
//! the paper's corpus annotates continuously at 60 fps and down-samples to
//! 40 fps (§5.1).
//!
//! Two sources:
//!
//! - **An affect CSV** (`t,activation,valence,dominance`, any rate, times
//!   strictly increasing, values in [-1, 1]; `t` in seconds of the session
//!   timeline, i.e. mocap time). [`AffectTrack::resample`] evaluates it at
//!   the frame centres `t_k = 0.025·(k+1)` s by linear interpolation between
//!   the two samples around `t_k`, holding the first value before the first
//!   sample and the last value after the last one. The paper does not say how
//!   it down-samples; linear interpolation keeps a 60 fps track's shape and
//!   works for any rate.
//! - **A categorical emotion label** (datasets such as ZEGGS and BEAT label a
//!   whole take), mapped to constant A/V/D through [`EMOTIONS`], taken from
//!   the NRC VAD lexicon: Saif M. Mohammad, *Obtaining Reliable Human Ratings
//!   of Valence, Arousal, and Dominance for 20,000 English Words*, ACL 2018
//!   (v1, file `NRC-VAD-Lexicon.txt`; values read from the copy redistributed
//!   in the public repository `alexander-schott/LyricGenerator`, commit
//!   08de2d24845e2a76f741cae2680af9fc0d8c714f). The lexicon's scores are in
//!   [0, 1] in the order valence, arousal, dominance; they are kept as
//!   published and mapped to [-1, 1] by `2x − 1`, arousal being the paper's
//!   activation. Each label maps to the lexicon word that names it; where
//!   the label is not itself a lexicon word the choice is listed (ZEGGS
//!   `Speech`, an unmarked speaking style → `neutral`; ZEGGS `Still`, standing
//!   still → `stillness`, since `still` is not in the lexicon).

use std::path::Path;

use ndarray::Array2;

use gestus_core::clock;

/// One categorical label and its lexicon entry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmotionEntry {
    /// The label as datasets write it, lower case (`happy`, `anger`, …).
    pub label: &'static str,
    /// The NRC VAD lexicon word it is mapped to.
    pub lexicon_word: &'static str,
    /// The lexicon's scores as published: valence, arousal, dominance in [0, 1].
    pub nrc_vad: [f32; 3],
}

impl EmotionEntry {
    /// Activation, valence, dominance in [-1, 1] (`2x − 1`).
    pub fn avd(&self) -> [f32; 3] {
        let [v, a, d] = self.nrc_vad;
        [2.0 * a - 1.0, 2.0 * v - 1.0, 2.0 * d - 1.0]
    }
}

const fn entry(
    label: &'static str,
    lexicon_word: &'static str,
    v: f32,
    a: f32,
    d: f32,
) -> EmotionEntry {
    EmotionEntry {
        label,
        lexicon_word,
        nrc_vad: [v, a, d],
    }
}

/// The emotion table: the ZEGGS styles, then the BEAT emotions not already
/// listed (`neutral` serves both). NRC VAD v1 scores (valence, arousal,
/// dominance).
pub const EMOTIONS: [EmotionEntry; 26] = [
    entry("agreement", "agreement", 0.760, 0.440, 0.736),
    entry("angry", "angry", 0.122, 0.830, 0.604),
    entry("disagreement", "disagreement", 0.104, 0.618, 0.236),
    entry("distracted", "distracted", 0.194, 0.392, 0.213),
    entry("flirty", "flirty", 0.714, 0.721, 0.491),
    entry("happy", "happy", 1.000, 0.735, 0.772),
    entry("laughing", "laughing", 0.906, 0.596, 0.534),
    entry("neutral", "neutral", 0.469, 0.184, 0.357),
    entry("old", "old", 0.410, 0.279, 0.315),
    entry("pensive", "pensive", 0.540, 0.220, 0.529),
    entry("relaxed", "relaxed", 0.865, 0.090, 0.382),
    entry("sad", "sad", 0.225, 0.333, 0.149),
    entry("sarcastic", "sarcastic", 0.397, 0.781, 0.298),
    entry("scared", "scared", 0.146, 0.828, 0.185),
    entry("sneaky", "sneaky", 0.240, 0.740, 0.560),
    entry("speech", "neutral", 0.469, 0.184, 0.357),
    entry("still", "stillness", 0.729, 0.125, 0.339),
    entry("threatening", "threatening", 0.071, 0.875, 0.652),
    entry("tired", "tired", 0.125, 0.317, 0.191),
    entry("happiness", "happiness", 0.960, 0.732, 0.850),
    entry("anger", "anger", 0.167, 0.865, 0.657),
    entry("sadness", "sadness", 0.052, 0.288, 0.164),
    entry("contempt", "contempt", 0.206, 0.635, 0.396),
    entry("surprise", "surprise", 0.875, 0.875, 0.562),
    entry("fear", "fear", 0.073, 0.840, 0.293),
    entry("disgust", "disgust", 0.052, 0.775, 0.317),
];

/// The table entry of `label` (ignoring case and surrounding space).
pub fn emotion(label: &str) -> Option<&'static EmotionEntry> {
    let label = label.trim();
    EMOTIONS
        .iter()
        .find(|e| e.label.eq_ignore_ascii_case(label))
}

/// Activation, valence, dominance in [-1, 1] of `label`, if it is in the table.
pub fn emotion_avd(label: &str) -> Option<[f32; 3]> {
    emotion(label).map(EmotionEntry::avd)
}

/// Why an affect CSV was refused; `line` is 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AffectCsvError {
    #[error("cannot read: {0}")]
    Read(String),
    #[error("line 1: header must be `t,activation,valence,dominance`, found `{0}`")]
    Header(String),
    #[error("no samples after the header")]
    Empty,
    #[error("line {line}: {message}")]
    Malformed { line: usize, message: String },
    #[error("line {line}: time {t_s} s is not after the previous sample's {previous_s} s")]
    NotIncreasing {
        line: usize,
        t_s: f64,
        previous_s: f64,
    },
    #[error("line {line}: {attribute} = {value} is outside [-1, 1]")]
    OutOfRange {
        line: usize,
        attribute: &'static str,
        value: f64,
    },
    #[error("line {line}: {attribute} `{token}` is not a finite number")]
    NonFinite {
        line: usize,
        attribute: &'static str,
        token: String,
    },
}

impl AffectCsvError {
    /// Whether the problem is a value (out of [-1, 1] or not finite) rather
    /// than the file's structure.
    pub fn is_value_error(&self) -> bool {
        matches!(
            self,
            AffectCsvError::OutOfRange { .. } | AffectCsvError::NonFinite { .. }
        )
    }
}

/// The header every affect CSV starts with.
pub const AFFECT_HEADER: &str = "t,activation,valence,dominance";
const ATTRIBUTES: [&str; 3] = ["activation", "valence", "dominance"];

/// A continuous affect annotation: samples at increasing times.
#[derive(Clone, Debug, PartialEq)]
pub struct AffectTrack {
    times_s: Vec<f64>,
    /// Activation, valence, dominance per sample.
    values: Vec<[f32; 3]>,
}

impl AffectTrack {
    /// Reads and checks an affect CSV.
    pub fn read_csv(path: &Path) -> Result<AffectTrack, AffectCsvError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| AffectCsvError::Read(e.to_string()))?;
        Self::parse_csv(&text)
    }

    /// Parses affect CSV text (blank lines are skipped).
    pub fn parse_csv(text: &str) -> Result<AffectTrack, AffectCsvError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let header = lines.next().map(|(_, l)| l.trim()).unwrap_or_default();
        let header_fields: Vec<&str> = header.split(',').map(str::trim).collect();
        if header_fields != AFFECT_HEADER.split(',').collect::<Vec<_>>() {
            return Err(AffectCsvError::Header(header.to_string()));
        }
        let mut times_s = Vec::new();
        let mut values = Vec::new();
        for (i, raw) in lines {
            let line = i + 1;
            let fields: Vec<&str> = raw.split(',').map(str::trim).collect();
            if fields.len() != 4 {
                return Err(AffectCsvError::Malformed {
                    line,
                    message: format!("expected 4 fields, found {}", fields.len()),
                });
            }
            let t_s: f64 = fields[0].parse().map_err(|_| AffectCsvError::Malformed {
                line,
                message: format!("time `{}` is not a number", fields[0]),
            })?;
            if !t_s.is_finite() {
                return Err(AffectCsvError::Malformed {
                    line,
                    message: format!("time `{}` is not finite", fields[0]),
                });
            }
            if let Some(&previous_s) = times_s.last() {
                if t_s <= previous_s {
                    return Err(AffectCsvError::NotIncreasing {
                        line,
                        t_s,
                        previous_s,
                    });
                }
            }
            let mut avd = [0.0f32; 3];
            for (k, attribute) in ATTRIBUTES.into_iter().enumerate() {
                let token = fields[k + 1];
                let value: f64 = token.parse().map_err(|_| AffectCsvError::Malformed {
                    line,
                    message: format!("{attribute} `{token}` is not a number"),
                })?;
                if !value.is_finite() {
                    return Err(AffectCsvError::NonFinite {
                        line,
                        attribute,
                        token: token.to_string(),
                    });
                }
                if !(-1.0..=1.0).contains(&value) {
                    return Err(AffectCsvError::OutOfRange {
                        line,
                        attribute,
                        value,
                    });
                }
                avd[k] = value as f32;
            }
            times_s.push(t_s);
            values.push(avd);
        }
        if times_s.is_empty() {
            return Err(AffectCsvError::Empty);
        }
        Ok(AffectTrack { times_s, values })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// Never true for a parsed track (at least one sample).
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }

    /// The value at `t_s`: linear between neighbours, held at the ends.
    pub fn at(&self, t_s: f64) -> [f32; 3] {
        let last = self.times_s.len() - 1;
        // First sample at or after t.
        let j = self.times_s.partition_point(|&s| s < t_s);
        if j == 0 {
            return self.values[0];
        }
        if j > last {
            return self.values[last];
        }
        let (t0, t1) = (self.times_s[j - 1], self.times_s[j]);
        let w = ((t_s - t0) / (t1 - t0)) as f32;
        let (a, b) = (self.values[j - 1], self.values[j]);
        std::array::from_fn(|k| a[k] + w * (b[k] - a[k]))
    }

    /// `frames × 3` (activation, valence, dominance) at the clock's frame
    /// centres.
    pub fn resample(&self, frames: usize) -> Array2<f32> {
        let mut out = Array2::zeros((frames, 3));
        for k in 0..frames {
            let v = self.at(clock::frame_centre_s(k as u64));
            for (c, x) in v.into_iter().enumerate() {
                out[[k, c]] = x;
            }
        }
        out
    }
}

/// `frames × 3` rows of one constant A/V/D (a categorical label).
pub fn constant(avd: [f32; 3], frames: usize) -> Array2<f32> {
    Array2::from_shape_fn((frames, 3), |(_, c)| avd[c])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_covers_every_zeggs_style_and_beat_emotion() {
        let zeggs = [
            "Agreement",
            "Angry",
            "Disagreement",
            "Distracted",
            "Flirty",
            "Happy",
            "Laughing",
            "Neutral",
            "Old",
            "Pensive",
            "Relaxed",
            "Sad",
            "Sarcastic",
            "Scared",
            "Sneaky",
            "Speech",
            "Still",
            "Threatening",
            "Tired",
        ];
        for label in zeggs
            .iter()
            .chain(crate::corpus::import::BEAT_EMOTIONS.iter())
        {
            let avd = emotion_avd(label).unwrap_or_else(|| panic!("{label} missing"));
            assert!(
                avd.iter().all(|x| (-1.0..=1.0).contains(x)),
                "{label}: {avd:?}"
            );
        }
        assert_eq!(emotion_avd("  HAPPY "), emotion_avd("happy"));
        assert_eq!(emotion_avd("joyful-ish"), None);
    }

    #[test]
    fn lexicon_scores_map_by_two_x_minus_one_in_avd_order() {
        // NRC VAD "happy": valence 1.000, arousal 0.735, dominance 0.772.
        let [a, v, d] = emotion_avd("happy").expect("in table");
        assert!((a - 0.47).abs() < 1e-6 && (v - 1.0).abs() < 1e-6 && (d - 0.544).abs() < 1e-6);
        assert_eq!(emotion("speech").map(|e| e.lexicon_word), Some("neutral"));
    }

    #[test]
    fn resampling_interpolates_at_frame_centres_and_holds_the_ends() {
        // 60 fps-like samples of a ramp a = t, from 0.05 s to 0.2 s.
        let mut text = String::from("t,activation,valence,dominance\n");
        for i in 0..10 {
            let t = 0.05 + i as f64 / 60.0;
            text.push_str(&format!("{t},{t},{},0.5\n", -t));
        }
        let track = AffectTrack::parse_csv(&text).expect("valid");
        let out = track.resample(12);
        // Frame 0 (0.025 s) is before the first sample: held.
        assert!((out[[0, 0]] - 0.05).abs() < 1e-6);
        // Frame 3 (0.1 s) is on the ramp.
        assert!((out[[3, 0]] - 0.1).abs() < 1e-5 && (out[[3, 1]] + 0.1).abs() < 1e-5);
        // Frame 11 (0.3 s) is after the last sample (0.2 s): held.
        assert!((out[[11, 0]] - 0.2).abs() < 1e-5);
        assert!(out.column(2).iter().all(|&d| d == 0.5));
    }

    #[test]
    fn malformed_and_out_of_range_csvs_are_refused_with_their_line() {
        let bad = [
            ("t,a,v,d\n0,0,0,0\n", "header"),
            ("t,activation,valence,dominance\n", "no samples"),
            (
                "t,activation,valence,dominance\n0,0,0\n",
                "line 2: expected 4 fields",
            ),
            (
                "t,activation,valence,dominance\n0.1,0,0,0\n0.1,0,0,0\n",
                "line 3: time 0.1 s is not after",
            ),
            (
                "t,activation,valence,dominance\n0,1.5,0,0\n",
                "line 2: activation = 1.5 is outside",
            ),
            (
                "t,activation,valence,dominance\n0,0,NaN,0\n",
                "line 2: valence `NaN` is not a finite",
            ),
        ];
        for (text, want) in bad {
            let err = AffectTrack::parse_csv(text).expect_err(want).to_string();
            assert!(err.contains(want), "{err} lacks {want}");
        }
    }
}
