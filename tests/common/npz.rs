//! Small SMPL-X `.npz` files written by hand for the tests: NumPy's `.npy`
//! format (version 1.0: magic, header dict, little-endian values in C
//! order) inside a zip written with the `zip` crate, laid out as BEAT2's
//! `smplxflame_30` takes are (`poses` frames × 165, `trans`, `betas`,
//! `mocap_frame_rate`).

use std::io::{Cursor, Write};
use std::path::Path;

use zip::write::SimpleFileOptions;

/// SMPL-X joint indices in `poses` (3 values each).
pub const LEFT_SHOULDER: usize = 16;
pub const RIGHT_SHOULDER: usize = 17;
/// Values per frame of SMPL-X `poses`: 55 joints × 3.
pub const POSE_WIDTH: usize = 165;

/// One `.npy` array: `descr` is NumPy's dtype string (`<f4`, `<i8`, …),
/// `data` the values' little-endian bytes in C order.
pub fn npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let shape = match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n', to 64 bytes.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

/// A `<f4` array.
pub fn npy_f32(shape: &[usize], values: &[f32]) -> Vec<u8> {
    assert_eq!(shape.iter().product::<usize>(), values.len());
    let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    npy("<f4", shape, &data)
}

/// A `<i8` scalar (how BEAT2 stores `mocap_frame_rate`).
pub fn npy_i64_scalar(value: i64) -> Vec<u8> {
    npy("<i8", &[], &value.to_le_bytes())
}

/// A zip of `members` (name, bytes), stored uncompressed as `numpy.savez` does.
pub fn npz(members: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let options = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in members {
        w.start_file(*name, options).expect("zip member");
        w.write_all(bytes).expect("zip write");
    }
    w.finish().expect("zip finish").into_inner()
}

/// `frames` SMPL-X poses at `fps` with both upper arms (the `*_shoulder`
/// joints) turning about the body's forward axis (Z) at `deg_s`, the rest
/// of the body still: the upper arm's angular speed relative to the chest
/// is `deg_s` on every frame.
pub fn arms_turning(frames: usize, fps: f64, deg_s: f64) -> Vec<f32> {
    let mut poses = vec![0.0f32; frames * POSE_WIDTH];
    for f in 0..frames {
        let angle_rad = (deg_s * f as f64 / fps).to_radians() as f32;
        for (joint, sign) in [(LEFT_SHOULDER, -1.0f32), (RIGHT_SHOULDER, 1.0)] {
            poses[f * POSE_WIDTH + 3 * joint + 2] = sign * angle_rad;
        }
    }
    poses
}

/// Writes a BEAT2-style take: `poses` (frames × 165), `trans` (the model's
/// origin 1.3 m up), 300 zero `betas` and `mocap_frame_rate`.
pub fn write_smplx(path: &Path, fps: i64, poses: &[f32]) {
    let frames = poses.len() / POSE_WIDTH;
    let trans: Vec<f32> = [0.0f32, 1.3, 0.0].repeat(frames);
    let bytes = npz(&[
        ("betas.npy", npy_f32(&[300], &[0.0; 300])),
        ("poses.npy", npy_f32(&[frames, POSE_WIDTH], poses)),
        ("trans.npy", npy_f32(&[frames, 3], &trans)),
        ("mocap_frame_rate.npy", npy_i64_scalar(fps)),
    ]);
    std::fs::write(path, bytes).expect("write npz");
}
