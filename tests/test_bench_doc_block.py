"""bench.doc_block: a generated table of a document replaced in place or appended; the --render command line."""

from __future__ import annotations

from bench.doc_block import render_main, write_block


def test_block_replaced_between_markers_and_appended_when_absent(tmp_path) -> None:
    doc = tmp_path / "d.md"
    write_block(doc, "<!-- a -->", "<!-- b -->", "one", "Table", empty="# Title\n")
    assert doc.read_text() == "# Title\n\n## Table\n\n<!-- a -->\none\n<!-- b -->\n"
    doc.write_text(doc.read_text() + "after\n")
    write_block(doc, "<!-- a -->", "<!-- b -->", "two", "Table")
    assert doc.read_text() == "# Title\n\n## Table\n\n<!-- a -->\ntwo\n<!-- b -->\nafter\n"
    assert not list(tmp_path.glob("*.tmp"))


def test_render_main_prints_the_table_or_rewrites_the_document(tmp_path, monkeypatch, capsys) -> None:
    result, doc = tmp_path / "r.json", tmp_path / "d.md"
    result.write_text('{"x": 2}')

    def render(r: dict) -> str:
        return f"x = {r['x']}"

    def write_doc(r: dict) -> None:
        write_block(doc, "<!-- a -->", "<!-- b -->", render(r), "Table")

    monkeypatch.setattr("sys.argv", ["bench"])
    render_main("d", result, doc, render, write_doc)
    assert capsys.readouterr().out == "x = 2\n" and not doc.exists()
    monkeypatch.setattr("sys.argv", ["bench", "--render"])
    render_main("d", result, doc, render, write_doc)
    assert capsys.readouterr().out == f"wrote {doc}\n" and "<!-- a -->\nx = 2\n<!-- b -->" in doc.read_text()
