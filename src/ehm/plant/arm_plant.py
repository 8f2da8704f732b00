"""Working-arm plant: the LS hydraulic circuit driving the planar multibody arm (command mode "flow").

State: joint angles q (n) [rad], joint rates q̇ (n) [rad/s], then the hydraulic state of
:class:`ehm.plant.load_sensing.LoadSensingCircuit` (p_head, p_rod, xv, ẋv, s per section, pump p_p).
Cylinder positions/velocities come from the mechanics, x_i = x_i(q), ẋ_i = (dx_i/dq_i)·q̇_i; the cylinder
forces F_i = P_head·A_head − P_rod·A_rod − friction + end stops (+ external profile) drive
M(q)q̈ + C(q, q̇)q̇ + G(q) = Σ J_iᵀ F_i through ``arm_dynamics.forward_dynamics_fast``.

The mechanics object must provide ``names``, ``cylinders`` (CylinderGeometry per cylinder),
``joint_angles(x)``, ``static_cylinder_forces(q)``, ``tipping_moment(q, qd)``,
``forward_dynamics_fast(q, qd, F)`` (plain floats) and ``kinematics.cylinder_position(i, q_i)`` /
``kinematics.transmission(i, q_i)`` — :class:`ehm.plant.arm_dynamics.WorkingArmDynamics` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ehm import jit
from ehm.plant import arm_kernel
from ehm.plant.cylinder import ns_of, validate_step_inputs
from ehm.plant.integrators import rk4_steps
from ehm.plant.load_sensing import LoadSensingCircuit, LoadSensingParams
from ehm.signals import CylinderMeasurement


@dataclass(frozen=True)
class ArmPlantState:
    """Noise-free state at ``time`` [s]: joint q [rad], q̇ [rad/s]; per cylinder x [m], ẋ [m/s],
    head/rod pressures [Pa], spool xv [-], compensator throttle drop [Pa], head/rod port flows [m³/s]
    (into head / out of rod side), force [N]; supply (pump) pressure [Pa], pump flow [m³/s], LS pressure
    [Pa]."""

    time: float
    q: np.ndarray
    qd: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    head_pressure: np.ndarray
    rod_pressure: np.ndarray
    spool_position: np.ndarray
    compensator_throttle: np.ndarray
    head_flow: np.ndarray
    rod_flow: np.ndarray
    cylinder_force: np.ndarray
    supply_pressure: float
    pump_flow: float
    load_sensing_pressure: float


class WorkingArmPlant:
    """Simulated LS-hydraulic working arm (boom, arm, tilt), commanded by flow per section.

    Parameters
    ----------
    hydraulics_params : LoadSensingParams
        ``ehm.config.load(LoadSensingParams, "config/machine/wheel_loader_hydraulics.yaml", "hydraulics")``.
    arm_dynamics : WorkingArmDynamics (or an object with the same methods, see the module docstring)
    force_profile : ForceProfile or sequence of (ForceProfile | None), optional
        External cylinder force(s) [N] (positive extends). A single profile acts on the first cylinder
        (boom); a sequence gives one per cylinder.
    seed : int
        Seed of the sensor-noise RNG.

    Attributes
    ----------
    backend : "python" or "numba"
        How :meth:`step` integrates (``hydraulics_params.backend``; "auto" picks "numba" when numba
        imports and the mechanics are a :class:`~ehm.plant.arm_dynamics.WorkingArmDynamics`). Both give
        the same states (tests/unit/test_arm_kernel.py).

    Raises
    ------
    ValueError
        Section names differing from ``arm_dynamics.names``, a force-profile sequence of wrong length, or
        backend "numba" on mechanics the compiled kernel does not model.
    RuntimeError
        backend "numba" without an importable numba.
    """

    command_mode = "flow"

    def __init__(self, hydraulics_params: LoadSensingParams, arm_dynamics, force_profile=None, seed: int = 0):
        self.params = hydraulics_params
        self.dynamics = arm_dynamics
        self.names = tuple(arm_dynamics.names)
        if tuple(hydraulics_params.names) != self.names:
            raise ValueError(f"hydraulic sections {hydraulics_params.names} must match the arm cylinders {self.names}")
        self.circuit = LoadSensingCircuit(hydraulics_params, arm_dynamics.cylinders)
        #: "flow" [m³/s] with upstream compensators, "velocity" [m/s] with downstream ones
        self.command_mode = self.circuit.command_mode
        self.n = len(self.names)
        if force_profile is None:
            profiles = [None] * self.n
        elif callable(force_profile):
            profiles = [force_profile] + [None] * (self.n - 1)
        else:
            profiles = list(force_profile)
            if len(profiles) != self.n:
                raise ValueError(f"need {self.n} force profiles, got {len(profiles)}")
        self.force_profiles = tuple(profiles)
        self._has_ext = any(fp is not None for fp in profiles)
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        kin = arm_dynamics.kinematics
        self._xpos = kin.cylinder_position
        self._ratio = kin.transmission
        self._fd = arm_dynamics.forward_dynamics_fast
        self._cmd = (0.0,) * self.n
        self._u = (0.0,) * self.n
        self._usat = [0.0] * self.n
        self._hyd = self.circuit.build_rhs(self._usat)
        self._rhs = self._build_rhs(self._hyd)
        self._kernel = self._make_kernel(hydraulics_params.backend)
        self.backend = "python" if self._kernel is None else "numba"
        mid = [0.5 * c.stroke for c in arm_dynamics.cylinders]
        self.reset(mid)
        if self._kernel is not None:  # compile (or load from numba's cache) now, not inside the first period
            self._kernel.advance(self._y, 1e-6, 1, self._usat, self._kernel.ext_buffer(1))
            self._kernel.operating_point(self._y, self._usat)

    # ------------------------------------------------------------------ model
    def _make_kernel(self, backend: str):
        from ehm.plant.arm_dynamics import WorkingArmDynamics
        supported = isinstance(self.dynamics, WorkingArmDynamics) and self.n == 3
        if not jit.use_compiled(backend, supported, "the working arm (needs a WorkingArmDynamics with 3 cylinders)"):
            return None
        return arm_kernel.ArmKernel(self.circuit, self.dynamics, [fp is not None for fp in self.force_profiles])

    def _ext(self, t: float) -> tuple:
        return tuple(0.0 if fp is None else float(fp(t)) for fp in self.force_profiles)

    def make_rhs(self, u: Sequence[float]):
        """Full right-hand side ``rhs(t, y) -> ẏ`` for held spool commands u (shared with the Radau tests)."""
        return self._build_rhs(self.circuit.make_rhs(u))

    def _saturate(self, u):
        return [max(-s.spool.saturation, min(s.spool.saturation, float(ui))) for s, ui in zip(self.params.sections, u)]

    def _build_rhs(self, hyd):
        n = self.n
        xpos, ratio, fd = self._xpos, self._ratio, self._fd
        profiles = self.force_profiles
        has_ext = any(fp is not None for fp in profiles)
        rng = range(n)

        def rhs(t, y):
            q = y[:n]
            w = y[n:2 * n]
            h = y[2 * n:]
            xs = [xpos(i, q[i]) for i in rng]
            vs = [ratio(i, q[i]) * w[i] for i in rng]
            forces, dh = hyd(t, xs, vs, h)
            if has_ext:
                for i in rng:
                    if profiles[i] is not None:
                        forces[i] += profiles[i](t)
            qdd = fd(q, w, forces)
            return tuple(w) + tuple(qdd) + tuple(dh)

        return rhs

    def project(self, y):
        """Clamp the chamber pressures into their bounds (identity inside)."""
        n2 = 2 * self.n
        h = self.circuit.project(y[n2:])
        return y if h == tuple(y[n2:]) else tuple(y[:n2]) + h

    # ------------------------------------------------------------------ API
    def reset(self, position, velocity=0.0) -> None:
        """Restart at t = 0 with cylinder positions [m] (n,) and velocities [m/s] (scalar or (n,)); the
        pressures hold the arm statically (velocity terms ignored), spools centred, pump at stand-by.

        Raises
        ------
        ValueError
            Wrong length, non-finite values or positions outside [0, stroke].
        """
        x = np.asarray(position, dtype=float).reshape(-1)
        v = np.broadcast_to(np.asarray(velocity, dtype=float), x.shape) if np.ndim(velocity) == 0 else \
            np.asarray(velocity, dtype=float).reshape(-1)
        if x.size != self.n or v.size != self.n:
            raise ValueError(f"position and velocity need {self.n} entries")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise ValueError("position/velocity must be finite")
        for xi, c, name in zip(x, self.dynamics.cylinders, self.names):
            if not 0.0 <= xi <= c.stroke:
                raise ValueError(f"{name} position {xi} outside [0, {c.stroke}] m")
        q = np.asarray(self.dynamics.joint_angles(x), dtype=float)
        qd = [float(v[i]) / self._ratio(i, float(q[i])) for i in range(self.n)]
        f_static = np.asarray(self.dynamics.static_cylinder_forces(q), dtype=float)
        f_hyd = [float(f_static[i]) - e for i, e in enumerate(self._ext(0.0))]
        self._y = tuple(float(a) for a in q) + tuple(qd) + self.circuit.initial_state(f_hyd)
        self._time_ns = 0
        self.time = 0.0
        self._cmd = (0.0,) * self.n
        self._u = (0.0,) * self.n
        self._usat[:] = [0.0] * self.n
        self._rng = np.random.default_rng(self._seed)

    def step(self, command, dt: float) -> None:
        """Advance by ``dt`` [s] holding the commands ``command`` (n,) (> 0 extends): flows [m³/s] in
        command mode "flow" (upstream compensators), actuator velocities [m/s] in mode "velocity"
        (downstream compensators).

        Raises
        ------
        ValueError
            Wrong length, NaN/inf command, non-positive dt.
        FloatingPointError
            The state became non-finite.
        """
        c = validate_step_inputs(command, self.n, dt)
        self._cmd = tuple(float(v) for v in c)
        self._u = self.circuit.commands_to_spool(self._cmd)
        n = self.params.substeps
        dt_ns = ns_of(dt)
        self._usat[:] = self._saturate(self._u)
        h = dt_ns * 1e-9 / n
        if self._kernel is None:
            _, y = rk4_steps(self._rhs, self.time, self._y, h, n, self.project)
        else:
            ext = self._kernel.ext_buffer(n)
            if self._has_ext:  # the profiles at the stage times t, t + h/2, t + h of each substep
                t0, h2 = self.time, 0.5 * h
                for i, fp in enumerate(self.force_profiles):
                    if fp is not None:
                        for k in range(n):
                            t = t0 + k * h
                            ext[k, 0, i], ext[k, 1, i], ext[k, 2, i] = fp(t), fp(t + h2), fp(t + h)
            y = self._kernel.advance(self._y, h, n, self._usat, ext)
        if not all(math.isfinite(v) for v in y):
            raise FloatingPointError(f"arm plant state became non-finite at t = {self.time} s")
        self._y = y
        self._time_ns += dt_ns
        self.time = self._time_ns * 1e-9

    @property
    def state(self) -> tuple:
        """Raw state tuple (q, q̇, hydraulic state)."""
        return self._y

    def set_state(self, state, time: float = 0.0) -> None:
        """Set the raw state tuple and time [s]."""
        s = tuple(float(v) for v in state)
        if len(s) != len(self._y) or not all(math.isfinite(v) for v in s):
            raise ValueError(f"state must be {len(self._y)} finite numbers")
        self._y = s
        self._time_ns = ns_of(time, allow_zero=True)
        self.time = self._time_ns * 1e-9

    def external_force(self) -> np.ndarray:
        """External cylinder forces (n,) [N] at the current time (positive extends)."""
        return np.array(self._ext(self.time))

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q [rad], q̇ [rad/s]) of the mechanics."""
        n = self.n
        return np.array(self._y[:n]), np.array(self._y[n:2 * n])

    def tipping_moment(self) -> float:
        """Tipping moment about the front axle [N·m] from the mechanics at the current (q, q̇)."""
        q, qd = self.joint_state()
        return float(self.dynamics.tipping_moment(q, qd))

    def true_state(self) -> ArmPlantState:
        """Noise-free state and operating point at the current time."""
        n = self.n
        y = self._y
        q, w, h = y[:n], y[n:2 * n], y[2 * n:]
        xs = [self._xpos(i, q[i]) for i in range(n)]
        vs = [self._ratio(i, q[i]) * w[i] for i in range(n)]
        if self._kernel is None:
            forces, _, aux = self._hyd(self.time, xs, vs, h, aux=True)
        else:
            forces, qh, qr, ps, qp, pls = self._kernel.operating_point(y, self._usat)
            aux = {"head_flow": qh, "rod_flow": qr, "supply_pressure": ps, "pump_flow": qp,
                   "load_sensing_pressure": pls}
        ext = self._ext(self.time)
        spool = []
        for i, s in enumerate(self.params.sections):
            spool.append(h[5 * i + 2] if s.spool.enabled else max(-s.spool.saturation,
                                                                    min(s.spool.saturation, self._u[i])))
        arr = np.array
        return ArmPlantState(self.time, arr(q), arr(w), arr(xs), arr(vs), arr(h[0::5][:n]), arr(h[1::5][:n]),
                             arr(spool), arr(h[4::5][:n]), arr(aux["head_flow"]), arr(aux["rod_flow"]),
                             arr(forces) + arr(ext), aux["supply_pressure"], aux["pump_flow"],
                             aux["load_sensing_pressure"])

    def measure(self) -> CylinderMeasurement:
        """Sensor readings (noise/quantisation per ``params.sensors``; seeded RNG), including the pump
        (supply) pressure, pump flow and LS pressure."""
        st = self.true_state()
        sn = self.params.sensors
        x, xd = st.position.copy(), st.velocity.copy()
        p1, p2 = st.head_pressure.copy(), st.rod_pressure.copy()
        r = self._rng
        if sn.position_noise > 0:
            x += sn.position_noise * r.standard_normal(self.n)
        if sn.velocity_noise > 0:
            xd += sn.velocity_noise * r.standard_normal(self.n)
        if sn.pressure_noise > 0:
            p1 += sn.pressure_noise * r.standard_normal(self.n)
            p2 += sn.pressure_noise * r.standard_normal(self.n)
        if sn.position_quantisation > 0:
            x = np.round(x / sn.position_quantisation) * sn.position_quantisation
        if sn.pressure_quantisation > 0:
            qz = sn.pressure_quantisation
            p1, p2 = np.round(p1 / qz) * qz, np.round(p2 / qz) * qz
        return CylinderMeasurement(position=x, velocity=xd, head_pressure=p1, rod_pressure=p2,
                                   head_flow=st.head_flow, rod_flow=st.rod_flow,
                                   supply_pressure=st.supply_pressure, tank_pressure=self.params.tank_pressure,
                                   pump_flow=st.pump_flow, load_sensing_pressure=st.load_sensing_pressure)
