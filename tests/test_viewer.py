"""``flaregen view``: the page's queries, the server over HTTP (frames, refused parameters, a
port in use, a client that goes away), and a real headless browser driving the page."""

from __future__ import annotations

import base64
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from flaregen.cli import main
from flaregen.errors import OptionError
from flaregen.render import Session
from flaregen.render.png import decode_png
from flaregen.viewer import FrameMaker, bind, parse_query, viewer_info

SCENE = {"width": 160, "height": 90, "wavelengths": 3, "select": "top:4", "blades": 6,
         "fstop": 8.0}
CLI_SCENE = ["--width", "160", "--height", "90", "--wavelengths", "3", "--ghosts", "top:4",
             "--blades", "6", "--fstop", "8"]


def test_query_parsing():
    r = parse_query("tx=1.5&ty=-2&fstop=8&blades=6&coating=MgF2&exposure=3.25")
    assert (r.tx, r.ty, r.fstop, r.blades, r.coating, r.exposure) == (1.5, -2.0, 8.0, 6,
                                                                     "MgF2", 3.25)
    r = parse_query("tx=0&ty=0&fstop=&coating=&exposure=auto")
    assert r.changes() == {} and r.exposure is None
    for query, fragment in [("ty=1", "tx"), ("tx=a&ty=1", "not a number"),
                            ("tx=1&ty=1&blades=6.5", "whole number"),
                            ("tx=1&ty=1&fstop=nan", "fstop"), ("tx=1&ty=1&zoom=2", "zoom"),
                            ("tx=100&ty=0", "tx must be")]:
        with pytest.raises(OptionError, match=fragment):
            parse_query(query)


@pytest.fixture(scope="module")
def server(double_gauss):
    session = Session(double_gauss, **SCENE)
    log: list[str] = []
    srv = bind(0, log=log.append)
    srv.ready(FrameMaker(session), viewer_info(session))
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05},
                              daemon=True)
    thread.start()
    srv.messages = log
    yield srv
    srv.shutdown()
    srv.server_close()


def _get(url: str) -> tuple[int, dict, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=60) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def test_server_serves_the_page_info_and_frames(server):
    status, _, page = _get(server.url)
    assert status == 200 and b"flaregen view" in page
    status, _, info = _get(server.url + "info")
    assert status == 200 and b'"width": 160' in info
    status, headers, png = _get(server.url + "frame.png?tx=3&ty=1&exposure=2")
    assert status == 200 and headers["Content-Type"] == "image/png"
    assert float(headers["X-Flaregen-Render-Ms"]) > 0
    assert float(headers["X-Flaregen-Exposure"]) == 2.0
    assert decode_png(png, "frame", 1 << 20).shape == (90, 160, 3)


def test_bad_parameters_get_a_message_and_the_server_goes_on(server):
    for query, fragment in [("tx=3&ty=1&fstop=1", b"faster than"),
                            ("tx=30&ty=0", b"outside the lens's field"),
                            ("tx=3&ty=1&blades=2", b"blades"),
                            ("tx=3&ty=1&coating=gold", b"coating"),
                            ("tx=3", b"ty")]:
        status, _, body = _get(server.url + "frame.png?" + query)
        assert status == 400 and fragment in body and body.count(b"\n") == 1, body
    assert any("refused a frame" in m for m in server.messages)
    assert _get(server.url + "frame.png?tx=2&ty=1")[0] == 200
    assert _get(server.url + "nowhere")[0] == 404


def test_a_client_that_goes_away_leaves_the_server_serving(server):
    host, port = server.server_address
    for _ in range(3):  # ask for frames and hang up before the answers
        with socket.create_connection((host, port)) as s:
            s.sendall(b"GET /frame.png?tx=1&ty=1 HTTP/1.1\r\nHost: x\r\n\r\n")
    time.sleep(0.5)
    assert _get(server.url + "frame.png?tx=1.5&ty=1")[0] == 200
    assert _get(server.url + "info")[0] == 200


def test_a_port_in_use_is_a_one_line_error(capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["view", "double-gauss", "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flaregen: error: port") and "in use" in err and "\n" not in err


# --- a real browser ---------------------------------------------------------------------------

def _browser():
    webdriver = pytest.importorskip("selenium.webdriver",
                                    reason="selenium is not installed (pip install selenium)")
    chrome = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chrome and driver):
        pytest.skip("no system Chromium and chromedriver (apt-get install chromium "
                    "chromium-driver)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chrome
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--window-size=800,600"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(driver), options=options)


def _blob(driver) -> np.ndarray:
    """The frame the page shows, as the browser received it (PNG decoded)."""
    data = driver.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const reader = new FileReader();
        reader.onload = () => done(reader.result.split(",")[1]);
        reader.readAsDataURL(window.fg.lastBlob);""")
    return _levels(base64.b64decode(data))


def _levels(png: bytes) -> np.ndarray:
    """8-bit levels of a PNG."""
    return np.rint(decode_png(png, "frame", 1 << 22) * 255).astype(int)


def _wait(driver, script: str, timeout: float = 120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = driver.execute_script("return " + script)
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"the page never satisfied {script!r}: "
                         f"{driver.execute_script('return window.fg && window.fg.lastError')}")


@pytest.mark.slow
def test_a_browser_drags_the_light_and_sees_the_cli_frame(tmp_path):
    view = subprocess.Popen([sys.executable, "-m", "flaregen.cli", "view", "double-gauss",
                             "--port", "0", *CLI_SCENE], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in view.stdout:
            if "serving" in line:
                url = line.split("serving ", 1)[1].split()[0]
                break
        assert url, view.stderr.read()
        driver = _browser()
        try:
            driver.get(url)
            _wait(driver, "window.fg && window.fg.frames >= 1")
            before = _blob(driver)
            from selenium.webdriver import ActionChains

            stage = driver.find_element("id", "stage")
            frames = driver.execute_script("return window.fg.frames")
            ActionChains(driver).move_to_element_with_offset(stage, -60, 20).click_and_hold() \
                .move_by_offset(20, -5).release().perform()
            _wait(driver, f"window.fg.frames > {frames} && !window.fg.busy")
            after = _blob(driver)
            assert np.abs(after - before).mean() > 1.0  # the flare moved with the light
            state = driver.execute_script("return window.fg.state")
            assert state["tx"] < 0  # dragged to the left half
            # explicit exposure from the page's control, then the CLI render of the same
            frames = driver.execute_script("return window.fg.frames")
            driver.find_element("id", "auto").click()
            _wait(driver, f"window.fg.frames > {frames} && !window.fg.busy")
            state = driver.execute_script("return window.fg.state")
            shown = _blob(driver)
            png = tmp_path / "cli.png"
            assert main(["render", "--lens", "double-gauss", *CLI_SCENE, "--light",
                         f"{state['tx']:.4f},{state['ty']:.4f}", "--exposure",
                         repr(state["exposure"]), "--out", str(tmp_path / "cli.exr"),
                         "--png", str(png), "--quiet"]) == 0
            cli = _levels(png.read_bytes())
            assert np.abs(shown - cli).max() <= 1 and np.abs(shown - cli).mean() < 0.01
            # a bad value from the page: a message on the page, and the server goes on
            driver.execute_script("window.fg.state.fstop = 1; requestFrame();")
            _wait(driver, "window.fg.lastError.includes('faster than')")
            frames = driver.execute_script("return window.fg.frames")
            driver.execute_script("window.fg.state.fstop = 11; requestFrame();")
            _wait(driver, f"window.fg.frames > {frames} && window.fg.lastError === ''")
            # a browser closed while it waits for a frame
            driver.execute_script("window.fg.state.tx = 2; requestFrame();")
        finally:
            driver.quit()
        time.sleep(0.5)
        assert _get(url + "info")[0] == 200 and view.poll() is None
    finally:
        view.terminate()
        _, err = view.communicate(timeout=30)
    assert "stopped" in err and "Traceback" not in err
