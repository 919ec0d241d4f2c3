"""Wall (occupied-class) precision, recall and F1 as in the paper's Table I.

Counts are summed over all windows (micro average), once over the cells that
are unknown in the input window and once over the whole window. `p2x
predict-eval` computes the same counts in Rust.
"""

from __future__ import annotations

import numpy as np

UNKNOWN, FREE, OCCUPIED = 0, 1, 2


class WallCounts:
    """True positives, false positives and false negatives of the occupied
    class, over unknown-in-input cells and over all cells."""

    def __init__(self) -> None:
        self.unknown = np.zeros(3, dtype=np.int64)
        self.whole = np.zeros(3, dtype=np.int64)

    def add(self, inputs: np.ndarray, labels: np.ndarray, preds: np.ndarray) -> None:
        """Add a batch of N×H×W code arrays."""
        pred_wall = preds == OCCUPIED
        true_wall = labels == OCCUPIED
        hidden = inputs == UNKNOWN
        for counts, mask in ((self.whole, None), (self.unknown, hidden)):
            tp = pred_wall & true_wall
            fp = pred_wall & ~true_wall
            fn = ~pred_wall & true_wall
            if mask is not None:
                tp, fp, fn = tp & mask, fp & mask, fn & mask
            counts += [int(tp.sum()), int(fp.sum()), int(fn.sum())]

    @staticmethod
    def scores(counts: np.ndarray) -> dict:
        """Precision, recall, F1 from [tp, fp, fn]."""
        tp, fp, fn = (int(v) for v in counts)
        p = tp / (tp + fp) if tp + fp else 0.0
        r = tp / (tp + fn) if tp + fn else 0.0
        f1 = 2 * p * r / (p + r) if p + r else 0.0
        return {"precision": p, "recall": r, "f1": f1, "tp": tp, "fp": fp, "fn": fn}

    def report(self) -> dict:
        """Scores over unknown cells and over the whole window."""
        return {"unknown_cells": self.scores(self.unknown), "whole_window": self.scores(self.whole)}
