"""A pasture's drop folder (`inbox/`): the files fully copied in; each read, placed on the plot
and perceived into its flight record, or refused with the reason it is quarantined for; and
each moved out to `archive/` or `quarantine/` once recorded."""

from __future__ import annotations

import datetime
import json
import shutil
from dataclasses import asdict
from pathlib import Path

from adapters import catalog
from adapters.georeference import Georeference, cloud_centre, resolve
from adapters.monitor_store import FlightRecord, MonitorStore, file_sha256
from adapters.params import PerceiveParams, PlotParams
from adapters.pointclouds import SUFFIXES, BoundedReader
from adapters.quiet import native_stdout_silenced
from adapters.settings.perception import build_perception
from pasture.errors import InputError
from pasture.grid import FieldGrid
from pasture.perception.flight import Refusal, perceive_flight, statistic_name

PARTIAL_SUFFIXES = (".part", ".tmp", ".crdownload")   # files still being copied in


def dropped_files(inbox: Path) -> list[Path]:
    """The inbox's files by name, less hidden ones and those still being copied in."""
    inbox.mkdir(parents=True, exist_ok=True)
    return sorted(p for p in inbox.iterdir() if p.is_file() and not p.name.startswith(".")
                  and p.suffix.lower() not in PARTIAL_SUFFIXES)


def plot_under(plot: PlotParams, root: Path) -> PlotParams:
    """`perceive.plot` with its outline file found from the project `root`."""
    if plot.outline is not None and not Path(plot.outline).is_absolute():
        return plot.model_copy(update={"outline": str(root / plot.outline)})
    return plot


def read_flight(reader: BoundedReader, path: Path, sha: str, day: datetime.date | None,
                store: MonitorStore, plot: PlotParams, grid: FieldGrid,
                settings: PerceiveParams, statistic: str | float,
                ) -> tuple[FlightRecord, dict[str, object]]:
    """A new file's flight record and what `MonitorStore.record_flight` stores with it: its
    heightmap (mm) of `statistic`, quality figures and place where it is ingested; quarantined
    with the reason where it is no point cloud, has no date, is older than the pasture's last
    flight, cannot be read or placed, lies elsewhere than the pasture's flights, or is refused
    by perception."""
    date = None if day is None else day.isoformat()

    def refuse(reason: str) -> tuple[FlightRecord, dict[str, object]]:
        return FlightRecord(sha, path.name, date, "quarantined", reason), {}

    if path.stat().st_size == 0:
        return refuse("an empty file (0 bytes): an upload that did not finish? Drop it again")
    if path.suffix.lower() not in SUFFIXES:
        return refuse(f"not a point cloud; expected {', '.join(SUFFIXES)}")
    if day is None:
        return refuse("no flight date: name the file with it (2020-07-01.laz) or set "
                      "the LAS header's creation date")
    last = store.last_flight_date()
    if last is not None and date < last:
        return refuse(f"flown {date}, before the last ingested flight ({last}); the "
                      "history is append-only, so late flights are refused")
    try:
        cloud = reader.read(path, settings.max_las_scale_m, settings.max_points)
        placed = resolve(plot, grid, cloud.crs_wkt, str(path), cloud_centre(cloud.points))
    except InputError as exc:
        return refuse(exc.problem)
    pasture_place = store.get_meta("georeference")
    if pasture_place is not None and not placed.same_place(
            Georeference.from_json(pasture_place)):
        first = Georeference.from_json(pasture_place)
        return refuse(f"placed in {placed.crs_name or 'local metres (no CRS)'}, but this "
                      f"pasture's flights are in {first.crs_name or 'local metres'}")
    label = statistic_name(statistic)
    with native_stdout_silenced():
        flight = perceive_flight(cloud.points, placed.frame, grid, {label: statistic},
                                 build_perception(settings),
                                 refuse_failed=settings.on_bad_flight == "refuse")
    if isinstance(flight, Refusal):
        return refuse(("failed the quality gates: " if flight.failed_gates else "")
                      + flight.reason)
    quality = json.loads(json.dumps(asdict(flight.quality), default=float))
    return (FlightRecord(sha, path.name, date, "ingested", "; ".join(flight.failures) or None),
            {"heightmap": flight.maps[label].processed_m * 1000, "statistic": label,
             "quality": quality, "meta": {"georeference": placed.to_json()}})


def move_out(folder: Path, path: Path, record: FlightRecord) -> None:
    """The file into the pasture `folder`'s archive/ or quarantine/ (with its reason); a copy
    already there (the same bytes) just leaves the inbox."""
    if record.status == "ingested":
        target = folder / catalog.MONITOR_ARCHIVE / f"{record.sha256[:12]}-{record.file}"
    else:
        target = folder / catalog.MONITOR_QUARANTINE / record.file
        reason = target.with_name(target.name + ".reason.txt")
        reason.parent.mkdir(parents=True, exist_ok=True)
        reason.write_text(f"{record.reason}\nsha256 {record.sha256}\n")
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists() and file_sha256(target) == record.sha256:
        path.unlink()
        return
    if target.exists():                 # another file of that name: keep both
        target = target.with_name(f"{record.sha256[:12]}-{target.name}")
    shutil.move(str(path), target)
