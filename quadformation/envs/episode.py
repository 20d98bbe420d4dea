"""One world's episode on the loop's host path: scenario loading, the law that turns the
current actions into commands, the followers' observations, and the checks of what a
caller hands in; and a policy of the env flown as a plain-Python law (:class:`PolicyLaw`,
:func:`policy_law`: in ``simulate`` and in sweeps).

Shared by :class:`~quadformation.envs.single.FormationEnv` (one ``_Run``, flown one control
update per step) and the batched vector env (:mod:`quadformation.envs.vector`).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses

import numpy as np

from quadformation.config.fields import toml_value
from quadformation.config.loader import relabel_overrides, renamed_overrides
from quadformation.envs.actions import ACTION_DIM, MODES, Commander
from quadformation.envs.observe import OBSERVATIONS, Observer, Tasks, finite_or_zero, relative_size
from quadformation.errors import ParameterError, ScenarioError
from quadformation.layout import NX
from quadformation.scenario import Scenario, load_scenario


def option_items(options, *, top: bool = True) -> dict[str, object]:
    """A reset's ``options`` as dotted scenario keys to values: a nested mapping's keys are
    read as dotted (``{"control": {"law": "lqr"}}`` is ``control.law``), so an option
    changes the keys it names and leaves the rest of their table as the scenario has it.

    A key is a scenario key, validated as ``--set`` (an unknown one refused with the
    accepted names), when it holds a dot, names a scenario table or top-level key, or holds
    a mapping. Any other key (a plain name such as PettingZoo's ``parallel_api_test``
    placeholder ``{"options": 1}``) is not the env's: it is ignored with a warning that
    names the scenario's tables and top-level keys (:func:`foreign_options`)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"reset(options=...) takes a dict of scenario keys (e.g. "
                         f"{{'wind.mean': [2.0, 0.0, 0.0]}}), got {type(options).__name__}")
    out = {}
    foreign = foreign_options(options) if top else []
    for key, value in options.items():
        if key in foreign:
            continue
        if not isinstance(key, str) or not key:
            raise ValueError(f"reset options: key {key!r} is not a dotted scenario key")
        if isinstance(value, dict):
            if not value:
                raise ValueError(f"reset options: {key} = {{}} names no key of [{key}]; give "
                                 f"the keys to change, e.g. {{'{key}.NAME': value}}")
            out.update({f"{key}.{k}": v
                        for k, v in option_items(value, top=False).items()})
        else:
            out[key] = value
    return out


def scenario_names() -> list[str]:
    """The scenario's top-level keys and tables (plug-in laws' tables included)."""
    from quadformation.config.scenario import TOP_LEVEL, sections

    return list(TOP_LEVEL) + list(sections())


def foreign_options(options: dict) -> list:
    """The keys of a reset's ``options`` that are not scenario keys (:func:`option_items`):
    plain names (no dot) of no scenario table or top-level key, with a value that is not a
    mapping. Each is reported by a warning (Gymnasium's logger) and otherwise ignored."""
    names = set(scenario_names())
    foreign = [k for k, v in options.items()
               if isinstance(k, str) and k and "." not in k and k not in names
               and not isinstance(v, dict)]
    if foreign:
        import gymnasium as gym

        gym.logger.warn(
            f"reset options {', '.join(map(repr, foreign))}: not scenario keys, ignored (a "
            "scenario key is dotted, 'TABLE.KEY', or a top-level key; tables and top-level "
            f"keys: {', '.join(sorted(names))})")
    return foreign


def option_overrides(options) -> dict[str, str]:
    """A reset's ``options`` (:func:`option_items`) as dotted keys to the TOML text of
    their values: ``--set KEY=TEXT`` each, validated by the scenario loader exactly as
    ``--set`` is."""
    out = {}
    for key, value in option_items(options).items():
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        try:
            text = toml_value(value)
        except TypeError:
            raise ValueError(f"reset options: {key} = {value!r} is not a TOML value "
                             "(number, bool, string or list of them)") from None
        out[key] = text
    return out


def _as_options(text: str, keys) -> str:
    """A loader's error with the ``--set KEY`` of each option key named as the reset's
    option it came from (:func:`quadformation.config.loader.renamed_overrides`)."""
    return renamed_overrides(text, {key: "reset options " for key in keys})


def _label(source: str, keys) -> str:
    """An episode's ``source`` (what errors found after loading name): the file, the env's
    own overrides as ``--set`` and the reset's options (``keys``) as such; not the episode's
    seed, which the env gives every episode."""
    def named(given: list[str]) -> str:
        own = sorted(set(given) - set(keys) - {"seed"})
        label = f" with --set {', '.join(own)}" if own else ""
        if keys:
            label += f"{',' if own else ' with'} reset options {', '.join(sorted(keys))}"
        return label

    return relabel_overrides(source, named)


def load_episode(scenario, overrides: list[str], options, seed: int | None) -> Scenario:
    """The scenario of one episode: the env's scenario and overrides, then the reset's
    options, then its seed; errors name the key (``reset options KEY``, or ``--set KEY``
    for the env's own overrides) and what is accepted, and so do the errors found after
    loading (the scenario's ``source``: e.g. a law that cannot fly the action mode)."""
    given = option_overrides(options)
    items = list(overrides) + [f"{key}={text}" for key, text in given.items()]
    keys = list(given)
    if seed is not None:
        items.append(f"seed={int(seed)}")
    try:
        sc = load_scenario(scenario, items)
    except ScenarioError as exc:
        if not options:
            raise
        raise ScenarioError(_as_options(str(exc), keys)) from None
    return sc.replace(source=_label(sc.source, keys))


@contextlib.contextmanager
def draws_undone_if_raising(env, worlds: list | None = None):
    """An env's generator (Gymnasium's ``_np_random`` and its seed) and the ``worlds``'
    generators (a list, entries None or ``np.random.Generator``) as they were if the block
    raises: a reset or autoreset that fails draws nothing, so the next one's seeds are
    those it would have had. Copies are put back (a generator's state and its seed
    sequence's count of spawned children: ``spawn`` advances the latter)."""
    worlds = worlds if worlds is not None else []
    kept = (copy.deepcopy(env._np_random), env._np_random_seed, copy.deepcopy(list(worlds)))
    try:
        yield
    except BaseException:
        env._np_random, env._np_random_seed = kept[0], kept[1]
        worlds[:] = kept[2]
        raise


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


def render_fps(sc: Scenario, policy_rate=None) -> int | float:
    """Steps an episode of ``sc`` takes per simulated second, its ``sim.control_rate`` over
    the control updates of a step (``policy_rate``; an int when whole): an env's
    ``metadata["render_fps"]``, as Gymnasium has it (a MuJoCo env's is 1 / dt), so that a
    recorder that keeps a frame per step (``RecordVideo``) plays the episode at its own
    pace."""
    rate = float(sc.sim.control_rate) / updates_per_step(sc, policy_rate)
    return int(rate) if rate.is_integer() else rate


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


def build_commander(sc: Scenario, action_mode: str, base: str | None = None) -> Commander:
    """The :class:`Commander` of an episode of ``sc``; its law (the leader's, and the
    followers' in ``reference`` mode) is the scenario's ``control.law``, or the registered
    law ``base`` designed for ``sc`` as a run of ``control.law = base`` would be."""
    from quadformation.laws.host import is_host_law
    from quadformation.sim import build_controller

    try:
        if base is not None:
            sc = sc.replace(control=dataclasses.replace(sc.control, law=base))
        controller = build_controller(sc)
    except ParameterError as exc:
        raise ScenarioError(f"{sc.source}: {exc}") from None
    if is_host_law(controller):
        raise ScenarioError(
            f"{sc.source}: control.law = {sc.control.law!r} is a plain-Python law; an "
            "environment flies its scenario's law (the leader's, and the baseline of every "
            "action mode) as a compiled kernel, across worlds in the vector env: choose a "
            "compiled law (pdc, lqr, pid, or a plug-in whose controller has law(): "
            "docs/extending.md), or fly this one with quadformation run / simulate")
    try:
        return Commander(action_mode, sc, controller)
    except ParameterError as exc:
        raise ScenarioError(f"{sc.source}: {exc}") from None


def check_observation(observation: str, absolute) -> None:
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation = {observation!r}; accepted: {', '.join(OBSERVATIONS)}")
    if not isinstance(absolute, bool):
        raise ValueError(f"absolute = {absolute!r}: expected True or False")
    if absolute and observation != "relative":
        raise ValueError("absolute=True adds the absolute position and velocity to the "
                         "relative observation; the full one holds them already")


def observation_size(observation: str, n: int, dim: int, absolute: bool) -> int:
    """Entries of one follower's observation (:mod:`quadformation.envs.observe`)."""
    return relative_size(n, dim, absolute) if observation == "relative" else Observer(n).size


def updates_per_step(sc: Scenario, policy_rate, where: str = "policy_rate") -> int:
    """Control updates one env step flies: ``sim.control_rate / policy_rate``, a whole
    number (None: 1, a step per control update).

    Raises
    ------
    ValueError
        naming the rates and the policy rates that divide the control rate.
    """
    if policy_rate is None:
        return 1
    rate = float(sc.sim.control_rate)
    if isinstance(policy_rate, bool) or not isinstance(policy_rate, (int, float, np.number)) \
            or not np.isfinite(policy_rate) or policy_rate <= 0:
        raise ValueError(f"{where} = {policy_rate!r}: expected a rate in Hz > 0 or None")
    m = rate / float(policy_rate)
    if abs(m - round(m)) > 1e-9 or round(m) < 1:
        ok = [rate / k for k in range(1, 26) if (rate / k).is_integer()]
        raise ValueError(f"{where} = {policy_rate!r} Hz does not divide sim.control_rate = "
                         f"{rate:g} Hz into whole control updates per step; accepted, e.g.: "
                         + ", ".join(f"{r:g}" for r in ok) + " (or None: the control rate)")
    return int(round(m))


def follower_observations(observer: Observer, measured: np.ndarray, links: np.ndarray | None,
                          row: int, ref: np.ndarray, radius: np.ndarray, d: np.ndarray,
                          kind: str = "full", task: Tasks | None = None,
                          last: np.ndarray | None = None, absolute: bool = False
                          ) -> np.ndarray:
    """(n, size) float32 the followers' observations at control update ``row``
    (:mod:`quadformation.envs.observe`; NaN entries 0).

    Parameters
    ----------
    measured : (T, N, 12) the measured states of every update up to ``row`` (the log's).
    links : (T, N, N) the flight's link table (:func:`disturbances.link_table`), or None
        with ``[links]`` off.
    ref : (N, 12) the loop's references at ``row``.  radius, d : (1,) m, R and d.
    kind : ``"full"`` or ``"relative"``; the latter reads ``task`` (one world's
        :class:`Tasks`), ``last`` (n, dim) the last actions and ``absolute``.
    """
    rows = None if links is None else links[row][None, 1:]
    received = observer.received(measured[None] if rows is not None else measured[row][None],
                                 rows)
    if kind == "relative":
        return finite_or_zero(observer.relative(measured[row][None, 1:], received, task,
                                                last[None], radius, d, absolute)[0])
    return finite_or_zero(observer.observe(measured[row][None, 1:], received, ref[None],
                                           radius, d)[0])


class PolicyLaw:
    """A policy of the env flown as a plain-Python law (:mod:`quadformation.laws.host`):
    at every control update the followers' observations exactly as
    :class:`~quadformation.envs.single.FormationEnv` returns them, the policy's action for
    them, and the commands the env flies for that action (:class:`EpisodeLaw`: in
    ``reference`` mode the base law on the corrected references). A zero action flies the
    base law's own run, bit for bit.

    A host law is given the measured states x of the current update only, but a follower's
    observation holds the states its links delivered (``[links]``: delayed, lost), rows of
    earlier updates. So the law keeps every x it is given (its copy of the measured log)
    and draws the flight's link table from the scenario's seed with the flight's own
    function and generator (:func:`disturbances.link_table`, ``feature_generators(seed)
    ["links"]``): the observation is the env's to the bit, and so is the flight
    (``tests/test_examples.py``) -- but for the result's ``ref``, which holds the formation
    layer's references (a host law does not write the log; the env's result records the
    corrected ones). As in the env, the final row's command (logged, no physics follows)
    repeats the last action.

    Parameters
    ----------
    sc : the flight's scenario (its seed: the link table).
    policy : ``policy(obs) -> action``: obs (n, obs_size) float32, action (n, dim) in the
        env's action space (clipped to [-1, 1] as the env clips it).
    action_mode, policy_rate, observation, absolute : the env's (:class:`FormationEnv`):
        the policy is asked at every ``sim.control_rate / policy_rate``-th update and its
        action held in between.
    base : the law the actions act on (and the leader's): a registered law's name; None:
        the scenario's ``control.law``.
    name : what results call the law.
    """

    def __init__(self, sc: Scenario, policy, *, action_mode: str = "reference",
                 base: str | None = "pdc", name: str = "policy", policy_rate=None,
                 observation: str = "relative", absolute: bool = False):
        from quadformation import disturbances
        from quadformation.config.scenario import control_updates

        check_mode(action_mode)
        check_observation(observation, absolute)
        self.updates = updates_per_step(sc, policy_rate)
        self.observation, self.absolute = observation, absolute
        self.task = Tasks.of([sc])
        self.policy = policy
        self.inner = EpisodeLaw(build_commander(sc, action_mode, base))
        self.name = name
        self.log_name, self.log_size = self.inner.log_name, self.inner.log_size
        n = sc.n_followers
        self.observer = Observer(n)
        self.shape = (n, ACTION_DIM[action_mode])
        self.space = f"Box(-1.0, 1.0, {self.shape}, float32)"
        self.radius = np.array([sc.formation.radius])
        self.d = np.array([sc.d])
        T, N = control_updates(sc), 1 + n
        self.measured = np.full((T, N, NX), np.nan)
        self.links = (disturbances.link_table(sc.links, T, N,
                                              disturbances.feature_generators(sc.seed)["links"],
                                              dt=1.0 / sc.sim.control_rate)
                      if sc.links.active else None)
        self.k = 0

    def reset(self, n_drones: int, dt: float) -> None:
        self.inner.reset(n_drones, dt)
        self.inner.action = np.zeros(self.shape)
        self.measured[:] = np.nan
        self.k = 0

    def observe(self, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """The followers' observations (n, obs_size) at this update: x (N, 12) the measured
        states given to the law, ref (N, 12) its references; records x."""
        k = self.k
        self.measured[k] = x
        return follower_observations(self.observer, self.measured, self.links, k, ref,
                                     self.radius, self.d, self.observation, self.task,
                                     self.inner.action, self.absolute)

    def update(self, t: float, x: np.ndarray, ref: np.ndarray, thrust_ff: float):
        if self.k % self.updates:  # within a step: the action held
            self.measured[self.k] = x
        else:
            obs = self.observe(x, ref)
            if self.k < len(self.measured) - 1 or self.k == 0:
                self.inner.action = checked_action(self.policy(obs), self.shape,
                                                   self.space)[0]
        # else the final row: its command is logged without physics, from the last action,
        # as the env's episode ends (its final observation comes with `truncated`)
        self.inner.k = self.k
        self.k += 1
        return self.inner.update(t, x, ref, thrust_ff)


def policy_law(policy, *, name: str = "policy", base: str = "pdc",
               action_mode: str = "reference", doc: str = "", **env):
    """A :class:`~quadformation.laws.Law` (for :func:`quadformation.laws.register`) that
    flies ``policy`` as :class:`PolicyLaw` on the law ``base``: ``control.law = name``
    then selects it in scenarios and sweeps (in the process that registered it: a sweep
    flies it on an in-process executor). It logs what ``base`` logs. ``env``: the env's
    ``policy_rate``, ``observation`` and ``absolute`` (:class:`PolicyLaw`)."""
    from quadformation.config.registry import Law, get_law

    check_mode(action_mode)
    law = get_law(base)
    return Law(name=name, log_name=law.log_name, log_size=law.log_size,
               build=lambda sc: PolicyLaw(sc, policy, action_mode=action_mode, base=base,
                                          name=name, **env),
               doc=doc or f"a policy of the env's {action_mode} mode on {base}")


def episode_steps(sc: Scenario) -> int:
    """Env steps of an episode: control periods in ``sim.duration``."""
    return int(round(sc.sim.duration * sc.sim.control_rate))
