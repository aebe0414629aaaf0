"""Grasp quality on a fixed class prior, whatever share of the training labels succeeded.

Training balances positives and negatives (:mod:`nbv_mj.training.dataset`), so the network's
quality is a success probability under a 50 % prior: its odds are the labels' posterior odds
divided by the training set's odds of success. Labels that succeed more often therefore lower
every score for the same chance of success. Under issue 29's physics 39.5 % of the fit grasps
succeed, against 26.5 % under the former physics that the shipped v3 was trained on, which moves
every logit down by logit(0.395) - logit(0.265) = 0.59, and the authors' fixed 0.9 (the
validity check, the stop rule) then passes fewer grasps (docs/model_card.md).

:func:`shift_score_prior` refers a checkpoint's quality to another prior by the prior-shift
correction (Saerens et al., Neural Computation 14(1), 2002): logit(p_train) - logit(p_reference)
is added to the logit of the smoothed quality, the quantity training's loss fits. The offset
is a field of the checkpoint's conventions (``quality_logit_offset``), which detection and
calibration apply (:func:`~nbv_mj.grasping.postprocess.scored_quality`); the weights are
unchanged. Fine-tuning refuses to start from a shifted checkpoint.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

from nbv_mj.errors import InputError
from nbv_mj.grasping.checkpoint import read_checkpoint, save_checkpoint
from nbv_mj.grasping.conventions import Conventions

# The share of v3's fit labels that succeeded (521,957 of 1,968,000, the former physics; its
# checkpoint's metadata). The project's use of the authors' 0.9 was measured with v3's scores:
# the validity check accepts 59.0 % of the scenes with v3 and 57.9 % with the authors' weights.
REFERENCE_POSITIVE_SHARE = 521_957 / 1_968_000
METADATA_KEY = "score_prior"


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def training_positive_share(metadata: dict, source: str | os.PathLike) -> float:
    """The share of positives among the training grasps before balancing, from a checkpoint's
    metadata (``nbv-mj train`` records the counts)."""
    try:
        counts = metadata["counts"]["train"]
        positives, negatives = int(counts["positives_before"]), int(counts["negatives_before"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"checkpoint {source} records no training counts (metadata counts.train); "
                         "shift a checkpoint written by `nbv-mj train`") from None
    if positives <= 0 or negatives <= 0:
        raise InputError(f"checkpoint {source} was trained on {positives} positive and {negatives} "
                         "negative grasps; its prior cannot be shifted")
    return positives / (positives + negatives)


def shift_score_prior(checkpoint: str | os.PathLike, out: str | os.PathLike,
                      reference_share: float = REFERENCE_POSITIVE_SHARE) -> tuple[Path, float]:
    """Write ``checkpoint`` to ``out`` with its quality referred to ``reference_share``.

    Returns:
        The written path and the logit offset its conventions now hold.

    Raises:
        InputError: ``reference_share`` outside (0, 1), ``out`` naming the input, or a
            checkpoint already shifted or without training counts.
    """
    if not 0.0 < reference_share < 1.0:
        raise InputError(f"reference share {reference_share} must lie strictly between 0 and 1; "
                         f"try {REFERENCE_POSITIVE_SHARE:.4f} (v3's labels)")
    source, out = Path(checkpoint), Path(out)
    if out.resolve() == source.resolve():
        raise InputError(f"--out {out} is the input checkpoint; write the shifted one to another file")
    net, metadata, conventions = read_checkpoint(source)
    if conventions.quality_logit_offset != 0:
        made_from = metadata.get(METADATA_KEY, {}).get("shifted_from")
        raise InputError(f"checkpoint {source} is already shifted (from {made_from}); "
                         "shift the checkpoint it was made from")
    train_share = training_positive_share(metadata, source)
    offset = _logit(train_share) - _logit(reference_share)
    metadata[METADATA_KEY] = {"training_positive_share": train_share, "reference_positive_share": reference_share,
                              "shifted_from": str(source)}
    shifted = dataclasses.replace(conventions, quality_logit_offset=offset)
    return save_checkpoint(out, net, metadata, shifted), offset


def refuse_shifted(conventions: Conventions, metadata: dict, source: str | os.PathLike) -> None:
    """Fine-tuning trains on balanced labels, to which a shifted score does not apply: start from
    the checkpoint the shift was made from."""
    if conventions.quality_logit_offset != 0:
        raise InputError(f"--init {source} has a shifted score prior; fine-tune from "
                         f"{metadata.get(METADATA_KEY, {}).get('shifted_from', 'the checkpoint it was made from')} "
                         "and shift the result")
