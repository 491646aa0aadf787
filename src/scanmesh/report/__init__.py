"""``scanmesh report``: the paper's evaluation regenerated from data (Figs. 2-6), and more.

:func:`build_report` measures each dataset (:mod:`.runner`), then writes into one folder:
``report.md`` and ``index.html`` (same tables and pictures; the page adds a WebGL viewer
that works offline), the SVG figures (``fig4-*.svg``, ``fig5-faces.svg``,
``fig6-vertices.svg``), renders under ``img/``, viewer meshes under ``mesh/``,
``viewer.js`` and ``results.json`` (every number, JSON, and the list of files written).
Every file is written atomically; rerun into the same folder, the report removes the files
its previous run listed and this one did not write (no other file is touched).

:func:`view_page` puts one mesh or cloud into the same viewer as one self-contained page
(``scanmesh view``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import ScanmeshError
from ..io.atomic import atomic_output
from .datasets import Dataset, default_data_root, file_dataset, select, shared_datasets
from .runner import DatasetResult, Settings, WarmUp, measure
from .view import ViewPage, view_page

__all__ = [
    "Dataset", "Report", "Settings", "ViewPage", "build_report", "default_data_root", "file_dataset", "select", "shared_datasets",
    "view_page",
]


@dataclass(frozen=True)
class Report:
    """What :func:`build_report` wrote: the folder, the per-dataset results and the environment."""

    folder: Path
    results: list[DatasetResult]
    environment: dict
    warm_up: dict

    @property
    def failed(self) -> list[DatasetResult]:
        return [r for r in self.results if r.error]


def _write_text(path: Path, text: str) -> None:
    with atomic_output(path) as handle:
        handle.write(text.encode("utf-8"))


def build_report(datasets: list[Dataset], out_dir: str | os.PathLike, settings: Settings | None = None, *, argv: list[str] | None = None) -> Report:
    """Measure ``datasets`` and write the report into ``out_dir`` (created if needed).

    ``settings``: how thoroughly to measure (default :class:`Settings()`, the full report);
    ``argv``: the command line to print in the report (default ``sys.argv[1:]``).
    A dataset that fails is reported as failed and the others go on.
    """
    from .environment import environment
    from .figures import figures
    from .html import page
    from .markdown import markdown
    from .meshdata import viewer_source

    settings = settings or Settings()
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise ScanmeshError("exists and is not a folder", path=str(folder), hint="choose another --out")
    folder.mkdir(parents=True, exist_ok=True)
    previous = _files_listed(folder / "results.json")
    env = environment(argv)
    warm = WarmUp()
    results = []
    for i, dataset in enumerate(datasets, start=1):
        results.append(measure(dataset, folder, settings, warm, index=f"[{i}/{len(datasets)}] "))
    figs = figures(results)
    for fig in figs:
        _write_text(folder / fig.name, fig.svg)
    _write_text(folder / "viewer.js", viewer_source())
    _write_text(folder / "report.md", markdown(results, figs, env, warm.seconds))
    _write_text(folder / "index.html", page(results, figs, env, warm.seconds))
    written = sorted({fig.name for fig in figs} | {"viewer.js", "report.md", "index.html", "results.json"} | _result_files(results))
    record = {"environment": env, "warm_up": warm.seconds, "datasets": [dataclasses.asdict(r) for r in results], "files": written}
    _write_text(folder / "results.json", json.dumps(record, indent=1, default=float) + "\n")
    _remove_stale(folder, previous - set(written))
    return Report(folder, results, env, warm.seconds)


def _result_files(results: list[DatasetResult]) -> set[str]:
    """The renders and viewer meshes the results point to (paths relative to the folder)."""
    names = {r.input_image for r in results}
    names |= {path for r in results for rec in r.reconstructions for path in (rec.image, rec.viewer)}
    return {name for name in names if name}


def _files_listed(record: Path) -> set[str]:
    """The files a previous report in this folder wrote (none if it left no readable list)."""
    try:
        files = json.loads(record.read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return set()
    return {name for name in files if isinstance(name, str)} if isinstance(files, list) else set()


def _remove_stale(folder: Path, names: set[str]) -> None:
    root = folder.resolve()
    for name in names:
        path = folder / name
        # never outside the folder, and never through a link (it would delete the target)
        if path.is_symlink() or not path.parent.resolve().is_relative_to(root):
            continue
        if path.is_file():
            path.unlink()
