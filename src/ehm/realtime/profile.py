"""The real-time profile of a node process on the wall clock (no ROS import).

What :func:`apply` does to the calling process, after its set-up (nodes built, middleware threads
started), in this order:

1. **CPU pinning** (``cpu``): every thread of the process onto one CPU (``os.sched_setaffinity`` per
   thread id). Needs no privilege.
2. **mlockall** (``lock_memory``): ``mlockall(MCL_CURRENT | MCL_FUTURE)`` through libc (ctypes), so that no
   page of the process is paged out or faulted in lazily during a control period. Needs CAP_IPC_LOCK or
   an RLIMIT_MEMLOCK above the process size.
3. **SCHED_FIFO** (``priority``): every thread of the process (the executor thread and the middleware's
   receive and event threads, which already exist at this point; threads started later inherit it) at
   the role's priority, so the 1 kHz chain preempts every ordinary (SCHED_OTHER) process at once instead
   of waiting for its time slice. Needs CAP_SYS_NICE or an RLIMIT_RTPRIO >= the priority.
4. **Garbage-collector discipline** (``gc_freeze``): ``gc.collect()``, ``gc.freeze()`` (everything
   allocated during set-up moves to the permanent generation and is never scanned again), then
   ``gc.disable()``: no cyclic collection can start inside a 1 kHz callback. Reference counting still
   frees all acyclic garbage at once; what the callbacks leave in cycles is collected by
   :func:`collect_young`, which a node may call where a pause costs nothing.

Where the OS refuses a step (EPERM), the process gets **one** warning naming what was refused and why,
and stays on the plain scheduler; pinning and the collector discipline still apply. A profile never
raises at run time.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import errno
import gc
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from ehm.config import CONFIG_DIR, from_mapping, load_yaml

#: Environment variable through which the runner hands a node process its role and the profile switch.
PROFILE_ENV = "EHM_RT_PROFILE"
#: The shipped profile.
DEFAULT_FILE = CONFIG_DIR / "realtime.yaml"

MCL_CURRENT = 1
MCL_FUTURE = 2


@dataclass(frozen=True)
class RealtimeProfile:
    """Real-time settings per process role (``config/realtime.yaml``, section ``profile``).

    enabled: apply anything at all. priority: SCHED_FIFO priority (1..99) per role; a role not listed
    stays on SCHED_OTHER. lock_memory: mlockall. gc_freeze: freeze + disable the cyclic collector after
    set-up. cpu: CPU per role, an index into the CPUs the process may use (negative counts from the end);
    a role not listed is not pinned.
    """

    enabled: bool = True
    priority: dict[str, int] = field(default_factory=dict)
    lock_memory: bool = True
    gc_freeze: bool = True
    cpu: dict[str, int] = field(default_factory=dict)

    def validate(self):
        for role, p in self.priority.items():
            if not isinstance(p, int) or isinstance(p, bool) or not 1 <= p <= 99:
                raise ValueError(f"priority.{role} must be an integer in 1..99 (SCHED_FIFO), got {p!r}")
        for role, c in self.cpu.items():
            if not isinstance(c, int) or isinstance(c, bool):
                raise ValueError(f"cpu.{role} must be an integer CPU index, got {c!r}")


def load_profile(path: str | Path = DEFAULT_FILE) -> RealtimeProfile:
    """The profile of ``path`` (section ``profile``); ConfigError naming the key if bad."""
    data = load_yaml(path).get("profile", {})
    return from_mapping(RealtimeProfile, data, "profile")


@dataclass
class Applied:
    """What :func:`apply` did: each field True only if that step took effect."""

    role: str
    fifo_priority: int = 0
    memory_locked: bool = False
    gc_frozen: bool = False
    cpu: int | None = None
    refused: list[str] = dataclasses.field(default_factory=list)

    def summary(self) -> str:
        parts = [f"SCHED_FIFO {self.fifo_priority}" if self.fifo_priority else "SCHED_OTHER",
                 "mlockall" if self.memory_locked else "memory not locked",
                 "gc frozen+disabled" if self.gc_frozen else "gc as usual",
                 f"CPU {self.cpu}" if self.cpu is not None else "not pinned"]
        return f"real-time profile ({self.role}): " + ", ".join(parts)


def thread_ids() -> list[int]:
    """Thread ids of this process (Linux /proc; just the process id elsewhere)."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [0]


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def lock_memory() -> None:
    """mlockall(MCL_CURRENT | MCL_FUTURE); OSError with the errno if refused."""
    libc = _libc()
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        e = ctypes.get_errno()
        raise OSError(e, os.strerror(e))


def set_fifo(priority: int, tids: list[int]) -> None:
    """SCHED_FIFO at ``priority`` for every thread in ``tids``; PermissionError if refused. A thread that
    has ended meanwhile is skipped."""
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            continue


def set_cpu(cpu: int, tids: list[int]) -> None:
    for tid in tids:
        try:
            os.sched_setaffinity(tid, {cpu})
        except ProcessLookupError:
            continue


def fifo_permitted(priority: int = 1) -> bool:
    """True if this process may switch itself to SCHED_FIFO at ``priority`` (tried, then undone)."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError):
        return False
    os.sched_setscheduler(0, policy, param)
    return True


def resolve_cpu(index: int, available: set[int] | None = None) -> int | None:
    """The CPU of a profile index among the CPUs this process may use (None if out of range)."""
    cpus = sorted(available if available is not None else os.sched_getaffinity(0))
    if not cpus or not -len(cpus) <= index < len(cpus):
        return None
    return cpus[index]


def apply(profile: RealtimeProfile, role: str, warn: Callable[[str], None] | None = None,
          info: Callable[[str], None] | None = None) -> Applied:
    """Apply ``profile`` for ``role`` to this process (see the module docstring). Refusals by the OS give
    one call of ``warn`` (default: print to stderr); the summary goes to ``info`` if given."""
    import sys

    done = Applied(role)
    if not profile.enabled:
        return done
    tids = thread_ids()
    cpu_index = profile.cpu.get(role)
    if cpu_index is not None and hasattr(os, "sched_setaffinity"):
        cpu = resolve_cpu(cpu_index)
        if cpu is not None:
            set_cpu(cpu, tids)
            done.cpu = cpu
    if profile.lock_memory:
        try:
            lock_memory()
            done.memory_locked = True
        except OSError as exc:
            done.refused.append(f"mlockall ({errno.errorcode.get(exc.errno, exc.errno)}: {exc.strerror})")
    prio = profile.priority.get(role)
    if prio:
        try:
            set_fifo(prio, tids)
            done.fifo_priority = prio
        except (PermissionError, OSError) as exc:
            done.refused.append(f"SCHED_FIFO {prio} ({exc.strerror or exc})")
    if profile.gc_freeze:
        gc.collect()
        gc.freeze()
        gc.disable()
        done.gc_frozen = True
    if done.refused:
        msg = (f"real-time profile ({role}) not permitted here: {', '.join(done.refused)} refused by the OS; "
               "running on the plain scheduler (run as root, or grant CAP_SYS_NICE/CAP_IPC_LOCK or "
               "raise RLIMIT_RTPRIO/RLIMIT_MEMLOCK; scripts/run.py --no-rt-profile switches the profile off)")
        (warn or (lambda m: print(f"[ehm] warning: {m}", file=sys.stderr, flush=True)))(msg)
    if info is not None:
        info(done.summary())
    return done


def collect_young() -> int:
    """Collect the youngest generation now (a node calls it where a pause costs nothing); returns the
    number of unreachable objects found."""
    return gc.collect(0)


def from_environment(env: Mapping[str, str] | None = None) -> tuple[RealtimeProfile, str] | None:
    """(profile, role) handed to this process by the runner through ``EHM_RT_PROFILE`` =
    ``role[:path]`` (the shipped profile if no path), or None if the variable is unset or empty."""
    value = (os.environ if env is None else env).get(PROFILE_ENV, "")
    if not value:
        return None
    role, _, path = value.partition(":")
    return load_profile(path or DEFAULT_FILE), role


#: Environment variable with the highest SCHED_FIFO priority a profile may give (a run over CAN: below the bridge).
PRIORITY_CAP_ENV = "EHM_RT_PRIORITY_CAP"


def capped(profile: RealtimeProfile, cap: int) -> RealtimeProfile:
    """``profile`` with its priorities scaled into 1..cap, their order kept (the highest becomes ``cap``)."""
    if not profile.priority or cap >= max(profile.priority.values()):
        return profile
    top = max(profile.priority.values())
    return dataclasses.replace(profile, priority={r: max(1, p * cap // top) for r, p in profile.priority.items()})


def apply_from_environment(warn=None, info=None) -> Applied | None:
    """:func:`apply` with what :func:`from_environment` finds (nothing if the variable is unset), its
    priorities capped by ``EHM_RT_PRIORITY_CAP`` if set."""
    found = from_environment()
    if found is None:
        return None
    profile, role = found
    cap = os.environ.get(PRIORITY_CAP_ENV, "")
    if cap.isdigit() and int(cap) >= 1:
        profile = capped(profile, int(cap))
    return apply(profile, role, warn, info)
