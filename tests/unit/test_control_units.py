"""Unit tests of the control cores without the plant: reference propagation, flow-mode controllers,
PID clamp/anti-windup, the factory's config errors and the never-raise contract."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ehm.config import CONFIG_DIR, ConfigError, load_yaml
from ehm.control import ControllerOutput, ReferencePropagator, make_controller
from ehm.signals import CylinderMeasurement, PlannedSample, Reference

ARM = ["boom", "arm", "tilt"]
LW = load_yaml(CONFIG_DIR / "control" / "lightweight.yaml")["lightweight"]
OL = load_yaml(CONFIG_DIR / "control" / "open_loop.yaml")["open_loop"]
ARC = load_yaml(CONFIG_DIR / "control" / "arc.yaml")["arc"]
PID = load_yaml(CONFIG_DIR / "control" / "pid.yaml")["pid"]
finite = st.floats(-10, 10, allow_nan=False)


def sample(p, v, a):
    n = len(p)
    return PlannedSample(p, v, a, [-1] * n, [1] * n, [-5] * n, [5] * n)


# ------------------------------------------------------------------ ReferencePropagator
@settings(deadline=None, max_examples=100)
@given(finite, finite, finite, st.floats(0, 0.05), st.floats(-100, 100))
def test_propagator_closed_form_and_consistent_derivatives(p, v, a, tau, t0):
    rp = ReferencePropagator(["c"])
    rp.set_sample(sample([p], [v], [a]), t0)
    r = rp.reference(t0 + tau)
    assert r.position[0] == pytest.approx(p + v * tau + 0.5 * a * tau * tau, abs=1e-9)
    assert r.velocity[0] == pytest.approx(v + a * tau, abs=1e-9)
    assert r.acceleration[0] == a
    h = 1e-4
    fd = (rp.reference(t0 + tau + h).position[0] - rp.reference(t0 + tau + h / 2).position[0]) / (h / 2)
    assert fd == pytest.approx(v + a * (tau + 0.75 * h), abs=1e-6 * (1 + abs(v) + abs(a)))
    assert rp.age(t0 + tau) == pytest.approx(tau, abs=1e-9)


def test_propagator_staleness_and_errors():
    rp = ReferencePropagator(["a", "b"])
    assert rp.is_stale(0.0, 1.0) and rp.age(0.0) == math.inf
    with pytest.raises(RuntimeError):
        rp.reference(0.0)
    rp.set_sample(sample([0, 1], [0, 0], [0, 0]), 1.0)
    assert not rp.is_stale(1.05, 0.1) and rp.is_stale(1.2, 0.1) and rp.is_stale(math.nan, 0.1)
    assert rp.reference(0.5).position.tolist() == [0.0, 1.0]          # future stamp: τ clamped to 0
    with pytest.raises(ValueError):
        rp.set_sample(sample([0], [0], [0]), 2.0)                       # wrong length
    with pytest.raises(ValueError):
        rp.set_sample(sample([0, math.nan], [0, 0], [0, 0]), 2.0)
    with pytest.raises(ValueError):
        rp.set_sample(sample([0, 0], [0, 0], [0, 0]), math.inf)
    assert rp.stamp == 1.0                                               # previous sample kept


# ------------------------------------------------------------------ flow-mode controllers
def meas(x, v, p1=None, p2=None):
    n = len(x)
    return CylinderMeasurement(position=x, velocity=v, head_pressure=p1 or [1e6] * n,
                               rod_pressure=p2 or [1e6] * n, supply_pressure=1e7)


@settings(deadline=None, max_examples=100)
@given(st.lists(st.tuples(st.floats(0, 0.4), st.floats(-0.3, 0.3), st.floats(-2, 2),
                          st.floats(0, 0.4), st.floats(-0.3, 0.3)), min_size=3, max_size=3))
def test_lightweight_formula_area_by_direction_and_clamp(rows):
    c = make_controller("lightweight", LW, ARM)
    xr, vr, ar, x, v = map(list, zip(*rows))
    c.reset(meas(x, v))      # filters start at the measurement: ẋ_f = ẋ, the high-passed force 0
    out = c.update(Reference(xr, vr, ar), meas(x, v), 1e-3)
    assert out.ok and out.mode == "flow" and c.kind == "lightweight"
    for i, name in enumerate(ARM):
        cyl = LW["cylinders"][name]
        vin = vr[i] + LW["kp"] * (xr[i] - x[i]) + LW["kv"] * (vr[i] - v[i])
        q = vin * (cyl["head_area"] if vr[i] >= 0 else cyl["rod_area"])
        q_exp = max(-cyl["flow_limit"], min(cyl["flow_limit"], q))
        assert out.command[i] == pytest.approx(q_exp, rel=1e-12, abs=1e-15)
        assert out.saturated[i] == (abs(q) > cyl["flow_limit"])
        assert abs(out.command[i]) <= cyl["flow_limit"]


def _integrate_flow_plant(kind, bias_flow, duration=4.0, dt=1e-3):
    """Ideal pressure-compensated cylinder ẋ = (Q + q_leak)/A with a constant unmodelled flow error."""
    c = make_controller(kind, LW if kind == "lightweight" else OL, ["boom"])
    cyl = LW["cylinders"]["boom"]
    x, errs = 0.1, []
    for k in range(int(duration / dt)):
        t = k * dt
        xr, vr = 0.1 + 0.03 * (1 - math.cos(math.pi * t)), 0.03 * math.pi * math.sin(math.pi * t)
        vx = 0.0 if k == 0 else vlast
        out = c.update(Reference([xr], [vr], [0.0]), meas([x], [vx]), dt)
        q = out.command[0] + bias_flow
        vlast = q / (cyl["head_area"] if q >= 0 else cyl["rod_area"])
        x += vlast * dt
        errs.append(x - (0.1 + 0.03 * (1 - math.cos(math.pi * (t + dt)))))
    return np.array(errs)


def test_open_loop_drifts_and_lightweight_bounds_the_error():
    """With a 0.5 L/min unmodelled flow error C3's error grows linearly (bias/A·t) while the
    lightweight controller's stays bounded near bias/(A·kp); without the error C3 is near exact
    in the first second (extension, Q = ẋ_r·A1) up to the ZOH discretisation error."""
    bias = 0.5 / 60000.0
    e3 = _integrate_flow_plant("open_loop", bias)
    e1 = _integrate_flow_plant("lightweight", bias)
    A1 = LW["cylinders"]["boom"]["head_area"]
    assert abs(e3[-1]) > 0.5 * bias / A1 * 4.0
    # C3 grows as bias·t/A, the lightweight error settles at bias/(A·kp): their ratio after T = 4 s is about
    # kp·T (8 at the default kp = 2); require half of it
    assert abs(e3[-1]) > 0.5 * LW["kp"] * 4.0 * np.abs(e1[-1000:]).max()
    assert np.abs(e1[500:]).max() < 2.0 * bias / (min(A1, LW["cylinders"]["boom"]["rod_area"]) * LW["kp"])
    e0 = _integrate_flow_plant("open_loop", 0.0)
    # only the ZOH discretisation error remains: |e| ≤ ½·max|ẍ_r|·dt·t over the first second
    assert np.abs(e0[:999]).max() <= 0.5 * 0.03 * math.pi ** 2 * 1e-3 * 1.0


# ------------------------------------------------------------------ PID
@settings(deadline=None, max_examples=60)
@given(st.lists(st.floats(-0.05, 0.05), min_size=5, max_size=40))
def test_pid_clamp_and_conditional_integration(errors):
    c = make_controller("pid", PID, ["cylinder"])
    g = PID["cylinders"]["cylinder"]
    integ = 0.0
    for e in errors:
        out = c.update(Reference([e], [0.0], [0.0]), meas([0.0], [0.0]), 1e-3)
        u_free = g["kp"] * e + g["ki"] * (integ + e * 1e-3)
        if abs(u_free) <= g["command_limit"] or e * u_free <= 0:
            integ += e * 1e-3
        assert abs(out.command[0]) <= g["command_limit"]
        assert c.integral[0] == pytest.approx(integ, abs=1e-15)


def test_pid_feedforward_by_direction():
    c = make_controller("pid", PID, ["cylinder"])
    g = PID["cylinders"]["cylinder"]
    for v, ff in ((0.1, g["feedforward_extend"]), (-0.1, g["feedforward_retract"])):
        c.reset(None)
        out = c.update(Reference([0.2], [v], [0.0]), meas([0.2], [v]), 1e-3)
        assert out.command[0] == pytest.approx(ff * v, rel=1e-12)


# ------------------------------------------------------------------ factory / config errors
@pytest.mark.parametrize("kind,section,names", [("arc", ARC, ["cylinder"]), ("drc", ARC, ["cylinder"]),
                                                ("lightweight", LW, ARM), ("open_loop", OL, ARM),
                                                ("pid", PID, ["cylinder"])])
def test_factory_interface(kind, section, names):
    c = make_controller(kind, section, names)
    assert c.kind == kind and c.names == tuple(names)
    assert c.mode == ("flow" if kind in ("lightweight", "open_loop") else "spool")
    out = c.update(Reference([0.2] * len(names), [0] * len(names), [0] * len(names)),
                   meas([0.2] * len(names), [0] * len(names), [3e6] * len(names), [3e6] * len(names)), 1e-3)
    assert isinstance(out, ControllerOutput) and out.ok and out.command.shape == (len(names),)
    assert out.parameter_estimates.shape == (len(names), len(c.parameter_names))


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError) as ei:
        make_controller("arc", {**ARC, "k1": "fast"}, ["cylinder"])
    assert ei.value.key == "k1"
    bad = {**ARC, "cylinders": {"cylinder": {**ARC["cylinders"]["cylinder"], "theta_min": [0.0] * 6}}}
    with pytest.raises(ConfigError) as ei:
        make_controller("arc", bad, ["cylinder"])
    assert "cylinders.cylinder" in ei.value.key
    with pytest.raises(ConfigError) as ei:
        make_controller("arc", ARC, ["boom"])
    assert ei.value.key == "cylinders.boom"
    with pytest.raises(ConfigError) as ei:
        make_controller("lightweight", {**LW, "kq": 1.0}, ARM)
    assert ei.value.key == "kq"
    with pytest.raises(ConfigError) as ei:
        make_controller("mpc", LW, ARM)
    assert ei.value.key == "kind"
    with pytest.raises(ConfigError):
        make_controller("pid", {**PID, "mode": "torque"}, ["cylinder"])
    with pytest.raises(ValueError):
        make_controller("lightweight", LW, [])


# ------------------------------------------------------------------ never raise in the loop
BAD = [
    (Reference([math.nan], [0], [0]), "reference"),
    (Reference([0.2, 0.2], [0, 0], [0, 0]), "reference"),
    (None, "reference"),
]


@pytest.mark.parametrize("kind,section", [("arc", ARC), ("drc", ARC), ("lightweight", LW),
                                          ("open_loop", OL), ("pid", PID)])
def test_bad_inputs_give_neutral_flagged_output(kind, section):
    c = make_controller(kind, section, ["cylinder"])
    good_ref, good_meas = Reference([0.2], [0.0], [0.0]), meas([0.2], [0.0], [3e6], [3e6])
    before = c.update(good_ref, good_meas, 1e-3)
    cases = [(r, good_meas, 1e-3) for r, _ in BAD]
    cases += [(good_ref, meas([math.inf], [0.0], [3e6], [3e6]), 1e-3),
              (good_ref, meas([0.2, 0.3], [0.0, 0.0]), 1e-3),
              (good_ref, None, 1e-3),
              (good_ref, good_meas, 0.0), (good_ref, good_meas, math.nan), (good_ref, good_meas, None)]
    if kind in ("arc", "drc"):
        cases.append((good_ref, meas([0.2], [0.0], [math.nan], [3e6]), 1e-3))
        cases.append((good_ref, meas([5.0], [0.0], [3e6], [3e6]), 1e-3))   # beyond stroke: V2 <= 0
    for r, m, dt in cases:
        out = c.update(r, m, dt)
        assert not out.ok and out.status != "ok"
        assert np.all(out.command == 0.0)
        assert out.command.shape == (1,)
    if kind in ("arc", "drc"):
        np.testing.assert_array_equal(c.theta[0], before.parameter_estimates[0])


# ------------------------------------------------------------------ which laws read the pressures
# (a controller node subscribes to /ehm/hydraulics only if its controller's law reads them)
@pytest.mark.parametrize("kind,section,names", [("lightweight", dict(LW, pressure_damping=0.0), ARM),
                                                ("open_loop", OL, ARM), ("pid", PID, ["cylinder"])])
@settings(deadline=None, max_examples=40)
@given(data=st.data())
def test_laws_without_pressures_ignore_them(kind, section, names, data):
    """reads_pressures False: the same outputs, bit for bit, over a run, with any pressures or none."""
    n = len(names)
    vec = st.lists(st.floats(-0.5, 0.5, allow_nan=False), min_size=n, max_size=n)
    with_p, without = make_controller(kind, section, names), make_controller(kind, section, names)
    assert with_p.reads_pressures is False
    for _ in range(5):
        x, v, r, rv = (np.array(data.draw(vec)) for _ in range(4))
        p1 = np.array(data.draw(st.lists(st.floats(0, 3e7), min_size=n, max_size=n)))
        p2 = np.array(data.draw(st.lists(st.floats(0, 3e7), min_size=n, max_size=n)))
        ref = Reference(r, rv, np.zeros(n))
        a = with_p.update(ref, CylinderMeasurement(x, v, p1, p2), 1e-3)
        b = without.update(ref, CylinderMeasurement(x, v, np.full(n, np.nan), np.full(n, np.nan)), 1e-3)
        assert a.ok and b.ok
        assert a.command.tolist() == b.command.tolist()
        assert a.saturated.tolist() == b.saturated.tolist()


@pytest.mark.parametrize("kind", ["arc", "drc"])
def test_arc_reads_the_pressures(kind):
    """reads_pressures True: ARC's command changes with the chamber pressures and is neutral without."""
    c = make_controller(kind, ARC, ["cylinder"])
    assert c.reads_pressures is True
    ref = Reference(np.array([0.1]), np.array([0.05]), np.zeros(1))
    x, v = np.array([0.09]), np.array([0.04])

    def cmd(p1, p2):
        c.reset(None)
        return c.update(ref, CylinderMeasurement(x, v, np.array([p1]), np.array([p2])), 1e-3)

    assert cmd(5e6, 1e6).command[0] != cmd(8e6, 1e6).command[0]
    out = cmd(math.nan, 1e6)
    assert not out.ok and out.command.tolist() == [0.0]


# ------------------------------------------------------------------ lightweight damping terms
def test_lightweight_reads_pressures_only_with_pressure_feedback():
    assert make_controller("lightweight", LW, ARM).reads_pressures is (LW["pressure_damping"] > 0)
    assert make_controller("lightweight", dict(LW, pressure_damping=0.0), ARM).reads_pressures is False


@settings(deadline=None, max_examples=50)
@given(st.sampled_from(ARM), st.floats(0.0, 1.0), st.floats(0.05, 0.8))
def test_pressure_gain_gives_the_damping_ratio_at_every_stroke_position(name, frac, zeta):
    """g(x)·√(k_h(x)·m_eff)/2 = ζ_p: the closed-form damping of m·ẍ = F_h, Ḟ_h = k_h·(v − ẋ), v = −g·F_h."""
    c = make_controller("lightweight", dict(LW, pressure_damping=zeta), [name])
    cyl = LW["cylinders"][name]
    x = frac * cyl["stroke"]
    V1 = cyl["dead_volume_head"] + cyl["head_area"] * x
    V2 = cyl["dead_volume_rod"] + cyl["rod_area"] * (cyl["stroke"] - x)
    kh = LW["bulk_modulus"] * (cyl["head_area"] ** 2 / V1 + cyl["rod_area"] ** 2 / V2)
    assert c.pressure_gain(0, x) * math.sqrt(kh * cyl["effective_mass"]) / 2 == pytest.approx(zeta, rel=1e-12)


@pytest.mark.parametrize("zeta", [0.15, 0.3])
def test_pressure_feedback_damps_a_flow_fed_mass_as_designed(zeta):
    """A flow-fed mass (ideal compensated valve, no friction) rings after a kick; with the feedback its
    logarithmic decrement matches ζ_p (within 15 %: the high-pass and the filters shift it a little)."""
    name, dt = "boom", 1e-4
    cyl = LW["cylinders"][name]
    sec = dict(LW, kp=0.0, kv=0.0, pressure_damping=zeta, pressure_filter=0.5)
    c = make_controller("lightweight", sec, [name])
    A1, A2, m = cyl["head_area"], cyl["rod_area"], cyl["effective_mass"]
    x, v, F = 0.2, 0.0, 0.0
    V1 = cyl["dead_volume_head"] + A1 * x
    V2 = cyl["dead_volume_rod"] + A2 * (cyl["stroke"] - x)
    kh = LW["bulk_modulus"] * (A1 ** 2 / V1 + A2 ** 2 / V2)
    c.reset(meas([x], [v], [0.0], [0.0]))
    v = 0.01                                   # the kick
    xs = []
    for _ in range(int(0.6 / dt)):
        out = c.update(Reference([x], [0.0], [0.0]), meas([x], [v], [max(F, 0.0) / A1], [max(-F, 0.0) / A2]), dt)
        q = out.command[0]
        vq = q / A1                            # the reference is at rest: the law uses A1
        F += dt * kh * (vq - v)
        v += dt * F / m
        x += dt * v
        xs.append(v)
    vs = np.array(xs)
    peaks = [abs(vs[i]) for i in range(1, vs.size - 1) if abs(vs[i]) >= abs(vs[i - 1]) and abs(vs[i]) > abs(vs[i + 1])]
    delta = math.log(peaks[0] / peaks[2])      # one full period apart (|v| peaks every half period)
    zeta_meas = delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)
    assert zeta_meas == pytest.approx(zeta, rel=0.15)
