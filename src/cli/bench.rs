//! `shapeshift bench`: the paper's Table 1 (extraction and interpolation timing) and
//! Table 3 (MS against MMS: time and cluster counts) with the time of every extraction stage, for the datasets present. Run it from a
//! release build; it is a benchmark, not a test.

use std::path::{Path, PathBuf};

use anyhow::Result;
use serde_json::{json, Value};
use shapeshift::interp::{InterpMethod, Interpolator, PoissonSystem};
use shapeshift::mesh::import::{import_files, ImportOptions};
use shapeshift::mesh::PoseSet;
use shapeshift::mms::{extract, ExtractParams, Method, PoseConfiguration};
use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};

/// The datasets: the cat with 10 and with 2 poses (and the 10 subdivided 1..=`subdivide`
/// rounds) and the horse when the data folder has them, and always the embedded
/// synthetic biped (8 poses).
fn datasets(data: &Path, subdivide: usize) -> Result<Vec<(String, PoseSet)>> {
    let mut out = Vec::new();
    let files = cat_files(data);
    if files.iter().all(|f| f.is_file()) {
        let cat10 = import_files(&files, &ImportOptions::default())?;
        let finer = (1..=subdivide)
            .map(|k| {
                let fine = shapeshift::mesh::subdivide(&cat10, k)?;
                Ok((
                    format!("cat ×{} (10 poses, subdivided)", 1 << (2 * k)),
                    fine,
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        out.push(("cat (10 poses)".to_string(), cat10));
        out.push((
            "cat (2 poses)".to_string(),
            import_files(&files[..2], &ImportOptions::default())?,
        ));
        out.extend(finer);
    }
    let horse = data.join("three-horse/Horse.glb");
    if horse.is_file() {
        out.push((
            "horse (16 poses)".to_string(),
            import_files(&[horse], &ImportOptions::default())?,
        ));
    }
    let c = Character::new(CharacterKind::Biped, &CharacterParams::default());
    let mut keys = vec![JointPose::rest(c.part_count())];
    keys.extend((1..8u64).map(|s| c.random_pose(s * 7 + 1, &PoseRange::default())));
    out.push(("synthetic biped (8 poses)".to_string(), c.pose_set(&keys)?));
    Ok(out)
}

/// The cat's reference pose and its nine poses, in that order.
fn cat_files(data: &Path) -> Vec<PathBuf> {
    let cat = data.join("cat-poses");
    let mut files = vec![cat.join("cat-reference.obj")];
    files.extend((1..=9).map(|i| cat.join(format!("cat-{i:02}.obj"))));
    files
}

/// The run with the median total time of `repeat`.
fn median_run(set: &PoseSet, method: Method, repeat: usize) -> Result<PoseConfiguration> {
    let runs = (0..repeat.max(1))
        .map(|_| extract_by(set, method))
        .collect::<Result<Vec<_>>>()?;
    Ok(median_config(runs))
}

/// `set` extracted by `method` with the default parameters.
pub(super) fn extract_by(set: &PoseSet, method: Method) -> Result<PoseConfiguration> {
    let params = ExtractParams {
        method,
        ..ExtractParams::default()
    };
    Ok(extract(set, &params, &|_, _| {})?)
}

/// The run of median total time among `runs` (at least one).
pub(super) fn median_config(mut runs: Vec<PoseConfiguration>) -> PoseConfiguration {
    runs.sort_by(|a, b| a.timings_ms["total"].total_cmp(&b.timings_ms["total"]));
    let mid = runs.len() / 2;
    runs.swap_remove(mid)
}

/// `bench`'s scale test on the smooth-skinned synthetic biped (`scale_synth`).
#[derive(clap::Args, Clone, Debug)]
pub struct SyntheticArgs {
    /// Also the smooth-skinned biped at about these triangle counts (e.g. 50k,200k,1m):
    /// MS against MMS, stages, peak RSS, frames (docs/decisions.md, "Scale").
    #[arg(long, value_delimiter = ',', value_parser = super::scale_synth::parse_size)]
    pub synthetic: Vec<usize>,
    /// Pose counts of each synthetic size.
    #[arg(long, value_delimiter = ',', default_value = "3,10")]
    pub synthetic_poses: Vec<usize>,
    /// MS (the baseline) runs on synthetic sizes up to this many triangles.
    #[arg(long, default_value = "300k", value_parser = super::scale_synth::parse_size)]
    pub ms_up_to: usize,
    /// Only the synthetic scale test (no Table 1, Table 3 or cat scale table).
    #[arg(long)]
    pub synthetic_only: bool,
}

impl SyntheticArgs {
    /// The synthetic scale rows these flags ask for (none without `--synthetic`).
    fn rows(&self, repeat: usize) -> Result<Vec<Value>> {
        super::scale_synth::rows(
            &self.synthetic,
            &self.synthetic_poses,
            repeat,
            self.ms_up_to,
        )
    }
}

/// `--synthetic-only`: the synthetic scale test alone.
fn run_synthetic(synthetic: &SyntheticArgs, repeat: usize, json_out: Option<&Path>) -> Result<()> {
    let rows = synthetic.rows(repeat)?;
    super::scale_synth::print(&rows);
    if let Some(path) = json_out {
        shapeshift::mesh::export::write_atomic(
            path,
            &serde_json::to_vec_pretty(&json!({ "synthetic": rows }))?,
        )?;
    }
    Ok(())
}

pub fn run(
    data: Option<&Path>,
    repeat: usize,
    json_out: Option<&Path>,
    subdivide: usize,
    synthetic: &SyntheticArgs,
) -> Result<()> {
    if synthetic.synthetic_only {
        return run_synthetic(synthetic, repeat, json_out);
    }
    let default_dir = PathBuf::from("../shared/data");
    let dir = data
        .map(Path::to_path_buf)
        .or_else(|| std::env::var_os("SHAPESHIFT_DATA").map(PathBuf::from))
        .unwrap_or(default_dir);
    let mut rows: Vec<Value> = Vec::new();
    println!(
        "## Table 3: MS against MMS ({} threads, median of {repeat})\n",
        rayon::current_num_threads()
    );
    println!("| dataset | #Tri | #Input | MS s | MMS s | speed-up | MS rigid | MMS rigid | MS flexible | MMS flexible | MS components | MMS components |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut stage_lines = Vec::new();
    let mut table1 = Vec::new();
    // MS at ×64 alone would take many minutes: the tables stop at ×16, the scale
    // table (MMS only) goes on.
    for (name, set) in datasets(&dir, subdivide.min(2))? {
        let ms = median_run(&set, Method::Ms, repeat)?;
        let mms = median_run(&set, Method::Mms, repeat)?;
        let (t_ms, t_mms) = (ms.timings_ms["total"] / 1e3, mms.timings_ms["total"] / 1e3);
        println!(
            "| {name} | {} | {} | {t_ms:.3} | {t_mms:.3} | {:.2}× | {} | {} | {} | {} | {} | {} |",
            set.topology().triangles().len(),
            set.pose_count(),
            t_ms / t_mms,
            ms.rigid_clusters,
            mms.rigid_clusters,
            ms.flexible_clusters,
            mms.flexible_clusters,
            ms.components,
            mms.components
        );
        stage_lines.extend(stage_report(&name, &ms, &mms));
        table1.push(table1_row(&name, &set, &mms)?);
        rows.push(json!({
            "dataset": name,
            "triangles": set.topology().triangles().len(),
            "poses": set.pose_count(),
            "ms": {"seconds": t_ms, "rigid_clusters": ms.rigid_clusters, "flexible_clusters": ms.flexible_clusters, "components": ms.components, "timings_ms": ms.timings_ms},
            "mms": {"seconds": t_mms, "rigid_clusters": mms.rigid_clusters, "flexible_clusters": mms.flexible_clusters, "components": mms.components, "timings_ms": mms.timings_ms, "levels": mms.levels},
            "speedup": t_ms / t_mms,
        }));
    }
    print_table1(&table1);
    println!("\n## Time per stage (ms)\n");
    println!("{}", stage_lines.join("\n"));
    let cat = cat_files(&dir);
    let scale = if subdivide > 0 && cat.iter().all(|f| f.is_file()) {
        let rows = super::scale::rows(&import_files(&cat, &ImportOptions::default())?, subdivide)?;
        super::scale::print("the cat subdivided", &rows);
        rows
    } else {
        Vec::new()
    };
    let synthetic_rows = synthetic.rows(repeat)?;
    if !synthetic_rows.is_empty() {
        super::scale_synth::print(&synthetic_rows);
    }
    if let Some(path) = json_out {
        shapeshift::mesh::export::write_atomic(
            path,
            &serde_json::to_vec_pretty(
                &json!({"table3": rows, "table1": table1, "scale": scale, "synthetic": synthetic_rows}),
            )?,
        )?;
    }
    Ok(())
}

/// Lines of the time-per-stage report: every stage of both methods, MMS per level.
fn stage_report(name: &str, ms: &PoseConfiguration, mms: &PoseConfiguration) -> Vec<String> {
    let stages = |c: &PoseConfiguration| {
        c.timings_ms
            .iter()
            .map(|(k, v)| format!("{k} {v:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut lines = vec![
        format!("- {name}, MMS: {}", stages(mms)),
        format!("- {name}, MS: {}", stages(ms)),
    ];
    for l in &mms.levels {
        lines.push(format!(
            "  - MMS level {}: {} triangles, {} mean-shift points, {} significant modes of {}, {} rigid clusters, mean shift {:.1} ms, splits {:.1} ms",
            l.level, l.triangles, l.ms_points, l.significant_modes, l.modes, l.rigid_clusters, l.mean_shift_ms, l.split_ms
        ));
    }
    lines
}

fn print_table1(table1: &[Value]) {
    println!(
        "\n## Table 1: timing of extraction and interpolation (seconds; Solve per frame in ms)\n"
    );
    println!("| dataset | #Tri | #Input | NRC | Extract | Interpolate | Factor | Solve/frame ms | Total |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in table1 {
        println!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.4} | {:.3} | {:.3} |",
            r["dataset"].as_str().unwrap_or(""),
            r["triangles"],
            r["poses"],
            r["components"],
            r["extract_s"].as_f64().unwrap_or(0.0),
            r["interpolate_s"].as_f64().unwrap_or(0.0),
            r["factor_s"].as_f64().unwrap_or(0.0),
            r["solve_ms_per_frame"].as_f64().unwrap_or(0.0),
            r["total_s"].as_f64().unwrap_or(0.0)
        );
    }
}

/// Table 1 columns for one dataset: Extract (MMS), Interpolate (per-pose pose and detail
/// transformations = the interpolator's precompute minus the factorization), Factor
/// (Poisson system of the reference pose), Solve (mean MMS frame between poses 1 and
/// the last, 50 frames), Total = Extract + Interpolate + Factor (as the paper).
fn table1_row(name: &str, set: &PoseSet, mms: &PoseConfiguration) -> Result<Value> {
    use std::time::Instant;
    let t = Instant::now();
    let interp = Interpolator::new(set, mms)?;
    let precompute = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let _factored = PoissonSystem::new(set.topology(), set.pose(set.reference()), &[])?;
    let factor = t.elapsed().as_secs_f64();
    let mut scratch = interp.scratch();
    let mut out = Vec::new();
    let (from, to) = (1.min(set.pose_count() - 1), set.pose_count() - 1);
    let frames = 50;
    let t = Instant::now();
    for f in 0..frames {
        interp.frame(
            from,
            to,
            f as f64 / (frames - 1) as f64,
            InterpMethod::Mms,
            &mut scratch,
            &mut out,
        )?;
    }
    let solve_ms = t.elapsed().as_secs_f64() * 1e3 / frames as f64;
    let extract = mms.timings_ms["total"] / 1e3;
    let interpolate = (precompute - factor).max(0.0);
    Ok(json!({
        "dataset": name,
        "triangles": set.topology().triangles().len(),
        "poses": set.pose_count(),
        "components": mms.components,
        "extract_s": extract,
        "interpolate_s": interpolate,
        "factor_s": factor,
        "solve_ms_per_frame": solve_ms,
        "total_s": extract + interpolate + factor,
    }))
}
