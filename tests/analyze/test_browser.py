"""report.html in a real browser (headless Chromium): every image loads, the results table is there."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from pipeline.analyze import analyze_main

from anhelpers import small_session

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--virtual-time-budget=5000"]

PROBE = """<script>
window.addEventListener('load', function () {
  var out = document.createElement('pre'); out.id = 'img-probe';
  var imgs = document.getElementsByTagName('img'), s = 'n_images=' + imgs.length + ';';
  for (var i = 0; i < imgs.length; i++) { s += 'w' + i + '=' + (imgs[i].complete ? imgs[i].naturalWidth : -1) + ';'; }
  var t = document.getElementById('results');
  s += 'results_rows=' + (t ? t.tBodies[0].rows.length : -1) + ';';
  out.textContent = s; document.body.appendChild(out);
});
</script>"""


@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium not installed")
def test_report_renders_in_chromium(tmp_path):
    fits = ("  - {name: global, strategy: multi_pore, model: linear, intervals: never}\n"
            "  - {name: sigma, strategy: tension, bending_rigidity_J: 1e-19 J, model: linear, intervals: never}\n")
    cfg = small_session(tmp_path / "s", {90: ["sim_0000"], 150: ["sim_0000"]}, fits)
    assert analyze_main([str(cfg), "--workers", "1"]) == 0
    html = (cfg.parent / "report" / "report.html").read_text(encoding="utf-8")
    n_img = html.count("<img ")
    assert n_img >= 5
    # the probe goes into a copy in a folder of its own: nothing next to it, so only embedded images can load
    page = tmp_path / "page" / "report.html"
    page.parent.mkdir()
    page.write_text(html.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    prof = tmp_path / "profile"
    proc = subprocess.run([str(CHROMIUM), *FLAGS, f"--user-data-dir={prof}", "--dump-dom", page.as_uri()],
                          capture_output=True, text=True, timeout=120)
    shutil.rmtree(prof, ignore_errors=True)
    m = re.search(r'<pre id="img-probe">([^<]*)</pre>', proc.stdout)
    assert m, f"probe not found; rc={proc.returncode}; stderr: {proc.stderr[-2000:]}"
    vals = dict(kv.split("=") for kv in m.group(1).strip(";").split(";"))
    assert int(vals["n_images"]) == n_img
    widths = [int(v) for k, v in vals.items() if re.fullmatch(r"w\d+", k)]
    assert len(widths) == n_img and all(w > 0 for w in widths), vals
    assert int(vals["results_rows"]) == 3      # global σ, κ and the combined single-curve σ
