"""The FMI 3.0 C FMU of a unit: its ``config3.h`` (the FMI 3.0 variables of ``fmu_common/c/fmi3Functions.c``),
its modelDescription.xml and ``sources/buildDescription.xml``, written from the same declarations and the same
variable table (:func:`fmu_common.cfmu.c_variables`) as its FMI 2.0 C FMU.

Imports only the standard library and :mod:`fmu_common`.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from fmu_common import cfmu
from fmu_common.params import Var

__all__ = ["GLUE3_SOURCES", "GLUE3_HEADERS", "FMI3_HEADERS", "DISPLAY_UNITS", "CATEGORIES", "Var3", "FmiArrayError",
           "fmi3_variables", "fmi3_token", "config3_h", "model_description3", "build_description"]

# the sources of every FMI 3.0 C FMU of a generated model
GLUE3_SOURCES = ("fmi3Functions.c", "glue_common.c", "backend_model.c")
GLUE3_HEADERS = ("glue.h", "glue_common.h", "glue3.h", "model.h")
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
# display units offered beside a unit: name, factor (display = factor * value)
DISPLAY_UNITS = {"rad": (("deg", 180.0 / math.pi),), "rad/s": (("deg/s", 180.0 / math.pi),)}
CATEGORIES = {
    "logStatusWarning": "Log messages with fmi3Warning status.",
    "logStatusDiscard": "Log messages with fmi3Discard status.",
    "logStatusError": "Log messages with fmi3Error status.",
    "logStatusFatal": "Log messages with fmi3Fatal status.",
    "logAll": "Log all messages.",
}
_TYPES3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<i>[0-9]+)\]$")
TIME_NAME = "time"
TIME_VR = 0


class FmiArrayError(ValueError):
    """The scalars ``x[1]..x[n]`` of a unit cannot be one FMI 3.0 array (the message says which and why)."""


@dataclass(frozen=True)
class Var3:
    """One FMI 3.0 variable: a scalar or an array of the consecutive scalars ``elements`` of the glue's table
    (``first`` is the position of the first in it), or the independent variable (``elements`` empty)."""

    name: str
    vr: int
    type: str                     # Real, Integer, Boolean, String (the glue's types)
    first: int
    elements: tuple               # the CVars, in index order
    shape: tuple                  # () for a scalar, (n,) for an array
    unit: str | None
    description: str | None

    @property
    def independent(self) -> bool:
        return not self.elements


def _same_kind(a: cfmu.CVar, b: cfmu.CVar, da: Var, db: Var) -> bool:
    return (a.type, a.causality, a.variability, a.min, a.max, a.min_exclusive, a.allow_inf, da.unit) == \
           (b.type, b.causality, b.variability, b.min, b.max, b.min_exclusive, b.allow_inf, db.unit)


def _array_description(texts: Sequence[str]) -> str:
    """The description of an array from its elements' (``... (1)`` .. ``... (n)`` lose the index)."""
    stripped = {re.sub(r" \([0-9]+\)(?= \[|$)", "", t) for t in texts}
    return stripped.pop() if len(stripped) == 1 else texts[0]


def fmi3_variables(cvars: Sequence[cfmu.CVar], variables: Sequence[Var], descriptions: Mapping[str, str]) -> list[Var3]:
    """The FMI 3.0 variables of the glue's table ``cvars`` (ordered by value reference): ``time`` (value reference
    0, the independent variable), then every scalar, or, for scalars named ``x[1]``..``x[n]`` (the unit's
    declarations name them so), one array ``x`` of ``n`` elements, numbered from 1 in the order of ``cvars``.

    Raises :class:`FmiArrayError` if indexed scalars cannot form an array: not numbered 1..n in value-reference
    order, not consecutive, or differing in type, causality, variability, bounds or unit."""
    declared = {v.name: v for v in variables}
    out = [Var3(TIME_NAME, TIME_VR, "Real", -1, (), (), "s", "simulation time")]
    if any(c.name == TIME_NAME for c in cvars):
        raise FmiArrayError(f"a variable is named {TIME_NAME!r}: the FMI 3.0 independent variable has that name")
    pos = 0
    while pos < len(cvars):
        c = cvars[pos]
        m = _ELEMENT.match(c.name)
        if m is None:
            out.append(Var3(c.name, len(out), c.type, pos, (c,), (), declared[c.name].unit, descriptions.get(c.name)))
            pos += 1
            continue
        base = m["base"]
        if m["i"] != "1":
            raise FmiArrayError(f"{c.name}: the first element of array {base!r} in value-reference order is not "
                                f"{base}[1]")
        members = [c]
        while pos + len(members) < len(cvars):
            nxt = cvars[pos + len(members)]
            mm = _ELEMENT.match(nxt.name)
            if mm is None or mm["base"] != base:
                break
            if int(mm["i"]) != len(members) + 1:
                raise FmiArrayError(f"{nxt.name}: array {base!r} has element {len(members)} before it, not "
                                    f"{base}[{int(mm['i']) - 1}]")
            if not _same_kind(c, nxt, declared[c.name], declared[nxt.name]):
                raise FmiArrayError(f"{nxt.name} differs from {c.name} in type, causality, variability, bounds or "
                                    f"unit: they cannot be one FMI 3.0 array {base!r}")
            members.append(nxt)
        if any(_ELEMENT.match(x.name) and _ELEMENT.match(x.name)["base"] == base for x in cvars[pos + len(members):]):
            raise FmiArrayError(f"array {base!r}: its elements are not consecutive in value-reference order")
        if any(x.name == base for x in cvars):
            raise FmiArrayError(f"{base!r} is both a scalar and the name of array elements {base}[i]")
        out.append(Var3(base, len(out), c.type, pos, tuple(members), (len(members),), declared[c.name].unit,
                        _array_description([descriptions.get(x.name, "") for x in members])))
        pos += len(members)
    return out


def fmi3_token(identifier: str, cvars: Sequence[cfmu.CVar], sources: Mapping[str, str]) -> str:
    """The instantiationToken of the FMI 3.0 C FMU (another interface than the FMI 2.0 C FMU: another token)."""
    return "{" + cfmu.c_guid("fmi3:" + identifier, cvars, sources) + "}"


def config3_h(identifier: str, token: str, vars3: Sequence[Var3]) -> str:
    """The ``config3.h`` of an FMI 3.0 C FMU: ``MODEL3_INFO`` (glue3.h), the FMI 3.0 variables over ``MODEL_INFO``."""
    types = {"Real": "VT_REAL", "Integer": "VT_INTEGER", "Boolean": "VT_BOOLEAN", "String": "VT_STRING"}
    lines = [f"/* config3.h of {identifier}: generated by fmu_common/cfmu3.py from the unit's variable declarations; "
             "do not edit. */", "#ifndef FMU_CONFIG3_H", "#define FMU_CONFIG3_H", "", '#include "glue3.h"', "",
             f"static const Var3 model3_vars[{len(vars3)}] = {{"]
    for v in sorted(vars3, key=lambda v: v.vr):
        lines.append(f"    {{{cfmu.c_string(v.name)}, {v.vr}u, {types[v.type]}, {int(v.independent)}, "
                     f"{1 if v.independent else len(v.elements)}u, {max(v.first, 0)}u}},")
    lines += ["};", "", "static const Model3Info MODEL3_INFO = {",
              f"    {cfmu.c_string(token)}, model3_vars, {len(vars3)},", "};", "", "#endif", ""]
    return "\n".join(lines)


def _text(x: float) -> str:
    """A start value, exact: the shortest decimal that reads back as the same double (``repr``); INF for inf."""
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(float(x))


def _start(c: cfmu.CVar) -> str:
    if c.type == "Real":
        return _text(c.start)
    if c.type == "Boolean":
        return "true" if c.start else "false"
    return str(int(c.start))


def _bound(x: float, integer: bool) -> str:
    return str(int(x)) if integer else _text(x)


def model_description3(root: Element, token: str, vars3: Sequence[Var3], description: str | None = None) -> bytes:
    """The FMI 3.0 modelDescription.xml of the unit whose pythonfmu (FMI 2.0) model description is ``root``: the
    variables ``vars3`` (arrays with ``<Dimension>``), units with display units, the log categories of the glue,
    the default experiment and the model structure of ``root`` (dependencies of array elements merged per array)."""
    cs2 = root.find("CoSimulation")
    identifier = cs2.get("modelIdentifier")
    md = Element("fmiModelDescription", fmiVersion="3.0", modelName=root.get("modelName"),
                 instantiationToken=token, description=description or root.get("description", ""),
                 generationTool="fmurobust FMI 3.0 C FMU (fmu_common/cfmu3.py)",
                 variableNamingConvention="structured")
    SubElement(md, "CoSimulation", modelIdentifier=identifier, needsExecutionTool="false",
               canBeInstantiatedOnlyOncePerProcess="false", canGetAndSetFMUState="true", canSerializeFMUState="true",
               providesDirectionalDerivatives="false", providesAdjointDerivatives="false",
               providesPerElementDependencies="false", maxOutputDerivativeOrder="0",
               providesIntermediateUpdate="false", mightReturnEarlyFromDoStep="false",
               canReturnEarlyAfterIntermediateUpdate="false", hasEventMode="false",
               canHandleVariableCommunicationStepSize="true")
    units2 = root.find("UnitDefinitions")
    units = SubElement(md, "UnitDefinitions")
    names = [u.get("name") for u in units2] if units2 is not None else []
    for name in sorted({*names, "s"}):
        u = SubElement(units, "Unit", name=name)
        base = units2.find(f"Unit[@name='{name}']/BaseUnit") if name in names else None
        SubElement(u, "BaseUnit", dict(base.attrib) if base is not None else {"s": "1"})
        for display, factor in DISPLAY_UNITS.get(name, ()):
            SubElement(u, "DisplayUnit", name=display, factor=repr(factor))
    cats = SubElement(md, "LogCategories")
    for name, text in CATEGORIES.items():
        SubElement(cats, "Category", name=name, description=text)
    exp = root.find("DefaultExperiment")
    if exp is not None:
        SubElement(md, "DefaultExperiment", dict(exp.attrib))
    mv = SubElement(md, "ModelVariables")
    for v in vars3:
        if v.independent:
            SubElement(mv, "Float64", name=v.name, valueReference=str(v.vr), description=v.description,
                       causality="independent", variability="continuous", unit="s")
            continue
        c = v.elements[0]
        attrs = {"name": v.name, "valueReference": str(v.vr)}
        if v.description:
            attrs["description"] = v.description
        attrs["causality"] = c.causality
        attrs["variability"] = c.variability
        if c.causality == "output" or c.causality == "calculatedParameter":
            attrs["initial"] = "calculated"
        integer = c.type == "Integer"
        if c.type in ("Real", "Integer"):
            if c.type == "Real" and v.unit and v.unit != "1":
                attrs["unit"] = v.unit
                if DISPLAY_UNITS.get(v.unit):
                    attrs["displayUnit"] = DISPLAY_UNITS[v.unit][0][0]
            if c.min != -math.inf and not c.min_exclusive:     # FMI cannot declare an exclusive minimum
                attrs["min"] = _bound(c.min, integer)
            if c.max != math.inf:
                attrs["max"] = _bound(c.max, integer)
        if c.start is not None and c.type != "String":
            attrs["start"] = " ".join(_start(e) for e in v.elements)
        el = SubElement(mv, _TYPES3[c.type], attrs)
        if c.type == "String" and c.start is not None:
            for e in v.elements:
                SubElement(el, "Start", value=str(e.start))
        for n in v.shape:
            SubElement(el, "Dimension", start=str(n))
    # the model structure: FMI 2.0 indices (1-based, in the order of root's ModelVariables) -> FMI 3.0 value refs
    order = [sv.get("name") for sv in root.find("ModelVariables")]
    vr3 = {}
    for v in vars3:
        for e in v.elements:
            vr3[e.name] = v.vr
    ms = SubElement(md, "ModelStructure")
    structure2 = root.find("ModelStructure")
    for tag2, tag3 in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        merged: dict[int, set] = {}
        known = structure2.find(tag2) if structure2 is not None else None
        for u in (known if known is not None else ()):
            target = vr3[order[int(u.get("index")) - 1]]
            deps = u.get("dependencies")
            entry = merged.setdefault(target, set() if deps is not None else None)
            if deps is not None and entry is not None:
                entry.update(vr3[order[int(i) - 1]] for i in deps.split())
            elif deps is None:
                merged[target] = None
        for target in sorted(merged):
            deps = merged[target]
            attrs = {"valueReference": str(target)}
            if deps is not None:
                attrs["dependencies"] = " ".join(str(d) for d in sorted(deps))
            SubElement(ms, tag3, attrs)
    indent(md, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(md, encoding="utf-8") + b"\n"


def build_description(identifier: str, sources: Sequence[str], flags: Sequence[str]) -> bytes:
    """``sources/buildDescription.xml`` of the FMI 3.0 source-code FMU: the C sources and the compiler options
    the bits depend on (no reassociation, no fused multiply-add)."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    conf = SubElement(root, "BuildConfiguration", modelIdentifier=identifier)
    files = SubElement(conf, "SourceFileSet", language="C99", compilerOptions=" ".join(flags))
    for name in sources:
        SubElement(files, "SourceFile", name=name)
    SubElement(conf, "Library", name="m")
    indent(root, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"
