"""Hermite interpolation between the ends of a simulation's steps, one step's samples at a time
or many steps' at once, and signals whose samples are formed many at once (the recorder of
`drake_hoop.hybrid`)."""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

__all__ = ["DeferredSamples", "VectorisedSignal", "interpolate_samples", "hermite"]


class DeferredSamples:
    """Samples whose interpolation waits for the end of the run.

    Parameters
    ----------
    nodes : tuple of ndarray
        The Hermite nodes of their step (or two joined steps): node times (2 or 3), the states
        there (one row per node) and the slopes.
    times : ndarray
        The sample times.
    tag : tuple
        What the samples are of, for the recorder: the plant's rows, (mode, jump counter); a
        sampled signal, (the step's discrete state, the signal's name).
    """

    def __init__(self, nodes, times, tag):
        self.nodes, self.times, self.tag = nodes, times, tag

    def __getitem__(self, key):  # a chunk's leading row dropped
        return DeferredSamples(self.nodes, self.times[key], self.tag)


@dataclasses.dataclass(frozen=True)
class VectorisedSignal:
    """A signal of `simulate_hybrid` whose grid samples are formed many at once.

    Attributes
    ----------
    port : OutputPort
        The signal (evaluated at the jump and end samples).
    rows : callable
        ``rows(context, states)`` -> ndarray (n, size): the port's values with the root
        continuous states ``states`` (n, one row per sample) in the discrete and abstract state
        of ``context`` (a root context of the simulated system; its time and continuous state
        are arbitrary), equal to evaluating ``port`` at each sample. For a port that depends on
        the time only through the state.
    reads_context : bool
        False for ``rows`` that use the continuous states alone (``context`` is then None): all
        the run's samples are formed in one call, and no step's discrete state is kept for them.
    """

    port: object
    rows: Callable
    reads_context: bool = True


def interpolate_samples(samples):
    """All the samples of many steps interpolated in one evaluation of `hermite`.

    Parameters
    ----------
    samples : sequence of DeferredSamples
        All with the same number of nodes.

    Returns
    -------
    (ndarray, ndarray, list of int)
        The sample times in order, the states there (one row per sample) and the number of
        samples of each entry of ``samples``.
    """
    counts = [len(s.times) for s in samples]
    owner = np.repeat(np.arange(len(samples)), counts)  # the sample's step

    def stacked(i):  # node-major: (nodes, samples, ...)
        return np.swapaxes(np.array([s.nodes[i] for s in samples])[owner], 0, 1)

    times = np.concatenate([s.times for s in samples])
    return times, hermite(stacked(0)[..., None], stacked(1), stacked(2), times), counts


def hermite(nodes, values, slopes, times, derivative: int = 0) -> np.ndarray:
    """The Hermite interpolant through ``values`` and ``slopes`` at 2 or 3 ``nodes``, at ``times``.

    Newton's divided differences on the doubled nodes (cubic for two nodes, quintic for three),
    written out because the recorder calls this for every step with samples.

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
