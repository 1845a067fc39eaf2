"""The arm plant: the one definition of the arm's kinematics and dynamics (:mod:`.arm`), the plant's step
equations (:mod:`.integration`: RK4 and the gripper's capture, traced into C by :mod:`.kernel`) and the integrating
plant core (:mod:`.plant`) that the ArmPlant FMU wraps; its parameter table (:mod:`.parameters`), Pinocchio's arm
(:mod:`.pinocchio_arm`) and the plant slaves. Arms described as data: the generic planar chain (:mod:`.chain`,
its plain C by :mod:`.chain_kernel`, checked by :mod:`.pinocchio_chain`) and its descriptions in
``fmu_plant/arms/``. Every arm's description and model provide what the plant core takes (``docs/architecture.md``,
"What an arm provides"); :mod:`.kernel` compiles any model's step and tip of its ``kernels``.

May import ``fmu_common`` only; never ``cosim`` or ``study``."""
from .arm import (ArmModel, ArmParams, InvalidInputError, InvalidParameterError,
                  SingularPoseError, UnreachablePoseError, check_inputs)
from .plant import ArmPlantCore, rk4_step

__all__ = ["ArmModel", "ArmParams", "InvalidInputError", "InvalidParameterError", "SingularPoseError",
           "UnreachablePoseError", "check_inputs", "ArmPlantCore", "rk4_step"]
