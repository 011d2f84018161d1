"""``dije-gym bench vacuum-resistance``: how much more the vacuum cleaner resists moving
sideways than forwards: the wheels (or an anisotropic friction) must make rolling the easy
direction, and this measures by how much.

The cleaner alone on the floor: its grip on a carriage that slides freely in x and y at the
height and orientation the left hand holds it in DIJE/Vacuum-v0 after reset. A constant
horizontal force ``force`` N pushes the carriage along the head's forward axis, then across
it; the resistance is the force over the mean speed of the last half of ``seconds``
(N s/m), so the ratio sideways / forwards is how much harder the head is to move sideways.
"""

from __future__ import annotations

import mujoco
import numpy as np


def measure_resistance(force: float = 5.0, seconds: float = 1.0) -> dict[str, float]:
    import gymnasium as gym

    import dije_gym  # noqa: F401
    from dije_gym.envs.physics import asset_path
    from dije_gym.envs.tools import attach_tool

    env = gym.make("DIJE/Vacuum-v0")
    u = env.unwrapped
    env.reset(seed=0)
    grip = u.data.site("l_grip")
    pos, quat = grip.xpos.copy(), np.zeros(4)
    mujoco.mju_mat2Quat(quat, grip.xmat)
    forward = u.rolling_direction()
    swivel = u.data.joint("tool_swivel").qpos.copy()
    env.close()

    spec = mujoco.MjSpec.from_string(
        f"""<mujoco><option timestep="{u.model.opt.timestep}" integrator="implicitfast"/>
        <worldbody><geom name="floor" type="plane" size="5 5 1"/>
        <body name="carriage" pos="{pos[0]} {pos[1]} {pos[2]}">
          <joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 1 0"/>
          <geom type="sphere" size="0.01" mass="0.5" contype="0" conaffinity="0"/>
          <site name="l_grip" quat="{quat[0]} {quat[1]} {quat[2]} {quat[3]}"/>
        </body></worldbody></mujoco>"""
    )
    spec.modelfiledir = str(asset_path("scene.xml")).rsplit("/", 1)[0]
    attach_tool(spec, "vacuum", "left")
    model = spec.compile()
    out = {}
    for name, direction in (("forward", forward), ("sideways", np.array([-forward[1], forward[0], 0.0]))):
        data = mujoco.MjData(model)
        data.joint("tool_swivel").qpos = swivel
        mujoco.mj_step(model, data, nstep=300)  # settle on the floor
        carriage = model.body("carriage").id
        data.xfrc_applied[carriage, :3] = force * direction
        steps = int(round(seconds / model.opt.timestep))
        mujoco.mj_step(model, data, nstep=steps // 2)
        start = data.xpos[carriage].copy()
        mujoco.mj_step(model, data, nstep=steps - steps // 2)
        speed = float((data.xpos[carriage] - start) @ direction / (seconds / 2))
        out[f"{name}_speed"] = speed
        out[f"{name}_resistance"] = force / max(speed, 1e-9)
    out["ratio"] = out["sideways_resistance"] / out["forward_resistance"]
    return out
