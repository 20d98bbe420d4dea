"""One world's episode on the loop's host path: scenario loading, the law that turns the
current actions into commands, and the checks of what a caller hands in.

Shared by :class:`~quadformation.envs.single.FormationEnv` (one ``_Run``, flown one control
update per step) and the batched vector env (:mod:`quadformation.envs.vector`).
"""

from __future__ import annotations

import numpy as np
import tomli_w

from quadformation.envs.actions import ACTION_DIM, MODES, Commander
from quadformation.errors import ParameterError, ScenarioError
from quadformation.scenario import Scenario, load_scenario


def option_overrides(options) -> list[str]:
    """``--set`` strings of a reset's ``options`` mapping (dotted scenario keys to values),
    validated by the scenario loader exactly as ``--set`` is."""
    if options is None:
        return []
    if not isinstance(options, dict):
        raise ValueError(f"reset(options=...) takes a dict of scenario keys (e.g. "
                         f"{{'wind.mean': [2.0, 0.0, 0.0]}}), got {type(options).__name__}")
    out = []
    for key, value in options.items():
        if not isinstance(key, str):
            raise ValueError(f"reset options: key {key!r} is not a dotted scenario key")
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        try:
            text = tomli_w.dumps({"v": value}).split("=", 1)[1].strip()
        except TypeError:
            raise ValueError(f"reset options: {key} = {value!r} is not a TOML value "
                             "(number, bool, string or list of them)") from None
        out.append(f"{key}={text}")
    return out


def load_episode(scenario, overrides: list[str], options, seed: int | None) -> Scenario:
    """The scenario of one episode: the env's scenario and overrides, then the reset's
    options, then its seed; errors name the key (``--set KEY``) and what is accepted."""
    items = list(overrides) + option_overrides(options)
    if seed is not None:
        items.append(f"seed={int(seed)}")
    return load_scenario(scenario, items)


def check_mode(action_mode: str) -> None:
    if action_mode not in MODES:
        raise ValueError(f"action_mode = {action_mode!r}; accepted: {', '.join(MODES)}")


def checked_render_size(size) -> tuple[int, int]:
    """(width, height) px of an env's frames, checked as ``[video]`` width and height are
    (even whole numbers within their bounds).

    Raises
    ------
    ValueError
        naming what was given and what is accepted.
    """
    from quadformation.config.video import VideoOptions

    accepted = ("accepted: (width, height), even whole numbers of px, e.g. (640, 360); at "
                "most the [video] bounds")
    try:
        width, height = size
    except (TypeError, ValueError):
        raise ValueError(f"render_size = {size!r}: {accepted}") from None
    if any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) for v in (width, height)):
        raise ValueError(f"render_size = {size!r}: {accepted}")
    try:
        VideoOptions(width=int(width), height=int(height))
    except ParameterError as exc:
        raise ValueError(f"render_size = {size!r}: {exc}; {accepted}") from None
    return int(width), int(height)


def check_same_structure(sc: Scenario, n_followers: int, where: str) -> None:
    """An episode's scenario must keep the spaces: the number of followers."""
    if sc.n_followers != n_followers:
        raise ValueError(f"{where}: the options give {sc.n_followers} followers, but this "
                         f"env's spaces are for {n_followers} (formation.n_followers / "
                         "formation.followers cannot change between episodes)")


def checked_action(action, shape: tuple[int, ...], space) -> tuple[np.ndarray, int]:
    """(action clipped to [-1, 1] as float64, number of entries that were outside).

    Raises
    ------
    ValueError
        naming the space, for an action of the wrong shape or dtype or with NaN / inf.
    """
    a = np.asarray(action)
    if a.dtype == object or a.dtype.kind not in "fiu":
        raise ValueError(f"action of dtype {a.dtype} for {space}: expected real numbers "
                         "(float32 or float64)")
    if a.shape != shape:
        raise ValueError(f"action of shape {a.shape} for {space}: expected shape {shape}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"action for {space} holds {a[tuple(bad)]} at index "
                         f"{tuple(int(i) for i in bad)}: every entry must be finite")
    outside = int(np.count_nonzero((a < -1.0) | (a > 1.0)))
    if outside:
        a = np.clip(a, -1.0, 1.0)
    return a, outside


class EpisodeLaw:
    """The host law of one episode (:mod:`quadformation.laws.host`): the commands the
    followers' current actions give, the leader flown by the scenario's law. Named after
    the scenario's law, so the episode's result reads as a ``quadformation run`` of it.

    Attributes
    ----------
    action : (n, dim) the followers' current actions, set before each control update.
    ref_log : the run's (T, N, 12) reference log, where a corrected reference is written.
    """

    def __init__(self, commander: Commander):
        self.commander = commander
        law = commander.law
        self.name, self.log_name, self.log_size = law.name, law.log_name, law.log_size
        self.action = np.zeros((commander.n - 1, ACTION_DIM[commander.mode]))
        self.ref_log = None
        self.k = 0

    def reset(self, n_drones: int, dt: float) -> None:
        self.commander.reset()

    def update(self, t: float, x: np.ndarray, ref: np.ndarray, thrust_ff: float):
        u, log, used = self.commander.commands(x, ref, thrust_ff, self.action)
        if used is not ref and self.ref_log is not None:
            self.ref_log[self.k] = used  # the result records the reference that was tracked
        return (u, log) if self.log_size else u


def build_commander(sc: Scenario, action_mode: str) -> Commander:
    from quadformation.sim import build_controller

    try:
        return Commander(action_mode, sc, build_controller(sc))
    except ParameterError as exc:
        raise ScenarioError(f"{sc.source}: {exc}") from None


def episode_steps(sc: Scenario) -> int:
    """Env steps of an episode: control periods in ``sim.duration``."""
    return int(round(sc.sim.duration * sc.sim.control_rate))
