"""What every unit shares and no model equation: the cores' exceptions (``errors``), the declarative
parameter tables (``params``), the FMI adapters (the pythonfmu slave base ``slave``, the call guard
``call_guard``, the FMU-state format ``fmu_state``, the model description ``model_description``, what pythonfmu
0.7 leaves out ``pythonfmu_gaps``, the C FMUs' tables ``cfmu`` and ``cfmu3``; ``docs/architecture.md``), the
native hosts' package directories (``host_env``), the C compiler of the native parts (``toolchain``), the array
namespaces the equations are written against (``xp``), the code generator that traces them into C
(``codegen``, ``docs/codegen.md``), atomic files (``files``), the cross-parameter rules (``rules``, ``bounds``) and
the FMU builds from a spec (``build_pythonfmu``, ``build_cfmu``; not shipped inside an FMU).

Imports nothing of the project (``slave`` and ``call_guard`` import pythonfmu); every other package may import it.
"""
