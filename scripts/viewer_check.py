#!/usr/bin/env python3
"""The Python half of scripts/viewer-check (see there): run it through that script.

Usage: viewer_check.py FILE.rrd OUT_DIR [--timeout SECONDS]

Per recording: starts Xvfb and the viewer (`--renderer vulkan`), waits through `rerun viewer-mcp`
(the CLI's client of the viewer's control API) until the recording is loaded and active, pauses it
at the last step, then saves the window and each view shown (by the blueprint's view id) with
`ViewerClient.save_screenshot`, and judges each view's PNG. The viewer opens a file on its last
recording and 0.36's Python client cannot switch recordings, so the recording checked is the one
the viewer shows (the file's last; zson-analyze triage writes single-episode files for others).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import rerun.experimental as rrx
import rerun_cli
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_blueprint import Layout, read_layout  # noqa: E402

WINDOW = (1600, 1000)  # logical points; Xvfb's screen is larger so the window fits whole
VIEWER = Path(rerun_cli.__file__).with_name("rerun")  # the native binary, not the Python shim

# How a view's PNG is judged (measured on views with and without data under lavapipe):
#   content  pixels off the view's background (its most common colour) by > BG_DELTA in a channel;
#   colour   pixels with chroma (max - min channel) > CHROMA: data is drawn in colour, while empty
#            views are grey (grid, axes, labels) or, for 3D, a dull green-brown gradient (chroma ~32);
#   lit grey pixels of chroma < 12 and brightness > 110: zson's walls in the 3D view, which the
#            empty view's dark gradient never has (0.00% empty; 50% on a house seen from outside).
# Empty: 3D 0.00% colour (26% content: the gradient), time series 0.00% colour (1.8% content: grid),
# 2D 0% both, text log 1.4% content (its header row; 0.44% colour: the timeline badge).
# With data: 3D 14% colour, time series 0.45%, 2D 24-65%, a 9-row text log 6.7% content.
BG_DELTA = 24
CHROMA = 48
TEXT_CLASSES = {"TextLog", "TextDocument", "Dataframe"}


class Deadline:
    def __init__(self, seconds: float) -> None:
        self.end = time.monotonic() + seconds

    def left(self) -> float:
        left = self.end - time.monotonic()
        if left <= 0:
            raise TimeoutError("viewer-check: out of time")
        return left


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_display() -> int:
    for n in range(90, 200):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return n
    raise RuntimeError("no free X display number")


class Procs:
    """Child processes, each in its own process group, all killed by close()."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, args: list[str], **kw: Any) -> subprocess.Popen:
        p = subprocess.Popen(args, start_new_session=True, **kw)
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                    p.wait(5)
                except (OSError, subprocess.TimeoutExpired):
                    try:
                        os.killpg(p.pid, signal.SIGKILL)
                    except OSError:
                        pass
        self.procs.clear()


class Mcp:
    """`rerun viewer-mcp` over stdio (JSON-RPC): viewer state and the time cursor."""

    def __init__(self, procs: Procs, port: int, deadline: Deadline) -> None:
        self.p = procs.start([str(VIEWER), "viewer-mcp"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.DEVNULL, text=True)
        self.n = 0
        self.deadline = deadline
        self.rpc("initialize", {"protocolVersion": "2024-11-05", "capabilities": {},
                                "clientInfo": {"name": "zson-viewer-check", "version": "1"}})
        self.p.stdin.write(json.dumps({"jsonrpc": "2.0", "method": "notifications/initialized"}) + "\n")
        self.tool("connect", endpoint=f"http://127.0.0.1:{port}")

    def rpc(self, method: str, params: dict) -> dict:
        self.n += 1
        self.p.stdin.write(json.dumps({"jsonrpc": "2.0", "id": self.n, "method": method, "params": params}) + "\n")
        self.p.stdin.flush()
        out: dict = {}
        reader = threading.Thread(target=lambda: out.update(self._read()), daemon=True)
        reader.start()
        reader.join(min(30, self.deadline.left()))
        if "result" not in out:
            raise RuntimeError(f"viewer-mcp {method}: {out.get('error', 'no answer')}")
        return out["result"]

    def _read(self) -> dict:
        while line := self.p.stdout.readline():
            msg = json.loads(line)
            if msg.get("id") == self.n:
                return msg
        return {"error": "viewer-mcp exited"}

    def tool(self, name: str, **args: Any) -> Any:
        res = self.rpc("tools/call", {"name": name, "arguments": args})
        text = "".join(c.get("text", "") for c in res.get("content", []))
        if res.get("isError"):
            raise RuntimeError(f"viewer-mcp {name}: {text}")
        return res.get("structuredContent") or json.loads(text)


def screenshot(client: rrx.ViewerClient, path: Path, view_id: str | None, timeout: float,
               log: Path | None = None) -> str | None:
    """Save a screenshot; None when done, else why not. The viewer never answers a request for a
    view it did not draw in its last frame (it only logs `View … not found for screenshot`), hence
    the thread, the timeout and the look at its log."""
    mark = log.stat().st_size if log else 0
    needle = f"{view_id.replace('-', '')}) not found" if view_id else None
    path.unlink(missing_ok=True)
    err: list[str] = []

    def run() -> None:
        try:
            client.save_screenshot(str(path), view_id)
        except Exception as e:  # noqa: BLE001
            err.append(str(e))

    t = threading.Thread(target=run, daemon=True)
    t.start()
    end = time.monotonic() + timeout
    while t.is_alive() and time.monotonic() < end:
        t.join(0.2)
        if needle and log and needle in log.read_text(errors="replace")[mark:]:
            return "not found: the viewer did not draw this view"
    if t.is_alive():
        return f"no screenshot in {timeout:.0f} s (view not on screen?)"
    if err:
        return err[0]
    return None if path.exists() and path.stat().st_size else "no file written"


def judge(path: Path, cls: str | None) -> tuple[bool, str]:
    """Whether a view's screenshot shows content, and the figures behind the verdict."""
    px = np.asarray(Image.open(path).convert("RGB")).reshape(-1, 3).astype(np.int16)
    colours, counts = np.unique(px >> 3, axis=0, return_counts=True)
    bg = (colours[counts.argmax()] << 3) + 4
    content = float((np.abs(px - bg).max(axis=1) > BG_DELTA).mean())
    chroma = px.max(axis=1) - px.min(axis=1)
    colour = float((chroma > CHROMA).mean())
    lit_grey = float(((chroma < 12) & (px.max(axis=1) > 110)).mean())
    if cls in TEXT_CLASSES:
        ok = content >= 0.03
    elif cls == "3D":
        ok = colour >= 0.002 or lit_grey >= 0.01
    else:
        ok = colour >= 0.002 or content >= 0.05
    return ok, (f"{cls}: content {content:.1%}, colour {colour:.2%}, lit grey {lit_grey:.1%}, "
                f"{len(colours)} colours")


def check_recording(files: list[Path], rec_ids: set[str], label: str, layout: Layout, out: Path,
                    deadline: Deadline, timings: dict) -> list[str]:
    """Open `files` in a viewer, screenshot it and its views; the names of the empty views."""
    procs = Procs()
    runtime = Path(tempfile.mkdtemp(prefix="viewer-check-xdg-"))
    try:
        t0 = time.monotonic()
        display = free_display()
        xvfb = procs.start(["Xvfb", f":{display}", "-screen", "0", "1920x1200x24", "-nolisten", "tcp"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while not Path(f"/tmp/.X11-unix/X{display}").exists():
            if xvfb.poll() is not None:
                raise RuntimeError("Xvfb exited")
            deadline.left()
            time.sleep(0.1)
        port = free_port()
        env = dict(os.environ, DISPLAY=f":{display}", CI="1", XDG_RUNTIME_DIR=str(runtime), WAYLAND_DISPLAY="",
                   RUST_LOG="error,re_viewer::app::command_handling=warn")
        log = open(out / f"{label}-viewer.log", "w")  # noqa: SIM115 - the viewer's, closed with it
        viewer = procs.start(
            [str(VIEWER), *map(str, files), "--renderer", "vulkan", "--port", str(port),
             "--hide-welcome-screen", "--window-size", f"{WINDOW[0]}x{WINDOW[1]}"],
            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=out)
        while True:
            if viewer.poll() is not None:
                raise RuntimeError(f"the viewer exited ({viewer.returncode}); see {log.name}")
            try:
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                break
            except OSError:
                deadline.left()
                time.sleep(0.2)
        mcp = Mcp(procs, port, deadline)
        # Loaded: the recording is active and its timelines stop growing.
        last = None
        while True:
            state = mcp.tool("viewer_state")
            active = (state.get("active_store_id") or {}).get("recording_id")
            rec = next((r for r in state.get("recordings", []) if r["store_id"]["recording_id"] == active), None)
            now = rec and json.dumps(rec["timelines"])
            if rec and now == last:
                break
            last = now
            deadline.left()
            time.sleep(0.5)
        if active not in rec_ids:
            raise RuntimeError(f"the viewer shows recording {active!r}, which is not in the file")
        print(f"{label}: the viewer shows recording {active}")
        seq = [t for t in rec["timelines"] if t["type"] == "sequence" and t["max"] is not None]
        tl = next((t for t in seq if t["timeline"] == "step"), seq[0] if seq else None)
        if tl:  # a still frame: paused on the last step
            mcp.tool("set_time", timeline=tl["timeline"], time=tl["max"], play=False)
        timings["startup_s"] = round(time.monotonic() - t0, 1)
        client = rrx.ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        full = out / f"{label}.png"
        t1 = time.monotonic()
        for _ in range(2):  # the first frames after loading may still be uploading textures
            why = screenshot(client, full, None, min(60, deadline.left()))
            if why:
                raise RuntimeError(f"screenshot of the window: {why}")
        timings["window_screenshot_s"] = round((time.monotonic() - t1) / 2, 1)
        empty = []
        if layout.root not in layout.nodes:  # nothing of the layout is on screen
            for node in layout.nodes.values():
                if node.path.startswith("view/"):
                    name = node.first("ViewBlueprint:display_name", node.id)
                    print(f"{label}: view {name}: EMPTY (not in the viewport: its root {layout.root} is not logged)")
                    empty.append(name)
            return empty or ["(no view)"]
        for path, shown in layout.walk():
            if not path.startswith("view/"):
                continue
            node = layout.nodes.get(path)
            name = node.first("ViewBlueprint:display_name", node.id) if node else path
            if node is None:
                print(f"{label}: view {path}: EMPTY (listed in a container, never logged)")
                empty.append(path)
                continue
            if not shown:
                print(f"{label}: view {name}: hidden (inactive tab or not visible; not judged)")
                continue
            png = out / f"{label}-{''.join(c if c.isalnum() else '_' for c in name)}.png"
            t2 = time.monotonic()
            for _ in range(3):  # the view may not have been drawn in the frame the request met
                why = screenshot(client, png, path.split("/", 1)[1], min(20, deadline.left()), Path(log.name))
                if not why:
                    break
                screenshot(client, full, None, min(30, deadline.left()))  # draws a frame
            timings.setdefault("view_screenshot_s", []).append(round(time.monotonic() - t2, 1))
            ok, stat = (False, why) if why else judge(png, node.first("ViewBlueprint:class_identifier"))
            print(f"{label}: view {name}: {'ok' if ok else 'EMPTY'} ({stat})")
            if not ok:
                empty.append(name)
        return empty
    finally:
        procs.close()
        shutil.rmtree(runtime, ignore_errors=True)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--timeout", type=float, default=120)
    args = ap.parse_args(argv[1:])
    deadline = Deadline(args.timeout)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(124))  # so that `finally` kills the children
    args.out.mkdir(parents=True, exist_ok=True)
    out = args.out.resolve()
    reader = rrx.RrdReader(str(args.rrd))
    layout = read_layout(reader)
    recordings = reader.recordings()
    if not recordings:
        print(f"viewer-check: no recording in {args.rrd}", file=sys.stderr)
        return 1
    label, timings = "shown", {}
    rec_ids = {r.recording_id for r in recordings}
    try:
        empty = check_recording([args.rrd.resolve()], rec_ids, label, layout, out, deadline, timings)
    except (RuntimeError, TimeoutError) as e:
        print(f"{label}: {e}", file=sys.stderr)
        return 1
    print(f"{label}: "
          f"{'ok' if not empty else 'EMPTY views: ' + ', '.join(empty)}; timings {json.dumps(timings)}")
    return 1 if empty else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
