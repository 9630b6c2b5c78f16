//! `shapeshift bench --synthetic 50k,200k,1m`: extraction at scale on characters finer
//! than nothing. `demo`'s biped polygonized to about the asked triangle count, posed by
//! smooth skinning (every vertex's weights vary, so no two triangles share a rotation
//! sequence and binning cannot fold a part into one point), with 3 and 10 poses: MS
//! against MMS alternating in one run (median of `repeat`), the part count and the
//! agreement with the known parts, MMS's stages and peak resident set, then the scale
//! row of [`super::scale::row`] (factorization, frames, session memory).

use anyhow::{bail, Result};
use serde_json::{json, Value};
use shapeshift::eval::adjusted_rand_index;
use shapeshift::mesh::PoseSet;
use shapeshift::mms::{Method, PoseConfiguration};
use shapeshift::synth::{Character, PoseRange};

use super::bench::extract_by;
use super::scale::{peak_rss_bytes, reset_peak_rss};

/// Triangles of the biped per squared grid resolution (measured: 48,800 at 94, 200,852
/// at 189, 282,000 at 224).
const TRIANGLES_PER_CELL2: f64 = 5.6;

/// The biped at about `triangles` triangles, smooth-skinned, in `poses` poses: what
/// `shapeshift demo --skin smooth --poses P --resolution R` writes (R printed by the
/// bench).
pub fn character(triangles: usize, poses: usize) -> Result<(Character, PoseSet)> {
    if poses < 2 {
        bail!("--synthetic-poses: extraction needs at least 2 poses, got {poses}");
    }
    let resolution = resolution_for(triangles);
    let c = Character::smooth_biped(resolution);
    let keys = c.demo_keys(poses, &PoseRange::default());
    let set = c.pose_set(&keys)?;
    Ok((c, set))
}

/// The grid resolution that gives the biped about `triangles` triangles.
pub fn resolution_for(triangles: usize) -> usize {
    ((triangles as f64 / TRIANGLES_PER_CELL2).sqrt().round() as usize).max(8)
}

/// One row per (size, pose count); MS runs only up to `ms_up_to` triangles.
pub fn rows(
    sizes: &[usize],
    poses: &[usize],
    repeat: usize,
    ms_up_to: usize,
) -> Result<Vec<Value>> {
    let mut out = Vec::new();
    for &n in sizes {
        for &p in poses {
            let (c, set) = character(n, p)?;
            let mut r = row(&c, &set, repeat.max(1), n <= ms_up_to)?;
            r["resolution"] = json!(resolution_for(n));
            out.push(r);
        }
    }
    Ok(out)
}

/// A measured extraction: the median run's configuration, its time, and the largest
/// peak resident set over the runs.
struct Runs {
    median: PoseConfiguration,
    seconds: f64,
    peak: Option<u64>,
}

fn row(c: &Character, set: &PoseSet, repeat: usize, with_ms: bool) -> Result<Value> {
    let mut ms_runs = Vec::new();
    let mut mms_runs = Vec::new();
    let mut mms_peak: Option<u64> = None;
    // Alternating, so the machine's drift falls on both methods alike.
    for _ in 0..repeat {
        if with_ms {
            ms_runs.push(extract_by(set, Method::Ms)?);
        }
        reset_peak_rss();
        mms_runs.push(extract_by(set, Method::Mms)?);
        mms_peak = mms_peak.max(peak_rss_bytes());
    }
    let mms = median(mms_runs, mms_peak);
    let ms = (!ms_runs.is_empty()).then(|| median(ms_runs, None));
    let name = format!("biped, smooth skin ({} poses)", set.pose_count());
    let mut r = super::scale::row(&name, set, &mms.median, mms.seconds, mms.peak)?;
    r["poses"] = json!(set.pose_count());
    r["mms"] = summary(c, &mms);
    if let Some(ms) = &ms {
        r["ms"] = summary(c, ms);
        r["speedup"] = json!(ms.seconds / mms.seconds);
    }
    Ok(r)
}

fn median(runs: Vec<PoseConfiguration>, peak: Option<u64>) -> Runs {
    let median = super::bench::median_config(runs);
    Runs {
        seconds: median.timings_ms["total"] / 1e3,
        median,
        peak,
    }
}

fn summary(c: &Character, runs: &Runs) -> Value {
    let m = &runs.median;
    json!({
        "seconds": runs.seconds,
        "components": m.components,
        "rigid_clusters": m.rigid_clusters,
        "ari_known_parts": adjusted_rand_index(&c.labels, &m.labels),
        "timings_ms": m.timings_ms,
        "levels": m.levels,
    })
}

pub fn print(rows: &[Value]) {
    println!("\n## Extraction at scale: the smooth-skinned biped (13 parts; median of the runs, MS and MMS alternating)\n");
    println!("| #Tri (resolution) | #Input | MS s | MMS s | speed-up | MS / MMS components | ARI MS / MMS | MMS simplify s | sequences s | clustering s | erosion s | MMS peak RSS MB |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        let stage = |k: &str| f(&r["mms"]["timings_ms"][k]) / 1e3;
        let ms = &r["ms"];
        let (ms_s, speedup, ms_c, ms_ari) = if ms.is_null() {
            (
                "—".to_string(),
                "—".to_string(),
                "—".to_string(),
                "—".to_string(),
            )
        } else {
            (
                format!("{:.2}", f(&ms["seconds"])),
                format!("{:.2}×", f(&r["speedup"])),
                ms["components"].to_string(),
                format!("{:.3}", f(&ms["ari_known_parts"])),
            )
        };
        println!(
            "| {} ({}) | {} | {ms_s} | {:.2} | {speedup} | {ms_c} / {} | {ms_ari} / {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} |",
            r["triangles"],
            r["resolution"],
            r["poses"],
            f(&r["mms"]["seconds"]),
            r["mms"]["components"],
            f(&r["mms"]["ari_known_parts"]),
            stage("simplify"),
            stage("rotation_sequences"),
            stage("clustering"),
            stage("erosion"),
            f(&r["extract_peak_rss_mb"]),
        );
    }
    super::scale::print("the smooth-skinned biped", rows);
}

/// A triangle count as `--synthetic` takes it: digits with an optional k or m.
pub fn parse_size(s: &str) -> Result<usize, String> {
    let t = s.trim().to_ascii_lowercase();
    let (digits, scale) = match t.strip_suffix('k') {
        Some(d) => (d, 1_000),
        None => match t.strip_suffix('m') {
            Some(d) => (d, 1_000_000),
            None => (t.as_str(), 1),
        },
    };
    let n: f64 = digits
        .parse()
        .map_err(|_| format!("'{s}': expected a triangle count such as 50000, 200k or 1m"))?;
    let n = n * scale as f64;
    if !(1_000.0..=20_000_000.0).contains(&n) {
        return Err(format!("'{s}': between 1k and 20m triangles"));
    }
    Ok(n as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_with_their_suffix() {
        assert_eq!(parse_size("50k"), Ok(50_000));
        assert_eq!(parse_size("1m"), Ok(1_000_000));
        assert_eq!(parse_size("1.5M"), Ok(1_500_000));
        assert_eq!(parse_size("200000"), Ok(200_000));
        assert!(parse_size("10").is_err());
        assert!(parse_size("lots").is_err());
    }
}
