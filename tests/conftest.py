"""Test-suite wide settings: no state leaks into the home directory, one BLAS thread."""

from __future__ import annotations

import os
import tempfile

_tmp = tempfile.mkdtemp(prefix="coaxgcs-tests-")
for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "MPLCONFIGDIR"):
    os.environ.setdefault(var, os.path.join(_tmp, var.lower()))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("RERUN", "off")
