//! FPUNet inference through `ort`: the workspace's only `unsafe`, its
//! process-wide inference backend, and where ONNX Runtime is looked for.
//! `p2x-core` stays pure; this crate implements its `Predictor`.
//!
//! Two backends, chosen once per process in [`init_backend`], the only place
//! that hands `ort` its API table: ONNX Runtime loaded at run time from a
//! library file (the one the PyPI `onnxruntime` wheel ships), or tract, a
//! pure-Rust ONNX engine (the `tract` feature), when no library is found. Both run the same model
//! file; the caller logs which one runs.
//!
//! [`OnnxPredictor`] feeds batches of windows as one-hot N×3×S×S float
//! tensors (channel k = cells with code k) and takes the argmax of the
//! logits as the predicted code.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::Tensor;

use p2x_core::predict::{PredictError, Predicted, Predictor};

mod pool;
pub use pool::SessionPool;

/// Which inference backend a process asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BackendRequest {
    /// ONNX Runtime from the first of these library files that loads.
    OnnxRuntime(Vec<PathBuf>),
    /// tract (pure Rust).
    Tract,
    /// ONNX Runtime from the first library that loads, else tract.
    Auto(Vec<PathBuf>),
}

/// The backend this process runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Backend {
    /// ONNX Runtime.
    OnnxRuntime {
        /// The library loaded.
        library: PathBuf,
        /// Its version string.
        version: String,
    },
    /// tract.
    Tract,
}

impl Backend {
    /// Short name: `onnxruntime` or `tract`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::OnnxRuntime { .. } => "onnxruntime",
            Self::Tract => "tract",
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::OnnxRuntime { library, version } => write!(f, "ONNX Runtime {version} ({})", library.display()),
            Self::Tract => write!(f, "tract (pure Rust)"),
        }
    }
}

static BACKEND: OnceLock<Backend> = OnceLock::new();
static ENVIRONMENT: OnceLock<ort::environment::Environment> = OnceLock::new();

/// Load ONNX Runtime from `library` and return its version. The library
/// stays loaded for the life of the process (ort keeps its function table).
#[allow(unsafe_code)]
fn load_onnxruntime(library: &Path) -> Result<String, String> {
    // SAFETY: loading ONNX Runtime runs its initialisers, which have no
    // preconditions; `OrtGetApiBase` has the C signature declared by
    // ort-sys; the table it returns is static in the library, which is
    // never unloaded (forgotten below), so the copied function pointers
    // stay valid.
    unsafe {
        let lib = libloading::Library::new(library).map_err(|e| e.to_string())?;
        let get_base: libloading::Symbol<unsafe extern "C" fn() -> *const ort_sys::OrtApiBase> =
            lib.get(b"OrtGetApiBase").map_err(|e| format!("not ONNX Runtime: {e}"))?;
        let base = get_base();
        if base.is_null() {
            return Err("OrtGetApiBase returned null".into());
        }
        let version = std::ffi::CStr::from_ptr(((*base).GetVersionString)()).to_string_lossy().into_owned();
        let api = ((*base).GetApi)(ort_sys::ORT_API_VERSION);
        if api.is_null() {
            return Err(format!("ONNX Runtime {version} does not offer API version {}", ort_sys::ORT_API_VERSION));
        }
        ort::set_api((*api).clone());
        std::mem::forget(lib);
        Ok(version)
    }
}

/// Set up the backend for this process (once; later calls return the
/// backend already chosen, or an error when they ask for another one).
pub fn init_backend(request: &BackendRequest) -> Result<&'static Backend, PredictError> {
    if let Some(b) = BACKEND.get() {
        let compatible = match request {
            BackendRequest::OnnxRuntime(_) => matches!(b, Backend::OnnxRuntime { .. }),
            BackendRequest::Tract => *b == Backend::Tract,
            BackendRequest::Auto(_) => true,
        };
        return if compatible { Ok(b) } else { Err(PredictError::Backend(format!("this process already runs {b}"))) };
    }
    let (libraries, fallback) = match request {
        BackendRequest::OnnxRuntime(l) => (l.as_slice(), false),
        BackendRequest::Tract => (&[][..], true),
        BackendRequest::Auto(l) => (l.as_slice(), true),
    };
    let mut tried = Vec::new();
    let mut chosen = None;
    for lib in libraries {
        match load_onnxruntime(lib) {
            Ok(version) => {
                chosen = Some(Backend::OnnxRuntime { library: lib.clone(), version });
                break;
            }
            Err(e) => tried.push(format!("{}: {e}", lib.display())),
        }
    }
    let backend = match chosen {
        Some(b) => b,
        #[cfg(feature = "tract")]
        None if fallback => {
            ort::set_api(ort_tract::api());
            Backend::Tract
        }
        None if matches!(request, BackendRequest::Tract) => {
            return Err(PredictError::Backend(
                "this p2x is built without tract: rebuild with `cargo build --release --features tract`, or use ONNX Runtime (--backend onnxruntime)"
                    .into(),
            ))
        }
        None if tried.is_empty() => {
            return Err(PredictError::Backend(
                "no ONNX Runtime library given (set ORT_DYLIB_PATH or install the onnxruntime wheel)".into(),
            ))
        }
        None => {
            return Err(PredictError::Backend(format!(
                "ONNX Runtime did not load ({}){}; install it (`python3 -m venv .venv && .venv/bin/pip install onnxruntime==1.31.1`, then P2X_PYTHON=.venv/bin/python) or set ORT_DYLIB_PATH",
                tried.join("; "),
                if fallback { " and this p2x is built without the tract fallback (`--features tract`)" } else { "" },
            )))
        }
    };
    let env = ort::init().with_name("p2x").build().map_err(|e| PredictError::Backend(e.to_string()))?;
    let _ = ENVIRONMENT.set(env);
    Ok(BACKEND.get_or_init(|| backend))
}

/// The backend chosen by [`init_backend`], if any.
pub fn backend() -> Option<&'static Backend> {
    BACKEND.get()
}

/// FPUNet (or any model with the same contract) in an `ort` session.
pub struct OnnxPredictor {
    session: Session,
    input: String,
    label: String,
    window: u32,
    /// Side of the model's second input, the window's coarse surroundings
    /// (named [`CONTEXT`]); 0 when it has none.
    context: u32,
}

/// The name of a model's second input, a window's coarse surroundings
/// (`p2x_core::predict::context_window`, one-hot like the window).
pub const CONTEXT: &str = "context";

/// One-hot N×3×S×S floats of `n` code planes of `cells` cells each.
fn one_hot(codes: &[u8], cells: usize) -> Vec<f32> {
    let mut input = vec![0f32; codes.len() * 3];
    for (k, w) in codes.chunks(cells).enumerate() {
        for (i, &code) in w.iter().enumerate() {
            input[(k * 3 + usize::from(code.min(2))) * cells + i] = 1.0;
        }
    }
    input
}

impl OnnxPredictor {
    /// Load the model file at `path` (see [`OnnxPredictor::from_bytes`]).
    pub fn from_file(path: &Path, window: u32, threads: usize) -> Result<Self, PredictError> {
        let bytes = std::fs::read(path)
            .map_err(|e| PredictError::Model { path: path.display().to_string(), reason: e.to_string() })?;
        Self::from_bytes(&bytes, &path.display().to_string(), window, threads)
    }

    /// Load a model from `bytes` (named `label` in errors and logs) with
    /// `threads` intra-op threads and check it on one empty window. Fails
    /// with [`PredictError::Model`] when the bytes are not a usable model,
    /// [`PredictError::Backend`] when [`init_backend`] was not called.
    pub fn from_bytes(bytes: &[u8], label: &str, window: u32, threads: usize) -> Result<Self, PredictError> {
        let model_err = |reason: String| PredictError::Model { path: label.to_string(), reason };
        let env = ENVIRONMENT
            .get()
            .ok_or_else(|| PredictError::Backend("no inference backend set up (init_backend)".into()))?;
        let session = Session::builder(env)
            .and_then(|b| b.with_optimization_level(GraphOptimizationLevel::All).map_err(Into::into))
            .and_then(|b| b.with_intra_threads(threads.max(1)).map_err(Into::into))
            .and_then(|mut b| b.commit_from_memory(bytes))
            .map_err(|e| model_err(format!("not a usable ONNX model: {e}")))?;
        let input = session
            .inputs()
            .iter()
            .find(|o| o.name() != CONTEXT)
            .map(|o| o.name().to_string())
            .ok_or_else(|| model_err("the model has no input".into()))?;
        let context = match session.inputs().iter().find(|o| o.name() == CONTEXT) {
            None => 0,
            Some(o) => match o.dtype().tensor_shape().map(|s| s.to_vec()).as_deref() {
                Some([_, 3, h, w]) if h == w && *h > 0 && *h <= 4096 => *h as u32,
                other => return Err(model_err(format!("its {CONTEXT} input has shape {other:?}, not N×3×C×C"))),
            },
        };
        let mut p = Self { session, input, label: label.to_string(), window, context };
        let probe = vec![0u8; (window * window) as usize];
        let probe_context = vec![0u8; (context * context) as usize];
        p.run_with_context(&probe, &probe_context, 1)
            .map_err(|e| model_err(format!("does not take a 1×3×{window}×{window} window (context {context}): {e}")))?;
        Ok(p)
    }

    /// Raw logits for `n` windows (N×3×S×S, row-major).
    pub fn logits(&mut self, windows: &[u8], n: usize) -> Result<Vec<f32>, PredictError> {
        self.run(windows, n).map(|(logits, _)| logits)
    }

    /// Logits and, when the model has the output `probabilities`
    /// (`model/probabilities.py`), the probabilities, for `n` windows
    /// (each N×3×S×S, row-major).
    /// A model with a [`CONTEXT`] input is given unknown surroundings
    /// ([`OnnxPredictor::run_with_context`] gives it the real ones).
    pub fn run(&mut self, windows: &[u8], n: usize) -> Result<(Vec<f32>, Option<Vec<f32>>), PredictError> {
        let unknown = vec![0u8; n * (self.context as usize).pow(2)];
        self.run_with_context(windows, &unknown, n)
    }

    /// [`OnnxPredictor::run`] with each window's coarse surroundings
    /// (`context_cells()`² codes a window, end to end); ignored by a model
    /// without a [`CONTEXT`] input.
    pub fn run_with_context(
        &mut self,
        windows: &[u8],
        contexts: &[u8],
        n: usize,
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), PredictError> {
        let s = self.window as usize;
        let cells = s * s;
        if windows.len() != n * cells {
            return Err(PredictError::Inference(format!("{} bytes for {n} windows of {s}×{s}", windows.len())));
        }
        let c = self.context as usize;
        if c > 0 && contexts.len() != n * c * c {
            return Err(PredictError::Inference(format!(
                "{} context bytes for {n} contexts of {c}×{c}",
                contexts.len()
            )));
        }
        let err = |e: ort::Error| PredictError::Inference(e.to_string());
        let tensor = Tensor::from_array(([n, 3, s, s], one_hot(windows, cells))).map_err(err)?;
        let outputs = if c > 0 {
            let context = Tensor::from_array(([n, 3, c, c], one_hot(contexts, c * c))).map_err(err)?;
            self.session.run(ort::inputs![self.input.as_str() => tensor, CONTEXT => context]).map_err(err)?
        } else {
            self.session.run(ort::inputs![self.input.as_str() => tensor]).map_err(err)?
        };
        let expected = [n as i64, 3, s as i64, s as i64];
        let plane = |value: &ort::value::DynValue, what: &str| -> Result<Vec<f32>, PredictError> {
            let (shape, data) = value.try_extract_tensor::<f32>().map_err(err)?;
            if **shape != expected {
                return Err(PredictError::Inference(format!("{what} of shape {shape:?}, expected {expected:?}")));
            }
            Ok(data.to_vec())
        };
        let logits = plane(&outputs[0], "logits")?;
        let probabilities = match outputs.get(PROBABILITIES) {
            Some(p) => Some(plane(p, PROBABILITIES)?),
            None => None,
        };
        Ok((logits, probabilities))
    }
}

/// The name of a model's probability output (a softmax of the logits over
/// the class axis).
pub const PROBABILITIES: &str = "probabilities";

/// Argmax over the 3 class planes of N×3×S×S logits (ties: lower code).
pub fn argmax_codes(logits: &[f32], n: usize, cells: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(n * cells);
    for k in 0..n {
        let planes = &logits[k * 3 * cells..(k + 1) * 3 * cells];
        for i in 0..cells {
            let (a, b, c) = (planes[i], planes[cells + i], planes[2 * cells + i]);
            out.push(if a >= b && a >= c {
                0
            } else if b >= c {
                1
            } else {
                2
            });
        }
    }
    out
}

impl Predictor for OnnxPredictor {
    fn describe(&self) -> String {
        let backend = BACKEND.get().map_or_else(|| "no backend".to_string(), ToString::to_string);
        format!("{} on {backend}", self.label)
    }
    fn window_cells(&self) -> u32 {
        self.window
    }
    fn predict(&mut self, windows: &[u8], n: usize) -> Result<Vec<u8>, PredictError> {
        let cells = (self.window * self.window) as usize;
        let logits = self.logits(windows, n)?;
        Ok(argmax_codes(&logits, n, cells))
    }
    fn predict_probabilities(&mut self, windows: &[u8], n: usize) -> Result<Predicted, PredictError> {
        let cells = (self.window * self.window) as usize;
        let (logits, probabilities) = self.run(windows, n)?;
        Ok(Predicted { codes: argmax_codes(&logits, n, cells), probabilities })
    }
    fn predict_at_probabilities(
        &mut self,
        windows: &[u8],
        centres: &[p2x_core::CellPos],
    ) -> Result<Predicted, PredictError> {
        self.predict_probabilities(windows, centres.len())
    }
    fn context_cells(&self) -> u32 {
        self.context
    }
    fn predict_with_context(
        &mut self,
        windows: &[u8],
        contexts: &[u8],
        centres: &[p2x_core::CellPos],
    ) -> Result<Predicted, PredictError> {
        let cells = (self.window * self.window) as usize;
        let (logits, probabilities) = self.run_with_context(windows, contexts, centres.len())?;
        Ok(Predicted { codes: argmax_codes(&logits, centres.len(), cells), probabilities })
    }
}

/// Where ONNX Runtime may be, in the order tried.
pub fn onnxruntime_candidates(explicit: Option<&PathBuf>) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Some(p) = explicit {
        v.push(p.clone());
        return v;
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        v.push(PathBuf::from(p));
    }
    if let Some(dir) = python_onnxruntime_dir() {
        if let Ok(entries) = std::fs::read_dir(dir.join("capi")) {
            let mut libs: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("libonnxruntime.so")))
                .collect();
            libs.sort();
            v.extend(libs);
        }
    }
    v.push(PathBuf::from("libonnxruntime.so"));
    v
}

/// The installed `onnxruntime` Python package's folder, asked of python3.
fn python_onnxruntime_dir() -> Option<PathBuf> {
    let python = std::env::var_os("P2X_PYTHON").unwrap_or_else(|| "python3".into());
    let out = std::process::Command::new(python)
        .args(["-c", "import os, onnxruntime; print(os.path.dirname(onnxruntime.__file__))"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    out.status.success().then(|| PathBuf::from(text.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_picks_the_largest_plane_per_cell() {
        // 1 window of 2 cells: planes [unknown, free, occupied]
        let logits = [0.1, 5.0, 0.9, 1.0, 0.3, 0.2];
        assert_eq!(argmax_codes(&logits, 1, 2), vec![1, 0]);
    }
}
