"""The closed loop's mathematics and its integrators, compiled by numba (``compiler.py``).

Each function is written once, UAV by UAV, on small tuples (``vec3``), and runs either as
numba's machine code or as plain Python (``compiler.plain_python``): the same operations in the
same order. One evaluation of the closed loop (``closed_loop.evaluate_into``) is, in order:
the formation frame (``formation``, ``path``), each UAV's reference (6) (``reference``, with
``tilt`` for (17b)), the controller (14)-(20) (``controller``, ``saturation``, ``jets``), what
each UAV receives over its links (``links``) and the rigid-body dynamics (5) (``dynamics``).
The integrators step it: ``rkmk4`` (fixed step, on SO(3)), ``dop853`` (adaptive) and ``hybrid``
(event-aligned, for messages). ``model`` holds the data they share as tuples of arrays.
"""
