"""The report's Markdown as HTML: markdown-it-py, CommonMark plus GFM tables, with raw HTML off.

Raw HTML in the Markdown shows as text (markdown-it's ``html`` option off, so every character
reaches the page escaped); a link or image address is kept only when it is relative or uses
http(s) or mailto: ``javascript:``, ``vbscript:``, ``data:``, ``file:`` and any other scheme leave
the construct as text. Touches for the page: headings get ids (anchors, ``-2`` ... for repeats),
a paragraph of images only gets ``class="figure"``, and a table (wrapped to scroll sideways) has
one line per row.

:func:`render_html` gives the body fragment, :func:`html_page` a self-contained page (inline CSS,
no script, no external resource beyond the relative image files).
"""

from __future__ import annotations

import re
from html import escape

from markdown_it import MarkdownIt
from markdown_it.rules_core import StateCore
from markdown_it.token import Token

__all__ = ["SAFE_SCHEMES", "html_page", "render_html"]

SAFE_SCHEMES = ("http", "https", "mailto")
_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*):")

CSS = """
:root { color-scheme: light; }
body { margin: 0; background: #f8fafc; color: #0f172a;
  font: 15px/1.55 system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif; }
main { max-width: 1100px; margin: 0 auto; padding: 24px 32px 64px; background: #fff; min-height: 100vh;
  box-sizing: border-box; box-shadow: 0 0 0 1px #e2e8f0; }
h1, h2, h3, h4, h5, h6 { line-height: 1.25; margin: 1.6em 0 0.6em; }
h1 { font-size: 1.8em; margin-top: 0.4em; }
h2 { font-size: 1.35em; padding-bottom: 0.25em; border-bottom: 1px solid #e2e8f0; }
h3 { font-size: 1.12em; }
p, ul, ol { margin: 0.6em 0; }
li { margin: 0.25em 0; }
code { font: 0.9em/1.4 ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; background: #f1f5f9;
  padding: 0.1em 0.3em; border-radius: 4px; }
pre { background: #f1f5f9; padding: 12px; border-radius: 6px; overflow-x: auto; }
pre code { background: none; padding: 0; }
.table-wrap { overflow-x: auto; margin: 0.8em 0; }
table { border-collapse: collapse; font-size: 0.92em; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #cbd5e1; padding: 4px 10px; vertical-align: top; }
th { background: #f1f5f9; text-align: left; }
tbody tr:nth-child(even) { background: #f8fafc; }
img { max-width: 100%; height: auto; }
p.figure { margin: 1em 0; }
a { color: #1d4ed8; }
hr { border: 0; border-top: 1px solid #e2e8f0; margin: 1.5em 0; }
@media print { main { box-shadow: none; max-width: none; } body { background: #fff; } }
"""


class _ReportMarkdown(MarkdownIt):
    """CommonMark + tables, no raw HTML, links and images only to relative or :data:`SAFE_SCHEMES` addresses."""

    def __init__(self) -> None:
        super().__init__("commonmark", {"html": False, "xhtmlOut": False})
        self.enable("table")
        self.core.ruler.push("report_page", _page_touches)
        self.add_render_rule("table_open", lambda *_: '<div class="table-wrap"><table>\n')
        self.add_render_rule("table_close", lambda *_: "</table></div>\n")

    def validateLink(self, url: str) -> bool:  # noqa: N802 - markdown-it's hook for every link, image, reference
        # the address arrives normalised: entities decoded, spaces and controls %-encoded
        m = _SCHEME.match(url.strip())
        return m is None or m.group(1).lower() in SAFE_SCHEMES


def _text(inline: Token) -> str:
    """The visible text of an inline token (code spans included, markup left out)."""
    return "".join(c.content for c in inline.children or [] if c.type in ("text", "code_inline"))


def _slug(text: str, used: set[str]) -> str:
    base = re.sub(r"[^\w]+", "-", text.lower(), flags=re.UNICODE).strip("-") or "section"
    slug, k = base, 2
    while slug in used:
        slug, k = f"{base}-{k}", k + 1
    used.add(slug)
    return slug


def _only_images(inline: Token) -> bool:
    parts = [c for c in inline.children or [] if c.type != "softbreak" and (c.type != "text" or c.content.strip())]
    return bool(parts) and all(c.type == "image" for c in parts)


_ROW_INSIDE = {"thead_open", "tr_open", "th_open", "th_close", "td_open", "td_close"}  # no line break after


def _page_touches(state: StateCore) -> None:
    used: set[str] = set()
    for tok, nxt in zip(state.tokens, [*state.tokens[1:], None]):
        if tok.type == "heading_open":
            tok.attrSet("id", _slug(_text(nxt), used))
        elif tok.type == "paragraph_open" and _only_images(nxt):
            tok.attrSet("class", "figure")
        elif tok.type in _ROW_INSIDE:
            tok.block = False


_MD = _ReportMarkdown()


def render_html(markdown: str) -> str:
    """The HTML body fragment for ``markdown``."""
    return _MD.render(markdown)


def _title(markdown: str) -> str:
    tokens = _MD.parse(markdown)
    for tok, inline in zip(tokens, tokens[1:]):
        if tok.type == "heading_open" and tok.tag == "h1":
            return _text(inline).strip()
    return "Report"


def html_page(markdown: str, title: str | None = None) -> str:
    """A complete, self-contained HTML page (inline CSS, no script) rendering ``markdown``."""
    title = _title(markdown) if title is None else title
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{escape(title, quote=False)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n"
            f"{render_html(markdown)}</main>\n</body>\n</html>\n")
