"""Stage 3, the H∞ solver.

Polynomials, polynomial systems, the game Riccati equation, the HJI solver, design files.
"""

from fjr_pin.hinf.hji import HinfDesign, HinfProblem, optimal_gamma, solve_hji
from fjr_pin.hinf.polynomials import Polynomial
from fjr_pin.hinf.systems import PolynomialSystem

__all__ = [
    "HinfDesign",
    "HinfProblem",
    "Polynomial",
    "PolynomialSystem",
    "optimal_gamma",
    "solve_hji",
]
