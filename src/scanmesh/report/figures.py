"""The report's figures (SVG), from the measured results: times as Fig. 4, faces and vertices as Figs. 5-6."""

from __future__ import annotations

from dataclasses import dataclass

from .charts import Series, bar_chart
from .runner import LABELS, DatasetResult
from .tables import ratio


@dataclass(frozen=True)
class Figure:
    """``name``: file name (``fig4-triangulation.svg``); ``title``; ``caption``; ``svg``: the document text."""

    name: str
    title: str
    caption: str
    svg: str


def _time(value) -> float | None:
    return value if isinstance(value, (int, float)) else None


def _short_ratio(ours, peer) -> str:
    text = ratio(ours, peer)
    return "" if text == "n/a" else text


def figures(results: list[DatasetResult]) -> list[Figure]:
    """The five figures over the datasets that did not fail (none when all failed)."""
    ok = [r for r in results if not r.error]
    if not ok:
        return []
    names = [r.name for r in ok]
    out = []
    for kind, title in (("triangulation", "2-D Delaunay triangulation"), ("hull", "2-D convex hull")):
        ours = [_time(r.timings.get(kind, {}).get("scanmesh")) for r in ok]
        qhull = [_time(r.timings.get(kind, {}).get("qhull")) for r in ok]
        notes = [_short_ratio(a, b) for a, b in zip(ours, qhull)]
        out.append(Figure(
            f"fig4-{kind}.svg", f"Fig. 4: {title} time, scanmesh against Qhull",
            f"{title} of the same projected 2-D points: scanmesh (exact predicates) and scipy's Qhull, median of interleaved runs; "
            "under each dataset, how much faster scanmesh is.",
            bar_chart(f"{title}: time (lower is better)", names, [Series("scanmesh", tuple(ours)), Series("Qhull (scipy)", tuple(qhull))],
                      unit="seconds", notes=notes),
        ))
    keys = list(LABELS)

    def per_method(attr: str) -> list[Series]:
        series = []
        for key in keys:
            values = []
            for r in ok:
                rec = next((x for x in r.reconstructions if x.key == key), None)
                values.append(None if rec is None or rec.error else getattr(rec, attr))
            if any(v is not None for v in values) or key in ("scanmesh", "delaunay"):
                series.append(Series(LABELS[key], tuple(values)))
        return series

    pipeline = per_method("seconds")
    out.append(Figure(
        "fig4-pipeline.svg", "Fig. 4 (whole pipeline): reconstruction time",
        "Wall time of each whole reconstruction, points in, mesh out (logarithmic axis); under each dataset, "
        "scanmesh against the generic Delaunay pipeline.",
        bar_chart("Whole reconstruction: time (lower is better)", names, pipeline, unit="seconds", log=True,
                  notes=[_short_ratio(a, b) for a, b in zip(pipeline[0].values, pipeline[1].values)]),
    ))
    for attr, fig, what in (("faces", "Fig. 5", "faces"), ("vertices", "Fig. 6", "vertices")):
        original = Series("original mesh", tuple(None if r.reference is None else r.reference[attr] for r in ok))
        out.append(Figure(
            f"{fig.lower().replace('. ', '')}-{what}.svg", f"{fig}: {what} against the original",
            f"Number of {what} of each reconstruction and of the original mesh (n/a: no original mesh, or not available).",
            bar_chart(f"{what.capitalize()} of each reconstruction", names, [original, *per_method(attr)], unit=what),
        ))
    return out
