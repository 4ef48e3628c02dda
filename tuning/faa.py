"""The FAA controller of a trained model, with a membership-width scale.

``sb3_tabq.FAAPolicy`` fixes the Gaussian sigma of each cell at half the cell width (paper
Eq. 15) and has no parameter to scale it. The scale only changes how a trained table is
read, so it is applied here, on the FAA helper returned by ``model.faa_policy()``: its
per-dimension sigmas (``_sigmas``, a private attribute of ``FAAPolicy``) are multiplied by
``sigma_scale``. A public ``sigma_scale`` argument of ``FAAPolicy`` would make this
independent of that attribute (proposed to the maintainers of ``sb3_tabq``).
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
    :raises ValueError: for a non-positive or non-finite scale, or a policy without sigmas
    """
    scale = float((faa or {}).get("sigma_scale", 1.0))
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"faa sigma_scale must be finite and > 0, got {scale}")
    policy = model.faa_policy()
    if scale != 1.0:
        sigmas = getattr(policy, "_sigmas", None)
        if sigmas is None:
            raise ValueError("this FAAPolicy has no per-cell sigmas (non-Box observations): "
                             "sigma_scale must be 1")
        policy._sigmas = [scale * s for s in sigmas]
    return policy
