#!/usr/bin/env python3
"""Writes the test images and cages of the 2D warp: a chessboard PNG and
polygon cages around it, with the standard library only (zlib, struct).

  scripts/chessboard.py OUTDIR [--size N] [--squares K] [--rgba] [--depth 8|16]

OUTDIR gets chess.png (N x N, K x K squares), cage.txt (a 16-vertex
rectangle inset by N/8, in the thesis's text format), bend.txt (the same
cage bent: its top and bottom edges follow an arc, as in the thesis's
figure 3.19), similar.txt (the cage rotated by 20 degrees and scaled by 0.8
about the image centre).
"""
import argparse
import math
import os
import struct
import zlib


def png(path, w, h, rows, channels, depth):
    ctype = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    def chunk(tag, data):
        c = struct.pack(">I", len(data)) + tag + data
        return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    raw = b"".join(b"\x00" + r for r in rows)
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0))
    out += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(out)


def cage_points(n, inset, count_per_side=4):
    lo, hi = inset, n - inset
    pts = []
    for k in range(count_per_side):      # top, left to right
        pts.append((lo + (hi - lo) * k / count_per_side, lo))
    for k in range(count_per_side):      # right, top to bottom
        pts.append((hi, lo + (hi - lo) * k / count_per_side))
    for k in range(count_per_side):      # bottom, right to left
        pts.append((hi - (hi - lo) * k / count_per_side, hi))
    for k in range(count_per_side):      # left, bottom to top
        pts.append((lo, hi - (hi - lo) * k / count_per_side))
    return pts


def write_cage(path, pts):
    with open(path, "w") as f:
        f.write("%d\n" % len(pts))
        for x, y in pts:
            f.write("%.9g %.9g\n" % (x, y))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("outdir")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--squares", type=int, default=8)
    ap.add_argument("--rgba", action="store_true")
    ap.add_argument("--depth", type=int, default=8, choices=(8, 16))
    a = ap.parse_args()
    n, k = a.size, a.squares
    os.makedirs(a.outdir, exist_ok=True)
    channels = 4 if a.rgba else 3
    maxv = 255 if a.depth == 8 else 65535
    fmt = ">" + ("B" if a.depth == 8 else "H") * channels
    rows = []
    for y in range(n):
        row = []
        for x in range(n):
            dark = ((x * k // n) + (y * k // n)) % 2
            # two tones with a gentle gradient, so sampling errors show
            r = (40 if dark else 230) * maxv // 255
            g = ((30 + 150 * x // n) if dark else (200 + 40 * y // n)) * maxv // 255
            b = (90 if dark else 210) * maxv // 255
            px = (r, g, b, maxv)[:channels]
            row.append(struct.pack(fmt, *px))
        rows.append(b"".join(row))
    png(os.path.join(a.outdir, "chess.png"), n, n, rows, channels, a.depth)
    inset = n / 8
    pts = cage_points(n, inset)
    write_cage(os.path.join(a.outdir, "cage.txt"), pts)
    c = n / 2
    bend = []
    for x, y in pts:
        # an arc: points move down by a parabola of x, more at the middle
        t = (x - c) / (c - inset)
        bend.append((x, y + 0.22 * n * (1 - t * t)))
    write_cage(os.path.join(a.outdir, "bend.txt"), bend)
    ang, s = math.radians(20), 0.8
    sim = [(c + s * (math.cos(ang) * (x - c) - math.sin(ang) * (y - c)),
            c + s * (math.sin(ang) * (x - c) + math.cos(ang) * (y - c))) for x, y in pts]
    write_cage(os.path.join(a.outdir, "similar.txt"), sim)


if __name__ == "__main__":
    main()
