"""Prefect settings for dynopets, applied before Prefect is imported.

Prefect runs in its ephemeral local mode (no server needed) unless
``PREFECT_API_URL`` is set. Its home (SQLite state) and result storage live
under the dynopets cache folder (``DYNOPETS_CACHE_DIR``, default
``.dynopets-cache`` in the working directory, set from ``params.yaml``
``flow.cache_dir`` by the CLI). A fresh home is seeded with an already
migrated database when this machine has one (:mod:`tasks._server`).
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """The dynopets cache folder (absolute)."""
    return Path(os.environ.get("DYNOPETS_CACHE_DIR", ".dynopets-cache")).resolve()


def apply() -> None:
    """Set Prefect environment defaults (idempotent, keeps user overrides)."""
    root = cache_root()
    (root / "prefect-home").mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("PREFECT_HOME", str(root / "prefect-home"))
    os.environ.setdefault("PREFECT_LOCAL_STORAGE_PATH", str(root / "prefect-results"))
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("DO_NOT_TRACK", "1")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
    # the ephemeral API server starts in a subprocess; on a loaded 2-core machine 20 s is not enough
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "180")
    os.environ.setdefault("PREFECT_RESULTS_PERSIST_BY_DEFAULT", "true")
    from tasks import _server

    _server.seed_home()
