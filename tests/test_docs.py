"""The numbers in docs/reproduction.md are the ones the code produces now."""
from pathlib import Path

from cosim.experiments import generated_block, render_summary, run_all, summarize

DOC = Path(__file__).resolve().parents[1] / "docs" / "reproduction.md"


def test_reproduction_doc_is_current():
    summary = summarize(*run_all())
    expected = render_summary(summary).split("\n", 2)[2].strip()
    assert generated_block(DOC) == expected, "docs/reproduction.md is stale: run `make docs`"
