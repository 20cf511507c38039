"""Dataset folders: ``dataset.json``, ``corals.csv`` and one folder per coral (see README)."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Iterable

from coralmeter import __version__
from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import write_json, write_text

FORMAT_VERSION = 1
SPLITS = ("train", "val", "test")


@dataclass
class CoralRecord:
    """One row of ``corals.csv``. Volume and area are of the normalised mesh (bbox max side = 1)."""

    id: str
    morphology: str
    seed: int
    volume: float
    surface_area: float
    extent_x: float
    extent_y: float
    extent_z: float
    source: str
    split: str

    @classmethod
    def from_row(cls, row: dict[str, str]) -> "CoralRecord":
        return cls(
            id=row["id"], morphology=row["morphology"], seed=int(row["seed"]),
            volume=float(row["volume"]), surface_area=float(row["surface_area"]),
            extent_x=float(row["extent_x"]), extent_y=float(row["extent_y"]), extent_z=float(row["extent_z"]),
            source=row["source"], split=row["split"],
        )


CSV_COLUMNS = [f.name for f in fields(CoralRecord)]


class Dataset:
    """A dataset folder on disk."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    @property
    def csv_path(self) -> Path:
        return self.root / "corals.csv"

    @property
    def json_path(self) -> Path:
        return self.root / "dataset.json"

    def coral_dir(self, coral_id: str) -> Path:
        return self.root / "corals" / coral_id

    def mesh_path(self, coral_id: str) -> Path:
        return self.coral_dir(coral_id) / "mesh.ply"

    def scene_dir(self, coral_id: str) -> Path:
        return self.coral_dir(coral_id) / "scene"

    def points_path(self, coral_id: str, extractor: str) -> Path:
        return self.coral_dir(coral_id) / "points" / f"{extractor}.npz"

    def descriptors_path(self, coral_id: str, extractor: str) -> Path:
        """The descriptor cache of a coral's cloud (see ``coralmeter.models.descriptors.DescriptorCache``)."""
        return self.coral_dir(coral_id) / "descriptors" / f"{extractor}.json"

    def exists(self) -> bool:
        return self.csv_path.is_file()

    def require(self) -> "Dataset":
        """Raise a user error unless this is a dataset folder."""
        if not self.exists():
            raise CoralmeterError(
                f"{self.root} is not a dataset folder (no corals.csv): create one with 'coralmeter generate --out {self.root}'"
            )
        return self

    def read_info(self) -> dict[str, Any]:
        if not self.json_path.is_file():
            return {}
        return json.loads(self.json_path.read_text())

    def write_info(self, info: dict[str, Any]) -> None:
        data = {"format_version": FORMAT_VERSION, "created_by": f"coralmeter {__version__}", **info}
        write_json(self.json_path, data)

    def records(self, split: str | None = None) -> list[CoralRecord]:
        """Rows of ``corals.csv``; ``split`` = "all" or None for every row."""
        self.require()
        with open(self.csv_path, newline="") as handle:
            reader = csv.DictReader(handle)
            missing = set(CSV_COLUMNS) - set(reader.fieldnames or [])
            if missing:
                raise CoralmeterError(f"{self.csv_path} lacks columns {sorted(missing)}: regenerate the dataset")
            rows = [CoralRecord.from_row(row) for row in reader]
        if split in (None, "all"):
            return rows
        if split not in SPLITS:
            raise CoralmeterError(f"unknown split {split!r}: choose one of {', '.join(SPLITS)} or all")
        return [row for row in rows if row.split == split]

    def write_records(self, records: Iterable[CoralRecord]) -> None:
        """Rewrite ``corals.csv`` atomically, rows sorted by id."""
        write_text(self.csv_path, records_to_csv(records))


def records_to_csv(records: Iterable[CoralRecord]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for record in sorted(records, key=lambda r: r.id):
        row = asdict(record)
        for key in ("volume", "surface_area", "extent_x", "extent_y", "extent_z"):
            row[key] = repr(float(row[key]))
        writer.writerow(row)
    return buffer.getvalue()
