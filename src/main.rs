//! The `shapeshift` command line: a thin layer over the library.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "shapeshift",
    version,
    about = "Articulated shape interpolation (Chu & Lee, TVCG 2009)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a JSON summary of the inputs: poses, vertices before/after welding,
    /// triangles, connected pieces, boundary and non-manifold edges, bbox.
    Inspect {
        /// Pose files (.obj/.gltf/.glb), or one glTF with morph targets or a skin.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
    },
    /// Extract the pose configuration (near-rigid components, hierarchy, per-pose
    /// transforms) and write it as config.json.
    Extract {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
        #[command(flatten)]
        extract: cli::extract::ExtractArgs,
        /// Where config.json goes.
        #[arg(long)]
        out: PathBuf,
        /// Also write the components in colour as a glb.
        #[arg(long)]
        colors: Option<PathBuf>,
    },
    /// In-betweens of two poses (any pair; all relative to the reference pose) as a glb
    /// animation or one file per frame.
    Interpolate {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
        #[command(flatten)]
        extract: cli::extract::ExtractTuning,
        #[command(flatten)]
        args: cli::interpolate::InterpolateArgs,
    },
    /// A keyframe animation through the given key poses, as a glb.
    Animate {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
        #[command(flatten)]
        extract: cli::extract::ExtractTuning,
        #[command(flatten)]
        args: cli::animate::AnimateArgs,
    },
    /// The pose configuration as a rig: a skinned glb with one joint per near-rigid
    /// component (parented by the part hierarchy) animated over the key poses; between
    /// keys a player's LINEAR interpolation is the paper's pose interpolation (§5.1).
    /// Corrective morph targets make it exact at the key poses and midway between keys.
    Rig {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
        #[command(flatten)]
        extract: cli::extract::ExtractTuning,
        #[command(flatten)]
        args: cli::animate::AnimateArgs,
    },
    /// A weighted blend of all poses (multi-target blending), as a glb.
    Blend {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
        #[command(flatten)]
        extract: cli::extract::ExtractTuning,
        #[command(flatten)]
        args: cli::animate::BlendArgs,
    },
    /// Quality measures (in-between error against true frames, edge-length and area
    /// distortion, boundary error) for each method, as JSON.
    Eval {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        import: cli::ImportArgs,
        #[command(flatten)]
        extract: cli::extract::ExtractTuning,
        #[command(flatten)]
        args: cli::eval::EvalArgs,
    },
    /// Benchmark extraction: the paper's Table 3 (MS against MMS) and the time of every
    /// stage, for the datasets present (build with --release).
    Bench {
        /// The data folder (default $SHAPESHIFT_DATA or ../shared/data).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Runs per measurement; the median is reported.
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Also write the results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also the cat (10 poses) midpoint-subdivided 1..=K rounds (4^k times the
        /// triangles): how MS and MMS scale (rounds 1 and 2), and the scale table
        /// (extraction, peak RSS, factorization, frame on one thread and all, session
        /// memory) for every round. K = 2 adds ~3 min, K = 3 several more.
        #[arg(long, default_value_t = 1)]
        subdivide: usize,
        #[command(flatten)]
        synthetic: cli::bench::SyntheticArgs,
    },
    /// Run the HTTP service (api/openapi.yaml): sessions, cache, streamed frames.
    Serve {
        #[command(flatten)]
        args: shapeshift::service::flags::ServeArgs,
    },
    /// A client of a running service: upload, wait, fetch frames, run a job.
    Client {
        #[command(flatten)]
        args: cli::client::ClientArgs,
    },
    /// Exit 0 when a local server answers /healthz (the container's healthcheck).
    Healthcheck {
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: String,
    },
    /// Build the embedded synthetic character, write its poses, known parts, a
    /// ground-truth in-between animation, its rig and a textured asset (UVs, a PNG
    /// texture, a second mesh, the poses as morph targets) as glb, read the poses back
    /// and print the summary.
    Demo {
        /// Where the glb files go.
        #[arg(long, default_value = "shapeshift-demo")]
        out_dir: PathBuf,
        /// chain, star, biped or slender (a thin 5-segment chain; use --resolution 120).
        #[arg(long, default_value = "biped")]
        character: String,
        /// Grid cells along the longest side (more → more triangles).
        #[arg(long, default_value_t = 56)]
        resolution: usize,
        /// Poses to write: the rest pose, then seeded random poses (at least 3).
        #[arg(long, default_value_t = 3)]
        poses: usize,
        /// rigid (part interiors move rigidly, blended at the joints) or smooth (every
        /// vertex's weights vary, so no two triangles rotate alike: a scanned or
        /// sculpted character's skin; `bench --synthetic` uses it).
        #[arg(long, default_value = "rigid")]
        skin: String,
    },
}

/// A command that only reads and writes files ends quietly when its reader goes away
/// (`shapeshift demo | head`), as Unix tools do, instead of panicking in println!. The
/// network commands keep Rust's ignored SIGPIPE: a peer that hangs up must be an error
/// of one connection, not the end of the process.
fn end_quietly_on_a_closed_pipe(command: &Command) {
    if !matches!(
        command,
        Command::Serve { .. } | Command::Client { .. } | Command::Healthcheck { .. }
    ) {
        // SAFETY: restoring a signal's default disposition, before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    end_quietly_on_a_closed_pipe(&cli.command);
    let result = match cli.command {
        Command::Inspect { inputs, import } => cli::inspect::run(&inputs, &import),
        Command::Extract {
            inputs,
            import,
            extract,
            out,
            colors,
        } => cli::extract::run(&inputs, &import, &extract, &out, colors.as_deref()),
        Command::Interpolate {
            inputs,
            import,
            extract,
            args,
        } => cli::interpolate::run(&inputs, &import, &extract, &args),
        Command::Animate {
            inputs,
            import,
            extract,
            args,
        } => cli::animate::animate(&inputs, &import, &extract, &args),
        Command::Rig {
            inputs,
            import,
            extract,
            args,
        } => cli::rig::run(&inputs, &import, &extract, &args),
        Command::Blend {
            inputs,
            import,
            extract,
            args,
        } => cli::animate::blend(&inputs, &import, &extract, &args),
        Command::Eval {
            inputs,
            import,
            extract,
            args,
        } => cli::eval::run(&inputs, &import, &extract, &args),
        Command::Bench {
            data,
            repeat,
            json,
            subdivide,
            synthetic,
        } => cli::bench::run(
            data.as_deref(),
            repeat,
            json.as_deref(),
            subdivide,
            &synthetic,
        ),
        Command::Serve { args } => cli::serve::run(&args),
        Command::Healthcheck { addr } => cli::serve::healthcheck(&addr),
        Command::Client { args } => cli::client::run(&args),
        Command::Demo {
            out_dir,
            character,
            resolution,
            poses,
            skin,
        } => cli::demo::run(&out_dir, &character, resolution, poses, &skin),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("shapeshift: {}", error_chain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// The error and its sources, each once (many messages already quote their source).
fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        source = s.source();
    }
    msg
}
