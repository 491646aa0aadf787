"""``report.md``: the report as GitHub-flavoured Markdown (tables, figures and renders by relative path)."""

from __future__ import annotations

from . import tables
from .figures import Figure
from .runner import DatasetResult

INTRO = (
    "Regenerated from data by scanmesh report. Reconstructions: scanmesh (range for single scans, "
    "terrain and depth frames; surface for closed objects), the paper's generic Delaunay baseline "
    "(scipy's Qhull on the points projected to 2-D, lifted back; it fills the convex hull of the projection) "
    "and Open3D's ball pivoting and Poisson when Open3D imports. Distances are to the original mesh; "
    "values marked * are from the input points to the mesh (no original mesh). n/a: not available "
    "(the row's notes say why)."
)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table(t: tables.Table) -> str:
    """A Markdown pipe table."""
    header, rows = t
    lines = ["| " + " | ".join(map(_cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(_cell, row)) + " |" for row in rows]
    return "\n".join(lines)


def markdown(results: list[DatasetResult], figures: list[Figure], env: dict, warm: dict) -> str:
    """The whole ``report.md`` text."""
    out = ["# scanmesh report", "", INTRO, ""]
    out += [f"- **{k}**: `{v}`" if k == "command" else f"- **{k}**: {v}" for k, v in tables.environment_rows(env, warm)]
    out += ["", "## Datasets", "", table(tables.summary_table(results)), ""]
    out += ["## Times (Fig. 4)", "", table(tables.timing_table(results)), ""]
    for fig in figures:
        out += [f"### {fig.title}", "", f"![{fig.title}]({fig.name})", "", fig.caption, ""]
    for r in results:
        out += [f"## {r.name}", "", r.title, ""]
        if r.error:
            out += [f"**failed**: {r.error}", ""]
            continue
        out += [f"- {line}" for line in tables.dataset_lines(r)] + [""]
        out += [table(tables.reconstruction_table(r)), ""]
        pictures = [("original" if r.reference is not None else "input points", r.input_image)]
        pictures += [(rec.label, rec.image) for rec in r.reconstructions]
        shown = [(label, path) for label, path in pictures if path]
        if shown:
            out += ["| " + " | ".join(label for label, _ in shown) + " |", "|" + "---|" * len(shown)]
            out += ["| " + " | ".join(f"![{label}]({path})" for label, path in shown) + " |", ""]
    return "\n".join(out) + "\n"
