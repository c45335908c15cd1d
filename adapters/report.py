"""The findings report as Markdown and as one self-contained HTML page, and its charts.

Both renderings come from one list of blocks (headings, paragraphs, tables, figures), so the
two files say the same. The HTML embeds every figure as a PNG data URI and carries no script
and no link outside itself: it opens offline, in any browser, from any folder.
"""

from __future__ import annotations

import base64
import html
import os
import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.dates as mdates  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from pasture.reporting.series import SERIES  # noqa: E402


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Figure:
    path: Path
    caption: str


Block = Heading | Paragraph | Bullets | Table | Figure


def markdown(blocks: list[Block], root: Path) -> str:
    """The report as Markdown; figures link to their files relative to `root` (the folder
    the Markdown file is written to)."""
    lines: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            lines += ["#" * block.level + " " + block.text, ""]
        elif isinstance(block, Paragraph):
            lines += [block.text, ""]
        elif isinstance(block, Bullets):
            lines += [f"- {item}" for item in block.items] + [""]
        elif isinstance(block, Table):
            lines += ["| " + " | ".join(block.header) + " |",
                      "|" + "---|" * len(block.header)]
            lines += ["| " + " | ".join(row) + " |" for row in block.rows] + [""]
        else:
            link = Path(os.path.relpath(block.path, root)).as_posix()
            lines += [f"![{block.caption}]({link})", "", f"*{block.caption}*", ""]
    return "\n".join(lines).rstrip() + "\n"


_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.2em; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f3f3f3; }
figure { margin: 1em 0 2em; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f5f5f5; padding: 0 0.2em; }
"""


def _inline(text: str) -> str:
    escaped = html.escape(text, quote=False)
    return _BOLD.sub(r"<strong>\1</strong>", _CODE.sub(r"<code>\1</code>", escaped))


def html_page(blocks: list[Block], title: str) -> str:
    """The report as one HTML page with every figure embedded."""
    body: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            body.append(f"<h{block.level}>{_inline(block.text)}</h{block.level}>")
        elif isinstance(block, Paragraph):
            body.append(f"<p>{_inline(block.text)}</p>")
        elif isinstance(block, Bullets):
            body.append("<ul>" + "".join(f"<li>{_inline(item)}</li>" for item in block.items)
                        + "</ul>")
        elif isinstance(block, Table):
            head = "".join(f"<th>{_inline(cell)}</th>" for cell in block.header)
            rows = "".join("<tr>" + "".join(f"<td>{_inline(cell)}</td>" for cell in row)
                           + "</tr>" for row in block.rows)
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        else:
            data = base64.b64encode(block.path.read_bytes()).decode("ascii")
            body.append(f'<figure><img src="data:image/png;base64,{data}" '
                        f'alt="{html.escape(block.caption)}"><figcaption>'
                        f"{_inline(block.caption)}</figcaption></figure>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def series_chart(frame: pd.DataFrame, x: str, y: str, path: Path, *, title: str,
                 x_label: str, y_label: str, points: bool = False, band: bool = False,
                 diagonal: bool = False, time_axis: bool = False) -> None:
    """Every series of `frame` in one chart: lines (points where there are few units, so no
    line suggests a trend between trials), an interval band from `low`/`high`, the identity
    line and fixed 0-1 axes for reliability, dates on the x axis for a season."""
    figure, axes = plt.subplots(figsize=(10, 5.2))
    for name, group in frame.groupby(SERIES, sort=True):
        xs = pd.to_datetime(group[x]) if time_axis else group[x]
        if points:
            axes.plot(xs, group[y], "o", ms=4.5, alpha=0.8, label=name)
        else:
            line, = axes.plot(xs, group[y], lw=1.4, marker="." if len(group) < 20 else None,
                              label=name)
            if band:
                axes.fill_between(xs, group["low"], group["high"], alpha=0.15,
                                  color=line.get_color(), lw=0)
    if diagonal:
        axes.plot([0, 1], [0, 1], color="0.4", ls="--", lw=1, label="perfectly calibrated")
        axes.set_xlim(0, 1)
        axes.set_ylim(0, 1)
        axes.set_aspect("equal")
    axes.set_title(title, fontsize=10)
    axes.set_xlabel(x_label)
    axes.set_ylabel(y_label)
    axes.grid(alpha=0.3)
    if time_axis:
        locator = mdates.AutoDateLocator()
        axes.xaxis.set_major_locator(locator)
        axes.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
    axes.legend(fontsize=8, ncol=min(4, frame[SERIES].nunique() + diagonal), loc="upper center",
                bbox_to_anchor=(0.5, -0.14), frameon=False)
    figure.tight_layout()
    figure.savefig(path, dpi=100, format="png")
    plt.close(figure)
