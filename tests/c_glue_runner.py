"""Hostile raw FMI 2.0 calls on a C FMU's glue (ctypes), run in a subprocess by ``tests/test_c_glue.py``.

Usage: ``python tests/c_glue_runner.py UNZIPPED_C_FMU OTHER_RESOURCES_DIR``. Prints ``START <case>`` (flushed)
before each case and ``RESULT <json>`` after it: the case, the status of the call under test (or ``null`` /
``instance`` for fmi2Instantiate), what the logger received (status, category, message) during the call, and
case-specific values. A process that dies is a failed case for the test, never a dead test run.
"""
from __future__ import annotations

import ctypes as C
import json
import math
import struct
import sys
import urllib.parse
import xml.etree.ElementTree as ET
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)
ALLOC = C.CFUNCTYPE(C.c_void_p, C.c_size_t, C.c_size_t)
FREE = C.CFUNCTYPE(None, C.c_void_p)


class Callbacks(C.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", C.c_void_p), ("componentEnvironment", C.c_void_p)]


LOG: list = []


@LOGGER
def _logger(env, name, status, category, message):
    LOG.append((status, category.decode() if category else None, (message or b"").decode(errors="replace")))


_libc = C.CDLL(None)
_libc.calloc.restype = C.c_void_p
_libc.calloc.argtypes = [C.c_size_t, C.c_size_t]
_libc.free.argtypes = [C.c_void_p]
CALLOC = ALLOC(lambda n, s: _libc.calloc(n, s))
FREEF = FREE(lambda p: _libc.free(p))
CALLBACKS = Callbacks(_logger, CALLOC, FREEF, None, None)


class FMU:
    def __init__(self, root: Path):
        self.root = root
        md = ET.parse(root / "modelDescription.xml").getroot()
        self.guid = md.get("guid")
        self.vr = {sv.get("name"): int(sv.get("valueReference")) for sv in md.find("ModelVariables")}
        identifier = md.find("CoSimulation").get("modelIdentifier")
        self.lib = lib = C.CDLL(str(root / "binaries" / "linux64" / f"{identifier}.so"))
        vp, st, sz, dbl, u32p = C.c_void_p, C.c_int, C.c_size_t, C.c_double, C.POINTER(C.c_uint)
        sig = {
            "fmi2Instantiate": (vp, [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, vp, C.c_int, C.c_int]),
            "fmi2FreeInstance": (None, [vp]),
            "fmi2SetupExperiment": (st, [vp, C.c_int, dbl, dbl, C.c_int, dbl]),
            "fmi2EnterInitializationMode": (st, [vp]), "fmi2ExitInitializationMode": (st, [vp]),
            "fmi2Terminate": (st, [vp]), "fmi2Reset": (st, [vp]),
            "fmi2GetReal": (st, [vp, u32p, sz, C.POINTER(dbl)]), "fmi2SetReal": (st, [vp, u32p, sz, C.POINTER(dbl)]),
            "fmi2GetInteger": (st, [vp, u32p, sz, C.POINTER(C.c_int)]),
            "fmi2SetInteger": (st, [vp, u32p, sz, C.POINTER(C.c_int)]),
            "fmi2GetString": (st, [vp, u32p, sz, C.POINTER(C.c_char_p)]),
            "fmi2SetString": (st, [vp, u32p, sz, C.POINTER(C.c_char_p)]),
            "fmi2GetBoolean": (st, [vp, u32p, sz, C.POINTER(C.c_int)]),
            "fmi2DoStep": (st, [vp, dbl, dbl, C.c_int]), "fmi2CancelStep": (st, [vp]),
            "fmi2GetStatus": (st, [vp, C.c_int, C.POINTER(C.c_int)]),
            "fmi2GetRealStatus": (st, [vp, C.c_int, C.POINTER(dbl)]),
            "fmi2GetBooleanStatus": (st, [vp, C.c_int, C.POINTER(C.c_int)]),
            "fmi2SetDebugLogging": (st, [vp, C.c_int, sz, C.POINTER(C.c_char_p)]),
            "fmi2GetFMUstate": (st, [vp, C.POINTER(vp)]), "fmi2SetFMUstate": (st, [vp, vp]),
            "fmi2FreeFMUstate": (st, [vp, C.POINTER(vp)]),
            "fmi2SerializedFMUstateSize": (st, [vp, vp, C.POINTER(sz)]),
            "fmi2SerializeFMUstate": (st, [vp, vp, C.c_char_p, sz]),
            "fmi2DeSerializeFMUstate": (st, [vp, C.c_char_p, sz, C.POINTER(vp)]),
        }
        for name, (res, args) in sig.items():
            f = getattr(lib, name)
            f.restype, f.argtypes = res, args
        self.uri = (root / "resources").as_uri()

    def __getattr__(self, name):
        return getattr(self.lib, "fmi2" + name)

    def new(self, uri=None, guid=None, name=b"inst", kind=1, callbacks=True):
        cb = C.byref(CALLBACKS) if callbacks is True else callbacks
        return self.Instantiate(name, kind, (guid or self.guid).encode() if guid is not False else None,
                                (uri if uri is not None else self.uri).encode() if uri is not False else None,
                                cb, 0, 0)

    def stepping(self, stop=None, **reals):
        c = self.new()
        assert c, LOG
        for k, v in reals.items():
            assert self.set_real(c, k, v) == OK, LOG
        assert self.SetupExperiment(c, 0, 0.0, 0.0, stop is not None, stop or 0.0) == OK
        assert self.EnterInitializationMode(c) == OK
        assert self.ExitInitializationMode(c) == OK, LOG
        return c

    def vrs(self, *names):
        return (C.c_uint * len(names))(*(self.vr[n] for n in names))

    def set_real(self, c, name, value):
        return self.SetReal(c, self.vrs(name), 1, (C.c_double * 1)(value))

    def set_int(self, c, name, value):
        return self.SetInteger(c, self.vrs(name), 1, (C.c_int * 1)(value))

    def get_real(self, c, *names):
        out = (C.c_double * len(names))()
        status = self.GetReal(c, self.vrs(*names), len(names), out)
        return status, list(out)


OUTPUTS = [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2, 3)]


def serialize(f, c, state):
    size = C.c_size_t()
    assert f.SerializedFMUstateSize(c, state, C.byref(size)) == OK
    buf = C.create_string_buffer(size.value)
    assert f.SerializeFMUstate(c, state, buf, size.value) == OK
    return buf.raw


def reseal(blob: bytes) -> bytes:
    """A serialised state with its FNV-1a 64 checksum made valid again (to reach the checks behind it)."""
    h = 0xcbf29ce484222325
    for b in blob[:-8]:
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return blob[:-8] + struct.pack("<Q", h)


def deserialize(f, c, blob):
    state = C.c_void_p()
    return f.DeSerializeFMUstate(c, blob, len(blob), C.byref(state)), state


def cases(f: FMU, other: Path):
    """(name, function) pairs; a function returns (status, extra) with status the call under test's."""
    res = f.root / "resources"
    percent = "file://" + urllib.parse.quote(str(res)).replace("/re", "/%72e")
    yield from [
        ("uri_file_slash", lambda: f.new("file:" + str(res))),
        ("uri_file_3slash", lambda: f.new("file://" + str(res))),
        ("uri_localhost", lambda: f.new("file://localhost" + str(res))),
        ("uri_percent_encoded", lambda: f.new(percent)),
        ("uri_trailing_slash", lambda: f.new(res.as_uri() + "/")),
        ("uri_http", lambda: f.new("http://example.com" + str(res))),
        ("uri_empty", lambda: f.new("")),
        ("uri_null", lambda: f.new(False)),
        ("uri_missing_dir", lambda: f.new((res / "nope").as_uri())),
        ("uri_relative", lambda: f.new("file:resources")),
        ("uri_other_host", lambda: f.new("file://elsewhere" + str(res))),
        ("uri_bad_percent", lambda: f.new(res.as_uri() + "%zz")),
        ("uri_plain_path", lambda: f.new(str(res))),
        ("uri_other_fmu", lambda: f.new(other.as_uri())),
        ("guid_wrong", lambda: f.new(guid="{00000000-0000-0000-0000-000000000000}")),
        ("guid_null", lambda: f.new(guid=False)),
        ("model_exchange", lambda: f.new(kind=0)),
        ("fmu_type_unknown", lambda: f.new(kind=7)),
        ("name_null", lambda: f.new(name=None)),
        ("name_empty", lambda: f.new(name=b"")),
        ("name_blank", lambda: f.new(name=b" \t ")),
        ("callbacks_null", lambda: f.new(callbacks=None)),
        ("logger_null", lambda: f.new(callbacks=C.byref(Callbacks(LOGGER(), CALLOC, FREEF, None, None)))),
    ]

    def null_component():
        statuses = [f.DoStep(None, 0.0, 1e-3, 1), f.SetupExperiment(None, 0, 0.0, 0.0, 0, 0.0),
                    f.GetReal(None, f.vrs("q[1]"), 1, (C.c_double * 1)()), f.Terminate(None), f.Reset(None)]
        f.FreeInstance(None)
        return max(statuses), {"statuses": statuses}
    yield "null_component", null_component

    def in_state(make, call):
        def run():
            c = make()
            s = call(c)
            LOG_COPY = list(LOG)
            # the instance stays usable: from its state the normal sequence goes on
            ok = usable(c)
            LOG[:] = LOG_COPY
            f.FreeInstance(c)
            return s, {"usable": ok}
        return run

    def usable(c):
        statuses = []
        b = C.c_int()
        if f.GetBooleanStatus(c, 3, C.byref(b)) == OK and f.set_real(c, "tau[3]", 0.0) != OK:
            statuses.append(f.Reset(c))              # terminated: the way on is fmi2Reset
        if f.get_real(c, "q[1]")[0] != OK:          # instantiated: initialise first
            statuses += [f.SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), f.EnterInitializationMode(c),
                         f.ExitInitializationMode(c)]
        t = C.c_double()
        statuses.append(f.GetRealStatus(c, 2, C.byref(t)))
        statuses.append(f.DoStep(c, t.value, 1e-3, 1))
        return all(s == OK for s in statuses)

    new, step = f.new, f.stepping

    def terminated():
        c = step()
        f.Terminate(c)
        return c

    yield from [
        ("dostep_instantiated", in_state(new, lambda c: f.DoStep(c, 0.0, 1e-3, 1))),
        ("getreal_instantiated", in_state(new, lambda c: f.get_real(c, "q[1]")[0])),
        ("exit_init_instantiated", in_state(new, lambda c: f.ExitInitializationMode(c))),
        ("setup_in_step_mode", in_state(step, lambda c: f.SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0))),
        ("enter_init_in_step_mode", in_state(step, lambda c: f.EnterInitializationMode(c))),
        ("terminate_twice", in_state(terminated, lambda c: f.Terminate(c))),
        ("dostep_terminated", in_state(terminated, lambda c: f.DoStep(c, 0.0, 1e-3, 1))),
        ("cancel_step", in_state(step, lambda c: f.CancelStep(c))),
        ("set_output", in_state(step, lambda c: f.set_real(c, "q[1]", 1.0))),
        ("set_output_instantiated", in_state(new, lambda c: f.set_real(c, "p[1]", 1.0))),
        ("set_fixed_parameter_in_step_mode", in_state(step, lambda c: f.set_real(c, "m2", 30.0))),
        ("set_input_in_step_mode", in_state(step, lambda c: f.set_real(c, "tau[1]", 30.0))),
        ("set_input_terminated", in_state(terminated, lambda c: f.set_real(c, "tau[1]", 30.0))),
        ("set_at_inclusive_min", in_state(new, lambda c: f.set_real(c, "m_load", 0.0))),
        ("set_friction_zero", in_state(new, lambda c: f.set_real(c, "friction[2]", 0.0))),
        ("set_at_exclusive_min", in_state(new, lambda c: f.set_real(c, "m2", 0.0))),
        ("set_tau_max_zero", in_state(new, lambda c: f.set_real(c, "tau_max[1]", 0.0))),
        ("set_below_min", in_state(new, lambda c: f.set_real(c, "m_load", -1.0))),
        ("set_nan", in_state(new, lambda c: f.set_real(c, "tau[1]", math.nan))),
        ("set_inf", in_state(new, lambda c: f.set_real(c, "I1", math.inf))),
        ("set_integer_at_max", in_state(new, lambda c: f.set_int(c, "substeps", 1000))),
        ("set_integer_above_max", in_state(new, lambda c: f.set_int(c, "substeps", 1001))),
        ("set_integer_below_min", in_state(new, lambda c: f.set_int(c, "substeps", 0))),
        ("set_unknown_vr", in_state(new, lambda c: f.SetReal(c, (C.c_uint * 1)(99999), 1, (C.c_double * 1)(1.0)))),
        ("get_unknown_vr", in_state(step, lambda c: f.GetReal(c, (C.c_uint * 1)(99999), 1, (C.c_double * 1)()))),
        ("set_wrong_type", in_state(new, lambda c: f.SetInteger(c, f.vrs("m2"), 1, (C.c_int * 1)(3)))),
        ("get_wrong_type", in_state(step, lambda c: f.GetString(c, f.vrs("q[1]"), 1, (C.c_char_p * 1)()))),
        ("set_selection_out_of_range", in_state(new, lambda c: f.set_int(c, "load_model", 3))),
        ("set_selection", in_state(new, lambda c: f.set_int(c, "load_model", 2))),
        ("set_selection_as_string", in_state(new, lambda c: f.SetString(c, f.vrs("load_model"), 1,
                                                                         (C.c_char_p * 1)(b"weight")))),
        ("set_null_vr", in_state(new, lambda c: f.SetReal(c, None, 1, (C.c_double * 1)(1.0)))),
        ("get_null_value", in_state(step, lambda c: f.GetReal(c, f.vrs("q[1]"), 1, None))),
        ("set_nothing_null", in_state(new, lambda c: f.SetReal(c, None, 0, None))),
        ("set_mixed_refused_whole", in_state(new, lambda c: f.SetReal(c, f.vrs("m_load", "m2"), 2,
                                                                       (C.c_double * 2)(5.0, -1.0)))),
        ("dostep_wrong_time", in_state(step, lambda c: f.DoStep(c, 0.5, 1e-3, 1))),
        ("dostep_time_within_tolerance", in_state(step, lambda c: f.DoStep(c, 1e-12, 1e-3, 1))),
        ("dostep_zero_size", in_state(step, lambda c: f.DoStep(c, 0.0, 0.0, 1))),
        ("dostep_negative_size", in_state(step, lambda c: f.DoStep(c, 0.0, -1e-3, 1))),
        ("dostep_nan_size", in_state(step, lambda c: f.DoStep(c, 0.0, math.nan, 1))),
        ("debug_logging_unknown", in_state(new, lambda c: f.SetDebugLogging(c, 1, 1, (C.c_char_p * 1)(b"logNope")))),
        ("debug_logging_known", in_state(new, lambda c: f.SetDebugLogging(c, 1, 1, (C.c_char_p * 1)(b"logAll")))),
        ("debug_logging_null_categories", in_state(new, lambda c: f.SetDebugLogging(c, 1, 2, None))),
    ]

    def stop_time():
        c = f.stepping(stop=0.01)
        statuses = [f.DoStep(c, k * 1e-3, 1e-3, 1) for k in range(10)]
        s = f.DoStep(c, 0.01, 1e-3, 1)
        t = C.c_double()
        f.GetRealStatus(c, 2, C.byref(t))
        f.FreeInstance(c)
        return s, {"before": statuses, "last_successful_time": t.value}
    yield "dostep_past_stop_time", stop_time

    def statuses_after_step():
        c = f.stepping()
        f.DoStep(c, 0.0, 1e-3, 1)
        v, t, b = C.c_int(-1), C.c_double(), C.c_int(-1)
        s = [f.GetStatus(c, 0, C.byref(v)), f.GetRealStatus(c, 2, C.byref(t)), f.GetBooleanStatus(c, 3, C.byref(b))]
        f.FreeInstance(c)
        return max(s), {"statuses": s, "do_step_status": v.value, "time": t.value, "terminated": b.value}
    yield "status_queries", statuses_after_step

    def invalid_parameters():
        c = f.new()
        f.set_real(c, "lc2", 0.9)                 # beyond l2 = 0.8: the declared bounds cannot say it
        f.SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
        f.EnterInitializationMode(c)
        s = f.ExitInitializationMode(c)
        LOG_COPY = list(LOG)
        fixed = [f.set_real(c, "lc2", 0.4), f.ExitInitializationMode(c), f.DoStep(c, 0.0, 1e-3, 1)]
        LOG[:] = LOG_COPY
        f.FreeInstance(c)
        return s, {"then": fixed}
    yield "exit_init_invalid_parameters", invalid_parameters

    def discard():
        c = f.stepping(**{"tau_max[2]": 1e308})
        saved = C.c_void_p()
        f.GetFMUstate(c, C.byref(saved))
        before = f.get_real(c, *OUTPUTS)[1]
        f.set_real(c, "tau[2]", 1e308)
        s = f.DoStep(c, 0.0, 1e-3, 1)
        LOG_COPY = list(LOG)
        t, b = C.c_double(), C.c_int(-1)
        after = f.get_real(c, *OUTPUTS)[1]
        extra = {"last_successful_time": (f.GetRealStatus(c, 2, C.byref(t)), t.value),
                 "terminated": (f.GetBooleanStatus(c, 3, C.byref(b)), b.value),
                 "unchanged": after == before, "dostep_again": f.DoStep(c, 0.0, 1e-3, 1)}
        extra["restore"] = [f.SetFMUstate(c, saved), f.set_real(c, "tau[2]", 10.0), f.DoStep(c, 0.0, 1e-3, 1)]
        LOG[:] = LOG_COPY
        f.FreeInstance(c)
        return s, extra
    yield "dostep_discard", discard

    # ---------------------------------------------------------------- FMU states
    def with_state(body):
        def run():
            c = f.stepping()
            for k in range(5):
                f.DoStep(c, k * 1e-3, 1e-3, 1)
            state = C.c_void_p()
            assert f.GetFMUstate(c, C.byref(state)) == OK
            del LOG[:]
            out = body(c, state)
            f.FreeInstance(c)
            return out
        return run

    def too_short(c, state):
        blob = serialize(f, c, state)
        buf = C.create_string_buffer(len(blob))
        return f.SerializeFMUstate(c, state, buf, len(blob) - 1), {"untouched": buf.raw == bytes(len(blob))}

    def flip(c, state):
        blob = bytearray(serialize(f, c, state))
        blob[len(blob) // 2] ^= 0x10
        return deserialize(f, c, bytes(blob))[0], {}

    def truncated(c, state):
        return deserialize(f, c, serialize(f, c, state)[:-9])[0], {}

    def wrong_magic(c, state):
        return deserialize(f, c, b"XMUSTATE" + serialize(f, c, state)[8:])[0], {}

    def wrong_version(c, state):
        blob = serialize(f, c, state)
        return deserialize(f, c, reseal(blob[:8] + struct.pack("<I", 99) + blob[12:]))[0], {}

    def foreign_guid(c, state):
        blob = serialize(f, c, state)
        g = f.guid.encode()
        return deserialize(f, c, reseal(blob.replace(g, g[:-1] + (b"0" if g[-1:] != b"0" else b"1"))))[0], {}

    def invalid_content(c, state):
        blob = serialize(f, c, state)
        # the payload's first Real (I1) made NaN: the frame is valid (resealed), the content is not
        head = blob.index(f.guid.encode()) + len(f.guid) + 72 + 20   # the glue's fields, the counts
        bad = reseal(blob[:head] + struct.pack("<d", math.nan) + blob[head + 8:])
        s, st = deserialize(f, c, bad)
        out = f.SetFMUstate(c, st)
        f.FreeFMUstate(c, C.byref(st))
        return out, {"deserialize": s}

    def never_taken_machine_state(c, state):
        blob = serialize(f, c, state)
        at = blob.index(f.guid.encode()) + len(f.guid)             # the glue's i32 state-machine state
        return deserialize(f, c, reseal(blob[:at] + struct.pack("<i", 4) + blob[at + 4:]))[0], {}

    def garbage_pointer(c, state):
        junk = C.create_string_buffer(256)
        return f.SetFMUstate(c, C.cast(junk, C.c_void_p)), {}

    def free_nulls(c, state):
        s = f.FreeFMUstate(c, C.byref(state))
        return s, {"nulled": state.value is None}

    def reuse(c, state):
        first = state.value
        f.DoStep(c, 5e-3, 1e-3, 1)
        s = f.GetFMUstate(c, C.byref(state))
        return s, {"same_pointer": state.value == first}

    def deserialize_reuse(c, state):
        first = state.value
        blob = serialize(f, c, state)
        s = f.DeSerializeFMUstate(c, blob, len(blob), C.byref(state))
        return s, {"same_pointer": state.value == first, "restore": f.SetFMUstate(c, state)}

    def roundtrip(c, state):
        blob = serialize(f, c, state)
        runs = []
        for restore in ("set", "deserialized"):
            if restore == "set":
                s = f.SetFMUstate(c, state)
            else:
                d, st = deserialize(f, c, blob)
                s = f.SetFMUstate(c, st)
            t = C.c_double()
            f.GetRealStatus(c, 2, C.byref(t))
            f.set_real(c, "tau[1]", 50.0)
            values = []
            for k in range(20):
                f.DoStep(c, t.value + k * 1e-3, 1e-3, 1)
                values.append(f.get_real(c, *OUTPUTS)[1])
            runs.append((s, t.value, values))
        return max(runs[0][0], runs[1][0]), {"equal": runs[0][1:] == runs[1][1:], "time": runs[0][1]}

    yield from [("state_too_short_buffer", with_state(too_short)), ("state_corrupted", with_state(flip)),
                ("state_truncated", with_state(truncated)), ("state_wrong_magic", with_state(wrong_magic)),
                ("state_wrong_version", with_state(wrong_version)), ("state_foreign_guid", with_state(foreign_guid)),
                ("state_invalid_content", with_state(invalid_content)),
                ("state_garbage_pointer", with_state(garbage_pointer)),
                ("state_never_taken_machine_state", with_state(never_taken_machine_state)),
                ("state_free_nulls", with_state(free_nulls)), ("state_reuse", with_state(reuse)),
                ("state_deserialize_reuse", with_state(deserialize_reuse)),
                ("state_roundtrip", with_state(roundtrip))]


def main(argv) -> int:
    f = FMU(Path(argv[1]))
    other = Path(argv[2])
    for name, run in cases(f, other):
        print(f"START {name}", flush=True)
        del LOG[:]
        out = run()
        if isinstance(out, tuple):
            status, extra = out
        else:                                      # fmi2Instantiate: the component
            status, extra = ("instance" if out else "null"), {}
            if out:
                f.FreeInstance(out)
        print("RESULT " + json.dumps({"case": name, "status": status, "log": LOG, **extra}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
