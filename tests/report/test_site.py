"""The leaderboard web page: its embedded data (always) and its behaviour in headless Chromium (where installed).

The results are synthetic, schema-valid records built here: two regions, a planner whose trials all fail
(its cost is missing), mean times whose text order differs from their numeric order, a second budget and
joint-space trials in region 2, named-query runs, and one trial with an MCAP file next to its results.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from towerbench.cli import main as cli_main
from towerbench.experiment import results as store
from towerbench.report import data, site
from towerbench.report import leaderboard as lb

N_BOOT = 50
COMMAND = "towerbench leaderboard results=R out=O"
#: Base planning time per planner (s): numeric order bbirrt < ompl < rrt*; as text "10…" < "2…" < "9…".
BASE_TIME = {"bbirrt": 0.9, "rrt_star_connect": 10.5, "ompl_rrt_connect": 2.25, "zz_fail": 0.45}
MCAP_TRIAL = ("bbirrt", 1, 1, 0)  # (planner, region, query, run) recorded to an existing MCAP file
EVIL = "</script><script>window.pwned = 1</script><!--"


def record(planner: str, region: int, query: int, run: int, **over: Any) -> dict[str, Any]:
    """One schema-valid trial record; deterministic numbers derived from its coordinates."""
    success = planner != "zz_fail"
    time_limit = over.get("time_limit", 2.0)
    t = BASE_TIME[planner] * region * time_limit / 2.0 + 0.01 * query + 0.001 * run
    n = 3 + (query + run) % 3
    joint = [[0.1 * i + 0.01 * j + 0.02 * query for j in range(6)] for i in range(n)] if success else None
    ee = [[1.0 + 0.05 * i, 2.0 + 0.02 * i * i, 3.0 - 0.03 * i] for i in range(n)] if success else None
    rec: dict[str, Any] = {
        "planner": planner,
        "planner_params": {"note": EVIL} if planner == "bbirrt" else {"step": 0.05},
        "region": region,
        "query": query,
        "query_name": f"r{region}-q{query:02d}",
        "space": "task",
        "seed": 100 * query + run,
        "run": run,
        "executable": success,
        "status": "exact" if success else "timeout",
        "time_s": t,
        "first_solution_time_s": t / 2 if success else None,
        "cost_cm": 30.0 + 5 * query + run + (3 if planner == "ompl_rrt_connect" else 0) if success else None,
        "joint_length_rad": 1.5 if success else None,
        "smoothness": 0.5 if success else None,
        "min_manipulability": 0.004 + 0.001 * run if success else None,
        "mean_manipulability": 0.01 if success else None,
        "min_clearance_m": 0.02 if success else None,
        "collision_checks": 1000 + 10 * query + run,
        "iterations": 50 + query,
        "joint_path": joint,
        "ee_path": ee,
        "progress": [[t / 2, 40.0], [t, 35.0]] if success else [],
        "versions": {"towerbench": "0.1.0"},
        "host": {"hostname": "test-host", "cores": 2},
        "error": None,
        "time_limit": time_limit,
        "max_iterations": None,
        "stop_at_first": False,
        "margin": 0.005,
        "collision": "fast",
        "query_file": None,
        "execute": False,
    }
    rec.update(over)
    return store.validate_record(rec)


def write_results(root: Path) -> list[dict[str, Any]]:
    """The synthetic results under ``root`` (one job directory per planner and region); returns the records."""
    recs: list[dict[str, Any]] = []
    for planner in BASE_TIME:
        for region in (1, 2):
            job = [record(planner, region, q, k) for q in range(3) for k in range(2)]
            if (planner, region) == ("rrt_star_connect", 2):  # a second budget
                job += [record(planner, region, q, k, time_limit=1.0) for q in range(3) for k in range(2)]
            if (planner, region) == ("bbirrt", 2):  # a second planning space
                job += [record(planner, region, q, k, space="joint") for q in range(3) for k in range(2)]
            if (planner, region) == MCAP_TRIAL[:2]:
                for i, r in enumerate(job):
                    if (r["query"], r["run"], r["space"]) == (*MCAP_TRIAL[2:], "task"):
                        job[i] = dict(r, recording="trials.mcap")
                    elif (r["query"], r["run"], r["space"]) == (2, 1, "task"):
                        job[i] = dict(r, recording="gone.mcap")  # named, but the file is not there
            d = root / f"{planner}_region{region}"
            d.mkdir(parents=True)
            (d / data.RESULTS_NAME).write_text("".join(json.dumps(r) + "\n" for r in job))
            if (planner, region) == MCAP_TRIAL[:2]:
                (d / "trials.mcap").write_bytes(b"\x89MCAP0\r\n")
            recs += job
    named = [
        record(p, 1, q, k, query_file="named", query_name=name, execute=True, executed=True, execution_reason="ok")
        for p in ("bbirrt", "ompl_rrt_connect")
        for q, name in enumerate(("test_a", "test_b"))
        for k in range(2)
    ]
    (root / "named").mkdir()
    (root / "named" / data.RESULTS_NAME).write_text("".join(json.dumps(r) + "\n" for r in named))
    return recs + named


def page_data(index: Path) -> dict[str, Any]:
    """The JSON embedded in ``index.html``."""
    html = index.read_text(encoding="utf-8")
    m = re.search(rf'<script type="application/json" id="{site.DATA_ID}">(.*?)</script>', html, re.S)
    assert m is not None
    return json.loads(m.group(1))


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[dict[str, Any]]]:
    """``(results dir, leaderboard dir, records)``: the leaderboard with plots and site, written once."""
    root = tmp_path_factory.mktemp("site")
    recs = write_results(root / "results")
    lb.write_leaderboard(root / "results", root / "board", n_boot=N_BOOT, command=COMMAND)
    return root / "results", root / "board", recs


# --------------------------------------------------------------------------- the files and their data
def test_site_files_and_embedded_data(board: tuple[Path, Path, list[dict[str, Any]]]) -> None:
    results, out, recs = board
    assert sorted(p.name for p in (out / site.SITE_DIR).iterdir()) == ["index.html", "site.css", "site.js"]
    assert (out / "site" / "site.js").read_text() == site.asset_text("site.js")
    d = page_data(out / "site" / "index.html")
    # one section per table: the main (task) space per region, then the joint space, then the named queries
    assert [s["id"] for s in d["sections"]] == ["region1", "region2", "region2.joint", "named"]
    # the leaderboard passes the claims it generated from these records (verdicts, not placeholders)
    assert d["claims"]["columns"] == ["claim", "where", "paper", "ours", "verdict", "reason"]
    assert {row[4] for row in d["claims"]["rows"]} <= {"holds", "does not hold", "not testable here"}
    assert len(d["trials"]) == len(recs)
    assert sorted(t["trial_id"] for t in d["trials"]) == sorted(data.trial_id(r) for r in recs)
    assert d["provenance"]["command"] == COMMAND and d["provenance"]["trials"] == len(recs)
    # the summary rows are the leaderboard's rows, in its order
    with open(out / "leaderboard.csv", newline="") as f:
        csv_rows = list(csv.DictReader(f))
    for sec in d["sections"][:2]:
        region = int(sec["id"][len("region") :])
        page_rows = [(r["planner"], r["time_mean_s"]) for t in sec["tables"] for r in t["rows"]]
        want = [(r["planner"], float(r["time_mean_s"])) for r in csv_rows if r["table"] == sec["id"]]
        assert sorted(page_rows) == sorted(want)
        kinds = ("time", "cost", "anytime", "manipulability")
        assert sec["plots"] == [f"../plots/region{region}_{k}.png" for k in kinds]
        assert all((out / "site" / p).is_file() for p in sec["plots"])
    # one table per space and budget where the data has several
    titles = {s["id"]: [t["title"] for t in s["tables"]] for s in d["sections"]}
    assert titles["region1"] == ["task · time limit 2.0 s"]
    assert sorted(titles["region2"]) == ["task · time limit 1.0 s", "task · time limit 2.0 s"]
    assert titles["region2.joint"] == ["joint · time limit 2.0 s"]
    # a per-trial entry: its path, its manipulability profile, its identity
    t = next(t for t in d["trials"] if t["planner"] == "bbirrt" and t["region"] == 1 and t["success"])
    rec = next(r for r in recs if data.trial_id(r) == t["trial_id"])
    assert t["ee_path"] == [[round(x, site.COORD_DIGITS) for x in p] for p in rec["ee_path"]]
    assert t["manipulability"] is not None and len(t["manipulability"]) == len(rec["joint_path"])
    assert t["manipulability"][0][0] == 0.0 and t["manipulability"][-1][0] == 1.0
    assert all(tr["ee_path"] is None and tr["manipulability"] is None for tr in d["trials"] if not tr["success"])


def test_mcap_link_only_where_the_file_exists(board: tuple[Path, Path, list[dict[str, Any]]]) -> None:
    _, out, _ = board
    d = page_data(out / "site" / "index.html")
    links = {
        (t["planner"], t["region"], t["query"], t["run"], t["space"]): t["mcap"]
        for t in d["trials"]
        if not t["query_name"].startswith("test_")
    }
    link = links[(*MCAP_TRIAL, "task")]
    assert link is not None and (out / "site" / link).resolve().read_bytes() == b"\x89MCAP0\r\n"
    assert links[("bbirrt", 1, 2, 1, "task")] is None  # names gone.mcap, which does not exist
    assert sum(v is not None for v in links.values()) == 1


def test_embedded_json_cannot_close_the_script(board: tuple[Path, Path, list[dict[str, Any]]]) -> None:
    _, out, _ = board
    html = (out / "site" / "index.html").read_text(encoding="utf-8")
    assert html.count("</script>") == 2  # the data element's and site.js's, none from the records
    assert "<!--" not in html.split(f'id="{site.DATA_ID}">', 1)[1]
    d = page_data(out / "site" / "index.html")
    assert EVIL in json.dumps(d, ensure_ascii=False)  # the string survives, escaped in the page only
    assert json.loads(site.embed_json({"a": EVIL, "b": math.nan})) == {"a": EVIL, "b": None}


def test_nothing_from_the_network(board: tuple[Path, Path, list[dict[str, Any]]]) -> None:
    _, out, _ = board
    for name in ("index.html", *site.ASSETS):
        text = (out / "site" / name).read_text(encoding="utf-8")
        text = text.replace('"http://www.w3.org/2000/svg"', "")  # the SVG namespace name, never fetched
        assert not re.search(r"https?://|//cdn|@import|url\(", text), name


def test_page_is_byte_identical_when_regenerated(board: tuple[Path, Path, list[dict[str, Any]]]) -> None:
    results, out, _ = board
    again = out.parent / "board_again"
    lb.write_leaderboard(results, again, make_plots=True, n_boot=N_BOOT, command=COMMAND)
    for name in ("index.html", *site.ASSETS):
        assert (again / "site" / name).read_bytes() == (out / "site" / name).read_bytes(), name


def test_claims_table_shown_when_given(board: tuple[Path, Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    results, _, _ = board
    loaded = data.load_results(results)
    grouped = data.group_trials(loaded.records)

    @dataclasses.dataclass
    class Claim:
        claim: str
        paper: str
        ours: float
        verdict: str

    claims = [Claim("shortest time", "0.05 s", 0.017, "holds")]
    site.write_site(tmp_path, loaded, grouped, [], n_boot=N_BOOT, claims=claims)
    d = page_data(tmp_path / "site" / "index.html")
    assert d["claims"] == {
        "columns": ["claim", "paper", "ours", "verdict"],
        "rows": [["shortest time", "0.05 s", 0.017, "holds"]],
    }


def test_site_option(board: tuple[Path, Path, list[dict[str, Any]]], tmp_path: Path) -> None:
    results, _, _ = board
    out = tmp_path / "no_site"
    args = ["leaderboard", f"results={results}", f"out={out}", "plots=false", f"n_boot={N_BOOT}"]
    assert cli_main([*args, "site=false"]) == 0
    assert (out / "index.md").is_file() and not (out / site.SITE_DIR).exists()
    assert cli_main([*args, "site=maybe"]) == 2


# --------------------------------------------------------------------------- in a real browser
def _browser_or_skip() -> tuple[str, str]:
    pytest.importorskip("selenium", reason="selenium is not installed (pip install -e '.[dev]')")
    chrome = shutil.which("chromium") or shutil.which("chromium", path="/usr/bin")
    driver = shutil.which("chromedriver") or shutil.which("chromedriver", path="/usr/bin")
    if chrome is None or driver is None:
        pytest.skip("no Chromium or chromedriver (Debian: apt-get install chromium chromium-driver)")
    return chrome, driver


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """A headless Chromium session (Debian's browser and driver; Selenium Manager downloads nothing)."""
    chrome, driver = _browser_or_skip()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,1000"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})  # performance: requests
    b = webdriver.Chrome(service=Service(driver), options=opts)
    try:
        yield b
    finally:
        b.quit()


def _labels(browser: Any, selector: str, col: str = "label") -> list[str]:
    """Texts of column ``col`` of the visible rows of the first table matching ``selector``, in row order."""
    return browser.execute_script(
        "const t = document.querySelector(arguments[0]);"
        "return [...t.tBodies[0].rows].filter(r => !r.hidden)"
        ".map(r => r.querySelector('td[data-col=\"' + arguments[1] + '\"]').textContent);",
        selector,
        col,
    )


def _click_header(browser: Any, table: str, col: str) -> str:
    from selenium.webdriver.common.by import By

    browser.find_element(By.CSS_SELECTOR, f"{table} th[data-col='{col}'] button").click()
    return browser.find_element(By.CSS_SELECTOR, f"{table} th[data-col='{col}']").get_attribute("aria-sort")


def _expected_order(rows: list[dict[str, Any]], key: str, descending: bool) -> list[str]:
    """Labels sorted by ``key``: numerically, missing values last in both directions, ties in table order."""
    present = [r for r in rows if r[key] is not None]
    present = sorted(present, key=lambda r: r[key], reverse=descending)  # stable, as the page's sort
    return [r["label"] for r in present] + [r["label"] for r in rows if r[key] is None]


def test_browser_sorts_filters_and_opens_a_trial(
    board: tuple[Path, Path, list[dict[str, Any]]], browser: Any, tmp_path: Path
) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    _, out, _ = board
    index = out / "site" / "index.html"
    browser.get(index.as_uri())
    browser.find_element(By.CSS_SELECTOR, "body[data-ready='true']")
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == []
    d = page_data(index)
    rows = d["sections"][0]["tables"][0]["rows"]
    table = "#region1 table.summary"
    assert _labels(browser, table) == [r["label"] for r in rows]  # leaderboard order before any click
    assert len(browser.find_elements(By.CSS_SELECTOR, "#claims tbody tr")) == len(d["claims"]["rows"])
    # numeric sort (as text, "10.5…" would come before "2.25…"), then the other way round
    assert _click_header(browser, table, "time_mean_s") == "ascending"
    up = _labels(browser, table)
    assert up == _expected_order(rows, "time_mean_s", False)
    assert up == ["zz_fail", "bbirrt", "ompl_rrt_connect", "rrt_star_connect"]
    assert up != [r["label"] for r in sorted(rows, key=lambda r: f"{r['time_mean_s']:.3f}")]
    assert _click_header(browser, table, "time_mean_s") == "descending"
    assert _labels(browser, table) == up[::-1]
    # a missing value (no successful trial, no cost) sorts last both ways
    assert _click_header(browser, table, "cost_mean_cm") == "ascending"
    assert _labels(browser, table) == _expected_order(rows, "cost_mean_cm", False)
    assert _click_header(browser, table, "cost_mean_cm") == "descending"
    down = _labels(browser, table)
    assert down == _expected_order(rows, "cost_mean_cm", True) and down[-1] == "zz_fail"
    # the plots load from ../plots
    widths = browser.execute_script("return [...document.querySelectorAll('#region1 img')].map(i => i.naturalWidth)")
    assert len(widths) == 4 and all(w > 0 for w in widths)
    # filters: by planner, then by query
    trials = "#region1 table.trials"
    n_trials = len(d["sections"][0]["trials"])
    Select(browser.find_element(By.ID, "filter-planner")).select_by_value("ompl_rrt_connect")
    assert _labels(browser, table) == ["ompl_rrt_connect"]
    assert set(_labels(browser, trials)) == {"ompl_rrt_connect"} and len(_labels(browser, trials)) == 6
    Select(browser.find_element(By.ID, "filter-query")).select_by_value("r1-q02")
    assert _labels(browser, trials, "query_name") == ["r1-q02", "r1-q02"]
    Select(browser.find_element(By.ID, "filter-planner")).select_by_value("")
    assert len(_labels(browser, trials)) == 8  # 4 planners x 2 runs of r1-q02
    Select(browser.find_element(By.ID, "filter-query")).select_by_value("")
    assert len(_labels(browser, trials)) == n_trials
    # sort the trials by time, click the fastest successful bbirrt trial with a recording: its detail view
    want = next(t for t in d["trials"] if (t["planner"], t["region"], t["query"], t["run"]) == MCAP_TRIAL and t["mcap"])
    Select(browser.find_element(By.ID, "filter-planner")).select_by_value("bbirrt")
    Select(browser.find_element(By.ID, "filter-query")).select_by_value(want["query_name"])
    row = browser.find_elements(By.CSS_SELECTOR, f"{trials} tbody tr:not([hidden])")
    assert [r.find_element(By.CSS_SELECTOR, "td[data-col='run']").text for r in row] == ["0", "1"]
    row[want["run"]].click()
    assert browser.find_element(By.ID, "detail").is_displayed()
    assert browser.find_element(By.ID, "detail-trial-id").text == want["trial_id"]
    points = browser.find_elements(By.CSS_SELECTOR, "#detail-path svg polyline")
    assert len(points) == 3 and all(len(p.get_attribute("points").split()) == len(want["ee_path"]) for p in points)
    curve = browser.find_element(By.CSS_SELECTOR, "#detail-manipulability polyline")
    assert len(curve.get_attribute("points").split()) == len(want["manipulability"])
    href = browser.find_element(By.ID, "detail-mcap").get_attribute("href")
    assert href.startswith("file:") and href.endswith("/bbirrt_region1/trials.mcap")
    # nothing was fetched from the network
    events = [json.loads(e["message"])["message"] for e in browser.get_log("performance")]
    urls = {e["params"]["request"]["url"] for e in events if e["method"] == "Network.requestWillBeSent"}
    assert {u.rsplit("/", 1)[-1] for u in urls} >= {"index.html", *site.ASSETS, "region1_time.png"}
    assert all(u.startswith("file:") for u in urls), sorted(urls)
    # a record's text is shown as text: the embedded "</script><script>…" neither closed the data nor ran
    assert browser.execute_script("return window.pwned === undefined")
    params = browser.find_element(By.ID, "detail-params").get_attribute("textContent")
    assert json.loads(params) == {"note": EVIL}
    shot = tmp_path / "leaderboard_site.png"
    assert browser.save_screenshot(str(shot))
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000


def test_browser_shows_the_claims_table_when_given(
    board: tuple[Path, Path, list[dict[str, Any]]], browser: Any, tmp_path: Path
) -> None:
    from selenium.webdriver.common.by import By

    results, _, _ = board
    loaded = data.load_results(results)
    rows = [{"claim": "100 % SR", "where": "Region 1", "verdict": "holds"}, {"claim": "smallest SD", "verdict": "no"}]
    site.write_site(tmp_path, loaded, data.group_trials(loaded.records), [], n_boot=N_BOOT, claims=rows)
    browser.get((tmp_path / "site" / "index.html").as_uri())
    browser.find_element(By.CSS_SELECTOR, "body[data-ready='true']")
    heads = [th.text for th in browser.find_elements(By.CSS_SELECTOR, "#claims thead th")]
    assert heads == ["claim", "where", "verdict"]
    cells = [
        [td.text for td in tr.find_elements(By.TAG_NAME, "td")]
        for tr in browser.find_elements(By.CSS_SELECTOR, "#claims tbody tr")
    ]
    assert cells == [["100 % SR", "Region 1", "holds"], ["smallest SD", "n/a", "no"]]
