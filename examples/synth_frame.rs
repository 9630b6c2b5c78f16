//! Frames of `demo`'s smooth-skinned biped at grid resolution RES (338: 643,788
//! triangles), 3 poses: `cargo run --release --example synth_frame -- [RES] [FRAMES]`
//! (default 338, 41). Extracts once, then prints a lone frame's min / median (pose 1 →
//! 2, δ over (0, 1)) on all threads and on one, and a batched frame's time (batches of
//! eight, one per thread at once, as a stream and a job solve them), three rounds.
//! It first checks that a frame on all threads is the same bits as on one. LONE=1:
//! only lone frames (ALL_ONLY=1: only on all threads), e.g. to profile them.
use rayon::prelude::*;
use shapeshift::interp::{InterpMethod, Interpolation, Interpolator, BATCH_FRAMES};
use shapeshift::mms::{extract, ExtractParams};
use shapeshift::synth::{Character, PoseRange};
use std::time::Instant;

fn lone(interp: &Interpolator, frames: usize) -> (f64, f64) {
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let mut ms: Vec<f64> = (0..frames)
        .map(|f| {
            let delta = (f as f64 + 0.5) / frames as f64;
            let t = Instant::now();
            interp
                .frame(1, 2, delta, InterpMethod::Mms, &mut scratch, &mut out)
                .expect("frame");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    (ms[0], ms[frames / 2])
}

fn batched(interp: &Interpolator, frames: usize) -> f64 {
    let how = Interpolation::from(InterpMethod::Mms);
    let deltas: Vec<f64> = (0..frames)
        .map(|f| (f as f64 + 0.5) / frames as f64)
        .collect();
    let t = Instant::now();
    deltas
        .par_chunks(BATCH_FRAMES)
        .try_for_each_init(
            || {
                let outs = vec![Vec::new(); BATCH_FRAMES];
                (interp.batch_scratch(BATCH_FRAMES), interp.scratch(), outs)
            },
            |(batch, scratch, outs), ds| interp.frames_batch(1, 2, ds, how, batch, scratch, outs),
        )
        .expect("batch");
    t.elapsed().as_secs_f64() * 1e3 / frames as f64
}

fn main() {
    let mut args = std::env::args().skip(1);
    let res: usize = args.next().map_or(338, |s| s.parse().expect("RES"));
    let frames: usize = args.next().map_or(41, |s| s.parse().expect("FRAMES"));
    let c = Character::smooth_biped(res);
    let set = c
        .pose_set(&c.demo_keys(3, &PoseRange::default()))
        .expect("poses");
    let t = Instant::now();
    let cfg = extract(&set, &ExtractParams::default(), &|_, _| {}).expect("extraction");
    println!(
        "{} triangles, {} components, extraction {:.2} s",
        set.topology().triangles().len(),
        cfg.components,
        t.elapsed().as_secs_f64()
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let t = Instant::now();
    let interp = Interpolator::new(&set, &cfg).expect("interpolator");
    println!("prepare {:.2} s", t.elapsed().as_secs_f64());
    let frame = |delta| {
        let mut out = Vec::new();
        interp
            .frame(
                1,
                2,
                delta,
                InterpMethod::Mms,
                &mut interp.scratch(),
                &mut out,
            )
            .expect("frame");
        out
    };
    let (all, alone) = (frame(0.3), one.install(|| frame(0.3)));
    let same = all.iter().zip(&alone).all(|(p, q)| {
        p.coords
            .iter()
            .zip(q.coords.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits())
    });
    println!(
        "a frame on all threads and on one: {}",
        if same { "the same bits" } else { "DIFFERENT" }
    );
    if std::env::var_os("LONE").is_some() {
        for _ in 0..3 {
            let (min_all, med_all) = lone(&interp, frames);
            if std::env::var_os("ALL_ONLY").is_some() {
                println!("alone all {min_all:.1} / {med_all:.1} ms");
                continue;
            }
            let (min_1, med_1) = one.install(|| lone(&interp, frames));
            println!("alone all {min_all:.1} / {med_all:.1} ms, one {min_1:.1} / {med_1:.1} ms");
        }
        return;
    }
    for round in 0..3 {
        let (min_all, med_all) = lone(&interp, frames);
        let (min_1, med_1) = one.install(|| lone(&interp, frames));
        let b_all = batched(&interp, 48);
        let b_1 = one.install(|| batched(&interp, 48));
        println!(
            "round {round}: alone all {min_all:.1} / {med_all:.1} ms, one {min_1:.1} / {med_1:.1} ms; batched all {b_all:.1}, one {b_1:.1} ms"
        );
    }
}
