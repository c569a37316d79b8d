//! BVH motion capture files: reading, writing and forward kinematics. The
//! corpus's gesture input (paper §3.1) comes from BVH; synthesis (§3.3) writes
//! BVH. Not a streaming stage (no delay).
//!
//! Any hierarchy (several `ROOT`s, `JOINT`s, any number of `End Site`s), any
//! channel order and rotation order, position channels on any joint, any frame
//! rate, LF / CRLF / CR line ends and any whitespace are read. Rotations are
//! kept as `UnitQuaternion<f64>` (see [`super::rotation`] for why `f64`);
//! Euler angles exist only at the file boundary.
//!
//! Choices where the format is loose:
//! - Position channels *replace* the joint's `OFFSET` component by component
//!   (the usual reading; files that put 6 channels on every joint, like BEAT's
//!   SMPL-X export, repeat the offset in them).
//! - A joint has 0 or 3 rotation channels; 1 or 2 are rejected, since a
//!   general rotation could not be written back.
//! - `OFFSET` comes before `CHANNELS` in a joint, as every exporter writes.
//! - Blank motion lines are skipped; `Frames:` must equal the motion lines.
//! - `Frame Time` must be in (0, 1] s (no mocap runs below 1 fps).
//! - Names may hold spaces: a name is the rest of its line.

use super::rotation::{Axis, EulerOrder};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

mod parse;

/// Why a BVH could not be read or a [`Skeleton`] / [`Bvh`] built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BvhError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    InFile {
        path: PathBuf,
        source: Box<BvhError>,
    },
    #[error("line {line}: expected {expected}, found `{found}`")]
    Unexpected {
        line: usize,
        expected: &'static str,
        found: String,
    },
    #[error("line {line}: expected {expected}, found end of file")]
    UnexpectedEof { line: usize, expected: &'static str },
    #[error("line {line}: no MOTION section (the file ends after the hierarchy)")]
    MissingMotion { line: usize },
    #[error("line {line}: `{token}` is not a finite number")]
    NotANumber { line: usize, token: String },
    #[error("line {line}: `{token}` is not a channel name (Xposition … Zrotation)")]
    UnknownChannel { line: usize, token: String },
    #[error("line {line}: CHANNELS count `{token}` must be 0 to 6")]
    BadChannelCount { line: usize, token: String },
    #[error("line {line}: joint `{joint}` lists {channel} twice")]
    DuplicateChannel {
        line: usize,
        joint: String,
        channel: &'static str,
    },
    #[error(
        "line {line}: joint `{joint}` has {count} rotation channels; only 0 or 3 are supported"
    )]
    RotationChannels {
        line: usize,
        joint: String,
        count: usize,
    },
    #[error("line {line}: a second joint named `{name}`")]
    DuplicateJoint { line: usize, name: String },
    #[error("line {line}: motion line has {found} values, the hierarchy has {expected} channels")]
    WrongValueCount {
        line: usize,
        expected: usize,
        found: usize,
    },
    #[error("line {line}: `Frames: {declared}` but the file has {found} motion lines")]
    FrameCount {
        line: usize,
        declared: usize,
        found: usize,
    },
    #[error("line {line}: Frame Time must be above 0 and at most 1 s, found `{token}`")]
    BadFrameTime { line: usize, token: String },
    #[error("invalid skeleton: {0}")]
    InvalidSkeleton(String),
    #[error("invalid motion: {0}")]
    InvalidMotion(String),
}

/// One BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    Position(Axis),
    Rotation(Axis),
}

impl Channel {
    /// The BVH spelling, e.g. `Zrotation`.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Position(Axis::X) => "Xposition",
            Channel::Position(Axis::Y) => "Yposition",
            Channel::Position(Axis::Z) => "Zposition",
            Channel::Rotation(Axis::X) => "Xrotation",
            Channel::Rotation(Axis::Y) => "Yrotation",
            Channel::Rotation(Axis::Z) => "Zrotation",
        }
    }

    /// Parses a BVH channel name, ignoring case.
    pub fn parse(s: &str) -> Option<Channel> {
        const ALL: [Channel; 6] = [
            Channel::Position(Axis::X),
            Channel::Position(Axis::Y),
            Channel::Position(Axis::Z),
            Channel::Rotation(Axis::X),
            Channel::Rotation(Axis::Y),
            Channel::Rotation(Axis::Z),
        ];
        ALL.into_iter().find(|c| c.name().eq_ignore_ascii_case(s))
    }
}

/// A joint of a [`Skeleton`].
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint; `None` for a root.
    pub parent: Option<usize>,
    /// Offset from the parent joint, in the file's units.
    pub offset: Vector3<f64>,
    /// Channels in file order.
    pub channels: Vec<Channel>,
}

/// An `End Site`: a leaf point with an offset from its joint.
#[derive(Clone, Debug, PartialEq)]
pub struct EndSite {
    pub parent: usize,
    pub offset: Vector3<f64>,
}

/// The hierarchy of a BVH: joints in file (depth-first) order, which is also
/// the order of their channels in a motion line.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    joints: Vec<Joint>,
    end_sites: Vec<EndSite>,
    layout: Vec<JointLayout>,
    channel_count: usize,
    translated: Vec<usize>,
}

/// Where a joint's channels sit in a motion line.
#[derive(Clone, Debug, PartialEq)]
struct JointLayout {
    first_channel: usize,
    rotation: Option<(EulerOrder, [usize; 3])>,
    position: [Option<usize>; 3],
    translation_slot: Option<usize>,
}

/// Checks a joint's channel list; `Err` is a message without line number.
fn check_channels(joint: &Joint) -> Result<Option<EulerOrder>, ChannelProblem> {
    let mut seen = Vec::with_capacity(6);
    for &c in &joint.channels {
        if seen.contains(&c) {
            return Err(ChannelProblem::Duplicate(c));
        }
        seen.push(c);
    }
    let rot: Vec<Axis> = joint
        .channels
        .iter()
        .filter_map(|c| match c {
            Channel::Rotation(a) => Some(*a),
            Channel::Position(_) => None,
        })
        .collect();
    match rot.as_slice() {
        [] => Ok(None),
        &[a, b, c] => EulerOrder::new([a, b, c])
            .map(Some)
            .ok_or(ChannelProblem::Rotations(3)),
        other => Err(ChannelProblem::Rotations(other.len())),
    }
}

enum ChannelProblem {
    Duplicate(Channel),
    Rotations(usize),
}

impl Skeleton {
    /// Builds a skeleton, checking that joints are in depth-first order
    /// (each parent is an ancestor already open), names are unique, and each
    /// joint has distinct channels with 0 or 3 rotations.
    pub fn new(joints: Vec<Joint>, end_sites: Vec<EndSite>) -> Result<Self, BvhError> {
        let bad = |m: String| Err(BvhError::InvalidSkeleton(m));
        let mut open: Vec<usize> = Vec::new();
        let mut names = std::collections::HashSet::new();
        for (i, j) in joints.iter().enumerate() {
            match j.parent {
                None => open.clear(),
                Some(p) => {
                    while open.last().is_some_and(|&t| t != p) {
                        open.pop();
                    }
                    if open.is_empty() {
                        return bad(format!(
                            "joint {i} `{}` has parent {p}, which is not an open ancestor (joints must be in depth-first order)",
                            j.name
                        ));
                    }
                }
            }
            open.push(i);
            if !names.insert(j.name.as_str()) {
                return bad(format!("two joints named `{}`", j.name));
            }
            if let Err(p) = check_channels(j) {
                return bad(match p {
                    ChannelProblem::Duplicate(c) => {
                        format!("joint `{}` lists {} twice", j.name, c.name())
                    }
                    ChannelProblem::Rotations(n) => format!(
                        "joint `{}` has {n} rotation channels; only 0 or 3 are supported",
                        j.name
                    ),
                });
            }
            if !j.offset.iter().all(|v| v.is_finite()) {
                return bad(format!("joint `{}` has a non-finite offset", j.name));
            }
        }
        for e in &end_sites {
            if e.parent >= joints.len() {
                return bad(format!("end site parent {} out of range", e.parent));
            }
        }
        Ok(Self::from_checked(joints, end_sites))
    }

    /// Builds the channel layout of joints already checked.
    fn from_checked(joints: Vec<Joint>, end_sites: Vec<EndSite>) -> Self {
        let mut layout = Vec::with_capacity(joints.len());
        let mut translated = Vec::new();
        let mut first = 0;
        for (ji, j) in joints.iter().enumerate() {
            let mut rot_idx = Vec::with_capacity(3);
            let mut position = [None; 3];
            for (ci, c) in j.channels.iter().enumerate() {
                match c {
                    Channel::Rotation(_) => rot_idx.push(first + ci),
                    Channel::Position(a) => position[a.index()] = Some(first + ci),
                }
            }
            let order = check_channels(j).ok().flatten();
            let rotation = match (order, rot_idx.as_slice()) {
                (Some(o), &[a, b, c]) => Some((o, [a, b, c])),
                _ => None,
            };
            let translation_slot = position.iter().any(Option::is_some).then(|| {
                translated.push(ji);
                translated.len() - 1
            });
            layout.push(JointLayout {
                first_channel: first,
                rotation,
                position,
                translation_slot,
            });
            first += j.channels.len();
        }
        Skeleton {
            joints,
            end_sites,
            layout,
            channel_count: first,
            translated,
        }
    }

    /// The joints in file order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The end sites.
    pub fn end_sites(&self) -> &[EndSite] {
        &self.end_sites
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether there are no joints.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Values per motion line.
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// The index of the joint called `name` (exact match).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The rotation order of joint `j`, `None` if it has no rotation channels.
    pub fn rotation_order(&self, j: usize) -> Option<EulerOrder> {
        self.layout.get(j)?.rotation.map(|(o, _)| o)
    }

    /// The joints that have position channels, in file order.
    pub fn translated_joints(&self) -> &[usize] {
        &self.translated
    }

    /// Whether `ancestor` is `j` or one of its ancestors.
    pub fn is_ancestor(&self, ancestor: usize, mut j: usize) -> bool {
        loop {
            if j == ancestor {
                return true;
            }
            match self.joints.get(j).and_then(|x| x.parent) {
                Some(p) => j = p,
                None => return false,
            }
        }
    }

    /// The `HIERARCHY` section as written (what precedes `MOTION`).
    pub fn hierarchy_text(&self) -> String {
        let mut out = String::new();
        self.write_hierarchy(&mut out);
        out
    }

    /// Writes the `HIERARCHY` section.
    fn write_hierarchy(&self, out: &mut String) {
        out.push_str("HIERARCHY\n");
        let mut open: Vec<usize> = Vec::new();
        let indent = |out: &mut String, depth: usize| {
            for _ in 0..depth {
                out.push('\t');
            }
        };
        let close = |out: &mut String, open: &mut Vec<usize>| {
            if let Some(t) = open.pop() {
                let d = open.len() + 1;
                for e in self.end_sites.iter().filter(|e| e.parent == t) {
                    indent(out, d);
                    out.push_str("End Site\n");
                    indent(out, d);
                    out.push_str("{\n");
                    indent(out, d + 1);
                    push_offset(out, &e.offset);
                    indent(out, d);
                    out.push_str("}\n");
                }
                indent(out, d - 1);
                out.push_str("}\n");
            }
        };
        for (i, j) in self.joints.iter().enumerate() {
            while !open.is_empty() && open.last().copied() != j.parent {
                close(out, &mut open);
            }
            let d = open.len();
            indent(out, d);
            out.push_str(if j.parent.is_none() {
                "ROOT "
            } else {
                "JOINT "
            });
            out.push_str(&j.name);
            out.push('\n');
            indent(out, d);
            out.push_str("{\n");
            indent(out, d + 1);
            push_offset(out, &j.offset);
            indent(out, d + 1);
            let _ = write!(out, "CHANNELS {}", j.channels.len());
            for c in &j.channels {
                out.push(' ');
                out.push_str(c.name());
            }
            out.push('\n');
            open.push(i);
        }
        while !open.is_empty() {
            close(out, &mut open);
        }
    }
}

fn push_offset(out: &mut String, v: &Vector3<f64>) {
    let _ = writeln!(out, "OFFSET {:.6} {:.6} {:.6}", v.x, v.y, v.z);
}

/// A skeleton and its motion: per frame, each joint's local rotation and the
/// local translation of each joint with position channels.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    skeleton: Skeleton,
    frame_time_s: f64,
    frames: usize,
    /// `frames × skeleton.len()`, frame-major.
    rotations: Vec<UnitQuaternion<f64>>,
    /// `frames × skeleton.translated_joints().len()`, frame-major.
    translations: Vec<Vector3<f64>>,
}

impl Bvh {
    /// `frames` frames of the rest pose: identity rotations, translations at
    /// the offsets. Set rotations with [`rotations_mut`](Self::rotations_mut).
    pub fn rest(skeleton: Skeleton, frame_time_s: f64, frames: usize) -> Result<Self, BvhError> {
        check_frame_time(frame_time_s)?;
        let rest_t: Vec<Vector3<f64>> = skeleton
            .translated
            .iter()
            .map(|&j| skeleton.joints[j].offset)
            .collect();
        let translations = rest_t
            .iter()
            .copied()
            .cycle()
            .take(rest_t.len() * frames)
            .collect();
        Ok(Bvh {
            rotations: vec![UnitQuaternion::identity(); skeleton.len() * frames],
            translations,
            skeleton,
            frame_time_s,
            frames,
        })
    }

    /// Reads a BVH file. Errors name the file and the line.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, BvhError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| BvhError::Io {
            path: path.to_owned(),
            source,
        })?;
        // Invalid UTF-8 becomes U+FFFD and is then reported on its line.
        let text = String::from_utf8_lossy(&bytes);
        Self::parse(&text).map_err(|e| BvhError::InFile {
            path: path.to_owned(),
            source: Box::new(e),
        })
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// `Frame Time` as stored in the file, in seconds.
    pub fn frame_time_s(&self) -> f64 {
        self.frame_time_s
    }

    /// The frame time to resample with: files print `Frame Time` with 6
    /// decimals (0.016667 for 60 fps), which over a 10-minute take drifts
    /// 12 ms against the audio, so when 1/`frame_time_s` is within 0.01 of a
    /// whole rate, that exact rate is used.
    pub fn nominal_frame_time_s(&self) -> f64 {
        let fps = 1.0 / self.frame_time_s;
        if (fps - fps.round()).abs() < 0.01 && fps.round() >= 1.0 {
            1.0 / fps.round()
        } else {
            self.frame_time_s
        }
    }

    /// The local rotations of all joints in `frame`.
    ///
    /// # Panics
    /// If `frame >= self.frames()`.
    pub fn rotations(&self, frame: usize) -> &[UnitQuaternion<f64>] {
        let n = self.skeleton.len();
        &self.rotations[frame * n..(frame + 1) * n]
    }

    /// Mutable local rotations of `frame`. Joints without rotation channels
    /// are written at their rest orientation whatever is stored here.
    ///
    /// # Panics
    /// If `frame >= self.frames()`.
    pub fn rotations_mut(&mut self, frame: usize) -> &mut [UnitQuaternion<f64>] {
        let n = self.skeleton.len();
        &mut self.rotations[frame * n..(frame + 1) * n]
    }

    /// The local translation of joint `j` in `frame`: its offset, with the
    /// components that have position channels replaced by their values.
    ///
    /// # Panics
    /// If `frame` or `j` is out of range.
    pub fn local_translation(&self, frame: usize, j: usize) -> Vector3<f64> {
        match self.skeleton.layout[j].translation_slot {
            Some(s) => self.translations[frame * self.skeleton.translated.len() + s],
            None => self.skeleton.joints[j].offset,
        }
    }

    /// Sets the local translation of joint `j` in `frame`; only the
    /// components with position channels are kept when written.
    ///
    /// # Panics
    /// If `frame` or `j` is out of range.
    pub fn set_local_translation(&mut self, frame: usize, j: usize, t: Vector3<f64>) {
        if let Some(s) = self.skeleton.layout[j].translation_slot {
            let n = self.skeleton.translated.len();
            self.translations[frame * n + s] = t;
        }
    }

    /// Forward kinematics: the global transform of every joint in `frame`
    /// (root frame = the file's world frame, in the file's units).
    ///
    /// # Panics
    /// If `frame >= self.frames()`.
    pub fn global_transforms(&self, frame: usize) -> Vec<Isometry3<f64>> {
        let rot = self.rotations(frame);
        let mut out: Vec<Isometry3<f64>> = Vec::with_capacity(self.skeleton.len());
        for (j, joint) in self.skeleton.joints.iter().enumerate() {
            let local =
                Isometry3::from_parts(Translation3::from(self.local_translation(frame, j)), rot[j]);
            // Parents precede children (depth-first order), so out[p] exists.
            let global = match joint.parent {
                Some(p) => out[p] * local,
                None => local,
            };
            out.push(global);
        }
        out
    }

    /// Forward kinematics: the global position of every joint in `frame`.
    ///
    /// # Panics
    /// If `frame >= self.frames()`.
    pub fn global_positions(&self, frame: usize) -> Vec<Point3<f64>> {
        self.global_transforms(frame)
            .iter()
            .map(|g| g.translation.vector.into())
            .collect()
    }

    /// The whole file as BVH text: 6 decimals for values (1e-6° ≈ 2e-8 rad,
    /// far below mocap noise), 8 for the frame time.
    pub fn to_bvh_string(&self) -> String {
        let mut out = self.skeleton.hierarchy_text();
        let _ = write!(
            out,
            "MOTION\nFrames: {}\nFrame Time: {:.8}\n",
            self.frames, self.frame_time_s
        );
        let mut lines = MotionWriter::new(&self.skeleton);
        for f in 0..self.frames {
            lines.write_line(
                &self.skeleton,
                self.rotations(f),
                |j| self.local_translation(f, j),
                &mut out,
            );
        }
        out
    }

    /// Writes the file as BVH text.
    pub fn write_to(&self, mut w: impl Write) -> std::io::Result<()> {
        w.write_all(self.to_bvh_string().as_bytes())
    }

    /// Writes a BVH file.
    pub fn write_file(&self, path: impl AsRef<Path>) -> std::io::Result<()> {
        std::fs::write(path, self.to_bvh_string())
    }
}

/// Writes motion lines one frame at a time, exactly as
/// [`Bvh::to_bvh_string`] does (Euler angles unwrapped against the previous
/// line's, 6 decimals): a file written line by line as frames arrive (the
/// server's recordings) reads back the same as one written whole. Allocates
/// in `new` only.
#[derive(Clone, Debug)]
pub struct MotionWriter {
    values: Vec<f64>,
    prev: Vec<Option<[f64; 3]>>,
}

impl MotionWriter {
    /// A writer for `skeleton`'s motion lines, before its first frame.
    pub fn new(skeleton: &Skeleton) -> Self {
        MotionWriter {
            values: vec![0.0; skeleton.channel_count],
            prev: vec![None; skeleton.len()],
        }
    }

    /// Appends the next frame's line (with its `\n`) to `out`: `rotations`
    /// one per joint, `translation(j)` the local translation of each joint
    /// with position channels. `skeleton` is the one given to `new`.
    pub fn write_line(
        &mut self,
        skeleton: &Skeleton,
        rotations: &[UnitQuaternion<f64>],
        translation: impl Fn(usize) -> Vector3<f64>,
        out: &mut impl std::fmt::Write,
    ) {
        for (j, lay) in skeleton.layout.iter().enumerate() {
            if let Some((order, idx)) = lay.rotation {
                let q = &rotations[j];
                let angles = match self.prev[j] {
                    Some(p) => order.from_quaternion_near(q, p),
                    None => order.from_quaternion(q),
                };
                self.prev[j] = Some(angles);
                for (i, a) in idx.into_iter().zip(angles) {
                    self.values[i] = a.to_degrees();
                }
            }
            if lay.translation_slot.is_some() {
                let t = translation(j);
                for (axis, slot) in lay.position.iter().enumerate() {
                    if let Some(i) = slot {
                        self.values[*i] = t[axis];
                    }
                }
            }
        }
        for (i, v) in self.values.iter().enumerate() {
            if i > 0 {
                let _ = out.write_char(' ');
            }
            let _ = write!(out, "{v:.6}");
        }
        let _ = out.write_char('\n');
    }
}

/// No mocap runs below 1 fps; the bound keeps a corrupt `Frame Time: 1e300`
/// from asking the 40 fps resampler for an impossible number of frames.
const MAX_FRAME_TIME_S: f64 = 1.0;

fn check_frame_time(t: f64) -> Result<(), BvhError> {
    if t > 0.0 && t <= MAX_FRAME_TIME_S {
        Ok(())
    } else {
        Err(BvhError::InvalidMotion(format!(
            "frame time must be above 0 and at most 1 s, got {t}"
        )))
    }
}
