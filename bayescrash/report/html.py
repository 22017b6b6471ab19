"""A tiny report document model rendered to self-contained HTML and to Markdown.

A :class:`Document` is a title and a list of blocks; :func:`render_html` embeds figures,
:func:`render_markdown` links them. See docs/extending.md#a-report-section.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Document", "render_html", "render_markdown", "write_document"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1100px;
margin:1.5em auto;padding:0 1em;color:#1a1a1a;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:1.6em}table{border-collapse:collapse;margin:.6em 0;font-size:.88em}
th,td{border:1px solid #ccc;padding:.25em .55em;text-align:right}th{background:#f2f2f2}
td:first-child,th:first-child{text-align:left}.warn{background:#fff0f0;border:2px solid #c00;
padding:.6em 1em;font-weight:600;color:#900}.note{background:#f5f8ff;border-left:4px solid #36c;
padding:.4em .9em}figure{margin:1em 0}figcaption{font-size:.9em;color:#444}
img{max-width:100%;height:auto}
"""


@dataclass
class Document:
    """A report: ``blocks`` are ``(kind, payload)`` pairs.

    Kinds: ``"h2"``/``"h3"`` (text), ``"p"`` (text), ``"note"`` (text),
    ``"warn"`` (text, shown prominently), ``"table"`` ((header, rows, caption)),
    ``"figure"`` ((png path, caption)), ``"pre"`` (preformatted text).
    """

    title: str
    blocks: list[tuple[str, object]] = field(default_factory=list)

    def add(self, kind: str, payload: object) -> Document:
        """Append a block; returns self for chaining."""
        if kind not in ("h2", "h3", "p", "note", "warn", "table", "figure", "pre"):
            raise ValueError(f"unknown block kind {kind!r}")
        self.blocks.append((kind, payload))
        return self

    def table(self, header: Sequence[str], rows: Sequence[Sequence[object]], caption: str = ""):
        """Append a table (cells formatted with :func:`fmt`)."""
        return self.add("table", (list(header), [list(r) for r in rows], caption))


def fmt(value: object) -> str:
    """A table cell: floats to 4 significant digits (NaN as an en dash)."""
    if isinstance(value, bool) or value is None:
        return "–" if value is None else str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:
            return "–"
        return f"{value:.4g}" if abs(value) < 1e6 else f"{value:.4e}"
    return str(value)


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _html_block(kind: str, payload: object) -> str:
    esc = html.escape
    if kind in ("h2", "h3"):
        return f"<{kind}>{esc(str(payload))}</{kind}>"
    if kind == "p":
        return f"<p>{esc(str(payload))}</p>"
    if kind in ("note", "warn"):
        return f'<div class="{kind}">{esc(str(payload))}</div>'
    if kind == "pre":
        return f"<pre>{esc(str(payload))}</pre>"
    if kind == "table":
        header, rows, caption = payload
        head = "".join(f"<th>{esc(str(h))}</th>" for h in header)
        body = "".join(
            "<tr>" + "".join(f"<td>{esc(fmt(c))}</td>" for c in r) + "</tr>" for r in rows
        )
        cap = f"<caption>{esc(caption)}</caption>" if caption else ""
        return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    path, caption = payload
    return (
        f'<figure><img src="{_data_uri(Path(path))}" alt="{esc(caption)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def render_html(doc: Document) -> str:
    """Self-contained HTML (inline CSS, figures as base64 data URIs)."""
    body = "\n".join(_html_block(k, p) for k, p in doc.blocks)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(doc.title)}</title><style>{_CSS}</style></head>\n"
        f"<body><h1>{html.escape(doc.title)}</h1>\n{body}\n</body></html>\n"
    )


def _md_cell(value: object) -> str:
    return fmt(value).replace("|", "\\|")


def _md_block(kind: str, payload: object, base: Path) -> str:
    if kind == "h2":
        return f"## {payload}"
    if kind == "h3":
        return f"### {payload}"
    if kind == "p":
        return str(payload)
    if kind == "note":
        return f"> {payload}"
    if kind == "warn":
        return f"> **WARNING: {payload}**"
    if kind == "pre":
        return f"```\n{payload}\n```"
    if kind == "table":
        header, rows, caption = payload
        lines = [f"*{caption}*", ""] if caption else []
        lines.append("| " + " | ".join(map(str, header)) + " |")
        lines.append("|" + "|".join("---" for _ in header) + "|")
        lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
        return "\n".join(lines)
    path, caption = payload
    try:
        rel = Path(path).resolve().relative_to(base.resolve())
    except ValueError:
        rel = Path(path)
    return f"![{caption}]({rel.as_posix()})\n\n*{caption}*"


def render_markdown(doc: Document, base: Path) -> str:
    """Markdown with figures linked relative to ``base`` (the report folder)."""
    parts = [f"# {doc.title}"] + [_md_block(k, p, base) for k, p in doc.blocks]
    return "\n\n".join(parts) + "\n"


def write_document(doc: Document, out_dir: Path) -> dict[str, Path]:
    """Write ``report.html`` and ``report.md`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"html": out_dir / "report.html", "markdown": out_dir / "report.md"}
    paths["html"].write_text(render_html(doc), encoding="utf-8")
    paths["markdown"].write_text(render_markdown(doc, out_dir), encoding="utf-8")
    return paths


def setup_warning(setup: dict | None) -> str | None:
    """The report's warning for a test setup the models do not describe, or None."""
    if not setup or not setup["findings"]:
        return None
    return (
        "The recording's header describes a test the models are not built for: "
        + "; ".join(f.split(": ", 1)[-1] for f in setup["findings"])
        + ". Read every figure below with that in mind."
    )
