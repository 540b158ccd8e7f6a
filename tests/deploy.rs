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
