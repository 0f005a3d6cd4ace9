"""Write a run report: ``index.html`` (one self-contained page), ``summary.md`` and the PNGs.

The HTML page embeds its images as base64 ``data:`` URIs and its style inline: it loads nothing
from anywhere, so it can be mailed or attached to a CI run as one file.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from par4_driver.model.config import RobotConfig, default_config_path, load_robot_config

from .data import RunData
from .figures import Plot, make_plots
from .summary import RunSummary, summarize, summary_rows

__all__ = ["render_html", "render_markdown", "write_report"]

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 1em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
figure { margin: 0 0 2em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
.nodata { color: #a00; font-style: italic; }
"""


def render_html(summary: RunSummary, plots: list[Plot]) -> str:
    """Return the report page: summary table, notes, then each figure under its ``<h2>``."""
    e = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>par4 run report: {e(Path(summary.bag).name)}</title>",
        f"<style>{_STYLE}</style>",
        "</head>",
        "<body>",
        "<h1>par4 run report</h1>",
        f"<p>Bag <code>{e(summary.bag)}</code>.</p>",
        '<h2 id="summary">Summary</h2>',
        '<table id="summary-table">',
        "<tr><th>quantity</th><th>value</th></tr>",
    ]
    out += [f"<tr><td>{e(k)}</td><td>{e(v)}</td></tr>" for k, v in summary_rows(summary)]
    out.append("</table>")
    if summary.notes:
        out.append('<ul class="notes">')
        out += [f'<li class="nodata">{e(n)}</li>' for n in summary.notes]
        out.append("</ul>")
    for k, p in enumerate(plots, 1):
        out.append(f'<section id="{e(p.key)}">')
        out.append(f"<h2>Figure {k}: {e(p.title)}</h2>")
        if p.png is None:
            out.append(f'<p class="nodata">{e(p.note)}</p>')
        else:
            data = base64.b64encode(p.png).decode("ascii")
            out += [
                "<figure>",
                f'<img src="data:image/png;base64,{data}" alt="{e(p.title)}">',
                f"<figcaption>Figure {k}: {e(p.title)}. {e(p.caption)}</figcaption>",
                "</figure>",
            ]
        out.append("</section>")
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def render_markdown(summary: RunSummary, plots: list[Plot]) -> str:
    """Return the Markdown summary: a table, the notes and links to the PNGs."""
    out = [
        "# par4 run report",
        "",
        f"Bag `{summary.bag}`.",
        "",
        "| quantity | value |",
        "|---|---|",
    ]
    out += [f"| {_md(k)} | {_md(v)} |" for k, v in summary_rows(summary)]
    out.append("")
    out += [f"- note: {n}" for n in summary.notes]
    out += ["", "## Figures", ""]
    for k, p in enumerate(plots, 1):
        if p.png is None:
            out.append(f"- Figure {k}: {p.title}: {p.note}")
        else:
            out.append(f"- [Figure {k}: {p.title}]({p.filename}): {p.caption}")
    out.append("")
    return "\n".join(out)


def write_report(
    run: RunData, out_dir: str | Path, *, config: RobotConfig | None = None
) -> RunSummary:
    """Write ``index.html``, ``summary.md`` and one PNG per figure with data into ``out_dir``.

    Args:
        run: the run, from ``load_run``.
        out_dir: the report directory (created if needed; a figure without data removes a PNG
            of that name left by an earlier report).
        config: the robot configuration for the drive limits (default: ``config/par4.yaml``).

    Returns:
        The run's summary.
    """
    cfg = config if config is not None else load_robot_config(default_config_path())
    summary = summarize(run, cfg)
    plots = make_plots(run, summary)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for p in plots:
        target = out / p.filename
        if p.png is None:
            target.unlink(missing_ok=True)
        else:
            target.write_bytes(p.png)
    (out / "index.html").write_text(render_html(summary, plots), encoding="utf-8")
    (out / "summary.md").write_text(render_markdown(summary, plots), encoding="utf-8")
    return summary
