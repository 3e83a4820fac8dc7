"""
Ten lines: track a sinusoid on the 2-DOF arm
============================================

Load a robot, design a degree-3 nonlinear H∞ tracking controller, and simulate it on a
plant whose parameters are off by up to ±10 %.  The controller only knows the nominal
model; what remains of the tracking error is what the feedback could not remove of the
model mismatch.
"""

import matplotlib.pyplot as plt

import fjr_pin as fp

robot = fp.load_robot("yang_fu_2dof")                                 # K, J: the TOML beside it
ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])               # q_d = offset + A sin ωt
ctrl = fp.HinfTrackingController(robot, ref, gamma="auto", degree=3)  # u = u*(t) + α(x − x*)
plant = robot.perturbed(relative=0.1, seed=0)                         # ±10 % "true" plant
result = fp.simulate(plant, ctrl, 10.0,                               # 1 kHz ZOH, x0 = x*(0)
                     options=fp.SimulationOptions(torque_limit=50.0))
print(f"|e|inf = {result.metrics['e_linf']:.3g} rad, |e|2 = {result.metrics['e_l2']:.3g}")

# %%
# The tracking error of each link and the feedback torque Δu = u − u* (the feedforward u*
# carries the rest of the torque).

fig, (ax_e, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5))
for j in range(robot.n_joints):
    ax_e.plot(result.t, result.e[:, j], label=f"link {j + 1}")
    ax_u.plot(result.t, result.du[:, j], label=f"joint {j + 1}")
ax_e.set_ylabel("e = q − q_d [rad]")
ax_u.set_ylabel("Δu [N·m]")
ax_u.set_xlabel("t [s]")
ax_e.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
ax_u.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
fig.tight_layout()

# %%
# ``result.save("out/ten", value_fn=ctrl.value)`` writes the same run as a folder of plots,
# a self-contained animation page and the data, which ``fjr-pin view out/ten`` serves.
