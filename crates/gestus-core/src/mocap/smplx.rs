//! SMPL-X motion in NumPy's `.npz` (BEAT2's `smplxflame_30` takes, and
//! anything else stored the same way) read as a [`Bvh`] on a fixed template
//! skeleton, so that everything that reads BVH (`gestus motion-stats`, the
//! corpus loader, training) reads it too. Offline, not a streaming stage.
//!
//! What is hand-written and what is not: the file is a zip of `.npy`
//! arrays (BEAT2 stores them uncompressed; deflated members are read too),
//! and both layers are crates: `zip` for the container, `npyz` for each
//! array's header and values (`f32` or `f64`, either byte order, C or
//! Fortran order; the frame rate may also be an integer). No crate reads SMPL-X
//! motion itself (the body model's own loaders need the model files, which
//! gestus neither has nor needs), so what is written here is only that
//! part: which arrays mean what, their checks, and the template skeleton
//! the rotations are placed on. Arrays used:
//! - `poses`: frames × 3·joints, each joint's rotation relative to its parent
//!   as an axis-angle vector in radians, SMPL-X joint order (0 pelvis, 1/2
//!   left/right hip, 3 spine1, 4/5 knees, 6 spine2, 7/8 ankles, 9 spine3,
//!   10/11 feet, 12 neck, 13/14 collars, 15 head, 16/17 shoulders, 18/19
//!   elbows, 20/21 wrists, then jaw, eyes and fingers). Widths 165 (SMPL-X),
//!   156 (SMPL-H), 72 (SMPL) and 66 (body only) are accepted: the first 22
//!   joints are the same body in all four.
//! - `mocap_frame_rate` (or AMASS's `mocap_framerate`): a scalar, 1–1000 fps.
//! - `trans` (optional; zero without it): frames × 3, metres, the body
//!   model's translation.
//!
//! Every other array is ignored: `betas` (the body shape, which only the
//! SMPL-X body model can turn into bone lengths), `expressions`, `model`,
//! `gender`, ….
//! A file that is not a zip, is cut short, lacks `poses` or the frame rate,
//! or has an array of another shape or dtype is an [`SmplxError`] naming it.
//!
//! **The template.** Bone lengths are not in the file: they come from the
//! SMPL-X body model and its `betas`. The BVH is built on [`template_skeleton`],
//! gestus's own SMPL-X-like skeleton: the 22 body joints with SMPL-X's names
//! (so [`super::JointMap::detect`] finds `left_shoulder` / `left_elbow` /
//! `left_wrist` as the arms, and `spine3`, the collars' parent, is the chest
//! of `eval::motion`), parents as in SMPL-X, offsets in centimetres, Y up,
//! facing +Z, the body's left on +X (SMPL-X's own axes, so the file's
//! rotations apply unchanged: joint `j`'s local rotation is `exp(poses[j])`,
//! and the pelvis sits at `trans` plus a fixed offset). Jaw, eyes and
//! fingers are dropped (gestus animates arms); each wrist ends in an end
//! site at the knuckles, each foot at the toes, the head at its top.
//!
//! The offsets are typical proportions of an adult about 1.70 m tall (the
//! size of SMPL-X's mean body), rounded to the centimetre and laid out in
//! the model's rest pose: arms out to the sides, the upper arm sloping 15°
//! down, the forearm level (the rotations are relative to that pose, so the
//! directions matter as well as the lengths). Arm chain, per side (the
//! template is symmetric): spine3 → collar 12.2 cm, collar → shoulder
//! 12.7 cm, upper arm 27.1 cm, forearm 25.0 cm (0.146 × 1.70 m, the
//! forearm's share of stature in Drillis & Contini's segment table).
//! Checked against an approximate SMPL-X template retarget of a BEAT take
//! (`1_wayne_0_1_1_smplx_retarget_first250f.bvh`, see the data's provenance;
//! its hierarchy is Z up, so read there as `(x, z, −y)`), whose arms average
//! collar 10.4 cm, collar → shoulder 13.7 cm, upper arm 27.2 cm, forearm
//! 26.1 cm, the upper arm sloping 7–16° down: the upper arm is within 0.3 %,
//! the forearm 4 % shorter, the shoulder girdle (spine3 to shoulder along
//! the chain) 3 % longer, and the chest-to-wrist distance at rest the same
//! within 0.1 % (70.6 cm). On BEAT2's take `2_scott_0_1_1` the hand speeds
//! come out 3–4 % below those on the retarget's arm offsets (p50/p90/p99
//! 0.41/1.09/1.94 against 0.42/1.13/2.00 m/s), mostly from the shorter
//! forearm; angular speeds do not depend on the template at all.
//!
//! The pelvis: BEAT2's `trans` puts the model's origin about 1.29 m above
//! the floor for a standing speaker, and the template's pelvis hangs
//! [`PELVIS_FROM_ORIGIN_CM`] below it, which brings the pelvis to the
//! template's standing hip height (its legs are 95 cm from pelvis to foot).
//! Only the world position depends on this; no arm figure does.

use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use npyz::{DType, NpyFile, Order};
use zip::result::ZipError;
use zip::ZipArchive;

use super::bvh::{Bvh, BvhError, Channel, EndSite, Joint, Skeleton};
use super::rotation::Axis;

/// The body joints of SMPL-X that the template keeps (joints 0–21).
pub const BODY_JOINTS: usize = 22;
/// Widths of `poses` accepted: SMPL-X, SMPL-H, SMPL, body only.
pub const POSE_WIDTHS: [usize; 4] = [165, 156, 72, 66];
/// The pelvis relative to the model's origin (where `trans` puts it), cm.
pub const PELVIS_FROM_ORIGIN_CM: [f64; 3] = [0.0, -35.0, 0.0];
/// Frame rates accepted, fps.
const FPS_RANGE: std::ops::RangeInclusive<f64> = 1.0..=1000.0;

/// One joint of the template: its name (SMPL-X's), its index in `poses`,
/// its parent (an index into [`TEMPLATE`]) and its offset from the parent.
struct TemplateJoint {
    name: &'static str,
    smplx_index: usize,
    parent: Option<usize>,
    offset_cm: [f64; 3],
}

const fn joint(
    name: &'static str,
    smplx_index: usize,
    parent: Option<usize>,
    offset_cm: [f64; 3],
) -> TemplateJoint {
    TemplateJoint {
        name,
        smplx_index,
        parent,
        offset_cm,
    }
}

/// The template in depth-first order (the BVH's joint order). The rest
/// offset of the pelvis is its standing height; in motion it is replaced by
/// `trans` + [`PELVIS_FROM_ORIGIN_CM`].
const TEMPLATE: [TemplateJoint; BODY_JOINTS] = [
    joint("pelvis", 0, None, [0.0, 95.0, 0.0]),
    joint("left_hip", 1, Some(0), [8.0, -8.0, 0.0]),
    joint("left_knee", 4, Some(1), [1.0, -40.0, 0.0]),
    joint("left_ankle", 7, Some(2), [0.0, -41.0, -2.0]),
    joint("left_foot", 10, Some(3), [0.0, -6.0, 12.0]),
    joint("right_hip", 2, Some(0), [-8.0, -8.0, 0.0]),
    joint("right_knee", 5, Some(5), [-1.0, -40.0, 0.0]),
    joint("right_ankle", 8, Some(6), [0.0, -41.0, -2.0]),
    joint("right_foot", 11, Some(7), [0.0, -6.0, 12.0]),
    joint("spine1", 3, Some(0), [0.0, 11.0, -1.0]),
    joint("spine2", 6, Some(9), [0.0, 14.0, 0.0]),
    joint("spine3", 9, Some(10), [0.0, 6.0, 1.0]),
    joint("neck", 12, Some(11), [0.0, 20.0, -2.0]),
    joint("head", 15, Some(12), [0.0, 9.0, 2.0]),
    joint("left_collar", 13, Some(11), [7.0, 10.0, -1.0]),
    joint("left_shoulder", 16, Some(14), [12.0, 4.0, -1.0]),
    joint("left_elbow", 18, Some(15), [26.0, -7.0, -3.0]),
    joint("left_wrist", 20, Some(16), [25.0, 1.0, 0.0]),
    joint("right_collar", 14, Some(11), [-7.0, 10.0, -1.0]),
    joint("right_shoulder", 17, Some(18), [-12.0, 4.0, -1.0]),
    joint("right_elbow", 19, Some(19), [-26.0, -7.0, -3.0]),
    joint("right_wrist", 21, Some(20), [-25.0, 1.0, 0.0]),
];

/// End sites: (template joint, offset in cm): toes, top of the head, knuckles.
const END_SITES: [(usize, [f64; 3]); 5] = [
    (4, [0.0, 0.0, 5.0]),
    (8, [0.0, 0.0, 5.0]),
    (13, [0.0, 18.0, 0.0]),
    (17, [9.0, 0.0, 0.0]),
    (21, [-9.0, 0.0, 0.0]),
];

/// Why an SMPL-X `.npz` could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SmplxError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    InFile {
        path: PathBuf,
        source: Box<SmplxError>,
    },
    #[error("not a readable .npz (zip) archive: {message}")]
    Zip { message: String },
    #[error("no `{key}` array (the archive holds: {})", if found.is_empty() { "nothing".to_string() } else { found.join(", ") })]
    MissingArray {
        key: &'static str,
        /// The members the archive does hold.
        found: Vec<String>,
    },
    #[error("`{key}`: {message}")]
    Npy { key: &'static str, message: String },
    #[error("`{key}` has dtype {dtype}; expected {expected}")]
    Dtype {
        key: &'static str,
        dtype: String,
        expected: &'static str,
    },
    #[error("`{key}` has shape {shape:?}; expected {expected}")]
    Shape {
        key: &'static str,
        shape: Vec<u64>,
        expected: String,
    },
    #[error("`{key}` holds a non-finite value (flat index {index})")]
    NotFinite { key: &'static str, index: usize },
    #[error("`trans` has {trans} frames but `poses` has {poses}")]
    FrameMismatch { poses: usize, trans: usize },
    #[error("the frame rate {fps} fps is not between 1 and 1000")]
    FrameRate { fps: f64 },
    #[error("{0}")]
    Bvh(#[from] BvhError),
}

/// The motion of an SMPL-X `.npz`, as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct SmplxMotion {
    /// `frames × 3·joints` axis-angle rotations, radians, frame-major.
    pub poses_rad: Vec<f64>,
    /// Values per frame of `poses_rad` (one of [`POSE_WIDTHS`]).
    pub pose_width: usize,
    /// The model's translation per frame, metres.
    pub trans_m: Vec<Vector3<f64>>,
    /// Frames per second.
    pub fps: f64,
}

/// An array read from the archive: shape and values in C order.
struct Array {
    shape: Vec<u64>,
    values: Vec<f64>,
}

/// The dtypes an array may have.
#[derive(Clone, Copy, PartialEq)]
enum Numbers {
    /// `f4` or `f8`: rotations and translations.
    Floats,
    /// Also `i4` or `i8`: the frame rate, which BEAT2 stores as `<i8`.
    FloatsOrIntegers,
}

impl Numbers {
    fn expected(self) -> &'static str {
        match self {
            Numbers::Floats => "float32 or float64",
            Numbers::FloatsOrIntegers => "float32, float64, int32 or int64",
        }
    }
}

/// The values of `npy` as `f64`, if its dtype is one of `numbers`.
fn values<R: Read>(
    npy: NpyFile<R>,
    key: &'static str,
    numbers: Numbers,
) -> Result<Vec<f64>, SmplxError> {
    fn collect<T: Into<f64>>(
        it: impl Iterator<Item = std::io::Result<T>>,
        key: &'static str,
    ) -> Result<Vec<f64>, SmplxError> {
        it.map(|v| v.map(Into::into))
            .collect::<std::io::Result<Vec<f64>>>()
            .map_err(|e| SmplxError::Npy {
                key,
                message: format!("cannot read the values (cut short?): {e}"),
            })
    }
    let npy = match npy.try_data::<f64>() {
        Ok(r) => return collect(r, key),
        Err(npy) => npy,
    };
    let npy = match npy.try_data::<f32>() {
        Ok(r) => return collect(r, key),
        Err(npy) => npy,
    };
    let wrong_dtype = |npy: &NpyFile<R>| SmplxError::Dtype {
        key,
        dtype: npy.dtype().descr(),
        expected: numbers.expected(),
    };
    if numbers == Numbers::Floats {
        return Err(wrong_dtype(&npy));
    }
    let npy = match npy.try_data::<i32>() {
        Ok(r) => return collect(r, key),
        Err(npy) => npy,
    };
    match npy.try_data::<i64>() {
        // Frame rates and the like: exact far beyond any use here.
        Ok(r) => collect(r.map(|v| v.map(|x| x as f64)), key),
        Err(npy) => Err(wrong_dtype(&npy)),
    }
}

/// Reads `<key>.npy` from the archive, `None` if there is no such member.
fn read_array<R: Read + Seek>(
    zip: &mut ZipArchive<R>,
    key: &'static str,
    numbers: Numbers,
) -> Result<Option<Array>, SmplxError> {
    let member = match zip.by_name(&format!("{key}.npy")) {
        Ok(m) => m,
        Err(ZipError::FileNotFound) => return Ok(None),
        Err(e) => {
            return Err(SmplxError::Zip {
                message: format!("{key}.npy: {e}"),
            })
        }
    };
    let member_bytes = member.size();
    let npy = NpyFile::new(member).map_err(|e| SmplxError::Npy {
        key,
        message: format!("not a .npy array: {e}"),
    })?;
    let shape = npy.shape().to_vec();
    let order = npy.order();
    let elem_bytes = match npy.dtype() {
        DType::Plain(t) => t.size_field(),
        other => {
            return Err(SmplxError::Dtype {
                key,
                dtype: other.descr(),
                expected: numbers.expected(),
            })
        }
    };
    // A header may claim any shape; check it against the member's size
    // before reading, so a corrupt one cannot ask for a huge allocation.
    let bytes = shape
        .iter()
        .try_fold(elem_bytes, |acc, &d| acc.checked_mul(d));
    if bytes.is_none_or(|b| b > member_bytes) {
        return Err(SmplxError::Npy {
            key,
            message: format!("shape {shape:?} needs more bytes than the member's {member_bytes}"),
        });
    }
    let mut values = values(npy, key, numbers)?;
    if order == Order::Fortran && shape.len() == 2 {
        let (rows, cols) = (shape[0] as usize, shape[1] as usize);
        values = (0..rows * cols)
            .map(|i| values[(i % cols) * rows + i / cols])
            .collect();
    } else if order == Order::Fortran && shape.len() > 2 {
        return Err(SmplxError::Shape {
            key,
            shape,
            expected: "at most 2 dimensions in Fortran order".into(),
        });
    }
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        return Err(SmplxError::NotFinite { key, index });
    }
    Ok(Some(Array { shape, values }))
}

impl SmplxMotion {
    /// Reads an `.npz` file. Errors name the file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, SmplxError> {
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(|source| SmplxError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::read(std::io::BufReader::new(file)).map_err(|e| SmplxError::InFile {
            path: path.to_owned(),
            source: Box::new(e),
        })
    }

    /// Reads an `.npz` archive from `reader`.
    pub fn read<R: Read + Seek>(reader: R) -> Result<Self, SmplxError> {
        let mut zip = ZipArchive::new(reader).map_err(|e| SmplxError::Zip {
            message: e.to_string(),
        })?;
        let missing = |zip: &ZipArchive<R>, key| SmplxError::MissingArray {
            key,
            found: zip.file_names().map(str::to_string).collect(),
        };
        let poses = read_array(&mut zip, "poses", Numbers::Floats)?
            .ok_or_else(|| missing(&zip, "poses"))?;
        let (frames, pose_width) = match poses.shape[..] {
            [f, w] if f > 0 && POSE_WIDTHS.contains(&(w as usize)) => (f as usize, w as usize),
            _ => {
                return Err(SmplxError::Shape {
                    key: "poses",
                    shape: poses.shape,
                    expected: format!(
                        "frames × {} (at least one frame)",
                        POSE_WIDTHS.map(|w| w.to_string()).join(" or ")
                    ),
                })
            }
        };
        let rate = match read_array(&mut zip, "mocap_frame_rate", Numbers::FloatsOrIntegers)? {
            Some(a) => Some(("mocap_frame_rate", a)),
            None => read_array(&mut zip, "mocap_framerate", Numbers::FloatsOrIntegers)?
                .map(|a| ("mocap_framerate", a)),
        };
        let (rate_key, rate) = rate.ok_or_else(|| missing(&zip, "mocap_frame_rate"))?;
        let fps = match rate.values[..] {
            [fps] => fps,
            _ => {
                return Err(SmplxError::Shape {
                    key: rate_key,
                    shape: rate.shape,
                    expected: "a single value".into(),
                })
            }
        };
        if !FPS_RANGE.contains(&fps) {
            return Err(SmplxError::FrameRate { fps });
        }
        let trans_m = match read_array(&mut zip, "trans", Numbers::Floats)? {
            None => vec![Vector3::zeros(); frames],
            Some(t) => {
                let n = match t.shape[..] {
                    [n, 3] => n as usize,
                    _ => {
                        return Err(SmplxError::Shape {
                            key: "trans",
                            shape: t.shape,
                            expected: "frames × 3".into(),
                        })
                    }
                };
                if n != frames {
                    return Err(SmplxError::FrameMismatch {
                        poses: frames,
                        trans: n,
                    });
                }
                t.values
                    .chunks_exact(3)
                    .map(|c| Vector3::new(c[0], c[1], c[2]))
                    .collect()
            }
        };
        Ok(SmplxMotion {
            poses_rad: poses.values,
            pose_width,
            trans_m,
            fps,
        })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.trans_m.len()
    }

    /// The motion on [`template_skeleton`]: joint rotations `exp(poses[j])`,
    /// the pelvis at `trans` + [`PELVIS_FROM_ORIGIN_CM`], in centimetres.
    pub fn to_bvh(&self) -> Result<Bvh, SmplxError> {
        let mut bvh = Bvh::rest(template_skeleton(), 1.0 / self.fps, self.frames())?;
        let pelvis = Vector3::from(PELVIS_FROM_ORIGIN_CM);
        for (f, row) in self.poses_rad.chunks_exact(self.pose_width).enumerate() {
            for (q, t) in bvh.rotations_mut(f).iter_mut().zip(&TEMPLATE) {
                let r = &row[3 * t.smplx_index..3 * t.smplx_index + 3];
                *q = UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2]));
            }
            bvh.set_local_translation(f, 0, self.trans_m[f] * 100.0 + pelvis);
        }
        Ok(bvh)
    }
}

/// Reads an SMPL-X `.npz` as a [`Bvh`] on [`template_skeleton`].
pub fn read_npz(path: impl AsRef<Path>) -> Result<Bvh, SmplxError> {
    let path = path.as_ref();
    SmplxMotion::from_file(path)?
        .to_bvh()
        .map_err(|e| SmplxError::InFile {
            path: path.to_owned(),
            source: Box::new(e),
        })
}

/// gestus's SMPL-X template (see the module doc): 22 joints, the pelvis with
/// position and rotation channels, every other joint with rotations
/// (`Zrotation Yrotation Xrotation`), offsets in centimetres.
pub fn template_skeleton() -> Skeleton {
    let rotations = [Axis::Z, Axis::Y, Axis::X].map(Channel::Rotation);
    let joints = TEMPLATE
        .iter()
        .map(|t| Joint {
            name: t.name.to_string(),
            parent: t.parent,
            offset: Vector3::from(t.offset_cm),
            channels: match t.parent {
                None => [Axis::X, Axis::Y, Axis::Z]
                    .map(Channel::Position)
                    .into_iter()
                    .chain(rotations)
                    .collect(),
                Some(_) => rotations.to_vec(),
            },
        })
        .collect();
    let end_sites = END_SITES
        .iter()
        .map(|&(parent, o)| EndSite {
            parent,
            offset: Vector3::from(o),
        })
        .collect();
    Skeleton::new(joints, end_sites).expect("the fixed template is a valid skeleton (tested)")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::{ArmBone, JointMap};
    use nalgebra::Point3;
    use npyz::WriterBuilder;
    use std::f64::consts::FRAC_PI_2;
    use std::io::{Cursor, Write};
    use zip::write::SimpleFileOptions;
    use zip::CompressionMethod;

    /// An `.npy` of `values` (C order unless `fortran`).
    fn npy<T: npyz::AutoSerialize + Copy>(shape: &[u64], values: &[T], fortran: bool) -> Vec<u8> {
        let mut out = Vec::new();
        let order = if fortran { Order::Fortran } else { Order::C };
        let mut w = npyz::WriteOptions::<T>::new()
            .default_dtype()
            .shape(shape)
            .order(order)
            .writer(&mut out)
            .begin_nd()
            .unwrap();
        w.extend(values.iter().copied()).unwrap();
        w.finish().unwrap();
        out
    }

    fn npz(members: &[(&str, Vec<u8>)], method: CompressionMethod) -> Vec<u8> {
        let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
        let options = SimpleFileOptions::default().compression_method(method);
        for (name, bytes) in members {
            w.start_file(*name, options).unwrap();
            w.write_all(bytes).unwrap();
        }
        w.finish().unwrap().into_inner()
    }

    /// `frames` frames of SMPL-X poses, zero but for `(frame, joint, axis-angle)`.
    fn poses(frames: usize, set: &[(usize, usize, [f32; 3])]) -> Vec<f32> {
        let mut p = vec![0.0f32; frames * 165];
        for &(f, j, r) in set {
            p[f * 165 + 3 * j..f * 165 + 3 * j + 3].copy_from_slice(&r);
        }
        p
    }

    fn read(bytes: Vec<u8>) -> Result<SmplxMotion, SmplxError> {
        SmplxMotion::read(Cursor::new(bytes))
    }

    fn offset(name: &str) -> Vector3<f64> {
        let t = TEMPLATE.iter().find(|t| t.name == name).unwrap();
        Vector3::from(t.offset_cm)
    }

    fn near(a: &Point3<f64>, b: &Point3<f64>) -> bool {
        (a - b).norm() < 1e-4
    }

    #[test]
    fn known_rotations_give_known_joint_positions() {
        // Frame 0 the rest pose; frame 1 the left upper arm turned −90°
        // about Z (down to the side) and the right elbow 90° about Y; frame 2
        // the whole body turned 90° about Y (facing +X).
        let p = poses(
            3,
            &[
                (1, 16, [0.0, 0.0, -FRAC_PI_2 as f32]),
                (1, 19, [0.0, FRAC_PI_2 as f32, 0.0]),
                (2, 0, [0.0, FRAC_PI_2 as f32, 0.0]),
            ],
        );
        let trans: Vec<f64> = [0.1, 1.3, 0.2].repeat(3);
        let bytes = npz(
            &[
                ("poses.npy", npy(&[3, 165], &p, false)),
                ("trans.npy", npy(&[3, 3], &trans, false)),
                ("mocap_frame_rate.npy", npy(&[], &[30i32], false)),
                ("betas.npy", npy(&[2], &[0.5f32, -1.0], false)),
                ("expressions.npy", npy(&[3, 2], &[0.0f64; 6], false)),
            ],
            CompressionMethod::Deflated,
        );
        let m = read(bytes).unwrap();
        assert_eq!((m.frames(), m.pose_width, m.fps), (3, 165, 30.0));
        let bvh = m.to_bvh().unwrap();
        assert!((bvh.frame_time_s() - 1.0 / 30.0).abs() < 1e-12);
        let s = bvh.skeleton();
        let at = |f: usize, name: &str| bvh.global_positions(f)[s.index_of(name).unwrap()];

        let pelvis = Point3::new(10.0, 130.0 - 35.0, 20.0);
        let l_shoulder = pelvis
            + offset("spine1")
            + offset("spine2")
            + offset("spine3")
            + offset("left_collar")
            + offset("left_shoulder");
        assert!(near(&at(0, "pelvis"), &pelvis));
        assert!(near(&at(0, "left_shoulder"), &l_shoulder));
        assert!(near(
            &at(0, "left_wrist"),
            &(l_shoulder + offset("left_elbow") + offset("left_wrist"))
        ));
        // Rz(−90°) takes (x, y, z) to (y, −x, z): the arm hangs.
        let rz = |v: Vector3<f64>| Vector3::new(v.y, -v.x, v.z);
        let l_elbow = l_shoulder + rz(offset("left_elbow"));
        assert!(near(&at(1, "left_elbow"), &l_elbow));
        assert!(near(
            &at(1, "left_wrist"),
            &(l_elbow + rz(offset("left_wrist")))
        ));
        assert!((at(1, "left_elbow").x - (l_shoulder.x - 7.0)).abs() < 1e-4);
        // Ry(90°) takes (x, y, z) to (z, y, −x).
        let r_elbow = at(1, "right_elbow");
        let ry = |v: Vector3<f64>| Vector3::new(v.z, v.y, -v.x);
        assert!(near(
            &at(1, "right_wrist"),
            &(r_elbow + ry(offset("right_wrist")))
        ));
        let turned = ry(l_shoulder - pelvis);
        assert!(near(&at(2, "left_shoulder"), &(pelvis + turned)));
    }

    #[test]
    fn f64_fortran_order_and_stored_members_read_the_same() {
        let p = poses(2, &[(1, 18, [0.3, -0.2, 0.9]), (0, 21, [0.1, 0.4, -0.5])]);
        let c_order: Vec<f64> = p.iter().map(|&v| f64::from(v)).collect();
        // Column-major: value (f, k) at k·frames + f.
        let f_order: Vec<f64> = (0..2 * 165)
            .map(|i| c_order[(i % 2) * 165 + i / 2])
            .collect();
        let with = |poses: Vec<u8>, method| {
            read(npz(
                &[
                    ("poses.npy", poses),
                    ("mocap_framerate.npy", npy(&[], &[30.0f64], false)),
                ],
                method,
            ))
            .unwrap()
        };
        let a = with(npy(&[2, 165], &p, false), CompressionMethod::Deflated);
        let b = with(npy(&[2, 165], &f_order, true), CompressionMethod::Stored);
        assert_eq!(a, b);
        assert_eq!(a.trans_m, vec![Vector3::zeros(); 2], "no trans: zero");
        let ra = a.to_bvh().unwrap();
        let rb = b.to_bvh().unwrap();
        assert_eq!(ra.global_positions(1), rb.global_positions(1));
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let rate = ("mocap_frame_rate.npy", npy(&[], &[30i64], false));
        let good_poses = ("poses.npy", npy(&[2, 165], &poses(2, &[]), false));
        let good = npz(
            &[good_poses.clone(), rate.clone()],
            CompressionMethod::Stored,
        );
        assert!(read(good.clone()).is_ok());
        let err = |bytes: Vec<u8>| read(bytes).expect_err("must fail").to_string();

        let e = err(b"not a zip at all".to_vec());
        assert!(e.contains("not a readable .npz"), "{e}");
        let e = err(good[..good.len() / 2].to_vec());
        assert!(e.contains("not a readable .npz"), "{e}");

        let e = err(npz(std::slice::from_ref(&rate), CompressionMethod::Stored));
        assert!(
            e.contains("no `poses` array") && e.contains("mocap_frame_rate.npy"),
            "{e}"
        );
        let e = err(npz(
            std::slice::from_ref(&good_poses),
            CompressionMethod::Stored,
        ));
        assert!(e.contains("no `mocap_frame_rate` array"), "{e}");

        for shape in [&[2u64, 164][..], &[330], &[1, 2, 165], &[0, 165]] {
            let n = shape.iter().product::<u64>() as usize;
            let e = err(npz(
                &[
                    ("poses.npy", npy(shape, &vec![0.0f32; n], false)),
                    rate.clone(),
                ],
                CompressionMethod::Stored,
            ));
            assert!(e.contains("`poses` has shape") && e.contains("165"), "{e}");
        }
        let e = err(npz(
            &[
                good_poses.clone(),
                rate.clone(),
                ("trans.npy", npy(&[3, 3], &[0.0f64; 9], false)),
            ],
            CompressionMethod::Stored,
        ));
        assert!(e.contains("`trans` has 3 frames but `poses` has 2"), "{e}");

        let mut nan = poses(2, &[]);
        nan[170] = f32::NAN;
        let e = err(npz(
            &[("poses.npy", npy(&[2, 165], &nan, false)), rate.clone()],
            CompressionMethod::Stored,
        ));
        assert!(e.contains("non-finite value (flat index 170)"), "{e}");

        let e = err(npz(
            &[
                good_poses.clone(),
                ("mocap_frame_rate.npy", npy(&[], &[0i32], false)),
            ],
            CompressionMethod::Stored,
        ));
        assert!(e.contains("frame rate 0 fps"), "{e}");
        let e = err(npz(
            &[
                good_poses.clone(),
                ("mocap_frame_rate.npy", npy(&[2], &[30i64, 30], false)),
            ],
            CompressionMethod::Stored,
        ));
        assert!(
            e.contains("`mocap_frame_rate` has shape [2]; expected a single value"),
            "{e}"
        );

        let e = err(npz(
            &[
                ("poses.npy", npy(&[2], &[true, false], false)),
                rate.clone(),
            ],
            CompressionMethod::Stored,
        ));
        assert!(
            e.contains("`poses` has dtype '|b1'; expected float32"),
            "{e}"
        );
        let e = err(npz(
            &[
                good_poses.clone(),
                rate.clone(),
                ("trans.npy", npy(&[2, 3], &[0i32; 6], false)),
            ],
            CompressionMethod::Stored,
        ));
        assert!(
            e.contains("`trans` has dtype '<i4'; expected float32"),
            "{e}"
        );
        let e = err(npz(
            &[
                good_poses.clone(),
                ("mocap_frame_rate.npy", npy(&[], &[30u8], false)),
            ],
            CompressionMethod::Stored,
        ));
        assert!(
            e.contains(
                "`mocap_frame_rate` has dtype '|u1'; expected float32, float64, int32 or int64"
            ),
            "{e}"
        );

        let e = err(npz(
            &[("poses.npy", b"garbage".to_vec()), rate.clone()],
            CompressionMethod::Stored,
        ));
        assert!(e.contains("`poses`: not a .npy array"), "{e}");

        // A member cut short, and a header claiming far more than it holds.
        let mut short = npy(&[2, 165], &poses(2, &[]), false);
        short.truncate(short.len() - 100);
        let e = err(npz(
            &[("poses.npy", short), rate.clone()],
            CompressionMethod::Deflated,
        ));
        assert!(
            e.contains("`poses`: cannot read the values (cut short?)"),
            "{e}"
        );
        let mut huge = npy(&[2, 165], &poses(2, &[]), false);
        // The header's text follows the magic, version and length (10 bytes).
        let header_end = huge.iter().position(|&b| b == b'\n').unwrap();
        let header = String::from_utf8(huge[10..header_end].to_vec()).unwrap();
        let claimed = header.replace("(2, 165", "(999999999999, 165");
        assert_ne!(claimed, header);
        // Keep the header's length (16-byte alignment): eat the padding.
        let grow = claimed.len() - header.len();
        let claimed = claimed.replacen(&" ".repeat(grow + 1), " ", 1);
        assert_eq!(claimed.len(), header.len());
        huge.splice(10..header_end, claimed.bytes());
        let e = err(npz(&[("poses.npy", huge), rate], CompressionMethod::Stored));
        assert!(e.contains("needs more bytes than the member's"), "{e}");
    }

    #[test]
    fn file_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.npz");
        let e = read_npz(&missing).unwrap_err().to_string();
        assert!(
            e.starts_with("cannot read") && e.contains("none.npz"),
            "{e}"
        );
        let bad = dir.path().join("bad.npz");
        std::fs::write(&bad, b"PK nonsense").unwrap();
        let e = read_npz(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.npz: not a readable .npz"), "{e}");
    }

    #[test]
    fn the_template_is_detected_and_round_trips_through_bvh_text() {
        let s = template_skeleton();
        assert_eq!(s.len(), BODY_JOINTS);
        let mut seen = [false; BODY_JOINTS];
        for t in &TEMPLATE {
            assert!(!std::mem::replace(&mut seen[t.smplx_index], true));
        }
        let map = JointMap::detect(&s).unwrap();
        assert_eq!(map.source(), "SMPL-X");
        assert_eq!(map.joint_name(ArmBone::LeftHand), Some("left_wrist"));
        // The collars' parent is the chest.
        let collar = s.index_of("left_collar").unwrap();
        assert_eq!(s.joints()[collar].parent, s.index_of("spine3"));
        // The arm lengths the module doc states, cm.
        let len = |n: &str| offset(n).norm();
        for (n, want) in [
            ("left_collar", 12.2),
            ("left_shoulder", 12.7),
            ("left_elbow", 27.1),
            ("left_wrist", 25.0),
        ] {
            assert!((len(n) - want).abs() < 0.05, "{n}: {}", len(n));
            assert_eq!(len(n), len(&n.replace("left", "right")));
        }

        let p = poses(2, &[(1, 16, [0.2, -0.3, -1.0]), (1, 0, [0.1, 0.2, 0.3])]);
        let bytes = npz(
            &[
                ("poses.npy", npy(&[2, 165], &p, false)),
                ("mocap_frame_rate.npy", npy(&[], &[30i32], false)),
            ],
            CompressionMethod::Stored,
        );
        let bvh = read(bytes).unwrap().to_bvh().unwrap();
        let back = Bvh::parse(&bvh.to_bvh_string()).unwrap();
        for (a, b) in bvh.global_positions(1).iter().zip(back.global_positions(1)) {
            assert!((a - b).norm() < 1e-4);
        }
    }
}
