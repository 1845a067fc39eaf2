"""FMUs of a third party, written as a third party would (plain pythonfmu 0.7: no units, no project code).

``LowPass``: a first-order filter of three channels, ``y[i]`` follows ``u[i]`` with time constant ``T``
(``T = 0``: ``y = u``, direct feedthrough). ``Feedthrough``: the FMI 2.0 co-simulation variables of
Reference-FMUs' ``Feedthrough`` model that carry Reals and Integers (each output equals its input).
"""
from pathlib import Path

LOWPASS = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class LowPass(Fmi2Slave):
    """y' = (u - y) / T per channel (exact discretisation per step); T = 0: y = u."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.T = 0.0
        self.u = [0.0, 0.0, 0.0]
        self.x = [0.0, 0.0, 0.0]
        self.started = False
        self.register_variable(Real("T", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for i in range(3):
            self.register_variable(Real(f"u[{i + 1}]", causality=Fmi2Causality.input,
                                        getter=lambda i=i: self.u[i], setter=lambda v, i=i: self._set(i, v)))
            self.register_variable(Real(f"y[{i + 1}]", causality=Fmi2Causality.output,
                                        getter=lambda i=i: self._y(i)))

    def _set(self, i, v):
        self.u[i] = v

    def _y(self, i):
        if self.T == 0.0 or not self.started:
            return self.u[i]
        return self.x[i]

    def do_step(self, t, h):
        import math
        if not self.started:
            self.x, self.started = list(self.u), True
        a = 1.0 if self.T == 0.0 else 1.0 - math.exp(-h / self.T)
        self.x = [x + a * (u - x) for x, u in zip(self.x, self.u)]
        return True
'''

FEEDTHROUGH = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Feedthrough(Fmi2Slave):
    """Reference-FMUs' Feedthrough (FMI 2.0, its Real and Integer variables): every output is its input."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.Float64_fixed_parameter = 0.0
        self.Float64_tunable_parameter = 0.0
        self.Float64_continuous_input = 0.0
        self.Float64_discrete_input = 0.0
        self.Int32_input = 0
        self.register_variable(Real("Float64_fixed_parameter", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("Float64_tunable_parameter", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("Float64_continuous_input", causality=Fmi2Causality.input))
        self.register_variable(Real("Float64_continuous_output", causality=Fmi2Causality.output,
                                    getter=lambda: self.Float64_continuous_input))
        self.register_variable(Real("Float64_discrete_input", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.discrete))
        self.register_variable(Real("Float64_discrete_output", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.discrete,
                                    getter=lambda: self.Float64_discrete_input))
        self.register_variable(Integer("Int32_input", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("Int32_output", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, getter=lambda: self.Int32_input))

    def do_step(self, t, h):
        return True
'''


def build(name: str, out: Path) -> Path:
    """Build the FMU ``name`` (``"LowPass"`` or ``"Feedthrough"``) into ``out`` with pythonfmu."""
    from pythonfmu.builder import FmuBuilder

    src = Path(out) / "src" / f"{name.lower()}_third_party.py"
    src.parent.mkdir(parents=True, exist_ok=True)
    src.write_text({"LowPass": LOWPASS, "Feedthrough": FEEDTHROUGH}[name])
    return Path(FmuBuilder.build_FMU(src, dest=out))
