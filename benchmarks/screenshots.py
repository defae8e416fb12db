"""README screenshots of the replay: fleet, ground-track and formation views in the Rerun web viewer.

Not part of ``make test``. Needs Debian's ``chromium`` (``apt-get install -y chromium``) and the ``rerun``
executable of the venv. For each view it runs a short scenario (or reuses ``--runs DIR``), writes a
recording with that view's layout, serves it with ``rerun FILE --web-viewer`` on 127.0.0.1, opens the
viewer in headless Chromium (software WebGL), waits for it to load and saves a PNG through the Chrome
DevTools protocol (a minimal WebSocket client below: no extra package)::

    .venv/bin/python benchmarks/screenshots.py --out docs/ [--days 2] [--wait 25]

PNGs are written palette-quantised (matplotlib's image writer via Pillow) to stay small (< 300 kB).
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "constellations" / "scenarios"
#: (PNG name, scenario, layout, the satellite whose deviation is shown)
VIEWS = (("replay_fleet.png", "walker_24_550.toml", "fleet", None),
         ("replay_ground_track.png", "walker_24_550.toml", "ground_track", None),
         ("replay_formation.png", "tandem_x.toml", "formation", "TDX"))
HOST = "127.0.0.1"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def _run(scenario: str, days: float, work: Path) -> Path:
    out = work / Path(scenario).stem
    if not (out / "summary.json").exists():
        subprocess.run([sys.executable, "-m", "sim.jobs.cli", "run", str(SCENARIOS / scenario), "--years",
                        f"{days / 365.25:.6f}", "--out", str(out), "--overwrite"], check=True, cwd=ROOT,
                       stdout=subprocess.DEVNULL)
    return out


def _recording(run_dir: Path, layout: str, focus: str | None, path: Path) -> Path:
    import pandas as pd

    from sim.record.parquet import read_table
    from sim.record.rerun import write_rrd

    summary = json.loads((run_dir / "summary.json").read_text())
    formation = read_table(run_dir, "formation") if (run_dir / "formation.parquet").exists() else None
    meta = {"epoch_utc": "2026-01-01T00:00:00Z", "name": summary["scenario"], "boxes": summary.get("boxes"),
            "focus_sat": focus}
    write_rrd(path, read_table(run_dir, "samples"), read_table(run_dir, "manoeuvres"),
              read_table(run_dir, "events"), meta, formation=formation if isinstance(formation, pd.DataFrame)
              else None, layout=layout)
    return path


# -- a minimal WebSocket client for the DevTools protocol (RFC 6455: masked client frames) ----------------
class _DevTools:
    def __init__(self, ws_url: str) -> None:
        rest = ws_url.split("://", 1)[1]
        hostport, _, path = rest.partition("/")
        host, _, port = hostport.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=240)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET /{path} HTTP/1.1\r\nHost: {hostport}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if b" 101 " not in head.split(b"\r\n")[0]:
            raise RuntimeError(f"DevTools: no WebSocket upgrade: {head[:80]!r}")
        self.next_id = 0

    def _send(self, text: str) -> None:
        data, mask = text.encode(), os.urandom(4)
        n = len(data)
        header = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                                  bytes([0x80 | 126]) + struct.pack(">H", n) if n < 65536 else
                                  bytes([0x80 | 127]) + struct.pack(">Q", n))
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _exact(self, n: int) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise RuntimeError("DevTools: connection closed")
            buf += chunk
        return bytes(buf)

    def _message(self) -> str:
        parts = []
        while True:
            b0, b1 = self._exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._exact(8))[0]
            parts.append(self._exact(n))
            if b0 & 0x80:
                return b"".join(parts).decode()

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self._send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._message())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"DevTools {method}: {msg['error']}")
                return msg.get("result", {})


def _screenshot(rrd: Path, png: Path, wait_s: float, size=(1600, 900)) -> None:
    rerun = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    web_port, grpc_port, cdp_port = _free_port(), _free_port(), _free_port()
    # the CLI loads the file and serves it to the web viewer through its gRPC server, both on 127.0.0.1
    # own process groups: the ``rerun`` launcher and Chromium start children that must end with them
    viewer = subprocess.Popen([rerun, str(rrd), "--web-viewer", "--bind", HOST, "--web-viewer-port",
                               str(web_port), "--port", str(grpc_port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env={**os.environ, "BROWSER": "true"},
                              start_new_session=True)
    profile = tempfile.mkdtemp(prefix="keepsim-chromium-")
    url = (f"http://{HOST}:{web_port}/?url=rerun%2Bhttp%3A%2F%2F{HOST}%3A{grpc_port}%2Fproxy"
           "&renderer=webgl&hide_welcome_screen=true")
    browser = None
    try:
        time.sleep(2.0)
        browser = subprocess.Popen(["chromium", "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                                    "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                                    f"--window-size={size[0]},{size[1]}", f"--remote-debugging-port={cdp_port}",
                                    f"--user-data-dir={profile}", "--no-first-run", url],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + 30
        pages = []
        while time.monotonic() < deadline and not pages:
            try:
                with urllib.request.urlopen(f"http://{HOST}:{cdp_port}/json", timeout=2) as r:
                    pages = [p for p in json.load(r) if p.get("type") == "page"]
            except OSError:
                time.sleep(0.5)
        if not pages:
            raise RuntimeError("chromium: no DevTools page")
        tools = _DevTools(pages[0]["webSocketDebuggerUrl"])
        tools.call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1,
                   mobile=False)
        time.sleep(wait_s)
        shot = tools.call("Page.captureScreenshot", format="png")
        _write_small_png(base64.b64decode(shot["data"]), png)
    finally:
        for proc in (browser, viewer):
            if proc is not None:
                _stop_group(proc)
        shutil.rmtree(profile, ignore_errors=True)


def _stop_group(proc: subprocess.Popen) -> None:
    """End ``proc`` and every process of its group (SIGTERM, then SIGKILL after 10 s)."""
    import signal

    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=10)
            time.sleep(0.5)                         # the group's other members leave after their leader
        except subprocess.TimeoutExpired:
            continue
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return


def _write_small_png(data: bytes, png: Path) -> None:
    """Save ``data`` (a PNG) quantised to a 256-colour palette when Pillow is there, else as it is."""
    try:
        import io

        from PIL import Image

        Image.open(io.BytesIO(data)).convert("RGB").quantize(colors=256).save(png, optimize=True)
    except ImportError:
        png.write_bytes(data)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs"), help="folder of the PNGs (default docs/)")
    parser.add_argument("--runs", default=None, help="folder of the runs (default: a temporary one, reused)")
    parser.add_argument("--days", type=float, default=0.3, help="simulated days of each run (default 0.3)")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds for the viewer to load (default 60; "
                        "software WebGL on 2 cores is slow)")
    parser.add_argument("--only", default=None, help="one PNG name, e.g. replay_formation.png")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(args.runs or Path(tempfile.gettempdir()) / "keepsim-screenshots")
    work.mkdir(parents=True, exist_ok=True)
    for name, scenario, layout, focus in VIEWS:
        if args.only and name != args.only:
            continue
        run_dir = _run(scenario, args.days, work)
        rrd = _recording(run_dir, layout, focus, work / f"{Path(name).stem}.rrd")
        _screenshot(rrd, out / name, args.wait)
        print(f"wrote {out / name} ({(out / name).stat().st_size / 1e3:.0f} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
