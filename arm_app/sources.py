"""Signal sources: timed events on a system's inputs as a generated C FMU (FMI 2.0 co-simulation) of piecewise
constant outputs, one per driven input, so that any master runs them (why and how: ``docs/cosim.md``).

Imports :mod:`fmu_common` (the C FMU build, :mod:`fmu_common.build_cfmu`) and :mod:`cosim.master`.
"""
from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from fmu_common import cfmu
from fmu_common.build_cfmu import Flavour, Generated, build_fmu, fmi_headers
from fmu_common.codegen import TRACE, CArg, CFunction, Trace, c_unit, outputs
from fmu_common.params import Var

from cosim.master import ConfigurationError, Connection, Event, System, Unit, event_step

__all__ = ["Signal", "SOURCE_INSTANCE", "split_events", "signals", "source_name", "generate_source",
           "build_source", "add_source"]

SOURCE_INSTANCE = "events"    # the source's instance name (another if the system has a unit of that name)
STEP_TOLERANCE = 1e-9        # relative: a step of another size than the first is refused
_KIND = {"Real": float, "Integer": int, "Boolean": bool}
_FLAGS = ("-O2", "-DNDEBUG", "-fno-fast-math", "-ffp-contract=off", "-Wno-unused-variable")


@dataclass(frozen=True)
class Signal:
    """One output of a source: it drives the input ``unit.variable`` (of ``type``, in ``unit_name``) with
    ``values[0]`` (the input's start value) until ``times[0]``, then ``values[k + 1]`` from ``times[k]`` on."""

    unit: str
    variable: str
    type: str
    unit_name: str | None
    times: tuple
    values: tuple

    @property
    def name(self) -> str:
        """The output's name, ``unit.variable`` of the input it drives."""
        return f"{self.unit}.{self.variable}"

    def parameters(self) -> dict:
        """``{name.time[k]: ..., name.value[k]: ...}``: the schedule as the source's parameters."""
        out = {f"{self.name}.value[0]": self.values[0]}
        for k, (t, v) in enumerate(zip(self.times, self.values[1:]), start=1):
            out[f"{self.name}.time[{k}]"] = t
            out[f"{self.name}.value[{k}]"] = v
        return out


def split_events(events: Sequence[Event], mds: dict) -> tuple[list[Event], list[Event]]:
    """``(events on inputs, events on parameters)``, each in the order given."""
    inputs, parameters = [], []
    for e in events:
        v = {x.name: x for x in mds[e.unit].modelVariables}[e.variable]
        (inputs if v.causality == "input" else parameters).append(e)
    return inputs, parameters


def _typed(kind: str, value):
    if kind == "Real":
        return float(value)
    if kind == "Boolean":
        return value in ("true", "1") if isinstance(value, str) else bool(value)
    return int(value)


def signals(events: Sequence[Event], mds: dict, t0: float, h: float, n_steps: int) -> list[Signal]:
    """The :class:`Signal` of each input that ``events`` set (in the order of its first event).

    The events of one input are sorted by time (stably: of two at one step the later given wins, as in the
    master); one at or after the last step is left out (the master never applies it), and one the master applies
    before the first step is written at ``t0`` (the source has no step size before the first step).
    """
    by_input: dict[tuple[str, str], list[Event]] = {}
    for e in sorted(events, key=lambda e: e.time):
        by_input.setdefault((e.unit, e.variable), []).append(e)
    out = []
    for (unit, variable), evs in by_input.items():
        v = {x.name: x for x in mds[unit].modelVariables}[variable]
        if v.type not in _KIND:
            raise ConfigurationError([f"event {evs[0]}: {unit}.{variable} is a {v.type} input; a signal source drives "
                                      f"Real, Integer and Boolean inputs only"])
        kept = [(e, int(event_step(e.time, t0, h))) for e in evs]
        kept = [(t0 if n == 0 else float(e.time), _typed(v.type, e.value)) for e, n in kept if n < n_steps]
        start = _typed(v.type, v.start if v.start is not None else 0)
        out.append(Signal(unit, variable, v.type, v.unit, tuple(t for t, _ in kept),
                          (start, *(x for _, x in kept))))
    return out


def source_name(sigs: Sequence[Signal]) -> str:
    """The model identifier of the source of ``sigs``: ``EventSource_`` and a digest of its interface and
    schedule (another schedule, another FMU)."""
    h = hashlib.sha256(repr([(s.name, s.type, s.unit_name, s.times, s.values) for s in sigs]).encode())
    return f"EventSource_{h.hexdigest()[:12]}"


def step_function() -> CFunction:
    """:func:`cosim.master.event_step` traced into ``event_step(time, t0, h) -> n`` (the master's rule)."""
    trace = Trace()
    n = event_step(trace.input("time"), trace.input("t0"), trace.input("h"), TRACE)
    body, shape = outputs(trace, (n,))
    return CFunction("event_step", "the step before which an event at time is applied (cosim.master.event_step)",
                     (CArg("time"), CArg("t0"), CArg("h")), tuple(body), shape)


_TEMPLATE = r"""/* model.c of @NAME@: generated by arm_app/sources.py; do not edit. Piecewise constant outputs: output
 * j is its value[0] until the first communication point t_n >= time[1], value[k] from the first t_n >= time[k] on
 * (cosim.master.event_step, traced: src_event_step), t_n = t0 + n h counted over a fixed step h. */
#include <math.h>
#include <stdio.h>

#include "model.h"

@FUNCTIONS@
const size_t model_n_state = 3;     /* steps taken n, the step size h (the first step's; 0 before it), t0 */
const size_t model_n_cache = 0;

/* Whether a breakpoint at `time` holds at the current communication point. */
static int reached(const ModelData *m, double time)
{
    double n;
    if (m->state[1] == 0.0)                     /* at t0, before a step: the breakpoints at or before t0 */
        return time <= m->state[2];
    if (src_event_step(time, m->state[2], m->state[1], &n) != 0)
        return 0;                               /* (time - t0) / h overflows: never reached */
    return n <= m->state[0];
}

int model_setup(ModelData *m, int reset_state, char *why, size_t size)
{
    const double *r = m->real;
    (void)r; (void)why; (void)size;
@CHECKS@
    if (reset_state) {
        m->state[0] = 0.0;
        m->state[1] = 0.0;
        m->state[2] = m->time;
    }
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *why, size_t size)
{
    (void)t;
    /* a master that counts in other units (libcosim: nanoseconds) gives h to a few ulps of t */
    if (m->state[1] != 0.0 && fabs(h - m->state[1]) > @TOL@ * m->state[1]) {
        snprintf(why, size, "the communication step changed from %.17g to %.17g; the schedule's communication "
                 "points t0 + n h need a fixed step", m->state[1], h);
        return 1;
    }
    if (m->state[1] == 0.0)
        m->state[1] = h;                        /* the first step's size is the step h */
    m->state[0] += 1.0;
    return 0;
}

int model_outputs(ModelData *m, char *why, size_t size)
{
    (void)why; (void)size;
@OUTPUTS@
    return 0;
}
"""

_ARRAY = {"Real": "real", "Integer": "integer", "Boolean": "boolean"}


def _variables(sigs: Sequence[Signal]) -> list[tuple[str, str, str, str | None, object, str]]:
    """``(name, causality, type, unit, start, description)`` of the source's variables in value-reference
    order: each signal's output, then its schedule."""
    rows = []
    for s in sigs:
        rows.append((s.name, "output", s.type, s.unit_name, None, f"drives {s.name} (piecewise constant)"))
    for s in sigs:
        rows.append((f"{s.name}.value[0]", "parameter", s.type, s.unit_name, s.values[0],
                     f"{s.name} before {s.name}.time[1] (the input's start value)"))
        for k, (t, v) in enumerate(zip(s.times, s.values[1:]), start=1):
            rows.append((f"{s.name}.time[{k}]", "parameter", "Real", "s", t,
                         f"from the first communication point at or after it, {s.name} is {s.name}.value[{k}]"))
            rows.append((f"{s.name}.value[{k}]", "parameter", s.type, s.unit_name, v,
                         f"{s.name} from {s.name}.time[{k}] on"))
    return rows


def _start_text(kind: str, value) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return str(int(value))


def _description(name: str, sigs: Sequence[Signal], units: dict) -> tuple[Element, list[Var]]:
    """The model description (as pythonfmu writes one, for :func:`fmu_common.cfmu.model_description`) and the
    variables' declarations."""
    root = Element("fmiModelDescription", fmiVersion="2.0", modelName=name, guid="",
                   description="timed events as piecewise constant outputs (arm_app.sources)",
                   variableNamingConvention="structured")
    SubElement(root, "CoSimulation", modelIdentifier=name)
    rows = _variables(sigs)
    used = sorted({r[3] for r in rows if r[3] and r[2] == "Real"})
    if used:
        defs = SubElement(root, "UnitDefinitions")
        for u in used:
            unit = SubElement(defs, "Unit", name=u)
            base = units.get(u)
            attrs = {} if base is None else {k: str(getattr(base, k)) for k in ("kg", "m", "s", "A", "K", "mol",
                                                                                  "cd", "rad") if getattr(base, k)}
            if base is not None and base.factor != 1.0:
                attrs["factor"] = repr(base.factor)
            if base is not None and base.offset != 0.0:
                attrs["offset"] = repr(base.offset)
            if u == "s" and base is None:
                attrs = {"s": "1"}
            SubElement(unit, "BaseUnit", attrs)
    mv = SubElement(root, "ModelVariables")
    decls = []
    for vr, (vname, causality, kind, unit, start, text) in enumerate(rows):
        sv = SubElement(mv, "ScalarVariable", name=vname, valueReference=str(vr), description=text,
                        causality=causality, variability="discrete" if causality == "output" else "fixed")
        if causality == "output":
            sv.set("initial", "calculated")
        typed = SubElement(sv, kind)
        if start is not None:
            typed.set("start", _start_text(kind, start))
        if unit and kind == "Real":
            typed.set("unit", unit)
        decls.append(Var(vname, causality, unit if kind == "Real" else None, text, _KIND[kind]))
    ms = SubElement(root, "ModelStructure")
    outs = SubElement(ms, "Outputs")
    for i in range(1, len(sigs) + 1):
        SubElement(outs, "Unknown", index=str(i), dependencies="")
    init = SubElement(ms, "InitialUnknowns")
    for i in range(1, len(sigs) + 1):
        SubElement(init, "Unknown", index=str(i))
    return root, decls


def _model_c(name: str, sigs: Sequence[Signal], index: dict) -> str:
    checks, outs = [], []
    for s in sigs:
        times = [f"r[{index[f'{s.name}.time[{k}]']}]" for k in range(1, len(s.times) + 1)]
        for k in range(1, len(times)):
            checks.append(f"    if (!({times[k - 1]} <= {times[k]})) {{\n"
                          f"        snprintf(why, size, \"{s.name}.time[{k + 1}] = %.17g is before {s.name}.time[{k}] "
                          f"= %.17g: the times must not decrease\", {times[k]}, {times[k - 1]});\n"
                          f"        return 1;\n    }}")
        arr = f"m->{_ARRAY[s.type]}"
        ctype = "double" if s.type == "Real" else "int"
        lines = [f"    {{   /* {s.name} */", f"        {ctype} y = {arr}[{index[f'{s.name}.value[0]']}];"]
        for k, t in enumerate(times, start=1):
            lines.append(f"        if (reached(m, m->real{t[1:]}))")
            lines.append(f"            y = {arr}[{index[f'{s.name}.value[{k}]']}];")
        lines += [f"        {arr}[{index[s.name]}] = y;", "    }"]
        outs.append("\n".join(lines))
    functions = c_unit([step_function()], "cosim.master.event_step", prefix="src_", static=True)
    text = _TEMPLATE
    for key, value in {"@NAME@": name, "@FUNCTIONS@": functions, "@CHECKS@": "\n".join(checks),
                       "@OUTPUTS@": "\n".join(outs), "@TOL@": repr(STEP_TOLERANCE)}.items():
        text = text.replace(key, value)
    return text


def generate_source(sigs: Sequence[Signal], units: dict | None = None) -> Generated:
    """Everything of the source FMU of ``sigs`` but its binaries (:class:`fmu_common.build_cfmu.Generated`); ``units``:
    the unit definitions (fmpy's ``BaseUnit`` by name) of the inputs' units."""
    name = source_name(sigs)
    root, decls = _description(name, sigs, units or {})
    cvars = cfmu.c_variables(root, decls)
    files = {n: (cfmu.C_DIR / n).read_text() for n in (*cfmu.GLUE_SOURCES, *cfmu.GLUE_HEADERS)}
    files["model.c"] = _model_c(name, sigs, {v.name: v.index for v in cvars})
    files.update(fmi_headers())
    guid = cfmu.c_guid(name, cvars, files)
    files["config.h"] = cfmu.config_h(name, guid, cvars)
    md = cfmu.model_description(root, guid, sorted(n for n in files if n.endswith(".c")))
    # the schedule's communication points t0 + n h need a fixed step (model_do_step refuses another)
    md = md.replace(b'canHandleVariableCommunicationStepSize="true"', b'canHandleVariableCommunicationStepSize="false"')
    return Generated(name, guid, files, md, _FLAGS)


def build_source(sigs: Sequence[Signal], out: Path, units: dict | None = None, cross: str | None | bool = True) -> Path:
    """Build the source FMU of ``sigs`` into ``out/<source_name>.fmu`` (:func:`fmu_common.build_cfmu.build_fmu`)."""
    gen = generate_source(sigs, units)
    flavour = Flavour("signal source", "linux64", "win64", lambda _name: gen, (Path(__file__),))
    return build_fmu(flavour, gen.name, Path(out), cross=cross)


def add_source(system: System, events: Sequence[Event], mds: dict, t0: float, h: float, n_steps: int,
               out: Path) -> tuple[System, list[Event]]:
    """``system`` with a source unit that drives every input ``events`` set (built into ``out``), and the events
    left (those on parameters, which no connection can set). Without events on inputs: ``system`` unchanged."""
    on_inputs, rest = split_events(events, mds)
    sigs = signals(on_inputs, mds, t0, h, n_steps)
    if not sigs:
        return system, list(rest)
    units = {}
    for s in sigs:
        units.update({u.name: u.baseUnit for u in mds[s.unit].unitDefinitions if u.baseUnit is not None})
    fmu = build_source(sigs, out, units)
    names = {u.name for u in system.units}
    inst, n = SOURCE_INSTANCE, 1
    while inst in names:
        n += 1
        inst = f"{SOURCE_INSTANCE}_{n}"
    pars = {}
    for s in sigs:
        pars.update(s.parameters())
    conns = tuple(Connection(inst, s.name, s.unit, s.variable) for s in sigs)
    return System((*system.units, Unit(inst, fmu, pars)), (*system.connections, *conns)), list(rest)

