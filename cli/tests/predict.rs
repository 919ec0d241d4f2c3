//! FPUNet through the `p2x` binary: the committed model under both
//! backends, clear refusals for missing or corrupt models, and `p2` /
//! `prebased` exploring a dev scene on its predictions.
//!
//! The ONNX Runtime half needs the `onnxruntime` Python wheel (the README
//! set-up and `.ci/run` install it) or `ORT_DYLIB_PATH`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use p2x_core::predict::{window, Predictor};
use p2x_core::{Cell, CellPos};

fn p2x() -> Command {
    Command::new(env!("CARGO_BIN_EXE_p2x"))
}

fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("p2x-predict-{}-{name}", std::process::id()))
}

fn temp(name: &str) -> PathBuf {
    let dir = temp_path(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data").join(rel)
}

/// A one-line manifest in `dir` of a small dev scene with a seeded start.
fn dev_scene_manifest(dir: &Path) -> PathBuf {
    let manifest = dir.join("m.tsv");
    let scene = shared("p2explore_kth/cluttered/0510030939_A_40_1_103.png");
    std::fs::write(&manifest, format!("file\trow\tcol\n{}\t-1\t-1\n", scene.display())).unwrap();
    manifest
}

fn text(out: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// A small data set folder: windows of a dev scene with everything right of
/// the centre column unknown (input), the floor plan (label), and each
/// input's coarse surroundings (96 context cells, `p2x dataset --context 96`).
fn tiny_dataset(dir: &Path) {
    let scene = p2x_sim::load_world(&shared("p2explore_kth/cluttered/50055637.png"), 0.2, None).unwrap();
    let plan = p2x_sim::load_world(&shared("p2explore_kth/floor_plans/50055637.png"), 0.2, None).unwrap();
    let (h, w) = (scene.grid.height(), scene.grid.width());
    let centres: Vec<CellPos> = (0..6).map(|k| CellPos::new(h / 4 + k * h / 12, w / 4 + k * w / 12)).collect();
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let mut cs = Vec::new();
    for c in centres {
        let mut partial = scene.grid.clone();
        for r in 0..h {
            for col in c.col..w {
                partial.set(CellPos::new(r, col), Cell::Unknown);
            }
        }
        xs.push(window(&partial, c, 128));
        ys.push(window(&plan.grid, c, 128));
        cs.push(p2x_core::predict::context_window(&partial, c, 128, 96, 4).unwrap());
    }
    p2x_sim::dataset::write_npy(&dir.join("test_x.npy"), &xs, 128).unwrap();
    p2x_sim::dataset::write_npy(&dir.join("test_y.npy"), &ys, 128).unwrap();
    p2x_sim::dataset::write_npy(&dir.join("test_c.npy"), &cs, 96).unwrap();
}

/// `onnx/testdata/context-tiny.onnx` (`model/make_test_models.py`): an
/// untrained UNet with the coarse-context input.
fn context_tiny() -> Vec<u8> {
    std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../onnx/testdata/context-tiny.onnx")).unwrap()
}

/// A model with a `context` input gets each window's surroundings: the
/// prediction depends on them, a call without them gives unknown
/// surroundings, the probabilities sum to 1, a pool of sessions agrees, and
/// contexts of the wrong size are refused.
#[test]
fn a_context_model_is_fed_each_windows_surroundings() {
    use p2x_core::predict::Predicted;
    let x = tiny_windows_on_onnxruntime("context");
    let c = p2x_sim::dataset::read_npy(&temp_path("context").join("test_c.npy")).unwrap();
    let bytes = context_tiny();
    let mut one = p2x_onnx::OnnxPredictor::from_bytes(&bytes, "context-tiny", 128, 1).unwrap();
    assert_eq!(one.context_cells(), 96);
    let at = vec![CellPos::new(0, 0); x.n];
    let seen = one.predict_with_context(&x.data, &c.data, &at).unwrap();
    let unknown = one.predict_with_context(&x.data, &vec![0; c.data.len()], &at).unwrap();
    let (p, q) = (seen.probabilities.clone().unwrap(), unknown.probabilities.clone().unwrap());
    let gap = p.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(gap > 1e-3, "the surroundings change nothing ({gap})");
    assert_eq!(one.predict(&x.data, x.n).unwrap(), unknown.codes, "no context given = unknown surroundings");
    let cells = 128 * 128;
    for w in p.chunks(3 * cells) {
        for i in 0..cells {
            let sum = w[i] + w[cells + i] + w[2 * cells + i];
            assert!((sum - 1.0).abs() < 1e-5, "cell {i} sums to {sum}");
        }
    }
    let mut pool = p2x_onnx::SessionPool::from_bytes(&bytes, "context-tiny", 128, 2, 1).unwrap();
    assert_eq!(pool.context_cells(), 96);
    let Predicted { codes, probabilities } = pool.predict_with_context(&x.data, &c.data, &at).unwrap();
    let pooled_gap = p.iter().zip(&probabilities.unwrap()).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(codes == seen.codes && pooled_gap < 1e-5, "a pool differs by {pooled_gap}");
    assert!(one.predict_with_context(&x.data, &c.data[1..], &at).is_err());
    assert!(pool.predict_with_context(&x.data, &c.data[1..], &at).is_err());
}

/// The [`tiny_dataset`] input windows (in a temporary folder named after
/// `name`), with ONNX Runtime set up as this process's backend.
fn tiny_windows_on_onnxruntime(name: &str) -> p2x_sim::dataset::WindowArray {
    let libraries = p2x_onnx::onnxruntime_candidates(None);
    p2x_onnx::init_backend(&p2x_onnx::BackendRequest::OnnxRuntime(libraries))
        .expect("ONNX Runtime must be installed (scripts/test.sh installs it)");
    let dir = temp(name);
    tiny_dataset(&dir);
    p2x_sim::dataset::read_npy(&dir.join("test_x.npy")).unwrap()
}

fn eval(dir: &Path, backend: &str, extra: &[&str]) -> (Output, Option<serde_json::Value>) {
    let json = dir.join(format!("{backend}.json"));
    let out = p2x()
        .args(["predict-eval", "--dataset"])
        .arg(dir)
        .args(["--backend", backend, "--batch", "4", "--json"])
        .arg(&json)
        .args(extra)
        .output()
        .unwrap();
    let doc = std::fs::read_to_string(&json).ok().map(|t| serde_json::from_str(&t).unwrap());
    (out, doc)
}

#[test]
#[cfg_attr(not(feature = "tract"), ignore = "needs the tract feature")]
fn the_models_give_the_same_argmax_and_probabilities_under_both_backends() {
    let dir = temp("backends");
    tiny_dataset(&dir);
    // the built-in model (model/unet5.onnx), the paper's FPUNet, and an
    // (untrained) model with the context input, fed the set's test_c.npy
    let fpunet = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../model/fpunet.onnx");
    let context = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../onnx/testdata/context-tiny.onnx");
    for model in ["builtin", fpunet.to_str().unwrap(), context.to_str().unwrap()] {
        let (out, tract) = eval(&dir, "tract", &["--model", model]);
        assert!(out.status.success(), "{}", text(&out));
        assert!(text(&out).contains("tract"), "the backend is logged: {}", text(&out));
        let (out, ort) = eval(&dir, "onnxruntime", &["--model", model]);
        assert!(out.status.success(), "ONNX Runtime must be installed (scripts/test.sh installs it): {}", text(&out));
        let (tract, ort) = (tract.unwrap(), ort.unwrap());
        assert!(ort["backend"].as_str().unwrap().contains("ONNX Runtime"), "{ort}");
        assert_eq!(tract["windows"], 6);
        assert_eq!(
            tract["prediction_checksum"], ort["prediction_checksum"],
            "{model}: argmax differs: {tract} vs {ort}"
        );
        assert_eq!(tract["whole_window"], ort["whole_window"]);
        // a trained model predicts walls in what it has not seen
        assert!(model.contains("context-tiny") || ort["unknown_cells"]["tp"].as_u64().unwrap() > 0, "{ort}");
        // and both engines give it the same probabilities: the same calibration
        for key in ["wall_unknown_cells", "top_class_unknown_cells"] {
            let (t, o) = (&tract["calibration"][key], &ort["calibration"][key]);
            assert!(o["cells"].as_u64().unwrap() > 0 && t["cells"] == o["cells"], "{key}: {t} vs {o}");
            let gap = (t["ece"].as_f64().unwrap() - o["ece"].as_f64().unwrap()).abs();
            assert!(gap < 1e-4, "{model} {key}: ECE {t} vs {o}");
            for (a, b) in t["bins"].as_array().unwrap().iter().zip(o["bins"].as_array().unwrap()) {
                let gap = (a["mean_probability"].as_f64().unwrap() - b["mean_probability"].as_f64().unwrap()).abs();
                assert!(gap < 1e-4, "{model} {key}: bins {a} vs {b}");
            }
        }
    }
}

/// The committed models give per-cell probabilities (`model/probabilities.py`):
/// three planes a window that sum to 1 in every cell, whose argmax is the
/// predicted code (the float model; the int8 one on ≥ 99.9 % of the cells),
/// the same from a pool of sessions as from one.
#[test]
fn the_committed_models_probabilities_sum_to_one_and_give_the_prediction() {
    use p2x_core::predict::Predicted;
    let x = tiny_windows_on_onnxruntime("probabilities");
    let cells = 128 * 128;
    for (file, agreement) in [("fpunet.onnx", 1.0), ("unet5.int8.onnx", 0.999), ("unet.onnx", 1.0), ("unet5.onnx", 1.0)]
    {
        let bytes = std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../model").join(file)).unwrap();
        let mut one = p2x_onnx::OnnxPredictor::from_bytes(&bytes, file, 128, 1).unwrap();
        let Predicted { codes, probabilities } = one.predict_probabilities(&x.data, x.n).unwrap();
        let p = probabilities.unwrap_or_else(|| panic!("{file} gives no probabilities"));
        assert_eq!((codes.len(), p.len()), (x.n * cells, 3 * x.n * cells));
        assert_eq!(codes, one.predict(&x.data, x.n).unwrap(), "{file}");
        let mut same = 0;
        for w in 0..x.n {
            let planes = &p[w * 3 * cells..(w + 1) * 3 * cells];
            for i in 0..cells {
                let (a, b, c) = (planes[i], planes[cells + i], planes[2 * cells + i]);
                assert!([a, b, c].iter().all(|v| (0.0..=1.0).contains(v)), "{file}: {a} {b} {c}");
                assert!((a + b + c - 1.0).abs() < 1e-5, "{file}: window {w} cell {i} sums to {}", a + b + c);
                let best = if a >= b && a >= c {
                    0
                } else if b >= c {
                    1
                } else {
                    2
                };
                same += usize::from(best == codes[w * cells + i]);
            }
        }
        let share = same as f64 / codes.len() as f64;
        assert!(share >= agreement, "{file}: the probabilities' argmax is the code on {share:.5} of the cells");
        let mut pool = p2x_onnx::SessionPool::from_bytes(&bytes, file, 128, 2, 1).unwrap();
        let pooled = pool.predict_probabilities(&x.data, x.n).unwrap();
        let pooled_p = pooled.probabilities.unwrap_or_else(|| panic!("{file}: a pool gives no probabilities"));
        let gap = p.iter().zip(&pooled_p).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(pooled.codes == codes && pooled_p.len() == p.len() && gap < 1e-5, "{file}: a pool differs by {gap}");
    }
}

/// Sessions side by side (`--inference-sessions`) give the codes one
/// session gives, window for window, whatever the number of sessions.
#[test]
fn a_pool_of_sessions_predicts_as_one_session() {
    let x = tiny_windows_on_onnxruntime("pool");
    let bytes = std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../model/fpunet.onnx")).unwrap();
    let mut one = p2x_onnx::OnnxPredictor::from_bytes(&bytes, "fpunet", 128, 1).unwrap();
    let expected = one.predict(&x.data, x.n).unwrap();
    for sessions in [2, 4] {
        let mut pool = p2x_onnx::SessionPool::from_bytes(&bytes, "fpunet", 128, sessions, 1).unwrap();
        assert_eq!(pool.sessions(), sessions);
        assert!(pool.describe().contains(&format!("{sessions} sessions")), "{}", pool.describe());
        assert!(pool.predict(&x.data, x.n).unwrap() == expected, "{sessions} sessions differ from one");
        // a call of fewer windows than sessions, and a wrong length
        let cells = 128 * 128;
        assert!(pool.predict(&x.data[..cells], 1).unwrap() == expected[..cells]);
        assert!(pool.predict(&x.data[..cells - 1], 1).is_err());
    }
}

/// The committed int8 model (`model/quantize.py`) predicts as the float
/// model it was made from: its argmax agrees on ≥ 99 % of the cells of a
/// fixed set of windows, and on ≥ 97 % of the cells unknown in the input
/// (measured: see model/README.md).
#[test]
fn the_int8_model_agrees_with_the_float_model() {
    let x = tiny_windows_on_onnxruntime("int8");
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../model");
    let mut codes = Vec::new();
    for file in ["unet5.onnx", "unet5.int8.onnx"] {
        let mut net = p2x_onnx::OnnxPredictor::from_file(&model.join(file), 128, 1).unwrap();
        let logits = net.logits(&x.data, x.n).unwrap();
        codes.push(p2x_onnx::argmax_codes(&logits, x.n, 128 * 128));
    }
    let agree = |keep: &dyn Fn(usize) -> bool| {
        let cells: Vec<usize> = (0..x.data.len()).filter(|&i| keep(i)).collect();
        cells.iter().filter(|&&i| codes[0][i] == codes[1][i]).count() as f64 / cells.len() as f64
    };
    let (all, unknown) = (agree(&|_| true), agree(&|i| x.data[i] == 0));
    assert!(
        all >= 0.99 && unknown >= 0.97,
        "int8 agrees with float on {all:.4} of cells, {unknown:.4} of unknown ones"
    );
    // and it really is the smaller model: at most two thirds of the float file
    let bytes = |f: &str| std::fs::metadata(model.join(f)).unwrap().len();
    assert!(bytes("unet5.int8.onnx") * 3 < bytes("unet5.onnx") * 2, "int8 file is not smaller");
}

#[test]
#[cfg_attr(not(feature = "tract"), ignore = "needs the tract feature")]
fn missing_or_corrupt_models_are_refused_with_the_reason() {
    let dir = temp("bad");
    tiny_dataset(&dir);
    let (out, _) = eval(&dir, "tract", &["--model", dir.join("nope.onnx").to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(text(&out).contains("reading the model") && text(&out).contains("nope.onnx"), "{}", text(&out));
    let corrupt = dir.join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not an onnx file").unwrap();
    let (out, _) = eval(&dir, "tract", &["--model", corrupt.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(text(&out).contains("not a usable ONNX model"), "{}", text(&out));
    // p2 refuses to start rather than run without prediction
    let manifest = dev_scene_manifest(&dir);
    for strategy in ["p2", "prebased"] {
        let out = p2x()
            .args(["bench", "--manifest"])
            .arg(&manifest)
            .args(["--strategy", strategy, "--backend", "tract", "--model"])
            .arg(&corrupt)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{strategy} ran with a corrupt model: {}", text(&out));
        assert!(text(&out).contains("not a usable ONNX model"), "{}", text(&out));
        assert!(!text(&out).contains("all scenes"), "nothing ran: {}", text(&out));
    }
}

#[test]
fn p2_and_prebased_explore_a_dev_scene_on_predictions() {
    let dir = temp("bench");
    let manifest = dev_scene_manifest(&dir);
    let json = dir.join("runs.json");
    let out = p2x()
        .args(["bench", "--manifest"])
        .arg(&manifest)
        .args(["--strategy", "p2,prebased", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("floor-plan model: builtin model/unet5.onnx on"), "{}", text(&out));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for r in doc["runs"].as_array().unwrap() {
        assert_eq!(r["outcome"], "complete", "{r}");
        assert!(r["coverage"].as_f64().unwrap() >= 0.99, "{r}");
    }
}

#[test]
#[cfg_attr(not(feature = "tract"), ignore = "needs the tract feature")]
fn predict_draws_observed_predicted_and_rooms() {
    let dir = temp("draw");
    // a partial map: the left half of a dev scene
    let scene = p2x_sim::load_world(&shared("p2explore_kth/cluttered/50055637.png"), 0.2, None).unwrap();
    let mut partial = scene.grid.clone();
    let (h, w) = (partial.height(), partial.width());
    for r in 0..h {
        for c in w / 2..w {
            partial.set(CellPos::new(r, c), Cell::Unknown);
        }
    }
    let map = dir.join("partial.txt");
    std::fs::write(&map, partial.to_ascii()).unwrap();
    let png = dir.join("pred.png");
    let out = p2x().arg("predict").arg(&map).arg("--out").arg(&png).args(["--backend", "tract"]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("windows predicted"), "{}", text(&out));
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
}

#[test]
fn the_main_job_runs_p2_across_processes() {
    let dir = temp("explore");
    let (png, json) = (dir.join("run.png"), dir.join("summary.json"));
    let out = p2x()
        .args(["explore", "--building", "small-office", "--strategy", "p2", "--robots", "2", "--out"])
        .arg(&png)
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("floor-plan model: builtin model/unet5.onnx on"), "{}", text(&out));
    assert!(text(&out).contains("coverage         100.00 %"), "{}", text(&out));
    // one prediction per planning pass for both robots, on one session
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let passes = s["pass_prediction_ms"].as_array().unwrap().len();
    assert!(passes >= 1 && passes <= s["decision_ms"].as_array().unwrap().len(), "{s}");
    let (windows, inferred) =
        (s["prediction_windows"][0].as_u64().unwrap(), s["prediction_windows"][1].as_u64().unwrap());
    assert!(windows >= passes as u64 && inferred >= 1 && inferred <= windows, "{s}");
}

#[test]
#[cfg_attr(not(feature = "tract"), ignore = "needs the tract feature")]
fn p2_tour_explores_a_dev_scene_on_both_backends_and_on_the_ground_truth() {
    let dir = temp("tour");
    let manifest = dev_scene_manifest(&dir);
    for model in [&["--backend", "onnxruntime"][..], &["--backend", "tract"], &["--model", "ground-truth"]] {
        let json = dir.join("runs.json");
        let out = p2x()
            .args(["bench", "--manifest"])
            .arg(&manifest)
            .args(["--strategy", "p2-tour,tsp", "--json"])
            .arg(&json)
            .args(model)
            .output()
            .unwrap();
        assert!(out.status.success(), "{model:?}: {}", text(&out));
        let ground_truth = model[0] == "--model";
        assert_eq!(text(&out).contains("p2-tour [ground truth, eval only]"), ground_truth, "{}", text(&out));
        let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        for r in doc["runs"].as_array().unwrap() {
            assert_eq!(r["outcome"], "complete", "{r}");
            assert!(r["coverage"].as_f64().unwrap() >= 0.99, "{r}");
            assert_eq!(r["ground_truth"], ground_truth && r["strategy"] == "p2_tour", "{r}");
        }
    }
    // the ground truth is evaluation only: a coordinator without a world to read refuses it
    let out = p2x().args(["daemon", "--strategy", "p2-tour", "--model", "ground-truth"]).output().unwrap();
    assert!(!out.status.success());
    assert!(text(&out).contains("evaluation only"), "{}", text(&out));
}

#[test]
fn fleet_bench_runs_predictive_fleets_on_one_prediction_per_pass() {
    let dir = temp("fleet");
    let manifest = dev_scene_manifest(&dir);
    let json = dir.join("fleet.json");
    for (model, mark) in [("ground-truth", true), ("builtin", false)] {
        let out = fleet_bench_at_1_and_2(&manifest, &json, &["--strategy", "p2", "--model", model]);
        assert_eq!(out.contains("[ground truth, eval only]"), mark, "{out}");
    }
}

/// `p2x fleet-bench` of one and two robots on `manifest` with `args`: it
/// succeeds and both fleets explore the scene (JSON in `json`); its output.
fn fleet_bench_at_1_and_2(manifest: &Path, json: &Path, args: &[&str]) -> String {
    let out = p2x()
        .args(["fleet-bench", "--manifest"])
        .arg(manifest)
        .args(["--robots", "1,2", "--json"])
        .arg(json)
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{args:?}: {}", text(&out));
    let runs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 2, "{runs:?}");
    let done = |r: &serde_json::Value| r["complete"] == true && r["coverage"].as_f64().unwrap() > 0.95;
    assert!(runs.iter().all(done), "{args:?}: {runs:?}");
    // no fleet beats the floor's reach bound, and the bound is not zero
    for r in runs {
        let (makespan, bound) = (r["makespan_m"].as_f64().unwrap(), r["bound_m"].as_f64().unwrap());
        assert!(bound > 0.0 && makespan >= bound, "{args:?}: {r}");
        let at = |share: &str| r["bound_at_m"][share].as_f64().unwrap();
        assert!(at("p50") <= at("p90") && at("p90") <= at("p99") && at("p99") <= bound, "{r}");
    }
    let text = text(&out);
    assert!(text.contains("bound m, gain ceiling"), "{text}");
    text
}

#[test]
fn fleet_bench_runs_the_daemons_coordinator_and_agents_on_a_fake_clock() {
    let dir = temp("fleet-coordinator");
    let manifest = dev_scene_manifest(&dir);
    let json = dir.join("fleet.json");
    // every fleet strategy, the predictive ones on the committed FPUNet
    for strategy in ["tsp", "nearest", "p2", "prebased", "p2-tour"] {
        let out = fleet_bench_at_1_and_2(&manifest, &json, &["--engine", "coordinator", "--strategy", strategy]);
        assert!(out.contains("coordinator engine"), "{out}");
    }
    // the ground truth through the coordinator (its predictor reads the
    // simulated world): p2-tour's plans go to the agents, on the default engine
    let out = fleet_bench_at_1_and_2(&manifest, &json, &["--strategy", "p2-tour", "--model", "ground-truth"]);
    assert!(out.contains("coordinator engine") && out.contains("ground truth"), "{out}");
    let runs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for r in runs.as_array().unwrap() {
        assert!(r["replans"]["seen"].as_u64().unwrap() > 0, "plans followed and seen: {r}");
    }
}
