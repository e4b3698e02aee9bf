"""The guard's hot path in C (hot_path.c), compiled once per machine into an extension module.

On the hot path the guard's cost is the number of Python and numpy calls, not arithmetic: the
numpy meter (detectors/substeps.py) makes two copies per substep and a dozen calls per env
step, the snapshot read and the detectors' quick test (detectors/snapshot.py, guard.py) two
dozen more; in C each is one call per env step. The C code is compiled on first use against the
installed MuJoCo's own headers and library (so the MjData layout it reads is the one the
bindings use), with the system C compiler, into a cache directory keyed by the source and the
MuJoCo version and library; nothing is compiled at import time, and a build found there needs
no compiler. It is a CPython extension (a call costs tens of nanoseconds where a ctypes call
costs hundreds, which on a dm_control toy's 6 us env step is most of the guard's cost); its
structs are laid out by the ctypes mirrors below, which Python fills once. Where there is no
compiler or no Python headers, or MuJoCo lacks what the loop needs, `load()` returns the reason
instead and the guard runs the numpy reference: same quantities and decisions, more
microseconds.

`SIMGUARD_NATIVE_DIR` names the cache directory (default `$XDG_CACHE_HOME/simguard`, else
`~/.cache/simguard`); a container builds it at image build time (`python -m detectors.native`).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco

_SOURCE = Path(__file__).with_name("hot_path.c")


class MeterStruct(ctypes.Structure):
    """Mirror of hot_path.c's sg_meter (the loader checks the two sizes agree)."""

    _fields_ = (
        ("m", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        ("set_tls_handler", ctypes.c_void_p),
        ("get_global_handler", ctypes.c_void_p),
        ("nq", ctypes.c_int),
        ("nv", ctypes.c_int),
        ("nlin", ctypes.c_int),
        ("rk4", ctypes.c_int),
        ("gravcomp", ctypes.c_int),
        ("plain", ctypes.c_int),
        ("h", ctypes.c_double),
        ("lin_qpos", ctypes.c_void_p),
        ("lin_dof", ctypes.c_void_p),
        ("gravcomp_mask", ctypes.c_void_p),
        ("out", ctypes.c_void_p),
        ("q_start", ctypes.c_void_p),
        ("vsum", ctypes.c_void_p),
        ("dvabs", ctypes.c_void_p),
        ("vbefore", ctypes.c_void_p),
        ("work_actuators", ctypes.c_double),
        ("work_constraints", ctypes.c_double),
        ("substeps", ctypes.c_int64),
        ("error", ctypes.c_char * 1024),
    )


NWARNING = int(mujoco.mjtWarning.mjNWARNING)

# sg_read's result bits (hot_path.c)
(NO_PREVIOUS, STATE, CONTACT, MOVED, KINEMATICS, ENERGY, WARNINGS, TIME, INPUTS, UNCHECKED,
 RING_ACTION) = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)


class RingStruct(ctypes.Structure):
    """Mirror of hot_path.c's sg_ring (the capsule ring a native read pushes)."""

    _fields_ = (
        ("states", ctypes.c_void_p),
        ("actions", ctypes.c_void_p),
        ("frames", ctypes.c_void_p),
        ("starts", ctypes.c_void_p),
        ("rows", ctypes.c_int64),
        ("state_size", ctypes.c_int64),
        ("action_size", ctypes.c_int64),
        ("spec", ctypes.c_int),
        ("head", ctypes.c_int64),
        ("count", ctypes.c_int64),
    )


class ReaderStruct(ctypes.Structure):
    """Mirror of hot_path.c's sg_reader."""

    _fields_ = (
        ("m", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        ("pose", ctypes.c_void_p),
        ("meter", ctypes.c_void_p),
        ("nparts", ctypes.c_int64),
        ("part_address", ctypes.c_void_p),
        ("part_length", ctypes.c_void_p),
        ("size", ctypes.c_int64),
        ("mocap", ctypes.c_int),
        ("flex", ctypes.c_int),
        ("floor", ctypes.c_double),
        ("max_depth", ctypes.c_double),
        ("energy", ctypes.c_double),
        ("kept", ctypes.c_int64),
        ("glance", ctypes.c_int),
        ("state_weight", ctypes.c_void_p),
        ("penetration", ctypes.c_int),
        ("alarm", ctypes.c_void_p),
        ("ngeom", ctypes.c_int),
        ("tunnels", ctypes.c_int),
        ("positions_at", ctypes.c_int64),
        ("jump_sq", ctypes.c_void_p),
        ("enter_depth", ctypes.c_void_p),
        ("thickness", ctypes.c_void_p),
        ("rbound", ctypes.c_void_p),
        ("candidate_ptr", ctypes.c_void_p),
        ("candidate_idx", ctypes.c_void_p),
        ("min_thickness", ctypes.c_double),
        ("min_enter", ctypes.c_double),
        ("moved_sq", ctypes.c_void_p),
        ("orientations_at", ctypes.c_int64),
        ("box_centre", ctypes.c_void_p),
        ("box_half", ctypes.c_void_p),
        ("prev_orientations", ctypes.c_void_p),
        ("now_orientations", ctypes.c_void_p),
        ("capacity", ctypes.c_int64),
        ("kept_depth", ctypes.c_void_p),
        ("kept_geom", ctypes.c_void_p),
        ("kept_exclude", ctypes.c_void_p),
        ("kinematics", ctypes.c_int),
        ("error_at", ctypes.c_int64),
        ("slack_at", ctypes.c_int64),
        ("nlin", ctypes.c_int64),
        ("kinematics_tol", ctypes.c_void_p),
        ("slack_scale", ctypes.c_double),
        ("energy_check", ctypes.c_int),
        ("metered", ctypes.c_int),
        ("force_at", ctypes.c_int64),
        ("nforce", ctypes.c_int64),
        ("work_gear", ctypes.c_void_p),
        ("work_index", ctypes.c_void_p),
        ("exact", ctypes.c_int),
        ("work_at", ctypes.c_int64),
        ("kinetic_at", ctypes.c_int64),
        ("tol_j", ctypes.c_double),
        ("reset_tol_j", ctypes.c_double),
        ("consistency_ratio", ctypes.c_double),
        ("instability", ctypes.c_int),
        ("step_time", ctypes.c_double),
        ("time_tol", ctypes.c_double),
        ("huge", ctypes.c_double),
        ("huge_sq", ctypes.c_double),
        ("ring", ctypes.c_void_p),
        ("prev_flat", ctypes.c_void_p),
        ("prev_after_reset", ctypes.c_int),
        ("prev_time", ctypes.c_double),
        ("prev_energy", ctypes.c_double),
        ("prev_warnings", ctypes.c_int * NWARNING),
    )


@dataclass(frozen=True)
class NativeLib:
    """The loaded module's `simulate(meter address, ctrl, n) -> 0 | -1 | -2` and `read(reader
    address, flat address, flat, frame, after_reset, action, observation, reward, proto) ->
    (Snapshot | None, failed bits)` (hot_path.c says what each does), and MuJoCo's handler
    functions' addresses."""

    simulate: Callable[[int, Any, int], int]
    read: Callable[..., tuple[Any, int]]
    set_tls_handler: int
    get_global_handler: int
    path: Path


def cache_dir() -> Path:
    configured = os.environ.get("SIMGUARD_NATIVE_DIR")
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "simguard"


def _mujoco_library() -> Path:
    package = Path(mujoco.__file__).parent
    found = sorted(package.glob("libmujoco.so*")) + sorted(package.glob("libmujoco*.dylib"))
    if not found:
        raise FileNotFoundError(f"no libmujoco shared library in {package}")
    return found[0]


def _compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def _python_include() -> Path | None:
    found = Path(sysconfig.get_paths()["include"])
    return found if (found / "Python.h").exists() else None


def _build(compiler: str, library: Path, python_include: Path, target: Path) -> None:
    include = Path(mujoco.__file__).parent / "include"
    target.parent.mkdir(parents=True, exist_ok=True)
    # the interpreter itself provides the Python API's symbols
    undefined = ["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else []
    # -ffp-contract=off: plain IEEE products and sums, no fused multiply-add
    with tempfile.TemporaryDirectory(dir=target.parent) as scratch:
        built = Path(scratch) / target.name
        command = [compiler, "-O2", "-ffp-contract=off", "-shared", "-fPIC",
                   f"-I{include}", f"-I{python_include}", str(_SOURCE), "-o", str(built),
                   f"-L{library.parent}", f"-l:{library.name}",
                   f"-Wl,-rpath,{library.parent}", *undefined]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed: {done.stderr.strip()[:500]}")
        os.replace(built, target)  # atomic: a concurrent build never loads half a file


@functools.cache
def load() -> NativeLib | str:
    """The native hot path, or the reason there is none (the guard then runs numpy)."""
    try:
        library = _mujoco_library()
        suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
        key = hashlib.sha256(b"\0".join(
            [_SOURCE.read_bytes(), mujoco.__version__.encode(), str(library).encode(),
             sys.platform.encode(), suffix.encode(), sys.version.encode()])).hexdigest()[:16]
        target = cache_dir() / f"hot_path-{key}{suffix}"
        if not target.exists():  # a built one needs no compiler (a container's, say)
            compiler = _compiler()
            if compiler is None:
                return "no C compiler (cc, gcc or $CC) to build detectors/native/hot_path.c"
            python_include = _python_include()
            if python_include is None:
                return (f"no Python.h in {sysconfig.get_paths()['include']} (the Python "
                        "development headers) to build detectors/native/hot_path.c")
            _build(compiler, library, python_include, target)
        spec = importlib.util.spec_from_file_location("detectors.native._hot_path", target)
        if spec is None or spec.loader is None:
            return f"native hot path unavailable: {target} is not loadable as a module"
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        mj = ctypes.CDLL(str(library))
        tls = ctypes.cast(mj._mjPRIVATE_setTlsLogHandler, ctypes.c_void_p).value
        glob = ctypes.cast(mj._mjPRIVATE_getGlobalLogHandler, ctypes.c_void_p).value
    except (OSError, RuntimeError, AttributeError, ImportError) as exc:
        return f"native hot path unavailable: {exc}"
    for name, size, mirror in zip(("sg_meter", "sg_reader", "sg_ring"), module.sizes(),
                                  (MeterStruct, ReaderStruct, RingStruct), strict=True):
        if size != ctypes.sizeof(mirror):
            return (f"sizeof({name}) is {size} bytes, its ctypes mirror {mirror.__name__} "
                    f"{ctypes.sizeof(mirror)}: hot_path.c and detectors/native disagree")
    if not tls or not glob:
        return "this MuJoCo has no per-thread log handler to catch errors in the C loop"
    return NativeLib(module.simulate, module.read, int(tls), int(glob), target)

