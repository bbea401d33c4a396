"""Serving a UI on a localhost port and reading its pages in headless Chromium (Debian's `chromium` and
`chromium-driver`, driven by selenium), for the browser tests and the screenshots in reports/."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

CHROMIUM = ("/usr/bin/chromium", "/usr/bin/chromium-browser")
CHROMEDRIVER = "/usr/bin/chromedriver"


def missing_browser() -> str | None:
    """Why no page can be opened here (for a skip message), or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return 'selenium is not installed (pip install -e ".[dev]")'
    if not any(Path(p).is_file() for p in CHROMIUM) or not Path(CHROMEDRIVER).is_file():
        return "Chromium is not installed (apt-get install chromium chromium-driver)"
    return None


def free_port() -> int:
    with contextlib.closing(socket.socket()) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def serving(command: list[str], port: int, log: Path, timeout_s: float = 120.0) -> Iterator[str]:
    """Run a server `command` (its output to `log`) until it answers on `port`; yield its URL; stop it
    (its whole process group: `mlflow ui` starts worker processes) on the way out."""
    executable = shutil.which(command[0]) or command[0]
    with log.open("w") as out:
        server = subprocess.Popen([executable, *command[1:]], stdout=out, stderr=subprocess.STDOUT,
                                  start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + timeout_s
        while not _answers(port):
            if server.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    f"{' '.join(command)} did not serve port {port}:\n{log.read_text()[-3000:]}"
                )
            time.sleep(0.5)
        yield f"http://127.0.0.1:{port}"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(server.pid, 15)
        server.wait(30)


def _answers(port: int) -> bool:
    with contextlib.closing(socket.socket()) as probe:
        probe.settimeout(1)
        return probe.connect_ex(("127.0.0.1", port)) == 0


@contextlib.contextmanager
def chromium(width: int = 1600, height: int = 1000):
    """A headless Chromium driven by selenium (the Debian driver: selenium downloads nothing)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = next(p for p in CHROMIUM if Path(p).is_file())
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        f"--window-size={width},{height}",
    ):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def page_showing(driver, url: str, texts: list[str], timeout_s: float = 60.0) -> str:
    """Open `url` and wait until the page's visible text holds every one of `texts`; return that text. A
    page that never shows them fails with what it showed."""
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.common.by import By

    driver.get(url)
    deadline, shown = time.monotonic() + timeout_s, ""
    while time.monotonic() < deadline:
        with contextlib.suppress(WebDriverException):  # the page may re-render between the find and the read
            shown = driver.find_element(By.TAG_NAME, "body").text
        if all(text in shown for text in texts):
            return shown
        time.sleep(0.5)
    missing = [t for t in texts if t not in shown]
    raise AssertionError(f"{url} never showed {missing}; it showed:\n{shown[:3000]}")


def mlflow_show_columns(driver, columns: list[str]) -> str:
    """On an MLflow runs page: close the assistant panel and the sidebar (room for the table), then add each
    metric or param column through the "Columns" menu, as a person does; return the page's text."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    for label in ("Close", "Toggle sidebar"):  # absent in other MLflow versions: nothing to make room for
        for button in driver.find_elements(By.CSS_SELECTOR, f"button[aria-label='{label}']")[:1]:
            button.click()
    for column in columns:
        next(b for b in driver.find_elements(By.TAG_NAME, "button") if b.text.strip() == "Columns").click()
        search = [i for i in driver.find_elements(By.TAG_NAME, "input") if i.is_displayed()
                  and "earch" in (i.get_attribute("placeholder") or "")][-1]  # fmt: skip
        search.clear()
        search.send_keys(column)
        _menu_item(driver, column).click()
        driver.find_element(By.TAG_NAME, "body").send_keys(Keys.ESCAPE)
    time.sleep(1)  # the grid re-renders its columns
    return driver.find_element(By.TAG_NAME, "body").text


def _menu_item(driver, name: str, timeout_s: float = 15.0):
    """The visible entry `name` of the Columns menu, unfolding its group (a long list comes folded by
    Metrics / Parameters) while it is not shown."""
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.common.by import By

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with contextlib.suppress(WebDriverException):  # the menu re-renders as the search narrows it
            entries = (
                f"//*[contains(@class, 'tree-title')][normalize-space(.)='{name}'] | //*[text()='{name}']"
            )
            found = [e for e in driver.find_elements(By.XPATH, entries) if e.is_displayed()]
            if found:
                return found[0]
            for folded in driver.find_elements(By.CSS_SELECTOR, "[class*='tree-switcher_close']"):
                if folded.is_displayed():
                    folded.click()
        time.sleep(0.3)
    raise AssertionError(f"the Columns menu never showed {name!r}")


def mlflow_ui(uri: str, port: int) -> list[str]:
    """The command serving MLflow's UI for the store at `uri` on localhost:`port`."""
    return ["mlflow", "ui", "--backend-store-uri", uri, "--host", "127.0.0.1", "--port", str(port)]


def screenshot_mlflow_runs(uri: str, experiment: str, columns: list[str], sort: str, out: Path) -> None:
    """A screenshot of an MLflow experiment's runs table with `columns` shown, sorted by the metric `sort`
    (how reports/browse/mlflow_table4_study.png was made from the committed evidence)."""
    import urllib.parse

    from mlflow import MlflowClient

    experiment_id = MlflowClient(uri).get_experiment_by_name(experiment).experiment_id
    port, order = free_port(), urllib.parse.quote(f"metrics.`{sort}`")
    with serving(mlflow_ui(uri, port), port, out.with_suffix(".log")) as url, chromium(1800, 900) as driver:
        page_showing(driver, f"{url}/#/experiments/{experiment_id}/runs?orderByKey={order}&orderByAsc=false",
                     ["matching runs"])  # fmt: skip
        mlflow_show_columns(driver, columns)
        assert driver.save_screenshot(str(out)), f"no screenshot {out}"
    out.with_suffix(".log").unlink()


if __name__ == "__main__":
    # python tests/browser.py <tracking uri> <experiment> <sort metric> <out.png> <column> [<column> ...]
    import sys

    uri, experiment, sort, out, *columns = sys.argv[1:]
    screenshot_mlflow_runs(uri, experiment, columns, sort, Path(out))
