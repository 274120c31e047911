"""XML from files we did not write, read in bounded memory: only the elements asked for are built, one at a time.

``ElementTree.iterparse`` builds the whole tree unless every element is cleared, and its tree builder keeps all
text between two tags in memory: 2 GB of whitespace in a 2 MB zip is 2 GB of memory. :func:`iter_elements`
feeds the parser in chunks through a target that builds only the elements named in ``keep`` (with their
children and at most :data:`TEXT_MAX_CHARS` of text each) and drops all other text, and it stops with
:class:`XmlLimitError` once the stream has given more than ``max_bytes`` bytes (counted as decompressed, as read;
a zip member's header is not trusted) or more than ``max_elements`` elements. Expat refuses entity expansion
bombs itself, and ElementTree resolves no external entity.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import IO
from xml.etree import ElementTree

CHUNK_BYTES = 1 << 16
TEXT_MAX_CHARS = 4096  # of one kept element's text (a user name, a label): the rest is dropped


class XmlLimitError(Exception):
    """The XML is larger than a reader accepts (``what`` says which limit, ``limit`` its value)."""

    def __init__(self, what: str, limit: int) -> None:
        super().__init__(f"more than {limit:,} {what}")
        self.what, self.limit = what, limit


class _Target:
    """An ElementTree parser target building only the kept elements (see the module docstring)."""

    def __init__(self, keep: frozenset[str], max_elements: int) -> None:
        self.keep, self.max_elements = keep, max_elements
        self.stack: list[ElementTree.Element | None] = []
        self.done: list[ElementTree.Element] = []
        self.elements = 0

    def start(self, tag: str, attrib: Mapping[str, str]) -> None:
        self.elements += 1
        if self.elements > self.max_elements:
            raise XmlLimitError("elements", self.max_elements)
        parent = self.stack[-1] if self.stack else None
        if parent is not None:
            el: ElementTree.Element | None = ElementTree.SubElement(parent, tag, dict(attrib))
        else:
            el = ElementTree.Element(tag, dict(attrib)) if tag in self.keep else None
        self.stack.append(el)

    def data(self, text: str) -> None:
        el = self.stack[-1] if self.stack else None
        if el is not None:
            have = el.text or ""
            if len(have) < TEXT_MAX_CHARS:
                el.text = have + text[:TEXT_MAX_CHARS - len(have)]

    def end(self, tag: str) -> None:
        el = self.stack.pop()
        if el is not None and (not self.stack or self.stack[-1] is None):
            self.done.append(el)

    def close(self) -> None:
        return None


def iter_elements(fh: IO[bytes], keep: set[str], *, max_bytes: int, max_elements: int
                  ) -> Iterator[ElementTree.Element]:
    """The elements of ``fh`` whose tag is in ``keep`` (outermost ones, with their children), in document order.

    Raises:
        XmlLimitError: more than ``max_bytes`` bytes or ``max_elements`` elements.
        ElementTree.ParseError: not well-formed XML (an entity bomb included).
    """
    target = _Target(frozenset(keep), max_elements)
    parser = ElementTree.XMLParser(target=target)  # type: ignore[arg-type]  # a duck-typed target
    total = 0
    while chunk := fh.read(CHUNK_BYTES):
        total += len(chunk)
        if total > max_bytes:
            raise XmlLimitError("bytes", max_bytes)
        parser.feed(chunk)
        yield from target.done
        target.done.clear()
    parser.close()
    yield from target.done
