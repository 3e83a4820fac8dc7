"""
A Monte Carlo campaign over perturbed plants
============================================

One controller, designed on the nominal single link, against 16 plants whose
parameters are drawn within ±10 %.  Every sample is seeded on its own, so the drawn
plants do not depend on how the work is split (``executor=`` takes a process pool or a
dask client).
"""

import functools

import matplotlib.pyplot as plt

import fjr_pin as fp

robot = fp.load_robot("spong_1dof")
campaign = fp.monte_carlo(
    robot, functools.partial(fp.HinfTrackingController, degree=3),
    reference=fp.Sinusoid(1.0, 5.0), t_final=1.0, n_samples=16, relative=0.1, seed=0,
)
print(campaign.summary())

# %%
# The peak tracking error of each sample against the drawn spring stiffness factor.

table = campaign.table
key = next(k for k in table if "stiffness" in k)
fig, ax = plt.subplots(figsize=(5, 3.2))
ax.scatter(table[key], table["e_linf"])
ax.set_xlabel(f"{key} (factor)")
ax.set_ylabel("‖e‖∞ [rad]")
fig.tight_layout()
