//! `spall`: the command-line workbench.
//!
//! `run` advances a scene and writes its output files, `check` validates
//! and prints the resolved scene, `scenes` lists the bundled scenes, `bench`
//! measures the grind time, `study` runs variants of a scene against a
//! reference and reports their cost and accuracy. Exit status: 0 the run reached t_end, 2 invalid
//! command line or scene (nothing is run), 3 a numerical failure (the summary
//! and the last good state are still written).

#![deny(clippy::unwrap_used)]

mod alloc_count;
mod bench;
mod bench_memory;
mod bench_ranks;
mod fieldmap;
mod outputs;
pub mod ranks;
mod report;
mod run;
mod run_hex;
mod scenes;
mod steer;
mod study;
mod tui;
mod web;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulate how metals deform, fail and fragment under impact.
#[derive(Parser, Debug)]
#[command(name = "spall", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Arguments of `spall run`.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Scene file (or the name of a bundled scene, see `spall scenes`).
    pub scene: String,
    /// Run to the end without the terminal UI (implied when stdout is not a terminal).
    #[arg(long)]
    pub headless: bool,
    /// Output directory (default out/<scene file stem>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a scene value by its dotted path, VALUE in TOML syntax (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Record the run to a Rerun .rrd file.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// Serve the Rerun web viewer and stream to it (127.0.0.1, see --rerun-web-port).
    #[arg(long)]
    pub rerun_serve: bool,
    /// HTTP port of the served Rerun web viewer.
    #[arg(long, value_name = "PORT", default_value_t = 9090)]
    pub rerun_web_port: u16,
    /// gRPC port the served web viewer reads the recording from.
    #[arg(long, value_name = "PORT", default_value_t = 9876)]
    pub rerun_grpc_port: u16,
    /// Stream to an already running Rerun viewer (default rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "rerun+http://127.0.0.1:9876/proxy")]
    pub rerun_connect: Option<String>,
    /// Serve the web page and JSON API on ADDR (default bind 127.0.0.1).
    #[arg(long, value_name = "ADDR")]
    pub web: Option<String>,
    /// Continue from an HDF5 checkpoint.
    #[arg(long, value_name = "FILE.h5")]
    pub restart: Option<PathBuf>,
    /// Start held before the first step (resume from the TUI or the web API).
    #[arg(long)]
    pub paused: bool,
}

/// Examples shown by `spall run --help`.
const RUN_EXAMPLES: &str = "Examples:
  spall run inputs/paper/impact_2d.toml                 watch and steer it in the TUI (? for the keys)
  spall run paper/impact_2d --headless                  to the end with a progress bar (a bundled scene by name)
  spall run paper/impact_2d --set amr.max_levels=1 --set 'mesh.cells=[36,108]'
                                                        the uniform mesh of the paper's efficiency study
  spall run paper/expanding_ring --web 8080             the web page on http://127.0.0.1:8080/ as well
  spall run paper/impact_2d --headless --paused --web 8080
                                                        held at cycle 0 until a POST /api/command resume
  spall run paper/impact_2d --rerun run.rrd             a Rerun recording in out/impact_2d/run.rrd
  spall run paper/impact_2d --restart out/impact_2d/checkpoint_120.h5
                                                        continue a checkpoint, bit for bit
  mpirun -n 2 spall run paper/impact_2d --headless --threads 1
                                                        one hierarchy over 2 MPI ranks

Files go to --out (default out/<scene stem>): summary.json, history.csv, cells.csv, nodes.csv,
history_*.png, and as the scene asks fields_*.h5 + fields.xdmf, checkpoint_*.h5.
Exit status: 0 completed, 2 bad command line or scene (nothing run), 3 numerical failure
(the last good state written), 130 stopped by the user, 1 an output could not be written.
The keys, the web API and the Rerun entities: docs/workbench.md; every scene key: docs/scenes.md.";

const CHECK_EXAMPLES: &str = "Examples:
  spall check inputs/verify/sod.toml                    the scene as it resolves, units converted
  spall check paper/impact_2d --set amr.ratio=5         with an override, validated";

const BENCH_EXAMPLES: &str = "Examples:
  spall bench                                           grind time of the bundled cases, the AMR and workbench studies
  spall bench --cells 250000 --cycles 20 --repeat 3 --skip-amr --threads 1
  spall bench --ranks 1,2                               the distributed study (under mpirun)";

const INSPECT_EXAMPLES: &str = "Examples:
  spall inspect out/impact_2d/checkpoint_120.h5
  spall inspect out/impact_2d/fields_3.h5
  spall inspect out/impact_2d/run.rrd";

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scene.
    #[command(after_help = RUN_EXAMPLES)]
    Run(RunArgs),
    /// Validate a scene and print it resolved (overrides applied, units converted).
    #[command(after_help = CHECK_EXAMPLES)]
    Check {
        /// Scene file (or bundled scene name).
        scene: String,
        /// Override a scene value by its dotted path (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// List the bundled scenes.
    Scenes,
    /// Measure grind time (wall ns per cell update) on 1 and 2 threads.
    #[command(after_help = BENCH_EXAMPLES)]
    Bench(bench::BenchArgs),
    /// Vary scene keys, run every combination against a reference, and
    /// report each variant's cost and the error of its quantities of interest.
    #[command(after_help = study::STUDY_EXAMPLES)]
    Study(study::StudyArgs),
    /// Summarise a checkpoint, a field dump or a Rerun recording (time, cycle, levels, patches, fields).
    #[command(after_help = INSPECT_EXAMPLES)]
    Inspect {
        /// A checkpoint_<cycle>.h5 or fields_<n>.h5 file.
        file: PathBuf,
    },
}

fn inspect(file: &std::path::Path) -> ExitCode {
    let r = if file.extension().is_some_and(|e| e == "rrd") {
        spall_viz::record::describe_rrd(file)
    } else {
        spall_viz::h5::describe(file)
    };
    match r {
        Ok(text) => {
            // A closed stdout (`| head`) is not an error of the file.
            let _ = std::io::Write::write_all(&mut std::io::stdout().lock(), text.as_bytes());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(run::EXIT_INVALID)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => match ranks::Ranks::start() {
            Ok(ranks) => run::run(&args, &ranks),
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(run::EXIT_INVALID)
            }
        },
        Command::Check { scene, set } => run::check(&scene, &set),
        Command::Scenes => {
            scenes::print_list();
            ExitCode::SUCCESS
        }
        Command::Bench(args) => bench::bench(&args),
        Command::Study(args) => study::study(&args),
        Command::Inspect { file } => inspect(&file),
    }
}
