"""End to end in headless Chromium: a worker answers a study by clicking, the server is SIGKILLed in the middle
and restarted, an image fails to load and is retried, a reload during the display does not show the goals again,
the worker finishes and is sent to the completion URL with their code, and the report counts every acknowledged
answer exactly once. A second worker sees the page at phone width and the page's handling of refusals and server
failures (shown, not retried forever). The same run tries the "try the model" page and takes screenshots: into a temporary folder, or into the folder
AFFORDHUB_SCREENSHOTS_DIR names (`AFFORDHUB_SCREENSHOTS_DIR=docs/images` refreshes the README's pictures), so an
ordinary test run leaves the checkout as it was.

Needs Debian's `chromium` and `chromium-driver` (`apt-get install -y chromium chromium-driver`; `.ci/run` installs
them). Without them the tests are skipped with that reason, unless AFFORDHUB_REQUIRE_BROWSER=1 (CI), where they fail.
"""

import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest
from study_helpers import (
    REPO,
    ServerProcess,
    free_port,
    make_scene_folder,
    make_tiny_policy,
)

from affordhub.cli import main as cli_main
from affordhub.study.manifest import Study
from affordhub.study.report import build_report
from affordhub.study.server import worker_question_order
from affordhub.study.store import AnswerStore

CHROMIUM = shutil.which("chromium")
CHROMEDRIVER = shutil.which("chromedriver")
MISSING = (
    "headless browser test needs Debian's chromium and chromium-driver (apt-get install -y chromium chromium-driver)"
)
if not (CHROMIUM and CHROMEDRIVER) and os.environ.get("AFFORDHUB_REQUIRE_BROWSER") != "1":
    pytest.skip(MISSING, allow_module_level=True)

SCREENSHOTS = Path(os.environ.get("AFFORDHUB_SCREENSHOTS_DIR") or tempfile.mkdtemp(prefix="affordhub-screenshots-"))
TIMEOUT = 60
# What the page shows while the goals are on screen, read in one go; null in any other phase.
DISPLAY_PHASE = """
if (document.body.dataset.state !== "display") return null;
const image = document.getElementById("left-image");
return {left_image_shown: !image.hidden && image.getClientRects().length > 0,
        choice_enabled: !document.getElementById("choice-left").disabled};
"""
# The first phase the page reaches after loading: "initial" / "display" (the goals will be shown) or "choice".
FIRST_PHASE = """
const state = document.body.dataset.state;
return ["initial", "display", "choice"].includes(state) ? state : null;
"""
# Replace the page's fetch of /api/answers by a canned reply (status, non-JSON body), counting the calls.
FAKE_ANSWER_REPLIES = """
const replyStatus = arguments[0];
window.answerCalls = 0;
const realFetch = window.fetch;
window.fetch = (url, options) => {
  if (!String(url).includes("/api/answers")) return realFetch(url, options);
  window.answerCalls++;
  return Promise.resolve(new Response("plain text, not JSON", {status: replyStatus}));
};
"""


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if not (CHROMIUM and CHROMEDRIVER):
        pytest.fail(f"AFFORDHUB_REQUIRE_BROWSER=1 but {MISSING}")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--window-size=1100,760",
        f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}",
    ):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(TIMEOUT)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("browser-study")
    policy = make_tiny_policy(root / "policy")
    scenes = make_scene_folder(root / "scenes")
    out = root / "study"
    assert (
        cli_main(
            [
                "study",
                "create",
                "--models",
                f"ours={policy}",
                "copy=copy",
                "--scenes",
                str(scenes),
                "--questions",
                "6",
                "--attention-checks",
                "2",
                "--initial-seconds",
                "0.1",
                "--display-seconds",
                "1.0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="module")
def server(study_dir, tmp_path_factory):
    """One server for the module (each start imports torch and lerobot): killed and restarted by the first test.
    A worker who finishes is sent to a page of the same server with their completion code."""
    port = free_port()
    completion_url = f"http://127.0.0.1:{port}/api/study?cc={{code}}&worker={{worker}}"
    log = tmp_path_factory.mktemp("server") / "server.log"
    process = ServerProcess(study_dir, port, log, args=("--completion-url", completion_url)).start()
    yield process
    process.kill()


def wait_for(driver, condition, what: str, timeout: float = TIMEOUT):
    """Poll `condition(driver)` until it is truthy; fail naming `what` and the page's state."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition(driver)
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}; page state {state(driver)!r}, status {status(driver)!r}")


def state(driver) -> str:
    return driver.execute_script("return document.body.dataset.state")


def status(driver) -> str:
    return driver.execute_script("return document.getElementById('status')?.textContent")


def page_error(driver) -> str:
    return driver.execute_script("return document.getElementById('page-error').textContent")


def answered(driver) -> int:
    return int(driver.execute_script("return document.body.dataset.answered || '0'"))


def answer_current(driver, side: str) -> str:
    """Wait for the choice, click `side`, return the question id; the caller waits for the acknowledgement."""
    from selenium.webdriver.common.by import By

    wait_for(driver, lambda d: state(d) == "choice", "the choice")
    question = driver.execute_script("return document.body.dataset.question")
    driver.find_element(By.ID, f"choice-{side}").click()
    return question


def test_worker_answers_through_a_sigkill_and_the_report_counts_each_answer_once(browser, server, study_dir):
    from selenium.webdriver.common.by import By

    study = Study.open(study_dir)
    total = len(study.questions)
    clicked: dict[str, str] = {}
    browser.get(f"{server.url}/study?worker=worker-1")
    wait_for(browser, lambda d: state(d) == "instructions", "the instructions")
    assert browser.find_element(By.ID, "worker-input").get_attribute("value") == "worker-1"
    assert "plausible manipulation" in browser.find_element(By.ID, "instructions").text
    browser.find_element(By.ID, "start").click()

    # the protocol: the scene alone, then the two goals (screenshot), then the choice with the goals hidden.
    # The display phase is short: one script reads the phase and the page together, or a slow poll reads the choice.
    on_screen = wait_for(browser, lambda d: d.execute_script(DISPLAY_PHASE), "the goals on screen")
    assert on_screen == {"left_image_shown": True, "choice_enabled": False}
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(SCREENSHOTS / "study_page.png"))
    wait_for(browser, lambda d: state(d) == "choice", "the choice")
    assert not browser.find_element(By.ID, "left-image").is_displayed()
    assert browser.find_element(By.ID, "progress-text").text == f"Question 1 of {total}"

    for i in range(3):
        side = ("left", "right")[i % 2]
        clicked[answer_current(browser, side)] = side
        wait_for(browser, lambda d, n=i + 1: answered(d) == n, f"acknowledgement {i + 1}")

    # SIGKILL while the next question waits for its answer: the click is retried until the server is back
    wait_for(browser, lambda d: state(d) == "choice", "question 4")
    server.kill()
    clicked[answer_current(browser, "right")] = "right"
    wait_for(browser, lambda d: "Connection to the server lost" in (status(d) or ""), "the connection-lost notice")
    assert answered(browser) == 3
    server.start()
    wait_for(browser, lambda d: answered(d) == 4, "acknowledgement 4 after the restart")

    # the keyboard works too; the next question's left goal is missing for a while: a message, then a retry
    wait_for(browser, lambda d: state(d) == "choice", "question 5")
    question = browser.execute_script("return document.body.dataset.question")
    order = worker_question_order(study.manifest["seed"], "worker-1", [q.id for q in study.questions])
    missing = study_dir / "goals" / f"{order[5]}_left.png"
    missing.rename(missing.with_suffix(".away"))
    try:
        browser.find_element(By.TAG_NAME, "body").send_keys("1")
        clicked[question] = "left"
        wait_for(browser, lambda d: answered(d) == 5, "acknowledgement 5")
        wait_for(browser, lambda d: "did not load; trying again" in (status(d) or ""), "the image-retry notice")
        assert state(browser) == "loading"
    finally:
        missing.with_suffix(".away").rename(missing)
    wait_for(browser, lambda d: d.execute_script(DISPLAY_PHASE), "question 6's goals after the retry")
    clicked[answer_current(browser, "right")] = "right"
    wait_for(browser, lambda d: answered(d) == 6, "acknowledgement 6")

    # a reload while the goals are on screen: the same link resumes at that question, straight at the choice
    wait_for(browser, lambda d: d.execute_script(DISPLAY_PHASE), "question 7's goals")
    browser.get(f"{server.url}/study?worker=worker-1")
    wait_for(browser, lambda d: state(d) == "instructions", "the instructions again")
    browser.find_element(By.ID, "start").click()
    assert wait_for(browser, lambda d: d.execute_script(FIRST_PHASE), "question 7 again") == "choice"
    assert browser.execute_script("return document.body.dataset.servedBefore") == "true"
    assert "not shown again" in status(browser)
    assert browser.find_element(By.ID, "progress-text").text == f"Question 7 of {total}"
    while len(clicked) < total:
        done = len(clicked)
        clicked[answer_current(browser, "left")] = "left"
        wait_for(browser, lambda d, n=done + 1: answered(d) == n, f"acknowledgement {done + 1}")
    wait_for(browser, lambda d: state(d) == "done", "the thank-you page")
    assert f"All {total} questions" in browser.find_element(By.ID, "done-screen").text
    code = browser.find_element(By.ID, "completion-code").text
    assert code == AnswerStore(study.answers_path).completion_code("worker-1")
    wait_for(browser, lambda d: f"cc={code}&worker=worker-1" in d.current_url, "the completion redirect", 15)

    stored = {a.question_id: a for a in AnswerStore(study.answers_path).answers()}
    assert sorted(stored) == sorted(clicked) == sorted(q.id for q in study.questions)
    assert {qid: a.choice for qid, a in stored.items()} == clicked
    report = build_report(study, min_attention=0.0)
    assert report["n_answers"] == total and report["n_answers_per_worker"] == {"worker-1": total}
    assert report["completion_codes"] == {"worker-1": code}
    pair_trials = sum(e["trials"] for e in report["preference"] if e["model"] == "ours")
    assert pair_trials == 6  # every pair question once
    ours_chosen = sum(
        study_question.model_on(clicked[study_question.id]) == "ours"
        for study_question in study.questions
        if study_question.kind == "pair"
    )
    assert report["preference"][0]["chosen"] == ours_chosen


def test_phone_width_refusals_and_server_failures(browser, server):
    """At 390 x 844 the scene and both goals are on screen without scrolling; a 4xx answer reply is shown and not
    retried, a persisting 500 is retried a few times, then shown."""
    from selenium.webdriver.common.by import By

    server.ensure_running()
    browser.set_window_size(390, 844)
    try:
        browser.get(f"{server.url}/study?worker=phone-1")
        wait_for(browser, lambda d: state(d) == "instructions", "the instructions")
        assert browser.execute_script("return document.documentElement.scrollWidth <= window.innerWidth")
        browser.find_element(By.ID, "start").click()
        wait_for(browser, lambda d: d.execute_script(DISPLAY_PHASE), "the goals on a phone")
        boxes = browser.execute_script(
            "return ['initial-image', 'left-image', 'right-image'].map((id) => "
            "document.getElementById(id).getBoundingClientRect().toJSON())"
        )
        width, height = browser.execute_script("return [window.innerWidth, window.innerHeight]")
        for box in boxes:
            assert 0 <= box["left"] and box["right"] <= width and 0 <= box["top"] and box["bottom"] <= height, boxes
            assert box["width"] >= 100, boxes  # not shrunk to nothing
        assert browser.execute_script("return document.documentElement.scrollWidth <= window.innerWidth")
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        browser.save_screenshot(str(SCREENSHOTS / "study_page_phone.png"))

        for reply, calls, message in ((422, 1, "The server refused the answer"), (500, 3, "The server failed")):
            browser.get(f"{server.url}/study?worker=phone-1")  # a fresh page: the question again, at the choice
            wait_for(browser, lambda d: state(d) == "instructions", "the instructions")
            browser.find_element(By.ID, "start").click()
            wait_for(browser, lambda d: state(d) == "choice", "the choice")
            browser.execute_script(FAKE_ANSWER_REPLIES, reply)
            browser.find_element(By.ID, "choice-left").click()
            wait_for(browser, lambda d: state(d) == "error", f"the error for a {reply}")
            assert message in page_error(browser) and browser.find_element(By.ID, "page-error").is_displayed()
            time.sleep(2.5)  # longer than the first pauses between tries: nothing more is sent
            assert browser.execute_script("return window.answerCalls") == calls
        assert AnswerStore(server.study / "answers.sqlite").answered("phone-1") == {}
    finally:
        browser.set_window_size(1100, 760)


def test_try_the_model_page_in_the_browser(browser, server, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    server.ensure_running()
    browser.get(f"{server.url}/app")
    wait_for(browser, lambda d: state(d) == "ready", "the app page")
    Select(browser.find_element(By.ID, "model")).select_by_value("ours")
    browser.find_elements(By.CSS_SELECTOR, "#scene-picker img")[1].click()
    num = browser.find_element(By.ID, "num")
    num.clear()
    num.send_keys("8")
    browser.find_element(By.ID, "sample").click()
    wait_for(browser, lambda d: state(d) in ("done", "error"), "the goals")
    assert state(browser) == "done", browser.find_element(By.ID, "app-error").text
    width = browser.execute_script("return document.getElementById('grid').naturalWidth")
    assert width == 9 * (32 + 2) + 2  # the input and 8 goals
    assert "8 goals from ours, seed 0" in browser.find_element(By.ID, "timing").text
    browser.set_window_size(1100, 860)  # the form and the grid on one screen
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(SCREENSHOTS / "app_page.png"))

    # an uploaded file, and an error shown on the page for a file that is not an image
    browser.find_element(By.ID, "upload").send_keys(str(REPO / "docs" / "images" / "study_page.png"))
    browser.find_element(By.ID, "sample").click()
    wait_for(browser, lambda d: state(d) in ("done", "error"), "goals for the upload")
    assert state(browser) == "done"
    not_image = tmp_path / "notes.png"
    not_image.write_text("hello")
    browser.find_element(By.ID, "upload").send_keys(str(not_image))
    browser.find_element(By.ID, "sample").click()
    wait_for(browser, lambda d: state(d) == "error", "the error")
    assert "notes.png: cannot read the image" in browser.find_element(By.ID, "app-error").text
