"""The freshness check of generated docs: text exact, numbers within one unit of their last digit."""
import pytest

from doccheck import assert_same_numbers


def test_identical_blocks_pass():
    assert_same_numbers("| exp1 | 13.7 mm | 2.2e-15 |", "| exp1 | 13.7 mm | 2.2e-15 |")


def test_last_digit_rounding_passes():
    assert_same_numbers("corner 13.7 mm, peak 538 N m", "corner 13.6 mm, peak 539 N m")


def test_a_changed_number_fails():
    with pytest.raises(AssertionError, match=r"13\.7 in the document, 13\.5 computed now"):
        assert_same_numbers("corner 13.7 mm", "corner 13.5 mm")


def test_a_changed_exponent_fails():
    with pytest.raises(AssertionError, match="2.2e-15 in the document, 2.2e-12 computed now"):
        assert_same_numbers("agree to 2.2e-15 m", "agree to 2.2e-12 m")


def test_changed_text_fails_naming_the_line():
    with pytest.raises(AssertionError, match=r"line 2"):
        assert_same_numbers("a 1\nb 2 mm", "a 1\nb 2 m")


def test_a_missing_number_fails():
    with pytest.raises(AssertionError, match="stale"):
        assert_same_numbers("a 1 2", "a 1")
