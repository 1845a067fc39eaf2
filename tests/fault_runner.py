"""Fault injection on the project's FMUs through raw FMI calls (FMPy), many cases per process.

Every case starts a fresh instance, drives it through the FMI call sequence
``setupExperiment, enterInitializationMode, exitInitializationMode, doStep(0, h),
doStep(h, h), terminate`` and injects one fault at one of four points: *instantiated*
(before ``setupExperiment``), *initialization* (after ``enterInitializationMode``),
*stepping* (after the first ``doStep``) or *terminated* (after ``terminate``). A fifth
group, *instantiate*, calls ``fmi2Instantiate`` itself: every form of resource URI
(RFC 8089), a missing or foreign resource directory, other URI schemes, an empty or NULL
location, a wrong GUID, another FMU's GUID, ModelExchange as fmuType, an empty instance name.

What each call must return comes from one table, :data:`EXPECTED`: the status FMI 2.0
prescribes for each kind of call (fmi2OK for a legal one, fmi2Error for a refused one, NULL
for a refused instantiation). :func:`expectation` says which kind a case's call is, from the
model description and the variables' accepted ranges (:func:`ranges`). A case then checks that

* the call returned exactly the status of the table, and a refused call logged an error
  naming the FMI function (a refusal without a message fails as *silent*);
* a refused call changed nothing: every variable reads the same before and after;
* the instance goes on correctly: after the refused value is set back, the rest of the
  sequence returns ``fmi2OK`` and every variable at the end equals, to the bit, a run
  without the fault; an accepted value reads back as set;
* ``fmi2FreeInstance`` returns (the process is still alive for the next case: a dead
  process fails the case as *killed*).

The table holds for every FMU in front of the project's C glue (``fmu_common/c``): the
Python FMUs and the C FMUs alike.

Usage::

    python tests/fault_runner.py --list [--fmus DIR]          # every case id, one per line
    python tests/fault_runner.py [--fmus DIR] < ids           # run them: one result line per case
    python tests/fault_runner.py --all [--fmus DIR] [--markdown] [--jobs N]
                                                              # run all, supervised; print the counts
    python tests/fault_runner.py --leak 2000                  # memory per instantiate/free cycle

A result line is ``RESULT <json>`` with ``case``, ``outcome`` (``refused``, ``accepted`` or
``failed``), ``kind`` (of a failure: ``killed``, ``silent``, ``status`` or ``check``) and
``detail``; ``START <case>`` is printed (flushed) before each case, so that a supervisor
knows which case was running if the process dies. :func:`supervise` runs a list of cases in
subprocesses, counts a dead process as a killed case and re-runs the rest of its group in a
fresh process.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal")
NULL = "NULL"                     # what fmi2Instantiate returns when it refuses
# FMI 2.0 (co-simulation): the status each kind of call must return. A call the standard does not allow, in
# this state or with these arguments, is refused with fmi2Error and a logged reason, and changes nothing.
EXPECTED = {
    "legal": OK,                          # a call the state machine allows, with valid arguments
    "unknown value reference": ERROR,     # 2.1.7: a value reference that is not in the model description
    "wrong type": ERROR,                  # 2.1.7: fmi2Get/SetXXX of a variable of another type
    "not settable now": ERROR,            # 4.2.4: outputs never; fixed parameters only before
                                          #        fmi2ExitInitializationMode; inputs until fmi2Terminate
    "not gettable now": ERROR,            # 4.2.4: no fmi2GetXXX before fmi2EnterInitializationMode
    "invalid value": ERROR,               # 2.2.7: outside the variable's range; a non-finite Real; a NULL String
    "call out of sequence": ERROR,        # 4.2.4: a call that the state machine does not allow in this state
    "invalid argument": ERROR,            # 2.1.6, 4.2.3: a non-finite start time; doStep with h <= 0 or a
                                          #        communication point that is not the FMU's time
    "state of another FMU": ERROR,        # 2.1.8: fmi2SetFMUstate with a state this instance did not make
    "invalid serialized state": ERROR,    # 2.1.8: fmi2DeSerializeFMUstate of bytes that are no state of this FMU
    "invalid state content": ERROR,       # 2.1.8: fmi2SetFMUstate of a well-framed state this FMU cannot take
    "instantiation refused": NULL,        # 2.1.5: fmi2Instantiate returns NULL (and logs why)
}
STATES = ("instantiated", "initialization", "stepping", "terminated")
GROUPS = ("instantiate",) + STATES        # the instantiation faults, then the faults in each state
TYPES = ("Real", "Integer", "Boolean", "String")
# values of each type that a host may pass (labels in case ids)
VALUES = {
    "Real": {"nan": math.nan, "+inf": math.inf, "-inf": -math.inf, "+1e308": 1e308, "-1e308": -1e308,
             "zero": 0.0},
    "Integer": {"int_max": 2**31 - 1, "int_min": -(2**31), "zero": 0},
    "Boolean": {"true": 1, "false": 0},
    "String": {"empty": "", "unicode": "\u00e9\u4e2d\u2603", "long": "x" * 100_000, "null": None},
}
# a value of the right Python type for each FMI type (for wrong-type sets)
WRONG = {"Real": 0.5, "Integer": 3, "Boolean": 1, "String": "exp2"}
UNKNOWN_VRS = {"past_end": None, "vr_max": 2**32 - 1, "million": 10**6}
SEQUENCE = ("setupExperiment", "enterInitializationMode", "exitInitializationMode", "doStep0", "doStep1",
            "terminate")
AFTER = {"instantiated": 0, "initialization": 2, "stepping": 4, "terminated": 6}   # calls done before the fault
CALLS = {  # call-sequence faults: (FMI function named in the log, calls allowed in which states)
    "setupExperiment": ("fmi2SetupExperiment", ("instantiated",)),
    "setupExperiment(t0=nan)": ("fmi2SetupExperiment", ()),
    "enterInitializationMode": ("fmi2EnterInitializationMode", ("instantiated",)),
    "exitInitializationMode": ("fmi2ExitInitializationMode", ("initialization",)),
    "terminate": ("fmi2Terminate", ("stepping",)),
    "doStep(t=nan)": ("fmi2DoStep", ()), "doStep(t=+inf)": ("fmi2DoStep", ()),
    "doStep(t=wrong)": ("fmi2DoStep", ()), "doStep(h=0)": ("fmi2DoStep", ()), "doStep(h=-1e-3)": ("fmi2DoStep", ()),
    "doStep(h=nan)": ("fmi2DoStep", ()), "doStep(h=+inf)": ("fmi2DoStep", ()),
    "doStep(t=1e308,h=1e308)": ("fmi2DoStep", ()), "doStep(past stop time)": ("fmi2DoStep", ()),
    "reset": ("fmi2Reset", STATES),
}
# serialised states: not a state of this FMU (refused by fmi2DeSerializeFMUstate), or a well-framed state
# whose content is not valid (refused by fmi2SetFMUstate)
BLOBS = {"empty": "invalid serialized state", "zeros": "invalid serialized state",
         "text": "invalid serialized state", "random": "invalid serialized state",
         "truncated": "invalid serialized state", "one_byte_short": "invalid serialized state",
         "bit_flip": "invalid serialized state", "wrong_version": "invalid serialized state",
         "other_fmu": "invalid serialized state", "frame_time_nan": "invalid serialized state",
         "payload_half": "invalid state content", "payload_empty": "invalid state content"}
# content faults of a Python FMU's payload (fmu_common.fmu_state.FmuState), resealed
PYTHON_BLOBS = {"python_wrong_content": "invalid state content", "python_huge_output": "invalid state content",
                "python_huge_time": "invalid state content", "python_lone_surrogate": "invalid state content"}
# fmi2Instantiate faults: a resource location (RFC 8089 forms of the FMU's own resources are legal) or another
# argument; label -> kind of call
INSTANTIATE = {
    "uri:file:///path": "legal", "uri:file:/path": "legal", "uri:file://localhost/path": "legal",
    "uri:percent-encoded": "legal", "uri:trailing-slash": "legal", "uri:path-with-space": "legal",
    "uri:missing-directory": "instantiation refused", "uri:http": "instantiation refused",
    "uri:other-host": "instantiation refused", "uri:plain-path": "instantiation refused",
    "uri:relative": "instantiation refused", "uri:query": "instantiation refused",
    "uri:empty": "instantiation refused", "uri:null": "instantiation refused",
    "uri:other-fmu-resources": "instantiation refused", "uri:bad-percent": "instantiation refused",
    "guid:wrong": "instantiation refused", "guid:other-fmu": "instantiation refused",
    "guid:null": "instantiation refused", "type:model-exchange": "instantiation refused",
    "name:empty": "instantiation refused", "name:null": "instantiation refused",
}


@dataclass(frozen=True)
class Case:
    """One fault: ``fmu``, the ``state`` it is injected in, the ``action`` and its ``target`` and ``value``."""

    fmu: str
    state: str
    action: str        # setReal..setString, getReal..getString, call, state, instantiate
    target: str        # a variable name, "vr=<label>", a call, a state fault or an instantiation fault
    value: str = "-"

    @property
    def id(self) -> str:
        return "|".join((self.fmu, self.state, self.action, self.target, self.value))

    @classmethod
    def parse(cls, text: str) -> Case:
        return cls(*text.strip().split("|"))


# ------------------------------------------------------------------------------------------ the cases
def is_python_fmu(md) -> bool:
    return (md.generationTool or "").startswith("PythonFMU")


def all_cases(mds: dict) -> list[Case]:
    """Every FMU x every instantiation fault, and every FMU x every variable x every value and wrong type x
    every state, unknown references, calls out of sequence, and FMU-state faults (own, foreign, corrupted)."""
    out = []
    for fmu, md in mds.items():
        out += [Case(fmu, "instantiate", "instantiate", label) for label in INSTANTIATE]
        for state in STATES:
            for v in md.modelVariables:
                for label in VALUES[v.type]:
                    out.append(Case(fmu, state, f"set{v.type}", v.name, label))
                for t in TYPES:
                    if t != v.type:
                        out += [Case(fmu, state, f"set{t}", v.name, "wrong_type"),
                                Case(fmu, state, f"get{t}", v.name, "wrong_type")]
                out.append(Case(fmu, state, f"get{v.type}", v.name))
            for label in UNKNOWN_VRS:
                for t in TYPES:
                    out += [Case(fmu, state, f"set{t}", f"vr={label}"), Case(fmu, state, f"get{t}", f"vr={label}")]
            out += [Case(fmu, state, "call", c) for c in CALLS if c != "doStep(past stop time)" or
                    state == "instantiated"]      # the case sets the stop time first
            out += [Case(fmu, state, "state", t) for t in ("roundtrip", "serialized_roundtrip", "reuse")]
            out += [Case(fmu, state, "state", f"foreign:{other}") for other in mds if other != fmu]
            blobs = {**BLOBS, **(PYTHON_BLOBS if is_python_fmu(md) else {})}
            out += [Case(fmu, state, "state", f"blob:{b}") for b in blobs]
    return out


# ------------------------------------------------------------------------------------------ ranges
@dataclass(frozen=True)
class Range:
    """The values a variable accepts: its declaration where the project has one (an exclusive bound, which
    FMI 2.0 cannot declare; a selection is an Integer 1 .. n), else its model description."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_exclusive: bool = False
    hi_exclusive: bool = False
    allow_inf: bool = False

    def accepts(self, value) -> bool:
        if value is None:
            return False
        if isinstance(value, str):
            return True
        if math.isnan(value) or (math.isinf(value) and not (self.allow_inf and value > 0)):
            return False
        return (value > self.lo if self.lo_exclusive else value >= self.lo) and \
            (value < self.hi if self.hi_exclusive else value <= self.hi)


_DECLARATIONS = """
import json, math, sys
from arm_app.build import arm_slave_class
from arm_app.build_c import DESCRIBED
from study.docgen import slave_classes
names = json.loads(sys.argv[1])
for cls in [*slave_classes().values(), *(arm_slave_class(n) for n in DESCRIBED)]:
    if [v.name for v in cls.VARIABLES] == names:
        print(json.dumps({v.name: [-math.inf if v.min is None else v.min, math.inf if v.max is None else v.max,
                                   v.min_exclusive, v.max_exclusive, v.allow_inf] for v in cls.VARIABLES}))
        break
else:
    print("{}")
"""


def ranges(md) -> dict:
    """``{name: Range}`` of every variable of ``md``. The declarations are the project's slave classes, the
    described arms' too (the C FMUs are made from the same declarations): the class whose variables have the same
    names as ``md``'s, read in a subprocess (this process hosts the FMUs, whose embedded code has modules of the
    same names)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", _DECLARATIONS, json.dumps([v.name for v in md.modelVariables])],
                         cwd=str(ROOT), env=env, capture_output=True, text=True, timeout=300, check=False)
    declared = json.loads(res.stdout) if res.returncode == 0 and res.stdout.strip() else {}
    out = {}
    for v in md.modelVariables:
        d = declared.get(v.name)
        if d is not None:
            out[v.name] = Range(*d)
        else:
            lo = -math.inf if v.min is None else float(v.min)
            hi = math.inf if v.max is None else float(v.max)
            out[v.name] = Range(lo, hi, allow_inf=str(v.start) in ("INF", "inf"))
    return out


# ------------------------------------------------------------------------------------------ execution
class Failure(AssertionError):
    """A case's check failed (the message says which); ``kind``: ``silent`` (refused nothing or without a
    message where the standard refuses), ``status`` (another status than the table's) or ``check``."""

    def __init__(self, message: str, kind: str = "check") -> None:
        super().__init__(message)
        self.kind = kind


@dataclass
class Unit:
    """One FMU extracted in this process: its model description, and the FMPy slave of its instance."""

    name: str
    md: object
    directory: str
    slave: object = None
    messages: list = field(default_factory=list)

    @classmethod
    def load(cls, path: Path, name: str, unzipdir: str | None = None) -> Unit:
        from fmpy import extract, read_model_description

        return cls(name, read_model_description(str(path)), extract(str(path), unzipdir=unzipdir))

    def _library(self):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.directory,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        self.messages = []
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.logger = self._logger

    def instantiate(self) -> None:
        """A new instance (FMPy's freeInstance also unloads the library: each instance loads it)."""
        self._library()
        self.slave.instantiate(loggingOn=False, callbacks=self._callbacks)

    def raw_instantiate(self, name, kind, guid, uri) -> bool:
        """``fmi2Instantiate`` with these arguments (bytes or None); whether it returned an instance."""
        from ctypes import byref

        self._library()
        self.slave.component = self.slave.fmi2Instantiate(name, kind, guid, uri, byref(self._callbacks), 0, 0)
        return self.slave.component is not None

    def free(self) -> None:
        if self.slave.component is not None:
            self.slave.freeInstance()
        else:
            self.slave.freeLibrary()

    @property
    def resources(self) -> Path:
        return Path(self.directory, "resources")

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, (message or b"").decode(errors="replace"),
                              (category or b"").decode(errors="replace") if category is not None else None))

    def errors(self, since: int = 0) -> list[str]:
        return [m for s, m, _ in self.messages[since:] if s >= ERROR]

    def call(self, fn: str, *args):
        """(status, result) of an FMPy call; a status > warning is returned, not raised."""
        from fmpy.fmi1 import FMICallException

        try:
            return OK, getattr(self.slave, fn)(*args)
        except FMICallException as exc:
            return exc.status, None

    def vrs(self, kind: str) -> list[int]:
        return [v.valueReference for v in self.md.modelVariables if v.type == kind]

    def snapshot(self) -> dict:
        """Every variable's value, read with its own type (NaN-safe comparison via repr)."""
        out = {}
        for kind in TYPES:
            vrs = self.vrs(kind)
            if vrs:
                status, values = self.call(f"get{kind}", vrs)
                check(status == OK, f"get{kind} of all variables returned status {status}")
                out.update(zip(vrs, map(repr, values)))
        return out


def check(cond: bool, message: str, kind: str = "check") -> None:
    if not cond:
        raise Failure(message, kind)


def check_status(u: Unit, fn: str, what: str, status, mark: int) -> bool:
    """The status of a call of kind ``what`` is the table's, and a refused call logged an error naming ``fn``
    (logger categories never NULL); returns whether the call was refused."""
    want = EXPECTED[what]
    refused = want == ERROR or want == NULL
    got = NULL if status is None else status
    if refused and got not in (ERROR, NULL) and not u.errors(mark):
        raise Failure(f"{fn} ({what}) was accepted without a message: {STATUS_NAMES[got] if got != NULL else got}, "
                      f"expected {want if want == NULL else STATUS_NAMES[want]}", "silent")
    check(got == want, f"{fn} ({what}) returned {got if got == NULL else STATUS_NAMES[got]}, expected "
                       f"{want if want == NULL else STATUS_NAMES[want]}: {u.errors(mark)[-2:]}", "status")
    if refused:
        check(any(fn in m for m in u.errors(mark)), f"{fn} refused ({what}) without an error naming {fn}: "
                                                    f"{u.errors(mark)}", "silent")
    check(all(c for _, _, c in u.messages[mark:]), "a message was logged with category NULL")
    return refused


def sequence_call(u: Unit, step: str) -> int:
    if step == "setupExperiment":
        return u.call("setupExperiment", None, 0.0, None)[0]
    if step.startswith("doStep"):
        n = int(step[-1])
        return u.call("doStep", n * H, H)[0]
    return u.call(step)[0]


def run_sequence(u: Unit, start: int, stop: int, what: str) -> None:
    for step in SEQUENCE[start:stop]:
        status = sequence_call(u, step)
        check(status == OK, f"{step} {what} returned status {status}: {u.errors()[-2:]}")


def variable(md, name):
    return next(v for v in md.modelVariables if v.name == name)


def settable(v, state: str) -> bool:
    """FMI 2.0 (co-simulation): inputs before fmi2Terminate, fixed parameters before
    fmi2ExitInitializationMode, tunable parameters in step mode too, outputs never."""
    if v.causality == "input":
        return state != "terminated"
    if v.causality == "parameter":
        return state in ("instantiated", "initialization") or (v.variability == "tunable" and state == "stepping")
    return False


def gettable(state: str) -> bool:
    """FMI 2.0 (co-simulation, 4.2.4): fmi2GetXXX from fmi2EnterInitializationMode on."""
    return state != "instantiated"


class Runner:
    """Runs cases in this process; the reference run of each FMU is computed once."""

    def __init__(self, fmus: dict) -> None:
        self.paths = fmus
        self.units: dict[str, Unit] = {}
        self.reference: dict[str, dict] = {}
        self._ranges: dict[str, dict] = {}

    def unit(self, name: str, unzipdir: str | None = None) -> Unit:
        key = name if unzipdir is None else f"{name}@{unzipdir}"
        if key not in self.units:
            self.units[key] = Unit.load(self.paths[name], name, unzipdir)
        return self.units[key]

    def ranges(self, u: Unit) -> dict:
        if u.name not in self._ranges:
            self._ranges[u.name] = ranges(u.md)
        return self._ranges[u.name]

    def reference_end(self, name: str) -> dict:
        if name not in self.reference:
            u = self.unit(name)
            u.instantiate()
            try:
                run_sequence(u, 0, len(SEQUENCE), "(reference run)")
                self.reference[name] = u.snapshot()
            finally:
                u.slave.freeInstance()
        return self.reference[name]

    def run(self, case: Case) -> tuple[str, str]:
        """(outcome, detail) of one case; raises :class:`Failure` when a check fails.

        The action ``abort`` kills the process (to test :func:`supervise`; not in :func:`all_cases`)."""
        if case.action == "abort":
            os.abort()
        reference = self.reference_end(case.fmu)
        if case.action == "instantiate":
            return self._instantiate(case, reference)
        u = self.unit(case.fmu)
        u.instantiate()
        try:
            done = AFTER[case.state]
            run_sequence(u, 0, done, "before the fault")
            before = u.snapshot() if gettable(case.state) else None
            mark = len(u.messages)
            refused, cont = self._inject(u, case)
            errors = u.errors(mark)
            if refused and before is not None:
                check(u.snapshot() == before, "a refused call changed a value")
            if cont is not None:
                cont(done)
            else:
                run_sequence(u, done, len(SEQUENCE), "after the fault")
            if refused or case.action.startswith("get") or case.action == "state" or case.target == "reset":
                check(u.snapshot() == reference, "the run after the fault differs from the run without it")
            return ("refused" if refused else "accepted"), (errors[0] if errors else "")
        finally:
            u.slave.freeInstance()

    # ---------------------------------------------------------------- instantiation
    def _instantiate(self, case: Case, reference: dict) -> tuple[str, str]:
        from fmpy.fmi2 import fmi2CoSimulation, fmi2ModelExchange

        label = case.target
        what = INSTANTIATE[label]
        u = self.unit(case.fmu, tempfile.mkdtemp(prefix="fault runner ")) if label == "uri:path-with-space" \
            else self.unit(case.fmu)
        other = self.unit(next(n for n in self.paths if n != case.fmu))
        res = u.resources
        uri = res.as_uri()
        uris = {"uri:file:///path": uri, "uri:file:/path": "file:" + uri[len("file://"):],
                "uri:file://localhost/path": "file://localhost" + uri[len("file://"):],
                "uri:percent-encoded": uri[:-len("resources")] + "".join(f"%{ord(c):02X}" for c in "resources"),
                "uri:trailing-slash": uri + "/", "uri:path-with-space": uri,
                "uri:missing-directory": (res.parent / "no such directory").as_uri(),
                "uri:http": "http://localhost" + uri[len("file://"):],
                "uri:other-host": "file://elsewhere" + uri[len("file://"):], "uri:plain-path": str(res),
                "uri:relative": "resources", "uri:query": uri + "?x=1", "uri:empty": "", "uri:null": None,
                "uri:other-fmu-resources": other.resources.as_uri(), "uri:bad-percent": uri + "%2"}
        name, kind, guid = b"fault", fmi2CoSimulation, u.md.guid
        location = uris.get(label, uri)
        if label == "guid:wrong":
            guid = "{00000000-0000-0000-0000-000000000000}"
        elif label == "guid:other-fmu":
            guid = other.md.guid
        elif label == "guid:null":
            guid = None
        elif label == "type:model-exchange":
            kind = fmi2ModelExchange
        elif label == "name:empty":
            name = b""
        elif label == "name:null":
            name = None
        made = u.raw_instantiate(name, kind, _bytes(guid), _bytes(location))
        try:
            refused = check_status(u, "fmi2Instantiate", what, OK if made else None, 0)
            if made:
                run_sequence(u, 0, len(SEQUENCE), f"after fmi2Instantiate with {label}")
                check(u.snapshot() == reference, "the run differs from the run instantiated as FMPy does")
            errors = u.errors()
            return ("refused" if refused else "accepted"), (errors[0] if errors else "")
        finally:
            u.free()

    # ---------------------------------------------------------------- faults; each returns (refused, continuation)
    def _inject(self, u: Unit, case: Case):
        if case.action == "call":
            return self._call_fault(u, case)
        if case.action == "state":
            return self._state_fault(u, case)
        kind, op = case.action[3:], case.action[:3]
        fn = f"fmi2{op.capitalize()}{kind}"
        mark = len(u.messages)
        if case.target.startswith("vr="):
            label = case.target[3:]
            vr = UNKNOWN_VRS[label] if UNKNOWN_VRS[label] is not None else len(u.md.modelVariables)
            status, _ = u.call(op + kind, [vr], *([[WRONG[kind]]] if op == "set" else []))
            what = "unknown value reference" if op == "set" or gettable(case.state) else "not gettable now"
            return check_status(u, fn, what, status, mark), None
        v = variable(u.md, case.target)
        if op == "get":
            status, got = u.call(op + kind, [v.valueReference])
            what = ("not gettable now" if not gettable(case.state) else "wrong type" if kind != v.type else "legal")
            refused = check_status(u, fn, what, status, mark)
            if not refused and kind == "Real":
                check(not math.isnan(got[0]), f"{case.target} read NaN")
            return refused, None
        value = WRONG[kind] if case.value == "wrong_type" else VALUES[kind][case.value]
        status, _ = u.call(op + kind, [v.valueReference], [value])
        what = ("call out of sequence" if case.state == "terminated" else "wrong type" if kind != v.type
                else "not settable now" if not settable(v, case.state)
                else "invalid value" if not self.ranges(u)[v.name].accepts(value) else "legal")
        refused = check_status(u, fn, what, status, mark)
        if refused:
            return True, None
        if gettable(case.state):                           # an accepted value reads back as set
            _, got = u.call(f"get{kind}", [v.valueReference])
            back = got[0].decode() if kind == "String" else got[0]
            check(back == value or (kind == "Boolean" and bool(back) == bool(value)),
                  f"{case.target} reads {back!r} after it was set to {value!r}")
        return False, self._accepted_continuation(u, case)

    @staticmethod
    def _accepted_continuation(u: Unit, case: Case):
        """After an accepted value: each later call returns OK; or fmi2ExitInitializationMode is refused with
        a logged reason (the parameters give no model), or a step discards with a logged reason (a finite but
        absurd value may make every step impossible); the sequence ends there."""
        def cont(done):
            for step in SEQUENCE[done:]:
                mark = len(u.messages)
                status = sequence_call(u, step)
                if status == ERROR and step == "exitInitializationMode" or status == DISCARD and \
                        step.startswith("doStep"):
                    check(any(s >= status for s, _, _ in u.messages[mark:]),
                          f"{step} after an accepted {case.value} returned {STATUS_NAMES[status]} without a reason")
                    return
                check(status == OK, f"{step} after an accepted {case.value} returned status {status}")
        return cont

    def _call_fault(self, u: Unit, case: Case):
        fn, allowed = CALLS[case.target]
        done = AFTER[case.state]
        mark = len(u.messages)
        t = {0: 0.0, 2: 0.0, 4: H, 6: 2 * H}[done]
        args = {"doStep(t=nan)": (math.nan, H), "doStep(t=+inf)": (math.inf, H), "doStep(t=wrong)": (t + 1.0, H),
                "doStep(h=0)": (t, 0.0), "doStep(h=-1e-3)": (t, -H), "doStep(h=nan)": (t, math.nan),
                "doStep(h=+inf)": (t, math.inf), "doStep(t=1e308,h=1e308)": (1e308, 1e308),
                "doStep(past stop time)": (t, 1.0)}
        if case.target in args:
            if case.target == "doStep(past stop time)" and case.state == "instantiated":
                status, _ = u.call("setupExperiment", None, 0.0, 0.5)   # a stop time, then the step past it
                check(status == OK, f"setupExperiment with a stop time returned {status}")
                run_sequence(u, 1, 4, "with a stop time")
                mark = len(u.messages)
                status, _ = u.call("doStep", H, 1.0)
                refused = check_status(u, fn, "invalid argument", status, mark)
                check(any("stop time" in m for m in u.errors(mark)), f"the refusal does not name the stop time: "
                                                                     f"{u.errors(mark)}")
                return refused, lambda _: run_sequence(u, 4, len(SEQUENCE), "after the refused step")
            status, _ = u.call("doStep", *args[case.target])
            what = "invalid argument" if case.state == "stepping" else "call out of sequence"
            return check_status(u, fn, what, status, mark), None
        if case.target.startswith("setupExperiment"):
            t0 = math.nan if "nan" in case.target else 0.0
            status, _ = u.call("setupExperiment", None, t0, None)
            what = ("call out of sequence" if case.state != "instantiated" else
                    "invalid argument" if "nan" in case.target else "legal")
        else:
            status, _ = u.call(case.target)
            what = "legal" if case.state in allowed else "call out of sequence"
        refused = check_status(u, fn, what, status, mark)
        if refused or case.target.startswith("setupExperiment"):
            return refused, None
        # an accepted call moved the sequence on: finish it from where that call leaves the instance
        restart = {"reset": 0, "enterInitializationMode": 2, "exitInitializationMode": 3, "terminate": 6}[case.target]
        return refused, lambda _: run_sequence(u, restart, len(SEQUENCE), f"after {case.target}")

    def _state_fault(self, u: Unit, case: Case):
        from ctypes import byref

        from fmpy.fmi2 import fmi2FMUstate

        kind, _, arg = case.target.partition(":")
        mark = len(u.messages)
        if kind in ("roundtrip", "serialized_roundtrip", "reuse"):
            status, state = u.call("getFMUstate")
            check_status(u, "fmi2GetFMUstate", "legal", status, mark)
            if kind == "reuse":                       # a state to reuse: the old content is replaced
                status = u.slave.fmi2GetFMUstate(u.slave.component, byref(state))
                check_status(u, "fmi2GetFMUstate", "legal", status, mark)
            if kind == "serialized_roundtrip":
                status, blob = u.call("serializeFMUstate", state)
                check_status(u, "fmi2SerializeFMUstate", "legal", status, mark)
                u.call("freeFMUstate", state)
                check(state.value is None, "fmi2FreeFMUstate did not set the state to NULL")
                status, state = u.call("deSerializeFMUstate", bytes(blob))
                check_status(u, "fmi2DeSerializeFMUstate", "legal", status, mark)
            status, _ = u.call("setFMUstate", state)
            check_status(u, "fmi2SetFMUstate", "legal", status, mark)
            u.call("freeFMUstate", state)
            check(state.value is None, "fmi2FreeFMUstate did not set the state to NULL")
            return False, None
        if kind == "foreign":
            other = self.unit(arg)
            other.instantiate()
            try:
                run_sequence(other, 0, 4, f"of {arg}")
                status, foreign = other.call("getFMUstate")
                check(status == OK, f"getFMUstate of {arg} returned status {status}")
                status, _ = u.call("setFMUstate", foreign)
                refused = check_status(u, "fmi2SetFMUstate", "state of another FMU", status, mark)
                other.call("freeFMUstate", foreign)
            finally:
                other.slave.freeInstance()
            return refused, None
        what = {**BLOBS, **PYTHON_BLOBS}[arg]
        blob = self._blob(u, arg)
        status, state = u.call("deSerializeFMUstate", blob)
        if what == "invalid serialized state":
            return check_status(u, "fmi2DeSerializeFMUstate", what, status, mark), None
        check_status(u, "fmi2DeSerializeFMUstate", "legal", status, mark)
        status, _ = u.call("setFMUstate", state)
        refused = check_status(u, "fmi2SetFMUstate", what, status, mark)
        u.call("freeFMUstate", state if state is not None else fmi2FMUstate())
        return refused, None

    def _blob(self, u: Unit, kind: str) -> bytes:
        import glue_state

        if kind in ("empty", "zeros", "text", "random"):
            return {"empty": b"", "zeros": bytes(64), "text": b"garbage\n{not json}",
                    "random": random.Random(8).randbytes(4096)}[kind]
        source = self.unit(next(n for n in self.paths if n != u.name)) if kind == "other_fmu" else None
        own = self._own_blob(source or u, fresh=source is not None)
        if kind in ("truncated", "one_byte_short"):
            return own[: len(own) // 2] if kind == "truncated" else own[:-1]
        if kind == "bit_flip":
            i = len(own) // 2
            return own[:i] + bytes([own[i] ^ 0x04]) + own[i + 1:]
        if kind == "other_fmu":
            return own
        head, payload = glue_state.split(own)
        if kind == "wrong_version":
            return glue_state.seal(head[:8] + struct.pack("<I", 999) + head[12:], payload)
        if kind == "frame_time_nan":             # the glue's own time field (after magic, version, names, state)
            at = len(head) - glue_state.FIXED + 4 + 16
            return glue_state.seal(head[:at] + struct.pack("<d", math.nan) + head[at + 8:], payload)
        if kind in ("payload_half", "payload_empty"):
            return glue_state.seal(head, payload[: len(payload) // 2] if kind == "payload_half" else b"")
        fields, content = glue_state.python_content(payload)
        if kind == "python_wrong_content":
            content = {"mode": "step mode", "values": {}}
        elif kind == "python_huge_output":         # an int no double holds, where an output's float was
            content["last_outputs"][next(iter(content["last_outputs"]))] = 10**400
        elif kind == "python_huge_time":
            content["time"] = 10**400
        else:                                      # a String no UTF-8 can encode (fmi2GetString would crash)
            name = next((n for n, x in content["values"].items() if isinstance(x, str)), None)
            if name is None:
                content["mode"] = "\ud800"
            else:
                content["values"][name] = "\ud800"
        return glue_state.seal(head, glue_state.python_payload(fields, content))

    @staticmethod
    def _own_blob(u: Unit, fresh: bool) -> bytes:
        """A valid serialised state of ``u`` (of a fresh instance of it if ``fresh``)."""
        if fresh:
            u.instantiate()
        try:
            status, state = u.call("getFMUstate")
            check(status == OK, "getFMUstate for a blob failed")
            blob = bytes(u.call("serializeFMUstate", state)[1])
            u.call("freeFMUstate", state)
            return blob
        finally:
            if fresh:
                u.slave.freeInstance()


def _bytes(text: str | None) -> bytes | None:
    return None if text is None else text.encode()


def run_cases(fmus: dict, ids, out=sys.stdout) -> None:
    """Run case ids in this process, printing ``START`` and ``RESULT`` lines (flushed)."""
    runner = Runner(fmus)
    for text in ids:
        text = text.strip()
        if not text:
            continue
        print(f"START {text}", file=out, flush=True)
        kind = ""
        try:
            outcome, detail = runner.run(Case.parse(text))
        except Failure as exc:
            outcome, detail, kind = "failed", str(exc), exc.kind
        except Exception as exc:  # noqa: BLE001 - reported as the case's failure
            outcome, detail, kind = "failed", f"{type(exc).__name__}: {exc}", "check"
        print("RESULT " + json.dumps({"case": text, "outcome": outcome, "kind": kind, "detail": detail[:500]}),
              file=out, flush=True)


# ------------------------------------------------------------------------------------------ supervision
@dataclass
class Result:
    case: str
    outcome: str
    detail: str
    kind: str = ""          # of a failure: killed, silent, status or check


def _group(ids: list[str], fmus_dir: Path, timeout: float) -> list[Result]:
    """Run a group in one subprocess; a dead process fails the running case and the rest is re-run."""
    results, pending = [], list(ids)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    while pending:
        proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--fmus", str(fmus_dir)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                env=env, text=True)
        try:
            out, err = proc.communicate("\n".join(pending) + "\n", timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        running, done = None, set()
        for line in out.splitlines():
            if line.startswith("START "):
                running = line[6:]
            elif line.startswith("RESULT "):
                r = json.loads(line[7:])
                results.append(Result(r["case"], r["outcome"], r["detail"], r.get("kind", "")))
                done.add(r["case"])
                running = None
        rest = [c for c in pending if c not in done]
        if not rest:
            break
        if running is None:             # died before its first case, or between cases
            running = rest[0]
        results.append(Result(running, "failed", f"the process died (exit code {proc.returncode}) while it ran: "
                                                 f"{err.strip().splitlines()[-1:] if err.strip() else 'no stderr'}",
                              "killed"))
        pending = [c for c in rest if c != running]
    return results


def supervise(ids: list[str], fmus_dir: Path, jobs: int = 2, timeout: float = 900.0) -> list[Result]:
    """Run cases in ``jobs`` parallel subprocess groups (one group per FMU and state)."""
    from concurrent.futures import ThreadPoolExecutor

    groups: dict[str, list[str]] = {}
    for i in ids:
        fmu, state = i.split("|")[:2]
        groups.setdefault(f"{fmu}|{state}", []).append(i)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        parts = list(pool.map(lambda g: _group(g, fmus_dir, timeout), groups.values()))
    return [r for part in parts for r in part]


def case_class(case: str) -> str:
    c = Case.parse(case)
    if c.action == "instantiate":
        return f"fmi2Instantiate: {c.target.split(':')[0]} " + ("(legal form)" if INSTANTIATE[c.target] == "legal"
                                                                else "(refused)")
    if c.action == "call":
        return f"call out of sequence or with bad arguments ({c.target.split('(')[0]})"
    if c.action == "state":
        return "FMU state: " + {"roundtrip": "own state restored", "serialized_roundtrip": "own state serialised",
                                "reuse": "own state, the state reused", "foreign": "another FMU's state",
                                "blob": "corrupted or foreign blob"}[c.target.split(":")[0]]
    if c.target.startswith("vr="):
        return "unknown value reference"
    if c.value == "wrong_type":
        return f"{c.action[:3]} with the wrong type"
    if c.action.startswith("get"):
        return "get of the right type"
    return f"set{c.action[3:]} {c.value}"


KINDS = ("killed", "silent", "status", "check")    # of a failed case


def counts(results: list[Result]) -> Counter:
    """Cases, and how many were refused, accepted, failed and failed of each kind."""
    c = Counter(cases=len(results))
    for r in results:
        c[r.outcome] += 1
        if r.outcome == "failed":
            c[r.kind or "check"] += 1
    return c


def markdown(results: list[Result], seconds: float) -> str:
    rows = {}
    for r in results:
        rows.setdefault(case_class(r.case), []).append(r)
    lines = ["| class | tried | refused as the standard says | accepted (legal) | failed | killed | silent "
             "| wrong status |", "|---|---|---|---|---|---|---|---|"]
    for name in sorted(rows) + ["**all**"]:
        c = counts(results if name == "**all**" else rows[name])
        b = "**" if name == "**all**" else ""
        lines.append("| " + " | ".join([name] + [f"{b}{c[k]}{b}" for k in ("cases", "refused", "accepted", "failed",
                                                                          "killed", "silent", "status")]) + " |")
    fmus = sorted({Case.parse(r.case).fmu for r in results})
    lines += ["", f"{len(fmus)} FMUs ({', '.join(fmus)}) x fmi2Instantiate and {len(STATES)} states; "
              f"{seconds:.0f} s wall time (`python tests/fault_runner.py --all --markdown`)."]
    failed = [r for r in results if r.outcome == "failed"]
    if failed:
        lines += ["", "Failed cases:", ""] + [f"- `{r.case}` ({r.kind}): {r.detail}" for r in failed[:50]]
    return "\n".join(lines)


def leak(fmus: dict, cycles: int) -> str:
    """Resident memory per instantiate/free cycle of each FMU (after 200 warm-up cycles), how many slave
    instances and classes are still alive, ``sys.path`` entries added per cycle, and resident memory per
    ``fmi2GetFMUstate`` into a state to reuse: a markdown table."""
    import gc
    from ctypes import byref

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from fmu_common.slave import SlaveBase

    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    rows = ["| FMU | KiB per cycle | slave instances alive | classes of that name alive | sys.path entries per "
            "cycle | KiB per fmi2GetFMUstate reusing a state |", "|---|---|---|---|---|---|"]
    for name, path in fmus.items():
        u = Unit.load(path, name)
        for n in (200, cycles):
            gc.collect()
            r0, p0 = rss(), len(sys.path)
            for _ in range(n):
                u.instantiate()
                u.slave.freeInstance()
            gc.collect()
        per = (rss() - r0) / cycles / 1024
        path_per = (len(sys.path) - p0) / cycles
        objects = gc.get_objects()
        alive = sum(isinstance(o, SlaveBase) for o in objects)
        classes = sum(isinstance(o, type) and o.__name__ == name for o in objects)
        u.instantiate()
        run_sequence(u, 0, 4, "before the state loop")
        _, state = u.call("getFMUstate")
        for n in (200, cycles):
            gc.collect()
            r0 = rss()
            for _ in range(n):
                u.slave.fmi2GetFMUstate(u.slave.component, byref(state))
            gc.collect()
        state_per = (rss() - r0) / cycles / 1024
        u.call("freeFMUstate", state)
        u.slave.freeInstance()
        rows.append(f"| {name} | {per:.1f} | {alive} | {classes} | {path_per:g} | {state_per:.2f} |")
    return "\n".join(rows) + f"\n\n{cycles} cycles each (`python tests/fault_runner.py --leak {cycles}`)."


def _fmus(directory: Path | None) -> dict:
    if directory is None:
        sys.path.insert(0, str(ROOT))
        from arm_app.build import ensure_built

        return {k: Path(v) for k, v in ensure_built().items()}
    return {p.stem: p for p in sorted(Path(directory).glob("*.fmu"))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmus", type=Path, help="directory of the .fmu files (default: build them)")
    ap.add_argument("--list", action="store_true", help="print every case id")
    ap.add_argument("--all", action="store_true", help="run every case in supervised subprocesses")
    ap.add_argument("--markdown", action="store_true", help="with --all: print the counts as a markdown table")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--leak", type=int, metavar="CYCLES", help="measure memory per instantiate/free cycle")
    args = ap.parse_args(argv)
    fmus = _fmus(args.fmus)
    if args.leak:
        print(leak(fmus, args.leak))
        return 0
    if args.list or args.all:
        from fmpy import read_model_description

        ids = [c.id for c in all_cases({n: read_model_description(str(p)) for n, p in fmus.items()})]
        if args.list:
            print("\n".join(ids))
            return 0
        t0 = time.perf_counter()
        results = supervise(ids, next(iter(fmus.values())).parent, jobs=args.jobs)
        seconds = time.perf_counter() - t0
        if args.markdown:
            print(markdown(results, seconds))
        else:
            print(json.dumps(counts(results)))
        return 1 if any(r.outcome == "failed" for r in results) else 0
    run_cases(fmus, sys.stdin)
    return 0


if __name__ == "__main__":
    sys.exit(main())
