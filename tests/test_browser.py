"""`anchorsim serve` in a real headless browser (Debian's chromium through Selenium and
chromium-driver): fill the site form, run, read the recommendation and see a plot; a bad
value's message beside its field; two tabs with jobs at once; a screenshot of the result
page under the test's folder. Skipped where no chromium is installed, except in CI."""

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
if not (CHROMIUM and DRIVER):
    if os.environ.get("CI"):
        raise RuntimeError("CI runs the browser tests: install chromium and chromium-driver "
                           "(.ci/run does)")
    pytest.skip("no chromium and chromedriver here", allow_module_level=True)

from selenium import webdriver  # noqa: E402
from selenium.common.exceptions import StaleElementReferenceException  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("serve")
    port = _free_port()
    exe = Path(sys.executable).parent / "anchorsim"
    proc = subprocess.Popen([str(exe), "serve", "--port", str(port), "--data", str(data),
                             "--workers", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    for _ in range(100):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.2)
    else:
        proc.kill()
        raise AssertionError(proc.stdout.read())
    yield url
    proc.terminate()
    proc.wait(10)


@pytest.fixture(scope="module")
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--window-size=1200,1800"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def fill(browser, url, **fields):
    browser.get(url)
    for name, value in fields.items():
        el = browser.find_element(By.NAME, name)
        if el.tag_name == "select":
            Select(el).select_by_value(value)
        else:
            el.clear()
            el.send_keys(value)


def test_a_site_runs_to_a_recommendation_and_a_plot(server, browser, tmp_path):
    fill(browser, server, kind="simulate", machine="paper-fit", slope="30", plan="idle")
    browser.find_element(By.ID, "run").click()
    WebDriverWait(browser, 240).until(
        lambda b: b.find_elements(By.ID, "recommendation"))
    text = browser.find_element(By.ID, "recommendation").text
    assert "Recommendation" in text and ("meets every requirement" in text
                                         or "not safe" in text)
    assert "keeps the anchor margin" in text  # the tree the model sized
    img = browser.find_element(By.CSS_SELECTOR, "img.plot")
    WebDriverWait(browser, 20).until(
        lambda b: b.execute_script("return arguments[0].naturalWidth", img) > 0)
    WebDriverWait(browser, 20).until(
        lambda b: b.find_elements(By.CSS_SELECTOR, "#series .main-svg"))  # plotly drew
    browser.save_screenshot(str(tmp_path / "result_page.png"))
    assert (tmp_path / "result_page.png").stat().st_size > 10_000


def test_a_bad_value_shows_the_message_beside_its_field(server, browser):
    fill(browser, server, slope="31", slope_unit="deg", rope_length_m="-3")
    browser.find_element(By.ID, "run").click()
    # the click only submits the form: wait for the answer page, not the form still shown
    error = WebDriverWait(browser, 30).until(
        lambda b: b.find_element(By.ID, "error-rope_length_m"))
    assert "rope_length_m" in error.text
    field = browser.find_element(By.ID, "field-rope_length_m")
    assert error in field.find_elements(By.CLASS_NAME, "error")


def test_two_tabs_run_jobs_at_once_and_each_gets_its_own_result(server, browser):
    first = browser.current_window_handle
    fill(browser, server, slope="20", plan="idle")
    browser.find_element(By.ID, "run").click()
    browser.switch_to.new_window("tab")
    fill(browser, server, slope="35", plan="idle")
    browser.find_element(By.ID, "run").click()
    pages = []
    for handle in (browser.current_window_handle, first):
        browser.switch_to.window(handle)
        WebDriverWait(browser, 300).until(lambda b: b.find_elements(By.ID, "recommendation"))
        pages.append(browser.find_element(By.ID, "recommendation").text)
    assert "on 35.0 %" in pages[0] and "on 20.0 %" in pages[1]


def test_cancel_stops_a_running_optimisation_within_two_seconds(server, browser):
    fill(browser, server, kind="optimize", slope="30", plan="paper", slide_tolerance_mm="1000")
    browser.find_element(By.ID, "allow_wheel_lift_off").click()
    browser.find_element(By.ID, "run").click()
    WebDriverWait(browser, 60).until(
        lambda b: b.find_element(By.ID, "status").text == "running")
    time.sleep(4.0)  # into the optimiser's evaluations
    t0 = time.time()
    browser.find_element(By.ID, "cancel").click()
    WebDriverWait(browser, 5, ignored_exceptions=(StaleElementReferenceException,)).until(
        lambda b: b.find_element(By.ID, "status").text == "cancelled")  # the page reloads
    assert time.time() - t0 < 2.0
    assert not browser.find_elements(By.ID, "recommendation")


def test_twenty_requests_and_four_jobs_on_loopback_lose_nothing(server):
    """A bounded load on the real server over loopback: 20 page requests and 4 jobs at
    once; every job ends done with its own inputs."""
    import json
    from concurrent.futures import ThreadPoolExecutor

    import httpx

    form = {"kind": "simulate", "machine": "paper-fit", "slope_unit": "percent",
            "plan": "idle", "species": "as in the machine", "winch_mode": "as in the machine"}

    def job(slope):
        r = httpx.post(f"{server}/run", data={**form, "slope": str(slope)}, timeout=30)
        assert r.status_code == 303, r.text[:500]
        return r.headers["location"].rsplit("/", 1)[1]

    with ThreadPoolExecutor(8) as pool:
        pages = list(pool.map(lambda _: httpx.get(server, timeout=30).status_code, range(20)))
        ids = list(pool.map(job, (21, 26, 31, 36)))
    assert pages == [200] * 20
    t0 = time.time()
    while time.time() - t0 < 400:
        states = [httpx.get(f"{server}/api/jobs/{i}").json()["status"] for i in ids]
        if all(s in ("done", "failed", "cancelled") for s in states):
            break
        time.sleep(1)
    assert states == ["done"] * 4
    slopes = {json.loads(httpx.get(f"{server}/jobs/{i}/files/summary.json").text)
              ["provenance"]["inputs"]["parameters"]["site"]["slope_percent"] for i in ids}
    assert slopes == {21.0, 26.0, 31.0, 36.0}
