//! `apdl`: the scanner's one command line. Each subcommand is a thin adapter over a library.

mod commands;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "apdl", version, about = "Control software for the lidar's two-axis scanning mechanism")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Reproduce the paper's simulation study offline (or one run of it).
    Simulate(commands::simulate::Args),
    /// Print the fixed-time settling bounds T_r, T_s, T_c of a gain set.
    Bounds(commands::bounds::Args),
    /// Start the plant and the controller (separate processes) and watch them.
    Up(commands::up::Args),
    /// Run the plant process: the simulated scanner, paced in real time or in lockstep.
    Plant(commands::plant::Args),
    /// Run the controller process.
    Controller(commands::controller::Args),
    /// Benchmarks that print their figures.
    Bench(commands::bench::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => commands::simulate::run(a),
        Command::Bounds(a) => commands::bounds::run(a),
        Command::Up(a) => commands::up::run(a),
        Command::Plant(a) => commands::plant::run(a),
        Command::Controller(a) => commands::controller::run(a),
        Command::Bench(a) => commands::bench::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
