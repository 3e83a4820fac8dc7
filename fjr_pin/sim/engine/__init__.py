"""The closed-loop engine: the one loop over hold intervals of the package.

* :mod:`~fjr_pin.sim.engine.steps` — the step rule and the end codes (plain functions the
  compiled interval and the numpy reference both call);
* :mod:`~fjr_pin.sim.engine.rhs` — the plant's right-hand side of one row (the one-joint
  closed form or the compiled articulated-body algorithm);
* :mod:`~fjr_pin.sim.engine.interval` — the compiled hold interval over B ≥ 1 rows
  (DOPRI5, RK4), compiled lazily on first use;
* :mod:`~fjr_pin.sim.engine.reference` — the numpy reference with ``pinocchio.aba``
  (every pair, DOP853 included; disturbance functions; the worst case): the path of the
  problems the kernel does not cover, and the tests' oracle;
* :mod:`~fjr_pin.sim.engine.loop` — :func:`run_rows`, the loop over hold intervals that
  :func:`fjr_pin.simulate`, :func:`fjr_pin.simulate_batch`, the campaigns and the
  region-of-attraction searches drive.
"""

from fjr_pin.sim.engine.loop import run_rows, stepper_for

__all__ = ["run_rows", "stepper_for"]
