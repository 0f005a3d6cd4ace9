"""Example 01 — the robot model: inverse and direct kinematics, and a workspace figure.

Loads the default robot (``config/par4.yaml``), solves the IGM for a pose (x, y, z [m], plate
angle θ [rad]), closes the DGM from those joints back to the pose, and writes a map of one
workspace slice (reachability, joint-limit margin, singularity margins) to a PNG.

Run: ``tools/run python examples/01_model.py [out.png]`` (default ``workspace_slice.png``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from par4_driver.model import Kinematics, load_robot_config
from par4_driver.model.workspace import plot_workspace_map, workspace_map


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path("workspace_slice.png")
    config = load_robot_config()
    kin = Kinematics(config)

    # IGM: a pose (x, y, z [m], tool yaw [rad]) -> plate angle θ -> joints q [rad]
    yaw = np.radians(30.0)
    X = np.array([0.10, -0.05, -0.62, float(kin.plate_angle(yaw))])
    q = kin.joints_from_pose(X)
    print(f"pose  x, y, z = {X[:3]} m, tool yaw {np.degrees(yaw):.1f} deg (θ = {X[3]:.4f} rad)")
    print(f"IGM   q = {np.round(np.degrees(q), 3)} deg")

    # DGM: joints -> pose (the closed chains solved by Newton from the home pose)
    X_back = kin.pose_from_joints(q)
    err = np.abs(X_back - X).max()
    print(f"DGM   pose = {np.round(X_back, 6)}, round trip error {err:.1e}")
    assert err < 1e-9, "IGM and DGM disagree"

    # a batch at once: the model is vectorised over poses, shape (n, 4)
    rng = np.random.default_rng(0)
    batch = np.column_stack(
        [rng.uniform(-0.2, 0.2, (100, 2)), rng.uniform(-0.7, -0.55, 100), np.zeros(100)]
    )
    report = kin.igm_report(batch)
    print(f"batch {int(report.ok.sum())} of {len(batch)} random poses reachable within limits")

    # the workspace at mid height, θ = 0: what a user checks before building a geometry
    wmap = workspace_map(config, n=41)
    plot_workspace_map(wmap, out, title=config.name)
    inside = np.hypot(*np.meshgrid(wmap.x, wmap.y)) <= wmap.nominal_radius
    print(
        f"map   {100 * wmap.reachable[inside].mean():.1f} % of the nominal disc reachable at "
        f"z = {wmap.z:.3f} m; wrote {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
