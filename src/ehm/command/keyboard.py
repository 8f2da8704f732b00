"""Keyboard teleop state machine: key presses -> tool twist (vx, vz, ωy), like ``teleop_twist_keyboard``.

Pure logic (no terminal, no ROS): ``scripts/teleop_keyboard.py`` reads raw keys and publishes
:attr:`KeyboardTeleop.twist` as ``geometry_msgs/TwistStamped`` on ``/ehm/cmd_vel``.

Keys (case-insensitive):

=============  ==========================================================
w / s          tool forward / backward (+x / -x, linear.x)
r / f          tool up / down (+z / -z, linear.z)
a / d          tool pitch up / down (+ωy / -ωy, angular.y)
t or + or =    all speeds × ``speed_factor`` (up to the maxima)
g or -         all speeds ÷ ``speed_factor`` (down to the minima)
space or k     stop (all axes zero)
Ctrl-C         quit (twist zero)
anything else  stop (safe default, as in teleop_twist_keyboard)
=============  ==========================================================

A motion key latches its axis at ``±speed`` until another key changes it (a terminal has no key-up
events); the axes combine, so w then r moves diagonally.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Help text printed by the terminal script.
HELP = """\
ehm keyboard teleop: tool twist on /ehm/cmd_vel (TwistStamped, frame base_link)
---------------------------------------------------------------------------
  w / s : +x / -x  (forward / back)        t or + : speed up
  r / f : +z / -z  (up / down)              g or - : speed down
  a / d : +pitch / -pitch                   space or k : stop
  Ctrl-C : quit                              any other key : stop
"""

#: Key -> (axis index, direction). Axis 0: linear.x, 1: linear.z, 2: angular.y.
MOTION_KEYS = {"w": (0, 1), "s": (0, -1), "r": (1, 1), "f": (1, -1), "a": (2, 1), "d": (2, -1)}
SPEED_UP_KEYS = ("t", "+", "=")
SPEED_DOWN_KEYS = ("g", "-")
STOP_KEYS = (" ", "k")
QUIT_KEYS = ("\x03",)  # Ctrl-C in a raw terminal


@dataclass(frozen=True)
class KeyboardParams:
    """Speeds of the keyboard teleop (config/teleop_keyboard.yaml, section ``keyboard``).

    linear_speed [m/s] and angular_speed [rad/s]: initial speeds; speed_factor [-] (> 1): multiplier per
    speed-up/down key; min_/max_linear_speed [m/s], min_/max_angular_speed [rad/s]: bounds of the speeds
    (0 < min <= initial <= max).
    """

    linear_speed: float
    angular_speed: float
    speed_factor: float
    min_linear_speed: float
    max_linear_speed: float
    min_angular_speed: float
    max_angular_speed: float

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        for key in ("linear_speed", "angular_speed", "speed_factor", "min_linear_speed",
                    "max_linear_speed", "min_angular_speed", "max_angular_speed"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"'{key}' must be a finite number, got {v!r}")
        if not self.speed_factor > 1.0:
            raise ValueError(f"'speed_factor' must be > 1, got {self.speed_factor}")
        for kind in ("linear", "angular"):
            lo, v0, hi = (getattr(self, f"min_{kind}_speed"), getattr(self, f"{kind}_speed"),
                          getattr(self, f"max_{kind}_speed"))
            if not 0.0 < lo <= v0 <= hi:
                raise ValueError(f"need 0 < 'min_{kind}_speed' <= '{kind}_speed' <= 'max_{kind}_speed', "
                                 f"got {lo}, {v0}, {hi}")


class KeyboardTeleop:
    """Key -> twist state machine.

    Parameters
    ----------
    params : KeyboardParams

    Attributes
    ----------
    directions : ndarray of int, shape (3,)
        Latched direction (-1, 0, +1) of linear.x, linear.z, angular.y.
    linear_speed : float
        Current speed of the x/z keys [m/s].
    angular_speed : float
        Current pitch rate of the a/d keys [rad/s].
    quit_requested : bool
        True after Ctrl-C.
    """

    def __init__(self, params: KeyboardParams):
        if not isinstance(params, KeyboardParams):
            raise TypeError(f"params must be a KeyboardParams, got {type(params).__name__}")
        self.params = params
        self.directions = np.zeros(3, dtype=int)
        self.linear_speed = float(params.linear_speed)
        self.angular_speed = float(params.angular_speed)
        self.quit_requested = False

    @property
    def twist(self) -> tuple[float, float, float]:
        """Current command (linear.x [m/s], linear.z [m/s], angular.y [rad/s])."""
        d = self.directions
        return (float(d[0] * self.linear_speed), float(d[1] * self.linear_speed),
                float(d[2] * self.angular_speed))

    def press(self, key: str) -> str:
        """Apply one key press.

        Parameters
        ----------
        key : str
            One character as read from a raw terminal.

        Returns
        -------
        str
            What it did: "move", "speed_up", "speed_down", "stop" or "quit".

        Raises
        ------
        TypeError
            If ``key`` is not a one-character string.
        """
        if not isinstance(key, str) or len(key) != 1:
            raise TypeError(f"key must be a one-character string, got {key!r}")
        k = key.lower()
        if key in QUIT_KEYS:
            self.directions[:] = 0
            self.quit_requested = True
            return "quit"
        if k in MOTION_KEYS:
            axis, sign = MOTION_KEYS[k]
            self.directions[axis] = sign
            return "move"
        p = self.params
        if k in SPEED_UP_KEYS:
            self.linear_speed = min(self.linear_speed * p.speed_factor, p.max_linear_speed)
            self.angular_speed = min(self.angular_speed * p.speed_factor, p.max_angular_speed)
            return "speed_up"
        if k in SPEED_DOWN_KEYS:
            self.linear_speed = max(self.linear_speed / p.speed_factor, p.min_linear_speed)
            self.angular_speed = max(self.angular_speed / p.speed_factor, p.min_angular_speed)
            return "speed_down"
        self.directions[:] = 0  # stop keys and any other key
        return "stop"

    def status(self) -> str:
        """One-line status: current speeds and twist."""
        vx, vz, wy = self.twist
        return (f"speed {self.linear_speed:.3f} m/s, pitch rate {self.angular_speed:.3f} rad/s | "
                f"vx {vx:+.3f} vz {vz:+.3f} wy {wy:+.3f}")


@dataclass(frozen=True)
class KeyboardPublisherParams:
    """How the terminal script publishes (config/teleop_keyboard.yaml, section ``publisher``).

    topic: TwistStamped topic (``/ehm/cmd_vel``); frame_id: header frame (``base_link``);
    repeat_rate [Hz]: re-publish the current twist at this rate between key presses (0: only on a key
    press) so that the command node's teleop timeout does not stop a held motion.
    """

    topic: str
    frame_id: str
    repeat_rate: float

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the offending key."""
        if not self.topic:
            raise ValueError("'topic' must be a non-empty topic name")
        if not (np.isfinite(self.repeat_rate) and self.repeat_rate >= 0):
            raise ValueError(f"'repeat_rate' must be finite and >= 0 [Hz], got {self.repeat_rate}")
