//! Zero heap allocations per frame in retargeting: every profile's
//! conversion of a moving pose, through the frame path the server and
//! `synth` use, over a minute of frames.

use gestus_core::animation::{identity_pose, Frame};
use gestus_core::mocap::JointMap;
use gestus_core::model::SkeletonSpec;
use gestus_core::retarget::{Profile, Retargeter};
use nalgebra::{UnitQuaternion, Vector3};

use crate::counting_alloc::allocations_in;

#[test]
fn no_allocation_per_frame() {
    let skeleton = gestus_train::corpus::synth::skeleton().unwrap();
    let map = JointMap::detect(&skeleton).unwrap();
    let spec = SkeletonSpec::from_skeleton(&skeleton, &map, "cm", "y");
    let mut model_frame = Frame::new(&spec).unwrap();
    for profile in Profile::ALL {
        let retarget = Retargeter::new(&spec, profile).unwrap();
        let mut target = retarget.frame().unwrap();
        let frames = 2400u64;
        let mut checksum = 0.0f32;
        let allocations = allocations_in(|| {
            let mut pose = identity_pose();
            let mut out = identity_pose();
            for k in 0..frames {
                let angle_rad = 0.01 * k as f64;
                for (b, q) in pose.iter_mut().enumerate() {
                    let axis = Vector3::new(1.0, 0.3 * b as f64, angle_rad.sin());
                    *q = UnitQuaternion::from_scaled_axis(axis.normalize() * angle_rad.cos());
                }
                model_frame.fill(k, 0, &pose);
                retarget.retarget_frame(&model_frame, &mut target);
                retarget.convert_into(&pose, &mut out);
                checksum += target.bones[0].rotation_xyzw[0] + out[1].w as f32;
            }
        });
        assert_eq!(
            allocations, 0,
            "{profile}: allocations over {frames} frames"
        );
        assert!(checksum.is_finite());
    }
}

/// The VMC encoder (retarget to `unity`, rewrite the bundle's floats, encode
/// into its reused buffer) allocates nothing per frame, `/VMC/Ext/OK`
/// frames included.
#[test]
fn vmc_encoding_allocates_nothing_per_frame() {
    let skeleton = gestus_train::corpus::synth::skeleton().unwrap();
    let map = JointMap::detect(&skeleton).unwrap();
    let spec = SkeletonSpec::from_skeleton(&skeleton, &map, "cm", "y");
    let mut model_frame = Frame::new(&spec).unwrap();
    let mut encoder = gestus_core::vmc::VmcEncoder::new(&spec).unwrap();
    let frames = 2400u64;
    let mut bytes = 0usize;
    let allocations = allocations_in(|| {
        let mut pose = identity_pose();
        for k in 0..frames {
            let angle_rad = 0.01 * k as f64;
            for q in pose.iter_mut() {
                *q = UnitQuaternion::from_scaled_axis(Vector3::new(angle_rad.cos(), 0.2, 0.1));
            }
            model_frame.fill(k, 0, &pose);
            bytes += encoder.encode(&model_frame).len();
        }
    });
    assert_eq!(allocations, 0, "allocations over {frames} frames");
    assert!(bytes > 0);
}
