"""Shots: frame sequences with keyframed lights, focus and f-stop, rendered on Dask.

:mod:`.tracks` interpolates keyframes, :mod:`.shot` reads and validates shot files into
frames, :mod:`.frames` renders one frame (a task), :mod:`.ship` carries built kernel modules
to workers, :mod:`.run` runs a shot on a Dask cluster, :mod:`.contact` draws the contact
sheet. Dask is imported only when a shot runs.
"""

from __future__ import annotations

from .shot import ContactSpec, Frame, Shot, load_shot
from .tracks import Track

__all__ = ["ContactSpec", "Frame", "SequenceResult", "Shot", "Track", "load_shot",
           "render_sequence"]


def render_sequence(shot, **options):
    """Render a shot on Dask; see :func:`flaregen.sequence.run.render_sequence`."""
    from .run import render_sequence as run

    return run(shot, **options)


def __getattr__(name: str):
    if name == "SequenceResult":
        from .run import SequenceResult
        return SequenceResult
    raise AttributeError(name)
