"""Regenerate the README's screenshot of the leaderboard web page: ``python docs/screenshots.py``.

Writes the leaderboard from the committed ``leaderboard/results`` into a temporary directory, opens its
``site/index.html`` in headless Chromium (Debian's ``chromium`` and ``chromium-driver`` packages, driven by
Selenium; nothing is downloaded), sorts region 1 by planning time, opens one trial's detail view and saves
``docs/img/leaderboard_site.png``.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
WINDOW = (1440, 900)

log = logging.getLogger("screenshots")


def chromium(width: int, height: int):  # -> selenium.webdriver.Chrome
    """A headless Chromium session with the system browser and driver (Selenium Manager is not asked)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chrome = shutil.which("chromium") or CHROMIUM
    driver = shutil.which("chromedriver") or CHROMEDRIVER
    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"):
        opts.add_argument(arg)
    opts.add_argument(f"--window-size={width},{height}")
    return webdriver.Chrome(service=Service(driver), options=opts)


def leaderboard_site(out: Path) -> None:
    """``docs/img/leaderboard_site.png`` from the committed results."""
    from selenium.webdriver.common.by import By

    from towerbench.report.leaderboard import write_leaderboard

    with tempfile.TemporaryDirectory() as tmp:
        write_leaderboard(
            REPO / "leaderboard" / "results",
            tmp,
            command="towerbench leaderboard results=leaderboard/results out=leaderboard mixed_commits=true",
            mixed_commits=True,
        )
        page = Path(tmp, "site", "index.html").as_uri()
        browser = chromium(*WINDOW)
        try:
            browser.get(page)
            browser.find_element(By.CSS_SELECTOR, "body[data-ready='true']")
            browser.find_element(By.CSS_SELECTOR, "#region1 table.summary th[data-col='time_mean_s'] button").click()
            browser.find_element(By.CSS_SELECTOR, "#region1 table.trials tbody tr").click()
            browser.execute_script("window.scrollTo(0, 0)")
            out.parent.mkdir(parents=True, exist_ok=True)
            browser.save_screenshot(str(out))
        finally:
            browser.quit()
    log.info("wrote %s", out)


def main(argv: list[str]) -> int:
    """Command line: ``python docs/screenshots.py [--out PATH]``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "leaderboard_site.png")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    leaderboard_site(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
