//! The floor-plan model and inference backend of `p2`, `prebased`, `predict`,
//! `predict-eval` and `bench-predict`: which file, which backend, found how.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use p2x_core::explore::registry::{PredictorFactory, PredictorSource};
use p2x_core::predict::{PredictError, Predictor, WINDOW_CELLS};
use p2x_onnx::{init_backend, onnxruntime_candidates, Backend, BackendRequest, OnnxPredictor, SessionPool};

/// The committed floor-plan model (`model/unet5.onnx`, a six-level UNet
/// that replaced FPUNet as the built-in model: better wall F1 and shorter
/// `p2-tour` paths on kth's test split, 3.5 × faster), built into the
/// binary so the main job runs anywhere.
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../../model/unet5.onnx");

/// Name of the built-in model in logs and on the command line.
pub const BUILTIN_NAME: &str = "builtin";

/// The committed model quantised to int8 (`model/quantize.py`).
pub const BUILTIN_INT8_MODEL: &[u8] = include_bytes!("../../model/unet5.int8.onnx");

/// `--model` value of the int8 built-in model.
pub const BUILTIN_INT8_NAME: &str = "builtin-int8";

/// `--model` value of the ground-truth predictor (evaluation only).
pub const GROUND_TRUTH_NAME: &str = "ground-truth";

/// Model and backend arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Floor-plan ONNX model (N×3×128×128 one-hot in, logits out); `builtin` is
    /// the committed model/unet5.onnx, `builtin-int8` its int8
    /// quantisation (model/unet5.int8.onnx), model/fpunet.onnx the paper's
    /// FPUNet; `ground-truth` fills every window
    /// with the simulated world's true cells (evaluation only, `bench`).
    #[arg(long, default_value = BUILTIN_NAME)]
    pub model: String,
    /// Inference backend: auto (ONNX Runtime when its library is found,
    /// else tract), onnxruntime, tract.
    #[arg(long, default_value = "auto")]
    pub backend: String,
    /// ONNX Runtime library (default: $ORT_DYLIB_PATH, the onnxruntime
    /// Python package's, then the system's libonnxruntime.so).
    #[arg(long)]
    pub ort_lib: Option<PathBuf>,
    /// Intra-op threads per model session.
    #[arg(long, default_value_t = 1, value_parser = crate::bounds::threads)]
    pub inference_threads: usize,
    /// Model sessions side by side: the windows of one call are divided
    /// among them, each on a thread of its own (two sessions of one thread
    /// infer more windows a second than one of two threads). Default: the
    /// cores, at most 4, shared by a command's parallel runs.
    #[arg(long, value_parser = crate::bounds::threads)]
    pub inference_sessions: Option<usize>,
}

impl ModelArgs {
    /// The same settings as command-line arguments, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--model".into(),
            self.model.clone(),
            "--backend".into(),
            self.backend.clone(),
            "--inference-threads".into(),
            self.inference_threads.to_string(),
        ];
        if let Some(n) = self.inference_sessions {
            v.extend(["--inference-sessions".into(), n.to_string()]);
        }
        if let Some(lib) = &self.ort_lib {
            v.extend(["--ort-lib".into(), lib.display().to_string()]);
        }
        v
    }

    /// Set up the backend (once per process) and log which one runs.
    pub fn backend(&self) -> Result<&'static Backend> {
        let request = match self.backend.as_str() {
            "auto" => BackendRequest::Auto(onnxruntime_candidates(self.ort_lib.as_ref())),
            "onnxruntime" | "ort" => BackendRequest::OnnxRuntime(onnxruntime_candidates(self.ort_lib.as_ref())),
            "tract" => BackendRequest::Tract,
            other => bail!("unknown --backend `{other}` (auto, onnxruntime, tract)"),
        };
        let first = p2x_onnx::backend().is_none();
        let b = init_backend(&request)?;
        if first {
            if *b == Backend::Tract && self.backend == "auto" {
                tracing::info!("inference on {b}: no ONNX Runtime library found (set ORT_DYLIB_PATH)");
            } else {
                tracing::info!("inference on {b}");
            }
        }
        Ok(b)
    }

    /// The model's bytes and its name.
    fn model_bytes(&self) -> Result<(Arc<Vec<u8>>, String)> {
        if self.model == BUILTIN_NAME {
            return Ok((Arc::new(BUILTIN_MODEL.to_vec()), "builtin model/unet5.onnx".into()));
        }
        if self.model == BUILTIN_INT8_NAME {
            return Ok((Arc::new(BUILTIN_INT8_MODEL.to_vec()), "builtin-int8 model/unet5.int8.onnx".into()));
        }
        let bytes = std::fs::read(&self.model).with_context(|| format!("reading the model {}", self.model))?;
        Ok((Arc::new(bytes), self.model.clone()))
    }

    /// Load the model once (a bad file fails here, before anything runs).
    pub fn load(&self) -> Result<OnnxPredictor> {
        self.backend()?;
        let (bytes, name) = self.model_bytes()?;
        Ok(OnnxPredictor::from_bytes(&bytes, &name, WINDOW_CELLS, self.inference_threads)?)
    }

    /// Sessions per predictor: `--inference-sessions`, or by default the
    /// cores (at most 4) shared by `runs` predictors running at once.
    pub fn sessions(&self, runs: usize) -> usize {
        crate::shared_cores(self.inference_sessions, runs)
    }

    /// A predictor of the model with the sessions and threads asked for
    /// (one session, or a [`SessionPool`]).
    pub fn predictor(&self) -> Result<Box<dyn Predictor>> {
        self.backend()?;
        let (bytes, name) = self.model_bytes()?;
        Ok(build(&bytes, &name, self.sessions(1), self.inference_threads)?)
    }

    /// Where predictions come from: the ground truth, or the model (loaded
    /// once here as a check), for `runs` predictors running at once.
    pub fn source(&self, runs: usize) -> Result<PredictorSource> {
        if self.model == GROUND_TRUTH_NAME {
            tracing::info!("predictor: the ground truth (evaluation only)");
            return Ok(PredictorSource::GroundTruth);
        }
        Ok(PredictorSource::Model(self.factory(runs)?))
    }

    /// A factory of predictors (each with [`ModelArgs::sessions`] sessions,
    /// one set per strategy instance), checked by loading the model once.
    pub fn factory(&self, runs: usize) -> Result<PredictorFactory> {
        let probe = self.load()?;
        let (sessions, threads) = (self.sessions(runs), self.inference_threads);
        tracing::info!("floor-plan model: {}, {sessions} session(s) of {threads} thread(s)", probe.describe());
        let (bytes, name) = self.model_bytes()?;
        Ok(Arc::new(move || build(&bytes, &name, sessions, threads)))
    }
}

/// One session of the model in `bytes`, or a pool of `sessions`.
fn build(bytes: &[u8], name: &str, sessions: usize, threads: usize) -> Result<Box<dyn Predictor>, PredictError> {
    Ok(match sessions {
        0 | 1 => Box::new(OnnxPredictor::from_bytes(bytes, name, WINDOW_CELLS, threads)?),
        n => Box::new(SessionPool::from_bytes(bytes, name, WINDOW_CELLS, n, threads)?),
    })
}
