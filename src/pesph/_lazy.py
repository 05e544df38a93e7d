"""Package attributes imported on first use (PEP 562 module ``__getattr__``).

Every ``pesph run`` loads the packages that register subgrid modules and CLI subcommands; a
package whose public names pull in SciPy submodules (``integrate``, ``fft``, ``spatial``) at
import would add ~50 MB to the resident set of every run, also of those that never use them.
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, where: dict[str, str]):
    """A module ``__getattr__`` for ``package`` that imports ``name`` from its submodule
    ``where[name]`` (relative to the package) when first asked for."""

    def __getattr__(name: str):
        if name in where:
            return getattr(importlib.import_module(f".{where[name]}", package), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
