//! `atoc train`'s actor supervision: an actor process that exits while training goes on is started
//! again after an exponential back-off, as RLlib restarts failed env runners. The back-off doubles
//! with every exit that follows a short run and starts over once an actor has run for a stable
//! period, so a crash loop costs little CPU and a rare crash is repaired at once.

use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, ensure};

/// How actors are restarted (the `--restart-*` options of `atoc train`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestartPolicy {
    /// Wait before the first restart after a stable run.
    pub initial: Duration,
    /// Longest wait: the doubling stops here.
    pub max: Duration,
    /// A run at least this long counts as stable: the next exit waits `initial` again.
    pub reset_after: Duration,
}

impl RestartPolicy {
    /// Refuses a policy whose waits are not positive or do not grow (`initial ≤ max`).
    pub fn new(initial_s: f64, max_s: f64, reset_after_s: f64) -> Result<Self> {
        for (name, v) in [
            ("--restart-backoff", initial_s),
            ("--restart-backoff-max", max_s),
            ("--restart-reset-after", reset_after_s),
        ] {
            ensure!(
                v.is_finite() && (0.01..=3600.0).contains(&v),
                "{name} = {v} is invalid: must be in 0.01..=3600 seconds"
            );
        }
        ensure!(
            initial_s <= max_s,
            "--restart-backoff = {initial_s} is larger than --restart-backoff-max = {max_s}"
        );
        Ok(Self {
            initial: Duration::from_secs_f64(initial_s),
            max: Duration::from_secs_f64(max_s),
            reset_after: Duration::from_secs_f64(reset_after_s),
        })
    }
}

/// The back-off state of one supervised process: how many exits in a row came after short runs.
#[derive(Debug, Clone, Default)]
pub struct Backoff {
    short_runs: u32,
}

impl Backoff {
    /// The wait before restarting a process that exited after running for `ran`.
    pub fn after_exit(&mut self, policy: &RestartPolicy, ran: Duration) -> Duration {
        if ran >= policy.reset_after {
            self.short_runs = 0;
        }
        // 2^16 × any allowed initial wait is past any allowed maximum: the shift cannot overflow.
        let factor = 1u32 << self.short_runs.min(16);
        self.short_runs = self.short_runs.saturating_add(1);
        policy.initial.saturating_mul(factor).min(policy.max)
    }
}

/// One actor process under supervision: how to start it, and the one now running (if any).
pub struct Supervised {
    pub id: String,
    exe: PathBuf,
    args: Vec<String>,
    log: PathBuf,
    child: Option<Child>,
    started: Instant,
    restart_at: Option<Instant>,
    backoff: Backoff,
    /// Restarts so far.
    pub restarts: u32,
}

/// What [`Supervised::poll`] saw happen.
#[derive(Debug)]
pub enum Event {
    /// The process exited; it will be started again after `delay`.
    Exited {
        status: ExitStatus,
        ran: Duration,
        delay: Duration,
    },
    /// The process was started again (`restarts` times so far), as `pid`.
    Restarted { restarts: u32, pid: u32 },
}

impl Supervised {
    /// Starts `exe args`, its output appended to `log` (a restart keeps what the last run wrote).
    pub fn start(id: String, exe: &Path, args: Vec<String>, log: PathBuf) -> Result<Self> {
        let child = spawn_appending(exe, &args, &log)?;
        Ok(Self {
            id,
            exe: exe.to_path_buf(),
            args,
            log,
            child: Some(child),
            started: Instant::now(),
            restart_at: None,
            backoff: Backoff::default(),
            restarts: 0,
        })
    }

    /// Notices an exit (and schedules the restart) or makes a restart that is due.
    pub fn poll(&mut self, policy: &RestartPolicy) -> Result<Option<Event>> {
        if let Some(child) = &mut self.child {
            let Some(status) = child.try_wait()? else {
                return Ok(None);
            };
            self.child = None;
            let ran = self.started.elapsed();
            let delay = self.backoff.after_exit(policy, ran);
            self.restart_at = Some(Instant::now() + delay);
            return Ok(Some(Event::Exited { status, ran, delay }));
        }
        match self.restart_at {
            Some(t) if Instant::now() >= t => {
                let child = spawn_appending(&self.exe, &self.args, &self.log)?;
                let pid = child.id();
                self.child = Some(child);
                self.started = Instant::now();
                self.restart_at = None;
                self.restarts += 1;
                Ok(Some(Event::Restarted {
                    restarts: self.restarts,
                    pid,
                }))
            }
            _ => Ok(None),
        }
    }

    /// The running process, if one is running (none while a restart waits).
    pub fn child(&mut self) -> Option<&mut Child> {
        self.child.as_mut()
    }
}

/// Starts `exe args` with its output appended to `log`.
pub(crate) fn spawn_appending(exe: &Path, args: &[String], log: &Path) -> Result<Child> {
    let out = OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("opening {}", log.display()))?;
    spawn_into(exe, args, out)
}

/// Starts `exe args` with no stdin and both stdout and stderr going to `out`.
fn spawn_into(exe: &Path, args: &[String], out: File) -> Result<Child> {
    Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(out.try_clone()?)
        .stderr(out)
        .spawn()
        .with_context(|| format!("starting {} {}", exe.display(), args.join(" ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy() -> RestartPolicy {
        RestartPolicy::new(0.5, 4.0, 30.0).unwrap()
    }

    #[test]
    fn backoff_doubles_after_short_runs_up_to_the_maximum_and_resets_after_a_stable_run() {
        let p = policy();
        let mut b = Backoff::default();
        let short = Duration::from_secs(1);
        let waits: Vec<f64> = (0..6)
            .map(|_| b.after_exit(&p, short).as_secs_f64())
            .collect();
        assert_eq!(waits, [0.5, 1.0, 2.0, 4.0, 4.0, 4.0]);
        assert_eq!(b.after_exit(&p, Duration::from_secs(30)).as_secs_f64(), 0.5);
        assert_eq!(b.after_exit(&p, short).as_secs_f64(), 1.0);
    }

    #[test]
    fn backoff_stays_bounded_after_very_many_exits() {
        let p = policy();
        let mut b = Backoff::default();
        for _ in 0..100_000 {
            assert!(b.after_exit(&p, Duration::ZERO) <= p.max);
        }
    }

    #[test]
    fn bad_policies_are_refused_with_the_option_named() {
        let e = RestartPolicy::new(0.0, 1.0, 1.0).unwrap_err().to_string();
        assert!(e.contains("--restart-backoff = 0"), "{e}");
        let e = RestartPolicy::new(2.0, 1.0, 1.0).unwrap_err().to_string();
        assert!(e.contains("--restart-backoff-max = 1"), "{e}");
        let e = RestartPolicy::new(1.0, 1.0, f64::NAN)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--restart-reset-after = NaN"), "{e}");
    }

    #[test]
    fn an_exited_process_is_started_again_after_its_backoff() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("p.log");
        let p = RestartPolicy::new(0.05, 0.05, 60.0).unwrap();
        let sh = Path::new("/bin/sh");
        let args = vec!["-c".to_string(), "echo ran; exit 3".to_string()];
        let mut s = Supervised::start("p".into(), sh, args, log.clone()).unwrap();
        let mut exits = Vec::new();
        let t = Instant::now();
        while s.restarts < 2 {
            assert!(
                t.elapsed() < Duration::from_secs(20),
                "no restart: {exits:?}"
            );
            if let Some(Event::Exited { status, .. }) = s.poll(&p).unwrap() {
                exits.push(status.code());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(
            exits.len() >= 2 && exits.iter().all(|c| *c == Some(3)),
            "{exits:?}"
        );
        // Appended, not truncated: every run's output is kept.
        while s.child().is_some_and(|c| c.try_wait().unwrap().is_none()) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let text = std::fs::read_to_string(&log).unwrap();
        assert_eq!(text.matches("ran").count(), 3, "{text}");
    }
}
