"""Where the data files that ship inside the package live: ``purevfh/worlds/data/`` (package
data, so a wheel install has them; pyproject.toml ``[tool.setuptools.package-data]``).

Below it, ``maps/barn/`` holds the 300 BARN worlds (``configs/maps/barn`` in a checkout links
to it). A config names those files relative to its own folder (``maps/barn/grid_20.npy``); a
process whose install lives elsewhere than the client's (a cluster worker) finds them here by
that same name (:func:`packaged`)."""

from __future__ import annotations

from pathlib import Path

#: The package data folder.
DATA_DIR = Path(__file__).resolve().parent / "data"
#: The BARN worlds' folder below :data:`DATA_DIR`.
BARN_SUBDIR = "maps/barn"


def packaged(file: str) -> Path | None:
    """The package data file named ``file`` (relative, e.g. ``maps/barn/grid_0.npy``), or None
    when this install has none by that name."""
    p = Path(file)
    if p.is_absolute() or ".." in p.parts:
        return None
    p = DATA_DIR / p
    return p if p.is_file() else None
