"""Singularity margins: none inside the nominal workspace; degenerate designs are detected."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from par4_driver.model.config import RobotConfig
from par4_driver.model.kinematics import Kinematics
from par4_driver.model.singularity import (
    MINOR_TRIPLES,
    internal_jacobian,
    internal_minors,
    singularity_margins,
)
from par4_driver.model.workspace import plot_workspace_map, workspace_map


def test_no_singularity_inside_nominal_workspace(kin: Kinematics, workspace_poses) -> None:
    q = kin.joints_from_pose(workspace_poses)
    m = singularity_margins(kin, workspace_poses, q)
    assert m.internal.min() > 0.3  # J_int keeps rank 3 everywhere (2.27)
    assert np.all(np.linalg.matrix_rank(internal_jacobian(kin, workspace_poses, q)) == 3)
    assert m.parallel.min() > 0.03
    assert m.serial.min() > 0.005
    assert np.all(np.isfinite(m.condition))
    assert np.all(m.overall > 0)


def test_minors_are_the_triple_products(kin: Kinematics) -> None:
    X = np.array([0.1, 0.2, -0.6, 0.2])
    q = kin.joints_from_pose(X)
    J = internal_jacobian(kin, X, q)
    D = internal_minors(kin, X, q)
    for (u, v, w), d in zip(MINOR_TRIPLES, D, strict=True):
        assert d == pytest.approx(np.linalg.det(J[[u, v, w]]), abs=1e-12)


def test_degenerate_arrangement_is_detected(default_config: RobotConfig) -> None:
    """All four motor axes parallel (arms swinging in parallel planes): J_int has rank 2."""
    g = replace(default_config.geometry, arm_angles=(0.0, math.pi, math.pi, 0.0))
    kin = Kinematics(replace(default_config, geometry=g))
    X = np.array([[0.0, 0.0, -0.6, 0.0], [0.05, -0.05, -0.65, 0.1]])
    rep = kin.igm_report(X)
    assert rep.ok.all()
    m = singularity_margins(kin, X, rep.q)
    assert np.all(m.internal < 1e-12)
    assert np.all(np.linalg.matrix_rank(internal_jacobian(kin, X, rep.q), tol=1e-9) == 2)
    healthy = singularity_margins(
        Kinematics(default_config), X, Kinematics(default_config).joints_from_pose(X)
    )
    assert np.all(healthy.internal > 0.3)


def test_serial_margin_vanishes_at_full_stretch(
    default_config: RobotConfig,
) -> None:
    kin = Kinematics(default_config)
    # Serial: stretch the robot down until arm and forearm align (edge of reach along -z).
    lo, hi = -1.0, -1.3  # reachable, unreachable
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (
            (mid, hi) if kin.igm_report(np.array([0, 0, mid, 0.0])).reachable.all() else (lo, mid)
        )
    zs = np.array([-0.62, lo + 1e-3, lo])
    X = np.column_stack([np.zeros(3), np.zeros(3), zs, np.zeros(3)])
    m = singularity_margins(kin, X, kin.joints_from_pose(X, check_limits=False))
    assert m.serial[0] > 0.5
    assert m.serial[1] < 0.1
    assert m.serial[2] < 1e-5
    assert np.all((m.parallel > 0) & (m.parallel <= 1))  # normalised inverse condition number


def test_workspace_map_and_png(tmp_path, default_config: RobotConfig) -> None:
    wmap = workspace_map(default_config, n=41)
    inside = np.hypot(*np.meshgrid(wmap.x, wmap.y)) <= wmap.nominal_radius
    assert wmap.reachable[inside].all()
    assert not wmap.reachable.all()  # the grid extends past the reachable region
    assert np.nanmin(wmap.joint_limit_margin[inside]) > 0
    out = plot_workspace_map(wmap, tmp_path / "ws.png", title="par4")
    assert out.stat().st_size > 20_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
