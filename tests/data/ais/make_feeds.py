#!/usr/bin/env python3
"""Writes the AIS test feeds of tests/ais.rs, encoded with pyais 3.3.1 (PyPI, MIT), an
encoder independent of the decoder under test (nmea-parser). Deterministic (seeded).

  python3 -m pip install --target /tmp/pyais pyais==3.3.1
  PYTHONPATH=/tmp/pyais python3 tests/data/ais/make_feeds.py

harbour.nmea  statics, then 60 s of reports of five ships around a station at
              53.54 N 9.97 E (Hamburg): NORDIC STAR (class A, 12 kn, turning slowly, every
              2-10 s, 1 m of GNSS noise), ELBE PILOT (class B), CONTAINER QUEEN (moored),
              FAR AWAY (50 km out: below the horizon) and an unnamed one.
resume.nmea   NORDIC STAR again, 20 s later in its own time, for 20 s.
noise.nmea    every kind of bad line the decoder must skip, one per line, each after a '#'
              comment naming it, and one good report at the end.
"""
import math
import random

from pyais.encode import encode_dict

T0 = 1_765_000_000  # the feed's own clock (tag blocks), s
STATION = (53.54, 9.97)
M_PER_DEG_LAT = 111_250.0
M_PER_DEG_LON = 111_320.0 * math.cos(math.radians(53.54))
rng = random.Random(20261216)


def tag(t, body_lines):
    out = []
    for line in body_lines:
        block = f"s:apdl-test,c:{int(t)}"
        cs = 0
        for ch in block:
            cs ^= ord(ch)
        out.append(f"\\{block}*{cs:02X}\\{line}")
    return out


def enc(d, channel="A", seq=None):
    return encode_dict(d, talker_id="AI", sentence_type="VDM", radio_channel=channel, seq_id=seq)


def at(east_m, north_m):
    return STATION[0] + north_m / M_PER_DEG_LAT, STATION[1] + east_m / M_PER_DEG_LON


def statics(t):
    lines = []
    lines += enc({"type": 5, "mmsi": 211234560, "shipname": "NORDIC STAR", "callsign": "DABC1", "ship_type": 70,
                  "to_bow": 150, "to_stern": 50, "to_port": 10, "to_starboard": 12, "imo": 9123456, "destination": "HAMBURG"}, seq=1)
    lines += enc({"type": 5, "mmsi": 636019825, "shipname": "CONTAINER QUEEN", "callsign": "D5AB7", "ship_type": 71,
                  "to_bow": 300, "to_stern": 66, "to_port": 25, "to_starboard": 26, "imo": 9456789, "destination": "DEHAM"}, seq=2)
    lines += enc({"type": 5, "mmsi": 219000777, "shipname": "FAR AWAY", "callsign": "OXYZ", "ship_type": 80,
                  "to_bow": 200, "to_stern": 40, "to_port": 20, "to_starboard": 20, "imo": 9000001, "destination": "ROTTERDAM"}, channel="B", seq=3)
    lines += enc({"type": 24, "mmsi": 244000001, "partno": 0, "shipname": "ELBE PILOT"}, channel="B")
    lines += enc({"type": 24, "mmsi": 244000001, "partno": 1, "ship_type": 50, "callsign": "PH1",
                  "to_bow": 10, "to_stern": 8, "to_port": 3, "to_starboard": 3}, channel="B")
    return tag(t, lines)


def class_a(t, mmsi, lat, lon, sog, cog, heading, status=0, channel="A"):
    return tag(t, enc({"type": 1, "mmsi": mmsi, "status": status, "turn": 0, "speed": sog, "accuracy": 1,
                       "lat": lat, "lon": lon, "course": cog, "heading": heading, "second": int(t) % 60}, channel=channel))


def class_b(t, mmsi, lat, lon, sog, cog):
    return tag(t, enc({"type": 18, "mmsi": mmsi, "speed": sog, "accuracy": 1, "lat": lat, "lon": lon,
                       "course": cog, "heading": 511, "second": int(t) % 60, "cs": 1}, channel="B"))


class Nordic:
    """12 kn, course 60 deg turning at 0.1 deg/s, from 2.5 km south-west of the station."""

    def __init__(self):
        self.e, self.n, self.course, self.t = -2000.0, -1500.0, 60.0, 0.0

    def advance(self, dt):
        v = 12.0 * 1852 / 3600
        steps = max(1, int(dt * 10))
        for _ in range(steps):
            h = dt / steps
            self.e += v * h * math.sin(math.radians(self.course))
            self.n += v * h * math.cos(math.radians(self.course))
            self.course = (self.course + 0.1 * h) % 360
        self.t += dt

    def report(self, t):
        lat, lon = at(self.e + rng.gauss(0, 1.0), self.n + rng.gauss(0, 1.0))
        return class_a(t, 211234560, lat, lon, 12.0, round(self.course, 1), int(self.course) % 360, channel=rng.choice("AB"))


def harbour():
    lines = statics(T0)
    ship = Nordic()
    events = []
    t = 0.0
    while t < 60.0:
        events.append((t, "nordic"))
        t += rng.uniform(2.0, 10.0)
    for k in range(0, 60, 30):
        events.append((k + 1.0, "pilot"))
    for k in range(0, 60, 20):
        events.append((k + 2.0, "others"))
    events.sort()
    last = 0.0
    for t, who in events:
        ship.advance(t - last)
        last = t
        if who == "nordic":
            lines += ship.report(T0 + t)
        elif who == "pilot":
            lat, lon = at(800.0 + 3.1 * t, 900.0 - 0.0 * t)
            lines += class_b(T0 + t, 244000001, lat, lon, 6.0, 90.0)
        else:
            lat, lon = at(3000.0, 2500.0)
            lines += class_a(T0 + t, 636019825, lat, lon, 0.0, 0.0, 270, status=5)
            lat, lon = at(40_000.0, 30_000.0)
            lines += class_a(T0 + t, 219000777, lat, lon, 14.0, 45.0, 45)
            lat, lon = at(-1200.0, 2200.0)
            lines += class_a(T0 + t, 305123456, lat, lon, 3.2, 180.0, 181)
    return lines, ship


def resume(ship):
    ship.advance(20.0)
    lines = []
    t = 80.0
    while t < 100.0:
        lines += ship.report(T0 + t)
        dt = rng.uniform(2.0, 6.0)
        ship.advance(dt)
        t += dt
    return lines


def noise():
    good = class_a(T0, 211234560, 53.53, 9.95, 12.0, 75.0, 75)[0].split("\\")[-1]
    body, cs = good[1:].split("*")
    bad_cs = f"!{body}*{(int(cs, 16) ^ 0x55):02X}"
    truncated = enc({"type": 1, "mmsi": 211234560, "lat": 53.5, "lon": 9.9})[0]
    tb, payload_fill = truncated.split(",", 5)[:5], truncated.split(",", 5)[5]
    short = ",".join(tb) + "," + payload_fill.split(",")[0][:10] + ",0"
    short = "!" + short[1:]
    short_body = short[1:]
    cs2 = 0
    for ch in short_body:
        cs2 ^= ord(ch)
    short = f"{short}*{cs2:02X}"
    two = enc({"type": 5, "mmsi": 211234560, "shipname": "NORDIC STAR", "callsign": "DABC1", "ship_type": 70}, seq=7)
    na = enc({"type": 1, "mmsi": 211234561, "lat": 91.0, "lon": 181.0, "speed": 102.3, "course": 360.0, "heading": 511})[0]
    unknown = enc({"type": 8, "mmsi": 211234562, "dac": 1, "fid": 1, "data": b"\x01\x02"})[0]
    out = [
        ("bad checksum", bad_cs),
        ("no checksum", good.split("*")[0]),
        ("truncated payload", short),
        ("second fragment without its first", two[1]),
        ("fragments reversed (second, then first: the first stays open)", two[1]),
        ("", two[0]),
        ("position, speed, course and heading not available", na),
        ("a message type that is not a ship's (8, binary broadcast)", unknown),
        ("garbage", "hello, world"),
        ("binary noise", "".join(chr(rng.randrange(1, 255)) for _ in range(60))),
        ("a GNSS sentence, not AIS", "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"),
        ("a good report", good),
    ]
    lines = []
    for why, line in out:
        if why:
            lines.append(f"# {why}")
        lines.append(line)
    return lines


if __name__ == "__main__":
    import os
    here = os.path.dirname(os.path.abspath(__file__))
    h, ship = harbour()
    with open(os.path.join(here, "harbour.nmea"), "w") as f:
        f.write("\n".join(h) + "\n")
    with open(os.path.join(here, "resume.nmea"), "w") as f:
        f.write("\n".join(resume(ship)) + "\n")
    with open(os.path.join(here, "noise.nmea"), "w", encoding="latin-1") as f:
        f.write("\n".join(noise()) + "\n")
