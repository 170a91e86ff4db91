"""
Where the shipped configuration lives, in every way the package can be installed.

The folder ``config/`` (node parameter files ``<node>.yaml`` and ``scenarios/<name>.yaml``) is
found, in this order:

1. an editable checkout / ``colcon build --symlink-install``: ``<repo>/config`` beside the
   package's source folder (recognised by ``<repo>/package.xml``);
2. an installed package (colcon install space, ``pip install .`` into a venv, Debian-style
   ``dist-packages``): the package sits in ``<prefix>/lib/pythonX.Y/site-packages/trajgen_ros``
   and its data files in ``<prefix>/share/trajgen_ros/config``;
3. the ament index (``ament_index_python.get_package_share_directory``), when
   ``AMENT_PREFIX_PATH`` is set and ament_index_python is importable;
4. ``sys.prefix/share/trajgen_ros/config`` and the user base (``pip install --user``).

Nothing here imports rclpy.
"""

import os
import site
import sys
from pathlib import Path

from trajgen_ros.core.validation import InputError
from trajgen_ros.paths import check_text, kind_of

PACKAGE = "trajgen_ros"
_PKG_DIR = Path(__file__).resolve().parent


def _candidates():
    """Candidate config folders, most specific first (may not exist)."""
    out = []
    repo = _PKG_DIR.parent
    if (repo / "package.xml").is_file():
        out.append(repo / "config")
    # <prefix>/lib/pythonX.Y/site-packages/trajgen_ros -> parents[3] is <prefix>.
    if len(_PKG_DIR.parents) >= 5:
        out.append(_PKG_DIR.parents[3] / "share" / PACKAGE / "config")
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import (PackageNotFoundError,
                                                     get_package_share_directory)
        except ImportError:
            pass
        else:
            try:
                out.append(Path(get_package_share_directory(PACKAGE)) / "config")
            except (PackageNotFoundError, ValueError, OSError):
                pass
    out.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    user_base = getattr(site, "USER_BASE", None)
    if user_base:
        out.append(Path(user_base) / "share" / PACKAGE / "config")
    return out


def config_dir():
    """
    The folder holding the shipped ``<node>.yaml`` files and ``scenarios/``.

    Returns
    -------
    pathlib.Path
        An existing directory (see the module docstring for the search order).

    Raises
    ------
    InputError
        ``config``: no candidate exists (a broken install); the message lists where it looked.
    """
    cands = _candidates()
    for c in cands:
        if c.is_dir():
            return c
    raise InputError("config", "cannot find the shipped config folder of trajgen_ros "
                     "(looked in: " + ", ".join(str(c) for c in cands) + ")",
                     show_value=False)


def shipped_scenarios():
    """Names (file stems) of the scenarios shipped in ``config/scenarios/``, sorted."""
    d = config_dir() / "scenarios"
    if not d.is_dir():
        return []
    return sorted(p.stem for p in d.glob("*.yaml") if p.is_file())


def scenario_path(name_or_path, *, field="scenario"):
    """
    Resolve a scenario argument to a file.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A path to an existing scenario file, or the name of a shipped scenario
        (``config/scenarios/<name>.yaml``), with or without the ``.yaml`` suffix.
    field : str
        Field name used in the error (``scenario`` for the CLI and the node parameter).

    Returns
    -------
    pathlib.Path
        An existing file.

    Raises
    ------
    InputError
        Neither an existing file nor a shipped scenario name.
    """
    if not isinstance(name_or_path, (str, os.PathLike)) or not str(name_or_path).strip():
        raise InputError(field, "must be a scenario file path or a shipped scenario name",
                         name_or_path)
    text = os.fspath(name_or_path)
    path = check_text(text, field)
    if path.is_file():
        return path
    kind = kind_of(path)
    if kind is not None:     # a FIFO would block the read forever
        raise InputError(field, f"must be a scenario file; it is {kind}", text)
    is_name = isinstance(name_or_path, str) and "/" not in text and os.sep not in text
    if is_name:
        stem = text[:-5] if text.endswith(".yaml") else text
        try:
            shipped_dir = config_dir() / "scenarios"
        except InputError:
            shipped_dir = None
        if shipped_dir is not None and stem:
            cand = shipped_dir / (stem + ".yaml")
            if cand.is_file():
                return cand
    try:
        shipped = ", ".join(shipped_scenarios()) or "none found"
    except InputError:
        shipped = "none found"
    raise InputError(field, f"no such scenario file or shipped scenario name (shipped: {shipped})",
                     text)


def load_scenario(name_or_path):
    """
    Load and validate a scenario: a YAML file path, or the name of a shipped scenario
    (``config/scenarios/<name>.yaml``, with or without ``.yaml``).
    """
    from trajgen_ros.core.scenario import load_scenario_file
    return load_scenario_file(scenario_path(name_or_path))
