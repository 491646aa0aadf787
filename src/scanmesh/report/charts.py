"""SVG bar charts for the report (Figs. 4-6 of the paper): grouped bars, one group per dataset.

Hand-written SVG so the report needs no plotting library. Values are drawn to scale on a
linear axis from zero (``log=True``: a base-10 axis, for times spanning decades); a
missing value (``None``) is marked "n/a" instead of a bar. Each group may carry a note
printed under its bars (e.g. the time ratio of two methods).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import escape

PALETTE = ("#2b6cb0", "#c05621", "#2f855a", "#6b46c1", "#b7791f", "#4a5568")


@dataclass(frozen=True)
class Series:
    """One bar per group: ``label`` for the legend and ``values`` (one per group, ``None`` = missing)."""

    label: str
    values: tuple[float | None, ...]


def _nice_step(span: float, ticks: int = 5) -> float:
    raw = span / ticks
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1, 2, 2.5, 5, 10) if m * power >= raw)


def format_value(value: float) -> str:
    """A short label for a bar: 3 significant digits, thousands separated."""
    if value == 0:
        return "0"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.3g}"


def bar_chart(
    title: str,
    groups: list[str],
    series: list[Series],
    *,
    unit: str = "",
    notes: list[str] | None = None,
    log: bool = False,
    width: int | None = None,
    height: int = 360,
) -> str:
    """An SVG document (text) of a grouped bar chart.

    ``groups``: category names along x (datasets); ``series``: the bars of each group,
    each with one value per group; ``unit``: the y axis label; ``notes``: one line per
    group printed under its name (``None`` or ``""`` for none). ``width``: pixels
    (default: wide enough for about 30 pixels per bar).
    """
    if any(len(s.values) != len(groups) for s in series):
        raise ValueError("every series needs one value per group")
    if width is None:
        width = max(760, 100 + len(groups) * (30 * len(series) + 40))
    notes = notes or [""] * len(groups)
    left, right, top, bottom = 70, 16, 44, 78
    plot_w, plot_h = width - left - right, height - top - bottom
    present = [v for s in series for v in s.values if v is not None and v > 0]
    if log:
        lo = math.floor(math.log10(min(present))) if present else 0
        hi = math.ceil(math.log10(max(present))) if present else 1
        hi = max(hi, lo + 1)
        ticks = [10.0**e for e in range(lo, hi + 1)]

        def y_of(v: float) -> float:
            return top + plot_h * (1 - (math.log10(v) - lo) / (hi - lo))

        base = top + plot_h
    else:
        top_value = max(present) if present else 1.0
        step = _nice_step(top_value)
        ticks = [step * i for i in range(math.ceil(top_value / step) + 1)]
        y_max = ticks[-1]

        def y_of(v: float) -> float:
            return top + plot_h * (1 - v / y_max)

        base = y_of(0.0)

    out = [
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
            'font-family="Helvetica, Arial, sans-serif" font-size="11">'
        ),
        f'<rect width="{width}" height="{height}" fill="#ffffff"/>',
        f'<text x="{width / 2:.1f}" y="18" text-anchor="middle" font-size="14" font-weight="bold">{escape(title)}</text>',
    ]
    for t in ticks:
        y = y_of(t) if (t > 0 or not log) else base
        out.append(f'<line x1="{left}" y1="{y:.1f}" x2="{left + plot_w}" y2="{y:.1f}" stroke="#e2e8f0"/>')
        out.append(f'<text x="{left - 6}" y="{y + 4:.1f}" text-anchor="end">{escape(format_value(t))}</text>')
    out.append(f'<line x1="{left}" y1="{top}" x2="{left}" y2="{base:.1f}" stroke="#4a5568"/>')
    out.append(f'<line x1="{left}" y1="{base:.1f}" x2="{left + plot_w}" y2="{base:.1f}" stroke="#4a5568"/>')
    if unit:
        out.append(f'<text transform="translate(16 {top + plot_h / 2:.1f}) rotate(-90)" text-anchor="middle">{escape(unit)}</text>')

    group_w = plot_w / max(len(groups), 1)
    bar_w = 0.8 * group_w / max(len(series), 1)
    for g, name in enumerate(groups):
        x0 = left + g * group_w + 0.1 * group_w
        for s, ser in enumerate(series):
            value = ser.values[g]
            x = x0 + s * bar_w
            colour = PALETTE[s % len(PALETTE)]
            if value is None or (log and value <= 0):
                out.append(f'<text x="{x + bar_w / 2:.1f}" y="{base - 4:.1f}" text-anchor="middle" fill="#718096" font-size="9">n/a</text>')
                continue
            y = y_of(value)
            out.append(
                f'<rect x="{x:.1f}" y="{y:.1f}" width="{max(bar_w - 2, 1):.1f}" height="{max(base - y, 0.5):.1f}" fill="{colour}">'
                f"<title>{escape(ser.label)}, {escape(name)}: {escape(format_value(value))} {escape(unit)}</title></rect>"
            )
            out.append(f'<text x="{x + bar_w / 2:.1f}" y="{y - 3:.1f}" text-anchor="middle" font-size="9">{escape(format_value(value))}</text>')
        cx = left + (g + 0.5) * group_w
        out.append(f'<text x="{cx:.1f}" y="{base + 15:.1f}" text-anchor="middle">{escape(name)}</text>')
        if notes[g]:
            out.append(f'<text x="{cx:.1f}" y="{base + 29:.1f}" text-anchor="middle" font-weight="bold" fill="#2d3748">{escape(notes[g])}</text>')

    x = left
    for s, ser in enumerate(series):
        out.append(f'<rect x="{x}" y="{height - 22}" width="12" height="12" fill="{PALETTE[s % len(PALETTE)]}"/>')
        out.append(f'<text x="{x + 16}" y="{height - 12}">{escape(ser.label)}</text>')
        x += 24 + 7 * len(ser.label)
    out.append("</svg>")
    return "\n".join(out) + "\n"
