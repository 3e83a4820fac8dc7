"""What ``fjr-pin simulate DESIGN.npz`` builds from a design file besides the design itself."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from fjr_pin.exceptions import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.hinf.hji import HinfDesign

__all__ = ["linear_table"]


def linear_table(design: HinfDesign, path: str) -> dict[str, Any]:
    """[controller] keys of a linear H∞ design at the file's γ, penalty and point.

    ``state_weight`` is Q = CᵀC of the design's linear output h(x) = Cx (its diagonal when
    Q is diagonal), ``input_weight`` R, ``operating_point`` the q of the recorded x0, so
    ``fjr-pin simulate FILE --controller linear`` solves the linear design of the file's
    own penalty, never the default one.
    """
    meta = design.metadata
    ctrl: dict[str, Any] = {"gamma": float(design.gamma)}
    if "x0" in meta:
        n = design.n_states // 4
        ctrl["operating_point"] = [float(v) for v in np.asarray(meta["x0"])[:n]]
    if design.h.degree > 1:
        raise ParameterError(
            f"design '{path}' has a polynomial output h(x); `simulate` rebuilds linear "
            "penalties only: write an experiment TOML with [controller] output = [...] "
            "and use `fjr-pin run`"
        )
    C = np.asarray(design.h.coeffs[1], dtype=float)
    Q = C.T @ C
    diag = np.allclose(Q, np.diag(np.diag(Q)), rtol=0, atol=1e-12)
    ctrl["state_weight"] = np.diag(Q).tolist() if diag else Q.tolist()
    R = np.asarray(design.R, dtype=float)
    ctrl["input_weight"] = np.diag(R).tolist() if np.allclose(
        R, np.diag(np.diag(R)), rtol=0, atol=1e-12) else R.tolist()
    return ctrl
