//! Examples for every command: shown after `--help` and as each man page's EXAMPLES. A
//! test parses every one with the real parser, so none goes stale.

/// (man page name, [(what it does, the command)]).
pub const EXAMPLES: &[(&str, &[(&str, &str)])] = &[
    ("apdl", &[
        ("Reproduce the paper's study, figures and all", "apdl simulate --scenario paper --out out/study"),
        ("Run a simulated station, then point it", "apdl up"),
        ("Follow a ship from the port's AIS feed", "apdl target --mmsi 211234560"),
    ]),
    ("apdl-simulate", &[
        ("The paper's study (Figures 4 to 8, summary.json)", "apdl simulate --scenario paper --out out/study"),
        ("The four controllers against the real drive's delay, lag and inertia", "apdl simulate --scenario compare --out out/compare"),
    ]),
    ("apdl-bounds", &[
        ("The settling bounds of the default gains", "apdl bounds"),
        ("... with a CiA 402 drive's one-period delay and a 1.5 ms torque loop", "apdl bounds --delay-periods 1 --torque-lag 1.5ms"),
    ]),
    ("apdl-up", &[
        ("A simulated station on this machine", "apdl up"),
        ("One whose ships are placed from its surveyed position", "apdl up --station-position 53.54,9.97,12"),
        ("A station described by its file", "apdl up --config deploy/station.toml"),
        ("Five seconds, then its figures and where each cycle's time went", "apdl up --for 5s --summary s.json"),
        ("The plant and the controller on CPU 1, the rest elsewhere (as the systemd units)", "apdl up --loop-cpu 1"),
    ]),
    ("apdl-plant", &[
        ("The simulated plant alone (apdl up starts it for you)", "apdl plant --unit apdl-1"),
        ("The plant alone over EtherCAT, its drives from a scan of the segment", "apdl plant --unit apdl-1 --driver ethercat --interface enp3s0"),
    ]),
    ("apdl-controller", &[("The controller alone (apdl up starts it for you)", "apdl controller --unit apdl-1")]),
    ("apdl-bridge", &[("The Zenoh bridge alone (apdl up starts it for you)", "apdl bridge --unit apdl-1 --endpoint tcp/0.0.0.0:7447")]),
    ("apdl-bench", &[("The hard loop's round trip against bare iceoryx2", "apdl bench link --for 10s")]),
    (
        "apdl-bench-link",
        &[
            ("Bare ping-pong then the pair, three times ten seconds, and where a cycle's time goes", "apdl bench link --for 10s"),
            ("The same with both sides' two processes on CPU 1 (the systemd units' placement)", "apdl bench link --for 10s --loop-cpu 1"),
            ("The same at 10 kHz, both sides spinning (each owns a core)", "apdl bench link --rate 10000 --wait spin --for 5s"),
        ],
    ),
    ("apdl-bench-api", &[("Setpoint round trips and telemetry delay through Zenoh", "apdl bench api --queries 1000")]),
    ("apdl-bench-site", &[("The same through a secured site's router (TLS)", "apdl bench site --queries 1000")]),
    ("apdl-bench-site-load", &[("Five minutes of gain reads through the router, 100 ESTOPs meanwhile", "apdl bench site-load --for 5m --estops 100")]),
    ("apdl-bench-ais", &[("The AIS decoder's lines a second", "apdl bench ais --lines 1000000")]),
    ("apdl-bench-soak", &[("Ten minutes of load, after a quiet minute", "apdl bench soak --for 10m")]),
    ("apdl-target", &[
        ("Hold an azimuth (counter-clockwise from east) and a pitch", "apdl target --azimuth 30deg --pitch 10deg"),
        ("Follow a ship from the AIS feed (see apdl ships)", "apdl target --mmsi 211234560"),
        ("... aiming 45 m above its waterline", "apdl target --mmsi 211234560 --aim-height 45"),
        ("A ship read off an AIS display, dead-reckoned", "apdl target --geo 53.55 9.99 40 --sog 12 --cog 75"),
    ]),
    ("apdl-ships", &[
        ("The ships the station sees, nearest first", "apdl ships"),
        ("Those within 20 km, as JSON", "apdl ships --within 20km --json"),
    ]),
    ("apdl-ais", &[
        ("Listen for the receiver's sentences on the usual port", "apdl ais --udp 0.0.0.0:10110"),
        ("Connect to a receiver's TCP server (AIS-catcher, a gateway)", "apdl ais --tcp 192.168.1.20:5631"),
        ("Replay a recorded feed in its own time", "apdl ais --file tests/data/ais/harbour.nmea --paced"),
        ("On a secured site", "apdl ais --udp 0.0.0.0:10110 --zenoh-config site/ais-node.json5"),
    ]),
    ("apdl-drive", &[("What is on the drives' cable", "apdl drive scan --interface enp3s0")]),
    ("apdl-drive-scan", &[
        ("List the SubDevices: identity, AL state, PDO mapping", "apdl drive scan --interface enp3s0"),
        ("As JSON, one SubDevice a line", "apdl drive scan --interface enp3s0 --json"),
    ]),
    ("apdl-drive-sim", &[
        ("Two emulated drives on one end of a veth pair", "apdl drive-sim --interface ecs0"),
        ("Moving a station file's mechanism", "apdl drive-sim --interface ecs0 --config station.toml"),
        ("The pitch drive faulting with overcurrent 3 s after both were enabled", "apdl drive-sim --interface ecs0 --fault pitch:0x2310 --fault-after 3"),
    ]),
    ("apdl-tune", &[("Print the active gains", "apdl tune get")]),
    ("apdl-tune-get", &[("Save the active gains to edit them", "apdl tune get > gains.toml")]),
    ("apdl-tune-set", &[
        ("Change one gain of the running controller", "apdl tune set --beta 8,8"),
        ("Apply a whole gain set", "apdl tune set --file gains.toml"),
    ]),
    ("apdl-tune-search", &[("Search RNFTTSM's gains offline", "apdl tune search --controller rnfttsm --iterations 20")]),
    ("apdl-mode", &[
        ("Stop every live station", "apdl mode estop --all"),
        ("Hold where it is; run again", "apdl mode hold"),
    ]),
    ("apdl-status", &[
        ("The station's state once", "apdl status"),
        ("Every live station", "apdl status --all"),
    ]),
    ("apdl-watch", &[("Ten telemetry samples", "apdl watch --count 10")]),
    ("apdl-journal", &[
        ("The last 20 commands answered", "apdl journal"),
        ("All it keeps, as JSON", "apdl journal --last 0 --json"),
    ]),
    ("apdl-record", &[("A minute of telemetry (and ships) for Foxglove", "apdl record --out run.mcap --for 60s")]),
    ("apdl-plot", &[("PNG plots of a recording", "apdl plot run.mcap --out plots")]),
    ("apdl-router", &[("The site's router", "apdl router --zenoh-config site/router.json5")]),
    ("apdl-site", &[("A secured site with one station and the AIS node", "apdl site init site --router-host gw.port.example --station apdl-1 --ais")]),
    ("apdl-site-init", &[
        ("A secured site with one station and the AIS node", "apdl site init site --router-host gw.port.example --station apdl-1 --ais"),
        ("Clients on port 7448 and stations on 7500", "apdl site init site --port 7448 --station-port 7500"),
    ]),
    ("apdl-site-add-station", &[("A second station", "apdl site add-station site apdl-2")]),
    ("apdl-site-add-ais", &[("The AIS node, to a site made without it", "apdl site add-ais site")]),
    ("apdl-site-add-user", &[("An operator", "apdl site add-user site alice --role operator")]),
    ("apdl-site-remove", &[("Take a user out", "apdl site remove site alice")]),
    ("apdl-site-passwd", &[("A new password for a user", "apdl site passwd site alice")]),
    ("apdl-site-revoke", &[("Revoke a stolen station file (its certificate and password); then restart the router", "apdl site revoke site station-apdl-1")]),
    ("apdl-view", &[("The station live in Foxglove, ships on the map", "apdl view")]),
    ("apdl-completions", &[("Bash completions", "apdl completions bash > ~/.local/share/bash-completion/completions/apdl")]),
    ("apdl-man", &[("These pages", "apdl man --out man")]),
];

/// The examples of `page` as text.
pub fn text(page: &str) -> Option<String> {
    let (_, examples) = EXAMPLES.iter().find(|(p, _)| *p == page)?;
    Some(examples.iter().map(|(what, cmd)| format!("  {what}:\n      {cmd}\n")).collect::<Vec<_>>().join("\n"))
}

/// `cmd` and its subcommands with their examples after `--help`.
pub fn attach(cmd: clap::Command) -> clap::Command {
    fn walk(cmd: clap::Command, page: String) -> clap::Command {
        let mut cmd = match text(&page) {
            Some(t) => cmd.after_help(format!("Examples:\n{t}")),
            None => cmd,
        };
        let names: Vec<String> = cmd.get_subcommands().map(|s| s.get_name().to_owned()).collect();
        for n in names {
            let sub_page = format!("{page}-{n}");
            cmd = cmd.mut_subcommand(n, |s| walk(s, sub_page));
        }
        cmd
    }
    walk(cmd, "apdl".to_owned())
}

/// A man page with an EXAMPLES section in place of clap_mangen's EXTRA.
pub fn man_page(cmd: &clap::Command, page: &str, w: &mut dyn std::io::Write) -> std::io::Result<()> {
    let man = clap_mangen::Man::new(cmd.clone().after_long_help(None::<&str>).after_help(None::<&str>));
    man.render_title(w)?;
    man.render_name_section(w)?;
    man.render_synopsis_section(w)?;
    man.render_description_section(w)?;
    if cmd.get_arguments().any(|a| !a.is_hide_set()) {
        man.render_options_section(w)?;
    }
    if cmd.get_subcommands().any(|s| !s.is_hide_set()) {
        man.render_subcommands_section(w)?;
    }
    if let Some((_, examples)) = EXAMPLES.iter().find(|(p, _)| *p == page) {
        writeln!(w, ".SH EXAMPLES")?;
        for (what, example) in *examples {
            // roff: a leading '.' or '\'' starts a request; `\` escapes.
            let esc = |s: &str| {
                let t = s.replace('\\', "\\e").replace('-', "\\-");
                if t.starts_with(['.', '\'']) { format!("\\&{t}") } else { t }
            };
            writeln!(w, ".TP\n{}\n.B {}", esc(what), esc(example))?;
        }
    }
    Ok(())
}
