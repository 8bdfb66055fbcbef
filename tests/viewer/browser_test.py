#!/usr/bin/env python3
"""Real-browser test of the viewer page (docs/viewer.md) against a live `tinviz view --demo`.

    python3 tests/viewer/browser_test.py --tinviz build/tinviz --out DIR

Starts the server on a free port, opens the page in headless Chromium (Debian's chromium,
chromium-driver and python3-selenium), and checks with real mouse input:
  (a) a drag in the combined view orbits the camera and changes the image; W flies the eye
      1/100 of the box diagonal forward; R brings back the default camera;
  (b) dragging a Bezier control point of channel 0's histogram changes channel 0's view and
      leaves channel 1's view as it was (both re-rendered, compared at full quality);
  (c) "add key frame" makes the count 1 and GET /api/path holds 1 key frame;
  (d) the combined, overview and channel images are not black;
  (e) screenshots DIR/viewer.png and DIR/viewer-after-edit.png (whole page);
  (f) SIGINT stops the server with exit status 0;
  (g) render mode: MIP chosen in the render panel's select changes the combined image (and
      reaches the scene); composite brings the same image back; channel 0 set to "iso surface"
      shows its iso-value row, and the slider's value reaches channels[0].iso_value
      (screenshot DIR/viewer-iso.png);
  (h) clipping: ticking the clip plane empties part of the combined image (pixels become
      background, none becomes lit), flip keeps the other side, a crop box with x from ≥ x to
      is refused by the server and its message is shown, and unticking brings the image back;
      screenshots DIR/viewer-mip.png and DIR/viewer-clip.png;
  (i) stored levels: the demo shows no "the store's levels" switch; a second viewer on an
      OME-Zarr store with a coarser level shows it, and with level of detail on, unticking it
      changes the image (the pyramid built instead of read) and ticking it brings the image back
      (screenshot DIR/viewer-stored-levels.png);
plus: a value the server rejects (render width 0) shows its 4xx error in the error line and
the field is re-synced, and the page raised no script errors.
Prints what it checked; on any failure one line "FAIL: reason" and exit status 1.
"""
import argparse
import base64
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request

# Debian's python3-selenium is in /usr/lib/python3/dist-packages, which a pyenv or venv
# python3 earlier on PATH does not see: run again with the system interpreter then.
try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select
except ImportError:
    if (os.path.exists('/usr/bin/python3') and not os.environ.get('TINVIZ_BROWSER_TEST_REEXEC')
            and os.path.realpath(sys.executable) != os.path.realpath('/usr/bin/python3')):
        os.environ['TINVIZ_BROWSER_TEST_REEXEC'] = '1'
        os.execv('/usr/bin/python3', ['/usr/bin/python3'] + sys.argv)
    print('FAIL: selenium is not installed (apt-get install python3-selenium chromium chromium-driver)')
    sys.exit(1)


class Failure(Exception):
    pass


def check(condition, reason):
    if not condition:
        raise Failure(reason)


def log(msg):
    print(msg, flush=True)


# ---- the server ----

class Server:
    """`tinviz view INPUTS --port 0` (the demo by default); its output is read by threads so a full
    pipe never blocks it. bench/viewer_latency.py starts it on real stacks too."""

    def __init__(self, tinviz, inputs=('--demo',)):
        self.proc = subprocess.Popen([tinviz, 'view', *inputs, '--port', '0'], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
        self.lines = {'stdout': [], 'stderr': []}
        self.lock = threading.Lock()
        for name in ('stdout', 'stderr'):
            threading.Thread(target=self._read, args=(name, getattr(self.proc, name)), daemon=True).start()

    def _read(self, name, stream):
        for line in stream:
            with self.lock:
                self.lines[name].append(line.rstrip('\n'))

    def url(self, timeout):
        """The first http://…/ printed on stdout (docs/viewer.md: "tinviz: open http://127.0.0.1:PORT/")."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            with self.lock:
                for line in self.lines['stdout']:
                    m = re.search(r'http://\S+/', line)
                    if m:
                        return m.group(0)
                on_stderr = [l for l in self.lines['stderr'] if re.search(r'http://\S+/', l)]
            if self.proc.poll() is not None:
                raise Failure(f'tinviz view exited with status {self.proc.returncode} before printing its URL: '
                              + ' | '.join(self.output()[-5:]))
            time.sleep(0.05)
        hint = f' (it printed it on stderr instead: {on_stderr[0]!r})' if on_stderr else ''
        raise Failure(f'tinviz view printed no URL on stdout within {timeout} s{hint}')

    def output(self):
        with self.lock:
            return self.lines['stdout'] + self.lines['stderr']

    def stop(self, timeout):
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
            raise Failure(f'tinviz view did not exit within {timeout} s of SIGINT')


def get_json(url):
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


# ---- the browser ----

def start_browser():
    opts = webdriver.ChromeOptions()
    for arg in ('--headless=new', '--no-sandbox', '--disable-gpu', '--window-size=1600,1200',
                '--disable-dev-shm-usage', '--force-device-scale-factor=1'):
        opts.add_argument(arg)
    if os.path.exists('/usr/bin/chromium'):
        opts.binary_location = '/usr/bin/chromium'
    service = Service('/usr/bin/chromedriver') if os.path.exists('/usr/bin/chromedriver') else Service()
    driver = webdriver.Chrome(service=service, options=opts)
    driver.set_page_load_timeout(20)
    driver.set_script_timeout(20)
    return driver


def wait_for(driver, script, timeout, what):
    """Polls a JavaScript expression until it is truthy; returns its value."""
    deadline = time.time() + timeout
    while True:
        value = driver.execute_script(f'return ({script});')
        if value:
            return value
        if time.time() > deadline:
            raise Failure(f'timed out after {timeout} s waiting for {what}')
        time.sleep(0.05)


def settle(driver, timeout=20):
    try:
        wait_for(driver, 'window.tinviz && window.tinviz.settled', timeout,
                 'the page to settle (every view at full quality of the newest scene)')
    except Failure as e:
        last = driver.execute_script('return window.tinviz && window.tinviz.lastError;')
        raise Failure(f'{e}; last error on the page: {last}' if last else str(e)) from None


# Pixel statistics of an <img> as displayed (drawn into a canvas: blob URLs are same-origin),
# optionally kept under a name for a later comparison.
STATS_JS = """
const img = document.getElementById(arguments[0]);
if (!img || !img.naturalWidth) return null;
const c = document.createElement('canvas');
c.width = img.naturalWidth; c.height = img.naturalHeight;
const g = c.getContext('2d');
g.drawImage(img, 0, 0);
const d = g.getImageData(0, 0, c.width, c.height).data;
window.__snaps = window.__snaps || {};
if (arguments[1]) window.__snaps[arguments[1]] = {w: c.width, h: c.height, d: d};
let sum = 0, max = 0;
for (let i = 0; i < d.length; i += 4) {
  sum += d[i] + d[i + 1] + d[i + 2];
  max = Math.max(max, d[i], d[i + 1], d[i + 2]);
}
return {w: c.width, h: c.height, mean: sum / (d.length / 4 * 3), max: max};
"""

# Difference between a kept snapshot and the image now displayed.
DIFF_JS = """
const snap = window.__snaps[arguments[1]];
const img = document.getElementById(arguments[0]);
const c = document.createElement('canvas');
c.width = img.naturalWidth; c.height = img.naturalHeight;
if (c.width !== snap.w || c.height !== snap.h) return {sizeChanged: true, meanAbsDiff: 255, maxDiff: 255, changedFraction: 1};
const g = c.getContext('2d');
g.drawImage(img, 0, 0);
const d = g.getImageData(0, 0, c.width, c.height).data, e = snap.d;
let sum = 0, max = 0, changed = 0;
for (let i = 0; i < d.length; i += 4) {
  let px = 0;
  for (let k = 0; k < 3; ++k) { const x = Math.abs(d[i + k] - e[i + k]); sum += x; if (x > max) max = x; if (x > px) px = x; }
  if (px > 2) changed++;
}
return {meanAbsDiff: sum / (d.length / 4 * 3), maxDiff: max, changedFraction: changed / (d.length / 4)};
"""


# Background pixels of the displayed image (the scene's background is black: every component
# <= 2 of 255), and, against a kept snapshot, the pixels that were lit and are background now
# and those that were background and are lit now (> 8: clipping only removes samples, so a
# ray that showed nothing cannot show something).
BACKGROUND_JS = """
const img = document.getElementById(arguments[0]);
const c = document.createElement('canvas');
c.width = img.naturalWidth; c.height = img.naturalHeight;
const g = c.getContext('2d');
g.drawImage(img, 0, 0);
const d = g.getImageData(0, 0, c.width, c.height).data;
const snap = arguments[1] ? window.__snaps[arguments[1]] : null;
let bg = 0, emptied = 0, lit = 0;
const n = d.length / 4;
for (let i = 0; i < d.length; i += 4) {
  const m = Math.max(d[i], d[i + 1], d[i + 2]);
  if (m <= 2) bg++;
  if (snap) {
    const m0 = Math.max(snap.d[i], snap.d[i + 1], snap.d[i + 2]);
    if (m0 > 8 && m <= 2) emptied++;
    if (m0 <= 2 && m > 8) lit++;
  }
}
return {background: bg / n, emptied: emptied / n, lit: lit / n};
"""


def background(driver, element_id, kept=None):
    return driver.execute_script(BACKGROUND_JS, element_id, kept)


def scene_version(driver):
    return driver.execute_script('return window.tinviz.sceneVersion;')


def settle_after(driver, version, what):
    """Waits for a frame of a scene newer than `version`, then for the page to settle."""
    wait_for(driver, f'window.tinviz.sceneVersion > {version}', 20, what)
    settle(driver)


def image_stats(driver, element_id, keep=None):
    stats = driver.execute_script(STATS_JS, element_id, keep)
    check(stats is not None, f'#{element_id} shows no image')
    return stats


def image_diff(driver, element_id, kept):
    return driver.execute_script(DIFF_JS, element_id, kept)


def screenshot(driver, path):
    """The whole page, beyond the window too (Chrome DevTools), else the window."""
    try:
        m = driver.execute_cdp_cmd('Page.getLayoutMetrics', {})
        size = m.get('cssContentSize') or m['contentSize']
        # Captured beyond the viewport the page has no scroll bar, so it lays out at the
        # window's full width: clip to that, not to the content width measured beside one.
        width = max(math.ceil(size['width']), driver.execute_script('return window.innerWidth;'))
        shot = driver.execute_cdp_cmd('Page.captureScreenshot', {
            'format': 'png', 'captureBeyondViewport': True,
            'clip': {'x': 0, 'y': 0, 'width': width, 'height': math.ceil(size['height']), 'scale': 1}})
        with open(path, 'wb') as f:
            f.write(base64.b64decode(shot['data']))
    except Exception:  # noqa: BLE001 - older drivers: the visible window is still worth having
        driver.save_screenshot(path)
    check(os.path.getsize(path) > 1000, f'screenshot {path} is empty')


def scroll_into_view(driver, element):
    # Pointer actions do not scroll: bring the element fully into the window first.
    driver.execute_script('arguments[0].scrollIntoView({block: "center", inline: "nearest"});', element)
    time.sleep(0.05)


def camera(driver):
    return driver.execute_script('return window.tinviz.camera;')


def dist(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


# ---- the checks ----

def close(driver, server):
    """Quits the browser and stops the server (SIGINT); returns the server's exit status."""
    if driver is not None:
        try:
            driver.quit()
        except Exception:  # noqa: BLE001
            pass
    if server.proc.poll() is None:
        return server.stop(timeout=20)
    return server.proc.returncode


def run(args):
    os.makedirs(args.out, exist_ok=True)
    t_start = time.time()
    server = Server(args.tinviz)
    driver = None
    try:
        url = server.url(timeout=45)
        log(f'server: {url}')
        driver = start_browser()
        driver.get(url)
        wait_for(driver, 'window.tinviz && window.tinviz.ready', 30, 'the first full frame of the combined view')
        settle(driver)
        channels = driver.execute_script('return window.tinviz.channelCount;')
        check(channels >= 2, f'the page shows {channels} channel panels; the demo has 3')
        info = get_json(url + 'api/info')
        extent = info['extent_um']
        diag = math.sqrt(sum(e * e for e in extent))
        log(f'page ready after {time.time() - t_start:.1f} s: {channels} channels, status "{driver.find_element(By.ID, "status").text}"')

        # (d) not black
        for element_id in ['combined', 'overview'] + [f'channel-view-{i}' for i in range(channels)]:
            s = image_stats(driver, element_id)
            check(s['mean'] > 0.25 and s['max'] > 32,
                  f'#{element_id} is (nearly) black: mean {s["mean"]:.2f}, max {s["max"]} of 255')
            log(f'(d) #{element_id}: {s["w"]}x{s["h"]}, mean {s["mean"]:.2f}, max {s["max"]}: not black')

        # (e) first screenshot
        screenshot(driver, os.path.join(args.out, 'viewer.png'))
        log(f'(e) wrote {os.path.join(args.out, "viewer.png")}')

        # (a) orbit by dragging the combined view
        combined = driver.find_element(By.ID, 'combined')
        scroll_into_view(driver, combined)
        cam0 = camera(driver)
        image_stats(driver, 'combined', 'before-orbit')
        frames0 = driver.execute_script('return window.tinviz.framesShown;')
        chain = ActionChains(driver).move_to_element(combined).click_and_hold()
        for _ in range(8):
            chain.move_by_offset(18, 6).pause(0.05)
        chain.release().perform()
        cam1 = camera(driver)
        moved = dist(cam0['eye'], cam1['eye'])
        check(moved > 1e-3, f'dragging #combined did not move the eye ({cam0["eye"]} -> {cam1["eye"]})')
        check(dist(cam0['look_at'], cam1['look_at']) < 1e-6 * max(1.0, diag),
              'orbiting moved the look-at point (it orbits about it)')
        settle(driver)
        d = image_diff(driver, 'combined', 'before-orbit')
        check(d['meanAbsDiff'] > 0.2 and d['changedFraction'] > 0.005,
              f'the combined image did not change after the orbit (mean |diff| {d["meanAbsDiff"]:.3f}, '
              f'{100 * d["changedFraction"]:.2f} % of pixels changed)')
        lat = driver.execute_script('return window.tinviz.latency;')
        frames = driver.execute_script('return window.tinviz.framesShown;') - frames0
        check(lat['lastFullMs'] is not None, 'no full frame was attributed to the drag (latency.lastFullMs is null)')
        q = driver.execute_script('return window.tinviz.quality;')
        check(q == 'full', f'after the drag the combined view shows {q!r}, not "full"')
        log(f'(a) drag: eye moved {moved:.2f} µm about look_at; combined image changed (mean |diff| '
            f'{d["meanAbsDiff"]:.2f}, {100 * d["changedFraction"]:.1f} % of pixels); {frames} frames shown; '
            f'latency preview {lat["lastPreviewMs"]} ms, full {lat["lastFullMs"]} ms')

        # (a) keys: W flies forward by diag/100; R resets to the default camera
        before = camera(driver)
        ActionChains(driver).send_keys('w').perform()
        after = camera(driver)
        fwd = [b - a for a, b in zip(before['eye'], before['look_at'])]
        n = math.sqrt(sum(x * x for x in fwd))
        step = [b - a for a, b in zip(before['eye'], after['eye'])]
        along = sum(s * f / n for s, f in zip(step, fwd))
        check(abs(along - diag / 100) < 1e-3 * diag and abs(dist(before['eye'], after['eye']) - diag / 100) < 1e-3 * diag,
              f'W moved the eye {step}, expected {diag / 100:.4f} µm along the view')
        settle(driver)
        log(f'(a) keys: W flew {along:.4f} µm forward (diag/100 = {diag / 100:.4f})')

        # (a) wheel: dolly towards look_at
        before = camera(driver)
        ActionChains(driver).scroll_from_origin(ScrollOrigin.from_element(combined), 0, -200).perform()
        after = wait_for(driver, f'window.tinviz.camera.eye[0] !== {before["eye"][0]} && window.tinviz.camera', 5,
                         'the wheel to move the eye')
        d_before = dist(before['eye'], before['look_at'])
        d_after = dist(after['eye'], after['look_at'])
        fwd_before = [(b - a) / d_before for a, b in zip(before['eye'], before['look_at'])]
        step = [b - a for a, b in zip(before['eye'], after['eye'])]
        along = sum(x * f for x, f in zip(step, fwd_before))
        check(along > 0 and abs(along - dist(before['eye'], after['eye'])) < 1e-6 * diag,
              f'the wheel did not move the eye straight towards look_at (moved {step})')
        check(d_after < d_before or dist(before['look_at'], after['look_at']) > 0,
              'the wheel neither shortened the distance to look_at nor pushed look_at ahead')
        settle(driver)
        log(f'(a) wheel: the eye dollied {along:.3f} µm along the view (distance to look_at {d_before:.2f} -> {d_after:.2f})')

        # (a) shift-drag: pan, eye and look_at move together
        before = camera(driver)
        (ActionChains(driver).key_down(Keys.SHIFT).move_to_element(combined).click_and_hold()
         .move_by_offset(30, 0).pause(0.05).move_by_offset(30, 10).release().key_up(Keys.SHIFT).perform())
        after = camera(driver)
        de = [b - a for a, b in zip(before['eye'], after['eye'])]
        dl = [b - a for a, b in zip(before['look_at'], after['look_at'])]
        check(math.sqrt(sum(x * x for x in de)) > 1e-3 and dist(de, dl) < 1e-6 * diag,
              f'shift-drag did not pan (eye moved {de}, look_at moved {dl})')
        settle(driver)
        log(f'(a) shift-drag: panned eye and look_at together by {math.sqrt(sum(x * x for x in de)):.3f} µm')

        ActionChains(driver).send_keys('r').perform()
        wait_for(driver, f'window.tinviz.camera && Math.hypot(...window.tinviz.camera.eye.map((x, i) => x - {json.dumps(cam0["eye"])}[i])) < {1e-3 * diag}',
                 10, 'R to bring back the default camera')
        settle(driver)
        log('(a) R: the default camera is back')

        # (b) drag a control point of channel 0's histogram
        hist = get_json(url + 'api/histogram?channel=0')
        points = driver.execute_script('return window.tinviz.controlPoints(0);')
        check(points and len(points) == len(hist['control_points']),
              f'histogram-0 shows {points} but the server has {hist["control_points"]}')
        index = len(points) - 1
        y0 = points[index][1]
        dy = -80 if y0 < 0.5 else 80
        pix = driver.execute_script('return window.tinviz.controlPointPixel(0, arguments[0]);', index)
        canvas = driver.find_element(By.ID, 'histogram-0')
        scroll_into_view(driver, canvas)
        image_stats(driver, 'channel-view-0', 'ch0')
        image_stats(driver, 'channel-view-1', 'ch1')
        ver0 = driver.execute_script('return window.tinviz.shown("channel-1").version;')
        # Selenium 4 offsets are from the element's centre.
        ox = round(pix['x'] - pix['width'] / 2)
        oy = round(pix['y'] - pix['height'] / 2)
        chain = ActionChains(driver).move_to_element_with_offset(canvas, ox, oy).click_and_hold()
        for _ in range(4):
            chain.move_by_offset(0, dy // 4).pause(0.05)
        chain.release().perform()
        settle(driver)
        hist1 = get_json(url + 'api/histogram?channel=0')
        check(hist1['transfer'] == 'bezier', f'after the edit channel 0 is still a {hist1["transfer"]} transfer function')
        y1 = hist1['control_points'][index][1]
        check(abs(y1 - y0) > 0.2, f'control point {index} of channel 0 went from y {y0} to {y1} on the server')
        check(abs(hist1['control_points'][index][0] - points[index][0]) <= 1,
              f'a vertical drag moved control point {index} in x ({points[index][0]} -> {hist1["control_points"][index][0]})')
        d0 = image_diff(driver, 'channel-view-0', 'ch0')
        d1 = image_diff(driver, 'channel-view-1', 'ch1')
        ver1 = driver.execute_script('return window.tinviz.shown("channel-1").version;')
        check(d0['meanAbsDiff'] > 0.2 and d0['changedFraction'] > 0.002,
              f'channel 0\'s view did not change with its transfer function (mean |diff| {d0["meanAbsDiff"]:.3f})')
        check(ver1 > ver0, f'channel 1\'s view was not re-rendered (scene version {ver0} -> {ver1})')
        check(d1['maxDiff'] <= 2 and d1['meanAbsDiff'] < 0.05,
              f'channel 1\'s view changed when channel 0\'s curve did (max |diff| {d1["maxDiff"]}, mean {d1["meanAbsDiff"]:.4f})')
        log(f'(b) histogram-0 point {index}: opacity {y0} -> {y1}; channel-0 view changed (mean |diff| '
            f'{d0["meanAbsDiff"]:.2f}); channel-1 view re-rendered (v{ver0} -> v{ver1}) and unchanged (max |diff| {d1["maxDiff"]})')

        # (c) add a key frame
        check(len(get_json(url + 'api/path').get('keyframes', [])) == 0, 'the fresh server already has key frames')
        driver.find_element(By.ID, 'add-keyframe').click()
        wait_for(driver, 'window.tinviz.keyframeCount === 1 && document.getElementById("keyframe-count").textContent.trim() === "1"',
                 10, 'the key-frame count to become 1')
        path = get_json(url + 'api/path')
        check(len(path.get('keyframes', [])) == 1, f'GET /api/path has {len(path.get("keyframes", []))} key frames, expected 1')
        log('(c) add key frame: count 1 on the page, 1 key frame in GET /api/path')

        # A rejected value: the server's 4xx error is shown and the page re-syncs.
        width = driver.find_element(By.ID, 'r-width')
        driver.execute_script('const e = arguments[0]; e.value = "0"; e.dispatchEvent(new Event("change"));', width)
        msg = wait_for(driver, '!document.getElementById("error").hidden && document.getElementById("error").textContent', 10,
                       'the error line after render width 0')
        wait_for(driver, 'document.getElementById("r-width").value !== "0"', 10, 'the width field to be re-synced from the server')
        log(f'error line: "{msg}"; width field re-synced to {width.get_attribute("value")}')
        driver.find_element(By.ID, 'error').click()
        settle(driver)

        # Render settings reach the server: adaptive sampling from the select, still an image.
        sampling = driver.find_element(By.ID, 'r-sampling')
        driver.execute_script('const e = arguments[0]; e.value = "adaptive"; e.dispatchEvent(new Event("change"));',
                              sampling)
        wait_for(driver, 'window.tinviz.settled && window.tinviz.sceneVersion > 0', 20, 'the adaptive frame')
        settle(driver)
        check(get_json(url + 'api/scene')['render'].get('sampling') == 'adaptive',
              'the sampling select did not set render.sampling')
        stats = image_stats(driver, 'combined')
        check(stats['mean'] > 0.25, f'the adaptive combined image is black (mean {stats["mean"]:.2f})')
        log(f'render settings: sampling "adaptive" reached the scene; combined mean {stats["mean"]:.2f}')

        # Level of detail from the render panel. The demo's voxels are no larger than a pixel at
        # 512², so on at bias 0 is the same image; bias 2 starts the coarser levels 4× nearer
        # and changes it; off again is the image of before, exactly.
        lod_box = driver.find_element(By.ID, 'r-lod')
        lod_bias = driver.find_element(By.ID, 'r-lod-bias')
        check(not driver.find_element(By.ID, 'r-stored-levels-tick').is_displayed(),
              'the demo, which stores no levels, shows the store\'s levels switch')
        scroll_into_view(driver, lod_box)
        image_stats(driver, 'combined', 'before-lod')
        v = scene_version(driver)
        lod_box.click()
        settle_after(driver, v, 'the level-of-detail frame')
        check(get_json(url + 'api/scene')['render'].get('lod') == 'on', 'the detail checkbox did not set render.lod')
        d = image_diff(driver, 'combined', 'before-lod')
        check(d['maxDiff'] == 0, f'level of detail at bias 0 changed the demo at 512² (max |diff| {d["maxDiff"]})')
        v = scene_version(driver)
        driver.execute_script('const e = arguments[0]; e.value = "2"; e.dispatchEvent(new Event("change"));', lod_bias)
        settle_after(driver, v, 'the frame at bias 2')
        check(get_json(url + 'api/scene')['render'].get('lod_bias') == 2, 'the bias field did not set render.lod_bias')
        d_bias = image_diff(driver, 'combined', 'before-lod')
        check(d_bias['meanAbsDiff'] > 0.1 and d_bias['changedFraction'] > 0.01,
              f'bias 2 did not change the image (mean |diff| {d_bias["meanAbsDiff"]:.3f})')
        check(image_stats(driver, 'combined')['mean'] > 0.25, 'the combined image at bias 2 is black')
        v = scene_version(driver)
        driver.execute_script('const e = arguments[0]; e.value = ""; e.dispatchEvent(new Event("change"));', lod_bias)
        settle_after(driver, v, 'the frame at the default bias')
        v = scene_version(driver)
        lod_box.click()
        settle_after(driver, v, 'the frame with level of detail off')
        r = get_json(url + 'api/scene')['render']
        check(r.get('lod') == 'off' and r.get('lod_bias') == 0,
              f'the detail fields did not go back: lod {r.get("lod")!r}, bias {r.get("lod_bias")!r}')
        d = image_diff(driver, 'combined', 'before-lod')
        check(d['maxDiff'] == 0, f'level of detail off again is not the image of before (max |diff| {d["maxDiff"]})')
        log(f'render settings: level of detail on (the same image at bias 0), bias 2 (mean |diff| '
            f'{d_bias["meanAbsDiff"]:.2f}, {100 * d_bias["changedFraction"]:.1f} % of pixels), off (the image of before)')

        # (g) render mode: MIP from the render panel's select.
        mode = driver.find_element(By.ID, 'r-mode')
        scroll_into_view(driver, mode)
        image_stats(driver, 'combined', 'composite')
        v = scene_version(driver)
        Select(mode).select_by_value('mip')
        settle_after(driver, v, 'the MIP frame')
        mode_on_server = get_json(url + 'api/scene')['render'].get('mode')
        check(mode_on_server == 'mip', f'the mode select set render.mode to {mode_on_server!r}, not "mip"')
        d = image_diff(driver, 'combined', 'composite')
        check(d['meanAbsDiff'] > 0.5 and d['changedFraction'] > 0.02,
              f'the combined image did not change with MIP (mean |diff| {d["meanAbsDiff"]:.3f}, '
              f'{100 * d["changedFraction"]:.2f} % of pixels changed)')
        s = image_stats(driver, 'combined')
        check(s['max'] > 32, f'the MIP image is (nearly) black: max {s["max"]}')
        screenshot(driver, os.path.join(args.out, 'viewer-mip.png'))
        log(f'(g) MIP: render.mode "mip" on the server; combined image changed (mean |diff| {d["meanAbsDiff"]:.2f}, '
            f'{100 * d["changedFraction"]:.1f} % of pixels); wrote {os.path.join(args.out, "viewer-mip.png")}')
        v = scene_version(driver)
        Select(mode).select_by_value('composite')
        settle_after(driver, v, 'the composite frame')
        d = image_diff(driver, 'combined', 'composite')
        # The same scene again: the same pixels, exactly.
        check(d['maxDiff'] == 0, f'composite again is not the composite image of before (max |diff| {d["maxDiff"]})')
        log('(g) composite again: the image of before, max |diff| 0')

        # (g) channel 0 as an iso surface: its iso row appears; the slider sets iso_value.
        ch_mode = driver.find_element(By.ID, 'ch-mode-0')
        scroll_into_view(driver, ch_mode)
        check(not driver.find_element(By.ID, 'ch-iso-0').is_displayed(), 'the iso row shows for a composite channel')
        v = scene_version(driver)
        Select(ch_mode).select_by_value('iso')
        settle_after(driver, v, 'the frame with channel 0 as iso')
        sc = get_json(url + 'api/scene')
        check(sc['channels'][0].get('mode') == 'iso' and 'mode' not in sc['channels'][1],
              f'channel modes on the server: {[c.get("mode") for c in sc["channels"]]}, expected iso for channel 0 only')
        slider = driver.find_element(By.ID, 'ch-iso-slider-0')
        check(slider.is_displayed(), 'channel 0 is in iso mode but its iso row is hidden')
        v = scene_version(driver)
        slider.click()  # focus (the middle of the window, where it already is)
        for _ in range(3):
            slider.send_keys(Keys.ARROW_RIGHT)
        settle_after(driver, v, 'the frame for the new iso value')
        page_iso = float(slider.get_attribute('value'))
        server_iso = get_json(url + 'api/scene')['channels'][0].get('iso_value')
        check(server_iso is not None and abs(server_iso - page_iso) < 1e-6,
              f'the iso slider shows {page_iso} but channels[0].iso_value is {server_iso}')
        screenshot(driver, os.path.join(args.out, 'viewer-iso.png'))
        log(f'(g) channel 0 iso: the iso row shows; slider {page_iso} = channels[0].iso_value {server_iso}; '
            f'wrote {os.path.join(args.out, "viewer-iso.png")}')
        v = scene_version(driver)
        Select(ch_mode).select_by_value('')
        settle_after(driver, v, 'channel 0 back to "as scene"')
        check('mode' not in get_json(url + 'api/scene')['channels'][0], '"as scene" did not remove channels[0].mode')
        check(not driver.find_element(By.ID, 'ch-iso-0').is_displayed(), 'the iso row still shows after "as scene"')

        # (h) the clip plane: across x through the box's centre, x > centre kept.
        enable = driver.find_element(By.ID, 'clip-enable')
        scroll_into_view(driver, enable)
        image_stats(driver, 'combined', 'unclipped')
        bg0 = background(driver, 'combined')['background']
        v = scene_version(driver)
        enable.click()
        settle_after(driver, v, 'the clipped frame')
        planes = get_json(url + 'api/scene')['render'].get('clip_planes')
        centre = [e / 2 for e in extent]
        check(planes and len(planes) == 1 and planes[0]['normal'] == [1, 0, 0]
              and dist(planes[0]['point'], centre) < 1e-4,
              f'ticking the plane set render.clip_planes to {planes}, expected x through the centre {centre}')
        b = background(driver, 'combined', 'unclipped')
        check(b['background'] > bg0 + 0.05 and b['emptied'] > 0.05,
              f'the clip plane emptied too little of the image (background {100 * bg0:.1f} % -> '
              f'{100 * b["background"]:.1f} %, {100 * b["emptied"]:.1f} % of pixels lit before are background now)')
        check(b['lit'] < 0.001, f'{100 * b["lit"]:.2f} % of the pixels were background and are lit after clipping')
        screenshot(driver, os.path.join(args.out, 'viewer-clip.png'))
        log(f'(h) clip plane {planes[0]}: background {100 * bg0:.1f} % -> {100 * b["background"]:.1f} % of the image '
            f'({100 * b["emptied"]:.1f} % emptied, {100 * b["lit"]:.2f} % newly lit); wrote '
            f'{os.path.join(args.out, "viewer-clip.png")}')
        image_stats(driver, 'combined', 'clipped')
        v = scene_version(driver)
        driver.find_element(By.ID, 'clip-flip').click()
        settle_after(driver, v, 'the flipped clip frame')
        planes = get_json(url + 'api/scene')['render'].get('clip_planes')
        check(planes and planes[0]['normal'] == [-1, 0, 0], f'flip set the planes to {planes}, expected normal [-1, 0, 0]')
        b = background(driver, 'combined', 'unclipped')
        d = image_diff(driver, 'combined', 'clipped')
        check(b['emptied'] > 0.05 and b['lit'] < 0.001 and d['changedFraction'] > 0.05,
              f'flip: {100 * b["emptied"]:.1f} % emptied, {100 * b["lit"]:.2f} % newly lit, '
              f'{100 * d["changedFraction"]:.1f} % changed from the first side')
        log(f'(h) flip: normal [-1, 0, 0]; {100 * b["emptied"]:.1f} % of the unclipped image emptied, '
            f'{100 * d["changedFraction"]:.1f} % differs from the other side')

        # (h) a bad crop box (x from = the extent, not below x to): the server's message, no change.
        before = get_json(url + 'api/scene')
        x0 = driver.find_element(By.ID, 'crop-x0')
        scroll_into_view(driver, x0)
        x0.send_keys(Keys.CONTROL, 'a')
        x0.send_keys(str(extent[0]), Keys.TAB)
        msg = wait_for(driver, '!document.getElementById("error").hidden && document.getElementById("error").textContent', 10,
                       'the error line after a crop with x from = x to')
        check('render.crop' in msg and 'X0' in msg and 'must be below X1' in msg and msg.count('\n') == 0,
              f'the error line for a bad crop box says "{msg}"')
        wait_for(driver, 'Number(document.getElementById("crop-x0").value) === 0', 10,
                 'the crop field to be re-synced from the server')
        check(get_json(url + 'api/scene') == before, 'a refused crop box changed the scene')
        driver.find_element(By.ID, 'error').click()
        settle(driver)
        log(f'(h) bad crop: error line "{msg}"; the scene unchanged, x from re-synced to 0')

        # (h) unticked: the unclipped image again, exactly.
        v = scene_version(driver)
        enable.click()
        settle_after(driver, v, 'the unclipped frame')
        check('clip_planes' not in get_json(url + 'api/scene')['render'], 'unticking the plane left clip_planes in the scene')
        d = image_diff(driver, 'combined', 'unclipped')
        check(d['maxDiff'] == 0, f'without the plane the image is not the unclipped one (max |diff| {d["maxDiff"]})')
        log('(h) plane off: render.clip_planes removed, the unclipped image back (max |diff| 0)')

        # (e) second screenshot
        screenshot(driver, os.path.join(args.out, 'viewer-after-edit.png'))
        log(f'(e) wrote {os.path.join(args.out, "viewer-after-edit.png")}')

        errors = driver.execute_script('return window.tinviz.errors;')
        check(not errors, f'the page raised script errors: {errors[:3]}')
        log('page: no script errors')
    finally:
        rc = close(driver, server)
    # (f) clean exit on SIGINT
    check(rc == 0, f'tinviz view exited with status {rc} after SIGINT: ' + ' | '.join(server.output()[-5:]))
    log(f'(f) SIGINT: tinviz view exited 0')
    log(f'PASS in {time.time() - t_start:.1f} s')


def write_store(folder):
    """An OME-Zarr store of two channels, its level 1 zarr's [::2] brightened (so that a frame
    shows whether it was read), written with Python's zarr."""
    import numpy as np
    import zarr
    # Voxels smaller than a pixel's footprint at 512², so that level of detail reads level 1.
    z, y, x = np.meshgrid(np.arange(16), np.arange(288), np.arange(384), indexing='ij')
    r2 = (x - 192) ** 2 + (y - 144) ** 2 + 400 * (z - 8) ** 2
    stack = np.stack([np.where(r2 < 120 ** 2, 160, 20) + (x * 7 + y * 13 + z * 5) % 23,
                      np.where(r2 < 60 ** 2, 200, 20) + (x * 5 + y * 3 + z * 11) % 19]).astype(np.uint8)
    half = np.minimum(stack[:, ::2, ::2, ::2].astype(int) + 60, 255).astype(np.uint8)
    root = zarr.open_group(folder, mode='w')
    datasets = []
    for i, (level, s) in enumerate([(stack, 0.3), (half, 0.6)]):
        root.create_dataset(str(i), data=level, chunks=(1,) + level.shape[1:])
        datasets.append({'path': str(i), 'coordinateTransformations': [{'type': 'scale', 'scale': [1, s, s, s]}]})
    axes = [{'name': 'c', 'type': 'channel'}] + [{'name': a, 'type': 'space', 'unit': 'micrometer'} for a in 'zyx']
    root.attrs['multiscales'] = [{'version': '0.4', 'axes': axes, 'datasets': datasets}]
    return folder


def run_stored_levels(args):
    """(i): the store's levels switch, on a viewer of an OME-Zarr store."""
    store = write_store(os.path.join(args.out, 'stored-levels.zarr'))
    server = Server(args.tinviz, inputs=(store,))
    driver = None
    try:
        url = server.url(timeout=45)
        driver = start_browser()
        driver.get(url)
        wait_for(driver, 'window.tinviz && window.tinviz.ready', 30, 'the first full frame of the store')
        settle(driver)
        tick = driver.find_element(By.ID, 'r-stored-levels-tick')
        box = driver.find_element(By.ID, 'r-stored-levels')
        check(tick.is_displayed(), 'a store with a coarser level shows no store\'s levels switch')
        check(box.is_selected(), 'the store\'s levels switch starts unticked; render.stored_levels is on by default')
        lod_box = driver.find_element(By.ID, 'r-lod')
        lod_bias = driver.find_element(By.ID, 'r-lod-bias')
        scroll_into_view(driver, lod_box)
        v = scene_version(driver)
        lod_box.click()
        settle_after(driver, v, 'the level-of-detail frame of the store')
        v = scene_version(driver)
        driver.execute_script('const e = arguments[0]; e.value = "2"; e.dispatchEvent(new Event("change"));', lod_bias)
        settle_after(driver, v, 'the store at bias 2')
        image_stats(driver, 'combined', 'stored')
        screenshot(driver, os.path.join(args.out, 'viewer-stored-levels.png'))
        v = scene_version(driver)
        box.click()
        settle_after(driver, v, 'the frame from the built pyramid')
        check(get_json(url + 'api/scene')['render'].get('stored_levels') == 'off',
              'unticking the switch did not set render.stored_levels off')
        d = image_diff(driver, 'combined', 'stored')
        check(d['meanAbsDiff'] > 0.1 and d['changedFraction'] > 0.01,
              f'the built pyramid gave the image of the stored level (mean |diff| {d["meanAbsDiff"]:.3f})')
        v = scene_version(driver)
        box.click()
        settle_after(driver, v, 'the frame from the stored level again')
        back = image_diff(driver, 'combined', 'stored')
        check(back['maxDiff'] == 0, f'the store\'s levels again are not the image of before (max |diff| {back["maxDiff"]})')
        errors = driver.execute_script('return window.tinviz.errors;')
        check(not errors, f'the page raised script errors on the store: {errors[:3]}')
        log(f'(i) stored levels: switch shown for the store (hidden for the demo); off changed the image '
            f'(mean |diff| {d["meanAbsDiff"]:.2f}, {100 * d["changedFraction"]:.1f} % of pixels), on brought it back')
    finally:
        close(driver, server)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--tinviz', required=True, help='the tinviz binary')
    ap.add_argument('--out', required=True, help='folder for the screenshots')
    args = ap.parse_args()
    try:
        run(args)
        run_stored_levels(args)
    except Failure as e:
        print(f'FAIL: {e}', flush=True)
        sys.exit(1)
    except Exception as e:  # noqa: BLE001 - a crash is a failure too, in one line
        print(f'FAIL: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ""}', flush=True)
        sys.exit(1)


if __name__ == '__main__':
    main()
