"""Links: delay and packet loss of the states the followers receive, as a table of
which logged update each receiver uses."""

from __future__ import annotations

import math

import numpy as np

from quadformation.config.disturbances import LinksSection
from quadformation.errors import ParameterError


def delay_samples(delay: float, dt: float, *, key: str = "delay") -> int:
    """A delay in seconds as whole control periods: round(delay / dt), halves up.

    Raises
    ------
    ParameterError
        when a positive delay is shorter than half a period (it would round to no delay).
    """
    n = int(math.floor(delay / dt + 0.5))
    if delay > 0 and n == 0:
        raise ParameterError(f"[links] {key} = {delay!r} s is shorter than half a control "
                             f"period ({dt:g} s) and would round to no delay; use 0 or at "
                             f"least {dt / 2:g} s")
    return n


#: Control updates of loss draws handled at once (bounds the temporaries of large formations).
_LINK_CHUNK = 512


def _fill_link(out: np.ndarray, lag: int, loss: float, rng: np.random.Generator) -> None:
    """Fill ``out`` (T, ...) int32 with the index of the newest packet delivered at each update.

    Packet s (sent at update s) arrives at update s + lag unless lost (probability ``loss``,
    independently per entry); before the first delivered packet the index is 0. Loss draws
    are made ``_LINK_CHUNK`` updates at a time, in time order.
    """
    T = out.shape[0]
    k = np.arange(T, dtype=np.int32).reshape((T,) + (1,) * (out.ndim - 1))
    if loss == 0:
        out[...] = np.maximum(k - lag, 0)
        return
    out[:lag] = 0
    newest = np.full(out.shape[1:], -1, dtype=np.int32)  # last delivered packet so far
    for start in range(0, T - lag, _LINK_CHUNK):
        stop = min(start + _LINK_CHUNK, T - lag)
        lost = rng.random((stop - start,) + out.shape[1:]) < loss
        sent = np.where(lost, np.int32(-1), k[start:stop])
        np.maximum.accumulate(sent, axis=0, out=sent)
        np.maximum(sent, newest, out=sent)
        newest = sent[-1].copy()
        out[start + lag:stop + lag] = np.maximum(sent, 0)


def link_table(cfg: LinksSection, T: int, n_drones: int, rng: np.random.Generator, *,
               dt: float) -> np.ndarray:
    """Which logged update of drone j's state receiver i uses at update k.

    Parameters
    ----------
    cfg : the ``[links]`` section.
    T : number of control updates.  n_drones : N, drone 0 the leader.
    rng : the "links" generator of :func:`feature_generators`; split into (leader,
        neighbour) children, each drawn from only when its loss probability is > 0.
    dt : s, control period (delays are rounded to whole periods).

    Returns
    -------
    (T, N, N) int32; entry [k, i, j] is ``k - delay``, or the index of the last packet
    received when that one was lost, and 0 before the first packet arrives. A drone uses
    its own state ([k, i, i] = k) and the leader uses current states ([k, 0, j] = k).
    Zero delays and zero loss give exactly ``k`` everywhere. Memory: 4 T N^2 bytes.
    """
    k = np.arange(T, dtype=np.int32)
    table = np.broadcast_to(k[:, None, None], (T, n_drones, n_drones)).copy()
    if not cfg.active or n_drones < 2:
        return table
    leader_rng, neighbour_rng = rng.spawn(2)
    nf = n_drones - 1
    lag = delay_samples(cfg.leader_delay, dt, key="leader_delay")
    column = np.empty((T, nf), dtype=np.int32)
    _fill_link(column, lag, cfg.leader_loss, leader_rng)
    table[:, 1:, 0] = column
    if nf > 1:
        lag = delay_samples(cfg.neighbour_delay, dt, key="neighbour_delay")
        block = np.empty((T, nf, nf), dtype=np.int32)
        _fill_link(block, lag, cfg.neighbour_loss, neighbour_rng)
        own = np.arange(nf)
        block[:, own, own] = k[:, None]
        table[:, 1:, 1:] = block
    return table
