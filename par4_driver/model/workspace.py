"""Workspace maps: how a user checks a geometry before building it.

``workspace_map`` evaluates a grid of poses (reachability, joint-limit margin, singularity margins,
condition number); ``plot_workspace_map`` draws it to a PNG; ``check_workspace_reachable`` is the
load-time rule that the nominal workspace is reachable within the joint limits.

Command line: ``python -m par4_driver.model.workspace [config.yaml] [out.png]``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from par4_driver.errors import ConfigError, KinematicsError
from par4_driver.model.config import RobotConfig, RobotType, load_robot_config
from par4_driver.model.robot import robot_kinematics

__all__ = [
    "WorkspaceMap",
    "check_workspace_reachable",
    "nominal_workspace_samples",
    "plot_workspace_map",
    "random_workspace_poses",
    "workspace_map",
]

F64 = NDArray[np.float64]


def nominal_workspace_samples(
    config: RobotConfig, *, n_radial: int = 6, n_angle: int = 16, n_z: int = 6, n_theta: int = 3
) -> F64:
    """Poses (n, 4) filling the nominal cylinder and its boundary, at several plate angles."""
    ws = config.workspace
    r = np.linspace(0.0, ws.diameter / 2, n_radial)
    phi = np.linspace(0.0, 2 * np.pi, n_angle, endpoint=False)
    z = np.linspace(ws.z_min, ws.z_max, n_z)
    th = np.linspace(ws.theta_min, ws.theta_max, n_theta)
    R, P, Z, T = np.meshgrid(r, phi, z, th, indexing="ij")
    X = np.stack([R * np.cos(P), R * np.sin(P), Z, T], axis=-1).reshape(-1, 4)
    return np.unique(np.round(X, 12), axis=0)


def random_workspace_poses(config: RobotConfig, n: int, seed: int = 0) -> F64:
    """n poses (n, 4) uniform in the nominal cylinder, θ uniform in its range (fixed seed)."""
    rng = np.random.default_rng(seed)
    ws = config.workspace
    r = ws.diameter / 2 * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack(
        [
            r * np.cos(phi),
            r * np.sin(phi),
            rng.uniform(ws.z_min, ws.z_max, n),
            rng.uniform(ws.theta_min, ws.theta_max, n),
        ]
    )


def check_workspace_reachable(config: RobotConfig) -> None:
    """Raise ``ConfigError`` unless every nominal-workspace pose is reachable within joint limits.

    The message names the offending pose, chain and the parameter to change.
    """
    kin = robot_kinematics(config)
    X = nominal_workspace_samples(config)
    rep = kin.igm_report(X)
    g, lim = config.geometry, config.joint_limits
    if not np.all(rep.reachable):
        n, i = np.argwhere(~rep.reachable)[0]
        try:  # the model's own reason (a chain's reach, the Héli4's screw, a Dual4 level)
            kin.joints_from_pose(X[n], check_limits=False)
            why = f"chain {i + 1} cannot reach pose {np.round(X[n], 4).tolist()}"
        except KinematicsError as err:
            why = str(err)
        if config.robot_type is RobotType.DUAL4:
            what = "dual4: the legs and arms do not reach the nominal workspace"
        else:  # the Par4's and the Héli4's arms and forearms are the geometry section's
            what = (
                f"geometry.forearm_length = {g.forearm_length} (with arm_length = "
                f"{g.arm_length}): forearm too short to reach the nominal workspace"
            )
        raise ConfigError(
            f"{what}: {why} (workspace diameter {config.workspace.diameter} m, "
            f"z in [{config.workspace.z_min}, {config.workspace.z_max}] m)"
        )
    if not np.all(rep.within_limits):
        n, i = np.argwhere(~rep.within_limits)[0]
        raise ConfigError(
            f"joint_limits = [{math.degrees(lim.position_min):.1f}, "
            f"{math.degrees(lim.position_max):.1f}] deg: the nominal workspace needs "
            f"joint_{i + 1} "
            f"= {math.degrees(rep.q[n, i]):.2f} deg at pose {np.round(X[n], 4).tolist()}"
        )


@dataclass(frozen=True, slots=True)
class WorkspaceMap:
    """A horizontal slice of the workspace at height z and plate angle θ.

    Attributes:
        x, y: grid axes [m], shapes (nx,), (ny,).
        z, theta: the slice [m], [rad].
        reachable: every chain closes and every joint is within limits, shape (ny, nx).
        joint_limit_margin: min over joints of the distance to a position limit [rad], (ny, nx).
        serial, parallel, internal: singularity margins in [0, 1], (ny, nx) (NaN if unreachable).
        condition: condition number of the scaled Jacobian, (ny, nx).
        nominal_radius: radius of the nominal cylinder [m].
    """

    x: F64
    y: F64
    z: float
    theta: float
    reachable: NDArray[np.bool_]
    joint_limit_margin: F64
    serial: F64
    parallel: F64
    internal: F64
    condition: F64
    nominal_radius: float


def workspace_map(
    config: RobotConfig,
    *,
    z: float | None = None,
    theta: float = 0.0,
    half_width: float | None = None,
    n: int = 81,
) -> WorkspaceMap:
    """Evaluate an n×n grid of poses at height z [m] (default mid-workspace) and plate angle θ."""
    ws = config.workspace
    z = 0.5 * (ws.z_min + ws.z_max) if z is None else z
    half = 0.75 * ws.diameter if half_width is None else half_width
    xs = np.linspace(-half, half, n)
    ys = np.linspace(-half, half, n)
    Xg, Yg = np.meshgrid(xs, ys)
    X = np.stack([Xg.ravel(), Yg.ravel(), np.full(Xg.size, z), np.full(Xg.size, theta)], axis=1)
    kin = robot_kinematics(config)
    rep = kin.igm_report(X)
    ok = rep.ok
    lim = config.joint_limits
    margin = np.min(np.minimum(rep.q - lim.position_min, lim.position_max - rep.q), axis=1)
    shape = Xg.shape
    fields = {
        k: np.full(X.shape[0], np.nan) for k in ("serial", "parallel", "internal", "condition")
    }
    if np.any(ok):
        m = kin.singularity_margins(X[ok], rep.q[ok])
        for k in fields:
            fields[k][ok] = getattr(m, k)
    return WorkspaceMap(
        x=xs,
        y=ys,
        z=z,
        theta=theta,
        reachable=ok.reshape(shape),
        joint_limit_margin=np.where(ok, margin, np.nan).reshape(shape),
        **{k: v.reshape(shape) for k, v in fields.items()},
        nominal_radius=ws.diameter / 2,
    )


def plot_workspace_map(wmap: WorkspaceMap, path: str | Path, title: str = "") -> Path:
    """Draw reachability, joint-limit margin, singularity margins and conditioning to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("joint-limit margin [deg]", np.degrees(wmap.joint_limit_margin), "viridis"),
        ("serial margin", wmap.serial, "magma"),
        ("parallel margin", wmap.parallel, "magma"),
        ("internal margin", wmap.internal, "magma"),
        ("log10 condition of J", np.log10(wmap.condition), "cividis_r"),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(14, 8.5), constrained_layout=True)
    ext = [wmap.x[0], wmap.x[-1], wmap.y[0], wmap.y[-1]]
    ax = axes.flat[0]
    ax.imshow(wmap.reachable, origin="lower", extent=ext, cmap="Greens", vmin=0, vmax=1.3)
    ax.set_title("reachable within joint limits")
    circle = np.linspace(0, 2 * np.pi, 200)
    for ax, (name, data, cmap) in zip(axes.flat[1:], panels, strict=True):
        im = ax.imshow(data, origin="lower", extent=ext, cmap=cmap)
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax.set_title(name)
    for ax in axes.flat:
        ax.plot(wmap.nominal_radius * np.cos(circle), wmap.nominal_radius * np.sin(circle), "r--")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
    fig.suptitle(
        f"{title} workspace slice z = {wmap.z:.3f} m, θ = {math.degrees(wmap.theta):.1f}° "
        "(red: nominal cylinder)"
    )
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Write a workspace PNG for a robot file: ``workspace [config.yaml] [out.png]``."""
    args = sys.argv[1:] if argv is None else argv
    config = load_robot_config(args[0] if args else None, check_reach=False)
    out = Path(args[1]) if len(args) > 1 else Path(f"workspace_{config.name}.png")
    wmap = workspace_map(config)
    plot_workspace_map(wmap, out, title=config.name)
    inside = np.hypot(*np.meshgrid(wmap.x, wmap.y)) <= wmap.nominal_radius
    print(
        f"{config.name}: {100 * wmap.reachable[inside].mean():.1f} % of the nominal disc "
        "reachable "
        f"at z = {wmap.z:.3f} m; min internal margin {np.nanmin(wmap.internal[inside]):.3f}; "
        f"wrote {out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
