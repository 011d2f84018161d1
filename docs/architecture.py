"""Draw docs/architecture.png: the rooms of dije_gym and the data flow of one step.

Run from the repository root: ``.venv/bin/python docs/architecture.py``. matplotlib only; the
picture is described in docs/architecture.md.

Left: the rooms (packages), each a box listing its modules; an arrow A -> B means A imports B,
and nothing imports upwards (tests/test_architecture.py checks it). Right: what one env step
carries, from the simulation to the pixels, the flow, the estimator, the self label, the
tracker and the controller, and back as an action; the privileged values (info,
ground_truth()) stay on the simulation's side of the dashed red line.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Rectangle  # noqa: E402

OUT = Path(__file__).resolve().parent / "architecture.png"

# One colour per room, used in both panels.
COLOURS = {
    "core": "#cfe3f7",
    "envs": "#d9f0d3",
    "assets": "#eeeeee",
    "controllers": "#fde3c8",
    "rl": "#f6d5e5",
    "bench": "#e5dcf5",
    "cli": "#fff4b8",
    "privileged": "#fbd3d0",
}
EDGE = "#333333"
PRIVILEGED_EDGE = "#c0392b"


def box(ax, x, y, w, h, title, body="", colour="#ffffff", edge=EDGE, size=10, title_size=11, dashed=False):
    """A rounded box with a bold title line and an optional body; returns its centre and size."""
    ax.add_patch(
        FancyBboxPatch(
            (x, y),
            w,
            h,
            boxstyle="round,pad=0.0,rounding_size=0.8",
            facecolor=colour,
            edgecolor=edge,
            linewidth=1.8 if dashed else 1.2,
            linestyle="--" if dashed else "-",
        )
    )
    if body:
        ax.text(x + w / 2, y + h - 1.4, title, ha="center", va="top", fontsize=title_size, weight="bold")
        ax.text(x + w / 2, y + h - 4.3, body, ha="center", va="top", fontsize=size, linespacing=1.35)
    else:
        ax.text(x + w / 2, y + h / 2, title, ha="center", va="center", fontsize=title_size, weight="bold")
    return x, y, w, h


def arrow(ax, start, end, label="", colour=EDGE, dashed=False, rad=0.0, label_at=0.5, offset=(0, 0), size=9):
    ax.add_patch(
        FancyArrowPatch(
            start,
            end,
            arrowstyle="-|>",
            mutation_scale=16,
            linewidth=1.5,
            color=colour,
            linestyle="--" if dashed else "-",
            connectionstyle=f"arc3,rad={rad}",
            shrinkA=2,
            shrinkB=2,
        )
    )
    if label:
        x = start[0] + label_at * (end[0] - start[0]) + offset[0]
        y = start[1] + label_at * (end[1] - start[1]) + offset[1]
        ax.text(
            x,
            y,
            label,
            fontsize=size,
            color=colour,
            ha="center",
            va="center",
            bbox={"facecolor": "white", "edgecolor": "none", "pad": 1.0, "alpha": 0.9},
        )


def path(ax, points, label="", colour=EDGE, label_at=None, size=9):
    """Straight segments through ``points``, an arrow head on the last one."""
    xs, ys = zip(*points[:-1], strict=True)
    ax.plot(xs, ys, color=colour, linewidth=1.5, solid_capstyle="round")
    arrow(ax, points[-2], points[-1], colour=colour)
    if label:
        i = len(points) // 2 - 1 if label_at is None else label_at
        (x0, y0), (x1, y1) = points[i], points[i + 1]
        ax.text(
            (x0 + x1) / 2,
            (y0 + y1) / 2,
            label,
            fontsize=size,
            color=colour,
            ha="center",
            va="center",
            rotation=90 if x0 == x1 else 0,
            bbox={"facecolor": "white", "edgecolor": "none", "pad": 1.0, "alpha": 0.9},
        )


def rooms(ax) -> None:
    """Left panel: the packages and their one-way imports."""
    ax.set_xlim(0, 60)
    ax.set_ylim(0, 100)
    ax.axis("off")
    ax.set_title("Rooms: an arrow A \u2192 B means A imports B; nothing imports upwards", fontsize=13, pad=10)

    cli = box(ax, 12, 88, 36, 9, "CLI", "dije-gym  (baselines/cli.py)", COLOURS["cli"])
    bench = box(
        ax,
        8,
        70,
        44,
        13,
        "bench  (dije_gym.baselines.bench)",
        "env, estimator, estimator_speed, servo, rl,\nvacuum, demo, jobs: tables stamped into docs/",
        COLOURS["bench"],
    )
    controllers = box(
        ax,
        1,
        48,
        27,
        16,
        "controllers",
        "DIJEServo, OracleServo,\nBroydenServo, SparseKalmanServo,\n"
        "RandomPolicy, MotorBabbling,\nmotions (estimator bench)",
        COLOURS["controllers"],
        size=9,
    )
    rl = box(
        ax,
        32,
        48,
        27,
        16,
        "rl",
        "observations: OBS_SETS,\nmake_rl_env, DIJEMapExtractor;\ntrain: PPO / SAC / TD3,\nevaluation",
        COLOURS["rl"],
        size=9,
    )
    envs = box(
        ax,
        1,
        24,
        35,
        18,
        "envs  (dije_gym.envs)",
        "TaskConfig, ServoEnv; Reach, Rake, Vacuum;\nphysics (MuJoCo, OpenGL), self_point,\n"
        "targets, posture, distractor, tools,\nground_truth + gt_cache",
        COLOURS["envs"],
        size=9,
    )
    assets = box(
        ax,
        39,
        27,
        15,
        12,
        "assets",
        "MJCF: humanoid,\nscene, person,\ntools; textures",
        COLOURS["assets"],
        size=9,
    )
    core = box(
        ax,
        1,
        2,
        55,
        16,
        "core  (dije_gym)   no mujoco, no OpenGL",
        "estimator (+ numba _kernels, numpy reference), flow,\n"
        "self_recognition, tracking, wrapper (DIJEWrapper),\n"
        "camera, labels, viz, validation, seeding, tasks (gym ids)",
        COLOURS["core"],
        size=9,
    )

    def top(b, dx=0.5):
        return (b[0] + dx * b[2], b[1] + b[3])

    def bottom(b, dx=0.5):
        return (b[0] + dx * b[2], b[1])

    arrow(ax, bottom(cli), top(bench))
    arrow(ax, bottom(bench, 0.25), top(controllers, 0.6))
    arrow(ax, bottom(bench, 0.75), top(rl, 0.4))
    arrow(
        ax,
        (rl[0], rl[1] + 6),
        (controllers[0] + controllers[2], controllers[1] + 6),
        "scripted\nevaluation",
        size=8,
    )
    arrow(ax, bottom(controllers, 0.5), top(envs, 0.38), "env interface", size=8)
    arrow(ax, bottom(rl, 0.25), top(envs, 0.9), "gym.make", size=8)
    arrow(ax, (envs[0] + envs[2], envs[1] + 9), (assets[0], assets[1] + 6), "loads", size=8)
    arrow(ax, bottom(envs, 0.5), top(core, 0.32))
    # The rooms above the envs use the core too (the wrapper, the task ids, viz).
    path(ax, [(57.5, rl[1]), (57.5, 24), (57.5, core[1] + core[3] + 0.3)])
    ax.text(57.9, 45, "DIJEWrapper, task ids", rotation=90, fontsize=8, ha="left", va="top")
    ax.text(
        28.5,
        20.3,
        "runs on a real robot's camera",
        ha="center",
        fontsize=9,
        style="italic",
        color="#2c5d8a",
    )


def data_flow(ax) -> None:
    """Right panel: one step, from the simulation to the controller and back."""
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.axis("off")
    ax.set_title("Data flow of one step (box colours: the room that holds it)", fontsize=13, pad=10)

    # The privileged side: the simulation's own values and what reads them.
    ax.add_patch(
        Rectangle(
            (70, 1), 29.5, 97, facecolor="#fff5f4", edgecolor=PRIVILEGED_EDGE, linestyle="--", linewidth=1.8
        )
    )
    sim = box(
        ax,
        2,
        76,
        30,
        17,
        "MuJoCo simulation",
        "envs: physics, distractor, tools;\n10 steps of 1/300 s a frame,\nhead-camera render",
        COLOURS["envs"],
        size=9,
    )
    obs = box(
        ax,
        36,
        76,
        30,
        17,
        "observation (obs)",
        "image, joint_pos, joint_delta,\njoint_target, target,\nself_point (the click)",
        COLOURS["envs"],
        size=9,
    )
    truth = box(
        ax,
        72,
        62,
        25.5,
        25,
        "info + ground_truth()",
        "p_self, distance_px, success;\ndepth, labels, body_id,\nexact J, exact flow;\n"
        "self_point_jacobian(),\nmotion_jacobian()",
        COLOURS["privileged"],
        edge=PRIVILEGED_EDGE,
        size=9,
    )

    # The wrapper: flow -> estimator -> self label -> tracker, all core.
    ax.add_patch(
        FancyBboxPatch(
            (7, 36),
            60,
            31,
            boxstyle="round,pad=0.0,rounding_size=1.0",
            facecolor="#eef5fc",
            edgecolor="#2c5d8a",
            linewidth=1.2,
        )
    )
    ax.text(
        37,
        65.3,
        "DIJEWrapper (core): adds its keys to obs",
        ha="center",
        va="top",
        fontsize=10,
        weight="bold",
    )
    flow = box(
        ax,
        8.5,
        38.5,
        13,
        22,
        "optical flow",
        "flow.py\nDIS, Farneback\nor 'gt'\n(px/frame)",
        COLOURS["core"],
        size=8.5,
    )
    est = box(
        ax,
        23.5,
        38.5,
        14,
        22,
        "estimator",
        "estimator.py\nKalman filter\nper pixel:\nJ, p, evidence",
        COLOURS["core"],
        size=8.5,
    )
    label = box(
        ax,
        39.5,
        38.5,
        13,
        22,
        "self label",
        "self_recognition\nk-means on J,\nMotionGate",
        COLOURS["core"],
        size=8.5,
    )
    track = box(
        ax,
        54.5,
        38.5,
        11.5,
        22,
        "tracker",
        "tracking.py\nflow + J dq,\nkey patch:\np_self_est",
        COLOURS["core"],
        size=8.5,
    )
    controller = box(
        ax,
        18,
        8,
        34,
        17,
        "controller",
        "DIJEServo (or a learnt policy):\ndq = k_p J_self\u207a (target \u2212 p_self_est)",
        COLOURS["controllers"],
        size=9.5,
    )
    readers = box(
        ax,
        72,
        8,
        25.5,
        26,
        "who reads it",
        "OracleServo (exact J),\nbenchmarks (metrics),\nRL set 'privileged',\n"
        "flow='gt' (exact flow),\nthe demo's comparison",
        "#ffffff",
        edge=PRIVILEGED_EDGE,
        size=9,
    )

    arrow(ax, (sim[0] + sim[2], sim[1] + 8.5), (obs[0], obs[1] + 8.5))
    ax.text(34, sim[1] + 11.5, "render,\nmeasure", fontsize=8, ha="center", va="bottom")
    path(
        ax,
        [
            (sim[0] + 15, sim[1] + sim[3]),
            (sim[0] + 15, 97.5),
            (truth[0] + 12.75, 97.5),
            (truth[0] + 12.75, truth[1] + truth[3]),
        ],
        "privileged",
        colour=PRIVILEGED_EDGE,
        label_at=1,
        size=8,
    )
    arrow(ax, (obs[0] + 4, obs[1]), (flow[0] + 8, flow[1] + flow[3]), "image", size=8, label_at=0.35)
    arrow(ax, (obs[0] + 13, obs[1]), (est[0] + 9, est[1] + est[3]), "joint_delta", size=8, label_at=0.35)
    arrow(
        ax,
        (obs[0] + 24, obs[1]),
        (track[0] + 7, track[1] + track[3]),
        "self_point,\nimage",
        size=8,
        label_at=0.35,
    )
    arrow(ax, (flow[0] + flow[2], flow[1] + 8), (est[0], est[1] + 8))
    arrow(
        ax,
        (est[0] + est[2], est[1] + 8),
        (label[0], label[1] + 8),
        "J",
        size=8,
        label_at=0.5,
        offset=(0, 2.5),
    )
    arrow(ax, (label[0] + label[2], label[1] + 8), (track[0], track[1] + 8))
    arrow(
        ax,
        (track[0] + 5, track[1]),
        (controller[0] + controller[2] - 6, controller[1] + controller[3]),
        "p_self_est, J_self",
        size=8,
        label_at=0.45,
    )
    path(
        ax,
        [
            (obs[0] + obs[2], obs[1] + 3),
            (68.5, obs[1] + 3),
            (68.5, controller[1] + 8.5),
            (controller[0] + controller[2], controller[1] + 8.5),
        ],
        "target",
        label_at=1,
        size=8,
    )
    path(
        ax,
        [(controller[0], controller[1] + 8.5), (3.5, controller[1] + 8.5), (3.5, sim[1])],
        "action: joint increments",
        label_at=1,
        size=8,
    )
    arrow(
        ax,
        (truth[0] + 4, truth[1]),
        (readers[0] + 4, readers[1] + readers[3]),
        colour=PRIVILEGED_EDGE,
        dashed=True,
    )
    ax.text(
        87,
        48,
        "privileged:\nthe simulation's truth,\nnever in an observation",
        ha="center",
        va="center",
        fontsize=10,
        color=PRIVILEGED_EDGE,
        weight="bold",
    )
    ax.text(
        35,
        2.5,
        "left of the red line: what the camera and the joints give, so a real robot has it",
        ha="center",
        fontsize=9,
        style="italic",
        color="#2c5d8a",
    )


def main() -> Path:
    fig, (left, right) = plt.subplots(1, 2, figsize=(17, 8.6), gridspec_kw={"width_ratios": [0.72, 1.0]})
    rooms(left)
    data_flow(right)
    fig.suptitle("dije_gym: the rooms and the data flow", fontsize=15, weight="bold", y=0.995)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(OUT, dpi=100)
    plt.close(fig)
    return OUT


if __name__ == "__main__":
    print(f"wrote {main()}")
