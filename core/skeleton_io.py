"""Readers for recorded Kinect v1 skeletons (the first "live" sources of PAD).

- UTKinect-Action3D (Xia et al., CVPRW 2012): ``joints_sNN_eNN.txt``, one frame per line: frame id,
  then 20 joints × (x, y, z) [m]; ``actionLabel.txt`` gives each action's first and last frame id.
- MSR Action3D: per frame 20 rows ``x y z confidence``.
- MSR DailyActivity3D: a header ``frames joints``, then per frame a row count and that many rows
  ``x y z confidence`` (the first ``joints`` rows are real-world coordinates, the rest screen).

All return joints in Kinect SDK v1 order (:data:`pad.schemas.KINECT_JOINTS`), shape (F, 20, 3).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class SkeletonFileError(ValueError):
    """A skeleton file that does not have the expected layout (the text says file and line)."""


@dataclass(frozen=True)
class SkeletonSequence:
    name: str
    frame_ids: np.ndarray   # (F,) int
    joints: np.ndarray      # (F, 20, 3) [m]


def read_utkinect(path: str | Path) -> SkeletonSequence:
    path = Path(path)
    ids, rows = [], []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 61:
            raise SkeletonFileError(f"{path}:{i}: expected a frame id and 60 numbers, got "
                                    f"{len(parts)} fields")
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            raise SkeletonFileError(f"{path}:{i}: not a number in {line[:60]!r}") from None
        ids.append(int(vals[0]))
        rows.append(vals[1:])
    if not rows:
        raise SkeletonFileError(f"{path}: no frames")
    return SkeletonSequence(path.stem.replace("joints_", ""), np.array(ids),
                            np.array(rows).reshape(-1, 20, 3))


def read_utkinect_labels(path: str | Path) -> dict[str, dict[str, tuple[int, int] | None]]:
    """{sequence: {action: (first, last) frame id, or None where the file says NaN}}."""
    out: dict[str, dict] = {}
    current = None
    for i, line in enumerate(Path(path).read_text().splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        if re.fullmatch(r"s\d+_e\d+", line):
            current = out.setdefault(line, {})
            continue
        m = re.fullmatch(r"(\w+):\s*(\S+)\s+(\S+)", line)
        if m is None or current is None:
            raise SkeletonFileError(f"{path}:{i}: expected 'sNN_eNN' or 'action: first last'")
        a, b = m.group(2), m.group(3)
        current[m.group(1)] = None if "NaN" in (a, b) else (int(a), int(b))
    return out


def read_msr_action3d(path: str | Path) -> SkeletonSequence:
    path = Path(path)
    data = _numbers(path, 4)
    if len(data) % 20:
        raise SkeletonFileError(f"{path}: {len(data)} joint rows is not a multiple of 20")
    joints = data[:, :3].reshape(-1, 20, 3)
    return SkeletonSequence(path.stem, np.arange(len(joints)), joints)


def read_msr_daily(path: str | Path) -> SkeletonSequence:
    path = Path(path)
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    try:
        n_frames, n_joints = int(lines[0][0]), int(lines[0][1])
        frames, i = [], 1
        for _ in range(n_frames):
            n_rows = int(lines[i][0])
            rows = np.array([[float(x) for x in r[:3]] for r in lines[i + 1:i + 1 + n_rows]])
            if len(rows) < n_joints:
                raise SkeletonFileError(f"{path}: frame {len(frames)} has {len(rows)} rows, "
                                        f"needs {n_joints}")
            frames.append(rows[:n_joints])
            i += 1 + n_rows
    except (IndexError, ValueError):
        raise SkeletonFileError(f"{path}: not the DailyActivity3D layout (header 'frames joints', "
                                "then a row count and rows per frame)") from None
    if n_joints != 20:
        raise SkeletonFileError(f"{path}: {n_joints} joints per frame, expected 20")
    return SkeletonSequence(path.stem, np.arange(len(frames)), np.stack(frames))


def _numbers(path: Path, width: int) -> np.ndarray:
    rows = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != width:
            raise SkeletonFileError(f"{path}:{i}: expected {width} numbers, got {len(parts)}")
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            raise SkeletonFileError(f"{path}:{i}: not a number in {line[:60]!r}") from None
    return np.array(rows).reshape(-1, width)


def read(path: str | Path, layout: str) -> SkeletonSequence:
    readers = {"utkinect": read_utkinect, "msr-action3d": read_msr_action3d,
               "msr-daily": read_msr_daily}
    try:
        reader = readers[layout]
    except KeyError:
        raise SkeletonFileError(f"layout {layout!r} is not one of {', '.join(readers)}") from None
    if not Path(path).is_file():
        raise SkeletonFileError(f"{path}: no such file")
    seq = reader(path)
    if not np.isfinite(seq.joints).all():
        bad = int(np.flatnonzero(~np.isfinite(seq.joints).all(axis=(1, 2)))[0])
        raise SkeletonFileError(f"{path}: frame {bad} has non-finite joint coordinates")
    return seq


def frame_times(frame_ids: np.ndarray, fps: float) -> np.ndarray:
    """Sensor times [s] of frames from their ids at the nominal rate (ids may skip)."""
    if fps <= 0 or not math.isfinite(fps):
        raise ValueError(f"fps must be a positive number, got {fps}")
    return (np.asarray(frame_ids) - frame_ids[0]) / fps
