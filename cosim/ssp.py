"""SSP 1.0 system files of any system: written from FMUs, connections and parameter values, read into a
:class:`cosim.master.System`, checked before anything is extracted (every failure an :class:`SspError` naming the
file, the component and the parameter; ``docs/cosim.md``).

May import: :mod:`cosim.fmu`, :mod:`cosim.master`, :mod:`fmu_common.files`.
"""
from __future__ import annotations

import math
import os
import re
import zipfile
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from fmu_common.files import atomic_write

from .fmu import ArchiveError, extract_archive, fmi3_view
from .master import Connection, System, Unit

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
    "cosim": "urn:cosim:ssp-events:1",
}
OMS_ANNOTATION = "org.openmodelica"     # OMSimulator reads the system's master (and step) only from this
EVENTS_ANNOTATION = "org.cosim.events"  # timed events (cosim.master.Event); other tools ignore it
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

__all__ = ["SSD_NAME", "SspError", "archive_names", "ssd_name", "write_ssp", "read_ssp_parameters", "read_experiment",
           "read_events", "extract_ssp", "component_path", "parse_value", "system_from_ssp"]

SSD_NAME = "SystemStructure.ssd"


class SspError(ValueError):
    """An SSP file that cannot be used: the message names the file and what is wrong."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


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


def archive_names(fmus: dict[str, Path]) -> dict[str, str]:
    """The archive entry of each component's FMU.

    Parameters
    ----------
    fmus : dict
        Instance name -> FMU file.

    Returns
    -------
    dict
        Instance name -> ``resources/<file name>``: one entry per FMU file (compared by resolved path),
        however many components use it; files of the same name from different folders get
        ``<stem>-2.fmu``, ``<stem>-3.fmu``, ... in the order of the components.
    """
    by_file: dict[str, str] = {}
    taken: set[str] = set()
    out = {}
    for inst, fmu in fmus.items():
        key = os.path.realpath(fmu)
        if key not in by_file:
            name, n = Path(fmu).name, 1
            while f"resources/{name}" in taken:
                n += 1
                name = f"{Path(fmu).stem}-{n}{Path(fmu).suffix}"
            by_file[key] = f"resources/{name}"
            taken.add(by_file[key])
        out[inst] = by_file[key]
    return out


def ssd_name(name: str) -> str:
    """``name`` as the identifier the system's and the description's ``name`` must be for OMSimulator
    (``[A-Za-z][A-Za-z0-9_]*``): every other character an underscore (``exp2-integral`` -> ``exp2_integral``)."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return ident if re.match(r"[A-Za-z]", ident) else f"s_{ident}"


def write_ssp(path, name: str, fmus: dict[str, Path], parameters: dict[str, dict],
              start_time: float = 0.0, stop_time: float = 4.0,
              connections=(), parameter_set: str = "scenario", step: float = 1e-3, events=()) -> Path:
    """Write ``path`` (a ``.ssp`` zip) for the components ``fmus`` (instance -> FMU file), the system named
    :func:`ssd_name` of ``name`` (``name`` itself is its description).

    Parameters
    ----------
    parameters : dict
        ``{instance: {variable: value}}``, written as each component's inline
        parameter set; names are checked against the FMU's model description.
    connections : list of 4-tuples
        ``(start element, start connector, end element, end connector)`` of the system (none by default).
    parameter_set : str
        Name of the parameter set of every component. Masters that group the
        inline sets by name (ecos: ``--parameterSet scenario``) apply them together.
    step : float
        The communication step, written as OMSimulator's annotation
        (``oms:FixedStepMaster stepSize``; OMSimulator needs it to know the system's type).
    events : list of ``(time, instance, variable, value)``
        Timed events, written as an ``org.cosim.events`` annotation of the system.
    """
    path = Path(path)
    ident = ssd_name(name)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": ident})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": ident, "description": name})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    # an FMI 3.0 FMU's arrays are connected and set by element, q[2], as an FMI 2.0 FMU's scalars
    mds = {inst: fmi3_view(read_model_description(str(f))) for inst, f in fmus.items()}
    entries = archive_names(fmus)
    used = {inst: set() for inst in fmus}
    for s_el, s_con, e_el, e_con in connections:
        used[s_el].add(s_con)
        used[e_el].add(e_con)
    for inst, fmu in fmus.items():
        md = mds[inst]
        variables = {v.name: v for v in md.modelVariables}
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": inst, "source": entries[inst],
                              "type": "application/x-fmu-sharedlibrary"})
        # SSP 1.0 wants at least one child in Connectors and Connections: an element without any is left out
        connectors = ET.SubElement(comp, _q("ssd", "Connectors")) if used[inst] else None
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
                if kind == "Real" and not math.isfinite(float(value)):
                    # libcosim cannot parse "INF" and OMSimulator flags it (xs:double allows it)
                    raise ValueError(f"{inst}.{pname} = {value!r}: SSP masters cannot read a value that is not "
                                     f"finite")
                p = ET.SubElement(plist, _q("ssv", "Parameter"), {"name": pname})
                ET.SubElement(p, _q("ssv", kind), {"value": _value_text(kind, value)})
    conns = ET.SubElement(system, _q("ssd", "Connections")) if connections else None
    for s_el, s_con, e_el, e_con in connections:
        ET.SubElement(conns, _q("ssd", "Connection"), {"startElement": s_el, "startConnector": s_con,
                                                      "endElement": e_el, "endConnector": e_con})
    annotations = ET.SubElement(system, _q("ssd", "Annotations"))
    oms = ET.SubElement(ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": OMS_ANNOTATION}),
                        _q("oms", "Annotations"))
    ET.SubElement(ET.SubElement(oms, _q("oms", "SimulationInformation")), _q("oms", "FixedStepMaster"),
                  {"description": "oms-ma", "stepSize": repr(float(step))})
    if events:
        holder = ET.SubElement(ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": EVENTS_ANNOTATION}),
                               _q("cosim", "Events"))
        for t, inst, var, value in events:
            v = {x.name: x for x in mds[inst].modelVariables}[var]
            kind = _SSC_TYPE[v.type]
            ET.SubElement(holder, _q("cosim", "Event"), {"time": repr(float(t)), "element": inst, "variable": var,
                                                         "type": kind, "value": _value_text(kind, value)})
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                               {"startTime": repr(float(start_time)), "stopTime": repr(float(stop_time))})
    # OMSimulator warns of "deprecated content" in a DefaultExperiment without its own annotation
    ET.SubElement(ET.SubElement(ET.SubElement(ET.SubElement(experiment, _q("ssd", "Annotations")), _q(
        "ssc", "Annotation"), {"type": OMS_ANNOTATION}), _q("oms", "Annotations")), _q("oms", "SimulationInformation"),
        {"resultFile": "", "loggingInterval": "0", "bufferSize": "1", "signalFilter": ""})
    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_NAME, ET.tostring(root, encoding="utf-8", xml_declaration=True))
            written = set()
            for inst, fmu in fmus.items():
                if entries[inst] not in written:
                    z.write(fmu, entries[inst])
                    written.add(entries[inst])

    try:                    # a temporary file in the same folder, renamed when complete
        atomic_write(path, write)
    except OSError as exc:
        raise SspError(f"cannot write SSP file {path}: {exc.strerror or exc}") from None
    return path


def _read_root(path) -> ET.Element:
    """The root element of the archive's SSD (:class:`SspError` as :func:`extract_ssp` words it)."""
    path = Path(path)
    try:
        return ET.fromstring(_ssd_bytes(path))
    except (OSError, ET.ParseError) as exc:
        raise SspError(f"SSP file {path}: cannot read its {SSD_NAME} ({exc})") from None


def _ssd_bytes(path: Path) -> bytes:
    """The SSD of the SSP file ``path``; :class:`SspError` if it is missing, a directory, not a zip archive, or
    has no SSD."""
    if not path.is_file():
        raise SspError(f"SSP file {path} {'is a directory' if path.is_dir() else 'does not exist'}")
    try:
        with zipfile.ZipFile(path) as z:
            if SSD_NAME not in z.namelist():
                raise SspError(f"SSP file {path} has no {SSD_NAME}")
            return z.read(SSD_NAME)
    except zipfile.BadZipFile as exc:
        raise SspError(f"SSP file {path} is not a zip archive ({exc})") from None


def read_experiment(path) -> tuple[float, float, float | None]:
    """``(start time, stop time, step or None)`` of an SSP file: its ``DefaultExperiment`` and the step of
    its OMSimulator annotation, if any (:class:`SspError` if the file has none of the times)."""
    root = _read_root(path)
    de = root.find(_q("ssd", "DefaultExperiment"))
    if de is None or de.get("stopTime") is None:
        raise SspError(f"SSP file {path} has no DefaultExperiment stopTime: give --stop-time")
    step = None
    for el in root.iter(_q("oms", "FixedStepMaster")):
        step = parse_value("Real", el.get("stepSize"), f"SSP file {path}: FixedStepMaster stepSize")
    where = f"SSP file {path}: DefaultExperiment"
    return (parse_value("Real", de.get("startTime", "0"), where + " startTime"),
            parse_value("Real", de.get("stopTime"), where + " stopTime"), step)


def read_events(path) -> list[tuple[float, str, str, object]]:
    """``(time, element, variable, value)`` of the file's ``org.cosim.events`` annotation (empty without one)."""
    root = _read_root(path)
    out = []
    for ann in root.iter(_q("ssc", "Annotation")):
        if ann.get("type") != EVENTS_ANNOTATION:
            continue
        for e in ann.iter(_q("cosim", "Event")):
            where = f"SSP file {path}: event {e.get('element')}.{e.get('variable')}"
            t = parse_value("Real", e.get("time"), where + ": time")
            out.append((t, e.get("element"), e.get("variable"), parse_value(e.get("type"), e.get("value"), where)))
    return out


def read_ssp_parameters(path) -> dict[str, dict[str, str]]:
    """``{instance: {variable: value text}}`` of an SSP written by :func:`write_ssp`."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read(SSD_NAME))
    out = {}
    for comp in root.iter(_q("ssd", "Component")):
        pars = {}
        for p in comp.iter(_q("ssv", "Parameter")):
            pars[p.get("name")] = p[0].get("value")
        out[comp.get("name")] = pars
    return out


def extract_ssp(path, dest, **limits) -> Path:
    """Check the SSP archive ``path`` (:func:`cosim.fmu.check_archive`) and extract it into ``dest``.

    Raises
    ------
    SspError
        The file is missing, a directory, not a zip archive, unsafe to extract,
        or has no ``SystemStructure.ssd``.
    """
    path = Path(path)
    _ssd_bytes(path)
    try:
        extract_archive(path, dest, **limits)
    except zipfile.BadZipFile as exc:
        raise SspError(f"SSP file {path} is not a zip archive ({exc})") from None
    except ArchiveError as exc:
        raise SspError(f"SSP file {exc}") from None
    return Path(dest)


def component_path(source: str, root, ssp=None, component: str = "?") -> Path:
    """The file named by a component's ``source`` inside the extracted archive ``root``.

    Only a relative reference inside the archive is accepted (``resources/ArmPlant.fmu``
    or ``./resources/...``): no scheme (``file:``, ``http:``), no absolute path, no
    ``..`` part, and the file must exist.
    """
    where = f"SSP file {ssp}: component {component!r}: source {source!r}"
    url = urlparse(source)
    if url.scheme or url.netloc:
        raise SspError(f"{where} is not a file inside the archive (scheme {url.scheme!r})")
    rel = PurePosixPath(unquote(url.path))
    if rel.is_absolute() or ".." in rel.parts or "\\" in source:
        raise SspError(f"{where} points outside the archive")
    target = Path(root) / rel
    if not target.is_file():
        raise SspError(f"{where}: no such file in the archive")
    return target


_XS_DOUBLE = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_XS_SPECIAL = {"INF": math.inf, "+INF": math.inf, "-INF": -math.inf, "NaN": math.nan}
_XS_INT = re.compile(r"^[+-]?\d+$")
_XS_BOOLEAN = {"true": True, "1": True, "false": False, "0": False}


def parse_value(kind: str, text: str, where: str):
    """The value of an SSP parameter of type ``kind`` (xs:double, xs:int, xs:boolean, else a string).

    Raises :class:`SspError` naming ``where`` when ``text`` is not a literal of the type.
    """
    t = (text or "").strip()
    if kind == "Real" and (_XS_DOUBLE.match(t) or t in _XS_SPECIAL):
        return _XS_SPECIAL[t] if t in _XS_SPECIAL else float(t)
    if kind in ("Integer", "Enumeration") and _XS_INT.match(t):
        return int(t)
    if kind == "Boolean" and t in _XS_BOOLEAN:
        return _XS_BOOLEAN[t]
    if kind in ("Real", "Integer", "Enumeration", "Boolean"):
        raise SspError(f"{where}: {text!r} is not a valid {kind}")
    return text


def _read_ssd(path):
    """``fmpy.ssp.ssd.read_ssd`` (schema-validated); a failure names the file, and the component and
    parameter when a value is not of its type."""
    from fmpy.ssp.ssd import read_ssd

    try:
        return read_ssd(str(path))
    except Exception as exc:  # noqa: BLE001 - lxml and fmpy raise many types for a bad SSD
        try:
            _parameters(read_ssd(str(path), validate=False), path)   # a more precise message, if any
        except SspError:
            raise
        except Exception:  # noqa: BLE001 - not even readable without the schema: report the first error
            pass
        raise SspError(f"SSP file {path}: SystemStructure.ssd is not valid SSP 1.0 ({type(exc).__name__}: "
                       f"{exc})") from None


def _parameters(ssd, path) -> dict[str, dict]:
    """``{component: {parameter: value}}`` of the inline parameter sets, each value parsed as its type."""
    out = {}
    for comp in ssd.system.elements:
        pars = out.setdefault(comp.name, {})
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues or []:
                for p in pset.parameters:
                    pars[p.name] = parse_value(p.type, p.value,
                                               f"SSP file {path}: component {comp.name!r}: parameter {p.name!r}")
    return out


def system_from_ssp(path, unzip_dir) -> System:
    """Read an SSP 1.0 archive with ``fmpy.ssp.ssd.read_ssd`` (schema-validated) into a :class:`System`.

    The archive is checked, then unpacked into ``unzip_dir``, which must outlive
    the simulation (:func:`cosim.ssp.extract_ssp`); each component's source must be
    an FMU inside it (:func:`cosim.ssp.component_path`). Raises :class:`SspError`.
    """
    extract_ssp(path, unzip_dir)
    ssd = _read_ssd(path)
    pars = _parameters(ssd, path)
    units = tuple(Unit(comp.name, component_path(comp.source, unzip_dir, path, comp.name), pars[comp.name])
                  for comp in ssd.system.elements)
    conns = tuple(Connection(c.startElement, c.startConnector, c.endElement, c.endConnector)
                  for c in ssd.system.connections)
    return System(units, conns)
