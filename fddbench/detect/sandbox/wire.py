"""The sandbox's wire format: requests to a child, its replies, and trials as one block.

A request is one message whose first byte is its :class:`Kind`. A trial travels as a small
header, a pickle of everything but its per-sample arrays (the *skeleton*, shared by a
scenario's trials) and the rows of one raw ``(k, n)`` float64 block, inline or in a trial slot
of shared memory (:mod:`fddbench.detect.slots`). A child's reply is a JSON header and raw
``bool`` / ``float64`` array bytes: the supervisor never unpickles anything a plugin produced.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from ...detector import DetectorOutput, NominalModel, Observations
from .. import slots as shared_slots
from ..outputs import output_problem

#: Largest message a child may send (a 20 s run at 100 Hz is ~1 MB of outputs).
MAX_MESSAGE_BYTES = 1 << 30


class Kind(IntEnum):
    """What a request to a sandbox child asks for: its first byte."""

    #: A trial inline; every output (states and traces for figures too).
    RUN = ord("r")
    #: A trial inline; only what scoring needs (alarm, indicator, estimate, variance).
    SCORE = ord("s")
    #: As :attr:`RUN`, the arrays in a trial slot.
    RUN_SLOT = ord("R")
    #: As :attr:`SCORE`, the arrays in a trial slot.
    SCORE_SLOT = ord("S")
    #: Build a fresh detector instance.
    FRESH = ord("f")
    #: Replace the instance by a pickled and unpickled copy of itself.
    PICKLED = ord("p")
    #: A training trial inline, kept by the child for :attr:`FIT`.
    TRAIN = ord("t")
    #: Fit on the training trials received; the reply carries the fitted instance, pickled.
    FIT = ord("F")
    #: The next ``count`` trial requests (:data:`BATCH_HEAD`) are one batch: the child reads
    #: them all, runs them with the detector's ``run_batch`` and answers them in one message
    #: (:func:`pack_replies`), in order.
    BATCH = ord("b")

    @property
    def byte(self) -> bytes:
        """The request's first byte."""
        return bytes((self.value,))

    @classmethod
    def for_trial(cls, scoring_only: bool, in_slot: bool) -> Kind:
        """The kind of a trial request."""
        if in_slot:
            return cls.SCORE_SLOT if scoring_only else cls.RUN_SLOT
        return cls.SCORE if scoring_only else cls.RUN


#: Trial requests, and which of them carry their arrays in a slot / want scoring outputs only.
TRIAL_KINDS = frozenset({Kind.RUN, Kind.SCORE, Kind.RUN_SLOT, Kind.SCORE_SLOT})
SLOT_KINDS = frozenset({Kind.RUN_SLOT, Kind.SCORE_SLOT})
SCORING_KINDS = frozenset({Kind.SCORE, Kind.SCORE_SLOT})


@dataclass(frozen=True)
class DetectorRef:
    """What a sandbox builds: a detector id or file reference, a tuning and ``key=value`` overrides."""

    detector: str
    tuning: str | None = None
    overrides: tuple[tuple[str, Any], ...] = ()
    source: str = "--set"  # where the overrides came from, for error messages
    #: A learning detector's fitted instance, pickled by its sandbox; only a child unpickles it.
    fitted: bytes | None = field(default=None, repr=False)


_DTYPES = {"bool": np.dtype(np.bool_), "float64": np.dtype(np.float64)}
_DTYPE_NAMES = {dt: name for name, dt in _DTYPES.items()}
_LENGTH = struct.Struct("<I")


def pack(header: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> list[Any]:
    """A JSON header (array names, dtypes, shapes) and the raw array bytes, length-prefixed:
    the message's parts, sent as one (:meth:`Channel.send` gathers them, no join).

    Only ``bool`` and ``float64`` arrays travel, so the supervisor parses a reply with
    ``json`` and ``numpy.frombuffer``: no pickle, nothing a plugin could make it execute.
    """
    # float64 arrays first and the header padded to 8 bytes: in the receiver's buffer the float
    # arrays are aligned, as the compiled scorer takes them (else it would copy them).
    items = sorted((arrays or {}).items(), key=lambda kv: kv[1].dtype.kind != "f")
    data = [np.ascontiguousarray(v) for _, v in items]
    layout = [[k, _DTYPE_NAMES[d.dtype], list(v.shape)] for (k, v), d in zip(items, data, strict=True)]
    body = {**header, "_arrays": layout}
    try:  # json's shared encoder: without arguments, json.dumps builds no encoder per call
        head = json.dumps(body).encode()
    except TypeError:  # a value JSON has no type for (a plugin's fault_class, ...): as text
        head = json.dumps(body, default=str).encode()
    head += b" " * (-(4 + len(head)) % 8)
    return [_LENGTH.pack(len(head)), head, *data]


def unpack(data: bytes | bytearray | memoryview) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and arrays of a message :func:`pack` made (the arrays view ``data``)."""
    header, pos = _header(data)
    return _with_arrays(data, header, pos)


def _header(data: bytes | bytearray | memoryview) -> tuple[dict[str, Any], int]:
    """A message's JSON header, and where what follows it starts."""
    (n,) = _LENGTH.unpack_from(data, 0)
    return json.loads(bytes(data[4 : 4 + n])), 4 + n


def _with_arrays(data: Any, header: dict[str, Any], pos: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``header`` and the arrays its layout names, which follow in ``data`` from ``pos`` on."""
    arrays = {}
    for name, dtype, shape in header.pop("_arrays", []):
        dt = _DTYPES[dtype]
        count = math.prod(shape)  # 1 for a scalar's shape []; np.prod costs ~10 us a call
        flat = np.frombuffer(data, dtype=dt, count=count, offset=pos)
        arrays[str(name)] = flat if len(shape) == 1 else flat.reshape(shape)
        pos += count * dt.itemsize
    if pos != len(data):
        raise ValueError("reply length does not match its header")
    return header, arrays


def pack_replies(replies: list[list[Any]]) -> list[Any]:
    """The replies to a batch's trials (each :func:`pack`'s parts) as one message.

    One send and one receive instead of one per trial. Its header lists the replies' sizes;
    each reply follows, 8-byte aligned, so that its float arrays stay aligned in the
    receiver's buffer (:func:`unpack_replies`).
    """
    sizes = [sum(memoryview(p).nbytes for p in parts) for parts in replies]
    out = pack({"_replies": sizes})  # a header of no arrays, 8-byte aligned
    for parts, size in zip(replies, sizes, strict=True):
        out.extend(parts)
        if size % 8:
            out.append(bytes(-size % 8))
    return out


def unpack_replies(data: bytes | bytearray) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """The replies in a message: one (:func:`pack`), or a batch's (:func:`pack_replies`)."""
    header, pos = _header(data)
    sizes = header.pop("_replies", None)
    if sizes is None:
        return [_with_arrays(data, header, pos)]
    if not (isinstance(sizes, list) and all(type(k) is int and k > 0 for k in sizes)):
        raise ValueError("a batch reply's sizes are not positive integers")
    view, out = memoryview(data), []
    for size in sizes:
        if pos + size > len(data):
            raise ValueError("a batch reply is shorter than its header")
        out.append(unpack(view[pos : pos + size]))
        pos += size + (-size % 8)
    if pos != len(data):
        raise ValueError("a batch reply's length does not match its header")
    return out


#: Longest message a row keeps [characters]: a plugin's exception text is cut there.
MAX_MESSAGE_CHARS = 2000


def short(text: str) -> str:
    """``text`` on one line, cut to :data:`MAX_MESSAGE_CHARS` (with a note of how much was cut)."""
    text = " ".join(str(text).split())
    if len(text) <= MAX_MESSAGE_CHARS:
        return text
    return text[: MAX_MESSAGE_CHARS - 40] + f" ... [{len(text) - MAX_MESSAGE_CHARS + 40} characters cut]"


def one_line(exc: BaseException) -> str:
    """An exception as one bounded line: its type and message (:func:`short`)."""
    try:
        text = f"{type(exc).__name__}: {exc}"
    except Exception:  # a plugin's exception whose __str__ raises
        text = type(exc).__name__
    return short(text)


def output_arrays(out: Any, scoring_only: bool, n: int | None = None) -> dict[str, np.ndarray]:
    """The output as bool / float64 arrays, checked strictly first for a trial of ``n`` samples
    (:func:`~fddbench.detect.outputs.output_problem`: a wrong shape or dtype is the run's error,
    never converted); the supervisor checks again what it receives."""
    if not isinstance(out, DetectorOutput):
        raise TypeError(f"run() returned {type(out).__name__}, expected DetectorOutput")
    if n is not None:
        problem = output_problem(out, n)
        if problem:
            raise ValueError(problem)
    arrays = {"alarm": np.asarray(out.alarm, dtype=bool), "indicator": np.asarray(out.indicator, dtype=float)}
    names = (
        ("estimate", "variance") if scoring_only else ("estimate", "variance", "states", "state_variances")
    )
    for name in names:
        if getattr(out, name) is not None:
            arrays[name] = np.asarray(getattr(out, name), dtype=float)
    for k, v in out.traces.items():
        if not scoring_only or k in SCORED_TRACES:
            arrays[f"trace.{k}"] = np.asarray(v, dtype=float)
    if out.fault_labels is not None:
        codes, kinds = encode_labels(out.fault_labels)
        arrays["labels"] = codes
        arrays.update(
            {f"label.{i}": np.frombuffer(k.encode(), np.uint8).astype(float) for i, k in enumerate(kinds)}
        )
    return arrays


def encode_labels(labels: Any) -> tuple[np.ndarray, list[str]]:
    """Per-sample kind names as float codes (0: none, i + 1: ``kinds[i]``) and the kinds: only
    bool and float arrays travel."""
    a = np.asarray(labels, dtype=object)
    kinds = sorted({str(k) for k in a.tolist()} - {""})
    index = {k: i + 1.0 for i, k in enumerate(kinds)}
    return np.array([index.get(str(k), 0.0) for k in a.tolist()], dtype=float), kinds


def decode_labels(arrays: dict[str, np.ndarray]) -> np.ndarray | None:
    """The per-sample kind names of :func:`encode_labels`' arrays (None: there were none)."""
    codes = arrays.get("labels")
    if codes is None:
        return None
    kinds = [""]
    i = 0
    while f"label.{i}" in arrays:
        raw = arrays[f"label.{i}"]
        if not (np.all(np.isfinite(raw)) and np.all((raw >= 0) & (raw < 256)) and raw.size <= 64):
            raise ValueError("fault_labels: a kind name that is not text")
        kinds.append(bytes(raw.astype(np.uint8)).decode("utf-8", errors="replace"))
        i += 1
    c = np.asarray(codes)
    if not (np.all(np.isfinite(c)) and np.all(c == np.round(c)) and np.all((c >= 0) & (c < len(kinds)))):
        raise ValueError("fault_labels: codes outside the kinds sent")
    return np.array(kinds, dtype=object)[c.astype(int)]


#: The traces a campaign's scorer reads (``estimate_at_bound_share``); the others travel only
#: when the whole output is asked for (plots, checks).
SCORED_TRACES = ("estimate_at_bound",)


def digest(obs: Observations, model: NominalModel, block: np.ndarray | None = None) -> list[bytes]:
    """The inputs' bytes, to tell a detector that changed them (a contract violation).

    A copy compared byte for byte: exact, and ~10x cheaper than checksumming them twice. The
    rows of a trial slot's ``block`` are left out: the slot's reference mapping checks them
    (:meth:`fddbench.detect.slots.SlotReader.changed`), without a copy.
    """
    arrays = (*vars(obs).values(), model.gain, model.ch_const)
    if block is None:
        return [a.tobytes() for a in arrays]
    flat = block.base
    return [a.tobytes() for a in arrays if not (isinstance(a, np.ndarray) and a.base is flat)]


def output_from_arrays(
    arrays: dict[str, np.ndarray], n: int, fault_class: Any = None, threshold: Any = None
) -> DetectorOutput:
    if "alarm" not in arrays or "indicator" not in arrays:
        raise ValueError("output lacks alarm or indicator")
    traces = {k[len("trace.") :]: v for k, v in arrays.items() if k.startswith("trace.")}
    labels = decode_labels(arrays)
    out = DetectorOutput(
        alarm=arrays["alarm"],
        indicator=arrays["indicator"],
        estimate=arrays.get("estimate"),
        variance=arrays.get("variance"),
        states=arrays.get("states"),
        state_variances=arrays.get("state_variances"),
        traces=traces,
        fault_class=fault_class,
        threshold=threshold,
        fault_labels=labels,
    )
    problem = output_problem(out, n)
    if problem:
        raise ValueError(problem)
    return out


@dataclass(frozen=True)
class TrialPayload:
    """A trial as its sandboxes receive it (:func:`trial_payload`): the message's parts, sent in
    one gathered write, and its size."""

    parts: tuple[Any, ...]
    nbytes: int

    @property
    def block(self) -> np.ndarray | None:
        """The ``(k, n)`` block of the per-sample arrays (the last part), for a trial slot."""
        return self.parts[-1] if self.parts else None


_TRIAL_HEAD = struct.Struct("<III")
#: The trial count of a :attr:`Kind.BATCH` request, after its kind byte.
BATCH_HEAD = struct.Struct("<I")
#: A trial slot's offset in the shared file, after the skeleton of a ``R`` / ``S`` request.
OFFSET = struct.Struct("<Q")


#: Each dataclass's field names, listed once (``dataclasses.fields`` builds them at each call).
_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(cls: type) -> tuple[str, ...]:
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in dataclasses.fields(cls))
    return names


def _split(obj: Any, n: int) -> tuple[dict[str, Any], list[str], list[np.ndarray]]:
    """A dataclass's fields: the rest, and the names and values of its float64 arrays of ``n``."""
    rest, names, arrays = {}, [], []
    for name in _field_names(type(obj)):
        v = getattr(obj, name)
        if isinstance(v, np.ndarray) and v.dtype == np.float64 and v.shape == (n,):
            names.append(name)
            arrays.append(v)
        else:
            rest[name] = v
    return rest, names, arrays


#: The last trial skeleton pickled here: (its key, its parts, kept alive so that the ids in
#: the key are not reused, its bytes), replaced whole.
_LAST_PICKLED: list[Any] = [None]
_PLAIN = (float, int, bool, str, type(None))


def _skeleton_key(parts: tuple[Any, ...]) -> tuple[Any, ...]:
    """What a skeleton's pickle depends on: the classes and field names, each plain value by
    type and value, any other value (the frozen nominal parameters) by identity."""
    obs_cls, obs_rest, obs_names, model_cls, model_rest, model_names = parts
    values = tuple(
        (k, type(v), v) if type(v) in _PLAIN else (k, id(v))
        for rest in (obs_rest, model_rest)
        for k, v in rest.items()
    )
    return (obs_cls, tuple(obs_names), model_cls, tuple(model_names), values)


def trial_payload(observations: Observations, model: NominalModel) -> TrialPayload:
    """What a detector receives, serialised once per trial for every sandbox that runs it.

    The per-sample float64 arrays of both (the signals, the load terms) travel as the rows of
    one raw ``(k, n)`` block and everything else as a small pickle: a child rebuilds them with
    one ``frombuffer`` into its own receive buffer, instead of unpickling ten arrays (that took
    ~0.2 ms a trial in a child whose caches its detector's run had just evicted).
    """
    n = observations.n_samples
    obs_rest, obs_names, obs_arrays = _split(observations, n)
    model_rest, model_names, model_arrays = _split(model, n)
    fields = (type(observations), obs_rest, obs_names, type(model), model_rest, model_names)
    key = _skeleton_key(fields)
    last = _LAST_PICKLED[0]  # one read: another thread (a Dask worker's) may replace it
    if last is None or last[0] != key:  # the trials of one scenario share it: pickled once
        last = (key, fields, pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL))
        _LAST_PICKLED[0] = last
    skeleton = last[2]
    arrays = obs_arrays + model_arrays
    block = np.array(arrays) if arrays else np.zeros((0, n))  # np.stack, without its checks
    # The block starts 8-byte aligned in the child's buffer, which also holds the request's
    # kind byte in front: the arrays it makes are aligned, as the compiled kernels take them.
    pad = b"\0" * (-(1 + _TRIAL_HEAD.size + len(skeleton)) % 8)
    head = _TRIAL_HEAD.pack(len(skeleton) + len(pad), block.shape[0], n)
    parts = (head, skeleton, pad, block)
    return TrialPayload(parts, _TRIAL_HEAD.size + len(skeleton) + len(pad) + block.nbytes)


#: The last trial skeleton a child unpickled: (its bytes, its objects), replaced whole.
_LAST_SKELETON: list[Any] = [None]


def read_trial(request: memoryview) -> tuple[Observations, NominalModel]:
    """The child's side of :func:`trial_payload`: ``request`` is the whole message (its kind byte
    first); the arrays are rows of one block in this child's own buffer."""
    skeleton_bytes, rows, n = _TRIAL_HEAD.unpack_from(request, 1)
    at = 1 + _TRIAL_HEAD.size
    if at + skeleton_bytes + 8 * rows * n != len(request):
        raise ValueError("trial message length does not match its header")
    block = np.frombuffer(request, np.float64, rows * n, at + skeleton_bytes).reshape(rows, n)
    return _build_trial(_skeleton(request[at : at + skeleton_bytes]), block)


def read_slot_trial(
    request: memoryview, reader: shared_slots.SlotReader
) -> tuple[Observations, NominalModel, np.ndarray, Any]:
    """The child's side of a trial whose arrays are in a slot.

    The message holds the header, the skeleton and the slot's offset (see
    :meth:`fddbench.detect.sandbox.Sandbox.submit`). Returns the trial, its block (in the
    detector's private mapping) and the slot's token for ``reader``.
    """
    skeleton_bytes, rows, n = _TRIAL_HEAD.unpack_from(request, 1)
    at = 1 + _TRIAL_HEAD.size
    if at + skeleton_bytes + OFFSET.size != len(request):
        raise ValueError("trial message length does not match its header")
    (offset,) = OFFSET.unpack_from(request, at + skeleton_bytes)
    objects = _skeleton(request[at : at + skeleton_bytes])
    block, token = reader.block(offset, rows, n)
    obs, model = _build_trial(objects, block)
    return obs, model, block, token


def _skeleton(data: memoryview) -> tuple[Any, ...]:
    """A trial's skeleton: unpickled once per scenario (its trials share it), then cached."""
    skeleton = bytes(data)  # bytes compare with memcmp
    last = _LAST_SKELETON[0]
    if last is None or last[0] != skeleton:
        # The trials of one scenario share their skeleton (the classes, the nominal parameters,
        # frozen dataclasses and floats): it is unpickled once, not once a trial.
        last = (skeleton, pickle.loads(skeleton))
        _LAST_SKELETON[0] = last
    return last[1]


def _build_trial(objects: tuple[Any, ...], block: np.ndarray) -> tuple[Observations, NominalModel]:
    obs_cls, obs_rest, obs_names, model_cls, model_rest, model_names = objects
    k = len(obs_names)
    obs = obs_cls(**obs_rest, **dict(zip(obs_names, block[:k], strict=True)))
    model = model_cls(**model_rest, **dict(zip(model_names, block[k:], strict=True)))
    return obs, model


# One sandbox per detector reference and thread, kept while used: children start once per
# campaign worker, not once per run. The least recently used are stopped beyond the cap, so a
