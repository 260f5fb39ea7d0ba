"""The report's Markdown to HTML (markdown-it-py): CommonMark + tables, raw HTML shown as text, unsafe links refused."""

from __future__ import annotations

from html.parser import HTMLParser

import pytest

from aiea_service.study.markdown_html import html_page, render_html


class Tree(HTMLParser):
    """Tags in order, tables as rows of cell text, and every img's attributes."""

    def __init__(self, html: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.tables: list[list[list[str]]] = []
        self.images: list[dict[str, str | None]] = []
        self._cell: list[str] | None = None
        self.feed(html)
        self.close()

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(dict(attrs))

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def test_headings_paragraphs_and_lists():
    html = render_html("# Study `s`\n\nline one\nline two\n\n## Settings\n\n### Sub\n\n- a\n- **b**\n  more of b\n"
                       "\n1. first\n2. second\n")
    assert '<h1 id="study-s">Study <code>s</code></h1>' in html
    assert '<h2 id="settings">Settings</h2>' in html and '<h3 id="sub">Sub</h3>' in html
    assert "<p>line one\nline two</p>" in html  # one paragraph, not two
    assert "<ul>\n<li>a</li>\n<li><strong>b</strong>\nmore of b</li>\n</ul>" in html
    assert "<ol>\n<li>first</li>\n<li>second</li>\n</ol>" in html
    assert Tree(html).tags == ["h1", "code", "p", "h2", "h3", "ul", "li", "li", "strong", "ol", "li", "li"]


def test_heading_ids_are_unique():
    html = render_html("## Cost\n\n## Cost\n")
    assert 'id="cost"' in html and 'id="cost-2"' in html


def test_table_with_header_alignment_bold_and_escaped_pipe():
    md = ("| task | AIEA | GA |\n|---|:---:|---:|\n| Walker-v0 | **10.100 (0.100)*** n=2 | 5 \\| 6 |\n"
          "| short |\n| x | y | z | extra |\n\nafter\n")
    html = render_html(md)
    t = Tree(html)
    assert t.tables == [[["task", "AIEA", "GA"], ["Walker-v0", "10.100 (0.100)* n=2", "5 | 6"], ["short", "", ""],
                         ["x", "y", "z"]]]
    assert "<td style=\"text-align:center\"><strong>10.100 (0.100)</strong>* n=2</td>" in html
    assert '<th style="text-align:right">GA</th>' in html
    assert html.rstrip().endswith("<p>after</p>")


def test_pipe_lines_without_separator_are_a_paragraph():
    html = render_html("| a | b |\n| c | d |\n")
    assert "<table" not in html and html.startswith("<p>| a | b |")


def test_images_and_links():
    html = render_html("![Walker-v0](curves-Walker-v0.png)\n![cost & \"time\"](cost.png)\n\n"
                       "see [the docs](https://example.org/a?b=1&c=2) or [here](other.html)\n")
    t = Tree(html)
    assert t.images == [{"src": "curves-Walker-v0.png", "alt": "Walker-v0"},
                        {"src": "cost.png", "alt": 'cost & "time"'}]
    assert html.startswith('<p class="figure"><img src="curves-Walker-v0.png" alt="Walker-v0">')
    assert '<a href="https://example.org/a?b=1&amp;c=2">the docs</a>' in html
    assert '<a href="other.html">here</a>' in html


def test_dangerous_urls_stay_text():
    html = render_html("[x](javascript:alert(1)) ![y](data:image/png;base64,AAAA) [z](JavaScript:evil)\n")
    assert "<a" not in html and "<img" not in html and "javascript:alert" in html


@pytest.mark.parametrize("url", [
    "javascript:alert(1)", "JaVaScRiPt:alert(1)", "vbscript:msgbox(1)", "data:text/html;base64,PHNjcmlwdD4=",
    "data:image/png;base64,AAAA", "file:///etc/passwd", "&#106;avascript:alert(1)", "javascript&colon;alert(1)",
    "%20javascript:alert(1)".replace("%20", " "), "<javascript:alert(1)>", "blob:https://x/1", "intent://x",
])
def test_every_unsafe_scheme_is_refused(url):
    for md in (f"[link]({url})", f"![img]({url})", f"[ref link][r]\n\n[r]: {url}", f"<{url.strip('<>')}>"):
        html = render_html(md + "\n")
        assert "<a" not in html and "<img" not in html, (md, html)


@pytest.mark.parametrize("url", ["https://example.org/x", "http://example.org", "mailto:a@example.org",
                                 "curves-Walker-v0.png", "sub/page.html", "#settings", "?q=1"])
def test_safe_addresses_are_kept(url):
    assert f'<a href="{url}">t</a>' in render_html(f"[t]({url})\n")
    assert '<img src="' in render_html(f"![i]({url})\n")


def test_an_encoded_control_character_cannot_hide_a_scheme():
    html = render_html("[q](jav&#x09;ascript:alert(1))\n")
    assert 'href="jav%09ascript:alert(1)"' in html  # a relative path to a browser (no scheme), never javascript:


def test_html_in_the_markdown_is_escaped():
    md = ("# <script>alert(1)</script>\n\nNotes: <script>alert('x')</script> & <b>bold</b>\n\n"
          "| <img src=x onerror=alert(1)> | b |\n|---|---|\n| `<script>` | \"q\" |\n\n- <iframe>\n\n"
          "![a\" onerror=\"alert(1)](x.png)\n")
    html = render_html(md)
    assert "<script" not in html and "<iframe" not in html and "<b>" not in html and "<img src=x" not in html
    assert "Notes: &lt;script&gt;alert('x')&lt;/script&gt;" in html
    assert "&amp; &lt;b&gt;bold&lt;/b&gt;" in html
    assert "<code>&lt;script&gt;</code>" in html
    t = Tree(html)
    assert t.images == [{"src": "x.png", "alt": 'a" onerror="alert(1)'}]  # the quote stays inside alt
    assert t.tables[0][0][0] == "<img src=x onerror=alert(1)>"
    assert [tag for tag in t.tags if tag not in ("h1", "p", "div", "table", "thead", "tbody", "tr", "th", "td",
                                                  "code", "ul", "li", "img")] == []


def _inline(text: str) -> str:
    html = render_html(text)
    assert html.startswith("<p>") and html.endswith("</p>\n")
    return html[3:-5]


def test_inline_bold_code_italic_and_lone_stars():
    assert _inline("**bold** and `a*b*c` and *it*") == \
        "<strong>bold</strong> and <code>a*b*c</code> and <em>it</em>"
    assert _inline("in bold; * = includes unfinished; 2 * 3 * 4") == \
        "in bold; * = includes unfinished; 2 * 3 * 4"
    assert _inline("**a `<b>` c**") == "<strong>a <code>&lt;b&gt;</code> c</strong>"
    assert _inline("``a `b` c``") == "<code>a `b` c</code>"
    assert _inline(r"\*not italic\* and a\_b") == "*not italic* and a_b"
    assert _inline("snake_case_name x_y") == "snake_case_name x_y"  # no intraword underscore emphasis
    assert _inline("unclosed `code and **bold") == "unclosed `code and **bold"


def test_commonmark_blocks_render_and_raw_html_is_text():
    html = render_html("> a quote <x>\n\nTerm\n: definition\n\ntext[^1]\n\n<div onclick=\"x()\">block html</div>\n\n"
                       "    indented code <b>\n\n1. one\n   - nested\n")
    assert "<blockquote>\n<p>a quote &lt;x&gt;</p>\n</blockquote>" in html
    assert "<p>Term\n: definition</p>" in html and "<p>text[^1]</p>" in html  # no definition lists or footnotes
    assert "<p>&lt;div onclick=&quot;x()&quot;&gt;block html&lt;/div&gt;</p>" in html and "<div" not in html
    assert "<pre><code>indented code &lt;b&gt;\n</code></pre>" in html
    assert "<ol>\n<li>one\n<ul>\n<li>nested</li>\n</ul>\n</li>\n</ol>" in html


def test_fenced_code_and_rule():
    html = render_html("```\n<b>x</b>\n| a |\n```\n\n---\n")
    assert "<pre><code>&lt;b&gt;x&lt;/b&gt;\n| a |\n</code></pre>" in html and "<hr>" in html


def test_page_is_self_contained():
    page = html_page("# Study `small`\n\ntext\n")
    assert page.startswith("<!DOCTYPE html>") and '<meta charset="utf-8">' in page
    assert "<title>Study small</title>" in page and "<style>" in page
    assert "<script" not in page and "<link" not in page and "http" not in page.split("<main>")[0]
    assert html_page("x", title="<A & B>").count("<title>&lt;A &amp; B&gt;</title>") == 1
