"""The report opens with a verdict per run, each linked to its section, and a table of contents:
a failing run shows without scrolling (it sat about 7 000 px down)."""

from __future__ import annotations

import re
from html.parser import HTMLParser

from loop_scenario import write_loop

from armcosim import scenario
from armcosim.cosim import master
from armcosim.evaluation.check import run_checks
from armcosim.evaluation.report import write_report
from armcosim.mcaplog import read_log


class _Page(HTMLParser):
    """The ids of the page's elements, its links, and the text before its first run section."""

    def __init__(self):
        super().__init__()
        self.ids, self.links, self.order = [], [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.append(attrs["id"])
            self.order.append(("id", attrs["id"]))
        if tag == "a" and attrs.get("href", "").startswith("#"):
            self.links.append(attrs["href"][1:])
            self.order.append(("link", attrs["href"][1:]))


def test_the_summary_names_each_runs_verdict_and_links_to_its_section(fmu_dir, tmp_path):
    good = write_loop(tmp_path, name="good", duration=0.5, seed=3, noise=1e-10, design="")
    bad = write_loop(tmp_path, name="bad", duration=0.5, seed=3, noise=1e-10, design="",
                     extra="[checks]\nmax_error = 1e-12")  # no run meets it
    logs = [master.run(scenario.load(p), tmp_path / "runs", fmu_dir).log_path for p in (good, bad)]
    failing = [c.name for c in run_checks(read_log(logs[1])) if not c.passed]
    assert failing == ["error: run"]
    write_report(logs, tmp_path / "r", design=False)
    page = (tmp_path / "r" / "index.html").read_text()
    parsed = _Page()
    parsed.feed(page)
    assert parsed.order[0] == ("id", "summary")  # the first thing on the page
    sections = [i for i in parsed.ids if i.startswith("run-")]
    assert len(sections) == 2 and len(set(parsed.ids)) == len(parsed.ids)
    assert set(parsed.links) == set(sections)  # every run linked (summary and contents), every link lands
    summary = page.split("<h2 id='summary'>", 1)[1].split("</table>", 1)[0]
    assert summary.startswith("Summary: 1 of 2 runs passed their checks")
    verdicts = re.findall(r"<td class='(pass|fail)'>([^<]*)</td>", summary)
    assert verdicts == [("pass", "PASS"), ("fail", "FAIL: error: run")]
    assert page.index("<h2 id='summary'>") < page.index(f"<h2 id='{sections[0]}'>")
    md = (tmp_path / "r" / "report.md").read_text()
    assert "## Summary: 1 of 2 runs passed their checks" in md and f"](#{sections[1]}) |" in md
    assert all(f'<a id="{s}"></a>' in md for s in sections)
