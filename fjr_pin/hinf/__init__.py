"""Stage 3, the H∞ solver: polynomials, polynomial systems, the game Riccati equation, the HJI
solver and design files."""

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
