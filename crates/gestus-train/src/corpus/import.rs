//! `corpus.toml` for public gesture datasets as they are distributed
//! (`gestus corpus import`), so that ZEGGS, BEAT and GENEA/Trinity can be
//! trained on without hand-written manifests (BEAT2 too: its SMPL-X `.npz`
//! takes are read as motion by [`gestus_core::mocap::smplx`]). Not from the paper
//! (its corpus, USC CreativeIT, has continuous A/V/D annotations; these
//! datasets have at most a categorical label per take, mapped by
//! [`super::affect`]).
//!
//! Common rules: the folder is searched recursively; a BVH and a WAV with the
//! same file stem make a session (id = the stem); a stem with only one of the
//! two, or found twice, is skipped with a note. Sessions are sorted by id.
//! Paths are written relative to the manifest's folder when they lie inside
//! it, absolute otherwise. `offset_s` is 0 (the datasets ship aligned audio).
//!
//! - **ZEGGS**: the style comes from `info.csv` (columns `style`,
//!   `anim_bvh`, `audio_filename`, `capture_session`): the row whose
//!   `anim_bvh` stem, else `audio_filename` stem, is the longest prefix of the
//!   take's stem (so `001_Neutral_0_x_1_0` and `001_Neutral_0_mirror` find
//!   their rows). `emotion` = the style in lower case; group =
//!   `session<capture_session>` (ZEGGS has one actress; its capture sessions
//!   are the natural folds). Without `info.csv` or a row, the style is the
//!   stem's second `_` field (`NNN_Style_…`) and the group `zeggs`, noted.
//! - **BEAT**: stems `<speaker>_<name>_<type>_<start>_<end>`; group =
//!   `<speaker>_<name>`. The take's emotion comes from its emotion file
//!   `<stem>.csv` anywhere in the folder (BEAT's `emo` annotation): the most
//!   frequent integer in its first column, read as BEAT's index 0 neutral,
//!   1 happiness, 2 anger, 3 sadness, 4 contempt, 5 surprise, 6 fear,
//!   7 disgust. Without that file the take is `neutral` (noted once with the
//!   count): BEAT's default and most common emotion.
//! - **BEAT2**: an SMPL-X `.npz` and a WAV with the same stem make a
//!   session (BEAT2 keeps them in `smplxflame_30/` and `wave16k/`; the
//!   search is recursive); stems, groups and emotions as for BEAT. The
//!   manifest's `bvh` field names the `.npz`.
//! - **GENEA/Trinity**: any BVH + WAV pair; `emotion = "neutral"` (no affect
//!   annotation). Group = the speaker part of the stem: the last `_` field if
//!   it is not a number (`…_main-agent`, `…_interloc`), else the stem without
//!   its trailing numeric field (`Recording_001` → `Recording`,
//!   `trn_2022_v1_000` → `trn_2022_v1`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::affect;
use super::manifest::{Manifest, SessionEntry, MANIFEST_VERSION};

/// A dataset's distribution layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    Zeggs,
    Beat,
    /// BEAT2: SMPL-X `.npz` motion instead of BVH.
    Beat2,
    Genea,
}

/// A layout name that is not one of [`Layout`]'s.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("unknown layout `{0}` (zeggs, beat, beat2 or genea)")]
pub struct UnknownLayout(pub String);

impl FromStr for Layout {
    type Err = UnknownLayout;
    fn from_str(s: &str) -> Result<Self, UnknownLayout> {
        match s.to_ascii_lowercase().as_str() {
            "zeggs" => Ok(Layout::Zeggs),
            "beat" => Ok(Layout::Beat),
            "beat2" => Ok(Layout::Beat2),
            "genea" | "trinity" => Ok(Layout::Genea),
            _ => Err(UnknownLayout(s.to_string())),
        }
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Layout::Zeggs => "zeggs",
            Layout::Beat => "beat",
            Layout::Beat2 => "beat2",
            Layout::Genea => "genea",
        })
    }
}

impl Layout {
    /// The motion files of the layout: `"BVH"` or `"SMPL-X .npz"`.
    pub fn motion_kind(self) -> &'static str {
        match self {
            Layout::Beat2 => "SMPL-X .npz",
            Layout::Zeggs | Layout::Beat | Layout::Genea => "BVH",
        }
    }

    /// The motion files' extension, without the dot.
    fn motion_extension(self) -> &'static str {
        match self {
            Layout::Beat2 => "npz",
            Layout::Zeggs | Layout::Beat | Layout::Genea => "bvh",
        }
    }
}

/// BEAT's emotion indices, in order.
pub const BEAT_EMOTIONS: [&str; 8] = [
    "neutral",
    "happiness",
    "anger",
    "sadness",
    "contempt",
    "surprise",
    "fear",
    "disgust",
];

/// Why no manifest could be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImportError {
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    InfoCsv { path: PathBuf, message: String },
    #[error("{}: no {layout} sessions found (no {} + WAV pair with the same name{})", dir.display(), layout.motion_kind(), if matches!(layout, Layout::Beat | Layout::Beat2) { " of the form <speaker>_<name>_<type>_<start>_<end>" } else { "" })]
    NoSessions { dir: PathBuf, layout: Layout },
}

/// A manifest and the notes (skipped files, fallbacks) made on the way.
#[derive(Clone, Debug, PartialEq)]
pub struct Import {
    pub manifest: Manifest,
    pub notes: Vec<String>,
}

/// Files found under the dataset folder, by stem.
#[derive(Default)]
struct Found {
    bvh: BTreeMap<String, Vec<PathBuf>>,
    npz: BTreeMap<String, Vec<PathBuf>>,
    wav: BTreeMap<String, Vec<PathBuf>>,
    csv: BTreeMap<String, Vec<PathBuf>>,
}

fn walk(dir: &Path, found: &mut Found) -> Result<(), ImportError> {
    let read_err = |source| ImportError::Read {
        path: dir.to_path_buf(),
        source,
    };
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(read_err)?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .map_err(read_err)?;
    entries.sort();
    for path in entries {
        if path.is_dir() {
            walk(&path, found)?;
            continue;
        }
        let (Some(stem), Some(ext)) = (
            path.file_stem().and_then(|s| s.to_str()),
            path.extension().and_then(|s| s.to_str()),
        ) else {
            continue;
        };
        let map = match ext.to_ascii_lowercase().as_str() {
            "bvh" => &mut found.bvh,
            "npz" => &mut found.npz,
            "wav" => &mut found.wav,
            "csv" => &mut found.csv,
            _ => continue,
        };
        map.entry(stem.to_string()).or_default().push(path);
    }
    Ok(())
}

/// `path` relative to `base` if inside it, else absolute.
fn relative_to(path: &Path, base: &Path) -> PathBuf {
    let abs = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    match abs.strip_prefix(base) {
        Ok(rel) => rel.to_path_buf(),
        Err(_) => abs,
    }
}

/// One row of ZEGGS's `info.csv`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZeggsRow {
    /// The stem of `anim_bvh`.
    pub bvh_stem: String,
    /// The stem of `audio_filename`.
    pub wav_stem: String,
    pub style: String,
    /// Empty when the column is absent.
    pub capture_session: String,
}

fn stem_of(name: &str) -> String {
    Path::new(name.trim())
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string()
}

/// Parses ZEGGS's `info.csv` (columns found by name in the header).
pub fn parse_zeggs_info(text: &str) -> Result<Vec<ZeggsRow>, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::trim)
        .collect();
    let col = |name: &str| header.iter().position(|h| h.eq_ignore_ascii_case(name));
    let style = col("style").ok_or("no `style` column")?;
    let bvh = col("anim_bvh");
    let wav = col("audio_filename");
    if bvh.is_none() && wav.is_none() {
        return Err("no `anim_bvh` or `audio_filename` column".into());
    }
    let session = col("capture_session");
    let field = |fields: &[&str], i: Option<usize>| {
        i.and_then(|i| fields.get(i))
            .map(|s| s.trim().to_string())
            .unwrap_or_default()
    };
    Ok(lines
        .map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            ZeggsRow {
                bvh_stem: stem_of(&field(&fields, bvh)),
                wav_stem: stem_of(&field(&fields, wav)),
                style: field(&fields, Some(style)),
                capture_session: field(&fields, session),
            }
        })
        .collect())
}

fn zeggs_rows(found: &Found, notes: &mut Vec<String>) -> Result<Vec<ZeggsRow>, ImportError> {
    let Some(path) = found.csv.get("info").and_then(|p| p.first()) else {
        notes.push("no info.csv: styles are taken from the file names".into());
        return Ok(Vec::new());
    };
    let text = std::fs::read_to_string(path).map_err(|source| ImportError::Read {
        path: path.clone(),
        source,
    })?;
    parse_zeggs_info(&text).map_err(|message| ImportError::InfoCsv {
        path: path.clone(),
        message,
    })
}

/// The (group, emotion) of a ZEGGS take.
fn zeggs_session(
    stem: &str,
    rows: &[ZeggsRow],
    notes: &mut Vec<String>,
) -> Option<(String, String)> {
    let prefix_len = |s: &str| (!s.is_empty() && stem.starts_with(s)).then_some(s.len());
    let row = rows
        .iter()
        .filter_map(|r| {
            prefix_len(&r.bvh_stem)
                .or_else(|| prefix_len(&r.wav_stem))
                .map(|n| (n, r))
        })
        .max_by_key(|(n, _)| *n)
        .map(|(_, r)| r);
    let (style, group) = match row {
        Some(r) => (
            r.style.clone(),
            if r.capture_session.is_empty() {
                "zeggs".to_string()
            } else {
                format!("session{}", r.capture_session)
            },
        ),
        None => {
            let style = stem.split('_').nth(1).unwrap_or_default().to_string();
            if !rows.is_empty() {
                notes.push(format!(
                    "{stem}: not in info.csv; style `{style}` taken from the name"
                ));
            }
            (style, "zeggs".to_string())
        }
    };
    if affect::emotion(&style).is_none() {
        notes.push(format!(
            "skipping {stem}: style `{style}` is not in the emotion table"
        ));
        return None;
    }
    Some((group, style.to_ascii_lowercase()))
}

/// The emotion index of a BEAT emotion file: the most frequent integer in
/// its first column.
fn beat_emotion(path: &Path) -> Result<&'static str, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let mut counts = [0usize; BEAT_EMOTIONS.len()];
    for line in text.lines() {
        let first = line.split(',').next().unwrap_or_default().trim();
        if let Ok(i) = first.parse::<f64>() {
            if i.fract() == 0.0 && (0.0..BEAT_EMOTIONS.len() as f64).contains(&i) {
                counts[i as usize] += 1;
            }
        }
    }
    let (best, n) = counts
        .iter()
        .enumerate()
        .max_by_key(|(i, n)| (**n, std::cmp::Reverse(*i)))
        .unwrap_or((0, &0));
    if *n == 0 {
        return Err("no emotion index 0–7 in its first column".into());
    }
    Ok(BEAT_EMOTIONS[best])
}

/// The BEAT group (`<speaker>_<name>`) of a stem, if it has BEAT's form.
fn beat_group(stem: &str) -> Option<String> {
    let fields: Vec<&str> = stem.split('_').collect();
    let numeric = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    (fields.len() == 5 && numeric(fields[0]) && fields[2..].iter().all(|f| numeric(f)))
        .then(|| format!("{}_{}", fields[0], fields[1]))
}

/// The GENEA/Trinity group of a stem (see the module doc).
fn genea_group(stem: &str) -> String {
    let numeric = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    match stem.rsplit_once('_') {
        Some((_, last)) if !numeric(last) => last.to_string(),
        Some((rest, _)) => rest.to_string(),
        None => stem.to_string(),
    }
}

/// Builds the manifest of the dataset in `dir` for a manifest written in
/// `out_dir`.
pub fn import(layout: Layout, dir: &Path, out_dir: &Path) -> Result<Import, ImportError> {
    let mut found = Found::default();
    walk(dir, &mut found)?;
    let base = out_dir.canonicalize().map_err(|source| ImportError::Read {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut notes = Vec::new();
    let zeggs = if layout == Layout::Zeggs {
        zeggs_rows(&found, &mut notes)?
    } else {
        Vec::new()
    };
    let mut beat_default = 0usize;
    let mut sessions = Vec::new();
    let motions = match layout {
        Layout::Beat2 => &found.npz,
        Layout::Zeggs | Layout::Beat | Layout::Genea => &found.bvh,
    };
    let stems: std::collections::BTreeSet<&String> =
        motions.keys().chain(found.wav.keys()).collect();
    for stem in stems {
        let (bvh, wav) = match (motions.get(stem), found.wav.get(stem)) {
            (Some(b), Some(w)) if b.len() == 1 && w.len() == 1 => (&b[0], &w[0]),
            (Some(b), Some(w)) => {
                notes.push(format!(
                    "skipping {stem}: {} {} and {} WAV files share the name",
                    b.len(),
                    layout.motion_kind(),
                    w.len()
                ));
                continue;
            }
            (Some(b), None) => {
                notes.push(format!("skipping {}: no matching .wav", b[0].display()));
                continue;
            }
            (None, Some(w)) => {
                notes.push(format!(
                    "skipping {}: no matching .{}",
                    w[0].display(),
                    layout.motion_extension()
                ));
                continue;
            }
            (None, None) => continue,
        };
        let (group, emotion) = match layout {
            Layout::Zeggs => match zeggs_session(stem, &zeggs, &mut notes) {
                Some(x) => x,
                None => continue,
            },
            Layout::Beat | Layout::Beat2 => {
                let Some(group) = beat_group(stem) else {
                    notes.push(format!(
                        "skipping {stem}: not a BEAT name <speaker>_<name>_<type>_<start>_<end>"
                    ));
                    continue;
                };
                let emotion = match found.csv.get(stem.as_str()).and_then(|p| p.first()) {
                    Some(path) => beat_emotion(path).unwrap_or_else(|e| {
                        notes.push(format!("{}: {e}; using neutral", path.display()));
                        "neutral"
                    }),
                    None => {
                        beat_default += 1;
                        "neutral"
                    }
                };
                (group, emotion.to_string())
            }
            Layout::Genea => (genea_group(stem), "neutral".to_string()),
        };
        sessions.push(SessionEntry {
            id: stem.clone(),
            group,
            bvh: relative_to(bvh, &base),
            wav: relative_to(wav, &base),
            offset_s: 0.0,
            affect_csv: None,
            emotion: Some(emotion),
            labels_csv: None,
            f0_csv: None,
        });
    }
    if beat_default > 0 {
        notes.push(format!(
            "{beat_default} {} take(s) have no emotion file <stem>.csv: labelled neutral",
            if layout == Layout::Beat2 {
                "BEAT2"
            } else {
                "BEAT"
            }
        ));
    }
    if sessions.is_empty() {
        return Err(ImportError::NoSessions {
            dir: dir.to_path_buf(),
            layout,
        });
    }
    Ok(Import {
        manifest: Manifest {
            version: MANIFEST_VERSION,
            name: format!("{layout} import of {}", dir.display()),
            joint_map: None,
            sessions,
        },
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_rules() {
        assert_eq!(beat_group("2_scott_0_1_1").as_deref(), Some("2_scott"));
        assert_eq!(beat_group("scott_0_1_1"), None);
        assert_eq!(genea_group("Recording_001"), "Recording");
        assert_eq!(genea_group("trn_2022_v1_000"), "trn_2022_v1");
        assert_eq!(genea_group("trn_2023_v0_000_main-agent"), "main-agent");
    }
}
