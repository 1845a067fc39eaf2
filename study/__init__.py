"""The paper's study: Section 4 reproduced, analysed, compared and documented.

Not a library: the arm's application (:mod:`arm_app`) applied to the paper *Task space tracking
for manipulators*.

May import: ``arm_app``, ``cosim``, the unit packages (``fmu_plant``, ``fmu_controller``, ``fmu_trajectory``) and
``fmu_common``; nothing imports it (its commands reach ``python -m cosim`` through ``pyproject.toml``).

Modules
-------
experiments
    Run every experiment of Section 4, measure, write the summary.
analysis
    Figures of merit, equilibria and closed-loop poles of a scenario.
figures
    Figs 3-9 in the paper's style (matplotlib).
compare
    Task-space control against the joint-space baselines; the robustness sweep.
docgen
    The generated blocks of ``docs/`` (tables written by code, checked by tests).
commands
    The study's commands of ``python -m cosim`` (``demo``, ``poles``, ``compare``).
"""
