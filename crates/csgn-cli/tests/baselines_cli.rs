//! The Table 2 baselines through the binary: `csgn train --model KIND` and `csgn sample`.

mod common;

use anyhow::Result;
use common::{TempDir, csgn, tiny_baseline};
use csgn_train::baselines::{BaselineKind, is_baseline_run};

/// `csgn train --model KIND --config FILE` and `csgn sample` through the binary for every baseline:
/// the samples hold only the generated frames (as many as asked), the seeds file the 10 real seed
/// frames, and Two-Stage refuses more than its fixed length, naming it.
#[test]
fn csgn_train_and_sample_every_baseline() -> Result<()> {
    let tmp = TempDir::new("baseline-cli");
    for kind in BaselineKind::ALL {
        let mut config = tiny_baseline(kind, &tmp.0, kind.name());
        config.set_steps(2);
        config.training.checkpoint_every = 1;
        let config_path = tmp.0.join(format!("{kind}.toml"));
        std::fs::write(&config_path, config.to_toml_string())?;
        let config_arg = config_path.to_str().expect("a UTF-8 path");
        let train = csgn(&["train", "--model", kind.name(), "--config", config_arg, "--no-progress"]);
        assert!(train.status.success(), "{kind}: {}", String::from_utf8_lossy(&train.stderr));
        let run_dir = tmp.0.join(kind.name());
        assert!(is_baseline_run(&run_dir), "{kind}");
        let frames = if kind == BaselineKind::TwoStage { 32 } else { 45 };
        let out = tmp.0.join(format!("{kind}.npy"));
        let (dir_arg, out_arg) = (run_dir.to_str().expect("UTF-8"), out.to_str().expect("UTF-8"));
        let frames_arg = frames.to_string();
        let sample =
            csgn(&["sample", dir_arg, "--n", "2", "--frames", &frames_arg, "--seed", "1", "--out", out_arg]);
        assert!(sample.status.success(), "{kind}: {}", String::from_utf8_lossy(&sample.stderr));
        let generated = csgn_train::generate::read_sequence_npy(&out, 1)?;
        assert_eq!(generated.shape(), &[3, frames, 25], "{kind}");
        assert!(generated.iter().all(|x| x.is_finite()), "{kind}");
        let seeds = csgn_train::generate::read_sequence_npy(&out.with_extension("seeds.npy"), 1)?;
        assert_eq!(seeds.shape(), &[3, 10, 25], "{kind}");
        if kind == BaselineKind::TwoStage {
            let too_long = csgn(&["sample", dir_arg, "--n", "1", "--frames", "33", "--out", out_arg]);
            assert!(!too_long.status.success());
            let message = String::from_utf8_lossy(&too_long.stderr);
            assert!(message.contains("fixed length 32"), "{message}");
        }
    }
    Ok(())
}
