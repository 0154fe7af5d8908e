"""Hermite interpolation between the ends of a simulation's steps, one step's samples at a time
or many steps' at once, and signals whose samples are formed many at once (the recorder of
`drake_hoop.recording`)."""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

__all__ = ["VectorisedSignal", "hermite"]


@dataclasses.dataclass(frozen=True)
class VectorisedSignal:
    """A signal of `simulate_hybrid` whose grid samples are formed many at once.

    Parameters
    ----------
    port : OutputPort
        The signal (evaluated at the jump and end samples).
    rows : callable
        ``rows(context, states)`` -> ndarray (n, size): the port's values with the root
        continuous states ``states`` (n, one row per sample) in the discrete and abstract state
        of ``context`` (a root context of the simulated system; its time and continuous state
        are arbitrary), equal to evaluating ``port`` at each sample. For a port that depends on
        the time only through the state.
    reads_context : bool, optional
        False for ``rows`` that use the continuous states alone (``context`` is then None): all
        the run's samples are formed in one call, and no step's discrete state is kept for them.
        True by default.
    """

    port: object
    rows: Callable
    reads_context: bool = True


def hermite(nodes, values, slopes, times, derivative: int = 0) -> np.ndarray:
    """The Hermite interpolant through ``values`` and ``slopes`` at 2 or 3 ``nodes``, at ``times``.

    Newton's divided differences on the doubled nodes (cubic for two nodes, quintic for three),
    written out (the same arithmetic for one step's nodes and for many steps' at once).

    Parameters
    ----------
    nodes : array_like (2 or 3), or ndarray (2 or 3, n, 1)
        The node times; or per sample (node-major), for many steps at once.
    values, slopes : ndarray (2 or 3, k), or (2 or 3, n, k)
        The states and their time derivatives at the nodes.
    times : array_like (n)
        Where to interpolate.
    derivative : {0, 1, 2}
        The interpolant itself, or its first or second time derivative (two nodes only).

    Returns
    -------
    ndarray (n, k)
    """
    if derivative not in (0, 1, 2) or (derivative and len(nodes) != 2):
        raise ValueError(f"derivative must be 0, 1 or 2, and 0 with three nodes; got "
                         f"{derivative!r} with {len(nodes)} nodes")
    dt = np.asarray(times, dtype=float)[:, None]
    if np.ndim(nodes) == 1:  # one step's nodes (every step): Python floats, the same arithmetic
        nodes = [float(node) for node in nodes]
    a, b = nodes[0], nodes[1]
    xa, xb, da, db = values[0], values[1], slopes[0], slopes[1]
    ba = b - a
    ab = (xb - xa) / ba
    aab, abb = (ab - da) / ba, (db - ab) / ba
    aabb = (abb - aab) / ba
    from_a, from_b = dt - a, dt - b
    if derivative == 1:
        return da + from_a * (2.0 * aab + (2.0 * from_b + from_a) * aabb)
    if derivative == 2:
        return 2.0 * aab + (2.0 * from_b + 4.0 * from_a) * aabb
    if len(nodes) == 2:
        tail = aab + from_b * aabb
    else:
        c, xc, dc = nodes[2], values[2], slopes[2]
        cb, ca = c - b, c - a
        bc = (xc - xb) / cb
        bbc, bcc = (bc - db) / cb, (dc - bc) / cb
        abbc, bbcc = (bbc - abb) / ca, (bcc - bbc) / cb
        aabbc, abbcc = (abbc - aabb) / ca, (bbcc - abbc) / ca
        aabbcc = (abbcc - aabbc) / ca
        tail = aab + from_b * (aabb + from_b * (aabbc + (dt - c) * aabbcc))
    return xa + from_a * (da + from_a * tail)
