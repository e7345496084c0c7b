"""Draw an agent going round a building in a run of scenes/urban.toml: the
coverage in one horizontal voxel layer, before and after, with the solids in
grey and the agent's track over the stretch, coloured by time.

    covsim run scenes/urban.toml --out runs/urban400 --t-max 400 --snapshot-every 10
    python scripts/around-building.py runs/urban400 --agent 1 --t0 200 --t1 240 \
        --z 6 --box 85,140,0,55 --out assets/urban-around-building.png

Needs numpy and matplotlib; reads voxels.npy, snapshots/ and trajectory.csv.
"""
import argparse
import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("run", type=Path)
ap.add_argument("--agent", type=int, default=1)
ap.add_argument("--t0", type=float, required=True)
ap.add_argument("--t1", type=float, required=True)
ap.add_argument("--z", type=float, default=6.0, help="height of the layer, m")
ap.add_argument("--box", default=None, help="x0,x1,y0,y1 of the window, m")
ap.add_argument("--out", type=Path, required=True)
a = ap.parse_args()

s = json.loads((a.run / "summary.json").read_text())
g = s["grid"]
lo, h, target = g["min"], g["voxel"], s["target"]
v = np.load(a.run / "voxels.npy")
k = int((a.z - lo[2]) / h)


def snapshot(t):
    snaps = sorted((a.run / "snapshots").glob("field_t*.npy"))
    best = min(snaps, key=lambda p: abs(float(p.stem[7:]) - t))
    return float(best.stem[7:]), np.load(best)


track = []
with open(a.run / "trajectory.csv") as f:
    for r in csv.DictReader(f):
        t = float(r["t"])
        if int(r["agent"]) == a.agent and a.t0 <= t <= a.t1:
            track.append((t, float(r["x"]), float(r["y"]), float(r["z"])))
track = np.array(track)
ny, nx = v.shape[1], v.shape[2]
ext = [lo[0], lo[0] + nx * h, lo[1], lo[1] + ny * h]
fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), constrained_layout=True)
for ax, t in zip(axes, (a.t0, a.t1)):
    ts, q = snapshot(t)
    layer = np.minimum(q[k] / target, 1.0)
    ax.imshow(layer, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
    solid = np.ma.masked_where(v[k] != 1, np.ones_like(layer))
    ax.imshow(solid, origin="lower", extent=ext, cmap=ListedColormap(["0.6"]))
    upto = track[track[:, 0] <= ts]
    sc = ax.scatter(upto[:, 1], upto[:, 2], c=upto[:, 0], cmap="autumn", s=6,
                    vmin=a.t0, vmax=a.t1)
    if len(upto):
        ax.plot(*upto[0, 1:3], "wo", ms=6, mec="k")
        ax.plot(*upto[-1, 1:3], "w^", ms=8, mec="k")
    ax.set_title(f"t = {ts:.0f} s: min(Q, C*)/C* at z = {lo[2] + (k + 0.5) * h:.1f} m")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if a.box:
        x0, x1, y0, y1 = map(float, a.box.split(","))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
fig.colorbar(sc, ax=axes, label=f"agent {a.agent}'s track, t (s); grey: solid", shrink=0.8)
fig.savefig(a.out, dpi=80)
print(a.out)
