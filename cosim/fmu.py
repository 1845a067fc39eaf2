"""One FMU instance by variable names over FMPy's raw FMI 2.0 calls: :class:`FmuUnit` (values set and read by
name, every logged message kept with its status) and :class:`UnknownVariableError`. ``FmuUnit(path)`` of an FMU of
another FMI version makes the unit class registered for it in :data:`FMI_KINDS` (:mod:`cosim.fmu3` registers
FMI 3.0; the package imports it). The files and descriptions (also re-exported here): :mod:`cosim.description`.

Imports: :mod:`cosim.description`, FMPy.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real, fmi2True, fmi2ValueReference,
                       calloc, free)

from .description import (MAX_ENTRIES, MAX_ENTRY_BYTES, MAX_TOTAL_BYTES, ArchiveError, FmuLoadError, check_archive,
                          extract_archive, fmi3_view, is_fmi3, read_description)

__all__ = ["FmuUnit", "FMI_KINDS", "fmi3_view", "UnknownVariableError", "FmuLoadError", "ArchiveError",
           "FMICallException", "STATUS", "read_description", "check_archive", "extract_archive", "MAX_ENTRIES",
           "MAX_ENTRY_BYTES", "MAX_TOTAL_BYTES"]

FMI_KINDS: dict[str, type] = {}
"""The unit class of each other FMI major version (``"3"``: :class:`cosim.fmu3.Fmu3Unit`), registered by its module."""
STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
class UnknownVariableError(KeyError):
    """A variable name that the FMU does not declare (or of the wrong kind)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class FmuUnit:
    """One instance of an FMI 2.0 co-simulation FMU.

    Call order: construct (extract and instantiate), :meth:`initialize` (the
    start-up sequence, with the parameters), then :meth:`set` inputs /
    :meth:`get` outputs / :meth:`step`, and finally :meth:`close` (terminate and
    free; also on errors, via ``with``). A unit that returned ``fmi2Fatal`` is
    :meth:`abandon`-ed: FMI 2.0 allows no further call on it, so :meth:`close`
    only removes its files.

    Parameters
    ----------
    path : path of the ``.fmu``
    instance_name : str
    logging_on : bool
        FMI debug logging. Errors reach :attr:`messages` either way.
    model_description : optional
        The FMU's parsed model description, if the caller has it already.

    Raises
    ------
    FmuLoadError
        The file is not a loadable co-simulation FMU (the extracted files are removed).
    """

    def __new__(cls, path, instance_name: str = "", logging_on: bool = False, unzip_dir=None,
                model_description=None):
        """An FMI 3.0 FMU makes a :class:`cosim.fmu3.Fmu3Unit` (the same interface)."""
        if cls is FmuUnit:
            md = read_description(Path(path)) if model_description is None else model_description
            if is_fmi3(md):
                if "3" not in FMI_KINDS:     # pragma: no cover - the package imports cosim.fmu3
                    raise FmuLoadError(f"FMU {path}: FMI 3.0, and no FMI 3.0 unit class is registered "
                                       "(import cosim.fmu3)")
                cls = FMI_KINDS["3"]
        return super().__new__(cls)

    def __init__(self, path, instance_name: str, logging_on: bool = False, unzip_dir=None,
                 model_description=None) -> None:
        self.path = Path(path)
        self.name = instance_name
        self.md = read_description(self.path) if model_description is None else model_description
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self.time: float | None = None
        self.abandoned = False
        self._instantiated = False
        self._own_dir = unzip_dir is None
        self.unzip_dir = None if unzip_dir is None else str(unzip_dir)
        try:
            self._load(logging_on)
        except BaseException:
            self._cleanup_dir()
            raise

    def _extract(self) -> None:
        """Unpack the FMU into a temporary directory of its own, if the directory is not the caller's
        (FmuLoadError naming an archive that cannot be unpacked)."""
        if self._own_dir:
            self.unzip_dir = tempfile.mkdtemp(prefix=f"fmu_{self.name}_")
            try:
                extract_archive(self.path, self.unzip_dir)
            except ArchiveError as exc:
                raise FmuLoadError(f"FMU {exc}") from None

    def _load(self, logging_on: bool) -> None:
        """Extract (if the directory is ours), load the binary and instantiate; FmuLoadError naming why not."""
        self._extract()
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception for a missing library
            raise FmuLoadError(f"FMU {self.path}: cannot load its binary ({exc})") from None
        try:
            self.fmu.instantiate(loggingOn=logging_on, callbacks=self._callbacks)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception when instantiate returns NULL
            logged = "; ".join(self.errors()[-3:])
            raise FmuLoadError(f"FMU {self.path}: fmi2Instantiate failed ({exc})" + (f": {logged}" if logged else "")) \
                from None
        self._instantiated = True

    # --------------------------------------------------------------- logging
    def _log(self, env, instance, status, category, message):
        self.messages.append((STATUS[status] if 0 <= status < len(STATUS) else str(status),
                              (category or b"").decode(errors="replace"),
                              (message or b"").decode(errors="replace")))

    def errors(self) -> list[str]:
        """Messages logged with status discard, error or fatal."""
        return [m for s, _, m in self.messages if s in ("discard", "error", "fatal")]

    # --------------------------------------------------------------- variables
    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise UnknownVariableError(
                f"{self.name}: no variable {name!r} in {self.path.name}") from None

    def vr(self, names) -> list[int]:
        return [self.variable(n).valueReference for n in names]

    def set(self, values: dict) -> None:
        """Set variables by name (Real, Integer, Boolean, String), one FMI call per type."""
        groups: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            v = self.variable(name)
            vrs, vals = groups.setdefault(v.type, ([], []))
            vrs.append(v.valueReference)
            if v.type == "Real":
                vals.append(float(value))
            elif v.type in ("Integer", "Enumeration"):
                if isinstance(value, str) or value != int(value):
                    raise TypeError(f"{self.name}: {name} = {value!r} is not an {v.type}")
                vals.append(int(value))
            elif v.type == "Boolean":
                vals.append(bool(value))
            else:
                vals.append(str(value))
        for kind, (vrs, vals) in groups.items():
            if kind == "Real":
                self.fmu.setReal(vrs, vals)
            elif kind in ("Integer", "Enumeration"):
                self.fmu.setInteger(vrs, vals)
            elif kind == "Boolean":
                self.fmu.setBoolean(vrs, vals)
            else:
                self.fmu.setString(vrs, vals)

    def get(self, names) -> list:
        """Values by name, in the order given."""
        out = []
        for name in names:
            v = self.variable(name)
            if v.type == "Real":
                out.append(self.fmu.getReal([v.valueReference])[0])
            elif v.type in ("Integer", "Enumeration"):
                out.append(self.fmu.getInteger([v.valueReference])[0])
            elif v.type == "Boolean":
                out.append(bool(self.fmu.getBoolean([v.valueReference])[0]))
            else:
                s = self.fmu.getString([v.valueReference])[0]
                out.append(s.decode() if isinstance(s, bytes) else s)
        return out

    def get_real(self, vrs) -> list[float]:
        return self.fmu.getReal(vrs)

    def real_reader(self, vrs):
        """A function that reads the Real variables ``vrs`` (value references) into a list.

        The ctypes arrays are made once; the call goes through FMPy's raw
        ``fmi2GetReal`` (which raises ``FMICallException`` on a bad status).
        """
        n = len(vrs)
        refs = (fmi2ValueReference * n)(*vrs)
        buf = (fmi2Real * n)()
        raw, component = self.fmu.fmi2GetReal, self.fmu.component

        def read():
            raw(component, refs, n, buf)
            return buf[:]
        return read

    def real_writer(self, vrs):
        """A function that sets the Real variables ``vrs`` from a sequence of values."""
        n = len(vrs)
        refs = (fmi2ValueReference * n)(*vrs)
        arr_t = fmi2Real * n
        raw, component = self.fmu.fmi2SetReal, self.fmu.component

        def write(values):
            raw(component, refs, n, arr_t(*values))
        return write

    def set_real(self, vrs, values) -> None:
        self.fmu.setReal(vrs, values)

    # --------------------------------------------------------------- life cycle
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None,
                   parameters: dict | None = None) -> None:
        """The start-up sequence of every path (FMI 2.0 state machine, section 4.2.4).

        ``fmi2SetupExperiment``; the parameters set in the *Instantiated* state
        (allowed there for ``initial`` exact or approx); ``fmi2EnterInitializationMode``;
        the inputs' start values set in *InitializationMode* (the only state before
        stepping where an input may be set); ``fmi2ExitInitializationMode``.
        """
        parameters = parameters or {}
        inputs = {k: v for k, v in parameters.items() if self.variable(k).causality == "input"}
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set({k: v for k, v in parameters.items() if k not in inputs})
        self.fmu.enterInitializationMode()
        self.set(inputs)
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, t: float, h: float) -> None:
        """``fmi2DoStep(t, h)`` through FMPy's raw call (raises ``FMICallException`` on a bad status)."""
        self.fmu.fmi2DoStep(self.fmu.component, t, h, fmi2True)
        self.time = t + h

    def reset(self) -> None:
        self.fmu.reset()
        self.time = None

    def get_state(self):
        return self.fmu.getFMUState()

    def set_state(self, state) -> None:
        self.fmu.setFMUState(state)

    def free_state(self, state) -> None:
        self.fmu.freeFMUState(state)

    def serialize_state(self, state) -> bytes:
        return bytes(self.fmu.serializeFMUState(state))

    def deserialize_state(self, data: bytes):
        return self.fmu.deSerializeFMUstate(bytes(data))

    def abandon(self) -> None:
        """Make no further FMI call on this instance (after ``fmi2Fatal``); :meth:`close` only removes files."""
        self.abandoned = True

    def close(self) -> None:
        """Terminate (if initialised) and free the instance; always removes the unzipped files. Never raises.

        A failure to terminate or free is kept in :attr:`messages` (status ``error``).
        """
        try:
            if self._instantiated and not self.abandoned:
                try:
                    if self.time is not None:
                        self.fmu.terminate()
                except FMICallException as exc:
                    self.messages.append(("error", "cosim", f"{exc}"))
                finally:
                    self._instantiated = False
                    try:
                        self.fmu.freeInstance()
                    except Exception as exc:  # noqa: BLE001 - freeing the other units goes on
                        self.messages.append(("error", "cosim", f"freeInstance: {exc}"))
        finally:
            self._cleanup_dir()

    def _cleanup_dir(self) -> None:
        if self._own_dir and self.unzip_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            self.unzip_dir = None

    def __enter__(self) -> FmuUnit:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
