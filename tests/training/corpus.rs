//! Corpus opening, validation (one test per kind of problem), loading with
//! offsets, and `gestus corpus import` on small fake dataset layouts.

use std::f32::consts::PI;
use std::path::Path;
use std::process::Command;

use crate::common::data_dir;
use crate::npz;
use gestus_core::audio::wav::write_mono_i16;
use gestus_core::prosody::ProsodyConfig;
use gestus_train::corpus::import::{import, parse_zeggs_info, Layout};
use gestus_train::corpus::{Corpus, CorpusError, Problem};
use tempfile::TempDir;

const ARMS: [&str; 6] = [
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "RightArm",
    "RightForeArm",
    "RightHand",
];

/// A BVH of a hips root with two three-joint arm chains named `names`,
/// `frames` frames at `fps`, the left upper arm swinging slowly.
fn bvh_text(names: [&str; 6], frames: usize, fps: f64) -> String {
    let mut s = String::from("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
    for side in 0..2 {
        let x = if side == 0 { 10.0 } else { -10.0 };
        for k in 0..3 {
            s.push_str(&format!(
                "JOINT {}\n{{\n  OFFSET {x} 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n",
                names[side * 3 + k]
            ));
        }
        s.push_str("End Site\n{\n  OFFSET 5 0 0\n}\n}\n}\n}\n");
    }
    s.push_str(&format!(
        "}}\nMOTION\nFrames: {frames}\nFrame Time: {:.6}\n",
        1.0 / fps
    ));
    for f in 0..frames {
        let a = 30.0 * (f as f64 / fps).sin();
        s.push_str(&format!("0 90 0 0 0 0 {a:.3} 0 0"));
        s.push_str(&" 0 10 0".repeat(5));
        s.push('\n');
    }
    s
}

/// Silence for `silence_s`, then a 150 Hz tone, `total_s` in all.
fn wav(path: &Path, rate_hz: u32, total_s: f64, silence_s: f64) {
    let n = (total_s * rate_hz as f64) as usize;
    let start = (silence_s * rate_hz as f64) as usize;
    let x: Vec<f32> = (0..n)
        .map(|i| {
            if i < start {
                0.0
            } else {
                0.4 * (2.0 * PI * 150.0 * i as f32 / rate_hz as f32).sin()
            }
        })
        .collect();
    write_mono_i16(path, rate_hz, &x).expect("write wav");
}

/// A folder with `s1.bvh`/`s1.wav` (2 s each) and a manifest body.
struct Fixture {
    dir: TempDir,
}

impl Fixture {
    fn new() -> Fixture {
        let dir = TempDir::new().expect("tempdir");
        let f = Fixture { dir };
        f.write("s1.bvh", &bvh_text(ARMS, 60, 30.0));
        wav(&f.path("s1.wav"), 16_000, 2.0, 0.0);
        f
    }

    fn path(&self, name: &str) -> std::path::PathBuf {
        self.dir.path().join(name)
    }

    fn write(&self, name: &str, text: &str) {
        std::fs::write(self.path(name), text).expect("write");
    }

    fn manifest(&self, body: &str) {
        self.write("corpus.toml", body);
    }

    fn open(&self) -> Result<Corpus, CorpusError> {
        Corpus::open(self.dir.path())
    }

    /// The problems of a corpus that must fail validation.
    fn problems(&self) -> Vec<Problem> {
        match self.open() {
            Err(CorpusError::Invalid { problems, .. }) => problems,
            Err(e) => panic!("expected validation problems, got {e}"),
            Ok(_) => panic!("expected validation problems, the corpus opened"),
        }
    }
}

const S1: &str = "[[session]]\nid = \"s1\"\ngroup = \"g1\"\nbvh = \"s1.bvh\"\nwav = \"s1.wav\"\n";

fn params() -> gestus_core::prosody::ProsodyParams {
    ProsodyConfig::default()
        .check()
        .expect("default prosody settings")
}

#[test]
fn a_valid_corpus_opens_and_loads_aligned_streams() {
    let f = Fixture::new();
    f.write("s2.bvh", &bvh_text(ARMS, 120, 60.0));
    wav(&f.path("s2.wav"), 44_100, 2.0, 0.0);
    f.write(
        "s2.affect.csv",
        "t,activation,valence,dominance\n0,-1,0,0.5\n2,1,0,0.5\n",
    );
    let labels: String = (0..80)
        .map(|k| format!("{k},{},{}\n", 0.025 * (k + 1) as f64, k / 20))
        .collect();
    f.write("s2.labels.csv", &format!("frame,t,class\n{labels}"));
    f.manifest(&format!(
        "version = 1\nname = \"tiny\"\n{S1}emotion = \"Happy\"\n[[session]]\nid = \"s2\"\ngroup = \"g2\"\nbvh = \"s2.bvh\"\nwav = \"s2.wav\"\naffect_csv = \"s2.affect.csv\"\nlabels_csv = \"s2.labels.csv\"\n"
    ));
    let corpus = f.open().expect("valid corpus");
    assert_eq!(corpus.name(), "tiny");
    assert_eq!(corpus.groups(), vec!["g1", "g2"]);
    corpus.require_groups(2).expect("two groups");
    let data = corpus.load(&params()).expect("loads");
    assert_eq!(data.len(), 2);
    for d in &data {
        assert_eq!(d.frames(), 80, "{}", d.id);
        assert_eq!(d.gesture.dim(), (80, 24));
        assert_eq!(d.affect.dim(), (80, 3));
        assert!(d
            .prosody
            .iter()
            .enumerate()
            .all(|(k, p)| p.index == k as u64));
        assert_eq!(d.prosody_features().dim(), (80, 6));
    }
    // Happy: NRC VAD (1.000, 0.735, 0.772) → A = 0.47.
    assert!((data[0].affect[[0, 0]] - 0.47).abs() < 1e-6);
    // The affect ramp a = t − 1 at frame 39 (t = 1.0 s).
    assert!(data[1].affect[[39, 0]].abs() < 1e-5);
    assert_eq!(data[1].labels.as_ref().map(|l| l[79]), Some(3));
    assert!(data[0].labels.is_none());
}

#[test]
fn offset_aligns_prosody_frame_k_with_mocap_frame_k() {
    // The tone starts at 0.75 s of audio; offset 0.25 s puts it at 0.5 s of
    // mocap time (frame 19, centre 0.5 s). A negative offset moves it later.
    for (offset_s, want_onset_s) in [(0.25, 0.5), (-0.25, 1.0), (0.0, 0.75)] {
        let f = Fixture::new();
        wav(&f.path("s1.wav"), 16_000, 2.0, 0.75);
        f.manifest(&format!(
            "version = 1\n{S1}emotion = \"neutral\"\noffset_s = {offset_s}\n"
        ));
        let corpus = f.open().expect("valid");
        let session = &corpus.sessions()[0];
        let expected_frames = (((2.0 - offset_s) * 40.0f64).round() as usize).min(80);
        assert_eq!(session.frames(), expected_frames, "offset {offset_s}");
        let prosody = session.prosody(&params()).expect("prosody");
        let onset = prosody
            .iter()
            .position(|p| p.is_voiced())
            .expect("voiced somewhere");
        let onset_s = 0.025 * (onset + 1) as f64;
        assert!(
            (onset_s - want_onset_s).abs() <= 0.05,
            "offset {offset_s}: onset at {onset_s} s, want {want_onset_s} s"
        );
    }
}

#[test]
fn toml_errors_are_one_line_naming_the_file() {
    let f = Fixture::new();
    f.manifest("version = 1\n[[session]\nid = 3\n");
    let err = f.open().expect_err("bad toml").to_string();
    assert!(err.contains("corpus.toml"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

#[test]
fn unsupported_version_is_reported() {
    let f = Fixture::new();
    f.manifest(&format!("version = 2\n{S1}emotion = \"sad\"\n"));
    let p = f.problems();
    assert!(
        matches!(p[..], [Problem::UnsupportedVersion { found: 2 }]),
        "{p:?}"
    );
}

#[test]
fn no_sessions_is_reported() {
    let f = Fixture::new();
    f.manifest("version = 1\n");
    assert_eq!(f.problems(), vec![Problem::NoSessions]);
}

#[test]
fn duplicate_ids_are_reported_once() {
    let f = Fixture::new();
    f.manifest(&format!(
        "version = 1\n{S1}emotion = \"sad\"\n{S1}emotion = \"sad\"\n"
    ));
    let p = f.problems();
    assert!(
        matches!(&p[..], [Problem::DuplicateId { session, count: 2 }] if session == "s1"),
        "{p:?}"
    );
}

#[test]
fn neither_or_both_affect_sources_are_reported() {
    let f = Fixture::new();
    f.write("a.csv", "t,activation,valence,dominance\n0,0,0,0\n");
    f.manifest(&format!("version = 1\n{S1}"));
    assert!(matches!(&f.problems()[..], [Problem::NoAffect { .. }]));
    f.manifest(&format!(
        "version = 1\n{S1}emotion = \"sad\"\naffect_csv = \"a.csv\"\n"
    ));
    assert!(matches!(&f.problems()[..], [Problem::BothAffect { .. }]));
}

#[test]
fn missing_files_are_each_reported() {
    let f = Fixture::new();
    f.manifest(
        "version = 1\n[[session]]\nid = \"s1\"\ngroup = \"g\"\nbvh = \"nope.bvh\"\nwav = \"nope.wav\"\naffect_csv = \"nope.csv\"\nlabels_csv = \"l.csv\"\nf0_csv = \"f.csv\"\n",
    );
    let p = f.problems();
    let whats: Vec<&str> = p
        .iter()
        .filter_map(|p| match p {
            Problem::MissingFile { what, .. } => Some(*what),
            _ => None,
        })
        .collect();
    assert_eq!(whats, ["BVH", "WAV", "affect CSV", "labels CSV", "f0 CSV"]);
    assert!(p[0].to_string().contains("nope.bvh"), "{}", p[0]);
}

#[test]
fn a_bvh_that_fails_to_parse_is_reported_with_its_line() {
    let f = Fixture::new();
    f.write("s1.bvh", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n");
    f.manifest(&format!("version = 1\n{S1}emotion = \"sad\"\n"));
    let p = f.problems();
    assert!(matches!(&p[..], [Problem::Bvh { .. }]), "{p:?}");
    let msg = p[0].to_string();
    assert!(msg.contains("s1.bvh") && msg.contains("line 4"), "{msg}");
}

#[test]
fn missing_arm_joints_are_listed() {
    let f = Fixture::new();
    let names = [
        "LeftArm",
        "LeftElbow",
        "LeftHand",
        "RightArm",
        "RightForeArm",
        "RightHand",
    ];
    f.write("s1.bvh", &bvh_text(names, 60, 30.0));
    f.manifest(&format!("version = 1\n{S1}emotion = \"sad\"\n"));
    let p = f.problems();
    assert!(matches!(&p[..], [Problem::JointMap { .. }]), "{p:?}");
    assert!(p[0].to_string().contains("left_forearm"), "{}", p[0]);
    // An explicit map naming absent joints lists them.
    f.manifest(&format!(
        "version = 1\n[joint_map]\nleft_upper_arm = \"LeftArm\"\nleft_forearm = \"LeftFore\"\nright_upper_arm = \"RightArm\"\nright_forearm = \"RForeArm\"\n{S1}emotion = \"sad\"\n"
    ));
    let msg = f.problems()[0].to_string();
    assert!(
        msg.contains("left_forearm = `LeftFore`") && msg.contains("right_forearm = `RForeArm`"),
        "{msg}"
    );
}

#[test]
fn a_wav_that_fails_to_open_is_reported() {
    let f = Fixture::new();
    f.write("s1.wav", "this is not a RIFF file at all");
    f.manifest(&format!("version = 1\n{S1}emotion = \"sad\"\n"));
    let p = f.problems();
    assert!(matches!(&p[..], [Problem::Wav { .. }]), "{p:?}");
    assert!(p[0].to_string().contains("s1.wav"), "{}", p[0]);
}

#[test]
fn audio_and_mocap_lengths_must_agree_after_the_offset() {
    let f = Fixture::new();
    wav(&f.path("s1.wav"), 16_000, 3.0, 0.0);
    f.manifest(&format!("version = 1\n{S1}emotion = \"sad\"\n"));
    let p = f.problems();
    assert!(
        matches!(
            &p[..],
            [Problem::LengthMismatch {
                what: "audio (after offset_s)",
                ..
            }]
        ),
        "{p:?}"
    );
    // The same audio with offset 1 s lasts 2 s on the mocap timeline: fine.
    f.manifest(&format!(
        "version = 1\n{S1}emotion = \"sad\"\noffset_s = 1.0\n"
    ));
    f.open().expect("aligned by the offset");
    // Ground truth far shorter than the mocap is reported too.
    f.write("l.csv", "frame,t,class\n0,0.025,1\n");
    f.manifest(&format!(
        "version = 1\n{S1}emotion = \"sad\"\noffset_s = 1.0\nlabels_csv = \"l.csv\"\n"
    ));
    assert!(matches!(
        &f.problems()[..],
        [Problem::LengthMismatch { what: "labels", .. }]
    ));
}

#[test]
fn affect_values_outside_the_range_or_not_finite_are_reported() {
    let f = Fixture::new();
    for (body, want) in [
        ("0,0,1.2,0", "valence = 1.2"),
        ("0,inf,0,0", "activation `inf`"),
    ] {
        f.write(
            "a.csv",
            &format!("t,activation,valence,dominance\n{body}\n"),
        );
        f.manifest(&format!("version = 1\n{S1}affect_csv = \"a.csv\"\n"));
        let p = f.problems();
        assert!(matches!(&p[..], [Problem::AffectValue { .. }]), "{p:?}");
        let msg = p[0].to_string();
        assert!(msg.contains("a.csv") && msg.contains(want), "{msg}");
    }
}

#[test]
fn malformed_affect_csvs_are_reported() {
    let f = Fixture::new();
    for (text, want) in [
        ("time,a,v,d\n0,0,0,0\n", "header"),
        (
            "t,activation,valence,dominance\n0.5,0,0,0\n0.2,0,0,0\n",
            "line 3: time 0.2 s",
        ),
    ] {
        f.write("a.csv", text);
        f.manifest(&format!("version = 1\n{S1}affect_csv = \"a.csv\"\n"));
        let p = f.problems();
        assert!(matches!(&p[..], [Problem::AffectCsv { .. }]), "{p:?}");
        assert!(p[0].to_string().contains(want), "{}", p[0]);
    }
}

#[test]
fn unknown_emotions_are_reported() {
    let f = Fixture::new();
    f.manifest(&format!("version = 1\n{S1}emotion = \"hangry\"\n"));
    let p = f.problems();
    assert!(
        matches!(&p[..], [Problem::UnknownEmotion { label, .. }] if label == "hangry"),
        "{p:?}"
    );
}

#[test]
fn malformed_ground_truth_csvs_are_reported() {
    let f = Fixture::new();
    f.write("f.csv", "frame,t,f0_hz\n0,0.025,x\n");
    f.manifest(&format!(
        "version = 1\n{S1}emotion = \"sad\"\nf0_csv = \"f.csv\"\n"
    ));
    let p = f.problems();
    assert!(
        matches!(&p[..], [Problem::TruthCsv { what: "f0", .. }]),
        "{p:?}"
    );
    assert!(p[0].to_string().contains("line 2"), "{}", p[0]);
}

#[test]
fn every_problem_of_every_session_is_reported_at_once() {
    let f = Fixture::new();
    f.manifest(&format!(
        "version = 9\n{S1}emotion = \"hangry\"\n[[session]]\nid = \"s2\"\ngroup = \"g\"\nbvh = \"gone.bvh\"\nwav = \"s1.wav\"\n"
    ));
    let err = f.open().expect_err("invalid");
    let text = err.to_string();
    // Header line, then one line per problem.
    assert_eq!(text.lines().count(), 1 + 4, "{text}");
    for want in [
        "version 9",
        "`s1`: unknown emotion",
        "`s2`: BVH file",
        "`s2`: has neither",
    ] {
        assert!(text.contains(want), "{text} lacks {want}");
    }
}

#[test]
fn fewer_than_two_groups_is_an_error_only_when_asked() {
    let f = Fixture::new();
    f.manifest(&format!("version = 1\n{S1}emotion = \"sad\"\n"));
    let corpus = f.open().expect("one group is fine to open");
    let err = corpus.require_groups(2).expect_err("eval needs two");
    assert!(matches!(
        err,
        CorpusError::TooFewGroups {
            found: 1,
            needed: 2,
            ..
        }
    ));
}

// ---- import ----

fn tiny_pair(dir: &Path, stem: &str) {
    std::fs::write(dir.join(format!("{stem}.bvh")), bvh_text(ARMS, 30, 30.0)).expect("bvh");
    wav(&dir.join(format!("{stem}.wav")), 16_000, 1.0, 0.0);
}

#[test]
fn zeggs_import_takes_styles_and_sessions_from_info_csv() {
    let d = TempDir::new().expect("tempdir");
    std::fs::write(
        d.path().join("info.csv"),
        "audio_filename,style,capture_session,anim_bvh\n001_Neutral_0.wav,Neutral,1,001_Neutral_0.bvh\n037_Flirty_1.wav,Flirty,2,037_Flirty_1.bvh\n",
    )
    .expect("info");
    tiny_pair(d.path(), "001_Neutral_0_x_1_0");
    tiny_pair(d.path(), "037_Flirty_1");
    std::fs::write(d.path().join("099_Lonely_0.bvh"), bvh_text(ARMS, 30, 30.0)).expect("bvh");
    let imp = import(Layout::Zeggs, d.path(), d.path()).expect("imports");
    let s = &imp.manifest.sessions;
    assert_eq!(s.len(), 2);
    assert_eq!(
        (
            s[0].id.as_str(),
            s[0].group.as_str(),
            s[0].emotion.as_deref()
        ),
        ("001_Neutral_0_x_1_0", "session1", Some("neutral"))
    );
    assert_eq!(
        (s[1].group.as_str(), s[1].emotion.as_deref()),
        ("session2", Some("flirty"))
    );
    assert_eq!(s[1].bvh, Path::new("037_Flirty_1.bvh"));
    assert!(
        imp.notes
            .iter()
            .any(|n| n.contains("099_Lonely_0.bvh") && n.contains("no matching .wav")),
        "{:?}",
        imp.notes
    );
    // The written manifest opens as a corpus.
    std::fs::write(d.path().join("corpus.toml"), imp.manifest.to_toml()).expect("write");
    let corpus = Corpus::open(d.path()).expect("imported corpus opens");
    assert_eq!(corpus.groups(), vec!["session1", "session2"]);
}

#[test]
fn beat_import_groups_by_speaker_and_reads_emotion_files() {
    let d = TempDir::new().expect("tempdir");
    let sub = d.path().join("2");
    std::fs::create_dir(&sub).expect("mkdir");
    tiny_pair(&sub, "2_scott_0_1_1");
    tiny_pair(&sub, "2_scott_0_2_2");
    tiny_pair(d.path(), "1_wayne_0_3_3");
    tiny_pair(d.path(), "notbeat");
    std::fs::write(sub.join("2_scott_0_2_2.csv"), "2\n2\n0\n").expect("emo");
    let imp = import(Layout::Beat, d.path(), d.path()).expect("imports");
    let s = &imp.manifest.sessions;
    let got: Vec<(&str, &str, &str)> = s
        .iter()
        .map(|s| {
            (
                s.id.as_str(),
                s.group.as_str(),
                s.emotion.as_deref().unwrap_or(""),
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            ("1_wayne_0_3_3", "1_wayne", "neutral"),
            ("2_scott_0_1_1", "2_scott", "neutral"),
            ("2_scott_0_2_2", "2_scott", "anger"),
        ]
    );
    assert_eq!(s[1].wav, Path::new("2/2_scott_0_1_1.wav"));
    assert!(
        imp.notes.iter().any(|n| n.contains("notbeat")),
        "{:?}",
        imp.notes
    );
    assert!(
        imp.notes
            .iter()
            .any(|n| n.contains("2 BEAT take(s) have no emotion file")),
        "{:?}",
        imp.notes
    );
}

#[test]
fn genea_import_pairs_across_folders_and_labels_neutral() {
    let d = TempDir::new().expect("tempdir");
    for sub in ["bvh", "wav"] {
        std::fs::create_dir(d.path().join(sub)).expect("mkdir");
    }
    for stem in ["Recording_001", "Recording_002"] {
        std::fs::write(
            d.path().join("bvh").join(format!("{stem}.bvh")),
            bvh_text(ARMS, 30, 30.0),
        )
        .expect("bvh");
        wav(
            &d.path().join("wav").join(format!("{stem}.wav")),
            16_000,
            1.0,
            0.0,
        );
    }
    let imp = import(Layout::Genea, d.path(), d.path()).expect("imports");
    assert_eq!(imp.manifest.sessions.len(), 2);
    assert!(imp
        .manifest
        .sessions
        .iter()
        .all(|s| s.group == "Recording" && s.emotion.as_deref() == Some("neutral")));
    assert_eq!(
        imp.manifest.sessions[0].bvh,
        Path::new("bvh/Recording_001.bvh")
    );
}

/// BEAT2's folders: `smplxflame_30/<stem>.npz` (2 s of motion at 30 fps)
/// and `wave16k/<stem>.wav` (`audio_s` long).
fn beat2_take(dir: &Path, stem: &str, audio_s: Option<f64>) {
    for sub in ["smplxflame_30", "wave16k"] {
        std::fs::create_dir_all(dir.join(sub)).expect("mkdir");
    }
    let poses = npz::arms_turning(60, 30.0, 45.0);
    npz::write_smplx(&dir.join(format!("smplxflame_30/{stem}.npz")), 30, &poses);
    if let Some(audio_s) = audio_s {
        wav(
            &dir.join(format!("wave16k/{stem}.wav")),
            16_000,
            audio_s,
            0.0,
        );
    }
}

#[test]
fn beat2_import_pairs_npz_with_wav_and_the_corpus_loads() {
    let d = TempDir::new().expect("tempdir");
    // The audio outlasts the motion by 0.4 s, within the 0.5 s allowed (as
    // BEAT2's 2_scott_0_1_1 does by 0.56 s, within its 1.27 s).
    beat2_take(d.path(), "2_scott_0_1_1", Some(2.4));
    beat2_take(d.path(), "2_scott_0_2_2", None);
    // A BVH + WAV pair is not a BEAT2 session: only its WAV is seen.
    tiny_pair(d.path(), "1_wayne_0_3_3");
    let imp = import(Layout::Beat2, d.path(), d.path()).expect("imports");
    let s = &imp.manifest.sessions;
    assert_eq!(s.len(), 1, "{:?}", imp.notes);
    assert_eq!(
        (
            s[0].id.as_str(),
            s[0].group.as_str(),
            s[0].emotion.as_deref()
        ),
        ("2_scott_0_1_1", "2_scott", Some("neutral"))
    );
    assert_eq!(s[0].bvh, Path::new("smplxflame_30/2_scott_0_1_1.npz"));
    assert_eq!(s[0].wav, Path::new("wave16k/2_scott_0_1_1.wav"));
    for note in [
        "2_scott_0_2_2.npz: no matching .wav",
        "1_wayne_0_3_3.wav: no matching .npz",
        "1 BEAT2 take(s) have no emotion file",
    ] {
        assert!(
            imp.notes.iter().any(|n| n.contains(note)),
            "{note}: {:?}",
            imp.notes
        );
    }

    std::fs::write(d.path().join("corpus.toml"), imp.manifest.to_toml()).expect("write");
    let corpus = Corpus::open(d.path()).expect("imported BEAT2 corpus opens");
    let data = corpus.load(&params()).expect("loads");
    // 2 s of motion at 40 fps; the audio's last 0.4 s has no motion and is
    // not part of the session.
    assert_eq!(data[0].frames(), 80);
    assert_eq!(data[0].gesture.dim(), (80, 24));
    assert!(data[0].gesture.iter().all(|v| v.is_finite()));
}

#[test]
fn a_broken_npz_in_a_corpus_is_reported_naming_the_file() {
    let f = Fixture::new();
    f.write("s1.npz", "not a zip");
    f.manifest(&format!(
        "version = 1\n{}emotion = \"sad\"\n",
        S1.replace("s1.bvh", "s1.npz")
    ));
    let p = f.problems();
    assert!(matches!(&p[..], [Problem::Bvh { .. }]), "{p:?}");
    let msg = p[0].to_string();
    assert!(
        msg.contains("s1.npz") && msg.contains("not a readable .npz"),
        "{msg}"
    );
    // The same for a missing one, which names what kind of file it wanted.
    f.manifest(&format!(
        "version = 1\n{}emotion = \"sad\"\n",
        S1.replace("s1.bvh", "gone.npz")
    ));
    let p = f.problems();
    assert!(
        p.iter()
            .any(|p| p.to_string().contains("gone.npz") && p.to_string().contains("SMPL-X")),
        "{p:?}"
    );
}

#[test]
fn import_fails_clearly_when_nothing_matches() {
    let d = TempDir::new().expect("tempdir");
    std::fs::write(d.path().join("a.bvh"), "x").expect("write");
    let err = import(Layout::Genea, d.path(), d.path()).expect_err("nothing");
    assert!(err.to_string().contains("no genea sessions found"), "{err}");
}

#[test]
#[ignore = "needs GESTUS_DATA_DIR: the ZEGGS corpus's zeggs/info.csv"]
fn the_real_zeggs_info_csv_header_is_understood() {
    let path = data_dir().join("zeggs/info.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rows = parse_zeggs_info(&text).expect("header has style and file columns");
    assert!(!rows.is_empty());
    for row in &rows {
        assert!(
            gestus_train::corpus::affect::emotion(&row.style).is_some(),
            "style {}",
            row.style
        );
        assert!(!row.bvh_stem.is_empty() && !row.capture_session.is_empty());
    }
}

#[test]
#[ignore = "needs GESTUS_DATA_DIR: realmocap/beat2_scott/2_scott_0_1_1.npz and beat/2_scott_0_1_1.wav"]
fn the_real_beat2_take_loads_cut_to_its_motion() {
    let data = data_dir();
    let motion = data.join("realmocap/beat2_scott/2_scott_0_1_1.npz");
    let audio = data.join("beat/2_scott_0_1_1.wav");
    for path in [&motion, &audio] {
        assert!(path.is_file(), "GESTUS_DATA_DIR lacks {}", path.display());
    }
    // The manifest names the files where they are (paths may be absolute).
    let d = TempDir::new().expect("tempdir");
    std::fs::write(
        d.path().join("corpus.toml"),
        format!(
            "version = 1\n[[session]]\nid = \"2_scott_0_1_1\"\ngroup = \"2_scott\"\n\
             bvh = {:?}\nwav = {:?}\nemotion = \"neutral\"\n",
            motion.to_str().expect("utf-8 path"),
            audio.to_str().expect("utf-8 path"),
        ),
    )
    .expect("write");
    let corpus = Corpus::open(d.path()).expect("the real BEAT2 take opens");
    let sessions = corpus.load(&params()).expect("loads");
    // 1906 frames at 30 fps are 63.53 s, 2541 frames at 40 fps; the audio's
    // 64.10 s (2564 frames) is cut to them.
    assert_eq!(sessions[0].frames(), 2541);
    assert_eq!(sessions[0].gesture.dim(), (2541, 24));
    assert!(sessions[0].gesture.iter().all(|v| v.is_finite()));
}

#[test]
fn corpus_import_command_writes_a_manifest_and_fails_with_one_line() {
    let d = TempDir::new().expect("tempdir");
    tiny_pair(d.path(), "Recording_001");
    let out = d.path().join("out.toml");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_gestus"))
            .args(args)
            .output()
            .expect("runs")
    };
    let dir = d.path().to_str().expect("utf-8 path");
    let ok = run(&[
        "corpus",
        "import",
        "--layout",
        "genea",
        dir,
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let text = std::fs::read_to_string(&out).expect("manifest written");
    assert!(text.contains("Recording_001.wav"), "{text}");
    let empty = TempDir::new().expect("tempdir");
    let bad = run(&[
        "corpus",
        "import",
        "--layout",
        "beat",
        empty.path().to_str().expect("utf-8"),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no beat sessions found"), "{stderr}");
}

#[test]
fn corpus_import_command_reads_a_beat2_folder() {
    let d = TempDir::new().expect("tempdir");
    beat2_take(d.path(), "2_scott_0_1_1", Some(2.4));
    let out = Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(["corpus", "import", "--layout", "beat2"])
        .arg(d.path())
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let text = std::fs::read_to_string(d.path().join("corpus.toml")).expect("manifest written");
    assert!(
        text.contains("smplxflame_30/2_scott_0_1_1.npz")
            && text.contains("wave16k/2_scott_0_1_1.wav"),
        "{text}"
    );
    Corpus::open(d.path()).expect("the written manifest opens");

    // A folder of BVH takes is not a BEAT2 one: one line saying what it wanted.
    let bvh_only = TempDir::new().expect("tempdir");
    tiny_pair(bvh_only.path(), "2_scott_0_1_1");
    let bad = Command::new(env!("CARGO_BIN_EXE_gestus"))
        .args(["corpus", "import", "--layout", "beat2"])
        .arg(bvh_only.path())
        .output()
        .expect("runs");
    assert_eq!(bad.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    let last = stderr.trim().lines().last().unwrap_or_default();
    assert!(
        last.contains("no beat2 sessions found (no SMPL-X .npz + WAV pair"),
        "{stderr}"
    );
}

#[test]
fn a_non_finite_offset_is_reported() {
    let f = Fixture::new();
    f.manifest(&format!(
        "version = 1\n{S1}emotion = \"sad\"\noffset_s = nan\n"
    ));
    let p = f.problems();
    assert!(
        p.iter().any(|p| matches!(p, Problem::BadOffset { .. })),
        "{p:?}"
    );
}

#[test]
fn a_session_shorter_than_one_frame_is_reported() {
    let f = Fixture::new();
    // One 60 fps frame (17 ms) of mocap and as much audio: no whole 25 ms frame.
    f.write("s1.bvh", &bvh_text(ARMS, 1, 60.0));
    wav(&f.path("s1.wav"), 16_000, 1.0 / 60.0, 0.0);
    f.manifest(&format!("version = 1\n{S1}emotion = \"sad\"\n"));
    let p = f.problems();
    assert!(
        p.iter().any(|p| matches!(p, Problem::TooShort { .. })),
        "{p:?}"
    );
}
