"""A simulated trajectory as batch arrays, and its files (CSV or NPZ, picked by suffix).

CSV is for people and other tools: a first line `# {json}` carries the metadata (format,
version, model, dt, params, landmarks, units), the second is the column header
`t,<particle>.x,<particle>.y,<particle>.z,...,energy.kinetic,energy.potential,energy.total`,
then one row per frame. `pandas.read_csv(path, comment="#")` and
`numpy.loadtxt(path, delimiter=",", skiprows=2)` both read it. NPZ holds the same arrays
and the same metadata (as a JSON string) for fast exact reloads.

Files are written to a temporary file beside the target and renamed into place, so an
existing recording is never left half-overwritten.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from sim.errors import ModelError

FORMAT = "puppet-trajectory"
VERSION = 1
UNITS = {"t": "s", "position": "m", "energy": "J"}
ENERGY_COLUMNS = ("energy.kinetic", "energy.potential", "energy.total")
SUFFIXES = (".csv", ".npz")


@dataclass(eq=False)
class Trajectory:
    """Frames of one run: `t` (F,), `positions` (F, N, 3), energies (F,), in SI units."""

    t: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    total: np.ndarray
    landmarks: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise ModelError(f"no particle named '{name}' in this trajectory") from None

    def position(self, name: str) -> np.ndarray:
        """(F, 3) positions of the particle `name`."""
        return self.positions[:, self.index(name)]

    def landmark_positions(self) -> dict[str, np.ndarray]:
        """Landmark name -> (F, 3) positions."""
        return {lm: self.position(p) for lm, p in self.landmarks.items()}

    # ------------------------------------------------------------------ files

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write CSV or NPZ by suffix, atomically (temp file + rename)."""
        path = Path(path)
        writer = _writer(path)
        self.check_shapes(path)
        folder = path.parent if str(path.parent) else Path(".")
        if not folder.is_dir():
            raise ModelError(f"{path}: folder {folder} does not exist")
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
        try:
            with os.fdopen(fd, "wb") as f:
                writer(self, f)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Read a file written by `save` (CSV or NPZ by suffix); ModelError if malformed."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in SUFFIXES:
            raise ModelError(
                f"{path}: unknown trajectory suffix '{path.suffix}' (use .csv or .npz)"
            )
        if not path.is_file():
            raise ModelError(f"{path}: no such trajectory file")
        return _load_csv(path) if suffix == ".csv" else _load_npz(path)

    def check_shapes(self, path: Path) -> None:
        """Refuse inconsistent arrays before anything is written."""
        frames, n = len(self.t), len(self.names)
        if self.positions.shape != (frames, n, 3):
            raise ModelError(
                f"{path}: positions have shape {self.positions.shape}, expected {(frames, n, 3)}"
            )
        for key in ("kinetic", "potential", "total"):
            if getattr(self, key).shape != (frames,):
                raise ModelError(f"{path}: '{key}' must have one value per frame")

    def full_meta(self) -> dict[str, Any]:
        """The metadata as written to files."""
        meta = {"format": FORMAT, "version": VERSION}
        meta.update(self.meta)
        meta["landmarks"] = dict(self.landmarks)
        meta["units"] = dict(UNITS)
        meta["names"] = list(self.names)
        return meta


SUFFIXES = (".csv", ".npz")


def check_output_path(
    path: str | os.PathLike[str],
    option: str,
    suffixes: tuple[str, ...] = SUFFIXES,
    kind: str = "trajectory",
) -> Path:
    """Refuse an output path that cannot be written, before any work goes into it: an
    unknown suffix, a folder, a folder that does not exist or cannot be written."""
    text, path = os.fspath(path), Path(path)
    if path.suffix.lower() not in suffixes or text.endswith(os.sep):
        raise ModelError(f"{option} {path}: unknown {kind} suffix (use {' or '.join(suffixes)})")
    if path.is_dir():
        raise ModelError(f"{option} {path}: is a folder; give a file name ending in {path.suffix}")
    folder = path.parent
    if not folder.is_dir():
        raise ModelError(f"{option} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ModelError(f"{option} {path}: folder {folder} is not writable")
    return path


def _writer(path: Path) -> Callable[[Trajectory, BinaryIO], None]:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _write_csv
    if suffix == ".npz":
        return _write_npz
    raise ModelError(f"{path}: unknown trajectory suffix '{path.suffix}' (use .csv or .npz)")


def csv_columns(names: tuple[str, ...]) -> list[str]:
    columns = ["t"]
    for name in names:
        columns += [f"{name}.x", f"{name}.y", f"{name}.z"]
    return [*columns, *ENERGY_COLUMNS]


def _write_csv(traj: Trajectory, f: BinaryIO) -> None:
    frames = len(traj.t)
    table = np.column_stack(
        [
            traj.t,
            traj.positions.reshape(frames, -1),
            traj.kinetic,
            traj.potential,
            traj.total,
        ]
    )
    f.write(("# " + json.dumps(traj.full_meta(), allow_nan=True) + "\n").encode())
    f.write((",".join(csv_columns(traj.names)) + "\n").encode())
    np.savetxt(f, table, delimiter=",", fmt="%.17g")


def _write_npz(traj: Trajectory, f: BinaryIO) -> None:
    np.savez(
        f,
        t=traj.t,
        names=np.array(traj.names, dtype=str),
        positions=traj.positions,
        kinetic=traj.kinetic,
        potential=traj.potential,
        total=traj.total,
        meta=np.array(json.dumps(traj.full_meta())),
    )


def _parse_meta(path: Path, text: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: metadata is not valid JSON ({exc.msg})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{path}: not a puppet trajectory (metadata 'format' is not {FORMAT})")
    if meta.get("version") != VERSION:
        raise ModelError(f"{path}: trajectory version {meta.get('version')!r} is not {VERSION}")
    if not isinstance(meta.get("landmarks", {}), dict):
        raise ModelError(f"{path}: metadata 'landmarks' must be a table")
    return meta


def _split_meta(meta: dict[str, Any]) -> tuple[dict[str, str], dict[str, Any]]:
    meta = dict(meta)
    landmarks = meta.pop("landmarks", {})
    for key in ("format", "version", "units", "names"):
        meta.pop(key, None)
    return landmarks, meta


def _check_landmarks(path: Path, landmarks: dict[str, str], names: tuple[str, ...]) -> None:
    for landmark, particle in landmarks.items():
        if particle not in names:
            raise ModelError(f"{path}: landmark '{landmark}' names missing particle '{particle}'")


def _load_csv(path: Path) -> Trajectory:
    try:
        with path.open(encoding="utf-8") as f:
            first = f.readline()
            header = f.readline().strip()
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not a text CSV file") from None
    if not first.startswith("# "):
        raise ModelError(f"{path}: line 1 must be the '# {{json}}' metadata line")
    meta = _parse_meta(path, first[2:])
    columns = header.split(",")
    if len(columns) < 4 or columns[0] != "t" or tuple(columns[-3:]) != ENERGY_COLUMNS:
        raise ModelError(
            f"{path}: line 2 must be the header t,<particle>.x,...," + ",".join(ENERGY_COLUMNS)
        )
    coords = columns[1:-3]
    if len(coords) % 3:
        raise ModelError(f"{path}: header has {len(coords)} position columns, not 3 per particle")
    names = []
    for k in range(0, len(coords), 3):
        stem = coords[k][:-2]
        if [coords[k], coords[k + 1], coords[k + 2]] != [f"{stem}.x", f"{stem}.y", f"{stem}.z"]:
            raise ModelError(f"{path}: header columns {coords[k : k + 3]} are not <name>.x,.y,.z")
        names.append(stem)
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
    except ValueError as exc:
        raise ModelError(f"{path}: bad data row: {exc}") from None
    if data.size == 0:
        data = np.empty((0, len(columns)))
    if data.shape[1] != len(columns):
        raise ModelError(f"{path}: rows have {data.shape[1]} values, header has {len(columns)}")
    landmarks, meta = _split_meta(meta)
    _check_landmarks(path, landmarks, tuple(names))
    frames = data.shape[0]
    return Trajectory(
        t=data[:, 0].copy(),
        names=tuple(names),
        positions=data[:, 1:-3].reshape(frames, len(names), 3).copy(),
        kinetic=data[:, -3].copy(),
        potential=data[:, -2].copy(),
        total=data[:, -1].copy(),
        landmarks=landmarks,
        meta=meta,
    )


def _load_npz(path: Path) -> Trajectory:
    needed = ("t", "names", "positions", "kinetic", "potential", "total", "meta")
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in needed if k not in npz.files]
            if missing:
                raise ModelError(f"{path}: missing array '{missing[0]}'")
            arrays = {k: npz[k] for k in needed}
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise ModelError(f"{path}: not a readable NPZ file ({exc})") from None
    meta = _parse_meta(path, str(arrays["meta"]))
    names = tuple(str(n) for n in arrays["names"])
    numbers = {}
    for key in ("t", "positions", "kinetic", "potential", "total"):
        try:
            numbers[key] = np.asarray(arrays[key], dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"{path}: array '{key}' holds no numbers") from None
    t, positions = numbers["t"], numbers["positions"]
    frames = len(t)
    if positions.shape != (frames, len(names), 3):
        raise ModelError(
            f"{path}: 'positions' has shape {positions.shape}, expected {(frames, len(names), 3)}"
        )
    for key in ("kinetic", "potential", "total"):
        if arrays[key].shape != (frames,):
            raise ModelError(f"{path}: '{key}' has shape {arrays[key].shape}, expected ({frames},)")
    landmarks, meta = _split_meta(meta)
    _check_landmarks(path, landmarks, names)
    return Trajectory(
        t=t,
        names=names,
        positions=positions,
        kinetic=numbers["kinetic"],
        potential=numbers["potential"],
        total=numbers["total"],
        landmarks=landmarks,
        meta=meta,
    )
