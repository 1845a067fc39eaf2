"""The generated tables in docs/ are the ones the code produces now (`make docs` rewrites them).

Text must match exactly, numbers to one unit of their last printed digit (:mod:`doccheck`).
"""
from pathlib import Path

import pytest
from doccheck import assert_same_numbers

from study.docgen import convergence_markdown, generated_block, interface_markdown
from study.experiments import render_summary, run_all, summarize

pytestmark = pytest.mark.docs

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.mark.slow
def test_reproduction_doc_is_current():
    expected = render_summary(summarize(*run_all())).strip()
    assert_same_numbers(generated_block(DOCS / "reproduction.md"), expected, "docs/reproduction.md")


def test_interface_doc_is_current():
    assert_same_numbers(generated_block(DOCS / "interface.md"), interface_markdown().strip(), "docs/interface.md")


def test_convergence_table_is_current(fmus):
    assert_same_numbers(generated_block(DOCS / "cosim.md"), convergence_markdown().strip(), "docs/cosim.md")
