"""The repository is a colcon workspace: ``colcon build`` of msgs/ehm_msgs, msgs/tf2_msgs (ament_cmake) and
ehm (ament_python) against the ROS 2 Jazzy wheels in a temporary directory, then nodes run from the
install space with the environment of its ``setup.sh``.

Cost: one build of ≈ 70 CPU-seconds (ehm_msgs' generated C/C++/Python type support dominates), run with
two make jobs at niceness 10: on an idle 2-core machine ≈ 40 s, and the other xdist worker's tests keep
their CPU (the second make job only takes what they leave).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ehm.config import CONFIG_DIR
from ehm.rosparams import params_file
from ehm.sim.scenario import deep_merge, expand_variants, load_scenario_mapping

#: The build's own limit [s]: ≈ 40–60 s on an idle 2-core machine; on a machine shared with other heavy
#: work the niced build only gets what is left, so the limit is generous (the test's timeout a bit more).
BUILD_TIMEOUT = 840

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(BUILD_TIMEOUT + 60)]

REPO = Path(__file__).resolve().parents[2]
VENV = REPO / ".venv"
NODES = ("command_node", "planner_node", "controller_node", "actuation_node", "recorder_node", "description_node")


def _venv_python() -> str:
    return str(VENV / "bin" / "python") if VENV.exists() else sys.executable


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """Build the workspace once; returns (install dir, the environment of install/setup.sh)."""
    ws = tmp_path_factory.mktemp("colcon")
    prefix = str(VENV) if VENV.exists() else sys.prefix      # the wheels' prefix (share/<pkg>/cmake)
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)    # children run their own bootstrap (ROS_WHEELS.md)
    env.update(AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix, MAKEFLAGS="-j2",
               PATH=f"{prefix}/bin:{env.get('PATH', '')}")
    cmd = ["nice", "-n", "10", _venv_python(), "-c", "import sys; from colcon_core.command import main; sys.exit(main())", "--log-base", str(ws / "log"), "build",
           "--base-paths", str(REPO), str(REPO / "msgs"), "--build-base", str(ws / "build"),
           "--install-base", str(ws / "install"),
           "--cmake-args", f"-DPython3_EXECUTABLE={_venv_python()}", "-DBUILD_TESTING=OFF"]
    t0 = time.monotonic()
    p = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    print(f"colcon build: {time.monotonic() - t0:.1f} s")
    for pkg in ("ehm_msgs", "tf2_msgs", "ehm"):
        assert f"Finished <<< {pkg}" in p.stdout, p.stdout[-3000:]
    install = ws / "install"
    # the environment a user gets from `. install/setup.sh`
    dump = subprocess.run(["sh", "-c", f". '{install}/setup.sh' && env -0"], env=env, capture_output=True,
                          timeout=60, check=True).stdout.decode()
    run_env = dict(kv.split("=", 1) for kv in dump.split("\0") if "=" in kv)
    return install, run_env


def test_install_space_has_the_packages_and_the_node_executables(workspace):
    install, env = workspace
    for node in NODES:
        exe = install / "ehm" / "lib" / "ehm" / node
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    assert (install / "ehm" / "share" / "ament_index" / "resource_index" / "packages" / "ehm").is_file()
    assert (install / "ehm" / "share" / "ehm" / "package.xml").is_file()
    # Python takes ehm, ehm_msgs and tf2_msgs from the install space, not from the venv or the source tree
    code = ("import ehm, ehm_msgs, tf2_msgs; from ehm_msgs.action import FollowJointTrajectory; "
            "from tf2_msgs.msg import TFMessage; print(ehm.__file__); print(ehm_msgs.__file__); "
            "print(tf2_msgs.__file__); print(FollowJointTrajectory.Result.UNREACHABLE)")
    p = subprocess.run([_venv_python(), "-c", code], env=env, cwd="/", capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.split()
    for path in lines[:3]:
        assert path.startswith(str(install)), lines
    assert lines[3] == "-9"
    ament = env["AMENT_PREFIX_PATH"].split(os.pathsep)
    assert str(install / "ehm") in ament and str(install / "ehm_msgs") in ament


def _scenario(tmp_path) -> dict:
    """Case 1 with absolute config paths (a node of the install space has no config/ beside it)."""
    m = next(iter(expand_variants(load_scenario_mapping(CONFIG_DIR / "scenarios" / "case1_constrained.yaml")).values()))
    return deep_merge(m, {"duration": 0.5, "plant": {"machine": str(CONFIG_DIR / "machine" / "single_cylinder.yaml")},
                          "controller": {"params_file": str(CONFIG_DIR / "control" / "arc.yaml")}})


def test_installed_node_refuses_a_bad_params_file_with_exit_2(workspace, tmp_path):
    install, env = workspace
    f = tmp_path / "planner.yaml"
    f.write_text(yaml.safe_dump(params_file("/**", {"scenario": deep_merge(_scenario(tmp_path),
                                                                                {"controller": {"kind": "mpc"}}),
                                                        "node": {}})))
    p = subprocess.run([str(install / "ehm" / "lib" / "ehm" / "planner_node"), "--ros-args", "--params-file", str(f)],
                       env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "configuration error" in p.stderr and "controller.kind" in p.stderr


def test_installed_node_comes_up_on_the_graph_and_exits_cleanly(workspace, tmp_path):
    """The planner node from the install space joins the ROS graph (seen by name from this process, same
    domain) and exits 0 on SIGTERM."""
    import rclpy
    from rclpy.context import Context

    install, env = workspace
    f = tmp_path / "planner.yaml"
    f.write_text(yaml.safe_dump(params_file("/**", {"scenario": _scenario(tmp_path), "node": {}})))
    proc = subprocess.Popen([str(install / "ehm" / "lib" / "ehm" / "planner_node"), "--ros-args", "--params-file",
                             str(f)], env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctx = Context()
    rclpy.init(context=ctx)
    seen = False
    try:
        node = rclpy.create_node("colcon_probe", context=ctx)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and proc.poll() is None and not seen:
            seen = "planner" in node.get_node_names()
            time.sleep(0.2)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
    assert seen, (proc.returncode, err[-2000:])
    assert proc.returncode == 0, (proc.returncode, err[-2000:])
