//! `shapeshift bench --subdivide K`'s scale table: the cat midpoint-subdivided 0..=K
//! rounds (×4ᴷ triangles), each built and measured alone: MMS extraction (time and the
//! process's peak resident set while it runs), the Poisson factorization, a frame on
//! one thread and on all (alone, as a query gets it, and in batches of eight, as a job
//! or `shapeshift interpolate` gets it), and the heap bytes of a prepared session (what
//! the service's cache holds for it).

use std::time::Instant;

use anyhow::Result;
use rayon::prelude::*;
use serde_json::{json, Value};
use shapeshift::interp::{InterpMethod, Interpolation, Interpolator, PoissonSystem, BATCH_FRAMES};
use shapeshift::mesh::PoseSet;
use shapeshift::mms::{extract, ExtractParams, PoseConfiguration};

/// Frames timed per setting (the median is reported).
const FRAMES: usize = 21;

/// Frames timed in batches (four batches; the mean is reported).
const BATCHED: usize = 4 * BATCH_FRAMES;

/// One row per subdivision round of `cat`, 0..=`rounds`.
pub fn rows(cat: &PoseSet, rounds: usize) -> Result<Vec<Value>> {
    (0..=rounds)
        .map(|k| {
            let set = shapeshift::mesh::subdivide(cat, k)?;
            reset_peak_rss();
            let t = Instant::now();
            let config = extract(&set, &ExtractParams::default(), &|_, _| {})?;
            let extract_s = t.elapsed().as_secs_f64();
            let peak = peak_rss_bytes();
            let name = format!("cat ×{}", 1usize << (2 * k));
            row(&name, &set, &config, extract_s, peak)
        })
        .collect()
}

/// The scale row of `set` extracted as `config` (in `extract_s`, with `extract_peak`
/// bytes resident at most): the factorization, the prepared session, its frames.
pub fn row(
    name: &str,
    set: &PoseSet,
    config: &PoseConfiguration,
    extract_s: f64,
    extract_peak: Option<u64>,
) -> Result<Value> {
    let t = Instant::now();
    let _factored = PoissonSystem::new(set.topology(), set.pose(set.reference()), &[])?;
    let factor_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let interp = Interpolator::new(set, config)?;
    let prepare_s = t.elapsed().as_secs_f64();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let frame_1 = one.install(|| median_frame_ms(set, &interp))?;
    let frame_all = median_frame_ms(set, &interp)?;
    let batched_1 = one.install(|| batched_frame_ms(set, &interp))?;
    let batched_all = batched_frame_ms(set, &interp)?;
    Ok(json!({
        "dataset": name,
        "triangles": set.topology().triangles().len(),
        "vertices": set.topology().vertex_count(),
        "components": config.components,
        "extract_s": extract_s,
        "extract_peak_rss_mb": extract_peak.map(|b| b as f64 / (1 << 20) as f64),
        "factor_s": factor_s,
        "prepare_s": prepare_s,
        "frame_ms_1_thread": frame_1,
        "frame_ms_all_threads": frame_all,
        "batched_frame_ms_1_thread": batched_1,
        "batched_frame_ms_all_threads": batched_all,
        "threads": rayon::current_num_threads(),
        "session_mb": (set.heap_bytes() + interp.heap_bytes()) as f64 / (1 << 20) as f64,
    }))
}

/// The median time of a frame between poses 1 and the last, over δ in [0, 1].
fn median_frame_ms(set: &PoseSet, interp: &Interpolator) -> Result<f64> {
    let (from, to) = (1.min(set.pose_count() - 1), set.pose_count() - 1);
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let mut ms = Vec::with_capacity(FRAMES);
    for f in 0..FRAMES {
        let delta = f as f64 / (FRAMES - 1) as f64;
        let t = Instant::now();
        interp.frame(from, to, delta, InterpMethod::Mms, &mut scratch, &mut out)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    Ok(ms[FRAMES / 2])
}

/// The time per frame of [`BATCHED`] frames between poses 1 and the last solved in
/// batches, as many at once as the pool has threads (a job's chunks run so).
fn batched_frame_ms(set: &PoseSet, interp: &Interpolator) -> Result<f64> {
    let (from, to) = (1.min(set.pose_count() - 1), set.pose_count() - 1);
    let how = Interpolation::from(InterpMethod::Mms);
    let deltas: Vec<f64> = (0..BATCHED)
        .map(|f| (f as f64 + 0.5) / BATCHED as f64)
        .collect();
    let t = Instant::now();
    deltas.par_chunks(BATCH_FRAMES).try_for_each_init(
        || {
            let outs = vec![Vec::new(); BATCH_FRAMES];
            (interp.batch_scratch(BATCH_FRAMES), interp.scratch(), outs)
        },
        |(batch, scratch, outs), ds| interp.frames_batch(from, to, ds, how, batch, scratch, outs),
    )?;
    Ok(t.elapsed().as_secs_f64() * 1e3 / BATCHED as f64)
}

pub fn print(title: &str, rows: &[Value]) {
    println!("\n## Scale: {title} (MMS; frame alone = median of {FRAMES}, in batches = mean of {BATCHED})\n");
    println!("| dataset | #Tri | Extract s | Extract peak RSS MB | Factor s | Prepare s | Frame ms (1 thread) | Frame ms (all) | Batched ms (1 thread) | Batched ms (all) | Session MB |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "| {} | {} | {:.2} | {:.0} | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} |",
            r["dataset"].as_str().unwrap_or(""),
            r["triangles"],
            f("extract_s"),
            f("extract_peak_rss_mb"),
            f("factor_s"),
            f("prepare_s"),
            f("frame_ms_1_thread"),
            f("frame_ms_all_threads"),
            f("batched_frame_ms_1_thread"),
            f("batched_frame_ms_all_threads"),
            f("session_mb"),
        );
    }
}

/// Resets the kernel's peak-RSS mark of this process (Linux: `5` to clear_refs).
pub fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The process's peak resident set since the last reset (`VmHWM`), where the kernel
/// tells it.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb = s
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .split_whitespace()
        .next()?
        .parse::<u64>()
        .ok()?;
    Some(kb << 10)
}
