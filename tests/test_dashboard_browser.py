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


def test_the_card_reads_on_its_own_and_fits_a_narrow_window(browser):
    """Axis values on the chart, a legend for the outcomes, the trial's figures apart from all the
    attempts seen, the gripper drop-down at the mounted gripper, no sideways scrolling at 820 px."""
    port = free_port()
    cell = CellThread(cell_config("narrow", port), forever=True).start(listening_on=port)
    context = browser.new_context(viewport={"width": 820, "height": 900})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    card = '[data-cell="narrow"]'
    try:
        with serving(("127.0.0.1", 0), [endpoint(port)]) as server, \
                plain_session(connect=[endpoint(port)], mode="client") as session:
            page.goto(server.url)
            page.wait_for_function(f"() => document.querySelectorAll('{card} .strip span').length >= 3", timeout=15000)
            axis = page.eval_on_selector_all(f"{card} .plot text.axis", "ts => ts.map(t => t.textContent)")
            assert {"0%", "50%", "100%"} <= set(axis), axis
            assert any(t.startswith("attempts seen") for t in axis), axis
            assert any(t.startswith("1:") for t in axis), axis   # the first attempt seen, trial:attempt
            legend = page.eval_on_selector_all(f"{card} .outcome-legend span", "ss => ss.map(s => s.textContent)")
            assert legend == ["success", "empty", "dropped", "collision", "timeout / error"]
            assert page.inner_text(f"{card} .summary caption").startswith("this trial (trial ")
            assert page.inner_text(f"{card} h3.seen").startswith("all trials seen by this page: ")
            # the scripted gripper answers as omni4; the drop-down's first option is rg6
            assert page.eval_on_selector(f"{card} select.gripper", "s => s.options[0].value") == "rg6"
            assert page.eval_on_selector(f"{card} select.gripper", "s => s.value") == "omni4"
            assert page.eval_on_selector(f"{card} select.policy", "s => s.value") == "scripted"
            widths = page.evaluate(f"""() => [document.documentElement.scrollWidth, window.innerWidth,
                                              document.querySelector('{card}').getBoundingClientRect().right]""")
            assert widths[0] <= widths[1] and widths[2] <= widths[1], widths
            page.set_viewport_size({"width": 420, "height": 900})
            widths = page.evaluate("() => [document.documentElement.scrollWidth, window.innerWidth]")
            assert widths[0] <= widths[1], widths
            stop(session, cell, "narrow")
    finally:
        cell.abandon()
        context.close()
    assert not errors, errors


def test_the_timeline_scrubs_back_to_an_earlier_attempts_frame_and_outcome(page):
    port = free_port()
    cell = CellThread(cell_config("scrub", port), forever=True).start(listening_on=port)
    card = '[data-cell="scrub"]'
    try:
        with serving(("127.0.0.1", 0), [endpoint(port)]) as server, \
                plain_session(connect=[endpoint(port)], mode="client") as session:
            page.goto(server.url)
            page.wait_for_function(f"() => document.querySelectorAll('{card} .strip span').length >= 4", timeout=15000)
            assert page.inner_text(f"{card} .scrub-info") == "live"
            first = page.evaluate(f"""() => {{
                const r = document.querySelector('{card} .scrub');
                r.value = 0; r.dispatchEvent(new Event('input'));
                return document.querySelector('{card} .scrub-info').textContent; }}""")
            assert first.startswith("trial 1 · attempt 1: "), first
            outcome = first.split(": ", 1)[1].split(",")[0].split(" ")[0]
            strip = page.eval_on_selector_all(f"{card} .strip span", "ss => ss.map(s => s.className)")
            assert len(strip) < 40 and strip[0] == "o-" + outcome, (strip, first)   # attempt 1 is still on the strip
            assert page.get_attribute(card, "class") == "card scrubbing"
            # the view holds the old attempt while new frames come in
            src = page.get_attribute(f"{card} img.frame", "src")
            page.wait_for_function(f"() => document.querySelectorAll('{card} .strip span').length >= 6", timeout=15000)
            assert page.get_attribute(f"{card} img.frame", "src") == src
            if "no frame kept" not in first:
                assert page.locator(f"{card} svg.grasp circle").count() == 1
            # that attempt's verify views too (the dashboard kept them for a page that opened later)
            assert page.inner_text(f"{card} .verify-info").startswith("verify, attempt 1: "), \
                page.inner_text(f"{card} .verify-info")
            page.click(f"{card} button.live")
            assert page.inner_text(f"{card} .scrub-info") == "live"
            assert not page.inner_text(f"{card} .verify-info").startswith("verify, attempt 1: ")
            assert page.get_attribute(card, "class") == "card"
            stop(session, cell, "scrub")
    finally:
        cell.abandon()


@pytest.mark.sim
def test_a_recorded_pybullet_run_replays_into_the_dashboard(page, tmp_path):
    """graspcell run --record on the pybullet cell, then graspcell replay into a dashboard: the page
    shows the replayed cell's attempts, its frames and its depth view."""
    import json
    import threading

    from controller.cli.main import main
    from controller.config.compose import load_config
    from controller.jobs.replay import replay

    recording = tmp_path / "pybullet.mcap"
    rc = main(["run", "--set", "policy.type=heuristic", "--set", "task.num_objects=3", "--set", "task.attempts=3",
               "--set", "cell.id=recorded", "--set", "bus.publish_frames=true", "--set", "bus.frame_rate_hz=50",
               "--set", f'bus.listen=["{endpoint(free_port())}"]', "--set", "bus.hub_fallback=false",
               "--trials", "1", "--out", str(tmp_path / "out"), "--record", str(recording), "--log-level", "warning"])
    assert rc == 0
    attempts = [json.loads(line) for line in (tmp_path / "out" / "attempts.jsonl").read_text().splitlines()]
    port = free_port()
    cfg = load_config(None, ["bus.hub_fallback=false", f'bus.listen=["{endpoint(port)}"]'])
    card = '[data-cell="recorded"]'
    with serving(("127.0.0.1", 0), [endpoint(port)]) as server:
        page.goto(server.url)
        played: dict = {}
        player = threading.Thread(target=lambda: played.update(replay(recording, cfg, speed=4.0, wait_s=15.0)))
        player.start()
        try:
            try:
                page.wait_for_function(f"""() => {{ const e = document.querySelector('{card} .s-end');
                                           return e && e.textContent !== 'running' && e.textContent !== '—'; }}""",
                                       timeout=60000)
            except Exception as exc:  # noqa: BLE001 - what the page and the replay had got to, for the log
                player.join(30)
                raise AssertionError(f"{exc}; replayed {played}; page: {page.inner_text('main')[:600]!r}") from None
            n, ok = len(attempts), sum(a["success"] for a in attempts)
            assert page.inner_text(f"{card} .s-attempts") == f"{n} ({ok} ok)"
            outcomes = page.eval_on_selector_all(f"{card} .strip span", "ss => ss.map(s => s.className)")
            assert outcomes == ["o-" + a["outcome"] for a in attempts]
            page.wait_for_function(f"() => document.querySelector('{card} img.frame').naturalWidth > 0")
            page.wait_for_function(f"() => document.querySelector('{card} img.depth-img').naturalWidth > 0")
            assert "near (bright)" in page.inner_text(f"{card} .depth-info")
        finally:
            player.join(60)
        page.wait_for_selector(f"{card}.gone", timeout=15000)   # the replay over, the cell leaves


def test_pushes_are_drawn_on_the_frame_and_counted_apart(page, monkeypatch):
    """A scripted cell that finds no grasp every other plan and pushes (a push rule injected: the
    scripted world has no depth for GeometricPush): the arrow and its reason on the frame, the pushes
    apart from the attempts in the figures, small marks on the strip, the push state on the diagram."""
    import controller.cycle.cell as cell_module
    from tests.test_cycle_push import CentrePush

    monkeypatch.setattr(cell_module, "build_push_rule", lambda cfg, world: CentrePush())
    port = free_port()
    cfg = live_config("pusher", port, bus=PICTURES, world=SLOW_WORLD,
                      policy={"type": "scripted", "script": ["none", "grasp"], "push": True})
    cell = CellThread(cfg, forever=True).start(listening_on=port)
    card = '[data-cell="pusher"]'
    try:
        with serving(("127.0.0.1", 0), [endpoint(port)]) as server, \
                plain_session(connect=[endpoint(port)], mode="client") as session:
            page.goto(server.url)
            page.wait_for_function(f"() => document.querySelectorAll('{card} .strip span.push').length >= 2",
                                   timeout=15000)
            assert page.locator(f'{card} .diagram .node[data-state="push"]').count() == 1
            # the live frame alternates between a push's and a grasp's: wait for a push's, arrow and reason
            page.wait_for_function(f"""() => {{
                const t = document.querySelector('{card} svg.grasp .push-arrow text.push-label');
                return t && t.textContent === 'test'
                    && document.querySelector('{card} svg.grasp .push-arrow polygon') !== null; }}""", timeout=15000)
            seen = page.inner_text(f"{card} .seen-count")
            assert " attempts, " in seen and "push" in seen and "moved" in seen, seen
            assert page.inner_text(f"{card} .s-pushes") not in ("", "—")
            # the strip: a push's mark is titled as a push, numbered apart from the attempts
            titles = page.eval_on_selector_all(f"{card} .strip span.push", "ss => ss.map(s => s.title)")
            assert titles[0] == "push 1: moved", titles
            # scrub back to the first push: its outcome and reason, its frame with the arrow
            info = page.evaluate(f"""() => {{
                const r = document.querySelector('{card} .scrub');
                r.value = 0; r.dispatchEvent(new Event('input'));
                return document.querySelector('{card} .scrub-info').textContent; }}""")
            assert info.startswith("trial 1 · push 1: moved (test)"), info
            stop(session, cell, "pusher")
    finally:
        cell.abandon()
