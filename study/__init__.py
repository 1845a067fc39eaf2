"""The paper's study: Section 4 reproduced, analysed, compared and documented.

Not a library: the application of :mod:`cosim` to the paper *Task space tracking
for manipulators*. It may import :mod:`cosim` and the unit packages
(``fmu_plant``, ``fmu_controller``, ``fmu_trajectory``, ``fmu_common``);
nothing below imports it (the command line, ``python -m cosim``, is the one
layer above both).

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
"""
