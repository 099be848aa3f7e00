"""Every bi3d_msgs type survives a rosbags MCAP bag: written with rosbags, read back equal."""

from __future__ import annotations

import dataclasses
import zlib
from typing import Any

import numpy as np
import pytest
from rosbags.interfaces import Nodetype

from bi3d.data.bags import BagWriter, bag_metadata, bag_topics, bi3d_typestore, read_bag

_NUMPY_TYPES = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}


def _random_base(rng: np.random.Generator, base: str) -> Any:
    if base == "string":
        return "".join(rng.choice(list("abcxyz_/ 0123456789"), int(rng.integers(0, 12))))
    if base == "bool":
        return bool(rng.integers(2))
    dtype = _NUMPY_TYPES[base]
    if np.issubdtype(dtype, np.floating):
        return float(dtype(rng.normal() * 100))
    info = np.iinfo(dtype)
    return int(rng.integers(max(info.min, -(2**31)), min(info.max, 2**31 - 1), endpoint=True))


def _random_field(rng, store, node: tuple) -> Any:
    kind, detail = node
    if kind == Nodetype.BASE:
        return _random_base(rng, detail[0])
    if kind == Nodetype.NAME:
        return random_message(rng, store, detail)
    element, length = detail
    count = length if kind == Nodetype.ARRAY else int(rng.integers(0, 4))
    if element[0] == Nodetype.BASE and element[1][0] != "string":
        dtype = _NUMPY_TYPES[element[1][0]]
        return np.array([_random_base(rng, element[1][0]) for _ in range(count)], dtype=dtype)
    return [_random_field(rng, store, element) for _ in range(count)]


def random_message(rng: np.random.Generator, store, type_name: str) -> Any:
    """A rosbags message of ``type_name`` with every field (recursively) set at random."""
    _, fields = store.fielddefs[type_name]
    cls = store.types[type_name]
    return cls(**{name: _random_field(rng, store, node) for name, node in fields})


def assert_same(a: Any, b: Any, path: str = "msg") -> None:
    if dataclasses.is_dataclass(a):
        assert type(a).__name__ == type(b).__name__, path
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


BI3D_TYPES = sorted(t for t in bi3d_typestore().types if t.startswith("bi3d_msgs/"))


def test_every_interface_file_is_registered():
    # 7 messages plus the request and response of ResetEpisode.
    assert len(BI3D_TYPES) == 9, BI3D_TYPES


@pytest.mark.parametrize("type_name", BI3D_TYPES)
def test_type_round_trips_through_an_mcap_bag(tmp_path, type_name):
    store = bi3d_typestore()
    rng = np.random.default_rng(zlib.crc32(type_name.encode()))
    sent = [random_message(rng, store, type_name) for _ in range(3)]
    topic = "/bi3d/" + type_name.rsplit("/", 1)[1].lower()
    with BagWriter(tmp_path / "bag", {"task": "lift_tray", "seed": "4"}) as bag:
        for i, msg in enumerate(sent):
            bag.write(topic, type_name, 1_000 + i, msg)
    assert bag_topics(tmp_path / "bag") == {topic: (type_name, 3)}
    assert bag_metadata(tmp_path / "bag") == {"task": "lift_tray", "seed": "4"}
    received = list(read_bag(tmp_path / "bag"))
    assert [m.timestamp_ns for m in received] == [1000, 1001, 1002]
    for want, got in zip(sent, received, strict=True):
        assert_same(want, got.message)
