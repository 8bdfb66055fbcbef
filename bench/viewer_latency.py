#!/usr/bin/env python3
"""Latency of the viewer as the user sees it: from a camera change (a key press in the page) to
the first preview frame on screen, and to the full frame, in headless Chromium.

    python3 bench/viewer_latency.py --tinviz build/tinviz [--trials 12] [--screenshot F.png] [INPUT...]

With no INPUT it measures the demo phantom. For each trial it presses D (fly right) once in the
combined view, waits until the full frame of that camera is on screen, and reads the page's own
measurements (window.tinviz.latency, docs/viewer.md): input event -> preview image decoded and
shown; input event -> full image shown; and the full image counted from the moment the input
stopped (the page waits 150 ms of stillness before asking for full quality), together with the
server's render time of that full frame (X-Tinviz-Frame-Ms). Prints medians and the range; the
targets are preview <= 100 ms and full-after-stillness <= the frame's render time + 30 ms.
Benchmarks measure, they do not assert: the exit status is 0 whatever the numbers.
"""
import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'tests', 'viewer'))
import browser_test as page  # noqa: E402  (the browser test's server and browser helpers)

from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402


def measure(driver, trials):
    rows = []
    combined = driver.find_element(By.ID, 'combined')
    page.scroll_into_view(driver, combined)
    ActionChains(driver).move_to_element(combined).click().perform()  # focus the page, not a field
    page.settle(driver, 60)
    for _ in range(trials):
        shown = driver.execute_script('return window.tinviz.framesShown;')
        driver.execute_script('window.tinviz.latency = {lastPreviewMs: null, lastFullMs: null, '
                              'lastFullAfterStillMs: null};')
        ActionChains(driver).send_keys('d').perform()
        page.wait_for(driver, 'window.tinviz.latency.lastFullMs !== null && window.tinviz.settled', 60,
                      'the full frame after a key press')
        lat = driver.execute_script('return window.tinviz.latency;')
        rows.append({'preview': lat['lastPreviewMs'], 'full': lat['lastFullMs'],
                     'after_still': lat['lastFullAfterStillMs'],
                     'frame_ms': driver.execute_script('return window.tinviz.frameMs;'),
                     'shown': driver.execute_script('return window.tinviz.framesShown;') - shown})
        time.sleep(0.3)  # let the overview and channel views finish before the next input
        page.settle(driver, 60)
    return rows


def summary(name, values):
    values = [v for v in values if v is not None]
    if not values:
        return f'{name}: no samples'
    return f'{name}: median {statistics.median(values):.0f} ms (min {min(values):.0f}, max {max(values):.0f}, n {len(values)})'


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--tinviz', required=True)
    ap.add_argument('--trials', type=int, default=12)
    ap.add_argument('--screenshot', help='write a screenshot of the page after the trials')
    ap.add_argument('--server-log', help="write the server's output here (with SPDLOG_LEVEL=debug: every request)")
    ap.add_argument('inputs', nargs='*', help='stacks to view (default: --demo)')
    args = ap.parse_args()
    server = page.Server(args.tinviz, args.inputs or ['--demo'])
    driver = None
    try:
        url = server.url(120)
        driver = page.start_browser()
        driver.get(url)
        page.wait_for(driver, 'window.tinviz && window.tinviz.ready', 120, 'the first full frame')
        rows = measure(driver, args.trials)
        if args.screenshot:
            page.screenshot(driver, args.screenshot)
    finally:
        if driver:
            driver.quit()
        server.stop(30)
        if args.server_log:
            with open(args.server_log, 'w') as f:
                f.write('\n'.join(server.output()) + '\n')
    print(f'viewer latency, {" ".join(args.inputs) or "demo phantom"}, {args.trials} key presses:')
    print('  ' + summary('preview (input -> first preview on screen)', [r['preview'] for r in rows]))
    print('  ' + summary('full (input -> full frame on screen)', [r['full'] for r in rows]))
    print('  ' + summary('full after the input stopped', [r['after_still'] for r in rows]))
    print('  ' + summary("the full frame's render time (server)", [r['frame_ms'] for r in rows]))
    over = [r['after_still'] - r['frame_ms'] for r in rows if r['after_still'] is not None and r['frame_ms']]
    print('  ' + summary('full after stillness minus render time', over))


if __name__ == '__main__':
    main()
