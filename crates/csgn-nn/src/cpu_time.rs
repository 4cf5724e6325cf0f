//! The CPU time of this process, the measure of training and benchmark cost that an oversubscribed
//! machine does not distort the way it distorts the wall clock.

/// CPU time (user + system, every thread) of this process in seconds, from `/proc/self/stat`
/// (Linux; `None` elsewhere or if the file cannot be read).
///
/// ```
/// let before = csgn_nn::process_cpu_seconds();
/// let _busy: f64 = (0..100_000).map(|i| (i as f64).sqrt()).sum();
/// if let (Some(a), Some(b)) = (before, csgn_nn::process_cpu_seconds()) {
///     assert!(b >= a);
/// }
/// ```
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces; utime and stime
    // are fields 14 and 15 of proc(5), in clock ticks of 1/100 s.
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// CPU time (user + system) in seconds of this process's children that have ended and been waited
/// for, and of their own waited-for descendants (the ranks an `mpirun` child started), from
/// `/proc/self/stat` (Linux; `None` elsewhere or if the file cannot be read).
pub fn children_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // cutime and cstime are fields 16 and 17 of proc(5).
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(13)?.parse::<f64>().ok()? + fields.get(14)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_waited_child_adds_its_cpu_time() {
        let Some(before) = super::children_cpu_seconds() else { return };
        // A child that spins for about 0.3 s of CPU.
        let status = std::process::Command::new("sh")
            .args(["-c", "i=0; while [ $i -lt 200000 ]; do i=$((i+1)); done"])
            .status()
            .expect("sh runs");
        assert!(status.success());
        let after = super::children_cpu_seconds().expect("readable again");
        assert!(after > before, "children CPU {before} -> {after}");
    }
}
