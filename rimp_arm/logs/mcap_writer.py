"""An MCAP writer whose unit is a block of messages built with numpy.

Why not foxglove-sdk's or mcap's writer: both take one message per call, and at 2000
messages per simulated second that call is the cost (measured, with zstd: mcap's pure-Python
writer 7.4 us/message, foxglove-sdk's Rust writer 2.9 us/message; the whole unlogged
simulation costs ~17 us per physics step). Here the 1 kHz channels of a block are one
numpy structured array of complete MCAP Message records (header fields and the protobuf
payload from `protopack`, interleaved step by step), so one block costs a few numpy
assignments, one compression call and one write; the low-rate messages are spliced in at
their times. Everything else uses mcap's own record classes (mcap.records), so the file
layout is the library's: header, schemas and channels, metadata, then one chunk per block
followed by its message indexes; at close the data end and a summary (schemas, channels,
statistics, chunk and metadata indexes, summary offsets) and the footer.

Each block is compressed (zstd or lz4), written and flushed to the OS before the next, so
a run killed outright leaves every complete chunk readable (see `mcap_sink.recover`, or
`rerun mcap convert --recover`).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
#: a Message record's header: opcode, record length, channel id, sequence, log and
#: publish time (then the payload)
MESSAGE_HEADER = np.dtype(
    [
        ("op", "u1"),
        ("len", "<u8"),
        ("channel", "<u2"),
        ("seq", "<u4"),
        ("log", "<u8"),
        ("pub", "<u8"),
    ]
)
_MSG_HEAD = struct.Struct("<BQHIQQ")


def message_dtype(payload: np.dtype | int) -> np.dtype:
    """One Message record with a fixed-size payload (a structured dtype or a byte count)."""
    data = payload if isinstance(payload, np.dtype) else np.dtype((np.void, int(payload)))
    return np.dtype([("head", MESSAGE_HEADER), ("data", data)])


def _compressor(kind: str, level: int | None):
    if kind == "zstd":
        import zstandard

        c = zstandard.ZstdCompressor(level=3 if level is None else level)
        return c.compress
    if kind == "lz4":
        import lz4.frame

        return lambda b: lz4.frame.compress(b, compression_level=level or 0)
    if kind in ("", "none"):
        return None
    raise ValueError(f"unknown MCAP compression {kind!r}: zstd, lz4 or none")


class BlockWriter:
    """Writes an MCAP file one chunk (block) at a time; see the module docstring."""

    def __init__(
        self,
        path: str | Path,
        *,
        compression: str = "zstd",
        level: int | None = None,
        library: str = "rimp-arm",
        profile: str = "",
    ) -> None:
        self.path = Path(path)
        self._f = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self.compression = "" if compression in ("", "none") else compression
        self._compress = _compressor(compression, level)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._seq: dict[int, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._t0: int | None = None
        self._t1 = 0
        self._messages = 0
        self.bytes_uncompressed = 0
        self._f.write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    # --- records outside chunks ------------------------------------------------------------

    def _write_record(self, record) -> tuple[int, int]:
        b = RecordBuilder()
        record.write(b)
        data = b.end()
        offset = self._f.tell()
        self._f.write(data)
        return offset, len(data)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        s = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(s)
        self._write_record(s)
        return s.id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str] = {}
    ) -> int:
        c = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._channels.append(c)
        self._seq[c.id] = 0
        self._counts[c.id] = 0
        self._write_record(c)
        return c.id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        offset, length = self._write_record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def flush(self) -> None:
        self._f.flush()

    # --- chunks ------------------------------------------------------------------------

    def sequence(self, channel: int, n: int) -> np.ndarray:
        """The next n sequence numbers of a channel."""
        s = self._seq[channel]
        self._seq[channel] = s + n
        return np.arange(s, s + n, dtype=np.uint32)

    def fill_headers(self, records: np.ndarray, channel: int, log_time: np.ndarray) -> None:
        """Fill the headers of Message records (an array of a `message_dtype`) in place."""
        head = records["head"]
        head["op"] = int(Opcode.MESSAGE)
        head["len"] = records.dtype.itemsize - 9  # everything after opcode and length
        head["channel"] = channel
        head["seq"] = self.sequence(channel, len(records))
        head["log"] = log_time
        head["pub"] = log_time

    def message_record(self, channel: int, log_time: int, data: bytes) -> bytes:
        seq = self.sequence(channel, 1)[0]
        return (
            _MSG_HEAD.pack(int(Opcode.MESSAGE), 22 + len(data), channel, seq, log_time, log_time)
            + data
        )

    def write_chunk(
        self,
        rows: np.ndarray | None,
        row_fields: Sequence[tuple[str, int]],
        row_times: np.ndarray | None,
        singles: Sequence[tuple[int, int, bytes]] = (),
    ) -> None:
        """One chunk: `rows`, a structured array whose fields `row_fields` ((field, channel)
        pairs, in field order) are complete Message records (headers filled), one row per
        time of `row_times` (sorted); and `singles`, (log_time, channel, payload) messages
        spliced in before the rows at or after their time. Written and flushed."""
        singles = sorted(singles, key=lambda m: m[0])
        if (rows is None or len(rows) == 0) and not singles:
            return
        nrow = 0 if rows is None else len(rows)
        row_size = 0 if rows is None else rows.dtype.itemsize
        rows_bytes = b"" if rows is None else rows.tobytes()
        records = [self.message_record(ch, t, data) for t, ch, data in singles]
        s_times = np.array([m[0] for m in singles], dtype=np.int64)
        at = (
            np.searchsorted(row_times, s_times, side="left")
            if nrow
            else np.zeros(len(singles), dtype=np.int64)
        )
        parts: list[bytes] = []
        prev = 0
        s_offsets = np.empty(len(singles), dtype=np.uint64)
        pos = 0
        for k, (r, rec) in enumerate(zip(at.tolist(), records, strict=True)):
            if r > prev:
                parts.append(rows_bytes[prev * row_size : r * row_size])
                pos += (r - prev) * row_size
                prev = r
            s_offsets[k] = pos
            parts.append(rec)
            pos += len(rec)
        if nrow > prev:
            parts.append(rows_bytes[prev * row_size :])
        data = b"".join(parts)

        # message indexes: (log_time, offset in the uncompressed records), per channel
        index: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        if nrow:
            # bytes of the singles spliced in before row r (those at index <= r)
            inserted = np.zeros(nrow + 1, dtype=np.int64)
            if records:
                np.add.at(inserted, at, np.array([len(r) for r in records], dtype=np.int64))
            before = np.cumsum(inserted)[:nrow]
            base = np.arange(nrow, dtype=np.int64) * row_size + before
            for field, channel in row_fields:
                off = base + rows.dtype.fields[field][1]
                index.setdefault(channel, []).append((row_times.astype(np.uint64), off))
        for k, (t, ch, _) in enumerate(singles):
            index.setdefault(ch, []).append(
                (np.array([t], dtype=np.uint64), s_offsets[k : k + 1].astype(np.int64))
            )
        t_lo = [int(row_times[0])] if nrow else []
        t_hi = [int(row_times[-1])] if nrow else []
        if len(s_times):
            t_lo.append(int(s_times.min()))
            t_hi.append(int(s_times.max()))
        start, end = min(t_lo), max(t_hi)
        self._write_chunk(data, index, start, end)

    def _write_chunk(
        self,
        data: bytes,
        index: Mapping[int, list[tuple[np.ndarray, np.ndarray]]],
        start: int,
        end: int,
    ) -> None:
        crc = zlib.crc32(data)
        payload = self._compress(data) if self._compress is not None else data
        comp = self.compression.encode()
        body_len = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(payload)
        chunk_start = self._f.tell()
        f = self._f
        f.write(struct.pack("<BQQQQI", int(Opcode.CHUNK), body_len, start, end, len(data), crc))
        f.write(struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(payload)))
        f.write(payload)
        chunk_len = 9 + body_len
        offsets: dict[int, int] = {}
        index_start = f.tell()
        nmsg = 0
        for channel in sorted(index):
            times = np.concatenate([t for t, _ in index[channel]])
            offs = np.concatenate([o for _, o in index[channel]])
            order = np.argsort(times, kind="stable")
            pairs = np.empty((len(times), 2), dtype="<u8")
            pairs[:, 0] = times[order]
            pairs[:, 1] = offs[order]
            offsets[channel] = f.tell()
            f.write(
                struct.pack(
                    "<BQHI", int(Opcode.MESSAGE_INDEX), 2 + 4 + pairs.nbytes, channel, pairs.nbytes
                )
            )
            f.write(pairs.tobytes())
            self._counts[channel] += len(times)
            nmsg += len(times)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_len,
                message_index_offsets=offsets,
                message_index_length=f.tell() - index_start,
                compression=self.compression,
                compressed_size=len(payload),
                uncompressed_size=len(data),
            )
        )
        self._messages += nmsg
        self._t0 = start if self._t0 is None else min(self._t0, start)
        self._t1 = max(self._t1, end)
        self.bytes_uncompressed += len(data)
        f.flush()

    # --- the end -------------------------------------------------------------------------

    def close(self) -> None:
        """Data end, summary, footer; closes the file."""
        if self._f is None:
            return
        f, self._f = self._f, None
        try:
            b = RecordBuilder()
            DataEnd(data_section_crc=0).write(b)
            f.write(b.end())
            summary_start = f.tell()
            s = RecordBuilder()
            groups: list[SummaryOffset] = []

            def group(opcode: Opcode, records) -> None:
                start = s.count
                for r in records:
                    r.write(s)
                if s.count > start:
                    groups.append(
                        SummaryOffset(
                            group_opcode=opcode,
                            group_start=summary_start + start,
                            group_length=s.count - start,
                        )
                    )

            group(Opcode.SCHEMA, self._schemas)
            group(Opcode.CHANNEL, self._channels)
            stats = Statistics(
                message_count=self._messages,
                schema_count=len(self._schemas),
                channel_count=len(self._channels),
                attachment_count=0,
                metadata_count=len(self._metadata_indexes),
                chunk_count=len(self._chunk_indexes),
                message_start_time=self._t0 or 0,
                message_end_time=self._t1,
                channel_message_counts={c: n for c, n in self._counts.items() if n},
            )
            group(Opcode.STATISTICS, [stats])
            group(Opcode.CHUNK_INDEX, self._chunk_indexes)
            group(Opcode.METADATA_INDEX, self._metadata_indexes)
            summary_offset_start = summary_start + s.count
            for g in groups:
                g.write(s)
            summary = s.end()
            crc = zlib.crc32(summary)
            crc = zlib.crc32(
                struct.pack("<BQQQ", int(Opcode.FOOTER), 20, summary_start, summary_offset_start),
                crc,
            )
            f.write(summary)
            b = RecordBuilder()
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            ).write(b)
            f.write(b.end())
            f.write(MAGIC)
        finally:
            f.close()

    @property
    def messages(self) -> int:
        return self._messages
