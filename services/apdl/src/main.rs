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
    /// Print the commands the station answered: when, who, what, and its answer.
    Journal(commands::remote::JournalArgs),
    /// Record telemetry into an MCAP file (protobuf schema included; opens in Foxglove).
    Record(commands::recording::RecordArgs),
    /// PNG plots of an MCAP recording.
    Plot(commands::recording::PlotArgs),
    /// Run a Zenoh router that stations and clients meet at.
    Router(commands::router::RouterArgs),
    /// Write and extend a secured site: certificates, passwords, access control.
    #[command(subcommand)]
    Site(commands::site::SiteCommand),
    /// Serve the station's telemetry and status to Foxglove (WebSocket, protobuf).
    View(commands::view::ViewArgs),
    /// Print shell completions.
    Completions(commands::docs::CompletionsArgs),
    /// Write man pages.
    Man(commands::docs::ManArgs),
}

/// Every numeric option takes negative values as they are typed (`--azimuth -10`,
/// `--k1 -1,2`), not only as `--azimuth=-10`.
fn numbers_may_be_negative(cmd: clap::Command) -> clap::Command {
    let float = clap::builder::ValueParser::from(clap::value_parser!(f64)).type_id();
    let pair = clap::builder::ValueParser::new(commands::parse_pair).type_id();
    cmd.mut_args(|a| {
        let id = a.get_value_parser().type_id();
        if id == float {
            a.allow_negative_numbers(true)
        } else if id == pair {
            a.allow_hyphen_values(true)
        } else {
            a
        }
    })
    .mut_subcommands(numbers_may_be_negative)
}

fn main() -> std::process::ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    // `RUST_LOG=debug apdl ...` shows what Zenoh does (a refused handshake, say).
    zenoh::try_init_log_from_env();
    let command = numbers_may_be_negative(Cli::command());
    let matches = command.clone().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Some((name, sub)) = matches.subcommand()
        && matches!(name, "up" | "plant" | "controller" | "bridge")
        && let Err(e) = commands::station_file::refuse_options_beside_file(sub)
    {
        eprintln!("error: {e:#}");
        return std::process::ExitCode::from(2);
    }
    // Commands that print and end; long-running ones keep Rust's default (a closed pipe is an error).
    if matches!(
        cli.command,
        Command::Status(_) | Command::Tune(_) | Command::Target(_) | Command::Mode(_) | Command::Bounds(_) | Command::Completions(_) | Command::Site(_)
    ) {
        apdl_runtime::process::default_sigpipe();
    }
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
        Command::Journal(a) => commands::remote::journal(a),
        Command::Record(a) => commands::recording::record(a),
        Command::Plot(a) => commands::recording::plot(a),
        Command::View(a) => commands::view::view(a),
        Command::Router(a) => commands::router::router(a),
        Command::Site(c) => commands::site::site(c),
        Command::Completions(a) => commands::docs::completions(a, command),
        Command::Man(a) => commands::docs::man(a, command),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Each option the station file replaces is a real option of a station's command.
    #[test]
    fn the_station_options_are_options() {
        let cli = super::Cli::command();
        for (id, flag, _) in super::commands::station_file::STATION_OPTIONS {
            let found = ["up", "plant", "controller", "bridge"]
                .iter()
                .filter_map(|c| cli.find_subcommand(c))
                .flat_map(|c| c.get_arguments())
                .any(|a| a.get_id().as_str() == *id && a.get_long() == flag.strip_prefix("--"));
            assert!(found, "{flag} ({id}) is no option of up, plant, controller or bridge");
        }
    }
}
