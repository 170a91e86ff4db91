"""
The progress bar of the offline commands (``trajgen generate``, ``ins``, ``compare``,
``paper``, ``proof``): tqdm on stderr, on a terminal only, and only once a command has run a
few seconds.
"""

import sys
import time

__all__ = ["PROGRESS_DELAY_S", "Progress"]

#: A progress bar shows once a command has run this long [s] (and only on a terminal).
PROGRESS_DELAY_S = 3.0


class Progress:
    """
    A tqdm bar on stderr, made at the first update (when the total is known): shown on a
    terminal only, and only once the command has run :data:`PROGRESS_DELAY_S`.  A context
    manager (closes the bar, which leaves no line behind).
    """

    def __init__(self, desc, unit, t0=None):
        self.desc, self.unit, self.bar = desc, unit, None
        self.t0 = time.perf_counter() if t0 is None else t0

    def __call__(self, n, total=None):
        """``n`` more units done, of ``total`` (None: unknown, the bar counts without one)."""
        if self.bar is None:
            from tqdm import tqdm
            delay = max(0.0, PROGRESS_DELAY_S - (time.perf_counter() - self.t0))
            self.bar = tqdm(total=total, unit=self.unit, desc=self.desc, file=sys.stderr,
                            delay=delay, disable=not sys.stderr.isatty(), unit_scale=True,
                            leave=False, dynamic_ncols=True)
        self.bar.update(n)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()
