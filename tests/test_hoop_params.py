"""HoopParams' gravity-coefficient overrides c_o / c_i, the rig's identified set, and that every
user of the rolling model sees an override."""

import dataclasses
import math

import numpy as np
import pytest

from drake_hoop.hoop import Hoop, HoopParams, rolling_coefficients
from drake_hoop.hoop.model.dynamics import RollingBall, rolling_derivatives
from drake_hoop.hoop.model.plant import HoopPlant, Mode


@pytest.mark.parametrize("field", ["c_o", "c_i"])
@pytest.mark.parametrize("value, rule", [
    ("0.03", "number"), (True, "number"), (False, "number"), (b"1", "number"), ([0.03], "number"),
    (float("nan"), "finite"), (float("inf"), "finite"), (0.0, "> 0"), (-0.02, "> 0"),
])
def test_overrides_are_validated_like_the_other_fields(field, value, rule):
    with pytest.raises(ValueError) as err:
        HoopParams(**{field: value})
    assert rule in str(err.value) and field in str(err.value) and repr(value) in str(err.value)


@pytest.mark.parametrize("field", ["Ro", "Ri", "Rb", "I", "m", "b", "g"])
@pytest.mark.parametrize("value", ["0.01", True])
def test_strings_and_bools_are_not_numbers_for_any_field(field, value):
    with pytest.raises(ValueError, match=f"HoopParams.{field} must be a number"):
        HoopParams(**{field: value})


@pytest.mark.parametrize("hoop, field, rho", [
    (Hoop.OUTER, "c_o", lambda p: p.Ro - p.Rb), (Hoop.INNER, "c_i", lambda p: p.Ri + p.Rb)])
def test_rolling_coefficients_use_the_override_and_only_it(hoop, field, rho):
    base = HoopParams()
    # None keeps (8c) / (12c): m g (R -+ Rb).
    assert rolling_coefficients(base, hoop).c == pytest.approx(base.m * base.g * rho(base))
    override = base.replace(**{field: 0.0123})
    new, old = rolling_coefficients(override, hoop), rolling_coefficients(base, hoop)
    assert new.c == 0.0123
    for name in ("a", "b", "d", "e", "rho", "k", "side", "g", "I", "m", "Rb"):
        assert getattr(new, name) == getattr(old, name)
    other = Hoop.INNER if hoop is Hoop.OUTER else Hoop.OUTER
    assert rolling_coefficients(override, other) == rolling_coefficients(base, other)


def test_overrides_default_to_none_and_survive_replace():
    p = HoopParams()
    assert p.c_o is None and p.c_i is None
    q = p.replace(c_o=0.03).replace(Ro=0.1)
    assert q.c_o == 0.03 and q.Ro == 0.1
    assert q.replace(c_o=None).c_o is None
    assert isinstance(HoopParams(c_o=3).c_o, float)  # ints are numbers, stored as float


def test_identified_is_the_rig_and_table_1_stays_the_default():
    rig = HoopParams.identified()
    assert (rig.Rb, rig.Ro, rig.Ri, rig.b, rig.c_o, rig.c_i) == (7.691e-3, 95.846e-3, 43.846e-3,
                                                                 1.3954e-6, 0.0298, None)
    assert (rig.I, rig.m, rig.g) == (HoopParams().I, HoopParams().m, HoopParams().g)
    # The identified coefficient is 7.75 % over m g (Ro - Rb) of Table 1's geometry.
    table = HoopParams()
    assert rig.c_o / (table.m * table.g * (table.Ro - table.Rb)) == pytest.approx(1.0775, abs=5e-4)
    assert rolling_coefficients(rig, Hoop.OUTER).c == 0.0298
    assert HoopParams() == HoopParams(Ro=0.0958, Ri=0.0438, Rb=0.0077, I=1.28e-6, m=0.032,
                                      b=1.4e-6, g=9.81)


@pytest.mark.parametrize("hoop", list(Hoop))
def test_the_override_reaches_the_plant_and_the_autodiff_model(hoop):
    """The hybrid plant's and RollingBall's derivatives at psi = 1 rad change by exactly
    (c_new - c_old) sin(psi) / a: both take c from rolling_coefficients."""
    base = HoopParams()
    field = "c_o" if hoop is Hoop.OUTER else "c_i"
    new = base.replace(**{field: 0.05})
    x, u = np.array([0.0, 0.3, 1.0, -0.2]), 2.0
    old_c, new_c = rolling_coefficients(base, hoop), rolling_coefficients(new, hoop)
    expected = -(new_c.c - old_c.c) * math.sin(1.0) / old_c.a
    got = rolling_derivatives(x, u, new_c)[3] - rolling_derivatives(x, u, old_c)[3]
    assert got == pytest.approx(expected, rel=1e-12)

    def plant_psi_ddot(params):
        plant = HoopPlant(params)
        context = plant.CreateDefaultContext()
        plant.set_initial_state(context, x, Mode.OUTER if hoop is Hoop.OUTER else Mode.INNER)
        plant.get_input_port(0).FixValue(context, [u])
        return plant.EvalTimeDerivatives(context).CopyToVector()[3]

    assert plant_psi_ddot(new) - plant_psi_ddot(base) == pytest.approx(expected, rel=1e-9)

    def ball_psi_ddot(params):
        ball = RollingBall(params, hoop)
        context = ball.CreateDefaultContext()
        context.SetContinuousState(x)
        ball.get_input_port(0).FixValue(context, [u])
        return ball.EvalTimeDerivatives(context).CopyToVector()[3]

    assert ball_psi_ddot(new) - ball_psi_ddot(base) == pytest.approx(expected, rel=1e-9)


def test_the_override_reaches_the_ekf_model():
    from drake_hoop.hoop.rig.estimation import DelayCompensatedEKF

    params = HoopParams(c_o=0.05)
    ekf = DelayCompensatedEKF(params)
    assert ekf.coeffs[Mode.OUTER].c == 0.05
    assert ekf.coeffs[Mode.INNER].c == rolling_coefficients(params, Hoop.INNER).c


def test_fields_are_the_documented_ones():
    names = [f.name for f in dataclasses.fields(HoopParams)]
    assert names == ["Ro", "Ri", "Rb", "I", "m", "b", "g", "c_o", "c_i", "spin"]
