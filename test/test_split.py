"""
Split bags (rosbag2's ``--max-bag-duration`` / ``--max-bag-size``): ``BagWriter``,
``write_bag`` and ``trajgen generate --split-*`` write ``<name>_<i>`` files, each complete on
its own, and one ``metadata.yaml`` listing them; rosbags' Reader and this package's readers
read them as one bag, and ``reindex`` rebuilds one cut short (files torn, metadata missing).
"""

import shutil

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from trajgen_ros.apps import cli
from trajgen_ros.config import load_scenario
from trajgen_ros.core.generate import generate
from trajgen_ros.core.validation import InputError
from trajgen_ros.io import bag, messages
from trajgen_ros.io.writer import BagWriter

EXT = {"mcap": ".mcap", "sqlite3": ".db3"}


@pytest.fixture(scope="module")
def run():
    gen = generate(load_scenario("default"), seed=2)
    return gen, messages.encode_generated(gen, start_time=100.0)


def _info(path):
    return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _messages(path):
    with Reader(path) as r:
        return [(c.topic, t, bytes(d)) for c, t, d in r.messages()]


def _check_split(path, storage, reference):
    """The files named and listed in order, each a complete bag file of every topic, their
    messages together those of the unsplit bag; returns the per-file message lists."""
    info = _info(path)
    names = [f"{path.name}_{i}{EXT[storage]}" for i in range(len(info["relative_file_paths"]))]
    assert info["relative_file_paths"] == names
    assert sorted(p.name for p in path.iterdir()) == sorted(names + ["metadata.yaml"])
    assert [f["path"] for f in info["files"]] == names
    per_file = []
    topics = {t["topic_metadata"]["name"] for t in info["topics_with_message_count"]}
    for name, entry in zip(names, info["files"]):
        with Reader(path / name) as r:             # the file alone: its own summary / tables
            assert {c.topic for c in r.connections} == topics, name
            msgs = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
        assert len(msgs) == entry["message_count"] > 0, name
        stamps = [t for _, t, _ in msgs]
        assert entry["starting_time"]["nanoseconds_since_epoch"] == stamps[0]
        assert entry["duration"]["nanoseconds"] == stamps[-1] - stamps[0]
        per_file.append(msgs)
    whole = [m for msgs in per_file for m in msgs]
    ref = _messages(reference)
    assert whole == ref                             # nothing lost, added or reordered
    assert _messages(path) == ref                   # rosbags reads the split bag as one
    ref_info = _info(reference)
    for key in ("message_count", "duration", "starting_time", "topics_with_message_count"):
        assert info[key] == ref_info[key], key
    return per_file


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_split_by_duration(tmp_path, run, storage):
    gen, topics = run
    ref = bag.write_bag(tmp_path / "ref", topics, storage=storage)
    out = bag.write_bag(tmp_path / "run", topics, storage=storage, max_bag_duration_s=30.0)
    per_file = _check_split(out, storage, ref)
    assert len(per_file) == int(np.ceil(gen.trajectory.duration / 30.0))
    firsts = [msgs[0][1] for msgs in per_file]
    for msgs, first, nxt in zip(per_file, firsts, firsts[1:] + [None]):
        assert msgs[-1][1] - first < 30e9           # a file spans less than the bound
        if nxt is not None:
            assert nxt - first >= 30e9              # and ends at the first message past it
    # the bag readers of the package: the same topics as the unsplit bag
    a, b = bag.read_raw(out), bag.read_raw(ref)
    assert a.keys() == b.keys() and a.recovery is None
    for k in a:
        assert a[k].data == b[k].data and np.array_equal(a[k].timestamps, b[k].timestamps)
    contents = bag.read_bag(out, require=("truth", "imu"))
    np.testing.assert_array_equal(contents.imu.dtheta, bag.read_bag(ref).imu.dtheta)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_split_by_size(tmp_path, run, storage):
    gen, topics = run
    limit_mb = 3.0
    ref = bag.write_bag(tmp_path / "ref", topics, storage=storage)
    out = bag.write_bag(tmp_path / "run", topics, storage=storage, max_bag_size_mb=limit_mb)
    per_file = _check_split(out, storage, ref)
    total = sum(p.stat().st_size for p in ref.iterdir() if p.suffix == EXT[storage])
    assert len(per_file) >= int(total / (limit_mb * 1e6))
    sizes = [(out / f"{out.name}_{i}{EXT[storage]}").stat().st_size
             for i in range(len(per_file))]
    biggest = max(len(d) for tp in topics for d in tp.data)
    # every file but the last reached the bound, and passed it by at most one message and
    # what closing adds (mcap summary and message indexes; sqlite3 pages, metadata row)
    for size in sizes[:-1]:
        assert limit_mb * 1e6 <= size <= limit_mb * 1e6 + biggest + 256 * 1024, sizes
    assert sizes[-1] <= limit_mb * 1e6 + biggest + 256 * 1024


@pytest.mark.parametrize("bound", [{"max_bag_duration_s": 7.0}, {"max_bag_size_mb": 1.3},
                                   {"max_bag_duration_s": 20.0, "max_bag_size_mb": 2.0}])
def test_batched_split_equals_message_by_message(tmp_path, run, monkeypatch, bound):
    # write_bag splits an mcap window inside its array batches (io.mcap_batch); BagWriter's
    # check before each message is the reference, byte for byte, with windows cut anywhere
    from trajgen_ros.io import mcap_batch
    gen, topics = run
    cuts = np.linspace(topics[1].timestamps[0], topics[1].timestamps[-1] + 1, 11)
    wins = [[messages.EncodedTopic(tp.topic, tp.msgtype, tp.timestamps[sel],
                                   [tp.data[i] for i in np.flatnonzero(sel)])
             for tp in topics for sel in [(tp.timestamps >= lo) & (tp.timestamps < hi)]]
            for lo, hi in zip(cuts[:-1], cuts[1:])]
    wins[0][0] = topics[0]                        # the metadata message (stamp = start)
    batched = bag.write_bag(tmp_path / "batched" / "b", wins, **bound)
    with monkeypatch.context() as mp:
        mp.setattr(mcap_batch, "supports", lambda writer: False)
        loop = bag.write_bag(tmp_path / "loop" / "b", wins, **bound)
    files = {p.name: p.read_bytes() for p in sorted(batched.iterdir())}
    assert len(files) > 3
    assert files == {p.name: p.read_bytes() for p in sorted(loop.iterdir())}


@pytest.mark.parametrize("short", [0, 1])
def test_size_split_at_exactly_the_bound(tmp_path, monkeypatch, short):
    # a file that reaches the bound exactly ends there; one byte short, it takes the next
    # message too -- batched and message by message alike
    from trajgen_ros.io import mcap_batch
    probe = BagWriter(tmp_path / "probe", max_bag_size_mb=0.5).open()
    probe.add_topic("/s", messages.STRING)
    start = probe._file_size()                     # header, schema and channel records
    probe.close()
    first = 500_000 - short - start - 31           # a message record is 31 bytes + data
    data = [b"a" * first, b"b" * 10, b"c" * 20]
    topic = messages.EncodedTopic("/s", messages.STRING, np.array([1, 2, 3]), data)
    out = {}
    for how in ("batched", "loop"):
        with monkeypatch.context() as mp:
            if how == "loop":
                mp.setattr(mcap_batch, "supports", lambda writer: False)
            out[how] = bag.write_bag(tmp_path / how / "b", [topic], max_bag_size_mb=0.5)
    files = {p.name: p.read_bytes() for p in sorted(out["batched"].iterdir())}
    assert files == {p.name: p.read_bytes() for p in sorted(out["loop"].iterdir())}
    counts = [f["message_count"] for f in _info(out["batched"])["files"]]
    assert counts == ([1, 2] if short == 0 else [2, 1])


def test_generate_split_options_and_window_invariance(tmp_path, capsys):
    outs = []
    for window in ("1", None):
        out = tmp_path / f"w{window}" / "bag"
        argv = ["generate", "default", "-o", str(out), "--split-duration-s", "25",
                "--split-size-mb", "4"]
        if window:
            argv += ["--window-s", window]
        assert cli.main(argv) == 0
        outs.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert outs[0] == outs[1]                     # the split does not depend on the windows
    text = capsys.readouterr().out
    assert "files      6: bag_0.mcap ... bag_5.mcap" in text, text
    for value in ("0", "-1", "nan"):
        with pytest.raises(SystemExit) as exc:
            cli.main(["generate", "default", "-o", str(tmp_path / "x"), "--split-size-mb", value])
        assert exc.value.code == 2
    assert "--split-size-mb" in capsys.readouterr().err


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), float("inf"), True, "5"])
def test_bad_split_bound_is_an_input_error(tmp_path, value):
    for key in ("max_bag_duration_s", "max_bag_size_mb"):
        with pytest.raises(InputError, match=key):
            BagWriter(tmp_path / "b", **{key: value})
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_crash_safe_split_writer_cut_short_is_read_and_reindexed(tmp_path, run, storage):
    # the recorder's writer: flushes, splits, and is "killed" (never closed): the metadata of
    # the last flush lists the files so far; the readers recover every flushed message, and
    # reindex completes the bag file by file
    gen, topics = run
    stamps, which, index = messages.time_order(topics)
    path = tmp_path / "rec"
    w = BagWriter(path, storage=storage, flush_interval_s=1.0, max_bag_duration_s=20.0).open()
    for tp in topics:
        w.add_topic(tp.topic, tp.msgtype)
    n_flushed = 0
    for k, (i, j, st) in enumerate(zip(which.tolist(), index.tolist(), stamps.tolist())):
        assert w.write(topics[i].topic, st, topics[i].data[j])
        if k % 5000 == 4999:
            assert w.flush()
            n_flushed = k + 1
            assert _info(path)["message_count"] == n_flushed
        if st > stamps[-1] * 0.7 and n_flushed and k > n_flushed + 2000:
            break                                  # "killed": unflushed messages pending
    written = k + 1
    info = _info(path)
    assert len(info["relative_file_paths"]) >= 3
    got = bag.read_raw(path)
    assert got.recovery is not None
    n_got = sum(len(e) for e in got.values())
    assert n_flushed <= n_got <= written
    # the writer process dies: its open files are closed by the OS, nothing else happens
    st_ = w._writer.storage
    (st_.bio if storage == "mcap" else st_.conn).close()
    res = bag.reindex(path)
    assert sum(res.counts.values()) == n_got
    again = bag.read_raw(path)
    assert again.recovery is None
    for topic, enc in again.items():
        assert enc.data == got[topic].data, topic
    info = _info(path)
    assert info["message_count"] == n_got
    with Reader(path) as r:
        assert sum(1 for _ in r.messages()) == n_got
    names = info["relative_file_paths"]
    assert names == [f"rec_{i}{EXT[storage]}" for i in range(len(names))]


def test_split_bag_without_metadata_is_recovered_in_file_order(tmp_path, run):
    gen, topics = run
    out = bag.write_bag(tmp_path / "b", topics, max_bag_duration_s=30.0)
    ref = bag.read_raw(out)
    (out / "metadata.yaml").unlink()
    got = bag.read_raw(out)
    assert got.recovery is not None and got.recovery.complete
    for k in ref:
        assert got[k].data == ref[k].data, k
    # a file missing in the middle is not a split bag: one clear error
    shutil.move(out / "b_1.mcap", tmp_path / "away.mcap")
    with pytest.raises(InputError, match="more than one"):
        bag.read_raw(out)
