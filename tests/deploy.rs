//! The systemd units in deploy/systemd pass `systemd-analyze verify`, and every command
//! line they run is one `apdl` accepts.

use std::path::Path;
use std::process::Command;

fn units() -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/systemd");
    let mut v: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "service" || e == "target")).collect();
    v.sort();
    v
}

#[test]
fn the_units_pass_systemd_analyze_verify() {
    if Command::new("systemd-analyze").arg("--version").output().is_err() {
        eprintln!("SKIPPED: systemd-analyze is not on this machine, so the units in deploy/systemd were not verified");
        return;
    }
    // Templates as instances of a station `a`, running this build of apdl.
    let dir = std::env::temp_dir().join(format!("apdl-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut paths = Vec::new();
    for u in units() {
        let name = u.file_name().unwrap().to_str().unwrap().replace("@.", "@a.");
        let text = std::fs::read_to_string(&u).unwrap().replace("/usr/local/bin/apdl", env!("CARGO_BIN_EXE_apdl"));
        std::fs::write(dir.join(&name), text).unwrap();
        paths.push(dir.join(name));
    }
    assert_eq!(paths.len(), 5, "router, plant, controller, bridge and the station target");
    // The router's address filter, as the drop-in it is installed as.
    let allow = dir.join("apdl-router.service.d");
    std::fs::create_dir_all(&allow).unwrap();
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/systemd/router-allow/allow.conf"), allow.join("allow.conf")).unwrap();
    let out = Command::new("systemd-analyze").arg("verify").args(&paths).output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    // systemd-analyze exits 0 on unknown keys and bad values, so what it says is the verdict.
    let about_ours: Vec<&str> = said.lines().filter(|l| l.contains("apdl-")).collect();
    assert!(out.status.success() && about_ours.is_empty(), "systemd-analyze verify:\n{said}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_exec_start_is_a_command_apdl_accepts() {
    let mut seen = 0;
    // The units, and the drop-ins that change a unit's command (the 10 kHz station's).
    let drop_ins = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/systemd/10khz")).unwrap().map(|e| e.unwrap().path());
    for u in units().into_iter().chain(drop_ins) {
        for line in std::fs::read_to_string(&u).unwrap().lines() {
            let Some(cmd) = line.strip_prefix("ExecStart=/usr/local/bin/apdl ") else { continue };
            // Clap reads the words in order, so an unknown option fails before --help.
            let words: Vec<String> = cmd.split_whitespace().map(|w| w.replace("%i", "a")).collect();
            let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(&words).arg("--help").output().unwrap();
            assert!(out.status.success(), "{}: `apdl {cmd}`: {}", u.display(), String::from_utf8_lossy(&out.stderr));
            seen += 1;
        }
    }
    assert_eq!(seen, 6);
}

/// deploy/nftables/apdl-router.nft, loaded in a network namespace of its own (so the host is
/// untouched): a 17th connection at once from one address is refused, and a listener on
/// a port it does not name is not limited.
#[test]
fn the_routers_nftables_rules_cap_connections_per_address() {
    let root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let tools = ["nft", "ip", "python3"].iter().all(|t| Command::new(t).arg("--version").output().is_ok_and(|o| o.status.success()) || Command::new(t).arg("-V").output().is_ok_and(|o| o.status.success()));
    if !root || !tools {
        eprintln!("SKIPPED: the nftables test needs root, nft, ip and python3 (root: {root}, tools: {tools})");
        return;
    }
    let ns = format!("apdlnft{}", std::process::id() % 10000);
    let _ = Command::new("ip").args(["netns", "del", &ns]).status();
    if !Command::new("ip").args(["netns", "add", &ns]).status().is_ok_and(|s| s.success()) {
        eprintln!("SKIPPED: no network namespace could be made for the nftables test");
        return;
    }
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/nftables/apdl-router.nft");
    let rules = std::fs::read_to_string(file).unwrap();
    assert!(rules.contains("define apdl_router_ports = { 7448, 7449 }"), "the ports are the site's defaults");
    let path = std::env::temp_dir().join(format!("{ns}.nft"));
    std::fs::write(&path, &rules).unwrap();
    let exec = |args: &[&str]| Command::new("ip").args(["netns", "exec", &ns]).args(args).output().unwrap();
    let up = exec(&["ip", "link", "set", "lo", "up"]);
    let load = exec(&["nft", "-f", path.to_str().unwrap()]);
    // How many of 30 connections held at once a listener on `port` gets, from 127.0.0.1.
    let count = |port: u16| {
        let script = format!(
            "import socket\nl=socket.socket(); l.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1); l.bind(('127.0.0.1',{port})); l.listen(64)\nn=0; held=[]\nfor i in range(30):\n    c=socket.socket(); c.settimeout(2)\n    try:\n        c.connect(('127.0.0.1',{port})); held.append(c); n+=1\n    except OSError: pass\nprint(n)"
        );
        let out = exec(&["python3", "-c", &script]);
        String::from_utf8_lossy(&out.stdout).trim().parse::<u32>().unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)))
    };
    let (router, other) = (count(7448), count(7450));
    let _ = Command::new("ip").args(["netns", "del", &ns]).status();
    let _ = std::fs::remove_file(&path);
    assert!(up.status.success() && load.status.success(), "nft -f: {}", String::from_utf8_lossy(&load.stderr));
    assert_eq!((router, other), (16, 30), "connections held at once from one address: router's port, another port");
}
