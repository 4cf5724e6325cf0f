//! Small graph routines shared by skeletons, pyramid levels and partitions.

use std::collections::VecDeque;

/// Sorted neighbour lists of an undirected graph given by its edges (each once, any orientation).
pub(crate) fn neighbour_lists(n_vertices: usize, edges: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut neighbours = vec![Vec::new(); n_vertices];
    for &(a, b) in edges {
        neighbours[a].push(b);
        neighbours[b].push(a);
    }
    for list in &mut neighbours {
        list.sort_unstable();
    }
    neighbours
}

/// Which vertices a breadth-first search from `start` reaches.
pub(crate) fn reachable_from(neighbours: &[Vec<usize>], start: usize) -> Vec<bool> {
    let hops = hop_distances(neighbours, start);
    hops.iter().map(Option::is_some).collect()
}

/// Graph (hop) distance of every vertex from `start`; None where unreachable.
pub(crate) fn hop_distances(neighbours: &[Vec<usize>], start: usize) -> Vec<Option<usize>> {
    let mut hops = vec![None; neighbours.len()];
    let mut queue = VecDeque::from([start]);
    hops[start] = Some(0);
    while let Some(v) = queue.pop_front() {
        let next = hops[v].map(|h| h + 1);
        for &w in &neighbours[v] {
            if hops[w].is_none() {
                hops[w] = next;
                queue.push_back(w);
            }
        }
    }
    hops
}

/// Per vertex: itself first, then its (sorted) neighbours.
pub(crate) fn neighbourhoods(neighbours: &[Vec<usize>]) -> Vec<Vec<usize>> {
    neighbours
        .iter()
        .enumerate()
        .map(|(v, list)| std::iter::once(v).chain(list.iter().copied()).collect())
        .collect()
}
