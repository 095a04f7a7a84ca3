"""``python -m dynopets`` (and the ``dynopets`` console script) runs the CLI.

For ``annotate``, the local Prefect API server is launched here, before the CLI's
own imports (typer, rich, every command module and the parameter schema: about
0.6 s), so that it boots on the other core meanwhile (:mod:`tasks._server`). Only
``flow.cache_dir`` is read from the params file at this point, without
validation; the command validates the file as always (and a server started for a
file it then rejects is stopped at exit).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def _params_arg(argv: list[str]) -> str | None:
    for k, a in enumerate(argv):
        if a == "--params" and k + 1 < len(argv):
            return argv[k + 1]
        if a.startswith("--params="):
            return a.split("=", 1)[1]
    return None


def start_server_early(argv: list[str]) -> bool:
    """``annotate`` without ``--help``: set ``DYNOPETS_CACHE_DIR`` from the params file and start the server.

    Returns True if it was started; any problem (no such file, bad YAML) leaves it to the command.
    """
    if len(argv) < 2 or argv[1] != "annotate" or "--help" in argv or "-h" in argv:
        return False
    try:
        import yaml

        p = _params_arg(argv)
        path = Path(p) if p is not None else Path(__file__).resolve().parents[1] / "params.yaml"
        cache_dir = (yaml.safe_load(path.read_text()) or {}).get("flow", {}).get("cache_dir")
        if cache_dir is None:
            return False
        os.environ.setdefault("DYNOPETS_CACHE_DIR", str(Path(cache_dir).resolve()))
        from tasks import _server

        return _server.start_early()
    except Exception:  # noqa: BLE001  (the command reports the real error)
        return False


_EXIT: dict[str, int] = {}


def _exit_now() -> None:
    """The last exit handler of ``annotate``: skip the interpreter's teardown.

    It runs after every other exit handler (registered first, run last): the local server and the
    worker pool are stopped, logging is shut down, the artifacts were written, closed and renamed
    before the flow returned. What is left is the finalisation of the imported libraries' modules
    and objects, about 1 s of the process's wall time (0.1 s instead, measured).
    """
    if "code" in _EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT["code"])


def blas_threads_default(argv: list[str]) -> None:
    """``annotate``: one OpenBLAS thread per process unless ``OPENBLAS_NUM_THREADS`` says otherwise.

    Set before numpy is imported, so it holds for this process, the local server and the worker pool's
    fork server and workers. The run's parallelism is its stage threads and worker processes, one per
    core; OpenBLAS's own threads only oversubscribed the cores (their spinning: 0.5-1.2 s of a run's CPU
    on the 498-frame benchmark, docs/flow.md).
    """
    if len(argv) >= 2 and argv[1] == "annotate":
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main() -> None:
    """Console-script entry point."""
    fast_exit = len(sys.argv) >= 2 and sys.argv[1] == "annotate"
    if fast_exit:
        import atexit

        atexit.register(_exit_now)
    blas_threads_default(sys.argv)
    start_server_early(sys.argv)
    from dynopets.cli import main as cli_main

    code: int | None = None  # stays None on KeyboardInterrupt: then the interpreter exits as usual
    try:
        cli_main()
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        raise
    except Exception:
        code = 1
        raise
    finally:
        if fast_exit and code is not None:
            _EXIT["code"] = code


if __name__ == "__main__":  # spawned worker processes import this module as __mp_main__
    main()
