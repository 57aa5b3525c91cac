"""validation.md: rendered whole by ``--all``; one study rerun replaces its own section and
summary row and keeps every other study's, with the totals recounted."""

from __future__ import annotations

from pathlib import Path

import pytest

from drillsim.studies.report import Report, render_markdown, update_markdown


def report(name: str, passed: list[bool], observed: str) -> Report:
    return Report(name=name, title=f"Study {name}", run=f"run {name}", expected="expected",
                  observed=[observed], checks=[(f"check {i}", ok) for i, ok in
                                               enumerate(passed)], wall_s=1.5)


def test_a_rerun_study_replaces_its_section_and_keeps_the_others(tmp_path: Path):
    md = tmp_path / "validation.md"
    a, b, c = report("a", [True, False], "a old"), report("b", [True], "b old"), report(
        "c", [False, False, True], "c old")
    whole = render_markdown([a, b, c], md)
    assert "Checks passed: **3 of 6**." in whole
    b_new = report("b", [False, False], "b new")
    text = update_markdown([b_new], md)
    assert text == md.read_text(encoding="utf-8")
    assert text == render_markdown([a, b_new, c], tmp_path / "expected.md")
    assert "b new" in text and "b old" not in text and "a old" in text and "c old" in text
    assert "Checks passed: **2 of 7**." in text
    assert text.index('id="a"') < text.index('id="b"') < text.index('id="c"')
    assert update_markdown([], md) == text  # nothing rerun: unchanged


def test_a_new_study_is_appended_and_a_damaged_file_is_refused(tmp_path: Path):
    md = tmp_path / "validation.md"
    render_markdown([report("a", [True], "a")], md)
    text = update_markdown([report("z", [True, True], "z")], md)
    assert text.index('id="a"') < text.index('id="z"')
    assert "Checks passed: **3 of 3**." in text
    md.write_text(text.replace('<a id="z"></a>', ""), encoding="utf-8")
    before = md.read_text(encoding="utf-8")
    with pytest.raises(ValueError, match="rerun --all"):
        update_markdown([report("a", [False], "a")], md)
    assert md.read_text(encoding="utf-8") == before  # never a half-written file
