//! Table 2's baselines (ERD, acLSTM, HP-GAN, Two-Stage).
//!
//! They are trained by `csgn_train::baselines` (`BaselineConfig::preset`, `BaselineTrainer`,
//! `BaselineModel`), a module being written in parallel with this crate. Until it exists, every
//! baseline row of Table 2 is shown as `missing: <reason>`.

/// Why the baseline `name` has no row yet.
pub fn missing_reason(name: &str) -> String {
    format!("csgn_train::baselines (the {name} model) has not landed in csgn-train yet")
}
