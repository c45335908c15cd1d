"""Write vendor/vega/: the offline HTML template `dvc plots show` uses (.dvc/config
`plots.html_template`), with Vega, Vega-Lite and Vega-Embed inlined from their npm packages.

DVC's default page loads these three scripts from a CDN, so its charts are blank offline. The
versions are the ones DVC's renderer names (dvc_render/vega.py). Maintainers regenerate with:

    cd /tmp && npm pack vega@5.20.2 vega-lite@5.2.0 vega-embed@6.18.2
    python tools/vega_template.py /tmp/vega-5.20.2.tgz /tmp/vega-lite-5.2.0.tgz \
        /tmp/vega-embed-6.18.2.tgz
"""

from __future__ import annotations

import hashlib
import sys
import tarfile
from pathlib import Path

VENDOR = Path(__file__).resolve().parent.parent / "vendor" / "vega"
BUILDS = {"vega": "package/build/vega.min.js", "vega-lite": "package/build/vega-lite.min.js",
          "vega-embed": "package/build/vega-embed.min.js"}
PAGE = """<!DOCTYPE html>
<html>
<head>
    {refresh_tag}
    <meta charset="utf-8">
    <title>DVC Plot</title>
SCRIPTS
    <style>
        table {
            border-spacing: 15px;
        }
    </style>
</head>
<body>
    {plot_divs}
</body>
</html>
"""


def main(tarballs: list[str]) -> None:
    VENDOR.mkdir(parents=True, exist_ok=True)
    scripts, provenance = [], []
    for tarball in map(Path, tarballs):
        package = next(name for name in sorted(BUILDS, key=len, reverse=True)
                       if tarball.name.startswith(name + "-"))
        version = tarball.name[len(package) + 1:].removesuffix(".tgz")
        with tarfile.open(tarball) as archive:
            code = archive.extractfile(BUILDS[package]).read().decode()
            licence = archive.extractfile("package/LICENSE").read().decode()
        if "</script" in code:
            raise ValueError(f"{tarball}: the build contains '</script' and cannot be inlined")
        scripts.append(f"    <script>/* {package} {version}, BSD-3-Clause: LICENSE-{package} */"
                       f"\n{code}\n    </script>")
        (VENDOR / f"LICENSE-{package}").write_text(licence)
        digest = hashlib.sha256(tarball.read_bytes()).hexdigest()
        provenance.append(f"- `{package}@{version}` from the npm registry, `{BUILDS[package]}`;"
                          f" tarball sha256 `{digest}`")
    page = PAGE.replace("SCRIPTS", "\n".join(scripts))
    (VENDOR / "dvc-plots-offline.html").write_text(page)
    (VENDOR / "PROVENANCE.md").write_text(
        "# Vega, Vega-Lite and Vega-Embed for offline `dvc plots show`\n\n"
        "`dvc-plots-offline.html` is DVC's page with these builds inlined instead of CDN "
        "links (written by `tools/vega_template.py`; `.dvc/config` points `plots.html_template`"
        " at it). Each is BSD-3-Clause; the licences are beside this file.\n\n"
        + "\n".join(provenance) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
