"""SSP 1.0 system files: the closed loop of a scenario as a ``.ssp`` archive.

The archive holds ``SystemStructure.ssd`` and the FMUs under ``resources/``.
The SSD names three components, ``plant`` (ArmPlant), ``controller``
(TaskSpaceController) and ``trajectory`` (TaskTrajectory), the 18 connections of
the loop, and the scenario's parameter values as inline parameter sets.

Neither fmpy (which reads SSP but writes none) nor pyssp-standard 0.9 (whose
writer has no API for components with inline parameter bindings) builds such a
file, so it is written with ElementTree here and checked by reading it back
with ``fmpy.ssp.ssd.read_ssd``, which validates it against the SSP 1.0 schema.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmpy import read_model_description

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

__all__ = ["COMPONENTS", "loop_connections", "write_ssp", "read_ssp_parameters"]

# instance name -> FMU file stem
COMPONENTS = {"plant": "ArmPlant", "controller": "TaskSpaceController", "trajectory": "TaskTrajectory"}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def loop_connections() -> list[tuple[str, str, str, str]]:
    """``(start element, start connector, end element, end connector)`` of the closed loop."""
    conns = []
    for i in (1, 2, 3):
        conns.append(("plant", f"q[{i}]", "controller", f"q[{i}]"))
        conns.append(("plant", f"qd[{i}]", "controller", f"qd[{i}]"))
        conns.append(("controller", f"tau[{i}]", "plant", f"tau[{i}]"))
        for k in ("p_ref", "v_ref", "a_ref"):
            conns.append(("trajectory", f"{k}[{i}]", "controller", f"{k}[{i}]"))
    return conns


_SSC_TYPE = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String",
             "Enumeration": "Integer"}
_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter"}


def _value_text(kind: str, value) -> str:
    if kind == "Real":
        v = float(value)
        return "INF" if v == float("inf") else "-INF" if v == float("-inf") else repr(v)
    if kind == "Boolean":
        return "true" if bool(value) else "false"
    if kind == "Integer":
        return str(int(value))
    return str(value)


def write_ssp(path, name: str, fmus: dict[str, Path], parameters: dict[str, dict],
              start_time: float = 0.0, stop_time: float = 4.0,
              connections=None, parameter_set: str = "scenario") -> Path:
    """Write ``path`` (a ``.ssp`` zip) for the components ``fmus`` (instance -> FMU file).

    Parameters
    ----------
    parameters : dict
        ``{instance: {variable: value}}``, written as each component's inline
        parameter set; names are checked against the FMU's model description.
    connections : list of 4-tuples, optional
        Defaults to :func:`loop_connections`.
    parameter_set : str
        Name of the parameter set of every component. Masters that group the
        inline sets by name (ecos: ``--parameterSet scenario``) apply them together.
    """
    path = Path(path)
    connections = loop_connections() if connections is None else connections
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    mds = {inst: read_model_description(str(f)) for inst, f in fmus.items()}
    used = {inst: set() for inst in fmus}
    for s_el, s_con, e_el, e_con in connections:
        used[s_el].add(s_con)
        used[e_el].add(e_con)
    for inst, fmu in fmus.items():
        md = mds[inst]
        variables = {v.name: v for v in md.modelVariables}
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": inst, "source": f"resources/{Path(fmu).name}",
                              "type": "application/x-fmu-sharedlibrary"})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for vname in sorted(used[inst], key=lambda n: variables[n].valueReference):
            v = variables[vname]
            c = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": vname, "kind": _CAUSALITY[v.causality]})
            ET.SubElement(c, _q("ssc", _SSC_TYPE[v.type]))
        pars = parameters.get(inst, {})
        if pars:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"), {"version": "1.0", "name": parameter_set})
            plist = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in pars.items():
                if pname not in variables:
                    raise KeyError(f"{inst}: no variable {pname!r} in {Path(fmu).name}")
                kind = _SSC_TYPE[variables[pname].type]
                if kind == "Real" and math.isinf(float(value)):
                    # libcosim cannot parse "INF" (xs:double allows it): an infinite value is
                    # left out where it is the FMU's own start value, and refused otherwise
                    start = variables[pname].start
                    if start is not None and float(start.replace("INF", "inf")) == float(value):
                        continue
                    raise ValueError(f"{inst}.{pname} = {value!r}: SSP masters cannot read an infinite value")
                p = ET.SubElement(plist, _q("ssv", "Parameter"), {"name": pname})
                ET.SubElement(p, _q("ssv", kind), {"value": _value_text(kind, value)})
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for s_el, s_con, e_el, e_con in connections:
        ET.SubElement(conns, _q("ssd", "Connection"), {"startElement": s_el, "startConnector": s_con,
                                                      "endElement": e_el, "endConnector": e_con})
    ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                  {"startTime": repr(float(start_time)), "stopTime": repr(float(stop_time))})
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="utf-8", xml_declaration=True))
        for fmu in fmus.values():
            z.write(fmu, f"resources/{Path(fmu).name}")
    return path


def read_ssp_parameters(path) -> dict[str, dict[str, str]]:
    """``{instance: {variable: value text}}`` of an SSP written by :func:`write_ssp`."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    out = {}
    for comp in root.iter(_q("ssd", "Component")):
        pars = {}
        for p in comp.iter(_q("ssv", "Parameter")):
            pars[p.get("name")] = p[0].get("value")
        out[comp.get("name")] = pars
    return out
