"""Markdown and HTML made safe to insert into a page: the consent text and the protocol's
instruction screens go through here.

Markdown is rendered as CommonMark (with tables) with raw HTML off; any HTML then passes an
allow-list sanitiser (nh3), so nothing in an experimenter's file can run script on a page.
"""

from __future__ import annotations

import nh3
from markdown_it import MarkdownIt

ALLOWED_TAGS = frozenset(
    {"h1", "h2", "h3", "h4", "h5", "h6", "p", "br", "hr", "ul", "ol", "li", "strong", "b", "em", "i", "u"}
    | {"a", "blockquote", "code", "pre", "table", "thead", "tbody", "tr", "th", "td", "dl", "dt", "dd"}
    | {"small", "sub", "sup", "abbr", "span", "div", "section"}
)
"""Elements the page shows; every other element is dropped (script, style, iframe, form, img... with their content where it is code)."""
ALLOWED_ATTRIBUTES = {"a": {"href", "title"}, "abbr": {"title"}, "th": {"scope"}, "td": {"colspan"}}
URL_SCHEMES = frozenset({"http", "https", "mailto", "tel"})


def render_markdown(text: str) -> str:
    """CommonMark (and tables) as HTML, raw HTML in the text shown as text, unsafe links dropped."""
    return MarkdownIt("commonmark", {"html": False}).enable("table").render(text)


def sanitise(html: str) -> str:
    """Only ALLOWED_TAGS and ALLOWED_ATTRIBUTES, links of URL_SCHEMES; script and style content removed."""
    return nh3.clean(
        html,
        tags=set(ALLOWED_TAGS),
        attributes={tag: set(names) for tag, names in ALLOWED_ATTRIBUTES.items()},
        url_schemes=set(URL_SCHEMES),
        link_rel="noopener noreferrer",
        strip_comments=True,
    )
