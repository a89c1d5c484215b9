"""Damaged bags: random bytes written into a chunk (or next to it) are found by the CRCs,
refused by every reader in one line naming file, chunk and time span, and salvaged by
``recover`` with an exact account of what was lost — never a traceback."""

from __future__ import annotations

import io
import random
import shutil
from contextlib import redirect_stderr
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, Message
from mcap.stream_reader import breakup_chunk

from flapping_sil.bags.integrity import find_damage
from flapping_sil.bags.reader import BagError, iter_decoded, iter_raw
from flapping_sil.bags.recover import recover
from flapping_sil.bags.replay import ReplayOptions, plan_replay
from flapping_sil.cli.main import main
from test_bags_writer import counts, record

TICKS = 400


def chunk_indexes(path: Path) -> list[ChunkIndex]:
    with open(path, "rb") as f:
        return sorted(make_reader(f).get_summary().chunk_indexes, key=lambda i: i.chunk_start_offset)


def in_chunk(path: Path, index: ChunkIndex) -> list[tuple]:
    """(topic, log time, data) of the messages of one chunk of an intact file."""
    with open(path, "rb") as f:
        channels = make_reader(f).get_summary().channels
        f.seek(index.chunk_start_offset + 1 + 8)
        chunk = Chunk.read(ReadDataStream(f))
    return [(channels[r.channel_id].topic, r.log_time, r.data) for r in breakup_chunk(chunk)
            if isinstance(r, Message)]


def everything(bag: Path) -> list[tuple]:
    return [(m.topic, m.log_time, m.data) for m in iter_raw(bag, check_crc=False)]


def without(messages: list[tuple], lost: list[tuple]) -> list[tuple]:
    """``messages`` less one occurrence of each of ``lost``."""
    left = list(lost)
    out = []
    for m in messages:
        if m in left:
            left.remove(m)
        else:
            out.append(m)
    assert not left
    return out


def scribble(path: Path, at: int, n: int = 4096, seed: int = 1) -> None:
    """Write ``n`` random bytes into the file at byte ``at``, as a bad disk block would."""
    with open(path, "r+b") as f:
        f.seek(at)
        f.write(random.Random(seed).randbytes(n))


def damaged_copy(bag: Path, dest: Path, chunk: int) -> tuple[Path, ChunkIndex]:
    """A copy of ``bag`` with up to 4 KiB of random bytes inside chunk number ``chunk`` (from 0),
    past its header (a compressed chunk may be smaller than that)."""
    shutil.copytree(bag, dest)
    path = dest / f"{bag.name}_0.mcap"
    index = chunk_indexes(path)[chunk]
    scribble(path, index.chunk_start_offset + 100, n=min(4096, index.chunk_length - 200))
    return dest, index


@pytest.fixture(params=["none", "zstd"])
def bag(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    return record(tmp_path / "bag", TICKS, chunk_size=24 * 1024, compression=request.param)


def test_a_corrupt_chunk_is_named_with_file_chunk_and_time_span(bag: Path, tmp_path: Path) -> None:
    damaged, index = damaged_copy(bag, tmp_path / "damaged", 3)
    path = damaged / "bag_0.mcap"
    n = len(chunk_indexes(path))
    (found,) = find_damage(path)
    assert (found.part, found.chunk, found.chunks, found.offset) == ("chunk", 4, n, index.chunk_start_offset)
    assert (found.start_ns, found.end_ns) == (index.message_start_time, index.message_end_time)
    start = chunk_indexes(path)[0].message_start_time
    line = f"{path}: chunk 4 of {n} (byte {index.chunk_start_offset}, log time " \
           f"{(index.message_start_time - start) / 1e9:.3f}–{(index.message_end_time - start) / 1e9:.3f} s"
    assert str(found).startswith(line)
    for read in (lambda: list(iter_raw(damaged)), lambda: list(iter_decoded(damaged)),
                 lambda: plan_replay(damaged)):
        with pytest.raises(BagError) as err:
            read()
        assert str(err.value).splitlines()[0] == str(found) and "flapping-sil recover" in str(err.value)
    assert find_damage(bag / "bag_0.mcap") == []


def test_replay_and_compare_refuse_a_corrupt_bag_in_one_line_and_never_trace_back(bag: Path,
                                                                                     tmp_path: Path) -> None:
    damaged, _ = damaged_copy(bag, tmp_path / "damaged", 2)
    (found,) = find_damage(damaged / "bag_0.mcap")
    for argv in (["replay", str(damaged), "--rate", "2"],
                 ["compare", "--measured", str(damaged), "--simulated", str(bag), "--out", str(tmp_path / "c")]):
        err = io.StringIO()
        with redirect_stderr(err):
            assert main(argv) == 2
        assert str(found) in err.getvalue() and "Traceback" not in err.getvalue()
    # without the check the damage still ends in a clear error, not a traceback (or wrong numbers)
    err = io.StringIO()
    with redirect_stderr(err):
        code = main(["compare", "--measured", str(damaged), "--simulated", str(bag), "--out", str(tmp_path / "d"),
                     "--no-crc-check"])
    assert code == 2 and "flapping-sil compare:" in err.getvalue() and "Traceback" not in err.getvalue()
    assert plan_replay(damaged, ReplayOptions(check_crc=False)).message_count == sum(counts(bag).values())


def test_recover_salvages_every_intact_chunk_and_accounts_for_the_lost_one(bag: Path, tmp_path: Path) -> None:
    damaged, index = damaged_copy(bag, tmp_path / "damaged", 3)
    lost = in_chunk(bag / "bag_0.mcap", index)
    report = recover(damaged)
    want = without(everything(bag), lost)
    assert everything(damaged) == want                    # every other message, intact and in order
    assert find_damage(damaged / "bag_0.mcap") == []
    assert report.rebuilt == ["bag_0.mcap"] and len(report.damaged) == 1 and "chunk 4 of" in report.damaged[0]
    per_topic: dict[str, list[int]] = {}
    for topic, t, _ in lost:
        per_topic.setdefault(topic, []).append(t)
    assert {t: (loss.count, loss.first_ns, loss.last_ns) for t, loss in report.lost.items()} == \
        {t: (len(ts), min(ts), max(ts)) for t, ts in per_topic.items()}
    assert sum(report.total.values()) == len(want)
    text = report.summary()
    assert all(f"lost {t}: {len(ts)} messages in damaged chunks" in text for t, ts in per_topic.items())
    with pytest.raises(BagError, match="needs no recovery"):
        recover(damaged)


def test_recover_of_a_healthy_bag_checks_its_crcs_first(bag: Path, tmp_path: Path) -> None:
    damaged, _ = damaged_copy(bag, tmp_path / "damaged", 0)
    err = io.StringIO()
    with redirect_stderr(err):
        assert main(["recover", str(damaged)]) == 0      # today's main said "needs no recovery"
    assert main(["recover", str(damaged)]) == 2


def test_damage_outside_the_chunks_is_found_by_the_data_crc_and_loses_nothing(tmp_path: Path) -> None:
    bag = record(tmp_path / "bag", TICKS, chunk_size=24 * 1024)
    shutil.copytree(bag, tmp_path / "damaged")
    path = tmp_path / "damaged" / "bag_0.mcap"
    index = chunk_indexes(path)[2]
    offset = min(index.message_index_offsets.values())      # a message index record, after the chunk
    scribble(path, offset + 9 + 2 + 4 + 3, n=8)              # inside its entries
    (found,) = find_damage(path)
    assert found.part == "data section" and "outside the chunks" in str(found)
    report = recover(tmp_path / "damaged")
    assert everything(tmp_path / "damaged") == everything(bag) and not report.lost


def test_a_crashed_file_with_a_corrupt_chunk_keeps_what_is_around_it(tmp_path: Path) -> None:
    bag = record(tmp_path / "bag", TICKS, chunk_size=24 * 1024)
    damaged, index = damaged_copy(bag, tmp_path / "damaged", 2)
    path = damaged / "bag_0.mcap"
    cut = chunk_indexes(bag / "bag_0.mcap")[6].chunk_start_offset
    path.write_bytes(path.read_bytes()[:cut])               # and then the recording crashed
    (damaged / "metadata.yaml").unlink()
    lost = in_chunk(bag / "bag_0.mcap", index)
    before_cut = [m for index in chunk_indexes(bag / "bag_0.mcap")[:6] for m in in_chunk(bag / "bag_0.mcap", index)]
    kept = sorted(without(before_cut, lost), key=lambda m: m[1])
    report = recover(damaged)
    assert everything(damaged) == kept
    assert sum(loss.count for loss in report.lost.values()) == len(lost) and len(report.damaged) == 1


def test_from_bag_refuses_a_corrupt_bag(tmp_path: Path) -> None:
    from flapping_sil.engine.bag_setpoints import load_bag_setpoints

    bag = record(tmp_path / "bag", TICKS, chunk_size=24 * 1024)
    damaged, _ = damaged_copy(bag, tmp_path / "damaged", 1)
    with pytest.raises(BagError, match=r"chunk 2 of \d+ .* is corrupt"):
        load_bag_setpoints(damaged, "/pilot/setpoint")
