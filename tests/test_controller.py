"""Each equation of the controller against hand-derived values, finite differences and the
paper's numbers (docs/spec.md §3-7)."""

from __future__ import annotations

import math

import pytest

from controller_runtime.control.allocation import allocate_paper, allocate_vectored
from controller_runtime.control.bounds import finite_time_bound, lemma1_bound, lyapunov_bound, theorem3_bound
from controller_runtime.control.guidance import Guidance, GuidanceGains
from controller_runtime.control.notation import sgm, sig
from controller_runtime.control.references import REFERENCES
from controller_runtime.control.sliding_mode import FxTSMC, FxTSMCParams
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel
from controller_runtime.errors import ConfigError
from controller_runtime.scenario import parse_scenario


def make_reference(table: dict):
    """A reference from a [reference] table, decoded as a scenario file's is."""
    return parse_scenario({"reference": table}).build_reference()


def test_sig_is_the_real_odd_power():
    assert sig(-8.0, 1 / 3) == pytest.approx(-2.0)
    assert sig(4.0, 1.5) == pytest.approx(8.0)
    assert sig(-4.0, 1.5) == pytest.approx(-8.0)
    assert sig(0.0, 2 / 3) == 0.0


def test_guidance_hand_values():
    g = Guidance(GuidanceGains(k_x=16, l_x=8, k_y=64, l_y=32))
    # theta = 0: u_d = w_x, v_d = w_y, eqs. (4)-(7)
    g.update(0.5, -0.5, 0.0, 0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 0.1, 0.0, 0.0])
    assert g.u_d == pytest.approx(0.0 - 8 * math.tanh(16 * 0.5 / 8))
    assert g.v_d == pytest.approx(0.1 - 32 * math.tanh(64 * -0.5 / 32))
    # theta = pi/2 rotates the world velocity into the body frame
    g.update(0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0, [0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert g.u_d == pytest.approx(0.0, abs=1e-15)
    assert g.v_d == pytest.approx(-1.0)


def _arc(t: float, x0, y0, th0, u, v, r):
    """Exact pose after t with constant body velocity (u, v) and yaw rate r."""
    speed, beta = math.hypot(u, v), math.atan2(v, u)
    th = th0 + r * t
    x = x0 + speed / r * (math.sin(th + beta) - math.sin(th0 + beta))
    y = y0 - speed / r * (math.cos(th + beta) - math.cos(th0 + beta))
    return x, y, th


@pytest.mark.parametrize("kind", ["paper", "circle", "figure_eight"])
def test_guidance_derivatives_match_finite_differences(kind):
    ref = make_reference({"type": kind})
    g = Guidance(GuidanceGains(k_x=2.0, l_x=1.5, k_y=3.0, l_y=2.0))
    u, v, r = 0.4, -0.2, 0.7
    start = (0.3, -0.4, 0.5)
    buf = [0.0] * 6

    def desired(t: float) -> tuple[float, float]:
        x, y, th = _arc(t, *start, u, v, r)
        ref.sample(t, buf)
        g.update(x, y, th, u, v, r, buf)
        return g.u_d, g.v_d

    t, h = 1.3, 1e-5
    fd_u = (desired(t + h)[0] - desired(t - h)[0]) / (2 * h)
    fd_v = (desired(t + h)[1] - desired(t - h)[1]) / (2 * h)
    desired(t)
    assert g.ud_dot == pytest.approx(fd_u, rel=1e-6, abs=1e-8)
    assert g.vd_dot == pytest.approx(fd_v, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("kind", sorted(p.__struct_config__.tag for p in REFERENCES))
def test_reference_derivatives_match_finite_differences(kind):
    ref = make_reference({"type": kind})
    a, b, c = [0.0] * 6, [0.0] * 6, [0.0] * 6
    for t in (0.7, 3.1, 9.4):
        h = 1e-5
        ref.sample(t - h, a)
        ref.sample(t, b)
        ref.sample(t + h, c)
        for i in range(2):
            assert b[2 + i] == pytest.approx((c[i] - a[i]) / (2 * h), rel=1e-6, abs=1e-8)
            assert b[4 + i] == pytest.approx((c[2 + i] - a[2 + i]) / (2 * h), rel=1e-5, abs=1e-7)


def test_paper_reference_velocities_stay_within_a_tenth():
    ref = make_reference({"type": "paper"})
    buf = [0.0] * 6
    for k in range(1000):
        ref.sample(k * 0.01, buf)
        assert abs(buf[2]) <= 0.1 + 1e-15
        assert abs(buf[3]) <= 0.1 + 1e-15
    ref.sample(0.0, buf)
    assert buf[:2] == [0.0, 0.0]


@pytest.mark.parametrize("allocation", ["paper", "vectored"])
@pytest.mark.parametrize(("fx", "fy"), [(3.0, 1.0), (-3.0, 1.0), (-2.0, -4.0), (0.0, 2.0), (5.0, 0.0)])
def test_allocations_meet_17_and_18_exactly(allocation, fx, fy):
    thrust, delta = (allocate_paper if allocation == "paper" else allocate_vectored)(fx, fy, 0.8)
    assert 0.8 * thrust * math.cos(delta) == pytest.approx(fx, abs=1e-12)
    assert 0.8 * thrust * math.sin(delta) == pytest.approx(fy, abs=1e-12)
    if allocation == "paper":
        assert math.cos(delta) >= -1e-15
    else:
        assert thrust >= 0


def test_sigmoid_is_the_papers_form():
    for s in (-3.0, -0.2, 0.0, 0.5, 4.0):
        paper = 1.0 * (2 / (1 + math.exp(-1.0 * s)) - 1)
        assert sgm(s, 1.0, 1.0) == pytest.approx(paper, abs=1e-15)
    assert sgm(1e4, 1.0, 2.0) == 2.0


def test_equivalent_control_makes_the_surfaces_follow_the_reaching_law():
    """With the switching terms off, (T_eq, delta_eq) applied to eq. (3) gives dS/dt = -g(S)."""
    model = VehicleModel()
    params = FxTSMCParams(k_T=1e-300, k_delta=1e-300)  # switching terms negligible
    ctrl = FxTSMC(params, dt=1e-3, model=model)
    ctrl.i1, ctrl.i2 = 0.3, -0.2
    state = [0.2, -0.1, 0.4, 0.3, -0.15, 0.25]
    ref = [0.0] * 6
    make_reference({"type": "paper"}).sample(0.8, ref)
    thrust, delta, d = ctrl.step(0.8, state, ref)
    _x, _y, _th, u, v, r = state
    fx, fy = model.b_f * thrust * math.cos(delta), model.b_f * thrust * math.sin(delta)
    u_dot = (-model.d_us * math.copysign(1, u) - model.d_u * u + fx) / model.m + v * r  # eq. (3)
    v_dot = (-model.d_vs * math.copysign(1, v) - model.d_v * v + fy) / model.m - u * r
    g = ctrl.law.integrand
    s1_dot = u_dot - ctrl.guidance.ud_dot + g(d.e_u)  # d/dt of eq. (12)
    s2_dot = v_dot - ctrl.guidance.vd_dot + g(d.e_v)
    assert s1_dot == pytest.approx(-g(d.s1), rel=1e-9)
    assert s2_dot == pytest.approx(-g(d.s2), rel=1e-9)
    assert d.s1 == pytest.approx(d.e_u + 0.3)


def test_bounds_against_table_2():
    p = FxTSMCParams()
    assert lemma1_bound(p) == pytest.approx(2.0)
    assert theorem3_bound(p) == pytest.approx(4.0)
    d1, d2 = 5 / 4, 5 / 6
    assert lyapunov_bound(p) == pytest.approx(1 / (4 * 2**d1 * (d1 - 1)) + 1 / (2 * 2**d2 * (1 - d2)))
    assert finite_time_bound(2.0, 2, 3, 27.0) == pytest.approx(27 ** (1 / 3) / (2 * (1 / 3)))


def test_lemma1_bound_holds_for_the_scalar_reaching_law():
    """dz/dt = -g(z) integrated finely from far-apart z(0) settles inside T_max."""
    ctrl = FxTSMC()
    bound = lemma1_bound(ctrl.params)
    for z0 in (1e-2, 1.0, 1e2, 1e4):
        z, t, h = z0, 0.0, 1e-5
        while abs(z) > 1e-9 and t < 5:
            k1 = ctrl.law.reaching(z)
            k2 = ctrl.law.reaching(z - 0.5 * h * k1)
            z -= h * k2
            t += h
        assert t < bound, f"z0={z0}: {t} s"


@pytest.mark.parametrize(("values", "message"), [
    ({"m": 2, "n": 2}, "controller.m must be greater than n (m/n > 1), got m=2, n=2"),
    ({"m": 1, "n": 2}, "controller.m must be greater than n (m/n > 1), got m=1, n=2"),
    ({"p": 3, "q": 3}, "controller.p must be less than q (p/q < 1), got p=3, q=3"),
    ({"p": 1, "q": 3}, "controller.p/q must exceed 1/2 (docs/spec.md §4), got 1/3"),
    ({"alpha": 0.0}, "controller.alpha must be a number > 0, got 0.0"),
    ({"beta": -1.0}, "controller.beta must be a number > 0, got -1.0"),
    ({"k_T": 0.0}, "controller.k_T must be a number > 0, got 0.0"),
    ({"p": 2.5}, "controller.p must be an integer, got 2.5"),
    ({"p": 0}, "controller.p must be an integer >= 1, got 0"),
    ({"allocation": "magic"}, "controller.allocation must be one of heading, paper, vectored, got 'magic'"),
    ({"gain": 1.0}, "unknown key controller.gain"),
    ({"lam": math.nan}, "controller.lam must be a finite number, got nan"),
    ({"turn_thrust": math.inf}, "controller.turn_thrust must be a finite number, got inf"),
    ({"guidance": {"k_x": -1}}, "controller.guidance.k_x must be a number > 0, got -1"),
    ({"guidance": {"k_y": 0.0}}, "controller.guidance.k_y must be a number > 0, got 0.0"),
])
def test_invalid_parameters_are_refused_by_name(values, message):
    with pytest.raises(ConfigError) as err:
        parse_scenario({"controller": {"type": "fxtsmc", **values}})
    assert str(err.value) == message


@pytest.mark.parametrize(("table", "message"), [
    ({"actuator_mode": "vehicle", "limits": {"T_max": 0.0}}, "limits.T_max must be a number > 0, got 0.0"),
    ({"actuator_mode": "vehicle", "limits": {"delta_max": 2.0}}, "limits.delta_max must be <= pi/2 rad"),
    ({"actuator_mode": "vehicle", "limits": {"T_max": math.inf}}, "limits.T_max must be a finite number, got inf"),
    ({"vehicle": {"m": -1.0}}, "vehicle.m must be a number > 0, got -1.0"),
    ({"vehicle": {"d_us": -0.1}}, "vehicle.d_us must be a number >= 0, got -0.1"),
])
def test_bad_limits_and_vehicle_parameters_are_named(table, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_scenario(table)


def test_controller_is_deterministic_and_resettable():
    ctrl = FxTSMC()
    ref = [0.0] * 6
    make_reference({"type": "paper"}).sample(0.0, ref)
    state = [0.5, -0.5, 0.0, 0.0, 0.0, 0.0]
    first = [ctrl.step(k * 1e-3, state, ref)[:2] for k in range(5)]
    ctrl.reset()
    again = [ctrl.step(k * 1e-3, state, ref)[:2] for k in range(5)]
    assert first == again


def test_vehicle_limits_clip_and_hold_the_integrator():
    limits = ActuatorLimits(enabled=True, T_max=1.0, delta_max=0.3)
    ctrl = FxTSMC(FxTSMCParams(), dt=1e-3, limits=limits)
    ref = [0.0] * 6
    behind = [-5.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # target 5 m ahead: full thrust wanted
    thrust, delta, d = ctrl.step(0.0, behind, ref)
    assert thrust == 1.0 and abs(delta) <= 0.3
    assert d.thrust_clipped and d.T_raw > 1.0 and d.e_u < 0
    # clipped high, and integrating e_u < 0 would lower S1 and raise T further: held
    assert ctrl.i1 == 0.0
    ctrl.reset()
    ahead = [5.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # target behind: T clipped at 0, e_u > 0 drives S1 up: held
    thrust, _, d = ctrl.step(0.0, ahead, ref)
    assert thrust == 0.0 and d.T_raw < 0 and d.e_u > 0
    assert ctrl.i1 == 0.0
    inside = [0.0, 0.0, 0.0, -0.01, 0.0, 0.0]  # a little slow: T inside its limits, integrates
    ctrl.reset()
    _, _, d = ctrl.step(0.0, inside, ref)
    assert not d.thrust_clipped and ctrl.i1 != 0.0
