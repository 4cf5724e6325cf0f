//! Snippet features split over ranks (threads of a csgn-nn `ThreadGroup`): bitwise the features and
//! probabilities of one process for every rank count and batch size, and one rank's failure stops
//! every rank.

use csgn_graph::Skeleton;
use csgn_metrics::{
    EvalConfig, MetricsError, Protocol, SnippetConfig, StgcnClassifier, StgcnConfig, snippet_features,
    snippet_features_on,
};
use csgn_nn::ThreadGroup;
use ndarray::{Array4, ArrayView4, Axis};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Runs `f` on every rank of a group of `size` threads and returns the ranks' results in rank order.
fn on_ranks<T: Send>(size: usize, f: impl Fn(&dyn csgn_nn::Collective) -> T + Sync) -> Vec<T> {
    std::thread::scope(|s| {
        let handles: Vec<_> = ThreadGroup::ranks(size)
            .into_iter()
            .map(|comm| {
                let f = &f;
                s.spawn(move || f(comm.as_ref()))
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("rank thread")).collect()
    })
}

fn samples(n: usize, frames: usize) -> Array4<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    Array4::from_shape_simple_fn((n, 3, frames, 25), || {
        let v: f32 = StandardNormal.sample(&mut rng);
        0.3 * v
    })
}

#[test]
fn split_features_are_bitwise_those_of_one_process() {
    let classifier = StgcnClassifier::new(StgcnConfig::tiny(6), &Skeleton::ntu25(), 2).unwrap();
    let samples = samples(7, 100);
    let view: ArrayView4<'_, f32> = samples.view();
    // Stride 16 over 100 frames: 5 snippets per sequence. Batches of 2 (chunks of 6 sequences, so
    // a short batch ends the first chunk), 3 (batches across sequences) and 256 (one batch).
    for (batch_size, protocols) in
        [(2, Protocol::ALL.to_vec()), (3, Protocol::ALL.to_vec()), (256, vec![Protocol::Short])]
    {
        let config = EvalConfig {
            protocols,
            snippets: SnippetConfig { snippet_len: 32, stride: 16 },
            batch_size,
            ..EvalConfig::default()
        };
        let one = snippet_features(&classifier, view, &config).unwrap();
        // The features tell the sequences apart, so that an exchanged block would show.
        assert_ne!(one.features.index_axis(Axis(0), 0), one.features.index_axis(Axis(0), 6));
        for size in 1..=4 {
            let split = on_ranks(size, |comm| snippet_features_on(comm, &classifier, view, &config).unwrap());
            for (rank, features) in split.iter().enumerate() {
                assert_eq!(features, &one, "batch {batch_size}, {size} ranks, rank {rank}");
            }
        }
    }
}

#[test]
fn one_failing_rank_stops_every_rank() {
    let classifier = StgcnClassifier::new(StgcnConfig::tiny(6), &Skeleton::ntu25(), 2).unwrap();
    let good = samples(4, 64);
    let bad = Array4::<f32>::zeros((4, 3, 64, 24));
    let config = EvalConfig::default();
    let errors = on_ranks(2, |comm| {
        let mine = if comm.rank() == 1 { bad.view() } else { good.view() };
        snippet_features_on(comm, &classifier, mine, &config).unwrap_err()
    });
    assert!(matches!(errors[1], MetricsError::DimensionMismatch { what: "joints", .. }), "{}", errors[1]);
    let stopped = errors[0].to_string();
    assert!(
        matches!(errors[0], MetricsError::Ranks { .. }) && stopped.contains("rank(s) 1 of 2"),
        "{stopped}"
    );
}
