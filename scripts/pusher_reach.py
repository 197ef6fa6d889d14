"""Where can the Pusher arm's tip go at the object's height? A sampled check of
the six goals' feasibility (python with `mujoco`; not part of the tests).

For each goal: the closest the tip gets to it, and to the point 5 cm behind it
(where the tip must be to push the object's centre onto the goal), by random
joint configurations and then hill climbing within the joint ranges, the tip
held within 3 cm of the object's height.

    python scripts/pusher_reach.py
"""
import mujoco
import numpy as np
from pusher_ik import hill_climb

XML = "crates/imitate-mujoco/assets/pusher_v5.xml"
# env/mujoco.rs PusherConfig: goal k's (slide y, slide x) from the goal body's
# origin (0.45, -0.05); the object starts at slide (0, -0.2), i.e. (0.25, -0.05).
GOALS = [(0.0, 0.0), (0.0, -0.43), (0.0, -0.86), (0.2, 0.0), (0.2, -0.43), (0.2, -0.86)]
START = np.array([0.25, -0.05])
HEIGHT = -0.275

m = mujoco.MjModel.from_xml_path(XML)
d = mujoco.MjData(m)
tip = m.body("tips_arm").id
lo, hi = m.jnt_range[:7, 0], m.jnt_range[:7, 1]
rng = np.random.default_rng(0)


def cost(q, x, y):
    d.qpos[:7] = q
    mujoco.mj_kinematics(m, d)
    p = d.xpos[tip]
    return np.hypot(p[0] - x, p[1] - y) + 3 * max(0.0, abs(p[2] - HEIGHT) - 0.03)


def closest(x, y, starts=20, steps=1000):
    best = np.inf
    for _ in range(starts):
        c = lambda q: cost(q, x, y)  # noqa: E731
        q, v = hill_climb(c, rng.uniform(lo, hi), lo, hi, rng, 0.5, steps, 0.01, 0.999)
        best = min(best, v)
    return best


for k, (sy, sx) in enumerate(GOALS):
    g = np.array([0.45 + sx, -0.05 + sy])
    push = g - 0.05 * (g - START) / np.linalg.norm(g - START)
    print(
        f"goal {k} at ({g[0]:+.2f}, {g[1]:+.2f}), {np.linalg.norm(g - START):.2f} m from the start: "
        f"tip reaches within {closest(*g):.3f} m of it, {closest(*push):.3f} m of its push point"
    )
