"""`amc campaign serve` in Chromium: the campaign's table, a failed trial chosen in the Trial
selector shows its mission, settings and failure reason, and its link opens the recording in
viser's player at the time of the first failure event."""

from __future__ import annotations

from typing import Any, Iterator

import pytest

from tests.e2e.conftest import PAGE_TIMEOUT_MS, VIEWPORT, click

CAMPAIGN = """name = "browser"
missions = ["setpoint"]
seeds = {start = 0, count = 1}
record = "failures"
set = {duration = 1.5, "metrics.start" = 0.5, "controller.name" = "hold", "predictor.name" = "none"}
[grid]
"supervisor.ee_error_max" = [0.03, 0.2]
"""
"""One trial whose joint hold trips a 30 mm supervisor limit (failed, recorded), one that does not."""


@pytest.fixture(scope="module")
def campaign_app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from amc.console.studies.campaign import run_campaign
    from amc.console.studies.campaign_file import load_campaign
    from amc.console.studies.executor import LocalExecutor
    from amc.console.web.campaign_app import CampaignApp
    from amc.console.web.server import make_server

    tmp = tmp_path_factory.mktemp("campaign")
    (tmp / "c.toml").write_text(CAMPAIGN)
    summary = run_campaign(load_campaign(tmp / "c.toml"), tmp / "out", LocalExecutor(1))
    server = make_server("127.0.0.1", 0)
    app = CampaignApp(server, tmp / "out")
    app.url = f"http://127.0.0.1:{server.get_port()}"
    app.failed = summary["conditions"][0]["failed_trials"][0]
    try:
        yield app
    finally:
        app.stop()
        server.stop()


def test_a_failed_trial_opens_its_replay_at_its_failure_time(browser: Any, campaign_app: Any) -> None:
    fail = campaign_app.failed
    page = browser.new_page(viewport=VIEWPORT)
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    try:
        page.goto(campaign_app.url)
        table = page.locator("#amc-campaign-table")
        table.wait_for()
        assert "supervisor: ee_error: 1" in table.inner_text()
        # choose the successful trial, then the failed one, in the Trial selector
        for tid in (campaign_app.order[1], fail["id"]):
            click(page.get_by_label("Trial", exact=True))
            click(page.get_by_role("option", name=tid, exact=True))
            page.wait_for_function(f"(document.querySelector('#amc-trial') || {{innerText: ''}})"
                                   f".innerText.includes({tid!r})")
        link = page.locator("#amc-replay-link")
        link.wait_for()
        details = page.locator("#amc-trial").inner_text()
        assert "failed: supervisor: ee_error" in details and "end-effector error" in details
        assert f"{fail['failure_t']:.2f} s" in details
        assert "supervisor.ee_error_max=0.03" in page.inner_text("body")    # the trial's settings beside it
        with page.expect_popup() as popup:
            link.click()
        replay = popup.value
        replay.set_default_timeout(PAGE_TIMEOUT_MS)
        replay.wait_for_function("window.__amcReplayAt !== undefined", timeout=PAGE_TIMEOUT_MS)
        field = replay.locator("input.mantine-NumberInput-input")
        # the player stands (paused) at the first failure event: its time field shows it to 0.1 s
        replay.wait_for_function(f"Math.abs(parseFloat(document.querySelector('input.mantine-NumberInput-input')"
                                 f".value) - {fail['failure_t']}) <= 0.051")
        replay.wait_for_timeout(1000)
        assert abs(float(field.input_value()) - fail["failure_t"]) <= 0.051
        replay.close()
    finally:
        page.close()
