"""Weather repair cost: a whole file of transposed temperatures (the FAO grassland files' quirk)
swapped back, against reading the same file with its columns in order (the baseline).

Builds both texts from the project's weather file (`data/raw/weather/central-iowa.met`, 31
years), the transposed one by swapping the names of its `maxt` and `mint` columns, and prints
the seconds `parse_met` takes for each (best of `--repeats`), their ratio and the runs of
repaired days it lists.
Run: `python bench/weather_repair.py [--repeats 3]`.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from pasture.history.weather import parse_met
from timing import best_of

WEATHER_FILE = Path("data/raw/weather/central-iowa.met")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    arguments = parser.parse_args()
    clean = WEATHER_FILE.read_text()
    transposed = re.sub(r"\bmaxt(\s+)mint\b", r"mint\1maxt", clean, count=1)
    if transposed == clean:
        raise SystemExit(f"{WEATHER_FILE}: no 'maxt mint' column pair to transpose")

    def read(text: str, repair: str):
        return parse_met(text, str(WEATHER_FILE), "bench", gap_fill="none", max_gap_days=0,
                         repair=repair)

    baseline = best_of(arguments.repeats, lambda: read(clean, "refuse"))
    swapped = best_of(arguments.repeats, lambda: read(transposed, "swap"))
    parsed = read(transposed, "swap")
    print(f"days: {len(parsed.table)}, repaired: {int(parsed.table['repaired'].sum())} in "
          f"{len(parsed.climate.repaired)} runs")
    print(f"parse, columns in order (baseline): {baseline:.2f} s")
    print(f"parse, transposed, repair swap: {swapped:.2f} s (ratio {swapped / baseline:.2f})")


if __name__ == "__main__":
    main()
