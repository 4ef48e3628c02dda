"""The FAA controller of a trained model, with a membership-width scale.

The tuning's ``sigma_scale`` is relative to the paper's sigma (half the cell width, Eq. 15):
``sigma_scale = 1`` is the paper. ``sb3_tabq`` expresses the same width as a fraction of
the cell width (``faa_sigma_scale``, paper 0.5), so the policy is built with
``model.faa_policy(sigma_scale=0.5 * sigma_scale)``. The scale only changes how a trained
table is read, never the training.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["faa_controller"]


def faa_controller(model: Any, faa: Mapping[str, Any] | None = None) -> Any:
    """``model.faa_policy()`` with its memberships widened by ``faa["sigma_scale"]``.

    The returned policy shares the model's Q-table (later training shows in it).

    :param model: a ``sb3_tabq.TabularQ``
    :param faa: ``{"sigma_scale": float > 0}`` (missing: 1, the paper's sigma)
    :raises ValueError: for a non-positive or non-finite scale
    """
    scale = float((faa or {}).get("sigma_scale", 1.0))
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"faa sigma_scale must be finite and > 0, got {scale}")
    return model.faa_policy(sigma_scale=0.5 * scale)
