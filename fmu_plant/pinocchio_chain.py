"""A planar chain's dynamics and tip kinematics from Pinocchio, on a URDF generated from its description.

Holds :func:`chain_urdf` (the URDF of a :class:`~fmu_plant.chain.ChainDescription`, never written by hand) and
:class:`PinocchioChain` (Pinocchio's CRBA, RNEA, ABA, Coriolis matrix, generalised gravity, frame placement,
Jacobian and classical acceleration of the tip on it), the independent check of :mod:`fmu_plant.chain`.

Imports :mod:`fmu_plant.chain`, numpy and (when a :class:`PinocchioChain` is made) pinocchio.
"""
from __future__ import annotations

import numpy as np

from .chain import ChainDescription

__all__ = ["chain_urdf", "PinocchioChain"]

_LIMIT = '<limit lower="-1e9" upper="1e9" effort="1e9" velocity="1e9"/>'


def _inertial(mass: float, com_x: float, inertia: float) -> str:
    # link frame: x along the link, y along the joint axis; the in-plane inertia is iyy, a slender body's about z
    # the same (ixx = 0 keeps the principal moments a physical rigid body's)
    return (f'<inertial><origin xyz="{com_x!r} 0 0" rpy="0 0 0"/><mass value="{mass!r}"/>'
            f'<inertia ixx="0" ixy="0" ixz="0" iyy="{inertia!r}" iyz="0" izz="{inertia!r}"/></inertial>')


def chain_urdf(d: ChainDescription) -> str:
    """URDF of the chain ``d``: joint 1 at height ``base_height``, joint ``i + 1`` at ``length_i`` along link ``i``,
    all about ``-y`` (a positive angle raises the link from ``+x`` towards ``+z``); a fixed frame ``tip`` at the
    last link's end, and there a body ``payload`` (the point mass in ``mass`` mode, massless in ``weight`` mode)."""
    links = ['<link name="base"/>']
    joints = []
    parent, offset = "base", f"0 0 {d.base_height!r}"
    for i, link in enumerate(d.links, start=1):
        links.append(f'<link name="link{i}">{_inertial(link.mass, link.com, link.inertia)}</link>')
        joints.append(f'<joint name="q{i}" type="revolute"><parent link="{parent}"/><child link="link{i}"/>'
                      f'<origin xyz="{offset}" rpy="0 0 0"/><axis xyz="0 -1 0"/>{_LIMIT}</joint>')
        parent, offset = f"link{i}", f"{link.length!r} 0 0"
    links.append('<link name="tip"/>')
    joints.append(f'<joint name="tip_joint" type="fixed"><parent link="{parent}"/><child link="tip"/>'
                  f'<origin xyz="{offset}" rpy="0 0 0"/></joint>')
    body = (f'<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{d.m_load!r}"/><inertia ixx="0" ixy="0" '
            'ixz="0" iyy="0" iyz="0" izz="0"/></inertial>' if d.load_model == "mass" and d.m_load > 0.0 else "")
    links.append(f'<link name="payload">{body}</link>')
    joints.append('<joint name="payload_joint" type="fixed"><parent link="tip"/><child link="payload"/>'
                  '<origin xyz="0 0 0" rpy="0 0 0"/></joint>')
    return (f'<?xml version="1.0"?>\n<robot name="{d.name}">\n  ' + "\n  ".join(links + joints) + "\n</robot>\n")


class PinocchioChain:
    """The chain ``d`` in Pinocchio: the quantities of :class:`~fmu_plant.chain.ChainModel` by its algorithms.

    Viscous friction and, in ``weight`` mode, the payload's weight (a force ``(0, 0, -m_load g)`` at the tip,
    mapped by the tip's Jacobian) are added as generalised forces; task coordinates are the tip's x and z.
    """

    def __init__(self, d: ChainDescription) -> None:
        import pinocchio as pin

        self.pin = pin
        self.description = d
        self.urdf = chain_urdf(d)
        self.model = pin.buildModelFromXML(self.urdf)
        self.model.gravity.linear = np.array([0.0, 0.0, -d.g])
        self.data = self.model.createData()
        self.tip_frame = self.model.getFrameId("tip")
        self.friction = np.array([j.friction for j in d.joints])
        self.weight = np.array([0.0, 0.0, -d.m_load * d.g]) if d.load_model == "weight" else np.zeros(3)
        if self.model.nq != d.n:  # pragma: no cover - the URDF above has one revolute joint per link
            raise RuntimeError(f"expected {d.n} joints, Pinocchio built {self.model.nq}")

    @staticmethod
    def _f(x) -> np.ndarray:
        return np.asarray(x, dtype=float)

    def _weight_torque(self, q) -> np.ndarray:
        """``J_tip^T f`` of the payload's weight ``f`` (0 in ``mass`` mode)."""
        pin = self.pin
        pin.computeJointJacobians(self.model, self.data, self._f(q))
        pin.updateFramePlacements(self.model, self.data)
        J = pin.getFrameJacobian(self.model, self.data, self.tip_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        return J.T @ self.weight

    def mass_matrix(self, q) -> np.ndarray:
        """``pin.crba`` (its upper triangle, mirrored)."""
        M = self.pin.crba(self.model, self.data, self._f(q))
        return np.triu(M) + np.triu(M, 1).T

    def coriolis(self, q, qd) -> np.ndarray:
        """``pin.computeCoriolisMatrix(q, qd) @ qd``."""
        return self.pin.computeCoriolisMatrix(self.model, self.data, self._f(q), self._f(qd)) @ self._f(qd)

    def nonlinear_effects(self, q, qd) -> np.ndarray:
        """``pin.nonLinearEffects``: ``C qd + g`` (gravity of the bodies; the weight-mode payload's added)."""
        return (self.pin.nonLinearEffects(self.model, self.data, self._f(q), self._f(qd))
                - self._weight_torque(q))

    def gravity(self, q) -> np.ndarray:
        """``pin.computeGeneralizedGravity`` (and the weight-mode payload's weight)."""
        return self.pin.computeGeneralizedGravity(self.model, self.data, self._f(q)) - self._weight_torque(q)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """``pin.rnea`` plus viscous friction (and the weight-mode payload's weight)."""
        tau = self.pin.rnea(self.model, self.data, self._f(q), self._f(qd), self._f(qdd))
        return tau + self.friction * self._f(qd) - self._weight_torque(q)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """``pin.aba`` of the torques less viscous friction (and with the weight-mode payload's weight)."""
        tau = self._f(tau) - self.friction * self._f(qd) + self._weight_torque(q)
        return self.pin.aba(self.model, self.data, self._f(q), self._f(qd), tau)

    def tip_placement(self, q) -> np.ndarray:
        """The tip frame's position in the base frame, ``(x, y, z)`` (``y`` is 0 for a planar chain)."""
        self.pin.framesForwardKinematics(self.model, self.data, self._f(q))
        return self.data.oMf[self.tip_frame].translation.copy()

    def tip_jacobian(self, q) -> np.ndarray:
        """The tip's linear Jacobian in the base's axes (``LOCAL_WORLD_ALIGNED``), ``3 x n``."""
        pin = self.pin
        pin.computeJointJacobians(self.model, self.data, self._f(q))
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.tip_frame, pin.LOCAL_WORLD_ALIGNED)[:3].copy()

    def tip_jdot_qd(self, q, qd) -> np.ndarray:
        """The tip's classical acceleration at ``qdd = 0`` in the base's axes: ``Jdot qd``, ``(x, y, z)``."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, self._f(q), self._f(qd), np.zeros(self.model.nv))
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameClassicalAcceleration(self.model, self.data, self.tip_frame,
                                                 pin.LOCAL_WORLD_ALIGNED).linear.copy()
