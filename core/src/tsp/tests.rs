//! Tests of the open-path / tour TSP solver (`tsp.rs`).

use super::*;

fn permutations(items: &mut Vec<usize>, k: usize, out: &mut Vec<Vec<usize>>) {
    if k == items.len() {
        out.push(items.clone());
        return;
    }
    for i in k..items.len() {
        items.swap(k, i);
        permutations(items, k + 1, out);
        items.swap(k, i);
    }
}

fn brute_open(costs: &CostMatrix, start: usize) -> f64 {
    let mut rest: Vec<usize> = (0..costs.len()).filter(|&v| v != start).collect();
    let mut all = Vec::new();
    permutations(&mut rest, 0, &mut all);
    all.iter()
        .map(|p| {
            let path: Vec<usize> = std::iter::once(start).chain(p.iter().copied()).collect();
            costs.path_cost(&path)
        })
        .fold(f64::INFINITY, f64::min)
}

fn random_matrix(n: usize, seed: u64, symmetric: bool) -> CostMatrix {
    let mut rng = SplitMix64::new(seed);
    let pts: Vec<(f64, f64)> = (0..n).map(|_| (rng.unit_f64() * 100.0, rng.unit_f64() * 100.0)).collect();
    let noise: Vec<f64> = (0..n * n).map(|_| rng.unit_f64() * 30.0).collect();
    CostMatrix::from_fn(n, |i, j| {
        let d = ((pts[i].0 - pts[j].0).powi(2) + (pts[i].1 - pts[j].1).powi(2)).sqrt();
        if symmetric {
            d
        } else {
            d + noise[i * n + j]
        }
    })
}

#[test]
fn exact_and_heuristic_match_brute_force_up_to_10() {
    for n in 1..=10 {
        for seed in 0..if n == 10 { 2 } else { 6 } {
            for symmetric in [true, false] {
                let m = random_matrix(n, seed * 31 + n as u64, symmetric);
                let start = (seed as usize) % n;
                let want = brute_open(&m, start);
                let exact = solve_open_path(&m, start, &SolverOptions::default());
                assert!((exact.cost - want).abs() < 1e-6, "n={n} exact {} vs {want}", exact.cost);
                assert_eq!(exact.order[0], start);
                let heur = solve_open_path(&m, start, &SolverOptions { exact_max_n: 0, ..Default::default() });
                assert!(heur.cost <= want * 1.0001 + 1e-9, "n={n} heuristic {} vs {want}", heur.cost);
                let mut sorted = heur.order.clone();
                sorted.sort_unstable();
                assert_eq!(sorted, (0..n).collect::<Vec<_>>());
            }
        }
    }
}

#[test]
fn heuristic_is_close_to_exact_at_12() {
    for seed in 0..4 {
        let m = random_matrix(12, 1000 + seed, seed % 2 == 0);
        let exact = solve_open_path(&m, 0, &SolverOptions::default());
        let heur = solve_open_path(&m, 0, &SolverOptions { exact_max_n: 0, ..Default::default() });
        assert!(heur.cost <= exact.cost * 1.02, "{} vs {}", heur.cost, exact.cost);
        assert!(heur.cost >= exact.cost - 1e-6);
    }
}

#[test]
fn local_search_keeps_a_permutation_and_never_lengthens_on_asymmetric_costs() {
    for seed in 0..20 {
        let n = 20 + (seed as usize % 5) * 15;
        let m = random_matrix(n, 77 + seed, false);
        let near = neighbour_lists(&m);
        let mut rng = SplitMix64::new(seed);
        let mut tour: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            tour.swap(i, rng.below(i as u64 + 1) as usize);
        }
        let before = m.tour_cost(&tour);
        let everyone: Vec<usize> = (0..n).collect();
        local_search(&m, &near, &mut tour, &everyone);
        assert!(m.tour_cost(&tour) <= before + 1e-9);
        let mut sorted = tour.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, everyone);
        // a local optimum: no segment swap improves it any more
        let mut pos = vec![0; n];
        for (k, &v) in tour.iter().enumerate() {
            pos[v] = k;
        }
        for a in 0..n {
            assert!(segment_swap_at(&m, &near, &mut tour.clone(), &pos, a).is_none(), "seed {seed} node {a}");
        }
    }
}

#[test]
fn a_one_way_ring_is_found_without_reversing() {
    // one-way ring 0→1→…→7→0 costs 1 per edge, everything else 100; the
    // tour 0 4 5 6 1 2 3 7 needs segments moved, never reversed
    let n = 8;
    let m = CostMatrix::from_fn(n, |i, j| if j == (i + 1) % n { 1.0 } else { 100.0 });
    let mut tour = vec![0, 4, 5, 6, 1, 2, 3, 7];
    let near = neighbour_lists(&m);
    let everyone: Vec<usize> = (0..n).collect();
    local_search(&m, &near, &mut tour, &everyone);
    assert_eq!(m.tour_cost(&tour), 8.0, "{tour:?}");
}

#[test]
fn closed_tour_is_a_permutation_from_zero() {
    let m = random_matrix(40, 5, true);
    let s = solve_tour(&m, &SolverOptions::default());
    assert_eq!(s.order[0], 0);
    let mut sorted = s.order.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..40).collect::<Vec<_>>());
    assert!((m.tour_cost(&s.order) - s.cost).abs() < 1e-9);
    let nn = nearest_neighbour(&m);
    assert!(s.cost <= m.tour_cost(&nn) + 1e-9);
}
