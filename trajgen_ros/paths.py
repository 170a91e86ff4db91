"""
Checks of the paths a user hands the package (CLI arguments, node parameters), made before
any work starts: a path too long for the file system, a FIFO (opening one blocks forever),
a directory where a file is wanted, or a folder that cannot be written is one
:class:`~trajgen_ros.core.validation.InputError` naming the argument -- never a traceback or a
hang halfway through a run.
"""

import os
import stat
from pathlib import Path

from trajgen_ros.core.validation import InputError

__all__ = ["NAME_MAX", "PATH_MAX", "check_input", "check_new_file", "check_output_dir",
           "check_text", "kind_of"]

#: Longest file name and path [bytes] of Linux file systems (``NAME_MAX``, ``PATH_MAX - 1``).
NAME_MAX, PATH_MAX = 255, 4095

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISREG, "a regular file"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def kind_of(path):
    """What ``path`` is (``"a directory"``, ``"a FIFO"``, ...), or None if nothing is there."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    for test, name in _KINDS:
        if test(mode):
            return name
    return "a special file"


def check_text(path, field):
    """
    The path as a :class:`~pathlib.Path`, if its text can name a file at all.

    Raises
    ------
    InputError
        Not a string or path, empty, with a NUL byte, longer than :data:`PATH_MAX` bytes, or
        with a component longer than :data:`NAME_MAX` bytes.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(field, "must be a path", path)
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip():
        raise InputError(field, "must be a non-empty path", text)
    if "\0" in text:
        raise InputError(field, "must not contain a NUL byte", text)
    raw = os.fsencode(text)
    if len(raw) > PATH_MAX:
        raise InputError(field, f"is {len(raw)} bytes long; paths are at most {PATH_MAX}", text)
    for part in raw.split(b"/"):
        if len(part) > NAME_MAX:
            raise InputError(field, f"has a name of {len(part)} bytes; names are at most "
                                    f"{NAME_MAX}", text)
    return Path(text).expanduser()


def _writable_ancestor(path, field, text):
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(field, f"cannot write there ({parent} is {kind_of(parent)}, not a "
                                "folder)", text)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(field, f"cannot write there ({parent} is not writable)", text)


def check_input(path, field, *, want="file"):
    """
    An existing input: ``want`` is ``"file"`` (a regular file), ``"folder"`` or ``"bag"``
    (a bag folder or a storage file).

    Raises
    ------
    InputError
        Missing, unreadable, or of the wrong kind (a FIFO is never read: it would block).
    """
    p = check_text(path, field)
    text = os.fspath(path)
    kind = kind_of(p)
    if kind is None:
        raise InputError(field, f"no such {want}", text)
    ok = {"file": ("a regular file",), "folder": ("a directory",),
          "bag": ("a directory", "a regular file")}[want]
    if kind not in ok:
        noun = {"file": "a file", "folder": "a folder", "bag": "a bag folder"}[want]
        raise InputError(field, f"must be {noun}; it is {kind}", text)
    if not os.access(p, os.R_OK):
        raise InputError(field, "is not readable", text)
    return p


def check_new_file(path, field):
    """
    A file about to be written (replaced if it is a regular file).

    Raises
    ------
    InputError
        The path names a directory, a FIFO or a device, its folder does not exist or is not
        writable, or its text is unusable (:func:`check_text`).
    """
    p = check_text(path, field)
    text = os.fspath(path)
    kind = kind_of(p)
    if kind is not None and kind != "a regular file":
        raise InputError(field, f"must name a file; it is {kind}", text)
    if kind is None:
        if not p.parent.is_dir():
            raise InputError(field, f"cannot write the file ({p.parent} is not an existing "
                                    "folder)", text)
        if not os.access(p.parent, os.W_OK | os.X_OK):
            raise InputError(field, f"cannot write the file ({p.parent} is not writable)", text)
    elif not os.access(p, os.W_OK):
        raise InputError(field, "cannot write the file (not writable)", text)
    return p


def check_output_dir(path, field):
    """
    A folder outputs go into (created if missing).

    Raises
    ------
    InputError
        The path exists and is not a folder, cannot be created, or is not writable.
    """
    p = check_text(path, field)
    text = os.fspath(path)
    kind = kind_of(p)
    if kind is None:
        _writable_ancestor(p, field, text)
    elif kind != "a directory":
        raise InputError(field, "exists and is not a folder" + (
            f" (it is {kind}); cannot write there" if kind != "a regular file" else ""), text)
    elif not os.access(p, os.W_OK | os.X_OK):
        raise InputError(field, "cannot write there (not writable)", text)
    return p
