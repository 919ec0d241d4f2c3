//! Model sessions side by side: the windows of one call are divided among
//! them, each session inferring its share on a thread of its own.
//!
//! FPUNet is a small net whose layers are memory-bound, so the intra-op
//! threads of one session wait on each other at every layer; sessions that
//! each take whole windows do not. On the 2-core dev machine two sessions of
//! one thread infer ~1.2× as many windows a second as one session of two
//! threads (README, issue 14). Each window is inferred on its own (batch 1,
//! the fastest on one thread), and the codes come back in window order, the
//! same as one session gives.

use p2x_core::predict::{PredictError, Predicted, Predictor};

use crate::OnnxPredictor;

/// Several sessions of one model, one thread each per call.
pub struct SessionPool {
    sessions: Vec<OnnxPredictor>,
}

impl SessionPool {
    /// `sessions` sessions (at least one) of the model in `bytes` (named
    /// `label`), each with `threads` intra-op threads.
    pub fn from_bytes(
        bytes: &[u8],
        label: &str,
        window: u32,
        sessions: usize,
        threads: usize,
    ) -> Result<Self, PredictError> {
        let sessions = (0..sessions.max(1))
            .map(|_| OnnxPredictor::from_bytes(bytes, label, window, threads))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { sessions })
    }

    /// Number of sessions.
    pub fn sessions(&self) -> usize {
        self.sessions.len()
    }
}

/// The codes (and with `probabilities` the probabilities, where the model
/// has them) of the windows of `cells` cells in `windows`, with their
/// contexts of `context_cells` cells each (none when 0), inferred one at a
/// time on `session`.
fn one_by_one(
    session: &mut OnnxPredictor,
    windows: &[u8],
    cells: usize,
    contexts: &[u8],
    context_cells: usize,
    probabilities: bool,
) -> Result<Predicted, PredictError> {
    let mut out = Predicted { codes: Vec::with_capacity(windows.len()), probabilities: None };
    for (k, w) in windows.chunks(cells).enumerate() {
        let context = contexts.get(k * context_cells..(k + 1) * context_cells).unwrap_or(&[]);
        let (logits, p) = session.run_with_context(w, context, 1)?;
        out.codes.extend(crate::argmax_codes(&logits, 1, cells));
        if let Some(p) = p.filter(|_| probabilities) {
            out.probabilities.get_or_insert_with(Vec::new).extend(p);
        }
    }
    Ok(out)
}

impl Predictor for SessionPool {
    fn describe(&self) -> String {
        let first = self.sessions.first().map(Predictor::describe).unwrap_or_default();
        format!("{first}, {} sessions", self.sessions.len())
    }
    fn window_cells(&self) -> u32 {
        self.sessions.first().map_or(p2x_core::predict::WINDOW_CELLS, Predictor::window_cells)
    }
    fn predict(&mut self, windows: &[u8], n: usize) -> Result<Vec<u8>, PredictError> {
        self.infer(windows, &self.unknown_contexts(n), n, false).map(|p| p.codes)
    }
    fn predict_probabilities(&mut self, windows: &[u8], n: usize) -> Result<Predicted, PredictError> {
        self.infer(windows, &self.unknown_contexts(n), n, true)
    }
    fn predict_at_probabilities(
        &mut self,
        windows: &[u8],
        centres: &[p2x_core::CellPos],
    ) -> Result<Predicted, PredictError> {
        self.infer(windows, &self.unknown_contexts(centres.len()), centres.len(), true)
    }
    fn context_cells(&self) -> u32 {
        self.sessions.first().map_or(0, Predictor::context_cells)
    }
    fn predict_with_context(
        &mut self,
        windows: &[u8],
        contexts: &[u8],
        centres: &[p2x_core::CellPos],
    ) -> Result<Predicted, PredictError> {
        self.infer(windows, contexts, centres.len(), true)
    }
}

impl SessionPool {
    /// Unknown surroundings for `n` windows (none for a model without a context input).
    fn unknown_contexts(&self, n: usize) -> Vec<u8> {
        vec![0; n * (self.context_cells() as usize).pow(2)]
    }

    /// The windows (and their contexts) divided among the sessions, each
    /// inferring its share on a thread.
    fn infer(
        &mut self,
        windows: &[u8],
        contexts: &[u8],
        n: usize,
        probabilities: bool,
    ) -> Result<Predicted, PredictError> {
        let cells = (self.window_cells() as usize).pow(2);
        let context_cells = (self.context_cells() as usize).pow(2);
        if windows.len() != n * cells || contexts.len() != n * context_cells {
            return Err(PredictError::Inference(format!(
                "{} bytes for {n} windows, {} for their contexts",
                windows.len(),
                contexts.len()
            )));
        }
        let mut out = Predicted { codes: Vec::with_capacity(windows.len()), probabilities: None };
        if n == 0 {
            return Ok(out);
        }
        if cells == 0 {
            return Err(PredictError::Inference("windows of no cells".into()));
        }
        let per_session = n.div_ceil(self.sessions.len());
        std::thread::scope(|scope| {
            let running: Vec<_> = self
                .sessions
                .iter_mut()
                .enumerate()
                .zip(windows.chunks(per_session * cells))
                .map(|((k, session), part)| {
                    let first = (k * per_session * context_cells).min(contexts.len());
                    let last = ((k + 1) * per_session * context_cells).min(contexts.len());
                    let context = &contexts[first..last];
                    scope.spawn(move || one_by_one(session, part, cells, context, context_cells, probabilities))
                })
                .collect();
            let mut complete = true;
            for r in running {
                let part = r.join().map_err(|_| PredictError::Inference("an inference thread panicked".into()))??;
                out.codes.extend(part.codes);
                match part.probabilities {
                    Some(p) => out.probabilities.get_or_insert_with(Vec::new).extend(p),
                    None => complete = false,
                }
            }
            // the probabilities of every window, or none
            if !complete {
                out.probabilities = None;
            }
            Ok(out)
        })
    }
}
