"""The dashboard's page in a real browser: Debian's headless Chromium driven by Playwright, against a
real scripted cell on loopback. Skipped, with the reason, where no browser is installed; `.ci/run`
installs one and sets GRASPCELL_REQUIRE_BROWSER, so in CI a missing browser fails instead."""

from __future__ import annotations

import os
import shutil

import pytest

from controller.dashboard.server import serving
from tests.bus_support import CellThread, Collector, endpoint, free_port, plain_session, bus_logging  # noqa: F401 (autouse)
from tests.test_bus_live import live_config, stop

pytestmark = [pytest.mark.browser, pytest.mark.zenoh]

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
PICTURES = {"publish_frames": True, "publish_maps": True, "frame_rate_hz": 20}
SLOW_WORLD = {"type": "scripted", "script": ["success", "empty", "success", "dropped"], "real_time": True,
              "approach_s": 0.08, "close_s": 0.03, "lift_s": 0.05, "place_s": 0.03, "home_s": 0.03}


@pytest.fixture(scope="module")
def browser():
    reason = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        reason = "playwright is not installed (it is pinned in requirements.lock)"
    if CHROMIUM is None:
        reason = "no chromium on PATH (Debian: apt-get install chromium; .ci/run installs it)"
    if reason:
        if os.environ.get("GRASPCELL_REQUIRE_BROWSER"):
            pytest.fail(f"browser tests required here: {reason}")
        pytest.skip(reason)
    with sync_playwright() as p:
        # Playwright cannot download its own browsers here: it drives the system's Chromium
        launched = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield launched
        finally:
            launched.close()


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport={"width": 1100, "height": 900})
    opened = context.new_page()
    errors: list[str] = []
    opened.on("pageerror", lambda exc: errors.append(str(exc)))
    yield opened
    context.close()
    assert not errors, errors   # no script error on the page, whatever the test looked at


def cell_config(name: str, port: int, *, listen: bool = True):
    return live_config(name, port, listen=listen, bus=PICTURES, world=SLOW_WORLD,
                       policy={"type": "scripted", "quality_map": True, "fixed": False})


STATES_SEEN = """sel => {
  const el = document.querySelector(sel);
  window.seenStates = new Set([el.textContent]);
  new MutationObserver(() => window.seenStates.add(el.textContent)).observe(el, {childList: true, characterData: true, subtree: true});
}"""


def test_the_page_shows_a_cell_live_and_its_pause_button_pauses_the_cell(page):
    port = free_port()
    cell = CellThread(cell_config("web", port), forever=True).start(listening_on=port)
    got = Collector()
    card = '[data-cell="web"]'
    try:
        with serving(("127.0.0.1", 0), [endpoint(port)]) as server, \
                plain_session(connect=[endpoint(port)], mode="client") as session:
            session.declare_subscriber("graspcell/web/status/state", got)
            page.goto(server.url)
            page.wait_for_selector(f"{card} .state-name")
            page.evaluate(STATES_SEEN, f"{card} .state-name")
            # the state changes before our eyes, and the diagram lights the state shown
            page.wait_for_function("() => window.seenStates.size >= 4", timeout=15000)
            lit = page.get_attribute(f"{card} .diagram .node.lit", "data-state")
            assert lit in {"observe", "plan", "approach", "close", "lift", "verify", "place", "reset"}
            # a frame, with the chosen grasp drawn over it and the quality map beside
            page.wait_for_function(f"""() => {{
                const img = document.querySelector('{card} img.frame');
                return img && img.src.startsWith('data:image/jpeg') && img.naturalWidth > 0; }}""", timeout=15000)
            page.wait_for_selector(f"{card} svg.grasp circle", state="attached")
            page.wait_for_function(f"() => document.querySelector('{card} img.overlay').src.startsWith('data:image/png')")
            page.wait_for_function(f"() => document.querySelector('{card} img.verify-img').naturalWidth > 0")
            # the running summary and the outcomes strip
            page.wait_for_function(f"() => /^[1-9]\\d* \\(\\d+ ok\\)$/.test(document.querySelector('{card} .s-attempts').textContent)")
            assert "%" in page.inner_text(f"{card} .s-rate") and "[" in page.inner_text(f"{card} .s-rate")
            assert page.inner_text(f"{card} .s-mpph") != "—"
            assert page.locator(f"{card} .strip span").count() >= 1
            # pause: the reply on the page, the paused state on the bus, then on the page
            page.click(f'{card} button[data-command="pause"]')
            page.wait_for_function(f"() => document.querySelector('{card} .reply').textContent.startsWith('pause: ok')")
            assert got.wait_for(lambda c: any(m["state"] == "paused" for m in c.messages(cell="web")))
            page.wait_for_function(f"() => document.querySelector('{card} .state-name').textContent === 'paused'")
            assert page.get_attribute(f"{card} .diagram .node.lit", "data-state") == "paused"
            page.click(f'{card} button[data-command="resume"]')
            page.wait_for_function(f"() => document.querySelector('{card} .state-name').textContent !== 'paused'")
            stop(session, cell, "web")
    finally:
        cell.abandon()


def test_cells_join_and_leave_the_page(page):
    port = free_port()
    left = CellThread(cell_config("left", port), forever=True).start(listening_on=port)
    right = None
    try:
        with serving(("127.0.0.1", 0), [endpoint(port)]) as server, \
                plain_session(connect=[endpoint(port)], mode="client") as session:
            page.goto(server.url)
            page.wait_for_selector('[data-cell="left"] .alive.yes')
            right = CellThread(cell_config("right", port, listen=False), forever=True).start()
            page.wait_for_selector('[data-cell="right"] .alive.yes', timeout=15000)
            assert page.eval_on_selector_all("section.card", "cards => cards.map(c => c.dataset.cell)") == ["left", "right"]
            stop(session, right, "right")
            page.wait_for_selector('[data-cell="right"].gone', timeout=15000)
            assert page.inner_text('[data-cell="right"] .alive') == "gone"
            assert page.get_attribute('[data-cell="left"]', "class") == "card"
            stop(session, left, "left")
    finally:
        left.abandon()
        if right is not None:
            right.abandon()
