"""Renders study reports in headless Chromium and reports what a reader would see.

Request (JSON file): {"pages": ["/abs/dir/index.html", ...]}. Answer: per page the title, every
img (id, complete, naturalWidth) and every video (id, readyState, size, duration, error code and
the red channel's spread over its first frame) as the browser loaded them, and the console
messages Chromium logged while loading (the page's own and those of resources that failed)."""

import html
import json
import os
import re
import subprocess
import sys
import tempfile

CHECK = """<!DOCTYPE html><html><head><meta charset="utf-8"></head><body>
<iframe id="f" src="index.html" width="1200" height="900"></iframe>
<script>
const f = document.getElementById('f');
// a video once it has a frame (or failed): its size, duration and the spread of that frame's
// pixels (0 for a blank frame)
function inspect(v) {
  return new Promise(resolve => {
    const done = () => {
      const out = {id: v.id, ready: v.readyState, width: v.videoWidth, height: v.videoHeight,
                   duration: v.duration, error: v.error ? v.error.code : 0, spread: null};
      try {
        const c = document.createElement('canvas');
        c.width = v.videoWidth;
        c.height = v.videoHeight;
        const g = c.getContext('2d');
        g.drawImage(v, 0, 0);
        const p = g.getImageData(0, 0, c.width, c.height).data;
        let lo = 255, hi = 0;
        for (let i = 0; i < p.length; i += 4) { lo = Math.min(lo, p[i]); hi = Math.max(hi, p[i]); }
        out.spread = hi - lo;
      } catch (e) { out.canvas_error = String(e); }
      resolve(out);
    };
    if (v.readyState >= 2 || v.error) done();
    else { v.addEventListener('loadeddata', done); v.addEventListener('error', done); }
  });
}
f.addEventListener('load', async () => {
  const d = f.contentDocument;
  const images = Array.from(d.querySelectorAll('img')).map(
      i => ({id: i.id, complete: i.complete, width: i.naturalWidth}));
  const videos = await Promise.all(Array.from(d.querySelectorAll('video')).map(inspect));
  const pre = document.createElement('pre');
  pre.id = 'result';
  pre.textContent = JSON.stringify({title: d.title, images: images, videos: videos});
  document.body.appendChild(pre);
});
</script></body></html>
"""


def render(page):
    folder = os.path.dirname(page)
    check = os.path.join(folder, "render-check.html")
    with open(check, "w") as f:
        f.write(CHECK)
    # a profile of its own, removed afterwards: none is left in the report folder
    with tempfile.TemporaryDirectory(prefix="tandem-chromium-") as profile:
        try:
            run = subprocess.run(
                ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                 "--allow-file-access-from-files", "--enable-logging=stderr", "--v=0",
                 "--virtual-time-budget=10000", "--user-data-dir=" + profile,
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
