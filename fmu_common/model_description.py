"""The model description of a unit, written from its declared variables: :func:`complete_description` completes
pythonfmu's ``modelDescription.xml`` (exact start values, units, ranges, dependencies, InitialUnknowns,
DefaultExperiment, log categories, the GUID), :func:`fmu_guid` is the deterministic GUID, :data:`UNITS` the SI
base units of the declared units. The C FMI 2.0 and 3.0 FMUs rewrite the same description
(:mod:`fmu_common.cfmu`, :mod:`fmu_common.cfmu3`).

Imports: :mod:`fmu_common.cfmu` (the log categories), :mod:`fmu_common.fmu_state` (the state format's version,
part of the GUID), :mod:`fmu_common.params`.
"""
from __future__ import annotations

import hashlib
import math
import uuid
from collections.abc import Mapping, Sequence
from xml.etree.ElementTree import Element, SubElement

from fmu_common.cfmu import CATEGORIES
from fmu_common.fmu_state import STATE_VERSION
from fmu_common.params import Var

__all__ = ["UNITS", "TYPE_NAME", "complete_description", "fmu_guid", "xml_number", "base_name"]

# unit name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes; "1" is dimensionless)
UNITS = {
    "m": dict(m=1), "m/s": dict(m=1, s=-1), "m/s2": dict(m=1, s=-2),
    "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1),
    "N.m": dict(kg=1, m=2, s=-2), "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1),
    "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1), "N.m/(rad.s)": dict(kg=1, m=2, s=-3, rad=-1),
    "kg": dict(kg=1), "kg.m2": dict(kg=1, m=2), "s": dict(s=1), "m.s": dict(m=1, s=1),
    "1/s": dict(s=-1), "1/s2": dict(s=-2), "1/s3": dict(s=-3), "1": {},
}

# the FMI type of a declared kind
TYPE_NAME = {float: "Real", bool: "Boolean", int: "Integer", str: "String"}


def base_name(name: str) -> str:
    """``"x"`` of ``"x[2]"``: the name of the vector a variable is an entry of (the name itself for a scalar)."""
    return name.partition("[")[0]


def xml_number(x) -> str:
    """An xs:double or xs:int that reads back exactly (the shortest repr; INF for infinity)."""
    if isinstance(x, bool) or not isinstance(x, float | int):
        raise TypeError(f"not a number: {x!r}")
    if isinstance(x, int):
        return str(x)
    return {math.inf: "INF", -math.inf: "-INF"}.get(x, repr(x))


def complete_description(root: Element, variables: Sequence[Var], values: Mapping, output_dependencies: Mapping,
                         initial_dependencies: Mapping, default_stop: float, default_step: float,
                         guid: str) -> Element:
    """pythonfmu's model description ``root`` (its ``ModelVariables`` in the order of ``variables``), completed in
    place and returned: exact start values (``values``: the start of every variable but the outputs), units,
    ranges, dependencies (``output_dependencies``: output base name -> input base names; ``initial_dependencies``:
    output base name -> parameter base names at initialisation, ``"x[i]"`` for the element of the output's own
    index, missing: all), InitialUnknowns, DefaultExperiment and the deterministic ``guid``."""
    by_name = {v.name: v for v in variables}
    children = list(root)
    cs_index = next(i for i, c in enumerate(children) if c.tag == "CoSimulation")
    units = Element("UnitDefinitions")
    for u in sorted({v.unit for v in variables if v.unit}):
        SubElement(SubElement(units, "Unit", name=u), "BaseUnit", {k: str(x) for k, x in UNITS[u].items()})
    root.insert(cs_index + 1, units)
    if root.find("LogCategories") is None:   # the categories of the C glue in front of the FMU
        cats = Element("LogCategories")
        for name, text in CATEGORIES.items():
            SubElement(cats, "Category", name=name, description=text)
        root.insert(cs_index + 2, cats)
    if root.find("DefaultExperiment") is None:
        de = Element("DefaultExperiment", startTime="0", stopTime=repr(default_stop),
                     stepSize=repr(default_step))
        root.insert(list(root).index(root.find("ModelVariables")), de)
    index = {}
    for i, sv in enumerate(root.find("ModelVariables"), start=1):
        var = by_name[sv.get("name")]
        index[var.name] = i
        typed = sv[0]
        if var.unit and typed.tag == "Real":
            typed.set("unit", var.unit)
        for attr, bound in (("min", var.declared_min), ("max", var.declared_max)):
            if bound is not None:            # an exclusive bound is not declared (FMI's are inclusive)
                typed.set(attr, xml_number(bound))
        if var.causality == "output":
            sv.set("initial", "calculated")
        else:                                # the exact start value (pythonfmu writes 16 digits)
            value = values[var.name]
            typed.set("start", xml_number(value) if var.kind in (float, int) else
                      str(value).lower() if var.kind is bool else value)
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = SubElement(structure, "Outputs")
    initial = SubElement(structure, "InitialUnknowns")
    params = [v for v in variables if v.causality == "parameter"]
    for v in variables:
        if v.causality != "output":
            continue
        base = base_name(v.name)
        ins = output_dependencies.get(base, ())
        deps = [index[u.name] for u in variables if u.causality == "input" and base_name(u.name) in ins]
        SubElement(outputs, "Unknown", index=str(index[v.name]), dependencies=" ".join(map(str, deps)))
        ps = initial_dependencies.get(base)
        same = v.name[len(base):]            # "[k]": a dependency "x[i]" is x[k]
        init = deps + [index[p.name] for p in params
                       if ps is None or base_name(p.name) in ps or p.name in {d.replace("[i]", same) for d in ps}]
        SubElement(initial, "Unknown", index=str(index[v.name]), dependencies=" ".join(map(str, sorted(init))))
    root.set("guid", guid)
    return root


def fmu_guid(model_name: str, variables: Sequence[Var]) -> str:
    """The FMU's GUID: a hash of its model name, its variables (name, causality, type, unit, range)
    and the state format, so that the built modelDescription and every instance agree (a state
    carries it) on any machine."""
    text = "\n".join([model_name, str(STATE_VERSION)] + [
        f"{v.name}|{v.causality}|{TYPE_NAME[v.kind]}|{v.unit}|{v.bounds_text()}" for v in variables])
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "urn:fmurobust:" + hashlib.sha256(text.encode()).hexdigest()))
