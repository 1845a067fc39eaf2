"""What a unit FMU declares, whatever its FMI kind, and the FMI 2.0 model description written from it:
:class:`UnitDeclaration` (variables, start values, dependencies, default experiment, capability flags, description),
:func:`fmi2_description` (the whole ``modelDescription.xml``: the part pythonfmu would write and
:func:`complete_description`'s exact start values, units, ranges, dependencies, InitialUnknowns, DefaultExperiment,
log categories), :func:`fmu_guid` (the deterministic GUID), :data:`UNITS` (the SI base units of the declared units).
The pythonfmu adapter (:mod:`fmu_common.slave`) and the C FMI 2.0 and 3.0 builds (:mod:`fmu_common.cfmu`,
:mod:`fmu_common.cfmu3`) write their descriptions from the same declaration.

Imports: :mod:`fmu_common.cfmu` (the log categories), :mod:`fmu_common.fmu_state` (the state format's version,
part of the GUID), :mod:`fmu_common.params`.
"""
from __future__ import annotations

import hashlib
import math
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from xml.etree.ElementTree import Element, SubElement

from fmu_common.cfmu import CATEGORIES
from fmu_common.fmu_state import STATE_VERSION
from fmu_common.params import Var

__all__ = ["UNITS", "TYPE_NAME", "CAPABILITIES", "UnitDeclaration", "variability", "variable_description",
           "fmi2_description", "complete_description", "fmu_guid", "xml_number", "base_name"]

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
# the capability flags of every unit FMU (FMI 2.0 CoSimulation attributes; the pythonfmu build is given the same)
CAPABILITIES = MappingProxyType(dict(needsExecutionTool="true", canHandleVariableCommunicationStepSize="true",
                                     canGetAndSetFMUstate="true", canSerializeFMUstate="true"))
# the CoSimulation attributes of an FMI 2.0 description and their defaults, in pythonfmu 0.7's order
_FMI2_OPTIONS = (("needsExecutionTool", "true"), ("canHandleVariableCommunicationStepSize", "true"),
                 ("canInterpolateInputs", "false"), ("canBeInstantiatedOnlyOncePerProcess", "false"),
                 ("canGetAndSetFMUstate", "false"), ("canSerializeFMUstate", "false"))


@dataclass(frozen=True)
class UnitDeclaration:
    """Everything a unit FMU declares, independent of the FMI version and of the adapter that runs it.

    Attributes
    ----------
    variables : tuple of Var
        In the order of their value references.
    start : mapping
        The start value of every variable that is not an output (given in any order; kept in that of
        ``variables``).
    output_dependencies : mapping
        Output base name -> the input base names it depends on (missing: none).
    initial_dependencies : mapping
        Output base name -> the parameter base names it depends on at initialisation, ``"x[i]"`` for the element
        of the output's own index (missing: all).
    default_stop, default_step : float
        The default experiment.
    description : str or None
        The FMU's description (None: none).
    options : mapping
        The FMI 2.0 capability flags (``CoSimulation`` attributes, :data:`CAPABILITIES`).
    """

    variables: tuple
    start: Mapping
    output_dependencies: Mapping = field(default_factory=dict)
    initial_dependencies: Mapping = field(default_factory=dict)
    default_stop: float = 4.0
    default_step: float = 1e-3
    description: str | None = None
    options: Mapping = field(default_factory=lambda: CAPABILITIES)

    def __post_init__(self) -> None:
        variables = tuple(self.variables)
        missing = [v.name for v in variables if v.causality != "output" and v.name not in self.start]
        names = {v.name for v in variables}
        unknown = sorted(set(self.start) - names)
        if missing or unknown or len(names) != len(variables):
            raise ValueError(f"declaration: no start value for {missing}, start values of no variable {unknown}, "
                             f"{len(variables) - len(names)} repeated names")
        object.__setattr__(self, "variables", variables)
        object.__setattr__(self, "start", {v.name: self.start[v.name] for v in variables
                                           if v.causality != "output"})


def variability(var: Var) -> str | None:
    """The FMI 2.0 variability of a declared variable: a parameter is ``fixed`` or ``tunable``, a Boolean,
    Integer or String input or output ``discrete`` (it changes at events only), a Real one None (the default,
    ``continuous``)."""
    if var.causality == "parameter":
        return "tunable" if var.tunable else "fixed"
    return None if var.kind is float else "discrete"


def variable_description(var: Var) -> str:
    """The ``description`` attribute of a declared variable: its text and its unit (``[m]``; none for ``1``)."""
    return f"{var.description}" + (f" [{var.unit}]" if var.unit and var.unit != "1" else "")


def _start_text(var: Var, value) -> str:
    return xml_number(value) if var.kind in (float, int) else str(value).lower() if var.kind is bool else value


def fmi2_description(decl: UnitDeclaration, model_name: str, generation_tool: str,
                     generated_at: str | None = None) -> Element:
    """The FMI 2.0 model description of the FMU ``model_name`` (its model identifier too) that declares ``decl``:
    the root attributes, capability flags, log categories, variables and outputs pythonfmu 0.7 writes, in its
    order, completed by :func:`complete_description`, with the GUID :func:`fmu_guid`. ``generated_at``: the
    ``generationDateAndTime`` (None: none)."""
    attrib = dict(fmiVersion="2.0", modelName=model_name, guid="", generationTool=generation_tool)
    if generated_at is not None:
        attrib["generationDateAndTime"] = generated_at
    attrib["variableNamingConvention"] = "structured"
    if decl.description is not None:
        attrib["description"] = decl.description
    root = Element("fmiModelDescription", attrib)
    options = {k: str(decl.options.get(k, default)).lower() for k, default in _FMI2_OPTIONS}
    SubElement(root, "CoSimulation", {**options, "modelIdentifier": model_name,
                                      "canNotUseMemoryManagementFunctions": "true"})
    cats = SubElement(root, "LogCategories")
    for name, text in CATEGORIES.items():
        SubElement(cats, "Category", name=name, description=text)
    variables = SubElement(root, "ModelVariables")
    for vr, v in enumerate(decl.variables):
        attrs = dict(name=v.name, valueReference=str(vr), description=variable_description(v),
                     causality=v.causality)
        if variability(v) is not None:
            attrs["variability"] = variability(v)
        sv = SubElement(variables, "ScalarVariable", attrs)
        typed = SubElement(sv, TYPE_NAME[v.kind])
        if v.causality != "output":
            typed.set("start", _start_text(v, decl.start[v.name]))
    SubElement(root, "ModelStructure")
    return complete_description(root, decl.variables, decl.start, decl.output_dependencies,
                                decl.initial_dependencies, decl.default_stop, decl.default_step,
                                fmu_guid(model_name, decl.variables))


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
            typed.set("start", _start_text(var, values[var.name]))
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
