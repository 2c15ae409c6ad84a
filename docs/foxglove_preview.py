"""Render docs/foxglove-preview.png: the panels of docs/foxglove-layout.json, drawn with matplotlib.

Not a screenshot of the Foxglove app (none is available offline): the same data drawn the same
way, from an MCAP file of `wmr-drive simulate`, read with the `mcap` reader exactly as Foxglove
would receive it: the 3D panel's top view of `/path/reference` and `/path/driven` (the last
version of every SceneUpdate entity) with the robot at its final `/pose`, and the two plot
panels (`/errors`, `/wheels` over log time).

    python docs/foxglove_preview.py            # simulates the run, then draws it
    python docs/foxglove_preview.py --mcap run.mcap --out preview.png
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from mcap.reader import make_reader

HERE = Path(__file__).resolve().parent
# A 2 m square at 0.2 m/s, from a start 0.3 m off its first side: the convergence and corners show.
TRAJECTORY = '{"kind": "waypoints", "points": [[0, 0], [2, 0], [2, 2], [0, 2], [0, 0]], "speed": 0.2}'


def simulate(out: Path) -> None:
    from wmr_drive.cli import main

    rc = main.main(["simulate", "--config", str(HERE.parent / "config" / "sim.yaml"), "--trajectory", TRAJECTORY,
                    "--duration", "44", "--set", "sim.start_pose=[0.0, -0.3, 0.0]", "--log", str(out), "--json"])
    if rc != 0:
        raise SystemExit(rc)


def read(path: Path) -> dict[str, Any]:
    entities: dict[str, dict[str, Any]] = {"/path/reference": {}, "/path/driven": {}}
    series: dict[str, list[tuple[float, dict[str, Any]]]] = {"/errors": [], "/wheels": [], "/pose": []}
    with path.open("rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
            if channel.topic in entities:
                update = json.loads(message.data)
                for deletion in update["deletions"]:
                    entities[channel.topic].pop(deletion["id"], None)
                for entity in update["entities"]:
                    entities[channel.topic][entity["id"]] = entity  # same id: replaces, as in Foxglove
            elif channel.topic in series:
                series[channel.topic].append((message.log_time / 1e9, json.loads(message.data)))
    return {"entities": entities, **series}


def _draw_entities(ax: Any, entities: dict[str, Any], label: str) -> None:
    for k, entity in enumerate(entities.values()):
        for line in entity["lines"]:
            c = line["color"]
            ax.plot([p["x"] for p in line["points"]], [p["y"] for p in line["points"]],
                    color=(c["r"], c["g"], c["b"], c["a"]), linewidth=1.0 + 60 * line["thickness"],
                    label=label if k == 0 else None)


def draw(data: dict[str, Any], out: Path) -> None:
    fig = plt.figure(figsize=(13, 6.5), dpi=90, layout="constrained", facecolor="#15151e")
    gs = fig.add_gridspec(2, 2, width_ratios=(1.1, 1))
    ax3d, ax_err, ax_wheel = fig.add_subplot(gs[:, 0]), fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 1])
    for ax in (ax3d, ax_err, ax_wheel):
        ax.set_facecolor("#1e1e2a")
        ax.tick_params(colors="#c8c8d0")
        for spine in ax.spines.values():
            spine.set_color("#44445a")
        ax.grid(True, color="#248eff", alpha=0.25)
    _draw_entities(ax3d, data["entities"]["/path/reference"], "/path/reference")
    _draw_entities(ax3d, data["entities"]["/path/driven"], "/path/driven")
    _, last = data["/pose"][-1]
    p, q = last["pose"]["position"], last["pose"]["orientation"]
    yaw = 2 * math.atan2(q["z"], q["w"])
    ax3d.annotate("", xy=(p["x"] + 0.25 * math.cos(yaw), p["y"] + 0.25 * math.sin(yaw)), xytext=(p["x"], p["y"]),
                  arrowprops={"color": "#ff8a3d", "width": 3, "headwidth": 10})
    ax3d.set_aspect("equal", adjustable="datalim")
    ax3d.set_title("3D (top view, frame odom): /path/reference, /path/driven, /pose", color="#e0e0e8")
    ax3d.legend(facecolor="#1e1e2a", labelcolor="#e0e0e8", edgecolor="#44445a")
    t0 = data["/errors"][0][0]
    t = [ts - t0 for ts, _ in data["/errors"]]
    for key, label in (("along_track_m", "/errors.along_track_m"), ("cross_track_m", "/errors.cross_track_m")):
        ax_err.plot(t, [m[key] for _, m in data["/errors"]], label=label)
    ax_err.set_title("Plot: tracking errors [m]", color="#e0e0e8")
    tw = [ts - t0 for ts, _ in data["/wheels"]]
    for wheel in ("right", "left"):
        for key, style in (("rad_s", "-"), ("cmd_rad_s", ":")):
            ax_wheel.plot(tw, [m[wheel][key] for _, m in data["/wheels"]], style, label=f"/wheels.{wheel}.{key}")
    ax_wheel.set_title("Plot: wheel speeds [rad/s]", color="#e0e0e8")
    ax_wheel.set_xlabel("log time since start [s]", color="#c8c8d0")
    for ax in (ax_err, ax_wheel):
        ax.legend(facecolor="#1e1e2a", labelcolor="#e0e0e8", edgecolor="#44445a", fontsize=8, ncol=2)
    fig.suptitle("docs/foxglove-layout.json panels, rendered with matplotlib from the MCAP of a simulated run "
                 "(not a screenshot of the Foxglove app)", color="#e0e0e8", fontsize=11)
    fig.savefig(out, facecolor=fig.get_facecolor())
    plt.close(fig)


def run() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mcap", type=Path, help="an MCAP of `wmr-drive simulate --log` (default: simulate one)")
    parser.add_argument("--out", type=Path, default=HERE / "foxglove-preview.png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.mcap
        if path is None:
            path = Path(tmp) / "run.mcap"
            simulate(path)
        draw(read(path), args.out)
    print(args.out)


if __name__ == "__main__":
    run()
