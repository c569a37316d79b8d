//! Retargeting cost per 25 ms frame, on the built-in model's skeleton: the
//! pose conversion alone (`convert_into`, six bones) and the frame path the
//! server and `synth` use (`retarget_frame`: the model frame's `f32`
//! quaternions in, the target frame's quaternions and unwrapped Euler angles
//! out), for each profile. Prints criterion's report, then ns per frame by
//! CPU time of the bench's thread. Also the VMC sender's per-frame work
//! (`VmcEncoder::encode`: retargeting to `unity` plus encoding the OSC
//! bundle, without the UDP send). Run with `cargo bench --bench retarget`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, Criterion};
use gestus_core::animation::{identity_pose, Frame, Pose};
use gestus_core::mocap::JointMap;
use gestus_core::model::SkeletonSpec;
use gestus_core::retarget::{Profile, Retargeter};
use gestus_core::vmc::VmcEncoder;
use nalgebra::{UnitQuaternion, Vector3};

#[path = "common/cpu.rs"]
mod cpu;
use cpu::thread_cpu_s;

/// A minute of frames at 40 fps.
const FRAMES: usize = 2400;

fn model_spec() -> SkeletonSpec {
    let skeleton = gestus_train::corpus::synth::skeleton().expect("built-in skeleton");
    let map = JointMap::detect(&skeleton).expect("arm joints");
    SkeletonSpec::from_skeleton(&skeleton, &map, "cm", "y")
}

/// A minute of moving poses, and the model frames they fill.
fn poses(spec: &SkeletonSpec) -> (Vec<Pose>, Vec<Frame>) {
    let mut frame = Frame::new(spec).expect("frame");
    (0..FRAMES)
        .map(|k| {
            let angle_rad = 0.01 * k as f64;
            let mut pose = identity_pose();
            for (b, q) in pose.iter_mut().enumerate() {
                let axis = Vector3::new(1.0, 0.3 * b as f64, angle_rad.sin());
                *q = UnitQuaternion::from_scaled_axis(axis.normalize() * angle_rad.cos());
            }
            frame.fill(k as u64, 0, &pose);
            (pose, frame.clone())
        })
        .unzip()
}

fn bench(c: &mut Criterion) {
    let spec = model_spec();
    let (poses, frames) = poses(&spec);
    let mut group = c.benchmark_group("retarget");
    group.measurement_time(Duration::from_secs(2));
    for profile in [Profile::Vrm, Profile::Ue5] {
        let r = Retargeter::new(&spec, profile).expect("retargeter");
        let mut out = identity_pose();
        let mut k = 0;
        group.bench_function(format!("convert_into {profile}"), |b| {
            b.iter(|| {
                k = (k + 1) % FRAMES;
                r.convert_into(black_box(&poses[k]), &mut out);
                black_box(&out);
            })
        });
        let mut target = r.frame().expect("frame");
        group.bench_function(format!("retarget_frame {profile}"), |b| {
            b.iter(|| {
                k = (k + 1) % FRAMES;
                r.retarget_frame(black_box(&frames[k]), &mut target);
                black_box(&target);
            })
        });
    }
    let mut vmc = VmcEncoder::new(&spec).expect("vmc encoder");
    let mut k = 0;
    group.bench_function("vmc encode (unity retarget + OSC bundle)", |b| {
        b.iter(|| {
            k = (k + 1) % FRAMES;
            black_box(vmc.encode(black_box(&frames[k])).len());
        })
    });
    group.finish();
}

/// ns per frame over `rounds` minutes of frames, by thread CPU time.
fn per_frame_ns(rounds: usize, mut f: impl FnMut(usize)) -> f64 {
    let start = thread_cpu_s();
    for _ in 0..rounds {
        for k in 0..FRAMES {
            f(k);
        }
    }
    (thread_cpu_s() - start) / (rounds * FRAMES) as f64 * 1e9
}

fn summary() {
    let spec = model_spec();
    let (poses, frames) = poses(&spec);
    println!("retargeting, ns per frame (six arm bones, CPU time of one thread):");
    for profile in Profile::ALL {
        let r = Retargeter::new(&spec, profile).expect("retargeter");
        let mut out = identity_pose();
        let convert = per_frame_ns(50, |k| {
            r.convert_into(black_box(&poses[k]), &mut out);
            black_box(&out);
        });
        let mut target = r.frame().expect("frame");
        let frame = per_frame_ns(50, |k| {
            r.retarget_frame(black_box(&frames[k]), &mut target);
            black_box(&target);
        });
        println!("  {profile:>6}: convert_into {convert:6.1} ns, retarget_frame {frame:6.1} ns");
    }
    let mut vmc = VmcEncoder::new(&spec).expect("vmc encoder");
    let mut bytes = 0;
    let encode = per_frame_ns(50, |k| {
        bytes = black_box(vmc.encode(black_box(&frames[k])).len());
    });
    println!("  vmc encode (unity retarget + OSC bundle of {bytes} bytes): {encode:6.1} ns");
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
