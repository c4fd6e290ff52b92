"""Load a script of ``benchmarks/`` or ``examples/`` as a module, for tests of its functions."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def load_benchmark(name: str, folder: str = "benchmarks") -> ModuleType:
    """``<folder>/<name>.py`` of the repository as a module (its ``main`` not run), with
    ``<folder>`` on ``sys.path`` as when the script runs, so it may import its neighbours."""
    if str(REPO / folder) not in sys.path:
        sys.path.append(str(REPO / folder))
    spec = importlib.util.spec_from_file_location(name, REPO / folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
