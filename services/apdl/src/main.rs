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
    /// Run the Zenoh bridge process.
    Bridge(commands::remote::BridgeArgs),
    /// Point the scanner: hold angles, or track a ship target.
    Target(commands::remote::TargetArgs),
    /// Read or change the running controller's gains.
    Tune(commands::remote::TuneArgs),
    /// Switch the mode: run, hold or estop.
    Mode(commands::remote::ModeArgs),
    /// Print the station's status once.
    Status(commands::remote::StatusArgs),
    /// Print telemetry as it arrives.
    Watch(commands::remote::WatchArgs),
    /// Record telemetry into an MCAP file (protobuf schema included; opens in Foxglove).
    Record(commands::recording::RecordArgs),
    /// PNG plots of an MCAP recording.
    Plot(commands::recording::PlotArgs),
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
        Command::Bridge(a) => commands::remote::bridge(a),
        Command::Target(a) => commands::remote::target(a),
        Command::Tune(a) => commands::remote::tune(a),
        Command::Mode(a) => commands::remote::mode(a),
        Command::Status(a) => commands::remote::status(a),
        Command::Watch(a) => commands::remote::watch(a),
        Command::Record(a) => commands::recording::record(a),
        Command::Plot(a) => commands::recording::plot(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
