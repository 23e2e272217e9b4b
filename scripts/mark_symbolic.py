#!/usr/bin/env python3
"""Marks a shared library DT_SYMBOLIC, in place: its references then bind inside it first.

    python3 scripts/mark_symbolic.py LIBRARY

Set-up runs it on the CTranslate2 library of the wheel, and `transcribe/build.rs` asks
for it on a library of one's own (NARRATED_CT2_LIB) that exports MKL or oneDNN names
unmarked. CTranslate2 bundles MKL and oneDNN and exports them, as libtorch does; in one
process, without the mark, one library's calls land in the other's copy (libtorch's
sgemm in CTranslate2's MKL, CTranslate2's oneDNN kernel set-up in libtorch's). The entry
replaces DT_RELACOUNT, a speed hint the loader can do without, so the dynamic section
keeps its size. A library already marked is left as it is.
"""
import struct
import sys

DT_SYMBOLIC, DT_RELACOUNT, PT_DYNAMIC = 16, 0x6FFFFFF9, 2


def mark(lib: str) -> None:
    with open(lib, "r+b") as f:
        head = f.read(64)
        if not (head[:4] == b"\x7fELF" and head[4] == 2 and head[5] == 1):
            sys.exit(f"{lib}: not a 64-bit little-endian ELF file")
        phoff, = struct.unpack_from("<Q", head, 0x20)
        phentsize, phnum = struct.unpack_from("<HH", head, 0x36)
        f.seek(phoff)
        ph = f.read(phentsize * phnum)
        headers = [struct.unpack_from("<IIQQQQQQ", ph, i * phentsize) for i in range(phnum)]
        dynamic = [(p[2], p[5]) for p in headers if p[0] == PT_DYNAMIC]
        if not dynamic:
            sys.exit(f"{lib}: no dynamic section: not a shared library")
        (offset, size), = dynamic
        f.seek(offset)
        entries = f.read(size)
        tags = [struct.unpack_from("<q", entries, k)[0] for k in range(0, size, 16)]
        if DT_SYMBOLIC in tags:
            return
        if DT_RELACOUNT not in tags:
            sys.exit(f"{lib}: no DT_RELACOUNT entry to turn into DT_SYMBOLIC; relink it with -Wl,-Bsymbolic")
        f.seek(offset + 16 * tags.index(DT_RELACOUNT))
        f.write(struct.pack("<qQ", DT_SYMBOLIC, 0))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    mark(sys.argv[1])
