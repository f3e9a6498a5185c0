#!/usr/bin/env python3
"""Crop the top `height` rows of an 8-bit RGB/RGBA PNG (no PIL here). usage: pngcrop.py IN OUT HEIGHT"""
import struct, sys, zlib
src, dst, keep = sys.argv[1], sys.argv[2], int(sys.argv[3])
b = open(src, 'rb').read()
assert b[:8] == b'\x89PNG\r\n\x1a\n'
pos, chunks = 8, []
while pos < len(b):
    n, = struct.unpack('>I', b[pos:pos+4]); kind = b[pos+4:pos+8]; data = b[pos+8:pos+8+n]
    chunks.append((kind, data)); pos += 12 + n
ihdr = chunks[0][1]
w, h, depth, ctype = struct.unpack('>IIBB', ihdr[:10])
assert depth == 8 and ctype in (2, 6), (depth, ctype)
bpp = 4 if ctype == 6 else 3
raw = zlib.decompress(b''.join(d for k, d in chunks if k == b'IDAT'))
stride = w * bpp
rows, prev = [], bytearray(stride)
for y in range(min(keep, h)):
    f = raw[y*(stride+1)]; line = bytearray(raw[y*(stride+1)+1:(y+1)*(stride+1)])
    for i in range(stride):
        a = line[i-bpp] if i >= bpp else 0; up = prev[i]; c = prev[i-bpp] if i >= bpp else 0
        if f == 1: line[i] = (line[i] + a) & 255
        elif f == 2: line[i] = (line[i] + up) & 255
        elif f == 3: line[i] = (line[i] + ((a + up) >> 1)) & 255
        elif f == 4:
            p = a + up - c; pa, pb, pc = abs(p-a), abs(p-up), abs(p-c)
            line[i] = (line[i] + (a if pa <= pb and pa <= pc else up if pb <= pc else c)) & 255
    rows.append(bytes(line)); prev = line
def chunk(k, d): return struct.pack('>I', len(d)) + k + d + struct.pack('>I', zlib.crc32(k + d) & 0xffffffff)
out = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, len(rows), 8, ctype, 0, 0, 0))
out += chunk(b'IDAT', zlib.compress(b''.join(b'\x00' + r for r in rows), 9)) + chunk(b'IEND', b'')
open(dst, 'wb').write(out)
