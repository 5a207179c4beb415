//! Ctrl-C (or a scheduler's SIGTERM) during `bench run` or `bench sweep`: one line saying what
//! was kept and how to resume, then exit 130. The methods' child processes die with bench
//! (`PR_SET_PDEATHSIG`, `run/process.rs`); every finished job's row is already in the cache.

use std::sync::OnceLock;

static MESSAGE: OnceLock<Vec<u8>> = OnceLock::new();

extern "C" fn on_signal(_: libc::c_int) {
    if let Some(m) = MESSAGE.get() {
        // SAFETY: write(2) and _exit(2) are async-signal-safe; the buffer is never freed.
        unsafe {
            libc::write(2, m.as_ptr().cast(), m.len());
        }
    }
    // SAFETY: as above.
    unsafe { libc::_exit(130) }
}

/// Installs the handler for SIGINT and SIGTERM; `what` is the command, `cache` the folder
/// whose finished jobs a rerun resumes from.
pub fn on_interrupt_say(what: &str, cache: &std::path::Path) {
    let _ = MESSAGE.set(
        format!(
            "\nbench {what}: interrupted; the finished jobs are kept in {} and the same command resumes from them (no results were written)\n",
            cache.display()
        )
        .into_bytes(),
    );
    // SAFETY: the handler only calls async-signal-safe functions.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}
