"""The README benchmark section is rendered from the committed JSON, numbers included."""

import json

from bench import table


def test_render_uses_committed_results():
    text = table.render()
    sim = json.loads((table.RESULTS / "sim.json").read_text())
    first = sim["results"][0]
    assert f"{first['agent_decisions_per_s']:,.0f}" in text
    assert "not met" in text or "met" in text


def test_readme_section_is_current():
    readme = (table.ROOT / "README.md").read_text()
    section = readme.split(table.START, 1)[1].split(table.END, 1)[0]
    assert section.strip() == table.render().strip()
