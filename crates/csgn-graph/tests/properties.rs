//! Property tests over random trees and random connected graphs of 2 to 80 vertices (issue 2).

use csgn_graph::{DownsampleMode, GraphPyramid, HopCompat, PartitionStrategy, PyramidLevel, Skeleton};
use ndarray::{Array1, Array2, Axis};
use proptest::prelude::*;

const TOL: f64 = 1e-12;

/// A random tree: vertex v > 0 hangs off a random earlier vertex, then all labels are shuffled.
fn tree_strategy() -> impl Strategy<Value = (usize, Vec<(usize, usize)>, usize)> {
    (2usize..=80).prop_flat_map(|n| {
        (
            Just(n),
            proptest::collection::vec(any::<usize>(), n - 1),
            Just((0..n).collect::<Vec<usize>>()).prop_shuffle(),
            0..n,
        )
            .prop_map(|(n, raw_parents, labels, centre)| {
                let edges = raw_parents
                    .iter()
                    .enumerate()
                    .map(|(i, raw)| (labels[i + 1], labels[raw % (i + 1)]))
                    .collect();
                (n, edges, centre)
            })
    })
}

/// A random connected graph: a random tree plus up to 2n random extra edges (repeats and self-loops
/// dropped), so densities range from trees to graphs with cycles and cliques.
fn graph_strategy() -> impl Strategy<Value = (usize, Vec<(usize, usize)>, usize)> {
    tree_strategy().prop_flat_map(|(n, tree, centre)| {
        (Just(n), Just(tree), Just(centre), proptest::collection::vec((0..n, 0..n), 0..=2 * n)).prop_map(
            |(n, mut edges, centre, extra)| {
                for (a, b) in extra {
                    let key = (a.min(b), a.max(b));
                    if a != b && !edges.iter().any(|&(x, y)| (x.min(y), x.max(y)) == key) {
                        edges.push((a, b));
                    }
                }
                (n, edges, centre)
            },
        )
    })
}

fn is_connected(level: &PyramidLevel) -> bool {
    let n = level.n_vertices();
    let mut seen = vec![false; n];
    let mut stack = vec![0];
    seen[0] = true;
    while let Some(v) = stack.pop() {
        for &w in level.neighbours(v) {
            if !seen[w] {
                seen[w] = true;
                stack.push(w);
            }
        }
    }
    seen.into_iter().all(|s| s)
}

/// Checks every property of the issue on one skeleton.
fn check_all_properties(skeleton: &Skeleton) -> Result<(), TestCaseError> {
    let n = skeleton.n_joints();
    let pyramid = GraphPyramid::build(skeleton);
    let sizes = pyramid.sizes();

    // The pyramid ends at one vertex in a bounded number of levels: every step removes at least one
    // vertex, so there are at most n levels.
    prop_assert_eq!(sizes[0], n);
    prop_assert_eq!(*sizes.last().expect("a level"), 1);
    prop_assert!(sizes.windows(2).all(|w| w[1] < w[0]), "sizes {:?} not strictly decreasing", sizes);
    prop_assert!(pyramid.n_levels() <= n);

    for level_idx in 0..pyramid.n_levels() {
        let level = pyramid.level(level_idx);
        // Every level is connected and its centre is one of its vertices.
        prop_assert!(is_connected(level), "level {} disconnected", level_idx);
        prop_assert!(level.centre() < level.n_vertices());
        // Neighbourhoods: self first, then ascending neighbours.
        for (v, hood) in level.neighbourhoods().iter().enumerate() {
            prop_assert_eq!(hood[0], v);
            prop_assert!(hood[1..].windows(2).all(|w| w[0] < w[1]));
            prop_assert_eq!(&hood[1..], level.neighbours(v));
        }
        // Partition tensors are non-negative and each column of their sum over K sums to 1.
        for strategy in [PartitionStrategy::Uniform, PartitionStrategy::Distance, PartitionStrategy::Spatial]
        {
            for compat in [HopCompat::TrueDistance, HopCompat::StgcnCompat] {
                let a = level.partition(strategy, compat);
                let v = level.n_vertices();
                prop_assert_eq!(a.shape(), &[strategy.n_subsets(), v, v]);
                prop_assert!(a.iter().all(|&x| x >= 0.0));
                let column_sums = a.sum_axis(Axis(0)).sum_axis(Axis(0));
                prop_assert!(column_sums.iter().all(|s| (s - 1.0).abs() < TOL), "{:?}", column_sums);
                // Non-zeros sit exactly on the self-looped adjacency.
                let nnz = a.iter().filter(|&&x| x > 0.0).count();
                prop_assert_eq!(nnz, v + 2 * level.edges().len());
            }
        }
    }

    for fine in 0..pyramid.n_levels() - 1 {
        let (fine_level, coarse_level) = (pyramid.level(fine), pyramid.level(fine + 1));
        // Each level's vertices are a subset of the previous level's.
        prop_assert!(coarse_level.kept().iter().all(|j| fine_level.local_index(*j).is_some()));
        // Every removed vertex had a kept neighbour.
        for (v, &joint) in fine_level.kept().iter().enumerate() {
            if coarse_level.local_index(joint).is_none() {
                let has_kept_neighbour = fine_level
                    .neighbours(v)
                    .iter()
                    .any(|&w| coarse_level.local_index(fine_level.kept()[w]).is_some());
                prop_assert!(
                    has_kept_neighbour,
                    "removed vertex {} of level {} has no kept neighbour",
                    joint,
                    fine
                );
            }
        }
        // Upsampling a constant signal gives the constant: rows are non-negative and sum to 1.
        let up = pyramid.upsample_matrix(fine);
        prop_assert_eq!(up.shape(), &[fine_level.n_vertices(), coarse_level.n_vertices()]);
        prop_assert!(up.iter().all(|&x| x >= 0.0));
        let constant = Array1::from_elem(coarse_level.n_vertices(), 2.5);
        prop_assert!(up.dot(&constant).iter().all(|x| (x - 2.5).abs() < TOL));
        // Select-downsampling after upsampling is the identity on the coarse level.
        let select = pyramid.downsample_matrix(fine, DownsampleMode::Select);
        let identity = select.dot(&up);
        prop_assert!(
            (&identity - &Array2::<f64>::eye(coarse_level.n_vertices())).iter().all(|d| d.abs() < TOL)
        );
        // Mean-pooling also preserves constants.
        let pool = pyramid.downsample_matrix(fine, DownsampleMode::MeanPool);
        prop_assert!(pool.sum_axis(Axis(1)).iter().all(|s| (s - 1.0).abs() < TOL));
        // Cross-level neighbourhoods start with the vertex itself and cover what mean-pooling reads.
        let hoods = pyramid.cross_level_neighbourhoods(fine + 1);
        for (c, hood) in hoods.iter().enumerate() {
            prop_assert_eq!(fine_level.kept()[hood[0]], coarse_level.kept()[c]);
            for f in 0..fine_level.n_vertices() {
                if pool[[c, f]] > 0.0 {
                    prop_assert!(hood.contains(&f));
                }
            }
        }
    }
    Ok(())
}

fn skeleton_from(n: usize, edges: Vec<(usize, usize)>, centre: usize) -> Skeleton {
    let names = (0..n).map(|v| format!("joint{v}")).collect();
    Skeleton::from_edges("random", names, edges, centre).expect("generated graphs are valid")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn random_trees_satisfy_every_property((n, edges, centre) in tree_strategy()) {
        prop_assert_eq!(edges.len(), n - 1);
        check_all_properties(&skeleton_from(n, edges, centre))?;
    }

    #[test]
    fn random_connected_graphs_satisfy_every_property((n, edges, centre) in graph_strategy()) {
        check_all_properties(&skeleton_from(n, edges, centre))?;
    }

    #[test]
    fn random_graphs_round_trip_through_specs((n, edges, centre) in graph_strategy()) {
        let skeleton = skeleton_from(n, edges, centre);
        let json = skeleton.to_json_string().expect("writes JSON");
        prop_assert_eq!(&Skeleton::from_json_str(&json).expect("reads JSON"), &skeleton);
        let toml = skeleton.to_toml_string().expect("writes TOML");
        prop_assert_eq!(&Skeleton::from_toml_str(&toml).expect("reads TOML"), &skeleton);
    }

    #[test]
    fn random_trees_from_parents_match_edge_lists((n, edges, centre) in tree_strategy()) {
        // Re-root the same tree as a parent list and check the two constructors agree on the graph.
        let by_edges = skeleton_from(n, edges, centre);
        let mut parents = vec![None; n];
        let mut stack = vec![centre];
        let mut seen = vec![false; n];
        seen[centre] = true;
        while let Some(v) = stack.pop() {
            for &w in by_edges.neighbours(v) {
                if !seen[w] {
                    seen[w] = true;
                    parents[w] = Some(v);
                    stack.push(w);
                }
            }
        }
        let by_parents =
            Skeleton::from_parents("random", by_edges.joint_names().to_vec(), parents, centre).expect("valid tree");
        prop_assert_eq!(by_parents.edges(), by_edges.edges());
        prop_assert_eq!(GraphPyramid::build(&by_parents), GraphPyramid::build(&by_edges));
    }
}

/// Bare cycles (nothing is marked "stay" when the cycle rule is first checked, so the guard must keep
/// it from dropping every vertex) and cycles with pendant leaves (where the rule may fire only if every
/// dropped vertex has a "stay" neighbour).
#[test]
fn cycles_with_and_without_pendants() {
    for n_cycle in 3..=12 {
        let cycle: Vec<(usize, usize)> = (0..n_cycle).map(|v| (v, (v + 1) % n_cycle)).collect();
        check_all_properties(&skeleton_from(n_cycle, cycle.clone(), 0)).expect("bare cycle");
        for n_pendants in 1..=3 {
            let mut edges = cycle.clone();
            for p in 0..n_pendants {
                edges.push((n_cycle + p, (p * n_cycle) / n_pendants));
            }
            let skeleton = skeleton_from(n_cycle + n_pendants, edges, 0);
            check_all_properties(&skeleton).expect("cycle with pendants");
        }
    }
    // A triangle with one pendant: the pendant goes at d = 1, its neighbour stays, and the cycle rule then
    // drops the other two triangle vertices, as on the NTU level 2.
    let skeleton = skeleton_from(4, vec![(0, 1), (1, 2), (2, 0), (3, 0)], 0);
    assert_eq!(GraphPyramid::build(&skeleton).sizes(), vec![4, 1]);
    // A bare triangle loses one vertex per step: the degree sweep, not the cycle rule.
    let skeleton = skeleton_from(3, vec![(0, 1), (1, 2), (2, 0)], 0);
    assert_eq!(GraphPyramid::build(&skeleton).sizes(), vec![3, 2, 1]);
    // A 6-cycle with one pendant: the rule does not fire (the vertices opposite the pendant have no
    // "stay" neighbour) and the sweep at d = 2 halves the cycle.
    let mut edges: Vec<(usize, usize)> = (0..6).map(|v| (v, (v + 1) % 6)).collect();
    edges.push((6, 0));
    let pyramid = GraphPyramid::build(&skeleton_from(7, edges, 0));
    assert_eq!(pyramid.level(1).kept(), &[0, 2, 4]);
}

#[test]
fn star_and_complete_graphs() {
    // A star collapses onto its hub in one step.
    let star = skeleton_from(30, (1..30).map(|v| (0, v)).collect(), 0);
    assert_eq!(GraphPyramid::build(&star).sizes(), vec![30, 1]);
    // The greedy rule removes one vertex per step from a complete graph: n - 1 steps.
    let n = 6;
    let complete = skeleton_from(n, (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b))).collect(), 0);
    assert_eq!(GraphPyramid::build(&complete).sizes(), vec![6, 5, 4, 3, 2, 1]);
    check_all_properties(&complete).expect("complete graph");
}

#[test]
fn hop_compat_defaults_to_true_distances() {
    assert_eq!(HopCompat::default(), HopCompat::TrueDistance);
    let skeleton = Skeleton::ntu25();
    let true_distance = skeleton.partition(PartitionStrategy::Spatial, HopCompat::default());
    let compat = skeleton.partition(PartitionStrategy::Spatial, HopCompat::StgcnCompat);
    assert_ne!(true_distance, compat);
    // Both modes agree for uniform and distance, which ignore the centre.
    for strategy in [PartitionStrategy::Uniform, PartitionStrategy::Distance] {
        assert_eq!(
            skeleton.partition(strategy, HopCompat::TrueDistance),
            skeleton.partition(strategy, HopCompat::StgcnCompat)
        );
    }
    let f32_tensor = csgn_graph::to_f32(&true_distance);
    assert_eq!(f32_tensor.shape(), true_distance.shape());
    assert_eq!(f32_tensor[[0, 20, 20]], 0.2_f32);
}
