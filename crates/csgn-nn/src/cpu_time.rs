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
    // utime and stime are fields 14 and 15 of proc(5).
    stat_seconds(14)
}

/// The sum of fields `field` and `field + 1` (1-based, as proc(5) numbers them) of
/// `/proc/self/stat`, clock ticks of 1/100 s, in seconds.
fn stat_seconds(field: usize) -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name (field 2, in parentheses, may hold spaces) start at field 3.
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let at = |f: usize| fields.get(f - 3)?.parse::<f64>().ok();
    Some((at(field)? + at(field + 1)?) / 100.0)
}

/// CPU time (user + system) in seconds of this process's children that have ended and been waited
/// for, and of their own waited-for descendants (the ranks an `mpirun` child started), from
/// `/proc/self/stat` (Linux; `None` elsewhere or if the file cannot be read).
pub fn children_cpu_seconds() -> Option<f64> {
    // cutime and cstime are fields 16 and 17 of proc(5).
    stat_seconds(16)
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
