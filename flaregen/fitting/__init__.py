"""Kernels fitted to the exact tracer: per-light pupil fits, piecewise fits over positions and
directions, the exact-traced rays they are fitted and tested on, where their error sits and
what they cost per ray.

- :mod:`.fitdata`: landing rays in a box of normalised inputs or at one light, and the fixed
  held-out test sets;
- :mod:`.piecewise`: adaptive pieces (a partition of boxes, least squares, Lawson rounds);
- :mod:`.perlight`: the render's fitted kernels (per light, or pieces for an image source);
- :mod:`.errormap`: error statistics and maps on held-out rays;
- :mod:`.costmodel`: floating-point operations per ray of a system, single or in pieces.
"""
