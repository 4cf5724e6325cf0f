//! Shared by the Rust bench commands (`crates/*/benches/*.rs` include it with `#[path]`).

/// CPU time (user + system) of this process in seconds, from `/proc/self/stat` (Linux; `None`
/// elsewhere). On an oversubscribed machine it is a steadier measure than the wall clock.
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
