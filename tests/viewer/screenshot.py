#!/usr/bin/python3
"""Screenshots of the fingersynth viewer in headless Chromium, and a check of what they show.

Shoot (one Chromium per frame, each under `timeout`, killed on timeout):
  screenshot.py --html PAGE --frame N [--frame M ...] --out-dir DIR [--size 1280x720]
writes DIR/frame_N.png and DIR/frame_N.json (viewport rectangles, page title, console
messages). The page is opened as PAGE?frame=N&paused=1 and captured once it reports
window.fingersynthReady; a page that reports window.fingersynthError fails at once with
that message. Any request the page makes other than file:, data:, blob: fails the shot.

Check (the colour contract in clients/viewer/README.md):
  screenshot.py check PNG [PNG ...] [--red yes|no|any] [--min-hand N] [--min-collider N]
counts, in each viewport, pixels of the viewport's hand colour (orange: synthesized, blue:
captured), of the collider colour (green) and of the penetration colour (red), and fails
naming the frame and what is missing.

Standard library only (PNG decoded with zlib; Chromium driven over --remote-debugging-pipe).
Exit codes: 0 ok, 1 check failed or page error, 2 usage, 3 Chromium failed or timed out.
"""
import argparse
import base64
import collections
import json
import os
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

CHROMIUM = os.environ.get("FINGERSYNTH_CHROMIUM", "chromium")
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    # WebGL without a GPU: ANGLE on SwiftShader (software Vulkan), opted in explicitly.
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--hide-scrollbars", "--mute-audio", "--no-default-browser-check",
    "--disable-extensions", "--disable-dev-shm-usage",
]
TIMEOUT_S = 60


class ChromiumError(Exception):
    pass


class PageError(Exception):
    pass


# ------------------------------------------------------------------ Chromium over a pipe

class Browser:
    """Headless Chromium driven with the DevTools protocol over fds 3/4 (no sockets)."""

    def __init__(self, timeout):
        self.deadline = time.monotonic() + timeout - 5
        self.tmp = tempfile.mkdtemp(prefix="fingersynth-chromium-")
        self.log_path = os.path.join(self.tmp, "chromium.log")
        cmd_r, cmd_w = os.pipe()  # we write commands, Chromium reads fd 3
        res_r, res_w = os.pipe()  # Chromium writes fd 4, we read
        # Move the child's ends out of the way of 3/4 before dup2-ing them there.
        hi_cmd_r = fcntl_dup(cmd_r)
        hi_res_w = fcntl_dup(res_w)
        os.close(cmd_r)
        os.close(res_w)

        def child_fds():
            os.dup2(hi_cmd_r, 3)
            os.dup2(hi_res_w, 4)

        udd = os.path.join(self.tmp, "profile")
        os.mkdir(udd)
        args = ["timeout", "-k", "5", str(int(timeout)), CHROMIUM, *CHROMIUM_FLAGS,
                f"--user-data-dir={udd}", "--remote-debugging-pipe", "about:blank"]
        self.log = open(self.log_path, "wb")
        try:
            self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log,
                                         preexec_fn=child_fds, pass_fds=(3, 4), start_new_session=True)
        except OSError as e:
            raise ChromiumError(f"cannot start {CHROMIUM}: {e} (apt-get install -y chromium)")
        finally:
            os.close(hi_cmd_r)
            os.close(hi_res_w)
        self.w = cmd_w
        self.r = res_r
        self.buf = b""
        self.next_id = 0
        self.events = []

    def close(self):
        try:
            if self.proc.poll() is None:
                try:
                    self.send("Browser.close", timeout=3)
                except Exception:
                    pass
                try:
                    self.proc.wait(timeout=3)
                except subprocess.TimeoutExpired:
                    pass
        finally:
            # Whatever is left of the process group we started (helpers included) goes.
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            self.proc.wait()
            for fd in (self.w, self.r):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self.log.close()
            shutil.rmtree(self.tmp, ignore_errors=True)

    def log_tail(self, n=12):
        try:
            lines = Path(self.log_path).read_text(errors="replace").splitlines()
        except OSError:
            return ""
        lines = [l for l in lines if "unexpected operator" not in l and "dbus" not in l.lower()]
        return "\n".join(lines[-n:])

    def _read_message(self, until):
        while b"\0" not in self.buf:
            left = min(until, self.deadline) - time.monotonic()
            if left <= 0:
                raise ChromiumError("timed out waiting for Chromium")
            ready, _, _ = select.select([self.r], [], [], left)
            if not ready:
                continue
            chunk = os.read(self.r, 1 << 20)
            if not chunk:
                raise ChromiumError(f"Chromium exited (status {self.proc.poll()})")
            self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method, params=None, session=None, timeout=30):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        data = json.dumps(msg).encode() + b"\0"
        while data:
            n = os.write(self.w, data)
            data = data[n:]
        until = time.monotonic() + timeout
        while True:
            m = self._read_message(until)
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise ChromiumError(f"{method}: {m['error'].get('message')}")
                return m.get("result", {})
            if "method" in m:
                self.events.append(m)

    def drain_events(self):
        """Reads the events already sent, without waiting."""
        while True:
            if b"\0" not in self.buf:
                ready, _, _ = select.select([self.r], [], [], 0)
                if not ready:
                    return
                chunk = os.read(self.r, 1 << 20)
                if not chunk:
                    return
                self.buf += chunk
                continue
            m = self._read_message(time.monotonic() + 1)
            if "method" in m:
                self.events.append(m)


def fcntl_dup(fd):
    import fcntl
    return fcntl.fcntl(fd, fcntl.F_DUPFD, 10)


def describe_event(e):
    m, p = e["method"], e.get("params", {})
    if m == "Runtime.consoleAPICalled":
        args = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
        return f"console.{p.get('type')}: {args}"
    if m == "Runtime.exceptionThrown":
        d = p.get("exceptionDetails", {})
        return f"exception: {d.get('exception', {}).get('description') or d.get('text')}"
    if m == "Log.entryAdded":
        en = p.get("entry", {})
        return f"log.{en.get('level')}: {en.get('text')} {en.get('url', '')}".strip()
    return m


def shoot(html, frame, out_dir, size, timeout=TIMEOUT_S):
    """Opens the page at `frame`, waits for it to be ready, writes frame_N.png and frame_N.json."""
    width, height = size
    url = Path(html).resolve().as_uri() + f"?frame={frame}&paused=1"
    b = Browser(timeout)
    t0 = time.monotonic()
    try:
        target = b.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        sess = b.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for dom in ("Runtime.enable", "Page.enable", "Log.enable", "Network.enable"):
            b.send(dom, session=sess)
        b.send("Emulation.setDeviceMetricsOverride",
               {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session=sess)
        b.send("Page.navigate", {"url": url}, session=sess)
        probe = ("JSON.stringify({ready: window.fingersynthReady === true, error: window.fingersynthError || null,"
                 " title: document.title, layout: window.fingersynthViewer ? window.fingersynthViewer.layout() : null})")
        state = None
        while True:
            r = b.send("Runtime.evaluate", {"expression": probe, "returnByValue": True}, session=sess)
            value = r.get("result", {}).get("value")
            state = json.loads(value) if isinstance(value, str) else None
            if state and (state["ready"] or state["error"]):
                break
            if time.monotonic() > b.deadline - 2:
                raise ChromiumError(f"the page did not report ready within {time.monotonic() - t0:.0f} s "
                                    f"(title {state['title'] if state else '?'!r})")
            time.sleep(0.1)
        b.drain_events()
        messages = [describe_event(e) for e in b.events
                    if e["method"] in ("Runtime.consoleAPICalled", "Runtime.exceptionThrown", "Log.entryAdded")]
        requests = [e["params"]["request"]["url"] for e in b.events if e["method"] == "Network.requestWillBeSent"]
        remote = [u for u in requests if not u.startswith(("file:", "data:", "blob:", "about:", "chrome"))]
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if state["error"]:
            shot = b.send("Page.captureScreenshot", {"format": "png", "fromSurface": True}, session=sess)
            err_png = out_dir / f"frame_{frame}_error.png"
            err_png.write_bytes(base64.b64decode(shot["data"]))
            raise PageError(f"frame {frame}: the page shows an error (see {err_png}): {state['error']}")
        if remote:
            raise PageError(f"frame {frame}: the page made network requests: {remote[:5]}")
        shot = b.send("Page.captureScreenshot", {"format": "png", "fromSurface": True}, session=sess)
        png = out_dir / f"frame_{frame}.png"
        png.write_bytes(base64.b64decode(shot["data"]))
        info = {"frame": frame, "url": url, "size": [width, height], "title": state["title"],
                "layout": state["layout"], "console": messages, "seconds": round(time.monotonic() - t0, 2)}
        (out_dir / f"frame_{frame}.json").write_text(json.dumps(info, indent=1))
        return png, info
    except ChromiumError as e:
        tail = b.log_tail()
        raise ChromiumError(f"frame {frame}: {e}" + (f"\nChromium log:\n{tail}" if tail else ""))
    finally:
        b.close()


# ------------------------------------------------------------------ PNG and the colour check

def read_png(path):
    """Decodes an 8-bit RGB/RGBA (or grey) non-interlaced PNG: (width, height, channels, rows)."""
    data = Path(path).read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos, idat, header = 8, [], None
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    w, h, depth, ctype, _, _, interlace = header
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(ctype)
    if depth != 8 or channels is None or interlace:
        raise ValueError(f"{path}: unsupported PNG (bit depth {depth}, colour type {ctype}, interlace {interlace})")
    raw = zlib.decompress(b"".join(idat))
    stride = w * channels
    bpp = channels
    rows = []
    prev = bytes(stride)
    mask = (255).__and__
    for y in range(h):
        ftype = raw[y * (stride + 1)]
        line = raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)]
        if ftype == 0:
            cur = line
        elif ftype == 2:  # up
            cur = bytes(map(mask, map(int.__add__, line, prev)))
        elif ftype == 1:  # sub: a running sum per channel
            cur = bytearray(line)
            for i in range(bpp, stride):
                cur[i] = (cur[i] + cur[i - bpp]) & 255
            cur = bytes(cur)
        elif ftype == 3:  # average
            cur = bytearray(line)
            for i in range(stride):
                left = cur[i - bpp] if i >= bpp else 0
                cur[i] = (cur[i] + ((left + prev[i]) >> 1)) & 255
            cur = bytes(cur)
        elif ftype == 4:  # paeth
            cur = bytearray(line)
            for i in range(stride):
                a = cur[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (cur[i] + pred) & 255
            cur = bytes(cur)
        else:
            raise ValueError(f"{path}: bad PNG filter {ftype} in row {y}")
        rows.append(cur)
        prev = cur
    return w, h, channels, rows


# The colour contract (clients/viewer/src/colors.js): hue ranges in degrees, minimum
# saturation and value, robust to the shading of lit surfaces.
CLASSES = {
    "synthesized hand (orange #f0a040)": ((18, 48), 0.40, 0.22),
    "captured hand (blue #40a0f0)": ((192, 224), 0.40, 0.22),
    "collider (green #3cb371)": ((122, 172), 0.25, 0.18),
    "penetrating capsule (red #ff2020)": ((-14, 10), 0.55, 0.30),
}
HAND_CLASS = ["synthesized hand (orange #f0a040)", "captured hand (blue #40a0f0)"]
COLLIDER_CLASS = "collider (green #3cb371)"
RED_CLASS = "penetrating capsule (red #ff2020)"


def classify(rgb):
    r, g, b = rgb
    mx, mn = max(rgb), min(rgb)
    if mx == 0 or mx == mn:
        return None
    s = (mx - mn) / mx
    v = mx / 255
    if mx == r:
        hue = 60 * ((g - b) / (mx - mn))
    elif mx == g:
        hue = 60 * ((b - r) / (mx - mn)) + 120
    else:
        hue = 60 * ((r - g) / (mx - mn)) + 240
    hue %= 360
    for name, ((lo, hi), smin, vmin) in CLASSES.items():
        hh = hue - 360 if lo < 0 and hue > 180 else hue
        if lo <= hh <= hi and s >= smin and v >= vmin:
            return name
    return None


def count_colours(w, h, channels, rows, rect, exclude=()):
    """Pixel counts per colour class inside rect (x, y, w, h), minus the exclude rects."""
    x0, y0 = max(0, int(rect[0])), max(0, int(rect[1]))
    x1, y1 = min(w, int(rect[0] + rect[2])), min(h, int(rect[1] + rect[3]))
    hist = collections.Counter()
    for y in range(y0, y1):
        spans = [(x0, x1)]
        for ex in exclude:
            if ex[1] <= y < ex[1] + ex[3]:
                ex0, ex1 = int(ex[0]), int(ex[0] + ex[2]) + 1
                spans = [s for a, b in spans for s in ((a, min(b, ex0)), (max(a, ex1), b)) if s[0] < s[1]]
        row = rows[y]
        for a, b in spans:
            seg = row[a * channels:b * channels]
            if channels >= 3:
                hist.update(zip(seg[0::channels], seg[1::channels], seg[2::channels]))
    counts = collections.Counter()
    for rgb, n in hist.items():
        c = classify(rgb)
        if c:
            counts[c] += n
    return counts


def check_png(png, red="any", min_hand=300, min_collider=300, min_red=40, max_red_clean=15):
    """Checks one screenshot; returns (ok, message). Reads PNG's frame_N.json for the layout."""
    png = Path(png)
    side = png.with_suffix(".json")
    info = json.loads(side.read_text()) if side.exists() else {}
    frame = info.get("frame", png.stem)
    w, h, channels, rows = read_png(png)
    layout = info.get("layout")
    if not layout:  # no sidecar: assume the default page layout, side by side
        views_h = int(h * 0.72)
        layout = [{"skeleton": 0, "name": "synthesized", "x": 0, "y": 36, "w": w / 2, "h": views_h},
                  {"skeleton": 1, "name": "captured", "x": w / 2, "y": 36, "w": w / 2, "h": views_h}]
    problems = []
    report = []
    red_total = 0
    for vp in layout:
        rect = (vp["x"], vp["y"], vp["w"], vp["h"])
        counts = count_colours(w, h, channels, rows, rect, [tuple(e) for e in vp.get("exclude", [])])
        hand_cls = HAND_CLASS[min(vp["skeleton"], 1)]
        hand, col, rd = counts[hand_cls], counts[COLLIDER_CLASS], counts[RED_CLASS]
        red_total += rd
        report.append(f"{vp['name']}: hand {hand}, collider {col}, red {rd}")
        if hand < min_hand:
            problems.append(f"the {vp['name']} viewport shows {hand} pixels of the {hand_cls}, fewer than {min_hand}: the hand is missing")
        if col < min_collider:
            problems.append(f"the {vp['name']} viewport shows {col} pixels of the {COLLIDER_CLASS}, fewer than {min_collider}: the collider is missing")
    if red == "yes" and red_total < min_red:
        problems.append(f"{red_total} pixels of the {RED_CLASS}, fewer than {min_red}: the penetrating capsules are not highlighted")
    if red == "no" and red_total > max_red_clean:
        problems.append(f"{red_total} pixels of the {RED_CLASS} in a frame without penetration (at most {max_red_clean})")
    summary = f"frame {frame} ({png.name}): " + "; ".join(report)
    if problems:
        return False, summary + "\n  FAIL: " + "\n  FAIL: ".join(problems)
    return True, summary + ": ok"


# ------------------------------------------------------------------ command line

def parse_size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
        if w < 200 or h < 150:
            raise ValueError
        return w, h
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT (at least 200x150), got {text!r}")


def main(argv):
    if argv and argv[0] == "check":
        ap = argparse.ArgumentParser(prog="screenshot.py check", description="Checks screenshots against the colour contract.")
        ap.add_argument("png", nargs="+")
        ap.add_argument("--red", choices=["yes", "no", "any"], default="any",
                        help="yes: the frame has penetration (red required); no: it has none (red forbidden)")
        ap.add_argument("--min-hand", type=int, default=300)
        ap.add_argument("--min-collider", type=int, default=300)
        ap.add_argument("--min-red", type=int, default=40)
        args = ap.parse_args(argv[1:])
        ok_all = True
        for p in args.png:
            try:
                ok, msg = check_png(p, args.red, args.min_hand, args.min_collider, args.min_red)
            except (OSError, ValueError) as e:
                ok, msg = False, f"{p}: cannot read: {e}"
            print(msg, file=sys.stdout if ok else sys.stderr)
            ok_all &= ok
        return 0 if ok_all else 1

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--html", required=True, help="the viewer page (a filled template)")
    ap.add_argument("--frame", type=int, action="append", required=True, help="frame to shoot (repeatable)")
    ap.add_argument("--out-dir", required=True)
    ap.add_argument("--size", type=parse_size, default=(1280, 720), help="viewport, WIDTHxHEIGHT (default 1280x720)")
    ap.add_argument("--timeout", type=int, default=TIMEOUT_S, help="seconds per Chromium run (default 60)")
    args = ap.parse_args(argv)
    if not Path(args.html).is_file():
        print(f"screenshot.py: no such page: {args.html}", file=sys.stderr)
        return 2
    if shutil.which(CHROMIUM) is None:
        print(f"screenshot.py: {CHROMIUM} not found (apt-get install -y chromium)", file=sys.stderr)
        return 3
    for f in args.frame:
        try:
            png, info = shoot(args.html, f, args.out_dir, args.size, args.timeout)
        except PageError as e:
            print(f"screenshot.py: {e}", file=sys.stderr)
            return 1
        except ChromiumError as e:
            print(f"screenshot.py: {e}", file=sys.stderr)
            return 3
        print(f"frame {f}: {png} ({info['seconds']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
