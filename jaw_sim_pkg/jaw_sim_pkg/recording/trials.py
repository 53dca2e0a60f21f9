"""
The one rule that splits a bag into trials (no ROS).

A trial is its release, with the samples after the previous trial's end up to its own end.
A trial of a rig bag runs from its LOADING (after the previous TRIAL_DONE) through the hold,
the RELEASED event and the flight to its TRIAL_DONE.  Its window is therefore (the last
TRIAL_DONE before its release, its own TRIAL_DONE]; a trial cut off by the end of the bag
(recorder stopped or killed) runs to the last sample and is not ``complete``.  Every reader
(analysis tables, the mismatch finder's TrialRecords) uses these windows, so a trial's
pre-release samples are its own hold and ramp, never the previous trial's flight.
"""

from __future__ import annotations

import dataclasses

from .format import EventKind


@dataclasses.dataclass(frozen=True)
class TrialWindow:
    """One trial's place in a bag, in 0.1 ms steps."""

    trial: int           # the rig's trial_index
    order: int           # 1-based position among the bag's releases
    n_release: int       # step of its RELEASED event
    n_from: int          # samples after this step belong to it (exclusive; -1: from the start)
    n_to: int            # ... up to and including this step
    complete: bool       # it reached TRIAL_DONE in the bag


def split(events, last_step: int) -> list[TrialWindow]:
    """
    Return the trial windows of a bag's events, in release order.

    ``events``: (kind, trial_index, step) of every TrialEvent; ``last_step``: the bag's last
    sensor sample (the end of a trial without TRIAL_DONE).
    """
    events = [(int(k), int(t), int(n)) for k, t, n in events]
    done = [(t, n) for k, t, n in events if k == EventKind.TRIAL_DONE]
    releases = sorted((n, t) for k, t, n in events if k == EventKind.RELEASED)
    out = []
    for order, (n_rel, trial) in enumerate(releases, start=1):
        earlier = [n for _, n in done if n < n_rel]
        own = [n for t, n in done if t == trial and n >= n_rel]
        out.append(TrialWindow(trial, order, n_rel, max(earlier) if earlier else -1,
                               min(own) if own else int(last_step), bool(own)))
    return out
