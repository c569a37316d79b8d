//! Figures of a process from Linux's `/proc` (zero, or `None`, elsewhere):
//! the CPU and memory that `gestus bench load`, `train` and `eval` report.

/// Clock ticks per second of `/proc` CPU times (USER_HZ, 100 on Linux).
pub const TICKS_PER_S: f64 = 100.0;

/// CPU ticks (user + system) of a process, from `/proc/PID/stat` (`pid`
/// `"self"` for this one).
pub fn cpu_ticks(pid: &str) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name, which is in parentheses.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let field = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    // utime and stime are fields 14 and 15; `rest` starts at field 3.
    field(11) + field(12)
}

/// Resident memory of a process, KiB, from `/proc/PID/status` (`pid`
/// `"self"` for this one).
pub fn rss_kib(pid: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            status_field(&s, "VmRSS").and_then(|v| v.trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}

/// Peak resident memory of this process as `/proc/self/status` states it
/// (e.g. `"123456 kB"`), or `"unknown"`.
pub fn peak_memory() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| status_field(&s, "VmHWM").map(str::to_string))
        .unwrap_or_else(|| "unknown".into())
}

/// The value of `name:` in a `/proc/PID/status` text, trimmed.
fn status_field<'a>(status: &'a str, name: &str) -> Option<&'a str> {
    status.lines().find_map(|l| {
        l.strip_prefix(name)
            .and_then(|v| v.strip_prefix(':'))
            .map(str::trim)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_fields_are_found_by_name() {
        let status = "Name:\tgestus\nVmHWM:\t  123456 kB\nVmRSS:\t   2048 kB\n";
        assert_eq!(status_field(status, "VmHWM"), Some("123456 kB"));
        assert_eq!(status_field(status, "VmRSS"), Some("2048 kB"));
        assert_eq!(status_field(status, "VmSwap"), None);
    }
}
