"""Sampled checks of the hoop's regions of attraction on the hybrid plant, where a small SOS
program does not reach.

A certified region of `regions` is validated by simulating its LQR from samples inside, on and
beyond its ellipsoid (`validate_region`, `sample_ellipsoid`).

Funnel along the Task-1 plan: `loop_funnel` uses ``V(t, x) = (x - x*(t))' S(t) (x - x*(t))`` with
S(t) the TVLQR's Riccati solution and finds rho(t) by a sampling-based falsification search on the
hybrid plant (the hybrid loop with saturation, release guard and hand-over is out of reach of a
small SOS program): the largest rho(0) whose sampled boundary all completes the loop, and rho(t)
the level that contains those runs at each t. Its confidence is the one-sided bound on the
failure fraction of the boundary given all samples succeeded.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...checks import check_finite_vector, check_integer, check_positive
from ..control.controllers import StationaryLqr
from ..control.loops import IDEAL_SIMULATION, run_balance, run_loop
from ..control.lqr import design_loop_tvlqr, design_stationary_lqr
from ..model.params import Hoop
from .regions import RegionOfAttraction

__all__ = [
    "sample_ellipsoid",
    "validate_region",
    "Funnel",
    "loop_funnel",
]


def sample_ellipsoid(center, S, rho, count: int, rng, boundary: bool = False,
                     free=()) -> np.ndarray:
    """States uniformly inside (or on) ``{(x - c)' S (x - c) <= rho}``, S positive on the rest.

    Parameters
    ----------
    center : array (n,)
    S : array (n, n)
        Positive definite on the coordinates not in ``free``.
    rho : float
    count : int
    rng : numpy.random.Generator
    boundary : bool
        True: on the surface V = rho (uniform direction); False: uniform in the volume.
    free : tuple of int
        Coordinates S does not weigh (left at the centre's value).

    Returns
    -------
    ndarray (count, n)
    """
    center = np.asarray(center, dtype=float)
    keep = [i for i in range(center.size) if i not in free]
    L = np.linalg.cholesky(np.linalg.inv(np.asarray(S)[np.ix_(keep, keep)]))
    directions = rng.normal(size=(count, len(keep)))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = np.ones(count) if boundary else rng.uniform(size=count) ** (1.0 / len(keep))
    points = np.tile(center, (count, 1))
    points[:, keep] += math.sqrt(rho) * (directions * radii[:, None]) @ L.T
    return points


def _simulate_region(region: RegionOfAttraction, x0, t_final: float):
    """Run the region's LQR on the hybrid plant from ``x0``: (stayed on its hoop, x at the end)."""
    if region.hoop is Hoop.INNER:
        trajectory, summary = run_balance(region.params, x0=x0, t_final=t_final,
                                          **region.lqr_options)
        return summary["stayed_on_inner"], trajectory.state[-1, :4]
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import MatrixGain
    from ...hybrid import simulate_hybrid
    from ..model.plant import HoopPlant, Mode

    options = region.lqr_options
    lqr = StationaryLqr(design_stationary_lqr(region.params, Hoop.OUTER, region.x_eq[2],
                                              options.get("Q"), options.get("R")),
                        u_max=region.u_max)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("hoop", HoopPlant(region.params))
    rolling = builder.AddNamedSystem("rolling_state", MatrixGain(np.eye(4, 8)))
    builder.AddNamedSystem("hold_controller", lqr)
    builder.Connect(plant.GetOutputPort("state"), rolling.get_input_port(0))
    builder.Connect(rolling.get_output_port(0), lqr.GetInputPort("state"))
    builder.Connect(lqr.GetOutputPort("hoop_acceleration"), plant.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, Mode.OUTER)
    # The ideal loops' integrator; only the jumps and the end state are needed.
    settings = dict(IDEAL_SIMULATION, record="events")
    trajectory = simulate_hybrid(diagram, plant, t_final, context=context, **settings)
    return bool(np.all(trajectory.mode == Mode.OUTER)), trajectory.state[-1, :4]


def validate_region(region: RegionOfAttraction, *, inside: int = 20, boundary: int = 20,
                    grid: int = 40, spread: float = 2.0, t_final: float = 3.0,
                    tolerance: float = 1e-2, seed: int = 0) -> dict:
    """Simulate the hybrid plant from samples inside, on and beyond the certified set.

    A run converged when the ball never left its hoop and ``V(x(t_final)) <= tolerance rho``.
    The "slice" samples are uniform in the (psi, psi_dot) plane at theta_dot = 0 inside the
    certified ellipse's section scaled by ``spread`` (V <= spread^2 rho); their converged ones
    estimate the true region there, and ``coverage`` is the fraction of those that the
    certificate contains.

    Parameters
    ----------
    region : RegionOfAttraction
    inside, boundary, grid : int
        Sample counts: in the volume, on the surface V = rho, in the scaled slice.
    spread : float
        Scale of the slice's sampled ellipse over the certified one (> 1).
    t_final : float
        Length of each run, s.
    tolerance : float
        Convergence level, as a fraction of rho.
    seed : int

    Returns
    -------
    dict
        ``samples``: list of {x0, kind ("inside", "boundary", "slice"), in_region, converged,
        V0}; ``counts``: per kind, total and converged; ``slice_converged``,
        ``slice_converged_in_region`` and ``coverage``.
    """
    for name, value in (("inside", inside), ("boundary", boundary), ("grid", grid)):
        check_integer(name, value, minimum=0)
    spread = check_positive("spread", spread)
    if spread <= 1.0:
        raise ValueError(f"spread must be > 1 (the samples reach beyond the region), got {spread!r}")
    t_final = check_positive("t_final", t_final)
    tolerance = check_positive("tolerance", tolerance)
    if not region.certified:
        raise ValueError(f"region {region.name!r} is not certified (rho = {region.rho}): "
                         "nothing to validate")
    rng = np.random.default_rng(check_integer("seed", seed))
    kinds = {
        "inside": sample_ellipsoid(region.x_eq, region.S, region.rho, inside, rng, free=(0,)),
        "boundary": sample_ellipsoid(region.x_eq, region.S, region.rho, boundary, rng,
                                     boundary=True, free=(0,)),
    }
    # The slice theta_dot = 0: uniform in the ellipse V <= spread^2 rho of (psi, psi_dot).
    kinds["slice"] = sample_ellipsoid(region.x_eq, region.S, spread**2 * region.rho, grid, rng,
                                      free=(0, 1))
    samples, counts = [], {}
    for kind, states in kinds.items():
        converged = 0
        for x0 in states:
            stayed, x_end = _simulate_region(region, x0, t_final)
            ok = bool(stayed and region.value(x_end) <= tolerance * region.rho)
            converged += ok
            samples.append({"x0": x0, "kind": kind, "in_region": region.contains(x0),
                            "converged": ok, "V0": region.value(x0)})
        counts[kind] = {"total": len(states), "converged": converged}
    in_slice = [s for s in samples if s["kind"] == "slice" and s["converged"]]
    covered = sum(s["in_region"] for s in in_slice)
    return {"samples": samples, "counts": counts, "slice_converged": len(in_slice),
            "slice_converged_in_region": covered,
            "coverage": covered / len(in_slice) if in_slice else float("nan"),
            "t_final": t_final, "tolerance": tolerance, "seed": seed}


@dataclasses.dataclass
class Funnel:
    """A time-varying region ``{x : (x - x*(t))' S(t) (x - x*(t)) <= rho(t)}``, 0 <= t <= Tf.

    Parameters
    ----------
    plan : PlannedTrajectory
    design : TvlqrDesign
        The TVLQR whose Riccati solution is S(t).
    times : ndarray
        The grid rho(t) is tabulated on (linear in between).
    levels : ndarray
        rho at ``times``.
    rho0 : float
        The accepted level at t = 0.
    method : str
    confidence : dict
        ``samples`` (boundary runs at rho0, all completed), ``level`` (0.95) and
        ``failure_fraction_bound``: with that confidence, at most this fraction of the t = 0
        boundary fails (one-sided bound for zero failures in ``samples`` runs).
    search : list of dict
        Every level tried: ``rho0``, ``completed`` and ``total`` runs.
    runs : list of ndarray
        (t, psi) of the accepted level's runs over [0, Tf] (for the picture).
    """

    plan: object
    design: object
    times: np.ndarray
    levels: np.ndarray
    rho0: float
    method: str
    confidence: dict
    search: list
    runs: list = dataclasses.field(default_factory=list, repr=False)

    def S(self, t: float) -> np.ndarray:
        """The Riccati solution S(t), (4, 4)."""
        return self.design.S.value(self._clip(t))

    def rho(self, t: float) -> float:
        """The level rho(t)."""
        return float(np.interp(self._clip(t), self.times, self.levels))

    def x_nominal(self, t: float) -> np.ndarray:
        """The plan's state x*(t), (4,)."""
        return self.plan.x_traj.value(self._clip(t)).ravel()

    def value(self, t: float, x) -> float:
        """V(t, x) = (x - x*(t))' S(t) (x - x*(t))."""
        dx = check_finite_vector("x", x, 4) - self.x_nominal(t)
        return float(dx @ self.S(t) @ dx)

    def contains(self, t: float, x) -> bool:
        """True if V(t, x) <= rho(t)."""
        return self.value(t, x) <= self.rho(t)

    def psi_band(self, t: float) -> tuple:
        """(lower, upper) psi of the funnel's section at t (its projection on psi)."""
        half = math.sqrt(self.rho(t) * np.linalg.inv(self.S(t))[2, 2])
        psi = self.x_nominal(t)[2]
        return psi - half, psi + half

    def _clip(self, t) -> float:
        return float(min(max(float(t), 0.0), self.plan.Tf))

    def to_dict(self) -> dict:
        """The funnel as plain data (for ``roa.json``)."""
        return {"method": self.method, "rho0": self.rho0, "times": self.times,
                "levels": self.levels, "S0": self.S(0.0), "x_nominal0": self.x_nominal(0.0),
                "Tf": self.plan.Tf, "confidence": self.confidence, "search": self.search}


def _loop_runs(plan, design, states, grid):
    """run_loop from each state: (completed flags, V(t, x(t)) on ``grid`` per run, (t, psi))."""
    completed, values, traces = [], [], []
    S = [design.S.value(t) for t in grid]
    nominal = [plan.x_traj.value(t).ravel() for t in grid]
    for x0 in states:
        trajectory, summary = run_loop(plan, x0=x0, design=design)
        completed.append(bool(summary["completed_loop"]))
        x = np.column_stack([np.interp(grid, trajectory.t, trajectory.state[:, i])
                             for i in range(4)])
        values.append([(xi - ni) @ Si @ (xi - ni) for xi, ni, Si in zip(x, nominal, S)])
        traces.append(np.column_stack([grid, x[:, 2]]))
    return completed, np.array(values), traces


def loop_funnel(plan, design=None, *, samples: int = 8, iterations: int = 6,
                rho_start: float = 1.0, grid: int = 61, seed: int = 0) -> Funnel:
    """A funnel around Task 1's TVLQR by sampling-based falsification on the hybrid plant.

    Boundary states of ``{V(0, x) <= rho0}`` are simulated with `run_loop` (TVLQR, then the hold
    LQR). rho0 grows by 4x from ``rho_start`` while every sample completes the loop, then is
    bisected (geometrically) between the last success and the first failure; the largest
    all-success level is kept. rho(t) = max(rho0, max_i V(t, x_i(t))) over that level's runs, on
    a grid over [0, Tf] (rho(0) = rho0): where the runs contract, the level is kept at rho0
    rather than shrunk to the few sampled trajectories.

    Parameters
    ----------
    plan : PlannedTrajectory
        A Task-1 loop plan.
    design : TvlqrDesign, optional
        `design_loop_tvlqr(plan)` by default.
    samples : int
        Boundary runs per level tried (>= 1).
    iterations : int
        Levels tried (>= 1).
    rho_start : float
    grid : int
        Points of rho(t)'s grid (>= 2).
    seed : int

    Returns
    -------
    Funnel
    """
    samples = check_integer("samples", samples, minimum=1)
    iterations = check_integer("iterations", iterations, minimum=1)
    rho_start = check_positive("rho_start", rho_start)
    grid = np.linspace(0.0, plan.Tf, check_integer("grid", grid, minimum=2))
    design = design_loop_tvlqr(plan) if design is None else design
    rng = np.random.default_rng(check_integer("seed", seed))
    x_start, S0 = plan.x_traj.value(0.0).ravel(), design.S.value(0.0)
    good, bad, best, search = 0.0, math.inf, None, []
    level = rho_start
    for _ in range(iterations):
        states = sample_ellipsoid(x_start, S0, level, samples, rng, boundary=True)
        completed, values, traces = _loop_runs(plan, design, states, grid)
        search.append({"rho0": level, "completed": int(sum(completed)), "total": samples})
        if all(completed):
            good, best = level, (values, traces)
        else:
            bad = level
        level = level * 4.0 if math.isinf(bad) else math.sqrt(good * bad) if good else bad / 4.0
    if best is None:
        raise ValueError(f"no level from rho_start={rho_start} down to {level * 4.0:.3g} had all "
                         f"{samples} boundary runs complete the loop; lower rho_start")
    values, traces = best
    levels = np.maximum(values.max(axis=0), good)
    levels[0] = good
    bound = 1.0 - 0.05 ** (1.0 / samples)
    return Funnel(plan=plan, design=design, times=grid, levels=levels, rho0=good,
                  method="sampling-based falsification (boundary runs on the hybrid plant)",
                  confidence={"samples": samples, "level": 0.95,
                              "failure_fraction_bound": bound},
                  search=search, runs=traces)
