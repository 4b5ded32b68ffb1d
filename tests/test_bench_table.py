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


def test_changed_digests_come_with_the_rule_episode_check():
    ratios = {"agent_decisions_per_cpu_s": 1.1, "agent_decisions_per_cpu_s_resets_included": 1.4}
    ba = {"num_envs": 1024, "rounds": 2, "after_over_before": ratios, "trajectories_identical": False}
    check = {"scenarios": ["cluster"] * 5, "rules": ["random", "greedy", "earliest"], "episodes": 8}
    ba["rule_episodes"] = {"check": check, "identical": False, "identical_rows": 14, "rows": 15}
    text = table._before_after_text({"before_after": ba})
    assert "14 of 15 scenario-rule rows (3 rules x 5 scenarios x 8 episodes)" in text
    assert table._before_after_text({"before_after": {**ba, "trajectories_identical": True}}).endswith("True.")


def test_the_load_note_names_the_processor_a_result_came_from():
    meta = {"load_average_1_5_15_start": [0.6, 0.5, 0.2], "cpu": "AMD EPYC"}
    assert table._load_text({"_meta": meta}) == " (load average 0.6 on 2 cores of an AMD EPYC at the start of the run)"
    del meta["cpu"]
    assert table._load_text({"_meta": meta}) == " (load average 0.6 on 2 cores at the start of the run)"
