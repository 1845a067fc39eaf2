"""The generated tables in docs/ are the ones the code produces now (`make docs` rewrites them)."""
from pathlib import Path

from cosim.docgen import convergence_markdown, generated_block, interface_markdown
from cosim.experiments import render_summary, run_all, summarize

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_reproduction_doc_is_current():
    expected = render_summary(summarize(*run_all())).strip()
    assert generated_block(DOCS / "reproduction.md") == expected, "docs/reproduction.md is stale: run `make docs`"


def test_interface_doc_is_current():
    assert generated_block(DOCS / "interface.md") == interface_markdown().strip(), \
        "docs/interface.md is stale: run `make docs`"


def test_convergence_table_is_current(fmus):
    assert generated_block(DOCS / "cosim.md") == convergence_markdown().strip(), \
        "docs/cosim.md is stale: run `make docs`"
