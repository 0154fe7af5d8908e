"""Benchmark of hybrid simulation speed: real-time factors of the library's runs, with accuracy.

Rows: the drop (`simulate_hoop`, 1 s, from psi = 2.6 rad, psi_dot = 3 rad/s), the Task 1 ideal
loop (`run_loop`, TVLQR and hold), the Task 2 ideal loop (`run_throw`, 6 s) and the rig loops
(`run_rig` for both tasks). Each row is the library call as callers make it, and the same
call with the simulation at accuracy 1e-10 as the accuracy baseline measured in the same run.

With ``--fast`` the loops also run with `FAST` (a free fifth-order step at accuracy 1e-10, baseline
1e-12). Printed per row: the real-time factor (simulated s / wall s) of the whole call (the TVLQR
designs are cached, so a repeated call does not redesign), the same per CPU second of this process
(steadier when the machine is shared), the two of its simulation alone, the ratio to the
baseline's, the largest event-time difference and final-state differences from the baseline (all
recorded states, and the ball and hoop rates theta_dot, psi, psi_dot alone: theta and the spin
angle phi are integrators that carry an event-time difference along), and the integrator's step and
derivative-evaluation counts (`IntegratorBase` statistics). The simulator is reached by wrapping
`drake_hoop.hybrid.simulate_hybrid` where the library modules imported it, so the script measures
the public calls unchanged. Run: ``python benchmarks/bench_sim.py``;
``--rows "rig task1,rig task2"`` runs only the named rows.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import drake_hoop.hybrid as hybrid

#: Target real-time factors of the simulations.
TARGETS = {"drop": 50.0, "task1 loop": 30.0, "task2 throw": 30.0, "rig task1": 15.0,
           "rig task2": 15.0}
BASELINE_ACCURACY = 1e-10
#: The loops run as the library calls them, and with the settings a caller can opt into: a free
#: fifth-order step at accuracy 1e-10 (its own baseline is the same at 1e-12).
FAST = dict(integrator="runge_kutta5", max_step=None, accuracy=1e-10)


class _Probe:
    """Wraps `simulate_hybrid`: times it, keeps its simulator, optionally forces the accuracy."""

    def __init__(self):
        self.original = hybrid.simulate_hybrid
        self.accuracy = None
        self.options = {}
        self.runs = []

    def __call__(self, system, plant, t_final, **kwargs):
        from pydrake.systems.analysis import Simulator

        if kwargs.get("simulator") is None:
            context = kwargs.pop("context", None)
            kwargs["simulator"] = (Simulator(system, context) if context is not None
                                   else Simulator(system))
        kwargs.update(self.options)
        if self.accuracy is not None:
            kwargs["accuracy"] = self.accuracy
        start, cpu = time.perf_counter(), time.process_time()
        record = self.original(system, plant, t_final, **kwargs)
        integrator = kwargs["simulator"].get_integrator()
        self.runs.append(dict(wall=time.perf_counter() - start, cpu=time.process_time() - cpu,
                              record=record,
                              steps=integrator.get_num_steps_taken(),
                              derivatives=integrator.get_num_derivative_evaluations()))
        return record

    def install(self):
        for module in list(sys.modules.values()):
            name = getattr(module, "__name__", "")
            if name.startswith("drake_hoop") and getattr(module, "simulate_hybrid", None) is self.original:
                module.simulate_hybrid = self


def _measure(probe, call, options, accuracy=None, repeats=2):
    """The fastest of ``repeats`` calls: whole wall time and its (last) simulation's numbers."""
    best = None
    for _ in range(repeats):
        probe.accuracy, probe.options, probe.runs = accuracy, options, []
        start, cpu = time.perf_counter(), time.process_time()
        call()
        wall = time.perf_counter() - start
        run = dict(probe.runs[-1], call_wall=wall, call_cpu=time.process_time() - cpu)
        if best is None or wall < best["call_wall"]:
            best = run
    probe.accuracy, probe.options = None, {}
    return best


def _differences(run, baseline):
    a, b = run["record"], baseline["record"]
    if len(a.events) != len(b.events):
        return (float("nan"), float("nan"), float("nan"),
                f"{len(a.events)} vs {len(b.events)} events")
    dt = max((abs(x[0] - y[0]) for x, y in zip(a.events, b.events)), default=0.0)
    difference = np.abs(a.state[-1] - b.state[-1])
    return dt, float(np.max(difference)), float(np.max(difference[1:4])), ""


def _selected(argv):
    """The row names after ``--rows`` (comma-separated), or None for every row."""
    if "--rows" not in argv:
        return None
    index = argv.index("--rows") + 1
    names = argv[index].split(",") if index < len(argv) else []
    unknown = [name for name in names if name not in TARGETS]
    if not names or unknown:
        raise SystemExit(f"--rows takes a comma-separated list of {sorted(TARGETS)}, "
                         f"got {argv[index:index + 1]}")
    return names


def _rows():
    """(name, simulated seconds, call) for every row whose set-up works."""
    import drake_hoop.hoop as hoop

    rows = [("drop", 1.0, lambda: hoop.simulate_hoop([0.0, 0.0, 2.6, 3.0], t_final=1.0))]
    loop_plan = hoop.plan_loop()
    throw_plan = hoop.plan_throw()
    loop_t = loop_plan.Tf + 2.0
    rows.append(("task1 loop", loop_t, lambda: hoop.run_loop(loop_plan, feedback=True,
                                                            x0=[0, 0, 0.05, 0], t_final=loop_t)))
    rows.append(("task2 throw", 6.0, lambda: hoop.run_throw(throw_plan, t_final=6.0)))
    rows.append(("rig task1", loop_plan.Tf + 2.0,
                 lambda: hoop.run_rig(hoop.LOOP, loop_plan)))
    rows.append(("rig task2", throw_plan.Tf + 2.0,
                 lambda: hoop.run_rig(hoop.THROW, throw_plan, t_final=throw_plan.Tf + 2.0)))
    return rows


def main() -> int:
    selected = _selected(sys.argv[1:])
    probe = _Probe()
    rows = [row for row in _rows() if selected is None or row[0] in selected]
    probe.install()
    print(f"{'row':>16} {'sim s':>6} {'RTF call':>9} {'call cpu':>9} {'RTF sim':>8} {'RTF cpu':>8} "
          f"{'RTF base':>9} "
          f"{'speed-up':>8} {'target':>6} {'max |dt_event|':>14} {'max |dx_final|':>14} "
          f"{'|dx| rates':>10} {'steps':>6} {'derivs':>7} {'steps base':>11}")
    variants = [("", {}, BASELINE_ACCURACY)]
    if "--fast" in sys.argv[1:]:
        variants.append((" rk5", FAST, 1e-12))
    for (name, seconds, call), (suffix, options, baseline) in (
            (row, variant) for row in rows for variant in variants):
        if suffix and name == "drop":
            continue  # the drop already runs the fifth-order step
        fast = {k: v for k, v in options.items() if k != "accuracy"}
        try:
            run = _measure(probe, call, fast, options.get("accuracy"))
            base = _measure(probe, call, fast, baseline, repeats=1)
        except Exception as err:  # noqa: BLE001 - a row that cannot run says why; the rest go on
            print(f"{name + suffix:>16} failed: {type(err).__name__}: {err}")
            continue
        dt, dx, dx_rates, note = _differences(run, base)
        print(f"{name + suffix:>16} {seconds:6.2f} {seconds / run['call_wall']:8.1f}x "
              f"{seconds / run['call_cpu']:8.1f}x "
              f"{seconds / run['wall']:7.1f}x {seconds / run['cpu']:7.1f}x "
              f"{seconds / base['wall']:8.1f}x "
              f"{base['wall'] / run['wall']:7.2f}x {TARGETS[name]:5.0f}x {dt:14.2e} {dx:14.2e} "
              f"{dx_rates:10.2e} "
              f"{run['steps']:6d} {run['derivatives']:7d} {base['steps']:11d} {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
