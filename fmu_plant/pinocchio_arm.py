"""The arm's forward dynamics from Pinocchio, on a URDF generated from :class:`ArmParams`.

An independent implementation of the same physics as :mod:`fmu_plant.arm`: the
kinematic tree is written as URDF from the physical parameters (never by hand),
parsed by Pinocchio, and integrated with ``pin.aba`` (articulated-body
algorithm). Viscous friction and, in ``weight`` mode, the payload's weight are
added as generalised forces (at the payload's centre of mass); in ``mass`` mode the payload is a rigid
body fixed to the tip.

Imports: :mod:`fmu_plant.arm`, numpy, pinocchio.
"""
from __future__ import annotations

import numpy as np

from .arm import ArmParams

__all__ = ["arm_urdf", "PinocchioArm"]


def _inertial(mass, com_x, ixx, iyy, izz) -> str:
    return (f'<inertial><origin xyz="{com_x!r} 0 0" rpy="0 0 0"/><mass value="{mass!r}"/>'
            f'<inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/></inertial>')


def arm_urdf(p: ArmParams) -> str:
    """URDF of the arm: waist about +z; shoulder at height h0 and elbow at l2, both about -y.

    Link frames have x along the link and y along the joint axis, so a link's
    principal inertias ``(Ia, Ip, In)`` go to ``(ixx, izz, iyy)``. The waist body
    carries ``I1`` about z at the axis (its mass there has no effect on the motion).
    """
    Ia2, Ip2, In2 = p.I2
    Ia3, Ip3, In3 = p.I3
    links = [
        '<link name="base"/>',
        f'<link name="waist">{_inertial(1.0, 0.0, 0.0, 0.0, p.I1)}</link>',
        f'<link name="link2">{_inertial(p.m2, p.lc2, Ia2, In2, Ip2)}</link>',
        f'<link name="link3">{_inertial(p.m3, p.lc3, Ia3, In3, Ip3)}</link>',
        '<link name="tip"/>',
    ]
    joints = [
        '<joint name="q1" type="revolute"><parent link="base"/><child link="waist"/>'
        '<origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>'
        '<limit lower="-1e9" upper="1e9" effort="1e9" velocity="1e9"/></joint>',
        f'<joint name="q2" type="revolute"><parent link="waist"/><child link="link2"/>'
        f'<origin xyz="0 0 {p.h0!r}" rpy="0 0 0"/><axis xyz="0 -1 0"/>'
        '<limit lower="-1e9" upper="1e9" effort="1e9" velocity="1e9"/></joint>',
        f'<joint name="q3" type="revolute"><parent link="link2"/><child link="link3"/>'
        f'<origin xyz="{p.l2!r} 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>'
        '<limit lower="-1e9" upper="1e9" effort="1e9" velocity="1e9"/></joint>',
        f'<joint name="tip_joint" type="fixed"><parent link="link3"/><child link="tip"/>'
        f'<origin xyz="{p.l3!r} 0 0" rpy="0 0 0"/></joint>',
    ]
    # the payload's centre of mass: a body in 'mass' mode, the point its weight acts at in 'weight' mode
    cx, cy, cz = p.load_com
    ixx, iyy, izz = p.load_inertia
    body = (f'<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{p.m_load!r}"/><inertia ixx="{ixx!r}" '
            f'ixy="0" ixz="{p.load_inertia_xz!r}" iyy="{iyy!r}" iyz="0" izz="{izz!r}"/></inertial>'
            if p.load_model == "mass" and p.m_load > 0.0 else "")
    links.append(f'<link name="payload">{body}</link>')
    joints.append('<joint name="payload_joint" type="fixed"><parent link="tip"/><child link="payload"/>'
                  f'<origin xyz="{cx!r} {cy!r} {cz!r}" rpy="0 0 0"/></joint>')
    return '<?xml version="1.0"?>\n<robot name="task_space_arm">\n  ' + "\n  ".join(links + joints) + "\n</robot>\n"


class PinocchioArm:
    """Forward dynamics and tip kinematics of the arm computed by Pinocchio."""

    n = 3                    # the joints of the URDF (arm_urdf)
    m = 3

    def __init__(self, params: ArmParams | None = None) -> None:
        import pinocchio as pin

        self.pin = pin
        self.params = p = params if params is not None else ArmParams()
        self.urdf = arm_urdf(p)
        self.model = pin.buildModelFromXML(self.urdf)
        self.model.gravity.linear = np.array([0.0, 0.0, -p.g])
        self.data = self.model.createData()
        self.tip_frame = self.model.getFrameId("tip")
        self.load_frame = self.model.getFrameId("payload")
        self.friction = np.array(p.friction)
        self.weight = np.array([0.0, 0.0, -p.m_load * p.g]) if p.load_model == "weight" else None
        if self.model.nq != 3:  # pragma: no cover - the URDF above has three revolute joints
            raise RuntimeError(f"expected 3 joints, Pinocchio built {self.model.nq}")

    def joint_acceleration(self, q1, q2, q3, w1, w2, w3, t1, t2, t3, S=None):
        """Forward dynamics by ``pin.aba`` (the protocol :func:`fmu_plant.integration.rk4_step` integrates;
        ``S``, the hand-derived model's trigonometry, is not used)."""
        pin, model, data = self.pin, self.model, self.data
        q = np.array((q1, q2, q3))
        v = np.array((w1, w2, w3))
        tau = np.array((t1, t2, t3)) - self.friction * v
        if self.weight is not None:
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            J = pin.getFrameJacobian(model, data, self.load_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
            tau = tau + J.T @ self.weight
        a = pin.aba(model, data, q, v, tau)
        return float(a[0]), float(a[1]), float(a[2])

    def tip(self, q, qd):
        """Tip position and velocity in base coordinates."""
        pin, model, data = self.pin, self.model, self.data
        pin.forwardKinematics(model, data, np.asarray(q, float), np.asarray(qd, float))
        pin.updateFramePlacements(model, data)
        pos = data.oMf[self.tip_frame].translation.copy()
        vel = pin.getFrameVelocity(model, data, self.tip_frame, pin.LOCAL_WORLD_ALIGNED).linear.copy()
        return tuple(float(x) for x in pos), tuple(float(x) for x in vel)
