"""The report's Markdown to HTML renderer: the subset report.py writes, everything else escaped text."""

from __future__ import annotations

from html.parser import HTMLParser

from aiea_service.study.markdown_html import html_page, render_html, render_inline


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


def test_inline_bold_code_italic_and_lone_stars():
    assert render_inline("**bold** and `a*b*c` and *it*") == \
        "<strong>bold</strong> and <code>a*b*c</code> and <em>it</em>"
    assert render_inline("in bold; * = includes unfinished; 2 * 3 * 4") == \
        "in bold; * = includes unfinished; 2 * 3 * 4"
    assert render_inline("**a `<b>` c**") == "<strong>a <code>&lt;b&gt;</code> c</strong>"
    assert render_inline("``a `b` c``") == "<code>a `b` c</code>"
    assert render_inline(r"\*not italic\* and a\_b") == "*not italic* and a_b"
    assert render_inline("snake_case_name x_y") == "snake_case_name x_y"  # no underscore emphasis
    assert render_inline("unclosed `code and **bold") == "unclosed `code and **bold"


def test_unknown_constructs_fall_back_to_text():
    html = render_html("> a quote <x>\n\nTerm\n: definition\n\n[^1]: footnote\n")
    assert html.count("<p>") == 3 and "&gt; a quote &lt;x&gt;" in html and "<blockquote" not in html


def test_fenced_code_and_rule():
    html = render_html("```\n<b>x</b>\n| a |\n```\n\n---\n")
    assert "<pre><code>&lt;b&gt;x&lt;/b&gt;\n| a |</code></pre>" in html and "<hr>" in html


def test_page_is_self_contained():
    page = html_page("# Study `small`\n\ntext\n")
    assert page.startswith("<!DOCTYPE html>") and '<meta charset="utf-8">' in page
    assert "<title>Study small</title>" in page and "<style>" in page
    assert "<script" not in page and "<link" not in page and "http" not in page.split("<main>")[0]
    assert html_page("x", title="<A & B>").count("<title>&lt;A &amp; B&gt;</title>") == 1
