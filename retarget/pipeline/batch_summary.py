"""The batch's record of its clips: each clip's status, the batch summary, and the files that show
it (``summary.json``, ``summary.csv``, ``index.html``), apart from running the clips
(:mod:`retarget.pipeline.batch`)."""

from __future__ import annotations

import csv
import html
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

from mocap.atomic import atomic_write_text

__all__ = ["SUMMARY_COLUMNS", "BatchSummary", "ClipStatus", "write_summary"]


@dataclass
class ClipStatus:
    name: str
    state: str  # "done", "suspect" (complete, figures over their thresholds), "failed", "skipped"
    seconds: float = 0.0
    error: str | None = None
    outputs: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    input_hash: str = ""
    recorded: bool = True  # False: its status.json could not be written (the parent tries again)


@dataclass
class BatchSummary:
    clips: list[ClipStatus]
    seconds: float
    write_errors: list[str] = field(default_factory=list)  # summary files that could not be written

    @property
    def failed(self) -> list[ClipStatus]:
        return [c for c in self.clips if c.state == "failed"]

    @property
    def suspect(self) -> list[ClipStatus]:
        """Complete clips with figures over their thresholds (now or when they were done: resumed ones)."""
        return [c for c in self.clips if c.state != "failed" and (c.metrics or {}).get("suspect")]

    @property
    def exit_code(self) -> int:
        """1 if a clip failed or the summary could not be written, else 3 if a clip is suspect, else 0."""
        if self.failed or self.write_errors:
            return 1
        return 3 if self.suspect else 0


# --- summary ---------------------------------------------------------------------------------------
SUMMARY_COLUMNS = ("name", "state", "seconds", "marker_rms_mm", "foot_skating_mm", "keys_ratio", "suspect", "error")


def _row(c: ClipStatus) -> dict:
    m = c.metrics or {}
    return {"name": c.name, "state": c.state, "seconds": round(float(c.seconds), 3),
            "marker_rms_mm": m.get("marker_rms_mm"), "foot_skating_mm": m.get("foot_skating_mm"),
            "keys_ratio": m.get("keys_ratio"), "suspect": "; ".join(m.get("suspect") or []), "error": c.error or ""}


def write_summary(summary: BatchSummary, out_dir: Path) -> None:
    rows = [_row(c) for c in summary.clips]
    data = {"clips": rows, "seconds": summary.seconds, "total": len(rows),
            "done": sum(r["state"] in ("done", "suspect", "skipped") for r in rows),
            "suspect": len(summary.suspect), "failed": sum(r["state"] == "failed" for r in rows)}
    atomic_write_text(out_dir / "summary.json", json.dumps(data, indent=1, default=float))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(out_dir / "summary.csv", buf.getvalue())
    atomic_write_text(out_dir / "index.html", _index_html(summary, out_dir))


def _index_html(summary: BatchSummary, out_dir: Path) -> str:
    cells = []
    for c in summary.clips:
        thumb = c.outputs.get("thumbnail")
        img = (f'<img src="{html.escape(c.name)}/{html.escape(thumb)}" width="240">' if thumb else "")
        r = _row(c)
        colour = "#fdd" if c.state == "failed" else "#ffe3b0" if r["suspect"] else \
            {"done": "#dfd", "skipped": "#eef"}.get(c.state, "#fff")
        links = " ".join(f'<a href="{html.escape(c.name)}/{html.escape(v)}">{html.escape(k)}</a>'
                         for k, v in sorted(c.outputs.items()) if k != "thumbnail")
        cells.append(
            f'<tr style="background:{colour}"><td>{img}</td><td><b>{html.escape(c.name)}</b><br>{c.state}'
            f'</td><td>{r["marker_rms_mm"] if r["marker_rms_mm"] is not None else ""}</td>'
            f'<td>{r["foot_skating_mm"] if r["foot_skating_mm"] is not None else ""}</td>'
            f'<td>{r["keys_ratio"] if r["keys_ratio"] is not None else ""}</td><td>{r["seconds"]}</td>'
            f'<td>{links}</td><td>{html.escape(c.error or r["suspect"])}</td></tr>')
    return ("<!doctype html><meta charset=utf-8><title>Batch summary</title>"
            "<style>body{font-family:sans-serif}td,th{padding:4px 8px;vertical-align:top}</style>"
            f"<h1>Batch summary</h1><p>{len(summary.clips)} clips, {len(summary.suspect)} suspect "
            f"(figures over their thresholds), {len(summary.failed)} failed, "
            f"{summary.seconds:.1f} s</p><table><tr><th></th><th>clip</th><th>marker RMS (mm)</th>"
            "<th>foot skating (mm)</th><th>keys ratio</th><th>seconds</th><th>outputs</th><th>error, or why suspect</th></tr>"
            + "".join(cells) + "</table>")
