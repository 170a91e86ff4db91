"""Copies of the checkout for tests that install it (packaging, the presets file)."""

import os
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: What a copy of the checkout leaves out (build outputs, caches, the venv).
IGNORE = shutil.ignore_patterns(".git", ".venv", "build", "install", "log", "__pycache__",
                                "*.egg-info", ".pytest_cache", ".hypothesis", "*.pyc")


def clean_env(**extra):
    """The environment minus anything that would let a child import the checkout."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    env.update({k: str(v) for k, v in extra.items()})
    return env


def copy_repo(dest):
    """The checkout copied to ``dest`` (without :data:`IGNORE`)."""
    shutil.copytree(REPO, dest, ignore=IGNORE)
    return dest
