#!/usr/bin/env python3
"""Compares two screenshots of one scene: the mean absolute difference over RGB, as a share of
full scale, over the character's pixels (foreground in either image) except the silhouette's
1-pixel edge (where either image's foreground mask changes within one pixel); the whole image's
mean is printed beside it. Exits 0 when the character's mean is below LIMIT.
Usage: compare_png.py A.png B.png LIMIT [BACKGROUND_HEX]"""
import struct
import sys
import zlib


def read_png(path):
    data = open(path, "rb").read()
    pos, idat, w, h, ctype = 8, b"", 0, 0, 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, _, ctype = struct.unpack(">IIBB", body[:10])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    bpp = 4 if ctype == 6 else 3
    raw = zlib.decompress(idat)
    stride = 1 + bpp * w
    prev = bytearray(stride - 1)
    pixels = []
    for y in range(h):
        f = raw[y * stride]
        row = bytearray(raw[y * stride + 1:(y + 1) * stride])
        for x in range(len(row)):
            a = row[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1:
                row[x] = (row[x] + a) & 255
            elif f == 2:
                row[x] = (row[x] + b) & 255
            elif f == 3:
                row[x] = (row[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                row[x] = (row[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        pixels.append([tuple(row[x:x + 3]) for x in range(0, len(row), bpp)])
        prev = row
    return w, h, pixels


def main():
    a_path, b_path, limit = sys.argv[1], sys.argv[2], float(sys.argv[3])
    bg = bytes.fromhex(sys.argv[4] if len(sys.argv) > 4 else "1e1e24")
    wa, ha, a = read_png(a_path)
    wb, hb, b = read_png(b_path)
    if (wa, ha) != (wb, hb):
        print("sizes differ: %dx%d and %dx%d" % (wa, ha, wb, hb))
        return 1
    fg = lambda p: sum(abs(p[c] - bg[c]) for c in range(3)) > 30
    ma = [[fg(p) for p in row] for row in a]
    mb = [[fg(p) for p in row] for row in b]
    total, count, lit, whole = 0, 0, 0, 0
    for y in range(ha):
        for x in range(wa):
            edge = False
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    yy, xx = min(max(y + dy, 0), ha - 1), min(max(x + dx, 0), wa - 1)
                    for m in (ma, mb):
                        if m[yy][xx] != m[y][x]:
                            edge = True
            if edge:
                continue
            d = sum(abs(a[y][x][c] - b[y][x][c]) for c in range(3))
            count += 1
            whole += d
            if ma[y][x] or mb[y][x]:
                total += d
                lit += 1
    share = total / (3 * 255.0 * max(lit, 1))
    print("mean absolute difference %.2f%% of full scale over the character's %d pixels (%.2f%% over the whole "
          "image's %d), silhouette edge excluded" % (100 * share, lit, 100 * whole / (3 * 255.0 * max(count, 1)), count))
    return 0 if share < limit and lit > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
