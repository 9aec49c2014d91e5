"""The synthesis variants a run scores: ``METHOD[+lpHZ][+scaled]`` labels and their specs."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["SYNTHESIS_VARIANTS", "SynthesisSpec", "synthesis_label"]


#: The synthesis variants compared by default (:class:`SynthesisSpec` labels).
SYNTHESIS_VARIANTS = (
    "mmse",
    "mmse+lp4",
    "viterbi+lp4",
    "sample+lp4",
    "mmse_residual+lp4",
    "mmse+lp4+scaled",
)


class SynthesisSpec(NamedTuple):
    """One synthesis variant: a method of :func:`hmjax.synthesize`, an optional low-pass and
    an optional calibrated gain. Its label is ``METHOD[+lpHZ][+scaled]``: ``mmse`` (the
    paper's), ``mmse+lp4`` (4 Hz zero-phase low-pass), ``mmse+lp4+scaled`` (deviations from
    the model's neutral pose scaled per axis so that the training speech's synthesized
    motion has the training head's std, :func:`hmjax.jdbn.synthesis.calibrate_gain`)."""

    method: str
    smooth_hz: float | None = None
    scaled: bool = False

    @property
    def label(self) -> str:
        return synthesis_label(self.method, self.smooth_hz, self.scaled)

    @classmethod
    def parse(cls, label: str) -> SynthesisSpec:
        """The spec of a label (``ValueError`` naming the bad part)."""
        from hmjax.jdbn.synthesis import METHODS

        method, *mods = str(label).split("+")
        if method not in METHODS:
            raise ValueError(f"synthesis {label!r}: method {method!r} is not one of {METHODS}")
        smooth, scaled = None, False
        for mod in mods:
            if mod == "scaled":
                scaled = True
            elif mod.startswith("lp"):
                try:
                    smooth = float(mod[2:])
                except ValueError:
                    smooth = -1.0
                if not 0 < smooth < 60:
                    raise ValueError(f"synthesis {label!r}: {mod!r} needs a cutoff in (0, 60) Hz")
            else:
                raise ValueError(f"synthesis {label!r}: unknown part {mod!r} (lpHZ or scaled)")
        return cls(method, smooth, scaled)


def synthesis_label(method: str, smooth_hz: float | None = None, scaled: bool = False) -> str:
    """The :class:`SynthesisSpec` label of a method, low-pass and gain."""
    label = method + (f"+lp{smooth_hz:g}" if smooth_hz is not None else "")
    return label + ("+scaled" if scaled else "")
