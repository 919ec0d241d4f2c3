//! Every loader on real files from `../shared/data`, and bad files.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use p2x_core::{Cell, Grid};
use p2x_sim::bench::{parse_manifest, prepare_scene};
use p2x_sim::{load_world, LoadError, WorldFormat};
use p2x_tests::{shared_data, temp_dir};

fn free_m2(g: &Grid) -> f64 {
    g.count(Cell::Free) as f64 * g.resolution_m().powi(2)
}

#[test]
fn p2explore_png_keeps_its_pixels() {
    let path = shared_data().join("p2explore_kth/cluttered/50036893.png");
    let w = load_world(&path, 0.2, None).unwrap();
    assert_eq!(w.format, Some(WorldFormat::P2Explore));
    // 23x40 pixels plus the one-cell border
    assert_eq!((w.grid.width(), w.grid.height()), (25, 42));
    for cell in [Cell::Free, Cell::Occupied, Cell::Unknown] {
        assert!(w.grid.count(cell) > 0, "{cell:?}");
    }
    // the floor plan of the same scene has at least as much free space
    let plan = load_world(&shared_data().join("p2explore_kth/floor_plans/50036893.png"), 0.2, None).unwrap();
    assert!(plan.grid.count(Cell::Free) >= w.grid.count(Cell::Free));
}

#[test]
fn ipa_png_is_detected_and_resampled() {
    let path = shared_data().join("ipa_maps/test_maps/office_a.png");
    let fine = load_world(&path, 0.05, None).unwrap();
    assert_eq!(fine.format, Some(WorldFormat::Ipa));
    let coarse = load_world(&path, 0.2, None).unwrap();
    let (a, b) = (free_m2(&fine.grid), free_m2(&coarse.grid));
    assert!(a > 300.0, "office_a has {a} m² free");
    // walls survive: resampling can only shrink the free area, and not by much
    assert!(b <= a && b > 0.7 * a, "{b} vs {a}");
    let furnished = load_world(&shared_data().join("ipa_maps/test_maps/office_a_furnitures.png"), 0.05, None).unwrap();
    assert!(free_m2(&furnished.grid) < a);
}

#[test]
fn houseexpo_layouts_rasterise_with_their_walls() {
    let dir = shared_data().join("houseexpo/json");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let w = load_world(&path, 0.2, None).unwrap();
        assert_eq!(w.format, Some(WorldFormat::HouseExpo));
        let text = std::fs::read_to_string(&path).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let (min, max) = (&json["bbox"]["min"], &json["bbox"]["max"]);
        let bbox_m2 = (max[0].as_f64().unwrap() - min[0].as_f64().unwrap())
            * (max[1].as_f64().unwrap() - min[1].as_f64().unwrap());
        let free = free_m2(&w.grid);
        assert!(free > 0.2 * bbox_m2 && free < bbox_m2, "{}: {free} m² free in a {bbox_m2} m² box", path.display());
        assert!(w.grid.count(Cell::Occupied) > 0 && w.grid.count(Cell::Unknown) > 0);
        n += 1;
    }
    assert_eq!(n, 5);
}

#[test]
fn r2v_plans_give_closed_apartments() {
    let dir = shared_data().join("r2v/plans");
    let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    for path in names.iter().take(25) {
        let w = load_world(path, 0.2, None).unwrap();
        assert_eq!(w.format, Some(WorldFormat::R2v));
        let free = free_m2(&w.grid);
        // apartments: a few to a few hundred square metres, outside unknown
        assert!(free > 5.0 && free < 1000.0, "{}: {free} m²", path.display());
        assert!(w.grid.count(Cell::Unknown) > 0, "{}: outside must be unknown", path.display());
    }
}

#[test]
fn ros_yaml_and_bare_pgm() {
    let pgm = shared_data().join("ipa_maps/test_maps/map.pgm").canonicalize().unwrap();
    let bare = load_world(&pgm, 0.05, None).unwrap();
    assert_eq!(bare.format, Some(WorldFormat::Pgm));
    let dir = temp_dir("ros");
    let yaml = dir.join("map.yaml");
    std::fs::write(&yaml, format!("image: {}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n", pgm.display())).unwrap();
    let w = load_world(&yaml, 0.05, None).unwrap();
    assert_eq!(w.format, Some(WorldFormat::RosYaml));
    assert_eq!(w.grid, bare.grid);
    assert!(w.grid.count(Cell::Free) > 1000 && w.grid.count(Cell::Unknown) > 1000);
}

#[test]
fn truncated_png_is_a_clear_error() {
    let dir = temp_dir("trunc");
    let bytes = std::fs::read(shared_data().join("p2explore_kth/cluttered/50036893.png")).unwrap();
    let bad = dir.join("cut.png");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let err = load_world(&bad, 0.2, None).unwrap_err();
    assert!(matches!(err, LoadError::Decode { .. }), "{err:?}");
    assert!(err.to_string().contains("cut.png"), "{err}");
    let missing = load_world(&dir.join("nope.png"), 0.2, None).unwrap_err();
    assert!(matches!(missing, LoadError::Io { .. }) && missing.to_string().contains("nope.png"));
    let unknown = load_world(&dir.join("x.bmp"), 0.2, None).unwrap_err();
    assert!(matches!(unknown, LoadError::UnknownFormat { .. }));
    std::fs::write(dir.join("bad.json"), "{\"verts\": [[0, 0]]}").unwrap();
    assert!(load_world(&dir.join("bad.json"), 0.2, None).unwrap_err().to_string().contains("bad.json"));
}

#[test]
fn yaml_pointing_to_a_missing_image_is_a_clear_error() {
    let dir = temp_dir("yaml");
    let yaml = dir.join("broken.yaml");
    std::fs::write(&yaml, "image: does_not_exist.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n").unwrap();
    let err = load_world(&yaml, 0.2, None).unwrap_err();
    assert!(matches!(err, LoadError::MissingImage { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("broken.yaml") && msg.contains("does_not_exist.pgm"), "{msg}");
}

#[test]
fn manifest_start_outside_the_map_names_the_file() {
    let dir = temp_dir("manifest");
    let scene = shared_data().join("p2explore_kth/cluttered/50036893.png").canonicalize().unwrap();
    let manifest = dir.join("m.tsv");
    std::fs::write(&manifest, format!("file\trow\tcol\n{}\t500\t3\n{}\t0\t0\n", scene.display(), scene.display()))
        .unwrap();
    let rows = parse_manifest(&manifest).unwrap();
    let err = prepare_scene(&rows[0], 0.2, 1, None).unwrap_err().to_string();
    assert!(err.contains("50036893.png") && err.contains("outside the map"), "{err}");
    let err = prepare_scene(&rows[1], 0.2, 1, None).unwrap_err().to_string();
    assert!(err.contains("not a free cell"), "{err}");
}

#[test]
fn room_segmentation_matches_ipa_ground_truth_on_office_a() {
    let dir = shared_data().join("ipa_maps/test_maps");
    let params = p2x_core::rooms::segment::SegmentParams::default();
    for map in ["office_a.png", "office_a_furnitures.png"] {
        let s =
            p2x_sim::segeval::evaluate_map(&dir.join(map), &dir.join("office_a_gt_segmentation.png"), &params).unwrap();
        assert!(s.recall >= 0.9 && s.precision >= 0.9, "{map}: {s:?}");
    }
    let err = p2x_sim::segeval::evaluate_map(
        &dir.join("office_a.png"),
        &dir.join("Freiburg52_scan_gt_segmentation.png"),
        &params,
    )
    .unwrap_err();
    assert!(err.to_string().contains("differs"), "{err}");
}
