"""Batched worlds: every sample of a batch equals its single-world run, bit for bit."""

import numpy as np
import pytest

from quadformation.batch import BATCH_SETTINGS, simulate_batch, structure_key
from quadformation.errors import ParameterError
from quadformation.metrics import compute_metrics
from quadformation.scenario import load_scenario
from quadformation.sim import simulate

BATCHED = [f"{k}={v}" for k, v in BATCH_SETTINGS.items()]
SHORT = ["sim.duration=3", "sim.final_window=1"]
SAMPLES = [
    ["formation.k_att=0.5"],
    ["formation.k_att=2", "plant.mass=1.1", "plant.inertia=0.8"],
    ["sensors.position_noise=0.01", "wind.turbulence='light'", "aero.body_drag=true",
     "links.leader_delay=0.02", "motors.tau=0.03", "seed=3"],
    ["leader.move_time=0.4", "sim.max_tilt_deg=30"],  # diverges mid-batch
    ["sim.duration=1.5", "sim.final_window=1"],  # ends early
]


def scenarios():
    return [load_scenario("x", BATCHED + SHORT + extra) for extra in SAMPLES]


@pytest.mark.slow
def test_three_worlds_equal_their_single_runs():
    """The quick check: three worlds, one diverging, 1.5 s."""
    scs = [load_scenario("x", BATCHED + ["sim.duration=1.5", "sim.final_window=1"] + extra)
           for extra in (SAMPLES[1], ["leader.hold=0.2", "leader.move_time=0.3",
                                      "sim.max_tilt_deg=20"], [])]
    batch = simulate_batch(scs)
    assert [r.status for r in batch] == ["completed", "diverged", "completed"]
    for sc, b in zip(scs, batch):
        alone = simulate(sc, progress=False)
        for key, arr in alone.arrays().items():
            np.testing.assert_array_equal(b.arrays()[key], arr, err_msg=key)


@pytest.mark.slow
def test_a_batch_equals_its_single_world_runs_bit_for_bit():
    scs = scenarios()
    batch = simulate_batch(scs)
    statuses = [r.status for r in batch]
    assert statuses == ["completed", "completed", "completed", "diverged", "completed"]
    for sc, b in zip(scs, batch):
        alone = simulate(sc, progress=False)
        assert (alone.status, alone.message) == (b.status, b.message)
        assert alone.arrays().keys() == b.arrays().keys()
        for key, arr in alone.arrays().items():
            np.testing.assert_array_equal(b.arrays()[key], arr, err_msg=f"{sc.name} {key}")
        ma, mb = compute_metrics(alone).as_dict(), compute_metrics(b).as_dict()
        for key in ("wall_time_s", "realtime_factor"):
            ma.pop(key), mb.pop(key)
        assert ma == mb
    assert len(batch[4].t) == 376 and len(batch[0].t) == 751


@pytest.mark.slow
def test_reused_log_buffers_give_the_same_answers():
    """A second batch flown in the buffers of a first one (left dirty, never zeroed, and of
    another length) still equals its single runs; the results must be consumed."""
    from quadformation.logstore import LogBuffers

    buffers = LogBuffers()
    first = [load_scenario("x", BATCHED + ["sim.duration=2", "sim.final_window=1"] + extra)
             for extra in SAMPLES[:3] + [["formation.k_att=1.5"]]]
    simulate_batch(first, buffers=buffers, consume=lambda i, r: None)
    second = [load_scenario("x", BATCHED + SHORT + extra)
              for extra in (SAMPLES[2], SAMPLES[3], SAMPLES[1])]
    got = simulate_batch(second, buffers=buffers,
                         consume=lambda i, r: (r.status, {k: v.copy()
                                                          for k, v in r.arrays().items()}))
    assert [g[0] for g in got] == ["completed", "diverged", "completed"]
    for sc, (status, arrays) in zip(second, got):
        alone = simulate(sc, progress=False)
        assert alone.status == status and alone.arrays().keys() == arrays.keys()
        for key, arr in alone.arrays().items():
            np.testing.assert_array_equal(arrays[key], arr, err_msg=f"{sc.name} {key}")
    with pytest.raises(ValueError, match="consume"):
        simulate_batch(second, buffers=buffers)


def test_samples_of_another_structure_or_setting_are_refused():
    with pytest.raises(ParameterError, match="one structure"):
        simulate_batch([load_scenario("x", BATCHED + SHORT),
                        load_scenario("x", BATCHED + SHORT + ["control.law=lqr"])])
    with pytest.raises(ParameterError, match="contacts = 'off'"):
        simulate_batch([load_scenario("x", SHORT)])
    assert structure_key(load_scenario("x")) == structure_key(load_scenario("xyz"))


@pytest.mark.slow  # compiles the batch kernel (5 s)
def test_contacts_off_leaves_a_contact_free_flight_unchanged_and_flags_a_near_floor_one():
    on = simulate(load_scenario("x", SHORT), progress=False)
    off = simulate(load_scenario("x", SHORT + ["sim.contacts=off"]), progress=False)
    for key, arr in on.arrays().items():
        np.testing.assert_array_equal(off.arrays()[key], arr, err_msg=key)
    assert not compute_metrics(off).contact_possible
    low = ["leader.start=[1, 0, 0.3]", "formation.followers=[[0.5, -1.4, 0.3], "
           "[0.1, 1.2, 0.3], [2.5, 0.2, 0.3]]", "leader.goal=[2, 0, 0.3]", "sim.contacts=off"]
    m = compute_metrics(simulate(load_scenario("x", SHORT + low), progress=False))
    assert m.contact_possible and m.min_altitude_m < 0.325


@pytest.mark.slow
def test_a_batched_sweep_gives_the_table_of_the_same_samples_flown_alone(tmp_path):
    """batch = 3 packs 5 samples into two models (one diverging sample included); the table
    equals batch = 1 with the batch settings set by hand (every sample flown alone)."""
    import concurrent.futures as cf

    import pyarrow.parquet as pq

    from quadformation import sweeps as sweep

    text = """
base = "x"
seed = 1
batch = {batch}
[set]
"sim.duration" = 2.0
"sim.final_window" = 1.0
{extra}
[grid]
"formation.k_att" = [0.5, 1.0, 2.0, 40.0, 1.5]
"""
    tables = []
    by_hand = "\n".join(f'"{k}" = "{v}"' for k, v in BATCH_SETTINGS.items())
    for batch, extra in ((3, ""), (1, by_hand)):
        path = tmp_path / f"b{batch}.toml"
        path.write_text(text.format(batch=batch, extra=extra), encoding="utf-8")
        spec = sweep.load_sweep(path)
        submitted = []

        class Counting(cf.ThreadPoolExecutor):
            def submit(self, fn, tasks, *a, **kw):
                submitted.append(len(tasks))
                return super().submit(fn, tasks, *a, **kw)

        ex = Counting(max_workers=1)
        sweep.run_sweep(spec, tmp_path / f"out{batch}",
                        lambda ex=ex: sweep.ExecutorHandle(ex, "threads", 1, ex.shutdown),
                        progress=False, figures=False)
        assert submitted == ([3, 2] if batch == 3 else [1] * 5)
        table = pq.read_table(tmp_path / f"out{batch}" / "results.parquet")
        tables.append(table.drop_columns(list(sweep.TIMING_COLUMNS) + ["overrides"]))
    assert tables[0].column("status").to_pylist() == ["completed"] * 3 + ["diverged",
                                                                          "completed"]
    assert tables[0].equals(tables[1])


def test_stacked_records_give_each_world_its_own_record_back():
    """stack_records / world_of: every world's fields come back with their values and kinds
    (arrays as views of the stack, padding only past each world's own extent), also in
    compiled code, where the record is rebuilt from views."""
    from typing import NamedTuple

    from quadformation.batch import stack_records, world_of
    from quadformation.jit import kernel

    class Inner(NamedTuple):
        gain: float
        on: bool
        table: np.ndarray

    class Outer(NamedTuple):
        inner: Inner
        rows: np.ndarray
        count: int

    rng = np.random.default_rng(4)
    records = [Outer(Inner(float(i) + 0.5, i % 2 == 0, rng.normal(size=(3 + i, 2))),
                     np.arange(i, dtype=np.int32), 7 * i) for i in range(3)]
    stacked = stack_records(records)
    assert stacked.inner.table.shape == (3, 5, 2) and stacked.rows.dtype == np.int32

    @kernel(cache=False)
    def pick(stacked, w):
        r = world_of(stacked, w)
        return r.inner.gain, r.inner.on, r.inner.table[-1, 1], r.rows.shape[0], r.count

    for w, rec in enumerate(records):
        got = world_of(stacked, w)
        assert type(got) is Outer and type(got.inner) is Inner
        assert got.inner.gain == rec.inner.gain and bool(got.inner.on) == rec.inner.on
        assert got.count == rec.count
        n = len(rec.inner.table)
        np.testing.assert_array_equal(got.inner.table[:n], rec.inner.table)
        np.testing.assert_array_equal(got.inner.table[n:], 0.0)  # the padding
        assert np.shares_memory(got.inner.table, stacked.inner.table)
        gain, on, last, n_rows, count = pick(stacked, w)
        assert (gain, on, count) == (rec.inner.gain, rec.inner.on, rec.count)
        assert last == stacked.inner.table[w, -1, 1] and n_rows == 2  # padded to the longest


@pytest.mark.slow
def test_a_batch_flown_for_its_metrics_keeps_only_what_they_read():
    """``read=metrics.LOG_READ`` (a sweep's rows without logs): the kept arrays and the
    metrics are those of the full batch, bit for bit, over worlds with motors, sensors,
    links and a divergence; the arrays not kept come back with no rows, never stale."""
    from quadformation.batch import unkept_arrays
    from quadformation.logstore import LogBuffers
    from quadformation.metrics import LOG_READ

    scs = scenarios()
    full = simulate_batch(scs)
    buffers = LogBuffers()
    lean = simulate_batch(scs, buffers=buffers, read=LOG_READ, consume=lambda i, r: (
        r.status, compute_metrics(r).as_dict(), {k: v.copy() for k, v in r.arrays().items()},
        r.leader_reference.copy()))
    # a world with [motors] keeps the rotors' last command and speed: the loop reads them
    # (nor qpos: a world whose flight ended is held at its start, not at a logged row; nor
    # ref: the leader's is the flight's input table, which the result carries instead; the
    # commands u are read by the control_effort metric, so they are kept)
    assert unkept_arrays([True], LOG_READ) == {"qpos", "qvel", "ref", "thrust", "law_log"}
    assert unkept_arrays([False], LOG_READ) == {"qpos", "qvel", "ref", "thrust", "law_log",
                                                 "rotor_speed", "rotor_speed_cmd"}
    assert unkept_arrays([False], None) == frozenset()
    for f, (status, metrics, arrays, leader_ref) in zip(full, lean):
        assert status == f.status
        assert f.leader_ref is None and len(leader_ref) == len(f.t) > 0
        np.testing.assert_array_equal(leader_ref, f.ref[:, 0])  # the logged rows, to the bit
        mf = compute_metrics(f).as_dict()
        for key in ("wall_time_s", "realtime_factor"):
            mf.pop(key), metrics.pop(key)
        assert metrics == mf
        for key, arr in f.arrays().items():
            if key in unkept_arrays([True], LOG_READ):
                assert arrays[key].shape == (0,) + arr.shape[1:], key
            else:
                np.testing.assert_array_equal(arrays[key], arr, err_msg=key)


def test_metrics_read_only_the_log_arrays_they_declare(tmp_path):
    """compute_metrics of a result whose every other log array is emptied is unchanged:
    what metrics.LOG_READ declares is all a flight flown for its metrics must keep, with
    the leader's reference table in place of ``ref`` (as a batch leaves it)."""
    import dataclasses

    from quadformation.logstore import LAYOUT
    from quadformation.metrics import LOG_READ

    res = simulate(load_scenario("x", ["sim.duration=1", "sim.final_window=0.5",
                                       "sensors.position_noise=0.01"]), progress=False)
    stripped = dataclasses.replace(res, **{k: getattr(res, k)[:0] for k in LAYOUT
                                           if k not in LOG_READ and getattr(res, k) is not None},
                                   leader_ref=res.ref[:, 0].copy())
    assert "ref" not in LOG_READ and len(stripped.ref) == 0
    a, b = compute_metrics(res).as_dict(), compute_metrics(stripped).as_dict()
    assert a == b
    # saved and read back, such a result keeps the leader's table (its metrics are the same)
    from quadformation.results import SimResult

    again = SimResult.load(stripped.save(tmp_path / "lean"))
    np.testing.assert_array_equal(again.leader_ref, res.ref[:, 0])
    assert compute_metrics(again).as_dict() == a
    assert SimResult.load(res.save(tmp_path / "full")).leader_ref is None


def test_only_batched_arrays_the_loop_never_reads_back_can_be_left_unkept():
    from quadformation.logstore import allocate

    arrays = allocate(10, 2, 3, measured=False, worlds=2, unkept=frozenset({"u"}))
    assert arrays["u"].shape == (2, 10, 2, 4) and arrays["u"].strides[1] == 0
    arrays["u"][0, 3, 1, 2] = 5.0  # every row is the one row
    assert arrays["u"][0, 7, 1, 2] == 5.0 and arrays["u"][1, 3, 1, 2] == 0.0
    for bad in ({"measured"}, {"state"}, {"nope"}):
        with pytest.raises(ValueError, match="unkept"):
            allocate(10, 2, 3, measured=False, worlds=2, unkept=frozenset(bad))
    with pytest.raises(ValueError, match="batched"):
        allocate(10, 2, 3, measured=False, unkept=frozenset({"u"}))
