"""The C FMU of a unit: its ``config.h`` (the variable table of the C glue, ``fmu_common/c/glue.h``) and its
modelDescription.xml, written from the same declarations as the unit's pythonfmu FMU.

Imports only the standard library and :mod:`fmu_common`.
"""
from __future__ import annotations

import copy
import hashlib
import math
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from fmu_common.params import Var

__all__ = ["C_DIR", "GLUE_SOURCES", "GLUE_HEADERS", "CATEGORIES", "STATE_FORMAT", "GENERATION_TOOL", "CVar",
           "c_variables", "c_string", "c_double", "c_guid", "resource_marker", "config_h", "model_description"]

C_DIR = Path(__file__).with_name("c")
# the sources every C FMU of a generated model ships
GLUE_SOURCES = ("fmi2Functions.c", "glue_common.c", "backend_model.c")
GLUE_HEADERS = ("glue.h", "glue_common.h", "model.h")
# the log categories of the glue (glue_categories in fmu_common/c/glue_common.c, in the same order)
CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}
STATE_FORMAT = 1                 # FORMAT_VERSION of the glue's serialised FMU state
GENERATION_TOOL = "fmurobust C FMU (fmu_common/cfmu.py)"
_TYPES = {"Real": "VT_REAL", "Integer": "VT_INTEGER", "Boolean": "VT_BOOLEAN", "String": "VT_STRING"}
_CAUSALITIES = {"parameter": "CAUS_PARAMETER", "calculatedParameter": "CAUS_CALCULATED_PARAMETER",
                "input": "CAUS_INPUT", "output": "CAUS_OUTPUT", "local": "CAUS_LOCAL"}
_VARIABILITIES = {"constant": "VAR_CONSTANT", "fixed": "VAR_FIXED", "tunable": "VAR_TUNABLE",
                  "discrete": "VAR_DISCRETE", "continuous": "VAR_CONTINUOUS"}


@dataclass(frozen=True)
class CVar:
    """One row of the glue's variable table (``VarInfo``): the model description's variable with what its
    declaration (:class:`~fmu_common.params.Var`) adds (an exclusive bound, infinities)."""

    name: str
    vr: int
    type: str                    # Real, Integer, Boolean, String
    causality: str
    variability: str
    min: float
    max: float
    min_exclusive: bool
    allow_inf: bool
    start: object                # float, int, bool or str (None for an output: initial="calculated")
    index: int                   # position among the variables of its type
    max_exclusive: bool = False  # the core needs < max (singular_tol < 1)


def _number(text: str | None, default: float) -> float:
    return default if text is None else float(text.replace("INF", "inf"))  # xs:double: INF, -INF


def c_variables(root: Element, variables: Sequence[Var]) -> list[CVar]:
    """The variable table of the model description ``root`` (its ``ModelVariables``), ordered by value
    reference; ``variables`` are the unit's declarations (by name; every variable must have one)."""
    declared = {v.name: v for v in variables}
    rows = []
    for sv in root.find("ModelVariables"):
        typed = sv[0]
        decl = declared[sv.get("name")]
        start = typed.get("start")
        if start is not None:
            start = {"Real": lambda s: _number(s, 0.0), "Integer": int, "Boolean": lambda s: s == "true",
                     "String": str}[typed.tag](start)
        rows.append((int(sv.get("valueReference")), sv, typed, decl, start))
    rows.sort(key=lambda r: r[0])
    count: dict[str, int] = {}
    out = []
    for vr, sv, typed, decl, start in rows:
        index = count.get(typed.tag, 0)
        count[typed.tag] = index + 1
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous" if typed.tag == "Real" else "discrete")
        lo = -math.inf if decl.min is None else float(decl.min)      # an exclusive min is not in the XML
        hi = math.inf if decl.max is None else float(decl.max)
        out.append(CVar(sv.get("name"), vr, typed.tag, causality, variability, lo, hi, decl.min_exclusive,
                        decl.allow_inf, start, index, decl.max_exclusive))
    return out


def c_string(text: str) -> str:
    """``text`` as a C string literal (UTF-8; quotes, backslashes and non-ASCII bytes escaped)."""
    out = []
    for b in text.encode():
        ch = chr(b)
        out.append("\\" + ch if ch in '"\\' else ch if 32 <= b < 127 and ch != "?" else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def c_double(x: float) -> str:
    """A C literal of the double ``x``, exact (hexadecimal; ``HUGE_VAL`` for infinity)."""
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    if math.isnan(x):
        raise ValueError("no C literal for NaN")
    text = x.hex()
    return f"({text})" if text.startswith("-") else text


def c_guid(identifier: str, cvars: Sequence[CVar], sources: Mapping[str, str]) -> str:
    """The GUID of a C FMU: a hash of its model identifier, its variable table, the state format and every
    source it is built from (another implementation, another GUID)."""
    h = hashlib.sha256(f"cfmu:{identifier}:{STATE_FORMAT}\n".encode())
    for v in cvars:
        h.update(repr(v).encode())
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name].encode() + b"\0")
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "urn:fmurobust:cfmu:" + h.hexdigest()))


def resource_marker(guid: str) -> str:
    """The file in a C FMU's ``resources/`` by which the glue knows its own resources
    (``ModelInfo.resource_marker``)."""
    return f"{guid}.guid"


def config_h(identifier: str, guid: str, cvars: Sequence[CVar], backend: str = "model_backend") -> str:
    """The ``config.h`` of a C FMU: ``MODEL_INFO``, the ``ModelInfo`` of the glue with the variable table
    ``cvars``, computed by the backend ``backend`` (a ``const Backend`` defined in one of the sources)."""
    lines = [f"/* config.h of {identifier}: generated by fmu_common/cfmu.py from the unit's variable declarations; "
             "do not edit. */",
             "#ifndef FMU_CONFIG_H", "#define FMU_CONFIG_H", "", "#include <math.h>", '#include "glue.h"', "",
             f"extern const Backend {backend};", ""]
    lines.append(f"static const VarInfo model_vars[{max(len(cvars), 1)}] = {{")
    for v in cvars:
        real = c_double(float(v.start)) if v.type == "Real" and v.start is not None else "0.0"
        integer = str(int(v.start)) if v.type in ("Integer", "Boolean") and v.start is not None else "0"
        string = c_string(v.start) if v.type == "String" and v.start is not None else "NULL"
        lines.append(f"    {{{c_string(v.name)}, {v.vr}u, {_TYPES[v.type]}, {_CAUSALITIES[v.causality]}, "
                     f"{_VARIABILITIES[v.variability]}, {c_double(v.min)}, {c_double(v.max)}, "
                     f"{int(v.min_exclusive)}, {int(v.max_exclusive)}, {int(v.allow_inf)}, {real}, {integer}, "
                     f"{string}, {v.index}}},")
    lines.append("};")
    n = {t: sum(v.type == t for v in cvars) for t in _TYPES}
    lines += ["", "static const ModelInfo MODEL_INFO = {",
              f"    {c_string(identifier)}, {c_string(guid)}, model_vars, {len(cvars)},",
              f"    {n['Real']}, {n['Integer']}, {n['Boolean']}, {n['String']},",
              f"    {c_string(resource_marker(guid))}, &{backend},", "};", "", "#endif", ""]
    return "\n".join(lines)


def model_description(root: Element, guid: str, sources: Sequence[str], description: str | None = None) -> bytes:
    """The modelDescription.xml of the C FMU of the pythonfmu model description ``root``: the same variables,
    units, structure and default experiment; its own ``guid``, no execution tool, the glue's log categories,
    and ``<SourceFiles>`` listing ``sources`` (the .c files)."""
    md = copy.deepcopy(root)
    md.set("guid", guid)
    md.set("generationTool", GENERATION_TOOL)
    md.attrib.pop("generationDateAndTime", None)
    if description is not None:
        md.set("description", description)
    cs = md.find("CoSimulation")
    identifier = cs.get("modelIdentifier")
    cs.attrib.clear()
    cs.attrib.update(modelIdentifier=identifier, needsExecutionTool="false",
                     canHandleVariableCommunicationStepSize="true", canInterpolateInputs="false",
                     maxOutputDerivativeOrder="0", canRunAsynchronuously="false",
                     canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                     canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                     providesDirectionalDerivative="false")
    for child in list(cs):
        cs.remove(child)
    files = SubElement(cs, "SourceFiles")
    for name in sources:
        SubElement(files, "File", name=name)
    old = md.find("LogCategories")
    children = list(md)
    at = children.index(old) if old is not None else children.index(md.find("ModelVariables"))
    if old is not None:
        md.remove(old)
    cats = Element("LogCategories")
    for name, text in CATEGORIES.items():
        SubElement(cats, "Category", name=name, description=text)
    md.insert(at, cats)
    indent(md, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(md, encoding="utf-8") + b"\n"
