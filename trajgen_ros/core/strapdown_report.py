"""
What the strapdown INS returns: its states and the report of what it did with its input.

:class:`InsReport` records every tail, bridged gap or missing previous increment, so that
nothing the INS (``core.strapdown``) does to its input happens silently.
"""

from dataclasses import dataclass

from .samples import NavStates

__all__ = ["InsReport", "InsResult"]


@dataclass(frozen=True)
class InsReport:
    """
    What the INS did with its input (nothing is skipped or invented silently).

    Attributes
    ----------
    algorithm : str
    increments_per_update : int
    updates : int
        Updates integrated (full N-increment updates plus single-sample tail updates).
    increments_received : int
    bridged_increments : int
        Increments invented to bridge gaps (``gaps="bridge"``).
    gaps : tuple of (float, int)
        ``(stamp after the gap [s], missing increments)`` for every bridged gap.
    tail_policy : str
    tail_increments : int
        Increments left over at the end (count not a multiple of N).
    tail_integrated : int
        Of those, integrated with the single-sample form.
    dropped_increments : int
        Of those, left out (``tail="drop"``).
    first_update_without_previous : bool
        ``one_plus_previous``: the first update had no previous increment (single-sample
        form used for it).
    gravity_model, earth_rate, second_order_rotation : as given.
    higher_order : bool
        As given (the higher-order terms and quadrature of ``core.strapdown``).
    """

    algorithm: str
    increments_per_update: int
    updates: int
    increments_received: int
    bridged_increments: int
    gaps: tuple
    tail_policy: str
    tail_increments: int
    tail_integrated: int
    dropped_increments: int
    first_update_without_previous: bool
    gravity_model: str
    earth_rate: bool
    second_order_rotation: bool
    higher_order: bool = False

    def messages(self):
        """Human-readable notes on everything that was not a plain N-increment update."""
        out = []
        if self.bridged_increments:
            out.append(f"bridged {len(self.gaps)} gap(s) with {self.bridged_increments} "
                       "linearly interpolated increment(s)")
        if self.tail_increments:
            if self.dropped_increments:
                out.append(f"dropped the last {self.dropped_increments} increment(s) "
                           f"(not a multiple of N={self.increments_per_update})")
            else:
                out.append(f"integrated the last {self.tail_integrated} increment(s) with the "
                           f"single-sample form (not a multiple of N="
                           f"{self.increments_per_update})")
        if self.first_update_without_previous:
            out.append("first update had no previous increment (single-sample form)")
        return tuple(out)


@dataclass(frozen=True)
class InsResult:
    """
    Output of :func:`run_ins`.

    Attributes
    ----------
    states : NavStates
        Element 0 is the initial state at ``imu.t[0] - imu.dt``; element m the state at the
        end of update m.  ``omega_nb_b`` is the update-average body rate relative to the
        navigation frame, ``a_n`` the update-average dv_n/dt.
    report : InsReport
    """

    states: NavStates
    report: InsReport
