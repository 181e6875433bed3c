"""Where a figure came from: the interpreter, the machine and the versions of the numerical
libraries an evaluation or benchmark ran on.

Floating-point results move with them: an EM fit that lands on a slightly different optimum under
another numpy/OpenBLAS build can move an evaluation's figure by more than a change to the method
would (``pad eval breakfast --seed 1``'s online high level read 0.88 in one environment and 0.95
in another, on the same code). Every ``--json`` result of ``pad eval`` and ``pad bench`` carries
this record so a figure can be traced to the stack that produced it.
"""
from __future__ import annotations

import os
import platform
from importlib import metadata

#: the distributions whose versions can move a figure (numerics, models, geometry, simulation)
PACKAGES = ("numpy", "scipy", "scikit-learn", "hmmlearn", "open3d", "pybullet", "msgspec",
            "eclipse-zenoh", "rerun-sdk")


def environment() -> dict:
    """{python, machine, cpus, packages: {name: version or None if not installed}}."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"python": platform.python_version(), "machine": platform.machine(),
            "system": platform.system(), "cpus": os.cpu_count(), "packages": versions}


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, which a container or ``taskset``
    narrows; ``os.cpu_count()`` where the system does not say)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1
