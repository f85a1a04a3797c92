"""Trial slots in shared memory (fddbench.detect.slots), both sides in one process."""

from __future__ import annotations

import mmap

import numpy as np
import pytest

from fddbench.detect import slots
from fddbench.detect.slots import SLOT_BYTES, SLOTS, SlotReader, TrialSlots

pytestmark = pytest.mark.skipif(not slots.AVAILABLE, reason="no memory files on this system")


@pytest.fixture
def pair():
    sup = TrialSlots()
    reader = SlotReader(sup.child_fd)
    yield sup, reader
    sup.close()


def _block(seed: int, rows: int = 10, n: int = 2000) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((rows, n))


def test_a_block_reads_back_bit_for_bit_aligned_and_writable(pair) -> None:
    sup, reader = pair
    for i in range(2 * SLOTS + 1):  # every slot, reused
        b = _block(i)
        b[3, 7] = np.nan
        got, token = reader.block(sup.put(b), *b.shape)
        assert got.tobytes() == b.tobytes() and got.flags.aligned and got.flags.writeable
        assert not reader.changed(got, token)  # NaN compares by its bits
        del got
        reader.release(token, False)


def test_the_childs_descriptor_cannot_write_the_file(pair) -> None:
    sup, _ = pair
    with pytest.raises(PermissionError):
        mmap.mmap(sup.child_fd, 0, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ | mmap.PROT_WRITE)


def test_a_write_is_seen_as_a_change_and_stays_private(pair) -> None:
    sup, reader = pair
    b = _block(1)
    offset = sup.put(b)
    got, token = reader.block(offset, *b.shape)
    got[2, 10] += 1.0
    assert reader.changed(got, token)
    assert np.frombuffer(sup.map, np.float64, b.size, offset).tobytes() == b.tobytes()  # not theirs
    del got
    reader.release(token, True)
    for i in range(SLOTS):  # the same slot again: the next trial there reads what was written
        nxt = _block(10 + i)
        got, token = reader.block(sup.put(nxt), *nxt.shape)
        assert got.tobytes() == nxt.tobytes()
        del got
        reader.release(token, False)


def test_kept_views_are_frozen_and_later_trials_read_their_own_data(pair) -> None:
    sup, reader = pair
    first = _block(2)
    got, token = reader.block(sup.put(first), *first.shape)
    kept = got[4][::3]  # a detector keeps a view of its inputs
    del got
    reader.release(token, False)
    for i in range(2 * SLOTS):  # every slot written again, the kept one included
        b = _block(20 + i)
        view, tok = reader.block(sup.put(b), *b.shape)
        assert view.tobytes() == b.tobytes()
        del view
        reader.release(tok, False)
    assert kept.tobytes() == first[4][::3].tobytes()


def test_a_slot_outside_the_file_is_refused(pair) -> None:
    _, reader = pair
    with pytest.raises(ValueError, match="outside"):
        reader.block(SLOTS * SLOT_BYTES - 8, 2, 1)
    with pytest.raises(ValueError, match="outside"):
        reader.block(4, 1, 1)  # not 8-byte aligned


def test_what_fits_a_slot() -> None:
    assert TrialSlots.fits(np.zeros((10, 2000)))
    assert not TrialSlots.fits(np.zeros(SLOT_BYTES // 8 + 1))
    assert not TrialSlots.fits(np.zeros((0, 5))) and not TrialSlots.fits(None)


def _slot_requests(sup: TrialSlots, count: int) -> list[memoryview]:
    """``count`` trial requests of a campaign's kind, their arrays in slots."""
    from fddbench import load_scenario
    from fddbench.detect.sandbox import wire
    from fddbench.detector import NominalModel
    from fddbench.sim.simulate import simulate

    sc = load_scenario("addsafe-disconnection-matched")
    requests = []
    for run in range(count):
        obs = simulate(sc, run=run, seed=3).observations
        head, skeleton, pad, block = wire.trial_payload(obs, NominalModel.from_scenario(sc, obs)).parts
        kind = wire.Kind.SCORE_SLOT.byte
        requests.append(memoryview(b"".join((kind, head, skeleton, pad, wire.OFFSET.pack(sup.put(block))))))
    return requests


def test_a_batch_released_keeps_the_mapping_unless_a_detector_kept_its_inputs(pair) -> None:
    """The child's own views of a batch's slots do not count as kept inputs: releasing them
    neither copies the slots' pages nor maps the file anew (as it did for every trial of a
    lockstep batch, once)."""
    from fddbench.detect.sandbox import child

    sup, reader = pair
    requests = _slot_requests(sup, 3)
    held = [child._read(child.wire.Kind.SCORE_SLOT, r, reader) for r in requests]
    assert all(isinstance(h, child._Held) for h in held)
    mapping = reader.private
    child._release(held, reader)
    assert reader.private is mapping
    held = [child._read(child.wire.Kind.SCORE_SLOT, r, reader) for r in requests]
    kept, expected = held[1].obs.y, held[1].obs.y.copy()  # a detector keeps one input
    child._release(held, reader)
    assert reader.private is not mapping
    sup.put(np.zeros((10, 2000)))  # the supervisor writes the slots again
    for _ in range(SLOTS):
        sup.put(np.ones((10, 2000)))
    assert kept.tobytes() == expected.tobytes()
