"""Fault injection on an FMI 3.0 C FMU through raw FMI 3.0 calls (ctypes), many cases per process, for
``tests/test_fmi3_faults.py``.

Usage: ``python tests/fmi3_fault_runner.py UNZIPPED_FMI3_FMU INPUTS_JSON < cases`` (one JSON case per line;
``INPUTS_JSON``: the unit's inputs as ``{name: [values]}``). Every case starts a fresh instance and drives it
through ``fmi3EnterInitializationMode``, ``fmi3ExitInitializationMode``, ``fmi3DoStep(0, h)``,
``fmi3DoStep(h, h)``, ``fmi3Terminate``, with the inputs set in Initialization Mode; it
injects one set (``var``, element ``element`` set to ``value`` through the setter of ``setter``, the other
elements at their start values, or a wrong ``nValues``) in one state: ``instantiated`` (before
``fmi3EnterInitializationMode``), ``initialization``, ``stepping`` (after the first step) or ``terminated``.
A case prints ``START <id>`` (flushed), then ``RESULT <json>``: the status of the injected call, the statuses
of the rest of the sequence, whether every value read the same before and after the injected call (where
values can be read), what the logger received during it, the value read back, and the final values as hex.
A process that dies is a failed case for the test.
"""
from __future__ import annotations

import ctypes as C
import json
import math
import sys
from pathlib import Path

from fmi3_glue_runner import LOG, VR, Fmu

H = 1e-3


def _floats(values):
    return [float(x) for x in values]


class Faults:
    def __init__(self, fmu: Fmu, md_vars: list, inputs: dict):
        self.fmu, self.L = fmu, fmu.lib
        self.vars = md_vars                 # [{name, vr, type, n, start}]
        self.inputs = inputs                # name -> values, set in Initialization Mode

    def read_all(self, c):
        """Every value (Float64 as hex, Int32, String; None for one that cannot be read now), or None where the
        state allows no reading."""
        out = {}
        for v in self.vars:
            n, vr = v["n"], (VR * 1)(v["vr"])
            if v["type"] == "Float64":
                buf = (C.c_double * n)()
                s = self.L.fmi3GetFloat64(c, vr, 1, buf, n)
                vals = [float(x).hex() for x in buf]
            elif v["type"] == "Int32":
                buf = (C.c_int32 * n)()
                s = self.L.fmi3GetInt32(c, vr, 1, buf, n)
                vals = list(buf)
            elif v["type"] == "Boolean":
                buf = (C.c_bool * n)()
                s = self.L.fmi3GetBoolean(c, vr, 1, buf, n)
                vals = [bool(x) for x in buf]
            else:
                buf = (C.c_char_p * n)()
                s = self.L.fmi3GetString(c, vr, 1, buf, n)
                vals = [(x or b"").decode() for x in buf]
            out[v["name"]] = vals if s == 0 else None     # outputs of invalid parameters cannot be read
        return None if all(x is None for x in out.values()) else out

    def inject(self, c, case):
        v = next((x for x in self.vars if x["name"] == case["var"]), None)      # None: time, an unknown vr
        vr = case["vr"]
        n = v["n"] if v else 1
        count = n + case.get("extra_values", 0)
        setter = case["setter"]
        if setter == "Float64":
            base = _floats(v["start"]) if v and v["start"] and v["type"] == "Float64" else [0.0] * n
            # the buffer holds the element set even where nValues is one short (an array of 2)
            vals = (base + [0.0] * max(count, n))[:max(count, n, 1)]
            vals[case["element"]] = float(case["value"])
            return self.L.fmi3SetFloat64(c, (VR * 1)(vr), 1, (C.c_double * len(vals))(*vals), count)
        if setter == "Int32":
            vals = [int(case["value"])] * max(count, 1)
            return self.L.fmi3SetInt32(c, (VR * 1)(vr), 1, (C.c_int32 * len(vals))(*vals), count)
        if setter == "Boolean":
            vals = [bool(case["value"])] * max(count, 1)
            return self.L.fmi3SetBoolean(c, (VR * 1)(vr), 1, (C.c_bool * len(vals))(*vals), count)
        vals = [str(case["value"]).encode()] * max(count, 1)
        return self.L.fmi3SetString(c, (VR * 1)(vr), 1, (C.c_char_p * len(vals))(*vals), count)

    def run(self, case):
        f, L = self.fmu, self.L
        c = f.new()
        statuses = []
        result = {"case": case["id"]}

        def point(state):
            if case["state"] != state:
                return
            before = self.read_all(c)
            LOG.clear()
            result["status"] = self.inject(c, case)
            result["log"] = list(LOG)
            after = self.read_all(c)
            result["unchanged"] = None if before is None else before == after
            if after is not None:
                result["read_back"] = after.get(case["var"])

        point("instantiated")
        statuses.append(L.fmi3EnterInitializationMode(c, False, 0.0, 0.0, False, 0.0))
        statuses.append(max((f.set(c, name, values) for name, values in self.inputs.items()), default=0))
        point("initialization")
        statuses.append(L.fmi3ExitInitializationMode(c))
        statuses.append(f.step(c, 0.0, H)[0])
        point("stepping")
        statuses.append(f.step(c, H, H)[0])
        statuses.append(L.fmi3Terminate(c))
        point("terminated")
        result["sequence"] = statuses
        result["final"] = self.read_all(c)
        L.fmi3FreeInstance(c)
        result["freed"] = True
        return result


def main():
    fmu = Fmu(Path(sys.argv[1]))
    import xml.etree.ElementTree as ET

    md = ET.parse(Path(sys.argv[1]) / "modelDescription.xml").getroot()
    md_vars = []
    for v in md.find("ModelVariables"):
        if v.get("causality") == "independent":
            continue
        n = 1
        for d in v.findall("Dimension"):
            n *= int(d.get("start"))
        start = v.get("start")
        md_vars.append({"name": v.get("name"), "vr": int(v.get("valueReference")), "type": v.tag, "n": n,
                        "start": start.split() if start else None})
    faults = Faults(fmu, md_vars, json.loads(sys.argv[2]))
    for line in sys.stdin:
        if not line.strip():
            continue
        case = json.loads(line)
        if isinstance(case.get("value"), str) and case["setter"] == "Float64":
            case["value"] = float(case["value"])          # "nan", "inf", "-inf"
        print(f"START {case['id']}", flush=True)
        out = faults.run(case)
        print("RESULT " + json.dumps(out, default=lambda x: None if isinstance(x, float) and math.isnan(x) else x),
              flush=True)


if __name__ == "__main__":
    main()
