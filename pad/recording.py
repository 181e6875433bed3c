"""PAD's ``.rrd`` recordings: raw payloads for replay, visual archetypes for people.

Every message goes into the entity ``/raw`` as one row: key, the payload bytes exactly as they
crossed the bus, and its header numbers, on two timelines — ``rec_index`` (arrival order at the
recorder) and ``recv_time`` (arrival wall clock). Replay reads only these rows, so it never depends
on Rerun's visual types. Beside them, messages are drawn by schema on the ``sensor_time`` timeline
(the header's ``t_src``): scalars for angles and forces, Points3D for skeletons and clouds,
Transform3D for marker poses, TextLog for rejections.

Rows are buffered and written with ``send_columns`` (one call per entity per flush, ~1 M rows/s,
against ~13 k rows/s for one ``log`` call per row) and flushed at least every ``flush_s``.
A process killed with SIGKILL leaves a file readable up to its last flush.
"""
from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from pad import schemas as S

RAW_ENTITY = "raw"
RAW_ARCHETYPE = "pad.Raw"
APP_ID = "pad"


class RecordingError(Exception):
    """A missing, unreadable or foreign ``.rrd`` file."""


def default_blueprint() -> rrb.Blueprint:
    """The views a user wants: the 3D world, the joint-angle / glove / force plots, the logs."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/arm_angles", name="arm angles [rad]"),
                rrb.TimeSeriesView(origin="plots/glove", name="glove angles [rad]"),
                rrb.TimeSeriesView(origin="plots/force", name="fingertip force [lbf]"),
            ),
            rrb.Vertical(
                rrb.TextLogView(origin="log", name="decisions and errors"),
                rrb.TimeSeriesView(origin="plots/runtime", name="actor queues"),
            ),
            column_shares=[3, 2, 2],
        ),
        collapse_panels=True,
    )


@dataclass
class _Scalars:
    times: list
    rows: list


class RrdWriter:
    """Append messages to one ``.rrd`` file, in batches."""

    def __init__(self, path: str | Path, recording_id: str | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(APP_ID, recording_id=recording_id, send_properties=False)
        self.rec.save(str(self.path), default_blueprint=default_blueprint())
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)  # Kinect camera frame
        self.rows = 0
        self._index = 0
        self._raw: dict[str, list] = {k: [] for k in ("key", "payload", "seq", "t_src", "t_pub",
                                                       "recv", "index")}
        self._scalars: dict[str, _Scalars] = defaultdict(lambda: _Scalars([], []))
        self._texts: dict[str, tuple[list, list, list]] = defaultdict(lambda: ([], [], []))

    # --- adding ----------------------------------------------------------------------------------
    def add(self, key: str, payload: bytes, recv_ns: int) -> None:
        """Record one message as it came off the bus; undecodable payloads are kept raw too."""
        try:
            hdr, msg = S.decode(payload, key)
        except S.SchemaError:
            hdr, msg = None, None
        raw = self._raw
        raw["key"].append(key)
        raw["payload"].append(payload)
        raw["seq"].append(hdr.seq if hdr else -1)
        raw["t_src"].append(hdr.t_src if hdr else 0)
        raw["t_pub"].append(hdr.t_pub if hdr else 0)
        raw["recv"].append(recv_ns)
        raw["index"].append(self._index)
        self._index += 1
        self.rows += 1
        if msg is not None:
            self._visualise(key, hdr, msg)

    def _visualise(self, key: str, hdr: S.Header, msg: object) -> None:
        t = hdr.t_src
        match msg:
            case S.SkeletonFrame():
                self._points("world/camera/skeleton", t, msg.joints)
                if msg.arm_angles is not None:
                    self._scalar_rows("plots/arm_angles", S.ARM_ANGLES, t, msg.arm_angles)
            case S.GloveFrame():
                names = [f"{j}_{a}" for j in S.GLOVE_JOINTS for a in ("roll", "pitch", "yaw")]
                self._scalar_rows("plots/glove", names, t, msg.angles.ravel())
            case S.ForceFrame():
                self._scalar_rows("plots/force", S.FORCE_FINGERS, t, msg.force)
            case S.PointCloud():
                self._points("world/camera/cloud", t, msg.xyz, msg.rgb)
            case S.MarkerPoses():
                self.rec.set_time("sensor_time", timestamp=np.datetime64(t, "ns"))
                for i, p, q in zip(msg.ids, msg.pos, msg.quat):
                    self.rec.log(f"world/xtion/markers/{int(i)}",
                                 rr.Transform3D(translation=p, quaternion=q))
            case S.MocapFrame():
                self.rec.set_time("sensor_time", timestamp=np.datetime64(t, "ns"))
                self.rec.log("world/mocap", rr.Points3D(msg.pos, labels=msg.names))
            case S.LiftStatus():
                self._scalar_rows("plots/lift", ["tilt_m", "move_m"], t, [msg.tilt_m, msg.move_m])
                if msg.held:
                    texts = self._texts["log/lift"]
                    texts[0].append(t)
                    texts[1].append(f"{msg.phase}: held still: {msg.reason}")
                    texts[2].append("INFO")
            case S.LiftPhase():
                if msg.index == 0:
                    texts = self._texts["log/lift"]
                    texts[0].append(t)
                    texts[1].append(f"phase {msg.phase} {msg.detail}".strip())
                    texts[2].append("INFO")
            case S.Tick():
                self._scalar_rows(f"plots/{key}", ["values0"], t, msg.values[:1])
            case S.Status():
                self._scalar_rows(f"plots/runtime/{hdr.src}", ["queue_depth"], t,
                                  [float(msg.queue_depth)])
            case S.Rejection():
                texts = self._texts[f"log/errors/{hdr.src}"]
                texts[0].append(t)
                texts[1].append(f"{msg.key}: {msg.claimed_schema} {msg.field}: {msg.problem}")
                texts[2].append("WARN")
            case _:
                pass

    def _scalar_rows(self, base: str, names, t: int, values) -> None:
        s = self._scalars[base + "\0" + ",".join(names)]
        s.times.append(t)
        s.rows.append(np.asarray(values, dtype=np.float64))

    def _points(self, path: str, t: int, xyz: np.ndarray, rgb: np.ndarray | None = None) -> None:
        self.rec.set_time("sensor_time", timestamp=np.datetime64(t, "ns"))
        self.rec.log(path, rr.Points3D(xyz, colors=rgb, radii=0.005 if rgb is None else 0.002))

    # --- writing ---------------------------------------------------------------------------------
    def flush(self) -> None:
        """Write everything buffered and flush the file."""
        raw = self._raw
        if raw["key"]:
            cols = rr.DynamicArchetype.columns(archetype=RAW_ARCHETYPE, components={
                "key": pa.array(raw["key"], type=pa.string()),
                "payload": pa.array(raw["payload"], type=pa.binary()),
                "seq": np.array(raw["seq"], dtype=np.int64),
                "t_src": np.array(raw["t_src"], dtype=np.int64),
                "t_pub": np.array(raw["t_pub"], dtype=np.int64),
            })
            self.rec.send_columns(RAW_ENTITY, indexes=[
                rr.TimeColumn("rec_index", sequence=np.array(raw["index"], dtype=np.int64)),
                rr.TimeColumn("recv_time", timestamp=np.array(raw["recv"], dtype="datetime64[ns]")),
            ], columns=cols)
            for v in raw.values():
                v.clear()
        for name, s in self._scalars.items():
            if not s.times:
                continue
            base, names = name.split("\0")
            rows = np.vstack(s.rows)
            for j, label in enumerate(names.split(",")):
                self.rec.send_columns(f"{base}/{label}", indexes=[
                    rr.TimeColumn("sensor_time", timestamp=np.array(s.times, dtype="datetime64[ns]"))],
                    columns=rr.Scalars.columns(scalars=rows[:, j]))
            s.times.clear(), s.rows.clear()
        for path, (times, texts, levels) in self._texts.items():
            if times:
                self.rec.send_columns(path, indexes=[
                    rr.TimeColumn("sensor_time", timestamp=np.array(times, dtype="datetime64[ns]"))],
                    columns=rr.TextLog.columns(text=texts, level=levels))
                times.clear(), texts.clear(), levels.clear()
        self.rec.flush()

    def close(self) -> None:
        self.flush()
        self.rec.disconnect()


# --- reading -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RawRow:
    """One recorded message: its key, exact payload bytes, header numbers and arrival time."""

    index: int
    key: str
    payload: bytes
    seq: int
    t_src: int
    t_pub: int
    recv_ns: int


_RRF2 = b"RRF2"        # Rerun's file framing (0.2x-0.41): a 12-byte file header (RRF2, the
_FILE_HEADER = 12      # version, options: compression, serializer 2 = protobuf), then messages,
_MSG_HEADER = 16       # each a 16-byte header (kind: u64, length: u64, little-endian) and its
_PROTOBUF = 2          # payload; kind 0 is the end marker (the footer follows it)


def rrd_messages(path: str | Path) -> tuple[list[tuple[int, int, int]], bool] | None:
    """``(offset, kind, length)`` of each whole message of ``path`` before its end marker, and
    whether the end marker is there; None when the file is not Rerun's RRF2 framing of protobuf
    messages. Written by hand: rerun's ``RrdReader`` indexes the whole file first and refuses
    one cut inside a message (a copy interrupted, a disk that filled, a power cut mid-write),
    with no partial mode (0.41)."""
    import struct

    spans: list[tuple[int, int, int]] = []
    with open(path, "rb") as f:
        head = f.read(_FILE_HEADER)
        if len(head) < _FILE_HEADER or head[:4] != _RRF2 or head[9] != _PROTOBUF:
            return None
        size = f.seek(0, 2)
        off = _FILE_HEADER
        while off + _MSG_HEADER <= size:
            f.seek(off)
            kind, length = struct.unpack("<QQ", f.read(_MSG_HEADER))
            if kind == 0:
                return spans, True
            if off + _MSG_HEADER + length > size:
                break
            spans.append((off, kind, length))
            off += _MSG_HEADER + length
    return spans, False


def _read_chunks(path: Path) -> list:
    with warnings.catch_warnings():  # a file cut short by a kill has no footer; that is fine
        warnings.simplefilter("ignore")
        return list(rr.chunk.RrdReader(str(path)).stream())


def read_raw(path: str | Path) -> list[RawRow]:
    """Every recorded message of ``path`` in arrival order. A file cut inside a message is read
    up to its last whole one, with a warning that says how much was left out."""
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path}: a folder, not a .rrd file")
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    rows: list[RawRow] = []
    try:
        chunks = _read_chunks(path)
    except Exception as e:
        why = f"{path}: not a readable .rrd file ({type(e).__name__}: {e})"[:400]
        chunks = _read_cut_short(path)
        if chunks is None:
            raise RecordingError(why) from None
    for chunk in chunks:
        if chunk.entity_path.lstrip("/") != RAW_ENTITY:
            continue
        rb = chunk.to_record_batch()
        col = {name: rb.column(name) for name in rb.schema.names}
        try:
            idx = col["rec_index"].to_pylist()
            recv = col["recv_time"].cast(pa.int64()).to_pylist()
            flat = {k: col[f"{RAW_ARCHETYPE}:{k}"].to_pylist()
                    for k in ("key", "payload", "seq", "t_src", "t_pub")}
        except KeyError as e:
            raise RecordingError(f"{path}: raw chunk lacks column {e.args[0]!r}; not a PAD recording?") from None
        for i in range(rb.num_rows):
            rows.append(RawRow(idx[i], flat["key"][i][0], flat["payload"][i][0], flat["seq"][i][0],
                               flat["t_src"][i][0], flat["t_pub"][i][0], recv[i]))
    rows.sort(key=lambda r: r.index)
    return rows


def _read_cut_short(path: Path) -> list | None:
    """The chunks of ``path``'s whole messages when it is cut inside one or inside its footer
    (else None): read from a copy of that prefix, with one warning."""
    import logging
    import os
    import shutil
    import tempfile

    try:
        frames = rrd_messages(path)
        size = path.stat().st_size
    except (OSError, ValueError):
        return None
    if frames is None or not frames[0]:
        return None
    spans, footer = frames
    off, _kind, length = spans[-1]
    keep = off + _MSG_HEADER + length
    if keep >= size:   # whole messages and nothing after them: not what the reader refused
        return None
    with tempfile.TemporaryDirectory(prefix="pad-rrd-") as tmp:
        part = Path(tmp) / path.name
        try:
            shutil.copyfile(path, part)
            os.truncate(part, keep)
            chunks = _read_chunks(part)
        except Exception:
            return None
    log = logging.getLogger("pad.recording")
    if footer:
        log.warning("%s: its footer (the index after the last message) is cut; every message "
                    "read", path)
    else:
        log.warning("%s is cut short: read up to its last whole message (%d of %d bytes; the %d "
                    "bytes after it left out)", path, keep, size, size - keep)
    return chunks


def valid_rows(rows: list[RawRow]) -> list[RawRow]:
    """The rows a subscriber would have accepted: the payload decodes, with the schema its key
    carries (:data:`pad.bus.keys.KEYS`). The recorder keeps everything raw — a flood's hostile
    payloads too — so a report read from a recording filters first."""
    from pad.bus import keys

    out = []
    for r in rows:
        want = keys.SCHEMA_OF.get(r.key)
        try:
            S.decode(r.payload, r.key, (want,) if want else None)
        except S.SchemaError:
            continue
        out.append(r)
    return out


@dataclass(frozen=True)
class KeyInfo:
    key: str
    schema: str
    count: int
    rate_hz: float
    first_ns: int
    last_ns: int


def summarise(rows: list[RawRow]) -> list[KeyInfo]:
    """Per key: schema, message count, mean rate over its span, first and last arrival."""
    by_key: dict[str, list[RawRow]] = defaultdict(list)
    for r in rows:
        by_key[r.key].append(r)
    out = []
    for key, rs in sorted(by_key.items()):
        try:
            schema = S.read_header(rs[0].payload).schema
        except S.SchemaError:
            schema = "?"
        span = (rs[-1].recv_ns - rs[0].recv_ns) / 1e9
        rate = (len(rs) - 1) / span if span > 0 else 0.0
        out.append(KeyInfo(key, schema, len(rs), rate, rs[0].recv_ns, rs[-1].recv_ns))
    return out
