"""Renders study reports in headless Chromium and reports what a reader would see.

Request (JSON file): {"pages": ["/abs/dir/index.html", ...]}. Answer: per page the title, every
img (id, complete, naturalWidth) as the browser loaded it, and the console messages Chromium
logged while loading (the page's own and those of resources that failed)."""

import html
import json
import os
import re
import subprocess
import sys

CHECK = """<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>
<iframe id="f" src="index.html" width="1200" height="900"></iframe>
<script>
const f = document.getElementById('f');
f.addEventListener('load', () => {
  const d = f.contentDocument;
  const images = Array.from(d.querySelectorAll('img')).map(
      i => ({id: i.id, complete: i.complete, width: i.naturalWidth}));
  const pre = document.createElement('pre');
  pre.id = 'result';
  pre.textContent = JSON.stringify({title: d.title, images: images});
  document.body.appendChild(pre);
});
</script></body></html>
"""


def render(page):
    folder = os.path.dirname(page)
    check = os.path.join(folder, "render-check.html")
    with open(check, "w") as f:
        f.write(CHECK)
    try:
        run = subprocess.run(
            ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--allow-file-access-from-files", "--enable-logging=stderr", "--v=0",
             "--virtual-time-budget=10000", "--user-data-dir=" + os.path.join(folder, ".chromium"),
             "--dump-dom", "file://" + check],
            capture_output=True, text=True, timeout=120)
    finally:
        os.remove(check)
    m = re.search(r'<pre id="result">(.*?)</pre>', run.stdout, re.S)
    console = [line for line in run.stderr.splitlines() if "CONSOLE" in line]
    result = json.loads(html.unescape(m.group(1))) if m else None
    return {"page": page, "exit_code": run.returncode, "result": result, "console": console,
            "stderr_tail": run.stderr[-2000:] if not m else ""}


def main():
    with open(sys.argv[1]) as f:
        request = json.load(f)
    answer = {"pages": [render(p) for p in request["pages"]]}
    with open(sys.argv[2], "w") as f:
        json.dump(answer, f)


if __name__ == "__main__":
    main()
