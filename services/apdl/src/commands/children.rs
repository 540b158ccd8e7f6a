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

/// One supervised process.
#[derive(Debug)]
pub struct Supervised {
    pub name: &'static str,
    policy: Policy,
    process: Option<Child>,
    started: Instant,
    restart_at: Option<Instant>,
    backoff: Duration,
    restarts: VecDeque<Instant>,
    pub restart_count: u64,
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
    pub fn start(name: &'static str, policy: Policy, mut command: Command) -> anyhow::Result<Self> {
        apdl_runtime::process::die_with_parent(&mut command);
        let process = command.spawn().map_err(|e| anyhow::anyhow!("starting the {name}: {e}"))?;
        Ok(Self { name, policy, process: Some(process), started: Instant::now(), restart_at: None, backoff: FIRST_BACKOFF, restarts: VecDeque::new(), restart_count: 0 })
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
            if self.policy == Policy::OnFailure && status.success() {
                eprintln!("\n{} {} finished ({status})", timestamp(), self.name);
                return Ok(Event::Finished(status));
            }
            let now = Instant::now();
            // Never half a station: a child that fails as the station starts (a port
            // taken, a bad option) stops it at once, with the reason.
            let error_exit = status.code().is_some_and(|c| c != 0);
            if self.restart_count == 0 && error_exit && now.duration_since(self.started) < FAILED_TO_START {
                let why = format!("the {} failed to start ({status})", self.name);
                eprintln!("\n{} {why}", timestamp());
                return Ok(Event::GaveUp(why));
            }
            if now.duration_since(self.started) >= HEALTHY_AFTER {
                self.backoff = FIRST_BACKOFF;
            }
            while self.restarts.front().is_some_and(|t| now.duration_since(*t) > RESTART_WINDOW) {
                self.restarts.pop_front();
            }
            if self.restarts.len() >= MAX_RESTARTS {
                let why = format!("the {} exited ({status}) {} times within {} s", self.name, MAX_RESTARTS + 1, RESTART_WINDOW.as_secs());
                eprintln!("\n{} {why}; giving up", timestamp());
                return Ok(Event::GaveUp(why));
            }
            eprintln!("\n{} {} exited ({status}); restarting in {:.1} s", timestamp(), self.name, self.backoff.as_secs_f64());
            self.restart_at = Some(now + self.backoff);
            self.backoff = (self.backoff * 2).min(MAX_BACKOFF);
        }
        Ok(match self.restart_at {
            Some(at) if Instant::now() >= at && !shutting_down => Event::Restart,
            _ => Event::Running,
        })
    }

    /// Starts the child again with `command` (after [`Event::Restart`]).
    pub fn restart(&mut self, mut command: Command) -> anyhow::Result<()> {
        let now = Instant::now();
        self.restart_at = None;
        self.restarts.push_back(now);
        self.restart_count += 1;
        self.started = now;
        apdl_runtime::process::die_with_parent(&mut command);
        let p = command.spawn().map_err(|e| anyhow::anyhow!("restarting the {}: {e}", self.name))?;
        eprintln!("{} {} restarted (pid {}, restart {})", timestamp(), self.name, p.id(), self.restart_count);
        self.process = Some(p);
        Ok(())
    }

    /// Whether the process is there (not exited, not waiting for its restart).
    pub fn is_running(&self) -> bool {
        self.process.is_some()
    }

    /// A child that made no progress for `for_s`: SIGKILL (a stopped process takes no
    /// SIGTERM); [`Self::poll`] then sees the exit and restarts it.
    pub fn kill_hung(&mut self, for_s: f64) {
        if let Some(p) = self.process.as_ref() {
            eprintln!("\n{} {} made no progress for {for_s:.1} s (hung); killing it", timestamp(), self.name);
            apdl_runtime::process::kill(p.id());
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
