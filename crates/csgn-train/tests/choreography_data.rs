//! The `synthetic-long` data source (issue 16, item 5): training windows cut one after another from
//! csgn-data's long choreographies, so that a generator sees the transitions between actions.

use std::path::Path;

use anyhow::Result;
use csgn_data::synth::{SynthConfig, SynthGenerator};
use csgn_train::config::{EXAMPLE_CONFIG, TrainConfig};
use csgn_train::data::{ClipPool, DataSource, synthetic_choreography_windows};
use ndarray::s;

#[test]
fn windows_are_consecutive_pieces_of_the_choreographies_and_hold_transitions() -> Result<()> {
    let (seq_len, frames, n_clips) = (32, 256, 20);
    // 20 windows: two full choreographies of 8 windows and half of a third.
    let windows = synthetic_choreography_windows(n_clips, 5, false, frames, seq_len)?;
    assert_eq!(windows.dim(), (n_clips, 3, seq_len, 25));
    let generator = SynthGenerator::new(SynthConfig::clean(), 5);
    let mut with_transition = 0;
    for i in 0..3u64 {
        let sequence = generator.sequence(i, frames);
        for w in 0..8usize {
            let slot = i as usize * 8 + w;
            if slot >= n_clips {
                break;
            }
            let expected = sequence.data.slice(s![.., w * seq_len..(w + 1) * seq_len, ..]);
            assert_eq!(windows.slice(s![slot, .., .., ..]), expected, "window {slot}");
            let range = w * seq_len..(w + 1) * seq_len;
            if sequence.boundaries.iter().any(|b| range.contains(b)) {
                with_transition += 1;
            }
        }
    }
    // Segments last 2.5 to 6 s at 30 frames per second, so each full choreography of 256 frames holds
    // at least one change.
    assert!(with_transition >= 2, "only {with_transition} of {n_clips} windows hold a change of action");
    Ok(())
}

#[test]
fn the_source_loads_from_toml_and_short_choreographies_are_refused_naming_the_field() -> Result<()> {
    let text = EXAMPLE_CONFIG
        .replace("source = \"synthetic\"", "source = \"synthetic-long\"\nchoreography_frames = 256");
    let config = TrainConfig::from_toml_str(&text, Path::new("long.toml"))?;
    let DataSource::SyntheticLong { n_clips, choreography_frames, .. } = config.data.source else {
        panic!("parsed as {:?}", config.data.source);
    };
    assert_eq!((n_clips, choreography_frames), (512, 256));
    assert!(config.data.source.key().starts_with("synthetic-long-512-"), "{}", config.data.source.key());

    let short = text.replace("choreography_frames = 256", "choreography_frames = 16");
    let error = TrainConfig::from_toml_str(&short, Path::new("long.toml")).unwrap_err().to_string();
    assert!(error.contains("data.choreography_frames") && error.contains("16"), "{error}");
    assert_eq!(error.lines().count(), 1, "{error}");
    let huge = text.replace("choreography_frames = 256", "choreography_frames = 100000000000");
    let error = TrainConfig::from_toml_str(&huge, Path::new("long.toml")).unwrap_err().to_string();
    assert!(error.contains("data.choreography_frames"), "{error}");

    // The clip pool normalises the windows like any clips.
    let source = DataSource::SyntheticLong { n_clips: 12, seed: 3, noise: false, choreography_frames: 96 };
    let pool = ClipPool::load(&source, 32)?;
    assert_eq!(pool.len(), 12);
    Ok(())
}
