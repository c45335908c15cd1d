"""Repack a pcse experiment collection with each site's weather kept once: every experiment file
without its `WeatherVariables` block, and `weather/<site>.csv` (pcse's names and units, every
value as the file writes it) for the block the site's files share. The FAO lowland-grassland
collection (59 files repeating 17 sites' 21 years of weather) shrinks from 6.6 to 4.8 MB, small
enough for git. The repack is checked lossless: both collections read to the same experiments
and the same weather, as given and as checked (`adapters.pcse_experiments.read_experiments`).

    python tools/pack_experiments.py ORIGINAL.tar.xz PACKED.tar.xz
"""

from __future__ import annotations

import argparse
import io
import lzma
import sys
import tarfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adapters.pcse_experiments import (  # noqa: E402
    WEATHER_FOLDER,
    WEATHER_KEY,
    block_records,
    collection_texts,
    read_experiments,
)


def pack(original: Path) -> dict[str, str]:
    """Member name -> text of the repacked collection."""
    texts, _ = collection_texts(original)
    members, tables = {}, {}
    for source, text in texts:
        name = source.rsplit(":", 1)[-1]
        at = text.index("\n" + WEATHER_KEY)
        members[Path(name).name] = text[:at + 1]
        site = Path(name).stem.split("_")[-2]
        records = [record for _, record in block_records(text[at + 1 + len(WEATHER_KEY):],
                                                            0, source)]
        columns = list(records[0])
        table = "\n".join([",".join(columns),
                           *(",".join(str(record[c]) for c in columns) for record in records)])
        if tables.setdefault(site, table) != table:
            raise SystemExit(f"{source}: the weather differs from the site's other files")
    members.update({f"{WEATHER_FOLDER}/{site}.csv": table + "\n" for site, table in tables.items()})
    return members


def same(first, second) -> bool:
    """Whether two readings hold the same experiments and the same weather."""
    def facts(read):
        return [(e.name, e.site, e.cuts, e.parameters, e.weather, e.season_total_kg_ha)
                for e in read.experiments]

    frames = [(a.observed, b.observed) for a, b in zip(first.experiments, second.experiments)]
    frames += [(first.weather[key], second.weather[key]) for key in first.weather]
    frames += [(first.as_given[key], second.as_given[key]) for key in first.as_given]
    return (facts(first) == facts(second) and first.agromanagement == second.agromanagement
            and first.weather.keys() == second.weather.keys()
            and all(a.equals(b) for a, b in frames))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("original", type=Path)
    parser.add_argument("packed", type=Path)
    arguments = parser.parse_args()
    with tarfile.open(arguments.packed, "w:xz", preset=9 | lzma.PRESET_EXTREME) as archive:
        for name, text in sorted(pack(arguments.original).items()):
            data = text.encode("utf-8")
            info = tarfile.TarInfo(name)
            info.size, info.mtime, info.mode = len(data), 0, 0o644
            archive.addfile(info, io.BytesIO(data))
    read = [read_experiments(path, repair="swap", setting="-")
            for path in (arguments.original, arguments.packed)]
    if not same(*read):
        raise SystemExit("the repacked collection does not read as the original")
    print(f"{arguments.packed}: {arguments.packed.stat().st_size / 1e6:.2f} MB, "
          f"{len(read[1].experiments)} experiments, {len(read[1].weather)} sites; reads as the "
          "original")


if __name__ == "__main__":
    main()
