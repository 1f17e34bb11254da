"""`soccer-host bench radio`: codec speed, decoder fuzzing, cmd -> datagram latency."""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from soccer.radio import codec

CLASSES = ("random", "bitflip1-3", "burst<=16", "bytesub1-4", "truncate/extend", "splice")


def _valid_packets(rng: np.random.Generator, n: int, key: bytes | None) -> list[tuple[
        codec.CommandPacket, bytes]]:
    out = []
    cap = codec.MAX_ENTRIES_AUTH if key else codec.MAX_ENTRIES_PLAIN
    for k in range(n):
        m = int(rng.integers(1, cap + 1))
        ids = rng.choice(32, m, replace=False)
        w = rng.integers(-2000, 2001, (m, 2)) / codec.WHEEL_SCALE
        es = tuple(codec.WheelEntry(int(i), float(a), float(b), bool(rng.random() < 0.1))
                   for i, (a, b) in zip(ids, w, strict=True))
        p = codec.CommandPacket(k & (0xFFFFFFFF if key else 0xFFFF), es)
        out.append((p, codec.encode_command(p, key)))
    return out


def fuzz_decoder(n: int, seed: int = 0, key: bytes | None = None) -> dict[str, Any]:
    """Decode n random / mutated packets; count crashes and commands that were never sent.

    A decoded command counts as "unsent_applied" unless it equals the packet sent with that
    seq exactly (same entries, same flags). Mutation classes are listed in CLASSES.
    """
    rng = np.random.default_rng(seed)
    base = _valid_packets(rng, 4096, key)
    # what a robot would apply had the original arrived intact
    sent = {p.seq: codec.decode(data, key) for p, data in base}
    crashes = malformed = valid_sent = 0
    unsent: dict[str, int] = dict.fromkeys(CLASSES, 0)
    passed_crc: dict[str, int] = dict.fromkeys(CLASSES, 0)
    reasons: dict[str, int] = {}
    cls_idx = rng.integers(0, len(CLASSES), n)
    pick = rng.integers(0, len(base), n)
    rnd = rng.integers(0, 256, (n, 40), dtype=np.uint8)
    aux = rng.integers(0, 1 << 30, (n, 6))
    for k in range(n):
        c = CLASSES[cls_idx[k]]
        src = base[pick[k]][1]
        a = aux[k]
        if c == "random":
            data = rnd[k, : a[0] % 41].tobytes()
        elif c == "bitflip1-3":
            buf = bytearray(src)
            nb = len(src) * 8
            for j in range(1 + a[0] % 3):
                b = int(a[1 + j]) % nb
                buf[b // 8] ^= 1 << (b % 8)
            data = bytes(buf)
        elif c == "burst<=16":
            buf = bytearray(src)
            nb = len(src) * 8
            blen = 1 + a[0] % 16
            start = int(a[1]) % (nb - blen + 1)
            pattern = int(a[2]) | 1 | (1 << (blen - 1))  # burst: first and last bit flipped
            for j in range(blen):
                if pattern >> j & 1:
                    b = start + j
                    buf[b // 8] ^= 1 << (b % 8)
            data = bytes(buf)
        elif c == "bytesub1-4":
            buf = bytearray(src)
            for j in range(1 + a[0] % 4):
                buf[int(a[1 + j]) % len(buf)] = int(rnd[k, j])
            data = bytes(buf)
        elif c == "truncate/extend":
            cut = int(a[0]) % (len(src) + 8)
            data = src[:cut] if cut < len(src) else src + rnd[k, : cut - len(src) + 1].tobytes()
        else:  # splice two sent packets
            other = base[int(a[1]) % len(base)][1]
            cut = int(a[0]) % len(src)
            data = src[:cut] + other[cut:]
        try:
            out = codec.decode(data, key)
        except Exception:  # noqa: BLE001 - the property under test
            crashes += 1
            continue
        if isinstance(out, codec.Malformed):
            malformed += 1
            reasons[out.reason] = reasons.get(out.reason, 0) + 1
            continue
        passed_crc[c] += 1
        if isinstance(out, codec.CommandPacket):
            if sent.get(out.seq) == out:
                valid_sent += 1
            else:
                unsent[c] += 1
        else:
            unsent[c] += 1  # a feedback packet conjured from a command packet
    return {
        "packets": n, "seed": seed, "auth": key is not None, "crashes": crashes,
        "malformed": malformed, "valid_sent": valid_sent,
        "unsent_applied": sum(unsent.values()), "unsent_applied_by_class": unsent,
        "decoded_by_class": passed_crc, "malformed_reasons": reasons,
    }


def codec_speed(iters: int = 5000, repeats: int = 7) -> dict[str, float]:
    """Encode / decode microseconds per full packet: best and median of `repeats` runs
    (best = the cost on an idle core; the machine is shared)."""
    rng = np.random.default_rng(1)
    res: dict[str, float] = {}
    for name, key in (("plain", None), ("auth", b"k" * 16)):
        cap = codec.MAX_ENTRIES_AUTH if key else codec.MAX_ENTRIES_PLAIN
        es = tuple(codec.WheelEntry(i, float(rng.normal(0, 30)), float(rng.normal(0, 30)))
                   for i in range(cap))
        pkt = codec.CommandPacket(1234, es)
        data = codec.encode_command(pkt, key)
        enc, dec = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(iters):
                codec.encode_command(pkt, key)
            enc.append((time.perf_counter() - t) / iters * 1e6)
            t = time.perf_counter()
            for _ in range(iters):
                codec.decode(data, key)
            dec.append((time.perf_counter() - t) / iters * 1e6)
        res[f"encode_us_{name}_best"] = min(enc)
        res[f"encode_us_{name}_median"] = float(np.median(enc))
        res[f"decode_us_{name}_best"] = min(dec)
        res[f"decode_us_{name}_median"] = float(np.median(dec))
        res[f"entries_per_packet_{name}"] = cap
        res[f"packet_bytes_{name}"] = len(data)
    return res


def latency(robots: int, rate_hz: float, seconds: float,
            tick_ms: float | None = None) -> dict[str, Any]:
    """cmd published on Zenoh -> the datagram carrying it received, through a real router
    (in-process) and a real `soccer-host radio` process, 22 robots at 60 Hz."""
    from soccer.fabric import bus, router
    from soccer.fabric.bus import keys
    from soccer.kernel.messages import Cmd
    from soccer.tools.launch import Launched

    tick = tick_ms if tick_ms is not None else 1000.0 / rate_hz
    rt = router.BackgroundRouter()
    endpoint = rt.endpoint
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    port = sock.getsockname()[1]
    proc = Launched(
        ["--log-level", "WARNING", "radio", "--link", f"udp://127.0.0.1:{port}",
         "--connect", endpoint, "--tick-ms", f"{tick:g}", "--robots", f"0-{robots - 1}"],
    )
    published: dict[tuple[int, int], float] = {}
    lat: list[float] = []
    seen: set[tuple[int, int]] = set()
    datagrams = [0]
    done = threading.Event()

    def rx() -> None:
        while not done.is_set():
            try:
                data = sock.recv(2048)
            except TimeoutError:
                continue
            t = time.time()
            pkt = codec.decode(data)
            if not isinstance(pkt, codec.CommandPacket):
                continue
            datagrams[0] += 1
            for e in pkt.entries:
                k = (e.robot_id, round(e.omega_left * codec.WHEEL_SCALE))
                if k in published and k not in seen:
                    seen.add(k)
                    lat.append(t - published[k])

    try:
        with bus.open_session([endpoint]) as s:
            if not proc.wait_alive(s, keys.alive("radio", "0"), 30):
                raise RuntimeError("radio did not start")
            th = threading.Thread(target=rx, daemon=True)
            th.start()
            pubs: list[bus.Publisher[Cmd]] = [bus.Publisher(s, keys.cmd(i)) for i in range(robots)]
            period = 1.0 / rate_hz
            t0 = time.monotonic()
            warm = 1.0
            k = 0
            while time.monotonic() - t0 < seconds + warm:
                for i, p in enumerate(pubs):
                    counts = (k % 2000) + 1
                    w = counts / codec.WHEEL_SCALE
                    t = time.time()
                    if time.monotonic() - t0 >= warm:
                        published[(i, counts)] = t
                    p.put(Cmd(robot_id=i, seq=k, omega_left=w, omega_right=w, v=0.0, omega=0.0,
                              t_issue=t, t_capture=None))
                k += 1
                time.sleep(max(0.0, t0 + k * period - time.monotonic()))
            time.sleep(0.3)
            done.set()
            th.join(2)
    finally:
        proc.stop()
        rt.stop()
        sock.close()
    arr = np.array(lat) * 1000.0
    return {
        "robots": robots, "rate_hz": rate_hz, "radio_tick_ms": tick, "seconds": seconds,
        "cmds_published": len(published), "cmds_delivered": len(seen),
        "cmds_superseded": len(published) - len(seen),
        "datagrams": datagrams[0],
        "latency_ms_p50": float(np.percentile(arr, 50)) if len(arr) else None,
        "latency_ms_p99": float(np.percentile(arr, 99)) if len(arr) else None,
        "latency_ms_max": float(arr.max()) if len(arr) else None,
        "note": "with send=cmd (default) a command leaves when its tick's commands are in or "
                "2 ms after the first unsent one; with send=tick it waits for the radio tick "
                "(up to one period); a cmd replaced by a newer one of the same robot before it "
                "was sent is never sent (superseded)",
    }


def run(robots: int, rate_hz: float, seconds: float, fuzz: int,
        json_path: Path | None, tick_ms: float | None = None) -> dict[str, Any]:
    res: dict[str, Any] = {"codec": codec_speed()}
    print("codec:", json.dumps(res["codec"], indent=None), flush=True)
    if fuzz:
        t = time.perf_counter()
        res["fuzz_plain"] = fuzz_decoder(fuzz, seed=0)
        res["fuzz_plain"]["seconds"] = time.perf_counter() - t
        print("fuzz (no key):", json.dumps(res["fuzz_plain"]), flush=True)
        t = time.perf_counter()
        res["fuzz_auth"] = fuzz_decoder(max(1, fuzz // 10), seed=1, key=b"k" * 16)
        res["fuzz_auth"]["seconds"] = time.perf_counter() - t
        print("fuzz (HMAC key):", json.dumps(res["fuzz_auth"]), flush=True)
    if seconds > 0:
        res["latency"] = latency(robots, rate_hz, seconds, tick_ms)
        print("cmd -> datagram:", json.dumps(res["latency"]), flush=True)
    if json_path:
        Path(json_path).write_text(json.dumps(res, indent=2))
    return res
