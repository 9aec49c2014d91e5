"""Long-format result rows: one metric value a row, per fold (``level`` ``fold``), per test
utterance (``utterance``) and per histogram bin (``histogram``)."""

from __future__ import annotations

from hmjax.eval import motion
from hmjax.protocol.folds import Part

__all__ = []


#: The histograms of :func:`hmjax.eval.motion.motion_histogram` that are scored and stored.
HISTOGRAMS = ("velocity", "acceleration")


HISTOGRAM_BINS = {"velocity": motion.VELOCITY_BINS, "acceleration": motion.ACCELERATION_BINS}


AXES = ("pitch", "yaw", "roll")


def _row(condition, fold, num_states, iteration, metric, value, *, extra=None, **columns):
    """One long-format row (``split="test"``, ``level="fold"`` unless ``columns`` say)."""
    row = dict(
        condition=condition,
        fold=fold,
        num_states=num_states,
        iteration=iteration,
        split="test",
        level="fold",
        utterance="",
        voice="",
        metric=metric,
        value=float(value),
    )
    row.update(columns)
    row.update(extra or {})
    return row


def fold_rows(condition, fold, num_states, iteration, values, split, extra=None):
    """Long-format rows of one condition's aggregate metrics (``level="fold"``)."""
    return [
        _row(condition, fold, num_states, iteration, m, v, split=split, extra=extra)
        for m, v in values.items()
    ]


def utterance_rows(condition, fold, num_states, iteration, per, part: Part, extra=None):
    """Long-format rows of one condition's per-utterance metrics (``level="utterance"``)."""
    return [
        _row(
            condition,
            fold,
            num_states,
            iteration,
            metric,
            v,
            level="utterance",
            utterance=utt,
            voice=voice,
            extra=extra,
        )
        for metric, values in per.items()
        for utt, voice, v in zip(part.ids, part.voices, values, strict=True)
    ]


def histogram_rows(condition, fold, num_states, iteration, hists, extra=None):
    """Long-format rows of normalised motion histograms (``level="histogram"``; ``bin`` is
    each bin's left edge, :data:`hmjax.eval.motion.VELOCITY_BINS` ...)."""
    return [
        _row(
            condition,
            fold,
            num_states,
            iteration,
            f"hist_{kind}",
            value,
            level="histogram",
            bin=float(edge),
            extra=extra,
        )
        for kind, counts in hists.items()
        for edge, value in zip(HISTOGRAM_BINS[kind][:-1], counts, strict=True)
    ]
