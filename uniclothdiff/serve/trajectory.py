"""Optional: end-effector waypoints -> a joint trajectory with SAPIEN's Pinocchio model of the user's URDF.

SAPIEN comes with the study extra (`pip install '.[study]'`); without it, --urdf is a one-line error.

The URDF's root link is the robot base frame the service works in. Each waypoint is solved by
closed-loop IK from the previous solution (the first from initial_qpos), keeping the end-effector
orientation it has at initial_qpos unless one is given. An unreachable waypoint is a one-line ValueError.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def joint_trajectory(urdf: str | Path, ee_link: str, waypoints, initial_qpos=None, orientation_wxyz=None,
                     eps: float = 1e-4, max_iterations: int = 500) -> dict:
    """{"joints": active joint names, "qpos": (T, dof)} reaching each waypoint (T, 3) in turn."""
    try:
        import sapien
    except ImportError:  # SAPIEN is in the study extra, not the base (robot host) install
        raise ValueError("--urdf: joint positions need SAPIEN (pip install 'uniclothdiff[study]')") from None

    urdf = Path(urdf)
    if not urdf.is_file():
        raise ValueError(f"--urdf {urdf}: file not found")
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    robot = loader.load(str(urdf))
    if robot is None:
        raise ValueError(f"--urdf {urdf}: SAPIEN could not load an articulation from it")
    links = [link.name for link in robot.links]
    if ee_link not in links:
        raise ValueError(f"--ee-link {ee_link!r}: not a link of {urdf.name} (links: {', '.join(links)})")
    index = links.index(ee_link)
    model = robot.create_pinocchio_model()
    q = np.zeros(robot.dof) if initial_qpos is None else np.asarray(initial_qpos, dtype=np.float64)
    if q.shape != (robot.dof,):
        raise ValueError(f"initial joint positions: {q.size} values, the robot has {robot.dof} joints")
    model.compute_forward_kinematics(q)
    quat = np.asarray(orientation_wxyz if orientation_wxyz is not None else model.get_link_pose(index).q)
    mask = np.ones(robot.dof, dtype=np.int32)
    out = []
    for k, w in enumerate(np.asarray(waypoints, dtype=np.float64)):
        q, ok, err = model.compute_inverse_kinematics(index, sapien.Pose(w.tolist(), quat.tolist()), initial_qpos=q,
                                                      active_qmask=mask, eps=eps, max_iterations=max_iterations)
        if not ok:
            raise ValueError(f"waypoint {k} {np.round(w, 4).tolist()}: unreachable for {ee_link} "
                             f"(IK error {float(np.linalg.norm(err[:3])):.3g} m)")
        q = np.asarray(q, dtype=np.float64)
        out.append(q)
    return {"joints": [j.name for j in robot.active_joints], "qpos": np.stack(out)}
