"""What a campaign is: its kind, its sweep points and the inputs of each trial.

A campaign is `CampaignSettings`; trial ``i`` runs at sweep point ``i % P`` (P points) as
replicate ``i // P``, so a campaign cut short has every point about equally far along, and a
longer campaign (more ``trials``) keeps every trial of a shorter one. A trial's random draws come
from ``numpy.random.SeedSequence((seed, replicate))``: the same replicate sees the same draws at
every point of a sweep (common random numbers: a difference between two latencies is not the
noise of different draws).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from ..checks import (check_bool, check_choice, check_integer, check_positive,
                      check_probability)

__all__ = [
    "KINDS",
    "TASK_NAMES",
    "LAYERS",
    "MAX_TRIALS",
    "CampaignSettings",
    "trial_seed",
]

#: Campaign kinds: the rig's Monte Carlo, success against camera latency (compensation on and off),
#: success against parameter spread, the juggler's tracking against reference period.
KINDS = ("robustness", "latency", "spread", "juggle")

#: Hoop tasks the rig campaigns run.
TASK_NAMES = ("task1", "task2")

#: Juggler layers.
LAYERS = ("ideal", "hardware")
#: The models a rig campaign plans with (`CampaignSettings.model`).
MODELS = ("table1", "identified")

#: Upper bound on the trials of one campaign (every point of the sweep together).
MAX_TRIALS = 100_000

#: Bounds of the sweep values: latency in control periods, relative parameter spread, juggler
#: reference period (s) and juggler periods simulated.
MAX_LATENCY_PERIODS = 25
MAX_SPREAD = 0.5
PERIOD_RANGE = (0.1, 2.0)
MAX_JUGGLE_PERIODS = 100


def _tuple_of(name, values, check):
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ValueError(f"{name} must be a list of values, got {values!r}")
    out = tuple(check(f"{name}[{k}]", v) for k, v in enumerate(values))
    if not out:
        raise ValueError(f"{name} must hold at least one value, got {values!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} must not repeat a value, got {list(values)!r}")
    return out


def _latency(name, value):
    return check_integer(name, value, minimum=0, maximum=MAX_LATENCY_PERIODS)


def _spread(name, value):
    value = check_positive(name, value, allow_zero=True)
    if value > MAX_SPREAD:
        raise ValueError(f"{name} must be in [0, {MAX_SPREAD}], got {value!r}")
    return value


def _period(name, value):
    value = check_positive(name, value)
    if not PERIOD_RANGE[0] <= value <= PERIOD_RANGE[1]:
        raise ValueError(f"{name} must be in [{PERIOD_RANGE[0]}, {PERIOD_RANGE[1]}] s, "
                         f"got {value!r}")
    return value


def _rig_settings(hardware) -> dict:
    """``hardware`` if it is a dict of valid `RigConfig` settings (names and values), else
    `ValueError`."""
    from ..hoop.rig.config import RigConfig

    if not isinstance(hardware, dict):
        raise ValueError(f"hardware must be a dict of RigConfig settings, got {hardware!r}")
    names = {f.name for f in dataclasses.fields(RigConfig)}
    unknown = sorted(str(k) for k in hardware if k not in names)
    if unknown:
        raise ValueError(f"hardware has no RigConfig setting {', '.join(unknown)}; the settings "
                         f"are {', '.join(sorted(names))}")
    RigConfig(**hardware)  # its own rules: a NaN, a string, a value out of range
    return dict(hardware)


def _periods_of_the_juggler(periods) -> None:
    """Refuse a reference period above the juggler's longest (the apex above the rod)."""
    from ..juggler.reference import longest_period

    longest = longest_period()
    for k, period in enumerate(periods):
        if period > longest:
            raise ValueError(f"periods[{k}] = {period!r} s is above the juggler's longest "
                             f"reference period ({longest:.3f} s: the apex reaches the rod's top)")


def trial_seed(seed: int, replicate: int) -> np.random.SeedSequence:
    """The seed sequence of replicate ``replicate`` of a campaign with seed ``seed``.

    Parameters
    ----------
    seed : int
        The campaign's seed.
    replicate : int
        The replicate's index (the trial index divided by the number of sweep points).
    """
    return np.random.SeedSequence((int(seed), int(replicate)))


@dataclasses.dataclass(frozen=True)
class CampaignSettings:
    """Every setting a campaign's table depends on.

    Parameters
    ----------
    kind : {"robustness", "latency", "spread", "juggle"}
        robustness: the hoop task through the rig loop with the robustness perturbation (camera
        seed, dropped frames, I, b and Rb off by up to ``mismatch``); latency: the same at each
        of ``latencies`` with the EKF's delay compensation on and off; spread: the same with the
        parameter error up to each of ``spreads``; juggle: the juggler at each reference period
        of ``periods``, its noise seed drawn per replicate.
    trials : int
        Trials at each point of the sweep (>= 1; all points together at most `MAX_TRIALS`).
    seed : int
        Seed of the campaign (>= 0).
    task : {"task1", "task2"}
        The hoop task (rig kinds).
    latency_periods : int
        Camera latency in control periods (robustness, spread).
    compensate_delay : bool
        The EKF's delay compensation (robustness, spread).
    latencies : tuple of int
        Latencies swept, control periods (latency).
    mismatch : float
        Largest relative error of I, b and Rb (robustness, latency).
    spreads : tuple of float
        Largest relative errors swept (spread).
    dropout_probability : float
        Probability of a dropped camera frame (rig kinds).
    hardware : dict
        Other `RigConfig` settings of the rig (e.g. ``{"pixel_noise": 2.0}``).
    periods : tuple of float
        Juggler reference periods T_r swept, s (juggle).
    juggle_periods : int
        Periods simulated after the first impact (juggle).
    layer : {"ideal", "hardware"}
        The juggler's loop (juggle; the seed acts on the hardware layer only).
    model : {"table1", "identified"}
        The model the rig kinds plan, design and estimate with: Table 1 (`HoopParams()`) or the
        identified rig (`HoopParams.identified`).
    model_spin : {"paper", "physical"}
        That model's spin model (`HoopParams.with_spin`).
    calibration : float
        Spread of the camera's homography error drawn per trial (`draw_perturbation`'s
        ``calibration``; 0, none drawn).

    ``model``, ``model_spin`` and ``calibration`` appear in `describe` only when not their
    defaults, so the tables of campaigns without them keep their identity.
    """

    kind: str = "robustness"
    trials: int = 100
    seed: int = 0
    task: str = "task1"
    latency_periods: int = 2
    compensate_delay: bool = True
    latencies: tuple = (0, 1, 2, 3, 4, 5, 6)
    mismatch: float = 0.05
    spreads: tuple = (0.0, 0.05, 0.1, 0.2)
    dropout_probability: float = 0.05
    hardware: dict = dataclasses.field(default_factory=dict)
    periods: tuple = (0.2, 0.3, 0.4)
    juggle_periods: int = 10
    layer: str = "hardware"
    model: str = "table1"
    model_spin: str = "paper"
    calibration: float = 0.0

    def __post_init__(self):
        check_choice("kind", self.kind, KINDS)
        check_choice("task", self.task, TASK_NAMES)
        check_choice("layer", self.layer, LAYERS)
        check_choice("model", self.model, MODELS)
        check_choice("model_spin", self.model_spin, ("paper", "physical"))
        check_integer("trials", self.trials, minimum=1, maximum=MAX_TRIALS)
        check_integer("seed", self.seed)
        _latency("latency_periods", self.latency_periods)
        check_bool("compensate_delay", self.compensate_delay)
        check_integer("juggle_periods", self.juggle_periods, minimum=1, maximum=MAX_JUGGLE_PERIODS)
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("trials", int(self.trials))
        set_("seed", int(self.seed))
        set_("compensate_delay", bool(self.compensate_delay))
        set_("mismatch", _spread("mismatch", self.mismatch))
        set_("dropout_probability", check_probability("dropout_probability",
                                                      self.dropout_probability))
        set_("latencies", _tuple_of("latencies", self.latencies, _latency))
        set_("spreads", _tuple_of("spreads", self.spreads, _spread))
        set_("periods", _tuple_of("periods", self.periods, _period))
        set_("calibration", check_positive("calibration", self.calibration, allow_zero=True))
        set_("hardware", _rig_settings(self.hardware))
        if self.kind == "juggle":
            _periods_of_the_juggler(self.periods)
        total = self.trials * len(self.points())
        if total > MAX_TRIALS:
            raise ValueError(f"trials must give at most {MAX_TRIALS} trials in all, got "
                             f"{self.trials} at each of {len(self.points())} points = {total}")

    def replace(self, **changes) -> "CampaignSettings":
        """A copy with some settings changed."""
        return dataclasses.replace(self, **changes)

    @property
    def rig(self) -> bool:
        """Whether the trials run the hoop rig (every kind but juggle)."""
        return self.kind != "juggle"

    @property
    def total_trials(self) -> int:
        """Trials of the campaign, every point together."""
        return self.trials * len(self.points())

    def points(self) -> list:
        """The sweep's points, each a dict of the inputs that set it (the groups of the report)."""
        if self.kind == "robustness":
            return [{"task": self.task}]
        if self.kind == "latency":
            return [{"latency_periods": L, "compensate_delay": c}
                    for c in (True, False) for L in self.latencies]
        if self.kind == "spread":
            return [{"spread": s} for s in self.spreads]
        return [{"period": p} for p in self.periods]

    def point_of(self, index: int) -> tuple:
        """(point number, replicate) of trial ``index``."""
        index = check_integer("trial", index, maximum=self.total_trials - 1)
        count = len(self.points())
        return index % count, index // count

    def describe(self) -> dict:
        """The settings as JSON-ready values, only those the kind uses."""
        common = ["kind", "trials", "seed"]
        used = {"robustness": ["task", "latency_periods", "compensate_delay", "mismatch",
                               "dropout_probability", "hardware"],
                "latency": ["task", "latencies", "mismatch", "dropout_probability", "hardware"],
                "spread": ["task", "latency_periods", "compensate_delay", "spreads",
                           "dropout_probability", "hardware"],
                "juggle": ["periods", "juggle_periods", "layer"]}[self.kind]
        out = {}
        for name in common + used:
            value = getattr(self, name)
            out[name] = list(value) if isinstance(value, tuple) else value
        if self.rig:
            for name, default in (("model", "table1"), ("model_spin", "paper"),
                                  ("calibration", 0.0)):
                if getattr(self, name) != default:
                    out[name] = getattr(self, name)
        return out

    def model_params(self):
        """The `HoopParams` the rig kinds plan with (``model`` under ``model_spin``)."""
        from ..hoop.model.params import HoopParams

        params = HoopParams.identified() if self.model == "identified" else HoopParams()
        return params.with_spin(self.model_spin)

    def identity(self) -> dict:
        """What a table's rows depend on: `describe` without ``trials`` (a longer campaign
        extends a shorter one)."""
        out = self.describe()
        del out["trials"]
        return out

    def token(self) -> str:
        """A short hash of `identity` (names the campaign's Dask tasks)."""
        text = json.dumps(self.identity(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def from_description(cls, description: dict) -> "CampaignSettings":
        """The settings back from `describe`'s dict (e.g. from ``campaign.json``)."""
        if not isinstance(description, dict):
            raise ValueError(f"campaign settings must be a dict, got {description!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(description) - names)
        if unknown:
            raise ValueError(f"unknown campaign settings {unknown}; allowed: {sorted(names)}")
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in description.items()}
        return cls(**values)
