"""SAC's and TD3's update in C++ (update.cpp), built once per machine into a torch extension.

An update of rl-zoo's MuJoCo networks is matrix products plus some 170 (TD3) to 300 (SAC)
small ops; from Python each small op costs its dispatch and autograd's bookkeeping, about a
third of the update on one core. update.cpp runs the same ATen kernels with the backward
written out (checked against autograd by tests/service/test_native_update.py: the same losses,
weights equal to float rounding), one Python call per update; on more than one torch thread it
runs the twin critics one per thread, and any thread count gives the same bits
(`thread_count_invariant()`: where torch's BLAS is not MKL that is not held). It is compiled
on first use with the system C++ compiler and ninja against the installed torch, into the
cache directory the guard's hot path uses (`SIMGUARD_NATIVE_DIR`, detectors/native), keyed by
the source, torch's version, the interpreter's and the build flags; a build found there needs
no compiler. A container builds it at image build time (`python -m service.learner.native`).
Where it cannot be built, `load()` returns the reason and the learners run their Python
update: the same update, other float rounding, so a run keeps the numerics it started with
only on a machine that has the same backend.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import logging
import os
import shutil
import sys
import tempfile
from pathlib import Path
from types import ModuleType

import torch

from detectors.native import cache_dir

_SOURCE = Path(__file__).with_name("update.cpp")
log = logging.getLogger(__name__)


# -fopenmp: at::parallel_for (the twin critics one per thread) is a header template that is
# serial unless the extension itself is compiled with OpenMP; the extension's libgomp.so.1 is
# the one torch has already loaded (same soname), so there is one thread pool. Tuples:
# cpp_extension.load appends to the lists it is given, which would change the cache key.
_CFLAGS = ("-O2", "-fopenmp")
_LDFLAGS = ("-fopenmp",)


def _key() -> str:
    parts = [_SOURCE.read_bytes(), torch.__version__.encode(), sys.version.encode(),
             sys.platform.encode(), str(torch.compiled_with_cxx11_abi()).encode(),
             " ".join(_CFLAGS + _LDFLAGS).encode()]
    return hashlib.sha256(b"\0".join(parts)).hexdigest()[:16]


def _import(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"{path} is not loadable as a module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _missing_tool() -> str | None:
    from torch.utils import cpp_extension

    compiler = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    if compiler is None:
        return "no C++ compiler (c++, g++ or $CXX)"
    if not cpp_extension.is_ninja_available():
        return "no ninja (torch builds extensions with it)"
    return None


def _build(name: str, target: Path) -> ModuleType:
    from torch.utils import cpp_extension

    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as scratch:
        module = cpp_extension.load(name, [str(_SOURCE)], extra_cflags=list(_CFLAGS),
                                    extra_ldflags=list(_LDFLAGS), build_directory=scratch,
                                    verbose=False)
        # the build is on target's file system: the rename is atomic, so another process
        # never loads half a file (a loaded module keeps its inode)
        os.replace(Path(module.__file__ or ""), target)
    return module


def built_path() -> Path:
    """Where this source's build is kept for this torch and interpreter."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return cache_dir() / f"simguard_learner_update_{_key()}{suffix}"


def _load(target: Path) -> ModuleType | str:
    name = target.name.split(".")[0]
    try:
        if target.exists():  # a built one needs no compiler (a container's, say)
            return _import(name, target)
        missing = _missing_tool()
        if missing is not None:
            return f"{missing} to build service/learner/native/update.cpp"
        log.info("building SAC's and TD3's native update into %s (once per machine, about a "
                 "minute; training waits for it)", target)
        return _build(name, target)
    except (OSError, RuntimeError, ImportError) as exc:
        return f"native learner update unavailable: {exc}"


@functools.cache
def load() -> ModuleType | str:
    """The extension (`td3_update`, `sac_update`), or why there is none (logged once)."""
    target = built_path()
    found = _load(target)
    if isinstance(found, str):
        log.warning("SAC and TD3 run their Python update: %s", found)
    else:
        log.info("SAC and TD3 run their native update (%s)", target)
    return found


class Backend:
    """Which update a learner runs: resolved at its first update, so that creating a run (an
    API request, say) never waits for the build; the training process builds it there, once
    per machine, where nothing has yet."""

    def __init__(self, native: bool) -> None:
        self._wanted = native
        self._resolved = not native
        self._module: ModuleType | None = None
        self._reason = "" if native else "native_update=False"

    def module(self) -> ModuleType | None:
        if not self._resolved:
            found = load()
            self._resolved = True
            if isinstance(found, str):
                self._reason = found
            else:
                self._module = found
        return self._module

    def __reduce__(self) -> tuple[type[Backend], tuple[bool]]:
        """A copy (deepcopy, pickle) resolves again at its first update: a module does not
        copy, and the cached load() makes that free."""
        return (Backend, (self._wanted,))

    @property
    def name(self) -> str:
        """"native", "python", or "pending" before the first update."""
        if not self._resolved:
            return "pending"
        return "python" if self._module is None else "native"

    @property
    def reason(self) -> str:
        """Why the Python update runs ("" otherwise)."""
        return self._reason


def same_bits_on_any_count() -> bool:
    """Whether the native update gives the same bits on any torch thread count (its build holds
    MKL's narrow products to one thread; not where torch uses another BLAS, or no build)."""
    found = load()
    return not isinstance(found, str) and bool(found.thread_count_invariant())
