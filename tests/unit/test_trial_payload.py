"""A trial's message to its sandboxes: what a child rebuilds is what the supervisor sent."""

from __future__ import annotations

import dataclasses
import socket

import numpy as np
import pytest

from fddbench import load_scenario
from fddbench.detect.channel import Channel
from fddbench.detect.sandbox.wire import pack as _pack
from fddbench.detect.sandbox.wire import read_trial as _read_trial
from fddbench.detect.sandbox.wire import trial_payload
from fddbench.detect.sandbox.wire import unpack as _unpack
from fddbench.detector import NominalModel, Observations
from fddbench.sim.simulate import simulate


@pytest.fixture(scope="module")
def sent() -> tuple[Observations, NominalModel]:
    sc = load_scenario("addsafe-disconnection")
    trial = simulate(sc, run=3, seed=5)
    return trial.observations, NominalModel.from_scenario(sc, trial.observations)


def _through_channel(kind: bytes, parts: tuple) -> bytearray:
    """The message as a child receives it: its kind byte first, in a buffer of its own."""
    a, b = socket.socketpair()
    tx, rx = Channel(a), Channel(b)
    try:
        tx.send(kind, *parts)
        return rx.recv(1 << 30)
    finally:
        tx.close()
        rx.close()


def test_a_child_rebuilds_the_same_observations_and_model(sent) -> None:
    obs, model = sent
    payload = trial_payload(obs, model)
    request = _through_channel(b"s", payload.parts)
    assert len(request) == 1 + payload.nbytes
    got_obs, got_model = _read_trial(memoryview(request))
    assert type(got_obs) is Observations and type(got_model) is NominalModel
    for f in dataclasses.fields(obs):
        a, b = getattr(obs, f.name), getattr(got_obs, f.name)
        assert a.tobytes() == b.tobytes() and a.dtype == b.dtype and a.shape == b.shape
    for f in dataclasses.fields(model):
        a, b = getattr(model, f.name), getattr(got_model, f.name)
        if isinstance(a, np.ndarray):
            assert a.tobytes() == b.tobytes()
        else:
            assert a == b
    assert got_model.vector.tobytes() == model.vector.tobytes()


def test_the_arrays_are_aligned_writeable_and_the_childs_own(sent) -> None:
    """Aligned and writeable: the compiled kernels take them as they are (no JIT fallback, no
    copy). The child's own: nothing it does reaches the sender's arrays."""
    obs, model = sent
    request = _through_channel(b"r", trial_payload(obs, model).parts)
    got_obs, got_model = _read_trial(memoryview(request))
    for a in [*vars(got_obs).values(), got_model.gain, got_model.ch_const]:
        assert a.flags.aligned and a.flags.writeable and a.flags.c_contiguous
        assert not any(np.shares_memory(a, b) for b in vars(obs).values())
    before = obs.y.copy()
    got_obs.y[:] = 0.0
    assert np.array_equal(obs.y, before)


def test_other_fields_travel_in_the_pickle(sent) -> None:
    """An array that is not float64 of the trial's length is not a block row, yet arrives."""
    obs, model = sent
    odd = dataclasses.replace(model, gain=model.gain[:-1].copy())
    _, got_model = _read_trial(memoryview(_through_channel(b"s", trial_payload(obs, odd).parts)))
    assert got_model.gain.tobytes() == odd.gain.tobytes()
    assert got_model.ch_const.tobytes() == model.ch_const.tobytes()


def test_a_cut_message_is_refused(sent) -> None:
    obs, model = sent
    request = _through_channel(b"s", trial_payload(obs, model).parts)
    with pytest.raises(ValueError, match="length"):
        _read_trial(memoryview(request)[:-8])


def test_replies_round_trip_aligned() -> None:
    arrays = {"alarm": np.arange(7) % 2 == 0, "indicator": np.linspace(0, 1, 7), "scalar": np.array(2.5)}
    header, got = _unpack(_through_channel(b"", tuple(_pack({"status": "ok", "x": 1}, arrays))))
    assert header == {"status": "ok", "x": 1}
    assert set(got) == set(arrays)
    for k, v in arrays.items():
        assert got[k].dtype == v.dtype and got[k].shape == v.shape and np.array_equal(got[k], v)
    assert got["indicator"].flags.aligned


def test_a_batchs_replies_travel_as_one_message_each_aligned() -> None:
    from fddbench.detect.sandbox.wire import pack_replies, unpack_replies

    # Odd lengths of bool arrays: each reply after the first must still start 8-byte aligned.
    replies = [
        ({"status": "ok", "i": i}, {"alarm": np.arange(5 + i) % 3 == 0, "x": np.linspace(0, i, 5 + i)})
        for i in range(3)
    ]
    replies.append(({"status": "error", "message": "boom"}, {}))
    message = _through_channel(b"", tuple(pack_replies([_pack(h, a) for h, a in replies])))
    got = unpack_replies(message)
    assert [h for h, _ in got] == [h for h, _ in replies]
    for (_, want), (_, arrays) in zip(replies, got, strict=True):
        assert set(arrays) == set(want)
        for k, v in want.items():
            assert arrays[k].dtype == v.dtype and np.array_equal(arrays[k], v)
        assert all(a.flags.aligned for a in arrays.values())
    single = unpack_replies(_through_channel(b"", tuple(_pack({"status": "ok"}, {"indicator": np.ones(3)}))))
    assert len(single) == 1 and single[0][0] == {"status": "ok"}


def test_a_batch_reply_that_does_not_add_up_is_refused() -> None:
    import json
    import struct

    from fddbench.detect.sandbox.wire import pack_replies, unpack_replies

    parts = pack_replies([_pack({"status": "ok"}, {"x": np.ones(4)})] * 2)
    good = b"".join(bytes(memoryview(p)) for p in parts)
    for cut in (good[:-8], good + bytes(8)):
        with pytest.raises(ValueError):
            unpack_replies(cut)
    head = json.dumps({"_replies": [0, -3]}).encode()
    with pytest.raises(ValueError, match="positive"):
        unpack_replies(struct.pack("<I", len(head)) + head)


def test_a_new_skeleton_is_read_anew(sent) -> None:
    """A child keeps the last skeleton it unpickled: the next trial of the same scenario
    reuses it, and any trial whose skeleton differs gets its own."""
    obs, model = sent
    other = dataclasses.replace(model, position_noise_m=model.position_noise_m * 2)
    got = []
    for m in (model, model, other, model):
        got.append(_read_trial(memoryview(_through_channel(b"s", trial_payload(obs, m).parts)))[1])
    assert [g.position_noise_m for g in got] == [model.position_noise_m] * 2 + [
        other.position_noise_m,
        model.position_noise_m,
    ]
    assert got[0].plant is got[1].plant and got[0] is not got[1]
    assert got[1].plant == got[2].plant == model.plant


def test_a_skeleton_is_pickled_again_when_anything_in_it_changes(sent) -> None:
    obs, model = sent
    variants = [
        model,
        dataclasses.replace(model, position_noise_m=model.position_noise_m * 2),
        dataclasses.replace(model, quantisation_step_m=0.0),
        dataclasses.replace(model, quantisation_step_m=0),  # equal, of another type
        dataclasses.replace(model, plant=dataclasses.replace(model.plant)),  # an equal copy
        dataclasses.replace(model, sample_period_s=0.02),
        model,
    ]
    for m in variants:
        got = _read_trial(memoryview(_through_channel(b"s", trial_payload(obs, m).parts)))[1]
        for f in ("position_noise_m", "quantisation_step_m", "sample_period_s", "plant", "flight"):
            assert getattr(got, f) == getattr(m, f) and type(getattr(got, f)) is type(getattr(m, f))


def test_threads_get_their_own_skeletons(sent) -> None:
    """A Dask worker may run several tasks in threads: a payload never takes another thread's
    skeleton, and a read never another message's. A stress test: the caches are replaced whole
    and read once (race-free by construction), and threads switch here as often as they can."""
    import sys
    import threading

    obs, model = sent
    models = [dataclasses.replace(model, position_noise_m=model.position_noise_m * (k + 1)) for k in range(4)]
    wrong: list[int] = []

    def work(k: int) -> None:
        for _ in range(200):
            message = b"s" + b"".join(bytes(p) for p in trial_payload(obs, models[k]).parts)
            got = _read_trial(memoryview(bytearray(message)))[1]
            if got.position_noise_m != models[k].position_noise_m:
                wrong.append(k)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not wrong
