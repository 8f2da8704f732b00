"""Optional numba compilation of the hot loops (plant integration, planner law).

The models are written once in plain Python; a few of them have a numba transcription that gives the
same bits (:mod:`ehm.plant.arm_kernel`, :mod:`ehm.planning.filter_kernel`). numba is a pinned dependency
but imported only on first use (about 0.3 s per process), and a configuration chooses per model:

* ``"python"`` — the reference model, always available;
* ``"numba"``  — the compiled transcription; an error if numba cannot be imported;
* ``"auto"``   — numba when it imports, else the Python model.

Compiled functions are cached on disk next to their source (numba's ``cache=True``), so only the first
process after a fresh checkout pays the compilation.
"""

from __future__ import annotations

#: Backends a model can be configured with.
BACKENDS = ("auto", "python", "numba")

#: None = import not tried yet, else (numba module or None, import exception or None).
_numba = None


def _import():
    global _numba
    if _numba is None:
        try:
            import numba
            _numba = (numba, None)
        except Exception as exc:  # noqa: BLE001 - any import failure means "not available"
            _numba = (None, exc)
    return _numba


def numba_available() -> bool:
    """True if numba imports."""
    return _import()[0] is not None


def numba_import_error() -> str:
    """Why numba is unavailable ('' if it is available)."""
    exc = _import()[1]
    return "" if exc is None else f"{type(exc).__name__}: {exc}"


def check_backend(backend: str) -> None:
    """Raise ValueError unless ``backend`` is one of :data:`BACKENDS`."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")


def use_compiled(backend: str, supported: bool = True, what: str = "this model") -> bool:
    """Whether to run the compiled transcription for configured ``backend``.

    ``supported`` tells whether the compiled code covers this configuration of the model. "auto" falls
    back to Python when numba is missing or the configuration is not supported; "numba" raises
    RuntimeError (numba missing) or ValueError (not supported) instead.
    """
    check_backend(backend)
    if backend == "python":
        return False
    if backend == "auto":
        return supported and numba_available()
    if not numba_available():
        raise RuntimeError(f"backend 'numba' for {what} needs numba ({numba_import_error()})")
    if not supported:
        raise ValueError(f"backend 'numba' is not available for {what}")
    return True


def import_numba():
    """The numba module (RuntimeError if it cannot be imported)."""
    numba = _import()[0]
    if numba is None:
        raise RuntimeError(f"compiled backend needs numba ({numba_import_error()})")
    return numba


def njit(*functions):
    """numba dispatchers of ``functions`` (no fastmath, Python error model, cached on disk).

    Raises RuntimeError if numba cannot be imported."""
    jit = import_numba().njit(cache=True, fastmath=False, error_model="python")
    return tuple(jit(f) for f in functions)
