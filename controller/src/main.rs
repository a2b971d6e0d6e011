//! `controller`: the Footfall walking pattern generator's command line.

mod cli;
#[cfg(feature = "node")]
mod node;

use clap::{Parser, Subcommand, ValueEnum};
use footfall::settings::Backend;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "controller", version, about = "Footfall reactive walking pattern generator (Naveau et al. 2017)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum BackendArg {
    Clarabel,
    ClarabelSparse,
    ActiveSet,
}

impl From<BackendArg> for Backend {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Clarabel => Backend::Clarabel,
            BackendArg::ClarabelSparse => Backend::ClarabelSparse,
            BackendArg::ActiveSet => Backend::ActiveSet,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario offline as fast as possible and write CSV, JSON and plots.
    Simulate {
        /// Scenario file (TOML), e.g. config/scenarios/experiment_a.toml.
        scenario: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Walking pattern generator settings [default: $FOOTFALL_CONFIG, else the shipped
        /// config/hrp2.toml, built in]
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override the QP backend of the settings.
        #[arg(long, value_enum)]
        backend: Option<BackendArg>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Run the dynamic filter (Sec. IV) online with the multi-body model the config's `[robot] name`
        /// names (hrp2: config/robots/hrp2.urdf; talos: config/robots/talos_reduced.urdf): every NMPC iteration filters the plan over the next step and keeps the first 100 ms of the
        /// corrected CoM; `[filter] reinitialise_nmpc` in the config restarts the NMPC from it. Adds
        /// joints.csv, filter_zmp.csv, filter.png/.svg and a `filter` block in summary.json.
        #[arg(long)]
        filter: bool,
        /// Leave out the wall-clock solve times (`solve_us` empty in iterations.csv, null in
        /// summary.json): two runs then write byte-identical files.
        #[arg(long)]
        no_timing: bool,
    },
    /// Push-recovery sweep (paper Sec. V-B): largest survivable force per situation, direction and onset.
    PushSweep(cli::push_sweep::PushSweepArgs),
    /// Run the controller node on Zenoh (velocity commands, goals, obstacle maps in; state, footstep plans, diagnostics out).
    #[cfg(feature = "node")]
    Run(node::RunArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate { scenario, out, config, backend, quiet, filter, no_timing } => (|| {
            let (settings, _) = cli::load_settings(config.as_deref(), backend.map(Into::into))?;
            let scenario = cli::load_scenario(&scenario)?;
            let summary = cli::simulate::simulate(
                &settings,
                &scenario,
                &out,
                cli::simulate::SimulateOptions { progress: !quiet, filter, timing: !no_timing },
            )
            .map_err(|e| e.to_string())?;
            println!("{}", serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?);
            println!("wrote {}", out.display());
            Ok::<(), String>(())
        })(),
        Command::PushSweep(args) => cli::push_sweep::push_sweep(&args),
        #[cfg(feature = "node")]
        Command::Run(args) => node::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
