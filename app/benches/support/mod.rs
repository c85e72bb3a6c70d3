//! What the memory benchmarks share.

/// Resident memory, MiB (Linux).
pub fn resident_mib() -> f64 {
    status_kib("VmRSS:") / 1024.0
}

/// Peak resident memory so far, MiB (Linux).
pub fn peak_mib() -> f64 {
    status_kib("VmHWM:") / 1024.0
}

/// Threads of this process (Linux).
pub fn threads() -> usize {
    std::fs::read_dir("/proc/self/task").map_or(0, |d| d.count())
}

fn status_kib(field: &str) -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .unwrap_or(f64::NAN)
}
