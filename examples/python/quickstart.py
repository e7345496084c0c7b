"""covsim from Python in a minute: run a scene, draw E/E0, show a slice.

    pip install ./python matplotlib
    python examples/python/quickstart.py [--scene scenes/quick.toml] [--t-max 300] [--out quickstart.png]

Without a display (MPLBACKEND=Agg) the figure goes to --out only.
"""

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import covsim

ROOT = Path(__file__).resolve().parents[2]

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--scene", default=str(ROOT / "scenes" / "quick.toml"))
parser.add_argument("--t-max", type=float, default=300.0, help="simulated seconds")
parser.add_argument("--out", default=None, help="save the figure here (PNG)")
args = parser.parse_args()

# A scene, with one key changed as a sweep file would (dotted keys).
scene = covsim.Scene.from_file(args.scene).with_overrides({"planner.u_max": 1.5})
sim = covsim.Simulation(scene, backend="cpu")
reason = sim.run(t_max=args.t_max)  # releases the GIL while Rust steps
summary = sim.summary()
print(f"{scene.source}: stopped by {reason} at t = {sim.t:.1f} s, E/E0 = {sim.error_norm:.4f}")
print("t_90 =", summary["t_90"], "s; effort per agent:", [round(a["effort"], 1) for a in summary["agents"]])

m = sim.metrics()  # the rows of metrics.csv as numpy columns
q = sim.field  # float32 (nz, ny, nx), read-only
lo, hi = scene.domain_min, scene.domain_max
z = min(int((np.mean(sim.agents["position"][:, 2]) - lo[2]) / scene.voxel), q.shape[0] - 1)

fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(15, 4.5))
ax1.semilogy(m["t"], np.maximum(m["error_norm"], 1e-12))
ax1.set_xlabel("t (s)")
ax1.set_ylabel("E / E0")
ax1.set_title("coverage error")
ax1.grid(True, which="both", alpha=0.3)
im = ax2.imshow(q[z], origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), vmin=0, vmax=2 * scene.target)
ax2.scatter(sim.agents["position"][:, 0], sim.agents["position"][:, 1], c="red", s=20)
ax2.set_title(f"Q at z = {lo[2] + (z + 0.5) * scene.voxel:.1f} m")
fig.colorbar(im, ax=ax2)
ax3.imshow(sim.render_slice(axis="z"))  # covsim's own slice render, as RGB
ax3.set_axis_off()
fig.tight_layout()
if args.out:
    fig.savefig(args.out, dpi=80)
    print("wrote", args.out)
plt.show()
