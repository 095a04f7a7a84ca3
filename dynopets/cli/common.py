"""Shared CLI helpers: error reporting and parameter loading."""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.text import Text

from dynopets.config import Params, load_params

console = Console(stderr=True)

PARAMS_OPTION = typer.Option(None, "--params", help="params.yaml to use (default: the project's params.yaml)")


def get_params(path: Path | None) -> Params:
    """Load parameters once for a command."""
    return load_params(path)


def user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn library ``ValueError``/``FileNotFoundError`` into a clean message and exit code 2."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (ValueError, FileNotFoundError, FileExistsError) as e:
            # the message as is: no markup parsing of its text ("[N]" in a shape), no hard line breaks
            # inside a path (the terminal wraps it; a pasted path stays whole)
            console.print(Text.assemble(("error:", "bold red"), f" {e}"), highlight=False, soft_wrap=True)
            sys.exit(2)

    return wrapper
