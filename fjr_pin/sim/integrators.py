r"""Explicit embedded Runge–Kutta steppers for the zero-order-hold simulation loop.

Inside one hold interval the closed-loop right-hand side is smooth (the input is constant),
so an adaptive explicit pair is run from :math:`t_k` to exactly :math:`t_{k+1}`.  Three
tableaux are offered (``simulate(..., method=...)``):

``"DOPRI5"``
    Dormand–Prince 5(4), 7 stages with FSAL: 6 new evaluations per step.  Error
    :math:`h\sum_i E_i k_i` (5th minus 4th order), step exponent 1/5.
``"RK4"``
    The classical 4th-order Runge–Kutta method (nodes 0, ½, ½, 1, weights 1/6, 1/3, 1/3,
    1/6) with its last evaluation reused (FSAL): 4 new evaluations per step.  The
    embedded 3rd-order solution has the weights ``(1/6, 1/3, 1/3, 0, 1/6)`` on
    ``k_1 … k_4, f(y_{n+1})`` (the unique such solution with ``b̂_4 = 0``; it satisfies
    the four order-3 conditions), so the error estimate is
    :math:`\mathrm{err} = \tfrac{h}{6}\,(k_4 - f(y_{n+1}))`, step exponent 1/4.  Where
    the plant is smooth on the hold interval and one step per interval meets the
    tolerance (e.g. ``rtol = 1e-6`` on a 7-joint chain at 1 kHz), a control interval
    costs 4 ``aba`` calls instead of DOPRI5's 6; at tight tolerances its steps are
    shorter than DOPRI5's and it costs more.
``"DOP853"``
    Dormand–Prince 8(5,3), 12 stages, the last evaluation reused as the next first stage:
    12 new evaluations per step.  Error: Hairer's combination of the 5th- and 3rd-order
    estimates, :math:`\mathrm{err} = h\,\|e_5\|^2 / \sqrt{N(\|e_5\|^2 + 0.01\|e_3\|^2)}`,
    step exponent 1/8.  On stiff springs (motor or link modes of 1e3 rad/s and more at
    ``rtol = 1e-8``) its steps are several times longer, so it needs fewer evaluations.

All use the weighted RMS norm with scale :math:`\mathrm{atol} + \mathrm{rtol}
\max(|y_n|, |y_{n+1}|)` and the step rule of :mod:`fjr_pin.sim.engine.steps` (the step-size
controller and the landing on the end of the interval).

Interface
---------
:func:`get_tableau` (name → :class:`Tableau`).  The engine (:mod:`fjr_pin.sim.engine`)
reads a pair through :meth:`Tableau.coefficient_table` (the compiled interval) or its
arrays (the numpy reference); the DOPRI5 constants are also exported (``DOPRI5_A`` …).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import ParameterError

__all__ = ["DOPRI5_A", "DOPRI5_C", "DOPRI5_E", "METHODS", "Tableau", "get_tableau",
           "sampled_method"]

# ------------------------------------------------------------------ Dormand–Prince 5(4)
DOPRI5_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
DOPRI5_A = [
    np.array([1 / 5]),
    np.array([3 / 40, 9 / 40]),
    np.array([44 / 45, -56 / 15, 32 / 9]),
    np.array([19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]),
    np.array([9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]),
    np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]),
]
#: 5th-order minus embedded 4th-order weights (7 stages, FSAL).
DOPRI5_E = np.array(
    [-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40]
)
@dataclass(frozen=True)
class Tableau:
    """An explicit embedded RK pair whose last evaluation (at y_{n+1}) is the next k₁.

    Attributes
    ----------
    name : str
    order : int
        Order of the propagated solution.
    error_order : int
        q in the step-size exponent 1/(q + 1).
    c : (s,) array
        Nodes.
    a : tuple of arrays
        ``a[i]`` are the weights of stage ``i + 1`` on ``k_0 … k_i``.
    b : (s,) array
        Weights of the solution.
    e : (s + 1,) array
        Error weights on ``k_0 … k_{s−1}, f(y_{n+1})``.
    e3 : (s + 1,) array or None
        Second error estimate (DOP853's 3rd-order one) for Hairer's combined norm.
    """

    name: str
    order: int
    error_order: int
    c: FloatArray
    a: tuple[FloatArray, ...]
    b: FloatArray
    e: FloatArray
    e3: FloatArray | None = None

    @property
    def stages(self) -> int:
        """Number of stages ``s``."""
        return int(self.b.size)

    @property
    def evaluations_per_step(self) -> int:
        """New right-hand-side evaluations per step (the first stage is reused)."""
        return self.stages

    def coefficient_table(self) -> FloatArray:
        """Return the step's weights as one ``(s + 1, s + 2)`` table on ``[y, k_0 … k_s]``.

        With ``k_s = f(y_{n+1})`` the FSAL stage: rows ``0 … s−2`` hold the weights
        ``a[i]`` of the stages ``1 … s−1`` (column 0 is y, the other columns are multiplied
        by h at run time), row ``s−1`` the solution weights b and row ``s`` the error
        weights e (column 0 is 0).
        """
        s = self.stages + 1
        tab = np.zeros((s, s + 1))
        for i, a in enumerate(self.a):
            tab[i, 1 : 2 + i] = a
        tab[s - 2, 1:s] = self.b
        tab[s - 1, 1:] = self.e
        return tab


def _arr(x: tuple[float, ...] | list[float]) -> FloatArray:
    return np.asarray(x, dtype=float)


_DOPRI5 = Tableau(
    name="DOPRI5", order=5, error_order=4, c=DOPRI5_C[:6].copy(),
    a=tuple(DOPRI5_A[:5]), b=DOPRI5_A[5].copy(), e=DOPRI5_E.copy(),
)

# Dormand–Prince 8(5,3) (Hairer, Nørsett & Wanner; the DOP853 code), 12 stages; the
# coefficients are those of scipy.integrate.DOP853, written out to full precision.
_DOP853_C = (
    0.0, 0.05260015195876773, 0.0789002279381516, 0.1183503419072274, 0.2816496580927726,
    0.3333333333333333, 0.25, 0.3076923076923077, 0.6512820512820513, 0.6, 0.8571428571428571,
    1.0
)
_DOP853_A = (
    (
        0.05260015195876773,
    ),
    (
        0.0197250569845379, 0.0591751709536137
    ),
    (
        0.02958758547680685, 0.0, 0.08876275643042054
    ),
    (
        0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792
    ),
    (
        0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242
    ),
    (
        0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125
    ),
    (
        0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328,
        -0.015319437748624402, 0.008273789163814023
    ),
    (
        0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726,
        27.59209969944671, 20.154067550477894, -43.48988418106996
    ),
    (
        0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843,
        21.230051448181193, 15.279233632882423, -33.28821096898486, -0.020331201708508627
    ),
    (
        -0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295,
        -8.149787010746927, -18.52006565999696, 22.739487099350505, 2.4936055526796523,
        -3.0467644718982196
    ),
    (
        2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625, -17.9589318631188,
        27.94888452941996, -2.8589982771350235, -8.87285693353063, 12.360567175794303,
        0.6433927460157636
    ),
)
_DOP853_B = (
    0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
    -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034,
    0.04471061572777259
)
_DOP853_E5 = (
    0.01312004499419488, 0.0, 0.0, 0.0, 0.0, -1.2251564463762044, -0.4957589496572502,
    1.6643771824549864, -0.35032884874997366, 0.3341791187130175, 0.08192320648511571,
    -0.022355307863886294, 0.0
)
_DOP853_E3 = (
    -0.18980075407240762, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
    -5.801203960010585, -0.4226823213237919, -0.1521609496625161, 0.20136540080403034,
    0.02265179219836082, 0.0
)

_DOP853 = Tableau(
    name="DOP853", order=8, error_order=7, c=_arr(_DOP853_C),
    a=tuple(_arr(r) for r in _DOP853_A), b=_arr(_DOP853_B), e=_arr(_DOP853_E5),
    e3=_arr(_DOP853_E3),
)

# classical RK4 with the FSAL evaluation f(y_{n+1}) and the embedded 3rd-order weights
_RK4 = Tableau(
    name="RK4", order=4, error_order=3, c=_arr((0.0, 0.5, 0.5, 1.0)),
    a=(_arr((0.5,)), _arr((0.0, 0.5)), _arr((0.0, 0.0, 1.0))),
    b=_arr((1 / 6, 1 / 3, 1 / 3, 1 / 6)), e=_arr((0.0, 0.0, 0.0, 1 / 6, -1 / 6)),
)

#: The tableaux by name.
METHODS: dict[str, Tableau] = {"DOPRI5": _DOPRI5, "RK4": _RK4, "DOP853": _DOP853}


def get_tableau(method: str | Tableau) -> Tableau:
    """The :class:`Tableau` called ``method`` (or ``method`` itself)."""
    if isinstance(method, Tableau):
        return method
    if method not in METHODS:
        raise ParameterError(
            f"`method` of the sampled mode must be one of {', '.join(METHODS)} (or a "
            f"Tableau), got {method!r}"
        )
    return METHODS[method]


def sampled_method(method: str | Tableau | None) -> Tableau:
    """The pair of the sampled mode that ``method`` names (a :class:`Tableau`, a name or None).

    None, ``"DOPRI5"`` and ``"RK45"`` (scipy's name of the same pair) are DOPRI5; a name the
    sampled mode does not know is refused with the names it knows.
    """
    if method is None or method == "RK45":
        return METHODS["DOPRI5"]
    return get_tableau(method)
