"""The study's commands of ``python -m cosim``: ``demo``, ``poles`` and ``compare``, registered with :mod:`cosim.cli`
(entry points ``cosim.commands`` in ``pyproject.toml``).

May import: ``study``, ``arm_app``, ``cosim``, the unit packages, ``fmu_common``.
"""
from __future__ import annotations

import time
from pathlib import Path

from cosim.cli import command, parse_assignment, user_errors
from arm_app.commands import SET_EPILOG, USER_ERRORS, scenario_arguments, set_overrides
from arm_app.scenarios import build_scenario
from fmu_common.files import atomic_write

user_errors(*USER_ERRORS)


def _demo_arguments(p):
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="a parameter of every experiment, as run --set takes it (plant.m_load=10, h=0.0005)")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--update-docs", metavar="DIR",
                   help="also rewrite the generated tables in DIR/reproduction.md, interface.md and cosim.md")


@command("demo", "reproduce Section 4: CSV, figures and a summary", _demo_arguments)
def cmd_demo(args) -> int:
    from study.experiments import run_all, summarize, write_summary
    from study.figures import write_figures

    from arm_app.build import ensure_built, validate

    out = Path(args.out)
    t0 = time.perf_counter()
    fmus = ensure_built()
    problems = {n: p for n, p in validate(fmus.values()).items() if p}
    print(f"FMUs in {Path(next(iter(fmus.values()))).parent}: {', '.join(fmus)}; "
          f"fmpy validation: {problems or 'no problems'}")
    from arm_app.direct import simulate_direct
    from arm_app.systems import simulate_fmus
    from arm_app.wiring import vector_columns

    # the paper's experiments through the FMU co-simulation (Gauss-Seidel), each checked
    # against the direct simulation
    worst = [0.0]

    def cosimulate(sc):
        r = simulate_fmus(sc, "gauss-seidel")
        d = simulate_direct(sc)
        worst[0] = max(worst[0], *(float(abs(r[c] - d[c]).max()) for c in vector_columns(d, "plant.p")))
        return r

    scenarios, results = run_all(out, dict(parse_assignment(x) for x in args.set or []), simulate=cosimulate)
    print(f"co-simulation (FMPy master, gauss-seidel) against direct simulation: largest tip difference "
          f"{worst[0]:.3g} m over {sum(len(v) if isinstance(v, dict) else 1 for v in results.values())} runs")
    summary = summarize(scenarios, results)
    md = write_summary(summary, out)
    text = (md.read_text() + f"\nAll runs went through the FMUs (FMPy master, Gauss-Seidel, h = 1 ms); "
            f"largest tip difference from the direct simulation: {worst[0]:.3g} m.\n")
    atomic_write(md, lambda tmp: tmp.write_text(text))
    figs = write_figures(results, scenarios, out)
    print(md.read_text())
    if args.update_docs:
        from study.docgen import convergence_markdown, interface_markdown, replace_block
        from study.experiments import render_summary

        docs = Path(args.update_docs)
        for name, body in (("reproduction.md", render_summary(summary)), ("interface.md", interface_markdown()),
                           ("cosim.md", convergence_markdown())):
            changed = replace_block(docs / name, body)
            print(f"{docs / name}: {'updated' if changed else 'already current'}")
    pngs = sum(Path(f).suffix == ".png" for f in figs)
    print(f"wrote {pngs} figures, CSV files and {md} to {out}/ in {time.perf_counter() - t0:.1f} s")
    return 0


@command("poles", "closed-loop poles at the scenario's end pose", scenario_arguments, epilog=SET_EPILOG)
def cmd_poles(args) -> int:
    from study.analysis import linearised_poles, pole_table

    sc = build_scenario(args.scenario, args.payload, set_overrides(args.set))
    rep = linearised_poles(sc)
    print(f"{args.scenario}, payload {args.payload}: equilibrium q = {rep.q_eq.round(6).tolist()} rad, "
          f"Gamma_zz = {rep.gamma[-1, -1]:.6f} (task acceleration per commanded acceleration, 1)")
    print("  poles: real [1/s]  imaginary [rad/s]  damping ratio [1]")
    for re, im, z in pole_table(rep):
        print(f"  {re:+.5f} {im:+.5f}j 1/s   zeta = {z:.5f}")
    return 0


def _compare_arguments(p):
    p.add_argument("--out", default="results/compare", help="output folder")
    p.add_argument("--workers", type=int, default=None, help="worker processes of the sweep (default: cores)")
    p.add_argument("--update-docs", metavar="DIR", help="also rewrite the generated tables in DIR/comparison.md")


@command("compare", "task-space control against joint-space PID and computed torque", _compare_arguments)
def cmd_compare(args) -> int:
    from study.compare import comparison_markdown, run_comparison, sweep, write_figures

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = run_comparison(out)
    cases = sweep(workers=args.workers)
    md = comparison_markdown(results, cases)
    atomic_write(out / "comparison.md",
                 lambda tmp: tmp.write_text("# Task-space control against joint-space baselines\n\n" + md + "\n"))
    figs = write_figures(results, cases, out)
    print(md)
    pngs = sum(Path(f).suffix == ".png" for f in figs)
    print(f"wrote {pngs} figures, {len(figs) - pngs} Parquet files, CSV files and {out / 'comparison.md'} in "
          f"{time.perf_counter() - t0:.1f} s ({len(cases)} sweep cases)")
    if args.update_docs:
        from study.docgen import replace_block

        doc = Path(args.update_docs) / "comparison.md"
        print(f"{doc}: {'updated' if replace_block(doc, md) else 'already current'}")
    return 0
