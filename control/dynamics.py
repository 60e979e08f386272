"""Panda rigid-body dynamics and kinematics on Pinocchio, from example-robot-data's URDF.

The same URDF builds the MuJoCo scene (sim/panda_scene.py), so the nominal model here
and the simulated robot agree exactly; ``perturbed()`` gives the imperfect model a real
robot's estimator has.

Frames (Pinocchio frame names, all from the URDF):
- ``panda_link0``: robot base; the "world" of this model (the base frame, z up).
- ``panda_link8``: the flange (0.107 m past joint 7 along its axis).
- ``panda_hand``: the hand, the flange rotated -45 deg about z (default ``ee_frame``).
- ``panda_hand_tcp``: between the fingertips, 0.1034 m past the hand.
"""

from __future__ import annotations

import functools
import importlib.metadata
import pathlib
from dataclasses import dataclass

import numpy as np

from gelloforce.control.follower.panda_constants import DOF, FINGER_JOINT_NAMES
from gelloforce.control.momentum_observer import MomentumTerms

URDF_RELATIVE = "robots/panda_description/urdf/panda.urdf"
PACKAGE_DIR_RELATIVE = "robots/panda_description"

DEFAULT_EE_FRAME = "panda_hand"
FLANGE_FRAME = "panda_link8"
TCP_FRAME = "panda_hand_tcp"

DEFAULT_ARMATURE_KGM2 = 0.1
"""Rotor inertia per arm joint, as MuJoCo Menagerie's Panda; the URDF has none, and without
it the small distal inertias make 1 kHz impedance control at libfranka's gains unstable."""


@functools.cache
def example_robot_data_dir() -> pathlib.Path:
    """Directory that holds example-robot-data's ``robots/`` tree.

    The PyPI wheel (cmeel) installs the data under ``cmeel.prefix/share`` and ships no
    Python module; robotpkg/conda installs ship the ``example_robot_data`` module.
    """
    candidates: list[pathlib.Path] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        candidates.append(
            pathlib.Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data")))
        )
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        import example_robot_data

        candidates.append(pathlib.Path(example_robot_data.getModelPath(URDF_RELATIVE)))
    except (ImportError, AttributeError, OSError):
        pass
    for base in candidates:
        if (base / URDF_RELATIVE).is_file():
            return base
    raise FileNotFoundError(
        "The Panda URDF from example-robot-data was not found; "
        "install it with `pip install example-robot-data`"
    )


def panda_urdf_path() -> pathlib.Path:
    """Absolute path of the Panda URDF (collision meshes are STL, visuals DAE)."""
    return example_robot_data_dir() / URDF_RELATIVE


@dataclass(frozen=True)
class ModelError:
    """Seeded perturbation of the link inertial parameters (the estimator's model error).

    Franka ships one inertia model "averaged across many robots" (franka_ros#404), so
    gravity and inertia terms are off by a few percent on any individual arm.
    """

    mass_rel_std: float = 0.05
    """Relative standard deviation of each link mass."""
    com_std_m: float = 0.003
    """Standard deviation of each centre-of-mass coordinate shift."""
    inertia_rel_std: float = 0.05
    """Relative standard deviation of the rotational inertia (scaled as a whole)."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mass_rel_std", "com_std_m", "inertia_rel_std"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"ModelError.{name} must be a finite number >= 0, got {value}")
        if self.mass_rel_std >= 0.5 or self.inertia_rel_std >= 0.5:
            raise ValueError("relative standard deviations >= 0.5 can make masses negative")


class PandaDynamics:
    """7-DOF Panda arm (fingers locked, their mass lumped into the hand) on Pinocchio.

    Args:
        armature_kgm2: rotor inertia added to each arm joint's diagonal of M.
        finger_opening_m: position at which the finger joints are locked.
        ee_frame: frame used by ``jacobian`` and ``forward_kinematics`` by default.
    """

    def __init__(
        self,
        armature_kgm2: float | np.ndarray = DEFAULT_ARMATURE_KGM2,
        finger_opening_m: float = 0.04,
        ee_frame: str = DEFAULT_EE_FRAME,
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        full = pin.buildModelFromUrdf(str(panda_urdf_path()))
        q_lock = pin.neutral(full)
        finger_ids = [full.getJointId(name) for name in FINGER_JOINT_NAMES]
        for joint_id in finger_ids:
            q_lock[full.joints[joint_id].idx_q] = finger_opening_m
        self.model = pin.buildReducedModel(full, finger_ids, q_lock)
        if self.model.nq != DOF:
            raise RuntimeError(f"expected a {DOF}-DOF arm, the URDF gave {self.model.nq}")
        self.model.armature[:] = np.broadcast_to(np.asarray(armature_kgm2, dtype=float), (DOF,))
        self.data = self.model.createData()
        self.set_ee_frame(ee_frame)

    # -- configuration ---------------------------------------------------------------
    def set_ee_frame(self, frame: str) -> None:
        """Select the default frame for Jacobians and forward kinematics."""
        self._ee_frame_id = self.frame_id(frame)
        self.ee_frame = frame

    def frame_id(self, frame: str) -> int:
        if not self.model.existFrame(frame):
            names = sorted({f.name for f in self.model.frames})
            raise ValueError(f"unknown frame {frame!r}; frames: {', '.join(names)}")
        return int(self.model.getFrameId(frame))

    def perturbed(self, error: ModelError) -> PandaDynamics:
        """A copy whose link masses, centres of mass and inertias carry ``error``."""
        pin = self._pin
        rng = np.random.default_rng(error.seed)
        other = PandaDynamics.__new__(PandaDynamics)
        other._pin = pin
        other.model = self.model.copy()
        for i in range(1, other.model.njoints):
            inertia = other.model.inertias[i]
            mass = inertia.mass * (1.0 + error.mass_rel_std * rng.standard_normal())
            lever = inertia.lever + error.com_std_m * rng.standard_normal(3)
            rot = inertia.inertia * (1.0 + error.inertia_rel_std * rng.standard_normal())
            other.model.inertias[i] = pin.Inertia(max(mass, 1e-6), lever, rot)
        other.data = other.model.createData()
        other.set_ee_frame(self.ee_frame)
        return other

    # -- dynamics --------------------------------------------------------------------
    # Pinocchio's Python bindings return a fresh array from each of these algorithms
    # (a copy of data.g / data.M / data.C), so no further .copy() is needed; and the
    # binding of crba mirrors the upper triangle it computes into the lower one, so M
    # comes back symmetric (tests/control/test_dynamics.py checks both).
    def gravity(self, q_rad: np.ndarray) -> np.ndarray:
        """g(q) (7,): joint torque that holds the arm still against gravity."""
        return self._pin.computeGeneralizedGravity(self.model, self.data, q_rad)

    def mass_matrix(self, q_rad: np.ndarray) -> np.ndarray:
        """M(q) (7, 7), symmetric, armature included."""
        return self._pin.crba(self.model, self.data, q_rad)

    def coriolis(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> np.ndarray:
        """C(q, dq) (7, 7) with dM/dt = C + C^T (Pinocchio's factorisation)."""
        return self._pin.computeCoriolisMatrix(self.model, self.data, q_rad, dq_rad_s)

    def momentum_terms(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> MomentumTerms:
        """p = M dq, C^T dq and g in one call: what a momentum observer needs per step.

        The simulated follower calls this once per 1 kHz physics step and reuses ``g``
        for its impedance law, instead of computing gravity twice and copying matrices
        it only multiplies by ``dq``.
        """
        pin, model, data = self._pin, self.model, self.data
        mass = pin.crba(model, data, q_rad)
        coriolis = pin.computeCoriolisMatrix(model, data, q_rad, dq_rad_s)
        gravity = pin.computeGeneralizedGravity(model, data, q_rad)
        # ndarray.dot: the same BLAS product as @, at half the call overhead for 7x7.
        return MomentumTerms(mass.dot(dq_rad_s), coriolis.T.dot(dq_rad_s), gravity)

    # -- kinematics ------------------------------------------------------------------
    def forward_kinematics(self, q_rad: np.ndarray, frame: str | None = None) -> np.ndarray:
        """T_base_frame (4, 4) homogeneous pose of ``frame`` (default ``ee_frame``)."""
        pin = self._pin
        fid = self._ee_frame_id if frame is None else self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q_rad)
        return self.data.oMf[fid].homogeneous.copy()

    def jacobian(
        self, q_rad: np.ndarray, frame: str | None = None, length_scale: float = 1.0
    ) -> np.ndarray:
        """Frame Jacobian (6, 7) in the base-aligned frame: linear rows, then angular.

        ``length_scale`` serves geometrically scaled copies of the Panda (GELLO has the
        same joint axes with link lengths x scale): only the linear rows scale, so the
        leader's Jacobian is ``jacobian(q_leader, length_scale=scale)``.
        """
        pin = self._pin
        fid = self._ee_frame_id if frame is None else self.frame_id(frame)
        jac = pin.computeFrameJacobian(
            self.model, self.data, q_rad, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()
        jac[:3] *= length_scale
        return jac
