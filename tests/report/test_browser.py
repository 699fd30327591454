"""The report page in a real browser: it loads, every image shows, no script error."""

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from rig.report.html import SELF_CHECK
from tests.report import browser

pytestmark = pytest.mark.timeout(120)
SCREENSHOT_DIR = Path(__file__).resolve().parents[2] / "out" / "test-output"


@pytest.fixture(scope="session")
def chromium():
    found, why = browser.find_chromium()
    if found is None:
        print(f"browser test skipped: {why}")
        pytest.skip(why)
    return found


def test_report_opens_in_chromium_with_every_image_and_no_errors(chromium, written_report):
    page, _ = written_report
    state = browser.PageState(browser.dump_dom(chromium, page))
    assert state.body["data-checked"] == "true"
    assert state.body["data-errors"] == "0", state.errors_text
    assert json.loads(state.errors_text) == []
    assert state.body["data-images-total"] == "7"
    assert state.body["data-images-loaded"] == "7"
    assert state.body["data-images-ok"] == "true"
    assert state.table_rows["tolerance-table"] == 1 + 9  # header and the nine classes
    shot = browser.screenshot(chromium, page, SCREENSHOT_DIR / "report-screenshot.png")
    assert shot.stat().st_size > 50_000  # a rendered page, not a blank one
    print(f"screenshot: {shot}")


def test_the_section_of_renders_against_photographs_shows_in_chromium(chromium,
                                                                     report_with_images):
    page, _ = report_with_images
    state = browser.PageState(browser.dump_dom(chromium, page))
    assert state.body["data-errors"] == "0", state.errors_text
    # the report's 7 figures, then per pattern (the study's two, worst, best) the side by
    # side and the ΔE00 map
    assert state.body["data-images-total"] == str(7 + 4 * 2)
    assert state.body["data-images-ok"] == "true"
    assert state.table_rows["image-comparisons"] == 1 + 4
    shot = browser.screenshot(chromium, page, SCREENSHOT_DIR / "report-images-screenshot.png")
    assert shot.stat().st_size > 50_000


def test_the_self_check_sees_a_broken_image_and_a_script_error(chromium, tmp_path):
    plt.imsave(tmp_path / "present.png", np.zeros((4, 4, 3)))
    images = '<img alt="missing" src="no-such-file.png"><img alt="present" src="present.png">'
    page = tmp_path / "broken.html"
    page.write_text(f"<!DOCTYPE html><html><head>{SELF_CHECK}</head><body>{images}"
                    "<script>undefinedFunction();</script><pre id='page-errors'></pre>"
                    "</body></html>")
    state = browser.PageState(browser.dump_dom(chromium, page))
    assert state.body["data-checked"] == "true"
    assert state.body["data-images-ok"] == "false"
    errors = json.loads(state.errors_text)
    assert any("undefinedFunction" in e for e in errors)
    assert any("failed to load: IMG missing" in e for e in errors)
