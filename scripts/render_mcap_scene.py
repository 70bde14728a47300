"""Draws the 3D scene of a kvs MCAP log as a viewer resolves it: every `/scene` entity placed by
composing the `/tf` tree from its frame to the root, at a few times, into one PNG. A check of
what Foxglove's 3D panel shows (the same messages, the same frames), where Foxglove itself is
not at hand.

    python scripts/render_mcap_scene.py out/m16ib_swinging.mcap out/scene.png [--times 0,1,2,4]
"""

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402


def pose(t):
    q = t.get("rotation", t.get("orientation"))
    p = t.get("translation", t.get("position"))
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    return R, np.array([p["x"], p["y"], p["z"]])


def resolve(tf, frame):
    R, p = np.eye(3), np.zeros(3)
    while frame in tf:
        parent, (Rl, pl) = tf[frame]
        R, p = Rl @ R, Rl @ p + pl
        frame = parent
    return R, p


def draw(ax, tf, entities):
    for e in entities:
        Rf, pf = resolve(tf, e["frame_id"])
        for c in e["cylinders"]:
            Rc, pc = pose(c["pose"])
            half = Rc @ np.array([0, 0, c["size"]["z"] / 2])
            a, b = Rf @ (pc - half) + pf, Rf @ (pc + half) + pf
            col = (c["color"]["r"], c["color"]["g"], c["color"]["b"])
            ax.plot(*zip(a, b), color=col, linewidth=6 * c["size"]["x"] / 0.1 + 1)
        for kind, marker in (("cubes", "s"), ("spheres", "o")):
            for c in e[kind]:
                _, pc = pose(c["pose"])
                p = Rf @ pc + pf
                col = (c["color"]["r"], c["color"]["g"], c["color"]["b"])
                ax.scatter(*p, color=col, marker=marker, s=400 * c["size"]["x"] / 0.05 + 10, depthshade=False)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mcap")
    ap.add_argument("png")
    ap.add_argument("--times", default="0,1,2,4")
    a = ap.parse_args()
    want = [float(x) for x in a.times.split(",")]
    tf, frames = {}, []
    with open(a.mcap, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/tf", "/scene"]):
            body = json.loads(message.data)
            t = message.log_time * 1e-9
            if channel.topic == "/tf":
                tf = {x["child_frame_id"]: (x["parent_frame_id"], pose(x)) for x in body["transforms"]}
            elif want and t >= want[0] - 1e-9:
                frames.append((t, dict(tf), body["entities"]))
                want.pop(0)
    fig = plt.figure(figsize=(5 * len(frames), 5))
    for i, (t, tfs, ents) in enumerate(frames):
        ax = fig.add_subplot(1, len(frames), i + 1, projection="3d")
        draw(ax, tfs, ents)
        ax.set_title(f"t = {t:.2f} s")
        ax.set_xlim(-0.2, 1.6)
        ax.set_ylim(-0.9, 0.9)
        ax.set_zlim(0.0, 1.8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
    fig.suptitle("kvs MCAP: /scene entities placed through /tf (arm, tool: blue, workpiece: orange)")
    fig.tight_layout()
    fig.savefig(a.png, dpi=80)


if __name__ == "__main__":
    main()
