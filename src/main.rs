//! The echoslam application: simulate a robot in a meshed world, render radar and sonar echoes, run the
//! SLAM core, evaluate against ground truth and write reports. Each subcommand lives in `commands/`.

mod batslam_mat;
mod commands;
mod evaluation;
mod frame_feed;
mod output;
mod run_echoes;
mod run_file;
mod timeline;
mod validation;
#[cfg(feature = "rerun")]
mod viz;
mod report;
mod ros_bag;

use clap::{Parser, Subcommand};

/// mimalloc instead of the system allocator: a run allocates and frees many short-lived buffers (paths,
/// interactions, echoes); the default job takes ≈ 2 % less wall time with it, with byte-identical output.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Echo-based SLAM without hardware.
#[derive(Parser)]
#[command(name = "echoslam", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate, run SLAM with every configured front-end, evaluate and write a results folder.
    Run(commands::run::RunArgs),
    /// Simulate a scenario and record a dataset.
    Simulate(commands::simulate::SimulateArgs),
    /// Run the SLAM core on a recorded dataset (ours, or a real robot's converted to our format).
    Slam(commands::slam::SlamArgs),
    /// Render the echoes of one sensor at one pose: paths.csv, waveforms (.npy, .wav) and a spectrogram.
    Echo(commands::echo::EchoArgs),
    /// Re-apply an odometry drift model to a recorded dataset without re-simulating.
    Drift(commands::drift::DriftArgs),
    /// Converts datasets to and from other tools' formats (BatSLAM 2.0 .mat).
    Convert(commands::convert::ConvertArgs),
    /// Studies: SLAM error against odometry drift, or against antenna pattern.
    #[command(subcommand)]
    Sweep(commands::sweep::SweepCommand),
    /// Benchmarks: SLAM over many worlds, seeds and front-ends, with a train / test split; long runs.
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
    /// The bundled worlds.
    #[command(subcommand)]
    Worlds(commands::worlds::WorldsCommand),
    /// The bundled robots.
    #[command(subcommand)]
    Robots(commands::robots::RobotsCommand),
    /// Scenario parameters.
    Config(commands::config::ConfigArgs),
    /// Physics checks against closed forms and pyroomacoustics, as one table.
    Validate(commands::validate::ValidateArgs),
}

fn main() -> std::process::ExitCode {
    // A closed pipe (`echoslam worlds list | head`) should end the process like any Unix tool, not
    // panic inside println!.
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to its default before any thread starts has no
    // preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        None => commands::run::run(commands::run::RunArgs::default()),
        Some(Command::Run(args)) => commands::run::run(args),
        Some(Command::Simulate(args)) => commands::simulate::run(args),
        Some(Command::Slam(args)) => commands::slam::run(args),
        Some(Command::Echo(args)) => commands::echo::run(args),
        Some(Command::Drift(args)) => commands::drift::run(args),
        Some(Command::Convert(args)) => commands::convert::run(args),
        Some(Command::Sweep(cmd)) => commands::sweep::run(cmd),
        Some(Command::Bench(cmd)) => commands::bench::run(cmd),
        Some(Command::Worlds(cmd)) => commands::worlds::run(cmd),
        Some(Command::Robots(cmd)) => commands::robots::run(cmd),
        Some(Command::Config(args)) => commands::config::run(args),
        Some(Command::Validate(args)) => commands::validate::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
