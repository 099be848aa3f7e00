"""bi3d_bag_reindex on bags cut at every byte offset: the messages whose records lie whole
before the cut come back, in order, readable by rosbags and by an independent MCAP reader
(the ``mcap`` package); nothing else comes back, and no cut, corruption or live writer
makes it crash. And the writer's flush period bounds what a crash loses."""

from __future__ import annotations

import io
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from bi3d.data import reindex as rx
from bi3d.data.bags import UNFINISHED_CUSTOM_DATA, BagWriter, bag_metadata, bi3d_typestore

STRING, JOINTS = "std_msgs/msg/String", "sensor_msgs/msg/JointState"


def _payloads(n: int) -> list[tuple[str, str, bytes]]:
    """(topic, type, CDR) of n messages on two topics, each CDR unique in any file."""
    store = bi3d_typestore()
    out = []
    for i in range(n):
        if i % 3 == 2:
            msg = store.types[JOINTS](
                header=store.types["std_msgs/msg/Header"](
                    stamp=store.types["builtin_interfaces/msg/Time"](sec=i, nanosec=7),
                    frame_id=f"joints-{i:05d}"),
                name=["a", "b"], position=np.array([0.1 * i, 0.2]),
                velocity=np.zeros(0), effort=np.zeros(0))
            out.append(("/bi3d/joint_states", JOINTS, store.serialize_cdr(msg, JOINTS)))
        else:
            text = f"message-{i:05d}-" + "x" * (i * 7 % 50)
            out.append(("/bi3d/status", STRING,
                        store.serialize_cdr(store.types[STRING](data=text), STRING)))
    return out


def _write(bag: Path, payloads, flush_every: int, close: bool) -> BagWriter:
    """A bag of ``payloads`` with a chunk every ``flush_every`` messages."""
    writer = BagWriter(bag, {"task": "lift_tray", "seed": "3"})
    for i, (topic, type_name, cdr) in enumerate(payloads):
        writer.write_raw(topic, type_name, 1_000 + i, cdr)
        if (i + 1) % flush_every == 0:
            writer.flush()
    writer.flush()
    if close:
        writer.close()
    return writer


def _record_ends(data: bytes, payloads) -> list[int]:
    """Where each message record ends in the file: a Message record ends with its data,
    so the unique CDR's last byte marks it (found by search, no MCAP parsing)."""
    ends = []
    for _, _, cdr in payloads:
        assert data.count(cdr) == 1
        ends.append(data.find(cdr) + len(cdr))
    return ends


def _crashed_bag(tmp: Path, name: str, data: bytes, custom: Path | None = None) -> Path:
    """A bag directory holding ``data`` as its MCAP and no metadata.yaml, as kill -9 leaves."""
    bag = tmp / name
    shutil.rmtree(bag, ignore_errors=True)
    bag.mkdir()
    (bag / f"{name}.mcap").write_bytes(data)
    if custom is not None:
        shutil.copy(custom, bag / UNFINISHED_CUSTOM_DATA)
    return bag


def _rosbags_cdrs(bag: Path) -> list[bytes]:
    with Reader(bag) as reader:
        return [bytes(raw) for _, _, raw in reader.messages()]


def _mcap_cdrs(bag: Path) -> list[bytes]:
    """The messages as the independent reader sees them, through the summary it requires."""
    (mcap,) = bag.glob("*.mcap")
    with mcap.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None, "no summary: not a complete MCAP"
        return [m.data for _, _, m in reader.iter_messages(log_time_order=False)]


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    """A closed bag of 30 messages in chunks of 1, 4 and 7 messages, its bytes and the
    end offset of every message record."""
    tmp = tmp_path_factory.mktemp("complete")
    payloads = _payloads(30)
    bag = tmp / "source"
    writer = BagWriter(bag, {"task": "lift_tray", "seed": "3"})
    for i, (topic, type_name, cdr) in enumerate(payloads):
        writer.write_raw(topic, type_name, 1_000 + i, cdr)
        if i < 3 or i in (6, 10, 17, 24):
            writer.flush()
    writer.close()
    data = (bag / "source.mcap").read_bytes()
    return payloads, data, _record_ends(data, payloads), tmp


def test_the_scan_keeps_exactly_the_whole_records_before_every_cut(complete, tmp_path):
    payloads, data, ends, _ = complete
    for cut in range(len(data) + 1):
        scan = rx.McapScan(tmp_path / "cut.mcap")
        got = [m.data for m in scan.messages(io.BytesIO(data[:cut]))]
        expected = [cdr for (_, _, cdr), end in zip(payloads, ends, strict=True) if end <= cut]
        assert got == expected, f"cut at byte {cut}"
        assert scan.stop is not None and scan.good_bytes <= cut
        if cut < len(data) and scan.stop != rx.ScanStop.DATA_END:
            assert scan.stop in (rx.ScanStop.TRUNCATED, rx.ScanStop.END_OF_FILE), cut


def test_reindexed_cuts_read_back_in_rosbags_and_an_independent_reader(complete, tmp_path):
    payloads, data, ends, _ = complete
    cuts = sorted({0, 3, 8, 9, 40, len(data) - 1, len(data)}
                  | {e + d for e in ends for d in (-1, 0, 1)})
    for cut in cuts:
        bag = _crashed_bag(tmp_path, "ep", data[:cut])
        report = rx.reindex(bag)
        assert report.code == rx.ReindexCode.RECOVERED, (cut, report)
        expected = [cdr for (_, _, cdr), end in zip(payloads, ends, strict=True) if end <= cut]
        assert report.messages == len(expected), cut
        assert _rosbags_cdrs(bag) == expected, cut
        assert _mcap_cdrs(bag) == expected, cut
        assert rx.is_complete(bag)
        if report.stop == rx.ScanStop.TRUNCATED and cut:
            assert report.dropped_bytes > 0 and "cut off" in report.detail, cut


def test_a_crash_snapshot_keeps_its_custom_data_and_types(tmp_path):
    payloads = _payloads(12)
    live = tmp_path / "live"
    writer = _write(live, payloads, flush_every=5, close=False)
    writer.set_metadata("state", "SUCCESS")
    crashed = tmp_path / "ep-7"
    shutil.copytree(live, crashed)  # what kill -9 leaves: the writer never closed
    (crashed / "live.mcap").rename(crashed / "other-name.mcap")
    assert not (crashed / "metadata.yaml").exists()
    report = rx.reindex(crashed, keep_original=True)
    assert report.code == rx.ReindexCode.RECOVERED and report.messages == 12
    assert report.topics == {"/bi3d/status": 8, "/bi3d/joint_states": 4}
    meta = bag_metadata(crashed)
    assert {k: meta[k] for k in ("task", "seed", "state")} == {
        "task": "lift_tray", "seed": "3", "state": "SUCCESS"}
    assert "12 messages" in meta["reindexed"]
    assert sorted(p.name for p in crashed.iterdir()) == [
        "ep-7.mcap", "metadata.yaml", "other-name.mcap.unfinished"]
    with Reader(crashed) as reader:  # type hashes recomputed from the file's schemas
        store = bi3d_typestore()
        assert {c.msgtype: c.digest for c in reader.connections} == {
            t: store.hash_rihs01(t) for t in (STRING, JOINTS)}
    assert rx.reindex(crashed).code == rx.ReindexCode.ALREADY_COMPLETE
    writer.close()


def test_a_complete_mcap_without_metadata_yaml_is_recovered_whole(complete, tmp_path):
    payloads, data, _, _ = complete
    bag = _crashed_bag(tmp_path, "ep", data)
    report = rx.reindex(bag)
    assert report.code == rx.ReindexCode.RECOVERED and report.stop == rx.ScanStop.DATA_END
    assert _rosbags_cdrs(bag) == [cdr for _, _, cdr in payloads]
    assert bag_metadata(bag)["task"] == "lift_tray"  # from the MCAP's rosbag2 record


def test_a_bag_a_live_writer_holds_is_left_alone(tmp_path):
    writer = _write(tmp_path / "live", _payloads(3), flush_every=1, close=False)
    before = (tmp_path / "live" / "live.mcap").read_bytes()
    assert rx.reindex(tmp_path / "live").code == rx.ReindexCode.IN_USE
    assert rx.reindex_unfinished(tmp_path)[0].code == rx.ReindexCode.IN_USE
    assert (tmp_path / "live" / "live.mcap").read_bytes() == before
    writer.close()
    assert rx.reindex_unfinished(tmp_path) == []  # closed: complete, nothing to do


def test_compressed_and_corrupted_files_never_crash(tmp_path):
    payloads = _payloads(20)
    src = tmp_path / "zstd"
    writer = Writer(src, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    store = bi3d_typestore()
    conns = {t: writer.add_connection(t, ty, typestore=store)
             for t, ty in {(t, ty) for t, ty, _ in payloads}}
    for i, (topic, _, cdr) in enumerate(payloads):
        writer.write(conns[topic], 1_000 + i, cdr)
        if i % 4 == 3:
            writer.storage.close_chunk()
    writer.close()
    data = (src / "zstd.mcap").read_bytes()
    cdrs = [cdr for _, _, cdr in payloads]
    previous = -1
    for cut in sorted(set(range(0, len(data), 37)) | {len(data)}):
        bag = _crashed_bag(tmp_path, "cut", data[:cut])
        report = rx.reindex(bag)
        assert report.code == rx.ReindexCode.RECOVERED, (cut, report)
        got = _rosbags_cdrs(bag)
        assert got == cdrs[:len(got)] and len(got) >= previous, cut  # a growing prefix
        previous = len(got)
    assert previous == len(cdrs)

    rng = random.Random(5)
    base = bytearray((tmp_path / "cut" / "cut.mcap").read_bytes())
    for trial in range(60):
        broken = bytearray(base)
        for _ in range(rng.randint(1, 4)):
            broken[rng.randrange(len(broken))] = rng.randrange(256)
        report = rx.reindex(_crashed_bag(tmp_path, f"bad{trial % 3}", bytes(broken)))
        assert report.code in (rx.ReindexCode.RECOVERED, rx.ReindexCode.NOT_MCAP), report
        if report.code == rx.ReindexCode.RECOVERED:
            assert len(_rosbags_cdrs(report.path)) == report.messages


def test_not_an_mcap_and_the_cli_exit_codes(tmp_path, capsys):
    (tmp_path / "bags").mkdir()
    _crashed_bag(tmp_path / "bags", "garbage", b"not an mcap file at all")
    empty = _crashed_bag(tmp_path / "bags", "empty", b"\x89MC")  # cut inside the magic
    assert rx.reindex(tmp_path / "bags" / "garbage").code == rx.ReindexCode.NOT_MCAP
    assert rx.reindex(tmp_path / "nothing").code == rx.ReindexCode.NO_MCAP
    assert rx.main([str(empty)]) == 0
    assert _rosbags_cdrs(empty) == []
    assert rx.main([str(tmp_path / "bags")]) == 1  # the garbage bag fails, named
    err = capsys.readouterr().err
    assert "garbage: NOT_MCAP" in err and "empty" not in err


def test_the_flush_period_bounds_what_a_crash_loses(tmp_path):
    now = [0.0]
    payloads = _payloads(4)
    writer = BagWriter(tmp_path / "live", flush_period=0.5, clock=lambda: now[0])
    lazy = BagWriter(tmp_path / "lazy")  # rosbags' own 1 MiB chunks: nothing on disk yet

    def on_disk(bag: Path) -> int:
        copy = tmp_path / "snapshot.mcap"
        shutil.copy(next(bag.glob("*.mcap")), copy)
        return sum(1 for _ in rx.McapScan(copy).messages())

    for i, (topic, type_name, cdr) in enumerate(payloads[:2]):
        now[0] = 0.2 * i
        writer.write_raw(topic, type_name, i, cdr)
        lazy.write_raw(topic, type_name, i, cdr)
    assert on_disk(tmp_path / "live") == 0  # oldest message 0.2 s old: still in memory
    now[0] = 0.49
    assert not writer.flush_if_due()
    now[0] = 0.5
    assert writer.flush_if_due() and on_disk(tmp_path / "live") == 2  # idle: a timer's call
    now[0] = 0.7
    writer.write_raw(*payloads[2][:2], 2, payloads[2][2])
    now[0] = 1.3
    writer.write_raw(*payloads[3][:2], 3, payloads[3][2])  # the write itself flushes
    assert on_disk(tmp_path / "live") == 4
    assert on_disk(tmp_path / "lazy") == 0
    writer.close()
    lazy.close()
