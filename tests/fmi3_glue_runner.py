"""Hostile raw FMI 3.0 calls on an FMI 3.0 C FMU's glue (ctypes), run in a subprocess by ``tests/test_fmi3.py``.

Usage: ``python tests/fmi3_glue_runner.py UNZIPPED_FMI3_FMU OTHER_RESOURCES_DIR``. Prints ``START <case>``
(flushed) before each case and ``RESULT <json>`` after it: the case, the status of the call under test (``null``
or ``instance`` for an instantiation), what the logger received (status, category, message) during the call, and
case-specific values. A process that dies is a failed case for the test, never a dead test run.
"""
from __future__ import annotations

import ctypes as C
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
VR = C.c_uint32
LOG: list = []


@LOGGER
def _logger(env, status, category, message):
    LOG.append((status, category.decode() if category else None, (message or b"").decode(errors="replace")))


class Fmu:
    def __init__(self, unzipped: Path):
        self.dir = unzipped
        md = ET.parse(unzipped / "modelDescription.xml").getroot()
        self.token = md.get("instantiationToken")
        ident = md.find("CoSimulation").get("modelIdentifier")
        self.vr = {v.get("name"): int(v.get("valueReference")) for v in md.find("ModelVariables")}
        self.lib = C.CDLL(str(unzipped / "binaries" / "x86_64-linux" / f"{ident}.so"))
        L = self.lib
        L.fmi3InstantiateCoSimulation.restype = C.c_void_p
        L.fmi3InstantiateCoSimulation.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool, C.c_bool,
                                                  C.c_bool, C.POINTER(VR), C.c_size_t, C.c_void_p, LOGGER, C.c_void_p]
        L.fmi3InstantiateModelExchange.restype = C.c_void_p
        L.fmi3InstantiateModelExchange.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool,
                                                   C.c_void_p, LOGGER]
        L.fmi3FreeInstance.argtypes = [C.c_void_p]
        L.fmi3FreeInstance.restype = None
        L.fmi3EnterInitializationMode.argtypes = [C.c_void_p, C.c_bool, C.c_double, C.c_double, C.c_bool, C.c_double]
        for f in ("fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset", "fmi3EnterEventMode",
                  "fmi3EnterStepMode", "fmi3EvaluateDiscreteStates", "fmi3EnterConfigurationMode"):
            getattr(L, f).argtypes = [C.c_void_p]
        for t, ct in (("Float64", C.c_double), ("Int32", C.c_int32), ("Boolean", C.c_bool), ("String", C.c_char_p),
                      ("Float32", C.c_float), ("UInt8", C.c_uint8)):
            getattr(L, f"fmi3Get{t}").argtypes = [C.c_void_p, C.POINTER(VR), C.c_size_t, C.POINTER(ct), C.c_size_t]
            getattr(L, f"fmi3Set{t}").argtypes = [C.c_void_p, C.POINTER(VR), C.c_size_t, C.POINTER(ct), C.c_size_t]
        L.fmi3GetClock.argtypes = [C.c_void_p, C.POINTER(VR), C.c_size_t, C.POINTER(C.c_bool)]
        L.fmi3DoStep.argtypes = [C.c_void_p, C.c_double, C.c_double, C.c_bool, C.POINTER(C.c_bool),
                                 C.POINTER(C.c_bool), C.POINTER(C.c_bool), C.POINTER(C.c_double)]
        L.fmi3UpdateDiscreteStates.argtypes = [C.c_void_p] + [C.POINTER(C.c_bool)] * 5 + [C.POINTER(C.c_double)]
        L.fmi3GetFMUState.argtypes = [C.c_void_p, C.POINTER(C.c_void_p)]
        L.fmi3SetFMUState.argtypes = [C.c_void_p, C.c_void_p]
        L.fmi3FreeFMUState.argtypes = [C.c_void_p, C.POINTER(C.c_void_p)]
        L.fmi3SerializedFMUStateSize.argtypes = [C.c_void_p, C.c_void_p, C.POINTER(C.c_size_t)]
        L.fmi3SerializeFMUState.argtypes = [C.c_void_p, C.c_void_p, C.POINTER(C.c_uint8), C.c_size_t]
        L.fmi3DeserializeFMUState.argtypes = [C.c_void_p, C.POINTER(C.c_uint8), C.c_size_t, C.POINTER(C.c_void_p)]
        L.fmi3SetDebugLogging.argtypes = [C.c_void_p, C.c_bool, C.c_size_t, C.POINTER(C.c_char_p)]
        L.fmi3GetVersion.restype = C.c_char_p

    def new(self, name=b"inst", token=None, resources=None, event_mode=False, n_required=0, logger=_logger,
            logging_on=False):
        res = resources if resources is not None else str(self.dir / "resources") + "/"
        req = (VR * 1)(1)
        return self.lib.fmi3InstantiateCoSimulation(
            name, (token or self.token).encode() if token != b"" else b"", res.encode() if res else None,
            False, logging_on, event_mode, False, req if n_required else None, n_required, None, logger, None)

    def ready(self, params=None):
        """A new instance in Step Mode (``params``: name -> value(s) set in Initialization Mode)."""
        c = self.new()
        self.lib.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
        for k, v in (params or {}).items():
            vals = v if isinstance(v, list) else [v]
            self.lib.fmi3SetFloat64(c, (VR * 1)(self.vr[k]), 1, (C.c_double * len(vals))(*vals), len(vals))
        assert self.lib.fmi3ExitInitializationMode(c) == OK
        return c

    def get(self, c, names, n):
        vals = (C.c_double * n)()
        s = self.lib.fmi3GetFloat64(c, (VR * len(names))(*[self.vr[k] for k in names]), len(names), vals, n)
        return s, list(vals)

    def set(self, c, name, vals, n=None):
        n = len(vals) if n is None else n
        return self.lib.fmi3SetFloat64(c, (VR * 1)(self.vr[name]), 1, (C.c_double * max(len(vals), 1))(*vals), n)

    def step(self, c, t, h, outs=True):
        flags = [C.c_bool(True), C.c_bool(True), C.c_bool(True)]
        last = C.c_double(-1.0)
        if not outs:
            return self.lib.fmi3DoStep(c, t, h, True, None, None, None, None), None, None
        s = self.lib.fmi3DoStep(c, t, h, True, C.byref(flags[0]), C.byref(flags[1]), C.byref(flags[2]), C.byref(last))
        return s, [f.value for f in flags], last.value


def run(fmu: Fmu, other_resources: str):
    L = fmu.lib
    cases = {}

    def case(fn):
        cases[fn.__name__] = fn
        return fn

    @case
    def wrong_token():
        return {"status": "instance" if fmu.new(token="{00000000-0000-0000-0000-000000000000}") else None}

    @case
    def empty_name():
        return {"status": "instance" if fmu.new(name=b"") else None}

    @case
    def resource_uri():
        return {"status": "instance" if fmu.new(resources=(fmu.dir / "resources").as_uri()) else None}

    @case
    def resource_missing():
        return {"status": "instance" if fmu.new(resources="/nonexistent/resources/") else None}

    @case
    def resource_of_another_fmu():
        return {"status": "instance" if fmu.new(resources=other_resources) else None}

    @case
    def resource_null_is_allowed():
        c = L.fmi3InstantiateCoSimulation(b"inst", fmu.token.encode(), None, False, False, False, False, None, 0,
                                          None, _logger, None)
        if c:
            L.fmi3FreeInstance(c)
        return {"status": "instance" if c else None}

    @case
    def event_mode_used():
        return {"status": "instance" if fmu.new(event_mode=True) else None}

    @case
    def intermediate_variables_required():
        return {"status": "instance" if fmu.new(n_required=1) else None}

    @case
    def no_logger_wrong_token():
        return {"status": "instance" if fmu.new(token="{x}", logger=LOGGER()) else None}

    @case
    def model_exchange():
        c = L.fmi3InstantiateModelExchange(b"inst", fmu.token.encode(), str(fmu.dir / "resources").encode(), False,
                                           False, None, _logger)
        return {"status": "instance" if c else None}

    @case
    def null_instance():
        L.fmi3FreeInstance(None)
        return {"status": L.fmi3ExitInitializationMode(None)}

    @case
    def get_in_instantiated():
        c = fmu.new()
        s, _ = fmu.get(c, ["q"], 3)
        L.fmi3FreeInstance(c)
        return {"status": s}

    @case
    def step_before_initialization():
        c = fmu.new()
        s = fmu.step(c, 0.0, 1e-3)[0]
        L.fmi3FreeInstance(c)
        return {"status": s}

    def in_step_mode(fn):
        def wrapped():
            c = fmu.ready()
            LOG.clear()
            try:
                return fn(c)
            finally:
                L.fmi3FreeInstance(c)
        wrapped.__name__ = fn.__name__
        return case(wrapped)

    @in_step_mode
    def unknown_value_reference(c):
        return {"status": L.fmi3GetFloat64(c, (VR * 1)(9999), 1, (C.c_double * 3)(), 3)}

    @in_step_mode
    def wrong_type(c):
        return {"status": L.fmi3GetInt32(c, (VR * 1)(fmu.vr["q"]), 1, (C.c_int32 * 3)(), 3)}

    @in_step_mode
    def a_type_no_variable_has(c):
        return {"status": L.fmi3GetFloat32(c, (VR * 1)(fmu.vr["q"]), 1, (C.c_float * 3)(), 3)}

    @in_step_mode
    def n_values_too_small(c):
        return {"status": fmu.get(c, ["q", "qd"], 5)[0]}

    @in_step_mode
    def null_values(c):
        return {"status": L.fmi3GetFloat64(c, (VR * 1)(fmu.vr["q"]), 1, None, 3)}

    @in_step_mode
    def set_output(c):
        return {"status": fmu.set(c, "q", [0.0, 0.0, 0.0])}

    @in_step_mode
    def set_time(c):
        return {"status": fmu.set(c, "time", [1.0])}

    @in_step_mode
    def set_fixed_parameter_in_step_mode(c):
        return {"status": fmu.set(c, "m2", [30.0])}

    @in_step_mode
    def set_nan_input(c):
        s = fmu.set(c, "tau", [0.0, math.nan, 0.0])
        return {"status": s, "tau": fmu.get(c, ["tau"], 3)[1]}

    @in_step_mode
    def step_wrong_time(c):
        return {"status": fmu.step(c, 0.5, 1e-3)[0]}

    @in_step_mode
    def step_zero_size(c):
        return {"status": fmu.step(c, 0.0, 0.0)[0]}

    @in_step_mode
    def step_null_outputs(c):
        return {"status": fmu.step(c, 0.0, 1e-3, outs=False)[0]}

    @in_step_mode
    def step_outputs(c):
        s, flags, last = fmu.step(c, 0.0, 1e-3)
        s2, flags2, last2 = fmu.step(c, 1e-3, 1e-3)
        t = fmu.get(c, ["time"], 1)[1][0]
        return {"status": max(s, s2), "flags": flags + flags2, "last": [last, last2], "time": t}

    @in_step_mode
    def event_mode(c):
        return {"status": L.fmi3EnterEventMode(c)}

    @in_step_mode
    def enter_step_mode(c):
        return {"status": L.fmi3EnterStepMode(c)}

    @in_step_mode
    def get_clock(c):
        return {"status": L.fmi3GetClock(c, (VR * 1)(fmu.vr["q"]), 1, (C.c_bool * 1)())}

    @in_step_mode
    def update_discrete_states(c):
        b = [C.c_bool() for _ in range(5)]
        return {"status": L.fmi3UpdateDiscreteStates(c, *[C.byref(x) for x in b], C.byref(C.c_double()))}

    @in_step_mode
    def unknown_log_category(c):
        cats = (C.c_char_p * 1)(b"logNothing")
        return {"status": L.fmi3SetDebugLogging(c, True, 1, cats)}

    @in_step_mode
    def set_foreign_fmu_state(c):
        junk = (C.c_uint8 * 256)()
        return {"status": L.fmi3SetFMUState(c, C.cast(junk, C.c_void_p))}

    def serialized(c):
        st = C.c_void_p()
        assert L.fmi3GetFMUState(c, C.byref(st)) == OK
        n = C.c_size_t()
        assert L.fmi3SerializedFMUStateSize(c, st, C.byref(n)) == OK
        buf = (C.c_uint8 * n.value)()
        assert L.fmi3SerializeFMUState(c, st, buf, n.value) == OK
        L.fmi3FreeFMUState(c, C.byref(st))
        return bytearray(buf)

    def deserialize(c, data: bytes):
        st = C.c_void_p()
        buf = (C.c_uint8 * max(len(data), 1))(*data)
        LOG.clear()
        s = L.fmi3DeserializeFMUState(c, buf, len(data), C.byref(st))
        return s, st

    @in_step_mode
    def deserialize_corrupted(c):
        data = serialized(c)
        data[len(data) // 2] ^= 0x40
        return {"status": deserialize(c, bytes(data))[0]}

    @in_step_mode
    def deserialize_truncated(c):
        return {"status": deserialize(c, bytes(serialized(c)[:-9]))[0]}

    @in_step_mode
    def deserialize_garbage(c):
        return {"status": deserialize(c, b"\x00" * 64)[0]}

    @in_step_mode
    def fmu_state_round_trip(c):
        for n in range(50):
            fmu.set(c, "tau", [10.0, 300.0, 50.0])
            fmu.step(c, n * 1e-3, 1e-3)
        data = bytes(serialized(c))
        ref = []
        for n in range(50, 100):
            fmu.set(c, "tau", [5.0, 200.0, 40.0])
            fmu.step(c, n * 1e-3, 1e-3)
            ref.append(fmu.get(c, ["q", "qd", "p", "v"], 12)[1])
        s, st = deserialize(c, data)
        s2 = L.fmi3SetFMUState(c, st)
        again = []
        for n in range(50, 100):
            fmu.set(c, "tau", [5.0, 200.0, 40.0])
            fmu.step(c, n * 1e-3, 1e-3)
            again.append(fmu.get(c, ["q", "qd", "p", "v"], 12)[1])
        L.fmi3FreeFMUState(c, C.byref(st))
        return {"status": max(s, s2), "equal": [[x.hex() for x in r] for r in ref] == [[x.hex() for x in r]
                                                                                         for r in again]}

    @case
    def discarded_step_then_restore():
        c = fmu.ready({"tau_max": [1e308, 1e308, 1e308]})
        st = C.c_void_p()
        L.fmi3GetFMUState(c, C.byref(st))
        before = fmu.get(c, ["q", "qd"], 6)[1]
        fmu.set(c, "tau", [1e308, 1e308, 1e308])
        LOG.clear()
        s, flags, last = fmu.step(c, 0.0, 1.0)
        log = list(LOG)
        after = fmu.get(c, ["q", "qd"], 6)[1]
        again = fmu.step(c, 0.0, 1.0)[0]
        restored = L.fmi3SetFMUState(c, st)
        fmu.set(c, "tau", [0.0, 0.0, 0.0])
        ok_step = fmu.step(c, 0.0, 1e-3)[0]
        L.fmi3FreeFMUState(c, C.byref(st))
        L.fmi3FreeInstance(c)
        LOG[:] = log
        return {"status": s, "last": last, "unchanged": before == after, "step_in_discarded": again,
                "restored": restored, "step_after_restore": ok_step}

    @case
    def invalid_parameter_at_exit():
        c = fmu.new()
        L.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
        s_set = fmu.set(c, "m2", [0.0])
        fmu.set(c, "lc2", [5.0])             # beyond l2 = 0.8: the model refuses it at fmi3ExitInitializationMode
        LOG.clear()
        s = L.fmi3ExitInitializationMode(c)
        log = list(LOG)
        fmu.set(c, "lc2", [0.4])
        s2 = L.fmi3ExitInitializationMode(c)
        L.fmi3FreeInstance(c)
        LOG[:] = log
        return {"status": s, "set_m2_zero": s_set, "exit_after_fix": s2}

    @case
    def step_after_terminate():
        c = fmu.ready()
        L.fmi3Terminate(c)
        LOG.clear()
        s = fmu.step(c, 0.0, 1e-3)[0]
        log = list(LOG)
        r = L.fmi3Reset(c)
        L.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0)
        e = L.fmi3ExitInitializationMode(c)
        s2 = fmu.step(c, 0.0, 1e-3)[0]
        L.fmi3FreeInstance(c)
        LOG[:] = log
        return {"status": s, "after_reset": [r, e, s2]}

    @case
    def selection_out_of_range():
        c = fmu.new()
        v = (C.c_int32 * 1)(3)
        s = L.fmi3SetInt32(c, (VR * 1)(fmu.vr["load_model"]), 1, v, 1)
        L.fmi3FreeInstance(c)
        return {"status": s}

    @case
    def past_stop_time():
        c = fmu.new()
        L.fmi3EnterInitializationMode(c, False, 0.0, 0.0, True, 0.01)
        L.fmi3ExitInitializationMode(c)
        LOG.clear()
        s = fmu.step(c, 0.0, 0.02)[0]
        L.fmi3FreeInstance(c)
        return {"status": s}

    names = sys.argv[3:] or list(cases)
    for name in names:
        print(f"START {name}", flush=True)
        LOG.clear()
        out = cases[name]()
        out.update(case=name, log=list(LOG))
        print("RESULT " + json.dumps(out), flush=True)


if __name__ == "__main__":
    run(Fmu(Path(sys.argv[1])), sys.argv[2])
