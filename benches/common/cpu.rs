//! CPU time of the calling thread, for the benches and examples that
//! report cost on a shared machine.

/// Time on the CPU of the calling thread, seconds
/// (`CLOCK_THREAD_CPUTIME_ID`): it leaves out the time other jobs on a
/// shared machine hold the core.
pub fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to write.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}
