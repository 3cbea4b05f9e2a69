//! The child processes of a campaign or a replay: this executable started again with other
//! arguments, each held by a guard that terminates it (SIGTERM, then SIGKILL after a grace
//! period) however the parent's run ends. A guard never leaves its child running, and a child
//! never outlives its parent: it is started with `PR_SET_PDEATHSIG` (SIGTERM when the parent
//! dies, also by SIGKILL) and watches its parent's PID in its loops
//! ([`transport::watch_parent`]), which covers a parent that died before the child started.

use std::os::unix::process::CommandExt as _;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::Exit;
use crate::transport;

/// A child `perch-sitl` process, terminated (SIGTERM, then SIGKILL after a grace period) when
/// dropped.
#[derive(Debug)]
pub struct ChildGuard {
    name: String,
    child: Option<Child>,
}

/// A child process that could not be started, or did not end as it should.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    /// It could not be started, waited for, or it failed.
    #[error("{0}")]
    Failed(String),
    /// A termination signal ended the wait.
    #[error("interrupted")]
    Interrupted,
}

impl Exit for ChildError {
    fn is_input(&self) -> bool {
        false
    }

    fn is_interrupt(&self) -> bool {
        matches!(self, ChildError::Interrupted)
    }
}

/// Grace period between SIGTERM and SIGKILL (s).
pub const CHILD_GRACE: Duration = Duration::from_secs(5);

impl ChildGuard {
    /// Spawns this executable with `args`.
    pub fn spawn(name: &str, args: &[String], stdout: Stdio) -> Result<Self, ChildError> {
        let exe = std::env::current_exe()
            .map_err(|e| ChildError::Failed(format!("cannot find own executable: {e}")))?;
        let parent = rustix::process::getpid();
        let mut command = Command::new(exe);
        command
            .args(args)
            .env(
                transport::PARENT_PID_ENV,
                rustix::process::Pid::as_raw(Some(parent)).to_string(),
            )
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(Stdio::inherit());
        #[allow(unsafe_code)] // `pre_exec` is unsafe: the closure runs between fork and exec.
        // SAFETY: the closure makes two system calls (prctl, getppid), both async-signal-safe,
        // allocates nothing and touches no lock.
        unsafe {
            command.pre_exec(move || {
                rustix::process::set_parent_process_death_signal(Some(
                    rustix::process::Signal::TERM,
                ))?;
                // the parent may have died before the prctl: then nobody would signal us
                if rustix::process::getppid() != Some(parent) {
                    return Err(std::io::Error::other("the parent died before exec"));
                }
                Ok(())
            });
        }
        let child = command
            .spawn()
            .map_err(|e| ChildError::Failed(format!("cannot start {name}: {e}")))?;
        Ok(Self {
            name: name.to_owned(),
            child: Some(child),
        })
    }

    /// The child's stdout, if piped.
    pub fn take_stdout(&mut self) -> Option<std::process::ChildStdout> {
        self.child.as_mut().and_then(|c| c.stdout.take())
    }

    /// True while it runs.
    pub fn running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// Waits for it to exit by itself (up to `timeout`); its exit status. A termination request
    /// ends the wait at once ([`ChildError::Interrupted`]; the guard still ends the child).
    pub fn wait(&mut self, timeout: Duration) -> Result<std::process::ExitStatus, ChildError> {
        let start = Instant::now();
        let Some(child) = self.child.as_mut() else {
            return Err(ChildError::Failed(format!("{} already reaped", self.name)));
        };
        loop {
            if let Some(status) = child
                .try_wait()
                .map_err(|e| ChildError::Failed(e.to_string()))?
            {
                self.child = None;
                return Ok(status);
            }
            if transport::shutdown_requested() {
                return Err(ChildError::Interrupted);
            }
            if start.elapsed() > timeout {
                return Err(ChildError::Failed(format!(
                    "{} did not finish within {:?}",
                    self.name, timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Sends SIGTERM without waiting (several children then end at once; [`Self::terminate`]
    /// still waits for each).
    pub fn signal_terminate(&mut self) {
        if let Some(child) = self.child.as_mut()
            && matches!(child.try_wait(), Ok(None))
        {
            transport::send_terminate(child.id());
        }
    }

    /// SIGTERM, wait up to the grace period, then SIGKILL; the exit status if it ended.
    pub fn terminate(&mut self) -> Option<std::process::ExitStatus> {
        let child = self.child.as_mut()?;
        if let Ok(Some(status)) = child.try_wait() {
            self.child = None;
            return Some(status);
        }
        transport::send_terminate(child.id());
        let start = Instant::now();
        while start.elapsed() < CHILD_GRACE {
            if let Ok(Some(status)) = child.try_wait() {
                self.child = None;
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        eprintln!("perch-sitl: {} ignored SIGTERM; killing it", self.name);
        let _ = child.kill();
        let status = child.wait().ok();
        self.child = None;
        status
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        self.terminate();
    }
}

/// `args` with `--service-prefix prefix` appended.
pub fn with_prefix(mut args: Vec<String>, prefix: &str) -> Vec<String> {
    args.push("--service-prefix".into());
    args.push(prefix.to_owned());
    args
}

/// A path as a command-line argument.
pub fn path_arg(p: &Path) -> String {
    p.display().to_string()
}
/// A `perch-sitl mirror --gcs URL` child under `prefix` when `gcs` is given (`--gcs` of a
/// campaign or a replay): it subscribes to the run's telemetry and decisions like a recorder.
pub fn spawn_mirror(gcs: Option<&str>, prefix: &str) -> Result<Option<ChildGuard>, ChildError> {
    gcs.map(|url| {
        ChildGuard::spawn(
            "mirror",
            &with_prefix(
                vec!["mirror".into(), "--gcs".into(), url.to_owned()],
                prefix,
            ),
            Stdio::null(),
        )
    })
    .transpose()
}
