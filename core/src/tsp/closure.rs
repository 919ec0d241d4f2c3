//! Costs of the pairs a bounded search left unknown, by chains of the
//! known ones.

/// A cost not known ([`chain_known`]).
pub const UNKNOWN: u32 = u32::MAX;

/// Every pair of `pair` (row-major `n × n`, [`UNKNOWN`] where not known)
/// given the cost of the cheapest chain of known pairs between its ends
/// (Floyd–Warshall), where that is cheaper than what it holds: where each
/// known cost is that of a real path, so is every cost after. Pairs that no
/// chain joins stay [`UNKNOWN`].
pub fn chain_known(pair: &mut [u32], n: usize) {
    debug_assert_eq!(pair.len(), n * n);
    let mut via = vec![UNKNOWN; n];
    for k in 0..n {
        via.copy_from_slice(&pair[k * n..(k + 1) * n]);
        for i in (0..n).filter(|&i| i != k) {
            let to_k = pair[i * n + k];
            if to_k == UNKNOWN {
                continue;
            }
            for (d, &v) in pair[i * n..(i + 1) * n].iter_mut().zip(&via) {
                *d = (*d).min(to_k.saturating_add(v));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_far_pair_costs_its_chain_and_an_island_stays_unknown() {
        // 0 - 1 - 2 known in a line, 3 alone
        let u = UNKNOWN;
        let mut pair = vec![0, 5, u, u, 5, 0, 7, u, u, 7, 0, u, u, u, u, 0];
        chain_known(&mut pair, 4);
        assert_eq!(pair, vec![0, 5, 12, u, 5, 0, 7, u, 12, 7, 0, u, u, u, u, 0]);
    }

    proptest::proptest! {
        /// Each pair gets the least cost over every chain of known pairs,
        /// as a search over the graph of known pairs finds it.
        #[test]
        fn chains_cost_what_a_graph_search_finds(seed in 0u64..100_000, n in 1usize..12) {
            let mut rng = crate::rng::SplitMix64::new(seed);
            let mut pair = vec![UNKNOWN; n * n];
            for i in 0..n {
                pair[i * n + i] = 0;
                for j in i + 1..n {
                    if rng.below(3) == 0 {
                        let c = rng.below(100) as u32;
                        (pair[i * n + j], pair[j * n + i]) = (c, c);
                    }
                }
            }
            let known = pair.clone();
            chain_known(&mut pair, n);
            for s in 0..n {
                // Bellman–Ford over the known pairs
                let mut best = vec![UNKNOWN; n];
                best[s] = 0;
                for _ in 0..n {
                    for a in 0..n {
                        for b in 0..n {
                            if best[a] != UNKNOWN && known[a * n + b] != UNKNOWN {
                                best[b] = best[b].min(best[a] + known[a * n + b]);
                            }
                        }
                    }
                }
                proptest::prop_assert_eq!(&pair[s * n..(s + 1) * n], &best[..]);
            }
        }
    }
}
