"""Start the ehm node graph for a scenario as separate processes, record it, and stop it cleanly.

For each run of a scenario (its variants, or the scenario itself) the runner

1. writes each node's ``ros__parameters`` (``{scenario: <run>, node: <options>}``) to
   ``<out>/params/<node>.yaml``, keyed ``/**`` (the file is the node's whatever its name and namespace);
2. starts the command, planner, controller, actuation and recorder nodes as separate processes
   (``python -m ehm.nodes.<node> --ros-args -r __ns:=<namespace> --params-file ...``; namespace default
   ``/ehm``), logs in ``<out>/logs/``;
3. shows progress (sim time / total) from the actuation node's progress lines;
4. when the actuation node has finished the run, stops every node with SIGINT (SIGKILL after a grace
   period), the recorder last: each producer first waits until its subscribers acknowledged what it
   published, so the bag is complete even when the recorder is behind; on Ctrl-C it stops everything the
   same way;
5. reports any node that died, and returns non-zero if one did.

The managed nodes (controller and actuation: ROS 2 lifecycle, :mod:`ehm.nodes.managed`; over CAN the
controller only) start unconfigured with valves neutral; a lifecycle manager process
(:mod:`ehm.nodes.lifecycle_manager`, log ``<out>/logs/lifecycle.log``) configures and activates them, the
controller first, before the lockstep can start, and deactivates them when the run is stopped (it is
stopped first). A node stuck in a transition (no answer within ``LIFECYCLE_TRANSITION_TIMEOUT``) or failing
one is reported by name and transition and ends the run (non-zero).

No ROS import here (the nodes are child processes).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ehm.config import REPO_ROOT
from ehm.nodes import PROGRESS_PREFIX, SUPERVISOR_ENV  # noqa: F401 (PROGRESS_PREFIX: public here too)
from ehm.rosparams import params_file
from ehm.sim.scenario import expand_variants, load_scenario_mapping, resolve_scenario, scenario_from_mapping
from ehm.nodes.topics import tool_reads
from ehm.sim.schedule import wait_for_conditions  # noqa: F401 (derived from the schedule; public here too)

NODES = ("recorder", "command", "planner", "controller", "actuation")
#: Started beside them unless a run is made without it (outside the lockstep chain, like the recorder):
#: the machine for ROS tools (/joint_states, /tf, /tf_static, /robot_description, markers).
TOOL_NODES = ("description",)


@dataclass
class RunResult:
    name: str
    bag: Path
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    died: list[str] = field(default_factory=list)
    wall_time: float = 0.0
    sim_time: float = 0.0
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        return not self.died and not self.interrupted and self.exit_codes.get("actuation") == 0


def realtime_wait_for(record: bool, scenario, extra_readers=()) -> list[str]:
    """Subscriber counts the real-time actuation node (or the CAN bridge node in its place) waits for
    before it starts a real-time run (else the first seconds ran with no planner, valves neutral):
    :func:`ehm.sim.schedule.realtime_wait_for_conditions`."""
    from ehm.sim.schedule import realtime_wait_for_conditions

    return realtime_wait_for_conditions(record, scenario, extra_readers)


#: Wall time [s] a managed node has to answer one lifecycle transition before it is reported stuck in it.
LIFECYCLE_TRANSITION_TIMEOUT = 10.0


def managed_nodes(scenario) -> tuple[str, ...]:
    """The graph's managed (lifecycle) nodes in activation order: the controller, then the actuation node
    (not over CAN: the bridge node in its place is not managed)."""
    from ehm.sim.stops import MANAGED_LAYERS

    return tuple(n for n in MANAGED_LAYERS if not (n == "actuation" and scenario.actuation.kind == "can"))


#: Scheduling niceness per node process. The recorder is outside the lockstep chain: on a busy machine it
#: yields the CPU to the nodes the tick waits for and catches up from its 10 s keep-last history (a
#: recorder that falls further behind loses its oldest messages, never slows the control loop).
NICENESS = {"recorder": 10, "description": 10}
#: Nodes that get the real-time profile (config/realtime.yaml) in real-time mode: the 1 kHz chain and the
#: layers above it (not in a run over CAN, see GraphRun.profiled).
PROFILE_NODES = ("actuation", "controller", "planner", "command")


def pinned_cpus(pin: bool) -> dict[str, set[int]]:
    """CPU affinity of the lockstep chain's two processes: the actuation and controller nodes each on a
    CPU of their own (the first two this process may use), the other nodes free. Measured on 2 cores:
    case 1 from 2.2× to 2.5–2.6× real time (scripts/bench_graph.py): each hop then wakes a process that
    is already on its CPU, and the other nodes cannot preempt both. Empty if ``pin`` is False or fewer
    than two CPUs are available."""
    if not pin or not hasattr(os, "sched_getaffinity"):
        return {}
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return {}
    return {"actuation": {cpus[0]}, "controller": {cpus[1]}}


#: Wait [s] for a node process to be reaped after its SIGKILL at the stop, before the runner goes on without it.
KILL_WAIT = 10.0
#: Wait [s] after asking node processes for their stacks (SIGUSR1) before going on (faulthandler writes them
#: from a signal handler at once; this covers a loaded machine).
STACK_DUMP_WAIT = 0.5


def _child_setup(nice: int, cpus: set[int] | None):
    def setup():
        if nice:
            os.nice(nice)
        if cpus:
            os.sched_setaffinity(0, cpus)
    return setup


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


#: Fast DDS XML defaults of the graph's processes (see the file's comment), unless the user sets their own.
FASTDDS_PROFILES = REPO_ROOT / "config" / "middleware" / "fastdds_profiles.xml"


def node_env(domain_id: int | None = None) -> dict:
    env = os.environ.copy()
    # The child must run its own ros-wheels bootstrap with this venv's libraries (ROS_WHEELS.md).
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_DOMAIN_ID", "42")
    env["PYTHONUNBUFFERED"] = "1"
    if not env.get("FASTRTPS_DEFAULT_PROFILES_FILE") and not env.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILES)   # the graph's middleware tuning
    env[SUPERVISOR_ENV] = str(os.getpid())   # the nodes exit if this supervisor disappears (ehm.nodes.common)
    return env


#: Environment of a graph spread over several hosts (network namespaces): the traffic goes over UDP on
#: the hosts' subnet (no shared-memory shortcut between processes of one machine), discovery on the subnet.
HOSTS_ENV = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}


def host_command(netns: str | None, argv: list[str]) -> list[str]:
    """``argv`` run inside network namespace ``netns`` (``ip netns exec`` replaces itself by the command:
    the PID, signals and the process group stay those of the node), or as it is for None."""
    return argv if not netns else ["ip", "netns", "exec", netns, *argv]


def python_executable() -> str:
    venv_py = REPO_ROOT / ".venv" / "bin" / "python"
    return str(venv_py) if venv_py.exists() else sys.executable


class GraphRun:
    """One run of the graph (one variant)."""

    #: [s wall] a managed node has to answer one lifecycle transition (see LIFECYCLE_TRANSITION_TIMEOUT)
    lifecycle_transition_timeout = LIFECYCLE_TRANSITION_TIMEOUT

    def __init__(self, name: str, mapping: dict, out: Path, record: bool = True, executor: str = "single",
                 domain_id: int | None = None, extra_node_options: dict | None = None, pin: bool = True,
                 description: bool = True, hosts: dict[str, str] | None = None, namespace: str | None = None,
                 rt_profile: bool | str = True, observers: tuple[str, ...] = (), compose: tuple[str, ...] = ()):
        self.name = name
        #: tool processes started beside the graph that read its topics (keys of TOOL_READS, e.g. the live
        #: view's "live_bridge"): their reads are counted in the start conditions like the description node's
        try:
            tool_reads(observers)
        except ValueError as exc:
            raise ValueError(f"observers: {exc}") from None
        self.observers = tuple(observers)
        from ehm.sim.schedule import DEFAULT_NAMESPACE, check_namespace

        #: the ROS namespace of the whole graph (topics /<namespace>/cylinder_states, ..., nodes /<namespace>/controller)
        self.namespace = check_namespace(namespace) if namespace else DEFAULT_NAMESPACE
        #: real-time mode: hand the nodes of PROFILE_NODES the real-time profile (ehm.realtime.profile):
        #: True the shipped one (config/realtime.yaml), a path another profile file, False none
        self.rt_profile = rt_profile
        #: node -> network namespace it runs in (``ip netns exec``), see :func:`host_command`
        self.hosts = dict(hosts or {})
        unknown = sorted(set(self.hosts) - set(NODES + TOOL_NODES))
        if unknown:
            raise ValueError(f"hosts: unknown node(s) {unknown}; nodes: {list(NODES + TOOL_NODES)}")
        self.description = description
        self.mapping = mapping
        #: nodes run in one process on one executor (ehm.nodes.container), e.g. ("controller", "actuation")
        self.compose: tuple[str, ...] = ()
        #: what the nodes receive: the run with its files inline (a node needs no config/ checkout)
        self.resolved = resolve_scenario(mapping)
        self.scenario = scenario_from_mapping(self.resolved)
        if compose:
            self.compose = self._check_compose(compose)
        # validate everything before starting anything: build the run's core objects once (~0.1 s)
        from ehm.sim.loop import ClosedLoop

        ClosedLoop(self.scenario)
        if description:   # and the machine description (its files), which the description node builds
            from ehm.description.view import DescriptionConfig, build_view
            from ehm.sim import build

            with build.section("description"):
                build_view(self.scenario, DescriptionConfig().visual)
        self.out = Path(out)
        self.record = record
        self.executor = executor
        self.domain_id = domain_id
        self.extra = extra_node_options or {}
        self.pin = pin
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        #: nodes that did not exit within the grace period after the final SIGINT (killed)
        self.hung_at_stop: list[str] = []

    def _check_compose(self, compose) -> tuple[str, ...]:
        """The composed group in the chain's order (ehm.nodes.container.check_group); ValueError where it
        cannot run: over CAN the actuation node's place is the bridge's, and one process has one host."""
        from ehm.nodes.container import COMPOSABLE, check_group

        group = check_group(compose)
        if "actuation" in group and self.scenario.actuation.kind == "can":
            raise ValueError("compose: over CAN the bridge node takes the actuation node's place and keeps a "
                             "process of its own")
        if len({self.hosts.get(n) for n in group}) > 1:
            raise ValueError(f"compose: the nodes of {list(group)} are given different hosts: one process "
                             "runs on one host")
        return tuple(n for n in COMPOSABLE if n in group)

    def group_profile_node(self) -> str:
        """The node whose real-time profile the composed process takes: the first of the group in the
        chain's order (PROFILE_NODES: actuation, controller, planner, command)."""
        return next(n for n in PROFILE_NODES if n in self.compose)

    def _tool_reads(self) -> list[str]:
        """Ports read outside the schedule: by the description node (if started) and the observers."""
        return tool_reads((TOOL_NODES if self.description else ()) + self.observers)

    def _write_params(self) -> dict[str, Path]:
        pdir = self.out / "params"
        pdir.mkdir(parents=True, exist_ok=True)
        files = {}
        for node in NODES + (TOOL_NODES if self.description else ()):
            if node == "recorder":
                if not self.record:
                    continue
                cfg = {"output": str(self.out / "bag"), "executor": self.executor,
                       "best_effort": bool(self.extra.get("all", {}).get("best_effort", False)),
                       "run": {"name": self.name, "scenario": self.resolved}}   # the bag's run record
            else:
                opts = {"executor": self.executor, **self.extra.get("all", {}), **self.extra.get(node, {})}
                tools = self._tool_reads()
                if node in NODES and self.scenario.mode == "sim":
                    # the actuation node starts the lockstep on these; every layer node also waits for its
                    # own publishers to have matched them before its first output (LayerNode._first_act)
                    opts.setdefault("wait_for", wait_for_conditions(self.record, self.scenario, tools))
                elif node == "actuation":   # real time (direct or over CAN) starts once the graph is up
                    opts.setdefault("wait_for", realtime_wait_for(self.record, self.scenario, tools))
                    if self.scenario.actuation.kind != "can":
                        opts.setdefault("period_record", str(self.out / "periods.npz"))
                    else:   # the bridge is not managed: its run starts once the managed nodes are active
                        opts.setdefault("wait_for_active", list(managed_nodes(self.scenario)))
                if node in managed_nodes(self.scenario):
                    opts.setdefault("managed", True)   # activated by the lifecycle manager (start())
                cfg = {"scenario": self.resolved, "node": opts}
            f = pdir / f"{node}.yaml"
            # keyed /** (any node name, any namespace): the file is passed to this node's process only, so a
            # node renamed (__node:=) or namespaced (__ns:=) still gets it, and so does the CAN bridge node
            # in the actuation node's place
            # a composed node's file is read by every node of its process: keyed by the node's name there
            key = f"/**/{node}" if node in self.compose else "/**"
            f.write_text(yaml.safe_dump(params_file(key, cfg), sort_keys=False))
            files[node] = f
        return files

    def start(self) -> None:
        if self.out.exists():
            shutil.rmtree(self.out)
        (self.out / "logs").mkdir(parents=True)
        files = self._write_params()
        (self.out / "scenario.yaml").write_text(yaml.safe_dump(self.mapping, sort_keys=False))
        env = node_env(self.domain_id)
        if self.hosts:
            env.update(HOSTS_ENV)
        py = python_executable()
        pins = pinned_cpus(self.pin)
        module = {node: node for node in files}
        if self.scenario.actuation.kind == "can":   # bridge node (+ simulated ECU) in the actuation node's place
            from ehm.hardware.launch import role_module, start_can_processes

            start_can_processes(self, env, py)
            module = {node: role_module(node, self.scenario) for node in files}
        for node, f in files.items():
            if node in self.compose:
                if node == self.compose[0]:
                    self._start_container(py, env, files)
                continue
            log = self.out / "logs" / f"{node}.log"
            self.logs[node] = log
            fh = open(log, "wb")  # noqa: SIM115 - closed in stop()
            nice, cpus = NICENESS.get(node, 0), pins.get(node)
            self.procs[node] = subprocess.Popen(
                host_command(self.hosts.get(node),
                             [py, "-m", f"ehm.nodes.{module[node]}", "--ros-args", "-r",
                              f"__ns:={self.namespace}", "--params-file", str(f)]),
                stdout=fh, stderr=subprocess.STDOUT, env=self._profile_env(env, node), cwd=str(REPO_ROOT),
                start_new_session=True, preexec_fn=_child_setup(nice, cpus) if (nice or cpus) else None)
            fh.close()
        self._start_lifecycle_manager(py, env)

    def _profile_env(self, env: dict, node: str) -> dict:
        """``env`` plus the real-time profile of ``node`` where it gets one (:meth:`profiled`)."""
        if not self.profiled(node):
            return env
        from ehm.realtime.profile import PRIORITY_CAP_ENV, PROFILE_ENV

        out = {**env, PROFILE_ENV: node if self.rt_profile is True else f"{node}:{self.rt_profile}"}
        if self.priority_cap() is not None:
            out[PRIORITY_CAP_ENV] = str(self.priority_cap())
        return out

    def _start_container(self, py: str, env: dict, files: dict) -> None:
        """The composed group in one process (ehm.nodes.container): one Popen, one log, under each node's
        name in procs and logs; each node's parameters file is keyed by its name (_write_params: every file
        is read by every node of the process); profiled as the group's first node in the chain's order. Not pinned: pinned
        to one CPU, the middleware's receive threads of the process (SCHED_FIFO too) queued behind its 1 kHz
        loop there (case 1, controller + actuation composed, 6 s: controller ticks up to 6 ms apart and a
        50 ms stale plan; unpinned: ≤ 3 ms, none)."""
        group, lead = self.compose, self.group_profile_node()
        args = [a for node in group for a in ("--params-file", str(files[node]))]
        log = self.out / "logs" / f"{'+'.join(group)}.log"
        with open(log, "wb") as fh:
            proc = subprocess.Popen(
                host_command(self.hosts.get(lead),
                             [py, "-m", "ehm.nodes.container", *group, "--ros-args", "-r",
                              f"__ns:={self.namespace}", *args]),
                stdout=fh, stderr=subprocess.STDOUT, env=self._profile_env(env, lead), cwd=str(REPO_ROOT),
                start_new_session=True)
        for node in group:
            self.procs[node], self.logs[node] = proc, log

    def _start_lifecycle_manager(self, py: str, env: dict) -> None:
        """The process that configures and activates the managed nodes (on the controller's host)."""
        from ehm.nodes.graph import NodeOptions

        managed = [n for n in managed_nodes(self.scenario) if n in self.procs]
        if not managed:
            return
        start_timeout = max(float({**self.extra.get("all", {}), **self.extra.get(n, {})}.get(
            "startup_timeout", NodeOptions.startup_timeout)) for n in managed)
        log = self.out / "logs" / "lifecycle.log"
        self.logs["lifecycle"] = log
        with open(log, "wb") as fh:
            self.procs["lifecycle"] = subprocess.Popen(
                host_command(self.hosts.get("controller"),
                             [py, "-m", "ehm.nodes.lifecycle_manager", "--nodes", *managed,
                              "--start-timeout", str(start_timeout),
                              "--transition-timeout", str(self.lifecycle_transition_timeout),
                              "--ros-args", "-r", f"__ns:={self.namespace}"]),
                stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=str(REPO_ROOT), start_new_session=True)

    def lifecycle_errors(self) -> list[str]:
        """The error lines of the lifecycle manager (a node stuck in or failing a transition)."""
        log = self.logs.get("lifecycle")
        try:
            text = log.read_text(errors="replace") if log is not None else ""
        except OSError:
            return []
        return [ln.strip() for ln in text.splitlines() if "[lifecycle] error:" in ln]

    def profiled(self, node: str) -> bool:
        """Whether ``node`` gets the real-time profile: real-time mode, profile on, a node of the chain (not the
        CAN bridge node, which has its own priority). Over CAN the profile's priorities are capped below the
        bridge's (:meth:`priority_cap`)."""
        return (bool(self.rt_profile) and self.scenario.mode != "sim" and node in PROFILE_NODES
                and not (node == "actuation" and self.scenario.actuation.kind == "can"))

    def priority_cap(self) -> int | None:
        """Over CAN: the highest priority a profiled node may take, one below the bridge's SCHED_FIFO
        (actuation.bridge_fifo; the simulated ECU is above it). With the profile's own priorities the
        planner (60) and controller (80) starved the bridge (40): the ECU lost its heartbeat and the 9 s run
        stalled past 300 s; on the plain scheduler they were starved themselves (RMS 122 mm)."""
        if self.scenario.actuation.kind != "can":
            return None
        return max(1, int(self.scenario.actuation.bridge_fifo) - 1)

    def started(self) -> bool:
        """True once the actuation node has started the run (lockstep: the graph was complete)."""
        log = self.logs.get("actuation")
        try:
            return log is not None and b"graph ready" in log.read_bytes()[:65536]
        except OSError:
            return False

    def progress(self) -> float:
        """Latest sim time [s] reported by the actuation node (0 if none yet)."""
        log = self.logs.get("actuation")
        if log is None or not log.exists():
            return 0.0
        try:
            with open(log, "rb") as fh:
                fh.seek(max(0, log.stat().st_size - 4096))
                tail = fh.read().decode(errors="replace")
        except OSError:
            return 0.0
        for line in reversed(tail.splitlines()):
            i = line.find(PROGRESS_PREFIX)
            if i >= 0:
                try:
                    return float(line[i + len(PROGRESS_PREFIX):].split()[0])
                except (ValueError, IndexError):
                    pass
        return 0.0

    def stop(self, grace: float = 5.0) -> None:
        """Stop every node with SIGINT, the recorder last: each producer waits at its shutdown until its
        subscribers acknowledged what it published (``process.SHUTDOWN_ACK_TIMEOUT``), so the recorder,
        stopped only once they are gone, takes every message of the run in its final poll. A node still
        running ``grace`` [s] after its SIGINT is killed (SIGKILL) and listed in ``hung_at_stop``."""
        if "lifecycle" in self.procs:   # first: it deactivates the managed nodes (valves neutral)
            self._stop_group(["lifecycle"], grace)
        first = [n for n in self.procs if n not in ("recorder", "lifecycle")]
        self._stop_group(first, grace)
        self._stop_group([n for n in self.procs if n not in first], grace)

    def _stop_group(self, nodes: list[str], grace: float) -> None:
        for node in nodes:
            p = self.procs[node]
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        for node in nodes:
            p = self.procs[node]
            while p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
        hung = [n for n in nodes if self.procs[n].poll() is None]
        if hung:
            self.dump_stacks(hung)
        for node in nodes:
            p = self.procs[node]
            if p.poll() is None:
                self.hung_at_stop.append(node)
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                try:
                    p.wait(KILL_WAIT)
                except subprocess.TimeoutExpired:   # not reaped (a process in the kernel): say so, go on
                    print(f"[run] warning: node '{node}' (pid {p.pid}) still there {KILL_WAIT} s after SIGKILL",
                          file=sys.stderr, flush=True)

    def dump_stacks(self, nodes) -> None:
        """SIGUSR1 to the processes of ``nodes`` that still run: each writes every thread's stack to its
        log (faulthandler, ehm.nodes.process), which says where a node that did not go on waits; then a
        moment for the writes."""
        asked, pids = [], set()
        for node in nodes:
            p = self.procs.get(node)
            if p is not None and p.poll() is None:
                asked.append(node)
                if p.pid in pids:   # a composed process: asked once
                    continue
                pids.add(p.pid)
                try:
                    os.kill(p.pid, signal.SIGUSR1)
                except ProcessLookupError:
                    asked.pop()
        if asked:
            time.sleep(STACK_DUMP_WAIT)
            print(f"[run] stacks of {asked} written to their logs", file=sys.stderr, flush=True)

    def run(self, timeout: float | None = None, show_progress: bool = True, drain: float = 1.0,
            hook=None) -> RunResult:
        """Start, supervise and stop the graph. ``hook(self, sim_time)`` is called every poll (tests use it
        to inject faults)."""
        res = RunResult(self.name, self.out / "bag")
        total = self.scenario.duration
        t0 = time.monotonic()
        self.start()
        finished_codes: dict[str, int] = {}
        last_print = 0.0
        # SIGTERM (kill, a CI timeout) stops the nodes like Ctrl-C does instead of orphaning them
        previous = signal.signal(signal.SIGTERM, _terminate) \
            if threading.current_thread() is threading.main_thread() else None
        try:
            while True:
                for node, p in self.procs.items():
                    code = p.poll()
                    if code is not None and node not in finished_codes:
                        finished_codes[node] = code
                        if node != "actuation" and code != 0:
                            res.died.append(node)
                            print(f"\n[run] node '{node}' died (exit code {code}); see {self.logs[node]}",
                                  file=sys.stderr, flush=True)
                            for line in self.lifecycle_errors() if node == "lifecycle" else ():
                                print(f"[run] {line}", file=sys.stderr, flush=True)
                if "actuation" in finished_codes:
                    break
                if "lifecycle" in res.died:
                    print("[run] the managed nodes are not active: stopping the run", file=sys.stderr)
                    break
                if res.died and not self.started():
                    print("[run] a node died before the lockstep started: stopping the run", file=sys.stderr)
                    break
                now = time.monotonic()
                if hook is not None:
                    hook(self, self.progress())
                if timeout is not None and now - t0 > timeout:
                    print(f"\n[run] timeout after {timeout:.0f} s", file=sys.stderr)
                    self.dump_stacks(list(self.procs))
                    res.died.append("timeout")
                    break
                tty = sys.stdout.isatty()
                if show_progress and now - last_print > (0.5 if tty else 5.0):
                    last_print = now
                    t = self.progress()
                    line = f"[run] {self.name}: sim time {t:7.2f} / {total:.2f} s ({now - t0:6.1f} s wall)"
                    print(f"\r{line}" if tty else line, end="" if tty else "\n", flush=True)
                time.sleep(0.05)
            if finished_codes.get("actuation", 1) == 0:
                time.sleep(drain)   # let the recorder write the last messages
        except KeyboardInterrupt:
            res.interrupted = True
            print("\n[run] interrupted: stopping all nodes", file=sys.stderr)
        finally:
            self.stop()
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
        for node, p in self.procs.items():
            res.exit_codes[node] = finished_codes.get(node, p.returncode)
            if node in self.hung_at_stop and node not in finished_codes:
                # the run itself completed; only the middleware's shutdown hung: warn, do not fail the run
                print(f"[run] warning: node '{node}' hung at shutdown and was killed", file=sys.stderr)
                res.exit_codes[node] = 0
                continue
            if node not in finished_codes and node != "actuation" and p.returncode not in (0, None, -2):
                res.died.append(node)
        if res.exit_codes.get("actuation") not in (0,):
            if "actuation" not in res.died:
                res.died.append("actuation")
        res.wall_time = time.monotonic() - t0
        res.sim_time = self.progress()
        if show_progress:
            print(f"\r[run] {self.name}: done, {res.sim_time:.2f} s sim in {res.wall_time:.1f} s wall"
                  f"{'' if res.ok else ' — FAILED: ' + ', '.join(res.died)}" + " " * 10, flush=True)
        return res


    def run_single_process(self, timeout: float | None = None) -> RunResult:
        """The same graph with all nodes in this process (one executor): faster, for batch runs."""
        from ehm.nodes.inprocess import run_inprocess

        res = RunResult(self.name, self.out / "bag")
        if self.out.exists():
            shutil.rmtree(self.out)
        self.out.mkdir(parents=True)
        self._write_params()
        (self.out / "scenario.yaml").write_text(yaml.safe_dump(self.mapping, sort_keys=False))
        t0 = time.monotonic()
        if self.domain_id is not None:
            os.environ["ROS_DOMAIN_ID"] = str(self.domain_id)
        ok = run_inprocess(self.mapping, res.bag if self.record else None, self.executor,
                           timeout=timeout or 3600.0, node_options=self.extra, run_name=self.name,
                           description=self.description, namespace=self.namespace, observers=self.observers)
        res.wall_time = time.monotonic() - t0
        res.sim_time = self.scenario.duration if ok else 0.0
        res.exit_codes = {"graph": 0 if ok else 1, "actuation": 0 if ok else 1}
        if not ok:
            res.died.append("timeout")
        return res


def run_scenario_file(path, out: str | Path | None = None, variants: list[str] | None = None,
                      record: bool = True, executor: str = "events", timeout: float | None = None,
                      show_progress: bool = True, overrides: dict | None = None,
                      domain_id: int | None = None, single_process: bool = False,
                      node_options: dict | None = None, pin: bool = True,
                      description: bool = True, hosts: dict[str, str] | None = None,
                      namespace: str | None = None, rt_profile: bool = True,
                      observers: tuple[str, ...] = (), compose: tuple[str, ...] = ()) -> list[RunResult]:
    """Run every selected variant of a scenario file; bags under ``out`` (default bags/<name>); the graph
    under ROS namespace ``namespace`` (default /ehm); ``observers``: tool processes already reading the
    graph's topics (keys of TOOL_READS, e.g. "live_bridge"), counted in the start conditions; ``compose``:
    nodes run in one process on one executor (ehm.nodes.container)."""
    from ehm.sim.scenario import deep_merge

    data = load_scenario_mapping(path)
    if overrides:
        data = deep_merge(data, overrides)
    runs = expand_variants(data)
    name = str(data.get("name", Path(path).stem))
    base = Path(out) if out is not None else REPO_ROOT / "bags" / name
    selected = variants or list(runs)
    unknown = [v for v in selected if v not in runs]
    if unknown:
        raise ValueError(f"unknown variant(s) {unknown}; the scenario has {list(runs)}")
    if hosts and single_process:
        raise ValueError("hosts (network namespaces) need one process per node: not with single_process")
    if compose and single_process:
        raise ValueError("compose groups nodes of the separate-process graph: not with single_process, "
                         "where every node shares one process already")
    results = []
    single = len(runs) == 1
    for v in selected:
        g = GraphRun(v, runs[v], base if single else base / v, record=record, executor=executor,
                     domain_id=domain_id, extra_node_options=node_options, pin=pin, description=description,
                     hosts=hosts, namespace=namespace, rt_profile=rt_profile, observers=observers,
                     compose=compose)
        if single_process:
            results.append(g.run_single_process(timeout=timeout))
        else:
            results.append(g.run(timeout=timeout, show_progress=show_progress))
        if results[-1].interrupted:
            break
    return results
