//! `apdl`: the scanner's one command line: parsing and dispatch. Each subcommand runs in
//! the crate of what it is (station, console, site, bench; the study and the core).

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
    Up(apdl_station::up::Args),
    /// Run the plant process: the simulated scanner, paced in real time or in lockstep.
    Plant(apdl_station::plant::Args),
    /// Run the controller process.
    Controller(apdl_station::controller::Args),
    /// Benchmarks that print their figures.
    Bench(apdl_bench::bench::Args),
    /// The station's EtherCAT servo drives: scan the segment.
    #[command(subcommand)]
    Drive(commands::drive::DriveCommand),
    /// An emulated two-axis CiA 402 drive on EtherCAT (a test fixture: the scanner's
    /// simulator behind two SubDevices on a network interface).
    DriveSim(commands::drive::SimArgs),
    /// Run the Zenoh bridge process.
    Bridge(apdl_station::bridge::BridgeArgs),
    /// Point the scanner: hold angles, or track a ship target (by position, or by MMSI
    /// from the AIS feed).
    Target(apdl_console::remote::TargetArgs),
    /// The ships of the site's AIS feed as a station sees them, nearest first.
    Ships(apdl_console::ships::ShipsArgs),
    /// Run the site's AIS node: NMEA 0183 AIS from UDP, TCP or a file, published on Zenoh.
    Ais(commands::ais::Args),
    /// Read or change the running controller's gains.
    Tune(apdl_console::remote::TuneArgs),
    /// Switch the mode: run, hold or estop.
    Mode(apdl_console::remote::ModeArgs),
    /// Print the station's status once.
    Status(apdl_console::remote::StatusArgs),
    /// Print telemetry as it arrives.
    Watch(apdl_console::remote::WatchArgs),
    /// Print the commands the station answered: when, who, what, and its answer.
    Journal(apdl_console::remote::JournalArgs),
    /// Record telemetry into an MCAP file (protobuf schema included; opens in Foxglove).
    Record(apdl_console::recording::RecordArgs),
    /// PNG plots of an MCAP recording.
    Plot(apdl_console::recording::PlotArgs),
    /// Run a Zenoh router that stations and clients meet at.
    Router(apdl_site::router::RouterArgs),
    /// Write and extend a secured site: certificates, passwords, access control.
    #[command(subcommand)]
    Site(apdl_site::SiteCommand),
    /// Serve the station's telemetry and status to Foxglove (WebSocket, protobuf).
    View(apdl_console::view::ViewArgs),
    /// Print shell completions.
    Completions(commands::docs::CompletionsArgs),
    /// Write man pages.
    Man(commands::docs::ManArgs),
}

/// Every numeric option takes negative values as they are typed (`--azimuth -10`,
/// `--k1 -1,2`), not only as `--azimuth=-10`.
fn numbers_may_be_negative(cmd: clap::Command) -> clap::Command {
    let float = clap::builder::ValueParser::from(clap::value_parser!(f64)).type_id();
    let pair = clap::builder::ValueParser::new(apdl_options::parse_pair).type_id();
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
    let command = commands::examples::attach(numbers_may_be_negative(Cli::command()));
    let matches = command.clone().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    // `RUST_LOG=debug apdl ...` shows what Zenoh does (a refused handshake, say); the
    // router logs what its access control denies as well.
    if matches!(cli.command, Command::Router(_)) {
        apdl_site::router::init_logging();
    } else {
        zenoh::try_init_log_from_env();
    }
    if let Some((name, sub)) = matches.subcommand()
        && matches!(name, "up" | "plant" | "controller" | "bridge")
        && let Err(e) = apdl_station::station_file::refuse_options_beside_file(sub)
    {
        eprintln!("error: {e:#}");
        return std::process::ExitCode::from(2);
    }
    // Commands that print and end; long-running ones keep Rust's default (a closed pipe is an error).
    if matches!(
        cli.command,
        Command::Status(_) | Command::Ships(_) | Command::Tune(_) | Command::Target(_) | Command::Mode(_) | Command::Bounds(_) | Command::Completions(_) | Command::Site(_)
    ) {
        apdl_runtime::process::default_sigpipe();
    }
    let result = match cli.command {
        Command::Simulate(a) => commands::simulate::run(a),
        Command::Bounds(a) => commands::bounds::run(a),
        Command::Up(a) => apdl_station::up::run(a),
        Command::Plant(a) => apdl_station::plant::run(a),
        Command::Controller(a) => apdl_station::controller::run(a),
        Command::Bench(a) => apdl_bench::bench::run(a),
        Command::Bridge(a) => apdl_station::bridge::bridge(a),
        Command::Drive(c) => commands::drive::drive(c),
        Command::DriveSim(a) => commands::drive::sim(a),
        Command::Target(a) => apdl_console::remote::target(a),
        Command::Ships(a) => apdl_console::ships::ships(a),
        Command::Ais(a) => commands::ais::ais(a),
        Command::Tune(a) => apdl_console::remote::tune(a),
        Command::Mode(a) => apdl_console::remote::mode(a),
        Command::Status(a) => apdl_console::remote::status(a),
        Command::Watch(a) => apdl_console::remote::watch(a),
        Command::Journal(a) => apdl_console::remote::journal(a),
        Command::Record(a) => apdl_console::recording::record(a),
        Command::Plot(a) => apdl_console::recording::plot(a),
        Command::View(a) => apdl_console::view::view(a),
        Command::Router(a) => apdl_site::router::router(a),
        Command::Site(c) => apdl_site::site(c),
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

    /// Every page has examples, and every example is a command the parser takes.
    #[test]
    fn every_command_has_examples_that_parse() {
        let cli = super::commands::examples::attach(super::numbers_may_be_negative(super::Cli::command()));
        let pages = super::commands::docs::pages(cli.clone());
        let examples = super::commands::examples::EXAMPLES;
        for (page, _) in &pages {
            assert!(examples.iter().any(|(p, e)| p == page && !e.is_empty()), "{page} has no examples");
        }
        for (page, list) in examples {
            assert!(pages.iter().any(|(p, _)| p == page), "examples for {page}, which is no command");
            for (_, example) in *list {
                let words: Vec<&str> = example.split_whitespace().take_while(|w| !matches!(*w, ">" | "|")).collect();
                if let Err(e) = cli.clone().try_get_matches_from(&words) {
                    panic!("{page}: `{example}` does not parse: {e}");
                }
            }
        }
    }

    /// Each option the station file replaces is a real option of a station's command.
    #[test]
    fn the_station_options_are_options() {
        let cli = super::Cli::command();
        for option in apdl_station::station_file::STATION_OPTIONS {
            let (id, flag) = (option.id, option.flag());
            let found = ["up", "plant", "controller", "bridge"]
                .iter()
                .filter_map(|c| cli.find_subcommand(c))
                .flat_map(|c| c.get_arguments())
                .any(|a| a.get_id().as_str() == id && a.get_long() == flag.strip_prefix("--"));
            assert!(found, "{flag} ({id}) is no option of up, plant, controller or bridge");
        }
    }
}
