"""Is a complete MCAP file intact? Its CRCs say: each chunk's (of its uncompressed records),
the data section's (every byte before the summary) and the summary's.

A seeking reader trusts what the indexes point at and decodes whatever bytes it finds
there, so a few overwritten bytes inside a chunk come out as wrong messages or odd
exceptions far from the cause. :func:`find_damage` checks the file first and names what
is damaged: the chunk (its number, byte offset and log-time span, from the chunk index),
or the data section outside the chunks, or the summary. Chunks are located through the
summary's chunk indexes, so damage in one chunk does not hide the others.

A file without footer (a crashed recording) has nothing to check against; the readers
refuse it and ``flapping-sil recover`` rebuilds it. No rclpy here.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import lz4.frame
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import ChunkIndex

MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")          # opcode, length, summary_start, summary_offset_start, summary_crc
_DATA_END_SIZE = 1 + 8 + 4                  # opcode, length, data_section_crc
_CHUNK_HEAD = struct.Struct("<BQQQQI")      # opcode, length, start, end, uncompressed size, uncompressed crc
_BLOCK = 1 << 20
# What reading damaged bytes can raise (mcap, struct, a bad index lookup, zstd; lz4 raises
# RuntimeError): callers re-raise their own RuntimeError subclasses (BagError) first.
DECODE_ERRORS = (McapError, EOFError, struct.error, ValueError, KeyError, IndexError, AssertionError, OverflowError,
                 zstandard.ZstdError, RuntimeError)


@dataclass(frozen=True)
class Damage:
    """One damaged part of a file: a chunk (``chunk`` = its number from 1, of ``chunks``, 0 of
    0 where no index counts them;
    ``start_ns``/``end_ns`` its messages' log-time span), the data section outside the
    chunks, or the summary."""

    path: Path
    part: str                    # "chunk", "data section", "summary"
    reason: str
    offset: int = 0              # byte where the part starts
    chunk: int = 0
    chunks: int = 0
    start_ns: int = 0
    end_ns: int = 0
    origin_ns: int = 0           # the file's first log time, for the span in seconds

    def __str__(self) -> str:
        if self.part == "chunk":
            which = f"chunk {self.chunk} of {self.chunks}" if self.chunks else "the chunk"
            return (f"{self.path}: {which} (byte {self.offset}, log time "
                    f"{(self.start_ns - self.origin_ns) / 1e9:.3f}–{(self.end_ns - self.origin_ns) / 1e9:.3f} s "
                    f"after the file's first message) is corrupt: {self.reason}")
        return f"{self.path}: the {self.part} (from byte {self.offset}) is corrupt: {self.reason}"


def _crc(f: BinaryIO, start: int, end: int) -> int:
    """CRC-32 of the file's bytes [start, end)."""
    f.seek(start)
    crc, left = 0, end - start
    while left > 0:
        block = f.read(min(_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def chunk_damage(f: BinaryIO, index: ChunkIndex) -> str:
    """Why the chunk ``index`` points at is damaged ('' if it is intact)."""
    f.seek(index.chunk_start_offset)
    raw = f.read(index.chunk_length)
    if len(raw) < _CHUNK_HEAD.size + 4 or raw[0] != Opcode.CHUNK:
        return "no chunk record where the chunk index points"
    _, _, start, end, size, crc = _CHUNK_HEAD.unpack_from(raw)
    if (start, end) != (index.message_start_time, index.message_end_time):
        return "its header's time span differs from the chunk index"
    at = _CHUNK_HEAD.size
    (n,) = struct.unpack_from("<I", raw, at)
    compression = raw[at + 4:at + 4 + n]
    at += 4 + n
    if at + 8 > len(raw):
        return "its header is cut short"
    (length,) = struct.unpack_from("<Q", raw, at)
    data = raw[at + 8:at + 8 + length]
    if len(data) != length:
        return f"{length} bytes of records announced, {len(data)} present"
    try:
        if compression == b"zstd":
            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == b"lz4":
            data = lz4.frame.decompress(data)
        elif compression:
            return f"unknown compression {compression[:16]!r}"
    except (zstandard.ZstdError, RuntimeError, ValueError) as exc:
        return f"its {compression.decode()} data does not decompress ({exc})"
    if len(data) != size:
        return f"{len(data)} bytes uncompressed, the header says {size}"
    if crc and zlib.crc32(data) != crc:
        return f"CRC mismatch (stored {crc:#010x}, computed {zlib.crc32(data):#010x})"
    return ""


def find_damage(path: str | Path) -> list[Damage]:
    """Every damaged part of a complete MCAP file (empty: intact, or no footer to check by)."""
    path = Path(path)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        footer_at = size - len(MAGIC) - _FOOTER.size
        if footer_at < len(MAGIC):
            return []
        f.seek(footer_at)
        tail = f.read(_FOOTER.size + len(MAGIC))
        if tail[-len(MAGIC):] != MAGIC or tail[0] != Opcode.FOOTER:
            return []
        _, _, summary_start, _, summary_crc = _FOOTER.unpack_from(tail)
        summary_from = summary_start or footer_at
        if summary_crc and _crc(f, summary_from, size - len(MAGIC) - 4) != summary_crc:
            return [Damage(path, "summary", "CRC mismatch", summary_from)]
        f.seek(0)
        try:
            summary = make_reader(f).get_summary()
        except DECODE_ERRORS as exc:
            return [Damage(path, "summary", f"unreadable ({type(exc).__name__}: {exc})", summary_from)]
        indexes = sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset) if summary else []
        origin = min((i.message_start_time for i in indexes), default=0)
        found = []
        for k, index in enumerate(indexes):
            reason = chunk_damage(f, index)
            if reason:
                found.append(Damage(path, "chunk", reason, index.chunk_start_offset, k + 1, len(indexes),
                                    index.message_start_time, index.message_end_time, origin))
        data_end = summary_from - _DATA_END_SIZE
        f.seek(data_end)
        record = f.read(_DATA_END_SIZE)
        if len(record) == _DATA_END_SIZE and record[0] == Opcode.DATA_END and not found:
            (stored,) = struct.unpack_from("<I", record, 9)
            if stored and _crc(f, 0, data_end) != stored:
                found.append(Damage(path, "data section", "CRC mismatch outside the chunks (message "
                                    "indexes, schemas or channels)", 0))
        return found
