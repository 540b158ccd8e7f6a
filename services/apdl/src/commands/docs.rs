//! `apdl completions SHELL` and `apdl man --out DIR`: shell completions and man pages,
//! made from the same command definitions as the parser.

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct CompletionsArgs {
    /// bash, zsh, fish, elvish or powershell. E.g. `apdl completions bash > ~/.local/share/bash-completion/completions/apdl`.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

pub fn completions(a: CompletionsArgs, mut cmd: clap::Command) -> anyhow::Result<()> {
    use std::io::Write;
    let mut script = Vec::new();
    clap_complete::generate(a.shell, &mut cmd, "apdl", &mut script);
    // `apdl completions bash | head` closes the pipe early: that is not an error.
    match std::io::stdout().write_all(&script) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

#[derive(Debug, clap::Args)]
pub struct ManArgs {
    /// Directory for `apdl.1` and one page per subcommand (`apdl-up.1`, ...).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn man(a: ManArgs, cmd: clap::Command) -> anyhow::Result<()> {
    std::fs::create_dir_all(&a.out)?;
    clap_mangen::generate_to(cmd, &a.out)?;
    let n = std::fs::read_dir(&a.out)?.filter(|e| e.as_ref().is_ok_and(|e| e.path().extension().is_some_and(|x| x == "1"))).count();
    eprintln!("wrote {n} man pages to {} (try `man -l {}/apdl.1`)", a.out.display(), a.out.display());
    Ok(())
}
