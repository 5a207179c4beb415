//! Child processes with a deadline and their peak memory.
//!
//! std's `Child::wait` gives neither a timeout nor the child's resource usage, so the child is
//! reaped with `wait4(2)`, which returns its `rusage` (peak resident set in KiB on Linux) and is
//! polled with `WNOHANG` until the deadline. On timeout the child's process group is killed, so a
//! method's own children (COLMAP's threads are threads, but a Python adapter is a process) go too,
//! and a child dies with bench (`PR_SET_PDEATHSIG`), so an interrupted run leaves nothing behind.

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How a child ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Exit {
    /// Exit code.
    Code(i32),
    /// Killed by this signal (a crash: SIGSEGV, SIGABRT, ...).
    Signal(i32),
    /// Ran past its deadline and was killed.
    TimedOut,
    /// Could not be started (program missing, not executable).
    NotStarted(String),
}

/// One finished child.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub exit: Exit,
    pub seconds: f64,
    /// Peak resident set of the child (MiB), from `wait4`'s `ru_maxrss`.
    pub peak_memory_mib: Option<f64>,
}

impl Outcome {
    pub fn ok(&self) -> bool {
        self.exit == Exit::Code(0)
    }

    /// One line for a failure row: what ended the child, and where its output went.
    pub fn describe(&self, what: &str, log: &Path) -> String {
        let tail = tail_of(log, 3);
        let end = match &self.exit {
            Exit::Code(c) => format!("{what} exited with code {c}"),
            Exit::Signal(s) => format!("{what} was killed by signal {s} (crash)"),
            Exit::TimedOut => format!("{what} ran past the time limit and was killed"),
            Exit::NotStarted(e) => format!("{what} could not be started: {e}"),
        };
        if tail.is_empty() {
            end
        } else {
            format!("{end}; log {}: {tail}", log.display())
        }
    }
}

/// The last `n` non-empty lines of a log, joined by " | " (for error lines).
pub fn tail_of(log: &Path, n: usize) -> String {
    let Ok(text) = std::fs::read_to_string(log) else {
        return String::new();
    };
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines[lines.len().saturating_sub(n)..].join(" | ")
}

/// Runs `cmd` with stdout and stderr appended to `log`, killing it at `deadline`.
pub fn run(mut cmd: Command, log: &Path, deadline: Instant) -> Outcome {
    let start = Instant::now();
    let not_started = |e: String| Outcome {
        exit: Exit::NotStarted(e),
        seconds: 0.0,
        peak_memory_mib: None,
    };
    let file = match std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
    {
        Ok(f) => f,
        Err(e) => return not_started(format!("cannot open log {}: {e}", log.display())),
    };
    let err = match file.try_clone() {
        Ok(f) => f,
        Err(e) => return not_started(e.to_string()),
    };
    cmd.stdin(Stdio::null())
        .stdout(Stdio::from(file))
        .stderr(Stdio::from(err))
        // Its own process group, so a timeout kills everything it started.
        .process_group(0);
    // Out of the terminal's process group, Ctrl-C no longer reaches the child: have the kernel
    // kill it when bench dies instead, so no COLMAP is left running after an interrupt.
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return not_started(format!("{}: {e}", cmd.get_program().to_string_lossy())),
    };
    let pid = child.id() as libc::pid_t;
    // The child is reaped here with wait4, never through `child`.
    std::mem::forget(child);
    let mut status: libc::c_int = 0;
    // SAFETY: rusage is plain old data; zeroed is a valid value for it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let mut pause = Duration::from_millis(2);
    loop {
        // SAFETY: pid is our own unreaped child; status and usage point to live locals.
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        if r == pid {
            break;
        }
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                continue;
            }
            return not_started(format!("wait4: {e}"));
        }
        if Instant::now() >= deadline {
            // SAFETY: signalling our own child's process group.
            unsafe {
                libc::kill(-pid, libc::SIGKILL);
                libc::wait4(pid, &mut status, 0, &mut usage);
            }
            return Outcome {
                exit: Exit::TimedOut,
                seconds: start.elapsed().as_secs_f64(),
                peak_memory_mib: Some(usage.ru_maxrss as f64 / 1024.0),
            };
        }
        std::thread::sleep(pause);
        pause = (pause * 2).min(Duration::from_millis(50));
    }
    let exit = if libc::WIFEXITED(status) {
        Exit::Code(libc::WEXITSTATUS(status))
    } else if libc::WIFSIGNALED(status) {
        Exit::Signal(libc::WTERMSIG(status))
    } else {
        Exit::Code(-1)
    };
    Outcome {
        exit,
        seconds: start.elapsed().as_secs_f64(),
        peak_memory_mib: Some(usage.ru_maxrss as f64 / 1024.0),
    }
}

/// The first executable called `name` on PATH.
pub fn which(name: &str) -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| {
            use std::os::unix::fs::PermissionsExt;
            p.metadata()
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log() -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("bench-process-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(format!("{:?}.log", std::thread::current().id()))
    }

    #[test]
    fn exit_codes_signals_and_timeouts_are_told_apart() {
        let far = Instant::now() + Duration::from_secs(30);
        let l = log();
        let mut c = Command::new("sh");
        c.args(["-c", "echo hello; exit 3"]);
        let o = run(c, &l, far);
        assert_eq!(o.exit, Exit::Code(3));
        assert!(tail_of(&l, 1).contains("hello"));
        let mut c = Command::new("sh");
        c.args(["-c", "kill -SEGV $$"]);
        assert_eq!(run(c, &l, far).exit, Exit::Signal(libc::SIGSEGV));
        let mut c = Command::new("sleep");
        c.arg("20");
        let o = run(c, &l, Instant::now() + Duration::from_millis(200));
        assert_eq!(o.exit, Exit::TimedOut);
        assert!(o.seconds < 10.0);
        let o = run(Command::new("/nonexistent/program"), &l, far);
        assert!(matches!(o.exit, Exit::NotStarted(_)));
    }

    #[test]
    fn peak_memory_is_the_childs() {
        // python3 is installed by .ci/run; allocate ~200 MiB and touch it.
        let mut c = Command::new("python3");
        c.args(["-c", "b = bytearray(200 * 1024 * 1024)"]);
        let o = run(c, &log(), Instant::now() + Duration::from_secs(30));
        assert!(o.ok(), "{o:?}");
        let mib = o.peak_memory_mib.unwrap();
        assert!((190.0..400.0).contains(&mib), "{mib} MiB");
    }
}
