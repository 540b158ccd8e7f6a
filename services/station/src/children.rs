//! How `apdl up` keeps its processes running: each child has a policy, every exit is
//! reported with its time, a child that fails or hangs is restarted with back-off, and
//! every child dies with `apdl up`.

use std::collections::VecDeque;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant, SystemTime};

/// What an exit of this child means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Restart after any exit (controller, bridge).
    Always,
    /// A clean exit ends the station (the plant's `--for` ran out); a failure restarts.
    OnFailure,
}

/// First wait before a restart; doubled after each, up to [`MAX_BACKOFF`].
const FIRST_BACKOFF: Duration = Duration::from_millis(200);
const MAX_BACKOFF: Duration = Duration::from_secs(10);
/// A child that ran this long is healthy again: its back-off starts over.
const HEALTHY_AFTER: Duration = Duration::from_secs(30);
/// A first run that ends in failure sooner than this never started.
const FAILED_TO_START: Duration = Duration::from_secs(2);
/// More restarts than this within [`RESTART_WINDOW`] and the station gives up.
pub const MAX_RESTARTS: usize = 5;
const RESTART_WINDOW: Duration = Duration::from_secs(60);

/// When a child that exited is started again, decided from times alone (no clock read,
/// nothing printed), so that it is tested with the times it will meet.
#[derive(Debug, Clone)]
pub struct Restarts {
    policy: Policy,
    started: Instant,
    backoff: Duration,
    /// Restarts within the last [`RESTART_WINDOW`].
    recent: VecDeque<Instant>,
    due: Option<Instant>,
    pub count: u64,
}

/// What an exit means.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Start it again after this pause.
    RestartIn(Duration),
    /// A clean exit under [`Policy::OnFailure`].
    Finished,
    /// The first run failed at once (a port taken, a bad option): never half a station.
    FailedToStart,
    /// Too many restarts within [`RESTART_WINDOW`].
    GaveUp,
}

impl Restarts {
    pub fn new(policy: Policy, started: Instant) -> Self {
        Self { policy, started, backoff: FIRST_BACKOFF, recent: VecDeque::new(), due: None, count: 0 }
    }

    /// The child exited at `now`: `success` with status 0, `error_exit` with another
    /// code (not a signal).
    pub fn exited(&mut self, now: Instant, success: bool, error_exit: bool) -> Verdict {
        if self.policy == Policy::OnFailure && success {
            return Verdict::Finished;
        }
        let ran = now.duration_since(self.started);
        if self.count == 0 && error_exit && ran < FAILED_TO_START {
            return Verdict::FailedToStart;
        }
        if ran >= HEALTHY_AFTER {
            self.backoff = FIRST_BACKOFF;
        }
        while self.recent.front().is_some_and(|t| now.duration_since(*t) > RESTART_WINDOW) {
            self.recent.pop_front();
        }
        if self.recent.len() >= MAX_RESTARTS {
            return Verdict::GaveUp;
        }
        let pause = self.backoff;
        self.due = Some(now + pause);
        self.backoff = (self.backoff * 2).min(MAX_BACKOFF);
        Verdict::RestartIn(pause)
    }

    /// Whether a restart is due at `now`.
    pub fn is_due(&self, now: Instant) -> bool {
        self.due.is_some_and(|at| now >= at)
    }

    /// It was started again at `now`.
    pub fn restarted(&mut self, now: Instant) {
        self.due = None;
        self.recent.push_back(now);
        self.count += 1;
        self.started = now;
    }
}

/// Spawns a child that dies with this process, writing `input` to its standard input and
/// closing it (a spec is far smaller than a pipe's buffer, so this never blocks).
fn spawn(mut command: Command, input: Option<&str>) -> std::io::Result<Child> {
    apdl_runtime::process::die_with_parent(&mut command);
    if input.is_some() {
        command.stdin(std::process::Stdio::piped());
    }
    let mut child = command.spawn()?;
    if let (Some(text), Some(mut stdin)) = (input, child.stdin.take()) {
        use std::io::Write;
        if let Err(e) = stdin.write_all(text.as_bytes()) {
            let _ = child.kill();
            let _ = child.wait();
            return Err(e);
        }
    }
    Ok(child)
}

/// One supervised process.
#[derive(Debug)]
pub struct Supervised {
    pub name: &'static str,
    process: Option<Child>,
    pub restarts: Restarts,
}

/// What [`Supervised::poll`] saw.
#[derive(Debug)]
pub enum Event {
    Running,
    /// It exited and will be started again; the caller builds the command.
    Restart,
    /// A clean exit under [`Policy::OnFailure`].
    Finished(ExitStatus),
    /// Too many restarts: the station must stop.
    GaveUp(String),
}

/// Seconds since the epoch as `2026-12-14T01:30:00Z`, for event lines.
pub fn timestamp() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now()).to_string()
}

impl Supervised {
    /// Starts `command`; the child dies with `apdl up`, even a killed one.
    /// Starts `command`, handing it `input` on its standard input (its spec) if any.
    pub fn start(name: &'static str, policy: Policy, command: Command, input: Option<&str>) -> anyhow::Result<Self> {
        let process = spawn(command, input).map_err(|e| anyhow::anyhow!("starting the {name}: {e}"))?;
        Ok(Self { name, process: Some(process), restarts: Restarts::new(policy, Instant::now()) })
    }

    pub fn restart_count(&self) -> u64 {
        self.restarts.count
    }

    /// Reaps an exit (so no zombie stays), reports it on stderr, and says what is next.
    pub fn poll(&mut self, shutting_down: bool) -> anyhow::Result<Event> {
        if let Some(p) = self.process.as_mut()
            && let Some(status) = p.try_wait()?
        {
            self.process = None;
            if shutting_down {
                return Ok(Event::Finished(status));
            }
            let error_exit = status.code().is_some_and(|c| c != 0);
            match self.restarts.exited(Instant::now(), status.success(), error_exit) {
                Verdict::Finished => {
                    eprintln!("\n{} {} finished ({status})", timestamp(), self.name);
                    return Ok(Event::Finished(status));
                }
                Verdict::FailedToStart => {
                    let why = format!("the {} failed to start ({status})", self.name);
                    eprintln!("\n{} {why}", timestamp());
                    return Ok(Event::GaveUp(why));
                }
                Verdict::GaveUp => {
                    let why = format!("the {} exited ({status}) {} times within {} s", self.name, MAX_RESTARTS + 1, RESTART_WINDOW.as_secs());
                    eprintln!("\n{} {why}; giving up", timestamp());
                    return Ok(Event::GaveUp(why));
                }
                Verdict::RestartIn(pause) => {
                    eprintln!("\n{} {} exited ({status}); restarting in {:.1} s", timestamp(), self.name, pause.as_secs_f64());
                }
            }
        }
        Ok(if self.restarts.is_due(Instant::now()) && !shutting_down { Event::Restart } else { Event::Running })
    }

    /// Starts the child again with `command` (after [`Event::Restart`]).
    pub fn restart(&mut self, command: Command, input: Option<&str>) -> anyhow::Result<()> {
        self.restarts.restarted(Instant::now());
        let p = spawn(command, input).map_err(|e| anyhow::anyhow!("restarting the {}: {e}", self.name))?;
        eprintln!("{} {} restarted (pid {}, restart {})", timestamp(), self.name, p.id(), self.restarts.count);
        self.process = Some(p);
        Ok(())
    }

    /// Whether the process is there (not exited, not waiting for its restart).
    pub fn is_running(&self) -> bool {
        self.process.is_some()
    }

    /// A child that made no progress for `for_s`: SIGKILL through its handle (a stopped
    /// process takes no SIGTERM); [`Self::poll`] then sees the exit and restarts it.
    pub fn kill_hung(&mut self, for_s: f64) {
        if let Some(p) = self.process.as_mut() {
            eprintln!("\n{} {} made no progress for {for_s:.1} s (hung); killing it", timestamp(), self.name);
            let _ = p.kill();
        }
    }

    /// SIGTERM, then waits for the exit.
    pub fn stop(&mut self) -> Option<ExitStatus> {
        let p = self.process.as_mut()?;
        if matches!(p.try_wait(), Ok(None)) {
            apdl_runtime::process::terminate(p.id());
        }
        let status = p.wait().ok();
        self.process = None;
        status
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Watches one child's progress: hung once nothing came for `after` since its last sign of
/// life. Armed by the first sign after a (re)start, so a slow start is not a hang.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    after: Duration,
    last: Option<Instant>,
}

impl Progress {
    pub fn new(after: Duration) -> Self {
        Self { after, last: None }
    }

    pub fn seen(&mut self, now: Instant) {
        self.last = Some(now);
    }

    /// After a (re)start, or while the child is not running.
    pub fn disarm(&mut self) {
        self.last = None;
    }

    pub fn is_armed(&self) -> bool {
        self.last.is_some()
    }

    pub fn hung(&self, now: Instant) -> bool {
        self.last.is_some_and(|t| now.duration_since(t) >= self.after)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: fn(u64) -> Duration = Duration::from_secs;
    const MS: fn(u64) -> Duration = Duration::from_millis;

    #[test]
    fn back_off_doubles_to_its_cap_and_starts_over_once_healthy() {
        let t0 = Instant::now();
        let mut r = Restarts::new(Policy::Always, t0);
        let mut now = t0 + S(5);
        let mut pauses = Vec::new();
        // 29 s of running between exits: never healthy, never 5 restarts in a minute.
        for _ in 0..8 {
            let Verdict::RestartIn(p) = r.exited(now, false, true) else { panic!("no restart") };
            pauses.push(p.as_millis());
            assert!(!r.is_due(now + p - MS(1)) && r.is_due(now + p));
            r.restarted(now + p);
            now += p + S(29);
        }
        assert_eq!(pauses, [200, 400, 800, 1600, 3200, 6400, 10_000, 10_000]);
        // A run of 30 s is healthy: the next pause is the first again.
        assert_eq!(r.exited(now + S(1), false, true), Verdict::RestartIn(MS(200)));
    }

    #[test]
    fn more_than_five_restarts_in_a_minute_gives_up() {
        let t0 = Instant::now();
        let mut r = Restarts::new(Policy::Always, t0);
        let mut now = t0 + S(3);
        for _ in 0..MAX_RESTARTS {
            let Verdict::RestartIn(p) = r.exited(now, false, false) else { panic!("gave up early") };
            now += p;
            r.restarted(now);
            now += S(1);
        }
        assert_eq!(r.exited(now, false, false), Verdict::GaveUp);
        assert_eq!(r.count, MAX_RESTARTS as u64);
    }

    #[test]
    fn a_first_run_that_fails_at_once_never_started() {
        let t0 = Instant::now();
        assert_eq!(Restarts::new(Policy::Always, t0).exited(t0 + MS(300), false, true), Verdict::FailedToStart);
        // Killed by a signal (no exit code), or failing later: restarted.
        assert_eq!(Restarts::new(Policy::Always, t0).exited(t0 + MS(300), false, false), Verdict::RestartIn(MS(200)));
        assert_eq!(Restarts::new(Policy::Always, t0).exited(t0 + S(3), false, true), Verdict::RestartIn(MS(200)));
    }

    #[test]
    fn a_clean_exit_ends_an_on_failure_child_and_restarts_an_always_one() {
        let t0 = Instant::now();
        assert_eq!(Restarts::new(Policy::OnFailure, t0).exited(t0 + S(10), true, false), Verdict::Finished);
        assert_eq!(Restarts::new(Policy::Always, t0).exited(t0 + S(10), true, false), Verdict::RestartIn(MS(200)));
    }

    #[test]
    fn progress_is_hung_only_when_armed_and_silent_long_enough() {
        let t0 = Instant::now();
        let mut p = Progress::new(Duration::from_secs(2));
        assert!(!p.hung(t0 + Duration::from_secs(100)), "not armed before the first sign of life");
        p.seen(t0);
        assert!(!p.hung(t0 + Duration::from_millis(1999)));
        assert!(p.hung(t0 + Duration::from_secs(2)));
        p.seen(t0 + Duration::from_secs(2));
        assert!(!p.hung(t0 + Duration::from_secs(3)));
        p.disarm();
        assert!(!p.hung(t0 + Duration::from_secs(100)));
    }
}
