"""The controllers: the paper's task-space controller and the joint-space baselines, without FMI.

``law.py`` holds the linearising law (eq. 7), the LQR gains from task-space
specifications (eq. 11), integral action (eq. 12) with anti-windup and the
acceleration feedforward (eq. 13), as a stateless law; ``controller.py`` its configuration and the sampled core;
``payload_estimator.py`` the online estimate of the payload; ``joint_controller.py``
the joint PID and computed torque; ``parameters.py`` their parameter tables;
``law_kernel.py`` and ``joint_kernel.py`` what of them is traced into C (``docs/codegen.md``);
``*_slave.py`` the FMU slaves (the only modules that import pythonfmu).

May import ``fmu_plant`` (the nominal model: any arm description's ``model()``) and ``fmu_common``;
never ``cosim`` or ``study``.
"""
