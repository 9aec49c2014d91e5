"""Training the conditions' jDBNs: LBG + EM, MAP adaptation, and which condition gets which.

- :func:`train_jdbn`: LBG initialisation + EM on any sequences, one model per iteration.
- :func:`adapt_jdbn`: MAP adaptation of a model (Sec. 4.3), one model per iteration.
- :func:`train_m1`, :func:`train_c2`, :func:`adapt_c3`: those on a fold's data: the
  natural-speech model of M1 and C1, the parallel-corpus model of C2, and M1's model
  adapted on the parallel corpus (C3-1: means, C3-2: means and covariances).
- :func:`train_conditions`: each requested condition's model with its K and iterations
  (:meth:`hmjax.protocol.config.ConditionsConfig.choices`).

Per-iteration models come from one run (:func:`hmjax.fit_batch` /
:func:`hmjax.jdbn.adapt.adapt_batch`
with ``return_history=True``), so the grid needs one run per state count.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import jax
import numpy as np

from hmjax.jdbn.em import fit, fit_batch
from hmjax.jdbn.params import JDBNParams
from hmjax.jdbn.vq import init_lbg
from hmjax.protocol.config import Settings
from hmjax.protocol.folds import USES_NATURAL_MODEL, FoldData, Part, pack_fold

__all__ = [
    "TrainedModel",
    "adapt_c3",
    "adapt_jdbn",
    "train_c2",
    "train_conditions",
    "train_jdbn",
    "train_m1",
]


class TrainedModel(NamedTuple):
    """A condition's model and the K and iteration count it was trained with.

    For C3-1 and C3-2, ``num_iters`` counts MAP iterations (the prior is M1's model).
    """

    params: JDBNParams
    num_states: int
    num_iters: int


def _history(info, n):
    return [jax.tree.map(lambda x, i=i: x[i], info.params_history) for i in range(n)]


def train_jdbn(
    key, speech, head, num_states: int, num_iters: int, settings: Settings, *, packed=None
) -> list[JDBNParams]:
    """LBG initialisation (on a random ``train.init_fraction`` of the utterances, at most
    ``train.init_max_frames`` frames of them, drawn with ``key``) + EM on all frames with
    per-iteration snapshots; returns the list of models.

    ``packed``: the same sequences already packed (:attr:`hmjax.protocol.folds.Part.packed`),
    reused.
    """
    key, key_subset = jax.random.split(key)
    limit = settings.train.init_max_frames
    fraction = settings.train.init_fraction
    init_speech, init_head = speech, head
    if fraction < 1 or (limit is not None and sum(len(x) for x in speech) > limit):
        order = np.random.default_rng(np.asarray(jax.random.key_data(key_subset))).permutation(
            len(speech)
        )
        order = order[: max(1, int(np.ceil(fraction * len(order))))]
        if limit is not None:
            cum = np.cumsum([len(speech[i]) for i in order])
            order = order[: int(np.searchsorted(cum, limit)) + 1]
        init_speech = [speech[i] for i in order]
        init_head = [head[i] for i in order]
    params = init_lbg(key, init_speech, init_head, num_states=num_states)
    options = dict(covariance_reg=settings.model.covariance_reg, return_history=True)
    if packed is None:
        _, info = fit(params, speech, head, num_iters, **options)
    else:
        _, info = fit_batch(
            params, packed.batch, num_iters, features=packed.features, mesh=packed.mesh, **options
        )
    return _history(info, num_iters)


def adapt_jdbn(
    prior, speech, head, num_iters: int, update_covs: bool, settings: Settings, *, packed=None
) -> list[JDBNParams]:
    """MAP adaptation of ``prior`` with per-iteration snapshots (Sec. 4.3)."""
    from hmjax.jdbn.adapt import adapt, adapt_batch

    options = settings.map_options(update_covs)
    if packed is None:
        _, info = adapt(prior, speech, head, num_iters, options, return_history=True)
    else:
        _, info = adapt_batch(
            prior,
            packed.batch,
            num_iters,
            options,
            features=packed.features,
            mesh=packed.mesh,
            return_history=True,
        )
    return _history(info, num_iters)


def _train_on(key, part: Part, num_states, num_iters, settings) -> list[JDBNParams]:
    return train_jdbn(
        key, part.speech, part.head, num_states, num_iters, settings, packed=part.packed
    )


def train_m1(key, fd: FoldData, num_states: int, num_iters: int, settings: Settings):
    """The natural-speech model (M1, C1; the prior of C3) on ``fd``'s natural training
    part, one model per EM iteration."""
    return _train_on(key, fd.natural.train, num_states, num_iters, settings)


def train_c2(key, fd: FoldData, num_states: int, num_iters: int, settings: Settings):
    """C2's model on ``fd``'s parallel corpus (aligned synthetic speech of every voice +
    the original head), one model per EM iteration."""
    return _train_on(key, fd.synthetic.train, num_states, num_iters, settings)


def adapt_c3(prior, fd: FoldData, num_iters: int, update_covs: bool, settings: Settings):
    """``prior`` MAP-adapted on ``fd``'s parallel corpus: C3-1 (means) or, with
    ``update_covs``, C3-2 (means and covariances); one model per MAP iteration."""
    part = fd.synthetic.train
    return adapt_jdbn(
        prior, part.speech, part.head, num_iters, update_covs, settings, packed=part.packed
    )


def train_conditions(
    fd: FoldData,
    conditions: Sequence[str],
    settings: Settings,
    key,
    choices: Mapping[str, tuple[int, int]] | None = None,
) -> dict[str, TrainedModel]:
    """The jDBN of each condition, trained on the fold's training part.

    M1 and C1 share the natural-speech model; C2 is trained on the parallel corpus; C3-1 /
    C3-2 are the natural model MAP-adapted on it. K and iteration counts are
    ``settings.conditions`` unless ``choices`` overrides them (``{condition: (num_states,
    iterations)}``, e.g. from the grid; see
    :meth:`~hmjax.protocol.config.ConditionsConfig.choices`). The training parts are packed
    here unless ``fd`` already has them packed (:func:`~hmjax.protocol.folds.pack_fold`).

    Returns:
        ``{condition: TrainedModel(params, num_states, num_iters)}`` for the requested
        conditions, in their order.
    """
    plan = settings.conditions.choices(choices)
    fd = pack_fold(fd, conditions, test=False)
    key_m1, key_c2 = jax.random.split(key)
    models: dict[str, TrainedModel] = {}
    if USES_NATURAL_MODEL & set(conditions):
        k, iters = plan["M1"]
        models["M1"] = models["C1"] = TrainedModel(
            train_m1(key_m1, fd, k, iters, settings)[-1], k, iters
        )
    if "C2" in conditions:
        k, iters = plan["C2"]
        models["C2"] = TrainedModel(train_c2(key_c2, fd, k, iters, settings)[-1], k, iters)
    for condition, update_covs in (("C3-1", False), ("C3-2", True)):
        if condition in conditions:
            k, iters = plan[condition]
            prior = models["M1"].params
            models[condition] = TrainedModel(
                adapt_c3(prior, fd, iters, update_covs, settings)[-1], k, iters
            )
    return {c: models[c] for c in conditions}
