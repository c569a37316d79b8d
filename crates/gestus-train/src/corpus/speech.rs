//! A source–filter speech synthesiser whose F0 is known exactly: the speech
//! half of the synthetic corpus, and the sample the README runs.
//!
//! Not from the paper; it exists so every later stage can be tested against
//! planted truth. Syllables are planned first ([`plan_syllables`]): an
//! optional consonant onset (a fricative of shaped noise, or a plosive burst
//! after a closure), then a voiced vowel nucleus with a raised-cosine
//! intensity envelope; phrases end in pauses. The F0 contour is a phrase
//! declination plus a pitch accent on every stressed syllable, placed where
//! the caller asks (the corpus puts them on gesture strokes, the phonological
//! synchrony rule of §1). Rendering ([`render`]) runs a Rosenberg glottal
//! pulse train (its derivative: the lip-radiated flow) along the contour,
//! with a little aspiration noise, through a cascade of four Klatt formant
//! resonators interpolated between vowel targets; consonant noise goes
//! through a high-frequency resonator.
//!
//! Ground truth per 40 fps frame: the contour's F0 at the frame centre where
//! the frame is voiced through its middle 25 ms, 0 where it is unvoiced, and
//! −1 where a voicing boundary falls within it (not scored).
//!
//! Written by hand: no crate synthesises speech with a planted F0.

use std::f64::consts::PI;

use gestus_core::clock;
use gestus_core::rng::SeededRng;

/// The rendering rate.
pub const SPEECH_RATE_HZ: u32 = 16_000;

/// Formant targets (F1–F4, Hz) of five vowels.
const VOWELS: [[f64; 4]; 5] = [
    [730.0, 1090.0, 2440.0, 3400.0], // a
    [270.0, 2290.0, 3010.0, 3700.0], // i
    [300.0, 870.0, 2240.0, 3300.0],  // u
    [530.0, 1840.0, 2480.0, 3500.0], // e
    [570.0, 840.0, 2410.0, 3300.0],  // o
];
const BANDWIDTHS_HZ: [f64; 4] = [80.0, 100.0, 140.0, 200.0];

/// How the voice sounds: the affect-dependent knobs of the corpus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Voice {
    /// The pitch floor of a phrase, Hz.
    pub base_f0_hz: f64,
    /// Phrase declination and accent height, semitones.
    pub range_st: f64,
    /// Peak amplitude of a stressed vowel, full scale = 1.
    pub loudness: f64,
    /// Syllables per second.
    pub syllable_rate_hz: f64,
}

impl Default for Voice {
    fn default() -> Self {
        Voice {
            base_f0_hz: 110.0,
            range_st: 5.0,
            loudness: 0.5,
            syllable_rate_hz: 4.0,
        }
    }
}

/// A consonant onset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Onset {
    None,
    /// Noise of this duration, s.
    Fricative(f64),
    /// A closure (silence) then a burst, durations in s.
    Plosive(f64),
}

/// One planned syllable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Syllable {
    /// Start of the onset, s.
    pub start_s: f64,
    pub onset: Onset,
    /// The voiced nucleus, s.
    pub nucleus_start_s: f64,
    pub nucleus_end_s: f64,
    pub vowel: usize,
    pub stressed: bool,
    /// Peak amplitude of the nucleus.
    pub amplitude: f64,
    /// The voice's pitch floor and range while this syllable is spoken.
    pub base_f0_hz: f64,
    pub range_st: f64,
}

/// A rendered utterance with its truth.
#[derive(Clone, Debug)]
pub struct Utterance {
    pub samples: Vec<f32>,
    /// Per frame: F0 in Hz, 0 unvoiced, −1 a voicing boundary (not scored).
    pub f0_truth_hz: Vec<f32>,
    pub syllables: Vec<Syllable>,
}

/// Plans syllables from `start_s` to `end_s` into `out`; a syllable is
/// stressed, and its accent peaks, at each time in `stress_times_s` (with no
/// stress times, a third of the syllables are stressed at random).
pub fn plan_syllables(
    start_s: f64,
    end_s: f64,
    voice: &Voice,
    stress_times_s: &[f64],
    rng: &mut SeededRng,
    out: &mut Vec<Syllable>,
) {
    let mut t = start_s + 0.05 + 0.1 * rng.uniform();
    let mut in_phrase = 0;
    let phrase_len = |rng: &mut SeededRng| 4 + (rng.uniform() * 6.0) as usize;
    let mut this_phrase = phrase_len(rng);
    let mean = 1.0 / voice.syllable_rate_hz;
    while t < end_s - 0.3 {
        let onset = match rng.below(4) {
            0 => Onset::None,
            1 | 2 => Onset::Fricative(0.04 + 0.05 * rng.uniform()),
            _ => Onset::Plosive(0.05 + 0.02 * rng.uniform()),
        };
        let onset_s = match onset {
            Onset::None => 0.0,
            Onset::Fricative(d) | Onset::Plosive(d) => d,
        };
        let mut nucleus = mean * (0.45 + 0.4 * rng.uniform());
        let nucleus_start = t + onset_s;
        // A stress time falling in (or just before) this syllable claims it.
        let stressed_here = stress_times_s
            .iter()
            .any(|&s| s >= t && s < nucleus_start + nucleus + 0.05);
        let stressed = stressed_here || (stress_times_s.is_empty() && rng.below(3) == 0);
        if stressed {
            nucleus *= 1.3;
        }
        let amplitude = voice.loudness
            * if stressed {
                1.0
            } else {
                0.55 + 0.25 * rng.uniform()
            };
        out.push(Syllable {
            start_s: t,
            onset,
            nucleus_start_s: nucleus_start,
            nucleus_end_s: (nucleus_start + nucleus).min(end_s - 0.05),
            vowel: rng.below(VOWELS.len() as u64) as usize,
            stressed,
            amplitude,
            base_f0_hz: voice.base_f0_hz,
            range_st: voice.range_st,
        });
        t = nucleus_start + nucleus + 0.02 + 0.05 * rng.uniform();
        in_phrase += 1;
        if in_phrase == this_phrase {
            t += 0.25 + 0.35 * rng.uniform();
            in_phrase = 0;
            this_phrase = phrase_len(rng);
        }
    }
}

/// The F0 contour at `t_s` within syllable `current`: declination over the
/// phrase, plus accents on stressed nuclei nearby.
fn f0_at(t_s: f64, current: &Syllable, syllables: &[Syllable], phrase_start_s: f64) -> f64 {
    let declination = current.range_st * 0.5 * (-(t_s - phrase_start_s) / 1.5).exp();
    let accents: f64 = syllables
        .iter()
        .filter(|s| s.stressed && (s.nucleus_start_s - t_s).abs() < 0.6)
        .map(|s| {
            let peak = 0.5 * (s.nucleus_start_s + s.nucleus_end_s);
            s.range_st * (-((t_s - peak) / 0.09).powi(2)).exp()
        })
        .sum();
    current.base_f0_hz * 2f64.powf((declination + accents) / 12.0)
}

/// A Klatt resonator: `y = a·x + b·y₁ + c·y₂`.
#[derive(Clone, Copy, Default)]
struct Resonator {
    a: f64,
    b: f64,
    c: f64,
    y1: f64,
    y2: f64,
}

impl Resonator {
    fn tune(&mut self, f_hz: f64, bw_hz: f64, rate: f64) {
        let r = (-PI * bw_hz / rate).exp();
        self.c = -r * r;
        self.b = 2.0 * r * (2.0 * PI * f_hz / rate).cos();
        self.a = 1.0 - self.b - self.c;
    }
    fn run(&mut self, x: f64) -> f64 {
        let y = self.a * x + self.b * self.y1 + self.c * self.y2;
        self.y2 = self.y1;
        self.y1 = y;
        y
    }
}

/// Rosenberg glottal flow over one period, `p` in [0, 1).
fn glottal_flow(p: f64) -> f64 {
    const OPENING: f64 = 0.4;
    const CLOSING: f64 = 0.16;
    if p < OPENING {
        0.5 * (1.0 - (PI * p / OPENING).cos())
    } else if p < OPENING + CLOSING {
        (0.5 * PI * (p - OPENING) / CLOSING).cos()
    } else {
        0.0
    }
}

/// Renders planned syllables (in time order) to `duration_s` of 16 kHz audio.
pub fn render(syllables: &[Syllable], duration_s: f64, rng: &mut SeededRng) -> Utterance {
    let rate = SPEECH_RATE_HZ as f64;
    let n = (duration_s * rate) as usize;
    let mut samples = vec![0.0f32; n];
    let mut voiced = vec![false; n];
    let mut f0_track = vec![0.0f64; n];
    let mut formants = [Resonator::default(); 4];
    let mut fricative = Resonator::default();
    fricative.tune(4_500.0, 1_800.0, rate);
    let mut phase = 0.0f64;
    let mut last_flow = 0.0f64;
    let mut phrase_start = 0.0;
    let mut prev_end = f64::NEG_INFINITY;
    for (k, s) in syllables.iter().enumerate() {
        if s.start_s - prev_end > 0.2 {
            phrase_start = s.start_s;
        }
        prev_end = s.nucleus_end_s;
        // Consonant onset.
        let (on_a, on_b) = (
            to_index(s.start_s, rate, n),
            to_index(s.nucleus_start_s, rate, n),
        );
        if let Onset::Fricative(_) = s.onset {
            for (i, out) in samples.iter_mut().enumerate().take(on_b).skip(on_a) {
                let x = (i - on_a) as f64 / (on_b - on_a).max(1) as f64;
                let env = (PI * x).sin().powi(2) * 0.25 * s.amplitude;
                *out += (env * fricative.run(rng.normal())) as f32;
            }
        } else if let Onset::Plosive(_) = s.onset {
            let burst = to_index(s.nucleus_start_s - 0.012, rate, n);
            for (i, out) in samples.iter_mut().enumerate().take(on_b).skip(burst) {
                let x = (i - burst) as f64 / (on_b - burst).max(1) as f64;
                *out += (0.3 * s.amplitude * (1.0 - x) * fricative.run(rng.normal())) as f32;
            }
        }
        // Voiced nucleus, formants moving from the previous vowel.
        let target = VOWELS[s.vowel];
        let from = VOWELS[syllables[k.saturating_sub(1)].vowel];
        let (a, b) = (on_b, to_index(s.nucleus_end_s, rate, n));
        let near = &syllables[k.saturating_sub(3)..(k + 4).min(syllables.len())];
        let mut f0 = f0_at(s.nucleus_start_s, s, near, phrase_start);
        for i in a..b {
            let t = i as f64 / rate;
            let x = (i - a) as f64 / (b - a).max(1) as f64;
            if (i - a) % 32 == 0 {
                let glide = (x / 0.3).min(1.0);
                for (j, r) in formants.iter_mut().enumerate() {
                    r.tune(
                        from[j] + (target[j] - from[j]) * glide,
                        BANDWIDTHS_HZ[j],
                        rate,
                    );
                }
            }
            if (i - a) % 16 == 0 {
                f0 = f0_at(t, s, near, phrase_start);
            }
            phase += f0 / rate;
            if phase >= 1.0 {
                phase -= 1.0;
            }
            let flow = glottal_flow(phase);
            let excitation = (flow - last_flow) * 8.0 + 0.02 * flow * rng.normal();
            last_flow = flow;
            let attack = ((t - s.nucleus_start_s) / 0.025).min(1.0);
            let release = ((s.nucleus_end_s - t) / 0.04).min(1.0);
            let env = s.amplitude * (0.5 - 0.5 * (PI * attack.min(release)).cos());
            let y = formants.iter_mut().fold(excitation, |acc, r| r.run(acc));
            samples[i] += (env * y) as f32;
            voiced[i] = true;
            f0_track[i] = f0;
        }
    }
    // A faint noise floor, as a real recording has.
    for s in samples.iter_mut() {
        *s += (3e-4 * rng.normal()) as f32;
    }
    let peak = samples.iter().fold(0.0f32, |m, s| m.max(s.abs()));
    if peak > 0.95 {
        samples.iter_mut().for_each(|s| *s *= 0.95 / peak);
    }
    let frames = clock::frames_in(duration_s) as usize;
    let f0_truth_hz = (0..frames)
        .map(|k| {
            let centre = to_index(clock::frame_centre_s(k as u64), rate, n);
            let half = (0.0125 * rate) as usize;
            let lo = centre.saturating_sub(half);
            let hi = (centre + half).min(n);
            let all = voiced[lo..hi].iter().all(|&v| v);
            let none = voiced[lo..hi].iter().all(|&v| !v);
            if all {
                f0_track[centre.min(n - 1)] as f32
            } else if none {
                0.0
            } else {
                -1.0
            }
        })
        .collect();
    Utterance {
        samples,
        f0_truth_hz,
        syllables: syllables.to_vec(),
    }
}

fn to_index(t_s: f64, rate: f64, n: usize) -> usize {
    ((t_s.max(0.0) * rate) as usize).min(n)
}

/// Plans and renders `duration_s` of speech in one go.
pub fn synthesise(duration_s: f64, voice: &Voice, stress_times_s: &[f64], seed: u64) -> Utterance {
    let mut rng = SeededRng::new(seed);
    let mut syllables = Vec::new();
    plan_syllables(
        0.0,
        duration_s,
        voice,
        stress_times_s,
        &mut rng,
        &mut syllables,
    );
    render(&syllables, duration_s, &mut rng)
}
