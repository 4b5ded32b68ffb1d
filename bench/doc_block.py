"""Rewrite a generated block of a markdown document (benchmarks that keep a table in ``docs/``)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path


def write_block(doc: Path, start: str, end: str, body: str, section: str, empty: str = "") -> None:
    """Replace the text between the ``start`` and ``end`` markers of ``doc`` with ``body``.

    Without the markers, a ``## section`` heading and the block are appended; a missing ``doc``
    starts as ``empty``. Written through a temporary file and a rename, so a reader never sees
    half a document.
    """
    block = f"{start}\n{body}\n{end}"
    text = doc.read_text() if doc.exists() else empty
    if start in text and end in text:
        head, rest = text.split(start, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + f"\n\n## {section}\n\n" + block + "\n"
    tmp = doc.with_suffix(doc.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(doc)


def render_main(description: str, result: Path, doc: Path, render: Callable[[dict], str], write_doc: Callable) -> None:
    """The command line of a benchmark that keeps a table in ``doc``: print the table of the
    ``result`` JSON, or with ``--render`` rewrite it in ``doc`` through ``write_doc(result)``."""
    shown = f"{doc.parent.name}/{doc.name}"
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--render", action="store_true", help=f"rewrite the table in {shown}")
    args = parser.parse_args()
    data = json.loads(result.read_text())
    if args.render:
        write_doc(data)
        print(f"wrote {doc}")
    else:
        print(render(data))
