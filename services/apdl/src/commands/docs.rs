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

/// Every page's name (`apdl`, `apdl-target`, `apdl-site-init`, ...) with its command.
pub fn pages(cmd: clap::Command) -> Vec<(String, clap::Command)> {
    fn walk(cmd: &clap::Command, page: String, out: &mut Vec<(String, clap::Command)>) {
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            walk(sub, format!("{page}-{}", sub.get_name()), out);
        }
        out.push((page, cmd.clone()));
    }
    let mut cmd = cmd.disable_help_subcommand(true);
    cmd.build();
    let mut out = Vec::new();
    walk(&cmd, cmd.get_name().to_owned(), &mut out);
    out
}

pub fn man(a: ManArgs, cmd: clap::Command) -> anyhow::Result<()> {
    std::fs::create_dir_all(&a.out)?;
    for (page, c) in pages(cmd) {
        let path = a.out.join(format!("{page}.1"));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        super::examples::man_page(&c, &page, &mut f)?;
        std::io::Write::flush(&mut f)?;
    }
    let n = std::fs::read_dir(&a.out)?.filter(|e| e.as_ref().is_ok_and(|e| e.path().extension().is_some_and(|x| x == "1"))).count();
    eprintln!("wrote {n} man pages to {} (try `man -l {}/apdl.1`)", a.out.display(), a.out.display());
    Ok(())
}
