"""The checker's report folder: index.html, one page per frame, PNG histograms and scores.json.

Everything is static, self-contained HTML with relative links (no server, no scripts, no external
assets), so the folder opens from the file system in any browser and can be zipped and shared.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from .scores import SCORES

__all__ = ["write_report"]

_BINARY = ("integrity", "schema", "finite", "bad_frame")  # 0/1 scores: counted in the table, no histogram

_CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:16px 24px;color:#222;background:#fafafa}
h1{font-size:22px;margin:4px 0 2px} h2{font-size:17px;margin:22px 0 8px;border-bottom:1px solid #ddd}
.sub{color:#666;font-size:13px;margin-bottom:10px}
table{border-collapse:collapse;font-size:12.5px;background:#fff}
th,td{border:1px solid #ddd;padding:3px 6px;text-align:left;vertical-align:middle}
th{background:#f0f0f0;position:sticky;top:0}
td.num{text-align:right;font-variant-numeric:tabular-nums}
td.bad{background:#f8d0d0;color:#900;font-weight:600} td.ok{background:#e4f3e4} td.na{color:#aaa}
.hist{display:flex;flex-wrap:wrap;gap:8px} .hist img{border:1px solid #ddd;background:#fff}
.pics figure{display:inline-block;margin:6px 10px 10px 0;vertical-align:top}
.pics img{max-width:100%;border:1px solid #ccc} figcaption{font-size:12px;color:#555}
.sw{display:inline-block;width:12px;height:12px;border:1px solid #888;margin-right:4px;vertical-align:-2px}
.flag{color:#900;font-weight:600} a{color:#1a5fb4}
"""


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{digits}f}"
    return html.escape(str(v))


def _cell(name: str, v) -> str:
    if v is None:
        return '<td class="na num">&ndash;</td>'
    cls = "bad" if v < SCORES[name].threshold else "ok"
    return f'<td class="{cls} num">{v:.2f}</td>'


def _page(title: str, body: str) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{_CSS}</style></head><body>\n{body}\n</body></html>\n")


def _used_scores(report) -> list[str]:
    seen = {k for f in report.frames for k, v in f.scores.items() if v is not None}
    return [k for k in SCORES if k in seen]


def write_report(report, *, title: str = "trumans-vision label check") -> Path:
    """Write ``report.out_dir``/{index.html, scores.json, plots/, frames/*.html}; returns index.html."""
    from trumans_vision.io import atomic_write_text

    from .plots import score_histogram
    from .results import frame_dict

    out = Path(report.out_dir)
    names = _used_scores(report)
    frames = report.worst()
    hist_names = [k for k in names if k not in _BINARY]
    summary = {}
    for k in names:
        vals = [f.scores[k] for f in report.frames if f.scores.get(k) is not None]
        summary[k] = {
            "title": SCORES[k].title, "measures": SCORES[k].measures, "threshold": SCORES[k].threshold,
            "evaluated": len(vals), "flagged": int(sum(v < SCORES[k].threshold for v in vals)),
            "min": float(np.min(vals)), "median": float(np.median(vals)),
        }
        if k in hist_names:
            score_histogram(out / "plots" / f"hist_{k}.png", vals, title=SCORES[k].title,
                            threshold=SCORES[k].threshold)
    payload = {"title": title, "num_frames": len(report.frames),
               "num_flagged": sum(1 for f in report.frames if f.flagged),
               "scores": summary, "frames": [frame_dict(f) for f in frames]}
    report.scores_json = atomic_write_text(out / "scores.json", json.dumps(payload, indent=1))

    # --- index.html
    n_flag = payload["num_flagged"]
    datasets = sorted({f.dataset for f in report.frames})
    parts = [f"<h1>{html.escape(title)}</h1>",
             f'<div class="sub">{len(frames)} frames checked ({html.escape(", ".join(datasets) or "-")}); '
             f'<span class="flag">{n_flag} flagged</span>; worst first. Scores are in [0, 1], 1 = consistent; '
             f'a cell is red below its threshold. <a href="scores.json">scores.json</a></div>',
             "<h2>Scores</h2><table><tr><th>score</th><th>what it measures</th><th>threshold</th>"
             "<th>frames</th><th>flagged</th><th>min</th><th>median</th></tr>"]
    for k in names:
        s = summary[k]
        parts.append(f'<tr><td><b>{html.escape(s["title"])}</b><br><code>{k}</code></td>'
                     f'<td>{html.escape(s["measures"])}</td><td class="num">{s["threshold"]:.2f}</td>'
                     f'<td class="num">{s["evaluated"]}</td>'
                     f'<td class="num{" bad" if s["flagged"] else ""}">{s["flagged"]}</td>'
                     f'<td class="num">{s["min"]:.3f}</td><td class="num">{s["median"]:.3f}</td></tr>')
    parts.append("</table><h2>Histograms</h2><div class=\"hist\">" if hist_names else "</table><div>")
    parts += [f'<img src="plots/hist_{k}.png" alt="histogram of {k}" width="270" height="171">' for k in hist_names]
    parts.append("</div><h2>Frames, worst first</h2>")
    head = "".join(f'<th title="{html.escape(SCORES[k].measures)}">{html.escape(SCORES[k].title)}</th>'
                   for k in names)
    parts.append(f'<table id="frames"><tr><th>#</th><th>thumbnail</th><th>frame</th>{head}<th>flagged</th></tr>')
    for rank, f in enumerate(frames, 1):
        link = f"frames/{f.key}.html"
        thumb = (f'<a href="{link}"><img src="{f.pictures["thumb"]}" width="120" alt="thumbnail"></a>'
                 if "thumb" in f.pictures else "")
        cells = "".join(_cell(k, f.scores.get(k)) for k in names)
        flagged = ", ".join(SCORES[k].title for k in f.flagged)
        parts.append(f'<tr class="frame-row" id="f{f.key}"><td class="num">{rank}</td><td>{thumb}</td>'
                     f'<td><a href="{link}">{html.escape(f.title)}</a></td>{cells}'
                     f'<td class="flag">{html.escape(flagged)}</td></tr>')
    parts.append("</table>")
    index = atomic_write_text(out / "index.html", _page(title, "\n".join(parts)))
    report.index_html = index

    # --- one page per frame
    for rank, f in enumerate(frames, 1):
        atomic_write_text(out / "frames" / f"{f.key}.html", _frame_page(f, rank, len(frames), frames))
    return index


_CAPTIONS = {
    "body": "Posed body: outline of the rendered silhouette (green), projected joints and bones (red/yellow), "
            "2D keypoints of the sample (magenta crosses)",
    "contact": "Contact-labelled vertices on the image (red: visible, orange: hidden) and on the body alone, "
               "front and back (red)",
    "contact_image": "Contact-labelled vertices on the image (red: visible, orange: hidden); the front and back "
                     "views are drawn for the worst frames only",
    "segmentation": "Segmentation boundaries, one colour per instance (legend below)",
    "depth": "Observed depth (turbo colour map, near = blue) and its residual against the rendered body depth "
             "(observed - rendered, +-10 cm: red = observed nearer, blue = farther, grey = no observed depth)",
    "video_alignment": "The video frame's edges (grey) with our scene and object edges drawn with the sample's "
                       "intrinsics (red) and with the best focal scale and shift (green; see the notes)",
}


def _frame_page(f, rank: int, n: int, frames) -> str:
    i = rank - 1
    nav = ['<a href="../index.html">&larr; index</a>']
    if i > 0:
        nav.append(f'<a href="{frames[i - 1].key}.html">previous (worse)</a>')
    if i + 1 < n:
        nav.append(f'<a href="{frames[i + 1].key}.html">next (better)</a>')
    parts = [" &middot; ".join(nav), f"<h1>{html.escape(f.title)}</h1>",
             f'<div class="sub">rank {rank} of {n} (worst first); key {f.key}</div>',
             "<table><tr><th>score</th><th>value</th><th>threshold</th><th>raw</th><th>what it measures</th></tr>"]
    for k, spec in SCORES.items():
        if k not in f.scores:
            continue
        unit = f" {spec.raw_unit}" if spec.raw_unit and f.raw.get(k) is not None else ""
        parts.append(f"<tr><td><b>{html.escape(spec.title)}</b></td>{_cell(k, f.scores[k])}"
                     f'<td class="num">{spec.threshold:.2f}</td><td class="num">{_fmt(f.raw.get(k))}{unit}</td>'
                     f"<td>{html.escape(spec.measures)}</td></tr>")
    parts.append("</table>")
    if f.notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in f.notes) + "</ul>")
    parts.append('<h2>Pictures</h2><div class="pics">')
    for name in ("body", "contact", "contact_image", "segmentation", "depth", "video_alignment"):
        if name == "contact_image" and "contact" in f.pictures:
            continue
        if name in f.pictures:
            src = "../" + f.pictures[name]
            parts.append(f'<figure><img src="{src}" alt="{name}"><figcaption>{_CAPTIONS[name]}</figcaption></figure>')
    parts.append("</div>")
    if f.instances:
        parts.append("<h2>Instances</h2><table><tr><th>id</th><th>name</th><th>class</th></tr>")
        for ins in f.instances:
            parts.append(f'<tr><td><span class="sw" style="background:{ins["colour"]}"></span>{ins["id"]}</td>'
                         f'<td>{html.escape(ins["name"])}</td><td>{html.escape(ins["class"])}</td></tr>')
        parts.append("</table>")
    return _page(f.title, "\n".join(parts))
