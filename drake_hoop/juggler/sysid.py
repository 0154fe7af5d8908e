"""System identification of a_fu, a_fd and e (section IV-A, Table I) from simulated motion capture.

The data are made with `JugglerPlant` (the piston held at rest by a stiff PD, as in the paper's
experiments), sampled at 200 Hz from the exact flight between the recorded jumps, with Gaussian noise.
Each flight is split at its apex into a rising and a falling arc; a second-order least-squares fit to
each arc gives the total acceleration, hence a_fu or a_fd (``x'' = -gamma + a_f``). The restitution of
each impact follows from (18) with the fitted velocities just before and after it, where each fit
crosses the (stationary) piston.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from ..hybrid import simulate_hybrid
from ..checks import check_instance_or_default, check_integer, check_positive
from .ballistics import flight_state
from .hardware import PistonActuator
from .params import JugglerParams
from .plant import JugglerMode, JugglerPlant

__all__ = ["MocapData", "simulate_mocap", "Arc", "fit_arcs", "SysIdResult", "identify",
           "table_rows", "format_table"]


@dataclasses.dataclass
class MocapData:
    """Simulated motion-capture recordings, one per drop.

    Parameters
    ----------
    drops : list of (t, height) arrays
        Sample times (s) and noisy ball heights (m) of each drop.
    params : JugglerParams
        The truth the data were made with.
    rate : float
        Sample rate, Hz.
    noise : float
        Height noise standard deviation, m.
    piston_height : float
        Where the piston is held, m.
    """

    drops: list
    params: JugglerParams
    rate: float
    noise: float
    piston_height: float


#: Longest recording per drop, s, and most samples per drop `simulate_mocap` makes.
MAX_DURATION = 60.0
MAX_SAMPLES = 1e6


def _drop_trajectory(params, height, t_final):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", JugglerPlant(params))
    hold = builder.AddNamedSystem("hold", ConstantVectorSource([0.0]))
    actuator = builder.AddNamedSystem("actuator", PistonActuator(params, omega=200.0, zeta=1.0))
    builder.Connect(hold.get_output_port(), actuator.GetInputPort("command"))
    builder.Connect(plant.GetOutputPort("state"), actuator.GetInputPort("plant_state"))
    builder.Connect(actuator.GetOutputPort("force"), plant.GetInputPort("force"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [height, 0.0, 0.0, 0.0])
    return simulate_hybrid(diagram, plant, t_final, context=context, accuracy=1e-6, max_step=5e-3)


def _exact_heights(traj, times, params):
    """Ball heights at ``times`` from the exact flight after the latest recorded sample."""
    out = np.empty(len(times))
    k = 0
    n = len(traj.t)
    for i, t in enumerate(times):
        while k + 1 < n and traj.t[k + 1] <= t:
            k += 1
        x11, x12 = traj.state[k, 0], traj.state[k, 1]
        if traj.mode[k] == JugglerMode.RESTING:
            out[i] = traj.state[k, 2]
        else:
            out[i] = flight_state(x11, x12, t - traj.t[k], params.g_u, params.g_d)[0]
    return out


def simulate_mocap(params: JugglerParams | None = None, *,
                   drop_heights=(0.55, 0.5, 0.45, 0.4, 0.35, 0.3),
                   rate: float = 200.0, noise: float = 1e-4, duration: float = 1.6,
                   seed: int = 0) -> MocapData:
    """Drop the ball on the held piston from each height and record it like the paper's Vicon.

    Parameters
    ----------
    params : JugglerParams
        The truth (Table I by default).
    drop_heights : sequence of float
        Release heights, m (above the stroke, on the rod).
    rate : float
        Sample rate, Hz (200).
    noise : float
        Height noise standard deviation, m.
    duration : float
        Recording length per drop, s (<= `MAX_DURATION`; at most `MAX_SAMPLES` samples a drop).
    seed : int
        >= 0.
    """
    params = check_instance_or_default("params", params, JugglerParams)
    rate = check_positive("rate", rate)
    noise = check_positive("noise", noise, allow_zero=True)
    duration = check_positive("duration", duration)
    if duration > MAX_DURATION:
        raise ValueError(f"duration must be <= {MAX_DURATION:g} s (the ball is at rest long "
                         f"before), got {duration!r}")
    if rate * duration > MAX_SAMPLES:
        raise ValueError(f"rate * duration must be <= {MAX_SAMPLES:g} samples per drop, got "
                         f"rate = {rate!r} Hz over {duration!r} s")
    seed = check_integer("seed", seed)
    try:
        heights = [float(h) for h in drop_heights]
    except (TypeError, ValueError):
        raise ValueError(f"drop_heights must be a sequence of heights in m, got "
                         f"{drop_heights!r}") from None
    if not heights:
        raise ValueError("drop_heights must not be empty")
    for h in heights:
        if not params.x21_max < h <= params.x11_max:
            raise ValueError(f"drop height {h!r} m must be in ({params.x21_max}, {params.x11_max}]")
    rng = np.random.default_rng(seed)
    drops = []
    for h in heights:
        traj = _drop_trajectory(params, h, duration)
        times = np.arange(0.0, duration, 1.0 / rate)
        heights_true = _exact_heights(traj, times, params)
        drops.append((times, heights_true + noise * rng.standard_normal(len(times))))
    return MocapData(drops, params, rate, noise, 0.0)


@dataclasses.dataclass
class Arc:
    """A least-squares parabola ``h = c0 + c1 (t - t_mid) + c2 (t - t_mid)^2`` fitted to one arc.

    Parameters
    ----------
    rising : bool
    t, h : ndarray
        The samples fitted.
    coeffs : ndarray
        (c0, c1, c2).
    t_mid : float
        Centre of the time axis of the fit, s.
    normalised_residual : float
        ``||h - fit|| / ||h - mean(h)||``.
    drop, flight : int
        Which recording and which flight in it.
    """

    rising: bool
    t: np.ndarray
    h: np.ndarray
    coeffs: np.ndarray
    t_mid: float
    normalised_residual: float
    drop: int
    flight: int

    @property
    def acceleration(self) -> float:
        """The fitted total acceleration ``2 c2``, m/s^2."""
        return 2.0 * self.coeffs[2]

    def friction(self, gamma: float) -> float:
        """a_fu (rising) or a_fd (falling): ``2 c2 + gamma``."""
        return self.acceleration + gamma

    def value(self, t):
        """The fit at ``t``."""
        s = np.asarray(t) - self.t_mid
        return self.coeffs[0] + s * (self.coeffs[1] + s * self.coeffs[2])

    def velocity(self, t):
        """The fit's derivative at ``t``."""
        return self.coeffs[1] + 2 * self.coeffs[2] * (np.asarray(t) - self.t_mid)

    def crossing(self, height: float) -> float:
        """The time the fit passes ``height``: its first root for a rising arc, last for a falling one."""
        c0, c1, c2 = self.coeffs
        disc = c1 * c1 - 4 * c2 * (c0 - height)
        if disc < 0 or c2 == 0:
            return math.nan
        roots = sorted(((-c1 - math.sqrt(disc)) / (2 * c2), (-c1 + math.sqrt(disc)) / (2 * c2)))
        return self.t_mid + (roots[0] if self.rising else roots[1])


def _fit(t, h, rising, drop, flight):
    t_mid = float(np.mean(t))
    s = t - t_mid
    A = np.vstack([np.ones_like(s), s, s * s]).T
    coeffs, *_ = np.linalg.lstsq(A, h, rcond=None)
    res = h - A @ coeffs
    spread = np.linalg.norm(h - h.mean())
    return Arc(rising, t, h, coeffs, t_mid, float(np.linalg.norm(res) / spread) if spread > 0 else math.nan,
               drop, flight)


def fit_arcs(data: MocapData, *, clearance: float = 0.01, min_samples: int = 8) -> list:
    """Split every flight at its apex and fit a parabola to each half.

    Samples closer than ``clearance`` (m) to the piston are left out (contact and ringing), and the two
    samples next to the apex (whose side of the friction switch is uncertain). Arcs with fewer than
    ``min_samples`` samples are dropped.

    Parameters
    ----------
    data : MocapData
        The recorded drops (time and ball height per drop) and the piston's height.
    clearance : float, optional
        Samples less than this above the piston are left out, m (>= 0; 0.01 by default).
    min_samples : int, optional
        The fewest samples an arc may have (>= 3, a parabola's coefficients; 8 by default).

    Returns
    -------
    list of Arc
        In time order per drop; a falling arc followed by the next flight's rising arc brackets one
        impact.
    """
    clearance = check_positive("clearance", clearance, allow_zero=True)
    min_samples = check_integer("min_samples", min_samples, minimum=3)  # a parabola has 3 coefficients
    arcs = []
    for d, (t, h) in enumerate(data.drops):
        above = h > data.piston_height + clearance
        # Flights are the runs of consecutive samples above the clearance.
        edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(int), [0]])))
        for f, (i0, i1) in enumerate(zip(edges[::2], edges[1::2])):
            tt, hh = t[i0:i1], h[i0:i1]
            if len(tt) < 2 * min_samples:
                continue
            k = int(np.argmax(hh))
            rise = slice(0, max(k - 1, 0))
            fall = slice(k + 2, len(tt))
            if f > 0 and k - 1 >= min_samples:  # the first run is the release: no rise
                arcs.append(_fit(tt[rise], hh[rise], True, d, f))
            if len(tt) - (k + 2) >= min_samples:
                arcs.append(_fit(tt[fall], hh[fall], False, d, f))
    return arcs


@dataclasses.dataclass
class SysIdResult:
    """Estimates of Table I with their spread.

    Parameters
    ----------
    a_fu, a_fd, e : dict
        ``mean``, ``std``, ``n``, ``standard_error`` (std / sqrt(n)) and ``normalised_residual``
        (the mean over the arcs used of ``||residual|| / ||h - mean h||``; for e, over both arcs).
    samples : dict of str to ndarray
        The per-arc (per-impact) values.
    truth : JugglerParams
        What the data were made with.
    """

    a_fu: dict
    a_fd: dict
    e: dict
    samples: dict
    truth: JugglerParams

    def within(self, name: str, n_standard_errors: float = 2.0) -> bool:
        """Whether the estimate of ``name`` is within that many standard errors of the truth."""
        est = getattr(self, name)
        return abs(est["mean"] - getattr(self.truth, name)) <= n_standard_errors * est["standard_error"]


def _summary(name, values, residuals):
    values = np.asarray(values, dtype=float)
    if values.size < 2:
        # One value has no spread: its std and standard error would be NaN.
        what = "arcs" if name != "e" else "bracketed impacts"
        raise ValueError(f"system identification of {name} needs at least 2 usable {what}, found "
                         f"{values.size}: record longer or from more or higher drops")
    std = float(values.std(ddof=1))
    return dict(mean=float(values.mean()), std=std, n=int(values.size),
                standard_error=std / math.sqrt(values.size),
                normalised_residual=float(np.mean(residuals)))


def identify(data: MocapData, assumed: JugglerParams | None = None, **fit_options) -> SysIdResult:
    """Estimate a_fu, a_fd (arc fits) and e ((18) at every bracketed impact).

    Parameters
    ----------
    data : MocapData
    assumed : JugglerParams, optional
        Supplies gamma and the mass ratio m_b/m_p of (18) (default: the data's truth; those are not
        identified here).
    **fit_options
        Passed to `fit_arcs`.

    Raises
    ------
    ValueError
        If fewer than 2 rising arcs, falling arcs or bracketed impacts are usable (no spread).
    """
    if not isinstance(data, MocapData):
        raise ValueError(f"data must be a MocapData (from simulate_mocap), got {type(data).__name__}")
    assumed = assumed if assumed is not None else data.params
    arcs = fit_arcs(data, **fit_options)
    rising = [a for a in arcs if a.rising]
    falling = [a for a in arcs if not a.rising]
    ratio = assumed.m_b / assumed.m_p
    e_values, e_res = [], []
    for before, after in zip(arcs[:-1], arcs[1:]):
        if before.rising or not after.rising or before.drop != after.drop:
            continue
        if after.flight != before.flight + 1:
            continue
        t_in = before.crossing(data.piston_height)
        t_out = after.crossing(data.piston_height)
        if not (math.isfinite(t_in) and math.isfinite(t_out)):
            continue
        v_in, v_out = float(before.velocity(t_in)), float(after.velocity(t_out))
        e_values.append((ratio * v_in - (1 + ratio) * v_out) / v_in)  # (18)
        e_res.append(0.5 * (before.normalised_residual + after.normalised_residual))
    return SysIdResult(
        a_fu=_summary("a_fu", [a.friction(assumed.gamma) for a in rising],
                      [a.normalised_residual for a in rising]),
        a_fd=_summary("a_fd", [a.friction(assumed.gamma) for a in falling],
                      [a.normalised_residual for a in falling]),
        e=_summary("e", e_values, e_res),
        samples=dict(a_fu=np.array([a.friction(assumed.gamma) for a in rising]),
                     a_fd=np.array([a.friction(assumed.gamma) for a in falling]),
                     e=np.array(e_values)),
        truth=data.params,
    )


def table_rows(result: SysIdResult) -> list:
    """Table I analogue as a list of dicts (one per parameter) for JSON."""
    rows = []
    for name, unit in (("a_fu", "m/s^2"), ("a_fd", "m/s^2"), ("e", "")):
        est = getattr(result, name)
        rows.append(dict(parameter=name, unit=unit, truth=getattr(result.truth, name), **est,
                         within_2_standard_errors=result.within(name)))
    return rows


def format_table(result: SysIdResult) -> str:
    """Table I analogue as Markdown: average, std dev, normalised residual, plus truth and n."""
    names = ("a_fu", "a_fd", "e")
    head = "| | a_fu m/s^2 | a_fd m/s^2 | e |\n|---|---|---|---|\n"
    def row(label, key, fmt):
        return f"| {label} | " + " | ".join(fmt.format(getattr(result, n)[key]) for n in names) + " |\n"
    out = head + row("Average", "mean", "{:.3f}") + row("Std Dev", "std", "{:.3f}")
    out += row("Norm Res.", "normalised_residual", "{:.4f}") + row("n", "n", "{:d}")
    out += row("Std error", "standard_error", "{:.4f}")
    out += "| Truth | " + " | ".join(f"{getattr(result.truth, n):.3f}" for n in names) + " |\n"
    return out
