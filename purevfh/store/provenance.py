"""Provenance for manifests: config, command line, versions, git state, host and times."""

from __future__ import annotations

import datetime as _dt
import platform
import socket
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from purevfh import __version__
from purevfh.model.spec import MODEL_VERSION

PACKAGES = ("numpy", "pandas", "pyarrow", "numba", "rerun-sdk", "typer", "matplotlib")


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def git_state(path: Path | None = None) -> dict[str, Any]:
    """Commit and dirty flag of the checkout containing ``path`` (the package), if any."""
    where = str(path or Path(__file__).resolve().parent)
    try:
        commit = subprocess.run(["git", "-C", where, "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", where, "status", "--porcelain", "-uno"],
                               capture_output=True, text=True, timeout=5, check=True).stdout
        return {"commit": commit, "dirty": bool(dirty.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_versions() -> dict[str, str | None]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def _config_dir(source: str) -> str:
    """Absolute directory of the config file: files named in the config are relative to it."""
    return str(Path(source).resolve().parent)


def manifest(cfg, argv: list[str], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The manifest of an experiment written from config ``cfg``."""
    m = {
        "experiment": cfg.name,
        "description": cfg.description,
        "config_path": cfg.source,
        "config_dir": _config_dir(cfg.source),
        "config": cfg.raw,
        "command": argv,
        "purevfh_version": __version__,
        "model_version": MODEL_VERSION,
        "git": git_state(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "host": socket.gethostname(),
        "packages": package_versions(),
        "written_at": now_iso(),
    }
    if getattr(cfg, "includes", ()):  # the files an include list read (purevfh.study.compose)
        m["config_includes"] = list(cfg.includes)
    m.update(extra or {})
    return m
