//! Model file load time at the paper's scale (prints the figures; not a
//! criterion bench, since one load is tens of ms):
//! `cargo bench --bench model_load`.

#[path = "../tests/common/model.rs"]
mod fixture;

use std::time::Instant;

use gestus_core::model::Model;

fn main() {
    // All seventeen structures stored, and the usual `p`, `a`, `ap` (the
    // rest derived at load).
    for size in [
        fixture::FULL,
        fixture::Size {
            all_structures: false,
            ..fixture::FULL
        },
    ] {
        measure(&size);
    }
}

fn measure(size: &fixture::Size) {
    let t = Instant::now();
    let model = fixture::model(size, 7);
    let built = t.elapsed();
    let dir = tempfile::tempdir().expect("temporary folder");
    let path = dir.path().join("full.gestus");
    let t = Instant::now();
    model.save(&path).expect("save");
    let saved = t.elapsed();
    let bytes = std::fs::metadata(&path).expect("saved file").len();
    let json = model.to_json_string().expect("JSON").len();
    let frames: usize = model.pool.iter().map(|s| s.duration_frames()).sum();
    println!(
        "model: M = {}, {} structures, pool {} segments / {:.1} min × {} bones, {} SVs per SVR; JSON {:.1} MB, file {:.2} MB (built in {:.1} s, saved in {:.0} ms)",
        model.classes(),
        model.emissions.len(),
        model.pool.len(),
        frames as f64 / 2400.0,
        model.skeleton.arm_bones.len(),
        model.affect.activation.dual_coef.len(),
        json as f64 / 1e6,
        bytes as f64 / 1e6,
        built.as_secs_f64(),
        saved.as_secs_f64() * 1e3
    );
    let file = std::fs::read(&path).expect("read");
    let mut best = [f64::INFINITY; 3];
    for _ in 0..10 {
        let t = Instant::now();
        let loaded = Model::load(&path).expect("load");
        best[0] = best[0].min(t.elapsed().as_secs_f64());
        assert!(loaded == model);
        let t = Instant::now();
        let mut raw = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&file[..]), &mut raw)
            .expect("gunzip");
        best[1] = best[1].min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        model.validate().expect("valid");
        best[2] = best[2].min(t.elapsed().as_secs_f64());
    }
    println!(
        "load (best of 10): {:.1} ms, of which gunzip {:.1} ms, validate {:.1} ms, the rest JSON parsing",
        best[0] * 1e3,
        best[1] * 1e3,
        best[2] * 1e3
    );
}
