//! VMC (Virtual Motion Capture protocol, OSC over UDP): one output frame →
//! one OSC bundle that VSeeFace, VMagicMirror, Warudo, VNyan or EVMC4U
//! apply to a humanoid avatar. Delay: 0 frames (a frame in, its bundle out).
//! No I/O: the server's `vmc` module sends the bytes.
//!
//! A bundle (time tag "immediately": receivers apply it on arrival) holds,
//! in this order:
//! - `/VMC/Ext/Root/Pos` `"root"` and position 0, 0, 0, rotation 0, 0, 0, 1
//!   (gestus moves the arms only; the avatar stays where the receiver put
//!   it);
//! - one `/VMC/Ext/Bone/Pos` per arm bone: its Unity `HumanBodyBones` name
//!   (`LeftUpperArm`, `LeftLowerArm`, `LeftHand`, then the right side's),
//!   its local position (the `unity` profile's rest offset, metres) and its
//!   local rotation x, y, z, w from the `unity` profile
//!   ([`Profile::Unity`]): VMC's frame is Unity's left-handed, Y-up one, so
//!   the profile's output is what a receiver sets on the bone;
//! - `/VMC/Ext/T`: the frame's audio time, seconds (float);
//! - `/VMC/Ext/OK` 1 (the model is loaded) on every frame whose `seq` is a
//!   multiple of 40, once a second, the first frame among them; a receiver
//!   that joins late sees it within a second and every bundle is whole on
//!   its own.
//!
//! Choices: the bundle is built once, with its names, and per frame only its
//! floats are rewritten, then encoded by `rosc` into a reused buffer, so
//! [`VmcEncoder::encode`] allocates nothing (rosc's `Vec<u8>` output only
//! grows, and it stops growing after the first bundle with `/VMC/Ext/OK`).
//! The bones' positions are sent although receivers mostly take only their
//! rotations: the protocol's message carries both.

use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};

use crate::animation::Frame;
use crate::model::SkeletonSpec;
use crate::retarget::{Profile, RetargetError, Retargeter};

/// `/VMC/Ext/OK` goes out on every this many frames: once a second at 40 fps.
pub const OK_EVERY_FRAMES: u64 = 40;

/// VMC's usual receiving port (VSeeFace, VMagicMirror, Warudo, EVMC4U).
pub const DEFAULT_PORT: u16 = 39539;

pub const ROOT_ADDR: &str = "/VMC/Ext/Root/Pos";
pub const BONE_ADDR: &str = "/VMC/Ext/Bone/Pos";
pub const TIME_ADDR: &str = "/VMC/Ext/T";
pub const OK_ADDR: &str = "/VMC/Ext/OK";

/// OSC's time tag "immediately" (seconds 0, fraction 1).
const IMMEDIATELY: OscTime = OscTime {
    seconds: 0,
    fractional: 1,
};

/// Bundle slots: the root, then the bones, then the time, then (some
/// frames) OK.
const FIRST_BONE: usize = 1;

/// A session's frames → VMC bundles; see the module doc. Built once per
/// session (or cloned from one built at start-up).
#[derive(Clone, Debug)]
pub struct VmcEncoder {
    retargeter: Retargeter,
    /// The frame on the `unity` skeleton, refilled per frame.
    target: Frame,
    bundle: OscBundle,
    /// `/VMC/Ext/OK`, moved into the bundle on the frames that carry it.
    ok: Option<OscPacket>,
    buffer: Vec<u8>,
}

fn message(addr: &str, args: Vec<OscType>) -> OscPacket {
    OscPacket::Message(OscMessage {
        addr: addr.to_string(),
        args,
    })
}

/// `name`, a position and a rotation: the arguments of a root or bone message.
fn pose_args(name: &str, position_m: [f64; 3], rotation_xyzw: [f32; 4]) -> Vec<OscType> {
    let mut args = vec![OscType::String(name.to_string())];
    args.extend(position_m.map(|p| OscType::Float(p as f32)));
    args.extend(rotation_xyzw.map(OscType::Float));
    args
}

impl VmcEncoder {
    /// An encoder for frames on the model skeleton `model` (fails if it
    /// cannot be retargeted to Unity's).
    pub fn new(model: &SkeletonSpec) -> Result<Self, RetargetError> {
        let retargeter = Retargeter::new(model, Profile::Unity)?;
        let target = retargeter.frame()?;
        let skeleton = retargeter.target();
        let mut content = vec![message(
            ROOT_ADDR,
            pose_args("root", [0.0; 3], [0.0, 0.0, 0.0, 1.0]),
        )];
        for (bone, &(_, joint)) in target.bones.iter().zip(&skeleton.arm_bones) {
            content.push(message(
                BONE_ADDR,
                pose_args(
                    &bone.joint,
                    skeleton.joints[joint].offset,
                    bone.rotation_xyzw,
                ),
            ));
        }
        content.push(message(TIME_ADDR, vec![OscType::Float(0.0)]));
        // Room for OK, so that moving it in never reallocates.
        content.reserve_exact(1);
        let mut encoder = VmcEncoder {
            retargeter,
            target,
            bundle: OscBundle {
                timetag: IMMEDIATELY,
                content,
            },
            ok: Some(message(OK_ADDR, vec![OscType::Int(1)])),
            buffer: Vec::new(),
        };
        // Sizes the buffer for the largest bundle (with OK).
        encoder.encode_current(true);
        Ok(encoder)
    }

    /// The bone names, in bundle order (`HumanBodyBones`).
    pub fn bone_names(&self) -> impl Iterator<Item = &str> {
        self.target.bones.iter().map(|b| b.joint.as_str())
    }

    /// `frame`'s bundle (on the model skeleton the encoder was built for),
    /// valid until the next call. No allocation.
    pub fn encode(&mut self, frame: &Frame) -> &[u8] {
        self.retargeter.retarget_frame(frame, &mut self.target);
        for (slot, bone) in self.bundle.content[FIRST_BONE..]
            .iter_mut()
            .zip(&self.target.bones)
        {
            if let OscPacket::Message(m) = slot {
                for (arg, &v) in m.args[4..8].iter_mut().zip(&bone.rotation_xyzw) {
                    *arg = OscType::Float(v);
                }
            }
        }
        let time = FIRST_BONE + self.target.bones.len();
        if let OscPacket::Message(m) = &mut self.bundle.content[time] {
            m.args[0] = OscType::Float(frame.t_s as f32);
        }
        self.encode_current(frame.seq.is_multiple_of(OK_EVERY_FRAMES));
        &self.buffer
    }

    /// Encodes the bundle as it stands, with OK if `with_ok`.
    fn encode_current(&mut self, with_ok: bool) {
        if with_ok {
            if let Some(ok) = self.ok.take() {
                self.bundle.content.push(ok);
            }
        }
        self.buffer.clear();
        let packet = OscPacket::Bundle(std::mem::replace(
            &mut self.bundle,
            OscBundle {
                timetag: IMMEDIATELY,
                content: Vec::new(),
            },
        ));
        match rosc::encoder::encode_into(&packet, &mut self.buffer) {
            Ok(_) => {}
            Err(never) => match never {},
        }
        let OscPacket::Bundle(bundle) = packet else {
            unreachable!("built as a bundle above")
        };
        self.bundle = bundle;
        if with_ok {
            self.ok = self.bundle.content.pop();
        }
    }
}
