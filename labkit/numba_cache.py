"""Where numba's on-disk cache of compiled kernels goes (issue 36).

numba writes a ``@njit(cache=True)`` function's compiled code into ``__pycache__`` beside its
source. In a source tree (a clone, an editable install) that is what we want: git ignores it.
In an installed copy (``pip install .`` into site-packages) it is not: ``pip uninstall`` does
not know those files and leaves ``site-packages/labkit/model/__pycache__`` behind, and the
folder it leaves, with no ``__init__.py``, is then imported as an empty namespace package
ahead of a later editable install ("cannot import name '__version__' from 'labkit' (unknown
location)"). So an installed copy sends numba's cache to the user's cache folder instead
(``$XDG_CACHE_HOME/labkit/numba``, else ``~/.cache/labkit/numba``), unless ``NUMBA_CACHE_DIR``
already says where it goes.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/labkit/numba``, else ``~/.cache/labkit/numba`` (a temporary folder's
    where there is no home)."""
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = str(Path.home() / ".cache")
        except (KeyError, RuntimeError):
            import tempfile

            base = tempfile.gettempdir()
    return Path(base) / "labkit" / "numba"


def is_source_tree(package_init: str) -> bool:
    """True where the package at ``package_init`` (its ``__init__.py``) lies in a source tree:
    the folder above it holds the project's pyproject.toml (a clone, an editable install)."""
    return (Path(package_init).resolve().parent.parent / "pyproject.toml").is_file()


def keep_out_of_installed_package(package_init: str) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` to :func:`user_cache_dir` where the package at ``package_init``
    is an installed copy and nothing set it yet; returns the folder set, else None (a source
    tree, or ``NUMBA_CACHE_DIR`` given). Called by ``labkit`` and ``dem`` on import, before any
    of their kernels is decorated."""
    if os.environ.get("NUMBA_CACHE_DIR") or is_source_tree(package_init):
        return None
    path = str(user_cache_dir())
    os.environ["NUMBA_CACHE_DIR"] = path
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba already imported: it read its environment then
        config.reload_config()
    return path
