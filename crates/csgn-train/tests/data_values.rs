//! Regression test of issue 20's bad-data reproducer: NaN, infinities and absurd magnitudes in a
//! training file are named once, with the file and the sample.

mod common;

use anyhow::Result;
use common::TempDir;
use csgn_train::data::{ClipPool, DataSource, synthetic_clips};

#[test]
fn a_nan_in_a_npy_file_is_named_once_with_the_file_and_sample() -> Result<()> {
    let tmp = TempDir::new("nandata");
    let clips = synthetic_clips(4, 7, false, 32);
    for (value, word) in [(f32::NAN, "NaN"), (f32::INFINITY, "+inf"), (1e30, "1e30")] {
        let mut bad = clips.clone();
        bad[[2, 0, 5, 3]] = value;
        let path = tmp.0.join("clips.npy");
        csgn_data::npy::write_npy(&path, bad.shape(), bad.as_slice().unwrap())?;
        let message = ClipPool::load(&DataSource::Npy { path: path.clone(), labels: None }, 32)
            .unwrap_err()
            .to_string();
        assert!(message.contains("clips.npy: sample 2 holds"), "{message}");
        assert!(message.contains(&format!("{word} at channel 0, frame 5, joint 3")), "{message}");
        assert!(!message.contains("Normalizer::fit: Normalizer::fit"), "{message}");
    }
    Ok(())
}
