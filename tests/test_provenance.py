"""The provenance record every evaluation and benchmark JSON carries."""
from __future__ import annotations

import platform

import numpy as np
import scipy

from pad import provenance


def test_environment_names_the_versions_actually_imported():
    env = provenance.environment()
    assert env["python"] == platform.python_version()
    assert env["packages"]["numpy"] == np.__version__
    assert env["packages"]["scipy"] == scipy.__version__
    assert set(env["packages"]) == set(provenance.PACKAGES)


def test_a_package_that_is_not_installed_reads_none(monkeypatch):
    monkeypatch.setattr(provenance, "PACKAGES", ("numpy", "no-such-distribution-pad"))
    env = provenance.environment()
    assert env["packages"]["no-such-distribution-pad"] is None
    assert env["packages"]["numpy"] == np.__version__
