"""
A design at an equilibrium: linear and cubic feedback
=====================================================

The paper's single link at its hanging equilibrium: the linearisation, the optimal
attenuation level γ* of linear H∞, and degree-1 and degree-3 designs at γ = 2γ*.  The
cubic design bends its feedback where gravity's sin q departs from q.
"""

import matplotlib.pyplot as plt
import numpy as np

import fjr_pin as fp

robot = fp.load_robot("spong_1dof")
x0, u0 = robot.equilibrium(np.zeros(1))          # x = [q, q̇, θ, θ̇] = 0
lin = robot.linearize(x0, u0)
print("A =\n", np.round(lin.A, 3))
print("open-loop eigenvalues:", np.round(np.linalg.eigvals(lin.A), 3))

sys3 = robot.taylor(x0, u0, degree=3)
gamma_star = fp.optimal_gamma(sys3)
print(f"gamma* = {gamma_star:.4f}")

designs = {d: fp.solve_hji(fp.HinfProblem(sys3, 2 * gamma_star), degree=d) for d in (1, 3)}
print("closed-loop eigenvalues:", np.round(designs[3].closed_loop_eigenvalues, 3))

# %%
# The feedback torque and the value function along a displacement of link and motor
# together (q = θ = s, at rest).

s = np.linspace(-1.5, 1.5, 121)
X = np.zeros((s.size, 4))
X[:, 0] = X[:, 2] = s
fig, (ax_u, ax_v) = plt.subplots(1, 2, figsize=(8, 3.2))
for d, design in designs.items():
    ax_u.plot(s, design.feedback(X)[:, 0], label=f"degree {d}")
    ax_v.plot(s, design.value(X), label=f"degree {d}")
ax_u.set_xlabel("q = θ [rad]")
ax_u.set_ylabel("u(x) [N·m]")
ax_v.set_xlabel("q = θ [rad]")
ax_v.set_ylabel("V(x)")
ax_u.legend()
fig.tight_layout()
