//! The server's threads and Linux's scheduler: who goes first when the cores are busy.
//!
//! Queries are answered on the network threads (Zenoh's runtime): they run for microseconds
//! and must not wait behind a scan's registration, nor behind the allocentric layer. Three
//! levers, each per thread:
//! - the SLAM thread is in `SCHED_IDLE` ([`idle_priority`]): it runs only on idle cores;
//! - the mapping thread is at a nice value above 0 (`server.mapping_nice`);
//! - the time slice each thread asks of the EEVDF scheduler (Linux 6.12 and later,
//!   `sched_setattr(2)` with a runtime): a thread that wakes with a shorter slice than the
//!   running one takes the core at once; otherwise it may wait for the running thread's slice
//!   to end, or for the next scheduler tick (4 ms at `CONFIG_HZ=250`), even while the other core
//!   idles. `server.network_slice_ms` is asked for by the process's first thread before the
//!   network threads exist (they inherit it), `server.mapping_slice_ms` by the mapping thread.
//!
//! Every failure is logged, never fatal: it only costs query latency on busy cores.

/// Puts the calling thread in Linux's `SCHED_IDLE` class (background work: any other thread
/// that wakes up takes its core at once, where a nice-19 thread may finish its slice first),
/// or, where that is refused, at nice 19.
pub(crate) fn idle_priority() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: a plain system call on the calling thread (pid 0); `param` outlives it.
        let result = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
        if result == 0 {
            return;
        }
        tracing::debug!(
            "SCHED_IDLE refused ({}): nice 19 instead",
            std::io::Error::last_os_error()
        );
    }
    thread_priority(19, 0.0);
}

/// Gives the calling thread the nice value `nice` and asks for a time slice of `slice_ms`
/// (0: the kernel's default, also undoing one inherited from the creating thread). Kernels
/// before 6.12 take the nice value and ignore the slice.
pub(crate) fn thread_priority(nice: i32, slice_ms: f64) {
    #[cfg(target_os = "linux")]
    if let Err(e) = set_attributes(nice, slice_ms) {
        tracing::warn!("cannot give the thread nice {nice} and a {slice_ms} ms slice: {e}");
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (nice, slice_ms);
}

/// Asks for a time slice of `slice_ms` for the calling thread and every thread it creates from
/// now on, at the nice value it has (`server.network_slice_ms`; 0 leaves the kernel's default).
/// Call it before the async runtime and the Zenoh session exist, so that their threads inherit
/// it.
pub fn network_priority(slice_ms: f64) {
    if slice_ms > 0.0 {
        thread_priority(current_nice(), slice_ms);
    }
}

/// The calling thread's nice value (0 where there is none to read).
fn current_nice() -> i32 {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: plain system calls on the calling thread, no memory is passed. -1 is also a
        // valid nice value, so errno tells a failure apart.
        unsafe {
            *libc::__errno_location() = 0;
            let nice = libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t);
            if *libc::__errno_location() == 0 {
                nice
            } else {
                0
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    0
}

/// `sched_setattr(2)` on the calling thread: `SCHED_OTHER` at `nice`, with a custom slice of
/// `slice_ms` (0: the default).
#[cfg(target_os = "linux")]
fn set_attributes(nice: i32, slice_ms: f64) -> std::io::Result<()> {
    /// `struct sched_attr` (its first version, 48 bytes).
    #[repr(C)]
    struct SchedAttr {
        size: u32,
        policy: u32,
        flags: u64,
        nice: i32,
        priority: u32,
        runtime_ns: u64,
        deadline_ns: u64,
        period_ns: u64,
    }
    let attr = SchedAttr {
        size: std::mem::size_of::<SchedAttr>() as u32,
        policy: libc::SCHED_OTHER as u32,
        flags: 0,
        nice,
        priority: 0,
        runtime_ns: (slice_ms * 1e6) as u64,
        deadline_ns: 0,
        period_ns: 0,
    };
    // SAFETY: `sched_setattr(2)` on the calling thread (pid 0) only reads `attr`, which outlives
    // the call and has the layout and the size (in `attr.size`) the kernel expects.
    let result =
        unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0u32) };
    if result == 0 {
        return Ok(());
    }
    let error = std::io::Error::last_os_error();
    // A kernel without `sched_setattr` (before 3.14) still has nice values.
    // SAFETY: plain system calls on the calling thread, no memory is passed.
    let fallback = unsafe {
        let tid = libc::gettid() as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, nice)
    };
    if fallback == 0 { Ok(()) } else { Err(error) }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// The calling thread's `se.slice` (ns) and nice value, as the kernel reports them.
    fn reported() -> (u64, i32) {
        // SAFETY: `gettid` has no arguments and cannot fail.
        let tid = unsafe { libc::gettid() };
        let sched = std::fs::read_to_string(format!("/proc/self/task/{tid}/sched"))
            .expect("Linux reports each thread's scheduling in /proc");
        let slice = sched
            .lines()
            .find(|l| l.starts_with("se.slice"))
            .and_then(|l| l.split(':').nth(1))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(0);
        // SAFETY: a plain system call on the calling thread.
        let nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) };
        (slice, nice)
    }

    #[test]
    fn a_thread_gets_its_slice_and_nice_and_its_children_inherit_the_slice() {
        std::thread::spawn(|| {
            let (default_slice, _) = reported();
            thread_priority(3, 0.0);
            network_priority(0.5);
            let (slice, nice) = reported();
            if slice == default_slice && default_slice != 500_000 {
                // A kernel before 6.12 (no custom slices) or without `se.slice` in /proc.
                eprintln!("this kernel keeps no custom slice: not checked");
                return;
            }
            assert_eq!((slice, nice), (500_000, 3), "the slice, at the nice it had");
            let child = std::thread::spawn(reported)
                .join()
                .expect("the child thread ends");
            assert_eq!(child.0, 500_000, "a new thread inherits the slice");
            thread_priority(5, 0.0);
            assert_eq!(
                reported(),
                (default_slice, 5),
                "0 restores the default slice"
            );
        })
        .join()
        .expect("the checks pass");
    }
}
