//! The model file: a bit-exact round trip; every kind of damage (not gzip,
//! truncated, flipped bytes, gzip of garbage, other JSON, a newer version,
//! a missing field, NaN written as null, wrong types, invalid contents)
//! gives an error naming the file and the part, never a panic; the JSON
//! form matches `proto/model.schema.json`; `gestus model inspect`.

use crate::fixture;

use crate::common::gestus;
use std::path::Path;
use std::sync::OnceLock;

use gestus_core::hsmm::Structure;
use gestus_core::model::{Model, ModelError};
use proptest::prelude::*;
use serde_json::{json, Value};

fn small() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| fixture::model(&fixture::SMALL, 1))
}

fn small_bytes() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| small().to_file_bytes().unwrap())
}

fn gzip(data: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(data).unwrap();
    gz.finish().unwrap()
}

fn small_json() -> Value {
    serde_json::from_str(&small().to_json_string().unwrap()).unwrap()
}

/// Loads `bytes` from a file, expecting an error; returns its message.
fn load_error(bytes: &[u8]) -> (ModelError, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.gestus");
    std::fs::write(&path, bytes).unwrap();
    let e = Model::load(&path).expect_err("the damaged model loaded");
    let msg = e.to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    let ModelError::InFile { source, .. } = e else {
        panic!("{msg}")
    };
    (*source, msg)
}

fn json_error(value: &Value) -> (ModelError, String) {
    load_error(&gzip(value.to_string().as_bytes()))
}

#[test]
fn save_and_load_round_trip_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.gestus");
    let model = small();
    model.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..2], &[0x1f, 0x8b]);
    assert_eq!(&Model::load(&path).unwrap(), model);
    let json = model.to_json_string().unwrap();
    assert!(
        json.starts_with(r#"{"format":"gestus-model","version":1,"description":"#),
        "{}",
        &json[..80]
    );
    assert_eq!(&Model::from_json_str(&json).unwrap(), model);
}

#[test]
fn a_file_that_is_not_gzip_is_recognised() {
    let (e, msg) = load_error(b"BVH HIERARCHY\nROOT Hips\n");
    assert!(matches!(e, ModelError::NotGzip), "{msg}");
    assert!(msg.contains("not gzip-compressed"), "{msg}");
    let (e, _) = load_error(b"");
    assert!(matches!(e, ModelError::NotGzip));
    // The uncompressed JSON form is not a model file.
    let (e, _) = load_error(small().to_json_string().unwrap().as_bytes());
    assert!(matches!(e, ModelError::NotGzip));
}

#[test]
fn a_truncated_file_is_refused() {
    let bytes = small_bytes();
    for cut in [
        2,
        10,
        11,
        100,
        bytes.len() / 2,
        bytes.len() - 8,
        bytes.len() - 1,
    ] {
        let (e, msg) = load_error(&bytes[..cut]);
        assert!(
            matches!(e, ModelError::Decompress(_)),
            "cut at {cut}: {msg}"
        );
    }
}

#[test]
fn a_flipped_byte_in_the_compressed_stream_is_refused() {
    let bytes = small_bytes();
    for at in [bytes.len() / 3, bytes.len() / 2, bytes.len() - 6] {
        let mut damaged = bytes.to_vec();
        damaged[at] ^= 0x10;
        let (e, msg) = load_error(&damaged);
        assert!(
            matches!(e, ModelError::Decompress(_) | ModelError::Json(_)),
            "flip at {at}: {msg}"
        );
    }
}

#[test]
fn gzip_of_garbage_is_malformed_json() {
    let (e, msg) = load_error(&gzip(&[0xde, 0xad, 0xbe, 0xef, 7, 7, 7]));
    assert!(matches!(e, ModelError::Json(_)), "{msg}");
    assert!(msg.contains("malformed model JSON"), "{msg}");
    let text = small().to_json_string().unwrap();
    let (e, msg) = load_error(&gzip(&text.as_bytes()[..text.len() / 2]));
    assert!(matches!(e, ModelError::Json(_)), "{msg}");
    assert!(msg.contains("EOF"), "{msg}");
}

#[test]
fn other_json_is_not_a_model() {
    let (e, msg) = json_error(&json!({"a": 1}));
    assert!(matches!(e, ModelError::NotAModel(_)), "{msg}");
    let mut value = small_json();
    value["format"] = json!("gestus-corpus");
    let (e, msg) = json_error(&value);
    assert!(msg.contains("\"gestus-corpus\""), "{msg}");
    assert!(matches!(e, ModelError::NotAModel(_)));
    let (e, msg) = json_error(&json!([1, 2]));
    assert!(msg.contains("not an object"), "{msg}");
    assert!(matches!(e, ModelError::NotAModel(_)));
}

#[test]
fn a_newer_version_is_named_even_with_fields_this_build_does_not_know() {
    let mut value = small_json();
    value["version"] = json!(2);
    let (e, msg) = json_error(&value);
    assert!(
        matches!(
            e,
            ModelError::NewerVersion {
                found: 2,
                supported: 1
            }
        ),
        "{msg}"
    );
    assert!(msg.contains("made by a newer gestus"), "{msg}");
    value["retargeting"] = json!({"mode": "ik"});
    let (e, _) = json_error(&value);
    assert!(matches!(e, ModelError::NewerVersion { found: 2, .. }));
    value["version"] = json!(0);
    let (e, _) = json_error(&value);
    assert!(matches!(e, ModelError::UnsupportedVersion { found: 0, .. }));
}

#[test]
fn a_missing_field_is_named() {
    let mut value = small_json();
    value.as_object_mut().unwrap().remove("fps");
    let (e, msg) = json_error(&value);
    assert!(matches!(e, ModelError::Json(_)), "{msg}");
    assert!(msg.contains("missing field `fps`"), "{msg}");
    let mut value = small_json();
    value["pool"][2].as_object_mut().unwrap().remove("class");
    let (_, msg) = json_error(&value);
    assert!(
        msg.contains("pool[2]") && msg.contains("missing field `class`"),
        "{msg}"
    );
}

#[test]
fn nan_written_as_null_is_named_with_its_path() {
    let mut value = small_json();
    value["pool"][1]["rotations"][3][0][2] = Value::Null;
    let (_, msg) = json_error(&value);
    assert!(msg.contains("pool[1].rotations[3][0][2]"), "{msg}");
    assert!(msg.contains("null"), "{msg}");
    let mut value = small_json();
    value["hsmm"]["transition"][0][1] = Value::Null;
    let (_, msg) = json_error(&value);
    assert!(msg.contains("hsmm.transition[0][1]"), "{msg}");
}

#[test]
fn wrong_types_are_named() {
    for (pointer, bad, where_) in [
        ("/fps", json!("forty"), "fps"),
        ("/pool", json!({}), "pool"),
        (
            "/skeleton/arm_bones/0/0",
            json!("LeftTentacle"),
            "skeleton.arm_bones[0][0]",
        ),
        (
            "/emissions/0/structure",
            json!("p|Q"),
            "emissions[0].structure",
        ),
        ("/pool/0/class", json!(-1), "pool[0].class"),
    ] {
        let mut value = small_json();
        *value.pointer_mut(pointer).unwrap() = bad;
        let (e, msg) = json_error(&value);
        assert!(matches!(e, ModelError::Json(_)), "{msg}");
        assert!(msg.contains(where_), "{pointer}: {msg}");
    }
}

#[test]
fn invalid_contents_name_the_part() {
    type Change = fn(&mut Model);
    let cases: [(Change, &str); 16] = [
        (|m| m.fps = 30, "fps: 30 frames per second"),
        (|m| m.hsmm.initial[0] += 0.1, "hsmm: HSMM: Π sums to"),
        (
            |m| {
                m.hsmm.transition[1][1] = 0.5;
                m.hsmm.transition[1][0] -= 0.5;
            },
            "A[1,1]",
        ),
        (|m| m.hsmm.duration[2][0] = -0.1, "duration pmf of class 2"),
        (
            |m| m.hsmm.duration[1].pop().map(drop).unwrap_or(()),
            "duration row 1",
        ),
        (
            |m| m.emissions[0].classes.pop().map(drop).unwrap_or(()),
            "emissions[0] (`p`): 2 classes, the HSMM has 3",
        ),
        (
            |m| {
                m.emissions[2].classes[1]
                    .covariances
                    .iter_mut()
                    .for_each(|v| *v = 1.0)
            },
            "emissions[2] (`ap`): emission of gesture class 1",
        ),
        (
            |m| m.emissions[1].structure = Structure::Prosody,
            "emissions[1] (`p`): the structure is stored twice",
        ),
        (|m| m.emissions.clear(), "emissions: no emission structure"),
        (
            |m| m.pool[3].class = 3,
            "pool[3] (session `session3`, frame 300): class 3 but M = 3",
        ),
        (
            |m| m.pool[0].rotations[5].pop().map(drop).unwrap_or(()),
            "pool[0] (session `session0`, frame 0): frame 5 has",
        ),
        (
            |m| m.pool[1].rotations[2][1] = [0.5, 0.0, 0.0, 0.5],
            "frame 2, bone 1",
        ),
        (
            |m| m.affect.valence.dims = 6,
            "affect: invalid affect model (valence)",
        ),
        (
            |m| m.prosody.f0_min_hz = 10.0,
            "prosody: prosody setting f0_min_hz",
        ),
        (
            |m| m.skeleton.arm_bones[0].1 = 99,
            "skeleton arm bone leftUpperArm: joint 99 out of range",
        ),
        (
            |m| m.skeleton.joints[3].channels[0] = "Wrotation".into(),
            "`Wrotation` is not a BVH channel name",
        ),
    ];
    for (change, expected) in cases {
        let mut model = small().clone();
        change(&mut model);
        let e = model.validate().expect_err(expected);
        assert!(
            e.to_string().contains(expected),
            "want `{expected}`, got `{e}`"
        );
        // Saving refuses it too, and a file holding it is refused on load.
        assert!(model.to_file_bytes().is_err());
        let value: Value = serde_json::from_str(&model.to_json_string().unwrap()).unwrap();
        let (_, msg) = json_error(&value);
        assert!(msg.contains(expected), "{msg}");
    }
}

#[test]
fn a_model_serves_its_trained_and_derived_structures() {
    let model = small();
    let names: Vec<String> = model.structures().iter().map(|s| s.to_string()).collect();
    // `p`, `a`, `ap` trained; the fourteen `p|…` derive from `ap`.
    assert_eq!(names.len(), 17, "{names:?}");
    let derived = model
        .emission_model(Structure::PROSODY_GIVEN_ESTIMATED_AFFECT)
        .unwrap();
    assert_eq!(derived.classes(), 3);
    let mut prosody_only = model.clone();
    prosody_only.emissions.truncate(1);
    assert_eq!(prosody_only.structures(), [Structure::Prosody]);
    let e = prosody_only.emission_model(Structure::Joint).unwrap_err();
    assert!(
        e.to_string().contains("not derivable from the stored p"),
        "{e}"
    );
}

#[test]
fn the_skeleton_round_trips_through_its_spec() {
    let skeleton = gestus_train::corpus::synth::skeleton().unwrap();
    let spec = &small().skeleton;
    assert_eq!(spec.to_skeleton().unwrap(), skeleton);
    assert!(spec.joints[0].channels.iter().any(|c| c == "Xposition"));
    assert!(spec.arm_bones.len() >= 4);
}

#[test]
fn the_json_form_matches_the_schema() {
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("proto/model.schema.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let validator = jsonschema::draft202012::new(&schema).unwrap();
    let instance = small_json();
    let errors: Vec<String> = validator
        .iter_errors(&instance)
        .map(|e| format!("{e} at {}", e.instance_path()))
        .collect();
    assert!(errors.is_empty(), "{errors:#?}");
    // The schema is not vacuous: a wrong shape fails it.
    let mut wrong = instance.clone();
    wrong["pool"][0]["rotations"][0][0] = json!([1.0, 0.0, 0.0]);
    assert!(!validator.is_valid(&wrong));
    wrong = instance;
    wrong.as_object_mut().unwrap().remove("skeleton");
    assert!(!validator.is_valid(&wrong));
}

#[test]
fn inspect_summarises_or_prints_the_json() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.gestus");
    small().save(&path).unwrap();
    let p = path.to_str().unwrap();
    let (code, out, err) = gestus(&["model", "inspect", p]);
    assert_eq!(code, 0, "{err}");
    for needle in [
        "gesture classes (M): 3",
        "structures served: p, a, ap, p|a, p|ahat, p|A",
        "gesture pool: 8 segments",
        "support vectors activation 20",
        "leftUpperArm = ",
        "forearm roll: ",
        "wander: ",
        "file size:",
    ] {
        assert!(out.contains(needle), "no `{needle}` in\n{out}");
    }
    let (code, out, _) = gestus(&["model", "inspect", p, "--json"]);
    assert_eq!(code, 0);
    assert_eq!(&Model::from_json_str(out.trim_end()).unwrap(), small());

    let bad = dir.path().join("bad.gestus");
    std::fs::write(&bad, b"not a model").unwrap();
    let (code, out, err) = gestus(&["model", "inspect", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(out.is_empty());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("bad.gestus") && err.contains("not gzip"),
        "{err}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn truncation_never_panics(cut in 0usize..4096) {
        let bytes = small_bytes();
        let cut = cut * bytes.len() / 4096;
        prop_assert!(Model::from_file_bytes(&bytes[..cut]).is_err());
    }

    #[test]
    fn flipping_any_byte_never_panics(at in 0usize..4096, bit in 0u8..8) {
        let mut bytes = small_bytes().to_vec();
        let at = at * bytes.len() / 4096;
        bytes[at] ^= 1 << bit;
        // Some header bytes (mtime, OS, flags' reserved bits) carry nothing:
        // an error or the same model, never a panic or another model.
        if let Ok(model) = Model::from_file_bytes(&bytes) {
            prop_assert_eq!(&model, small());
        }
    }
}
