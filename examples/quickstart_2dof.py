"""Ten lines: load a URDF, design a degree-3 nonlinear H∞ tracking controller, simulate it on
a ±10 % perturbed plant, and save the result folder (plots, animation, data) to out/ten,
which `fjr-pin view out/ten` opens.

Run from the repository root:  python examples/quickstart_2dof.py
"""

import fjr_pin as fp

robot = fp.FlexibleJointRobot.from_urdf("urdf/yang_fu_2dof.urdf")   # K, J: the TOML beside it
ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])               # q_d = offset + A sin ωt
ctrl = fp.HinfTrackingController(robot, ref, gamma="auto", degree=3)  # u = u*(t) + α(x − x*)
plant = robot.perturbed(relative=0.1, seed=0)                         # ±10 % "true" plant
result = fp.simulate(plant, ctrl, 10.0,                               # 1 kHz ZOH, x0 = x*(0)
                     options=fp.SimulationOptions(torque_limit=50.0))
print(result.metrics)                                                 # e_l2, e_linf, du_l2, …
result.save("out/ten", value_fn=ctrl.value)                           # plots, animation, data
