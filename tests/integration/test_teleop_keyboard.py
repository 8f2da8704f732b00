"""scripts/teleop_keyboard.py driven through a pseudo-terminal; an rclpy subscriber in the test checks the
TwistStamped messages on /ehm/cmd_vel, and the terminal modes are restored on exit."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import termios
import time

import pytest

from ehm.command.keyboard import KeyboardParams
from ehm.config import CONFIG_DIR, REPO_ROOT, load

SCRIPT = REPO_ROOT / "scripts" / "teleop_keyboard.py"
PYTHON = REPO_ROOT / ".venv" / "bin" / "python"
CONFIG = CONFIG_DIR / "teleop_keyboard.yaml"
TOPIC = "/ehm/cmd_vel"
WAIT = 15.0  # s, generous upper bound for discovery on a loaded machine


@pytest.mark.ros
@pytest.mark.timing          # the teleop graph runs in real time on the wall clock
@pytest.mark.timeout(120)
def test_keyboard_teleop_through_a_pty(monkeypatch):
    import rclpy
    from geometry_msgs.msg import TwistStamped

    speeds = load(KeyboardParams, CONFIG, "keyboard")
    # the worker's own ROS_DOMAIN_ID (tests/conftest.py) keeps other tests' /ehm/cmd_vel out of this one
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)

    master, slave = pty.openpty()
    modes_before = termios.tcgetattr(slave)
    proc = None
    ctx = rclpy.Context()
    node = None
    output = bytearray()
    received: list = []
    try:
        proc = subprocess.Popen([str(PYTHON), str(SCRIPT), "--repeat-rate", "20"], stdin=slave, stdout=slave,
                                stderr=slave, env=env, cwd=str(REPO_ROOT), start_new_session=True)
        rclpy.init(context=ctx)
        node = rclpy.create_node("test_teleop_keyboard", context=ctx)
        node.create_subscription(TwistStamped, TOPIC, received.append, 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def pump(until, timeout=WAIT, exited_ok=False):
            """Spin and drain the pty until ``until()`` is true; fail after ``timeout`` s, or as soon as the
            script has exited unless ``exited_ok`` (its last messages may still be on their way)."""
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
                while select.select([master], [], [], 0)[0]:
                    try:
                        output.extend(os.read(master, 4096))
                    except OSError:
                        break
                if until():
                    return
                if not exited_ok and proc.poll() is not None and not until():
                    time.sleep(0.2)
                    while select.select([master], [], [], 0)[0]:
                        try:
                            output.extend(os.read(master, 4096))
                        except OSError:
                            break
                    raise AssertionError(f"script exited early (code {proc.returncode}): "
                                         f"{output.decode(errors='replace')}")
            raise AssertionError(f"timed out; script output so far:\n{output.decode(errors='replace')}")

        def latest():
            return received[-1] if received else None

        def twist_is(vx, vz, wy):
            def check():
                m = latest()
                return m is not None and (m.twist.linear.x, m.twist.linear.z, m.twist.angular.y) == \
                    pytest.approx((vx, vz, wy), abs=1e-12)
            return check

        pump(lambda: b"Ctrl-C" in output and b"repeat 20 Hz" in output)  # help printed
        pump(lambda: len(received) > 0)                                   # connected, zero twist repeated
        assert twist_is(0.0, 0.0, 0.0)()
        msg = latest()
        assert msg.header.frame_id == "base_link"

        v, w = speeds.linear_speed, speeds.angular_speed
        os.write(master, b"w")
        pump(twist_is(v, 0.0, 0.0))
        os.write(master, b"r")
        pump(twist_is(v, v, 0.0))
        # the current twist is repeated between key presses (20 Hz requested; count loosely)
        n = len(received)
        pump(lambda: len(received) >= n + 5)
        assert twist_is(v, v, 0.0)()
        os.write(master, b"k")
        pump(twist_is(0.0, 0.0, 0.0))
        os.write(master, b"t")
        os.write(master, b"d")
        f = speeds.speed_factor
        pump(twist_is(0.0, 0.0, -w * f))
        pump(lambda: f"speed {v * f:.3f} m/s".encode() in output)          # status shows the speeds
        os.write(master, b"s")
        pump(twist_is(-v * f, 0.0, -w * f))
        os.write(master, b"\x03")                                          # Ctrl-C: quit
        pump(lambda: proc.poll() is not None)
        assert proc.returncode == 0, output.decode(errors="replace")
        pump(twist_is(0.0, 0.0, 0.0), timeout=5.0, exited_ok=True)         # last message: stop
        modes_after = termios.tcgetattr(slave)
        assert modes_after == modes_before                                 # terminal restored
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        os.close(master)
        os.close(slave)
