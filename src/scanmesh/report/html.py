"""``index.html``: the same tables, figures and renders as ``report.md``, with the WebGL viewer on top.

The page works offline from ``file://``: the viewer (``viewer.js``, copied beside the
page) loads each mesh by a ``<script>`` tag (see :mod:`.meshdata`), never ``fetch()``.
"""

from __future__ import annotations

import json
from html import escape

from . import tables
from .figures import Figure
from .markdown import INTRO
from .runner import DatasetResult

STYLE = """
body { font-family: Helvetica, Arial, sans-serif; margin: 1.5em auto; max-width: 1100px; color: #1a202c; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 13px; }
th, td { border: 1px solid #cbd5e0; padding: 3px 7px; text-align: right; }
th { background: #edf2f7; } td:first-child, th:first-child, td:last-child { text-align: left; }
figure { display: inline-block; margin: 0.4em; text-align: center; font-size: 12px; }
figure img { border: 1px solid #e2e8f0; display: block; max-width: 100%; }
#viewer { background: #1e2228; display: block; cursor: grab; }
#viewer-status { font-size: 13px; color: #4a5568; }
.failed { color: #c53030; font-weight: bold; }
button { margin: 2px; }
code { background: #edf2f7; padding: 1px 4px; }
"""


def table(t: tables.Table) -> str:
    """An HTML table."""
    header, rows = t
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _key(src: str) -> str:
    """The viewer's key of a mesh script ``mesh/KEY.js``."""
    return src.removeprefix("mesh/").removesuffix(".js")


def viewer_meshes(results: list[DatasetResult]) -> list[dict]:
    """``{"key", "label", "src"}`` of every mesh the viewer can show, in report order."""
    return [
        {"key": _key(rec.viewer), "label": f"{r.name}: {rec.label}", "src": rec.viewer}
        for r in results
        for rec in r.reconstructions
        if rec.viewer
    ]


def page(results: list[DatasetResult], figures: list[Figure], env: dict, warm: dict) -> str:
    """The whole ``index.html`` text."""
    meshes = viewer_meshes(results)
    options = "".join(f'<option value="{escape(m["key"])}">{escape(m["label"])}</option>' for m in meshes)
    out = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8"><title>scanmesh report</title>',
        f"<style>{STYLE}</style></head><body>",
        "<h1>scanmesh report</h1>",
        f'<p><select id="viewer-select">{options}</select> drag to orbit, wheel to zoom, double-click to reset</p>',
        '<canvas id="viewer" width="720" height="480"></canvas>',
        '<p id="viewer-status">the 3-D viewer needs JavaScript and WebGL</p>',
        f"<p>{escape(INTRO)}</p>",
        "<ul>" + "".join(f"<li><b>{escape(k)}</b>: {f'<code>{escape(v)}</code>' if k == 'command' else escape(v)}</li>"
                         for k, v in tables.environment_rows(env, warm)) + "</ul>",
        "<h2>Datasets</h2>", table(tables.summary_table(results)),
        "<h2>Times (Fig. 4)</h2>", table(tables.timing_table(results)),
    ]
    for fig in figures:
        out.append(f'<figure><img src="{escape(fig.name)}" alt="{escape(fig.title)}"><figcaption>{escape(fig.caption)}</figcaption></figure>')
    for r in results:
        out += [f'<h2 id="{escape(r.name)}">{escape(r.name)}</h2>', f"<p>{escape(r.title)}</p>"]
        if r.error:
            out.append(f'<p class="failed">failed: {escape(r.error)}</p>')
            continue
        out.append("<ul>" + "".join(f"<li>{escape(line)}</li>" for line in tables.dataset_lines(r)) + "</ul>")
        out.append(table(tables.reconstruction_table(r)))
        buttons = [
            f'<button data-mesh="{escape(_key(rec.viewer))}" data-src="{escape(rec.viewer)}">'
            f"3-D: {escape(rec.label)}</button>"
            for rec in r.reconstructions
            if rec.viewer
        ]
        if buttons:
            out.append("<p>" + "".join(buttons) + "</p>")
        pictures = [("original" if r.reference is not None else "input points", r.input_image)]
        pictures += [(rec.label, rec.image) for rec in r.reconstructions]
        out.append("<div>" + "".join(
            f'<figure><img src="{escape(path)}" alt="{escape(label)}"><figcaption>{escape(label)}</figcaption></figure>'
            for label, path in pictures if path) + "</div>")
    listing = json.dumps(meshes).replace("</", "<\\/")  # no "</script>" inside the script
    out.append(f"<script>window.scanmeshMeshes = {listing};</script>")
    out.append('<script src="viewer.js"></script>')
    out.append("</body></html>")
    return "\n".join(out) + "\n"
