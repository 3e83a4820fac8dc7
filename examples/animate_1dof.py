"""
The paper's 1-DOF arm: plots and an animation page
==================================================

Simulate the single link tracking q_d = sin 5t under the degree-3 nonlinear H∞
controller on a ±10 % plant, plot the error and the spring twist, and write the
self-contained meshcat animation page.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import fjr_pin as fp
from fjr_pin import viz

robot = fp.load_robot("spong_1dof")
ctrl = fp.HinfTrackingController(robot, fp.Sinusoid(1.0, 5.0), degree=3)
plant = robot.perturbed(relative=0.1, seed=0)
result = fp.simulate(plant, ctrl, 4.0)
m = result.metrics
print(f"gamma = {ctrl.gamma:.3f}, |e|inf = {m['e_linf']:.3g} rad, |du|inf = {m['du_linf']:.3g} N·m")

# %%
# The link error and the spring twist q − θ: the motor leads the link by the twist that
# carries the torque.

n = robot.n_joints
fig, (ax_e, ax_t) = plt.subplots(2, 1, sharex=True, figsize=(7, 4.2))
ax_e.plot(result.t, result.e[:, 0])
ax_e.set_ylabel("e [rad]")
ax_t.plot(result.t, result.x[:, 0] - result.x[:, 2 * n])
ax_t.set_ylabel("q − θ [rad]")
ax_t.set_xlabel("t [s]")
fig.tight_layout()

# %%
# The animation page plays by itself in any browser, without a network: the link opaque,
# the motor as an orange ghost, the reference as a green one.  Here it goes to a
# temporary folder; give any path.

with tempfile.TemporaryDirectory() as tmp:
    page = viz.save_html(robot, result, Path(tmp) / "animation.html")
    print(f"animation page: {page.stat().st_size / 1e6:.2f} MB")
