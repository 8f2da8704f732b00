"""The compiled arm kernel (numba) against the Python reference model: the same bits, every branch.

The Python model is the one the Radau, energy and statics tests validate; the kernel is its transcription
(ehm/plant/arm_kernel.py). These tests drive both through excitations that visit every branch of the
circuit — pump flow saturation (bisection), end stops, relief cracking, the cavitation floor, reversals
through centre, overlap, ideal and lagged compensators/pump, spool dynamics on and off — and demand
identical state tuples at every step and identical operating points and measurements.
"""

import dataclasses
import math

import numpy as np
import pytest

import ehm.config as cfg
from ehm import jit
from ehm.plant import ForceProfile, LoadSensingParams, WorkingArmPlant

DT = 1e-3


def test_numba_is_installed():
    """numba is pinned in requirements.txt: a missing numba is a broken install, not a reason to skip."""
    assert jit.numba_available(), jit.numba_import_error()


def _commands(k):
    """Large flows (up to 1.4× the nominal head flows together: the pump saturates), reversals, holds."""
    t = k * DT
    return (7e-4 * math.sin(2 * math.pi * 0.7 * t), -6e-4 * math.sin(2 * math.pi * 0.9 * t + 0.3),
            5e-4 * math.copysign(1.0, math.sin(2 * math.pi * 0.4 * t)))


def _pair(hyd, dyn, profiles):
    py = WorkingArmPlant(dataclasses.replace(hyd, backend="python"), dyn, force_profile=profiles, seed=3)
    nb = WorkingArmPlant(dataclasses.replace(hyd, backend="numba"), dyn, force_profile=profiles, seed=3)
    assert (py.backend, nb.backend) == ("python", "numba")
    return py, nb


def _compare(py, nb, n_steps, start=None):
    if start is not None:
        py.reset(start)
        nb.reset(start)
    seen = {"saturated": False, "stop": False, "relief": False, "floor": False}
    hyd = py.params
    pl = hyd.pressure_limits
    strokes = np.array([c.stroke for c in py.dynamics.cylinders])
    for k in range(n_steps):
        u = _commands(k)
        py.step(u, DT)
        nb.step(u, DT)
        assert py.state == nb.state, f"states differ at step {k}"
        if k % 50 == 0:
            a, b = py.true_state(), nb.true_state()
            for f in dataclasses.fields(a):
                va, vb = getattr(a, f.name), getattr(b, f.name)
                assert np.array_equal(va, vb), (k, f.name, va, vb)
        s = py.true_state() if k % 5 == 0 else None
        if s is not None:
            seen["saturated"] |= s.pump_flow >= hyd.pump.max_flow * (1 - 1e-9)
            seen["stop"] |= bool(np.any(s.position > strokes) or np.any(s.position < 0.0))
            p = np.concatenate([s.head_pressure, s.rod_pressure])
            seen["relief"] |= bool(np.any(p > pl.relief_pressure - pl.relief_override))
            seen["floor"] |= bool(np.any(p <= pl.cavitation_pressure + 1e5))
    ma, mb = py.measure(), nb.measure()
    for f in dataclasses.fields(ma):
        assert np.array_equal(getattr(ma, f.name), getattr(mb, f.name)), f.name
    return seen


def test_same_bits_as_the_python_model_on_the_configured_machine(hyd, dyn):
    profiles = [ForceProfile.from_mapping([{"kind": "sine", "amplitude": 800.0, "frequency": 1.3}]), None,
                ForceProfile.from_mapping([{"kind": "step", "amplitude": -300.0, "start_time": 0.5}])]
    py, nb = _pair(hyd, dyn, profiles)
    seen = _compare(py, nb, 4000)
    assert seen["saturated"] and seen["stop"], seen  # the excitation reached the bisection and the stops


def test_same_bits_with_ideal_lags_overlap_and_without_spool_dynamics(hyd, dyn):
    secs = tuple(dataclasses.replace(s, overlap=0.08, spool=dataclasses.replace(s.spool, enabled=(i != 1)))
                 for i, s in enumerate(hyd.sections))
    ideal = dataclasses.replace(hyd, sections=secs, pump=dataclasses.replace(hyd.pump, lag=0.0),
                                compensator=dataclasses.replace(hyd.compensator, lag=0.0))
    py, nb = _pair(ideal, dyn, None)
    seen = _compare(py, nb, 3000)
    assert seen["saturated"] and seen["stop"], seen


def test_same_bits_through_relief_and_the_cavitation_floor(hyd, dyn):
    """A heavy external pull on the boom against a low relief setting: the reliefs crack and the
    opposite chamber runs down to the cavitation floor."""
    pl = dataclasses.replace(hyd.pressure_limits, relief_pressure=2.1e7, relief_override=1.0e6)
    weak = dataclasses.replace(hyd, pressure_limits=pl)
    pull = ForceProfile.from_mapping([{"kind": "step", "amplitude": -6.0e4, "start_time": 0.3}])
    py, nb = _pair(weak, dyn, [pull, None, None])
    seen = _compare(py, nb, 2000)
    assert seen["relief"] and seen["floor"], seen


def test_auto_picks_the_compiled_kernel_and_falls_back_without_numba(hyd, dyn, monkeypatch):
    assert WorkingArmPlant(hyd, dyn).backend == "numba"  # the configured "auto"
    monkeypatch.setattr(jit, "_numba", (None, ImportError("no numba here")))
    assert WorkingArmPlant(hyd, dyn).backend == "python"
    with pytest.raises(RuntimeError, match="no numba here"):
        WorkingArmPlant(dataclasses.replace(hyd, backend="numba"), dyn)


def test_backend_is_validated(hyd, dyn):
    with pytest.raises(ValueError, match="backend"):
        dataclasses.replace(hyd, backend="fortran")
    with pytest.raises(cfg.ConfigError, match="backend"):
        cfg.from_mapping(LoadSensingParams, {**cfg.load_yaml(cfg.CONFIG_DIR / "machine" / "wheel_loader_hydraulics.yaml")["hydraulics"], "backend": "gpu"}, "hydraulics")

    class Fake:
        names = dyn.names
        cylinders = dyn.cylinders
        kinematics = dyn.kinematics
        joint_angles = dyn.joint_angles
        static_cylinder_forces = dyn.static_cylinder_forces
        forward_dynamics_fast = dyn.forward_dynamics_fast

    assert WorkingArmPlant(hyd, Fake()).backend == "python"  # auto: the kernel models only the real arm
    with pytest.raises(ValueError, match="not available for the working arm"):
        WorkingArmPlant(dataclasses.replace(hyd, backend="numba"), Fake())
