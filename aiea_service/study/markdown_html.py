"""A small Markdown to HTML renderer for exactly the subset :mod:`.report` writes.

Blocks: ATX headings (``#`` to ``######``), paragraphs, bullet (``-``, ``*``, ``+``) and numbered
lists, pipe tables with a header separator row (``|---|---|``, ``:`` for alignment), fenced code and
``---`` rules. Inline: ```code```, ``**bold**``, ``*italic*``, images ``![alt](file.png)``, links
``[text](url)`` and backslash escapes. Anything else is text: every character of the input reaches
the page HTML-escaped (raw HTML in the Markdown shows as text, it is never passed through), and a
link or image whose address has a scheme other than http(s) (mailto for links) stays text.

:func:`render_html` gives the body fragment, :func:`html_page` a self-contained page (inline CSS,
no script, no external resource beyond the relative image files).
"""

from __future__ import annotations

import re
from html import escape

__all__ = ["html_page", "render_html", "render_inline"]

_HEADING = re.compile(r"^(#{1,6})[ \t]+(.*?)(?:[ \t]+#+)?[ \t]*$")
_BULLET = re.compile(r"^[ ]{0,3}[-*+][ \t]+(.*)$")
_NUMBERED = re.compile(r"^[ ]{0,3}\d{1,9}[.)][ \t]+(.*)$")
_FENCE = re.compile(r"^[ ]{0,3}(```+|~~~+)(.*)$")
_RULE = re.compile(r"^[ ]{0,3}([-*_])(?:[ \t]*\1){2,}[ \t]*$")
_SEPARATOR_CELL = re.compile(r"^:?-+:?$")

# One pass, leftmost match first; at one position the first alternative wins (code before bold before italic).
_INLINE = re.compile(
    r"(?P<code>(?P<ticks>`+)(?P<code_body>.+?)(?<!`)(?P=ticks)(?!`))"
    r"|(?P<img>!\[(?P<img_alt>[^\]]*)\]\((?P<img_src>[^()\s]+)(?:[ \t]+\"(?P<img_title>[^\"]*)\")?\))"
    r"|(?P<link>\[(?P<link_text>[^\]]+)\]\((?P<link_href>[^()\s]+)(?:[ \t]+\"(?P<link_title>[^\"]*)\")?\))"
    r"|(?P<bold>\*\*(?=[^\s*])(?P<bold_body>.+?)(?<=[^\s*])\*\*)"
    r"|(?P<em>(?<![\w*])\*(?=[^\s*])(?P<em_body>[^*]+?)(?<=[^\s*])\*(?![\w*]))"
    r"|(?P<esc>\\(?P<esc_char>[!-/:-@\[-`{-~]))",
    re.DOTALL,
)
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


# --------------------------------------------------------------------------- inline


def _safe_url(url: str, *, image: bool) -> str | None:
    """The address if it is relative or uses an allowed scheme, else None (then the construct stays text)."""
    m = _SCHEME.match(url)
    if m is None:
        return url
    allowed = ("http", "https") if image else ("http", "https", "mailto")
    return url if m.group(1).lower() in allowed else None


def _attr(value: str) -> str:
    return escape(value, quote=True)


def render_inline(text: str) -> str:
    """Inline Markdown of one block's text as HTML (every text character escaped)."""
    out: list[str] = []
    pos = 0
    for m in _INLINE.finditer(text):
        out.append(escape(text[pos:m.start()], quote=False))
        pos = m.end()
        kind = m.lastgroup  # the outer group of the alternative that matched (it closes last)
        if kind == "code":
            body = m.group("code_body")
            if body.strip() and body.startswith(" ") and body.endswith(" "):
                body = body[1:-1]
            out.append(f"<code>{escape(body, quote=False)}</code>")
        elif kind == "img":
            src = _safe_url(m.group("img_src"), image=True)
            if src is None:
                out.append(escape(m.group(0), quote=False))
                continue
            title = m.group("img_title")
            out.append(f'<img src="{_attr(src)}" alt="{_attr(m.group("img_alt"))}"'
                       + (f' title="{_attr(title)}"' if title else "") + ">")
        elif kind == "link":
            href = _safe_url(m.group("link_href"), image=False)
            if href is None:
                out.append(escape(m.group(0), quote=False))
                continue
            title = m.group("link_title")
            out.append(f'<a href="{_attr(href)}"' + (f' title="{_attr(title)}"' if title else "")
                       + f">{render_inline(m.group('link_text'))}</a>")
        elif kind == "bold":
            out.append(f"<strong>{render_inline(m.group('bold_body'))}</strong>")
        elif kind == "em":
            out.append(f"<em>{render_inline(m.group('em_body'))}</em>")
        else:
            out.append(escape(m.group("esc_char"), quote=False))
    out.append(escape(text[pos:], quote=False))
    return "".join(out)


# --------------------------------------------------------------------------- blocks


def _split_row(line: str) -> list[str]:
    """A table row's cells: pipes split unless backslash-escaped (GFM), outer pipes optional."""
    s = line.strip()
    if s.startswith("|"):
        s = s[1:]
    if s.endswith("|") and not s.endswith("\\|"):
        s = s[:-1]
    cells = re.split(r"(?<!\\)\|", s)
    return [c.strip().replace("\\|", "|") for c in cells]


def _separator(line: str, n: int) -> list[str] | None:
    """Alignments of a header separator row with ``n`` cells, or None if ``line`` is not one."""
    if "-" not in line or "|" not in line:
        return None
    cells = _split_row(line)
    if len(cells) != n or not all(_SEPARATOR_CELL.match(c) for c in cells):
        return None
    return ["center" if c.startswith(":") and c.endswith(":") else "right" if c.endswith(":")
            else "left" if c.startswith(":") else "" for c in cells]


def _is_table_start(lines: list[str], i: int) -> bool:
    if "|" not in lines[i] or i + 1 >= len(lines):
        return False
    return _separator(lines[i + 1], len(_split_row(lines[i]))) is not None


def _table(lines: list[str], i: int) -> tuple[str, int]:
    header = _split_row(lines[i])
    aligns = _separator(lines[i + 1], len(header)) or [""] * len(header)
    i += 2
    rows = []
    while i < len(lines) and lines[i].strip() and "|" in lines[i]:
        cells = _split_row(lines[i])
        rows.append((cells + [""] * len(header))[: len(header)])  # GFM: pad short rows, drop extra cells
        i += 1

    def cell(tag: str, text: str, align: str) -> str:
        style = f' style="text-align:{align}"' if align else ""
        return f"<{tag}{style}>{render_inline(text)}</{tag}>"

    out = ['<div class="table-wrap"><table>', "<thead><tr>"
           + "".join(cell("th", c, a) for c, a in zip(header, aligns)) + "</tr></thead>"]
    if rows:
        out.append("<tbody>")
        out += ["<tr>" + "".join(cell("td", c, a) for c, a in zip(r, aligns)) + "</tr>" for r in rows]
        out.append("</tbody>")
    out.append("</table></div>")
    return "\n".join(out), i


def _list(lines: list[str], i: int, pattern: re.Pattern[str], tag: str) -> tuple[str, int]:
    items: list[list[str]] = []
    while i < len(lines):
        line = lines[i]
        m = pattern.match(line)
        if m:
            items.append([m.group(1)])
        elif line.strip() and line[:1] in (" ", "\t") and items and not _starts_block(lines, i):
            items[-1].append(line.strip())  # a lazy continuation line of the item
        else:
            break
        i += 1
    body = "\n".join(f"<li>{render_inline(chr(10).join(it).strip())}</li>" for it in items)
    return f"<{tag}>\n{body}\n</{tag}>", i


def _starts_block(lines: list[str], i: int) -> bool:
    line = lines[i]
    return bool(_HEADING.match(line) or _BULLET.match(line) or _NUMBERED.match(line) or _FENCE.match(line)
                or _RULE.match(line) or _is_table_start(lines, i))


def _slug(text: str, used: set[str]) -> str:
    base = re.sub(r"[^\w]+", "-", re.sub(r"[`*\\]", "", text).lower(), flags=re.UNICODE).strip("-") or "section"
    slug, k = base, 2
    while slug in used:
        slug, k = f"{base}-{k}", k + 1
    used.add(slug)
    return slug


def render_html(markdown: str) -> str:
    """The HTML body fragment for ``markdown``."""
    lines = markdown.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    out: list[str] = []
    used: set[str] = set()
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        if m := _HEADING.match(line):
            n = len(m.group(1))
            out.append(f'<h{n} id="{_attr(_slug(m.group(2), used))}">{render_inline(m.group(2))}</h{n}>')
            i += 1
        elif m := _FENCE.match(line):
            fence, code = m.group(1), []
            i += 1
            while i < len(lines) and not lines[i].strip().startswith(fence):
                code.append(lines[i])
                i += 1
            i += 1  # the closing fence (or the end)
            out.append(f"<pre><code>{escape(chr(10).join(code), quote=False)}</code></pre>")
        elif _RULE.match(line):
            out.append("<hr>")
            i += 1
        elif _is_table_start(lines, i):
            html, i = _table(lines, i)
            out.append(html)
        elif _BULLET.match(line):
            html, i = _list(lines, i, _BULLET, "ul")
            out.append(html)
        elif _NUMBERED.match(line):
            html, i = _list(lines, i, _NUMBERED, "ol")
            out.append(html)
        else:  # a paragraph: everything up to a blank line or the start of another block
            para = [line.strip()]
            i += 1
            while i < len(lines) and lines[i].strip() and not _starts_block(lines, i):
                para.append(lines[i].strip())
                i += 1
            text = "\n".join(para)
            only_images = re.fullmatch(r"(?:!\[[^\]]*\]\([^()\s]+\)\s*)+", text) is not None
            out.append(("<p class=\"figure\">" if only_images else "<p>") + render_inline(text) + "</p>")
    return "\n".join(out) + "\n"


def _title(markdown: str) -> str:
    for line in markdown.splitlines():
        m = _HEADING.match(line)
        if m and len(m.group(1)) == 1:
            return re.sub(r"\\(.)", r"\1", re.sub(r"[`*]", "", m.group(2))).strip()
    return "Report"


def html_page(markdown: str, title: str | None = None) -> str:
    """A complete, self-contained HTML page (inline CSS, no script) rendering ``markdown``."""
    title = _title(markdown) if title is None else title
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{escape(title, quote=False)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n"
            f"{render_html(markdown)}</main>\n</body>\n</html>\n")
