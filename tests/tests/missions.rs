//! Seeded full missions on real scenes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use p2x_core::explore::{FrontierTsp, Nbv, Nearest};
use p2x_core::plan::Strategy;
use p2x_sim::bench::{parse_manifest, prepare_scene, Scene};
use p2x_sim::mission::{run_mission, MissionConfig, Outcome};
use p2x_sim::oracle::{run_oracle, OracleConfig};
use p2x_tests::{shared_data, temp_dir};

/// A medium dev scene with its seeded start, through a manifest in `dir_name`.
fn dev_scene(dir_name: &str) -> Scene {
    dev_scene_of(dir_name, "0510040942_A-40.png")
}

/// The dev scene `file` (of `p2explore_kth/cluttered`) with its seeded start
/// (seed 1, as `p2x bench` gives it), through a manifest in `dir_name`.
fn dev_scene_of(dir_name: &str, file: &str) -> Scene {
    let dir = temp_dir(dir_name);
    let scene = shared_data().join("p2explore_kth/cluttered").join(file).canonicalize().unwrap();
    let manifest = dir.join("m.tsv");
    std::fs::write(&manifest, format!("file\trow\tcol\n{}\t-1\t-1\n", scene.display())).unwrap();
    prepare_scene(&parse_manifest(&manifest).unwrap()[0], 0.2, 1, None).unwrap()
}

#[test]
fn seeded_missions_on_a_real_scene_cover_it_with_a_bounded_path() {
    let scene = dev_scene("mission");
    let config = MissionConfig { seed: 1, ..Default::default() };
    let oracle = run_oracle(&scene.world.grid, scene.start, &OracleConfig::default());
    assert!(oracle.coverage >= 0.999, "oracle coverage {}", oracle.coverage);
    let strategies: Vec<Box<dyn Strategy>> =
        vec![Box::new(Nearest), Box::new(Nbv::default()), Box::new(FrontierTsp::default())];
    let mut lengths = Vec::new();
    for mut s in strategies {
        let a = run_mission(&scene.world.grid, scene.start, s.as_mut(), &config, &mut |_| {});
        assert_eq!(a.outcome, Outcome::Complete, "{}", s.name());
        assert!(a.coverage >= 0.99, "{}: coverage {}", s.name(), a.coverage);
        // no strategy beats the oracle by much, none is more than twice as long
        assert!(
            a.path_length_m > 0.9 * oracle.path_length_m,
            "{}: {} vs oracle {}",
            s.name(),
            a.path_length_m,
            oracle.path_length_m
        );
        assert!(
            a.path_length_m < 2.0 * oracle.path_length_m,
            "{}: {} vs oracle {}",
            s.name(),
            a.path_length_m,
            oracle.path_length_m
        );
        lengths.push(a.path_length_m);
    }
    // the same seed gives the same mission
    let again = run_mission(&scene.world.grid, scene.start, &mut FrontierTsp::default(), &config, &mut |_| {});
    assert_eq!(again.path_length_m, lengths[2]);
}

#[test]
fn p2_tour_on_the_ground_truth_covers_a_real_scene_and_is_deterministic() {
    use p2x_core::explore::tour::P2Tour;
    use p2x_core::predict::{GroundTruth, WINDOW_CELLS};
    let scene = dev_scene("mission-tour");
    let config = MissionConfig { seed: 1, ..Default::default() };
    let run = || {
        let mut s = P2Tour::new(Box::new(GroundTruth::new(scene.world.grid.clone(), WINDOW_CELLS)));
        let r = run_mission(&scene.world.grid, scene.start, &mut s, &config, &mut |_| {});
        assert_eq!(s.prediction.failures, 0);
        r
    };
    let a = run();
    assert_eq!(a.outcome, Outcome::Complete);
    assert!(a.coverage >= 0.99, "coverage {}", a.coverage);
    let b = run();
    assert_eq!(a.path, b.path, "the same seed gives the same mission");
}

/// A planner that knows the map drives the oracle's tour: `p2-tour` with the
/// ground truth as its predictor, on a small dev floor, within 5 % of the
/// oracle's path (1.105 × when a strategy could only pick a frontier
/// cluster), its goals viewpoint plans.
#[test]
fn p2_tour_on_the_ground_truth_is_within_five_percent_of_the_oracle() {
    use p2x_core::explore::tour::P2Tour;
    use p2x_core::predict::{GroundTruth, WINDOW_CELLS};
    let scene = dev_scene_of("mission-oracle", "0510034880_A-40.png");
    let config = MissionConfig { seed: 1, ..Default::default() };
    let oracle = run_oracle(&scene.world.grid, scene.start, &OracleConfig::default());
    let mut s = P2Tour::new(Box::new(GroundTruth::new(scene.world.grid.clone(), WINDOW_CELLS)));
    let tour = run_mission(&scene.world.grid, scene.start, &mut s, &config, &mut |_| {});
    assert_eq!(tour.outcome, Outcome::Complete);
    assert!(tour.coverage >= 0.99, "coverage {}", tour.coverage);
    let ratio = tour.path_length_m / oracle.path_length_m;
    assert!(ratio <= 1.05, "p2-tour {:.1} m, oracle {:.1} m: {ratio:.3} ×", tour.path_length_m, oracle.path_length_m);
    let r = tour.replans;
    assert!(r.seen + r.reached > r.cleared, "plans followed, not clusters: {r:?}");
}
